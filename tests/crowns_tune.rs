//! Fitting the crown parameters to labels (`canopus tune crowns`, `canopus::eval::tune`): on
//! the real OSBS_029 tile the written preset never scores below the defaults on the held-out
//! fold; on a synthetic scene with green grass between the crowns the thesis's index finds
//! nothing useful and the parameters fitted to 20 labels in one corner find the trees of the
//! rest of the image; bad label files are refused with the file named; a CHM beside the
//! orthophoto reaches the classifier in the library, the tiles and the CLI, and one off the
//! image's grid is refused.

mod common;

use std::path::Path;

use canopus::eval::crowns::{box_discs, score};
use canopus::eval::tune::{split, tune, Fold, TuneParams};
use canopus::io::geotiff::{read_raster, GeoTiff, Raster};
use canopus::overhead::pixel_model::Disc;
use canopus::overhead::{run, CrownParams, GreenParams};
use canopus::sim::output::{synthesize, SynthParams};
use canopus::sim::render::Ground;
use canopus::sim::world::Layout;

fn detections(r: &Raster, p: &CrownParams) -> Vec<(f64, f64)> {
    run(r, p).unwrap().constellation.trees.iter().map(|t| (t.easting, t.northing)).collect()
}

fn keep_going(_: usize, _: usize) -> bool {
    true
}

#[test]
fn osbs_029_tuned_preset_is_never_below_the_defaults_on_the_held_out_half() {
    let Some(img) = common::data_file("DeepForest/OSBS_029.tif") else { return };
    let Some(boxes) = common::data_file("DeepForest/OSBS_029.csv") else { return };
    let r = read_raster(&img).unwrap();
    let labels = box_discs(&boxes, &GeoTiff::open(&img).unwrap().georef).unwrap();
    let tp = TuneParams { budget: 40, ..TuneParams::default() };
    let folds = split(&labels, tp.max_dist_m).unwrap();
    let t = tune(&r, &folds, &CrownParams::default(), &tp, &keep_going).unwrap();
    assert_eq!(t.trials.len(), tp.budget);
    let (start, best) = (t.start(), &t.trials[t.best]);
    eprintln!(
        "OSBS_029 budget {}: start train {:.3} held-out {:.3}; best #{} train {:.3} held-out {:.3}; kept start {}",
        tp.budget, start.train.f1, start.test.f1, t.best, best.train.f1, best.test.f1, t.kept_start
    );
    assert!(best.train.f1 >= start.train.f1, "the search lost its start");
    // Scored again from scratch: the chosen parameters on the held-out half.
    let d = tp.max_dist_m;
    let chosen = folds.test.score(&detections(&r, &t.chosen), d);
    let defaults = folds.test.score(&detections(&r, &CrownParams::default()), d);
    assert!(chosen.f1 >= defaults.f1, "held-out F1 {:.3} < defaults' {:.3}", chosen.f1, defaults.f1);
    if t.kept_start {
        assert_eq!(t.chosen, CrownParams::default());
    }
}

/// A 1 ha savanna-like synthetic world (150 trees/ha, Poisson, sun at 60 deg) on green grass;
/// its visible trees at their image positions.
fn green_grass_world(dir: &Path, seed: u64) -> (Raster, Vec<Disc>) {
    let mut p = SynthParams::default();
    (p.world.size_m, p.world.seed, p.world.trees_per_ha, p.world.layout) = (100.0, seed, 150.0, Layout::Poisson);
    (p.render.sun_elevation_deg, p.render.ground, p.scans) = (60.0, Ground::GreenGrass, false);
    synthesize(dir, &p).unwrap();
    let r = read_raster(&dir.join("ortho.tif")).unwrap();
    let text = std::fs::read_to_string(dir.join("truth_trees.csv")).unwrap();
    let head: Vec<&str> = text.lines().next().unwrap().split(',').collect();
    let col = |name: &str| head.iter().position(|h| *h == name).unwrap();
    let (vis, e, n, cr) =
        (col("visible_from_above"), col("image_easting"), col("image_northing"), col("crown_radius_m"));
    let trees = text
        .lines()
        .skip(1)
        .map(|l| l.split(',').collect::<Vec<_>>())
        .filter(|f| f[vis] == "1" || f[vis] == "true")
        .map(|f| Disc { x: f[e].parse().unwrap(), y: f[n].parse().unwrap(), r: f[cr].parse().unwrap() })
        .collect();
    (r, trees)
}

#[test]
fn green_grass_defeats_the_thesis_index_and_twenty_labels_fix_it() {
    let dir = tempfile::tempdir().unwrap();
    let (r, discs) = green_grass_world(dir.path(), 11);
    let trees: Vec<(f64, f64)> = discs.iter().map(|t| (t.x, t.y)).collect();
    // Crowns 3-7 m across: a detection within 2 m counts (the GUI's radius).
    let d = 2.0;
    let before = score(&detections(&r, &CrownParams::default()), &trees, d);
    // The 20 trees nearest the south-west corner are the labels; the rest of the image is
    // the truth the fitted parameters are checked on.
    let (x0, y0) = (r.georef.to_map(0.0, r.height() as f64).0, r.georef.to_map(0.0, r.height() as f64).1);
    let mut by_corner = discs.clone();
    by_corner.sort_by(|a, b| (a.x - x0).hypot(a.y - y0).total_cmp(&(b.x - x0).hypot(b.y - y0)));
    let labels = &by_corner[..20];
    let reach = labels.iter().map(|p| (p.x - x0).hypot(p.y - y0)).fold(0.0, f64::max);
    let tp = TuneParams { budget: 80, max_dist_m: d, ..TuneParams::default() };
    let t = tune(&r, &split(labels, d).unwrap(), &CrownParams::default(), &tp, &keep_going).unwrap();
    let far = |p: &(f64, f64)| (p.0 - x0).hypot(p.1 - y0) > reach + d;
    let rest: Vec<(f64, f64)> = trees.iter().copied().filter(far).collect();
    let after = score(&detections(&r, &t.chosen).into_iter().filter(far).collect::<Vec<_>>(), &rest, d);
    eprintln!(
        "green grass: {} visible trees; defaults F1 {:.3} ({} found); fitted ({:?} {:?} > {:.3}) F1 {:.3} on the {} others",
        trees.len(),
        before.f1,
        before.tp + before.fp,
        t.chosen.green.method,
        t.chosen.green.index,
        t.chosen.green.threshold,
        after.f1,
        rest.len()
    );
    assert!(trees.len() >= 60, "{} trees", trees.len());
    assert!(before.f1 < 0.5, "the thesis index should fail on green grass: F1 {:.3}", before.f1);
    assert!(after.f1 >= 0.8, "fitted F1 {:.3} on the unlabelled part", after.f1);

    // The classifier alone, trained on the 20 labels, the other parameters at the defaults.
    let (lo, hi) = labels.iter().fold(([f64::MAX; 2], [f64::MIN; 2]), |(lo, hi), p| {
        ([lo[0].min(p.x), lo[1].min(p.y)], [hi[0].max(p.x), hi[1].max(p.y)])
    });
    let area = [lo[0] - d, lo[1] - d, hi[0] + d, hi[1] + d];
    let model = canopus::overhead::pixel_model::train(&r, 1.0, labels, &[], area, 1).unwrap();
    let p = CrownParams { green: GreenParams::classifier(model), ..CrownParams::default() };
    let learnt = score(&detections(&r, &p).into_iter().filter(far).collect::<Vec<_>>(), &rest, d);
    eprintln!("green grass: the classifier from 20 labels alone, F1 {:.3} on the {} others", learnt.f1, rest.len());
    assert!(learnt.f1 >= 0.8, "classifier F1 {:.3} on the unlabelled part", learnt.f1);
}

#[test]
fn the_cli_writes_a_preset_that_crowns_reads_and_refuses_bad_labels() {
    let Some(img) = common::data_file("DeepForest/OSBS_029.tif") else { return };
    let Some(boxes) = common::data_file("DeepForest/OSBS_029.csv") else { return };
    let dir = tempfile::tempdir().unwrap();
    let preset = dir.path().join("osbs.json");
    let out = common::canopus()
        .args(["tune", "crowns"])
        .arg(&img)
        .arg("--labels")
        .arg(&boxes)
        .args(["--budget", "12", "-o"])
        .arg(&preset)
        .output()
        .unwrap();
    let stdout = String::from_utf8_lossy(&out.stdout);
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    assert_eq!(stdout.lines().filter(|l| l.contains(",screen,") || l.contains(",start,")).count(), 12, "{stdout}");
    assert!(stdout.contains("held-out F1") && dir.path().join("osbs.trials.csv").exists(), "{stdout}");
    let map = dir.path().join("map.csv");
    let st = common::canopus().arg("crowns").arg(&img).arg("-o").arg(&map).arg("--params").arg(&preset).status();
    assert!(st.unwrap().success() && map.exists());

    // Too few labels, stems only, a missing file: an error naming the file, nothing written.
    let few = dir.path().join("few.csv");
    std::fs::write(&few, "easting,northing\n404215,3285130\n404220,3285120\n404230,3285110\n").unwrap();
    let stems = dir.path().join("stems.csv");
    std::fs::write(&stems, "kind,x,y,radius_m\nstem,404215,3285130,0.15\n").unwrap();
    let bad = dir.path().join("bad.json");
    for (labels, why) in [(&few, "at least 4"), (&stems, "stem labels only"), (&dir.path().join("no.csv"), "no.csv")] {
        let out = common::canopus()
            .args(["tune", "crowns"])
            .arg(&img)
            .arg("--labels")
            .arg(labels)
            .arg("-o")
            .arg(&bad)
            .output()
            .unwrap();
        let err = String::from_utf8_lossy(&out.stderr);
        let name = labels.file_name().unwrap().to_string_lossy();
        assert!(!out.status.success() && err.contains(why) && err.contains(&*name), "{err}");
        assert!(!bad.exists());
    }
    // A height model run as RGB: refused, naming the file; with `--source chm` it is tuned,
    // and the local-maximum baseline is printed beside the fit.
    let Some(chm) = common::data_file("ForestTools/kootenayCHM.tif") else { return };
    let pts = dir.path().join("pts.csv");
    std::fs::write(&pts, "easting,northing\n439700,5526500\n439710,5526490\n439720,5526480\n439730,5526470\n").unwrap();
    let tune_chm = |source: &[&str]| {
        let mut c = common::canopus();
        c.args(["tune", "crowns"]).arg(&chm).arg("--labels").arg(&pts).arg("-o").arg(&bad).args(["--budget", "20"]);
        c.args(source).output().unwrap()
    };
    let out = tune_chm(&[]);
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(!out.status.success() && err.contains("kootenayCHM.tif") && err.contains("--source chm"), "{err}");
    assert!(!bad.exists());
    let out = tune_chm(&["--source", "chm"]);
    let text = String::from_utf8_lossy(&out.stdout);
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    assert!(
        text.lines().next().unwrap().contains("chm.window_slope") && text.contains("baseline   local maxima"),
        "{text}"
    );
    let preset: serde_json::Value = serde_json::from_slice(&std::fs::read(&bad).unwrap()).unwrap();
    assert_eq!(preset["crowns"]["source"], "chm");
}

#[test]
fn a_fold_scores_only_its_own_area() {
    let f = Fold { truth: vec![(5.0, 5.0)], radii: vec![1.0], area: [0.0, 0.0, 10.0, 10.0] };
    // The detection at (20, 5) lies outside: it is not a false positive of this fold.
    let s = f.score(&[(5.2, 5.0), (20.0, 5.0)], 1.5);
    assert_eq!((s.tp, s.fp, s.fn_), (1, 0, 0));
}

/// A canopy classifier trained on the Kootenay orthophoto with its CHM beside it, from the
/// default CHM crowns of a 40 m square (a mechanism check, not a score), as a crowns preset.
fn height_preset(ortho: &Path, chm: &Path, out: &Path) -> CrownParams {
    let (tops, area) = common::chm_crowns_in_a_square(chm);
    let discs: Vec<Disc> = tops.iter().map(|&(x, y)| Disc { x, y, r: 1.0 }).collect();
    let c = read_raster(chm).unwrap();
    let r = read_raster(ortho).unwrap().with_height(&c).unwrap();
    let model = canopus::overhead::pixel_model::train(&r, 1.0, &discs, &[], area, 1).unwrap();
    assert!(model.uses_height());
    let p = CrownParams { green: GreenParams::classifier(model), ..CrownParams::default() };
    std::fs::write(out, serde_json::to_string(&serde_json::json!({ "crowns": p })).unwrap()).unwrap();
    p
}

#[test]
fn a_chm_beside_the_orthophoto_feeds_the_classifier_in_every_face_and_one_off_its_grid_is_refused() {
    let Some(ortho) = common::data_file("ForestTools/kootenayOrtho.tif") else { return };
    let Some(chm) = common::data_file("ForestTools/kootenayCHM.tif") else { return };
    let Some(osbs) = common::data_file("DeepForest/OSBS_029.tif") else { return };
    let dir = tempfile::tempdir().unwrap();
    let preset = dir.path().join("height.json");
    let p = height_preset(&ortho, &chm, &preset);
    // In memory, the files in one tile (the library's front door), and 96 px tiles each
    // reading its CHM window.
    use canopus::overhead::tiles::run_tiled_with;
    let mem = run(&read_raster(&ortho).unwrap().with_height(&read_raster(&chm).unwrap()).unwrap(), &p).unwrap();
    let whole = canopus::CrownOptions { tile_px: 0, progress: false };
    let one = canopus::crowns(canopus::Overhead::FileAndHeight(&ortho, &chm), &p, &whole).unwrap();
    let tiled = run_tiled_with(&ortho, Some(&chm), &p, 96, false, None).unwrap();
    assert!(mem.constellation.trees.len() > 50 && tiled.tiles >= 4, "{} trees", mem.constellation.trees.len());
    assert_eq!(mem.constellation.trees, one.constellation.trees);
    let near =
        |a: &canopus::MapTree, b: &canopus::MapTree| (a.easting - b.easting).hypot(a.northing - b.northing) < 0.5;
    let t = &tiled.constellation.trees;
    let common_n = one.constellation.trees.iter().filter(|a| t.iter().any(|b| near(a, b))).count();
    assert!(common_n as f64 >= 0.9 * one.constellation.trees.len() as f64, "{common_n} of {}", t.len());
    // The CLI: with --height it maps; without, the classifier's missing input is named.
    let map = dir.path().join("map.csv");
    let crowns = |height: Option<&Path>| {
        let mut c = common::canopus();
        c.arg("crowns").arg(&ortho).arg("--params").arg(&preset).arg("-o").arg(&map);
        if let Some(h) = height {
            c.arg("--height").arg(h);
        }
        c.output().unwrap()
    };
    let out = crowns(None);
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(!out.status.success() && err.contains("kootenayOrtho.tif") && err.contains("--height"), "{err}");
    assert!(!map.exists());
    let out = crowns(Some(&osbs));
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(!out.status.success() && err.contains("OSBS_029.tif") && err.contains("3 bands"), "{err}");
    let out = crowns(Some(&chm));
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let rows = std::fs::read_to_string(&map).unwrap().lines().count() - 1;
    assert_eq!(rows, one.constellation.trees.len());
    // `tune crowns --height` screens the classifier trained with the height.
    let pts = dir.path().join("pts.csv");
    let mut csv = String::from("easting,northing\n");
    let [x0, y0] = [one.constellation.trees[0].easting, one.constellation.trees[0].northing];
    for t in mem.constellation.trees.iter().filter(|t| (t.easting - x0).abs() < 20.0 && (t.northing - y0).abs() < 20.0)
    {
        csv.push_str(&format!("{},{}\n", t.easting, t.northing));
    }
    std::fs::write(&pts, csv).unwrap();
    let tuned = dir.path().join("tuned.json");
    let out = common::canopus()
        .args(["tune", "crowns"])
        .arg(&ortho)
        .arg("--height")
        .arg(&chm)
        .arg("--labels")
        .arg(&pts)
        .args(["--budget", "16", "-o"])
        .arg(&tuned)
        .output()
        .unwrap();
    let stdout = String::from_utf8_lossy(&out.stdout);
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    assert!(stdout.contains(",classifier+height,"), "{stdout}");
}
