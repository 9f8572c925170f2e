//! The per-pose loop and its metrics, checked exactly with an oracle localizer.

use canopus::eval::metrics::{summarise, Status};
use canopus::sim::path::{generate_paths, PathParams};
use canopus::sim::run::{run_path, OdometryOnly, Oracle, PoseLocalizer, RunParams, TruthStems, TruthStemsParams};
use canopus::sim::world::{World, WorldParams};

fn setup() -> (World, Vec<canopus::sim::path::RobotPath>) {
    let w = World::generate(&WorldParams { size_m: 100.0, seed: 8, ..Default::default() }).unwrap();
    let paths = generate_paths(&w, &PathParams { count: 2, poses: 60, margin_m: 25.0, ..Default::default() }).unwrap();
    (w, paths)
}

#[test]
fn oracle_errors_are_reproduced_exactly_by_the_metrics() {
    let (w, paths) = setup();
    let det = TruthStems::new(&w, TruthStemsParams::default());
    let mut all = Vec::new();
    let mut expected = Vec::new();
    for (i, p) in paths.iter().enumerate() {
        let mut oracle = Oracle::new(0.7, 2.0, 0, 5);
        all.extend(run_path(Some(&w), None, p, i, &det, &mut oracle, &RunParams::default()).unwrap());
        expected.extend((0..p.poses.len()).map(|k| {
            let (de, dn, _) = oracle.noise(k);
            de.hypot(dn)
        }));
    }
    let s = summarise(&all, serde_json::json!({}));
    let mean = expected.iter().sum::<f64>() / expected.len() as f64;
    let rmse = (expected.iter().map(|e| e * e).sum::<f64>() / expected.len() as f64).sqrt();
    assert_eq!(s.all.poses, 120);
    assert_eq!(s.paths.len(), 2);
    assert!((s.all.mean_m - mean).abs() < 1e-9 && (s.all.rmse_m - rmse).abs() < 1e-9);
    // sigma 0.7 per axis: the RMS of the 2-D error is about 0.7 * sqrt(2).
    assert!((s.all.rmse_m - 0.99).abs() < 0.2, "{}", s.all.rmse_m);
    assert_eq!(s.all.histogram.counts.iter().sum::<usize>() + s.all.histogram.overflow, 120);
    assert!(all.iter().all(|r| r.n_stems > 0));
}

#[test]
fn too_few_stems_is_a_status_and_lowers_the_fix_rate() {
    let (w, paths) = setup();
    let det = TruthStems::new(&w, TruthStemsParams { range_m: 4.0, ..Default::default() });
    let mut oracle = Oracle::new(0.1, 0.0, 3, 1);
    let rs = run_path(Some(&w), None, &paths[0], 0, &det, &mut oracle, &RunParams::default()).unwrap();
    let few = rs.iter().filter(|r| r.status == Status::TooFew).count();
    assert!(few > 0, "expected some too_few poses with a 4 m range");
    for r in &rs {
        assert_eq!(r.status == Status::TooFew, r.n_stems < 3);
        assert_eq!(r.est.is_none(), r.status != Status::Fix);
    }
    let s = summarise(&rs, serde_json::json!({}));
    assert!((s.all.fix_rate - (60 - few) as f64 / 60.0).abs() < 1e-12);
}

#[test]
fn truth_stems_are_in_the_robot_frame_and_odometry_drifts() {
    let (w, paths) = setup();
    let p = TruthStemsParams {
        noise_m: 0.0,
        detect_rate: 1.0,
        occlusion: false,
        sapling_min_radius_m: 0.0,
        min_dbh_m: 0.0,
        ..Default::default()
    };
    let det = TruthStems::new(&w, p);
    let mut odo = OdometryOnly;
    assert_eq!(odo.name(), "odometry");
    let rs = run_path(Some(&w), None, &paths[0], 0, &det, &mut odo, &RunParams::default()).unwrap();
    assert_eq!(rs[0].error_m(), Some(0.0));
    assert!(rs.last().unwrap().error_m().unwrap() > 0.0);
    // Every truth stem within range is reported: count them directly at pose 0.
    let pose = paths[0].poses[0];
    let (x, y) = w.to_local(pose.e, pose.n);
    let n = w
        .trees
        .iter()
        .filter(|t| {
            let (sx, sy) = t.stem_at(1.3);
            (sx - x).hypot(sy - y) <= 15.0
        })
        .count();
    assert_eq!(rs[0].n_stems, n);
}
