//! Matching view: the constellation map S and a stem map M, localized in thesis, consensus or
//! global mode; matched pairs as lines, the fix with its covariance ellipse, the true pose.
//!
//! Inputs: the loaded (or computed) map and stems when both exist, else one pose of the
//! demo/world path against the map of the world's orthophoto: the submap of the truth-stem
//! detector's stems over the last 25 m of the path (`crate::run::submap`), as the run
//! pipeline matches it.
//! In thesis mode the outcome also holds the start grid, stepped through by [`MatchSteps`].

use std::sync::Arc;

use egui::Color32;
use egui_plot::{Line, MarkerShape, Plot, Points};

use crate::map::{Constellation, StemMap};
use crate::matching::geom::Pose2;
use crate::matching::trace::StartGrid;
use crate::matching::{localize, Fix, MatchParams, Mode, Prior};
use crate::run::odometry::relative;
use crate::run::submap::{Submap, SubmapParams};
use crate::sim::run::{ScanInput, StemDetector, TruthStems, TruthStemsParams};
use crate::tracking::Odometry;

use super::data::Data;
use super::demo::DemoWorld;
use super::match_steps::MatchSteps;
use super::state::AppState;

/// Offset of the demo prior from the true pose (m, m, deg): what odometry drift might give.
const DEMO_PRIOR_OFFSET: (f64, f64, f64) = (2.0, -1.5, 4.0);
/// Covariance ellipse drawn at this many sigma.
const ELLIPSE_SIGMA: f64 = 2.0;

/// A finished localization with its inputs, for drawing.
pub struct MatchOutcome {
    pub fix: Fix,
    pub map: Arc<Constellation>,
    /// Stems in the robot frame.
    pub stems: StemMap,
    pub truth: Option<Pose2>,
    pub prior: Option<Prior>,
    pub source: String,
    /// Thesis mode with a prior: every grid start and its final E.
    pub grid: Option<Arc<StartGrid>>,
}

/// Runs the localization the view asks for (called on a worker).
pub fn run_match(
    map: Arc<Constellation>,
    stems: StemMap,
    truth: Option<Pose2>,
    prior: Option<Prior>,
    p: &MatchParams,
    source: String,
) -> crate::Result<MatchOutcome> {
    let prior = if p.mode == Mode::Global { None } else { prior };
    let fix = localize(&map, &stems, prior.as_ref(), p)?;
    let grid = match (&prior, p.mode) {
        (Some(pr), Mode::Thesis) => StartGrid::new(&map, &stems, pr, p).map(Arc::new),
        _ => None,
    };
    Ok(MatchOutcome { fix, map, stems, truth, prior, source, grid })
}

/// The submap at pose `k` of the first path (the truth detector's stems of the poses of the
/// last [`SubmapParams::length_m`], moved into pose `k`'s frame), with the true pose.
pub fn demo_scan(w: &DemoWorld, k: usize) -> Option<(StemMap, Pose2)> {
    let path = w.paths.first()?;
    let k = k.min(path.poses.len().checked_sub(1)?);
    let det = TruthStems::new(&w.world, TruthStemsParams::default());
    let sp = SubmapParams::default();
    let mut sm = Submap::new(&sp).ok()?;
    let (mut first, mut travelled) = (k, 0.0);
    while first > 0 && travelled <= sp.length_m {
        travelled += path.poses[first - 1].distance(&path.poses[first]);
        first -= 1;
    }
    for j in first..=k {
        let (dx, dy, dh) = match j.checked_sub(1).filter(|_| j > first) {
            Some(i) => relative(&path.poses[i], &path.poses[j]),
            None => (0.0, 0.0, 0.0),
        };
        let input = ScanInput { cloud: None, sensor_z_m: 0.0, pose_index: j, true_pose: path.poses[j] };
        sm.push(&Odometry { t: j as f64, dx, dy, dheading_deg: dh.to_degrees() }, &det.detect(&input));
    }
    Some((sm.stems(), path.poses[k]))
}

/// A prior near the true pose, with the sigmas a tracking filter would give it.
pub fn demo_prior(t: &Pose2) -> Prior {
    let (dx, dy, dh) = DEMO_PRIOR_OFFSET;
    Prior::new(t.e + dx, t.n + dy, Some(t.heading_deg() + dh)).with_sigma(Some(3.0), Some(5.0))
}

/// Side panel: mode, pose, run button, fix summary, start stepping, MatchParams sliders.
pub fn side(ui: &mut egui::Ui, st: &mut AppState, data: &Data, steps: &mut MatchSteps) -> bool {
    ui.heading("Matching");
    let mut run = false;
    ui.horizontal(|ui| {
        for (m, name) in [(Mode::Thesis, "thesis"), (Mode::Consensus, "consensus"), (Mode::Global, "global")] {
            run |= ui.selectable_value(&mut st.matching.mode, m, name).changed();
        }
    });
    let demo_path = data.demo.as_ref().and_then(|d| d.paths.first());
    if let Some(path) = demo_path.filter(|_| data.stem_map_for_matching().is_none() || data.constellation().is_none()) {
        let last = path.poses.len().saturating_sub(1);
        run |= ui.add(egui::Slider::new(&mut st.demo_pose.0, 0..=last).text("demo pose")).changed();
    }
    run |= ui.button("Localize").clicked();
    if let Some(m) = &data.fix {
        fix_summary(ui, m);
    }
    steps.side(ui, data.fix.as_ref().and_then(|m| m.grid.as_deref()), data.generation);
    ui.separator();
    ui.label("MatchParams");
    run |= super::params_ui::params_ui(ui, "match_params", &mut st.matching);
    run
}

/// `v` with `digits` decimals, or "-" when it is not a number.
pub fn or_dash(v: impl Into<Option<f64>>, digits: usize) -> String {
    match v.into() {
        Some(v) if v.is_finite() => format!("{v:.digits$}"),
        _ => "-".into(),
    }
}

fn fix_summary(ui: &mut egui::Ui, m: &MatchOutcome) {
    let f = &m.fix;
    let why = if f.reason.is_empty() { String::new() } else { format!(": {}", f.reason) };
    ui.label(format!("{}: {:?}{why} ({:?} mode, {:.0} ms)", m.source, f.status, f.mode, f.ms));
    let (e, n, h) = (or_dash(f.easting, 2), or_dash(f.northing, 2), or_dash(f.heading_deg, 1));
    ui.label(format!("E {e}  N {n}  heading {h}°"));
    let (rmse, q) = (or_dash(f.rmse_m, 2), or_dash(f.quality, 2));
    ui.label(format!("{} of {} stems matched, rmse {rmse} m, quality {q}", f.matched, f.n_stems));
    if let Some(t) = &m.truth {
        ui.label(format!("error vs truth {} m", or_dash(f.pose().map(|p| p.distance(t)), 2)));
    }
}

/// The plot of the last outcome (with the chosen ICP iterate when stepping).
pub fn central(ui: &mut egui::Ui, data: &Data, steps: &MatchSteps) {
    let Some(m) = &data.fix else {
        ui.centered_and_justified(|ui| ui.label("Computing the map and a stem scan…"));
        return;
    };
    Plot::new("matching_plot").data_aspect(1.0).legend(egui_plot::Legend::default()).show(ui, |pui| {
        let trees: Vec<[f64; 2]> = m.map.trees.iter().map(|t| [t.easting, t.northing]).collect();
        pui.points(
            Points::new("map S (crowns)", trees).radius(2.5).color(Color32::from_rgb(60, 160, 60)).allow_hover(false),
        );
        let stepped = m.grid.as_deref().is_some_and(|g| steps.draw(pui, g));
        if !stepped {
            draw_stems_at_fix(pui, m);
        }
        draw_fix(pui, m);
    });
}

/// The stems at the fix (or prior) with the matched pairs.
fn draw_stems_at_fix(pui: &mut egui_plot::PlotUi, m: &MatchOutcome) {
    let pose = pose_for_drawing(m);
    let world: Vec<[f64; 2]> = m.stems.stems.iter().map(|s| to_world(pose, s.x, s.y)).collect();
    for [si, ti] in &m.fix.inliers {
        if let (Some(a), Some(t)) = (world.get(*si), m.map.trees.get(*ti)) {
            pui.line(
                Line::new("matched pairs", vec![*a, [t.easting, t.northing]]).color(Color32::YELLOW).allow_hover(false),
            );
        }
    }
    pui.points(
        Points::new("stems M", world)
            .radius(3.0)
            .shape(MarkerShape::Diamond)
            .color(Color32::from_rgb(255, 60, 200))
            .allow_hover(false),
    );
}

/// Where the stems are drawn: at the fix, else at the prior, else at the truth.
fn pose_for_drawing(m: &MatchOutcome) -> (f64, f64, f64) {
    if let Some(p) = m.fix.pose().filter(|_| m.fix.status == crate::matching::Status::Fix) {
        return (p.e, p.n, p.heading_deg());
    }
    if let Some(p) = &m.prior {
        return (p.easting, p.northing, p.heading_deg.unwrap_or(0.0));
    }
    if let Some(t) = m.truth {
        return (t.e, t.n, t.heading_deg());
    }
    map_centre(&m.map)
}

/// The centre of the map's bounding box (where unlocated stems are drawn).
fn map_centre(map: &Constellation) -> (f64, f64, f64) {
    let (e, n): (Vec<f64>, Vec<f64>) = map.trees.iter().map(|t| (t.easting, t.northing)).unzip();
    let mid = |v: &[f64]| {
        let (lo, hi) = v.iter().fold((f64::MAX, f64::MIN), |(a, b), x| (a.min(*x), b.max(*x)));
        if lo <= hi {
            (lo + hi) / 2.0
        } else {
            0.0
        }
    };
    (mid(&e), mid(&n), 0.0)
}

fn to_world((e, n, h): (f64, f64, f64), x: f64, y: f64) -> [f64; 2] {
    let (s, c) = h.to_radians().sin_cos();
    [e + c * x - s * y, n + s * x + c * y]
}

fn draw_fix(pui: &mut egui_plot::PlotUi, m: &MatchOutcome) {
    let f = &m.fix;
    if let Some(t) = &m.truth {
        let tip = to_world((t.e, t.n, t.heading_deg()), 3.0, 0.0);
        pui.line(Line::new("true pose", vec![[t.e, t.n], tip]).color(Color32::WHITE).width(2.0));
        pui.points(Points::new("true pose", vec![[t.e, t.n]]).radius(5.0).color(Color32::WHITE));
    }
    let Some(pose) = f.pose().filter(|_| f.status == crate::matching::Status::Fix) else {
        return;
    };
    pui.points(Points::new("fix", vec![[pose.e, pose.n]]).shape(MarkerShape::Plus).radius(8.0).color(Color32::RED));
    if let Some(c) = f.covariance {
        pui.line(Line::new("fix 2σ", ellipse(&pose, &c)).color(Color32::RED).width(2.0));
    }
}

/// The 2-D position covariance ellipse at [`ELLIPSE_SIGMA`] around `pose`.
fn ellipse(pose: &Pose2, cov: &[[f64; 3]; 3]) -> Vec<[f64; 2]> {
    let (a, b, d) = (cov[0][0], cov[0][1], cov[1][1]);
    let tr = (a + d) / 2.0;
    let disc = (((a - d) / 2.0).powi(2) + b * b).sqrt();
    let (l1, l2) = ((tr + disc).max(0.0), (tr - disc).max(0.0));
    let theta = 0.5 * (2.0 * b).atan2(a - d);
    let (s, c) = theta.sin_cos();
    let (r1, r2) = (ELLIPSE_SIGMA * l1.sqrt(), ELLIPSE_SIGMA * l2.sqrt());
    (0..=48)
        .map(|k| {
            let t = k as f64 / 48.0 * std::f64::consts::TAU;
            let (x, y) = (r1 * t.cos(), r2 * t.sin());
            [pose.e + c * x - s * y, pose.n + s * x + c * y]
        })
        .collect()
}
