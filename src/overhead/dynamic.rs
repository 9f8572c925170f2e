//! Whether one maximum's dynamic reaches a threshold, by a local priority flood from it.
//!
//! [`watershed::dynamics`](super::watershed::dynamics) sweeps every pixel of the image from
//! the highest down (a union-find, in random memory order). The marker stage only asks, for a
//! few candidates, whether the dynamic reaches `min_dynamic_m`: [`DynamicProbe::reaches`]
//! answers that exactly by flooding from the candidate, highest neighbour first, until it
//! meets a pixel the sweep visits before the candidate (the dynamic is then the candidate's
//! value minus the lowest value flooded so far: the saddle of the best path) or until the
//! lowest value flooded is already `min_dynamic_m` below it. The flood stays near the peak.

use std::collections::BinaryHeap;

use crate::overhead::binary::neighbours8;
use crate::raster::Grid;

/// The position of pixel `i` in the sweep of `dynamics` (greater = swept earlier): the value
/// in the `f32` total order, then the lower index.
#[inline]
fn rank(v: f32, i: usize) -> u64 {
    ((super::watershed::order_key(v) as u64) << 32) | (!(i as u32)) as u64
}

/// Reusable buffers of the local floods over one image.
pub struct DynamicProbe {
    /// `stamp` marks the pixels reached by the current flood.
    seen: Vec<u32>,
    stamp: u32,
    heap: BinaryHeap<u64>,
}

impl DynamicProbe {
    /// Buffers for an image of `len` pixels (at most `u32::MAX`, as the sweep).
    pub fn new(len: usize) -> Self {
        DynamicProbe { seen: vec![0; len], stamp: 0, heap: BinaryHeap::new() }
    }

    /// True when `dynamics(dist, mask)[m] >= thr`, for a pixel `m` on `mask`. Equal to the
    /// sweep wherever the mask holds no negative zero (values ranked by `f32::total_cmp`
    /// there, by `>` in the sweep's choice of the surviving peak).
    pub fn reaches(&mut self, dist: &Grid<f32>, mask: &Grid<bool>, m: usize, thr: f32) -> bool {
        let (w, h) = (dist.width, dist.height);
        let top = rank(dist.data[m], m);
        let above = |j: usize| rank(dist.data[j], j) > top;
        if neighbours8(m, w, h).any(|j| mask.data[j] && above(j)) {
            return 0.0 >= thr; // not a maximum: dynamic 0
        }
        if thr <= 0.0 {
            return true; // every dynamic is >= 0
        }
        self.next_stamp();
        let (stamp, v) = (self.stamp, dist.data[m]);
        self.heap.clear();
        self.seen[m] = stamp;
        let mut lowest = (top, v);
        let mut i = m;
        loop {
            for j in neighbours8(i, w, h) {
                if mask.data[j] && self.seen[j] != stamp {
                    self.seen[j] = stamp;
                    self.heap.push(rank(dist.data[j], j));
                }
            }
            let Some(r) = self.heap.pop() else {
                return f32::INFINITY >= thr; // the highest maximum of its component
            };
            if r > top {
                return v - lowest.1 >= thr; // met a higher peak: the saddle is the lowest flooded
            }
            i = !(r as u32) as usize;
            if r < lowest.0 {
                lowest = (r, dist.data[i]);
                if v - lowest.1 >= thr {
                    return true; // the saddle can only be lower still
                }
            }
        }
    }

    fn next_stamp(&mut self) {
        if self.stamp == u32::MAX {
            self.seen.iter_mut().for_each(|s| *s = 0);
            self.stamp = 0;
        }
        self.stamp += 1;
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::overhead::watershed::dynamics;
    use proptest::prelude::*;

    proptest! {
        /// Small integer levels give plateaus and ties, the hard cases of the tie order.
        #[test]
        fn agrees_with_the_sweep(
            w in 1usize..20,
            h in 1usize..20,
            vals in proptest::collection::vec(0u8..6, 400),
            bits in proptest::collection::vec(prop::bool::weighted(0.8), 400),
            thr in prop::sample::select(vec![-1.0f32, 0.0, 0.5, 1.0, 2.0, 3.0, 10.0]),
        ) {
            let n = w * h;
            let d = Grid::from_vec(w, h, vals[..n].iter().map(|&v| v as f32 * 0.5 + 0.25).collect());
            let m = Grid::from_vec(w, h, bits[..n].to_vec());
            let reference = dynamics(&d, &m);
            let mut probe = DynamicProbe::new(n);
            for i in (0..n).filter(|&i| m.data[i]) {
                prop_assert_eq!(probe.reaches(&d, &m, i, thr), reference[i] >= thr, "pixel {}", i);
            }
        }
    }
}
