//! Ground classification: which grid cells are ground, and which points lie on the ground.
//!
//! 1. Grid of lowest points ([`super::grid`]), `cell_m` metres (0.5 m, thesis).
//! 2. Ground cells by the chosen [`GroundMethod`]: the progressive morphological filter (default,
//!    no training) or the thesis's linear SVM over the eight features.
//! 3. DTM by Delaunay triangulation of the ground cells ([`super::dtm`]).
//! 4. A point is ground when it is a last return (if `last_returns_only`) and lies within
//!    `[-below_m, above_m]` of the DTM.

use serde::{Deserialize, Serialize};

use super::dtm::{build_dtm, Dtm};
use super::features::{cell_features, CellFeatures, FeatureParams};
use super::grid::{lowest_points_within, Grid};
use super::pmf::{pmf_ground, PmfParams};
use super::svm::SvmModel;
use crate::error::Result;
use crate::io::cloud::Cloud;

/// Which ground filter to use.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "lowercase")]
pub enum GroundMethod {
    /// Progressive morphological filter (default, no training).
    #[default]
    Pmf,
    /// The thesis's linear SVM over the eight cell features.
    Svm,
}

/// Parameters of the ground stage.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct GroundParams {
    /// Filter (default `pmf`).
    pub method: GroundMethod,
    /// Grid cell, metres (default 0.5, thesis).
    pub cell_m: f64,
    /// Progressive morphological filter settings.
    pub pmf: PmfParams,
    /// Feature settings (SVM method).
    pub features: FeatureParams,
    /// Only last returns can be ground points (default true; single-return scans are unaffected).
    pub last_returns_only: bool,
    /// A point up to this far above the DTM is ground, metres (default 0.15).
    pub above_m: f64,
    /// A point up to this far below the DTM is ground, metres (default 0.5).
    pub below_m: f64,
}

impl Default for GroundParams {
    fn default() -> Self {
        GroundParams {
            method: GroundMethod::Pmf,
            cell_m: 0.5,
            pmf: PmfParams::default(),
            features: FeatureParams::default(),
            last_returns_only: true,
            above_m: 0.15,
            below_m: 0.5,
        }
    }
}

/// Ground stage intermediates.
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
pub struct GroundStages {
    /// Lowest point per cell.
    pub grid: Grid,
    /// The eight features (SVM method only).
    pub features: Option<CellFeatures>,
    /// Ground flag per grid cell.
    pub cell_ground: Vec<bool>,
    /// The terrain; `None` when no cell is ground.
    pub dtm: Option<Dtm>,
}

/// Grid, ground cells and DTM of a cloud (`sensor` origin-relative, for the ray feature).
pub fn ground_stages(
    cloud: &Cloud,
    p: &GroundParams,
    model: &SvmModel,
    sensor: Option<[f64; 3]>,
) -> Result<GroundStages> {
    let grid = lowest_points_within(&cloud.xyz, p.cell_m, cloud.xy_bounds)?;
    let (features, cell_ground) = match p.method {
        GroundMethod::Pmf => (None, pmf_ground(&grid, &p.pmf)),
        GroundMethod::Svm => {
            let f = cell_features(&grid, &cloud.xyz, sensor, &p.features);
            let mut g = vec![false; grid.len()];
            for (&c, ok) in f.cells.iter().zip(model.predict(&f)) {
                g[c as usize] = ok;
            }
            (Some(f), g)
        }
    };
    let dtm = build_dtm(&grid, &cloud.xyz, &cell_ground);
    Ok(GroundStages { grid, features, cell_ground, dtm })
}

/// Ground flag per point: last return (if asked) and within the band around the DTM.
pub fn label_points(cloud: &Cloud, dtm: Option<&Dtm>, p: &GroundParams) -> Vec<bool> {
    let Some(dtm) = dtm else {
        return vec![false; cloud.len()];
    };
    let (above, below) = (p.above_m as f32, p.below_m as f32);
    (0..cloud.len())
        .map(|i| {
            let q = cloud.xyz[i];
            let last = !p.last_returns_only || cloud.return_number[i] >= cloud.number_of_returns[i];
            let d = q[2] - dtm.height(q[0], q[1]);
            last && d <= above && d >= -below
        })
        .collect()
}

/// Cohen's kappa of predicted against reference flags.
pub fn cohen_kappa(pred: &[bool], reference: &[bool]) -> f64 {
    let n = pred.len().min(reference.len()) as f64;
    let (mut tp, mut tn, mut fp, mut fneg) = (0.0, 0.0, 0.0, 0.0);
    for (&a, &b) in pred.iter().zip(reference) {
        match (a, b) {
            (true, true) => tp += 1.0,
            (false, false) => tn += 1.0,
            (true, false) => fp += 1.0,
            (false, true) => fneg += 1.0,
        }
    }
    let po = (tp + tn) / n;
    let pe = ((tp + fp) * (tp + fneg) + (tn + fneg) * (tn + fp)) / (n * n);
    if pe >= 1.0 {
        0.0
    } else {
        (po - pe) / (1.0 - pe)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn kappa_of_perfect_and_random() {
        let r = [true, false, true, false];
        assert!((cohen_kappa(&r, &r) - 1.0).abs() < 1e-12);
        assert!(cohen_kappa(&[true, true, false, false], &[true, false, true, false]).abs() < 1e-12);
    }

    #[test]
    fn flat_ground_with_a_tree_is_labelled() {
        let mut pts = Vec::new();
        for i in 0..20 {
            for j in 0..20 {
                pts.push([i as f64 * 0.5 + 0.1, j as f64 * 0.5 + 0.1, 0.0]);
            }
        }
        for k in 0..50 {
            pts.push([5.1, 5.1, 0.2 + k as f64 * 0.2]);
        }
        let cloud = Cloud::from_world(&pts);
        for method in [GroundMethod::Pmf, GroundMethod::Svm] {
            let p = GroundParams { method, ..Default::default() };
            let s = ground_stages(&cloud, &p, &SvmModel::builtin(), None).unwrap();
            let lab = label_points(&cloud, s.dtm.as_ref(), &p);
            assert!(lab[..400].iter().filter(|&&g| g).count() >= 390, "{method:?}");
            assert!(lab[401..].iter().all(|&g| !g), "{method:?}");
        }
    }
}
