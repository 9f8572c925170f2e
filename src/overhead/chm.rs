//! The canopy height model as the overhead source.
//!
//! 1. Heights of the valid cells (nodata and NaN -> 0), optionally smoothed by a Gaussian
//!    whose sigma grows with height, `sigma = smooth_sigma_m + smooth_slope * height`: tall
//!    trees have wide crowns whose branch tips make false tops, short ones have narrow crowns
//!    that a wide blur would merge.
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
    /// Gaussian smoothing of the CHM before the search at height 0, metres (0 = none).
    /// Default 0.
    pub smooth_sigma_m: f64,
    /// Growth of the smoothing sigma per metre of height (0 = the same everywhere). Default 0.
    pub smooth_slope: f64,
}

impl Default for ChmParams {
    fn default() -> Self {
        ChmParams { min_height_m: 2.0, window_base_m: 0.6, window_slope: 0.05, smooth_sigma_m: 0.0, smooth_slope: 0.0 }
    }
}

/// Heights with no-data cells set to 0.
pub fn heights(r: &Raster) -> Grid<f32> {
    let b = &r.bands[0];
    let data = (0..b.len()).map(|i| if r.is_valid(i) { b.data[i].max(0.0) } else { 0.0 }).collect();
    Grid::from_vec(b.width, b.height, data)
}

/// Number of sigmas the height-dependent smoothing interpolates between.
const SMOOTH_LEVELS: usize = 5;

/// `h` smoothed with `sigma = smooth_sigma_m + smooth_slope * height` (metres): the blurs at
/// [`SMOOTH_LEVELS`] heights from 0 to the tallest cell, each cell linearly interpolated
/// between the two levels around its own height.
pub fn smooth(h: &Grid<f32>, p: &ChmParams, pixel_m: f64) -> Grid<f32> {
    let at = |height: f64| blur::blur(h, &BlurParams { sigma_m: p.smooth_sigma_m + p.smooth_slope * height }, pixel_m);
    let top = h.data.iter().copied().fold(0.0f32, f32::max) as f64;
    if p.smooth_slope <= 0.0 || top <= 0.0 {
        return at(0.0);
    }
    let step = top / (SMOOTH_LEVELS - 1) as f64;
    let levels: Vec<Grid<f32>> = (0..SMOOTH_LEVELS).map(|k| at(k as f64 * step)).collect();
    let data = (0..h.len())
        .map(|i| {
            let t = (h.data[i] as f64 / step).clamp(0.0, (SMOOTH_LEVELS - 1) as f64);
            let k = (t.floor() as usize).min(SMOOTH_LEVELS - 2);
            let f = (t - k as f64) as f32;
            levels[k].data[i] * (1.0 - f) + levels[k + 1].data[i] * f
        })
        .collect();
    Grid::from_vec(h.width, h.height, data)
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
    let smoothed = t.time("smooth", || smooth(&raw, &p.chm, px));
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

    #[test]
    fn smoothing_grows_with_height() {
        // A 1 m bump on a 2 m plateau and on a 20 m one: with the sigma growing by 0.05 per
        // metre, the tall one is flattened more.
        let (w, h) = (40, 20);
        let data = (0..w * h)
            .map(|i| {
                let (x, y) = (i % w, i / w);
                let base = if x < 20 { 2.0 } else { 20.0 };
                base + f32::from(y == 10 && (x == 10 || x == 30))
            })
            .collect();
        let g = Grid::from_vec(w, h, data);
        let p = ChmParams { smooth_sigma_m: 0.25, smooth_slope: 0.05, ..ChmParams::default() };
        let s = smooth(&g, &p, 0.5);
        let (low, tall) = (s.get(10, 10) - 2.0, s.get(30, 10) - 20.0);
        assert!(low > 2.0 * tall && tall > 0.0, "bump left {low} low, {tall} tall");
        let flat = smooth(&g, &ChmParams { smooth_slope: 0.0, ..p }, 0.5);
        assert!((flat.get(10, 10) - 2.0 - (flat.get(30, 10) - 20.0)).abs() < 1e-3);
    }
}
