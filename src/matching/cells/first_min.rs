//! The kernel of a cell's nearest candidate ([`Cell::first_min`]): the scalar reference
//! (a select per slot) and the SSE2 version built on x86-64; the cell tests of the parent
//! module compare them.

use super::{Cell, SLOTS};

/// Squared distance from `p` to `(x, y)`, as the k-d tree computes it.
#[inline(always)]
pub(super) fn sq_dist(p: [f64; 2], x: f64, y: f64) -> f64 {
    let (dx, dy) = (p[0] - x, p[1] - y);
    dx * dx + dy * dy
}

impl Cell {
    /// The first strict minimum of the squared distances from `p` over the slots (in ascending
    /// id): `(id, squared distance)`. Slot 0 always holds a tree (every cell has a nearest one).
    #[cfg(not(all(target_arch = "x86_64", target_feature = "sse2")))]
    #[inline(always)]
    pub(super) fn first_min(&self, p: [f64; 2]) -> (u32, f64) {
        self.first_min_scalar(p)
    }

    /// [`Cell::first_min`] as a select per slot (no branch).
    #[cfg(any(test, not(all(target_arch = "x86_64", target_feature = "sse2"))))]
    #[inline(always)]
    pub(super) fn first_min_scalar(&self, p: [f64; 2]) -> (u32, f64) {
        use std::hint::select_unpredictable;
        let (mut best, mut best_d2) = (self.id[0], sq_dist(p, self.x[0], self.y[0]));
        for k in 1..SLOTS {
            let dk = sq_dist(p, self.x[k], self.y[k]);
            let closer = dk < best_d2;
            best = select_unpredictable(closer, self.id[k], best);
            best_d2 = select_unpredictable(closer, dk, best_d2);
        }
        (best, best_d2)
    }

    /// [`Cell::first_min`] with SSE2 (part of every x86-64): the four squared distances as two
    /// pairs, their minimum (exact, so equal to the running one), and the first slot equal to
    /// it. Each lane does the operations of [`sq_dist`], so the distances are bit-identical.
    #[cfg(all(target_arch = "x86_64", target_feature = "sse2"))]
    #[inline(always)]
    pub(super) fn first_min(&self, p: [f64; 2]) -> (u32, f64) {
        use std::arch::x86_64::*;
        // SAFETY: the intrinsics need SSE2, which this build enables (the cfg above); they
        // only compute on registers.
        unsafe {
            let (px, py) = (_mm_set1_pd(p[0]), _mm_set1_pd(p[1]));
            let pair = |x: [f64; 2], y: [f64; 2]| {
                let dx = _mm_sub_pd(px, _mm_set_pd(x[1], x[0]));
                let dy = _mm_sub_pd(py, _mm_set_pd(y[1], y[0]));
                _mm_add_pd(_mm_mul_pd(dx, dx), _mm_mul_pd(dy, dy))
            };
            let d01 = pair([self.x[0], self.x[1]], [self.y[0], self.y[1]]);
            let d23 = pair([self.x[2], self.x[3]], [self.y[2], self.y[3]]);
            // No NaN arises (p is inside the raster, unused slots give +inf), so min is exact.
            let m = _mm_min_pd(d01, d23);
            let m = _mm_min_pd(m, _mm_unpackhi_pd(m, m));
            let mm = _mm_unpacklo_pd(m, m);
            let hit = _mm_movemask_pd(_mm_cmpeq_pd(d01, mm)) | _mm_movemask_pd(_mm_cmpeq_pd(d23, mm)) << 2;
            (self.id[hit.trailing_zeros() as usize & (SLOTS - 1)], _mm_cvtsd_f64(m))
        }
    }
}
