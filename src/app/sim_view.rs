//! Simulation view: drive the robot along the world's paths (truth-stem detector, the matcher
//! as localizer), then true vs estimated paths, a Table-9 style table and the error histogram.

use std::sync::Arc;

use egui::Color32;
use egui_plot::{Bar, BarChart, Line, Plot, Points};

use crate::eval::metrics::{summarise, PathSummary, PoseResult, Summary};
use crate::matching::{MatchParams, Mode};
use crate::sim::matcher::MatcherLocalizer;
use crate::sim::run::{run_path, RunParams, TruthStems, TruthStemsParams};

use super::data::Data;
use super::demo::DemoWorld;
use super::jobs::Progress;

/// A finished simulation.
pub struct SimOutcome {
    pub results: Vec<PoseResult>,
    pub summary: Summary,
    pub world: Arc<DemoWorld>,
}

/// Runs every path of `w` (called on a worker; checks cancel between paths).
pub fn simulate(w: Arc<DemoWorld>, p: &MatchParams, progress: &Progress) -> crate::Result<SimOutcome> {
    let det = TruthStems::new(&w.world, TruthStemsParams::default());
    let mode = if p.mode == Mode::Global { Mode::Consensus } else { p.mode };
    let mut loc = MatcherLocalizer::new(&w.map, p, mode);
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
    Ok(SimOutcome { results, summary, world: w })
}

/// Side panel: what runs, the run button, the table.
pub fn side(ui: &mut egui::Ui, data: &Data) -> bool {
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

/// True vs estimated paths (top) and the error histogram (bottom).
pub fn central(ui: &mut egui::Ui, data: &Data) {
    let Some(s) = &data.sim else {
        ui.centered_and_justified(|ui| ui.label("Generating the demo world and simulating…"));
        return;
    };
    let h = ui.available_height();
    Plot::new("sim_paths").data_aspect(1.0).height(h * 0.62).legend(egui_plot::Legend::default()).show(ui, |pui| {
        let trees: Vec<[f64; 2]> = s.world.map.trees.iter().map(|t| [t.easting, t.northing]).collect();
        pui.points(Points::new("map S", trees).radius(1.5).color(Color32::from_rgb(60, 140, 60)).allow_hover(false));
        for path in &s.world.paths {
            let truth: Vec<[f64; 2]> = path.poses.iter().map(|p| [p.easting, p.northing]).collect();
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
