//! A small stand-in app for the web build, until the inspection tool (`src/app/`) lands. It
//! proves the browser pipeline end to end with the library's own stages:
//!
//! 1. "Generate demo world": a small synthetic forest ([`crate::sim::world`]), its rendered
//!    orthophoto ([`crate::sim::render`]) and the crown pipeline ([`crate::overhead::run`]),
//!    one stage per frame ([`DemoJob::step`]) so the page never freezes.
//! 2. "Open GeoTIFF…" (file picker) or a file dropped on the page: the bytes are parsed by
//!    [`crate::io::geotiff::GeoTiff::from_bytes`] and the crown pipeline runs on the image.
//! 3. The result: crown count and the orthophoto with valid crowns in green, rejected in red.
//!
//! The page URL `index.html#demo` starts step 1 at once (the CI browser check uses it).

use std::path::{Path, PathBuf};
use std::sync::{Arc, Mutex};

use eframe::egui;
use web_time::Instant;

use crate::io::geotiff::{GeoTiff, Raster, SampleKind};
use crate::overhead::{self, render as pictures, CrownParams, CrownStages, Verdict};
use crate::raster::Grid;
use crate::sim::render::{render, Overhead, RenderParams};
use crate::sim::world::{World, WorldParams};
use crate::Result;

/// Side of the demo world, metres (about 300 x 300 pixels at the default 0.33 m).
pub const DEMO_SIZE_M: f64 = 100.0;
/// Largest side of the picture shown, pixels (keeps the texture small).
const MAX_PICTURE_PX: usize = 2048;

/// Where a [`DemoJob`] stands; each variant holds what the next stage needs.
enum Stage {
    World(Box<WorldParams>),
    Render(Box<World>),
    Crowns { raster: Raster, trees: Option<usize> },
    Done(DemoResult),
}

/// The finished job: counts and the overlay picture.
#[derive(Debug, Clone)]
pub struct DemoResult {
    /// What was processed ("demo world (seed 1)" or the file name).
    pub source: String,
    /// Trees in the synthetic world (None for an opened file).
    pub trees: Option<usize>,
    /// Crowns the classifier kept / all regions.
    pub valid_crowns: usize,
    pub regions: usize,
    /// The image with crowns tinted, row-major RGB.
    pub picture: Grid<[u8; 3]>,
    /// Milliseconds per stage, in order.
    pub timings_ms: Vec<(&'static str, f64)>,
}

/// A pipeline run split into stages, one per [`DemoJob::step`] call (one per frame).
pub struct DemoJob {
    stage: Option<Stage>,
    crown_params: CrownParams,
    timings_ms: Vec<(&'static str, f64)>,
    source: String,
}

impl DemoJob {
    /// A job that generates the demo world of `seed`, renders it and finds its crowns.
    pub fn demo_world(seed: u64) -> DemoJob {
        let world = WorldParams { seed, size_m: DEMO_SIZE_M, ..WorldParams::default() };
        DemoJob::starting(Stage::World(Box::new(world)), format!("demo world (seed {seed}, {DEMO_SIZE_M:.0} m)"))
    }

    /// A job that finds the crowns of a decoded raster (an opened GeoTIFF).
    pub fn raster(raster: Raster) -> DemoJob {
        let source = raster.path.display().to_string();
        DemoJob::starting(Stage::Crowns { raster, trees: None }, source)
    }

    fn starting(stage: Stage, source: String) -> DemoJob {
        DemoJob { stage: Some(stage), crown_params: CrownParams::default(), timings_ms: Vec::new(), source }
    }

    /// The name of the stage the next [`DemoJob::step`] runs (None when done).
    pub fn next_stage(&self) -> Option<&'static str> {
        match self.stage.as_ref()? {
            Stage::World(_) => Some("generating the world"),
            Stage::Render(_) => Some("rendering the orthophoto"),
            Stage::Crowns { .. } => Some("detecting crowns"),
            Stage::Done(_) => None,
        }
    }

    /// Runs one stage. Returns the result once the last stage has run.
    pub fn step(&mut self) -> Result<Option<&DemoResult>> {
        let stage = self.stage.take().expect("a DemoJob is never left without a stage");
        let t = Instant::now();
        let (name, next) = match stage {
            Stage::World(p) => ("world", Stage::Render(Box::new(World::generate(&p)?))),
            Stage::Render(w) => {
                let raster = ortho_raster(render(&w, &RenderParams::default())?);
                ("render", Stage::Crowns { raster, trees: Some(w.trees.len()) })
            }
            Stage::Crowns { raster, trees } => {
                let stages = overhead::run(&raster, &self.crown_params)?;
                ("crowns", Stage::Done(self.result(&raster, &stages, trees)))
            }
            done @ Stage::Done(_) => ("done", done),
        };
        if name != "done" {
            self.timings_ms.push((name, t.elapsed().as_secs_f64() * 1e3));
        }
        self.stage = Some(next);
        Ok(match &mut self.stage {
            Some(Stage::Done(r)) => {
                r.timings_ms = self.timings_ms.clone();
                Some(&*r)
            }
            _ => None,
        })
    }

    fn result(&self, raster: &Raster, s: &CrownStages, trees: Option<usize>) -> DemoResult {
        let valid = s.crowns.iter().filter(|c| c.verdict == Verdict::Valid).count();
        DemoResult {
            source: self.source.clone(),
            trees,
            valid_crowns: valid,
            regions: s.crowns.len(),
            picture: pictures::overlay(&base_picture(raster), s),
            timings_ms: Vec::new(),
        }
    }
}

/// The rendered orthophoto as an 8-bit RGB raster, as if read from its GeoTIFF.
fn ortho_raster(o: Overhead) -> Raster {
    let band = |k: usize| o.ortho.map(|p| p[k] as f32);
    let bands = vec![band(0), band(1), band(2)];
    Raster { bands, kind: SampleKind::U8, nodata: None, georef: o.georef, path: PathBuf::from("demo-ortho") }
}

/// The raster as a picture: RGB scaled to 8 bits, or a single band stretched to grey.
fn base_picture(r: &Raster) -> Grid<[u8; 3]> {
    if r.bands.len() < 3 {
        return pictures::scalar(&r.bands[0]);
    }
    let k = 255.0 / r.kind.full_scale();
    let (w, h) = (r.width(), r.height());
    let px = |i: usize, b: usize| (r.bands[b].data[i] * k).clamp(0.0, 255.0) as u8;
    Grid::from_vec(w, h, (0..w * h).map(|i| [px(i, 0), px(i, 1), px(i, 2)]).collect())
}

/// Parses a dropped or picked file: a GeoTIFF, read from its bytes.
pub fn open_bytes(name: &Path, bytes: Vec<u8>) -> Result<Raster> {
    GeoTiff::from_bytes(name, bytes)?.read_all()
}

/// Files read asynchronously (picker, drop) waiting for the next frame.
type Inbox = Arc<Mutex<Vec<(PathBuf, std::result::Result<Vec<u8>, String>)>>>;

/// The stand-in app: two buttons, a status line and the picture.
pub struct DemoApp {
    job: Option<DemoJob>,
    status: String,
    result: Option<(DemoResult, egui::TextureHandle)>,
    inbox: Inbox,
}

impl DemoApp {
    /// Creates the app; starts the demo world at once when the URL hash is `#demo` (web).
    pub fn new(cc: &eframe::CreationContext<'_>) -> Self {
        DemoApp {
            job: autostart(cc).then(|| DemoJob::demo_world(1)),
            status: "Generate the demo world, or open / drop a GeoTIFF orthophoto.".into(),
            result: None,
            inbox: Inbox::default(),
        }
    }

    /// Advances the running job by one stage and asks for the next frame.
    fn advance(&mut self, ctx: &egui::Context) {
        let Some(job) = self.job.as_mut() else { return };
        match job.step() {
            Ok(None) => {
                self.status = format!("{}…", job.next_stage().unwrap_or("finishing"));
                ctx.request_repaint();
            }
            Ok(Some(r)) => {
                let r = r.clone();
                log::info!("canopus demo: done: {}; {}", summary(&r), timings(&r));
                self.status = summary(&r);
                let tex = ctx.load_texture("result", colour_image(&r.picture), egui::TextureOptions::LINEAR);
                self.result = Some((r, tex));
                self.job = None;
            }
            Err(e) => self.fail(e.to_string()),
        }
    }

    fn fail(&mut self, msg: String) {
        log::error!("canopus demo: {msg}");
        self.status = format!("Error: {msg}");
        self.job = None;
    }

    /// Takes files that finished reading and starts a job on the first GeoTIFF.
    fn take_files(&mut self) {
        let files: Vec<_> = std::mem::take(&mut *self.inbox.lock().unwrap_or_else(|e| e.into_inner()));
        for (name, bytes) in files {
            match bytes.map_err(|e| format!("{}: {e}", name.display())).and_then(|b| {
                let n = b.len();
                open_bytes(&name, b).map(|r| (r, n)).map_err(|e| e.to_string())
            }) {
                Ok((raster, n)) => {
                    log::info!(
                        "canopus demo: opened {} ({n} bytes, {}x{})",
                        name.display(),
                        raster.width(),
                        raster.height()
                    );
                    self.job = Some(DemoJob::raster(raster));
                    self.status = format!("detecting crowns in {}…", name.display());
                }
                Err(e) => self.fail(e),
            }
        }
    }

    fn controls(&mut self, ui: &mut egui::Ui) {
        ui.horizontal(|ui| {
            let idle = self.job.is_none();
            if ui.add_enabled(idle, egui::Button::new("Generate demo world")).clicked() {
                self.job = Some(DemoJob::demo_world(1));
                self.status = "generating the world…".into();
            }
            #[cfg(target_arch = "wasm32")]
            if ui.add_enabled(idle, egui::Button::new("Open GeoTIFF…")).clicked() {
                pick_file(self.inbox.clone(), ui.ctx().clone());
            }
        });
        ui.label(&self.status);
    }
}

impl eframe::App for DemoApp {
    fn ui(&mut self, ui: &mut egui::Ui, _frame: &mut eframe::Frame) {
        let ctx = ui.ctx().clone();
        for f in ctx.input(|i| i.raw.dropped_files.clone()) {
            read_dropped(f, self.inbox.clone(), ctx.clone());
        }
        self.take_files();
        self.advance(&ctx);
        egui::CentralPanel::default().show(ui, |ui| {
            ui.heading("canopus: crowns in the browser");
            self.controls(ui);
            if let Some((r, tex)) = &self.result {
                ui.label(timings(r));
                let avail = ui.available_size();
                ui.add(egui::Image::new(tex).max_size(avail).maintain_aspect_ratio(true));
            }
        });
    }
}

/// True when the page URL ends in `#demo`.
#[cfg(target_arch = "wasm32")]
fn autostart(cc: &eframe::CreationContext<'_>) -> bool {
    cc.integration_info.web_info.location.hash.trim_start_matches('#') == "demo"
}

#[cfg(not(target_arch = "wasm32"))]
fn autostart(_cc: &eframe::CreationContext<'_>) -> bool {
    false
}

fn summary(r: &DemoResult) -> String {
    let trees = r.trees.map(|t| format!(" ({t} trees in the world)")).unwrap_or_default();
    format!("{}: {} crowns valid of {} regions{trees}", r.source, r.valid_crowns, r.regions)
}

fn timings(r: &DemoResult) -> String {
    let parts: Vec<String> = r.timings_ms.iter().map(|(n, ms)| format!("{n} {ms:.0} ms")).collect();
    format!("{} x {} px; {}", r.picture.width, r.picture.height, parts.join(", "))
}

/// The picture as an egui image, subsampled to at most [`MAX_PICTURE_PX`] a side.
fn colour_image(p: &Grid<[u8; 3]>) -> egui::ColorImage {
    let step = p.width.max(p.height).div_ceil(MAX_PICTURE_PX).max(1);
    let (w, h) = (p.width.div_ceil(step), p.height.div_ceil(step));
    let mut rgb = Vec::with_capacity(w * h * 3);
    for r in (0..p.height).step_by(step) {
        for c in (0..p.width).step_by(step) {
            rgb.extend_from_slice(p.get(c, r));
        }
    }
    egui::ColorImage::from_rgb([w, h], &rgb)
}

/// Reads a dropped file's bytes into the inbox (asynchronously in the browser).
fn read_dropped(f: egui::DroppedFileHandle, inbox: Inbox, ctx: egui::Context) {
    let name = PathBuf::from(f.path().file_name().unwrap_or(f.path().as_os_str()));
    #[cfg(target_arch = "wasm32")]
    wasm_bindgen_futures::spawn_local(async move {
        let bytes = f.bytes_async().await;
        deliver(&inbox, &ctx, name, bytes);
    });
    #[cfg(not(target_arch = "wasm32"))]
    deliver(&inbox, &ctx, name, f.bytes());
}

/// Opens the browser's file picker and reads the chosen file into the inbox.
#[cfg(target_arch = "wasm32")]
fn pick_file(inbox: Inbox, ctx: egui::Context) {
    wasm_bindgen_futures::spawn_local(async move {
        let dialog = rfd::AsyncFileDialog::new().add_filter("GeoTIFF", &["tif", "tiff"]);
        if let Some(h) = dialog.pick_file().await {
            let bytes = h.read().await;
            deliver(&inbox, &ctx, PathBuf::from(h.file_name()), Ok(bytes));
        }
    });
}

fn deliver(inbox: &Inbox, ctx: &egui::Context, name: PathBuf, bytes: std::result::Result<Vec<u8>, String>) {
    inbox.lock().unwrap_or_else(|e| e.into_inner()).push((name, bytes));
    ctx.request_repaint();
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn demo_job_runs_stage_by_stage_and_finds_crowns() {
        let mut job = DemoJob::demo_world(3);
        let mut stages = Vec::new();
        let result = loop {
            stages.push(job.next_stage().unwrap());
            if let Some(r) = job.step().unwrap() {
                break r.clone();
            }
        };
        assert_eq!(stages, ["generating the world", "rendering the orthophoto", "detecting crowns"]);
        assert!(job.next_stage().is_none());
        let trees = result.trees.unwrap();
        // The classifier keeps a good share of the trees (conifers dominate), never more crowns
        // than regions, and the picture covers the world at the render GSD.
        assert!(result.valid_crowns * 3 >= trees, "{} crowns for {trees} trees", result.valid_crowns);
        assert!(result.valid_crowns <= result.regions);
        let px = (DEMO_SIZE_M / RenderParams::default().gsd_m).ceil() as usize;
        assert_eq!((result.picture.width, result.picture.height), (px, px));
        assert_eq!(result.timings_ms.iter().map(|t| t.0).collect::<Vec<_>>(), ["world", "render", "crowns"]);
    }

    #[test]
    fn a_file_that_is_not_a_geotiff_is_an_error_naming_it() {
        let e = open_bytes(Path::new("notes.tif"), b"hello".to_vec()).unwrap_err().to_string();
        assert!(e.contains("notes.tif"), "{e}");
    }

    #[test]
    fn colour_image_is_subsampled_to_the_texture_limit() {
        let g = Grid::filled(MAX_PICTURE_PX * 2 + 1, 10, [1u8, 2, 3]);
        let im = colour_image(&g);
        assert_eq!(im.size, [MAX_PICTURE_PX + 1, 5]);
    }
}
