//! What the app has loaded and computed (never persisted), and the jobs that fill it.
//!
//! 1. Files load on a worker ([`Data::open_ortho`], [`Data::open_cloud`], ...).
//! 2. Each frame [`Data::tick`] collects finished jobs and starts the stage runs whose inputs or
//!    parameters changed: crowns (resumed from the first changed stage), stems, matching.

use std::path::{Path, PathBuf};
use std::sync::Arc;
use web_time::Instant;

use crate::eval::tune::{split, tune, TuneParams, Tuned};
use crate::io::cloud::Cloud;
use crate::io::geotiff::Raster;
use crate::lidar::{StemParams, StemStages};
use crate::map::{Constellation, StemMap};
use crate::overhead::pixel_model::Disc;
use crate::overhead::resume::{first_changed, resume};
use crate::overhead::{CrownParams, CrownStages};

use super::demo::DemoWorld;
use super::jobs::Slot;
use super::matching_view::MatchOutcome;
use super::run_view::ShownRun;
use super::sim_view::SimOutcome;
use super::state::AppState;

/// A finished crown run: stages, the params they were computed with, wall time.
pub struct CrownRun {
    pub stages: Arc<CrownStages>,
    pub params: CrownParams,
    pub ms: f64,
}

/// A finished fit of the crown parameters to the labels; `applied` once the app's params
/// took its choice.
pub struct TuneRun {
    pub tuned: Tuned,
    pub applied: bool,
}

/// A finished stem run.
pub struct StemRun {
    pub stages: Arc<StemStages>,
    pub params: StemParams,
    pub ms: f64,
}

/// Loaded inputs and computed outputs; `generation` counts changes (texture caches key on it).
#[derive(Default)]
pub struct Data {
    pub raster: Option<Arc<Raster>>,
    pub cloud: Option<Arc<Cloud>>,
    pub map: Option<Arc<Constellation>>,
    pub stem_map: Option<Arc<StemMap>>,
    pub crowns: Option<CrownRun>,
    pub stems: Option<StemRun>,
    pub demo: Option<Arc<DemoWorld>>,
    pub fix: Option<MatchOutcome>,
    pub sim: Option<SimOutcome>,
    pub tune: Option<TuneRun>,
    /// A run opened from files (track.csv + submaps.csv); the Simulation view plays it.
    pub run: Option<ShownRun>,
    /// A `submaps.csv` that arrived before its `track.csv` (the web page reads dropped files in
    /// any order): added when the run is read.
    pub pending_submaps: Option<(PathBuf, Vec<u8>)>,
    pub generation: u64,
    /// Counts new rasters and new crown runs (the overhead texture keys on what it shows).
    pub raster_gen: u64,
    pub crowns_gen: u64,
    /// Messages for the status bar (errors name the file).
    pub log: Vec<String>,
    /// The last success message for the status bar (e.g. what was sent to Rerun).
    pub notice: Option<String>,
    pub jobs: Jobs,
}

/// One slot per kind of work.
#[derive(Default)]
pub struct Jobs {
    pub raster: Slot<Raster>,
    pub cloud: Slot<Cloud>,
    pub map: Slot<Constellation>,
    pub stem_map: Slot<StemMap>,
    pub crowns: Slot<CrownRun>,
    pub stems: Slot<StemRun>,
    pub demo: Slot<DemoWorld>,
    pub fix: Slot<MatchOutcome>,
    pub sim: Slot<SimOutcome>,
    pub run: Slot<ShownRun>,
    pub tune: Slot<Tuned>,
}

impl Jobs {
    /// Name and progress of every running job.
    pub fn running(&self) -> Vec<(&str, f32)> {
        [
            self.raster.status(),
            self.cloud.status(),
            self.map.status(),
            self.stem_map.status(),
            self.crowns.status(),
            self.stems.status(),
            self.demo.status(),
            self.fix.status(),
            self.sim.status(),
            self.run.status(),
            self.tune.status(),
        ]
        .into_iter()
        .flatten()
        .collect()
    }
    /// Cancels every job.
    pub fn cancel_all(&mut self) {
        self.raster.cancel();
        self.cloud.cancel();
        self.map.cancel();
        self.stem_map.cancel();
        self.crowns.cancel();
        self.stems.cancel();
        self.demo.cancel();
        self.fix.cancel();
        self.sim.cancel();
        self.run.cancel();
        self.tune.cancel();
    }
}

impl Data {
    /// Starts reading an orthophoto or CHM, with the canopy height model `height` on its grid
    /// beside it.
    pub fn open_ortho(&mut self, ctx: &egui::Context, path: &Path, height: Option<&Path>) {
        let (p, h) = (path.to_path_buf(), height.map(Path::to_path_buf));
        self.jobs
            .raster
            .start("read raster", ctx, move |_| crate::io::geotiff::read_raster_with_height(&p, h.as_deref()));
    }
    /// Starts reading a LAS/LAZ cloud.
    pub fn open_cloud(&mut self, ctx: &egui::Context, path: &Path) {
        let p = path.to_path_buf();
        self.jobs.cloud.start("read cloud", ctx, move |_| crate::io::cloud::read_cloud(&p));
    }
    /// Starts reading a constellation map.
    pub fn open_map(&mut self, ctx: &egui::Context, path: &Path) {
        let p = path.to_path_buf();
        self.jobs.map.start("read map", ctx, move |_| crate::io::maps::read_constellation(&p));
    }
    /// Starts reading a stem map.
    pub fn open_stem_map(&mut self, ctx: &egui::Context, path: &Path) {
        let p = path.to_path_buf();
        self.jobs.stem_map.start("read stems", ctx, move |_| crate::io::maps::read_stems(&p));
    }

    /// Starts reading a run's output folder (`track.csv`, and `submaps.csv` when present); `path`
    /// is the folder or its `track.csv`.
    #[cfg(not(target_arch = "wasm32"))]
    pub fn open_run(&mut self, ctx: &egui::Context, path: &Path) {
        let dir =
            if path.is_dir() { path.to_path_buf() } else { path.parent().unwrap_or(Path::new(".")).to_path_buf() };
        self.jobs.run.start("read run", ctx, move |_| {
            let playback = crate::run::playback::Playback::read(&dir)?;
            Ok(ShownRun { playback, source: dir.display().to_string() })
        });
    }
    /// Runs are opened from bytes in the browser ([`super::web`]).
    #[cfg(target_arch = "wasm32")]
    pub fn open_run(&mut self, _ctx: &egui::Context, path: &Path) {
        self.log.push(format!("{}: drop the run's track.csv and submaps.csv on the page", path.display()));
    }

    /// Adds a `submaps.csv` to the shown run now, or when the run has been read.
    pub fn add_submaps(&mut self, name: PathBuf, bytes: Vec<u8>) {
        self.pending_submaps = Some((name, bytes));
        if !self.jobs.run.busy() {
            self.add_pending_submaps();
        }
    }

    fn add_pending_submaps(&mut self) {
        let Some(run) = self.run.as_mut() else { return };
        let Some((name, bytes)) = self.pending_submaps.take() else { return };
        match run.playback.add_submaps(&name, &bytes) {
            Ok(()) => self.generation += 1,
            Err(e) => self.log.push(e.to_string()),
        }
    }

    /// Collects finished jobs and starts the stage runs that are out of date.
    pub fn tick(&mut self, ctx: &egui::Context, st: &mut AppState) {
        let gen = self.raster_gen;
        self.collect_inputs();
        if let Some(r) = self.raster.as_ref().filter(|_| self.raster_gen != gen) {
            follow_source(&mut st.crowns, r);
        }
        self.collect_runs();
        self.start_crowns(ctx, &st.crowns);
        self.start_stems(ctx, &st.stems);
    }

    fn note<T>(&mut self, r: Result<T, String>) -> Option<T> {
        match r {
            Ok(v) => {
                self.generation += 1;
                Some(v)
            }
            Err(e) => {
                self.log.push(e);
                None
            }
        }
    }

    fn collect_inputs(&mut self) {
        if let Some(r) = self.jobs.raster.poll() {
            if let Some(v) = self.note(r) {
                self.raster = Some(Arc::new(v));
                self.raster_gen += 1;
                self.crowns = None;
            }
        }
        if let Some(r) = self.jobs.cloud.poll() {
            if let Some(v) = self.note(r) {
                self.cloud = Some(Arc::new(v));
                self.stems = None;
            }
        }
        if let Some(r) = self.jobs.map.poll() {
            self.map = self.note(r).map(Arc::new).or(self.map.take());
        }
        if let Some(r) = self.jobs.stem_map.poll() {
            self.stem_map = self.note(r).map(Arc::new).or(self.stem_map.take());
        }
    }

    fn collect_runs(&mut self) {
        if let Some(r) = self.jobs.crowns.poll() {
            let new = self.note(r);
            self.crowns_gen += u64::from(new.is_some());
            self.crowns = new.or(self.crowns.take());
        }
        if let Some(r) = self.jobs.stems.poll() {
            self.stems = self.note(r).or(self.stems.take());
        }
        if let Some(r) = self.jobs.demo.poll() {
            self.demo = self.note(r).map(Arc::new).or(self.demo.take());
        }
        if let Some(r) = self.jobs.fix.poll() {
            self.fix = self.note(r).or(self.fix.take());
        }
        if let Some(r) = self.jobs.sim.poll() {
            self.sim = self.note(r).or(self.sim.take());
        }
        if let Some(r) = self.jobs.run.poll() {
            self.run = self.note(r).or(self.run.take());
            self.add_pending_submaps();
        }
        if let Some(r) = self.jobs.tune.poll() {
            self.tune = self.note(r).map(|tuned| TuneRun { tuned, applied: false }).or(self.tune.take());
        }
    }

    /// Starts fitting the crown parameters to the crown `labels` and `background` discs, from
    /// `p`, in at most `budget` runs (see [`crate::eval::tune`]), matched within the view's
    /// radius.
    pub fn start_tune(
        &mut self,
        ctx: &egui::Context,
        p: &CrownParams,
        labels: Vec<Disc>,
        background: Vec<Disc>,
        budget: usize,
    ) {
        let Some(raster) = self.raster.clone() else { return };
        let p = p.clone();
        self.jobs.tune.start("fit parameters", ctx, move |prog| {
            let tp = TuneParams { budget, max_dist_m: super::overhead_view::CROWN_MATCH_M, ..TuneParams::default() };
            let folds = split(&labels, tp.max_dist_m)?.with_background(&background);
            tune(&raster, &folds, &p, &tp, &|done, all| {
                prog.set(done as f64 / all.max(1) as f64);
                !prog.cancelled()
            })
        });
    }

    /// The parameters of a fit just finished, once, for the app's state.
    pub fn take_tuned(&mut self) -> Option<CrownParams> {
        let t = self.tune.as_mut().filter(|t| !t.applied)?;
        t.applied = true;
        Some(t.tuned.chosen.clone())
    }

    /// Starts a crown run when the raster or the params changed (resuming from the first
    /// changed stage); one run at a time, the next one starts when it ends.
    fn start_crowns(&mut self, ctx: &egui::Context, p: &CrownParams) {
        let Some(raster) = self.raster.clone() else { return };
        if self.jobs.crowns.busy() || self.jobs.raster.busy() {
            return;
        }
        let prev = match &self.crowns {
            Some(c) if c.params == *p => return,
            Some(c) => first_changed(&c.params, p).map(|s| (c.stages.clone(), s)),
            None => None,
        };
        let p = p.clone();
        self.jobs.crowns.start("crowns", ctx, move |_| {
            let t0 = Instant::now();
            let stages = match prev {
                Some((prev, from)) => resume(&raster, &p, &prev, from)?,
                None => crate::overhead::run(&raster, &p)?,
            };
            Ok(CrownRun { stages: Arc::new(stages), params: p, ms: t0.elapsed().as_secs_f64() * 1e3 })
        });
    }

    /// Starts a stem run when the cloud or the params changed.
    fn start_stems(&mut self, ctx: &egui::Context, p: &StemParams) {
        let Some(cloud) = self.cloud.clone() else { return };
        if self.jobs.stems.busy() || self.jobs.cloud.busy() {
            return;
        }
        if self.stems.as_ref().is_some_and(|s| s.params == *p) {
            return;
        }
        let p = p.clone();
        self.jobs.stems.start("stems", ctx, move |_| {
            let t0 = Instant::now();
            let stages = crate::lidar::run(&cloud, &p)?;
            Ok(StemRun { stages: Arc::new(stages), params: p, ms: t0.elapsed().as_secs_f64() * 1e3 })
        });
    }

    /// Whether any job runs or a stage run is out of date.
    pub fn busy(&self, st: &AppState) -> bool {
        let crowns_stale = self.raster.is_some() && self.crowns.as_ref().is_none_or(|c| c.params != st.crowns);
        let stems_stale = self.cloud.is_some() && self.stems.as_ref().is_none_or(|s| s.params != st.stems);
        !self.jobs.running().is_empty() || crowns_stale || stems_stale
    }

    /// The constellation to match against: the loaded map, else the crowns of the open image.
    pub fn constellation(&self) -> Option<Arc<Constellation>> {
        self.map.clone().or_else(|| self.crowns.as_ref().map(|c| Arc::new(c.stages.constellation.clone())))
    }

    /// The stem map to match: the loaded one, else the stems of the open cloud.
    pub fn stem_map_for_matching(&self) -> Option<Arc<StemMap>> {
        self.stem_map.clone().or_else(|| self.stems.as_ref().map(|s| Arc::new(s.stages.stems.clone())))
    }
}

/// Opens a dropped or chosen file by its extension; returns what it was taken for.
pub fn open_by_extension(
    data: &mut Data,
    st: &mut AppState,
    ctx: &egui::Context,
    path: PathBuf,
) -> Result<&'static str, String> {
    let ext = path.extension().and_then(|e| e.to_str()).unwrap_or("").to_ascii_lowercase();
    if path.is_dir() || path.file_name().is_some_and(|n| n == crate::run::playback::TRACK_CSV) {
        data.open_run(ctx, &path);
        st.files.run = Some(path);
        st.view = super::state::View::Simulation;
        return Ok("run");
    }
    let what = match ext.as_str() {
        "tif" | "tiff" => {
            data.open_ortho(ctx, &path, None);
            st.files.ortho = Some(path);
            st.files.height = None;
            "orthophoto"
        }
        "las" | "laz" => {
            data.open_cloud(ctx, &path);
            st.files.cloud = Some(path);
            "cloud"
        }
        "gpkg" | "geojson" | "json" | "csv" => {
            data.open_map(ctx, &path);
            st.files.map = Some(path);
            "constellation map"
        }
        _ => return Err(format!("{}: unknown file type (want .tif, .las/.laz, .csv/.geojson/.gpkg)", path.display())),
    };
    Ok(what)
}

/// A newly opened raster sets the crown source it needs: a one-band float raster (a CHM)
/// runs the CHM pipeline, an image of three or more bands the RGB one; `auto` stays.
pub fn follow_source(p: &mut CrownParams, r: &Raster) {
    use crate::overhead::{resolve_source, Source};
    if p.source != Source::Auto {
        p.source = resolve_source(r, Source::Auto);
    }
}
