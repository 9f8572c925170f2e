//! Global ("lost-in-space") solving: scan quads -> index look-up -> votes -> verification.
//!
//! 1. Enumerate the scan's quads (sides up to `max_side_m` plus the side tolerance).
//! 2. Look each up in the index: all map quads whose sorted sides agree within
//!    `side_tolerance_m` entry by entry.
//! 3. Align each match (best of the 24 vertex orderings); a residual above
//!    `pattern_fit_m` rejects it, otherwise it is one pose hypothesis.
//! 4. Vote: hypotheses fall into cells of `vote_cell_m` x `vote_cell_m` x `vote_cell_deg`.
//! 5. Verify the most voted cells (at most `max_verify` distinct solutions) by inliers and
//!    least squares ([`crate::matching::verify`]); the caller applies the binomial test with
//!    4 pairs given by the quad and the number of pattern matches as multiplicity.

use std::collections::HashMap;
use std::f64::consts::TAU;
use std::hash::{BuildHasherDefault, Hasher};

use serde::{Deserialize, Serialize};

use super::index::{GlobalIndex, IndexParams};
use super::pattern::{key_of, quads_brute, sides, Key, Prepared, KEY_LEN};
use crate::matching::geom::Pose2;
use crate::matching::kd::TreeIndex;
use crate::matching::verify::{refine, select_best, Hypothesis, Selection};

/// Global-mode parameters.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct GlobalParams {
    /// How the index is built (when built from a map, not loaded).
    pub index: IndexParams,
    /// A stem is an inlier within this distance of a map tree, metres (default 0.8).
    pub gate_m: f64,
    /// Key entries match within this, metres (default 0.9).
    pub side_tolerance_m: f64,
    /// Largest RMS residual of an aligned quad pair, metres (default 0.7).
    pub pattern_fit_m: f64,
    /// At most this many scan quads are looked up (default 3000).
    pub max_scan_quads: usize,
    /// Vote cell size in position, metres (default 4).
    pub vote_cell_m: f64,
    /// Vote cell size in heading, degrees (default 10).
    pub vote_cell_deg: f64,
    /// Each hypothesis also checks this many other stems (nearest the quad) against the map;
    /// its vote weighs 1 + the number that hit a tree (default 4).
    pub probe_stems: usize,
    /// A vote cell reaching this weight is verified at once; if it passes, look-ups stop
    /// (default 8).
    pub early_stop_votes: usize,
    /// Distinct solutions verified at most (default 48).
    pub max_verify: usize,
    /// Fewest inliers for a fix (default 6).
    pub min_inliers: usize,
    /// Accept when the false-alarm probability is below this (default 0.01).
    pub max_false_alarm: f64,
}

impl Default for GlobalParams {
    fn default() -> Self {
        GlobalParams {
            index: IndexParams::default(),
            gate_m: 0.8,
            side_tolerance_m: 0.9,
            pattern_fit_m: 0.7,
            max_scan_quads: 3000,
            vote_cell_m: 3.0,
            vote_cell_deg: 10.0,
            probe_stems: 4,
            early_stop_votes: 8,
            max_verify: 48,
            min_inliers: 6,
            max_false_alarm: 0.01,
        }
    }
}

/// What the global search found.
#[derive(Debug, Clone, Default)]
pub struct Outcome {
    /// Best and runner-up solutions.
    pub selection: Selection,
    /// Pattern matches that passed the alignment test (the multiplicity of the false-alarm
    /// test: conservative, every one of them could have been the winner).
    pub hypotheses: usize,
    /// Candidates verified by inliers.
    pub verified: usize,
    /// Scan quads looked up.
    pub scan_quads: usize,
}

type Cell = (i64, i64, i64);

/// Look-up box of sorted sides `s` under the tolerance, in key quanta.
fn key_box(s: &[f64; KEY_LEN], tol: f64, q: f64) -> Option<(Key, Key)> {
    let lo: [f64; KEY_LEN] = s.map(|x| (x - tol).max(0.0));
    let hi: [f64; KEY_LEN] = s.map(|x| (x + tol).min(255.0 * q));
    Some((key_of(&lo, q)?, key_of(&hi, q)?))
}

/// Runs steps 1-5 of the module docs. Whenever a vote cell reaches `early_stop_votes`, it is
/// refined at once and, if `good(hypothesis, pattern matches so far)` says it passes,
/// look-ups stop.
pub fn solve(
    idx: &GlobalIndex,
    trees: &TreeIndex,
    stems: &[[f64; 2]],
    p: &GlobalParams,
    good: &dyn Fn(&Hypothesis, usize) -> bool,
) -> Outcome {
    let q = idx.params.quantum_m;
    let mut sq = quads_brute(stems, idx.params.max_side_m + p.side_tolerance_m);
    sq.truncate(p.max_scan_quads);
    let n_rot = (360.0 / p.vote_cell_deg.max(1e-3)).round().max(1.0) as i64;
    let cell_rad = TAU / n_rot as f64;
    let mut votes: HashMap<Cell, (usize, Pose2), BuildHasherDefault<CellHasher>> = HashMap::default();
    let mut hits = Vec::new();
    let mut mine: Vec<(Cell, Pose2, usize)> = Vec::new();
    let mut hypotheses = 0usize;
    let mut looked = 0usize;
    let mut done = false;
    let mut verified = 0usize;
    let mut early: Vec<(usize, Pose2)> = Vec::new();
    for s in &sq {
        if done {
            break;
        }
        looked += 1;
        let sp = s.map(|i| stems[i as usize]);
        let Some((lo, hi)) = key_box(&sides(sp), p.side_tolerance_m, q) else { continue };
        let prep = Prepared::new(sp);
        let probes = probe_stems(stems, s, p.probe_stems);
        idx.query(&lo, &hi, &mut hits);
        mine.clear();
        for &h in &hits {
            let mp = idx.quads[h].map(|i| idx.trees[i as usize]);
            let Some((pose, r)) = prep.align(&mp) else { continue };
            if r > p.pattern_fit_m {
                continue;
            }
            hypotheses += 1;
            let weight = 1 + probe_hits(trees, &pose, &probes, p.gate_m);
            // Soft vote: the 2 x 2 x 2 cells nearest the hypothesis, so the votes of one
            // solution are not split by a cell border.
            let f = [pose.e / p.vote_cell_m, pose.n / p.vote_cell_m, pose.theta.rem_euclid(TAU) / cell_rad];
            let base = f.map(|v| (v - 0.5).floor() as i64);
            for k in 0..8 {
                let c = (base[0] + (k & 1), base[1] + ((k >> 1) & 1), (base[2] + ((k >> 2) & 1)).rem_euclid(n_rot));
                mine.push((c, pose, weight));
            }
        }
        // One vote per scan quad and cell: clusters of similar map quads must not stack.
        mine.sort_by_key(|x| (x.0, std::cmp::Reverse(x.2)));
        mine.dedup_by_key(|x| x.0);
        for &(c, pose, wt) in &mine {
            let v = votes.entry(c).or_insert((0, pose));
            let before = v.0;
            v.0 += wt;
            let crossed = before < p.early_stop_votes.max(1) && v.0 >= p.early_stop_votes.max(1);
            if crossed {
                let h = refine(trees, stems, v.1, p.gate_m);
                verified += 1;
                let ok = good(&h, hypotheses);
                done |= ok;
                // An accepted cell ranks first; rejected ones compete by votes as before.
                if ok {
                    early.push((usize::MAX, h.pose));
                }
            }
        }
    }
    let mut candidates: Vec<(usize, Pose2)> = votes.into_values().collect();
    candidates.extend(early);
    let selection = select_best(trees, stems, candidates, p.gate_m, p.max_verify, |_| true);
    Outcome { verified: selection.refined + verified, hypotheses, selection, scan_quads: looked }
}

/// The `k` stems outside quad `q` nearest to its centroid.
fn probe_stems(stems: &[[f64; 2]], q: &[u32; 4], k: usize) -> Vec<[f64; 2]> {
    let c = q.iter().fold([0.0, 0.0], |a, &i| [a[0] + stems[i as usize][0] / 4.0, a[1] + stems[i as usize][1] / 4.0]);
    let mut v: Vec<(f64, [f64; 2])> = stems
        .iter()
        .enumerate()
        .filter(|(i, _)| !q.contains(&(*i as u32)))
        .map(|(_, s)| ((s[0] - c[0]).powi(2) + (s[1] - c[1]).powi(2), *s))
        .collect();
    if v.len() > k {
        v.select_nth_unstable_by(k, |a, b| a.0.total_cmp(&b.0));
        v.truncate(k);
    }
    v.sort_by(|a, b| a.0.total_cmp(&b.0));
    v.into_iter().map(|x| x.1).collect()
}

/// How many probe stems land within `gate` of a map tree under `pose`.
fn probe_hits(trees: &TreeIndex, pose: &Pose2, probes: &[[f64; 2]], gate: f64) -> usize {
    probes.iter().filter(|s| trees.nearest(pose.apply(**s)).is_some_and(|(_, d)| d <= gate)).count()
}

/// A multiply-rotate hasher for vote cells (the default SipHash is needlessly slow here).
#[derive(Default)]
struct CellHasher(u64);

impl Hasher for CellHasher {
    fn finish(&self) -> u64 {
        self.0
    }
    fn write(&mut self, bytes: &[u8]) {
        for &b in bytes {
            self.write_u64(b as u64);
        }
    }
    fn write_i64(&mut self, v: i64) {
        self.write_u64(v as u64);
    }
    fn write_u64(&mut self, v: u64) {
        self.0 = (self.0.rotate_left(5) ^ v).wrapping_mul(0x51_7c_c1_b7_27_22_0a_95);
    }
}
