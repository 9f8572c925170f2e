//! Simulation view: drive the robot along the world's paths (truth-stem detector, the matcher
//! as localizer), then a Table-9 style table and the error histogram; and a run of the run
//! pipeline (submaps, filter, drifting odometry) on a longer loop through the same world,
//! played frame by frame ([`super::run_view`]). A run opened from a file replaces it.

use std::sync::Arc;

use egui::Color32;
use egui_plot::{Bar, BarChart, Line, Plot, Points};

use crate::eval::metrics::{summarise, PathSummary, PoseResult, Summary};
use crate::matching::geom::Pose2;
use crate::matching::{Localizer, Prior};
use crate::matching::{MatchParams, Mode};
use crate::run::odometry::{dead_reckon, drifted, DriftParams};
use crate::run::pipeline::{localize_run, FrameResult, RunParams as PipelineParams};
use crate::run::playback::Playback;
use crate::run::simulated::truth_stem_run;
use crate::sim::matcher::MatcherLocalizer;
use crate::sim::path::{generate_paths, PathParams};
use crate::sim::run::{run_path, RunParams, TruthStems, TruthStemsParams};

use super::data::Data;
use super::demo::DemoWorld;
use super::jobs::Progress;
use super::run_view::{error_plot, paths_plot, RunPlayer, ShownRun};

/// A finished simulation.
pub struct SimOutcome {
    pub results: Vec<PoseResult>,
    pub summary: Summary,
    pub world: Arc<DemoWorld>,
    /// The run pipeline on a loop through the world.
    pub run: ShownRun,
}

/// Runs every path of `w` (called on a worker; checks cancel between paths).
pub fn simulate(w: Arc<DemoWorld>, p: &MatchParams, progress: &Progress) -> crate::Result<SimOutcome> {
    let det = TruthStems::new(&w.world, TruthStemsParams::default());
    let mode = run_mode(p);
    let mut loc = MatcherLocalizer::new(&w.map, p, mode)?;
    let rp = RunParams::default();
    let mut results = Vec::new();
    for (i, path) in w.paths.iter().enumerate() {
        if progress.cancelled() {
            break;
        }
        results.extend(run_path(Some(&w.world), None, path, i, &det, &mut loc, &rp)?);
        progress.set((i + 1) as f64 / w.paths.len() as f64);
    }
    let run =
        serde_json::json!({ "detector": "truth", "localizer": format!("{mode:?}").to_lowercase(), "world": w.origin });
    let summary = summarise(&results, run);
    let run = demo_run(&w, p)?;
    Ok(SimOutcome { results, summary, world: w, run })
}

/// Travel of the demo world's run, metres (a frame every metre).
const RUN_LENGTH_M: usize = 240;

/// The run pipeline on a loop through the demo world: truth stems, odometry with the default
/// 2 % drift, submaps, consensus around the filter (global when lost), from the true start
/// with a 2 m prior. Returns the frames and dead reckoning.
pub fn demo_run_frames(w: &DemoWorld, p: &MatchParams) -> crate::Result<(Vec<FrameResult>, Vec<Pose2>)> {
    let pp = PathParams { poses: RUN_LENGTH_M + 1, spacing_m: 1.0, margin_m: 20.0, ..Default::default() };
    let path = generate_paths(&w.world, &pp)?.remove(0);
    let run = truth_stem_run(&w.world, &path, &TruthStemsParams::default(), 1.0)?;
    let truth: Vec<Pose2> = run.frames.iter().filter_map(|f| f.truth).collect();
    let times: Vec<f64> = run.frames.iter().map(|f| f.time).collect();
    let odom = drifted(&truth, &times, &DriftParams::default())?;
    let dr = dead_reckon(truth[0], &odom);
    let loc = Localizer::new(&w.map, &MatchParams { mode: run_mode(p), ..p.clone() })?;
    let start = Prior::new(truth[0].e, truth[0].n, Some(truth[0].theta.to_degrees())).with_sigma(Some(2.0), Some(5.0));
    let frames = localize_run(&loc, &run, &odom, 0..run.frames.len(), Some(&start), &PipelineParams::default())?;
    Ok((frames, dr))
}

/// The matcher of the simulated paths and the demo run: the Matching tab's mode, consensus for
/// global (the paths start from a prior; the run pipeline asks the global mode itself when lost).
fn run_mode(p: &MatchParams) -> Mode {
    if p.mode == Mode::Global {
        Mode::Consensus
    } else {
        p.mode
    }
}

/// [`demo_run_frames`] as a run to play.
pub fn demo_run(w: &DemoWorld, p: &MatchParams) -> crate::Result<ShownRun> {
    let (frames, dr) = demo_run_frames(w, p)?;
    let playback = Playback::from_frames(&frames, Some(&dr));
    Ok(ShownRun { playback, source: format!("demo world, {RUN_LENGTH_M} m loop, {:?} matcher", run_mode(p)) })
}

/// The run to play: one opened from a file, else the simulated one.
pub fn shown_run(data: &Data) -> Option<&ShownRun> {
    data.run.as_ref().or(data.sim.as_ref().map(|s| &s.run))
}

/// Side panel: what runs, the run button, the table, the run player.
pub fn side(ui: &mut egui::Ui, data: &Data, player: &mut RunPlayer) -> bool {
    ui.heading("Simulation");
    if let Some(w) = &data.demo {
        ui.label(format!(
            "{}: {} trees, {} paths, map {} crowns",
            w.origin,
            w.world.trees.len(),
            w.paths.len(),
            w.map.trees.len()
        ));
    }
    ui.label("detector: truth stems; localizer: the matcher (mode from the Matching tab)");
    let run = ui.button("Run simulation").clicked();
    if let Some(s) = &data.sim {
        table9(ui, &s.summary);
    }
    if let Some(r) = shown_run(data) {
        ui.separator();
        player.side(ui, &r.playback, &r.source);
    }
    run
}

/// The Table-9 style summary per path and over all.
fn table9(ui: &mut egui::Ui, s: &Summary) {
    egui::Grid::new("table9").striped(true).show(ui, |ui| {
        for h in ["path", "poses", "fixes", "fix rate", "mean m", "std m", "rmse m", "p95 m", "median ms"] {
            ui.strong(h);
        }
        ui.end_row();
        for r in s.paths.iter().chain(std::iter::once(&s.all)) {
            row(ui, r);
        }
    });
}

fn row(ui: &mut egui::Ui, r: &PathSummary) {
    ui.label(&r.path);
    ui.label(r.poses.to_string());
    ui.label(r.fixes.to_string());
    for v in [r.fix_rate, r.mean_m, r.std_m, r.rmse_m, r.p95_m, r.median_ms] {
        ui.label(format!("{v:.2}"));
    }
    ui.end_row();
}

/// The run player's paths and error plot over the Table-9 histogram; without a run, the
/// Table-9 paths.
pub fn central(ui: &mut egui::Ui, data: &Data, player: &mut RunPlayer) {
    let h = ui.available_height();
    if let Some(r) = shown_run(data) {
        player.tick(ui.ctx(), r.playback.frames.len());
        // A run opened from files is drawn over the opened map only: the demo world's trees
        // stand somewhere else.
        let opened = data.constellation();
        let demo_map = data.demo.as_ref().filter(|_| data.run.is_none()).map(|w| &w.map);
        let map = opened.as_deref().or(demo_map);
        paths_plot(ui, &r.playback, map, player.frame, h * 0.5);
        error_plot(ui, &r.playback, player.frame, h * 0.2);
        if let Some(s) = &data.sim {
            histogram(ui, &s.summary.all);
        }
        return;
    }
    let Some(s) = &data.sim else {
        ui.centered_and_justified(|ui| ui.label("Generating the demo world and simulating…"));
        return;
    };
    Plot::new("sim_paths").data_aspect(1.0).height(h * 0.62).legend(egui_plot::Legend::default()).show(ui, |pui| {
        let trees: Vec<[f64; 2]> = s.world.map.trees.iter().map(|t| [t.easting, t.northing]).collect();
        pui.points(Points::new("map S", trees).radius(1.5).color(Color32::from_rgb(60, 140, 60)).allow_hover(false));
        for path in &s.world.paths {
            let truth: Vec<[f64; 2]> = path.poses.iter().map(|p| [p.e, p.n]).collect();
            pui.line(Line::new("true path", truth).color(Color32::WHITE).width(2.0));
        }
        let est: Vec<[f64; 2]> = s.results.iter().filter_map(|r| r.est).map(|e| [e[0], e[1]]).collect();
        pui.points(Points::new("estimated", est).radius(2.5).color(Color32::from_rgb(255, 80, 80)));
    });
    histogram(ui, &s.summary.all);
}

fn histogram(ui: &mut egui::Ui, all: &PathSummary) {
    let hg = &all.histogram;
    let bars: Vec<Bar> = hg
        .counts
        .iter()
        .enumerate()
        .map(|(i, c)| Bar::new((hg.edges_m[i] + hg.edges_m[i + 1]) / 2.0, *c as f64).width(hg.bin_width_m * 0.9))
        .collect();
    ui.label(format!("position error histogram (m), {} fixes, {} beyond the last bin", all.fixes, hg.overflow));
    Plot::new("sim_hist").legend(egui_plot::Legend::default()).show(ui, |pui| {
        pui.bar_chart(BarChart::new("errors", bars).color(Color32::from_rgb(90, 150, 255)));
    });
}
