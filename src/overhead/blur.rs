//! Stage 3: Gaussian blur of the grey image (separable, edges clamped).

use serde::{Deserialize, Serialize};

use crate::raster::Grid;

/// The kernel reaches this many sigmas on each side.
const KERNEL_SIGMAS: f64 = 3.0;

/// Blur stage parameters.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct BlurParams {
    /// Gaussian sigma in metres. Default 0.2 m. The thesis blurs by one pixel of its ~0.3 m
    /// image (0.3 m), which at 0.1 m imagery also smooths away the narrow gaps between
    /// touching crowns (BENCHMARKS.md, OSBS_029). Below a tenth of a pixel no blur is applied.
    pub sigma_m: f64,
}

impl Default for BlurParams {
    fn default() -> Self {
        BlurParams { sigma_m: 0.2 }
    }
}

/// Normalised 1-D Gaussian kernel for `sigma_px`.
pub fn kernel(sigma_px: f64) -> Vec<f32> {
    let r = (KERNEL_SIGMAS * sigma_px).ceil().max(1.0) as i64;
    let k: Vec<f64> = (-r..=r).map(|i| (-(i * i) as f64 / (2.0 * sigma_px * sigma_px)).exp()).collect();
    let s: f64 = k.iter().sum();
    k.iter().map(|v| (v / s) as f32).collect()
}

/// Blurs `img` with a Gaussian of `p.sigma_m` metres at `pixel_m` metres per pixel.
pub fn blur(img: &Grid<f32>, p: &BlurParams, pixel_m: f64) -> Grid<f32> {
    let sigma_px = p.sigma_m / pixel_m;
    if sigma_px < 0.1 || img.is_empty() {
        return img.clone();
    }
    let k = kernel(sigma_px);
    convolve_cols(&convolve_rows(img, &k), &k)
}

/// Above this sigma (pixels) the Gaussian is approximated by three box filters (exact
/// variance; O(1) per pixel whatever the sigma).
const BOX_FROM_SIGMA_PX: f64 = 3.0;

fn convolve_rows(img: &Grid<f32>, k: &[f32]) -> Grid<f32> {
    let sigma_px = kernel_sigma(k);
    if sigma_px > BOX_FROM_SIGMA_PX {
        return box3_rows(img, sigma_px);
    }
    let (w, r) = (img.width, k.len() / 2);
    let mut out = vec![0.0f32; img.len()];
    let mut padded = vec![0.0f32; w + 2 * r];
    for (row, dst) in img.data.chunks(w).zip(out.chunks_mut(w)) {
        pad_clamped(row, r, &mut padded);
        // Tap-major: each tap is one vectorisable multiply-add over the whole row.
        for (j, &kv) in k.iter().enumerate() {
            for (d, &p) in dst.iter_mut().zip(&padded[j..j + w]) {
                *d += kv * p;
            }
        }
    }
    Grid::from_vec(w, img.height, out)
}

/// The column pass, one output row at a time (the same multiply-adds in the same order as
/// [`convolve_rows`] on the transposed grid, without the transposes).
fn convolve_cols(img: &Grid<f32>, k: &[f32]) -> Grid<f32> {
    let sigma_px = kernel_sigma(k);
    if sigma_px > BOX_FROM_SIGMA_PX {
        return box3_cols(img, sigma_px);
    }
    let (w, h, r) = (img.width, img.height, k.len() / 2);
    let mut out = vec![0.0f32; img.len()];
    for (y, dst) in out.chunks_mut(w).enumerate() {
        for (j, &kv) in k.iter().enumerate() {
            let sy = (y + j).saturating_sub(r).min(h - 1); // edges clamped
            for (d, &p) in dst.iter_mut().zip(&img.data[sy * w..(sy + 1) * w]) {
                *d += kv * p;
            }
        }
    }
    Grid::from_vec(w, h, out)
}

/// [`box3_rows`] down the columns: each box pass runs over whole rows with one running sum
/// per column.
fn box3_cols(img: &Grid<f32>, sigma_px: f64) -> Grid<f32> {
    let (w, h) = (img.width, img.height);
    let mut cur = img.data.clone();
    let mut next = vec![0.0f32; img.len()];
    let mut acc = vec![0.0f64; w];
    for r in box_radii(sigma_px) {
        running_box_cols(&cur, w, h, r, &mut acc, &mut next);
        std::mem::swap(&mut cur, &mut next);
    }
    Grid::from_vec(w, h, cur)
}

/// [`running_box`] along every column of `src` (`w x h`) at once, into `dst`.
fn running_box_cols(src: &[f32], w: usize, h: usize, r: usize, acc: &mut [f64], dst: &mut [f32]) {
    let n = 2 * r + 1;
    let inv = 1.0 / n as f64;
    // Row `t` of the column padded by `r` clamped rows on each side.
    let padded = |t: usize| {
        let y = t.saturating_sub(r).min(h - 1);
        &src[y * w..(y + 1) * w]
    };
    for (x, a) in acc.iter_mut().enumerate() {
        *a = (0..n).map(|t| padded(t)[x] as f64).sum();
    }
    let len = h + 2 * r;
    for y in 0..h {
        for (d, a) in dst[y * w..(y + 1) * w].iter_mut().zip(acc.iter()) {
            *d = (*a * inv) as f32;
        }
        if y + n < len {
            let (add, sub) = (padded(y + n), padded(y));
            for ((a, &p), &q) in acc.iter_mut().zip(add).zip(sub) {
                *a += p as f64 - q as f64;
            }
        }
    }
}

/// The sigma a normalised kernel was built for (from its variance).
fn kernel_sigma(k: &[f32]) -> f64 {
    let r = (k.len() / 2) as f64;
    k.iter().enumerate().map(|(i, &v)| v as f64 * (i as f64 - r).powi(2)).sum::<f64>().sqrt()
}

fn pad_clamped(row: &[f32], r: usize, padded: &mut [f32]) {
    let w = row.len();
    padded[r..r + w].copy_from_slice(row);
    for i in 0..r {
        padded[i] = row[0];
        padded[r + w + i] = row[w - 1];
    }
}

/// Radii of three boxes whose combined variance is closest to `sigma_px^2` (odd widths
/// `wl` and `wl + 2`, as Kovesi's fast almost-Gaussian filtering).
fn box_radii(sigma_px: f64) -> [usize; 3] {
    let ideal = (4.0 * sigma_px * sigma_px + 1.0).sqrt();
    let wl = {
        let f = ideal.floor() as i64;
        if f % 2 == 0 {
            f - 1
        } else {
            f
        }
    }
    .max(1) as f64;
    let m = ((12.0 * sigma_px * sigma_px - 3.0 * wl * wl - 12.0 * wl - 9.0) / (-4.0 * wl - 4.0)).round() as usize;
    let r = |wd: f64| (wd as usize) / 2;
    [0, 1, 2].map(|i| if i < m { r(wl) } else { r(wl + 2.0) })
}

/// Three passes of running boxes approximating a Gaussian of `sigma_px`.
fn box3_rows(img: &Grid<f32>, sigma_px: f64) -> Grid<f32> {
    let w = img.width;
    let mut out = img.data.clone();
    let radii = box_radii(sigma_px);
    let len = w + 2 * radii.iter().max().copied().unwrap_or(0);
    let mut padded = vec![0.0f32; ROWS_AT_ONCE * len];
    let mut blocks = out.chunks_exact_mut(ROWS_AT_ONCE * w);
    for block in &mut blocks {
        for &r in &radii {
            running_box_rows(block, w, r, &mut padded);
        }
    }
    for dst in blocks.into_remainder().chunks_mut(w) {
        for &r in &radii {
            let p = &mut padded[..w + 2 * r];
            pad_clamped(dst, r, p);
            running_box(p, r, dst);
        }
    }
    Grid::from_vec(w, img.height, out)
}

/// Rows whose running sums advance together (independent chains of additions).
const ROWS_AT_ONCE: usize = 8;

/// [`running_box`] on `ROWS_AT_ONCE` rows of `w` pixels in place, the same additions for
/// each row.
fn running_box_rows(block: &mut [f32], w: usize, r: usize, padded: &mut [f32]) {
    let (n, len) = (2 * r + 1, w + 2 * r);
    let inv = 1.0 / n as f64;
    let mut pads: [&mut [f32]; ROWS_AT_ONCE] = {
        let mut it = padded.chunks_exact_mut(padded.len() / ROWS_AT_ONCE).map(|p| &mut p[..len]);
        std::array::from_fn(|_| it.next().expect("ROWS_AT_ONCE pads"))
    };
    for (p, row) in pads.iter_mut().zip(block.chunks_exact(w)) {
        pad_clamped(row, r, p);
    }
    let mut acc: [f64; ROWS_AT_ONCE] = std::array::from_fn(|k| pads[k][..n].iter().map(|&v| v as f64).sum());
    let mut rows: Vec<&mut [f32]> = block.chunks_exact_mut(w).collect();
    for x in 0..w {
        for k in 0..ROWS_AT_ONCE {
            rows[k][x] = (acc[k] * inv) as f32;
        }
        if x + n < len {
            for k in 0..ROWS_AT_ONCE {
                acc[k] += pads[k][x + n] as f64 - pads[k][x] as f64;
            }
        }
    }
}

fn running_box(padded: &[f32], r: usize, dst: &mut [f32]) {
    let n = 2 * r + 1;
    let inv = 1.0 / n as f64;
    let mut acc: f64 = padded[..n].iter().map(|&v| v as f64).sum();
    for (x, d) in dst.iter_mut().enumerate() {
        *d = (acc * inv) as f32;
        if x + n < padded.len() {
            acc += padded[x + n] as f64 - padded[x] as f64;
        }
    }
}

/// The transposed grid (so column passes run as cache-friendly row passes).
pub fn transpose<T: Copy + Default>(g: &Grid<T>) -> Grid<T> {
    let (w, h) = (g.width, g.height);
    let mut out = vec![T::default(); g.len()];
    const B: usize = 32;
    for by in (0..h).step_by(B) {
        for bx in (0..w).step_by(B) {
            for y in by..(by + B).min(h) {
                for x in bx..(bx + B).min(w) {
                    out[x * h + y] = g.data[y * w + x];
                }
            }
        }
    }
    Grid::from_vec(h, w, out)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn kernel_is_normalised_and_symmetric() {
        let k = kernel(1.5);
        assert!((k.iter().sum::<f32>() - 1.0).abs() < 1e-6);
        assert_eq!(k.len(), 11);
        assert_eq!(k[0], k[10]);
    }

    #[test]
    fn blur_keeps_mass_and_spreads_an_impulse() {
        let mut g = Grid::filled(21, 21, 0.0f32);
        *g.get_mut(10, 10) = 1.0;
        let b = blur(&g, &BlurParams { sigma_m: 1.0 }, 1.0);
        assert!((b.data.iter().sum::<f32>() - 1.0).abs() < 1e-5);
        assert!(*b.get(10, 10) < 0.2 && *b.get(11, 10) > 0.05);
        assert!((b.get(11, 10) - b.get(10, 11)).abs() < 1e-7);
    }

    #[test]
    fn box_approximation_is_close_to_the_gaussian() {
        let mut g = Grid::filled(81, 1, 0.0f32);
        *g.get_mut(40, 0) = 1.0;
        let k = kernel(5.0);
        let exact: Vec<f32> =
            (0..81).map(|x| if (x as i64 - 40).abs() <= 15 { k[(x as i64 - 40 + 15) as usize] } else { 0.0 }).collect();
        let approx = box3_rows(&g, 5.0);
        let err = exact.iter().zip(&approx.data).map(|(a, b)| (a - b).abs()).fold(0.0f32, f32::max);
        assert!(err < 0.05 * k[15], "max error {err} vs peak {}", k[15]);
        assert!((approx.data.iter().sum::<f32>() - 1.0).abs() < 1e-5);
    }

    /// The column passes give bit for bit the row passes on the transposed grid.
    #[test]
    fn column_passes_equal_transposed_row_passes() {
        let (w, h) = (23, 31);
        let g = Grid::from_vec(w, h, (0..w * h).map(|i| ((i * 7919) % 251) as f32 * 0.37 - 20.0).collect());
        for sigma in [0.6, 2.0, 4.5, 9.0] {
            let k = kernel(sigma);
            let want = transpose(&convolve_rows(&transpose(&g), &k));
            let got = convolve_cols(&g, &k);
            assert!(want.data.iter().zip(&got.data).all(|(a, b)| a.to_bits() == b.to_bits()), "sigma {sigma}");
        }
    }

    #[test]
    fn constant_image_is_unchanged() {
        let g = Grid::filled(5, 3, 7.0f32);
        let b = blur(&g, &BlurParams { sigma_m: 2.0 }, 1.0);
        assert!(b.data.iter().all(|v| (v - 7.0).abs() < 1e-5));
    }
}
