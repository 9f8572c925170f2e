//! Overhead view: the orthophoto or any stage grid, crowns (valid green, rejected red with the
//! reason), centroids, hand-labelled crowns, the CrownParams sliders and a click inspector.

use egui::Color32;
use egui_plot::{Line, MarkerShape, Plot, PlotImage, PlotPoint, Points, Text};

use crate::eval::tune::{Tuned, MIN_LABELS};
use crate::io::geotiff::Raster;
use crate::overhead::{Crown, CrownStages, Verdict};

use super::data::Data;
use super::images::{grey_image, labels_image, mask_image, raster_image, scalar_image, TextureCache};
use super::labels::{Label, LabelKind, Labels, CROWN_RADIUS_M};
use super::plot_util::{circle, pick_and_drag, score_line, PickResult};
use super::state::{AppState, OverheadLayer};

/// The outcome of a fit in one line: held-out and train F1 before and after (and, for a
/// CHM, the plain local-maximum filter's).
pub fn fit_summary(t: &Tuned) -> String {
    let (a, b) = (t.start(), &t.trials[t.best]);
    let head = format!("fit of {} settings: held-out F1 {:.3}", t.trials.len(), a.test.f1);
    let line = if t.kept_start {
        format!("{head}, kept (the best on train, {:.3}, scores {:.3} held out)", b.train.f1, b.test.f1)
    } else {
        format!("{head} -> {:.3} (train {:.3} -> {:.3})", b.test.f1, a.train.f1, b.train.f1)
    };
    match &t.baseline {
        Some(l) => format!("{line}; local maxima within {} m: held-out {:.3}", l.radius_m, l.test.f1),
        None => line,
    }
}

/// Distance within which a predicted crown counts as a labelled one (m).
pub const CROWN_MATCH_M: f64 = 2.0;
/// Rejected crowns are drawn in this colour.
const REJECTED: Color32 = Color32::from_rgb(230, 40, 40);
const VALID: Color32 = Color32::from_rgb(40, 220, 60);
const LABEL: Color32 = Color32::from_rgb(0, 200, 255);
/// Background strokes are drawn in this colour.
const BACKGROUND: Color32 = Color32::from_rgb(255, 150, 0);
/// Radius of a background disc, and the spacing of the discs a stroke lays (m).
pub const BACKGROUND_RADIUS_M: f64 = 1.0;

/// Caches and transient UI state of the view.
#[derive(Default)]
pub struct OverheadView {
    tex: TextureCache,
    /// Label of the crown last clicked.
    pub inspected: Option<u32>,
    drag: Option<usize>,
    /// World coordinate under the pointer.
    pub pointer: Option<(f64, f64)>,
    /// Screen rectangle of the plot at the last frame.
    pub plot_rect: Option<egui::Rect>,
    /// "Fit parameters to my labels" was clicked (the app starts the job).
    pub want_tune: bool,
    /// Label clicks and strokes mark background (no canopy) instead of crowns.
    pub background: bool,
    /// A background stroke is being drawn.
    painting: bool,
}

impl OverheadView {
    /// The side panel with layers and parameters.
    pub fn side(&mut self, ui: &mut egui::Ui, st: &mut AppState, data: &Data, labels: &mut Labels) {
        ui.heading("Overhead");
        egui::ComboBox::from_label("layer").selected_text(st.layer.title()).show_ui(ui, |ui| {
            for l in OverheadLayer::ALL {
                ui.selectable_value(&mut st.layer, l, l.title());
            }
        });
        ui.horizontal_wrapped(|ui| {
            ui.checkbox(&mut st.overlays.valid, "valid");
            ui.checkbox(&mut st.overlays.rejected, "rejected");
            ui.checkbox(&mut st.overlays.centroids, "centroids");
            ui.checkbox(&mut st.overlays.labels, "labels");
        });
        if data.raster.as_ref().is_some_and(|r| r.height.is_some()) {
            let name = st.files.height.as_ref().and_then(|h| h.file_name());
            let name = name.map_or("a CHM".into(), |n| n.to_string_lossy().into_owned());
            ui.label(format!("height beside it: {name} (read by a classifier trained with it)"));
        }
        if let Some(c) = &data.crowns {
            let n_valid = c.stages.constellation.trees.len();
            ui.label(format!("crowns: {n_valid} valid of {} regions ({:.0} ms)", c.stages.crowns.len(), c.ms));
            egui::CollapsingHeader::new("stage times").id_salt("crown_stage_times").show(ui, |ui| {
                for (stage, ms) in &c.stages.times.stages {
                    ui.label(format!("{stage}: {ms:.1} ms"));
                }
            });
            let pred: Vec<(f64, f64)> = c.stages.constellation.trees.iter().map(|t| (t.easting, t.northing)).collect();
            ui.label(score_line(&pred, &labels.points(LabelKind::Crown), CROWN_MATCH_M));
        }
        self.fit_ui(ui, st, data, labels);
        self.inspector(ui, data);
        super::labels::selected_ui(ui, labels);
        ui.separator();
        ui.label("CrownParams");
        let was = st.crowns.green.clone();
        super::params_ui::params_ui(ui, "crown_params", &mut st.crowns);
        st.crowns.green.follow_stage(&was);
    }

    /// "Fit parameters to my labels": the button, its budget, progress and the outcome.
    fn fit_ui(&mut self, ui: &mut egui::Ui, st: &mut AppState, data: &Data, labels: &Labels) {
        let n = labels.points(LabelKind::Crown).len();
        ui.horizontal(|ui| {
            ui.label("label");
            ui.radio_value(&mut self.background, false, "crowns");
            ui.radio_value(&mut self.background, true, "background")
                .on_hover_text("drag across ground, grass or road: discs the canopy classifier learns as not canopy");
            ui.label(format!("({} background)", labels.points(LabelKind::Background).len()));
        });
        ui.horizontal(|ui| {
            let ok = data.raster.is_some() && n >= MIN_LABELS && !data.jobs.tune.busy();
            let b = ui
                .add_enabled(ok, egui::Button::new("Fit parameters to my labels"))
                .on_hover_text(
                    "search the crown parameters for the best F1 on half the labels, checked on the other half",
                )
                .on_disabled_hover_text(format!(
                    "needs an orthophoto or CHM and {MIN_LABELS} or more crown labels ({n} now)"
                ));
            self.want_tune |= b.clicked();
            ui.add(egui::DragValue::new(&mut st.tune_budget.0).range(10..=5000).prefix("budget "));
        });
        if let Some((_, f)) = data.jobs.tune.status() {
            ui.add(egui::ProgressBar::new(f).text(format!("fitting: {:.0} %", f * 100.0)));
        }
        if let Some(t) = &data.tune {
            ui.label(fit_summary(&t.tuned));
        }
    }

    fn inspector(&self, ui: &mut egui::Ui, data: &Data) {
        let Some(c) = data.crowns.as_ref().zip(self.inspected).and_then(|(c, l)| crown_by_label(&c.stages, l)) else {
            return;
        };
        ui.group(|ui| {
            ui.label(format!("crown #{}: {}", c.label, verdict_text(c.verdict)));
            ui.label(format!(
                "diameter {:.2} m, eccentricity {:.2}, area {:.1} m²",
                c.diameter_m, c.eccentricity, c.area_m2
            ));
            ui.label(format!("E {:.2}  N {:.2}", c.easting, c.northing));
        });
    }

    /// The plot.
    pub fn central(&mut self, ui: &mut egui::Ui, st: &AppState, data: &Data, labels: &mut Labels) {
        let Some(raster) = data.raster.clone() else {
            ui.centered_and_justified(|ui| {
                ui.label("Open an orthophoto or CHM (File menu, drag and drop, or --ortho).")
            });
            return;
        };
        let stages = data.crowns.as_ref().map(|c| c.stages.clone());
        // The image layer depends on the raster only: a new crown run does not rebuild it.
        let stage_gen = if st.layer == OverheadLayer::Image { 0 } else { data.crowns_gen };
        let key = ((data.raster_gen << 32) | stage_gen, st.layer as u32);
        let tex =
            self.tex.get(ui.ctx(), "overhead", key, || layer_image(&raster, stages.as_deref(), st.layer)).cloned();
        let (centre, size) = image_placement(&raster);
        let label_mode = st.label_mode;
        let resp = Plot::new("overhead_plot")
            .data_aspect(1.0)
            .legend(egui_plot::Legend::default())
            .allow_drag(!label_mode)
            .show(ui, |pui| {
                if let Some(t) = &tex {
                    pui.image(PlotImage::new("image", t.id(), centre, size));
                }
                if let Some(s) = &stages {
                    draw_crowns(pui, s, st);
                }
                if st.overlays.labels {
                    draw_labels(pui, labels, LabelKind::Background);
                    draw_labels(pui, labels, LabelKind::Crown);
                }
                pui.pointer_coordinate()
            });
        self.pointer = resp.inner.map(|p| (p.x, p.y));
        self.plot_rect = Some(resp.response.rect);
        let (kind, radius_m) = if self.background {
            (LabelKind::Background, BACKGROUND_RADIUS_M)
        } else {
            (LabelKind::Crown, CROWN_RADIUS_M)
        };
        let pick = pick_and_drag(&resp.response, self.pointer, label_mode, labels, kind, &mut self.drag, radius_m);
        if label_mode && kind == LabelKind::Background {
            self.paint(&resp.response, labels);
        }
        match pick {
            PickResult::Add(x, y) => labels.add(Label { kind, x, y, radius_m }),
            PickResult::Inspect(x, y) => self.inspected = label_at(&raster, stages.as_deref(), x, y),
            PickResult::None => {}
        }
    }
}

impl OverheadView {
    /// A drag that starts off every label paints a background stroke: a disc each
    /// [`BACKGROUND_RADIUS_M`] along the pointer's path.
    fn paint(&mut self, resp: &egui::Response, labels: &mut Labels) {
        if resp.drag_started() {
            self.painting = self.drag.is_none();
        }
        if resp.drag_stopped() {
            self.painting = false;
        }
        let Some((x, y)) = self.pointer.filter(|_| self.painting && resp.dragged()) else { return };
        if labels.nearest(LabelKind::Background, x, y, BACKGROUND_RADIUS_M).is_none() {
            labels.add(Label { kind: LabelKind::Background, x, y, radius_m: BACKGROUND_RADIUS_M });
        }
    }
}

/// Centre and size (metres) of the raster in map coordinates (north-up).
fn image_placement(r: &Raster) -> (PlotPoint, egui::Vec2) {
    let g = &r.georef;
    let (x0, y0) = g.to_map(0.0, 0.0);
    let (x1, y1) = g.to_map(r.width() as f64, r.height() as f64);
    let centre = PlotPoint::new((x0 + x1) / 2.0, (y0 + y1) / 2.0);
    (centre, egui::vec2((x1 - x0).abs() as f32, (y1 - y0).abs() as f32))
}

/// The image of the chosen layer (falls back to the raster while stages are missing).
fn layer_image(r: &Raster, s: Option<&CrownStages>, layer: OverheadLayer) -> Option<egui::ColorImage> {
    let Some(s) = s else { return Some(raster_image(r)) };
    Some(match layer {
        OverheadLayer::Image => raster_image(r),
        OverheadLayer::VegetationIndex => s.green_index.as_ref().map_or_else(|| grey_image(&s.grey), scalar_image),
        OverheadLayer::GreenMask => mask_image(&s.mask),
        OverheadLayer::Grey => grey_image(&s.grey),
        OverheadLayer::Blurred => grey_image(&s.blurred),
        OverheadLayer::Binary => mask_image(&s.binary),
        OverheadLayer::Cleaned => mask_image(&s.cleaned),
        OverheadLayer::Distance => s.distance.as_ref().map_or_else(|| grey_image(&s.blurred), scalar_image),
        OverheadLayer::Relief => s.relief.as_ref().map_or_else(|| grey_image(&s.blurred), scalar_image),
        OverheadLayer::Watershed => labels_image(&s.labels),
    })
}

fn draw_crowns(pui: &mut egui_plot::PlotUi, s: &CrownStages, st: &AppState) {
    for c in &s.crowns {
        let valid = c.verdict == Verdict::Valid;
        if (valid && !st.overlays.valid) || (!valid && !st.overlays.rejected) {
            continue;
        }
        let (name, colour) = if valid { ("valid crowns", VALID) } else { ("rejected crowns", REJECTED) };
        pui.line(Line::new(name, circle(c.easting, c.northing, c.diameter_m / 2.0)).color(colour).allow_hover(false));
        if !valid {
            let reason = verdict_text(c.verdict).trim_start_matches("rejected: ");
            let text = egui::RichText::new(reason).color(REJECTED).small();
            pui.text(Text::new("rejected crowns", PlotPoint::new(c.easting, c.northing + c.diameter_m / 2.0), text));
        }
    }
    if st.overlays.centroids {
        let pts: Vec<[f64; 2]> = s.crowns.iter().map(|c| [c.easting, c.northing]).collect();
        pui.points(
            Points::new("centroids", pts).shape(MarkerShape::Plus).radius(4.0).color(Color32::WHITE).allow_hover(false),
        );
    }
}

/// Draws the labels of `kind` as circles, cyan (background orange; the selected one thicker).
pub fn draw_labels(pui: &mut egui_plot::PlotUi, labels: &Labels, kind: LabelKind) {
    let (name, colour) = if kind == LabelKind::Background { ("background", BACKGROUND) } else { ("labels", LABEL) };
    for (i, l) in labels.items.iter().enumerate().filter(|(_, l)| l.kind == kind) {
        let w = if labels.selected == Some(i) { 3.0 } else { 1.5 };
        pui.line(Line::new(name, circle(l.x, l.y, l.radius_m)).color(colour).width(w).allow_hover(false));
    }
    let pts: Vec<[f64; 2]> = labels.items.iter().filter(|l| l.kind == kind).map(|l| [l.x, l.y]).collect();
    pui.points(Points::new(name, pts).shape(MarkerShape::Cross).radius(5.0).color(colour).allow_hover(false));
}

/// The watershed label under a map coordinate.
fn label_at(r: &Raster, s: Option<&CrownStages>, x: f64, y: f64) -> Option<u32> {
    let s = s?;
    let (c, row) = r.georef.from_map(x, y)?;
    if c < 0.0 || row < 0.0 || c as usize >= s.labels.width || row as usize >= s.labels.height {
        return None;
    }
    Some(*s.labels.get(c as usize, row as usize)).filter(|l| *l > 0)
}

/// The crown with watershed label `l`.
pub fn crown_by_label(s: &CrownStages, l: u32) -> Option<&Crown> {
    s.crowns.iter().find(|c| c.label == l)
}

/// The classifier verdict in words (the rejection reason).
pub fn verdict_text(v: Verdict) -> &'static str {
    match v {
        Verdict::Valid => "valid",
        Verdict::TooSmall => "rejected: too small",
        Verdict::TooLarge => "rejected: too large",
        Verdict::TooEccentric => "rejected: too eccentric",
    }
}
