//! Fitting the CHM pipeline to labels (`canopus tune crowns` on a canopy height model): on
//! real height models, with a truth canopus did not make (lidR's segmented trees of
//! MixedConifer.laz; ForestTools' variable-window treetops of the Kootenay CHM), the fitted
//! parameters score above the defaults and at least the plain local-maximum filter scored in
//! the same run (above it on MixedConifer), on trees the tuner never saw. On the Kootenay
//! orthophoto the same 30 labels fit the RGB pipeline above its defaults, with and without
//! the CHM's height as a feature of the canopy classifier.

mod common;

use std::ops::Sub;
use std::path::Path;

use canopus::eval::tune::{tune, Fold, Folds, TuneParams, Tuned};
use canopus::io::cloud::read_cloud;
use canopus::io::geotiff::{read_raster, Raster};
use canopus::lidar::canopy::{canopy_height_model, CanopyParams};
use canopus::overhead::{CrownParams, Source};

fn keep_going(_: usize, _: usize) -> bool {
    true
}

/// The tree tops `(easting, northing)` that `scripts/<script> INPUT OUT.csv` writes.
fn tops_by(py: &Path, script: &str, input: &Path) -> Vec<(f64, f64)> {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("tops.csv");
    let script = Path::new(env!("CARGO_MANIFEST_DIR")).join("scripts").join(script);
    let st = std::process::Command::new(py).arg(&script).arg(input).arg(&out).status().unwrap();
    assert!(st.success(), "{} failed", script.display());
    canopus::eval::crowns::read_points(&out).unwrap()
}

/// The trees of one half of the raster (west of its midline, or east when `east_trains`)
/// to tune on, those of the other half held out; each half scored over its own part.
fn halves(r: &Raster, tops: &[(f64, f64)], east_trains: bool) -> Folds {
    let (x0, y1) = r.georef.to_map(0.0, 0.0);
    let (x1, y0) = r.georef.to_map(r.width() as f64, r.height() as f64);
    let mid = 0.5 * (x0 + x1);
    let fold = |east: bool| {
        let truth: Vec<(f64, f64)> = tops.iter().copied().filter(|t| (t.0 >= mid) == east).collect();
        let area = if east { [mid, y0, x1, y1] } else { [x0, y0, mid, y1] };
        Fold { radii: vec![1.5; truth.len()], truth, area }
    };
    Folds { train: fold(east_trains), test: fold(!east_trains), background: Vec::new() }
}

fn report(name: &str, t: &Tuned) {
    let (a, b) = (t.start(), &t.trials[t.best]);
    let l = t.baseline.as_ref().expect("a CHM run has a baseline");
    // The search starts from the baseline's own filter, so it is never behind on train.
    let (f1, as_baseline) = (l.train.f1, &t.trials[1].train);
    assert!(
        (as_baseline.f1 - f1).abs() < 1e-9,
        "{name}: the baseline as parameters scores {} not {f1}",
        as_baseline.f1
    );
    assert!(b.train.f1 >= f1);
    eprintln!(
        "{name}: {} settings; held-out F1: defaults {:.3}, fitted {:.3} (train {:.3} -> {:.3}), \
         local maxima within {} m {:.3} (train {:.3}); kept start {}",
        t.trials.len(),
        a.test.f1,
        b.test.f1,
        a.train.f1,
        b.train.f1,
        l.radius_m,
        l.test.f1,
        l.train.f1,
        t.kept_start
    );
}

#[test]
fn mixed_conifer_chm_fitted_to_one_half_beats_the_local_maximum_filter_on_the_other() {
    let Some(laz) = common::data_file("lidR/MixedConifer.laz") else { return };
    let Some(py) = common::python_with("laspy") else { return };
    let tops = tops_by(&py, "las_tree_tops.py", &laz);
    let r = canopy_height_model(&read_cloud(&laz).unwrap(), &laz, None, &CanopyParams::default()).unwrap();
    for east_trains in [false, true] {
        let folds = halves(&r, &tops, east_trains);
        let tp = TuneParams { budget: 200, max_dist_m: 1.5, ..TuneParams::default() };
        let start = CrownParams { source: Source::Chm, ..CrownParams::default() };
        let t = tune(&r, &folds, &start, &tp, &keep_going).unwrap();
        report(if east_trains { "MixedConifer, east to west" } else { "MixedConifer, west to east" }, &t);
        let chosen = if t.kept_start { t.start() } else { &t.trials[t.best] };
        assert!(chosen.test.f1 >= t.start().test.f1);
        let l = t.baseline.as_ref().unwrap();
        assert!(chosen.test.f1 > l.test.f1, "fitted {:.3} <= local maxima {:.3}", chosen.test.f1, l.test.f1);
    }
}

/// The `n` tops nearest the centre of the west half, all of them inside the box they span
/// (every crown of the labelled area labelled), as the train fold; the east half held out.
fn box_of_labels(r: &Raster, tops: &[(f64, f64)], n: usize) -> Folds {
    let all = halves(r, tops, false);
    let [x0, y0, x1, y1] = all.train.area;
    let (cx, cy) = (0.5 * (x0 + x1), 0.5 * (y0 + y1));
    let mut near = all.train.truth.clone();
    near.sort_by(|a, b| (a.0 - cx).abs().max((a.1 - cy).abs()).total_cmp(&(b.0 - cx).abs().max((b.1 - cy).abs())));
    let half = near[n - 1].0.sub(cx).abs().max(near[n - 1].1.sub(cy).abs()) + 1e-6;
    let area = [cx - half, cy - half, cx + half, cy + half];
    let truth: Vec<(f64, f64)> =
        near.into_iter().filter(|t| t.0 >= area[0] && t.0 < area[2] && t.1 >= area[1] && t.1 < area[3]).collect();
    Folds { train: Fold { radii: vec![1.5; truth.len()], truth, area }, test: all.test, background: Vec::new() }
}

#[test]
fn kootenay_thirty_labels_in_the_west_fit_the_orthophoto_and_the_chm_for_the_east() {
    let Some(chm) = common::data_file("ForestTools/kootenayCHM.tif") else { return };
    let Some(ortho) = common::data_file("ForestTools/kootenayOrtho.tif") else { return };
    let Some(py) = common::python_with("tifffile") else { return };
    let tops = tops_by(&py, "chm_treetops.py", &chm);
    let (c, o) = (read_raster(&chm).unwrap(), read_raster(&ortho).unwrap());
    let folds = box_of_labels(&c, &tops, 30);
    eprintln!(
        "Kootenay: {} labels in {:?}, {} tops east",
        folds.train.truth.len(),
        folds.train.area,
        folds.test.truth.len()
    );
    let tp = TuneParams { budget: 200, max_dist_m: 1.5, ..TuneParams::default() };
    let t = tune(&c, &folds, &CrownParams { source: Source::Chm, ..CrownParams::default() }, &tp, &keep_going).unwrap();
    report("Kootenay CHM", &t);
    let chosen = if t.kept_start { t.start() } else { &t.trials[t.best] };
    let l = t.baseline.as_ref().unwrap();
    // 30 labels rarely separate the pipeline from the filter it starts at: at least a tie.
    assert!(chosen.test.f1 > t.start().test.f1 && chosen.test.f1 >= l.test.f1, "CHM fitted {:.3}", chosen.test.f1);
    // The orthophoto of the same grid, from the same 30 labels, against the CHM's treetops.
    // (budget 80: some settings of this 0.5 m image take a second each in the dev profile)
    let t = tune(&o, &folds, &CrownParams::default(), &TuneParams { budget: 80, ..tp }, &keep_going).unwrap();
    let (a, b) = (t.start(), &t.trials[t.best]);
    eprintln!(
        "Kootenay RGB: held-out F1 defaults {:.3}, fitted {:.3} ({}); kept start {}",
        a.test.f1,
        b.test.f1,
        if b.params.green.model.is_some() { "classifier" } else { b.params.green.index.name() },
        t.kept_start
    );
    assert!(!t.kept_start && b.test.f1 > a.test.f1, "RGB fitted {:.3} <= defaults {:.3}", b.test.f1, a.test.f1);
    // The orthophoto with its CHM beside it: the canopy classifier also reads the height.
    let oh = o.with_height(&c).unwrap();
    let th = tune(&oh, &folds, &CrownParams::default(), &TuneParams { budget: 80, ..tp }, &keep_going).unwrap();
    let bh = &th.trials[th.best];
    let reads_height = |t: &canopus::eval::tune::Trial| t.params.green.model.as_ref().is_some_and(|m| m.uses_height());
    let best_height = th.trials.iter().filter(|t| reads_height(t)).max_by(|x, y| x.train.f1.total_cmp(&y.train.f1));
    eprintln!(
        "Kootenay RGB + CHM height: held-out F1 defaults {:.3}, fitted {:.3} ({}), best classifier with height {:.3} \
         (train {:.3}); kept start {}",
        th.start().test.f1,
        bh.test.f1,
        if reads_height(bh) { "classifier+height" } else { "no height" },
        best_height.map_or(f64::NAN, |t| t.test.f1),
        best_height.map_or(f64::NAN, |t| t.train.f1),
        th.kept_start
    );
    assert!(best_height.is_some(), "no setting read the height");
    assert!(!th.kept_start && bh.test.f1 > th.start().test.f1);
}
