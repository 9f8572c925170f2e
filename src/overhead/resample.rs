//! Stage 0: the working resolution. The crown parameters are in metres and crowns span
//! 1.5-12 m, so a fine orthophoto (e.g. 0.1 m) carries far more pixels than crown detection
//! needs. Blocks of `k x k` input pixels are averaged into one working pixel (area
//! averaging, no-data pixels left out), with `k` the integer closest to
//! `work_gsd_m / pixel_m`; every later stage runs on the working raster, and its georeference
//! maps the results back to world coordinates.

use serde::{Deserialize, Serialize};

use crate::geo::GeoRef;
use crate::io::geotiff::{Raster, SampleKind};
use crate::raster::Grid;

/// Working-resolution parameters.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct ResampleParams {
    /// Ground sample distance the RGB stages work at, metres; the input is averaged over
    /// whole blocks of pixels to the nearest integer multiple of its own pixel size, and is
    /// never upsampled. 0 = the input's native resolution. Default 0 (native): at 0.3 m (the
    /// thesis's own pixel size; `presets/crowns_fast.json`) the crown stages take less
    /// CPU and lose narrow crowns (BENCHMARKS.md: the crown benchmark and OSBS_029).
    pub work_gsd_m: f64,
}

impl Default for ResampleParams {
    fn default() -> Self {
        ResampleParams { work_gsd_m: 0.0 }
    }
}

/// The block size `k` (input pixels per working pixel, per axis) for `pixel_m` input pixels.
pub fn factor(pixel_m: f64, p: &ResampleParams) -> usize {
    if !(p.work_gsd_m > 0.0 && pixel_m > 0.0) {
        return 1;
    }
    ((p.work_gsd_m / pixel_m).round() as usize).max(1)
}

/// The georeference of the working raster: pixels `k` times larger, same corner.
pub fn scaled_georef(g: &GeoRef, k: usize, width: usize, height: usize) -> GeoRef {
    let mut t = g.transform;
    for i in [1, 2, 4, 5] {
        t.0[i] *= k as f64;
    }
    let mut out = GeoRef::new(t, g.crs, width.div_ceil(k), height.div_ceil(k));
    out.map_crs = g.map_crs;
    out
}

/// The raster averaged over `k x k` blocks (partial blocks at the right and bottom edges
/// average the pixels they hold). A block with no valid pixel is NaN in every band.
pub fn downsample(r: &Raster, k: usize) -> Raster {
    if k <= 1 {
        return r.clone();
    }
    let (w, h) = (r.width(), r.height());
    let (ow, oh) = (w.div_ceil(k), h.div_ceil(k));
    let nb = r.bands.len();
    let all_valid = r.nodata.is_none() && matches!(r.kind, SampleKind::U8 | SampleKind::U16 | SampleKind::I16);
    let mut out = vec![vec![0.0f32; ow * oh]; nb];
    let mut sums = vec![vec![0.0f32; ow]; nb];
    let mut counts = vec![0u32; ow];
    for oy in 0..oh {
        sums.iter_mut().for_each(|s| s.fill(0.0));
        counts.fill(0);
        for y in oy * k..((oy + 1) * k).min(h) {
            let row = y * w;
            if all_valid {
                for (b, s) in sums.iter_mut().enumerate() {
                    add_row(&r.bands[b].data[row..row + w], k, s);
                }
                for (ox, c) in counts.iter_mut().enumerate() {
                    *c += (((ox + 1) * k).min(w) - ox * k) as u32;
                }
            } else {
                add_valid_row(r, row, k, &mut sums, &mut counts);
            }
        }
        for (b, s) in sums.iter().enumerate() {
            let dst = &mut out[b][oy * ow..(oy + 1) * ow];
            for ((d, &v), &c) in dst.iter_mut().zip(s).zip(&counts) {
                *d = if c == 0 { f32::NAN } else { v / c as f32 };
            }
        }
    }
    let bands = out.into_iter().map(|d| Grid::from_vec(ow, oh, d)).collect();
    let georef = scaled_georef(&r.georef, k, w, h);
    let height = r.height.as_ref().map(|g| block_mean(g, k));
    Raster { bands, kind: r.kind, nodata: None, georef, path: r.path.clone(), height }
}

/// The grid averaged over `k x k` blocks, NaN cells left out (partial blocks at the right
/// and bottom edges average what they hold; a block of NaN only is NaN).
pub fn block_mean(g: &Grid<f32>, k: usize) -> Grid<f32> {
    let k = k.max(1);
    let (ow, oh) = (g.width.div_ceil(k), g.height.div_ceil(k));
    let mut sum = vec![(0.0f64, 0u32); ow * oh];
    for (i, &v) in g.data.iter().enumerate() {
        if v.is_finite() {
            let s = &mut sum[(i / g.width / k) * ow + (i % g.width) / k];
            *s = (s.0 + f64::from(v), s.1 + 1);
        }
    }
    Grid::from_vec(
        ow,
        oh,
        sum.iter().map(|&(s, n)| if n == 0 { f32::NAN } else { (s / f64::from(n)) as f32 }).collect(),
    )
}

/// Adds one input row into the block sums (`k` pixels per block).
fn add_row(src: &[f32], k: usize, sums: &mut [f32]) {
    for (s, block) in sums.iter_mut().zip(src.chunks(k)) {
        *s += block.iter().sum::<f32>();
    }
}

/// Adds the valid pixels of one input row (row-major offset `row`) into the block sums.
fn add_valid_row(r: &Raster, row: usize, k: usize, sums: &mut [Vec<f32>], counts: &mut [u32]) {
    for x in 0..r.width() {
        let i = row + x;
        if !r.is_valid(i) {
            continue;
        }
        counts[x / k] += 1;
        for (b, s) in sums.iter_mut().enumerate() {
            s[x / k] += r.bands[b].data[i];
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::geo::{Crs, GeoTransform};

    fn raster(w: usize, h: usize, v: impl Fn(usize, usize) -> f32, kind: SampleKind) -> Raster {
        let band = Grid::from_vec(w, h, (0..w * h).map(|i| v(i % w, i / w)).collect());
        Raster {
            bands: vec![band.clone(), band.clone(), band],
            kind,
            nodata: None,
            georef: GeoRef::new(GeoTransform::north_up(500.0, 900.0, 0.1, 0.1), Crs::from_epsg(32617).unwrap(), w, h),
            path: "t.tif".into(),
            height: None,
        }
    }

    #[test]
    fn block_mean_leaves_out_nan_and_averages_partial_blocks() {
        let g = Grid::from_vec(3, 2, vec![1.0, 3.0, 5.0, f32::NAN, 2.0, f32::NAN]);
        let m = block_mean(&g, 2);
        assert_eq!((m.width, m.height), (2, 1));
        assert_eq!(m.data[0], 2.0);
        assert_eq!(m.data[1], 5.0);
        assert!(block_mean(&Grid::from_vec(1, 1, vec![f32::NAN]), 2).data[0].is_nan());
        // The height model of a raster is averaged with its bands.
        let mut r = raster(4, 4, |x, _| x as f32, SampleKind::U8);
        r.height = Some(Grid::from_vec(4, 4, (0..16).map(|i| (i % 4) as f32).collect()));
        let d = downsample(&r, 2);
        assert_eq!(d.height.as_ref().map(|h| h.data.clone()), Some(vec![0.5, 2.5, 0.5, 2.5]));
    }

    #[test]
    fn factor_rounds_to_whole_blocks_and_never_upsamples() {
        let p = ResampleParams { work_gsd_m: 0.3 };
        assert_eq!(factor(0.1, &p), 3);
        assert_eq!(factor(0.12, &p), 3);
        assert_eq!(factor(0.5, &p), 1);
        assert_eq!(factor(0.1, &ResampleParams { work_gsd_m: 0.0 }), 1);
    }

    #[test]
    fn blocks_are_averaged_and_edges_hold_partial_blocks() {
        let r = raster(5, 4, |x, y| (x + 10 * y) as f32, SampleKind::U8);
        let d = downsample(&r, 2);
        assert_eq!((d.width(), d.height()), (3, 2));
        // Block (0,0): 0, 1, 10, 11; block (2,0): 4, 14 (one column); block (2,1): 24, 34.
        assert_eq!(d.bands[1].data, vec![5.5, 7.5, 9.0, 25.5, 27.5, 29.0]);
        let (e, n) = d.georef.to_map(1.0, 1.0);
        assert!((e - 500.2).abs() < 1e-9 && (n - 899.8).abs() < 1e-9);
        assert!((d.georef.pixel_m - 0.2).abs() < 1e-12);
    }

    #[test]
    fn averaging_while_decoding_equals_averaging_after() {
        let (w, h) = (37, 29);
        let px: Vec<[u8; 3]> =
            (0..w * h).map(|i| [(i * 7 % 251) as u8, (i * 13 % 253) as u8, (i % 256) as u8]).collect();
        let georef = GeoRef::new(GeoTransform::north_up(500.0, 900.0, 0.1, 0.1), Crs::from_epsg(32617).unwrap(), w, h);
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("t.tif");
        crate::io::geotiff_write::write_rgb8(&path, &Grid::from_vec(w, h, px), &georef).unwrap();
        let mut tif = crate::io::geotiff::GeoTiff::open(&path).unwrap();
        for (x0, y0, ww, wh, k) in [(0, 0, 37, 29, 3), (6, 3, 20, 17, 3), (4, 2, 40, 40, 2), (0, 0, 5, 5, 4)] {
            let binned = tif.read_window_binned(x0, y0, ww, wh, k).unwrap();
            let after = downsample(&tif.read_window(x0, y0, ww, wh).unwrap(), k);
            for b in 0..3 {
                assert_eq!(binned.bands[b], after.bands[b], "window {x0},{y0} {ww}x{wh} k={k} band {b}");
            }
            assert_eq!(binned.georef, after.georef);
        }
    }

    #[test]
    fn no_data_pixels_are_left_out() {
        let mut r = raster(4, 2, |x, _| if x == 0 { f32::NAN } else { 3.0 }, SampleKind::F32);
        r.bands[0].data[1] = 5.0;
        let d = downsample(&r, 2);
        // Block 0: column 0 is no data, so band 0 averages pixels (1, 0) = 5 and (1, 1) = 3.
        assert_eq!(d.bands[0].data[0], (5.0 + 3.0) / 2.0);
        assert_eq!(d.bands[1].data, vec![3.0, 3.0]);
        let all_nan = raster(2, 2, |_, _| f32::NAN, SampleKind::F32);
        assert!(downsample(&all_nan, 2).bands[0].data[0].is_nan());
    }
}
