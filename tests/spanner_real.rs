//! The real cross-sensor case: stems of the spanner mobile LiDAR scan (UTM 12N), put into a
//! robot frame, localized against the crowns of the drone orthophoto of the same plot, and
//! against the crowns of a canopy height model made from the airborne LiDAR (ALS_Clip).
//! The data's notes put the sources about 0.6 m apart, which bounds the attainable error.

mod common;

use canopus::io::cloud::read_cloud;
use canopus::io::geotiff::read_raster;
use canopus::lidar::canopy::{canopy_height_model, CanopyParams};
use canopus::map::Constellation;
use canopus::matching::{Localizer, MatchParams, Mode, Prior, Status};
use canopus::{Stem, StemMap};

/// True robot pose used to move the stems into the robot frame.
const HEADING_DEG: f64 = 30.0;

#[test]
fn mls_stems_localize_against_drone_ortho_crowns() {
    let Some(ortho) = common::data_file("spanner/UAS_Clip_RGB.tif") else { return };
    let Some(mls) = common::data_file("spanner/MLS_Clip.laz") else { return };
    let map = canopus::overhead::run(&read_raster(&ortho).unwrap(), &Default::default()).unwrap().constellation;
    localize_mls(&mls, &map, "ortho", 1.0);
}

#[test]
fn mls_stems_localize_against_crowns_of_an_als_canopy_height_model() {
    let Some(als) = common::data_file("spanner/ALS_Clip.laz") else { return };
    let Some(mls) = common::data_file("spanner/MLS_Clip.laz") else { return };
    let cloud = read_cloud(&als).unwrap();
    let chm = canopy_height_model(&cloud, &als, None, &CanopyParams::default()).unwrap();
    let heights: Vec<f32> = chm.bands[0].data.iter().copied().filter(|v| v.is_finite()).collect();
    let top = heights.iter().copied().fold(0.0f32, f32::max);
    eprintln!("ALS CHM: {} x {} cells, {} with returns, top {top:.1} m", chm.width(), chm.height(), heights.len());
    assert!(heights.len() * 10 >= chm.bands[0].data.len() * 9, "the 43 pts/m2 ALS fills most 0.5 m cells");
    assert!((20.0..45.0).contains(&top), "ponderosa pines, not {top} m");
    let p = canopus::overhead::CrownParams { source: canopus::overhead::Source::Chm, ..Default::default() };
    let map = canopus::overhead::run(&chm, &p).unwrap().constellation;
    // Treetops of the CHM sit 0.4-3 m from the MLS stems (median 1.3 m): with the default
    // 1.0 m gate only 7 stems are inliers and consensus honestly says no_fix; 1.5 m fits.
    localize_mls(&mls, &map, "ALS CHM", 1.5);
}

/// Stems of `mls` moved into a robot frame (origin at their centroid, heading `HEADING_DEG`),
/// localized against `map` from a prior 5 m off in both modes (consensus with a `gate_m`
/// gate); the errors are printed and must stay under 1.5 m.
fn localize_mls(mls: &std::path::Path, map: &Constellation, name: &str, gate_m: f64) {
    let stems = canopus::lidar::run(&read_cloud(mls).unwrap(), &Default::default()).unwrap().stems;
    assert!(stems.stems.len() >= 10 && map.trees.len() >= 10);
    let n = stems.stems.len() as f64;
    let (e0, n0) = (stems.stems.iter().map(|s| s.x).sum::<f64>() / n, stems.stems.iter().map(|s| s.y).sum::<f64>() / n);
    let (c, s) = (HEADING_DEG.to_radians().cos(), HEADING_DEG.to_radians().sin());
    let robot = StemMap {
        stems: stems
            .stems
            .iter()
            .map(|p| {
                let (dx, dy) = (p.x - e0, p.y - n0);
                Stem { x: c * dx + s * dy, y: -s * dx + c * dy, ..*p }
            })
            .collect(),
    };
    let mut params = MatchParams::default();
    params.consensus.gate_m = gate_m;
    let loc = Localizer::new(map, &params).unwrap();
    let prior = Prior::new(e0 + 4.0, n0 - 3.0, Some(25.0));
    for mode in [Mode::Consensus, Mode::Thesis] {
        let fix = loc.localize_with(&robot, Some(&prior), mode);
        let err = fix.pose().map_or(f64::NAN, |p| (p.e - e0).hypot(p.n - n0));
        eprintln!(
            "spanner {name} {mode:?}: {:?} ({}) error {err:.2} m heading {:.1} matched {} of {}, false alarm {:.1e}",
            fix.status,
            fix.reason,
            fix.heading_deg.unwrap_or(f64::NAN),
            fix.matched,
            fix.n_stems,
            fix.false_alarm.unwrap_or(f64::NAN)
        );
        assert_eq!(fix.status, Status::Fix, "{name} {mode:?}");
        assert!(err < 1.5, "{name} {mode:?}: error {err:.2} m");
        let heading = fix.heading_deg.unwrap_or(f64::NAN);
        assert!((heading - HEADING_DEG).abs() < 3.0, "{name} {mode:?}: heading {heading}");
    }
}
