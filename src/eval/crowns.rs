//! Scoring detected crowns (or stems) against truth positions.

use std::path::Path;

use serde::{Deserialize, Serialize};

use crate::error::{Error, Result};
use crate::eval::assign::match_points;
use crate::geo::GeoRef;
use crate::io::csv_table::CsvTable;
use crate::io::labels::LabelKind;
use crate::overhead::pixel_model::Disc;

/// Detection scores of a one-to-one matching within a radius.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Score {
    /// Matched fraction of the predictions, `tp / (tp + fp)` (0 without predictions).
    pub precision: f64,
    /// Matched fraction of the truth positions, `tp / (tp + fn)` (0 without truth positions).
    pub recall: f64,
    /// Harmonic mean of precision and recall (0 when both are 0).
    pub f1: f64,
    /// RMS distance of the matched pairs, metres.
    pub rmse_m: f64,
    /// True positives: matched prediction-truth pairs.
    pub tp: usize,
    /// False positives: predictions left unmatched.
    pub fp: usize,
    /// False negatives: truth positions left unmatched (serialised as `fn`).
    #[serde(rename = "fn")]
    pub fn_: usize,
}

/// Scores predicted against true positions with optimal one-to-one matching within `max_dist`.
pub fn score(pred: &[(f64, f64)], truth: &[(f64, f64)], max_dist: f64) -> Score {
    let m = match_points(pred, truth, max_dist);
    let tp = m.len();
    let (fp, fn_) = (pred.len() - tp, truth.len() - tp);
    let ratio = |a: usize, b: usize| if b == 0 { 0.0 } else { a as f64 / b as f64 };
    let (precision, recall) = (ratio(tp, pred.len()), ratio(tp, truth.len()));
    let f1 = if precision + recall > 0.0 { 2.0 * precision * recall / (precision + recall) } else { 0.0 };
    let rmse_m = if tp == 0 { 0.0 } else { (m.iter().map(|x| x.2 * x.2).sum::<f64>() / tp as f64).sqrt() };
    Score { precision, recall, f1, rmse_m, tp, fp, fn_ }
}

/// Box centres in map coordinates from a DeepForest-style CSV of pixel boxes
/// (`xmin,ymin,xmax,ymax` in pixel-edge coordinates; other columns and their order free).
pub fn box_centres(path: &Path, georef: &GeoRef) -> Result<Vec<(f64, f64)>> {
    Ok(box_discs(path, georef)?.iter().map(|d| (d.x, d.y)).collect())
}

/// The boxes of [`box_centres`] as discs: the centre, and half the mean side in metres.
pub fn box_discs(path: &Path, georef: &GeoRef) -> Result<Vec<Disc>> {
    let t = CsvTable::read(path)?;
    let cols = [t.require(&["xmin"])?, t.require(&["ymin"])?, t.require(&["xmax"])?, t.require(&["ymax"])?];
    (0..t.len())
        .map(|r| {
            let v: Vec<f64> = cols.iter().map(|&c| t.number(r, c)).collect::<Result<_>>()?;
            if v[2] < v[0] || v[3] < v[1] {
                return Err(Error::format(path, format!("line {}: box has max < min", r + 2)));
            }
            let (x, y) = georef.to_map((v[0] + v[2]) / 2.0, (v[1] + v[3]) / 2.0);
            Ok(Disc { x, y, r: 0.25 * (v[2] - v[0] + v[3] - v[1]) * georef.pixel_m })
        })
        .collect()
}

/// The crown radius of a label whose file gives none, metres (the GUI's default).
pub const DEFAULT_RADIUS_M: f64 = 1.5;

/// Crowns from any truth file: the GUI's hand labels (`kind,x,y,radius_m`, crown rows),
/// DeepForest-style pixel boxes on the image of `georef` (`xmin,ymin,xmax,ymax`), or points
/// (`easting,northing` or `x,y`, with `crown_radius_m` when the file has it, else
/// [`DEFAULT_RADIUS_M`]).
pub fn read_truth(path: &Path, georef: &GeoRef) -> Result<Vec<Disc>> {
    Ok(read_labels(path, georef)?.crowns)
}

/// Crown labels and background discs (ground the canopy classifier learns from).
#[derive(Debug, Clone, PartialEq, Default)]
pub struct LabelSet {
    /// The crowns.
    pub crowns: Vec<Disc>,
    /// Discs with no canopy: the label CSV's `background` rows (none from other formats).
    pub background: Vec<Disc>,
}

/// [`read_truth`] with the background discs of a label CSV.
pub fn read_labels(path: &Path, georef: &GeoRef) -> Result<LabelSet> {
    let text = std::fs::read_to_string(path).map_err(|e| Error::io(path, e))?;
    let header = text.lines().next().unwrap_or("");
    if header.trim() == "kind,x,y,radius_m" {
        let labels = crate::io::labels::parse(path, &text)?;
        let of = |k: LabelKind| -> Vec<Disc> {
            labels.iter().filter(|l| l.kind == k).map(|l| Disc { x: l.x, y: l.y, r: l.radius_m }).collect()
        };
        let set = LabelSet { crowns: of(LabelKind::Crown), background: of(LabelKind::Background) };
        if set.crowns.is_empty() && labels.iter().any(|l| l.kind == LabelKind::Stem) {
            return Err(Error::format(path, "holds stem labels only: label crowns on the overhead image"));
        }
        return Ok(set);
    }
    Ok(LabelSet { crowns: read_crown_rows(path, &text, georef)?, background: Vec::new() })
}

/// Crowns from pixel boxes or a CSV of points.
fn read_crown_rows(path: &Path, text: &str, georef: &GeoRef) -> Result<Vec<Disc>> {
    let header = text.lines().next().unwrap_or("");
    if header.split(',').any(|c| c.trim().eq_ignore_ascii_case("xmin")) {
        return box_discs(path, georef);
    }
    let t = CsvTable::read(path)?;
    let (cx, cy) = (t.require(&["easting", "x"])?, t.require(&["northing", "y"])?);
    let cr = t.require(&["crown_radius_m"]).ok();
    (0..t.len())
        .map(|r| {
            let radius = cr.map(|c| t.number(r, c)).transpose()?.unwrap_or(DEFAULT_RADIUS_M);
            Ok(Disc { x: t.number(r, cx)?, y: t.number(r, cy)?, r: radius })
        })
        .collect()
}

/// Positions (`easting,northing`, or `x,y`) from a CSV of points.
pub fn read_points(path: &Path) -> Result<Vec<(f64, f64)>> {
    let t = CsvTable::read(path)?;
    let cx = t.require(&["easting", "x"])?;
    let cy = t.require(&["northing", "y"])?;
    (0..t.len()).map(|r| Ok((t.number(r, cx)?, t.number(r, cy)?))).collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn perfect_and_empty_scores() {
        let pts = [(1.0, 2.0), (5.0, 5.0)];
        let s = score(&pts, &pts, 1.5);
        assert_eq!((s.tp, s.fp, s.fn_, s.f1, s.rmse_m), (2, 0, 0, 1.0, 0.0));
        let s = score(&[], &pts, 1.5);
        assert_eq!((s.tp, s.fn_, s.f1), (0, 2, 0.0));
    }
}
