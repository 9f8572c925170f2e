//! `--screenshot OUT.png`: wait until the view's stages are done, capture the window, write
//! the PNG, close. The outcome is read by the caller after the event loop ends.

use std::path::PathBuf;
use std::sync::{Arc, Mutex};
use web_time::Instant;

/// Frames the app must be idle before the capture (layout settles, textures upload).
const IDLE_FRAMES: u32 = 8;
/// Give up after this long.
const TIMEOUT_S: f64 = 600.0;

/// The outcome slot shared with the caller.
pub type Outcome = Arc<Mutex<Option<Result<(), String>>>>;

/// State of one screenshot request.
pub struct Screenshot {
    pub out: PathBuf,
    pub outcome: Outcome,
    idle: u32,
    requested: bool,
    started: Instant,
}

impl Screenshot {
    pub fn new(out: PathBuf, outcome: Outcome) -> Screenshot {
        Screenshot { out, outcome, idle: 0, requested: false, started: Instant::now() }
    }

    /// Called every frame with whether the view is still computing.
    pub fn tick(&mut self, ctx: &egui::Context, busy: bool, errors: &[String]) {
        ctx.request_repaint();
        if let Some(_done) = self.outcome.lock().ok().and_then(|o| o.clone()) {
            ctx.send_viewport_cmd(egui::ViewportCommand::Close);
            return;
        }
        if self.requested {
            return;
        }
        if self.started.elapsed().as_secs_f64() > TIMEOUT_S {
            self.finish(Err(format!("screenshot: the view was still computing after {TIMEOUT_S} s")));
            return;
        }
        self.idle = if busy { 0 } else { self.idle + 1 };
        if self.idle >= IDLE_FRAMES {
            self.request(ctx, errors.to_vec());
        }
    }

    fn finish(&self, r: Result<(), String>) {
        if let Ok(mut o) = self.outcome.lock() {
            *o = Some(r);
        }
    }

    fn request(&mut self, ctx: &egui::Context, errors: Vec<String>) {
        self.requested = true;
        let (out, outcome, ctx2) = (self.out.clone(), self.outcome.clone(), ctx.clone());
        ctx.request_screenshot(move |img| {
            let mut r = save_png(&out, &img);
            if r.is_ok() && !errors.is_empty() {
                r = Err(format!("wrote {} but the view had errors: {}", out.display(), errors.join("; ")));
            }
            if let Ok(mut o) = outcome.lock() {
                *o = Some(r);
            }
            ctx2.request_repaint();
        });
    }
}

/// Writes an egui image as PNG.
pub fn save_png(path: &std::path::Path, img: &egui::ColorImage) -> Result<(), String> {
    let [w, h] = img.size;
    let bytes: Vec<u8> = img.pixels.iter().flat_map(|c| c.to_array()).collect();
    let buf = image::RgbaImage::from_raw(w as u32, h as u32, bytes)
        .ok_or_else(|| format!("{}: bad screenshot buffer {w}x{h}", path.display()))?;
    buf.save(path).map_err(|e| format!("{}: cannot write PNG: {e}", path.display()))
}
