//! Deterministic hash noise: the randomness that must not depend on evaluation order.
//!
//! 1. [`hash64`] mixes integer keys (SplitMix64 finaliser) so each pixel, ray or tree draws
//!    its own value, and parallel loops stay byte-identical to serial ones.
//! 2. [`unit()`] / [`gauss`] turn a hash into a uniform in (0, 1) or a standard normal.
//! 3. [`value_noise`] is smooth 2-D value noise (bilinear over hashed lattice values with a
//!    smoothstep), used for textures and ground patterns in world metres.

/// SplitMix64 increment (the golden-ratio constant).
const GOLDEN: u64 = 0x9E37_79B9_7F4A_7C15;
/// Scale of a 53-bit mantissa.
const INV_2_53: f64 = 1.0 / (1u64 << 53) as f64;

/// Mixes a 64-bit value (SplitMix64 finaliser).
#[inline]
pub fn mix(mut z: u64) -> u64 {
    z = z.wrapping_add(GOLDEN);
    z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
    z ^ (z >> 31)
}

/// Hash of a seed and up to three integer keys.
#[inline]
pub fn hash64(seed: u64, a: u64, b: u64, c: u64) -> u64 {
    mix(mix(mix(mix(seed) ^ a) ^ b) ^ c)
}

/// A uniform number in the open interval (0, 1) from a hash.
#[inline]
pub fn unit(h: u64) -> f64 {
    ((h >> 11) as f64 + 0.5) * INV_2_53
}

/// A standard normal number from a hash (Box-Muller on two derived uniforms).
#[inline]
pub fn gauss(h: u64) -> f64 {
    let u1 = unit(h);
    let u2 = unit(mix(h));
    (-2.0 * u1.ln()).sqrt() * (std::f64::consts::TAU * u2).cos()
}

/// Smooth value noise in [-1, 1] at `(x, y)` (lattice spacing 1).
pub fn value_noise(seed: u64, x: f64, y: f64) -> f64 {
    let (xf, yf) = (x.floor(), y.floor());
    let (ix, iy) = (xf as i64, yf as i64);
    let smooth = |t: f64| t * t * (3.0 - 2.0 * t);
    let (tx, ty) = (smooth(x - xf), smooth(y - yf));
    let v = |i: i64, j: i64| 2.0 * unit(hash64(seed, i as u64, j as u64, 0)) - 1.0;
    let top = v(ix, iy) * (1.0 - tx) + v(ix + 1, iy) * tx;
    let bottom = v(ix, iy + 1) * (1.0 - tx) + v(ix + 1, iy + 1) * tx;
    top * (1.0 - ty) + bottom * ty
}

/// Two octaves of value noise at wavelength `scale_m` (metres), in about [-1, 1].
pub fn fractal(seed: u64, x: f64, y: f64, scale_m: f64) -> f64 {
    let (u, v) = (x / scale_m, y / scale_m);
    (value_noise(seed, u, v) * 2.0 + value_noise(seed ^ 0x5555, 2.0 * u, 2.0 * v)) / 3.0
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn uniform_and_normal_moments() {
        let n = 20_000u64;
        let (mut su, mut sg, mut sg2) = (0.0, 0.0, 0.0);
        for i in 0..n {
            let h = hash64(7, i, 0, 0);
            su += unit(h);
            let g = gauss(h);
            sg += g;
            sg2 += g * g;
        }
        let nf = n as f64;
        assert!((su / nf - 0.5).abs() < 0.01);
        assert!((sg / nf).abs() < 0.03);
        assert!((sg2 / nf - 1.0).abs() < 0.05);
    }

    #[test]
    fn value_noise_is_continuous_and_bounded() {
        let a = value_noise(3, 1.999_999, 5.0);
        let b = value_noise(3, 2.000_001, 5.0);
        assert!((a - b).abs() < 1e-4);
        for i in 0..1000 {
            let v = fractal(3, i as f64 * 0.37, i as f64 * 0.11, 2.0);
            assert!((-1.0..=1.0).contains(&v));
        }
    }
}
