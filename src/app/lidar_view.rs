//! LiDAR view: the cloud top-down (coloured by height, class or height above ground) as one
//! cached texture, so pan/zoom costs one textured quad however many points; the DTM; stems;
//! the breast-height slice with fitted circles and rejected candidates by reason; labels.

use egui::{Color32, ColorImage};
use egui_plot::{Line, MarkerShape, Plot, PlotImage, PlotPoint, Points};

use crate::io::cloud::Cloud;
use crate::lidar::reject::RejectReason;
use crate::lidar::StemStages;

use super::data::Data;
use super::images::{finite_range, ramp, scalar_image, TextureCache};
use super::labels::{Label, LabelKind, Labels, STEM_RADIUS_M};
use super::overhead_view::draw_labels;
use super::plot_util::{circle, pick_and_drag, score_line, PickResult};
use super::state::{AppState, ColourBy};

/// Longest side of the top-down texture, pixels.
const TOPDOWN_PX: usize = 1024;
/// Most slice points drawn (decimated evenly beyond).
const MAX_SLICE_POINTS: usize = 20_000;
/// Distance within which a detected stem counts as a labelled one (m).
pub const STEM_MATCH_M: f64 = 0.5;
/// Pick radius for stem labels (m).
const STEM_PICK_M: f64 = 0.5;
/// Candidate circles larger than this (m) are not drawn (they would dwarf the slice).
const MAX_DRAWN_RADIUS_M: f64 = 2.0;
const STEM: Color32 = Color32::from_rgb(255, 60, 200);

/// A rasterised top-down view and where it sits (absolute coordinates).
pub struct TopDown {
    pub image: ColorImage,
    pub x0: f64,
    pub y0: f64,
    pub cell_m: f64,
}

/// Caches and transient state of the view.
#[derive(Default)]
pub struct LidarView {
    tex: TextureCache,
    dtm_tex: TextureCache,
    drag: Option<usize>,
    place: Option<(f64, f64, f64)>,
    pub pointer: Option<(f64, f64)>,
    /// Stems drawn in the top-down plot at the last frame.
    pub drawn_stems: usize,
}

impl LidarView {
    /// Side panel: colouring, overlays, counts, StemParams sliders.
    pub fn side(&mut self, ui: &mut egui::Ui, st: &mut AppState, data: &Data, labels: &mut Labels) {
        ui.heading("LiDAR");
        egui::ComboBox::from_label("colour by").selected_text(st.colour.title()).show_ui(ui, |ui| {
            for c in ColourBy::ALL {
                ui.selectable_value(&mut st.colour, c, c.title());
            }
        });
        ui.horizontal(|ui| {
            ui.checkbox(&mut st.overlays.dtm, "DTM");
            ui.checkbox(&mut st.overlays.slice, "slice");
            ui.checkbox(&mut st.overlays.labels, "labels");
        });
        if let Some(c) = &data.cloud {
            ui.label(format!("{} points", c.xyz.len()));
        }
        if let Some(s) = &data.stems {
            let rejected = s.stages.candidates.iter().filter(|c| c.reason.is_some()).count();
            ui.label(format!("stems: {} ({rejected} candidates rejected, {:.0} ms)", s.stages.stems.stems.len(), s.ms));
            let pred: Vec<(f64, f64)> = s.stages.stems.stems.iter().map(|s| (s.x, s.y)).collect();
            ui.label(score_line(&pred, &labels.points(LabelKind::Stem), STEM_MATCH_M));
            reason_legend(ui);
        }
        super::labels::selected_ui(ui, labels);
        ui.separator();
        ui.label("StemParams");
        super::params_ui::params_ui(ui, "stem_params", &mut st.stems);
    }

    /// Top-down plot (left) and slice plot (right).
    pub fn central(&mut self, ui: &mut egui::Ui, st: &AppState, data: &Data, labels: &mut Labels) {
        let Some(cloud) = data.cloud.clone() else {
            ui.centered_and_justified(|ui| ui.label("Open a LAS/LAZ cloud (File menu, drag and drop, or --cloud)."));
            return;
        };
        let stages = data.stems.as_ref().map(|s| s.stages.clone());
        let w = ui.available_width();
        ui.horizontal_top(|ui| {
            ui.allocate_ui(egui::vec2(w * 0.6, ui.available_height()), |ui| {
                self.topdown(ui, st, data.generation, &cloud, stages.as_deref(), labels)
            });
            ui.allocate_ui(egui::vec2(w * 0.38, ui.available_height()), |ui| {
                slice_plot(ui, &cloud, stages.as_deref(), st.overlays.slice)
            });
        });
    }

    fn topdown(
        &mut self,
        ui: &mut egui::Ui,
        st: &AppState,
        generation: u64,
        cloud: &Cloud,
        s: Option<&StemStages>,
        labels: &mut Labels,
    ) {
        let key = (generation, st.colour as u32);
        let mut place = self.place;
        let tex = self
            .tex
            .get(ui.ctx(), "topdown", key, || {
                let td = topdown(cloud, s, st.colour);
                place = Some((td.x0, td.y0, td.cell_m));
                Some(td.image)
            })
            .cloned();
        self.place = place;
        let dtm = st.overlays.dtm.then(|| self.dtm_texture(ui.ctx(), generation, cloud, s)).flatten();
        let label_mode = st.label_mode;
        let place = self.place;
        let resp = Plot::new("lidar_topdown")
            .data_aspect(1.0)
            .legend(egui_plot::Legend::default())
            .allow_drag(!label_mode)
            .show(ui, |pui| {
                if let (Some(t), Some((x0, y0, cell))) = (&tex, place) {
                    let sz = t.size();
                    let (w, h) = (sz[0] as f64 * cell, sz[1] as f64 * cell);
                    pui.image(PlotImage::new(
                        "cloud",
                        t.id(),
                        PlotPoint::new(x0 + w / 2.0, y0 + h / 2.0),
                        [w as f32, h as f32],
                    ));
                }
                if let Some((t, c, size)) = &dtm {
                    pui.image(PlotImage::new("DTM", t.id(), *c, *size));
                }
                let drawn = s.map_or(0, |s| draw_stems(pui, s));
                if st.overlays.labels {
                    draw_labels(pui, labels, LabelKind::Stem);
                }
                (pui.pointer_coordinate(), drawn)
            });
        self.pointer = resp.inner.0.map(|p| (p.x, p.y));
        self.drawn_stems = resp.inner.1;
        let pick = pick_and_drag(
            &resp.response,
            self.pointer,
            label_mode,
            labels,
            LabelKind::Stem,
            &mut self.drag,
            STEM_PICK_M,
        );
        if let PickResult::Add(x, y) = pick {
            labels.add(Label { kind: LabelKind::Stem, x, y, radius_m: STEM_RADIUS_M });
        }
    }

    fn dtm_texture(
        &mut self,
        ctx: &egui::Context,
        generation: u64,
        cloud: &Cloud,
        s: Option<&StemStages>,
    ) -> Option<(egui::TextureHandle, PlotPoint, egui::Vec2)> {
        let d = s?.ground.dtm.as_ref()?;
        let tex = self.dtm_tex.get(ctx, "dtm", (generation, 0), || {
            // DTM rows run north from y0; image rows run south from the top.
            let mut z = crate::raster::Grid::filled(d.nx, d.ny, f32::NAN);
            for j in 0..d.ny {
                for i in 0..d.nx {
                    *z.get_mut(i, d.ny - 1 - j) = d.z[j * d.nx + i];
                }
            }
            Some(scalar_image(&z))
        })?;
        let o = cloud.origin;
        let (w, h) = (d.nx as f64 * d.cell_m, d.ny as f64 * d.cell_m);
        let c = PlotPoint::new(o[0] + d.x0 + w / 2.0, o[1] + d.y0 + h / 2.0);
        Some((tex.clone(), c, egui::vec2(w as f32, h as f32)))
    }
}

/// Colour of a candidate: accepted magenta, each rejection reason its own colour.
pub fn reason_colour(r: Option<RejectReason>) -> Color32 {
    match r {
        None => STEM,
        Some(RejectReason::TooFewPoints) => Color32::from_rgb(120, 120, 120),
        Some(RejectReason::NoCircle) => Color32::from_rgb(90, 90, 200),
        Some(RejectReason::RadiusTooSmall) => Color32::from_rgb(255, 200, 0),
        Some(RejectReason::RadiusTooLarge) => Color32::from_rgb(255, 120, 0),
        Some(RejectReason::RadiusRatio) => Color32::from_rgb(0, 200, 200),
        Some(RejectReason::DiameterSpacing) => Color32::from_rgb(200, 0, 0),
        Some(_) => Color32::from_rgb(160, 80, 40),
    }
}

fn reason_legend(ui: &mut egui::Ui) {
    let rows = [
        (None, "accepted stem"),
        (Some(RejectReason::TooFewPoints), "too few points"),
        (Some(RejectReason::NoCircle), "no circle"),
        (Some(RejectReason::RadiusTooSmall), "radius too small"),
        (Some(RejectReason::RadiusTooLarge), "radius too large"),
        (Some(RejectReason::RadiusRatio), "R/r > 2 (rule 1)"),
        (Some(RejectReason::DiameterSpacing), "2R/d > 2 (rule 2)"),
    ];
    ui.horizontal_wrapped(|ui| {
        for (r, text) in rows {
            ui.colored_label(reason_colour(r), text);
        }
    });
}

/// Draws the accepted stems; returns how many.
fn draw_stems(pui: &mut egui_plot::PlotUi, s: &StemStages) -> usize {
    for st in &s.stems.stems {
        pui.line(
            Line::new("stems", circle(st.x, st.y, st.radius_m.max(0.05))).color(STEM).width(2.0).allow_hover(false),
        );
    }
    let pts: Vec<[f64; 2]> = s.stems.stems.iter().map(|s| [s.x, s.y]).collect();
    let n = pts.len();
    pui.points(Points::new("stems", pts).shape(MarkerShape::Circle).radius(3.0).color(STEM).allow_hover(false));
    n
}

/// The slice: points, and every candidate's circle coloured by its outcome.
fn slice_plot(ui: &mut egui::Ui, cloud: &Cloud, s: Option<&StemStages>, show_points: bool) {
    let o = cloud.origin;
    Plot::new("lidar_slice").data_aspect(1.0).show(ui, |pui| {
        let Some(s) = s else { return };
        if show_points {
            let step = (s.slice.points.len() / MAX_SLICE_POINTS).max(1);
            let pts: Vec<[f64; 2]> =
                s.slice.points.iter().step_by(step).map(|p| [o[0] + p.x as f64, o[1] + p.y as f64]).collect();
            pui.points(Points::new("slice points", pts).radius(1.0).color(Color32::LIGHT_GRAY).allow_hover(false));
        }
        for c in &s.candidates {
            let Some(f) = c.circle.filter(|f| f.r <= MAX_DRAWN_RADIUS_M) else { continue };
            let name = if c.reason.is_none() { "fitted stems" } else { "rejected candidates" };
            let line = Line::new(name, circle(o[0] + f.cx, o[1] + f.cy, f.r)).color(reason_colour(c.reason)).width(1.5);
            pui.line(line.allow_hover(false));
        }
    });
}

/// Rasterises the cloud from above: per cell the highest point, coloured as asked.
pub fn topdown(cloud: &Cloud, s: Option<&StemStages>, by: ColourBy) -> TopDown {
    let (xr, yr) = (finite_range(cloud.xyz.iter().map(|p| p[0])), finite_range(cloud.xyz.iter().map(|p| p[1])));
    let extent = ((xr.1 - xr.0).max(yr.1 - yr.0) as f64).max(0.1);
    let cell = (extent / TOPDOWN_PX as f64).max(0.02);
    let nx = (((xr.1 - xr.0) as f64 / cell) as usize + 1).min(4 * TOPDOWN_PX);
    let ny = (((yr.1 - yr.0) as f64 / cell) as usize + 1).min(4 * TOPDOWN_PX);
    let value = point_values(cloud, s, by);
    let (lo, hi) = finite_range(value.iter().copied());
    let mut top = vec![(f32::MIN, usize::MAX); nx * ny];
    for (k, p) in cloud.xyz.iter().enumerate() {
        let i = ((p[0] - xr.0) as f64 / cell) as usize;
        let j = ny - 1 - (((p[1] - yr.0) as f64 / cell) as usize).min(ny - 1);
        let cellref = &mut top[j * nx + i.min(nx - 1)];
        if p[2] > cellref.0 {
            *cellref = (p[2], k);
        }
    }
    let px = top
        .iter()
        .map(|&(_, k)| if k == usize::MAX { Color32::from_gray(20) } else { colour_of(by, value[k], lo, hi) })
        .collect();
    let o = cloud.origin;
    TopDown { image: ColorImage::new([nx, ny], px), x0: o[0] + xr.0 as f64, y0: o[1] + yr.0 as f64, cell_m: cell }
}

/// Per point: height, class, or height above ground (height when there is no DTM).
fn point_values(cloud: &Cloud, s: Option<&StemStages>, by: ColourBy) -> Vec<f32> {
    match (by, s.and_then(|s| s.ground.dtm.as_ref())) {
        (ColourBy::Class, _) => cloud.classification.iter().map(|c| *c as f32).collect(),
        (ColourBy::HeightAboveGround, Some(d)) => crate::lidar::dtm::height_above_ground(&cloud.xyz, d),
        _ => cloud.xyz.iter().map(|p| p[2]).collect(),
    }
}

fn colour_of(by: ColourBy, v: f32, lo: f32, hi: f32) -> Color32 {
    if by == ColourBy::Class {
        return match v as u8 {
            2 => Color32::from_rgb(160, 110, 60),
            3..=5 => Color32::from_rgb(40, 170, 60),
            6 => Color32::from_rgb(200, 60, 60),
            _ => Color32::from_gray(170),
        };
    }
    ramp((v - lo) / (hi - lo).max(1e-6))
}
