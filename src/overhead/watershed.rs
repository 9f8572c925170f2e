//! Stage 7: marker-controlled watershed of the relief: the grey-weighted distance transform
//! (`gwdt`, default) or the distance transform itself (thesis).
//!
//! 1. Markers: local maxima of the relief, taken greedily from the highest down, each at
//!    least `min_separation_m` (and `disc_factor` times its own distance to the background)
//!    from every marker already kept (as scikit-image's `peak_local_max(min_distance=...)`),
//!    plus one marker for any foreground component left without one.
//! 2. Flood: regions grow from the markers over the foreground in order of decreasing
//!    relief (a hierarchical bucket queue, FIFO within a level), so the boundaries between
//!    touching crowns fall on the relief's valleys.

use std::collections::VecDeque;

use serde::{Deserialize, Serialize};

use crate::overhead::binary::{components, neighbours8};
use crate::overhead::dynamic::DynamicProbe;
use crate::overhead::gwdt;
use crate::overhead::scene::{mean_scale, SceneStats};
use crate::raster::Grid;

/// Distance quantisation of the flood queue: levels per pixel of distance.
const LEVELS_PER_PX: f32 = 8.0;
/// Upper bound on the number of queue levels.
const MAX_LEVELS: usize = 1 << 14;

/// Watershed stage parameters.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct WatershedParams {
    /// Minimum distance between two markers, metres. Default 0.75 m, the minimum crown radius
    /// (half the classifier's 1.5 m minimum diameter).
    pub min_separation_m: f64,
    /// A marker's distance-transform value must reach this (metres). Default 0.3 m.
    pub min_peak_m: f64,
    /// A marker also suppresses weaker maxima within this multiple of its own distance value
    /// (the radius of its inscribed disc), so one broad crown gets one marker. Default 1.0;
    /// 0 gives the plain fixed-separation rule.
    pub disc_factor: f64,
    /// A maximum is a marker only if its dynamic (how far one must descend from it to reach
    /// a higher maximum) is at least this, metres: ragged crown edges then give no spurious
    /// markers. Default 0.3 m.
    pub min_dynamic_m: f64,
    /// Weight of crown brightness in the flooded relief: the relief is the distance
    /// transform plus `brightness_m` times the grey (blurred by `brightness_sigma_m`) relative
    /// to its mean, so sunlit crown tops rise and the shaded gaps between touching crowns
    /// sink. 0 gives the pure distance transform (thesis). Default 0: with the grey-weighted
    /// relief below (which already lifts the sunlit crown tops) it cost F1 on OSBS_029.
    pub brightness_m: f64,
    /// Blur of the grey image for the brightness term, metres. Default 0.6 m.
    pub brightness_sigma_m: f64,
    /// Exponent gamma of the grey weight `(grey / mean)^gamma` of the grey-weighted distance
    /// transform (`gwdt`) that replaces the EDT as the flooded relief, so the
    /// shaded seam between touching sunlit crowns becomes a saddle. 0 floods the EDT (thesis).
    /// Default 2.5: on OSBS_029, F1 >= 0.80 for every gamma in 2-3.5 at sigma 0.5 m, and the
    /// RGB crowns of the 0.5 m kootenay ortho agree about twice as often with its CHM's
    /// treetops.
    pub grey_weight: f64,
    /// Blur of the grey image for the GWDT weights, metres. Default 0.5 m (about a third of
    /// the smallest crown, so a crown's sunlit side and its shaded seam stay apart).
    pub grey_weight_sigma_m: f64,
}

impl Default for WatershedParams {
    fn default() -> Self {
        WatershedParams {
            min_separation_m: 0.75,
            min_peak_m: 0.3,
            disc_factor: 1.0,
            min_dynamic_m: 0.3,
            brightness_m: 0.0,
            brightness_sigma_m: 0.6,
            grey_weight: 2.5,
            grey_weight_sigma_m: 0.5,
        }
    }
}

/// The relief that is flooded: the grey-weighted distance transform when `p.grey_weight > 0`,
/// else the distance transform `dist` (metres), plus the brightness term when
/// `p.brightness_m > 0`; 0 off the mask.
pub fn surface(dist: &Grid<f32>, grey: &Grid<f32>, mask: &Grid<bool>, p: &WatershedParams, pixel_m: f64) -> Grid<f32> {
    surface_in(dist, grey, mask, p, pixel_m, &SceneStats::default())
}

/// [`surface`] with the grey weights and the brightness term relative to the means of
/// `scene` where it gives them (see `scene`).
pub fn surface_in(
    dist: &Grid<f32>,
    grey: &Grid<f32>,
    mask: &Grid<bool>,
    p: &WatershedParams,
    pixel_m: f64,
    scene: &SceneStats,
) -> Grid<f32> {
    let base = if p.grey_weight > 0.0 {
        let gw = (p.grey_weight, p.grey_weight_sigma_m);
        let w = gwdt::weights_about(grey, mask, scene.weight_mean, gw, pixel_m);
        gwdt::weighted_distance(&w, mask, pixel_m)
    } else {
        dist.clone()
    };
    if p.brightness_m <= 0.0 {
        return base;
    }
    let g = crate::overhead::blur::blur(grey, &crate::overhead::BlurParams { sigma_m: p.brightness_sigma_m }, pixel_m);
    let k = p.brightness_m as f32 / mean_scale(scene.brightness_mean, || g.mean_on(mask));
    let data = base
        .data
        .iter()
        .zip(&g.data)
        .zip(&mask.data)
        .map(|((&d, &b), &m)| if m { d.min(1e6) + k * b } else { 0.0 })
        .collect();
    Grid::from_vec(dist.width, dist.height, data)
}

/// Marker pixels `(col, row)` of the relief `relief` on `mask`: its maxima by height, with
/// peak, dynamic and separation rules; the suppression disc of a marker is `disc_factor`
/// times its Euclidean distance to the background (`dist`, metres).
pub fn markers(
    relief: &Grid<f32>,
    dist: &Grid<f32>,
    mask: &Grid<bool>,
    p: &WatershedParams,
    pixel_m: f64,
) -> Vec<(usize, usize)> {
    let w = relief.width;
    let mut probe = DynamicProbe::new(relief.len());
    let min_dynamic = p.min_dynamic_m as f32;
    let mut cand: Vec<usize> = (0..relief.len())
        .filter(|&i| mask.data[i] && relief.data[i] as f64 >= p.min_peak_m)
        .filter(|&i| probe.reaches(relief, mask, i, min_dynamic)) // as `dynamics(relief, mask)[i] >= min_dynamic`
        .collect();
    cand.sort_by(|&a, &b| relief.data[b].total_cmp(&relief.data[a]).then(a.cmp(&b)));
    let sep_px = p.min_separation_m / pixel_m;
    let diag = (w as f64).hypot((relief.len() / w.max(1)) as f64);
    let disc = |i: usize| ((dist.data[i] as f64 / pixel_m) * p.disc_factor).min(diag);
    let max_r = cand.iter().map(|&i| disc(i)).fold(0.0, f64::max);
    let mut kept = SpatialHash::new(sep_px.max(1.0));
    let mut out = Vec::new();
    for i in cand {
        let (x, y) = ((i % w) as f64, (i / w) as f64);
        if !kept.suppressed(x, y, sep_px, max_r.max(sep_px)) {
            let r = sep_px.max(disc(i));
            kept.insert(x, y, r);
            out.push((i % w, i / w));
        }
    }
    add_missing_component_markers(relief, mask, &mut out);
    out
}

/// The dynamic of every regional maximum of `dist` over `mask` (0 elsewhere; infinite for
/// the highest maximum of each component): a union-find sweep from the highest value down,
/// where a component dies when it merges into one with a higher peak.
pub fn dynamics(dist: &Grid<f32>, mask: &Grid<bool>) -> Vec<f32> {
    let (w, h) = (dist.width, dist.height);
    let mut order: Vec<usize> = (0..dist.len()).filter(|&i| mask.data[i]).collect();
    radix_sort_desc(&mut order, |i| order_key(dist.data[i]));
    const UNSEEN: u32 = u32::MAX;
    // Union-find over u32 indices (tiles stay far below 2^32 pixels); UNSEEN until swept.
    let mut parent = vec![UNSEEN; dist.len()];
    let mut dynamic = vec![0.0f32; dist.len()];
    fn root(p: &mut [u32], mut i: u32) -> u32 {
        while p[i as usize] != i {
            let g = p[p[i as usize] as usize];
            p[i as usize] = g;
            i = g;
        }
        i
    }
    for &i in &order {
        parent[i] = i as u32;
        dynamic[i] = f32::INFINITY;
        // The root of i's set, kept current across the merges below.
        let mut ri = i;
        for j in neighbours8(i, w, h) {
            if parent[j] == UNSEEN {
                continue;
            }
            let rj = root(&mut parent, j as u32) as usize;
            if ri == rj {
                continue;
            }
            // Roots are peaks; the lower peak dies here, at level dist[i].
            let (hi, lo) = if peak_above(dist, ri, rj) { (ri, rj) } else { (rj, ri) };
            if dynamic[i] == f32::INFINITY && lo == i {
                dynamic[i] = 0.0;
            } else {
                dynamic[lo] = dynamic[lo].min(dist.data[lo] - dist.data[i]);
            }
            parent[lo] = hi as u32;
            ri = hi;
        }
    }
    dynamic
}

/// A `u32` whose order is the total order of the `f32` (for fast integer sorting).
pub(crate) fn order_key(v: f32) -> u32 {
    let b = v.to_bits();
    if b >> 31 == 1 {
        !b
    } else {
        b | 0x8000_0000
    }
}

/// Stable LSD radix sort of `items` by descending `key` (two 16-bit passes): equal keys
/// keep their order, so ascending indices break ties as in [`peak_above`].
fn radix_sort_desc(items: &mut Vec<usize>, key: impl Fn(usize) -> u32) {
    let mut buf = vec![0usize; items.len()];
    for shift in [0u32, 16] {
        let digit = |i: usize| 0xFFFF - ((key(i) >> shift) & 0xFFFF) as usize;
        let mut count = vec![0usize; 1 << 16];
        for &i in items.iter() {
            count[digit(i)] += 1;
        }
        let mut start = 0;
        for c in count.iter_mut() {
            let n = *c;
            *c = start;
            start += n;
        }
        for &i in items.iter() {
            let d = digit(i);
            buf[count[d]] = i;
            count[d] += 1;
        }
        std::mem::swap(items, &mut buf);
    }
}

/// True when the peak at `a` ranks above the peak at `b` (value, then index).
fn peak_above(dist: &Grid<f32>, a: usize, b: usize) -> bool {
    dist.data[a] > dist.data[b] || (dist.data[a] == dist.data[b] && a < b)
}

fn add_missing_component_markers(dist: &Grid<f32>, mask: &Grid<bool>, out: &mut Vec<(usize, usize)>) {
    let (labels, sizes) = components(mask);
    let mut has = vec![false; sizes.len()];
    for &(x, y) in out.iter() {
        has[*labels.get(x, y) as usize] = true;
    }
    let mut best: Vec<Option<usize>> = vec![None; sizes.len()];
    for (i, &l) in labels.data.iter().enumerate() {
        let l = l as usize;
        if l != 0 && !has[l] && best[l].is_none_or(|b| dist.data[i] > dist.data[b]) {
            best[l] = Some(i);
        }
    }
    out.extend(best.into_iter().flatten().map(|i| (i % dist.width, i / dist.width)));
}

/// Labels (1..=markers.len(), 0 = background) from flooding `dist` over `mask`, highest
/// values first. `unit` is the value step treated as one pixel of distance when the flood
/// queue quantises values (the pixel size for a distance transform in metres).
pub fn watershed(dist: &Grid<f32>, mask: &Grid<bool>, markers: &[(usize, usize)], unit: f64) -> Grid<u32> {
    let pixel_m = unit;
    let (w, h) = (dist.width, dist.height);
    let q = Levels::of(dist, pixel_m);
    let (levels, level_of) = (q.count, |i: usize| q.level(dist.data[i]));
    // One cell per pixel, with a border of one background pixel so that every pixel has
    // eight neighbours at fixed offsets: 0 = background, a label once reached, and
    // `OPEN | level` for foreground not reached yet (its queue level is only read then). The
    // flood reads and writes one array.
    const OPEN: u32 = 1 << 31;
    debug_assert!(markers.len() < OPEN as usize && MAX_LEVELS <= 1 << 16);
    let pw = w + 2;
    let padded = |y: usize, x: usize| (y + 1) * pw + x + 1;
    let mut cells = vec![0u32; pw * (h + 2)];
    for y in 0..h {
        let row = &mut cells[padded(y, 0)..padded(y, 0) + w];
        for (x, c) in row.iter_mut().enumerate() {
            let i = y * w + x;
            *c = if mask.data[i] { OPEN | level_of(i) as u32 } else { 0 };
        }
    }
    let level = |c: u32| (c & 0xFFFF) as usize;
    let mut queue = BucketQueue::new(levels);
    for (k, &(x, y)) in markers.iter().enumerate() {
        let i = padded(y, x);
        if cells[i] & OPEN != 0 {
            queue.push(level(cells[i]), i);
            cells[i] = k as u32 + 1;
        }
    }
    // The order of `neighbours8`, so the flood is the same pixel for pixel.
    let offsets =
        [-(pw as isize) - 1, -(pw as isize), -(pw as isize) + 1, -1, 1, pw as isize - 1, pw as isize, pw as isize + 1];
    while let Some((lvl, i)) = queue.pop() {
        // The flood order jumps across the image: fetch the neighbourhood of a pixel a few
        // pops ahead while this one is processed (memory only; the order is unchanged).
        if let Some(a) = queue.ahead(PREFETCH_AHEAD) {
            for r in [a - pw, a, a + pw] {
                prefetch(&cells, r);
            }
        }
        let l = cells[i];
        for o in offsets {
            let j = i.wrapping_add_signed(o);
            let c = cells[j];
            if c & OPEN != 0 {
                cells[j] = l;
                queue.push(level(c).max(lvl), j);
            }
        }
    }
    // Unpadded; pixels cut off from every marker stay background.
    let mut out = Vec::with_capacity(w * h);
    for y in 0..h {
        out.extend(cells[padded(y, 0)..padded(y, 0) + w].iter().map(|&c| if c & OPEN != 0 { 0 } else { c }));
    }
    Grid::from_vec(w, h, out)
}

/// The flood queue's levels: values on a fixed lattice (`LEVELS_PER_PX` per `unit`, from 0),
/// highest first, so two windows that share pixels put them in the same order.
struct Levels {
    unit: f32,
    finite_max: f32,
    top: usize,
    /// Number of levels.
    count: usize,
}

impl Levels {
    fn of(dist: &Grid<f32>, unit: f64) -> Levels {
        let finite_max = dist.data.iter().filter(|v| **v < f32::MAX).fold(0.0f32, |a, &b| a.max(b));
        let mut q = Levels { unit: unit as f32, finite_max, top: 0, count: 0 };
        q.top = q.step(finite_max);
        q.count = (q.top + 1).min(MAX_LEVELS);
        q
    }

    fn step(&self, v: f32) -> usize {
        ((v.min(self.finite_max) / self.unit).max(0.0) * LEVELS_PER_PX) as usize
    }

    /// The queue level of the value `v` (0 = the highest).
    fn level(&self, v: f32) -> usize {
        (self.top - self.step(v)).min(self.count - 1)
    }
}

/// How many pops ahead the flood prefetches.
const PREFETCH_AHEAD: usize = 6;

/// Asks the CPU to load the cache line of `v[i]` (a hint: no effect on any value).
#[inline(always)]
fn prefetch<T>(v: &[T], i: usize) {
    #[cfg(target_arch = "x86_64")]
    if i < v.len() {
        // SAFETY: `i` is in bounds; a prefetch reads nothing into the program.
        unsafe { std::arch::x86_64::_mm_prefetch::<{ std::arch::x86_64::_MM_HINT_T0 }>(v.as_ptr().add(i).cast()) }
    }
    #[cfg(not(target_arch = "x86_64"))]
    let _ = (v, i);
}

/// A monotone priority queue over integer levels, FIFO within a level.
struct BucketQueue {
    buckets: Vec<VecDeque<u32>>,
    current: usize,
}

impl BucketQueue {
    fn new(levels: usize) -> Self {
        BucketQueue { buckets: vec![VecDeque::new(); levels], current: 0 }
    }
    fn push(&mut self, level: usize, i: usize) {
        self.buckets[level.max(self.current)].push_back(i as u32);
    }
    /// The pixel `n` pops ahead in the current level, if it is already queued there.
    fn ahead(&self, n: usize) -> Option<usize> {
        self.buckets.get(self.current)?.get(n).map(|&i| i as usize)
    }
    fn pop(&mut self) -> Option<(usize, usize)> {
        while self.current < self.buckets.len() {
            if let Some(i) = self.buckets[self.current].pop_front() {
                return Some((self.current, i as usize));
            }
            self.current += 1;
        }
        None
    }
}

/// A kept marker: position and suppression radius, pixels.
type Disc = (f64, f64, f64);

/// Kept markers with their suppression radii, hashed into square cells.
struct SpatialHash {
    cell: f64,
    map: std::collections::HashMap<(i64, i64), Vec<Disc>>,
}

impl SpatialHash {
    fn new(cell: f64) -> Self {
        SpatialHash { cell, map: Default::default() }
    }
    fn key(&self, x: f64, y: f64) -> (i64, i64) {
        ((x / self.cell).floor() as i64, (y / self.cell).floor() as i64)
    }
    fn insert(&mut self, x: f64, y: f64, r: f64) {
        let k = self.key(x, y);
        self.map.entry(k).or_default().push((x, y, r));
    }
    /// True when `(x, y)` lies within the suppression radius of a kept marker (radii are at
    /// most `max_r`).
    fn suppressed(&self, x: f64, y: f64, _min_r: f64, max_r: f64) -> bool {
        let (kx, ky) = self.key(x, y);
        let n = (max_r / self.cell).ceil() as i64;
        (kx - n..=kx + n).any(|cx| {
            (ky - n..=ky + n).any(|cy| {
                self.map.get(&(cx, cy)).is_some_and(|v| v.iter().any(|&(px, py, r)| (px - x).hypot(py - y) < r))
            })
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::overhead::distance::distance_transform;
    use proptest::prelude::*;

    /// Two overlapping discs: the classic watershed split.
    fn two_discs() -> Grid<bool> {
        let (w, h) = (40, 20);
        let data = (0..w * h)
            .map(|i| {
                let (x, y) = ((i % w) as f64, (i / w) as f64);
                (x - 12.0).hypot(y - 10.0) < 8.0 || (x - 27.0).hypot(y - 10.0) < 8.0
            })
            .collect();
        Grid::from_vec(w, h, data)
    }

    #[test]
    fn splits_touching_discs_at_the_neck() {
        let m = two_discs();
        let d = distance_transform(&m, 1.0);
        let mk = markers(
            &d,
            &d,
            &m,
            &WatershedParams {
                min_separation_m: 5.0,
                min_peak_m: 1.0,
                disc_factor: 0.0,
                min_dynamic_m: 0.5,
                ..Default::default()
            },
            1.0,
        );
        assert_eq!(mk.len(), 2, "{mk:?}");
        let l = watershed(&d, &m, &mk, 1.0);
        let (a, b) = (*l.get(12, 10), *l.get(27, 10));
        assert!(a != b && a != 0 && b != 0);
        for y in 0..20 {
            for x in 0..40 {
                if *m.get(x, y) {
                    let want = if x < 19 {
                        a
                    } else if x > 20 {
                        b
                    } else {
                        continue;
                    };
                    assert_eq!(*l.get(x, y), want, "pixel {x},{y}");
                }
            }
        }
    }

    #[test]
    fn radix_sort_matches_a_comparison_sort() {
        let vals = [3.5f32, -1.0, 0.0, 3.5, 1e6, 0.25, -7.0, 0.25];
        let mut idx: Vec<usize> = (0..vals.len()).collect();
        radix_sort_desc(&mut idx, |i| order_key(vals[i]));
        let mut want: Vec<usize> = (0..vals.len()).collect();
        want.sort_by(|&a, &b| vals[b].total_cmp(&vals[a]).then(a.cmp(&b)));
        assert_eq!(idx, want);
    }

    #[test]
    fn dynamics_of_a_profile() {
        // Peaks 5 (index 1) and 4 (index 5) separated by a saddle at 1.
        let v = [0.0, 5.0, 3.0, 1.0, 2.0, 4.0, 0.5];
        let d = Grid::from_vec(7, 1, v.to_vec());
        let m = Grid::from_vec(7, 1, vec![true; 7]);
        let dy = dynamics(&d, &m);
        assert_eq!(dy[1], f32::INFINITY);
        assert_eq!(dy[5], 3.0);
        assert!(dy.iter().enumerate().all(|(i, &x)| i == 1 || i == 5 || x == 0.0), "{dy:?}");
    }

    /// Slow check of the watershed invariants on any mask: every foreground pixel is labelled,
    /// each region is 8-connected and holds its marker, background stays 0.
    fn check_invariants(m: &Grid<bool>, l: &Grid<u32>, mk: &[(usize, usize)]) -> Result<(), TestCaseError> {
        for i in 0..m.len() {
            prop_assert_eq!(m.data[i], l.data[i] != 0, "pixel {}", i);
        }
        for (k, &(x, y)) in mk.iter().enumerate() {
            let id = k as u32 + 1;
            prop_assert_eq!(*l.get(x, y), id);
            let region = l.map(|&v| v == id);
            let (_, sizes) = components(&region);
            prop_assert_eq!(sizes.len(), 2, "region {} is not connected", id);
        }
        Ok(())
    }

    /// The flood as first written: mask, labels and levels read per neighbour.
    fn reference_flood(dist: &Grid<f32>, mask: &Grid<bool>, markers: &[(usize, usize)], unit: f64) -> Grid<u32> {
        let (w, h) = (dist.width, dist.height);
        let q = Levels::of(dist, unit);
        let (levels, level_of) = (q.count, |i: usize| q.level(dist.data[i]));
        let mut labels = Grid::filled(w, h, 0u32);
        let mut queue = BucketQueue::new(levels);
        for (k, &(x, y)) in markers.iter().enumerate() {
            let i = y * w + x;
            if labels.data[i] == 0 && mask.data[i] {
                labels.data[i] = k as u32 + 1;
                queue.push(level_of(i), i);
            }
        }
        while let Some((lvl, i)) = queue.pop() {
            for j in neighbours8(i, w, h) {
                if mask.data[j] && labels.data[j] == 0 {
                    labels.data[j] = labels.data[i];
                    queue.push(level_of(j).max(lvl), j);
                }
            }
        }
        labels
    }

    proptest! {
        /// Random reliefs with ties, markers anywhere (also off the mask, repeated).
        #[test]
        fn flood_equals_the_reference(
            w in 1usize..24,
            h in 1usize..24,
            vals in proptest::collection::vec(0u8..12, 576),
            bits in proptest::collection::vec(prop::bool::weighted(0.75), 576),
            picks in proptest::collection::vec(0usize..576, 0..12),
        ) {
            let n = w * h;
            let d = Grid::from_vec(w, h, vals[..n].iter().map(|&v| v as f32 * 0.05).collect());
            let m = Grid::from_vec(w, h, bits[..n].to_vec());
            let mk: Vec<(usize, usize)> = picks.iter().map(|&p| (p % n % w, p % n / w)).collect();
            prop_assert_eq!(watershed(&d, &m, &mk, 0.1).data, reference_flood(&d, &m, &mk, 0.1).data);
        }

        #[test]
        fn invariants_hold(w in 2usize..24, h in 2usize..24, bits in proptest::collection::vec(prop::bool::weighted(0.7), 576), sep in 0.5f64..6.0) {
            let m = Grid::from_vec(w, h, bits[..w * h].to_vec());
            let d = distance_transform(&m, 0.5);
            let mk = markers(&d, &d, &m, &WatershedParams { min_separation_m: sep, min_peak_m: 0.0, disc_factor: 1.0, min_dynamic_m: 0.0, ..Default::default() }, 0.5);
            let l = watershed(&d, &m, &mk, 0.5);
            check_invariants(&m, &l, &mk)?;
        }
    }
}
