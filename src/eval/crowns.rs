//! Scoring detected crowns (or stems) against truth positions.

use std::path::Path;

use serde::{Deserialize, Serialize};

use crate::error::{Error, Result};
use crate::eval::assign::match_points;
use crate::geo::GeoRef;
use crate::io::csv_table::CsvTable;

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
    let t = CsvTable::read(path)?;
    let cols = [t.require(&["xmin"])?, t.require(&["ymin"])?, t.require(&["xmax"])?, t.require(&["ymax"])?];
    (0..t.len())
        .map(|r| {
            let v: Vec<f64> = cols.iter().map(|&c| t.number(r, c)).collect::<Result<_>>()?;
            if v[2] < v[0] || v[3] < v[1] {
                return Err(Error::format(path, format!("line {}: box has max < min", r + 2)));
            }
            Ok(georef.to_map((v[0] + v[2]) / 2.0, (v[1] + v[3]) / 2.0))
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
