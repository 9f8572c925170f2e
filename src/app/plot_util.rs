//! Small helpers shared by the plot views: circles, label picking, precision/recall text.

use super::labels::{LabelKind, Labels};

/// Segments of a drawn circle.
const CIRCLE_SEGMENTS: usize = 24;

/// A closed circle polyline.
pub fn circle(x: f64, y: f64, r: f64) -> Vec<[f64; 2]> {
    (0..=CIRCLE_SEGMENTS)
        .map(|k| {
            let a = k as f64 / CIRCLE_SEGMENTS as f64 * std::f64::consts::TAU;
            [x + r * a.cos(), y + r * a.sin()]
        })
        .collect()
}

/// What a click in a plot asks for.
pub enum PickResult {
    None,
    /// Label mode, empty spot: add a label here.
    Add(f64, f64),
    /// Inspect mode: show what is here.
    Inspect(f64, f64),
}

/// Label-mode editing (click: select or add, drag: move, right click: delete) or inspection.
/// `drag` holds the label being dragged between frames; `pick_m` is the pick radius.
pub fn pick_and_drag(
    resp: &egui::Response,
    pointer: Option<(f64, f64)>,
    label_mode: bool,
    labels: &mut Labels,
    kind: LabelKind,
    drag: &mut Option<usize>,
    pick_m: f64,
) -> PickResult {
    let Some((x, y)) = pointer else { return PickResult::None };
    if !label_mode {
        return if resp.clicked() { PickResult::Inspect(x, y) } else { PickResult::None };
    }
    if resp.drag_started() {
        *drag = labels.nearest(kind, x, y, pick_m);
        if drag.is_some() {
            labels.edit();
        }
    }
    if let Some(i) = *drag {
        if resp.dragged() {
            labels.move_to(i, x, y);
        }
        if resp.drag_stopped() {
            *drag = None;
        }
    }
    if resp.secondary_clicked() {
        if let Some(i) = labels.nearest(kind, x, y, pick_m) {
            labels.delete(i);
        }
    } else if resp.clicked() {
        match labels.nearest(kind, x, y, pick_m) {
            Some(i) => labels.selected = Some(i),
            None => return PickResult::Add(x, y),
        }
    }
    PickResult::None
}

/// "precision P recall R (tp/fp/fn)" of `pred` against `truth`, or a hint without labels.
pub fn score_line(pred: &[(f64, f64)], truth: &[(f64, f64)], max_d: f64) -> String {
    if truth.is_empty() {
        return "no labels yet: precision/recall appear when you label".to_string();
    }
    let s = crate::eval::crowns::score(pred, truth, max_d);
    format!(
        "vs {} labels: precision {:.2}, recall {:.2} (tp {}, fp {}, fn {})",
        truth.len(),
        s.precision,
        s.recall,
        s.tp,
        s.fp,
        s.fn_
    )
}
