//! Real-data checks of the stem pipeline and the ground filters (../shared/data).

mod common;

use canopus::io::cloud::read_cloud;
use canopus::lidar::circle::{fit_circle_robust, RobustFit};
use canopus::lidar::dtm::{build_dtm, dtm_rmse};
use canopus::lidar::grid::lowest_points;
use canopus::lidar::ground::{cohen_kappa, ground_stages, label_points, GroundMethod, GroundParams};
use canopus::lidar::svm::SvmModel;
use canopus::lidar::{run, StemParams, StemStages};

/// Kappa of the CSF peer (the Python baseline) on Topography.laz, as its scorer reports it.
const CSF_PEER_KAPPA: f64 = 0.347;

fn stems_of(rel: &str) -> Option<StemStages> {
    let path = common::data_file(rel)?;
    let cloud = read_cloud(&path).unwrap();
    Some(run(&cloud, &StemParams::default()).unwrap())
}

/// Angular coverage (degrees, 10-degree bins) of the slice points within `band` of the circle,
/// and the number of slice points within half the radius of the centre.
fn ring_coverage(st: &StemStages, origin: [f64; 3], s: &canopus::Stem, band: f64) -> (f64, usize) {
    let (cx, cy) = (s.x - origin[0], s.y - origin[1]);
    let mut bins = [false; 36];
    let mut inside = 0;
    for p in &st.slice.points {
        let (dx, dy) = (p.x as f64 - cx, p.y as f64 - cy);
        let d = dx.hypot(dy);
        inside += usize::from(d < 0.5 * s.radius_m);
        if (d - s.radius_m).abs() <= band {
            let a = dy.atan2(dx).to_degrees() + 180.0;
            bins[((a / 10.0) as usize).min(35)] = true;
        }
    }
    (bins.iter().filter(|&&b| b).count() as f64 * 10.0, inside)
}

#[test]
fn dbh_ring_is_fitted() {
    let Some(path) = common::data_file("lidR/dbh.laz") else {
        return;
    };
    let c = read_cloud(&path).unwrap();
    let pts: Vec<[f64; 2]> = c.xyz.iter().map(|p| [p[0] as f64, p[1] as f64]).collect();
    let (fit, inl) = fit_circle_robust(&pts, &RobustFit::default()).unwrap();
    eprintln!("dbh.laz: {} points, radius {:.4} m, rmse {:.4} m, {} inliers", pts.len(), fit.r, fit.rmse, inl.len());
    assert!(fit.r > 0.1 && fit.r < 0.6, "radius {}", fit.r);
    assert!(fit.rmse < 0.01, "rmse {}", fit.rmse);
    assert!(inl.len() as f64 > 0.6 * pts.len() as f64);
}

#[test]
fn pine_plot_has_at_least_12_stems_centred_in_their_rings() {
    let Some(path) = common::data_file("TreeLS/pine_plot.laz") else {
        return;
    };
    let cloud = read_cloud(&path).unwrap();
    let st = run(&cloud, &StemParams::default()).unwrap();
    let n = st.stems.stems.len();
    eprintln!("pine_plot: {n} stems");
    assert!(n >= 12, "{n} stems");
    for s in &st.stems.stems {
        let (cov, inside) = ring_coverage(&st, cloud.origin, s, 0.02);
        assert!(cov >= 120.0, "stem {s:?}: ring covers {cov} deg");
        assert!(
            inside as f64 <= (0.05 * s.n_points as f64).max(2.0),
            "stem {s:?}: {inside} points inside half the radius"
        );
        assert!(s.radius_m > 0.04 && s.radius_m < 0.2, "{s:?}");
    }
}

#[test]
fn tls_clip_has_about_10_stems() {
    let Some(st) = stems_of("spanner/TLS_Clip.laz") else {
        return;
    };
    let n = st.stems.stems.len();
    eprintln!(
        "TLS_Clip: {n} stems: {:?}",
        st.stems.stems.iter().map(|s| (s.radius_m * 200.0).round() / 100.0).collect::<Vec<_>>()
    );
    assert!((8..=12).contains(&n), "{n} stems");
    assert!(st.stems.stems.iter().all(|s| s.radius_m > 0.08 && s.radius_m < 0.45));
}

#[test]
fn mls_clip_stems_are_counted_and_cross_checked() {
    let Some(path) = common::data_file("spanner/MLS_Clip.laz") else {
        return;
    };
    let cloud = read_cloud(&path).unwrap();
    let at = |h: f64| {
        let mut p = StemParams::default();
        p.slice.breast_height_m = h;
        run(&cloud, &p).unwrap().stems.stems
    };
    let (s2, s13) = (at(2.0), at(1.3));
    // a stem is confirmed when the 1.3 m slice has a stem within 0.3 m of it
    let confirmed = s2.iter().filter(|a| s13.iter().any(|b| (a.x - b.x).hypot(a.y - b.y) < 0.3)).count();
    eprintln!(
        "MLS_Clip: {} stems at 2.0 m, {} at 1.3 m, {confirmed} of the 2.0 m stems confirmed at 1.3 m",
        s2.len(),
        s13.len()
    );
    assert!(s2.len() <= 30, "{} stems", s2.len());
    assert!(confirmed >= 8, "{confirmed} confirmed");
    assert!(s2.iter().all(|s| s.radius_m > 0.08 && s.radius_m < 0.4));
}

fn topography_scores(method: GroundMethod) -> Option<(f64, f64)> {
    let path = common::data_file("lidR/Topography.laz")?;
    let cloud = read_cloud(&path).unwrap();
    let p = GroundParams { method, ..Default::default() };
    let st = ground_stages(&cloud, &p, &SvmModel::builtin(), None).unwrap();
    let labels = label_points(&cloud, st.dtm.as_ref(), &p);
    let reference: Vec<bool> = cloud.classification.iter().map(|&k| k == 2).collect();
    let ref_xyz: Vec<[f32; 3]> = cloud.xyz.iter().zip(&reference).filter(|(_, &r)| r).map(|(p, _)| *p).collect();
    let rg = lowest_points(&ref_xyz, p.cell_m).unwrap();
    let mask: Vec<bool> = (0..rg.len()).map(|i| rg.occupied(i)).collect();
    let ref_dtm = build_dtm(&rg, &ref_xyz, &mask).unwrap();
    let rmse = dtm_rmse(st.dtm.as_ref().unwrap(), &ref_dtm, &ref_xyz);
    Some((cohen_kappa(&labels, &reference), rmse))
}

#[test]
fn topography_ground_beats_the_csf_peer() {
    for method in [GroundMethod::Pmf, GroundMethod::Svm] {
        let Some((kappa, rmse)) = topography_scores(method) else {
            return;
        };
        eprintln!("Topography {method:?}: kappa {kappa:.4}, DTM RMSE {rmse:.3} m");
        assert!(kappa > CSF_PEER_KAPPA, "{method:?} kappa {kappa}");
        assert!(rmse < 0.3, "{method:?} DTM RMSE {rmse}");
    }
}

#[test]
fn geokey_crs_is_read_and_truncated_real_laz_is_an_error() {
    let Some(path) = common::data_file("lidR/MixedConifer.laz") else {
        return;
    };
    let c = read_cloud(&path).unwrap();
    assert_eq!(c.len(), 37_657);
    assert_eq!(c.crs.map(|k| k.epsg()), Some(26912));
    let Some(pine) = common::data_file("TreeLS/pine_plot.laz") else {
        return;
    };
    let bytes = std::fs::read(&pine).unwrap();
    let dir = tempfile::tempdir().unwrap();
    let cut = dir.path().join("half_pine.laz");
    std::fs::write(&cut, &bytes[..bytes.len() / 2]).unwrap();
    let msg = read_cloud(&cut).unwrap_err().to_string();
    assert!(msg.contains("half_pine.laz"), "{msg}");
    eprintln!("truncated LAZ: {msg}");
}
