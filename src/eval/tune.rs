//! Fitting the crown parameters to a user's labels (`canopus tune crowns`, the GUI's "Fit
//! parameters to my labels"): the thesis's designed experiment (its Table 4) closed over the
//! user's own truth.
//!
//! 1. [`split`] cuts the labels in two folds at the median of their longer extent. The search
//!    chooses on the first (train) and only reports the second (held out). Each fold is scored
//!    over its own area (its part of the labels' box, grown by the matching radius on the
//!    outer sides), so crowns outside the labelled area are not counted as false positives:
//!    label every crown inside the area you label.
//! 2. [`tune`] runs the pipeline at most `budget` times, in four steps:
//!    the start (the user's parameters, or the defaults); screening, where every index the
//!    raster has bands for, and the canopy classifier trained on the train fold's labels
//!    (`overhead::pixel_model`), are tried at a spread of thresholds with the other
//!    parameters at the start's; a Latin hypercube over the [`AXES`] with the two best
//!    screened first stages; and local refinement, coordinate steps of each axis from the
//!    best so far, the steps halved when no step improves. When the refinement converges
//!    with budget left, another hypercube and refinement follow.
//!
//!    Settings are ranked by train F1, then by train RMS distance, then by order.
//! 3. The best is kept only when its held-out F1 is at least the start's; otherwise the start
//!    is, and [`Tuned::kept_start`] says so. A written preset is never worse than the start
//!    on the held-out fold.
//!
//! A canopy height model is tuned the same way over [`CHM_AXES`]: its screening tries the
//! tree's position (treetop or region centroid) with and without smoothing, flat or growing
//! with height. Beside it the plain local-maximum filter (a fixed window, no smoothing, no
//! watershed, its radius chosen on the train fold) is scored on the same folds, so the run
//! says what the pipeline adds: [`Tuned::baseline`].

use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rayon::prelude::*;
use serde::{Deserialize, Serialize};

use crate::error::{Error, Result};
use crate::eval::crowns::{score, Score};
use crate::io::geotiff::Raster;
use crate::overhead::chm::{self, ChmParams};
use crate::overhead::classify::Position;
use crate::overhead::green::{self, Index};
use crate::overhead::pixel_model::{self, Disc, PixelModel};
use crate::overhead::{resample, resolve_source, run, CrownParams, GreenParams, Source};

/// Tuner settings.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct TuneParams {
    /// Largest number of pipeline runs (settings tried), the start included. Default 200.
    pub budget: usize,
    /// Matching radius of a detection to a label, metres. Default 1.5 m.
    pub max_dist_m: f64,
    /// Seed of the Latin hypercube and of the classifier's samples. Default 1.
    pub seed: u64,
    /// Also train the canopy classifier on the train fold and try it. Default true.
    pub classifier: bool,
}

impl Default for TuneParams {
    fn default() -> Self {
        TuneParams { budget: 200, max_dist_m: 1.5, seed: 1, classifier: true }
    }
}

/// Labels of one fold and the map box `[min_e, min_n, max_e, max_n]` they are scored over.
#[derive(Debug, Clone, PartialEq)]
pub struct Fold {
    /// Label positions (easting, northing).
    pub truth: Vec<(f64, f64)>,
    /// Their crown radii, metres (what the classifier samples canopy and ground by).
    pub radii: Vec<f64>,
    /// The fold's area; detections outside it are not scored.
    pub area: [f64; 4],
}

impl Fold {
    /// The score of `pred` (every detection of the image) on this fold.
    pub fn score(&self, pred: &[(f64, f64)], max_dist: f64) -> Score {
        let [x0, y0, x1, y1] = self.area;
        let inside: Vec<(f64, f64)> =
            pred.iter().copied().filter(|&(x, y)| x >= x0 && x < x1 && y >= y0 && y < y1).collect();
        score(&inside, &self.truth, max_dist)
    }

    /// The labels as discs.
    pub fn discs(&self) -> Vec<Disc> {
        self.truth.iter().zip(&self.radii).map(|(&(x, y), &r)| Disc { x, y, r }).collect()
    }
}

/// The train fold and the held-out fold.
#[derive(Debug, Clone, PartialEq)]
pub struct Folds {
    /// Chosen on.
    pub train: Fold,
    /// Reported only.
    pub test: Fold,
    /// Background discs the canopy classifier takes as ground; none in the held-out area.
    pub background: Vec<Disc>,
}

impl Folds {
    /// These folds with the background discs of `bg` that lie outside the held-out area.
    pub fn with_background(mut self, bg: &[Disc]) -> Folds {
        let [x0, y0, x1, y1] = self.test.area;
        self.background = bg.iter().copied().filter(|d| !(d.x >= x0 && d.x < x1 && d.y >= y0 && d.y < y1)).collect();
        self
    }
}

/// Fewest labels [`split`] accepts (two per fold).
pub const MIN_LABELS: usize = 4;

/// Splits `labels` at the median of their longer extent: the lower half trains, the upper
/// half is held out; each fold's area is its part of the labels' box grown by `margin` on
/// its outer sides.
pub fn split(labels: &[Disc], margin: f64) -> Result<Folds> {
    if labels.len() < MIN_LABELS {
        return Err(Error::param(
            None,
            format!("{} label(s): tuning needs at least {MIN_LABELS}, two for each fold", labels.len()),
        ));
    }
    let (lo, hi) = bounds(labels);
    let axis = usize::from(hi[1] - lo[1] > hi[0] - lo[0]);
    let coord = |d: &Disc| if axis == 0 { d.x } else { d.y };
    let mut along: Vec<f64> = labels.iter().map(coord).collect();
    along.sort_by(f64::total_cmp);
    let cut = 0.5 * (along[(along.len() - 1) / 2] + along[along.len() / 2]);
    let grown = [lo[0] - margin, lo[1] - margin, hi[0] + margin, hi[1] + margin];
    let fold = |upper: bool| {
        let mut area = grown;
        area[if upper { axis } else { axis + 2 }] = cut;
        let mine: Vec<&Disc> = labels.iter().filter(|d| (coord(d) >= cut) == upper).collect();
        Fold { truth: mine.iter().map(|d| (d.x, d.y)).collect(), radii: mine.iter().map(|d| d.r).collect(), area }
    };
    let (train, test) = (fold(false), fold(true));
    if train.truth.len() < 2 || test.truth.len() < 2 {
        return Err(Error::param(None, "the labels lie on one line across their longer extent: spread them out"));
    }
    Ok(Folds { train, test, background: Vec::new() })
}

fn bounds(pts: &[Disc]) -> ([f64; 2], [f64; 2]) {
    pts.iter().fold(([f64::MAX; 2], [f64::MIN; 2]), |(lo, hi), d| {
        ([lo[0].min(d.x), lo[1].min(d.y)], [hi[0].max(d.x), hi[1].max(d.y)])
    })
}

/// One tuned parameter of the RGB pipeline, its range and its place in [`CrownParams`].
pub struct Axis {
    /// Its dotted path in the params.
    pub name: &'static str,
    /// Its range for these params (the threshold's depends on the index).
    pub range: fn(&CrownParams) -> (f64, f64),
    /// Reads it.
    pub get: fn(&CrownParams) -> f64,
    /// Writes it.
    pub set: fn(&mut CrownParams, f64),
}

fn threshold_range(p: &CrownParams) -> (f64, f64) {
    let (a, b) = p.green.threshold_range();
    (f64::from(a), f64::from(b))
}

/// The tuned parameters of the pipeline `p` runs.
pub fn axes_of(r: &Raster, p: &CrownParams) -> &'static [Axis] {
    match resolve_source(r, p.source) {
        Source::Chm => &CHM_AXES,
        _ => &AXES,
    }
}

/// The CHM pipeline's tuned parameters (the position is chosen by screening).
pub const CHM_AXES: [Axis; 7] = [
    Axis {
        name: "chm.min_height_m",
        range: |_| (1.0, 8.0),
        get: |p| p.chm.min_height_m,
        set: |p, v| p.chm.min_height_m = v,
    },
    Axis {
        name: "chm.window_base_m",
        range: |_| (0.2, 2.5),
        get: |p| p.chm.window_base_m,
        set: |p, v| p.chm.window_base_m = v,
    },
    Axis {
        name: "chm.window_slope",
        range: |_| (0.0, 0.15),
        get: |p| p.chm.window_slope,
        set: |p, v| p.chm.window_slope = v,
    },
    Axis {
        name: "chm.smooth_sigma_m",
        range: |_| (0.0, 1.0),
        get: |p| p.chm.smooth_sigma_m,
        set: |p, v| p.chm.smooth_sigma_m = v,
    },
    Axis {
        name: "chm.smooth_slope",
        range: |_| (0.0, 0.05),
        get: |p| p.chm.smooth_slope,
        set: |p, v| p.chm.smooth_slope = v,
    },
    Axis {
        name: "classify.min_diameter_m",
        range: |_| (0.0, 3.0),
        get: |p| p.classify.min_diameter_m,
        set: |p, v| p.classify.min_diameter_m = v,
    },
    Axis {
        name: "classify.max_eccentricity",
        range: |_| (0.7, 1.0),
        get: |p| p.classify.max_eccentricity,
        set: |p, v| p.classify.max_eccentricity = v,
    },
];

/// The RGB pipeline's tuned parameters (the index itself is chosen by screening).
pub const AXES: [Axis; 9] = [
    Axis {
        name: "green.threshold",
        range: threshold_range,
        get: |p| f64::from(p.green.threshold),
        set: |p, v| p.green.threshold = v as f32,
    },
    Axis { name: "blur.sigma_m", range: |_| (0.0, 1.5), get: |p| p.blur.sigma_m, set: |p, v| p.blur.sigma_m = v },
    Axis {
        name: "binary.level",
        range: |_| (0.2, 1.3),
        get: |p| f64::from(p.binary.level),
        set: |p, v| p.binary.level = v as f32,
    },
    Axis {
        name: "binary.noise_area_m2",
        range: |_| (0.2, 6.0),
        get: |p| p.binary.noise_area_m2,
        set: |p, v| p.binary.noise_area_m2 = v,
    },
    Axis {
        name: "watershed.min_dynamic_m",
        range: |_| (0.0, 1.0),
        get: |p| p.watershed.min_dynamic_m,
        set: |p, v| p.watershed.min_dynamic_m = v,
    },
    Axis {
        name: "watershed.min_separation_m",
        range: |_| (0.2, 2.5),
        get: |p| p.watershed.min_separation_m,
        set: |p, v| p.watershed.min_separation_m = v,
    },
    Axis {
        name: "watershed.grey_weight",
        range: |_| (0.0, 4.0),
        get: |p| p.watershed.grey_weight,
        set: |p, v| p.watershed.grey_weight = v,
    },
    Axis {
        name: "classify.min_diameter_m",
        range: |_| (0.5, 3.0),
        get: |p| p.classify.min_diameter_m,
        set: |p, v| p.classify.min_diameter_m = v,
    },
    Axis {
        name: "merge.min_solidity",
        range: |_| (0.7, 1.0),
        get: |p| p.merge.min_solidity,
        set: |p, v| p.merge.min_solidity = v,
    },
];

/// Which step of the search tried a setting.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Phase {
    /// The parameters the search starts from.
    Start,
    /// Index and threshold screening.
    Screen,
    /// Latin hypercube.
    Design,
    /// Coordinate refinement.
    Refine,
}

/// One setting tried and its scores.
#[derive(Debug, Clone, PartialEq)]
pub struct Trial {
    /// The step that tried it.
    pub phase: Phase,
    /// The setting.
    pub params: CrownParams,
    /// Its score on the train fold (what the search ranks by).
    pub train: Score,
    /// Its score on the held-out fold (reported only).
    pub test: Score,
}

/// The outcome of [`tune`].
#[derive(Debug, Clone)]
pub struct Tuned {
    /// Every setting tried, the start first.
    pub trials: Vec<Trial>,
    /// The best trial by train score.
    pub best: usize,
    /// The parameters to use: the best, or the start when the best scores lower on the
    /// held-out fold.
    pub chosen: CrownParams,
    /// Whether the start was kept for that reason.
    pub kept_start: bool,
    /// Why the canopy classifier was not tried, when it was not.
    pub no_classifier: Option<String>,
    /// For a CHM, the plain local-maximum filter on the same folds.
    pub baseline: Option<Baseline>,
}

/// The plain local-maximum filter of a CHM: every cell at least the start's
/// `chm.min_height_m` tall that is the highest within a fixed radius, unsmoothed; the radius
/// is the best on the train fold of [`BASELINE_RADII_M`].
#[derive(Debug, Clone, PartialEq)]
pub struct Baseline {
    /// The radius chosen, metres.
    pub radius_m: f64,
    /// Its score on the train fold.
    pub train: Score,
    /// Its score on the held-out fold.
    pub test: Score,
}

/// The fixed window radii the local-maximum baseline chooses from, metres.
pub const BASELINE_RADII_M: [f64; 10] = [0.5, 0.75, 1.0, 1.25, 1.5, 2.0, 2.5, 3.0, 4.0, 5.0];

impl Tuned {
    /// The starting setting's trial.
    pub fn start(&self) -> &Trial {
        &self.trials[0]
    }
}

/// Searches the RGB pipeline's parameters for the best F1 against `folds.train` on `r`,
/// from `start`, in at most `tp.budget` runs. `progress(done, budget)` is called after each
/// batch of runs; the search stops with an error when it returns false (cancelled).
pub fn tune(
    r: &Raster,
    folds: &Folds,
    start: &CrownParams,
    tp: &TuneParams,
    progress: &(dyn Fn(usize, usize) -> bool + Sync),
) -> Result<Tuned> {
    start.validate()?;
    let source = resolve_source(r, start.source);
    if source != Source::Chm && r.bands.len() < 3 {
        return Err(Error::format(
            &r.path,
            format!("{} band(s): the RGB pipeline needs 3 (run a CHM with --source chm)", r.bands.len()),
        ));
    }
    let mut s = Search { r, folds, tp, axes: axes_of(r, start), trials: Vec::new(), progress };
    s.try_all(Phase::Start, vec![start.clone()])?;
    let (model, baseline) = if source == Source::Chm {
        let baseline = local_max_baseline(r, folds, start, tp.max_dist_m);
        s.screen_chm(start, &baseline)?;
        (Err("a CHM has no colours to classify".into()), Some(baseline))
    } else {
        let model = if tp.classifier {
            classifier(r, folds, start, tp.seed).map_err(|e| e.to_string())
        } else {
            Err("not asked for".into())
        };
        s.screen(start, model.as_ref().ok())?;
        (model, None)
    };
    while s.left() > 0 {
        let before = s.trials.len();
        s.design()?;
        s.refine()?;
        if s.trials.len() == before {
            break;
        }
    }
    let best = s.best();
    let kept_start = s.trials[best].test.f1 < s.trials[0].test.f1;
    let chosen = if kept_start { start.clone() } else { s.trials[best].params.clone() };
    Ok(Tuned { trials: s.trials, best, chosen, kept_start, no_classifier: model.err(), baseline })
}

/// The CHM pipeline set to find what `b` finds: a fixed window of its radius, no smoothing,
/// every region kept, the tree at its treetop.
fn as_pipeline(start: &CrownParams, b: &Baseline) -> CrownParams {
    let mut p = start.clone();
    (p.chm.window_base_m, p.chm.window_slope, p.chm.smooth_sigma_m, p.chm.smooth_slope) = (b.radius_m, 0.0, 0.0, 0.0);
    (p.classify.min_diameter_m, p.classify.max_diameter_m, p.classify.max_eccentricity) = (0.0, 1e3, 1.0);
    p.classify.position = Position::Marker;
    p
}

/// The fixed-window local-maximum filter of `r`'s heights at each of [`BASELINE_RADII_M`],
/// the best on the train fold.
pub fn local_max_baseline(r: &Raster, folds: &Folds, start: &CrownParams, max_dist: f64) -> Baseline {
    let h = chm::heights(r);
    let px = r.georef.pixel_m;
    let all: Vec<Baseline> = BASELINE_RADII_M
        .par_iter()
        .map(|&radius_m| {
            let p = ChmParams { window_base_m: radius_m, window_slope: 0.0, ..start.chm.clone() };
            let pred: Vec<(f64, f64)> = chm::treetops(&h, &p, px)
                .into_iter()
                .map(|(x, y)| r.georef.to_map(x as f64 + 0.5, y as f64 + 0.5))
                .collect();
            Baseline { radius_m, train: folds.train.score(&pred, max_dist), test: folds.test.score(&pred, max_dist) }
        })
        .collect();
    all.into_iter().reduce(|a, b| if b.train.f1 > a.train.f1 { b } else { a }).expect("BASELINE_RADII_M is not empty")
}

/// The canopy classifier trained on the train fold, at the working resolution of `start`.
fn classifier(r: &Raster, folds: &Folds, start: &CrownParams, seed: u64) -> Result<PixelModel> {
    let scale = green::check_bands(r, Index::Gmr)?;
    let discs = folds.train.discs();
    match resample::factor(r.georef.pixel_m, &start.resample) {
        1 => pixel_model::train(r, scale, &discs, &folds.background, folds.train.area, seed),
        k => pixel_model::train(&resample::downsample(r, k), scale, &discs, &folds.background, folds.train.area, seed),
    }
}

struct Search<'a> {
    r: &'a Raster,
    folds: &'a Folds,
    tp: &'a TuneParams,
    axes: &'static [Axis],
    trials: Vec<Trial>,
    progress: &'a (dyn Fn(usize, usize) -> bool + Sync),
}

impl Search<'_> {
    fn left(&self) -> usize {
        self.tp.budget.saturating_sub(self.trials.len())
    }

    /// Runs the pipeline with each of `params` (as many as the budget allows), in parallel.
    fn try_all(&mut self, phase: Phase, mut params: Vec<CrownParams>) -> Result<()> {
        params.truncate(self.left().max(usize::from(self.trials.is_empty())));
        let (r, folds, d) = (self.r, self.folds, self.tp.max_dist_m);
        let scored: Vec<Trial> = params
            .into_par_iter()
            .map(|p| {
                let st = run(r, &p)?;
                let pred: Vec<(f64, f64)> = st.constellation.trees.iter().map(|t| (t.easting, t.northing)).collect();
                Ok(Trial { phase, train: folds.train.score(&pred, d), test: folds.test.score(&pred, d), params: p })
            })
            .collect::<Result<_>>()?;
        self.trials.extend(scored);
        if !(self.progress)(self.trials.len(), self.tp.budget) {
            return Err(Error::Invalid("crown tuning cancelled".into()));
        }
        Ok(())
    }

    /// The best trial by train F1, then train RMS distance, then order.
    fn best(&self) -> usize {
        best_of(&self.trials, 0..self.trials.len())
    }

    /// Each index the raster supports, and the classifier when trained, at a spread of
    /// thresholds.
    fn screen(&mut self, start: &CrownParams, model: Option<&PixelModel>) -> Result<()> {
        let levels = if self.tp.budget >= 60 { 5 } else { 3 };
        let indices = Index::ALL.into_iter().filter(|i| i.bands() <= self.r.bands.len()).map(GreenParams::of);
        let mut params = Vec::new();
        for g in model.cloned().map(GreenParams::classifier).into_iter().chain(indices) {
            let (lo, hi) = g.threshold_range();
            for k in 0..levels {
                let mut p = start.clone();
                p.green = GreenParams { threshold: lo + (hi - lo) * (k as f32 + 0.5) / levels as f32, ..g.clone() };
                params.push(p);
            }
        }
        self.try_all(Phase::Screen, params)
    }

    /// A CHM's screening: the baseline's filter as pipeline parameters (so the search
    /// starts from it), and the treetop or the region centroid as the tree, each unsmoothed,
    /// smoothed by 0.3 m, and smoothed by 0.03 m per metre of height.
    fn screen_chm(&mut self, start: &CrownParams, baseline: &Baseline) -> Result<()> {
        let mut params = vec![as_pipeline(start, baseline)];
        for position in [Position::Marker, Position::Centroid] {
            for (sigma, slope) in [(0.0, 0.0), (0.3, 0.0), (0.0, 0.03)] {
                let mut p = start.clone();
                p.classify.position = position;
                (p.chm.smooth_sigma_m, p.chm.smooth_slope) = (sigma, slope);
                params.push(p);
            }
        }
        self.try_all(Phase::Screen, params)
    }

    /// A Latin hypercube over the axes with the two best screened first stages, on 40 % of
    /// what is left.
    fn design(&mut self) -> Result<()> {
        let n = self.left() * 2 / 5;
        let seeds = self.top_indices(2);
        if n == 0 || seeds.is_empty() {
            return Ok(());
        }
        let mut rng = ChaCha8Rng::seed_from_u64(self.tp.seed);
        let strata: Vec<Vec<usize>> = self.axes.iter().map(|_| shuffled(n, &mut rng)).collect();
        let params = (0..n)
            .map(|k| {
                let mut p = seeds[k % seeds.len()].clone();
                for (a, s) in self.axes.iter().zip(&strata) {
                    let (lo, hi) = (a.range)(&p);
                    (a.set)(&mut p, lo + (hi - lo) * (s[k] as f64 + rng.gen::<f64>()) / n as f64);
                }
                p
            })
            .collect();
        self.try_all(Phase::Design, params)
    }

    /// The params of the best trial of each of the `k` best first stages (index or
    /// classifier, and the tree's position).
    fn top_indices(&self, k: usize) -> Vec<CrownParams> {
        let mut out: Vec<CrownParams> = Vec::new();
        let mut order: Vec<usize> = (0..self.trials.len()).collect();
        order.sort_by(|&a, &b| rank(&self.trials[a], &self.trials[b]).then(a.cmp(&b)));
        for i in order {
            let p = &self.trials[i].params;
            let stage = |q: &CrownParams| (q.green.stage(), q.classify.position);
            if out.len() < k && out.iter().all(|o| stage(o) != stage(p)) {
                out.push(p.clone());
            }
        }
        out
    }

    /// Coordinate steps from the best, halved when none improves, until the budget ends or
    /// every step is below 1/64 of its range.
    fn refine(&mut self) -> Result<()> {
        let mut step = 0.25;
        while self.left() > 0 && step >= 1.0 / 64.0 {
            let from = self.best();
            let base = self.trials[from].params.clone();
            let params: Vec<CrownParams> = self.axes.iter().flat_map(|a| neighbours(&base, a, step)).collect();
            if params.is_empty() {
                break;
            }
            let first = self.trials.len();
            self.try_all(Phase::Refine, params)?;
            if best_of(&self.trials, [from].into_iter().chain(first..self.trials.len())) == from {
                step /= 2.0;
            }
        }
        Ok(())
    }
}

/// `base` moved by `step` of `a`'s range each way, within the range.
fn neighbours(base: &CrownParams, a: &Axis, step: f64) -> Vec<CrownParams> {
    let (lo, hi) = (a.range)(base);
    let v = (a.get)(base);
    [-1.0, 1.0]
        .into_iter()
        .map(|s| (v + s * step * (hi - lo)).clamp(lo, hi))
        .filter(|&x| (x - v).abs() > 1e-9)
        .map(|x| {
            let mut p = base.clone();
            (a.set)(&mut p, x);
            p
        })
        .collect()
}

/// Better first: higher train F1, then lower train RMS distance.
fn rank(a: &Trial, b: &Trial) -> std::cmp::Ordering {
    b.train.f1.total_cmp(&a.train.f1).then(a.train.rmse_m.total_cmp(&b.train.rmse_m))
}

/// The best of `trials[i]` for `i` in `among` (the first of equals).
fn best_of(trials: &[Trial], among: impl IntoIterator<Item = usize>) -> usize {
    among.into_iter().reduce(|a, b| if rank(&trials[b], &trials[a]).is_lt() { b } else { a }).unwrap_or(0)
}

/// `0..n` in a random order.
fn shuffled(n: usize, rng: &mut ChaCha8Rng) -> Vec<usize> {
    let mut v: Vec<usize> = (0..n).collect();
    for i in (1..n).rev() {
        v.swap(i, rng.gen_range(0..=i));
    }
    v
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn split_halves_the_longer_extent_and_keeps_the_areas_apart() {
        let pts: Vec<Disc> = (0..10).map(|i| Disc { x: i as f64 * 3.0, y: (i % 3) as f64, r: 1.0 }).collect();
        let f = split(&pts, 1.5).unwrap();
        assert_eq!((f.train.truth.len(), f.test.truth.len()), (5, 5));
        assert_eq!(f.train.area, [-1.5, -1.5, 13.5, 3.5]);
        assert_eq!(f.test.area, [13.5, -1.5, 28.5, 3.5]);
        // A detection on the cut counts for the held-out fold only.
        let s = (f.train.score(&[(13.5, 0.0)], 1.5), f.test.score(&[(13.5, 0.0)], 1.5));
        assert_eq!((s.0.fp, s.1.fp + s.1.tp), (0, 1));
        assert!(split(&pts[..3], 1.5).unwrap_err().to_string().contains("at least 4"));
        assert!(split(&[Disc { x: 1.0, y: 1.0, r: 1.0 }; 6], 1.5).is_err());
    }

    #[test]
    fn every_axis_reads_what_it_writes_within_its_range() {
        let mut p = CrownParams::default();
        for a in AXES.iter().chain(&CHM_AXES) {
            let (lo, hi) = (a.range)(&p);
            let v = 0.3 * lo + 0.7 * hi;
            (a.set)(&mut p, v);
            assert!(((a.get)(&p) - v).abs() < 1e-5 * (1.0 + v.abs()), "{}", a.name);
            assert!(p.validate().is_ok(), "{}", a.name);
        }
        let n = neighbours(&CrownParams::default(), &AXES[1], 0.25);
        assert_eq!(n.len(), 2);
    }
}
