//! The global pattern index: every quad of the map, searchable by its side lengths, and its
//! file format.
//!
//! 1. Build: the quad side `side_m` is `max_side_m`, shrunk until the map's mean number of
//!    quads per tree, estimated on up to [`SIDE_SAMPLES`] trees, is at most
//!    `max_quads_per_tree`: quads grow with the sixth power of the side, so a dense map (1.3 m
//!    between neighbours) would otherwise hold thousands per tree. Then neighbours within
//!    `side_m` from the map k-d tree, all quads ([`super::pattern::quads`]), their keys; if
//!    the estimate fell short and the map holds more quads than the budget, the side shrinks
//!    by another step and the quads are built again.
//! 2. Order quads as an implicit k-d tree over the 6 key bytes (median split, dimension =
//!    depth mod 6), so a box query needs no extra memory: 22 bytes per quad in RAM and on
//!    disk (6 key bytes + 4 tree ids).
//! 3. Save/load: little-endian binary, see [`MAGIC`] and [`VERSION`]; a checksum guards the
//!    payload, and every count and tree id is checked on load.

use std::path::Path;

use serde::{Deserialize, Serialize};

use super::pattern::{key_of, quads, sides, Key, KEY_LEN};
use crate::error::{Error, Result};
use crate::matching::kd::TreeIndex;

/// First bytes of an index file.
pub const MAGIC: &[u8; 8] = b"CNPSIDX\n";
/// File format version (3 adds the stem radii; version 2 files, without them, still load).
pub const VERSION: u32 = 3;
/// Trees sampled to estimate the quads per tree of a side.
pub const SIDE_SAMPLES: usize = 400;
/// Each shrinking step multiplies the side by this.
const SIDE_STEP: f64 = 0.92;
/// Leaves of the implicit k-d tree hold at most this many quads.
const LEAF: usize = 8;
/// Bytes of the fixed header: magic, version, epsg, 4 f64, 2 u64.
const HEADER_BYTES: usize = 8 + 4 + 4 + 4 * 8 + 2 * 8;
/// Bytes per tree (two f64 and an f32 radius) and per quad in the file.
const TREE_BYTES: usize = 20;
/// Bytes per tree in a version 2 file (no radius).
const TREE_BYTES_V2: usize = 16;
const QUAD_BYTES: usize = KEY_LEN + 16;
/// FNV-1a 64 parameters.
const FNV_OFFSET: u64 = 0xcbf2_9ce4_8422_2325;
const FNV_PRIME: u64 = 0x0000_0100_0000_01b3;

/// How the index is built (stored in the file).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct IndexParams {
    /// Longest side of an indexed quad, metres (default 9).
    pub max_side_m: f64,
    /// Key quantum, metres (default 0.05; sides up to 255 quanta).
    pub quantum_m: f64,
    /// The side is shrunk until the map holds at most this many quads per tree on average
    /// (default 8: 176 B of quads per tree; the uniform 350 trees/ha world keeps 9 m).
    pub max_quads_per_tree: f64,
}

impl Default for IndexParams {
    fn default() -> Self {
        IndexParams { max_side_m: 9.0, quantum_m: 0.05, max_quads_per_tree: 8.0 }
    }
}

/// Mean quads per tree of side `l`, estimated on an even sample of the trees.
fn quads_per_tree(trees: &[[f64; 2]], kd: &TreeIndex, l: f64) -> f64 {
    let step = trees.len().div_ceil(SIDE_SAMPLES).max(1);
    let (mut sum, mut n) = (0usize, 0usize);
    for i in (0..trees.len()).step_by(step) {
        let nb: Vec<[f64; 2]> = kd.within(trees[i], l).into_iter().filter(|x| x.0 != i).map(|x| trees[x.0]).collect();
        let near = |a: [f64; 2], b: [f64; 2]| (a[0] - b[0]).hypot(a[1] - b[1]) <= l;
        for a in 0..nb.len() {
            for b in a + 1..nb.len() {
                if !near(nb[a], nb[b]) {
                    continue;
                }
                sum += (b + 1..nb.len()).filter(|&c| near(nb[a], nb[c]) && near(nb[b], nb[c])).count();
            }
        }
        n += 1;
    }
    // Each quad holds 4 trees.
    sum as f64 / 4.0 / n.max(1) as f64
}

/// The quad side of the module docs, step 1.
pub fn choose_side(trees: &[[f64; 2]], kd: &TreeIndex, p: &IndexParams) -> f64 {
    let mut l = p.max_side_m;
    let floor = (8.0 * p.quantum_m).min(p.max_side_m);
    loop {
        let q = quads_per_tree(trees, kd, l);
        if l <= floor || q <= p.max_quads_per_tree {
            return l;
        }
        // Quads grow as the sixth power of the side: jump most of the way, then step.
        let jump = (p.max_quads_per_tree / q).powf(1.0 / 6.0).clamp(0.5, SIDE_STEP);
        l = (l * jump).max(floor);
    }
}

/// The global index over one map.
#[derive(Debug, Clone, PartialEq)]
pub struct GlobalIndex {
    /// Build parameters.
    pub params: IndexParams,
    /// The quad side used, metres (`max_side_m` or less, module docs step 1).
    pub side_m: f64,
    /// EPSG code of the map CRS (0 = unknown).
    pub epsg: u32,
    /// Tree positions `[easting, northing]` (the map, indexed like the constellation), in the
    /// map's ground frame: the grid itself unless the CRS's scale is not 1 (then shrunk by it
    /// about the trees' centroid, as the localizer holds them).
    pub trees: Vec<[f64; 2]>,
    /// Stem radius of each tree, metres (0 when unknown), parallel to `trees`.
    pub radii: Vec<f32>,
    /// Quad keys in implicit k-d order.
    pub keys: Vec<Key>,
    /// Quad vertex tree ids, parallel to `keys`.
    pub quads: Vec<[u32; 4]>,
}

fn kd_order(keys: &mut [Key], quads: &mut [[u32; 4]], depth: usize) {
    if keys.len() <= LEAF {
        return;
    }
    let dim = depth % KEY_LEN;
    let mut items: Vec<(Key, [u32; 4])> = keys.iter().copied().zip(quads.iter().copied()).collect();
    let mid = items.len() / 2;
    items.select_nth_unstable_by_key(mid, |x| x.0[dim]);
    for (k, (a, b)) in items.into_iter().enumerate() {
        keys[k] = a;
        quads[k] = b;
    }
    let (kl, kr) = keys.split_at_mut(mid);
    let (ql, qr) = quads.split_at_mut(mid);
    kd_order(kl, ql, depth + 1);
    kd_order(&mut kr[1..], &mut qr[1..], depth + 1);
}

/// Does key `k` lie in `[lo, hi]` (inclusive, per entry)?
pub fn in_box(k: &Key, lo: &Key, hi: &Key) -> bool {
    (0..KEY_LEN).all(|d| k[d] >= lo[d] && k[d] <= hi[d])
}

impl GlobalIndex {
    /// Builds the index over the finite trees of a map, in its ground frame; `None` when it
    /// has none.
    pub fn from_map(map: &crate::map::Constellation, params: &IndexParams) -> Option<GlobalIndex> {
        let finite: Vec<&crate::map::MapTree> =
            map.trees.iter().filter(|t| t.easting.is_finite() && t.northing.is_finite()).collect();
        let grid: Vec<[f64; 2]> = finite.iter().map(|t| [t.easting, t.northing]).collect();
        let epsg = map.crs.map(|c| c.epsg()).unwrap_or(0);
        let frame = crate::matching::grid_frame::GridFrame::of(epsg, &grid);
        let pts: Vec<[f64; 2]> = grid.into_iter().map(|p| frame.to_ground(p)).collect();
        let mut idx = (!pts.is_empty()).then(|| GlobalIndex::build(&pts, epsg, params))?;
        idx.radii = finite.iter().map(|t| t.stem_radius_m.unwrap_or(0.0) as f32).collect();
        Some(idx)
    }

    /// Builds the index over `trees` (see the module docs), without radii.
    pub fn build(trees: &[[f64; 2]], epsg: u32, params: &IndexParams) -> GlobalIndex {
        let kd = TreeIndex::new(trees.to_vec());
        let mut l = choose_side(trees, &kd, params);
        let budget = params.max_quads_per_tree * trees.len() as f64;
        let mut all = quads(trees, l, |i| kd.within(trees[i], l).into_iter().map(|x| x.0).filter(|&j| j > i).collect());
        while all.len() as f64 > budget && l > 8.0 * params.quantum_m {
            l *= SIDE_STEP;
            all = quads(trees, l, |i| kd.within(trees[i], l).into_iter().map(|x| x.0).filter(|&j| j > i).collect());
        }
        let mut keys = Vec::with_capacity(all.len());
        let mut qs = Vec::with_capacity(all.len());
        for q in all {
            let pts = q.map(|i| trees[i as usize]);
            if let Some(k) = key_of(&sides(pts), params.quantum_m) {
                keys.push(k);
                qs.push(q);
            }
        }
        kd_order(&mut keys, &mut qs, 0);
        let radii = vec![0.0; trees.len()];
        GlobalIndex { params: params.clone(), side_m: l, epsg, trees: trees.to_vec(), radii, keys, quads: qs }
    }

    /// Indices of the quads whose key lies in `[lo, hi]` (inclusive, per entry).
    pub fn query(&self, lo: &Key, hi: &Key, out: &mut Vec<usize>) {
        out.clear();
        self.query_range(0, self.keys.len(), 0, lo, hi, out);
    }

    fn query_range(&self, a: usize, b: usize, depth: usize, lo: &Key, hi: &Key, out: &mut Vec<usize>) {
        if b - a <= LEAF {
            out.extend((a..b).filter(|&i| in_box(&self.keys[i], lo, hi)));
            return;
        }
        let mid = a + (b - a) / 2;
        let dim = depth % KEY_LEN;
        let v = self.keys[mid][dim];
        if in_box(&self.keys[mid], lo, hi) {
            out.push(mid);
        }
        if lo[dim] <= v {
            self.query_range(a, mid, depth + 1, lo, hi, out);
        }
        if hi[dim] >= v {
            self.query_range(mid + 1, b, depth + 1, lo, hi, out);
        }
    }

    /// Size of the index in bytes (file size; the in-memory size is the same plus `Vec`s).
    pub fn bytes(&self) -> usize {
        HEADER_BYTES + self.trees.len() * TREE_BYTES + self.keys.len() * QUAD_BYTES + 8
    }

    /// Serialises the index (format in the module docs).
    pub fn to_bytes(&self) -> Vec<u8> {
        let mut v = Vec::with_capacity(self.bytes());
        v.extend_from_slice(MAGIC);
        v.extend_from_slice(&VERSION.to_le_bytes());
        v.extend_from_slice(&self.epsg.to_le_bytes());
        for x in [self.params.max_side_m, self.params.quantum_m, self.params.max_quads_per_tree, self.side_m] {
            v.extend_from_slice(&x.to_le_bytes());
        }
        v.extend_from_slice(&(self.trees.len() as u64).to_le_bytes());
        v.extend_from_slice(&(self.keys.len() as u64).to_le_bytes());
        for t in &self.trees {
            v.extend_from_slice(&t[0].to_le_bytes());
            v.extend_from_slice(&t[1].to_le_bytes());
        }
        for i in 0..self.trees.len() {
            v.extend_from_slice(&self.radii.get(i).copied().unwrap_or(0.0).to_le_bytes());
        }
        for (k, q) in self.keys.iter().zip(&self.quads) {
            v.extend_from_slice(k);
            for id in q {
                v.extend_from_slice(&id.to_le_bytes());
            }
        }
        let h = fnv1a(&v);
        v.extend_from_slice(&h.to_le_bytes());
        v
    }

    /// Writes the index to `path` atomically.
    pub fn save(&self, path: &Path) -> Result<()> {
        crate::io::maps::write_atomic(path, &self.to_bytes())
    }

    /// Reads an index written by [`GlobalIndex::save`]; any damage is an error naming `path`.
    pub fn load(path: &Path) -> Result<GlobalIndex> {
        let bytes = std::fs::read(path).map_err(|e| Error::io(path, e))?;
        Self::from_bytes(&bytes).map_err(|m| Error::format(path, format!("canopus index: {m}")))
    }

    /// Parses an index; the error says what is wrong.
    pub fn from_bytes(b: &[u8]) -> std::result::Result<GlobalIndex, String> {
        if b.len() < HEADER_BYTES + 8 || &b[..8] != MAGIC {
            return Err("not a canopus index file (bad magic header)".into());
        }
        let mut r = Reader { b, at: 8 };
        let version = r.u32();
        let tree_bytes = match version {
            VERSION => TREE_BYTES,
            2 => TREE_BYTES_V2,
            _ => return Err(format!("unsupported index version {version} (this build reads 2 and {VERSION})")),
        };
        let body = b.len() - 8;
        let stored = u64::from_le_bytes(b[body..].try_into().map_err(|_| "short file")?);
        if fnv1a(&b[..body]) != stored {
            return Err("checksum mismatch: the file is corrupt or truncated".into());
        }
        let epsg = r.u32();
        let (max_side_m, quantum_m, max_quads_per_tree, side_m) = (r.f64(), r.f64(), r.f64(), r.f64());
        let (nt, nq) = (r.u64() as usize, r.u64() as usize);
        let want = nt.checked_mul(tree_bytes).zip(nq.checked_mul(QUAD_BYTES));
        if want.map(|(a, c)| HEADER_BYTES + a + c) != Some(body) {
            return Err(format!("size mismatch: header says {nt} trees and {nq} quads"));
        }
        if !(max_side_m > 0.0 && quantum_m > 0.0 && max_quads_per_tree > 0.0 && side_m > 0.0 && side_m <= max_side_m) {
            return Err("bad build parameters in header".into());
        }
        let trees: Vec<[f64; 2]> = (0..nt).map(|_| [r.f64(), r.f64()]).collect();
        if trees.iter().flatten().any(|x| !x.is_finite()) {
            return Err("non-finite tree coordinate".into());
        }
        let radii: Vec<f32> = if version == 2 { vec![0.0; nt] } else { (0..nt).map(|_| r.f32()).collect() };
        if radii.iter().any(|x| !(x.is_finite() && *x >= 0.0)) {
            return Err("bad stem radius (not finite or negative)".into());
        }
        let mut keys = Vec::with_capacity(nq);
        let mut quads = Vec::with_capacity(nq);
        for _ in 0..nq {
            let k: Key = r.take(KEY_LEN).try_into().map_err(|_| "short key")?;
            let q = [r.u32(), r.u32(), r.u32(), r.u32()];
            if q.iter().any(|&i| i as usize >= nt) {
                return Err(format!("quad refers to tree {} of {nt}", q.iter().max().unwrap_or(&0)));
            }
            keys.push(k);
            quads.push(q);
        }
        let params = IndexParams { max_side_m, quantum_m, max_quads_per_tree };
        Ok(GlobalIndex { params, side_m, epsg, trees, radii, keys, quads })
    }
}

fn fnv1a(b: &[u8]) -> u64 {
    b.iter().fold(FNV_OFFSET, |h, &x| (h ^ x as u64).wrapping_mul(FNV_PRIME))
}

/// A little-endian cursor over a buffer whose length was checked before.
struct Reader<'a> {
    b: &'a [u8],
    at: usize,
}

impl Reader<'_> {
    fn take(&mut self, n: usize) -> &[u8] {
        let s = &self.b[self.at..self.at + n];
        self.at += n;
        s
    }
    fn u32(&mut self) -> u32 {
        u32::from_le_bytes(self.take(4).try_into().expect("4 bytes"))
    }
    fn u64(&mut self) -> u64 {
        u64::from_le_bytes(self.take(8).try_into().expect("8 bytes"))
    }
    fn f64(&mut self) -> f64 {
        f64::from_le_bytes(self.take(8).try_into().expect("8 bytes"))
    }
    fn f32(&mut self) -> f32 {
        f32::from_le_bytes(self.take(4).try_into().expect("4 bytes"))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn grid() -> Vec<[f64; 2]> {
        (0..400)
            .map(|i| {
                let (x, y) = ((i % 20) as f64, (i / 20) as f64);
                [500_000.0 + x * 4.1 + (i * 7 % 5) as f64 * 0.6, 4_000_000.0 + y * 3.9 + (i * 3 % 7) as f64 * 0.4]
            })
            .collect()
    }

    #[test]
    fn box_query_equals_linear_scan() {
        let idx = GlobalIndex::build(&grid(), 32633, &IndexParams::default());
        assert!(!idx.keys.is_empty());
        let mut out = Vec::new();
        for probe in idx.keys.iter().step_by(97).take(20) {
            let lo = probe.map(|x| x.saturating_sub(12));
            let hi = probe.map(|x| x.saturating_add(12));
            idx.query(&lo, &hi, &mut out);
            let mut got = out.clone();
            got.sort_unstable();
            let want: Vec<usize> = (0..idx.keys.len()).filter(|&i| in_box(&idx.keys[i], &lo, &hi)).collect();
            assert_eq!(got, want);
        }
    }

    #[test]
    fn radii_round_trip_and_a_version_2_file_loads_without_them() {
        let mut idx = GlobalIndex::build(&grid(), 32633, &IndexParams::default());
        idx.radii = (0..idx.trees.len()).map(|i| 0.05 + 0.001 * i as f32).collect();
        let b = idx.to_bytes();
        assert_eq!(GlobalIndex::from_bytes(&b).unwrap(), idx);
        // Version 2: the same without the radii block and with its own checksum.
        let radii_at = HEADER_BYTES + idx.trees.len() * TREE_BYTES_V2;
        let mut v2 = [&b[..radii_at], &b[radii_at + 4 * idx.trees.len()..b.len() - 8]].concat();
        v2[8..12].copy_from_slice(&2u32.to_le_bytes());
        let h = fnv1a(&v2);
        v2.extend_from_slice(&h.to_le_bytes());
        let old = GlobalIndex::from_bytes(&v2).unwrap();
        assert_eq!((old.trees, old.keys), (idx.trees, idx.keys));
        assert!(old.radii.iter().all(|r| *r == 0.0));
    }

    #[test]
    fn save_load_round_trip_and_corruption_is_an_error() {
        let idx = GlobalIndex::build(&grid(), 32633, &IndexParams::default());
        let dir = tempfile::tempdir().unwrap();
        let p = dir.path().join("m.idx");
        idx.save(&p).unwrap();
        assert_eq!(std::fs::metadata(&p).unwrap().len() as usize, idx.bytes());
        assert_eq!(GlobalIndex::load(&p).unwrap(), idx);
        let mut b = std::fs::read(&p).unwrap();
        let mid = b.len() / 2;
        b[mid] ^= 0x55;
        std::fs::write(&p, &b).unwrap();
        let e = GlobalIndex::load(&p).unwrap_err().to_string();
        assert!(e.contains("m.idx") && e.contains("checksum"), "{e}");
        std::fs::write(&p, b"easting,northing\n1,2\n").unwrap();
        let e = GlobalIndex::load(&p).unwrap_err().to_string();
        assert!(e.contains("bad magic"), "{e}");
        std::fs::write(&p, &idx.to_bytes()[..100]).unwrap();
        assert!(GlobalIndex::load(&p).is_err());
    }
}
