//! Candidate stems: a circle fit per cluster and the thesis's bad-fit rejections.
//!
//! 1. Each cluster of slice points is fitted twice: on the first-window points (+-0.2 m) and on
//!    all its points (up to +-0.3 m); the stem uses the first-window fit when it has enough
//!    points, else the wide one.
//! 2. A candidate is rejected, with a named [`RejectReason`], when (in this order):
//!    too few points; no circle; radius outside `[min_radius_m, max_radius_m]`;
//!    **radius ratio** `R/r > max_radius_ratio` (2) between the two window fits (the larger over
//!    the smaller: an unstable fit); **diameter to data spacing** `2R/d > max_diameter_spacing_ratio`
//!    (2), `d` the largest extent of the points (the data cover less than ~60 deg of the circle);
//!    **far side**: more than `max_far_side_fraction` (0.25) of the points lie on the half of the
//!    circle facing away from the sensor (only with a sensor position);
//!    optional `max_rmse_ratio` (rmse / R).
//! 3. **Intersecting cylinders**: of two surviving circles that overlap, the larger is rejected.
//! 4. Survivors become the stems, in the robot frame (world = origin + local).

use serde::{Deserialize, Serialize};

use super::circle::{dist, fit_circle_robust, Circle, RobustFit, MIN_FIT_POINTS};
use super::slice::Slice;

/// Bin width of the arc-coverage test, degrees.
const ARC_BIN_DEG: f64 = 10.0;
/// Directions used to measure the largest extent of a cluster (every 22.5 deg).
const SPACING_DIRECTIONS: usize = 8;

/// Parameters of the bad-fit rejections.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct RejectParams {
    /// Fewest slice points in a stem (default 12).
    pub min_points: usize,
    /// Smallest stem radius, metres (default 0.03).
    pub min_radius_m: f64,
    /// Largest stem radius, metres (default 0.6).
    pub max_radius_m: f64,
    /// Largest ratio of the two window fits' radii, larger over smaller (default 2, thesis).
    pub max_radius_ratio: f64,
    /// Largest ratio of the fitted diameter to the points' largest extent (default 2, thesis).
    pub max_diameter_spacing_ratio: f64,
    /// Largest fraction of points on the far side from the sensor (default 0.25, thesis).
    pub max_far_side_fraction: f64,
    /// Largest fit residual relative to the radius (default 0.25; not in the thesis).
    pub max_rmse_ratio: f64,
    /// Smallest fraction of a cluster's points within the fit's inlier band (default 0.2).
    pub min_inlier_fraction: f64,
    /// Largest fraction of the cluster's points inside `interior_radius_ratio * R` of the
    /// centre (a stem is hollow in a scan; default 0.03; not in the thesis).
    pub max_interior_fraction: f64,
    /// Radius of the interior test relative to R (default 0.5).
    pub interior_radius_ratio: f64,
    /// Smallest angle the inliers cover around the centre, degrees (default 90, in 10-degree
    /// bins; not in the thesis, whose rule 2 alone lets 60-degree arcs through).
    pub min_arc_deg: f64,
    /// Robust (RANSAC-started) circle fit settings.
    pub fit: RobustFit,
}

impl Default for RejectParams {
    fn default() -> Self {
        RejectParams {
            min_points: 12,
            min_radius_m: 0.03,
            max_radius_m: 0.6,
            max_radius_ratio: 2.0,
            max_diameter_spacing_ratio: 2.0,
            max_far_side_fraction: 0.25,
            max_rmse_ratio: 0.25,
            min_inlier_fraction: 0.2,
            max_interior_fraction: 0.03,
            interior_radius_ratio: 0.5,
            min_arc_deg: 90.0,
            fit: RobustFit::default(),
        }
    }
}

/// Why a candidate is not a stem.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
pub enum RejectReason {
    /// Fewer points than `min_points`.
    TooFewPoints,
    /// The points define no circle (collinear or degenerate).
    NoCircle,
    /// Radius below `min_radius_m`.
    RadiusTooSmall,
    /// Radius above `max_radius_m`.
    RadiusTooLarge,
    /// Thesis rule 1: the two window fits disagree, `R/r > 2`.
    RadiusRatio,
    /// Thesis rule 2: `2R/d > 2`, the data span too little of the circle.
    DiameterSpacing,
    /// Thesis rule 3: overlaps a smaller accepted circle.
    Intersecting,
    /// Thesis rule 4: too many points on the side away from the sensor.
    FarSide,
    /// Residual RMS above `max_rmse_ratio * R`, or too few points in the inlier band.
    PoorFit,
    /// Points inside the circle: a solid blob (foliage), not a stem surface.
    Interior,
    /// The inliers cover less than `min_arc_deg` of the circle.
    ShortArc,
}

/// One candidate stem (a cluster) with its fits and verdict.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Candidate {
    /// Cluster id in the slice.
    pub cluster: u32,
    /// Points in the cluster.
    pub n_points: usize,
    /// First-window points in the cluster.
    pub n_inner: usize,
    /// The fit used for the stem (first window when it has enough points).
    pub circle: Option<Circle>,
    /// Radius of the first-window fit, when there is one.
    pub inner_radius_m: Option<f64>,
    /// Radius of the fit on all the cluster's points.
    pub outer_radius_m: Option<f64>,
    /// Largest extent of the points, metres (the data spacing `d`).
    pub spacing_m: f64,
    /// Fraction of points on the far side from the sensor (when a sensor is given).
    pub far_side_fraction: Option<f64>,
    /// Mean height above ground of the points.
    pub mean_hag_m: f64,
    /// `None` for an accepted stem.
    pub reason: Option<RejectReason>,
}

/// Largest extent of the points over `SPACING_DIRECTIONS` directions.
pub fn max_spacing(pts: &[[f64; 2]]) -> f64 {
    (0..SPACING_DIRECTIONS)
        .map(|k| {
            let t = std::f64::consts::PI * k as f64 / SPACING_DIRECTIONS as f64;
            let (c, s) = (t.cos(), t.sin());
            let (lo, hi) = pts.iter().fold((f64::INFINITY, f64::NEG_INFINITY), |(lo, hi), p| {
                let v = p[0] * c + p[1] * s;
                (lo.min(v), hi.max(v))
            });
            hi - lo
        })
        .fold(0.0, f64::max)
}

/// Angle covered by the points around `(cx, cy)`, degrees, in bins of `ARC_BIN_DEG`.
pub fn arc_coverage_deg(pts: &[[f64; 2]], cx: f64, cy: f64) -> f64 {
    let n_bins = (360.0 / ARC_BIN_DEG) as usize;
    let mut bins = vec![false; n_bins];
    for p in pts {
        let a = (p[1] - cy).atan2(p[0] - cx).to_degrees() + 180.0;
        bins[((a / ARC_BIN_DEG) as usize).min(n_bins - 1)] = true;
    }
    bins.iter().filter(|&&b| b).count() as f64 * ARC_BIN_DEG
}

/// Fraction of points on the half of the circle facing away from the sensor `(sx, sy)`.
pub fn far_side_fraction(pts: &[[f64; 2]], c: &Circle, sensor: [f64; 2]) -> f64 {
    let (vx, vy) = (sensor[0] - c.cx, sensor[1] - c.cy);
    let far = pts.iter().filter(|p| (p[0] - c.cx) * vx + (p[1] - c.cy) * vy < 0.0).count();
    far as f64 / pts.len().max(1) as f64
}

/// One cluster's points: all of them, the first-window ones, and their mean height.
type ClusterPoints = (Vec<[f64; 2]>, Vec<[f64; 2]>, f64);

/// Groups the slice points by cluster.
fn group(slice: &Slice) -> Vec<ClusterPoints> {
    let mut groups = vec![(Vec::new(), Vec::new(), 0.0); slice.n_clusters];
    for (s, &c) in slice.points.iter().zip(&slice.cluster) {
        let g = &mut groups[c as usize];
        let p = [s.x as f64, s.y as f64];
        g.0.push(p);
        if s.inner {
            g.1.push(p);
        }
        g.2 += s.hag as f64;
    }
    for g in &mut groups {
        g.2 /= g.0.len().max(1) as f64;
    }
    groups
}

/// Fits and judges one cluster (all rules but the intersection test).
pub fn judge(
    cluster: u32,
    all: &[[f64; 2]],
    inner: &[[f64; 2]],
    mean_hag_m: f64,
    sensor: Option<[f64; 2]>,
    p: &RejectParams,
) -> Candidate {
    let mut c = Candidate {
        cluster,
        n_points: all.len(),
        n_inner: inner.len(),
        circle: None,
        inner_radius_m: None,
        outer_radius_m: None,
        spacing_m: max_spacing(all),
        far_side_fraction: None,
        mean_hag_m,
        reason: None,
    };
    if all.len() < p.min_points.max(MIN_FIT_POINTS) {
        c.reason = Some(RejectReason::TooFewPoints);
        return c;
    }
    let outer = fit_circle_robust(all, &p.fit);
    let inner_fit = if inner.len() == all.len() {
        outer.clone() // every point is in the first window: the same fit
    } else {
        (inner.len() >= p.min_points.max(MIN_FIT_POINTS)).then(|| fit_circle_robust(inner, &p.fit)).flatten()
    };
    c.outer_radius_m = outer.as_ref().map(|f| f.0.r);
    c.inner_radius_m = inner_fit.as_ref().map(|f| f.0.r);
    let (used, n_from) = match (&inner_fit, &outer) {
        (Some(f), _) => (Some(f), inner.len()),
        (None, Some(f)) => (Some(f), all.len()),
        _ => (None, 0),
    };
    c.circle = used.map(|f| f.0);
    let inl: &[[f64; 2]] = used.map_or(&[], |f| &f.1);
    if !inl.is_empty() {
        c.spacing_m = max_spacing(inl);
    }
    c.reason = verdict(&mut c, inl, sensor, p);
    if c.reason.is_none() && ((inl.len() as f64) < p.min_inlier_fraction * n_from as f64 || inl.len() < p.min_points) {
        c.reason = Some(RejectReason::PoorFit);
    }
    if let (None, Some(f)) = (c.reason, c.circle) {
        let r_in = p.interior_radius_ratio * f.r;
        let inside = all.iter().filter(|q| dist(q[0] - f.cx, q[1] - f.cy) < r_in).count();
        if inside as f64 > p.max_interior_fraction * all.len() as f64 {
            c.reason = Some(RejectReason::Interior);
        }
    }
    c
}

fn verdict(c: &mut Candidate, used: &[[f64; 2]], sensor: Option<[f64; 2]>, p: &RejectParams) -> Option<RejectReason> {
    use RejectReason::*;
    let Some(fit) = c.circle else {
        return Some(NoCircle);
    };
    if fit.r < p.min_radius_m {
        return Some(RadiusTooSmall);
    }
    if fit.r > p.max_radius_m {
        return Some(RadiusTooLarge);
    }
    if let (Some(a), Some(b)) = (c.inner_radius_m, c.outer_radius_m) {
        if a.max(b) > p.max_radius_ratio * a.min(b) {
            return Some(RadiusRatio);
        }
    }
    if 2.0 * fit.r > p.max_diameter_spacing_ratio * c.spacing_m {
        return Some(DiameterSpacing);
    }
    if let Some(s) = sensor {
        let f = far_side_fraction(used, &fit, s);
        c.far_side_fraction = Some(f);
        if f > p.max_far_side_fraction {
            return Some(FarSide);
        }
    }
    if fit.rmse > p.max_rmse_ratio * fit.r {
        return Some(PoorFit);
    }
    if arc_coverage_deg(used, fit.cx, fit.cy) < p.min_arc_deg {
        return Some(ShortArc);
    }
    None
}

/// Whether two circles overlap: `hypot(dx, dy) < r1 + r2`. `hypot` (within an ulp of the true
/// distance) is at least `max(|dx|, |dy|)` to far better than the 1e-9 margin, so circles
/// farther apart than that along x or y are told apart without it: the same verdicts.
#[inline]
fn overlap(k: &Circle, c: &Circle) -> bool {
    let (dx, dy, s) = (k.cx - c.cx, k.cy - c.cy, k.r + c.r);
    if dx.abs().max(dy.abs()) * (1.0 - 1e-9) >= s {
        return false;
    }
    dx.hypot(dy) < s
}

/// Thesis rule 3: among accepted candidates whose circles overlap, keep the smaller.
pub fn reject_intersecting(cands: &mut [Candidate]) {
    let mut order: Vec<usize> = (0..cands.len()).filter(|&i| cands[i].reason.is_none()).collect();
    order.sort_by(|&a, &b| {
        let r = |i: usize| cands[i].circle.map_or(0.0, |c| c.r);
        r(a).total_cmp(&r(b))
    });
    let mut kept: Vec<Circle> = Vec::new();
    for i in order {
        let Some(c) = cands[i].circle else { continue };
        if kept.iter().any(|k| overlap(k, &c)) {
            cands[i].reason = Some(RejectReason::Intersecting);
        } else {
            kept.push(c);
        }
    }
}

/// Fits and judges every cluster of the slice (`sensor` origin-relative, optional).
pub fn candidates(slice: &Slice, sensor: Option<[f64; 2]>, p: &RejectParams) -> Vec<Candidate> {
    let mut out: Vec<Candidate> = group(slice)
        .into_iter()
        .enumerate()
        .filter(|(_, g)| g.0.len() >= MIN_FIT_POINTS)
        .map(|(k, (all, inner, h))| judge(k as u32, &all, &inner, h, sensor, p))
        .collect();
    reject_intersecting(&mut out);
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    fn ring(cx: f64, cy: f64, r: f64, a0: f64, a1: f64, n: usize) -> Vec<[f64; 2]> {
        (0..n)
            .map(|i| {
                let t = a0 + (a1 - a0) * i as f64 / (n - 1) as f64;
                [cx + r * t.cos(), cy + r * t.sin()]
            })
            .collect()
    }

    fn judge_one(all: &[[f64; 2]], inner: &[[f64; 2]], sensor: Option<[f64; 2]>) -> Candidate {
        judge(0, all, inner, 2.0, sensor, &RejectParams::default())
    }

    #[test]
    fn a_good_half_ring_facing_the_sensor_is_accepted() {
        let pts = ring(5.0, 0.0, 0.2, 2.0, 4.3, 80); // faces -x, towards the sensor at 0,0
        let c = judge_one(&pts, &pts, Some([0.0, 0.0]));
        assert_eq!(c.reason, None, "{c:?}");
        assert!(c.far_side_fraction.unwrap() < 0.05);
    }

    #[test]
    fn too_few_points_and_radius_limits() {
        let few = ring(0.0, 0.0, 0.2, 0.0, 6.0, 10);
        assert_eq!(judge_one(&few, &few, None).reason, Some(RejectReason::TooFewPoints));
        let tiny = ring(0.0, 0.0, 0.01, 0.0, 6.0, 50);
        assert_eq!(judge_one(&tiny, &tiny, None).reason, Some(RejectReason::RadiusTooSmall));
        let huge = ring(0.0, 0.0, 1.5, 0.0, 6.0, 50);
        assert_eq!(judge_one(&huge, &huge, None).reason, Some(RejectReason::RadiusTooLarge));
    }

    #[test]
    fn rule1_radius_ratio_between_the_windows() {
        let inner = ring(0.0, 0.0, 0.1, 0.0, 6.2, 40);
        let mut all = inner.clone();
        all.extend(ring(0.0, 0.0, 0.35, 0.0, 6.2, 200)); // the wide window sees a bigger ring
        assert_eq!(judge_one(&all, &inner, None).reason, Some(RejectReason::RadiusRatio));
    }

    #[test]
    fn rule2_diameter_to_spacing() {
        let arc = ring(0.0, 0.0, 0.4, 0.0, 0.8, 60); // 46 deg of arc: 2R/d = 2.2
        let c = judge_one(&arc, &arc, None);
        assert_eq!(c.reason, Some(RejectReason::DiameterSpacing), "{c:?}");
    }

    #[test]
    fn overlap_agrees_with_hypot() {
        use rand::{Rng, SeedableRng};
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(12345);
        let mut next = || rng.gen::<f64>();
        let mut n_overlap = 0;
        for _ in 0..20000 {
            let k = Circle { cx: next() * 4.0, cy: next() * 4.0, r: next() * 0.6, rmse: 0.0, n: 0 };
            let c = Circle { cx: next() * 4.0, cy: next() * 4.0, r: next() * 0.6, rmse: 0.0, n: 0 };
            let plain = (k.cx - c.cx).hypot(k.cy - c.cy) < k.r + c.r;
            assert_eq!(overlap(&k, &c), plain, "{k:?} {c:?}");
            n_overlap += plain as usize;
        }
        // circles touching along an axis: distance exactly the sum of the radii
        let (k, c) = (
            Circle { cx: 0.0, cy: 0.0, r: 0.25, rmse: 0.0, n: 0 },
            Circle { cx: 0.5, cy: 0.0, r: 0.25, rmse: 0.0, n: 0 },
        );
        assert!(!overlap(&k, &c) && !overlap(&c, &k));
        assert!(n_overlap > 100 && n_overlap < 19000, "{n_overlap}");
    }

    #[test]
    fn rule3_intersecting_keeps_the_smaller() {
        let a = ring(0.0, 0.0, 0.3, 0.0, 6.2, 80);
        let b = ring(0.35, 0.0, 0.15, 0.0, 6.2, 80);
        let mut cs = vec![judge_one(&a, &a, None), judge_one(&b, &b, None)];
        assert!(cs.iter().all(|c| c.reason.is_none()));
        reject_intersecting(&mut cs);
        assert_eq!(cs[0].reason, Some(RejectReason::Intersecting));
        assert_eq!(cs[1].reason, None);
    }

    #[test]
    fn rule4_far_side_data() {
        // the points lie on the side of the circle away from the sensor at (0, 0)
        let pts = ring(5.0, 0.0, 0.2, -1.2, 1.2, 80);
        let c = judge_one(&pts, &pts, Some([0.0, 0.0]));
        assert_eq!(c.reason, Some(RejectReason::FarSide), "{c:?}");
        assert!(c.far_side_fraction.unwrap() > 0.9);
        assert_eq!(judge_one(&pts, &pts, None).reason, None); // no sensor: rule off
    }

    #[test]
    fn points_inside_the_circle_reject_it() {
        let mut pts = ring(0.0, 0.0, 0.2, 0.0, 6.2, 100);
        pts.extend((0..12).map(|i| [0.01 * i as f64, 0.0]));
        assert_eq!(judge_one(&pts, &pts, None).reason, Some(RejectReason::Interior));
    }

    #[test]
    fn a_short_arc_is_rejected() {
        let arc = ring(0.0, 0.0, 0.2, 0.0, 1.3, 60); // 74 deg: passes rule 2, fails the arc test
        assert_eq!(judge_one(&arc, &arc, None).reason, Some(RejectReason::ShortArc));
    }

    #[test]
    fn collinear_points_are_no_circle_or_rejected() {
        let line: Vec<[f64; 2]> = (0..40).map(|i| [i as f64 * 0.01, 0.0]).collect();
        assert!(judge_one(&line, &line, None).reason.is_some());
    }
}
