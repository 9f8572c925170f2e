//! Pictures of the stages (PNG-ready RGB buffers) for the CLI's `--stages` folder, reports
//! and the inspection tool.

use crate::overhead::{CrownStages, Verdict};
use crate::raster::Grid;

/// An RGB picture, row-major.
pub type Picture = Grid<[u8; 3]>;

/// A mask as white on black.
pub fn mask(m: &Grid<bool>) -> Picture {
    m.map(|&b| if b { [255; 3] } else { [0; 3] })
}

/// A scalar grid stretched between its finite min and max (NaN and `f32::MAX` black).
pub fn scalar(g: &Grid<f32>) -> Picture {
    let ok = |v: f32| v.is_finite() && v < f32::MAX;
    let (lo, hi) = g.data.iter().filter(|v| ok(**v)).fold((f32::MAX, f32::MIN), |(a, b), &v| (a.min(v), b.max(v)));
    let span = (hi - lo).max(1e-9);
    g.map(|&v| {
        if ok(v) {
            let t = ((v - lo) / span * 255.0) as u8;
            [t, t, t]
        } else {
            [0; 3]
        }
    })
}

/// Watershed labels in pseudo-random colours (background black).
pub fn labels(l: &Grid<u32>) -> Picture {
    l.map(|&k| if k == 0 { [0; 3] } else { colour(k) })
}

/// A stable pseudo-random bright colour for label `k`.
pub fn colour(k: u32) -> [u8; 3] {
    let h = k.wrapping_mul(2_654_435_761);
    [(h >> 24) as u8 | 64, (h >> 16) as u8 | 64, (h >> 8) as u8 | 64]
}

/// The block size `k` with which a `base`-sized image was reduced to `work` (the labels of a
/// run at a working resolution; 1 when the sizes agree).
fn block_of(base: usize, work: usize) -> usize {
    (1..=base.max(1)).find(|&k| base.div_ceil(k) == work).unwrap_or(1)
}

/// The image with valid crowns tinted green, rejected ones red, centroids as white `+`
/// (labels at a coarser working resolution are drawn over the blocks they cover).
pub fn overlay(base: &Picture, s: &CrownStages) -> Picture {
    let mut out = base.clone();
    let verdict: Vec<Option<Verdict>> = std::iter::once(None)
        .chain((1..=s.markers.len() as u32).map(|k| s.crowns.iter().find(|c| c.label == k).map(|c| c.verdict)))
        .collect();
    let (kx, ky) = (block_of(base.width, s.labels.width), block_of(base.height, s.labels.height));
    for (i, px) in out.data.iter_mut().enumerate() {
        let (x, y) = ((i % base.width) / kx, (i / base.width) / ky);
        let Some(&l) = (x < s.labels.width && y < s.labels.height).then(|| s.labels.get(x, y)) else { continue };
        let tint = match verdict.get(l as usize).copied().flatten() {
            Some(Verdict::Valid) => [0u8, 255, 0],
            Some(_) => [255, 0, 0],
            None => continue,
        };
        for c in 0..3 {
            px[c] = ((px[c] as u16 * 2 + tint[c] as u16) / 3) as u8;
        }
    }
    for c in &s.crowns {
        let (x, y) = (c.centroid_px.0 as isize, c.centroid_px.1 as isize);
        for d in -3..=3isize {
            for (px, py) in [(x + d, y), (x, y + d)] {
                if px >= 0 && py >= 0 && (px as usize) < out.width && (py as usize) < out.height {
                    *out.get_mut(px as usize, py as usize) = [255; 3];
                }
            }
        }
    }
    out
}
