//! Track mode and sigma-sized search boxes, on a synthetic world with a 2.1 m map error and a
//! map that misses 40 % of the trees (like crowns found in a rendered orthophoto).

use canopus::eval::metrics::{summarise, PoseResult, Status};
use canopus::map::Constellation;
use canopus::matching::{MatchParams, Mode};
use canopus::sim::matcher::MatcherLocalizer;
use canopus::sim::path::{generate_paths, PathParams, RobotPath};
use canopus::sim::run::{run_path, PoseLocalizer, RunParams, TruthStems, TruthStemsParams};
use canopus::sim::tracker::TrackingLocalizer;
use canopus::sim::world::{World, WorldParams};
use canopus::tracking::TrackParams;

fn setup() -> (World, Vec<RobotPath>, Constellation) {
    let w = World::generate(&WorldParams { size_m: 160.0, seed: 21, ..Default::default() }).unwrap();
    let paths = generate_paths(&w, &PathParams { count: 2, poses: 80, margin_m: 30.0, ..Default::default() }).unwrap();
    let mut map = w.truth_constellation(true, true).unwrap();
    // Drop 2 trees in 5: the map's recall is 60 %.
    map.trees = map.trees.into_iter().enumerate().filter(|(i, _)| i % 5 >= 2).map(|(_, t)| t).collect();
    (w, paths, map)
}

fn run(w: &World, paths: &[RobotPath], loc: &mut dyn PoseLocalizer, rp: &RunParams) -> Vec<PoseResult> {
    let det = TruthStems::new(w, TruthStemsParams::default());
    let mut out = Vec::new();
    for (i, p) in paths.iter().enumerate() {
        out.extend(run_path(Some(w), None, p, i, &det, loc, rp).unwrap());
    }
    out
}

/// Poses with an estimate more than `m` metres from the truth.
fn wrong(rs: &[PoseResult], m: f64) -> usize {
    rs.iter().filter(|r| r.error_m().is_some_and(|e| e > m)).count()
}

fn fixes(rs: &[PoseResult]) -> usize {
    rs.iter().filter(|r| r.status == Status::Fix).count()
}

#[test]
fn a_known_prior_sigma_gives_more_good_fixes_than_the_35m_box() {
    let (w, paths, map) = setup();
    let mp = MatchParams::default();
    let wide = RunParams { prior_sigma_m: 1000.0, ..Default::default() };
    let mut m = MatcherLocalizer::new(&map, &mp, Mode::Consensus).unwrap();
    let box35 = run(&w, &paths, &mut m, &wide);
    let sized = run(&w, &paths, &mut m, &RunParams::default());
    // The map itself is off by up to ~4 m: an estimate > 6 m away is a wrong fix.
    let good = |rs: &[PoseResult]| fixes(rs) - wrong(rs, 6.0);
    let (g35, gs) = (good(&box35), good(&sized));
    println!(
        "good fixes: 35 m box {g35}/{} ({} wrong), sigma-sized box {gs}/{} ({} wrong)",
        box35.len(),
        wrong(&box35, 6.0),
        sized.len(),
        wrong(&sized, 6.0)
    );
    assert!(gs >= g35 + sized.len() / 5, "sigma box {gs} vs 35 m box {g35}");
    assert!(wrong(&sized, 6.0) * 100 <= 3 * fixes(&sized), "{} wrong of {}", wrong(&sized, 6.0), fixes(&sized));
}

#[test]
fn track_mode_estimates_every_pose_near_the_map_error() {
    let (w, paths, map) = setup();
    let m = MatcherLocalizer::new(&map, &MatchParams::default(), Mode::Consensus).unwrap();
    let mut t = TrackingLocalizer::new(m, TrackParams::default());
    let rs = run(&w, &paths, &mut t, &RunParams::default());
    let s = summarise(&rs, serde_json::json!({}));
    println!("track: rmse {:.2} m, fixes used {}, gated {}", s.all.rmse_m, t.used, t.gated);
    assert_eq!(fixes(&rs), rs.len(), "a started track has an estimate at every pose");
    assert!(t.used >= rs.len() / 2, "the filter used {} of {} poses' fixes", t.used, rs.len());
    assert_eq!(wrong(&rs, 6.0), 0);
    // Error = the map's local georeferencing error (RMS 2.1 m) plus the matching noise.
    assert!(s.all.rmse_m < 3.5, "track RMSE {:.2} m", s.all.rmse_m);
}

#[test]
fn track_mode_without_a_prior_starts_from_a_global_fix() {
    let (w, paths, _) = setup();
    let map = w.truth_constellation(true, true).unwrap();
    let m = MatcherLocalizer::new(&map, &MatchParams::default(), Mode::Consensus).unwrap();
    let mut t = TrackingLocalizer::new(m, TrackParams::default());
    let rp = RunParams { prior: canopus::sim::run::PriorMode::None, ..Default::default() };
    let rs = run(&w, &paths[..1], &mut t, &rp);
    let first = rs.iter().position(|r| r.status == Status::Fix).expect("some global fix starts the track");
    assert!(rs[first..].iter().all(|r| r.status == Status::Fix));
    assert_eq!(wrong(&rs, 6.0), 0, "{:?}", rs.iter().map(|r| r.error_m()).collect::<Vec<_>>());
}
