//! How much a lost-in-space scan can say: on the 1 km2 world (350 trees/ha, 0.3 m
//! map noise; `MAP_MISSING` of the trees missing from the map and `MAP_FALSE` false map
//! trees, 15 % and 10 % unless given; scans of the trees within `R` m, 30 %
//! missed, false stems 30 % of the true count, at least 8 stems), every scan that global
//! mode does not fix right is examined against the truth:
//!
//! - `k_true`: the inliers of the true pose refined at the global gate;
//! - `fa_true`: the false-alarm probability of those inliers over the whole map's distinct
//!   poses (the density model of `matching::verify` at the truth): what even a search that
//!   found the true pose would have to report;
//! - `k_wrong`: the most inliers any pose more than 3 m from the truth collects, found by an
//!   exhaustive consensus search (every stem, every heading) over the whole map in 35 m
//!   boxes;
//! - `ll_true`, `ll_wrong`: the scan's log-likelihood ratio against pure clutter at the
//!   truth and at the best of those wrong poses (each refined to the likelihood's maximum
//!   near it), under the world's own generative model: a map tree is seen as a stem with
//!   the world's detection rate, displaced by the map and stem noise; every other stem is
//!   clutter, uniform at its measured density; the map trees in range that are not seen
//!   count against the pose. The likelihood uses everything the scan holds about the
//!   pose; where a wrong pose scores higher, the evidence favours it over the truth, and a
//!   rule that fixes such scans at the truth fixes as many others wrong.
//!
//! `cargo run --release --example lost_in_space_limit [RADIUS_M] [SCANS] [MAP_MISSING] [MAP_FALSE] [count]`
//! (defaults 15, 300, 0.15, 0.1: the world, the scans of `tests/matching_world.rs`;
//! `count` prints only how many global mode fixes right and wrong, without the search for
//! wrong poses, which takes about 40 s per scan examined).
use canopus::matching::consensus::{self, ConsensusParams, Region};
use canopus::matching::geom::Pose2;
use canopus::matching::kd::TreeIndex;
use canopus::matching::synth::{self, PointScanParams};
use canopus::matching::verify::{chance_probability, false_alarm, refine};
use canopus::matching::{Localizer, MatchParams, Status};
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;

const SIZE_M: f64 = 1000.0;
const DENSITY: f64 = 350.0;
const MAP_SIGMA_M: f64 = 0.3;
const MARGIN_M: f64 = 20.0;
const BOX_M: f64 = 35.0;

fn arg(args: &[String], i: usize, default: f64) -> f64 {
    args.get(i).map_or(default, |a| a.parse().expect("arguments are numbers"))
}

fn main() {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let radius = arg(&args, 0, 15.0);
    let n = arg(&args, 1, 300.0) as usize;
    let (missing, extra) = (arg(&args, 2, 0.15), arg(&args, 3, 0.1));
    let count_only = args.get(4).is_some_and(|a| a == "count");
    let mut rng = ChaCha8Rng::seed_from_u64(1);
    let w = synth::world([SIZE_M, SIZE_M], DENSITY, MAP_SIGMA_M, &mut rng);
    let w = synth::with_map_errors(w, missing, extra, &mut rng);
    let loc = Localizer::new(&w.map, &MatchParams::default()).unwrap();
    let gate = loc.global_params().gate_m;
    let kd = TreeIndex::new(w.map.trees.iter().map(|t| [t.easting, t.northing]).collect());
    // The world's south-west corner in map coordinates.
    let lo = kd.points().iter().fold([f64::INFINITY; 2], |a, p| [a[0].min(p[0]), a[1].min(p[1])]);
    let mut rng = ChaCha8Rng::seed_from_u64(2);
    let sp = PointScanParams { radius_m: radius, ..PointScanParams::default() };
    let model = Model::of(&sp, missing, extra);
    let (mut right, mut wrong, mut examined) = (0, 0, 0);
    let (mut beaten, mut unprovable, mut ml_wrong) = (0, 0, 0);
    println!(
        "{radius} m scans, map {:.0} % missing, {:.0} % false; global gate {gate:.2} m",
        missing * 100.0,
        extra * 100.0
    );
    println!("| stems | true stems | k_true | fa_true | k_wrong | ll_true | ll_wrong | fix |");
    println!("|---|---|---|---|---|---|---|---|");
    let mut done = 0;
    let mut reasons = std::collections::BTreeMap::new();
    while done < n {
        let pose = synth::random_pose(&w, MARGIN_M, &mut rng);
        let s = synth::scan(&w, pose, &sp, &mut rng);
        if s.stems.stems.len() < 8 {
            continue;
        }
        done += 1;
        let f = loc.localize(&s.stems, None);
        if f.status == Status::Fix && f.pose().is_some_and(|p| p.distance(&s.pose) < 2.0) {
            right += 1;
            continue;
        }
        wrong += usize::from(f.status == Status::Fix);
        *reasons.entry(f.reason.clone()).or_insert(0usize) += 1;
        if count_only {
            continue;
        }
        examined += 1;
        let pts: Vec<[f64; 2]> = s.stems.stems.iter().map(|t| [t.x, t.y]).collect();
        let at_truth = refine(&kd, &pts, s.pose, gate);
        let k_true = at_truth.inliers.len();
        let region =
            Region { centre: [lo[0] + SIZE_M / 2.0, lo[1] + SIZE_M / 2.0], half_m: SIZE_M / 2.0, heading: None };
        let hyps = consensus::effective_hypotheses(&region, &pts, gate);
        let p0 = chance_probability(&kd, &at_truth.pose, radius, gate);
        let fa_true = false_alarm(pts.len(), k_true, 0, p0, hyps);
        let wrongs = wrong_poses(&kd, &pts, &s.pose, gate, lo);
        let k_wrong = wrongs.iter().map(|h| h.1).max().unwrap_or(0);
        let ll_true = model.best_near(&kd, &pts, s.pose);
        let ll_wrong = wrongs.iter().map(|h| model.best_near(&kd, &pts, h.0)).fold(f64::NEG_INFINITY, f64::max);
        let true_stems = s.tree.iter().filter(|t| t.is_some()).count();
        let fix = if f.status == Status::Fix {
            format!("wrong, {:.0} m", f.pose().map_or(f64::NAN, |p| p.distance(&s.pose)))
        } else {
            f.reason.clone()
        };
        println!(
            "| {} | {true_stems} | {k_true} | {fa_true:.1e} | {k_wrong} | {ll_true:.1} | {ll_wrong:.1} | {fix} |",
            pts.len()
        );
        beaten += usize::from(k_wrong >= k_true);
        unprovable += usize::from(fa_true >= MatchParams::default().global.max_false_alarm);
        ml_wrong += usize::from(ll_wrong >= ll_true);
        if done % 50 == 0 {
            eprintln!("{done} scans");
        }
    }
    println!("not fixed right, by reason: {reasons:?}");
    println!(
        "\n{radius} m: {right}/{n} right, {wrong} wrong; of the {examined} others, {beaten} have a wrong pose with at least the truth's inliers, {unprovable} have fa_true >= the bound, {ml_wrong} have a wrong pose more likely than the truth"
    );
}

/// The world's generative model of a scan given the pose, as a likelihood ratio per stem
/// against clutter: `1 + gain * sum_j exp(-d_j^2 / (2 s^2))` over the map trees `j` near
/// the stem.
struct Model {
    gain: f64,
    s2: f64,
    /// The expected stems of one map tree in range.
    per_tree: f64,
    radius_m: f64,
}

impl Model {
    fn of(sp: &PointScanParams, missing: f64, extra: f64) -> Model {
        let s2 = MAP_SIGMA_M.powi(2) + sp.stem_sigma_m.powi(2);
        let seen = (1.0 - sp.miss_fraction) * DENSITY / 1e4;
        // A map tree is a real tree with probability 1 / (1 + extra / (1 - missing)).
        let real = (1.0 - missing) / (1.0 - missing + extra);
        let per_tree = (1.0 - sp.miss_fraction) * real;
        // Clutter: false stems plus true stems whose tree the map lacks.
        let clutter = seen * sp.false_fraction / (1.0 - sp.false_fraction) + seen * missing;
        Model { gain: per_tree / (clutter * 2.0 * std::f64::consts::PI * s2), s2, per_tree, radius_m: sp.radius_m }
    }

    /// The Poisson-process log-likelihood ratio: each stem's density ratio, less the
    /// expected stems of the map trees in range.
    fn ll(&self, kd: &TreeIndex, pts: &[[f64; 2]], pose: &Pose2) -> f64 {
        let reach = 4.0 * self.s2.sqrt();
        let expected = self.per_tree * kd.within([pose.e, pose.n], self.radius_m).len() as f64;
        -expected
            + pts
                .iter()
                .map(|&p| {
                    let q = pose.apply(p);
                    let sum: f64 = kd.within(q, reach).iter().map(|&(_, d)| (-d * d / (2.0 * self.s2)).exp()).sum();
                    (1.0 + self.gain * sum).ln()
                })
                .sum::<f64>()
    }

    /// The largest log-likelihood ratio near `start`: coordinate search over shifts of
    /// 0.4 m down to 1 cm and turns of 1 deg down to 0.02 deg.
    fn best_near(&self, kd: &TreeIndex, pts: &[[f64; 2]], start: Pose2) -> f64 {
        let mut pose = start;
        let mut best = self.ll(kd, pts, &pose);
        let (mut step, mut turn) = (0.4, 1f64.to_radians());
        while step > 0.01 {
            let mut moved = false;
            for d in [
                [step, 0.0, 0.0],
                [-step, 0.0, 0.0],
                [0.0, step, 0.0],
                [0.0, -step, 0.0],
                [0.0, 0.0, turn],
                [0.0, 0.0, -turn],
            ] {
                let c = turned(&pose, d, pts);
                let v = self.ll(kd, pts, &c);
                if v > best {
                    (best, pose, moved) = (v, c, true);
                }
            }
            if !moved {
                step /= 2.0;
                turn /= 2.0;
            }
        }
        best
    }
}

/// `pose` shifted by `d[0..2]` and turned by `d[2]` about the scan's centroid.
fn turned(pose: &Pose2, d: [f64; 3], pts: &[[f64; 2]]) -> Pose2 {
    let c = pts.iter().fold([0.0; 2], |a, p| [a[0] + p[0], a[1] + p[1]]);
    let c = [c[0] / pts.len() as f64, c[1] / pts.len() as f64];
    let wc = pose.apply(c);
    let theta = pose.theta + d[2];
    let (s, co) = theta.sin_cos();
    // Keep the centroid's world position, then shift it.
    let e = wc[0] + d[0] - (co * c[0] - s * c[1]);
    let nn = wc[1] + d[1] - (s * c[0] + co * c[1]);
    Pose2::new(e, nn, theta)
}

/// Every box's best and runner-up pose more than 3 m from `truth`, with its inliers:
/// exhaustive consensus (every stem) in 35 m boxes over the map from its corner `lo`.
fn wrong_poses(kd: &TreeIndex, pts: &[[f64; 2]], truth: &Pose2, gate: f64, lo: [f64; 2]) -> Vec<(Pose2, usize)> {
    let p = ConsensusParams { gate_m: gate, max_false_alarm: 1.0, max_stems: 0, ..ConsensusParams::default() };
    let boxes = (SIZE_M / BOX_M).ceil() as usize;
    let mut out = Vec::new();
    for bx in 0..boxes {
        for by in 0..boxes {
            let centre = [lo[0] + (bx as f64 + 0.5) * BOX_M, lo[1] + (by as f64 + 0.5) * BOX_M];
            let region = Region { centre, half_m: BOX_M / 2.0, heading: None };
            let o = consensus::consensus(kd, pts, &region, &p);
            for h in o.selection.best.iter().chain(o.selection.runner_up.iter()) {
                if h.pose.distance(truth) > 3.0 {
                    out.push((h.pose, h.inliers.len()));
                }
            }
        }
    }
    out
}
