//! Hand labels (ground-truth stems and crowns): editing with undo/redo, CSV + GeoJSON files.
//!
//! 1. Edits go through [`Labels::edit`], which snapshots the list for undo; [`selected_ui`]
//!    edits the selected label's radius in place (one undo step per drag or typed value).
//! 2. [`save`] writes `X.csv` and `X.geojson` atomically (temp file + rename).
//! 3. [`load`] reads the CSV back. Coordinates are map (world) coordinates for crowns and the
//!    cloud's absolute coordinates (world when the cloud is georeferenced) for stems.

use std::path::{Path, PathBuf};

use serde::{Deserialize, Serialize};

use crate::io::maps::write_atomic;
use crate::{Error, Result};

/// What a label marks.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum LabelKind {
    Stem,
    Crown,
}

/// One hand label.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Label {
    pub kind: LabelKind,
    pub x: f64,
    pub y: f64,
    pub radius_m: f64,
}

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
    let kind = if l.kind == LabelKind::Stem { "stem" } else { "crown" };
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

/// The GeoJSON file written next to a label CSV.
pub fn geojson_path(csv: &Path) -> PathBuf {
    csv.with_extension("geojson")
}

/// Writes `csv` and its GeoJSON sibling atomically; `epsg` names the CRS when known.
pub fn save(csv: &Path, labels: &[Label], epsg: Option<u32>) -> Result<()> {
    write_atomic(csv, csv_text(labels).as_bytes())?;
    write_atomic(&geojson_path(csv), geojson_text(labels, epsg).as_bytes())
}

pub fn csv_text(labels: &[Label]) -> String {
    let mut s = String::from("kind,x,y,radius_m\n");
    for l in labels {
        let kind = if l.kind == LabelKind::Stem { "stem" } else { "crown" };
        s.push_str(&format!("{kind},{:.3},{:.3},{:.3}\n", l.x, l.y, l.radius_m));
    }
    s
}

pub fn geojson_text(labels: &[Label], epsg: Option<u32>) -> String {
    let features: Vec<serde_json::Value> = labels
        .iter()
        .map(|l| {
            serde_json::json!({
                "type": "Feature",
                "geometry": { "type": "Point", "coordinates": [l.x, l.y] },
                "properties": { "kind": l.kind, "radius_m": l.radius_m },
            })
        })
        .collect();
    let mut fc = serde_json::json!({ "type": "FeatureCollection", "features": features });
    if let Some(e) = epsg {
        fc["crs"] =
            serde_json::json!({ "type": "name", "properties": { "name": format!("urn:ogc:def:crs:EPSG::{e}") } });
    }
    serde_json::to_string_pretty(&fc).unwrap_or_default()
}

/// Reads a label CSV written by [`save`].
pub fn load(csv: &Path) -> Result<Vec<Label>> {
    let text = std::fs::read_to_string(csv).map_err(|e| Error::io(csv, e))?;
    parse(csv, &text)
}

/// Parses label CSV text (`csv` names it in errors); also used for files dropped in a browser.
pub fn parse(csv: &Path, text: &str) -> Result<Vec<Label>> {
    let mut lines = text.lines();
    match lines.next() {
        Some(h) if h.trim() == "kind,x,y,radius_m" => {}
        _ => return Err(Error::format(csv, "expected the header 'kind,x,y,radius_m'")),
    }
    lines.enumerate().filter(|(_, l)| !l.trim().is_empty()).map(|(i, l)| parse_row(csv, i + 2, l)).collect()
}

fn parse_row(csv: &Path, line: usize, row: &str) -> Result<Label> {
    let f: Vec<&str> = row.split(',').map(str::trim).collect();
    let bad = |what: &str| Error::format(csv, format!("line {line}: {what}"));
    if f.len() != 4 {
        return Err(bad("expected 4 fields kind,x,y,radius_m"));
    }
    let kind = match f[0] {
        "stem" => LabelKind::Stem,
        "crown" => LabelKind::Crown,
        k => return Err(bad(&format!("kind '{k}' is not stem or crown"))),
    };
    let num = |s: &str, name: &str| {
        s.parse::<f64>().ok().filter(|v| v.is_finite()).ok_or_else(|| bad(&format!("{name} '{s}' is not a number")))
    };
    Ok(Label { kind, x: num(f[1], "x")?, y: num(f[2], "y")?, radius_m: num(f[3], "radius_m")? })
}
