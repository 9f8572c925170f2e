//! 2D point-to-point ICP (Besl & McKay 1992) against the map k-d tree.
//!
//! 1. Move the stems with the current pose; pair each with its nearest map tree.
//! 2. Trimmed variant: keep only the `trim_fraction` closest pairs (and those within
//!    `max_pair_distance_m` when that is > 0).
//! 3. Fit the rigid transform of the kept pairs in closed form ([`super::geom::rigid_fit`]);
//!    with every stem paired, against the stems centred once per run
//!    ([`super::geom::rigid_fit_centred`], bit-identical).
//! 4. Stop when the pairing repeats (the fit would be identical: an exact fixed point), when
//!    the pose moves less than the tolerances, or after `max_iterations`.
//!
//! The next pose depends only on the pairing, so [`IcpCache`] remembers where each pairing
//! leads; the many grid starts of the thesis search that fall into the same basin then
//! stop after one or two nearest-neighbour passes, with results identical to a full run.

use std::collections::HashMap;
use std::hash::{BuildHasherDefault, Hasher};

use serde::{Deserialize, Serialize};

use super::geom::{rigid_fit_centred, rigid_fit_sc, CentredSrc, Pose2};
use super::kd::TreeIndex;

/// Marks a stem left out of the fit by trimming.
pub(crate) const UNPAIRED: u32 = u32::MAX;

/// ICP parameters.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct IcpParams {
    /// Maximum ICP iterations per start (default 50).
    pub max_iterations: usize,
    /// Convergence: translation change below this, metres (default 1e-6).
    pub tolerance_m: f64,
    /// Convergence: heading change below this, degrees (default 1e-6).
    pub tolerance_deg: f64,
    /// Fraction of the closest pairs used in each fit, 0..1 (default 1.0 = plain ICP).
    pub trim_fraction: f64,
    /// Pairs farther than this are ignored; 0 = no limit (default 0).
    pub max_pair_distance_m: f64,
}

impl Default for IcpParams {
    fn default() -> Self {
        IcpParams {
            max_iterations: 50,
            tolerance_m: 1e-6,
            tolerance_deg: 1e-6,
            trim_fraction: 1.0,
            max_pair_distance_m: 0.0,
        }
    }
}

/// The converged state of one ICP run.
#[derive(Debug, Clone, PartialEq)]
pub struct IcpResult {
    /// Final pose.
    pub pose: Pose2,
    /// Nearest tree of each stem at the final pose.
    pub nearest: Vec<u32>,
    /// Distance of each stem to its nearest tree at the final pose, metres.
    pub dist: Vec<f64>,
    /// Mean of `dist` (the thesis's error E), metres.
    pub mean_error: f64,
    /// ICP iterations done (0 when answered from the cache).
    pub iterations: usize,
}

/// Multiplier of [`pairing_hash`] (the 64-bit golden ratio).
const HASH_MUL: u64 = 0x9e37_79b9_7f4a_7c15;

/// A hash of a pairing: the sum of a multiply-xor mix of every (position, tree) word, so
/// the words are mixed independently of each other (no serial chain of multiplies).
fn pairing_hash(key: &[u32]) -> u64 {
    let mut h = (key.len() as u64).wrapping_mul(HASH_MUL);
    for (i, &k) in key.iter().enumerate() {
        let w = (k as u64 | (i as u64) << 32).wrapping_mul(HASH_MUL);
        h = h.wrapping_add(w ^ (w >> 31));
    }
    h = (h ^ (h >> 29)).wrapping_mul(HASH_MUL);
    h ^ (h >> 32)
}

/// A hasher for keys that are already hashes (`pairing_hash`): passes them through.
#[derive(Default)]
pub struct KeyHasher(u64);

impl Hasher for KeyHasher {
    fn finish(&self) -> u64 {
        self.0
    }
    fn write(&mut self, bytes: &[u8]) {
        for &b in bytes {
            self.0 = (self.0.rotate_left(8) ^ b as u64).wrapping_mul(HASH_MUL);
        }
    }
    fn write_u64(&mut self, v: u64) {
        self.0 = v;
    }
}

/// Where each pairing leads (pairing -> final result), plus the scratch buffers of a run.
///
/// The pairings are stored one after the other in `keys` (no allocation per entry); `map`
/// takes a pairing's hash to its first entry, and entries of equal hash are chained, so a
/// look-up compares the pairings themselves and is exact.
#[derive(Debug, Default)]
pub struct IcpCache {
    map: HashMap<u64, u32, BuildHasherDefault<KeyHasher>>,
    /// The stored pairings, `width` entries each.
    keys: Vec<u32>,
    /// Per stored pairing: (its result, the next entry of the same hash or `u32::MAX`).
    entries: Vec<(u32, u32)>,
    width: usize,
    /// The results of the runs, indexed as [`icp_run`] returns them.
    results: Vec<RunEnd>,
    /// The nearest trees and distances of every result, one after the other.
    nearest: Vec<u32>,
    dist: Vec<f64>,
    /// Number of runs answered from the cache.
    pub hits: usize,
    scratch: Scratch,
}

/// A stored result: an [`IcpResult`] whose `nearest` and `dist` are `len` entries at `at`
/// in [`IcpCache`]'s flat buffers (no allocation per result).
#[derive(Debug, Clone, Copy)]
struct RunEnd {
    pose: Pose2,
    mean_error: f64,
    iterations: usize,
    at: usize,
    len: usize,
}

impl IcpCache {
    /// Forgets every pairing and result, keeping the buffers.
    pub fn clear(&mut self) {
        self.map.clear();
        self.keys.clear();
        self.entries.clear();
        self.width = 0;
        self.results.clear();
        self.nearest.clear();
        self.dist.clear();
        self.hits = 0;
    }

    /// Bytes held by the buffers (their capacity).
    pub fn capacity_bytes(&self) -> usize {
        use std::mem::size_of;
        self.map.capacity() * (size_of::<(u64, u32)>() + 1)
            + self.keys.capacity() * size_of::<u32>()
            + self.entries.capacity() * size_of::<(u32, u32)>()
            + self.results.capacity() * size_of::<RunEnd>()
            + self.nearest.capacity() * size_of::<u32>()
            + self.dist.capacity() * size_of::<f64>()
            + self.scratch.seen.capacity() * size_of::<u32>()
    }

    /// Stores the final state of a run (`dist2` squared distances); its index.
    fn push_result(&mut self, pose: Pose2, nearest: &[u32], dist2: &[f64], iterations: usize) -> usize {
        let at = self.dist.len();
        self.nearest.extend_from_slice(nearest);
        self.dist.extend(dist2.iter().map(|d| d.sqrt()));
        let dist = &self.dist[at..];
        let mean_error = if dist.is_empty() { 0.0 } else { dist.iter().sum::<f64>() / dist.len() as f64 };
        self.results.push(RunEnd { pose, mean_error, iterations, at, len: dist.len() });
        self.results.len() - 1
    }

    /// The final pose and E of result `i` (as [`icp_run`] returns it).
    pub(crate) fn end(&self, i: usize) -> (Pose2, f64) {
        (self.results[i].pose, self.results[i].mean_error)
    }

    /// Result `i` in full.
    pub(crate) fn result(&self, i: usize) -> IcpResult {
        let r = &self.results[i];
        IcpResult {
            pose: r.pose,
            nearest: self.nearest[r.at..r.at + r.len].to_vec(),
            dist: self.dist[r.at..r.at + r.len].to_vec(),
            mean_error: r.mean_error,
            iterations: r.iterations,
        }
    }

    /// The result the pairing `key` leads to, if stored.
    fn get(&self, key: &[u32]) -> Option<u32> {
        if key.len() != self.width {
            return None;
        }
        let mut e = *self.map.get(&pairing_hash(key))?;
        while e != u32::MAX {
            let (result, next) = self.entries[e as usize];
            if self.keys[e as usize * self.width..(e as usize + 1) * self.width] == *key {
                return Some(result);
            }
            e = next;
        }
        None
    }

    /// Stores `key -> result`. A pairing is stored twice only when one run visits it twice
    /// (a cycle), with the same result both times, since every run looks its pairings up first.
    fn insert(&mut self, key: &[u32], result: u32) {
        if self.entries.is_empty() {
            self.width = key.len();
        }
        if key.len() != self.width {
            return;
        }
        let e = self.entries.len() as u32;
        let head = self.map.entry(pairing_hash(key)).or_insert(u32::MAX);
        self.entries.push((result, *head));
        *head = e;
        self.keys.extend_from_slice(key);
    }
}

/// Buffers reused between ICP runs (no allocation per iteration).
#[derive(Debug, Default)]
struct Scratch {
    nn: Vec<u32>,
    /// Squared distances of the current pairing.
    dist: Vec<f64>,
    /// Their square roots (trimmed runs only).
    root: Vec<f64>,
    key: Vec<u32>,
    order: Vec<usize>,
    fit: FitBuffers,
    /// The pairings of the current run, `stems.len()` entries each.
    seen: Vec<u32>,
}

/// Nearest trees and *squared* distances of the stems moved by `pose`, into `nn` and `d2`;
/// `sc` is `pose.theta.sin_cos()`.
fn pair_into(
    index: &TreeIndex,
    stems: &[[f64; 2]],
    pose: &Pose2,
    sc: (f64, f64),
    nn: &mut Vec<u32>,
    d2: &mut Vec<f64>,
) {
    nn.resize(stems.len(), 0);
    d2.resize(stems.len(), 0.0);
    let cells = index.prepare_nearest().map(|g| g.view());
    // Pose2::apply with the sine and cosine computed once.
    let (s, c) = sc;
    for ((p, i), dd) in stems.iter().zip(nn.iter_mut()).zip(d2.iter_mut()) {
        let w = [c * p[0] - s * p[1] + pose.e, s * p[0] + c * p[1] + pose.n];
        let hit = cells.and_then(|g| g.nearest_sq(w)).or_else(|| index.nearest_kd(w));
        (*i, *dd) = hit.map_or((UNPAIRED, f64::INFINITY), |(i, dd)| (i as u32, dd));
    }
}

/// Is the pairing used by the fit the nearest-neighbour pairing itself (no trimming)?
fn untrimmed(p: &IcpParams) -> bool {
    p.max_pair_distance_m <= 0.0 && p.trim_fraction >= 1.0
}

/// The pairing used by the fit into `key`: trimmed pairs are [`UNPAIRED`].
fn select_into(nn: &[u32], d: &[f64], p: &IcpParams, key: &mut Vec<u32>, order: &mut Vec<usize>) {
    key.clear();
    key.extend_from_slice(nn);
    if p.max_pair_distance_m > 0.0 {
        for (k, dist) in key.iter_mut().zip(d) {
            if *dist > p.max_pair_distance_m {
                *k = UNPAIRED;
            }
        }
    }
    if p.trim_fraction < 1.0 {
        let keep = ((nn.len() as f64 * p.trim_fraction.max(0.0)).ceil() as usize).max(2);
        order.clear();
        order.extend(0..nn.len());
        order.sort_by(|&a, &b| d[a].total_cmp(&d[b]));
        for &o in order.iter().skip(keep) {
            key[o] = UNPAIRED;
        }
    }
}

/// The buffers of a rigid fit.
#[derive(Debug, Default)]
struct FitBuffers {
    src: Vec<[f64; 2]>,
    dst: Vec<[f64; 2]>,
    /// The stems, centred once per run, for fits with every stem paired.
    centred: CentredSrc,
}

/// Rigid fit of the paired stems and the sine and cosine of its heading; with every stem
/// paired, against `b.centred` when it holds the stems.
fn fit_into(index: &TreeIndex, stems: &[[f64; 2]], key: &[u32], b: &mut FitBuffers) -> Option<(Pose2, (f64, f64))> {
    b.dst.clear();
    if b.centred.len() == key.len() && !key.contains(&UNPAIRED) {
        b.dst.extend(key.iter().map(|&k| index.point(k as usize)));
        return rigid_fit_centred(&b.centred, &b.dst);
    }
    b.src.clear();
    for (s, &k) in stems.iter().zip(key) {
        if k != UNPAIRED {
            b.src.push(*s);
            b.dst.push(index.point(k as usize));
        }
    }
    rigid_fit_sc(&b.src, &b.dst)
}

/// Did the pose move less than the tolerances from `pose` to `next`?
fn converged(next: &Pose2, pose: &Pose2, p: &IcpParams) -> bool {
    // hypot >= max(|de|, |dn|): a component at twice the tolerance decides without it.
    let far = (next.e - pose.e).abs() >= 2.0 * p.tolerance_m || (next.n - pose.n).abs() >= 2.0 * p.tolerance_m;
    !far && next.distance(pose) < p.tolerance_m && next.heading_diff(pose).to_degrees() < p.tolerance_deg
}

/// Nearest trees and distances of the stems moved by `pose` (the steps of [`icp`], allocating).
pub(crate) fn pair(index: &TreeIndex, stems: &[[f64; 2]], pose: &Pose2) -> (Vec<u32>, Vec<f64>) {
    let (mut nn, mut d2) = (Vec::new(), Vec::new());
    pair_into(index, stems, pose, pose.theta.sin_cos(), &mut nn, &mut d2);
    (nn, d2.iter().map(|d| d.sqrt()).collect())
}

/// The pairing used by the fit: trimmed pairs are [`UNPAIRED`].
pub(crate) fn select(nn: &[u32], d: &[f64], p: &IcpParams) -> Vec<u32> {
    let (mut key, mut order) = (Vec::new(), Vec::new());
    select_into(nn, d, p, &mut key, &mut order);
    key
}

/// Rigid fit of the paired stems.
pub(crate) fn fit(index: &TreeIndex, stems: &[[f64; 2]], key: &[u32]) -> Option<Pose2> {
    fit_into(index, stems, key, &mut FitBuffers::default()).map(|f| f.0)
}

/// Runs ICP from `start`; see the module docs.
pub fn icp(index: &TreeIndex, stems: &[[f64; 2]], start: Pose2, p: &IcpParams) -> IcpResult {
    icp_cached(index, stems, start, p, None)
}

/// [`icp`] with an optional cache shared between runs on the same stems.
pub fn icp_cached(
    index: &TreeIndex,
    stems: &[[f64; 2]],
    start: Pose2,
    p: &IcpParams,
    cache: Option<&mut IcpCache>,
) -> IcpResult {
    match cache {
        Some(c) => {
            let i = icp_run(index, stems, start, p, c, true);
            c.result(i)
        }
        None => icp_reusing(index, stems, start, p, &mut IcpCache::default()),
    }
}

/// [`icp`] through the buffers of `c`, which it clears first (no pairing is remembered, so
/// `c` may have served other stems).
pub fn icp_reusing(index: &TreeIndex, stems: &[[f64; 2]], start: Pose2, p: &IcpParams, c: &mut IcpCache) -> IcpResult {
    c.clear();
    let i = icp_run(index, stems, start, p, c, false);
    c.result(i)
}

/// One ICP run; the index of its result in `c` ([`IcpCache::end`]). With `remember`, the run's pairings
/// are entered into the cache (and looked up in it).
pub(crate) fn icp_run(
    index: &TreeIndex,
    stems: &[[f64; 2]],
    start: Pose2,
    p: &IcpParams,
    c: &mut IcpCache,
    remember: bool,
) -> usize {
    let n = stems.len();
    let plain = untrimmed(p);
    let mut pose = start;
    let mut sc = std::mem::take(&mut c.scratch);
    sc.seen.clear();
    let mut n_seen = 0usize;
    if plain {
        sc.fit.centred.set(stems);
    }
    pair_into(index, stems, &pose, pose.theta.sin_cos(), &mut sc.nn, &mut sc.dist);
    let mut it = 0;
    let found: Option<usize> = loop {
        if !plain {
            sc.root.clear();
            sc.root.extend(sc.dist.iter().map(|d2| d2.sqrt()));
            select_into(&sc.nn, &sc.root, p, &mut sc.key, &mut sc.order);
        }
        let key: &[u32] = if plain { &sc.nn } else { &sc.key };
        if remember {
            if let Some(hit) = c.get(key) {
                c.hits += 1;
                break Some(hit as usize);
            }
        }
        let repeat = n_seen > 0 && sc.seen[(n_seen - 1) * n..] == *key;
        if repeat || it >= p.max_iterations {
            break None;
        }
        let Some((next, rot)) = fit_into(index, stems, key, &mut sc.fit) else {
            break None;
        };
        sc.seen.extend_from_slice(key);
        n_seen += 1;
        it += 1;
        let small = converged(&next, &pose, p);
        pose = next;
        pair_into(index, stems, &pose, rot, &mut sc.nn, &mut sc.dist);
        if small {
            break None;
        }
    };
    let result = found.unwrap_or_else(|| c.push_result(pose, &sc.nn, &sc.dist, it));
    if remember {
        for k in sc.seen.chunks_exact(n.max(1)).take(n_seen) {
            c.insert(k, result as u32);
        }
    }
    c.scratch = sc;
    result
}

#[cfg(test)]
mod tests {
    use super::*;

    fn world() -> Vec<[f64; 2]> {
        // An irregular 7x7 lattice with jitter, so no symmetry fools ICP.
        let mut v = Vec::new();
        for i in 0..7 {
            for j in 0..7 {
                let jit = ((i * 13 + j * 7) % 11) as f64 * 0.31;
                v.push([i as f64 * 6.0 + jit, j as f64 * 6.0 + jit * 0.7 - (i % 3) as f64]);
            }
        }
        v
    }

    #[test]
    fn exact_transform_is_recovered_to_1e9() {
        let trees = world();
        let idx = TreeIndex::new(trees.clone());
        let truth = Pose2::new(18.3, 17.9, 0.4);
        let stems: Vec<_> =
            trees.iter().filter(|t| (t[0] - 18.0).hypot(t[1] - 18.0) < 13.0).map(|t| truth.inverse_apply(*t)).collect();
        let start = Pose2::new(19.0, 17.0, 0.45);
        let r = icp(&idx, &stems, start, &IcpParams::default());
        assert!(r.pose.distance(&truth) < 1e-9, "{:?}", r.pose);
        assert!(r.pose.heading_diff(&truth) < 1e-9 && r.mean_error < 1e-9);
    }

    /// The map, its index, the true pose and 20 stems seen from it, for the cache tests.
    fn cache_scene() -> (Vec<[f64; 2]>, TreeIndex, Pose2, Vec<[f64; 2]>) {
        let trees = world();
        let idx = TreeIndex::new(trees.clone());
        let truth = Pose2::new(18.3, 17.9, -0.2);
        let stems: Vec<_> = trees[10..30].iter().map(|t| truth.inverse_apply(*t)).collect();
        (trees, idx, truth, stems)
    }

    #[test]
    fn cache_gives_identical_results() {
        let (_, idx, _, stems) = cache_scene();
        let mut cache = IcpCache::default();
        for k in 0..20 {
            let s = Pose2::new(15.0 + k as f64 * 0.3, 20.0 - k as f64 * 0.2, -0.1 - 0.01 * k as f64);
            let a = icp(&idx, &stems, s, &IcpParams::default());
            let b = icp_cached(&idx, &stems, s, &IcpParams::default(), Some(&mut cache));
            assert_eq!(a.pose, b.pose);
            assert_eq!(a.nearest, b.nearest);
        }
        assert!(cache.hits > 0);
    }

    #[test]
    fn trimmed_icp_ignores_outliers() {
        let trees = world();
        let idx = TreeIndex::new(trees.clone());
        let truth = Pose2::new(18.0, 18.0, 0.1);
        let mut stems: Vec<_> = trees[14..35].iter().map(|t| truth.inverse_apply(*t)).collect();
        stems.push([40.0, 40.0]);
        stems.push([-30.0, 25.0]);
        let p = IcpParams { trim_fraction: 0.85, ..IcpParams::default() };
        let r = icp(&idx, &stems, Pose2::new(18.5, 17.6, 0.12), &p);
        assert!(r.pose.distance(&truth) < 1e-9, "{:?}", r.pose);
    }

    #[test]
    fn empty_map_or_no_stems_do_not_panic() {
        let idx = TreeIndex::new(Vec::new());
        let r = icp(&idx, &[[1.0, 2.0]], Pose2::new(0.0, 0.0, 0.0), &IcpParams::default());
        assert!(r.mean_error.is_infinite());
        let idx = TreeIndex::new(world());
        let r = icp(&idx, &[], Pose2::new(0.0, 0.0, 0.0), &IcpParams::default());
        assert_eq!(r.mean_error, 0.0);
    }

    #[test]
    fn converged_is_the_plain_tolerance_test() {
        let p = IcpParams::default();
        let plain =
            |a: &Pose2, b: &Pose2| a.distance(b) < p.tolerance_m && a.heading_diff(b).to_degrees() < p.tolerance_deg;
        let base = Pose2::new(404_232.0, 3_285_126.0, 0.4);
        let t = p.tolerance_m;
        for de in [0.0, 0.3 * t, 0.7 * t, t, 1.0000001 * t, 2.0 * t, 5.0 * t, 1.0, f64::NAN] {
            for dn in [0.0, -0.7 * t, t, -2.0 * t, 3.0] {
                for dh in [0.0, 1e-9, 1e-8, 1.0] {
                    let next = Pose2::new(base.e + de, base.n + dn, base.theta + dh);
                    assert_eq!(converged(&next, &base, &p), plain(&next, &base), "{de} {dn} {dh}");
                }
            }
        }
    }

    #[test]
    fn a_cleared_or_reused_cache_gives_identical_results() {
        let (trees, idx, truth, stems) = cache_scene();
        let other: Vec<_> = trees[3..12].iter().map(|t| truth.inverse_apply(*t)).collect();
        let p = IcpParams::default();
        let trimmed = IcpParams { trim_fraction: 0.8, ..IcpParams::default() };
        let mut shared = IcpCache::default();
        for k in 0..12 {
            let s = Pose2::new(15.0 + k as f64 * 0.5, 20.0 - k as f64 * 0.3, -0.1 - 0.02 * k as f64);
            for q in [&p, &trimmed] {
                // `icp_reusing` after other stems (other widths) through the same buffers.
                let _ = icp_reusing(&idx, &other, s, q, &mut shared);
                assert_eq!(icp_reusing(&idx, &stems, s, q, &mut shared), icp(&idx, &stems, s, q));
            }
        }
        let mut c = IcpCache::default();
        let first: Vec<IcpResult> = (0..12)
            .map(|k| icp_cached(&idx, &stems, Pose2::new(15.0 + k as f64, 18.0, -0.1), &p, Some(&mut c)))
            .collect();
        assert!(c.hits > 0 && c.capacity_bytes() > 0);
        c.clear();
        assert_eq!(c.hits, 0);
        for (k, want) in first.iter().enumerate() {
            let got = icp_cached(&idx, &stems, Pose2::new(15.0 + k as f64, 18.0, -0.1), &p, Some(&mut c));
            assert_eq!(
                (got.pose, &got.nearest, &got.dist, got.mean_error),
                (want.pose, &want.nearest, &want.dist, want.mean_error)
            );
        }
    }
}
