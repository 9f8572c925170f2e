//! Realism checks of the synthetic world (issue 4): what the real pipelines find in rendered
//! orthophotos and ray-cast scans matches the truth. Each test prints its figures.

use canopus::eval::crowns::score;
use canopus::lidar::StemParams;
use canopus::overhead::CrownParams;
use canopus::sim::noise::hash64;
use canopus::sim::path::{generate_paths, PathParams};
use canopus::sim::render::{render, RenderParams};
use canopus::sim::run::{ScanInput, ScanSource, StemDetector, TruthStems, TruthStemsParams};
use canopus::sim::scan::{ScanParams, ScanPattern, Scene};
use canopus::sim::world::{World, WorldParams};

fn world(size_m: f64, seed: u64) -> World {
    World::generate(&WorldParams { size_m, seed, ..Default::default() }).unwrap()
}

/// F1 at 1.5 m of the crowns found in the rendered orthophoto (through a GeoTIFF on disk)
/// against the visible trees where the image shows them.
fn crown_f1(w: &World, gsd_m: f64) -> canopus::eval::crowns::Score {
    let o = render(w, &RenderParams { gsd_m, ..Default::default() }).unwrap();
    let dir = tempfile::tempdir().unwrap();
    let tif = dir.path().join("ortho.tif");
    canopus::io::geotiff_write::write_rgb8(&tif, &o.ortho, &o.georef).unwrap();
    let raster = canopus::io::geotiff::read_raster(&tif).unwrap();
    let found = canopus::overhead::run(&raster, &CrownParams::default()).unwrap().constellation;
    let truth = w.truth_constellation(true, true).unwrap();
    let pts = |c: &canopus::Constellation| c.trees.iter().map(|t| (t.easting, t.northing)).collect::<Vec<_>>();
    score(&pts(&found), &pts(&truth), 1.5)
}

#[test]
fn crowns_in_rendered_orthophotos_match_the_visible_trees() {
    let w = world(100.0, 4);
    for gsd in [0.1, 0.33] {
        let s = crown_f1(&w, gsd);
        println!("GSD {gsd} m: crowns F1 {:.3} (P {:.3} R {:.3}, RMSE {:.2} m)", s.f1, s.precision, s.recall, s.rmse_m);
        assert!(s.precision >= 0.6 && s.recall >= 0.4, "GSD {gsd}: P {:.3} R {:.3}", s.precision, s.recall);
    }
}

/// (found, truth within range, matched within 0.5 m) over `poses` poses of a path.
fn stem_counts(w: &World, pattern: ScanPattern, poses: usize) -> (usize, usize, usize) {
    let path = &generate_paths(w, &PathParams { count: 1, poses, margin_m: 25.0, ..Default::default() }).unwrap()[0];
    let sp = ScanParams { pattern, ..Default::default() };
    let range = 15.0;
    let exact = TruthStemsParams {
        range_m: range,
        noise_m: 0.0,
        detect_rate: 1.0,
        sapling_min_radius_m: 0.0,
        ..Default::default()
    };
    let truth = TruthStems::new(w, exact);
    let src = ScanSource::RayCast(Scene::new(w));
    let (mut found, mut want, mut hit) = (0, 0, 0);
    for (k, pose) in path.poses.iter().enumerate().step_by(4) {
        let (cloud, z) = src.scan(Some(w), pose, hash64(7, k as u64, 0, 0), &sp).unwrap();
        let p = StemParams { sensor: Some([0.0, 0.0, z]), ..Default::default() };
        let stems = canopus::lidar::run(&cloud, &p).unwrap().stems;
        let input = ScanInput { cloud: None, sensor_z_m: z, pose_index: k, true_pose: *pose };
        let t: Vec<(f64, f64)> = truth.detect(&input).stems.iter().map(|s| (s.x, s.y)).collect();
        let f: Vec<(f64, f64)> = stems.stems.iter().filter(|s| s.x.hypot(s.y) <= range).map(|s| (s.x, s.y)).collect();
        let s = score(&f, &t, 0.5);
        (found, want, hit) = (found + f.len(), want + t.len(), hit + s.tp);
    }
    (found, want, hit)
}

#[test]
fn stems_in_ray_cast_scans_match_the_truth_stems_in_range() {
    let w = world(120.0, 6);
    for (pattern, min_recall) in [(ScanPattern::Os1_64, 0.1), (ScanPattern::Panoramic, 0.25)] {
        let (found, want, hit) = stem_counts(&w, pattern, 40);
        let (p, r) = (hit as f64 / found.max(1) as f64, hit as f64 / want.max(1) as f64);
        println!("{pattern:?}: {found} stems found, {want} truth stems within 15 m, precision {p:.3} recall {r:.3}");
        assert!(want > 50, "too few truth stems to measure: {want}");
        assert!(p >= 0.7 && r >= min_recall, "{pattern:?}: precision {p:.3} recall {r:.3}");
    }
}
