//! The image-wide statistics of the RGB stages, so a tile of an image, or of a region, is
//! processed as the whole image would be.
//!
//! Four values of the RGB pipeline are relative to the image: the 0-255 scale of a float
//! raster (from its largest sample), the binary level (a fraction of the mean grey of the
//! vegetation pixels), and the GWDT weights and brightness term (relative to the mean blurred
//! grey of the cleaned crowns). A window computes them from its own pixels unless it is given
//! [`SceneStats`]. Tiled runs and regions give every tile the statistics of the whole, summed
//! over the tiles' cores in two passes, since the second needs the first's mean grey:
//! 1. [`grey_sums`]: largest sample and vegetation grey, pixel by pixel (the core alone);
//! 2. [`crown_sums`]: the stages up to the cleaned mask, then the blurred greys on it (the
//!    core with its overlap, as the blur and the noise filter reach beyond a pixel).
//!
//! Sums of parts add up, so any split of the image gives the same statistics.

use std::borrow::Cow;

use serde::{Deserialize, Serialize};

use crate::error::Result;
use crate::io::geotiff::Raster;
use crate::overhead::{binary, blur, green, resample, BlurParams, CrownParams};
use crate::raster::Grid;

/// The 0-255 scales a raster can take (see [`green::scale_for`]), in the order of
/// [`GreySums::grey`].
const SCALES: [f32; 3] = [255.0, 1.0, 255.0 / 65535.0];

/// A sum and a count; parts add up.
#[derive(Debug, Clone, Copy, Default, PartialEq, Serialize, Deserialize)]
pub struct Sum {
    /// Sum of the values.
    pub sum: f64,
    /// Number of values.
    pub n: u64,
}

impl std::ops::Add for Sum {
    type Output = Sum;

    fn add(self, o: Sum) -> Sum {
        Sum { sum: self.sum + o.sum, n: self.n + o.n }
    }
}

impl Sum {
    /// The mean; `None` when empty.
    pub fn mean(&self) -> Option<f64> {
        (self.n > 0).then(|| self.sum / self.n as f64)
    }

    /// The sum of `g` where `mask` holds, inside the rectangle `core` (clipped to the grid).
    fn over(g: &Grid<f32>, mask: &Grid<bool>, core: Rect) -> Sum {
        let mut s = Sum::default();
        for y in core.1..(core.1 + core.3).min(g.height) {
            for x in core.0..(core.0 + core.2).min(g.width) {
                let i = y * g.width + x;
                if mask.data[i] {
                    s.sum += g.data[i] as f64;
                    s.n += 1;
                }
            }
        }
        s
    }
}

/// A pixel rectangle `(x0, y0, w, h)`.
pub type Rect = (usize, usize, usize, usize);

/// Pass 1 of a part: its largest valid sample, and the sum of the vegetation grey under each
/// possible 0-255 scale (the whole's largest sample picks one).
#[derive(Debug, Clone, Copy, Default, PartialEq, Serialize, Deserialize)]
pub struct GreySums {
    /// The largest valid sample of the first three bands (0 when none).
    pub max: f32,
    /// The grey of the vegetation pixels under each of `SCALES`.
    pub grey: [Sum; 3],
}

impl std::ops::Add for GreySums {
    type Output = GreySums;

    fn add(self, o: GreySums) -> GreySums {
        let mut grey = self.grey;
        grey.iter_mut().zip(o.grey).for_each(|(a, b)| *a = *a + b);
        GreySums { max: self.max.max(o.max), grey }
    }
}

/// Pass 2 of a part: the sums of the blurred greys over the cleaned crowns.
#[derive(Debug, Clone, Copy, Default, PartialEq, Serialize, Deserialize)]
pub struct CrownSums {
    /// The grey blurred by `watershed.grey_weight_sigma_m` (the GWDT weights).
    pub weight: Sum,
    /// The grey blurred by `watershed.brightness_sigma_m` (empty when `brightness_m` is 0).
    pub brightness: Sum,
}

impl std::ops::Add for CrownSums {
    type Output = CrownSums;

    fn add(self, o: CrownSums) -> CrownSums {
        CrownSums { weight: self.weight + o.weight, brightness: self.brightness + o.brightness }
    }
}

/// The statistics a window uses instead of its own (`None`: the window's own).
#[derive(Debug, Clone, Copy, Default, PartialEq, Serialize, Deserialize)]
pub struct SceneStats {
    /// The factor that brings samples to 0-255.
    pub scale: Option<f32>,
    /// The mean grey of the vegetation pixels (the binary level's reference).
    pub grey_mean: Option<f64>,
    /// The mean of the GWDT's blurred grey over the cleaned crowns.
    pub weight_mean: Option<f64>,
    /// The mean of the brightness term's blurred grey over the cleaned crowns.
    pub brightness_mean: Option<f64>,
}

impl SceneStats {
    /// The statistics of pass 1 for a raster of sample kind `kind`.
    pub fn from_grey(s: &GreySums, kind: crate::io::geotiff::SampleKind) -> SceneStats {
        let scale = green::scale_for(kind, s.max);
        let k = SCALES.iter().position(|&v| v == scale).unwrap_or(1);
        SceneStats { scale: Some(scale), grey_mean: s.grey[k].mean(), ..SceneStats::default() }
    }

    /// These statistics with pass 2's (an empty sum leaves the window's own).
    pub fn with_crowns(self, s: &CrownSums) -> SceneStats {
        SceneStats { weight_mean: s.weight.mean(), brightness_mean: s.brightness.mean(), ..self }
    }
}

/// Pass 1 on the window `r` (input pixels): the sums over `core`, a rectangle of the working
/// grid (see [`work_core`]).
pub fn grey_sums(r: &Raster, p: &CrownParams, core: Rect) -> Result<GreySums> {
    green::check_green(r, &p.green)?;
    let work = working(r, p);
    let (w, h) = (work.width(), work.height());
    let (rb, gb, bb) = (&work.bands[0].data, &work.bands[1].data, &work.bands[2].data);
    let mut out = GreySums::default();
    let core_px = || {
        (core.1..(core.1 + core.3).min(h)).flat_map(move |y| (core.0..(core.0 + core.2).min(w)).map(move |x| y * w + x))
    };
    for i in core_px().filter(|&i| work.is_valid(i)) {
        out.max = out.max.max(rb[i]).max(gb[i]).max(bb[i]);
    }
    for (&s, sum) in SCALES.iter().zip(out.grey.iter_mut()) {
        let mask = green::green_mask(&green::green_index(&work, s, &p.green), &p.green);
        for i in core_px().filter(|&i| work.is_valid(i) && mask.data[i]) {
            sum.sum += (s * green::luma(rb[i], gb[i], bb[i])) as f64;
            sum.n += 1;
        }
    }
    Ok(out)
}

/// Pass 2 on the window `r` (input pixels) with pass 1's statistics: the sums over `core`,
/// a rectangle of the working grid.
pub fn crown_sums(r: &Raster, p: &CrownParams, stats: &SceneStats, core: Rect) -> Result<CrownSums> {
    let own = green::check_green(r, &p.green)?;
    let work = working(r, p);
    let px = work.georef.pixel_m;
    let scale = stats.scale.unwrap_or(own);
    let mask = green::green_mask(&green::green_index(&work, scale, &p.green), &p.green);
    let grey = green::grey(&work, scale, &mask);
    let blurred = blur::blur(&grey, &p.blur, px);
    let level_of = stats.grey_mean.or_else(|| grey.mean_on(&mask));
    let cleaned = binary::remove_small(&binary::binarize_about(&blurred, level_of, &p.binary), &p.binary, px);
    let sum_of = |sigma_m: f64| Sum::over(&blur::blur(&grey, &BlurParams { sigma_m }, px), &cleaned, core);
    let w = &p.watershed;
    Ok(CrownSums {
        weight: if w.grey_weight > 0.0 { sum_of(w.grey_weight_sigma_m) } else { Sum::default() },
        brightness: if w.brightness_m > 0.0 { sum_of(w.brightness_sigma_m) } else { Sum::default() },
    })
}

/// Whether statistics computed with `a` hold for `b`: the parameters of the stages they come
/// from are the same (the later stages' may differ).
pub fn same_inputs(a: &CrownParams, b: &CrownParams) -> bool {
    let (wa, wb) = (&a.watershed, &b.watershed);
    (a.source, &a.resample, &a.green, &a.blur, &a.binary) == (b.source, &b.resample, &b.green, &b.blur, &b.binary)
        && (wa.grey_weight, wa.grey_weight_sigma_m, wa.brightness_m, wa.brightness_sigma_m)
            == (wb.grey_weight, wb.grey_weight_sigma_m, wb.brightness_m, wb.brightness_sigma_m)
}

/// The raster at the working resolution of `p` (itself when that is its own).
fn working<'a>(r: &'a Raster, p: &CrownParams) -> Cow<'a, Raster> {
    match resample::factor(r.georef.pixel_m, &p.resample) {
        1 => Cow::Borrowed(r),
        k => Cow::Owned(resample::downsample(r, k)),
    }
}

/// The working-grid rectangle of the input-pixel core `core` of a window whose top-left is
/// `origin` (input pixels; multiples of `k`, the working block size): the blocks whose first
/// pixel lies in the core.
pub fn work_core(core: Rect, origin: (usize, usize), k: usize) -> Rect {
    let k = k.max(1);
    let span = |a: usize, len: usize, o: usize| {
        let (s, e) = (a.div_ceil(k), (a + len).div_ceil(k));
        (s - o / k, e - s)
    };
    let (x, w) = span(core.0, core.2, origin.0);
    let (y, h) = span(core.1, core.3, origin.1);
    (x, y, w, h)
}

/// The mean the stages normalise by: `given`, else `own`; as `Grid::mean_scale_on` (at least
/// 1e-6, 1 when there is none).
pub(crate) fn mean_scale(given: Option<f64>, own: impl FnOnce() -> Option<f64>) -> f32 {
    given.or_else(own).map_or(1.0, |m| m.max(1e-6) as f32)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn sums_add_and_work_core_takes_the_blocks_starting_in_the_core() {
        let a = Sum { sum: 2.0, n: 1 } + Sum { sum: 4.0, n: 2 };
        assert_eq!(a.mean(), Some(2.0));
        assert_eq!(Sum::default().mean(), None);
        assert_eq!(work_core((10, 20, 5, 7), (10, 20), 1), (0, 0, 5, 7));
        assert_eq!(work_core((6, 0, 6, 5), (3, 0), 3), (1, 0, 2, 2));
        // blocks start at 0, 3, 6, 9: 9 and 12 start in [7, 13), seen from a window at 3
        assert_eq!(work_core((7, 0, 6, 1), (3, 0), 3), (2, 0, 2, 1));
    }
}
