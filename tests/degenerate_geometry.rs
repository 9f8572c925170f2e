//! Degenerate geometry swept with proptest, through every matcher mode (the thesis's grid of
//! ICP starts, consensus with a prior, and prior-free global): collinear stems on a row of
//! trees, stems within 1 m, stems all at one point, a map of identical trees, a map with every
//! row repeated, and a forest at UTM northing 10^7 seen through f32 sensor coordinates.
//!
//! No mode may return NaN, a fix with a missing field, or a fix where the input holds no
//! unique pose; where the input does hold one (repeated rows, huge coordinates) a fix must be
//! the truth.

use canopus::matching::Mode;
use canopus::{Constellation, Fix, Localizer, MapTree, MatchParams, Pose2, Prior, Status, Stem, StemMap};
use proptest::prelude::*;

const MODES: [Mode; 3] = [Mode::Thesis, Mode::Consensus, Mode::Global];

/// A random forest of `n` trees in a `size` m square at (`e0`, `n0`).
fn forest(seed: u64, n: usize, size: f64, e0: f64, n0: f64) -> Vec<MapTree> {
    let mut s = seed.wrapping_mul(0x9e37_79b9_7f4a_7c15) | 1;
    let mut next = move || {
        s ^= s << 13;
        s ^= s >> 7;
        s ^= s << 17;
        (s >> 11) as f64 / (1u64 << 53) as f64
    };
    (0..n).map(|_| MapTree::at(e0 + size * next(), n0 + size * next())).collect()
}

/// The trees within `radius` of `truth`, in the robot frame.
fn scan_of(trees: &[MapTree], truth: &Pose2, radius: f64) -> StemMap {
    let near = trees.iter().filter(|t| (t.easting - truth.e).hypot(t.northing - truth.n) < radius);
    let stems = near.map(|t| truth.inverse_apply([t.easting, t.northing])).map(|l| Stem::at(l[0], l[1])).collect();
    StemMap { stems }
}

fn stems_at(pts: &[[f64; 2]]) -> StemMap {
    StemMap { stems: pts.iter().map(|p| Stem::at(p[0], p[1])).collect() }
}

/// A fix has every field finite; any other answer has no position.
fn well_formed(f: &Fix) -> Result<(), String> {
    let finite = |v: Option<f64>| v.is_some_and(f64::is_finite);
    if f.status == Status::Fix {
        let cov = f.covariance.is_some_and(|c| c.iter().flatten().all(|v| v.is_finite()));
        let ok = finite(f.easting) && finite(f.northing) && finite(f.heading_deg) && finite(f.rmse_m) && cov;
        ok.then_some(()).ok_or(format!("a fix with a missing or non-finite field: {f:?}"))
    } else if f.easting.is_some() || f.northing.is_some() || f.heading_deg.is_some() {
        Err(format!("no fix, yet a position: {f:?}"))
    } else if f.quality.is_nan() || f.runner_up_ratio.is_nan() {
        Err(format!("NaN in the scores: {f:?}"))
    } else {
        Ok(())
    }
}

/// Every mode's answer for `stems` on `map` (the thesis and consensus from `prior`); `None`
/// when the map is refused with an error (a clear answer too).
fn answers(map: &Constellation, stems: &StemMap, prior: &Prior) -> Option<Vec<Fix>> {
    let loc = Localizer::new(map, &MatchParams::default()).ok()?;
    Some(MODES.iter().map(|&m| loc.localize_with(stems, (m != Mode::Global).then_some(prior), m)).collect())
}

/// Every answer is well formed and none is a fix.
fn no_fix_anywhere(map: &Constellation, stems: &StemMap, prior: &Prior) -> Result<(), TestCaseError> {
    let fixes = answers(map, stems, prior).unwrap_or_default();
    for f in &fixes {
        well_formed(f).map_err(TestCaseError::fail)?;
    }
    let fixed: Vec<String> =
        fixes.iter().filter(|f| f.status == Status::Fix).map(|f| format!("{:?}: {f}", f.mode)).collect();
    prop_assert!(fixed.is_empty(), "fixed degenerate input: {}", fixed.join("; "));
    Ok(())
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(64))]

    /// Stems on a line, seen on a regular row of trees: every shift by the spacing (and the
    /// half turn) fits as well as the truth.
    #[test]
    fn collinear_stems_on_a_row_of_trees_give_no_fix(
        spacing in 3.0f64..8.0, dir in 0.0f64..std::f64::consts::PI, at in 10usize..40,
        heading in -3.1f64..3.1, offset in -1.0f64..1.0,
    ) {
        let (c, s) = (dir.cos(), dir.sin());
        let trees: Vec<MapTree> =
            (0..60).map(|i| MapTree::at(600_000.0 + i as f64 * spacing * c, 4_000_000.0 + i as f64 * spacing * s)).collect();
        let t = &trees[at];
        let truth = Pose2::new(t.easting - offset * s, t.northing + offset * c, heading);
        let map = Constellation { crs: None, trees: trees.clone() };
        let prior = Prior::new(truth.e + 2.0, truth.n - 1.0, Some(heading.to_degrees() + 10.0));
        no_fix_anywhere(&map, &scan_of(&trees, &truth, 20.0), &prior)?;
    }

    /// A scan whose stems all lie within 1 m of each other matches nothing in a forest.
    #[test]
    fn stems_within_one_metre_give_no_fix(seed in 1u64..10_000, k in 3usize..12, cx in 2.0f64..10.0) {
        let trees = forest(seed, 150, 80.0, 500_000.0, 5_000_000.0);
        let pts: Vec<[f64; 2]> = forest(seed + 7, k, 1.0, cx, -0.5).iter().map(|t| [t.easting, t.northing]).collect();
        let map = Constellation { crs: None, trees };
        no_fix_anywhere(&map, &stems_at(&pts), &Prior::new(500_040.0, 5_000_040.0, Some(30.0)))?;
    }

    /// Stems all at one point (a detector gone wrong) give no fix and no NaN.
    #[test]
    fn stems_all_at_one_point_give_no_fix(seed in 1u64..10_000, k in 1usize..12, x in -10.0f64..10.0, y in -10.0f64..10.0) {
        let map = Constellation { crs: None, trees: forest(seed, 150, 80.0, 500_000.0, 5_000_000.0) };
        no_fix_anywhere(&map, &stems_at(&vec![[x, y]; k]), &Prior::new(500_040.0, 5_000_040.0, None))?;
    }

    /// A map whose trees all stand at one point is refused or gives no fix.
    #[test]
    fn a_map_of_identical_trees_gives_no_fix(n in 1usize..60, k in 1usize..10, spread in 0.0f64..6.0) {
        let map = Constellation { crs: None, trees: vec![MapTree::at(500_000.0, 5_000_000.0); n] };
        let pts: Vec<[f64; 2]> = (0..k).map(|i| [spread * (i as f64).cos(), spread * (i as f64).sin()]).collect();
        no_fix_anywhere(&map, &stems_at(&pts), &Prior::new(500_000.0, 5_000_000.0, Some(0.0)))?;
    }

    /// Every row of the map written twice: a fix, where one comes, is the truth.
    #[test]
    fn a_map_with_repeated_rows_fixes_only_at_the_truth(seed in 1u64..10_000, px in 25.0f64..55.0, py in 25.0f64..55.0, heading in -3.1f64..3.1) {
        let trees = forest(seed, 150, 80.0, 500_000.0, 5_000_000.0);
        let truth = Pose2::new(500_000.0 + px, 5_000_000.0 + py, heading);
        let stems = scan_of(&trees, &truth, 15.0);
        let doubled: Vec<MapTree> = trees.iter().flat_map(|t| [*t, *t]).collect();
        let map = Constellation { crs: None, trees: doubled };
        let prior = Prior::new(truth.e + 3.0, truth.n - 2.0, Some(heading.to_degrees() - 10.0));
        for f in answers(&map, &stems, &prior).unwrap_or_default() {
            well_formed(&f).map_err(TestCaseError::fail)?;
            if let Some(p) = f.pose() {
                prop_assert!(p.distance(&truth) < 0.05 && p.heading_diff(&truth) < 0.01, "{:?}: {f} vs {truth:?}", f.mode);
            }
        }
    }

    /// A forest at UTM northing 10^7, its stems given as f32 (as a sensor driver gives them),
    /// answers as the same forest near the origin of its zone: the same status in every
    /// mode, and fixes at the same pose to the centimetre, so no stage loses the coordinates
    /// to f32 or to cancellation.
    #[test]
    fn a_forest_at_northing_ten_million_is_fixed_as_near_the_origin(seed in 1u64..10_000, px in 25.0f64..55.0, py in 25.0f64..55.0, heading in -3.1f64..3.1) {
        let at = |e0: f64, n0: f64| {
            let trees = forest(seed, 150, 80.0, e0, n0);
            let truth = Pose2::new(e0 + px, n0 + py, heading);
            let mut stems = scan_of(&trees, &truth, 15.0);
            stems.stems.iter_mut().for_each(|s| *s = Stem::at(f64::from(s.x as f32), f64::from(s.y as f32)));
            let prior = Prior::new(truth.e + 3.0, truth.n - 2.0, Some(heading.to_degrees() - 10.0));
            let fixes = answers(&Constellation { crs: None, trees }, &stems, &prior).expect("the map is valid");
            (truth, fixes)
        };
        let (near, far) = (at(1_000.0, 1_000.0), at(833_000.0, 9_999_900.0));
        for (a, b) in near.1.iter().zip(&far.1) {
            well_formed(b).map_err(TestCaseError::fail)?;
            prop_assert_eq!(a.status, b.status, "{:?}: {} near the origin, {} at 10^7", a.mode, a, b);
            if let (Some(pa), Some(pb)) = (a.pose(), b.pose()) {
                let (da, db) = ([pa.e - near.0.e, pa.n - near.0.n], [pb.e - far.0.e, pb.n - far.0.n]);
                prop_assert!((da[0] - db[0]).hypot(da[1] - db[1]) < 0.01, "{:?}: {da:?} vs {db:?}", a.mode);
                prop_assert!(pb.distance(&far.0) < 0.01 || a.mode == Mode::Thesis, "{:?}: {} m off", b.mode, pb.distance(&far.0));
            }
        }
    }
}
