//! The georeferencing error of the overhead image: a systematic offset plus a smooth warp.
//!
//! 1. The offset has a random direction and carries `offset_fraction` of the error variance.
//! 2. The warp is a sum of random plane waves (wavelength around `wavelength_m`) per axis,
//!    rescaled on a sample grid over the world so that the total RMS displacement
//!    `sqrt(|offset|^2 + mean |warp|^2)` equals `rms_m` exactly.
//! 3. [`GeorefError::displacement`] is where a ground point *appears* in the image relative
//!    to where it is: a feature at `p` is drawn at `p + d(p)`.

use rand::Rng;
use serde::{Deserialize, Serialize};

/// Number of plane waves in the warp.
const N_WAVES: usize = 6;
/// Samples per axis when normalising the warp RMS.
const RMS_SAMPLES: usize = 32;

/// Parameters of the overhead image's georeferencing error.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct GeorefErrorParams {
    /// Total RMS displacement, metres (default 2.1, the thesis image's error).
    pub rms_m: f64,
    /// Share of the error variance that is a constant offset (default 0.5).
    pub offset_fraction: f64,
    /// Typical wavelength of the smooth warp, metres (default 150).
    pub wavelength_m: f64,
}

impl Default for GeorefErrorParams {
    fn default() -> Self {
        GeorefErrorParams { rms_m: 2.1, offset_fraction: 0.5, wavelength_m: 150.0 }
    }
}

/// One warp component: displacement `(ax, ay) * sin(kx x + ky y + phase)`.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct WarpWave {
    /// Amplitude of the east displacement, metres.
    pub ax: f64,
    /// Amplitude of the north displacement, metres.
    pub ay: f64,
    /// Wavenumber along x (east), radians per metre.
    pub kx: f64,
    /// Wavenumber along y (north), radians per metre.
    pub ky: f64,
    /// Phase, radians.
    pub phase: f64,
}

/// A drawn georeferencing error.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct GeorefError {
    /// Systematic offset `(east, north)`, metres.
    pub offset_m: [f64; 2],
    /// Plane waves of the smooth warp.
    pub waves: Vec<WarpWave>,
}

impl GeorefError {
    /// No error at all.
    pub fn none() -> GeorefError {
        GeorefError { offset_m: [0.0, 0.0], waves: Vec::new() }
    }

    /// Draws an error over a `size_m` square world.
    pub fn generate(rng: &mut impl Rng, p: &GeorefErrorParams, size_m: f64) -> GeorefError {
        let frac = p.offset_fraction.clamp(0.0, 1.0);
        let rms = p.rms_m.max(0.0);
        let dir = rng.gen_range(0.0..std::f64::consts::TAU);
        let off = rms * frac.sqrt();
        let mut e = GeorefError { offset_m: [off * dir.cos(), off * dir.sin()], waves: Vec::new() };
        for _ in 0..N_WAVES {
            let lambda = p.wavelength_m.max(1.0) * rng.gen_range(0.6..1.6);
            let a = rng.gen_range(0.0..std::f64::consts::TAU);
            let k = std::f64::consts::TAU / lambda;
            e.waves.push(WarpWave {
                ax: rng.gen_range(-1.0..1.0),
                ay: rng.gen_range(-1.0..1.0),
                kx: k * a.cos(),
                ky: k * a.sin(),
                phase: rng.gen_range(0.0..std::f64::consts::TAU),
            });
        }
        let target = rms * (1.0 - frac).sqrt();
        let current = e.warp_rms(size_m);
        let scale = if current > 1e-12 { target / current } else { 0.0 };
        for w in &mut e.waves {
            w.ax *= scale;
            w.ay *= scale;
        }
        e
    }

    /// Displacement `(de, dn)` of the image content at local point `(x, y)`.
    #[inline]
    pub fn displacement(&self, x: f64, y: f64) -> (f64, f64) {
        let (mut dx, mut dy) = (self.offset_m[0], self.offset_m[1]);
        for w in &self.waves {
            let s = (w.kx * x + w.ky * y + w.phase).sin();
            dx += w.ax * s;
            dy += w.ay * s;
        }
        (dx, dy)
    }

    /// The true point shown at image point `(x, y)` (fixed-point inverse of the warp).
    pub fn true_point_of_image(&self, x: f64, y: f64) -> (f64, f64) {
        let (mut px, mut py) = (x, y);
        for _ in 0..3 {
            let (dx, dy) = self.displacement(px, py);
            px = x - dx;
            py = y - dy;
        }
        (px, py)
    }

    fn warp_rms(&self, size_m: f64) -> f64 {
        let mut s = 0.0;
        for j in 0..RMS_SAMPLES {
            for i in 0..RMS_SAMPLES {
                let x = (i as f64 + 0.5) / RMS_SAMPLES as f64 * size_m;
                let y = (j as f64 + 0.5) / RMS_SAMPLES as f64 * size_m;
                let (dx, dy) = self.displacement(x, y);
                let (wx, wy) = (dx - self.offset_m[0], dy - self.offset_m[1]);
                s += wx * wx + wy * wy;
            }
        }
        (s / (RMS_SAMPLES * RMS_SAMPLES) as f64).sqrt()
    }

    /// Total RMS displacement over a `size_m` world (offset and warp), metres.
    pub fn rms(&self, size_m: f64) -> f64 {
        let w = self.warp_rms(size_m);
        (self.offset_m[0].powi(2) + self.offset_m[1].powi(2) + w * w).sqrt()
    }
}

/// Spacing of the precomputed inverse-warp grid, metres (the warp's wavelengths are at
/// least ~90 m at the default, so bilinear interpolation errs by about 1 mm per metre of
/// warp amplitude).
pub const WARP_GRID_M: f64 = 1.0;

/// The inverse warp ([`GeorefError::true_point_of_image`]) sampled on a grid, bilinear.
pub struct InverseWarpGrid {
    x0: f64,
    y0: f64,
    n: usize,
    d: Vec<[f64; 2]>,
}

impl InverseWarpGrid {
    /// Samples the inverse warp over `[lo, hi]` in both axes.
    pub fn new(e: &GeorefError, lo: f64, hi: f64) -> InverseWarpGrid {
        let n = ((hi - lo) / WARP_GRID_M).ceil() as usize + 2;
        use rayon::prelude::*;
        let d = (0..n * n)
            .into_par_iter()
            .map(|k| {
                let (x, y) = (lo + (k % n) as f64 * WARP_GRID_M, lo + (k / n) as f64 * WARP_GRID_M);
                let (px, py) = e.true_point_of_image(x, y);
                [px - x, py - y]
            })
            .collect();
        InverseWarpGrid { x0: lo, y0: lo, n, d }
    }
    /// The true point shown at image point `(x, y)`.
    #[inline]
    pub fn true_point(&self, x: f64, y: f64) -> (f64, f64) {
        let last = (self.n - 2) as f64;
        let fx = ((x - self.x0) / WARP_GRID_M).clamp(0.0, last + 0.999_999);
        let fy = ((y - self.y0) / WARP_GRID_M).clamp(0.0, last + 0.999_999);
        let (i, j) = (fx as usize, fy as usize);
        let (tx, ty) = (fx - i as f64, fy - j as f64);
        let k = j * self.n + i;
        let mut out = [0.0; 2];
        for (a, o) in out.iter_mut().enumerate() {
            let top = self.d[k][a] * (1.0 - tx) + self.d[k + 1][a] * tx;
            let bottom = self.d[k + self.n][a] * (1.0 - tx) + self.d[k + self.n + 1][a] * tx;
            *o = top * (1.0 - ty) + bottom * ty;
        }
        (x + out[0], y + out[1])
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::SeedableRng;

    #[test]
    fn rms_is_exact_and_inverse_works() {
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(5);
        let e = GeorefError::generate(&mut rng, &GeorefErrorParams::default(), 300.0);
        assert!((e.rms(300.0) - 2.1).abs() < 1e-9, "{}", e.rms(300.0));
        let (x, y) = (120.0, 80.0);
        let (dx, dy) = e.displacement(x, y);
        let (px, py) = e.true_point_of_image(x + dx, y + dy);
        assert!((px - x).abs() < 1e-3 && (py - y).abs() < 1e-3);
        let g = InverseWarpGrid::new(&e, 0.0, 300.0);
        let (gx, gy) = g.true_point(x + dx + 1.3, y + dy + 2.9);
        let (ex, ey) = e.true_point_of_image(x + dx + 1.3, y + dy + 2.9);
        assert!((gx - ex).abs() < 2e-3 && (gy - ey).abs() < 2e-3, "{} {}", gx - ex, gy - ey);
    }
}
