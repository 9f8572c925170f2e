//! The ray caster against literal scenes: one cylinder, flat ground.

use canopus::sim::noise::hash64;
use canopus::sim::path::RobotPath;
use canopus::sim::run::{scan_to_cloud, ScanSource};
use canopus::sim::scan::{ScanParams, ScanPattern, Scene, CLASS_GROUND, CLASS_STEM};
use canopus::sim::species::{Crown, CrownKind};
use canopus::sim::terrain::Terrain;
use canopus::sim::warp::GeorefError;
use canopus::sim::world::{Tree, World, WorldParams, WORLD_VERSION};
use canopus::Pose2;

/// A 100 m flat world with one vertical stem of radius `r` at `(x, y)`.
fn one_stem(x: f64, y: f64, r: f64) -> World {
    let crown = Crown { kind: CrownKind::Conifer, radius_m: 2.0, base_m: 12.0, top_m: 20.0, curvature: 1.5 };
    let tree = Tree {
        id: 0,
        species: 0,
        x,
        y,
        ground_m: 40.0,
        dbh_m: 2.0 * r,
        lean: [0.0, 0.0],
        crown_x: x,
        crown_y: y,
        crown,
        visible_from_above: true,
    };
    World {
        version: WORLD_VERSION,
        params: WorldParams { size_m: 100.0, ..Default::default() },
        terrain: Terrain::flat(40.0),
        georef_error: GeorefError::none(),
        trees: vec![tree],
        shrubs: Vec::new(),
        saplings: Vec::new(),
    }
}

#[test]
fn single_cylinder_is_hit_at_the_right_range_within_noise() {
    let (d, r, sigma) = (10.0, 0.2, 0.02);
    let w = one_stem(50.0 + d, 50.0, r);
    let scene = Scene::new(&w);
    let p = ScanParams { range_noise_m: sigma, ..Default::default() };
    // Robot at the centre facing east: the stem is straight ahead (robot +x).
    let s = scene.scan(Pose2::new(50.0, 50.0, 0.0), 1, &p);
    let stem: Vec<[f32; 3]> = s.xyz.iter().zip(&s.class).filter(|(_, &c)| c == CLASS_STEM).map(|(p, _)| *p).collect();
    assert!(stem.len() > 40, "only {} stem points", stem.len());
    let mut worst: f64 = 0.0;
    for q in &stem {
        let (x, y) = (q[0] as f64, q[1] as f64);
        // Every stem point lies on the cylinder surface (distance to the axis = r) within noise.
        let to_axis = (x - d).hypot(y);
        worst = worst.max((to_axis - r).abs());
        assert!(x > 0.0 && x < d, "stem point behind the axis: {q:?}");
    }
    assert!(worst < 5.0 * sigma, "worst radial error {worst}");
    // The beam straight ahead at 0 deg... nearest points are at range d - r.
    let nearest = stem.iter().map(|q| (q[0] as f64).hypot(q[1] as f64)).fold(f64::INFINITY, f64::min);
    assert!((nearest - (d - r)).abs() < 4.0 * sigma, "nearest stem range {nearest}");
    // Stem points span the beams that reach the stem: heights from ground to crown.
    let zmax = stem.iter().map(|q| q[2]).fold(f32::MIN, f32::max);
    assert!(zmax > 2.0, "zmax {zmax}");
    // Ground points lie at z = 0 within noise, and none are behind the stem (occlusion).
    for (q, &c) in s.xyz.iter().zip(&s.class) {
        if c == CLASS_GROUND {
            assert!((q[2] as f64).abs() < 5.0 * sigma + 0.01, "ground point {q:?}");
            let behind = (q[0] as f64) > d + r && (q[1] as f64).abs() < 0.5 * r;
            assert!(!behind || (q[2] as f64) > 1.0, "ground point seen through the stem: {q:?}");
        }
    }
}

#[test]
fn heading_rotates_the_robot_frame() {
    let w = one_stem(50.0, 60.0, 0.25);
    let scene = Scene::new(&w);
    let p = ScanParams { range_noise_m: 0.0, ..Default::default() };
    // Facing north, the stem 10 m north is straight ahead.
    let s = scene.scan(Pose2::new(50.0, 50.0, std::f64::consts::FRAC_PI_2), 1, &p);
    let stem: Vec<&[f32; 3]> = s.xyz.iter().zip(&s.class).filter(|(_, &c)| c == CLASS_STEM).map(|(p, _)| p).collect();
    let my = stem.iter().map(|q| q[1] as f64).sum::<f64>() / stem.len() as f64;
    let mx = stem.iter().map(|q| q[0] as f64).sum::<f64>() / stem.len() as f64;
    assert!(my.abs() < 0.05 && (mx - 9.8).abs() < 0.15, "{mx} {my}");
}

#[test]
fn patterns_have_their_beam_counts_and_are_deterministic() {
    let w = one_stem(60.0, 50.0, 0.2);
    let scene = Scene::new(&w);
    for (pat, beams) in [(ScanPattern::Vlp16, 16usize), (ScanPattern::Os1_64, 64), (ScanPattern::Panoramic, 501)] {
        assert_eq!(pat.elevations_deg().len(), beams);
        let p = ScanParams { pattern: pat, azimuth_step_deg: 2.0, ..Default::default() };
        let a = scene.scan(Pose2::new(50.0, 50.0, 0.3), 5, &p);
        let b = scene.scan(Pose2::new(50.0, 50.0, 0.3), 5, &p);
        assert_eq!(a, b);
        let rings = a.ring.iter().copied().max().unwrap() as usize + 1;
        assert!(rings <= beams && !a.xyz.is_empty(), "{pat:?}");
        assert!(a.xyz.iter().all(|q| q.iter().all(|v| v.is_finite())));
    }
}

#[test]
fn scan_source_gives_a_robot_frame_cloud() {
    let w = one_stem(60.0, 50.0, 0.2);
    let src = ScanSource::RayCast(Scene::new(&w));
    let pose = Pose2::from_deg(w.params.origin_easting + 50.0, w.params.origin_northing + 50.0, 0.0);
    let (cloud, z) = src.scan(Some(&w), &pose, hash64(0, 0, 0, 0), &ScanParams::default()).unwrap();
    assert_eq!(z, 1.0);
    assert_eq!(cloud.origin, [0.0; 3]);
    assert!(cloud.validate().is_ok() && cloud.len() > 1000);
    let _ = RobotPath { name: "x".into(), poses: vec![pose] };
    let _ = scan_to_cloud;
}
