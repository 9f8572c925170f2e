//! Global localization on a real forest run (Wild-Places Venman V-04, 1668 frames of tree
//! detections in the sensor frame and the true trajectory): the map is the merged trees of
//! the first half; the queries are later frames, with no prior.
//!
//! - Revisits (true pose within 5 m of a first-half pose): right (0.5 m, 5 deg) or no fix.
//! - Trials where every fix is wrong by construction: later frames far (40 m) from every map
//!   pose, and mirrored revisit frames (a mirror image of a forest matches nowhere); every 8th
//!   of each here (the release example `wildplaces_revisits ... trials` runs them all). The
//!   count of fixes there is the count of confident wrong answers.

mod common;

use canopus::matching::geom::Pose2;
use canopus::matching::{Fix, Localizer, MatchParams, Status};
use canopus::run::{merge, treeloc, Run};
use canopus::{Constellation, StemMap};

fn outcome(fix: &Fix, truth: &Pose2) -> &'static str {
    use canopus::eval::fixes::{outcome, Outcome};
    match outcome(fix, truth) {
        Outcome::Right => "right",
        Outcome::Wrong => "wrong",
        Outcome::Off => "off",
        Outcome::NoFix => "no_fix",
    }
}

fn first_half_map(run: &Run) -> Constellation {
    merge::merge_frames(&run.frames[..run.frames.len() / 2], &merge::MergeParams::default()).unwrap()
}

#[test]
fn v04_revisits_localize_without_a_prior_and_never_wrong() {
    let Some(dir) = common::data_dir().map(|d| d.join("WildPlaces/V04")) else { return };
    let run = treeloc::read_run(&dir).unwrap();
    assert_eq!(run.frames.len(), 1668);
    let half = run.frames.len() / 2;
    let map = first_half_map(&run);
    let loc = Localizer::new(&map, &MatchParams::default()).unwrap();
    let idx = loc.global_index();
    let per_tree = idx.bytes() as f64 / map.trees.len() as f64;
    eprintln!(
        "map {} trees, index {} quads of side {:.2} m, {per_tree:.0} B per tree",
        map.trees.len(),
        idx.keys.len(),
        idx.side_m
    );
    assert!(per_tree <= 200.0, "index of {per_tree:.0} B per tree");

    let queries = run.revisits(half..run.frames.len(), 0..half, 5.0);
    assert_eq!(queries.len(), 288, "the protocol's revisit frames");
    let mut tally = std::collections::BTreeMap::new();
    let mut ms: Vec<f64> = Vec::new();
    for &i in &queries {
        let f = &run.frames[i];
        let fix = loc.localize(&f.stems, None);
        *tally.entry(outcome(&fix, &f.truth.unwrap())).or_insert(0usize) += 1;
        ms.push(fix.ms);
    }
    ms.sort_by(f64::total_cmp);
    eprintln!("revisits: {tally:?}; ms median {:.1} (this profile)", ms[ms.len() / 2]);
    let get = |k: &str| tally.get(k).copied().unwrap_or(0);
    assert_eq!(get("wrong"), 0, "confident fixes > 3 m off");
    assert!(get("off") <= 2, "{} fixes 0.5-3 m off", get("off"));
    // The goal: at least 99 % within 0.5 m and 5 deg.
    assert!(get("right") as f64 >= 0.99 * queries.len() as f64, "{} of {} right", get("right"), queries.len());
}

#[test]
fn v04_frames_outside_the_map_and_mirrored_frames_give_no_fix() {
    let Some(dir) = common::data_dir().map(|d| d.join("WildPlaces/V04")) else { return };
    let run = treeloc::read_run(&dir).unwrap();
    let half = run.frames.len() / 2;
    let loc = Localizer::new(&first_half_map(&run), &MatchParams::default()).unwrap();
    let covered = run.revisits(half..run.frames.len(), 0..half, 40.0);
    // Every 8th frame of each kind: a frame that matches nowhere is the slowest kind of search.
    let outside: Vec<usize> = (half..run.frames.len()).filter(|i| !covered.contains(i)).step_by(8).collect();
    let mirrored: Vec<usize> = run.revisits(half..run.frames.len(), 0..half, 5.0).into_iter().step_by(8).collect();
    let mut fixes = Vec::new();
    for &i in &outside {
        let f = loc.localize(&run.frames[i].stems, None);
        if f.status == Status::Fix {
            fixes.push(format!("outside frame {i}: {} matched, fa {:?}", f.matched, f.false_alarm));
        }
    }
    for &i in &mirrored {
        let stems =
            StemMap { stems: run.frames[i].stems.stems.iter().map(|s| canopus::Stem { y: -s.y, ..*s }).collect() };
        let f = loc.localize(&stems, None);
        if f.status == Status::Fix {
            fixes.push(format!("mirrored frame {i}: {} matched, fa {:?}", f.matched, f.false_alarm));
        }
    }
    let trials = outside.len() + mirrored.len();
    eprintln!(
        "{trials} trials where any fix is wrong ({} outside the map, {} mirrored): {} fixes",
        outside.len(),
        mirrored.len(),
        fixes.len()
    );
    assert!(trials >= 60, "only {trials} trials");
    assert!(fixes.is_empty(), "confident wrong fixes:\n{}", fixes.join("\n"));
}

/// Stem radii as evidence on sparse scans: the 16 stems nearest the robot of every 3rd
/// revisit frame, global mode with and without the radii (the map's are the mean radii of
/// the first half's detections, the stems' those of a later pass's frame). The radii
/// must give more right fixes and no wrong one (release, every revisit: 94 right with radii,
/// 69 without, 0 wrong in either).
#[test]
fn v04_stem_radii_fix_more_sparse_scans_and_none_wrongly() {
    let Some(dir) = common::data_dir().map(|d| d.join("WildPlaces/V04")) else { return };
    let run = treeloc::read_run(&dir).unwrap();
    let half = run.frames.len() / 2;
    let map = first_half_map(&run);
    assert!(map.trees.iter().all(|t| t.stem_radius_m.is_some_and(|r| r > 0.0)), "merged trees carry radii");
    let mut off = MatchParams::default();
    off.stem_radius.enabled = false;
    let locs = [Localizer::new(&map, &MatchParams::default()).unwrap(), Localizer::new(&map, &off).unwrap()];
    let queries: Vec<usize> = run.revisits(half..run.frames.len(), 0..half, 5.0).into_iter().step_by(3).collect();
    let mut tallies = [std::collections::BTreeMap::new(), std::collections::BTreeMap::new()];
    for &i in &queries {
        let f = &run.frames[i];
        let mut stems = f.stems.clone();
        stems.stems.sort_by(|a, b| a.x.hypot(a.y).total_cmp(&b.x.hypot(b.y)));
        stems.stems.truncate(16);
        for (loc, tally) in locs.iter().zip(&mut tallies) {
            *tally.entry(outcome(&loc.localize(&stems, None), &f.truth.unwrap())).or_insert(0usize) += 1;
        }
    }
    eprintln!("{} sparse scans: with radii {:?}, without {:?}", queries.len(), tallies[0], tallies[1]);
    let get = |t: &std::collections::BTreeMap<&str, usize>, k: &str| t.get(k).copied().unwrap_or(0);
    for t in &tallies {
        assert_eq!(get(t, "wrong"), 0, "confident fixes > 3 m off: {t:?}");
    }
    assert!(get(&tallies[0], "right") > get(&tallies[1], "right"), "radii gave no more fixes: {tallies:?}");
}

fn lidar_run_params() -> canopus::run::pipeline::RunParams {
    let mut rp = canopus::run::pipeline::RunParams::default();
    rp.track.fix_sigma_floor_m = merge::LIDAR_MAP_SIGMA_M;
    rp
}

fn drifted_odometry(run: &Run) -> Vec<canopus::tracking::Odometry> {
    use canopus::run::odometry::{drifted, DriftParams};
    let truth: Vec<Pose2> = run.frames.iter().map(|f| f.truth.unwrap()).collect();
    let times: Vec<f64> = run.frames.iter().map(|f| f.time).collect();
    drifted(&truth, &times, &DriftParams::default()).unwrap()
}

/// The protocol: map = the merged trees of frames 0-833; the run pipeline without a
/// prior over frames 834-1667, odometry from the trajectory with 2 % drift. Where the map
/// covers the frame (true pose within 5 m of a map frame's): tracked to 0.1 m RMS, no fix
/// more than 3 m off anywhere; far from the map (40 m from every map frame) the track
/// coasts and says so; on each re-entry into the map it tracks again within 10 frames.
#[test]
fn v04_second_half_over_a_first_half_map_tracks_where_covered_and_coasts_elsewhere() {
    use canopus::run::pipeline::{localize_run, FrameState};
    use canopus::run::report::summarize_covered;
    let Some(dir) = common::data_dir().map(|d| d.join("WildPlaces/V04")) else { return };
    let run = treeloc::read_run(&dir).unwrap();
    let half = run.frames.len() / 2;
    let loc = Localizer::new(&first_half_map(&run), &MatchParams::default()).unwrap();
    let odom = drifted_odometry(&run);
    let out = localize_run(&loc, &run, &odom, half..run.frames.len(), None, &lidar_run_params()).unwrap();
    let covered = run.revisits(half..run.frames.len(), 0..half, 5.0);
    let s = summarize_covered(&out, None, &covered);
    let c = s.covered.clone().unwrap();
    eprintln!("second half: {s:?}");
    assert_eq!(s.fixes_over_3m, 0, "confident fixes > 3 m off");
    assert_eq!(c.frames, 288);
    assert!(c.fixed >= 280, "{} of {} covered frames fixed", c.fixed, c.frames);
    assert!(c.rmse_m.unwrap() <= 0.1, "covered RMSE {:?}", c.rmse_m);
    let near = run.revisits(half..run.frames.len(), 0..half, 40.0);
    let far: Vec<&_> = out.iter().filter(|f| !near.contains(&f.frame)).collect();
    assert!(far.len() > 200, "{} frames far from the map", far.len());
    assert!(far.iter().all(|f| f.state == FrameState::Coasting), "a frame far from the map took a fix");
    let entries: Vec<usize> = covered.iter().copied().filter(|&k| !covered.contains(&(k - 1))).collect();
    for e in &entries {
        let next = out.iter().filter(|f| f.frame >= *e).take(10);
        assert!(
            next.into_iter().any(|f| matches!(f.state, FrameState::Tracking | FrameState::Relocalized)),
            "no fix within 10 frames of re-entering the map at frame {e}"
        );
    }
    eprintln!("{} re-entries into the map, each re-acquired within 10 frames", entries.len());
}

/// The wrong-fix table's real row, every 4th frame: the map is the merged trees of the whole
/// run and each frame is localized on its own, with no prior (the release example
/// `wrong_fix_table` runs every frame).
#[test]
fn v04_frames_over_the_whole_run_map_without_a_prior_are_right_or_refused() {
    use canopus::eval::fixes::FixTally;
    let Some(dir) = common::data_dir().map(|d| d.join("WildPlaces/V04")) else { return };
    let run = treeloc::read_run(&dir).unwrap();
    let map = merge::merge_frames(&run.frames, &merge::MergeParams::default()).unwrap();
    let loc = Localizer::new(&map, &MatchParams::default()).unwrap();
    let mut t = FixTally::default();
    for f in run.frames.iter().step_by(4) {
        t.add(&loc.localize(&f.stems, None), &f.truth.unwrap());
    }
    eprintln!("whole-run map, every 4th frame: {t:?}");
    assert_eq!(t.wrong, 0, "confident fixes > 3 m off");
    assert!(t.right as f64 >= 0.99 * t.trials() as f64, "{} of {} right", t.right, t.trials());
}

/// The whole run from frame 0, without a prior, against the map of the whole run.
#[test]
fn v04_whole_run_over_its_own_map_tracks_every_frame() {
    use canopus::run::pipeline::localize_run;
    use canopus::run::report::summarize;
    let Some(dir) = common::data_dir().map(|d| d.join("WildPlaces/V04")) else { return };
    let run = treeloc::read_run(&dir).unwrap();
    let map = merge::merge_frames(&run.frames, &merge::MergeParams::default()).unwrap();
    let loc = Localizer::new(&map, &MatchParams::default()).unwrap();
    let out =
        localize_run(&loc, &run, &drifted_odometry(&run), 0..run.frames.len(), None, &lidar_run_params()).unwrap();
    let s = summarize(&out, None);
    eprintln!("whole run: {s:?}");
    assert_eq!(s.fixes_over_3m, 0);
    assert!(s.tracking + s.relocalized >= 1600, "{} of 1668 frames fixed", s.tracking + s.relocalized);
    assert!(s.rmse_m.unwrap() <= 0.1, "rmse {:?}", s.rmse_m);
}

/// A kidnap: after frame 1139 the frames jump to 1530-1609 (another revisit, hundreds of
/// metres away) while the odometry reports an ordinary step.
#[test]
fn v04_run_pipeline_recovers_from_a_kidnap() {
    use canopus::run::pipeline::{localize_run, FrameState};
    let Some(dir) = common::data_dir().map(|d| d.join("WildPlaces/V04")) else { return };
    let run = treeloc::read_run(&dir).unwrap();
    let loc = Localizer::new(&first_half_map(&run), &MatchParams::default()).unwrap();
    let odom = drifted_odometry(&run);
    let order: Vec<usize> = (1070..1140).chain(1530..1610).collect();
    let kidnapped = Run { frames: order.iter().map(|&i| run.frames[i].clone()).collect() };
    let mut o: Vec<_> = order.iter().map(|&i| odom[i]).collect();
    o[70] = odom[1139];
    let out = localize_run(&loc, &kidnapped, &o, 0..order.len(), None, &lidar_run_params()).unwrap();
    let jump = kidnapped.frames[69].truth.unwrap().distance(&kidnapped.frames[70].truth.unwrap());
    let back = out[70..].iter().position(|f| f.state == FrameState::Relocalized).expect("re-localized");
    let wrong = out
        .iter()
        .filter(|f| matches!(f.state, FrameState::Tracking | FrameState::Relocalized))
        .filter(|f| f.fix.pose().is_some_and(|p| p.distance(&f.truth.unwrap()) > 3.0))
        .count();
    eprintln!("kidnap by {jump:.0} m: re-localized {back} frames after it, {wrong} fixes > 3 m off taken");
    assert!(jump > 100.0, "the kidnap moves {jump:.0} m");
    assert!(back <= 5, "re-localized {back} frames after the kidnap");
    assert_eq!(wrong, 0);
}

/// Local metres around the map's centre `c` placed at (10 E, 60 N) in `crs`, through the
/// ellipsoid's radii of curvature there (not through canopus's ground scale).
fn to_grid(crs: &canopus::geo::Crs, c: [f64; 2], p: [f64; 2]) -> [f64; 2] {
    let (a, e2, lat0) = (6_378_137.0_f64, 0.006_694_379_990_14, 60f64.to_radians());
    let w = (1.0 - e2 * lat0.sin().powi(2)).sqrt();
    let (m, n) = (a * (1.0 - e2) / w.powi(3), a / w);
    let lat = 60.0 + ((p[1] - c[1]) / m).to_degrees();
    let lon = 10.0 + ((p[0] - c[0]) / (n * lat0.cos())).to_degrees();
    let (x, y) = crs.from_lon_lat(lon, lat).unwrap();
    [x, y]
}

/// The second-half protocol above with the map and the truth in Web Mercator (scale 2.0 at
/// 60 N) and in ETRS89-LAEA: the filter moves by the odometry's ground metres on the grid, so
/// the track holds as in the local frame, and no fix it takes is more than 3 m off.
#[test]
fn v04_second_half_tracks_on_a_map_in_web_mercator_and_laea() {
    use canopus::matching::geom::Pose2;
    use canopus::run::pipeline::{localize_run, FrameState};
    let Some(dir) = common::data_dir().map(|d| d.join("WildPlaces/V04")) else { return };
    let run = treeloc::read_run(&dir).unwrap();
    let half = run.frames.len() / 2;
    let local = first_half_map(&run);
    let nt = local.trees.len() as f64;
    let c = [
        local.trees.iter().map(|t| t.easting).sum::<f64>() / nt,
        local.trees.iter().map(|t| t.northing).sum::<f64>() / nt,
    ];
    let odom = drifted_odometry(&run);
    let covered = run.revisits(half..run.frames.len(), 0..half, 5.0);
    for epsg in [3857, 3035] {
        let crs = canopus::geo::Crs::from_epsg(epsg).unwrap();
        let mut map = local.clone();
        map.crs = Some(crs);
        for t in &mut map.trees {
            [t.easting, t.northing] = to_grid(&crs, c, [t.easting, t.northing]);
        }
        let mut grid_run = run.clone();
        for f in &mut grid_run.frames {
            let t = f.truth.unwrap();
            let [e, n] = to_grid(&crs, c, [t.e, t.n]);
            f.truth = Some(Pose2 { e, n, ..t });
        }
        let loc = Localizer::new(&map, &MatchParams::default()).unwrap();
        let k = loc.grid_scale();
        let out = localize_run(&loc, &grid_run, &odom, half..run.frames.len(), None, &lidar_run_params()).unwrap();
        let took = |f: &&canopus::run::pipeline::FrameResult| {
            matches!(f.state, FrameState::Tracking | FrameState::Relocalized)
        };
        let fix_off = |f: &canopus::run::pipeline::FrameResult| {
            let (p, t) = (f.fix.pose().unwrap(), f.truth.unwrap());
            (p.e - t.e).hypot(p.n - t.n) / k
        };
        let wrong = out.iter().filter(took).filter(|f| fix_off(f) > 3.0).count();
        let errs: Vec<f64> =
            out.iter().filter(|f| covered.contains(&f.frame)).filter_map(|f| f.error_m()).map(|e| e / k).collect();
        let fixed = out.iter().filter(|f| covered.contains(&f.frame)).filter(took).count();
        let rmse = (errs.iter().map(|e| e * e).sum::<f64>() / errs.len() as f64).sqrt();
        eprintln!("EPSG:{epsg} (grid scale {k:.4}): {fixed} of {} covered frames fixed, covered RMSE {rmse:.3} m, {wrong} fixes > 3 m off", covered.len());
        assert_eq!(wrong, 0, "EPSG:{epsg}: confident fixes > 3 m off");
        assert!(fixed >= 280, "EPSG:{epsg}: {fixed} covered frames fixed");
        assert!(rmse <= 0.1, "EPSG:{epsg}: covered RMSE {rmse:.3} m (ground)");
    }
}
