//! Rotation-invariant patterns: quads of nearby trees keyed by their six side lengths.
//!
//! 1. A quad is any 4 trees whose 6 pairwise distances are all <= `max_side_m`. The
//!    definition depends on the set only (not on neighbour ranks), so a missed or a false
//!    stem elsewhere in the scan does not change which quads the true stems form.
//! 2. Its key is the 6 distances sorted ascending and quantised to `quantum_m` (one byte
//!    each): invariant to rotation, translation and vertex order. Scale is known (metres),
//!    so absolute lengths are used, not ratios.
//! 3. Two quads match when every key entry agrees within the side tolerance; the vertex
//!    correspondence is then the permutation with the smallest rigid-fit residual.

#[cfg(test)]
use crate::matching::geom::{fit_rmse, rigid_fit, Pose2};
use crate::matching::geom::{rigid_fit_cs, rms_residual, Rigid};

/// Entries per key.
pub const KEY_LEN: usize = 6;
/// A quad key: sorted side lengths in quanta.
pub type Key = [u8; KEY_LEN];
/// The 24 orderings of 4 vertices.
const PERMS: [[usize; 4]; 24] = perms();

const fn perms() -> [[usize; 4]; 24] {
    let mut out = [[0; 4]; 24];
    let mut n = 0;
    let mut a = 0;
    while a < 4 {
        let mut b = 0;
        while b < 4 {
            let mut c = 0;
            while c < 4 {
                if a != b && a != c && b != c && a + b + c <= 6 && 6 - a - b - c < 4 {
                    let d = 6 - a - b - c;
                    if d != a && d != b && d != c {
                        out[n] = [a, b, c, d];
                        n += 1;
                    }
                }
                c += 1;
            }
            b += 1;
        }
        a += 1;
    }
    out
}

#[inline]
fn dist(a: [f64; 2], b: [f64; 2]) -> f64 {
    // Not `hypot`: its overflow care costs several times more, and map coordinates are small.
    let (dx, dy) = (a[0] - b[0], a[1] - b[1]);
    (dx * dx + dy * dy).sqrt()
}

/// The 6 side lengths of a quad, sorted ascending.
pub fn sides(p: [[f64; 2]; 4]) -> [f64; KEY_LEN] {
    let mut s =
        [dist(p[0], p[1]), dist(p[0], p[2]), dist(p[0], p[3]), dist(p[1], p[2]), dist(p[1], p[3]), dist(p[2], p[3])];
    s.sort_by(f64::total_cmp);
    s
}

/// The quantised key of side lengths; `None` if a side does not fit in a byte.
pub fn key_of(sides: &[f64; KEY_LEN], quantum_m: f64) -> Option<Key> {
    let mut k = [0u8; KEY_LEN];
    for (o, s) in k.iter_mut().zip(sides) {
        let q = (s / quantum_m).round();
        if !(0.0..=255.0).contains(&q) {
            return None;
        }
        *o = q as u8;
    }
    Some(k)
}

/// All quads of `pts` with every side <= `max_side`, given `near(i)`: the indices `> i`
/// within `max_side` of point `i`. Each quad is listed once, vertices ascending.
pub fn quads(pts: &[[f64; 2]], max_side: f64, near: impl Fn(usize) -> Vec<usize>) -> Vec<[u32; 4]> {
    let mut out = Vec::new();
    for i in 0..pts.len() {
        let mut nb = near(i);
        nb.sort_unstable();
        for (x, &j) in nb.iter().enumerate() {
            for (y, &k) in nb.iter().enumerate().skip(x + 1) {
                if dist(pts[j], pts[k]) > max_side {
                    continue;
                }
                for &l in &nb[y + 1..] {
                    if dist(pts[j], pts[l]) <= max_side && dist(pts[k], pts[l]) <= max_side {
                        out.push([i as u32, j as u32, k as u32, l as u32]);
                    }
                }
            }
        }
    }
    out
}

/// Quads of a small point set by brute-force neighbour lists.
pub fn quads_brute(pts: &[[f64; 2]], max_side: f64) -> Vec<[u32; 4]> {
    quads(pts, max_side, |i| (i + 1..pts.len()).filter(|&j| dist(pts[i], pts[j]) <= max_side).collect())
}

/// The 6 distances of a quad in vertex order (01, 02, 03, 12, 13, 23).
pub fn ordered_sides(p: &[[f64; 2]; 4]) -> [f64; KEY_LEN] {
    [dist(p[0], p[1]), dist(p[0], p[2]), dist(p[0], p[3]), dist(p[1], p[2]), dist(p[1], p[3]), dist(p[2], p[3])]
}

/// A scan quad prepared for fast alignment: its points and the vertex-order distances under
/// each of the 24 vertex orderings.
pub struct Prepared {
    pts: [[f64; 2]; 4],
    perm_sides: [[f64; KEY_LEN]; 24],
}

impl Prepared {
    /// Prepares `pts`.
    pub fn new(pts: [[f64; 2]; 4]) -> Prepared {
        let perm_sides = PERMS.map(|p| ordered_sides(&[pts[p[0]], pts[p[1]], pts[p[2]], pts[p[3]]]));
        Prepared { pts, perm_sides }
    }
    /// Aligns onto map quad `map`: the ordering whose distances agree best, then one rigid
    /// fit; the transform taking scan to map and the RMS residual.
    pub fn align(&self, map: &[[f64; 2]; 4]) -> Option<(Rigid, f64)> {
        let dm = ordered_sides(map);
        let mut best = (f64::INFINITY, 0);
        for (k, ds) in self.perm_sides.iter().enumerate() {
            let e: f64 = ds.iter().zip(&dm).map(|(a, b)| (a - b) * (a - b)).sum();
            if e < best.0 {
                best = (e, k);
            }
        }
        let p = PERMS[best.1];
        let src = [self.pts[p[0]], self.pts[p[1]], self.pts[p[2]], self.pts[p[3]]];
        let t = rigid_fit_cs(&src, map)?;
        Some((t, rms_residual(|p| t.apply(p), &src, map)))
    }
}

/// The rigid transform taking the scan quad onto the map quad under the best vertex
/// permutation (all 24 tried), with its RMS residual.
#[cfg(test)]
pub fn align(scan: [[f64; 2]; 4], map: [[f64; 2]; 4]) -> Option<(Pose2, f64)> {
    let mut best: Option<(Pose2, f64)> = None;
    for p in PERMS {
        let dst = [map[p[0]], map[p[1]], map[p[2]], map[p[3]]];
        let Some(pose) = rigid_fit(&scan, &dst) else { continue };
        let r = fit_rmse(&pose, &scan, &dst);
        if best.is_none_or(|b| r < b.1) {
            best = Some((pose, r));
        }
    }
    best
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn perms_are_the_24_distinct_orderings() {
        let mut v = PERMS.to_vec();
        v.sort();
        v.dedup();
        assert_eq!(v.len(), 24);
    }

    #[test]
    fn key_is_rotation_and_order_invariant_and_align_recovers_pose() {
        let q = [[0.0, 0.0], [4.0, 1.0], [1.5, 5.0], [6.0, 4.5]];
        let t = Pose2::new(100.0, -50.0, 2.0);
        let moved = [t.apply(q[2]), t.apply(q[0]), t.apply(q[3]), t.apply(q[1])];
        assert_eq!(key_of(&sides(q), 0.05), key_of(&sides(moved), 0.05));
        let (pose, r) = align(q, moved).unwrap();
        assert!(r < 1e-9 && pose.distance(&t) < 1e-9 && pose.heading_diff(&t) < 1e-12);
        let (pose, r) = Prepared::new(q).align(&moved).map(|(t, r)| (t.pose(), r)).unwrap();
        assert!(r < 1e-9 && pose.distance(&t) < 1e-9 && pose.heading_diff(&t) < 1e-12);
    }

    #[test]
    fn quads_match_brute_force_definition() {
        let pts: Vec<[f64; 2]> = (0..30).map(|i| [(i * 7 % 13) as f64 * 1.7, (i * 5 % 11) as f64 * 1.9]).collect();
        let got = quads_brute(&pts, 6.0);
        let mut n = 0;
        for a in 0..30 {
            for b in a + 1..30 {
                for c in b + 1..30 {
                    for d in c + 1..30 {
                        let s = sides([pts[a], pts[b], pts[c], pts[d]]);
                        n += usize::from(s[5] <= 6.0);
                    }
                }
            }
        }
        assert_eq!(got.len(), n);
        assert!(key_of(&[0.0, 1.0, 2.0, 3.0, 4.0, 13.0], 0.05).is_none());
    }
}
