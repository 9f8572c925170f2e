//! The Simulation view's run player: a localized run frame by frame, the demo world's run
//! (the run pipeline over truth stems, [`super::sim_view`]) or a run that `canopus run` or
//! `canopus demo` wrote (`track.csv` + `submaps.csv`, opened from a file or dropped on the
//! web page).
//!
//! 1. Side panel: the frame slider, play / pause, the speed, and the frame's figures (state,
//!    submap size, errors of the track and of dead reckoning).
//! 2. Central panel: the map's trees, the true path, dead reckoning and the track up to the
//!    frame, the frame's submap (at its fix, else at the track) and its fix; below, the error
//!    against distance of the track and of dead reckoning with the frame marked.

use egui::Color32;
use egui_plot::{Legend, Line, MarkerShape, Plot, Points, VLine};

use crate::map::Constellation;
use crate::run::playback::{Playback, PlaybackFrame};

use super::matching_view::or_dash;

const TRUTH: Color32 = Color32::WHITE;
const DEAD_RECKONING: Color32 = Color32::from_rgb(255, 80, 80);
const TRACK: Color32 = Color32::from_rgb(80, 220, 255);
const SUBMAP: Color32 = Color32::from_rgb(255, 200, 60);
const MAP: Color32 = Color32::from_rgb(60, 140, 60);

/// A run to play and where it came from.
#[derive(Debug, Clone)]
pub struct ShownRun {
    /// The frames.
    pub playback: Playback,
    /// For the side panel: the file or the simulation it came from.
    pub source: String,
}

/// Where the player stands.
#[derive(Debug, Clone)]
pub struct RunPlayer {
    /// The shown frame (an index into the playback's frames); it starts past the end, at the
    /// last frame, so that a first look shows the whole run.
    pub frame: usize,
    /// Whether the frame advances by itself.
    pub playing: bool,
    /// Frames per second while playing.
    pub fps: f32,
    /// Time of the last advance, seconds.
    last: f64,
}

impl Default for RunPlayer {
    fn default() -> Self {
        RunPlayer { frame: usize::MAX, playing: false, fps: 20.0, last: 0.0 }
    }
}

impl RunPlayer {
    /// Advances while playing (once per UI frame); stops at the last frame.
    pub fn tick(&mut self, ctx: &egui::Context, frames: usize) {
        self.frame = self.frame.min(frames.saturating_sub(1));
        if !self.playing {
            return;
        }
        let now = ctx.input(|i| i.time);
        let step = 1.0 / f64::from(self.fps.max(1.0));
        if now - self.last >= step {
            self.last = now;
            self.frame += 1;
            if self.frame + 1 >= frames {
                self.frame = frames.saturating_sub(1);
                self.playing = false;
            }
        }
        ctx.request_repaint_after(std::time::Duration::from_secs_f64(step));
    }

    /// Side panel: the controls and the shown frame's figures.
    pub fn side(&mut self, ui: &mut egui::Ui, pb: &Playback, source: &str) {
        ui.strong(format!("Run: {source}"));
        let rmse = pb.rmse_m().map_or("-".into(), |v| format!("{v:.2}"));
        let fixed = pb.frames.iter().filter(|f| f.fix.is_some()).count();
        ui.label(format!("{} frames, {fixed} fixes, track RMSE {rmse} m", pb.frames.len()));
        let last = pb.frames.len().saturating_sub(1);
        self.frame = self.frame.min(last);
        ui.add(egui::Slider::new(&mut self.frame, 0..=last).text("frame"));
        ui.horizontal(|ui| {
            let label = if self.playing { "Pause" } else { "Play" };
            if ui.button(label).clicked() {
                if !self.playing && self.frame >= last {
                    self.frame = 0;
                }
                self.playing = !self.playing;
            }
            ui.add(egui::Slider::new(&mut self.fps, 1.0..=60.0).text("frames/s"));
        });
        if let Some(f) = pb.frames.get(self.frame) {
            frame_figures(ui, f);
        }
    }
}

fn frame_figures(ui: &mut egui::Ui, f: &PlaybackFrame) {
    let err = |v: Option<f64>| v.map_or("-".into(), |e| or_dash(e, 2));
    ui.label(format!("frame {}: {}, submap {} stems", f.frame, f.state.as_str(), f.n_submap));
    ui.label(format!("{} fix; {:.0} m travelled", if f.fix.is_some() { "a" } else { "no" }, f.distance_m));
    ui.label(format!("error: track {} m, dead reckoning {} m", err(f.error_m()), err(f.dead_reckoning_error_m())));
}

fn xy(p: Option<crate::matching::geom::Pose2>) -> Option<[f64; 2]> {
    p.map(|p| [p.e, p.n])
}

/// The paths up to frame `k`, its submap and its fix, over the map's trees.
pub fn paths_plot(ui: &mut egui::Ui, pb: &Playback, map: Option<&Constellation>, k: usize, height: f32) {
    let upto = &pb.frames[..(k + 1).min(pb.frames.len())];
    Plot::new("run_paths").data_aspect(1.0).height(height).legend(Legend::default()).show(ui, |pui| {
        if let Some(m) = map {
            let trees: Vec<[f64; 2]> = m.trees.iter().map(|t| [t.easting, t.northing]).collect();
            pui.points(Points::new("map trees", trees).radius(1.5).color(MAP).allow_hover(false));
        }
        let line =
            |pick: fn(&PlaybackFrame) -> Option<[f64; 2]>| -> Vec<[f64; 2]> { upto.iter().filter_map(pick).collect() };
        pui.line(Line::new("true path", line(|f| xy(f.truth))).color(TRUTH).width(2.0));
        pui.line(Line::new("dead reckoning", line(|f| xy(f.dead_reckoning))).color(DEAD_RECKONING).width(1.5));
        pui.line(Line::new("track", line(|f| xy(f.pose))).color(TRACK).width(2.0));
        if let Some(f) = upto.last() {
            pui.points(Points::new("submap", f.submap.clone()).radius(3.0).color(SUBMAP));
            if let Some(p) = xy(f.fix) {
                let cross = Points::new("fix", vec![p]).shape(MarkerShape::Cross).radius(7.0).color(TRACK);
                pui.points(cross);
            }
        }
    });
}

/// Error against distance, track and dead reckoning, with frame `k` marked.
pub fn error_plot(ui: &mut egui::Ui, pb: &Playback, k: usize, height: f32) {
    let series = |err: fn(&PlaybackFrame) -> Option<f64>| -> Vec<[f64; 2]> {
        pb.frames.iter().filter_map(|f| Some([f.distance_m, err(f)?])).collect()
    };
    ui.label("error against distance travelled (m)");
    Plot::new("run_errors").height(height).legend(Legend::default()).show(ui, |pui| {
        pui.line(Line::new("dead reckoning", series(PlaybackFrame::dead_reckoning_error_m)).color(DEAD_RECKONING));
        pui.line(Line::new("track", series(PlaybackFrame::error_m)).color(TRACK));
        if let Some(f) = pb.frames.get(k) {
            pui.vline(VLine::new("frame", f.distance_m).color(SUBMAP));
        }
    });
}
