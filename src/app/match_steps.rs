//! Matching view, thesis mode: step through the grid starts and the ICP iterates of one.
//!
//! 1. The outcome carries a [`StartGrid`] (every start with its final E, no iterates).
//! 2. The user picks a start (slider, previous / next; by final E or in grid order) and an
//!    iterate; the iterates of that start come from [`StartGrid::trace`], computed once when
//!    the start changes and cached here (one start's trace at a time).
//! 3. The plot shows the stems moved by that iterate, its pairs (used by the next fit, or left
//!    out), the path of the iterates, every start position, and E.

use egui::Color32;
use egui_plot::{Line, MarkerShape, PlotPoint, Points, Text};

use crate::matching::trace::{Iterate, StartGrid, StartOrder};

const STEM: Color32 = Color32::from_rgb(255, 150, 0);
const PAIR: Color32 = Color32::from_rgb(255, 220, 120);
const LEFT_OUT: Color32 = Color32::from_rgb(120, 120, 120);
const START: Color32 = Color32::from_rgb(90, 170, 255);

/// The stepping controls' state and the cached trace of the chosen start.
#[derive(Default)]
pub struct MatchSteps {
    /// Draw the chosen iterate over the map.
    pub show: bool,
    pub order: StartOrder,
    /// Position of the chosen start in `order`.
    pub rank: usize,
    /// The chosen iterate; past the end means the last one.
    pub iteration: usize,
    /// (outcome generation, start index) -> its iterates.
    cached: Option<((u64, usize), Vec<Iterate>)>,
    /// E of the iterate drawn at the last frame.
    pub shown_error: Option<f64>,
    /// The start index shown at the last frame.
    pub shown_start: Option<usize>,
    initialised: bool,
}

impl MatchSteps {
    /// The side-panel controls; `generation` identifies the outcome `grid` belongs to.
    pub fn side(&mut self, ui: &mut egui::Ui, grid: Option<&StartGrid>, generation: u64) {
        ui.separator();
        ui.label("Grid starts and ICP iterations (thesis mode)");
        let Some(g) = grid.filter(|g| !g.is_empty()) else {
            ui.label("run thesis mode with a prior to step through its starts");
            self.shown_error = None;
            return;
        };
        if !self.initialised {
            self.initialised = true;
            self.show = true;
            self.iteration = usize::MAX;
        }
        ui.checkbox(&mut self.show, "show the chosen iterate");
        ui.horizontal(|ui| {
            ui.radio_value(&mut self.order, StartOrder::ByError, "by final E");
            ui.radio_value(&mut self.order, StartOrder::Grid, "grid order");
        });
        let n = g.len();
        self.rank = self.rank.min(n - 1);
        ui.horizontal(|ui| {
            if ui.button("< prev").clicked() {
                self.rank = self.rank.saturating_sub(1);
            }
            if ui.button("next >").clicked() {
                self.rank = (self.rank + 1).min(n - 1);
            }
            ui.add(egui::Slider::new(&mut self.rank, 0..=n - 1).text("start"));
        });
        let k = g.order(self.order)[self.rank];
        let o = &g.outcomes[k];
        ui.label(format!(
            "start #{k} of {n}: E {:.1} N {:.1} heading {:.0}°, final E {:.3} m",
            o.start.e,
            o.start.n,
            o.start.theta.to_degrees(),
            o.mean_error
        ));
        let count = self.trace_of(g, generation, k);
        let Some(last) = count.checked_sub(1) else { return };
        self.iteration = self.iteration.min(last);
        ui.horizontal(|ui| {
            if ui.button("|<").clicked() {
                self.iteration = 0;
            }
            if ui.button("<").clicked() {
                self.iteration = self.iteration.saturating_sub(1);
            }
            if ui.button(">").clicked() {
                self.iteration = (self.iteration + 1).min(last);
            }
            if ui.button(">|").clicked() {
                self.iteration = last;
            }
            ui.add(egui::Slider::new(&mut self.iteration, 0..=last).text("iteration"));
        });
        let Some(it) = self.cached.as_ref().and_then(|c| c.1.get(self.iteration)) else { return };
        let used = it.used.iter().filter(|u| **u).count();
        ui.label(format!(
            "iterate {} of {last}: E = {:.3} m, {used} of {} pairs in the next fit",
            self.iteration,
            it.mean_error,
            it.used.len()
        ));
        let e = it.mean_error;
        self.shown_error = Some(e);
        self.shown_start = Some(k);
    }

    /// Traces start `k` when the outcome or the start changed; the number of iterates.
    fn trace_of(&mut self, g: &StartGrid, generation: u64, k: usize) -> usize {
        let key = (generation, k);
        if self.cached.as_ref().map(|c| c.0) != Some(key) {
            self.cached = g.trace(k).map(|v| (key, v));
        }
        self.cached.as_ref().map_or(0, |c| c.1.len())
    }

    /// Draws the chosen iterate; false when there is nothing to draw.
    pub fn draw(&self, pui: &mut egui_plot::PlotUi, g: &StartGrid) -> bool {
        let Some((_, iterates)) = self.cached.as_ref().filter(|_| self.show) else { return false };
        let Some(it) = iterates.get(self.iteration.min(iterates.len().saturating_sub(1))) else { return false };
        let starts: Vec<[f64; 2]> = g.outcomes.iter().map(|o| [o.start.e, o.start.n]).collect();
        pui.points(Points::new("grid starts", starts).radius(1.5).color(START).allow_hover(false));
        let world: Vec<[f64; 2]> = g.stems.iter().map(|s| it.pose.apply(*s)).collect();
        for ((w, t), used) in world.iter().zip(&it.nearest).zip(&it.used) {
            if let Some(tree) = g.tree(*t) {
                let (name, c) = if *used { ("ICP pairs", PAIR) } else { ("pairs left out", LEFT_OUT) };
                pui.line(Line::new(name, vec![*w, tree]).color(c).allow_hover(false));
            }
        }
        let path: Vec<[f64; 2]> =
            iterates[..=self.iteration.min(iterates.len() - 1)].iter().map(|i| [i.pose.e, i.pose.n]).collect();
        pui.line(Line::new("ICP path", path).color(START).width(2.0).allow_hover(false));
        pui.points(Points::new("stems at iterate", world).radius(3.0).shape(MarkerShape::Square).color(STEM));
        let label = egui::RichText::new(format!("E = {:.3} m", it.mean_error)).color(STEM).strong();
        pui.text(Text::new("E at iterate", PlotPoint::new(it.pose.e, it.pose.n + 2.0), label));
        true
    }
}
