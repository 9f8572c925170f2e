//! The inspection tool (feature `gui`): an egui/eframe app that is a thin sink over the stage
//! functions. It shows every intermediate of [`crate::overhead::CrownStages`],
//! [`crate::lidar::StemStages`], a [`crate::matching::Fix`] and a simulation, tunes their
//! params live, and records hand labels.
//!
//! 1. [`state`]: what persists (files, params, view); [`data`]: what is loaded and computed.
//! 2. [`jobs`]: work off the UI thread (a worker on native, inline on wasm32).
//! 3. One file per view: [`overhead_view`], [`lidar_view`], [`matching_view`], [`sim_view`];
//!    [`params_ui`] generates their sliders from the Params structs.
//! 4. [`labels`], [`export`], [`screenshot`]; [`menu`] wires files, dialogs and drops
//!    (`native` on the desktop, `web` in the browser: files arrive as bytes there).

pub mod data;
pub mod demo;
pub mod export;
pub mod images;
pub mod jobs;
pub mod labels;
pub mod lidar_view;
pub mod match_steps;
pub mod matching_view;
pub mod menu;
#[cfg(not(target_arch = "wasm32"))]
pub mod native;
pub mod overhead_view;
pub mod params_ui;
pub mod plot_util;
pub mod rerun_send;
pub mod run_view;
pub mod screenshot;
pub mod sim_view;
pub mod state;
#[cfg(target_arch = "wasm32")]
pub mod web;

use std::path::PathBuf;
use std::sync::Arc;

use data::Data;
use labels::Labels;
use lidar_view::LidarView;
use match_steps::MatchSteps;
use overhead_view::OverheadView;
use state::{AppState, Files, View};

/// Autosave labels this often when they changed (s).
const AUTOSAVE_S: f64 = 5.0;
/// Seed of the demo world.
const DEMO_SEED: u64 = 1;

/// How the app was started: files and view from the command line, an optional screenshot.
#[derive(Debug, Clone, Default)]
pub struct Launch {
    pub files: Files,
    pub view: Option<View>,
    pub screenshot: Option<PathBuf>,
}

/// The app: persisted state plus everything computed.
pub struct CanopusApp {
    pub state: AppState,
    pub data: Data,
    pub labels: Labels,
    pub overhead: OverheadView,
    pub lidar: LidarView,
    /// Matching view: the grid start and ICP iterate being stepped through.
    pub steps: MatchSteps,
    /// Simulation view: the run player.
    pub player: run_view::RunPlayer,
    pub screenshot: Option<screenshot::Screenshot>,
    /// Run the matcher / simulator at the next frame.
    pub want_match: bool,
    pub want_sim: bool,
    last_autosave: f64,
    started: bool,
}

impl CanopusApp {
    /// An app on `state` (persisted, or default) with the command line's files on top.
    pub fn new(mut state: AppState, launch: &Launch) -> CanopusApp {
        merge_files(&mut state.files, &launch.files);
        if let Some(v) = launch.view {
            state.view = v;
        }
        CanopusApp {
            state,
            data: Data::default(),
            labels: Labels::default(),
            overhead: OverheadView::default(),
            lidar: LidarView::default(),
            steps: MatchSteps::default(),
            player: run_view::RunPlayer::default(),
            screenshot: None,
            want_match: false,
            want_sim: false,
            last_autosave: 0.0,
            started: false,
        }
    }

    /// Opens the files named in the state (once, at the first frame).
    fn open_files(&mut self, ctx: &egui::Context) {
        let f = self.state.files.clone();
        if let Some(p) = &f.params {
            match export::read_preset(p) {
                Ok(pr) => pr.apply(&mut self.state),
                Err(e) => self.data.log.push(e.to_string()),
            }
        }
        if let Some(p) = &f.ortho {
            self.data.open_ortho(ctx, p, f.height.as_deref());
        }
        if let Some(p) = &f.cloud {
            self.data.open_cloud(ctx, p);
        }
        if let Some(p) = &f.map {
            self.data.open_map(ctx, p);
        }
        if let Some(p) = &f.stems {
            self.data.open_stem_map(ctx, p);
        }
        if let Some(p) = &f.labels {
            self.reload_labels(p.clone());
        }
        if let Some(p) = &f.run {
            self.data.open_run(ctx, p);
        }
    }

    /// Reads the label file (a missing file is an empty list: it is created at the first save).
    pub fn reload_labels(&mut self, p: PathBuf) {
        if !p.exists() {
            self.labels.replace(Vec::new());
            return;
        }
        match labels::load(&p) {
            Ok(v) => self.labels.replace(v),
            Err(e) => self.data.log.push(e.to_string()),
        }
    }

    /// Saves the labels to the label file (CSV + GeoJSON); returns whether it worked.
    pub fn save_labels(&mut self) -> bool {
        let Some(p) = self.state.files.labels.clone() else {
            self.data.log.push("labels: choose a label file first (File > Save labels as, or --labels)".into());
            return false;
        };
        let epsg = self.label_epsg();
        match labels::save(&p, &self.labels.items, epsg) {
            Ok(()) => {
                self.labels.dirty = false;
                true
            }
            Err(e) => {
                self.data.log.push(e.to_string());
                false
            }
        }
    }

    /// The CRS of the label coordinates: the raster's map CRS, else the cloud's.
    fn label_epsg(&self) -> Option<u32> {
        let r = self.data.raster.as_ref().map(|r| r.georef.map_crs.epsg());
        r.or_else(|| self.data.cloud.as_ref().and_then(|c| c.crs.map(|c| c.epsg())))
    }

    /// Whether the shown view is still computing (the screenshot waits for this).
    pub fn busy(&self) -> bool {
        let d = &self.data;
        let view_missing = match self.state.view {
            View::Overhead => d.raster.is_some() && d.crowns.is_none(),
            View::Lidar => d.cloud.is_some() && d.stems.is_none(),
            View::Matching => d.fix.is_none(),
            View::Simulation => d.sim.is_none(),
        };
        view_missing || d.busy(&self.state) || self.want_match || self.want_sim || self.overhead.want_tune
    }

    /// One frame: collect jobs, start what is out of date, draw. Shared by eframe and tests.
    pub fn ui(&mut self, ui: &mut egui::Ui) {
        let ctx = ui.ctx().clone();
        if !self.started {
            self.started = true;
            self.open_files(&ctx);
        }
        jobs::run_queued();
        #[cfg(target_arch = "wasm32")]
        web::open_received(self, &ctx);
        self.data.tick(&ctx, &mut self.state);
        self.tune_jobs(&ctx);
        self.world_jobs(&ctx);
        menu::handle_input(self, &ctx);
        menu::top_bar(self, ui);
        menu::status_bar(self, ui);
        self.side_panel(ui);
        egui::CentralPanel::default().show(ui, |ui| self.central(ui));
        self.autosave(&ctx);
        if !self.data.jobs.running().is_empty() {
            ctx.request_repaint_after(std::time::Duration::from_millis(50));
        }
        let busy = self.busy();
        if let Some(s) = &mut self.screenshot {
            s.tick(&ctx, busy, &self.data.log);
        }
    }

    fn side_panel(&mut self, ui: &mut egui::Ui) {
        egui::Panel::left("params").resizable(true).default_size(330.0).show(ui, |ui| {
            egui::ScrollArea::vertical().show(ui, |ui| match self.state.view {
                View::Overhead => self.overhead.side(ui, &mut self.state, &self.data, &mut self.labels),
                View::Lidar => self.lidar.side(ui, &mut self.state, &self.data, &mut self.labels),
                View::Matching => {
                    self.want_match |= matching_view::side(ui, &mut self.state, &self.data, &mut self.steps)
                }
                View::Simulation => self.want_sim |= sim_view::side(ui, &self.data, &mut self.player),
            });
        });
    }

    fn central(&mut self, ui: &mut egui::Ui) {
        match self.state.view {
            View::Overhead => self.overhead.central(ui, &self.state, &self.data, &mut self.labels),
            View::Lidar => self.lidar.central(ui, &self.state, &self.data, &mut self.labels),
            View::Matching => matching_view::central(ui, &self.data, &self.steps),
            View::Simulation => sim_view::central(ui, &self.data, &mut self.player),
        }
    }

    /// A fit of the crown parameters asked for in the overhead view, and its outcome taken
    /// into the params (the crowns then re-run).
    fn tune_jobs(&mut self, ctx: &egui::Context) {
        if let Some(p) = self.data.take_tuned() {
            self.state.crowns = p;
        }
        if std::mem::take(&mut self.overhead.want_tune) {
            let discs = |k: labels::LabelKind| {
                let of = self.labels.items.iter().filter(|l| l.kind == k);
                of.map(|l| crate::overhead::pixel_model::Disc { x: l.x, y: l.y, r: l.radius_m }).collect()
            };
            let (crowns, background) = (discs(labels::LabelKind::Crown), discs(labels::LabelKind::Background));
            self.data.start_tune(ctx, &self.state.crowns, crowns, background, self.state.tune_budget.0);
        }
    }

    /// The demo world, the matcher and the simulator, when their view needs them.
    fn world_jobs(&mut self, ctx: &egui::Context) {
        let view = self.state.view;
        let needs_world = view == View::Simulation
            || (view == View::Matching
                && (self.data.stem_map_for_matching().is_none() || self.data.constellation().is_none()));
        if needs_world && self.data.demo.is_none() && !self.data.jobs.demo.busy() {
            self.start_world(ctx);
        }
        if view == View::Matching && self.data.fix.is_none() && !self.data.jobs.fix.busy() {
            self.want_match = true;
        }
        if view == View::Simulation && self.data.sim.is_none() && !self.data.jobs.sim.busy() {
            self.want_sim = true;
        }
        if self.want_match && !self.data.jobs.fix.busy() && self.start_match(ctx) {
            self.want_match = false;
        }
        if self.want_sim && !self.data.jobs.sim.busy() && self.start_sim(ctx) {
            self.want_sim = false;
        }
    }

    fn start_world(&mut self, ctx: &egui::Context) {
        let (dir, crowns) = (self.state.files.world.clone(), self.state.crowns.clone());
        self.data.jobs.demo.start("world", ctx, move |_| match dir {
            Some(d) => demo::read(&d, &crowns),
            None => demo::generate(DEMO_SEED, &crowns),
        });
    }

    /// Starts the matcher when its inputs exist; false while they are still coming.
    fn start_match(&mut self, ctx: &egui::Context) -> bool {
        let p = self.state.matching.clone();
        if let (Some(map), Some(stems)) = (self.data.constellation(), self.data.stem_map_for_matching()) {
            let stems = (*stems).clone();
            self.data.jobs.fix.start("localize", ctx, move |_| {
                matching_view::run_match(map, stems, None, None, &p, "open files".into())
            });
            return true;
        }
        let Some(w) = self.data.demo.clone() else { return false };
        let k = self.state.demo_pose.0;
        self.data.jobs.fix.start("localize", ctx, move |_| {
            let (stems, truth) = matching_view::demo_scan(&w, k)
                .ok_or_else(|| crate::Error::param(None, "the world has no path poses"))?;
            let prior = matching_view::demo_prior(&truth);
            let map = Arc::new(w.map.clone());
            matching_view::run_match(map, stems, Some(truth), Some(prior), &p, format!("pose {k}"))
        });
        true
    }

    fn start_sim(&mut self, ctx: &egui::Context) -> bool {
        let Some(w) = self.data.demo.clone() else { return false };
        let p = self.state.matching.clone();
        self.data.jobs.sim.start("simulate", ctx, move |prog| sim_view::simulate(w, &p, prog));
        true
    }

    fn autosave(&mut self, ctx: &egui::Context) {
        let now = ctx.input(|i| i.time);
        if self.labels.dirty && self.state.files.labels.is_some() && now - self.last_autosave > AUTOSAVE_S {
            self.last_autosave = now;
            self.save_labels();
        }
    }
}

/// Command-line files override the persisted ones.
fn merge_files(into: &mut Files, from: &Files) {
    let pick = |a: &mut Option<PathBuf>, b: &Option<PathBuf>| {
        if b.is_some() {
            a.clone_from(b);
        }
    };
    if from.ortho.is_some() {
        into.height.clone_from(&from.height); // a height model belongs to its orthophoto
    }
    pick(&mut into.ortho, &from.ortho);
    pick(&mut into.cloud, &from.cloud);
    pick(&mut into.map, &from.map);
    pick(&mut into.stems, &from.stems);
    pick(&mut into.labels, &from.labels);
    pick(&mut into.world, &from.world);
    pick(&mut into.params, &from.params);
    pick(&mut into.run, &from.run);
}
