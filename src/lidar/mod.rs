//! Ground LiDAR -> stem map M (thesis ch. 4).
//!
//! 1. Grid of lowest points, 0.5 m cells ([`grid`]).
//! 2. Ground cells: progressive morphological filter ([`pmf`], default) or the thesis's eight
//!    features ([`features`]) and linear SVM ([`svm`]); see [`ground`].
//! 3. DTM by Delaunay triangulation with linear interpolation ([`dtm`]).
//! 4. Breast-height slice (2 m, first window +-0.2 m, then +-0.3 m per 0.5 m column) and
//!    clustering into candidate stems ([`slice`](mod@slice)).
//! 5. Circle fit per candidate: Taubin, then Levenberg-Marquardt ([`circle`]).
//! 6. The four bad-fit rejections plus radius and point-count limits ([`reject`]).
//! 7. Optionally (`fit: cylinder`), a cylinder over a stack of slices per accepted circle:
//!    lean, and the axis at breast height ([`cylinder`]).
//! 8. Accepted circles (or cylinders) -> [`StemMap`] in the robot frame; every intermediate is kept in
//!    [`StemStages`], rejected candidates with their reason.

pub mod canopy;
pub mod circle;
pub mod cylinder;
pub mod dtm;
pub mod features;
pub mod grid;
pub mod ground;
pub(crate) mod lm;
pub mod pmf;
mod prefilter;
pub mod reject;
pub mod slice;
pub mod svm;

use serde::{Deserialize, Serialize};

use crate::error::{Error, Result};
use crate::io::cloud::Cloud;
use crate::map::{Stem, StemMap};
use cylinder::{CylinderParams, StemCylinder, StemFit};
use ground::{ground_stages, GroundParams, GroundStages};
use reject::{candidates, Candidate, RejectParams};
use slice::{slice_and_cluster, Slice, SliceParams};
use svm::SvmModel;

/// All parameters of the stem pipeline.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, Default)]
#[serde(default, deny_unknown_fields)]
pub struct StemParams {
    /// Sensor position in the cloud's frame, metres (default none: the far-side rule and the
    /// ray-tracing feature are then off).
    pub sensor: Option<[f64; 3]>,
    /// Ground filter, grid and DTM.
    pub ground: GroundParams,
    /// Breast-height slice and clustering.
    pub slice: SliceParams,
    /// Bad-fit rejections.
    pub reject: RejectParams,
    /// Stem model: `circle` (default) or `cylinder` (adds lean and the axis at breast height).
    pub fit: StemFit,
    /// Cylinder fit over a stack of slices (used with `fit: cylinder`).
    pub cylinder: CylinderParams,
}

/// How the run ended (an expected outcome, not an error).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default)]
pub enum StemStatus {
    /// Stems found.
    #[default]
    Ok,
    /// The cloud holds no point.
    EmptyCloud,
    /// No ground cell was found, so there is no DTM and no slice.
    NoGround,
    /// Ground found but no candidate survived.
    NoStems,
}

/// Every intermediate of [`run`].
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
pub struct StemStages {
    /// Grid, ground cells, features and DTM.
    pub ground: GroundStages,
    /// Breast-height slice points and their clusters.
    pub slice: Slice,
    /// Every fitted cluster, accepted (`reason == None`) or rejected.
    pub candidates: Vec<Candidate>,
    /// With `fit: cylinder`, one entry per accepted candidate (so per stem, same order): its
    /// slice stack and cylinder, or why there is none (the stem then keeps its circle).
    pub cylinders: Vec<StemCylinder>,
    /// The accepted stems, robot frame.
    pub stems: StemMap,
    /// Outcome.
    pub status: StemStatus,
}

/// Checks parameters a run cannot work with.
pub fn validate(p: &StemParams) -> Result<()> {
    let s = &p.slice;
    let pos = |v: f64, name: &str| {
        if v.is_finite() && v > 0.0 {
            Ok(())
        } else {
            Err(Error::param(None, format!("{name} must be > 0, got {v}")))
        }
    };
    pos(p.ground.cell_m, "ground.cell_m")?;
    pos(s.cluster_cell_m, "slice.cluster_cell_m")?;
    pos(s.breast_height_m, "slice.breast_height_m")?;
    pos(s.inner_half_window_m, "slice.inner_half_window_m")?;
    if s.outer_half_window_m < s.inner_half_window_m {
        return Err(Error::param(None, "slice.outer_half_window_m must be >= inner_half_window_m"));
    }
    if p.reject.max_radius_m < p.reject.min_radius_m {
        return Err(Error::param(None, "reject.max_radius_m must be >= min_radius_m"));
    }
    if p.fit == StemFit::Cylinder {
        cylinder::validate(&p.cylinder).map_err(|m| Error::param(None, m))?;
    }
    Ok(())
}

/// Stems of a cloud with the built-in SVM model (used only by `method: svm`).
pub fn run(cloud: &Cloud, p: &StemParams) -> Result<StemStages> {
    run_with_model(cloud, p, &SvmModel::builtin())
}

/// Stems of a cloud, the SVM ground method using `model`.
pub fn run_with_model(cloud: &Cloud, p: &StemParams, model: &SvmModel) -> Result<StemStages> {
    validate(p)?;
    let mut st = StemStages::default();
    if cloud.is_empty() {
        st.status = StemStatus::EmptyCloud;
        return Ok(st);
    }
    let o = cloud.origin;
    let sensor = p.sensor.map(|s| [s[0] - o[0], s[1] - o[1], s[2] - o[2]]);
    // grid minima -> ground cells -> DTM
    st.ground = ground_stages(cloud, &p.ground, model, sensor)?;
    let Some(dtm) = st.ground.dtm.as_ref() else {
        st.status = StemStatus::NoGround;
        return Ok(st);
    };
    // breast-height slice -> clusters
    st.slice = slice_and_cluster(&cloud.xyz, &st.ground.grid, dtm, &p.slice);
    // circle fits -> bad-fit rejections
    st.candidates = candidates(&st.slice, sensor.map(|s| [s[0], s[1]]), &p.reject);
    // optionally: slice stack -> cylinder per accepted circle
    if p.fit == StemFit::Cylinder {
        let bh = p.slice.breast_height_m;
        st.cylinders = cylinder::cylinders(&cloud.xyz, &st.ground.grid, dtm, &st.candidates, bh, &p.cylinder);
    }
    // accepted fits -> stem map (robot frame)
    st.stems = stem_map(&st.candidates, &st.cylinders, cloud, dtm, p.slice.breast_height_m);
    st.status = if st.stems.stems.is_empty() { StemStatus::NoStems } else { StemStatus::Ok };
    Ok(st)
}

/// The accepted candidates as stems in the cloud's frame; a stem with a cylinder takes the
/// axis at breast height and the cylinder's radius.
fn stem_map(cands: &[Candidate], cyls: &[StemCylinder], cloud: &Cloud, dtm: &dtm::Dtm, bh: f64) -> StemMap {
    let o = cloud.origin;
    let cyl_of = |i: usize| cyls.iter().find(|c| c.candidate == i && c.reason.is_none()).and_then(|c| c.cylinder);
    let stems = cands
        .iter()
        .enumerate()
        .filter(|(_, c)| c.reason.is_none())
        .filter_map(|(i, c)| c.circle.map(|f| (i, f)))
        .map(|(i, f)| match cyl_of(i) {
            Some(y) => {
                Stem { x: o[0] + y.x, y: o[1] + y.y, radius_m: y.r, rmse_m: y.rmse, n_points: y.n, z_m: o[2] + y.z }
            }
            None => Stem {
                x: o[0] + f.cx,
                y: o[1] + f.cy,
                radius_m: f.r,
                rmse_m: f.rmse,
                n_points: f.n,
                z_m: o[2] + dtm.height(f.cx as f32, f.cy as f32) as f64 + bh,
            },
        })
        .collect();
    StemMap { stems }
}

/// Lean and azimuth (degrees) of every stem of `st`, `None` where it has no cylinder.
pub fn stem_leans(st: &StemStages) -> Vec<Option<(f64, f64)>> {
    let accepted = st.candidates.iter().enumerate().filter(|(_, c)| c.reason.is_none() && c.circle.is_some());
    accepted
        .map(|(i, _)| {
            let c = st.cylinders.iter().find(|c| c.candidate == i && c.reason.is_none())?.cylinder?;
            Some((c.lean_deg, c.azimuth_deg))
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;
    use reject::RejectReason;

    /// Flat ground on 20 x 20 m and vertical stems (rings) of the given centre and radius.
    fn forest(stems: &[(f64, f64, f64)]) -> Cloud {
        let mut pts = Vec::new();
        for i in 0..80 {
            for j in 0..80 {
                pts.push([i as f64 * 0.25, j as f64 * 0.25, 0.01 * i as f64]);
            }
        }
        for &(cx, cy, r) in stems {
            for k in 0..40 {
                let z = 0.01 * cx / 0.25 + 0.5 + k as f64 * 0.1;
                let n = (r * 300.0).max(36.0) as usize;
                for a in 0..n {
                    let t = a as f64 * std::f64::consts::TAU / n as f64;
                    pts.push([cx + r * t.cos(), cy + r * t.sin(), z]);
                }
            }
        }
        Cloud::from_world(&pts)
    }

    #[test]
    fn synthetic_stems_are_found() {
        let truth = [(5.0, 5.0, 0.15), (12.0, 8.0, 0.3), (8.0, 15.0, 0.1)];
        let st = run(&forest(&truth), &StemParams::default()).unwrap();
        assert_eq!(st.status, StemStatus::Ok);
        assert_eq!(st.stems.stems.len(), 3, "{:?}", st.candidates);
        for (cx, cy, r) in truth {
            let s = st.stems.stems.iter().find(|s| (s.x - cx).hypot(s.y - cy) < 0.02).unwrap();
            assert!((s.radius_m - r).abs() < 0.01);
            assert!((s.z_m - (0.01 * cx / 0.25 + 2.0)).abs() < 0.1, "{s:?}");
        }
    }

    #[test]
    fn both_ground_methods_find_the_stems() {
        let truth = [(5.0, 5.0, 0.15), (12.0, 8.0, 0.3)];
        let mut p = StemParams::default();
        p.ground.method = ground::GroundMethod::Svm;
        let st = run(&forest(&truth), &p).unwrap();
        assert_eq!(st.stems.stems.len(), 2, "{:?}", st.candidates);
    }

    #[test]
    fn empty_cloud_single_cell_and_no_ground_never_panic() {
        let st = run(&Cloud::default(), &StemParams::default()).unwrap();
        assert_eq!(st.status, StemStatus::EmptyCloud);
        let one_cell = Cloud::from_world(&[[1.0, 1.0, 1.0]; 100]);
        let st = run(&one_cell, &StemParams::default()).unwrap();
        assert!(st.stems.stems.is_empty());
        // a cloud the SVM finds no ground in: a tall column of points only
        let col: Vec<[f64; 3]> = (0..500).map(|k| [0.1 * (k % 5) as f64, 0.0, 10.0 + k as f64]).collect();
        let mut p = StemParams::default();
        p.ground.method = ground::GroundMethod::Svm;
        let model = SvmModel { bias: -1e9, ..SvmModel::builtin() };
        let st = run_with_model(&Cloud::from_world(&col), &p, &model).unwrap();
        assert_eq!(st.status, StemStatus::NoGround);
        assert!(st.stems.stems.is_empty());
    }

    #[test]
    fn rejected_candidates_keep_their_reason() {
        let st = run(&forest(&[(5.0, 5.0, 0.9)]), &StemParams::default()).unwrap();
        assert!(st.stems.stems.is_empty());
        assert!(st.candidates.iter().any(|c| c.reason == Some(RejectReason::RadiusTooLarge)));
    }

    #[test]
    fn bad_params_are_errors() {
        let mut p = StemParams::default();
        p.slice.cluster_cell_m = 0.0;
        assert!(run(&forest(&[]), &p).is_err());
        let e = crate::params::from_json::<StemParams>(r#"{"slice": {"breast_heigth_m": 1.3}}"#).unwrap_err();
        assert!(e.contains("breast_heigth_m"));
    }
}
