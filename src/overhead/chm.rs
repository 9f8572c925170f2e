//! The canopy height model as the overhead source.
//!
//! 1. Heights of the valid cells (nodata and NaN -> 0), optionally smoothed.
//! 2. Treetops: cells at least `min_height_m` tall that are the highest within a window whose
//!    radius grows with height, `radius = window_base_m + window_slope * height`
//!    (a variable-window filter, Popescu & Wynne 2004).
//! 3. Marker-controlled watershed of the inverted CHM from the treetops, over the cells at
//!    least `min_height_m` tall.
//! 4. The crown classifier of the RGB pipeline; a tree's position is its treetop.

use serde::{Deserialize, Serialize};

use crate::error::Result;
use crate::io::geotiff::Raster;
use crate::overhead::{blur, classify, to_constellation, watershed, BlurParams, CrownParams, CrownStages, StageTimes};
use crate::raster::Grid;

/// Height step that the CHM flood treats as one pixel of distance.
const FLOOD_UNIT_M: f64 = 0.1;

/// CHM-source parameters.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct ChmParams {
    /// Cells lower than this are ground; treetops must reach it. Default 2 m.
    pub min_height_m: f64,
    /// Treetop window radius at height 0, metres. Default 0.6 m.
    pub window_base_m: f64,
    /// Growth of the window radius per metre of height. Default 0.05.
    pub window_slope: f64,
    /// Gaussian smoothing of the CHM before the search, metres (0 = none). Default 0.
    pub smooth_sigma_m: f64,
}

impl Default for ChmParams {
    fn default() -> Self {
        ChmParams { min_height_m: 2.0, window_base_m: 0.6, window_slope: 0.05, smooth_sigma_m: 0.0 }
    }
}

/// Heights with no-data cells set to 0.
pub fn heights(r: &Raster) -> Grid<f32> {
    let b = &r.bands[0];
    let data = (0..b.len()).map(|i| if r.is_valid(i) { b.data[i].max(0.0) } else { 0.0 }).collect();
    Grid::from_vec(b.width, b.height, data)
}

/// Treetops `(col, row)`, highest first.
pub fn treetops(h: &Grid<f32>, p: &ChmParams, pixel_m: f64) -> Vec<(usize, usize)> {
    let (w, hh) = (h.width, h.height);
    let mut tops: Vec<usize> =
        (0..h.len()).filter(|&i| h.data[i] as f64 >= p.min_height_m && is_window_max(h, i, p, pixel_m)).collect();
    tops.sort_by(|&a, &b| h.data[b].total_cmp(&h.data[a]).then(a.cmp(&b)));
    let _ = hh;
    tops.into_iter().map(|i| (i % w, i / w)).collect()
}

/// True when cell `i` is the highest within its window (ties go to the first cell).
fn is_window_max(h: &Grid<f32>, i: usize, p: &ChmParams, pixel_m: f64) -> bool {
    let (w, hh) = (h.width as isize, h.height as isize);
    let v = h.data[i];
    let r_px = (p.window_base_m + p.window_slope * v as f64) / pixel_m;
    let n = r_px.floor() as isize;
    let (x, y) = ((i as isize) % w, (i as isize) / w);
    for dy in -n..=n {
        for dx in -n..=n {
            let (nx, ny) = (x + dx, y + dy);
            if (dx == 0 && dy == 0) || nx < 0 || ny < 0 || nx >= w || ny >= hh {
                continue;
            }
            if ((dx * dx + dy * dy) as f64) > r_px * r_px {
                continue;
            }
            let j = (ny * w + nx) as usize;
            let u = h.data[j];
            if u > v || (u == v && j < i) {
                return false;
            }
        }
    }
    true
}

/// The CHM pipeline, stage by stage.
pub fn run_chm(r: &Raster, p: &CrownParams) -> Result<CrownStages> {
    let px = r.georef.pixel_m;
    let mut t = StageTimes::default();
    let raw = t.time("heights", || heights(r)); // 1. heights
    let smoothed = t.time("smooth", || blur::blur(&raw, &BlurParams { sigma_m: p.chm.smooth_sigma_m }, px));
    let mask = t.time("height_mask", || smoothed.map(|&v| v as f64 >= p.chm.min_height_m));
    let markers = t.time("treetops", || treetops(&smoothed, &p.chm, px)); // 2. treetops
    let labels = t.time("flood", || watershed::watershed(&smoothed, &mask, &markers, FLOOD_UNIT_M)); // 3.
    let crowns = t.time("classify", || {
        let mut crowns = classify::regions(&labels, markers.len(), &r.georef); // 4. properties
        if p.classify.position == classify::Position::Marker {
            classify::place_at_markers(&mut crowns, &markers, &r.georef);
        }
        for c in &mut crowns {
            let (x, y) = markers[c.label as usize - 1];
            c.height_m = Some(*raw.get(x, y) as f64);
        }
        classify::classify(&mut crowns, &p.classify); //    classifier
        crowns
    });
    let constellation = to_constellation(&crowns, &r.georef);
    Ok(CrownStages {
        green_index: None,
        binary: mask.clone(),
        cleaned: mask.clone(),
        mask,
        grey: raw,
        blurred: smoothed,
        distance: None,
        relief: None,
        markers,
        labels,
        crowns,
        constellation,
        times: t,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn variable_window_keeps_one_top_per_cone() {
        let (w, h) = (30, 15);
        let cone = |x: f64, y: f64, cx: f64, top: f64| (top - 1.5 * ((x - cx).hypot(y - 7.0))).max(0.0);
        let data = (0..w * h)
            .map(|i| {
                let (x, y) = ((i % w) as f64, (i / w) as f64);
                cone(x, y, 7.0, 10.0).max(cone(x, y, 21.0, 8.0)) as f32
            })
            .collect();
        let g = Grid::from_vec(w, h, data);
        let tops = treetops(&g, &ChmParams::default(), 0.5);
        assert_eq!(tops, vec![(7, 7), (21, 7)]);
    }
}
