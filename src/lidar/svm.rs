//! The thesis's ground classifier: a linear SVM (C = 100) over the eight cell features.
//!
//! 1. Features are standardised (mean, standard deviation of the training cells).
//! 2. Training minimises the soft-margin hinge-loss objective `1/2 |w|^2 + C sum max(0, 1 - y w.x)`
//!    (bias as an extra constant feature; C scaled per class by n / (2 n_class) so the rare
//!    ground class is not ignored). Default solver: dual coordinate descent (Hsieh et al.
//!    2008, the LIBLINEAR method) on every labelled cell. `SvmSolver::Linfa` uses linfa-svm's
//!    SMO on at most `max_samples` cells instead; on Topography.laz it returned near-zero
//!    weights (predicting no ground) and its shrinking option panicked, hence the default.
//! 3. The hyperplane is read back as explicit weights, so prediction is a dot product per cell
//!    and the model file is a few numbers (JSON).
//! 4. A model trained on lidR's Topography.laz ships in `assets/ground_svm.json`
//!    ([`SvmModel::builtin`]).

use linfa::prelude::*;
use ndarray::{Array1, Array2};
use rand::seq::SliceRandom;
use rand::SeedableRng;
use serde::{Deserialize, Serialize};

use super::features::{CellFeatures, FEATURE_NAMES, N_FEATURES};
use crate::error::{Error, Result};

/// The shipped default model (trained with `canopus train-ground` on lidR Topography.laz).
const BUILTIN_MODEL: &str = include_str!("../../assets/ground_svm.json");
/// SMO stopping tolerance (libsvm's default; linfa's 1e-7 runs to its 10 M iteration cap).
const SMO_EPS: f64 = 1e-3;
/// Smallest standard deviation used when scaling (constant features).
const MIN_SCALE: f64 = 1e-9;

/// Passes over the data of the dual coordinate descent.
const DCD_MAX_EPOCHS: usize = 2000;
/// Stop when the projected-gradient spread falls below this (LIBLINEAR's default 0.1).
const DCD_EPS: f64 = 0.1;

/// Which optimiser trains the SVM.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "lowercase")]
pub enum SvmSolver {
    /// Dual coordinate descent on all cells (default).
    #[default]
    Dcd,
    /// linfa-svm SMO on a sample of `max_samples` cells.
    Linfa,
}

/// Training parameters.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct SvmTrainParams {
    /// Soft-margin constant (default 100, thesis).
    pub c: f64,
    /// Optimiser (default `dcd`).
    pub solver: SvmSolver,
    /// Most cells used by the linfa solver (default 3000; SMO is quadratic).
    pub max_samples: usize,
    /// Seed of the sample draw and the coordinate order (default 1).
    pub seed: u64,
}

impl Default for SvmTrainParams {
    fn default() -> Self {
        SvmTrainParams { c: 100.0, solver: SvmSolver::Dcd, max_samples: 3000, seed: 1 }
    }
}

/// Dual coordinate descent for the L1-loss linear SVM; rows of `x` carry a trailing 1 (bias).
/// Returns the weights (bias last). Also the canopy classifier's trainer
/// (`overhead::pixel_model`).
pub fn train_dcd<const D: usize>(x: &[[f64; D]], y: &[bool], c: f64, seed: u64) -> [f64; D] {
    let n = x.len();
    // balanced class weights: each class carries half of the total penalty
    let n_pos = y.iter().filter(|&&v| v).count().max(1) as f64;
    let n_neg = (n as f64 - n_pos).max(1.0);
    let (c_pos, c_neg) = (c * n as f64 / (2.0 * n_pos), c * n as f64 / (2.0 * n_neg));
    let mut w = [0.0; D];
    let mut alpha = vec![0.0; n];
    let q: Vec<f64> = x.iter().map(|r| r.iter().map(|v| v * v).sum()).collect();
    let mut order: Vec<usize> = (0..n).collect();
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(seed);
    for _ in 0..DCD_MAX_EPOCHS {
        order.shuffle(&mut rng);
        let (mut pg_max, mut pg_min) = (f64::NEG_INFINITY, f64::INFINITY);
        for &i in &order {
            let (yi, c) = if y[i] { (1.0, c_pos) } else { (-1.0, c_neg) };
            let g = yi * x[i].iter().zip(&w).map(|(a, b)| a * b).sum::<f64>() - 1.0;
            let pg = if alpha[i] <= 0.0 {
                g.min(0.0)
            } else if alpha[i] >= c {
                g.max(0.0)
            } else {
                g
            };
            pg_max = pg_max.max(pg);
            pg_min = pg_min.min(pg);
            if pg.abs() > 1e-12 && q[i] > 0.0 {
                let new = (alpha[i] - g / q[i]).clamp(0.0, c);
                let d = (new - alpha[i]) * yi;
                alpha[i] = new;
                w.iter_mut().zip(&x[i]).for_each(|(wk, xk)| *wk += d * xk);
            }
        }
        if pg_max - pg_min < DCD_EPS {
            break;
        }
    }
    w
}

/// A trained linear ground classifier.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SvmModel {
    /// Feature names, in order (checked on load).
    pub features: Vec<String>,
    /// Feature means of the training cells.
    pub mean: [f64; N_FEATURES],
    /// Feature standard deviations of the training cells.
    pub scale: [f64; N_FEATURES],
    /// Hyperplane weights on the standardised features.
    pub weights: [f64; N_FEATURES],
    /// Hyperplane offset: ground when `w . x + bias > 0`.
    pub bias: f64,
    /// Grid cell size the model was trained with, metres.
    pub cell_m: f64,
    /// The C used.
    pub c: f64,
    /// Cells used for training.
    pub n_train: usize,
    /// Accuracy on all labelled cells of the training cloud.
    pub train_accuracy: f64,
    /// Where the training labels came from.
    pub trained_on: String,
}

impl SvmModel {
    /// The model shipped in `assets/ground_svm.json`.
    pub fn builtin() -> SvmModel {
        serde_json::from_str(BUILTIN_MODEL).expect("assets/ground_svm.json is valid")
    }

    /// Parses and checks a model from JSON text (`origin` names the file in errors).
    pub fn from_json(text: &str, origin: &std::path::Path) -> Result<SvmModel> {
        let m: SvmModel = serde_json::from_str(text).map_err(|e| Error::format(origin, format!("SVM model: {e}")))?;
        if m.features.iter().map(String::as_str).ne(FEATURE_NAMES) {
            return Err(Error::format(
                origin,
                format!("SVM model features {:?} differ from {:?}", m.features, FEATURE_NAMES),
            ));
        }
        Ok(m)
    }

    /// Decision value of one feature vector (> 0 means ground).
    pub fn decision(&self, f: &[f32; N_FEATURES]) -> f64 {
        (0..N_FEATURES).map(|k| self.weights[k] * (f[k] as f64 - self.mean[k]) / self.scale[k]).sum::<f64>() + self.bias
    }

    /// Ground flag per feature row.
    pub fn predict(&self, f: &CellFeatures) -> Vec<bool> {
        f.values.iter().map(|v| self.decision(v) > 0.0).collect()
    }
}

/// Mean and standard deviation (at least `MIN_SCALE`) of each feature.
pub fn standardisation<const D: usize>(values: &[[f32; D]]) -> ([f64; D], [f64; D]) {
    let n = values.len().max(1) as f64;
    let mut mean = [0.0; D];
    let mut scale = [0.0; D];
    for v in values {
        for k in 0..D {
            mean[k] += v[k] as f64 / n;
        }
    }
    for v in values {
        for k in 0..D {
            scale[k] += (v[k] as f64 - mean[k]).powi(2) / n;
        }
    }
    scale.iter_mut().for_each(|s| *s = s.sqrt().max(MIN_SCALE));
    (mean, scale)
}

/// Trains a model on labelled cells (`labels[i]` = cell `i` is ground).
pub fn train(f: &CellFeatures, labels: &[bool], cell_m: f64, trained_on: &str, p: &SvmTrainParams) -> Result<SvmModel> {
    let n_pos = labels.iter().filter(|&&l| l).count();
    if n_pos == 0 || n_pos == labels.len() {
        return Err(Error::Invalid(format!(
            "{trained_on}: training needs ground and non-ground cells ({n_pos} ground of {})",
            labels.len()
        )));
    }
    let (mean, scale) = standardisation(&f.values);
    let (weights, bias, n_train) = match p.solver {
        SvmSolver::Dcd => {
            let x: Vec<[f64; N_FEATURES + 1]> = f
                .values
                .iter()
                .map(|v| {
                    let mut r = [1.0; N_FEATURES + 1];
                    for k in 0..N_FEATURES {
                        r[k] = (v[k] as f64 - mean[k]) / scale[k];
                    }
                    r
                })
                .collect();
            let w = train_dcd(&x, labels, p.c, p.seed);
            let mut weights = [0.0; N_FEATURES];
            weights.copy_from_slice(&w[..N_FEATURES]);
            (weights, w[N_FEATURES], x.len())
        }
        SvmSolver::Linfa => train_linfa(f, labels, &mean, &scale, trained_on, p)?,
    };
    let mut m = SvmModel {
        features: FEATURE_NAMES.iter().map(|s| s.to_string()).collect(),
        mean,
        scale,
        weights,
        bias,
        cell_m,
        c: p.c,
        n_train,
        train_accuracy: 0.0,
        trained_on: trained_on.to_string(),
    };
    let pred = m.predict(f);
    m.train_accuracy = pred.iter().zip(labels).filter(|(a, b)| a == b).count() as f64 / labels.len() as f64;
    Ok(m)
}

/// linfa-svm SMO (linear kernel) on a seeded sample; returns (weights, bias, samples).
fn train_linfa(
    f: &CellFeatures,
    labels: &[bool],
    mean: &[f64; N_FEATURES],
    scale: &[f64; N_FEATURES],
    trained_on: &str,
    p: &SvmTrainParams,
) -> Result<([f64; N_FEATURES], f64, usize)> {
    let mut idx: Vec<usize> = (0..labels.len()).collect();
    idx.shuffle(&mut rand_chacha::ChaCha8Rng::seed_from_u64(p.seed));
    idx.truncate(p.max_samples.max(2));
    let mut x = Array2::<f64>::zeros((idx.len(), N_FEATURES));
    for (r, &i) in idx.iter().enumerate() {
        for k in 0..N_FEATURES {
            x[(r, k)] = (f.values[i][k] as f64 - mean[k]) / scale[k];
        }
    }
    let y: Array1<bool> = idx.iter().map(|&i| labels[i]).collect();
    let ds = linfa::Dataset::new(x, y);
    let svm = linfa_svm::Svm::<f64, bool>::params()
        .pos_neg_weights(p.c, p.c)
        .eps(SMO_EPS)
        .linear_kernel()
        .fit(&ds)
        .map_err(|e| Error::Invalid(format!("{trained_on}: SVM training failed: {e}")))?;
    let mut weights = [0.0; N_FEATURES];
    for (k, w) in weights.iter_mut().enumerate() {
        let mut e = Array1::<f64>::zeros(N_FEATURES);
        e[k] = 1.0;
        *w = svm.weighted_sum(&e);
    }
    Ok((weights, -svm.rho, idx.len()))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn separable_features_are_learned() {
        let mut f = CellFeatures::default();
        let mut labels = Vec::new();
        for i in 0..200 {
            let ground = i % 2 == 0;
            let h = if ground { 0.05 * (i % 7) as f32 } else { 1.0 + 0.1 * (i % 11) as f32 };
            f.cells.push(i);
            f.values.push([8.0, -h, h, -h, 1.0, 0.01, if ground { 0.0 } else { 5.0 }, 0.0]);
            labels.push(ground);
        }
        let m = train(&f, &labels, 0.5, "test", &SvmTrainParams::default()).unwrap();
        assert!(m.train_accuracy > 0.99, "{}", m.train_accuracy);
        let lp = SvmTrainParams { solver: SvmSolver::Linfa, ..Default::default() };
        let ml = train(&f, &labels, 0.5, "test", &lp).unwrap();
        assert!(ml.train_accuracy > 0.99, "linfa {}", ml.train_accuracy);
        let json = serde_json::to_string(&m).unwrap();
        let back = SvmModel::from_json(&json, std::path::Path::new("m.json")).unwrap();
        assert_eq!(back.predict(&f), m.predict(&f));
    }

    #[test]
    fn one_class_is_an_error_and_builtin_loads() {
        let f = CellFeatures { cells: vec![0, 1], values: vec![[0.0; N_FEATURES]; 2] };
        assert!(train(&f, &[true, true], 0.5, "x", &SvmTrainParams::default()).is_err());
        assert_eq!(SvmModel::builtin().features.len(), N_FEATURES);
        assert!(SvmModel::from_json("{}", std::path::Path::new("bad.json"))
            .unwrap_err()
            .to_string()
            .contains("bad.json"));
    }
}
