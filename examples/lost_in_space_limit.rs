//! How much a lost-in-space scan can say: on the 1 km2 world (350 trees/ha, 0.3 m
//! map noise, 15 % of trees missing from the map, 10 % false map trees; scans of the trees
//! within `R` m, 30 % missed, false stems 30 % of the true count, at least 8 stems), every
//! scan that global mode does not fix right is examined against the truth:
//!
//! - `k_true`: the inliers of the true pose refined at the global gate;
//! - `fa_true`: the false-alarm probability of those inliers over the whole map's distinct
//!   poses (the density model of `matching::verify` at the truth): what even a search that
//!   found the true pose would have to report;
//! - `k_wrong`: the most inliers any pose more than 3 m from the truth collects, found by an
//!   exhaustive consensus search (every stem, every heading) over the whole map in 35 m
//!   boxes.
//!
//! A scan whose best wrong pose holds at least as many stems as the truth cannot be told
//! from chance by counting matched stems; one whose `fa_true` is above the acceptance bound
//! cannot be accepted without accepting chance at the same rate.
//!
//! `cargo run --release --example lost_in_space_limit [RADIUS_M] [SCANS]` (defaults 15, 300:
//! the scans of `tests/matching_world.rs`).
use canopus::matching::consensus::{self, ConsensusParams, Region};
use canopus::matching::geom::Pose2;
use canopus::matching::kd::TreeIndex;
use canopus::matching::synth::{self, ScanParams};
use canopus::matching::verify::{chance_probability, false_alarm, refine};
use canopus::matching::{Localizer, MatchParams, Status};
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;

const SIZE_M: f64 = 1000.0;
const DENSITY: f64 = 350.0;
const MARGIN_M: f64 = 20.0;
const BOX_M: f64 = 35.0;

fn main() {
    let mut args = std::env::args().skip(1);
    let radius: f64 = args.next().map_or(15.0, |a| a.parse().expect("RADIUS_M: a number"));
    let n: usize = args.next().map_or(300, |a| a.parse().expect("SCANS: a number"));
    let mut rng = ChaCha8Rng::seed_from_u64(1);
    let w = synth::world([SIZE_M, SIZE_M], DENSITY, 0.3, &mut rng);
    let loc = Localizer::new(&w.map, &MatchParams::default());
    let gate = loc.global_params().gate_m;
    let kd = TreeIndex::new(w.map.trees.iter().map(|t| [t.easting, t.northing]).collect());
    // The world's south-west corner in map coordinates.
    let lo = kd.points().iter().fold([f64::INFINITY; 2], |a, p| [a[0].min(p[0]), a[1].min(p[1])]);
    let mut rng = ChaCha8Rng::seed_from_u64(2);
    let sp = ScanParams { radius_m: radius, ..ScanParams::default() };
    let (mut right, mut examined) = (0, 0);
    let (mut beaten, mut unprovable, mut both) = (0, 0, 0);
    println!("{radius} m scans, global gate {gate:.2} m");
    println!("| stems | true stems | k_true | fa_true | k_wrong | fix |");
    println!("|---|---|---|---|---|---|");
    let mut done = 0;
    while done < n {
        let pose = synth::random_pose(&w, MARGIN_M, &mut rng);
        let s = synth::scan(&w, pose, &sp, &mut rng);
        if s.stems.stems.len() < 8 {
            continue;
        }
        done += 1;
        let f = loc.localize(&s.stems, None);
        if f.status == Status::Fix && f.pose().distance(&s.pose) < 2.0 {
            right += 1;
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
        let k_wrong = best_wrong(&kd, &pts, &s.pose, gate, lo);
        let true_stems = s.tree.iter().filter(|t| t.is_some()).count();
        let fix = if f.status == Status::Fix {
            format!("wrong, {:.0} m", f.pose().distance(&s.pose))
        } else {
            f.reason.clone()
        };
        println!("| {} | {true_stems} | {k_true} | {fa_true:.1e} | {k_wrong} | {fix} |", pts.len());
        let b = k_wrong >= k_true;
        let u = fa_true >= MatchParams::default().global.max_false_alarm;
        beaten += usize::from(b);
        unprovable += usize::from(u);
        both += usize::from(b || u);
        if done % 50 == 0 {
            eprintln!("{done} scans");
        }
    }
    println!(
        "\n{radius} m: {right}/{n} right; of the {examined} others, {beaten} have a wrong pose with at least the truth's inliers, {unprovable} have fa_true >= the bound, {both} either"
    );
}

/// The most inliers of any pose more than 3 m from `truth`: exhaustive consensus (every stem)
/// in 35 m boxes over the map from its corner `lo`, each box's best or, when that is the
/// truth, its runner-up.
fn best_wrong(kd: &TreeIndex, pts: &[[f64; 2]], truth: &Pose2, gate: f64, lo: [f64; 2]) -> usize {
    let p = ConsensusParams { gate_m: gate, max_false_alarm: 1.0, max_stems: 0, ..ConsensusParams::default() };
    let boxes = (SIZE_M / BOX_M).ceil() as usize;
    let mut best = 0;
    for bx in 0..boxes {
        for by in 0..boxes {
            let centre = [lo[0] + (bx as f64 + 0.5) * BOX_M, lo[1] + (by as f64 + 0.5) * BOX_M];
            let region = Region { centre, half_m: BOX_M / 2.0, heading: None };
            let out = consensus::consensus(kd, pts, &region, &p);
            for h in out.selection.best.iter().chain(out.selection.runner_up.iter()) {
                if h.pose.distance(truth) > 3.0 {
                    best = best.max(h.inliers.len());
                }
            }
        }
    }
    best
}
