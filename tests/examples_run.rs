//! The library examples run as a user would run them: `examples/quickstart.rs` (synthetic,
//! in memory) and `examples/map_and_fix.rs` (the README's program, on OSBS_029).

mod common;

#[path = "../examples/quickstart.rs"]
#[allow(dead_code)]
mod quickstart;

#[path = "../examples/map_and_fix.rs"]
#[allow(dead_code)]
mod map_and_fix;

use canopus::matching::geom::Pose2;
use canopus::{crowns, write_stems, CrownOptions, CrownParams, Overhead, Status, Stem, StemMap};

/// The quickstart's robot is fixed with its prior, and without one it is fixed right or
/// refused (never a wrong fix).
#[test]
fn quickstart_fixes_a_synthetic_robot_and_never_guesses() {
    let q = quickstart::quickstart().unwrap();
    let (p, l) = (&q.with_prior, &q.lost);
    eprintln!(
        "quickstart: {} trees, {} stems; prior {:?} {:.3} m; lost {:?} {}",
        q.trees, q.stems, p.status, q.with_prior_error_m, l.status, l.reason
    );
    assert!(q.trees >= 100, "{} map trees", q.trees);
    assert!(q.stems >= 15, "{} stems", q.stems);
    assert_eq!(p.status, Status::Fix, "{}", p.reason);
    assert!(q.with_prior_error_m < 0.5, "fix {:.2} m from the truth", q.with_prior_error_m);
    assert!(l.status != Status::Fix || q.lost_error_m < 0.5, "a wrong fix without a prior: {:.1} m", q.lost_error_m);
}

/// The README program on OSBS_029: the map's trees within 15 m of a robot in the tile's
/// middle, in the robot frame and each moved by up to 3 cm, are the stem CSV.
#[test]
fn map_and_fix_localizes_a_stem_csv_on_osbs_029() {
    let Some(tif) = common::data_file("DeepForest/OSBS_029.tif") else { return };
    let map = crowns(Overhead::File(&tif), &CrownParams::default(), &CrownOptions::default()).unwrap().constellation;
    let n = map.trees.len() as f64;
    let centre = map.trees.iter().fold([0.0; 2], |a, t| [a[0] + t.easting / n, a[1] + t.northing / n]);
    let truth = Pose2::new(centre[0] + 1.3, centre[1] - 0.7, 40f64.to_radians());
    let stems: Vec<Stem> = map
        .trees
        .iter()
        .filter(|t| (t.easting - truth.e).hypot(t.northing - truth.n) < 15.0)
        .enumerate()
        .map(|(i, t)| (i as f64, truth.inverse_apply([t.easting, t.northing])))
        .map(|(i, p)| Stem::at(p[0] + 0.03 * (i * 1.7).sin(), p[1] + 0.03 * (i * 2.3).cos()))
        .collect();
    let dir = tempfile::tempdir().unwrap();
    let csv = dir.path().join("stems.csv");
    write_stems(&csv, &StemMap { stems }).unwrap();
    let (trees, fix) = map_and_fix::map_and_fix(&tif, &csv).unwrap();
    eprintln!("OSBS_029: {trees} trees, {} stems: {:?} {:?} {}", fix.n_stems, fix.status, fix.mode, fix.reason);
    assert_eq!(trees, map.trees.len());
    assert_eq!(fix.status, Status::Fix, "{}", fix.reason);
    let error_m = fix.pose().map_or(f64::NAN, |p| p.distance(&truth));
    assert!(error_m < 0.05, "fix {error_m:.3} m from the truth");
}
