//! Rigid 2D geometry shared by every matcher.
//!
//! 1. A [`Pose2`] maps robot-frame points to the world: `world = R(theta) * [x, y] + [e, n]`,
//!    `theta` counter-clockwise from east, radians.
//! 2. [`rigid_fit`] is the closed-form least-squares rigid fit (the 2D case of Kabsch/Umeyama
//!    without scale): the rotation angle is `atan2(sum cross, sum dot)` of the centred pairs.
//!    [`rigid_fit_cs`] is the same fit as a [`Rigid`] (cosine and sine, no trigonometry).
//! 3. [`pose_covariance`] turns the inlier residuals into a 3x3 covariance over
//!    (easting, northing, heading in degrees) with the Gauss-Newton normal matrix.

use nalgebra::{Matrix3, Vector3};

/// Below this squared "signal" of the centred pairs the rotation of a fit is undefined.
const MIN_ROTATION_SIGNAL: f64 = 1e-18;
/// Degrees per radian.
pub const DEG: f64 = 180.0 / std::f64::consts::PI;

/// A 2D rigid transform robot -> world (the robot's pose).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Pose2 {
    /// Easting of the robot-frame origin, metres.
    pub e: f64,
    /// Northing of the robot-frame origin, metres.
    pub n: f64,
    /// Heading, radians counter-clockwise from east (robot x axis in the world).
    pub theta: f64,
}

impl Pose2 {
    /// A pose from position and heading (radians).
    pub fn new(e: f64, n: f64, theta: f64) -> Pose2 {
        Pose2 { e, n, theta }
    }
    /// A pose from position and heading in degrees (counter-clockwise from east).
    pub fn from_deg(e: f64, n: f64, heading_deg: f64) -> Pose2 {
        Pose2 { e, n, theta: heading_deg.to_radians() }
    }
    /// Heading, radians counter-clockwise from east.
    pub fn heading_rad(&self) -> f64 {
        self.theta
    }
    /// Heading, degrees counter-clockwise from east (not wrapped).
    pub fn heading_deg(&self) -> f64 {
        self.theta.to_degrees()
    }
    /// World coordinates of robot-frame point `p`.
    #[inline]
    pub fn apply(&self, p: [f64; 2]) -> [f64; 2] {
        let (s, c) = self.theta.sin_cos();
        [c * p[0] - s * p[1] + self.e, s * p[0] + c * p[1] + self.n]
    }
    /// Robot-frame coordinates of world point `w` (the inverse of [`Pose2::apply`]).
    pub fn inverse_apply(&self, w: [f64; 2]) -> [f64; 2] {
        let (s, c) = self.theta.sin_cos();
        let (dx, dy) = (w[0] - self.e, w[1] - self.n);
        [c * dx + s * dy, -s * dx + c * dy]
    }
    /// Distance between the positions of two poses, metres.
    pub fn distance(&self, o: &Pose2) -> f64 {
        (self.e - o.e).hypot(self.n - o.n)
    }
    /// Absolute heading difference, radians in [0, pi].
    pub fn heading_diff(&self, o: &Pose2) -> f64 {
        wrap_angle(self.theta - o.theta).abs()
    }
}

/// Wraps an angle to (-pi, pi].
pub fn wrap_angle(a: f64) -> f64 {
    let tau = std::f64::consts::TAU;
    let mut r = a.rem_euclid(tau);
    if r > std::f64::consts::PI {
        r -= tau;
    }
    r
}

/// The rigid transform minimising `sum |R src_i + t - dst_i|^2`; `None` when fewer than two
/// pairs or all source points coincide (rotation undefined).
pub fn rigid_fit(src: &[[f64; 2]], dst: &[[f64; 2]]) -> Option<Pose2> {
    rigid_fit_sc(src, dst).map(|f| f.0)
}

/// [`rigid_fit`] and the sine and cosine of its heading (computed by the fit anyway).
pub fn rigid_fit_sc(src: &[[f64; 2]], dst: &[[f64; 2]]) -> Option<(Pose2, (f64, f64))> {
    let (ms, md, dot, cross) = centred_sums(src, dst)?;
    Some(pose_from_sums(ms, md, dot, cross))
}

/// The rigid transform minimising `sum w_i |R src_i + t - dst_i|^2` (weights >= 0); `None`
/// when the weights sum to (almost) nothing or the weighted source points coincide.
pub fn rigid_fit_weighted(src: &[[f64; 2]], dst: &[[f64; 2]], w: &[f64]) -> Option<Pose2> {
    let n = src.len().min(dst.len()).min(w.len());
    let sw: f64 = w[..n].iter().sum();
    if n < 2 || sw <= 1e-12 {
        return None;
    }
    let wmean = |p: &[[f64; 2]]| {
        let m = (0..n).fold([0.0; 2], |m, k| [m[0] + w[k] * p[k][0], m[1] + w[k] * p[k][1]]);
        [m[0] / sw, m[1] / sw]
    };
    let (ms, md) = (wmean(src), wmean(dst));
    let (dot, cross) = centred_products(
        n,
        |k| [w[k] * (src[k][0] - ms[0]), w[k] * (src[k][1] - ms[1])],
        |k| [dst[k][0] - md[0], dst[k][1] - md[1]],
    );
    (dot * dot + cross * cross >= MIN_ROTATION_SIGNAL).then(|| pose_from_sums(ms, md, dot, cross).0)
}

/// Step 2 of the module docs from the means and the sums of the centred pairs.
#[inline]
fn pose_from_sums(ms: [f64; 2], md: [f64; 2], dot: f64, cross: f64) -> (Pose2, (f64, f64)) {
    let theta = cross.atan2(dot);
    let (s, c) = theta.sin_cos();
    let e = md[0] - (c * ms[0] - s * ms[1]);
    let nn = md[1] - (s * ms[0] + c * ms[1]);
    (Pose2::new(e, nn, theta), (s, c))
}

/// The source points of many rigid fits with their mean and centred copies computed once
/// (for [`rigid_fit_centred`]).
#[derive(Debug, Clone, Default)]
pub struct CentredSrc {
    mean: [f64; 2],
    centred: Vec<[f64; 2]>,
}

impl CentredSrc {
    /// Sets the source points to `src`, reusing the buffer.
    pub fn set(&mut self, src: &[[f64; 2]]) {
        self.centred.clear();
        if src.len() < 2 {
            return;
        }
        self.mean = mean(src);
        self.centred.extend(src.iter().map(|p| [p[0] - self.mean[0], p[1] - self.mean[1]]));
    }
    /// Number of source points (0 for fewer than two).
    pub fn len(&self) -> usize {
        self.centred.len()
    }
    /// True without source points.
    pub fn is_empty(&self) -> bool {
        self.centred.is_empty()
    }
}

/// [`rigid_fit_sc`] of the points given to [`CentredSrc::set`], bit for bit (the same
/// operations in the same order, with the source side done once); `None` also when `dst`
/// has another length.
pub fn rigid_fit_centred(src: &CentredSrc, dst: &[[f64; 2]]) -> Option<(Pose2, (f64, f64))> {
    if dst.len() != src.centred.len() || dst.len() < 2 {
        return None;
    }
    let md = mean(dst);
    let (dot, cross) = centred_products(dst.len(), |k| src.centred[k], |k| [dst[k][0] - md[0], dst[k][1] - md[1]]);
    (dot * dot + cross * cross >= MIN_ROTATION_SIGNAL).then(|| pose_from_sums(src.mean, md, dot, cross))
}

/// Mean of at least one point, as a sum scaled by the reciprocal of the count.
#[inline]
fn mean(p: &[[f64; 2]]) -> [f64; 2] {
    let inv = 1.0 / p.len() as f64;
    let mut m = [0.0; 2];
    for q in p {
        m[0] += q[0];
        m[1] += q[1];
    }
    [m[0] * inv, m[1] * inv]
}

/// Sums of the dot and cross products of `n` centred pairs `(s(k), d(k))`.
#[inline]
fn centred_products(n: usize, s: impl Fn(usize) -> [f64; 2], d: impl Fn(usize) -> [f64; 2]) -> (f64, f64) {
    let (mut dot, mut cross) = (0.0, 0.0);
    for k in 0..n {
        let ([sx, sy], [dx, dy]) = (s(k), d(k));
        dot += sx * dx + sy * dy;
        cross += sx * dy - sy * dx;
    }
    (dot, cross)
}

/// [`rigid_fit`] without trigonometry: the rotation as cosine and sine.
pub fn rigid_fit_cs(src: &[[f64; 2]], dst: &[[f64; 2]]) -> Option<Rigid> {
    let (ms, md, dot, cross) = centred_sums(src, dst)?;
    let h = (dot * dot + cross * cross).sqrt();
    let (c, s) = (dot / h, cross / h);
    Some(Rigid { c, s, e: md[0] - (c * ms[0] - s * ms[1]), n: md[1] - (s * ms[0] + c * ms[1]) })
}

/// Means of `src` and `dst` and the sums of dot and cross products of the centred pairs;
/// `None` as in [`rigid_fit`].
fn centred_sums(src: &[[f64; 2]], dst: &[[f64; 2]]) -> Option<([f64; 2], [f64; 2], f64, f64)> {
    let n = src.len().min(dst.len());
    if n < 2 {
        return None;
    }
    let (ms, md) = (mean(&src[..n]), mean(&dst[..n]));
    let (dot, cross) =
        centred_products(n, |k| [src[k][0] - ms[0], src[k][1] - ms[1]], |k| [dst[k][0] - md[0], dst[k][1] - md[1]]);
    (dot * dot + cross * cross >= MIN_ROTATION_SIGNAL).then_some((ms, md, dot, cross))
}

/// A rigid transform with its rotation kept as cosine and sine, for moving many points
/// without trigonometry per point.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Rigid {
    /// Cosine of the heading.
    pub c: f64,
    /// Sine of the heading.
    pub s: f64,
    /// Easting of the robot-frame origin, metres.
    pub e: f64,
    /// Northing of the robot-frame origin, metres.
    pub n: f64,
}

impl Rigid {
    /// World coordinates of robot-frame point `p` (as [`Pose2::apply`]).
    #[inline]
    pub fn apply(&self, p: [f64; 2]) -> [f64; 2] {
        [self.c * p[0] - self.s * p[1] + self.e, self.s * p[0] + self.c * p[1] + self.n]
    }
    /// The same transform as a [`Pose2`].
    pub fn pose(&self) -> Pose2 {
        Pose2::new(self.e, self.n, self.s.atan2(self.c))
    }
}

/// Root mean square of `|pose(src_i) - dst_i|`.
pub fn fit_rmse(pose: &Pose2, src: &[[f64; 2]], dst: &[[f64; 2]]) -> f64 {
    rms_residual(|p| pose.apply(p), src, dst)
}

/// Root mean square of `|apply(src_i) - dst_i|` (0 for no pairs).
pub fn rms_residual(apply: impl Fn([f64; 2]) -> [f64; 2], src: &[[f64; 2]], dst: &[[f64; 2]]) -> f64 {
    if src.is_empty() {
        return 0.0;
    }
    let ss: f64 = src
        .iter()
        .zip(dst)
        .map(|(s, d)| {
            let w = apply(*s);
            (w[0] - d[0]).powi(2) + (w[1] - d[1]).powi(2)
        })
        .sum();
    (ss / src.len() as f64).sqrt()
}

/// Covariance of (easting m, northing m, heading deg) of a least-squares pose fitted to the
/// pairs `src -> dst`. The per-axis variance is the residual sum of squares over the
/// `2n - 3` degrees of freedom, floored at `min_sigma_m^2`; `None` if the normal matrix is
/// singular (fewer than two distinct points).
pub fn pose_covariance(pose: &Pose2, src: &[[f64; 2]], dst: &[[f64; 2]], min_sigma_m: f64) -> Option<[[f64; 3]; 3]> {
    let n = src.len();
    if n < 2 {
        return None;
    }
    let mut jtj = Matrix3::<f64>::zeros();
    let mut ss = 0.0;
    let (s, c) = pose.theta.sin_cos();
    for (p, d) in src.iter().zip(dst) {
        let q = [c * p[0] - s * p[1], s * p[0] + c * p[1]];
        let jx = Vector3::new(1.0, 0.0, -q[1]);
        let jy = Vector3::new(0.0, 1.0, q[0]);
        jtj += jx * jx.transpose() + jy * jy.transpose();
        let w = pose.apply(*p);
        ss += (w[0] - d[0]).powi(2) + (w[1] - d[1]).powi(2);
    }
    let dof = (2 * n).saturating_sub(3).max(1) as f64;
    let var = (ss / dof).max(min_sigma_m * min_sigma_m);
    let inv = jtj.try_inverse()?;
    let scale = Vector3::new(1.0, 1.0, DEG);
    let mut out = [[0.0; 3]; 3];
    for (i, row) in out.iter_mut().enumerate() {
        for (j, v) in row.iter_mut().enumerate() {
            *v = var * inv[(i, j)] * scale[i] * scale[j];
        }
    }
    inv.iter().all(|v| v.is_finite()).then_some(out)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn rigid_fit_recovers_exact_transform() {
        let truth = Pose2::new(412_345.678, 5_123_456.789, 1.234);
        let src = [[1.0, 2.0], [-3.0, 0.5], [4.0, -7.0], [0.0, 9.0]];
        let dst: Vec<_> = src.iter().map(|p| truth.apply(*p)).collect();
        let f = rigid_fit(&src, &dst).unwrap();
        assert!((f.e - truth.e).abs() < 1e-9 && (f.n - truth.n).abs() < 1e-9);
        assert!(wrap_angle(f.theta - truth.theta).abs() < 1e-9);
    }

    #[test]
    fn weighted_fit_equals_plain_fit_and_ignores_zero_weights() {
        let src = [[1.0, 2.0], [-3.0, 0.5], [4.0, -7.0], [0.0, 9.0], [6.0, 6.0]];
        let mut dst: Vec<_> = src.iter().map(|p| Pose2::new(300.0, -20.0, 0.4).apply(*p)).collect();
        dst[1][0] += 0.3;
        dst[3][1] -= 0.2;
        let plain = rigid_fit(&src, &dst).unwrap();
        let w = rigid_fit_weighted(&src, &dst, &[2.0; 5]).unwrap();
        assert!(w.distance(&plain) < 1e-9 && w.heading_diff(&plain) < 1e-12);
        // A pair of weight 0 is as if it were not there, however far off.
        dst[4] = [1e4, -1e4];
        let w = rigid_fit_weighted(&src, &dst, &[1.0, 1.0, 1.0, 1.0, 0.0]).unwrap();
        let four = rigid_fit(&src[..4], &dst[..4]).unwrap();
        assert!(w.distance(&four) < 1e-9 && w.heading_diff(&four) < 1e-12);
        assert!(rigid_fit_weighted(&src, &dst, &[0.0; 5]).is_none());
    }

    #[test]
    fn rigid_fit_degenerate_cases() {
        assert!(rigid_fit(&[[1.0, 1.0]], &[[2.0, 2.0]]).is_none());
        assert!(rigid_fit(&[[1.0, 1.0]; 3], &[[2.0, 2.0]; 3]).is_none());
        // Collinear points still fix a rotation.
        let t = Pose2::new(5.0, -2.0, 0.3);
        let src = [[0.0, 0.0], [1.0, 0.0], [2.0, 0.0]];
        let dst: Vec<_> = src.iter().map(|p| t.apply(*p)).collect();
        let f = rigid_fit(&src, &dst).unwrap();
        assert!(f.distance(&t) < 1e-12 && f.heading_diff(&t) < 1e-12);
    }

    #[test]
    fn inverse_apply_round_trips_and_wrap() {
        let t = Pose2::new(10.0, 20.0, -2.5);
        let w = t.apply([3.0, -4.0]);
        let b = t.inverse_apply(w);
        assert!((b[0] - 3.0).abs() < 1e-12 && (b[1] + 4.0).abs() < 1e-12);
        assert!((wrap_angle(3.0 * std::f64::consts::PI) - std::f64::consts::PI).abs() < 1e-12);
        assert!((wrap_angle(-0.5) + 0.5).abs() < 1e-15);
    }

    #[test]
    fn covariance_is_symmetric_positive_and_floored() {
        let t = Pose2::new(0.0, 0.0, 0.0);
        let src = [[5.0, 0.0], [0.0, 5.0], [-5.0, 0.0], [0.0, -5.0]];
        let cov = pose_covariance(&t, &src, &src, 0.1).unwrap();
        // Exact pairs: floor 0.1 m, 4 points -> var(e) = 0.01 / 4.
        assert!((cov[0][0] - 0.0025).abs() < 1e-12, "{cov:?}");
        assert!((cov[0][1] - cov[1][0]).abs() < 1e-15 && cov[2][2] > 0.0);
    }

    proptest::proptest! {
        #![proptest_config(proptest::prelude::ProptestConfig::with_cases(256))]
        /// The fit against sources centred once is the plain fit, bit for bit.
        #[test]
        fn centred_fit_is_the_plain_fit_bit_for_bit(
            src in proptest::collection::vec((-30.0f64..30.0, -30.0f64..30.0), 0..40),
            noise in proptest::collection::vec((-2.0f64..2.0, -2.0f64..2.0), 40),
            pose in (400_000.0f64..410_000.0, 3_280_000.0f64..3_290_000.0, -3.2f64..3.2),
        ) {
            let src: Vec<[f64; 2]> = src.into_iter().map(|(x, y)| [x, y]).collect();
            let t = Pose2::new(pose.0, pose.1, pose.2);
            let dst: Vec<[f64; 2]> =
                src.iter().zip(&noise).map(|(p, n)| { let w = t.apply(*p); [w[0] + n.0, w[1] + n.1] }).collect();
            let mut c = CentredSrc::default();
            c.set(&src);
            let bits = |f: Option<(Pose2, (f64, f64))>| f.map(|(p, (s, co))| [p.e, p.n, p.theta, s, co].map(f64::to_bits));
            proptest::prop_assert_eq!(bits(rigid_fit_centred(&c, &dst)), bits(rigid_fit_sc(&src, &dst)));
            proptest::prop_assert_eq!(rigid_fit_sc(&src, &dst).map(|f| f.0), rigid_fit(&src, &dst));
            if dst.len() > 2 {
                proptest::prop_assert!(rigid_fit_centred(&c, &dst[1..]).is_none());
            }
        }
    }
}
