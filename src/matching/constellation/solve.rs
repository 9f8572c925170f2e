//! Global ("lost-in-space") solving: scan quads -> index look-up -> votes -> verification.
//!
//! 1. Enumerate the scan's quads (sides up to `max_side_m` plus the side tolerance), in a
//!    fixed pseudo-random order so that consecutive quads share few stems.
//! 2. Look each up in the index: all map quads whose sorted sides agree within
//!    `side_tolerance_m` entry by entry. This runs in two passes over the scan quads: first
//!    within the tighter `first_pass_tolerance_m` (a few times fewer map quads per look-up,
//!    and most scans are solved there), then, if nothing passed, within the full tolerance,
//!    skipping the map quads the first pass already tried.
//! 3. Align each match (best of the 24 vertex orderings); a residual above
//!    `pattern_fit_m` rejects it, otherwise it is one pose hypothesis.
//! 4. Probe: move the `probe_stems` stems nearest the quad with the hypothesis and count
//!    those within the gate of a tree. With `probe_verify` hits or more, the next
//!    `deep_probe_stems` nearest are counted too, and at least `deep_probe_fraction` of them
//!    must hit: on a map dense for the gate a chance pose lands 3 of 6 probes near some tree
//!    in a few percent of the matches, and a refinement costs a hundred times a probe. A
//!    hypothesis that passes both is refined ([`crate::matching::verify`]) and the caller's
//!    binomial test applied (4 pairs given by the quad, the number of pattern matches so far
//!    as multiplicity); the first that passes ends the search, so a typical scan stops after
//!    a few quads. A start within 0.3 m and 1 deg of one refined before is not refined again
//!    (scan quads sharing stems propose the same pose many times).
//! 5. Vote: hypotheses with a probe hit fall into cells of `vote_cell_m` x `vote_cell_m` x
//!    `vote_cell_deg`, weighing 1 + their probe hits; a cell reaching `early_stop_votes`
//!    is refined and tested the same way.
//! 6. Rescue: if nothing passed, every aligned hypothesis not yet refined is ranked by how many of all the
//!    stems land within `rescue_gate_m` of a tree (counting stops once it cannot reach the
//!    best `rescue_verify` so far), and those best are refined and tested, most hits first.
//!    A true match whose few nearest stems happen to be false or missed is found here, at a
//!    cost paid only by the scans the probes could not solve.
//! 7. The refined hypotheses and the most voted cells compete (at most `max_verify` distinct
//!    solutions refined, or the accepted one and its 7 best rivals when one passed); the
//!    caller tests the winner.

use std::collections::HashMap;
use std::f64::consts::TAU;
use std::hash::{BuildHasherDefault, Hasher};

use serde::{Deserialize, Serialize};

use super::index::{in_box, GlobalIndex, IndexParams};
use super::pattern::{key_of, quads_brute, sides, Key, Prepared, KEY_LEN};
use crate::matching::geom::{Pose2, Rigid};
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
    /// The first pass over the scan quads matches key entries within this, metres (default
    /// 0.45); 0, or a value not below `side_tolerance_m`, makes a single pass.
    pub first_pass_tolerance_m: f64,
    /// Largest RMS residual of an aligned quad pair, metres (default 0.7).
    pub pattern_fit_m: f64,
    /// At most this many scan quads are looked up (default 3000).
    pub max_scan_quads: usize,
    /// Look-ups stop once this many pattern matches were tried (default 200000): bounds the
    /// time of a scan that matches nothing.
    pub max_hypotheses: usize,
    /// Vote cell size in position, metres (default 4).
    pub vote_cell_m: f64,
    /// Vote cell size in heading, degrees (default 10).
    pub vote_cell_deg: f64,
    /// Each hypothesis also checks this many other stems (nearest the quad) against the map;
    /// its vote weighs 1 + the number that hit a tree, counted until `probe_verify` hits can
    /// no longer be reached (default 6). A hypothesis none of whose probes hits does not vote.
    pub probe_stems: usize,
    /// A hypothesis with at least this many probe hits goes on to the deep probe (default 3).
    pub probe_verify: usize,
    /// The deep probe: this many further stems nearest the quad (default 24) ...
    pub deep_probe_stems: usize,
    /// ... of which at least this fraction must land within the gate of a tree for the
    /// hypothesis to be refined and tested at once; if it passes, look-ups stop (default 0.4;
    /// 0 refines every hypothesis with `probe_verify` hits).
    pub deep_probe_fraction: f64,
    /// ... and at least this many standard deviations more than chance would land there, from
    /// the map's tree density around the quad (default 3; 0 leaves the fraction alone).
    pub deep_probe_sigmas: f64,
    /// A vote cell reaching this weight is verified at once; if it passes, look-ups stop
    /// (default 8).
    pub early_stop_votes: usize,
    /// Step 6: the gate of the rescue's ranking, metres (default 2; wider than `gate_m`, as
    /// an unrefined pose is off by up to a metre or two at the far stems).
    pub rescue_gate_m: f64,
    /// Step 6: this many of the best ranked are refined and tested (default 200).
    pub rescue_verify: usize,
    /// Distinct solutions verified at most (default 48).
    pub max_verify: usize,
    /// Run the binomial test again with the empirical null's inlier rate as `p0`
    /// ([`crate::matching::verify`], step 4; default false: the margin over the best copy
    /// alone). Always on where the map is dense for the gate
    /// ([`crate::matching::GATE_PER_SPACING`]), as on Wild-Places V-04, where the density
    /// model underestimates chance; on a uniform 350 trees/ha map it costs 4 of 1000 right fixes.
    pub null_tail: bool,
    /// Steps 4-5 stop once refinements have cost this many stem fits (refinements times the
    /// scan's stems; default 4000000, which a 30-stem scan on a uniform 350 trees/ha map
    /// does not reach); the rescue (step 6, at most `rescue_verify` refinements) still runs.
    /// On a map dense for the gate a frame that matches nowhere refines thousands of chance
    /// hypotheses, and the bound is at most [`crate::matching::DENSE_REFINE_WORK`].
    pub max_refine_work: usize,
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
            first_pass_tolerance_m: 0.45,
            pattern_fit_m: 0.7,
            max_scan_quads: 3000,
            max_hypotheses: 200_000,
            vote_cell_m: 3.0,
            vote_cell_deg: 10.0,
            probe_stems: 6,
            probe_verify: 3,
            deep_probe_stems: 24,
            deep_probe_fraction: 0.4,
            deep_probe_sigmas: 3.0,
            early_stop_votes: 8,
            rescue_gate_m: 2.0,
            rescue_verify: 200,
            max_verify: 48,
            null_tail: false,
            max_refine_work: 4_000_000,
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
}

type Cell = (i64, i64, i64);

/// Once a solution is accepted, this many of the best other candidates are refined to find
/// its runner-up.
const DONE_RIVALS: usize = 7;

/// Look-up box of sorted sides `s` under the tolerance, in key quanta.
fn key_box(s: &[f64; KEY_LEN], tol: f64, q: f64) -> Option<(Key, Key)> {
    let lo: [f64; KEY_LEN] = s.map(|x| (x - tol).max(0.0));
    let hi: [f64; KEY_LEN] = s.map(|x| (x + tol).min(255.0 * q));
    Some((key_of(&lo, q)?, key_of(&hi, q)?))
}

/// Runs steps 1-6 of the module docs. `good(hypothesis, pattern matches so far)` is the
/// caller's acceptance test; the first refined hypothesis it accepts stops the look-ups, and
/// so does `give_up()` turning true (the caller's test has seen enough to refuse any answer).
pub fn solve(
    idx: &GlobalIndex,
    trees: &TreeIndex,
    stems: &[[f64; 2]],
    p: &GlobalParams,
    good: &dyn Fn(&mut Hypothesis, usize) -> bool,
    give_up: &dyn Fn() -> bool,
) -> Outcome {
    let p = &scaled_to(p, idx);
    let mut sq = quads_brute(stems, idx.side_m + p.side_tolerance_m);
    spread_order(&mut sq);
    sq.truncate(p.max_scan_quads);
    let mut st = Search::new(p);
    for pass in passes(p) {
        for s in &sq {
            if st.done || st.hypotheses >= p.max_hypotheses || st.spent() || give_up() {
                break;
            }
            st.looked += 1;
            st.scan_quad(idx, trees, stems, s, pass, good);
        }
    }
    if !give_up() {
        st.rescue(trees, stems, good, give_up);
    }
    st.finish(trees, stems)
}

/// The parameters with the side tolerances and the pattern fit scaled by the index's quad
/// side over its nominal side: a shrunk (dense-map) index holds smaller quads, whose sides are
/// matched as tightly relative to their length.
fn scaled_to(p: &GlobalParams, idx: &GlobalIndex) -> GlobalParams {
    let s = (idx.side_m / idx.params.max_side_m).clamp(0.0, 1.0);
    GlobalParams {
        side_tolerance_m: p.side_tolerance_m * s,
        first_pass_tolerance_m: p.first_pass_tolerance_m * s,
        pattern_fit_m: p.pattern_fit_m * s,
        ..p.clone()
    }
}

/// One pass over the scan quads: match key entries within `tol` metres, skipping the map
/// quads within `skip` metres (those an earlier pass tried).
#[derive(Debug, Clone, Copy)]
struct Pass {
    tol: f64,
    skip: Option<f64>,
}

/// The map quads pass `pass` tries for a scan quad of sorted sides `sd`, into `out`; false
/// when the sides do not fit a key.
fn pass_hits(idx: &GlobalIndex, sd: &[f64; KEY_LEN], pass: Pass, out: &mut Vec<usize>) -> bool {
    let q = idx.params.quantum_m;
    let Some((lo, hi)) = key_box(sd, pass.tol, q) else { return false };
    idx.query(&lo, &hi, out);
    if let Some((tlo, thi)) = pass.skip.and_then(|t| key_box(sd, t, q)) {
        out.retain(|&h| !in_box(&idx.keys[h], &tlo, &thi));
    }
    true
}

/// The passes of step 2.
fn passes(p: &GlobalParams) -> Vec<Pass> {
    let (first, full) = (p.first_pass_tolerance_m, p.side_tolerance_m);
    if first > 0.0 && first < full {
        vec![Pass { tol: first, skip: None }, Pass { tol: full, skip: Some(first) }]
    } else {
        vec![Pass { tol: full, skip: None }]
    }
}

/// Orders scan quads so that consecutive ones share few stems (a fixed pseudo-random order):
/// a false stem then spoils a scattered few of the first quads, not a whole run of them.
fn spread_order(quads: &mut [[u32; 4]]) {
    quads.sort_by_cached_key(|q| {
        let mut h = 0x9e37_79b9_7f4a_7c15u64;
        for &v in q {
            h = (h ^ v as u64).wrapping_mul(0xbf58_476d_1ce4_e5b9);
            h ^= h >> 31;
        }
        h
    });
}

/// The state of one global search.
struct Search<'a> {
    p: &'a GlobalParams,
    n_rot: i64,
    cell_rad: f64,
    votes: HashMap<Cell, (usize, Pose2), BuildHasherDefault<CellHasher>>,
    hits: Vec<usize>,
    mine: Vec<(Cell, Pose2, usize)>,
    /// Refined hypotheses: (score, pose); an accepted one scores `usize::MAX`.
    refined: Vec<(usize, Pose2)>,
    /// The aligned hypotheses whose probes fell short, in look-up order, for step 6.
    waiting: Vec<Rigid>,
    /// The start poses refined so far (a start near one of them is not refined again).
    starts: Vec<Pose2>,
    hypotheses: usize,
    looked: usize,
    done: bool,
    /// Stem fits spent on refinements so far.
    work: usize,
    /// In step 6, which the work bound does not stop.
    rescuing: bool,
}

impl<'a> Search<'a> {
    fn new(p: &'a GlobalParams) -> Search<'a> {
        let n_rot = (360.0 / p.vote_cell_deg.max(1e-3)).round().max(1.0) as i64;
        Search {
            p,
            n_rot,
            cell_rad: TAU / n_rot as f64,
            votes: HashMap::default(),
            hits: Vec::new(),
            mine: Vec::new(),
            refined: Vec::new(),
            waiting: Vec::new(),
            starts: Vec::new(),
            hypotheses: 0,
            looked: 0,
            done: false,
            work: 0,
            rescuing: false,
        }
    }

    /// Steps 2-5 for one scan quad.
    fn scan_quad(
        &mut self,
        idx: &GlobalIndex,
        trees: &TreeIndex,
        stems: &[[f64; 2]],
        s: &[u32; 4],
        pass: Pass,
        good: &dyn Fn(&mut Hypothesis, usize) -> bool,
    ) {
        let p = self.p;
        let sp = s.map(|i| stems[i as usize]);
        if !pass_hits(idx, &sides(sp), pass, &mut self.hits) {
            return;
        }
        let prep = Prepared::new(sp);
        let probes = probe_stems(stems, s, p.probe_stems + p.deep_probe_stems);
        let (probes, deep) = probes.split_at(p.probe_stems.min(probes.len()));
        let reach = probe_reach(&sp, deep);
        self.mine.clear();
        for k in 0..self.hits.len() {
            let mp = idx.quads[self.hits[k]].map(|i| idx.trees[i as usize]);
            let Some((t, r)) = prep.align(&mp) else { continue };
            if r > p.pattern_fit_m {
                continue;
            }
            self.hypotheses += 1;
            let hit = probe_hits(trees, &t, probes, p.gate_m, p.probe_verify.max(1));
            if hit >= p.probe_verify.max(1) && self.deep_probe(trees, &t, &sp, deep, reach) {
                if self.verify(trees, stems, t.pose(), good) {
                    return;
                }
            } else {
                self.waiting.push(t);
            }
            if hit > 0 {
                self.soft_vote(&t.pose(), 1 + hit);
            }
        }
        self.count_votes(trees, stems, good);
    }

    /// The deep probe of step 4: do enough of the `deep` stems land within the gate of a tree
    /// under `t`? Enough is `deep_probe_fraction` of them, and `deep_probe_sigmas` standard
    /// deviations above the hits chance gives where they land: the map's tree density within
    /// `reach` of the quad's centroid ([`chance_hit`]).
    fn deep_probe(&self, trees: &TreeIndex, t: &Rigid, quad: &[[f64; 2]; 4], deep: &[[f64; 2]], reach: f64) -> bool {
        let p = self.p;
        let n = deep.len() as f64;
        let mut need = (p.deep_probe_fraction * n).ceil();
        if p.deep_probe_sigmas > 0.0 && !deep.is_empty() {
            let c = t.apply(centroid(quad));
            let q = chance_hit(trees, c, reach, p.gate_m);
            need = need.max((n * q + p.deep_probe_sigmas * (n * q * (1.0 - q)).sqrt()).ceil());
        }
        let need = need as usize;
        need == 0 || probe_hits(trees, t, deep, p.gate_m, need) >= need
    }

    /// Has the refinement work reached `max_refine_work`?
    fn spent(&self) -> bool {
        self.work >= self.p.max_refine_work
    }

    /// Refines `pose` and applies the acceptance test; true (and done) if it passes.
    fn verify(
        &mut self,
        trees: &TreeIndex,
        stems: &[[f64; 2]],
        pose: Pose2,
        good: &dyn Fn(&mut Hypothesis, usize) -> bool,
    ) -> bool {
        if self.spent() && !self.rescuing || self.starts.iter().any(|s| same_start(s, &pose)) {
            return false;
        }
        self.starts.push(pose);
        let mut h = refine(trees, stems, pose, self.p.gate_m);
        self.work += stems.len();
        let ok = good(&mut h, self.hypotheses);
        self.refined.push((if ok { usize::MAX } else { h.inliers.len() }, h.pose));
        self.done |= ok;
        ok
    }

    /// The 2 x 2 x 2 vote cells nearest the hypothesis, so the votes of one solution are not
    /// split by a cell border.
    fn soft_vote(&mut self, pose: &Pose2, weight: usize) {
        let c = self.p.vote_cell_m;
        let f = [pose.e / c, pose.n / c, pose.theta.rem_euclid(TAU) / self.cell_rad];
        let base = f.map(|v| (v - 0.5).floor() as i64);
        for k in 0..8 {
            let cell = (base[0] + (k & 1), base[1] + ((k >> 1) & 1), (base[2] + ((k >> 2) & 1)).rem_euclid(self.n_rot));
            self.mine.push((cell, *pose, weight));
        }
    }

    /// Adds this scan quad's votes (one per cell: clusters of similar map quads must not
    /// stack); a cell crossing `early_stop_votes` is verified at once.
    fn count_votes(&mut self, trees: &TreeIndex, stems: &[[f64; 2]], good: &dyn Fn(&mut Hypothesis, usize) -> bool) {
        let threshold = self.p.early_stop_votes.max(1);
        let mut mine = std::mem::take(&mut self.mine);
        mine.sort_by_key(|x| (x.0, std::cmp::Reverse(x.2)));
        mine.dedup_by_key(|x| x.0);
        for &(c, pose, wt) in &mine {
            let v = self.votes.entry(c).or_insert((0, pose));
            let before = v.0;
            v.0 += wt;
            let start = v.1;
            if before < threshold && before + wt >= threshold && self.verify(trees, stems, start, good) {
                break;
            }
        }
        self.mine = mine;
    }

    /// Step 6 of the module docs.
    fn rescue(
        &mut self,
        trees: &TreeIndex,
        stems: &[[f64; 2]],
        good: &dyn Fn(&mut Hypothesis, usize) -> bool,
        give_up: &dyn Fn() -> bool,
    ) {
        if self.done {
            return;
        }
        let waiting = std::mem::take(&mut self.waiting);
        self.rescuing = true;
        for k in best_ranked(trees, stems, &waiting, self.p.rescue_gate_m, self.p.rescue_verify) {
            if self.verify(trees, stems, waiting[k].pose(), good) || give_up() {
                return;
            }
        }
    }

    /// Step 7: the best of the refined hypotheses and the most voted cells.
    fn finish(self, trees: &TreeIndex, stems: &[[f64; 2]]) -> Outcome {
        let p = self.p;
        let mut candidates: Vec<(usize, Pose2)> = self.votes.into_values().collect();
        let keep = p.max_verify.saturating_mul(4).max(1);
        if candidates.len() > keep {
            candidates.select_nth_unstable_by_key(keep, |c| std::cmp::Reverse(c.0));
            candidates.truncate(keep);
        }
        candidates.extend(self.refined);
        // With an accepted solution, only its closest rivals matter (for the runner-up).
        let max_refine = if self.done { p.max_verify.min(DONE_RIVALS + 1) } else { p.max_verify };
        let selection = select_best(trees, stems, candidates, p.gate_m, max_refine, |_| true);
        Outcome { hypotheses: self.hypotheses, selection }
    }
}

/// Two refinement starts closer than this converge alike: metres and degrees.
const SAME_START_M: f64 = 0.3;
const SAME_START_DEG: f64 = 1.0;

fn same_start(a: &Pose2, b: &Pose2) -> bool {
    a.distance(b) < SAME_START_M && a.heading_diff(b).to_degrees() < SAME_START_DEG
}

fn centroid(q: &[[f64; 2]; 4]) -> [f64; 2] {
    q.iter().fold([0.0, 0.0], |a, s| [a[0] + s[0] / 4.0, a[1] + s[1] / 4.0])
}

/// How far from the quad's centroid the deep probe reaches: its farthest stem, plus a metre.
fn probe_reach(quad: &[[f64; 2]; 4], deep: &[[f64; 2]]) -> f64 {
    let c = centroid(quad);
    deep.iter().map(|s| (s[0] - c[0]).hypot(s[1] - c[1])).fold(0.0, f64::max) + 1.0
}

/// The chance that a stem dropped at random within `reach` of `c` lands within `gate` of a
/// tree: 1 - exp(-density x gate area), with the density of the map's trees in that disc.
fn chance_hit(trees: &TreeIndex, c: [f64; 2], reach: f64, gate: f64) -> f64 {
    let rho = trees.count_within(c, reach) as f64 / (std::f64::consts::PI * reach * reach);
    1.0 - (-rho * std::f64::consts::PI * gate * gate).exp()
}

/// The `k` stems outside quad `q` nearest to its centroid.
fn probe_stems(stems: &[[f64; 2]], q: &[u32; 4], k: usize) -> Vec<[f64; 2]> {
    let c = centroid(&q.map(|i| stems[i as usize]));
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

/// How many probe stems land within `gate` of a map tree under `pose`; counting stops once
/// `need` hits can no longer be reached.
fn probe_hits(trees: &TreeIndex, t: &Rigid, probes: &[[f64; 2]], gate: f64, need: usize) -> usize {
    let mut hits = 0;
    for (k, s) in probes.iter().enumerate() {
        if hits + (probes.len() - k) < need {
            break;
        }
        hits += usize::from(trees.nearest(t.apply(*s)).is_some_and(|(_, d)| d <= gate));
    }
    hits
}

/// The indices of the (at most) `n` hypotheses of `hyps` under which most `stems` land within
/// `gate` of a map tree, most hits first, the earlier hypothesis on ties.
fn best_ranked(trees: &TreeIndex, stems: &[[f64; 2]], hyps: &[Rigid], gate: f64, n: usize) -> Vec<usize> {
    use std::cmp::Reverse;
    use std::collections::BinaryHeap;
    if n == 0 {
        return Vec::new();
    }
    // The worst of the best `n` so far on top: fewest hits, then the latest.
    let mut heap: BinaryHeap<Reverse<(usize, Reverse<usize>)>> = BinaryHeap::with_capacity(n + 1);
    for (k, t) in hyps.iter().enumerate() {
        // A later hypothesis must beat the bar with strictly more hits.
        let bar = if heap.len() == n { heap.peek().map_or(0, |w| w.0 .0 + 1) } else { 0 };
        if let Some(h) = hits_reaching(trees, t, stems, gate, bar) {
            heap.push(Reverse((h, Reverse(k))));
            if heap.len() > n {
                heap.pop();
            }
        }
    }
    let mut best: Vec<(usize, usize)> = heap.into_iter().map(|Reverse((h, Reverse(k)))| (h, k)).collect();
    best.sort_by(|a, b| b.0.cmp(&a.0).then(a.1.cmp(&b.1)));
    best.into_iter().map(|x| x.1).collect()
}

/// How many of `stems` land within `gate` of a map tree under `t`, or `None` as soon as
/// fewer than `need` can.
fn hits_reaching(trees: &TreeIndex, t: &Rigid, stems: &[[f64; 2]], gate: f64, need: usize) -> Option<usize> {
    let g2 = gate * gate;
    let mut hits = 0;
    for (k, s) in stems.iter().enumerate() {
        if hits + (stems.len() - k) < need {
            return None;
        }
        hits += usize::from(trees.nearest_sq(t.apply(*s)).is_some_and(|(_, d2)| d2 <= g2));
    }
    (hits >= need).then_some(hits)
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

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;
    use rand::{Rng, SeedableRng};
    use rand_chacha::ChaCha8Rng;

    fn forest(n: usize, side: f64, seed: u64) -> Vec<[f64; 2]> {
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        (0..n).map(|_| [rng.gen::<f64>() * side, rng.gen::<f64>() * side]).collect()
    }

    /// A map of 1 tree per m2 (a gate of 0.4 m catches a chance stem 40 % of the time), a
    /// quad and 24 deep-probe stems taken from its trees: the true pose passes the deep probe;
    /// shifted poses pass the fraction alone often, the density test almost never.
    #[test]
    fn the_deep_probe_refuses_chance_on_a_dense_map() {
        let trees = forest(3600, 60.0, 3);
        let index = TreeIndex::new(trees.clone());
        let mut near: Vec<[f64; 2]> =
            trees.iter().copied().filter(|t| (t[0] - 30.0).hypot(t[1] - 30.0) < 4.0).collect();
        near.sort_by(|a, b| (a[0] - 30.0).hypot(a[1] - 30.0).total_cmp(&(b[0] - 30.0).hypot(b[1] - 30.0)));
        assert!(near.len() >= 28);
        let quad = [near[0], near[1], near[2], near[3]];
        let deep = &near[4..28];
        let reach = probe_reach(&quad, deep);
        let p = GlobalParams { gate_m: 0.4, ..GlobalParams::default() };
        let frac = GlobalParams { deep_probe_sigmas: 0.0, ..p.clone() };
        let (with_density, fraction_only) = (Search::new(&p), Search::new(&frac));
        let id = Rigid { c: 1.0, s: 0.0, e: 0.0, n: 0.0 };
        assert!(with_density.deep_probe(&index, &id, &quad, deep, reach));
        let q = chance_hit(&index, [30.0, 30.0], reach, 0.4);
        assert!((0.3..0.5).contains(&q), "chance per stem {q}");
        let mut rng = ChaCha8Rng::seed_from_u64(4);
        let (mut a, mut b) = (0, 0);
        for _ in 0..200 {
            let th: f64 = rng.gen_range(0.0..TAU);
            let (dx, dy) = (rng.gen_range(-8.0..8.0), rng.gen_range(-8.0..8.0));
            let (c, s) = (th.cos(), th.sin());
            // Rotate about the quad's centre and shift: a pose of the same place, wrong.
            let t = Rigid { c, s, e: 30.0 - c * 30.0 + s * 30.0 + dx, n: 30.0 - s * 30.0 - c * 30.0 + dy };
            a += usize::from(with_density.deep_probe(&index, &t, &quad, deep, reach));
            b += usize::from(fraction_only.deep_probe(&index, &t, &quad, deep, reach));
        }
        assert!(a <= 2, "{a} of 200 chance poses passed the density test");
        assert!(b >= 40, "only {b} of 200 chance poses passed the fraction alone");
    }

    #[test]
    fn the_second_pass_tries_exactly_what_the_first_did_not() {
        let trees = forest(350, 100.0, 5);
        let idx = GlobalIndex::build(&trees, 0, &IndexParams::default());
        let ps = passes(&GlobalParams::default());
        assert_eq!(ps.len(), 2);
        let mut rng = ChaCha8Rng::seed_from_u64(6);
        let (mut first, mut second, mut full) = (Vec::new(), Vec::new(), Vec::new());
        let mut tried = 0;
        for q in idx.quads.iter().step_by(97) {
            let mut sd = sides(q.map(|i| trees[i as usize]));
            for v in &mut sd {
                *v += rng.gen_range(-0.5..0.5);
            }
            sd.sort_by(f64::total_cmp);
            let single = Pass { tol: GlobalParams::default().side_tolerance_m, skip: None };
            assert!(pass_hits(&idx, &sd, single, &mut full));
            assert!(pass_hits(&idx, &sd, ps[0], &mut first) && pass_hits(&idx, &sd, ps[1], &mut second));
            assert!(first.len() < full.len() || full.is_empty());
            let mut both = [first.clone(), second.clone()].concat();
            both.sort_unstable();
            let n = both.len();
            both.dedup();
            assert_eq!(both.len(), n, "a map quad tried twice");
            full.sort_unstable();
            assert_eq!(both, full);
            tried += 1;
        }
        assert!(tried > 10);
    }

    proptest! {
        #![proptest_config(ProptestConfig::with_cases(40))]
        #[test]
        fn best_ranked_equals_a_full_sort(seed in 0u64..1000, n in 0usize..12, gate in 0.5f64..3.0) {
            let trees = forest(120, 60.0, seed);
            let index = TreeIndex::new(trees.clone());
            let mut rng = ChaCha8Rng::seed_from_u64(seed + 1);
            let stems: Vec<[f64; 2]> = (0..25).map(|_| [rng.gen_range(-15.0..15.0), rng.gen_range(-15.0..15.0)]).collect();
            let hyps: Vec<Rigid> = (0..60)
                .map(|_| {
                    let th: f64 = rng.gen_range(0.0..TAU);
                    Rigid { c: th.cos(), s: th.sin(), e: rng.gen_range(10.0..50.0), n: rng.gen_range(10.0..50.0) }
                })
                .collect();
            let count = |t: &Rigid| {
                stems.iter().filter(|s| index.nearest_sq(t.apply(**s)).is_some_and(|(_, d2)| d2 <= gate * gate)).count()
            };
            let mut all: Vec<(usize, usize)> = hyps.iter().enumerate().map(|(k, t)| (count(t), k)).collect();
            all.sort_by(|a, b| b.0.cmp(&a.0).then(a.1.cmp(&b.1)));
            let want: Vec<usize> = all.iter().take(n).map(|x| x.1).collect();
            prop_assert_eq!(best_ranked(&index, &stems, &hyps, gate, n), want);
        }
    }
}
