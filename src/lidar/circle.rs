//! Circle fits to a stem's slice points: algebraic (Taubin) then geometric (Levenberg-Marquardt).
//!
//! 1. The points are centred on their centroid (conditioning).
//! 2. Taubin's algebraic fit: the root of the characteristic polynomial found by Newton steps
//!    from 0 gives centre and radius in closed form; it is nearly unbiased on short arcs,
//!    unlike the Kasa fit.
//! 3. Levenberg-Marquardt minimises the geometric residuals `|p - c| - R` from that start
//!    (3 x 3 normal equations with `nalgebra`), with the damping adapted per step.
//! 4. The result holds the centre, radius, residual RMS and point count.
//! 5. For clusters with clutter (twigs, leaves), [`fit_circle_robust`] first finds the circle
//!    with most points within `band_m` by RANSAC over point triples (fixed seed), then fits
//!    steps 2-3 on those inliers, re-selects the inliers of that fit and fits once more.

use nalgebra::{Matrix3, Vector3};
use rand::{Rng, SeedableRng};
use serde::{Deserialize, Serialize};

mod band_count;
use band_count::count_in_band_over;

/// Newton iterations of the Taubin root search.
const TAUBIN_MAX_ITER: usize = 100;
/// Levenberg-Marquardt iterations.
const LM_MAX_ITER: usize = 50;
/// Relative decrease of the cost below which LM stops.
const LM_TOL: f64 = 1e-12;
/// RANSAC stops early once a hypothesis holds this fraction of the points.
const RANSAC_GOOD_ENOUGH: f64 = 0.9;
/// Fewest points that define a circle.
pub const MIN_FIT_POINTS: usize = 3;

/// A fitted circle (origin-relative metres).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Circle {
    /// Centre x.
    pub cx: f64,
    /// Centre y.
    pub cy: f64,
    /// Radius, metres.
    pub r: f64,
    /// RMS of the geometric residuals, metres.
    pub rmse: f64,
    /// Points fitted.
    pub n: usize,
}

/// `sqrt(dx^2 + dy^2)`: the coordinates here are metres, far from overflow, so libm's `hypot`
/// (several times slower, guarding against overflow) is not needed.
#[inline]
pub fn dist(dx: f64, dy: f64) -> f64 {
    (dx * dx + dy * dy).sqrt()
}

fn centroid(pts: &[[f64; 2]]) -> (f64, f64) {
    let n = pts.len() as f64;
    let (sx, sy) = pts.iter().fold((0.0, 0.0), |(a, b), p| (a + p[0], b + p[1]));
    (sx / n, sy / n)
}

/// RMS of the geometric residuals of `pts` to a circle.
pub fn rms_residual(pts: &[[f64; 2]], cx: f64, cy: f64, r: f64) -> f64 {
    let s: f64 = pts.iter().map(|p| (dist(p[0] - cx, p[1] - cy) - r).powi(2)).sum();
    (s / pts.len().max(1) as f64).sqrt()
}

/// Moments of the centred points used by the Taubin fit.
struct Moments {
    xx: f64,
    yy: f64,
    xy: f64,
    xz: f64,
    yz: f64,
    zz: f64,
}

fn moments(pts: &[[f64; 2]], mx: f64, my: f64) -> Moments {
    let mut m = Moments { xx: 0.0, yy: 0.0, xy: 0.0, xz: 0.0, yz: 0.0, zz: 0.0 };
    for p in pts {
        let (u, v) = (p[0] - mx, p[1] - my);
        let z = u * u + v * v;
        m.xx += u * u;
        m.yy += v * v;
        m.xy += u * v;
        m.xz += u * z;
        m.yz += v * z;
        m.zz += z * z;
    }
    let n = pts.len() as f64;
    for v in [&mut m.xx, &mut m.yy, &mut m.xy, &mut m.xz, &mut m.yz, &mut m.zz] {
        *v /= n;
    }
    m
}

/// Taubin's algebraic circle fit; `None` for fewer than 3 points or collinear points.
pub fn fit_taubin(pts: &[[f64; 2]]) -> Option<Circle> {
    let (cx, cy, r) = taubin_centre_radius(pts)?;
    Some(Circle { cx, cy, r, rmse: rms_residual(pts, cx, cy, r), n: pts.len() })
}

/// Centre and radius of [`fit_taubin`] (without the residual pass, which the start of the
/// geometric fit does not use).
fn taubin_centre_radius(pts: &[[f64; 2]]) -> Option<(f64, f64, f64)> {
    if pts.len() < MIN_FIT_POINTS {
        return None;
    }
    let (mx, my) = centroid(pts);
    let m = moments(pts, mx, my);
    let mz = m.xx + m.yy;
    let cov_xy = m.xx * m.yy - m.xy * m.xy;
    let var_z = m.zz - mz * mz;
    let a3 = 4.0 * mz;
    let a2 = -3.0 * mz * mz - m.zz;
    let a1 = var_z * mz + 4.0 * cov_xy * mz - m.xz * m.xz - m.yz * m.yz;
    let a0 = m.xz * (m.xz * m.yy - m.yz * m.xy) + m.yz * (m.yz * m.xx - m.xz * m.xy) - var_z * cov_xy;
    let (mut x, mut y) = (0.0f64, a0);
    for _ in 0..TAUBIN_MAX_ITER {
        let dy = a1 + x * (2.0 * a2 + 3.0 * a3 * x);
        let xn = x - y / dy;
        if xn == x || !xn.is_finite() {
            break;
        }
        let yn = a0 + xn * (a1 + xn * (a2 + xn * a3));
        if yn.abs() >= y.abs() {
            break;
        }
        (x, y) = (xn, yn);
    }
    let det = x * x - x * mz + cov_xy;
    if det.abs() < f64::MIN_POSITIVE || !det.is_finite() {
        return None;
    }
    let xc = (m.xz * (m.yy - x) - m.yz * m.xy) / det / 2.0;
    let yc = (m.yz * (m.xx - x) - m.xz * m.xy) / det / 2.0;
    let r = (xc * xc + yc * yc + mz).sqrt();
    let (cx, cy) = (xc + mx, yc + my);
    if !(cx.is_finite() && cy.is_finite() && r.is_finite()) {
        return None;
    }
    Some((cx, cy, r))
}

/// Points per chunk of [`normal_equations`].
const NORMAL_CHUNK: usize = 64;

/// Normal equations `J^T J`, `J^T r` and the cost at `(a, b, r)`.
///
/// Per point the Jacobian row is `j = (-dx/d, -dy/d, -1)`; the sums are those of the
/// straightforward version (`normal_equations_plain`, kept in the tests: `J^T J += j j^T`,
/// `J^T r += j res`), accumulated point by point in the same order, so the same to the last
/// bit: the products with the constant `-1` are exact negations, `j0 j1 = j1 j0`, and the
/// `(2, 2)` entry is a sum of ones, `n`. Per chunk, the square roots and divisions
/// (independent per point) are done first, in a loop the compiler vectorises, then the sums.
fn normal_equations(pts: &[[f64; 2]], a: f64, b: f64, r: f64) -> (Matrix3<f64>, Vector3<f64>, f64) {
    let (mut s00, mut s01, mut s02, mut s11, mut s12) = (0.0, 0.0, 0.0, 0.0, 0.0);
    let (mut t0, mut t1, mut t2, mut cost) = (0.0, 0.0, 0.0, 0.0);
    let (mut j0, mut j1, mut rs) = ([0.0f64; NORMAL_CHUNK], [0.0f64; NORMAL_CHUNK], [0.0f64; NORMAL_CHUNK]);
    for c in pts.chunks(NORMAL_CHUNK) {
        for (((p, u), v), w) in c.iter().zip(&mut j0).zip(&mut j1).zip(&mut rs) {
            let (dx, dy) = (p[0] - a, p[1] - b);
            let d = dist(dx, dy).max(1e-12);
            (*u, *v, *w) = (-dx / d, -dy / d, d - r);
        }
        for ((&u, &v), &res) in j0.iter().zip(&j1).zip(&rs).take(c.len()) {
            s00 += u * u;
            s01 += u * v;
            s02 += -u;
            s11 += v * v;
            s12 += -v;
            t0 += u * res;
            t1 += v * res;
            t2 += -res;
            cost += res * res;
        }
    }
    let n = pts.len() as f64;
    (Matrix3::new(s00, s01, s02, s01, s11, s12, s02, s12, n), Vector3::new(t0, t1, t2), cost)
}

/// Geometric least-squares refinement of a circle by Levenberg-Marquardt.
pub fn fit_geometric(pts: &[[f64; 2]], start: Circle) -> Circle {
    let (mx, my) = centroid(pts);
    let local: Vec<[f64; 2]> = pts.iter().map(|p| [p[0] - mx, p[1] - my]).collect();
    let x = Vector3::new(start.cx - mx, start.cy - my, start.r);
    let (x, cost) = super::lm::minimise(x, LM_MAX_ITER, LM_TOL, |x| normal_equations(&local, x[0], x[1], x[2]));
    let (cx, cy, r) = (x[0] + mx, x[1] + my, x[2].abs());
    Circle { cx, cy, r, rmse: (cost / pts.len() as f64).sqrt(), n: pts.len() }
}

/// Taubin then Levenberg-Marquardt; `None` when the points define no circle.
pub fn fit_circle(pts: &[[f64; 2]]) -> Option<Circle> {
    let (cx, cy, r) = taubin_centre_radius(pts)?;
    let c = fit_geometric(pts, Circle { cx, cy, r, rmse: 0.0, n: pts.len() });
    (c.r.is_finite() && c.cx.is_finite() && c.cy.is_finite()).then_some(c)
}

/// Settings of the robust fit.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct RobustFit {
    /// Half-width of the inlier band around a circle, metres (default 0.015).
    pub band_m: f64,
    /// RANSAC triples tried (default 150; 0 = plain fit on all points).
    pub iterations: usize,
    /// Circles larger than this are not RANSAC hypotheses, metres (default 1.0).
    pub max_radius_m: f64,
    /// Seed of the triple draw (default 7).
    pub seed: u64,
}

impl Default for RobustFit {
    fn default() -> Self {
        RobustFit { band_m: 0.015, iterations: 150, max_radius_m: 1.0, seed: 7 }
    }
}

/// The circle through three points, if they are not collinear.
fn circumcircle(a: [f64; 2], b: [f64; 2], c: [f64; 2]) -> Option<(f64, f64, f64)> {
    let (bx, by, cx, cy) = (b[0] - a[0], b[1] - a[1], c[0] - a[0], c[1] - a[1]);
    let d = 2.0 * (bx * cy - by * cx);
    if d.abs() < 1e-12 {
        return None;
    }
    let (b2, c2) = (bx * bx + by * by, cx * cx + cy * cy);
    let ux = (cy * b2 - by * c2) / d;
    let uy = (bx * c2 - cx * b2) / d;
    Some((a[0] + ux, a[1] + uy, dist(ux, uy)))
}

fn inliers(pts: &[[f64; 2]], cx: f64, cy: f64, r: f64, band: f64) -> Vec<[f64; 2]> {
    pts.iter().filter(|p| (dist(p[0] - cx, p[1] - cy) - r).abs() <= band).copied().collect()
}

/// RANSAC start, then Taubin + LM on the inliers, twice; returns the fit and its inliers.
pub fn fit_circle_robust(pts: &[[f64; 2]], p: &RobustFit) -> Option<(Circle, Vec<[f64; 2]>)> {
    if p.iterations == 0 || pts.len() < MIN_FIT_POINTS {
        return fit_circle(pts).map(|c| (c, pts.to_vec()));
    }
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(p.seed);
    let n = pts.len();
    let mut best = (0usize, 0.0, 0.0, 0.0);
    for _ in 0..p.iterations {
        let (i, j, k) = (rng.gen_range(0..n), rng.gen_range(0..n), rng.gen_range(0..n));
        let Some((cx, cy, r)) = circumcircle(pts[i], pts[j], pts[k]) else {
            continue;
        };
        if r > p.max_radius_m {
            continue;
        }
        if let Some(count) = count_in_band_over(pts, cx, cy, r, p.band_m, best.0) {
            best = (count, cx, cy, r);
            if count as f64 >= RANSAC_GOOD_ENOUGH * n as f64 {
                break;
            }
        }
    }
    let mut inl = if best.0 >= MIN_FIT_POINTS { inliers(pts, best.1, best.2, best.3, p.band_m) } else { pts.to_vec() };
    let mut fit = fit_circle(&inl)?;
    for _ in 0..2 {
        let next = inliers(pts, fit.cx, fit.cy, fit.r, p.band_m);
        if next.len() < MIN_FIT_POINTS {
            break;
        }
        inl = next;
        fit = fit_circle(&inl)?;
    }
    Some((fit, inl))
}

#[cfg(test)]
mod tests {
    #[cfg(target_arch = "x86_64")]
    use super::band_count::count_in_band_over_avx2;
    use super::band_count::count_in_band_over_body;
    use super::*;

    /// The straightforward normal equations (the reference of [`normal_equations`]).
    fn normal_equations_plain(pts: &[[f64; 2]], a: f64, b: f64, r: f64) -> (Matrix3<f64>, Vector3<f64>, f64) {
        let mut jtj = Matrix3::zeros();
        let mut jtr = Vector3::zeros();
        let mut cost = 0.0;
        for p in pts {
            let (dx, dy) = (p[0] - a, p[1] - b);
            let d = dist(dx, dy).max(1e-12);
            let res = d - r;
            let j = Vector3::new(-dx / d, -dy / d, -1.0);
            jtj += j * j.transpose();
            jtr += j * res;
            cost += res * res;
        }
        (jtj, jtr, cost)
    }

    /// Points within `band` of the circle (the reference of [`count_in_band_over`]).
    fn count_in_band(pts: &[[f64; 2]], cx: f64, cy: f64, r: f64, band: f64) -> usize {
        let (lo, hi) = ((r - band).max(0.0).powi(2), (r + band).powi(2));
        pts.iter()
            .filter(|q| {
                let d2 = (q[0] - cx).powi(2) + (q[1] - cy).powi(2);
                d2 >= lo && d2 <= hi
            })
            .count()
    }

    use proptest::prelude::{prop, prop_assert_eq, proptest};

    fn bits(m: &(Matrix3<f64>, Vector3<f64>, f64)) -> Vec<u64> {
        m.0.iter().chain(m.1.iter()).chain([m.2].iter()).map(|v| v.to_bits()).collect()
    }

    proptest! {
        #[test]
        fn chunked_normal_equations_are_bit_identical(
            pts in prop::collection::vec((-1.0f64..1.0, -1.0f64..1.0), 0..300),
            a in -0.5f64..0.5, b in -0.5f64..0.5, r in 0.0f64..1.0,
        ) {
            let pts: Vec<[f64; 2]> = pts.iter().map(|&(x, y)| [x, y]).collect();
            prop_assert_eq!(bits(&normal_equations(&pts, a, b, r)), bits(&normal_equations_plain(&pts, a, b, r)));
            // a point at the centre (d clamped to 1e-12)
            let mut with_centre = pts.clone();
            with_centre.push([a, b]);
            let (fast, plain) = (normal_equations(&with_centre, a, b, r), normal_equations_plain(&with_centre, a, b, r));
            prop_assert_eq!(bits(&fast), bits(&plain));
        }

        #[test]
        fn early_exit_count_is_the_count_when_it_wins(
            pts in prop::collection::vec((-1.0f64..1.0, -1.0f64..1.0), 0..300),
            cx in -0.5f64..0.5, cy in -0.5f64..0.5, r in 0.0f64..1.0, band in 0.0f64..0.3, best in 0usize..200,
        ) {
            let pts: Vec<[f64; 2]> = pts.iter().map(|&(x, y)| [x, y]).collect();
            let n = count_in_band(&pts, cx, cy, r, band);
            let fast = count_in_band_over(&pts, cx, cy, r, band, best);
            prop_assert_eq!(fast, (n > best).then_some(n));
            prop_assert_eq!(count_in_band_over_body(&pts, cx, cy, r, band, best), fast);
            #[cfg(target_arch = "x86_64")]
            if std::arch::is_x86_feature_detected!("avx2") {
                // SAFETY: the CPU has AVX2 (checked just above).
                prop_assert_eq!(unsafe { count_in_band_over_avx2(&pts, cx, cy, r, band, best) }, fast);
            }
        }
    }

    /// `n` points on the arc `a0..a1` of circle `(cx, cy, r)`, radial noise up to `noise`.
    fn arc(c: (f64, f64, f64), a0: f64, a1: f64, n: usize, noise: f64) -> Vec<[f64; 2]> {
        let (cx, cy, r) = c;
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(7);
        (0..n)
            .map(|i| {
                let t = a0 + (a1 - a0) * i as f64 / (n - 1) as f64;
                let rr = r + if noise > 0.0 { rng.gen_range(-noise..noise) } else { 0.0 };
                [cx + rr * t.cos(), cy + rr * t.sin()]
            })
            .collect()
    }

    #[test]
    fn exact_full_circle_and_90_degree_arc() {
        for (a1, what) in [(std::f64::consts::TAU, "full"), (std::f64::consts::FRAC_PI_2, "90 deg")] {
            let pts = arc((105.3, -42.1, 0.15), 0.3, 0.3 + a1, 60, 0.0);
            let c = fit_circle(&pts).unwrap();
            assert!((c.cx - 105.3).abs() < 1e-6 && (c.cy + 42.1).abs() < 1e-6, "{what} {c:?}");
            assert!((c.r - 0.15).abs() < 1e-6 && c.rmse < 1e-6, "{what} {c:?}");
        }
    }

    #[test]
    fn noisy_arcs_recover_centre_and_radius() {
        for (span_deg, tol) in [(360.0f64, 0.003), (180.0, 0.006), (90.0, 0.02)] {
            let pts = arc((2.0, 3.0, 0.2), 1.0, 1.0 + span_deg.to_radians(), 200, 0.005);
            let c = fit_circle(&pts).unwrap();
            assert!((c.r - 0.2).abs() < tol, "{span_deg}: r {}", c.r);
            assert!((c.cx - 2.0).hypot(c.cy - 3.0) < tol, "{span_deg}: {c:?}");
            assert!(c.rmse < 0.004, "{span_deg}: rmse {}", c.rmse);
        }
    }

    #[test]
    fn geometric_fit_improves_on_a_bad_start() {
        let pts = arc((0.0, 0.0, 0.3), 0.0, 2.0, 50, 0.0);
        let start = Circle { cx: 0.05, cy: -0.04, r: 0.25, rmse: 0.0, n: 0 };
        let c = fit_geometric(&pts, start);
        assert!(c.cx.hypot(c.cy) < 1e-6 && (c.r - 0.3).abs() < 1e-6, "{c:?}");
    }

    #[test]
    fn degenerate_inputs_give_none() {
        assert!(fit_circle(&[[0.0, 0.0], [1.0, 1.0]]).is_none());
        assert!(fit_circle(&[[0.0, 0.0], [1.0, 1.0], [2.0, 2.0], [3.0, 3.0]]).is_none_or(|c| c.r > 1e3));
        assert!(fit_circle(&[[1.0, 1.0]; 10]).is_none_or(|c| c.r < 1e-6));
    }
}

#[cfg(test)]
mod robust_tests {
    use super::*;

    #[test]
    fn robust_fit_ignores_clutter() {
        let mut pts: Vec<[f64; 2]> = (0..100)
            .map(|i| {
                let t = i as f64 * 0.03;
                [1.0 + 0.12 * t.cos(), 2.0 + 0.12 * t.sin()]
            })
            .collect();
        // a twig: a line of points leaving the stem
        pts.extend((0..60).map(|i| [1.12 + i as f64 * 0.01, 2.0 + i as f64 * 0.004]));
        let plain = fit_circle(&pts).unwrap();
        let (c, inl) = fit_circle_robust(&pts, &RobustFit::default()).unwrap();
        assert!((c.r - 0.12).abs() < 0.003 && (c.cx - 1.0).hypot(c.cy - 2.0) < 0.003, "{c:?}");
        assert!(inl.len() >= 100 && inl.len() < 115, "{}", inl.len());
        assert!((plain.r - 0.12).abs() > (c.r - 0.12).abs());
    }
}
