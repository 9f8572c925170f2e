//! Rates of the matchers on synthetic worlds built here (Poisson forests, noisy overhead
//! maps, scans with missed and false stems), asserted over many random poses.

use canopus::eval::fixes::FixTally;
use canopus::eval::metrics;
use canopus::matching::geom::Pose2;
use canopus::matching::synth::{self, Layout, PointScanParams, PointWorld};
use canopus::matching::{Fix, Localizer, MatchParams, Mode, Prior, Status};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

/// Trees per hectare of the test worlds.
const DENSITY: f64 = 350.0;
/// The 1 km2 map: trees missing from it, and false map trees (of the true count).
const MAP_MISSING: f64 = 0.15;
const MAP_FALSE: f64 = 0.10;
/// Trees per hectare of the thesis-like comparison worlds.
const THESIS_DENSITIES: [f64; 2] = [120.0, 200.0];
/// Paths per density of the thesis-like comparison.
const THESIS_PATHS: usize = 10;
/// Poses per path (0.5 m apart) of the thesis-like comparison.
const THESIS_PATH_POSES: usize = 60;
/// Scan radius of the thesis-like comparison, metres.
const THESIS_RADIUS_M: f64 = 25.0;
/// Poses are at least this far inside the world edge, metres.
const MARGIN_M: f64 = 20.0;
/// A fix farther than this from the truth is wrong, metres.
const WRONG_M: f64 = 2.0;

fn err(f: &Fix, s: &synth::PointScan) -> f64 {
    f.pose().map_or(f64::NAN, |p| p.distance(&s.pose))
}

/// A prior within `max_off` metres of the truth, with a heading within +-20 deg.
fn prior_near(s: &synth::PointScan, max_off: f64, rng: &mut ChaCha8Rng) -> Prior {
    let a = rng.gen::<f64>() * std::f64::consts::TAU;
    let r = max_off * rng.gen::<f64>();
    let heading = s.pose.theta.to_degrees() + rng.gen_range(-20.0..20.0);
    Prior::new(s.pose.e + r * a.cos(), s.pose.n + r * a.sin(), Some(heading))
}

struct Tally {
    n: usize,
    fixes: usize,
    within_1m: usize,
    wrong_fix: usize,
    sq_err: f64,
    sq_bound: f64,
    /// Position error of every fix, metres.
    errors: Vec<f64>,
}

impl Tally {
    fn new() -> Tally {
        Tally { n: 0, fixes: 0, within_1m: 0, wrong_fix: 0, sq_err: 0.0, sq_bound: 0.0, errors: Vec::new() }
    }
    fn add(&mut self, f: &Fix, s: &synth::PointScan, sigma_radial: f64) {
        self.n += 1;
        if f.status != Status::Fix {
            return;
        }
        let e = err(f, s);
        self.fixes += 1;
        self.within_1m += usize::from(e < 1.0);
        self.wrong_fix += usize::from(e >= WRONG_M);
        self.sq_err += e * e;
        self.errors.push(e);
        self.sq_bound += sigma_radial * sigma_radial / f.matched.max(1) as f64;
    }
    fn rmse(&self) -> f64 {
        (self.sq_err / self.fixes.max(1) as f64).sqrt()
    }
    fn bound(&self) -> f64 {
        (self.sq_bound / self.fixes.max(1) as f64).sqrt()
    }
    fn print(&self, name: &str) {
        eprintln!(
            "{name}: n={} fixes={} within1m={} wrong_fix={} rmse={:.3} bound={:.3}",
            self.n,
            self.fixes,
            self.within_1m,
            self.wrong_fix,
            self.rmse(),
            self.bound()
        );
    }
}

fn global_rates(w: &PointWorld, n: usize, radius_m: f64, seed: u64) -> Tally {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let loc = Localizer::new(&w.map, &MatchParams::default()).unwrap();
    let sp = PointScanParams { radius_m, ..PointScanParams::default() };
    let mut t = Tally::new();
    // By stem count (8-15, 16-23, 24+): [scans, correct fixes].
    let mut by_n = [[0usize; 2]; 3];
    for s in scans(w, n, &sp, 8, &mut rng) {
        let f = loc.localize(&s.stems, None);
        assert_eq!(f.mode, Mode::Global);
        t.add(&f, &s, 0.3 * std::f64::consts::SQRT_2);
        let b = &mut by_n[(s.stems.stems.len() / 8 - 1).min(2)];
        b[0] += 1;
        b[1] += usize::from(f.status == Status::Fix && err(&f, &s) < WRONG_M);
        if f.status != Status::Fix && s.stems.stems.len() >= 24 {
            let true_stems = s.tree.iter().filter(|t| t.is_some()).count();
            eprintln!(
                "  no fix: {} stems ({true_stems} true), best {} inliers, false alarm {:?}",
                s.stems.stems.len(),
                f.matched,
                f.false_alarm
            );
        }
    }
    eprintln!("r {radius_m}: correct by stem count 8-15 {:?}, 16-23 {:?}, 24+ {:?}", by_n[0], by_n[1], by_n[2]);
    t
}

fn scans(
    w: &PointWorld,
    n: usize,
    sp: &PointScanParams,
    min_stems: usize,
    rng: &mut ChaCha8Rng,
) -> Vec<synth::PointScan> {
    let mut v = Vec::new();
    while v.len() < n {
        let pose = synth::random_pose(w, MARGIN_M, rng);
        let s = synth::scan(w, pose, sp, rng);
        if s.stems.stems.len() >= min_stems {
            v.push(s);
        }
    }
    v
}

#[test]
fn consensus_is_within_1m_at_least_95_percent_on_300m_world() {
    let mut rng = ChaCha8Rng::seed_from_u64(7);
    let w = synth::world([300.0, 300.0], DENSITY, 0.3, &mut rng);
    let loc = Localizer::new(&w.map, &MatchParams::default()).unwrap();
    let mut t = Tally::new();
    for s in scans(&w, 200, &PointScanParams::default(), 4, &mut rng) {
        let prior = prior_near(&s, 12.0, &mut rng);
        let f = loc.localize(&s.stems, Some(&prior));
        t.add(&f, &s, 0.3 * std::f64::consts::SQRT_2);
    }
    t.print("consensus 300m sigma0.3");
    // The averaging bound: RMSE within 1.2x of sigma_map / sqrt(n_matched).
    assert!(t.rmse() <= 1.2 * t.bound(), "rmse {} vs bound {}", t.rmse(), t.bound());
    assert!(t.within_1m as f64 >= 0.95 * t.n as f64);
    assert!(t.wrong_fix as f64 <= 0.01 * t.n as f64);
}

#[test]
fn global_on_300m_world_20m_scans_is_right_or_honest() {
    let mut rng = ChaCha8Rng::seed_from_u64(11);
    let w = synth::world([300.0, 300.0], DENSITY, 0.3, &mut rng);
    let t = global_rates(&w, 200, 20.0, 12);
    t.print("global 300m r20");
    let correct = t.fixes - t.wrong_fix;
    assert!(correct as f64 >= 0.95 * t.n as f64, "correct {correct} of {}", t.n);
    assert!(t.wrong_fix as f64 <= 0.01 * t.n as f64);
}

#[test]
fn global_gives_honest_no_fix_on_3_and_4_stem_scans() {
    let mut rng = ChaCha8Rng::seed_from_u64(5);
    let w = synth::world([300.0, 300.0], DENSITY, 0.3, &mut rng);
    let loc = Localizer::new(&w.map, &MatchParams::default()).unwrap();
    let sp = PointScanParams { false_fraction: 0.0, miss_fraction: 0.0, ..PointScanParams::default() };
    let mut statuses = Vec::new();
    for k in 0..100 {
        let pose = synth::random_pose(&w, MARGIN_M, &mut rng);
        let mut s = synth::scan(&w, pose, &sp, &mut rng);
        s.stems.stems.truncate(3 + k % 2);
        let f = loc.localize(&s.stems, None);
        statuses.push(f.status);
        assert_ne!(f.status, Status::Fix, "a 3-4 stem scan must not give a confident fix: {f:?}");
    }
    assert!(statuses.contains(&Status::TooFew) && statuses.contains(&Status::NoFix));
}

/// Thesis mode vs consensus at the thesis's map error (2.1 m RMS per tree, i.e. 1.485 m per
/// axis), in stands sparser than the other tests (`THESIS_DENSITIES`), since at 350 trees/ha a
/// 2.1 m map error is as large as the tree spacing and no matcher can tell trees apart. As in
/// the thesis's ch. 6, a robot drives paths (`THESIS_PATHS` straight paths of
/// `THESIS_PATH_POSES` poses 0.5 m apart) and is localized at every pose with at least 8 stems,
/// from a prior within 8 m and 20 deg (a dead-reckoned guess); both modes search the thesis's
/// 35 m box and +-40 deg. Forced to answer (`max_false_alarm = 1`, the thesis's rule), thesis
/// mode lands around the thesis's 2 m; with its density test it answers less and is wrong
/// (> 2 m off, the tally's rule) in at most 1 % of its fixes. Consensus answers only what
/// passes its false-alarm test, and those fixes must be within 1.0 m RMSE; forced to answer
/// every pose, it is printed for comparison. Table 9 (per path and over all) is printed for
/// each.
#[test]
fn thesis_vs_consensus_at_2_1m_map_error() {
    for (k, density) in THESIS_DENSITIES.into_iter().enumerate() {
        let all = thesis_vs_consensus(density, 21 + k as u64);
        let names = ["thesis forced", "thesis", "consensus", "consensus forced"];
        for (name, t) in names.iter().zip(&all) {
            eprintln!("Table 9, {name}, 2.1 m map error, {density} trees/ha:\n{}", table9(t));
            merged(t).print(&format!("{name} {density}/ha"));
        }
        let [th_forced, th, co, forced] = all.map(|paths| merged(&paths));
        assert_eq!(th_forced.fixes, th_forced.n, "forced, thesis mode always gives an estimate");
        assert_eq!(forced.fixes, forced.n, "with max_false_alarm = 1 consensus always answers");
        let rmse = th_forced.rmse();
        assert!(rmse > 1.0 && rmse < 4.0, "{density}/ha: thesis rmse {rmse} is not around 2 m");
        assert!(
            th.wrong_fix as f64 <= 0.01 * th.fixes as f64,
            "{density}/ha: thesis {} wrong of {}",
            th.wrong_fix,
            th.fixes
        );
        assert!(th.fixes < th.n && th.fixes > 0, "{density}/ha: the thesis test passed {} of {}", th.fixes, th.n);
        assert!(co.rmse() <= 1.0, "{density}/ha: consensus rmse {}", co.rmse());
        assert!(co.wrong_fix as f64 <= 0.01 * co.fixes as f64, "{density}/ha: {} wrong fixes", co.wrong_fix);
        assert!(co.fixes as f64 >= 0.4 * co.n as f64, "{density}/ha: consensus fixed {} of {}", co.fixes, co.n);
    }
}

/// Per-path tallies of (thesis forced to answer, thesis, consensus, consensus forced to
/// answer) on a world at `density` with the thesis's map error; see
/// [`thesis_vs_consensus_at_2_1m_map_error`].
fn thesis_vs_consensus(density: f64, seed: u64) -> [Vec<Tally>; 4] {
    let sigma_axis = 2.1 / std::f64::consts::SQRT_2;
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let w = synth::world([300.0, 300.0], density, sigma_axis, &mut rng);
    let mut p = MatchParams::default();
    p.consensus.gate_m = 3.0;
    p.consensus.max_heading_dev_deg = p.thesis.heading_range_deg;
    let loc = Localizer::new(&w.map, &p).unwrap();
    p.consensus.max_false_alarm = 1.0;
    p.thesis.max_false_alarm = 1.0;
    let forced_loc = Localizer::new(&w.map, &p).unwrap();
    let sp = PointScanParams {
        radius_m: THESIS_RADIUS_M,
        miss_fraction: 0.2,
        false_fraction: 0.1,
        ..PointScanParams::default()
    };
    let mut out: [Vec<Tally>; 4] = Default::default();
    for _ in 0..THESIS_PATHS {
        let mut t = [Tally::new(), Tally::new(), Tally::new(), Tally::new()];
        for pose in straight_path(&w, &mut rng) {
            let s = synth::scan(&w, pose, &sp, &mut rng);
            if s.stems.stems.len() < 8 {
                continue;
            }
            let prior = prior_near(&s, 8.0, &mut rng);
            t[0].add(&forced_loc.localize_with(&s.stems, Some(&prior), Mode::Thesis), &s, 2.1);
            t[1].add(&loc.localize_with(&s.stems, Some(&prior), Mode::Thesis), &s, 2.1);
            t[2].add(&loc.localize_with(&s.stems, Some(&prior), Mode::Consensus), &s, 2.1);
            t[3].add(&forced_loc.localize_with(&s.stems, Some(&prior), Mode::Consensus), &s, 2.1);
        }
        for (o, t) in out.iter_mut().zip(t) {
            o.push(t);
        }
    }
    out
}
/// `THESIS_PATH_POSES` poses 0.5 m apart on a straight line in a random direction, heading
/// along it, starting at a random pose far enough inside the world.
fn straight_path(w: &PointWorld, rng: &mut ChaCha8Rng) -> Vec<Pose2> {
    let length = 0.5 * THESIS_PATH_POSES as f64;
    let start = synth::random_pose(w, MARGIN_M + length, rng);
    let (c, s) = (start.theta.cos(), start.theta.sin());
    (0..THESIS_PATH_POSES)
        .map(|k| Pose2::new(start.e + 0.5 * k as f64 * c, start.n + 0.5 * k as f64 * s, start.theta))
        .collect()
}

/// All paths' tallies as one.
fn merged(paths: &[Tally]) -> Tally {
    let mut t = Tally::new();
    for p in paths {
        t.n += p.n;
        t.fixes += p.fixes;
        t.within_1m += p.within_1m;
        t.wrong_fix += p.wrong_fix;
        t.sq_err += p.sq_err;
        t.sq_bound += p.sq_bound;
        t.errors.extend(&p.errors);
    }
    t
}

/// Table 9 of the paths and of all: poses, fixes, mean, std, RMSE, p95 and max error.
fn table9(paths: &[Tally]) -> String {
    let row = |name: String, t: &Tally| {
        let e = &t.errors;
        format!(
            "{name:>6} {:>5} {:>5} {:>7.2} {:>7.2} {:>7.2} {:>7.2} {:>7.2}\n",
            t.n,
            t.fixes,
            metrics::mean(e),
            metrics::std_sample(e),
            metrics::rms(e),
            metrics::percentile(e, 95.0),
            e.iter().copied().fold(0.0, f64::max)
        )
    };
    let mut s = format!(
        "{:>6} {:>5} {:>5} {:>7} {:>7} {:>7} {:>7} {:>7}\n",
        "path", "poses", "fixes", "mean", "std", "rmse", "p95", "max"
    );
    for (i, t) in paths.iter().enumerate() {
        s += &row(format!("{}", i + 1), t);
    }
    s + &row("all".into(), &merged(paths))
}

/// The acceptance setting: 1 km2, 350 trees/ha, 0.3 m map noise, 15 % of the trees
/// missing from the map and 10 % false map trees, 30 % missed and 30 % false stems, at least
/// 8 stems. 1000 random poses with 20 m scans: at most 0.1 % confident wrong and at least 93 %
/// correct (measured 943/1000, 0 wrong; the 99 % the issue quotes was measured on the map
/// without its errors). 15 m scans (300 poses): no confident wrong fix; many
/// hold too few true stems for a count test to take them anywhere in 1 km2 (BENCHMARKS.md),
/// so only 45 % correct is asserted (measured 146/300): under the world's own generative model
/// a wrong pose is more likely than the truth in at least 4 % of them, which bounds any rule
/// near 96 % (BENCHMARKS.md). The same world's map without its errors, 20 m scans (1000
/// poses): the 99 % (measured 990/1000, 0 wrong). Rates by stem count and every
/// miss are printed.
#[test]
#[ignore = "slow: 2300 global fixes on a 1 km2 map (about 3-4 min in the dev profile)"]
fn global_on_1km2_world() {
    let mut rng = ChaCha8Rng::seed_from_u64(1);
    let clean = synth::world([1000.0, 1000.0], DENSITY, 0.3, &mut rng);
    let w = synth::with_map_errors(clean.clone(), MAP_MISSING, MAP_FALSE, &mut rng);
    let cases = [
        (&w, "map errors", 20.0, 1000, 0.93),
        (&w, "map errors", 15.0, 300, 0.45),
        (&clean, "clean map", 20.0, 1000, 0.99),
    ];
    for (world, name, radius, n, min_correct) in cases {
        let t = global_rates(world, n, radius, 2);
        t.print(&format!("global 1km2 {name} r{radius}"));
        let correct = t.fixes - t.wrong_fix;
        assert!(correct as f64 >= min_correct * t.n as f64, "r {radius}: correct {correct} of {}", t.n);
        assert!((t.wrong_fix as f64) <= 0.001 * t.n as f64, "r {radius}: {} confident wrong", t.wrong_fix);
    }
}

/// The wrong-fix table's synthetic rows, a few cells of it (the release example
/// `wrong_fix_table` runs 1000 trials in each of 24): 300 m maps in clumps and in planted rows,
/// 20 m scans, 30 % missed. No confident wrong fix in any cell; in clumps many scans still
/// get a fix, while rows repeat and only refusals are honest there.
#[test]
fn global_on_clumped_and_row_maps_is_never_confidently_wrong() {
    let cells = [
        (Layout::Clumped, 200.0, 0.0),
        (Layout::Clumped, 500.0, 0.25),
        (Layout::Clumped, 1500.0, 0.25),
        (Layout::Rows, 200.0, 0.0),
        (Layout::Rows, 1000.0, 0.25),
    ];
    for (k, (layout, density, false_fraction)) in cells.into_iter().enumerate() {
        let mut rng = ChaCha8Rng::seed_from_u64(40 + k as u64);
        let w = synth::world_laid_out(layout, [300.0, 300.0], density, 0.3, &mut rng);
        let loc = Localizer::new(&w.map, &MatchParams::default()).unwrap();
        let sp = PointScanParams { radius_m: 20.0, false_fraction, ..PointScanParams::default() };
        let mut t = FixTally::default();
        for s in scans(&w, 30, &sp, 8, &mut rng) {
            t.add(&loc.localize(&s.stems, None), &s.pose);
        }
        eprintln!("{} {density}/ha, {false_fraction} false: {t:?}", layout.as_str());
        assert_eq!(t.wrong, 0, "{} at {density}/ha: confident wrong fixes", layout.as_str());
        if layout == Layout::Clumped {
            assert!(t.right >= 6, "{} at {density}/ha: only {} of 30 right", layout.as_str(), t.right);
        }
    }
}
