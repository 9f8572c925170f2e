//! Hand labels (ground-truth stems and crowns) in the GUI: editing with undo/redo.
//!
//! 1. Edits go through [`Labels::edit`], which snapshots the list for undo; [`selected_ui`]
//!    edits the selected label's radius in place (one undo step per drag or typed value).
//! 2. The files are [`crate::io::labels`]: [`save`] writes `X.csv` and `X.geojson` atomically,
//!    [`load`] reads the CSV back.

pub use crate::io::labels::{csv_text, geojson_text, load, parse, save, Label, LabelKind};

/// Default radius of a new stem label (m).
pub const STEM_RADIUS_M: f64 = 0.15;
/// Default radius of a new crown label (m).
pub const CROWN_RADIUS_M: f64 = 1.5;
/// Most undo steps kept.
const MAX_UNDO: usize = 200;

/// The label list with its undo and redo stacks.
#[derive(Debug, Clone, Default)]
pub struct Labels {
    pub items: Vec<Label>,
    pub selected: Option<usize>,
    /// Unsaved changes.
    pub dirty: bool,
    undo: Vec<Vec<Label>>,
    redo: Vec<Vec<Label>>,
    /// A radius drag is under way (its undo step was taken at its first change).
    radius_drag: bool,
}

impl Labels {
    /// Snapshot for undo, then mutable access to the list.
    pub fn edit(&mut self) -> &mut Vec<Label> {
        self.undo.push(self.items.clone());
        if self.undo.len() > MAX_UNDO {
            self.undo.remove(0);
        }
        self.redo.clear();
        self.dirty = true;
        &mut self.items
    }
    /// Adds a label and selects it.
    pub fn add(&mut self, l: Label) {
        self.edit().push(l);
        self.selected = Some(self.items.len() - 1);
    }
    /// Deletes label `i`.
    pub fn delete(&mut self, i: usize) {
        if i < self.items.len() {
            self.edit().remove(i);
            self.selected = None;
        }
    }
    /// Moves label `i` without an undo step (call [`Labels::edit`] once when a drag starts).
    pub fn move_to(&mut self, i: usize, x: f64, y: f64) {
        if let Some(l) = self.items.get_mut(i) {
            l.x = x;
            l.y = y;
            self.dirty = true;
        }
    }
    /// Sets the radius of label `i`; a new undo step unless `continuing` a drag.
    pub fn set_radius(&mut self, i: usize, radius_m: f64, continuing: bool) {
        if self.items.get(i).is_none_or(|l| l.radius_m == radius_m) {
            return;
        }
        if continuing {
            self.dirty = true;
        } else {
            self.edit();
        }
        self.items[i].radius_m = radius_m;
    }
    pub fn undo(&mut self) {
        if let Some(prev) = self.undo.pop() {
            self.redo.push(std::mem::replace(&mut self.items, prev));
            self.selected = None;
            self.dirty = true;
        }
    }
    pub fn redo(&mut self) {
        if let Some(next) = self.redo.pop() {
            self.undo.push(std::mem::replace(&mut self.items, next));
            self.selected = None;
            self.dirty = true;
        }
    }
    pub fn can_undo(&self) -> bool {
        !self.undo.is_empty()
    }
    pub fn can_redo(&self) -> bool {
        !self.redo.is_empty()
    }
    /// Replaces the list (after a load); clears the history.
    pub fn replace(&mut self, items: Vec<Label>) {
        *self = Labels { items, ..Labels::default() };
    }
    /// The nearest label of `kind` within `max_d` of `(x, y)`.
    pub fn nearest(&self, kind: LabelKind, x: f64, y: f64, max_d: f64) -> Option<usize> {
        self.items
            .iter()
            .enumerate()
            .filter(|(_, l)| l.kind == kind)
            .map(|(i, l)| (i, (l.x - x).hypot(l.y - y)))
            .filter(|(_, d)| *d <= max_d)
            .min_by(|a, b| a.1.total_cmp(&b.1))
            .map(|(i, _)| i)
    }
    /// Positions of the labels of `kind`.
    pub fn points(&self, kind: LabelKind) -> Vec<(f64, f64)> {
        self.items.iter().filter(|l| l.kind == kind).map(|l| (l.x, l.y)).collect()
    }
}

/// Smallest and largest radius the field accepts (m).
const RADIUS_RANGE_M: std::ops::RangeInclusive<f64> = 0.01..=50.0;

/// The selected label: its position, its radius as an editable field, and Delete.
pub fn selected_ui(ui: &mut egui::Ui, labels: &mut Labels) {
    let Some(i) = labels.selected.filter(|i| *i < labels.items.len()) else { return };
    let l = labels.items[i];
    let kind = l.kind.name();
    ui.group(|ui| {
        ui.label(format!("selected {kind} label: {:.2}, {:.2}", l.x, l.y));
        ui.horizontal(|ui| {
            let name = ui.label("radius");
            let mut r = l.radius_m;
            let resp = ui.add(egui::DragValue::new(&mut r).speed(0.01).range(RADIUS_RANGE_M).suffix(" m"));
            let resp = resp.labelled_by(name.id);
            labels.set_radius(i, r, labels.radius_drag);
            labels.radius_drag = resp.dragged() && (labels.radius_drag || r != l.radius_m);
        });
        if ui.button("Delete label").clicked() {
            labels.delete(i);
        }
    });
}
