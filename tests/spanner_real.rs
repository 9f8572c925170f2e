//! The real cross-sensor case: stems of the spanner mobile LiDAR scan (UTM 12N), put into a
//! robot frame, localized against the crowns of the drone orthophoto of the same plot.
//! The two sources disagree by about 0.6 m (SOURCES.md), which bounds the attainable error.

mod common;

use canopus::io::cloud::read_cloud;
use canopus::io::geotiff::read_raster;
use canopus::matching::{Localizer, MatchParams, Mode, Prior, Status};
use canopus::{Stem, StemMap};

/// True robot pose used to move the stems into the robot frame.
const HEADING_DEG: f64 = 30.0;

#[test]
fn mls_stems_localize_against_drone_ortho_crowns() {
    let Some(ortho) = common::data_file("spanner/UAS_Clip_RGB.tif") else { return };
    let Some(mls) = common::data_file("spanner/MLS_Clip.laz") else { return };
    let map = canopus::overhead::run(&read_raster(&ortho).unwrap(), &Default::default()).unwrap().constellation;
    let stems = canopus::lidar::run(&read_cloud(&mls).unwrap(), &Default::default()).unwrap().stems;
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
    let loc = Localizer::new(&map, &MatchParams::default());
    let prior = Prior::new(e0 + 4.0, n0 - 3.0, Some(25.0));
    for mode in [Mode::Consensus, Mode::Thesis] {
        let fix = loc.localize_with(&robot, Some(&prior), mode);
        let err = (fix.easting - e0).hypot(fix.northing - n0);
        eprintln!(
            "spanner {mode:?}: {:?} error {err:.2} m heading {:.1} matched {}",
            fix.status, fix.heading_deg, fix.matched
        );
        assert_eq!(fix.status, Status::Fix, "{mode:?}");
        assert!(err < 1.5, "{mode:?}: error {err:.2} m");
        assert!((fix.heading_deg - HEADING_DEG).abs() < 3.0, "{mode:?}: heading {}", fix.heading_deg);
    }
}
