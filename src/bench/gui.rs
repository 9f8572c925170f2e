//! `canopus-bench gui`: the inspection tool driven headless (an `egui::Context` fed synthetic
//! input; layout + tessellation, no GPU), printing two figures:
//!
//! 1. slider-to-updated-view latency on an orthophoto: the green threshold is changed as the
//!    slider does, then frames run until the crowns of the new value are drawn (wall time),
//!    split into the stage run on the worker (`overhead::resume`) and the rest (frames while
//!    waiting, the frame that builds the new layer texture and draws the crowns);
//! 2. where a green-threshold change goes: thread CPU time of each stage it re-runs, called
//!    one after the other on this thread as `overhead::resume` calls them;
//! 3. frame time while panning a big cloud in the LiDAR view (pointer drags over the plot).

use std::path::PathBuf;
use std::time::{Duration, Instant};

use clap::Args;

use canopus::app::state::{AppState, Files, View};
use canopus::app::{CanopusApp, Launch};
use canopus::{Error, Result};

/// Window size of the headless frames.
const SIZE: [f32; 2] = [1280.0, 800.0];
/// Longest wait for a stage run.
const WAIT: Duration = Duration::from_secs(600);

/// Arguments of `canopus-bench gui`.
#[derive(Debug, Args)]
pub struct BenchGuiArgs {
    /// Orthophoto for the slider latency.
    #[arg(long, default_value = "../shared/data/DeepForest/OSBS_029.tif")]
    pub ortho: PathBuf,
    /// Cloud for the panning frame time (400 754 points).
    #[arg(long, default_value = "../shared/data/spanner/TLS_Clip.laz")]
    pub cloud: PathBuf,
    /// Slider moves to time.
    #[arg(long, default_value_t = 10)]
    pub moves: usize,
    /// Pan frames to time.
    #[arg(long, default_value_t = 200)]
    pub frames: usize,
}

/// A headless driver: one context, one app, frames on demand.
struct Driver {
    ctx: egui::Context,
    app: CanopusApp,
    t: f64,
}

impl Driver {
    fn new(files: Files, view: View) -> Driver {
        let app = CanopusApp::new(AppState::default(), &Launch { files, view: Some(view), screenshot: None });
        Driver { ctx: egui::Context::default(), app, t: 0.0 }
    }
    /// One frame with `events`; returns its wall time (ui + tessellation) in ms.
    fn frame(&mut self, events: Vec<egui::Event>) -> f64 {
        self.t += 1.0 / 60.0;
        let raw = egui::RawInput {
            screen_rect: Some(egui::Rect::from_min_size(egui::Pos2::ZERO, SIZE.into())),
            time: Some(self.t),
            events,
            ..Default::default()
        };
        let t0 = Instant::now();
        let app = &mut self.app;
        let mut out = self.ctx.run_ui(raw, |ui| app.ui(ui));
        let shapes = std::mem::take(&mut out.shapes);
        let _ = self.ctx.tessellate(shapes, out.pixels_per_point);
        // No renderer here: texture uploads are dropped (their cost is not in the figure).
        out.textures_delta.clear();
        t0.elapsed().as_secs_f64() * 1e3
    }
    fn settle(&mut self) -> Result<()> {
        let t0 = Instant::now();
        self.frame(vec![]);
        while self.app.busy() {
            if t0.elapsed() > WAIT {
                return Err(Error::Invalid(format!("bench gui: still busy after {WAIT:?}")));
            }
            std::thread::sleep(Duration::from_millis(1));
            self.frame(vec![]);
        }
        match self.app.data.log.first() {
            Some(e) => Err(Error::Invalid(e.clone())),
            None => Ok(()),
        }
    }
}

/// Runs both measurements and prints them.
pub fn run(a: BenchGuiArgs) -> Result<()> {
    for stage in [SliderStage::Green, SliderStage::Classify] {
        let (lat, job) = slider_latency(&a, stage)?;
        println!(
            "slider -> updated overhead view, {} ({} moves of {}): median {:.1} ms, max {:.1} ms (goal < 100 ms); \
             of which the stage run on the worker: median {:.1} ms",
            a.ortho.display(),
            lat.len(),
            stage.name(),
            median(&lat),
            lat.iter().copied().fold(0.0, f64::max),
            median(&job)
        );
    }
    stage_profile(&a)?;
    let (n, ft) = pan_frames(&a)?;
    println!(
        "panning the LiDAR top-down view, {} ({n} points, {} frames): median {:.2} ms, p95 {:.2} ms, max {:.2} ms (goal < 33 ms)",
        a.cloud.display(),
        ft.len(),
        median(&ft),
        percentile(&ft, 95.0),
        ft.iter().copied().fold(0.0, f64::max)
    );
    Ok(())
}

/// Which slider moves: the first stage (all stages after it re-run) or the last one.
#[derive(Clone, Copy)]
enum SliderStage {
    Green,
    Classify,
}

impl SliderStage {
    fn name(self) -> &'static str {
        match self {
            SliderStage::Green => "green.threshold (re-runs every stage after the green index)",
            SliderStage::Classify => "classify.max_eccentricity (re-runs the classifier only)",
        }
    }
    fn set(self, app: &mut CanopusApp, k: usize) {
        let c = &mut app.state.crowns;
        match self {
            SliderStage::Green => c.green.threshold = 10.0 + (k % 5) as f32 * 3.0 + 0.5,
            SliderStage::Classify => c.classify.max_eccentricity = 0.6 + (k % 5) as f64 * 0.07,
        }
    }
}

/// Wall time from a changed slider value to the first frame that shows crowns of that value,
/// and the time of the stage run itself (ms).
fn slider_latency(a: &BenchGuiArgs, stage: SliderStage) -> Result<(Vec<f64>, Vec<f64>)> {
    let mut d = Driver::new(Files { ortho: Some(a.ortho.clone()), ..Files::default() }, View::Overhead);
    d.settle()?;
    let (mut out, mut job) = (Vec::new(), Vec::new());
    for k in 0..a.moves {
        let t0 = Instant::now();
        stage.set(&mut d.app, k);
        d.settle()?;
        out.push(t0.elapsed().as_secs_f64() * 1e3);
        job.push(d.app.data.crowns.as_ref().map_or(f64::NAN, |c| c.ms));
    }
    Ok((out, job))
}

/// Thread CPU ms of one call.
fn cpu_ms<T>(f: impl FnOnce() -> T) -> (T, f64) {
    let t0 = super::usage::thread_cpu_secs();
    let v = f();
    (v, (super::usage::thread_cpu_secs() - t0) * 1e3)
}

/// Prints the CPU time of every stage a green-threshold change re-runs (median of 5 runs).
fn stage_profile(a: &BenchGuiArgs) -> Result<()> {
    use canopus::overhead::{binary, blur, classify, distance, green, merge, watershed, CrownParams};
    let r = canopus::io::geotiff::read_raster(&a.ortho)?;
    let mut p = CrownParams::default();
    p.green.threshold += 3.0;
    let px = r.georef.pixel_m;
    let scale = green::check_rgb(&r)?;
    let index = green::green_index(&r, scale, &p.green);
    let mut rows: Vec<(&str, Vec<f64>)> = Vec::new();
    let mut add = |name: &'static str, ms: f64| match rows.iter_mut().find(|(n, _)| *n == name) {
        Some((_, v)) => v.push(ms),
        None => rows.push((name, vec![ms])),
    };
    for _ in 0..5 {
        let (mask, t) = cpu_ms(|| green::green_mask(&index, &p.green));
        add("mask", t);
        let (grey, t) = cpu_ms(|| green::grey(&r, scale, &mask));
        add("grey", t);
        let (blurred, t) = cpu_ms(|| blur::blur(&grey, &p.blur, px));
        add("blur", t);
        let (bin, t) = cpu_ms(|| binary::binarize(&blurred, &grey, &mask, &p.binary));
        add("binary", t);
        let (cleaned, t) = cpu_ms(|| binary::remove_small(&bin, &p.binary, px));
        add("noise removal", t);
        let (dist, t) = cpu_ms(|| distance::distance_transform(&cleaned, px));
        add("EDT", t);
        let (surf, t) = cpu_ms(|| watershed::surface(&dist, &grey, &cleaned, &p.watershed, px));
        add("relief", t);
        let (markers, t) = cpu_ms(|| watershed::markers(&surf, &dist, &cleaned, &p.watershed, px));
        add("markers", t);
        let (labels, t) = cpu_ms(|| watershed::watershed(&surf, &cleaned, &markers, px));
        add("flood", t);
        let max_d_px = p.classify.max_diameter_m / px;
        let ((labels, markers), t) = cpu_ms(|| merge::merge(&labels, &surf, &markers, max_d_px, &p.merge));
        add("merge", t);
        let (_, t) = cpu_ms(|| {
            let mut c = classify::regions(&labels, markers.len(), &r.georef);
            classify::classify(&mut c, &p.classify);
            c
        });
        add("classify", t);
    }
    let parts: Vec<String> = rows.iter().map(|(n, v)| format!("{n} {:.1}", median(v))).collect();
    let total: f64 = rows.iter().map(|(_, v)| median(v)).sum();
    println!("green.threshold change, thread CPU ms per stage (median of 5): {} = {total:.1} ms", parts.join(", "));
    Ok(())
}

/// Frame times while dragging across the top-down plot.
fn pan_frames(a: &BenchGuiArgs) -> Result<(usize, Vec<f64>)> {
    let mut d = Driver::new(Files { cloud: Some(a.cloud.clone()), ..Files::default() }, View::Lidar);
    d.settle()?;
    let n = d.app.data.cloud.as_ref().map_or(0, |c| c.xyz.len());
    let start = egui::pos2(600.0, 400.0);
    d.frame(vec![egui::Event::PointerMoved(start)]);
    d.frame(vec![button(start, true)]);
    let mut times = Vec::with_capacity(a.frames);
    for k in 0..a.frames {
        let dx = 150.0 * ((k as f32) / 20.0).sin();
        let p = egui::pos2(start.x + dx, start.y + dx * 0.5);
        times.push(d.frame(vec![egui::Event::PointerMoved(p)]));
    }
    d.frame(vec![button(start, false)]);
    Ok((n, times))
}

fn button(pos: egui::Pos2, pressed: bool) -> egui::Event {
    egui::Event::PointerButton { pos, button: egui::PointerButton::Primary, pressed, modifiers: egui::Modifiers::NONE }
}

fn median(v: &[f64]) -> f64 {
    percentile(v, 50.0)
}

fn percentile(v: &[f64], q: f64) -> f64 {
    let mut s = v.to_vec();
    s.sort_by(f64::total_cmp);
    s.get(((s.len().saturating_sub(1)) as f64 * q / 100.0).round() as usize).copied().unwrap_or(f64::NAN)
}
