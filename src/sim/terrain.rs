//! Terrain: a smooth digital elevation model with a regional slope.
//!
//! 1. A plane with the chosen slope (percent) in a random downhill direction.
//! 2. Plus a few random sinusoidal undulations (wavelengths 60..250 m) whose summed
//!    amplitude is `relief_m`.
//! 3. Heights and gradients are analytic, so the ray caster and the renderer evaluate the
//!    same surface at any point (coordinates are metres from the world's south-west corner).

use rand::Rng;
use serde::{Deserialize, Serialize};

/// Number of sinusoidal undulations.
const N_WAVES: usize = 4;
/// Shortest and longest undulation wavelength, metres.
const WAVELENGTH_M: (f64, f64) = (60.0, 250.0);

/// One undulation `amp * sin(kx*x + ky*y + phase)`.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Wave {
    /// Amplitude, metres.
    pub amp_m: f64,
    /// Wavenumber along x (east), radians per metre.
    pub kx: f64,
    /// Wavenumber along y (north), radians per metre.
    pub ky: f64,
    /// Phase, radians.
    pub phase: f64,
}

/// The terrain surface z(x, y) in metres above the world's base elevation.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Terrain {
    /// Base elevation (metres above sea level) added to every height.
    pub base_m: f64,
    /// Plane gradient dz/dx (east).
    pub grad_x: f64,
    /// Plane gradient dz/dy (north).
    pub grad_y: f64,
    /// Sinusoidal undulations added to the plane.
    pub waves: Vec<Wave>,
    /// Upper bound of `height - base_m` over the world (for ray early exits).
    pub max_rel_m: f64,
    /// Lower bound of `height - base_m` over the world.
    pub min_rel_m: f64,
}

impl Terrain {
    /// A random terrain over a `size_m` square.
    pub fn generate(rng: &mut impl Rng, size_m: f64, slope_pct: f64, relief_m: f64, base_m: f64) -> Terrain {
        let dir = rng.gen_range(0.0..std::f64::consts::TAU);
        let g = slope_pct / 100.0;
        let waves = (0..N_WAVES)
            .map(|_| {
                let lambda = rng.gen_range(WAVELENGTH_M.0..WAVELENGTH_M.1);
                let a = rng.gen_range(0.0..std::f64::consts::TAU);
                let k = std::f64::consts::TAU / lambda;
                Wave {
                    amp_m: relief_m / N_WAVES as f64,
                    kx: k * a.cos(),
                    ky: k * a.sin(),
                    phase: rng.gen_range(0.0..std::f64::consts::TAU),
                }
            })
            .collect::<Vec<_>>();
        let plane = g * size_m * std::f64::consts::SQRT_2;
        Terrain {
            base_m,
            grad_x: g * dir.cos(),
            grad_y: g * dir.sin(),
            waves,
            max_rel_m: plane + relief_m,
            min_rel_m: -plane - relief_m,
        }
    }

    /// A flat terrain at `base_m` (tests).
    pub fn flat(base_m: f64) -> Terrain {
        Terrain { base_m, grad_x: 0.0, grad_y: 0.0, waves: Vec::new(), max_rel_m: 0.0, min_rel_m: 0.0 }
    }

    /// Height (metres) at local coordinates `(x, y)`.
    #[inline]
    pub fn height(&self, x: f64, y: f64) -> f64 {
        let mut z = self.base_m + self.grad_x * x + self.grad_y * y;
        for w in &self.waves {
            z += w.amp_m * (w.kx * x + w.ky * y + w.phase).sin();
        }
        z
    }

    /// An upper bound of the slope magnitude anywhere (a Lipschitz constant of the height).
    pub fn max_slope(&self) -> f64 {
        self.grad_x.hypot(self.grad_y) + self.waves.iter().map(|w| w.amp_m.abs() * w.kx.hypot(w.ky)).sum::<f64>()
    }

    /// Gradient `(dz/dx, dz/dy)` at `(x, y)`.
    pub fn gradient(&self, x: f64, y: f64) -> (f64, f64) {
        let (mut gx, mut gy) = (self.grad_x, self.grad_y);
        for w in &self.waves {
            let c = w.amp_m * (w.kx * x + w.ky * y + w.phase).cos();
            gx += c * w.kx;
            gy += c * w.ky;
        }
        (gx, gy)
    }
}

/// Safety factor on the terrain grid's slope bound.
const SLOPE_SAFETY: f64 = 1.1;

/// The terrain sampled on a regular grid (bilinear): sine-free heights, a tight slope bound.
pub struct TerrainGrid {
    x0: f64,
    y0: f64,
    cell: f64,
    n: usize,
    z: Vec<f64>,
    /// Upper bound of the slope magnitude of the interpolated surface.
    pub max_slope: f64,
}

impl TerrainGrid {
    /// Samples `t` every `cell_m` over a `size_m` world plus `margin_m` on every side.
    pub fn new(t: &Terrain, size_m: f64, margin_m: f64, cell_m: f64) -> TerrainGrid {
        use rayon::prelude::*;
        let (x0, y0) = (-margin_m, -margin_m);
        let n = ((size_m + 2.0 * margin_m) / cell_m).ceil() as usize + 2;
        let z: Vec<f64> = (0..n * n)
            .into_par_iter()
            .map(|k| t.height(x0 + (k % n) as f64 * cell_m, y0 + (k / n) as f64 * cell_m))
            .collect();
        let mut max_slope = 0.0f64;
        for j in 0..n - 1 {
            for i in 0..n - 1 {
                let a = z[j * n + i];
                let (dx, dy) = (z[j * n + i + 1] - a, z[(j + 1) * n + i] - a);
                max_slope = max_slope.max(dx.abs().max(dy.abs()) * std::f64::consts::SQRT_2 / cell_m);
            }
        }
        TerrainGrid { x0, y0, cell: cell_m, n, z, max_slope: max_slope * SLOPE_SAFETY }
    }
    /// Interpolated height at local `(x, y)` (clamped to the grid).
    #[inline]
    pub fn height(&self, x: f64, y: f64) -> f64 {
        let last = (self.n - 2) as f64;
        let fx = ((x - self.x0) / self.cell).clamp(0.0, last + 0.999_999);
        let fy = ((y - self.y0) / self.cell).clamp(0.0, last + 0.999_999);
        let (i, j) = (fx as usize, fy as usize);
        let (tx, ty) = (fx - i as f64, fy - j as f64);
        let k = j * self.n + i;
        let top = self.z[k] * (1.0 - tx) + self.z[k + 1] * tx;
        let bottom = self.z[k + self.n] * (1.0 - tx) + self.z[k + self.n + 1] * tx;
        top * (1.0 - ty) + bottom * ty
    }
    /// Central-difference gradient at `(x, y)`.
    #[inline]
    pub fn gradient(&self, x: f64, y: f64) -> (f64, f64) {
        let h = self.cell;
        (
            (self.height(x + h, y) - self.height(x - h, y)) / (2.0 * h),
            (self.height(x, y + h) - self.height(x, y - h)) / (2.0 * h),
        )
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::SeedableRng;

    #[test]
    fn gradient_matches_finite_differences() {
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(1);
        let t = Terrain::generate(&mut rng, 200.0, 5.0, 3.0, 100.0);
        let (x, y, h) = (37.0, 81.0, 1e-4);
        let (gx, gy) = t.gradient(x, y);
        let fx = (t.height(x + h, y) - t.height(x - h, y)) / (2.0 * h);
        let fy = (t.height(x, y + h) - t.height(x, y - h)) / (2.0 * h);
        assert!((gx - fx).abs() < 1e-6 && (gy - fy).abs() < 1e-6);
        let rel = t.height(x, y) - t.base_m;
        assert!(rel <= t.max_rel_m && rel >= t.min_rel_m);
        let g = TerrainGrid::new(&t, 200.0, 10.0, 1.0);
        assert!((g.height(x + 0.3, y + 0.7) - t.height(x + 0.3, y + 0.7)).abs() < 5e-3);
        assert!(g.max_slope >= gx.hypot(gy) && g.max_slope <= t.max_slope() * 1.2);
    }
}
