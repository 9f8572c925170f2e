//! Hand-label files (ground-truth stems and crowns): `X.csv` (`kind,x,y,radius_m`) and its
//! `X.geojson` sibling, both written atomically (temp file + rename).
//!
//! Coordinates are map (world) coordinates for crowns and the cloud's absolute coordinates
//! (world when the cloud is georeferenced) for stems. The GUI edits these labels and scores
//! its stages against them.

use std::path::{Path, PathBuf};

use serde::{Deserialize, Serialize};

use crate::io::maps::write_atomic;
use crate::{Error, Result};

/// What a label marks.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum LabelKind {
    /// A stem at breast height (from the point cloud).
    Stem,
    /// A tree crown (from the overhead image).
    Crown,
    /// A disc of the overhead image with no canopy (ground, grass, road): a background
    /// stroke that the canopy classifier trains on as ground.
    Background,
}

impl LabelKind {
    /// Its name in the label CSV and GeoJSON.
    pub fn name(self) -> &'static str {
        match self {
            LabelKind::Stem => "stem",
            LabelKind::Crown => "crown",
            LabelKind::Background => "background",
        }
    }
}

/// One hand label.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Label {
    /// Stem, crown or background.
    pub kind: LabelKind,
    /// Easting, or the cloud's x (m).
    pub x: f64,
    /// Northing, or the cloud's y (m).
    pub y: f64,
    /// The stem's, the crown's or the background disc's radius (m).
    pub radius_m: f64,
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

/// The label CSV: a `kind,x,y,radius_m` header, one row per label, millimetres kept.
pub fn csv_text(labels: &[Label]) -> String {
    let mut s = String::from("kind,x,y,radius_m\n");
    for l in labels {
        let kind = l.kind.name();
        s.push_str(&format!("{kind},{:.3},{:.3},{:.3}\n", l.x, l.y, l.radius_m));
    }
    s
}

/// A GeoJSON FeatureCollection of points with `kind` and `radius_m`, and a `crs` member
/// naming `epsg` when known.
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
        "background" => LabelKind::Background,
        k => return Err(bad(&format!("kind '{k}' is not stem, crown or background"))),
    };
    let num = |s: &str, name: &str| {
        s.parse::<f64>().ok().filter(|v| v.is_finite()).ok_or_else(|| bad(&format!("{name} '{s}' is not a number")))
    };
    Ok(Label { kind, x: num(f[1], "x")?, y: num(f[2], "y")?, radius_m: num(f[3], "radius_m")? })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn csv_round_trips_to_the_millimetre_and_bad_rows_name_their_line() {
        let l = [
            Label { kind: LabelKind::Stem, x: 404210.1234, y: 3285150.5, radius_m: 0.15 },
            Label { kind: LabelKind::Crown, x: -3.0, y: 7.25, radius_m: 1.5 },
            Label { kind: LabelKind::Background, x: 1.0, y: 2.0, radius_m: 1.0 },
        ];
        let p = Path::new("l.csv");
        let back = parse(p, &csv_text(&l)).unwrap();
        assert_eq!(back.len(), 3);
        assert!((back[0].x - l[0].x).abs() <= 5e-4 && back[1].kind == LabelKind::Crown);
        assert_eq!(back[2].kind, LabelKind::Background);
        let err = |t: &str| parse(p, t).unwrap_err().to_string();
        assert!(err("kind,x,y,radius_m\nstem,1,2,0.1\nstem,NaN,2,0.1\n").contains("line 3: x 'NaN'"));
        assert!(err("kind,x,y,radius_m\ntree,1,2,0.1\n").contains("kind 'tree'"));
        assert!(err("x,y\n1,2\n").contains("header"));
    }
}
