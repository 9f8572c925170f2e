//! The overhead pipeline on the real images of ../shared/data, through the CLI and the library.

mod common;

use canopus::eval::crowns::{box_centres, score};
use canopus::io::geotiff::{read_raster, GeoTiff};
use canopus::overhead::{run, CrownParams, Source};

#[test]
fn osbs_029_beats_the_peer_with_default_parameters() {
    let Some(img) = common::data_file("DeepForest/OSBS_029.tif") else { return };
    let Some(boxes) = common::data_file("DeepForest/OSBS_029.csv") else { return };
    let stages = run(&read_raster(&img).unwrap(), &CrownParams::default()).unwrap();
    let pred: Vec<(f64, f64)> = stages.constellation.trees.iter().map(|t| (t.easting, t.northing)).collect();
    let truth = box_centres(&boxes, &GeoTiff::open(&img).unwrap().georef).unwrap();
    assert_eq!(truth.len(), 61);
    let s = score(&pred, &truth, 1.5);
    eprintln!("OSBS_029 default params: {s:?}");
    // The scikit-image peer scores F1 0.667 here; we measured 0.833 (P 0.96, R 0.74; 0.778
    // when the EDT itself was flooded).
    assert!(s.f1 >= 0.80, "F1 {:.3}", s.f1);
    assert!(s.precision >= 0.9, "precision {:.3}", s.precision);
}

#[test]
fn grey_weighted_relief_lifts_f1_over_a_plateau() {
    let Some(img) = common::data_file("DeepForest/OSBS_029.tif") else { return };
    let Some(boxes) = common::data_file("DeepForest/OSBS_029.csv") else { return };
    let r = read_raster(&img).unwrap();
    let truth = box_centres(&boxes, &GeoTiff::open(&img).unwrap().georef).unwrap();
    let f1 = |gamma: f64, sigma_m: f64| {
        let mut p = CrownParams::default();
        (p.watershed.grey_weight, p.watershed.grey_weight_sigma_m) = (gamma, sigma_m);
        let s = run(&r, &p).unwrap();
        let pred: Vec<(f64, f64)> = s.constellation.trees.iter().map(|t| (t.easting, t.northing)).collect();
        score(&pred, &truth, 1.5).f1
    };
    let edt = f1(0.0, 0.5);
    for gamma in [2.0, 2.5, 3.0] {
        for sigma in [0.4, 0.5, 0.6] {
            let g = f1(gamma, sigma);
            eprintln!("gamma {gamma} sigma {sigma} m: F1 {g:.3} (EDT relief {edt:.3})");
            assert!(g >= 0.80 && g > edt + 0.02, "gamma {gamma} sigma {sigma}: F1 {g:.3}, EDT {edt:.3}");
        }
    }
}

#[test]
fn kootenay_rgb_crowns_agree_with_its_chm_treetops() {
    // No ground truth here: the CHM on the same 0.5 m grid gives independent treetops, and the
    // grey-weighted relief must find at least as many of them from the RGB alone as the EDT.
    let Some(ortho) = common::data_file("ForestTools/kootenayOrtho.tif") else { return };
    let Some(chm) = common::data_file("ForestTools/kootenayCHM.tif") else { return };
    let xy = |s: canopus::overhead::CrownStages| -> Vec<(f64, f64)> {
        s.constellation.trees.iter().map(|t| (t.easting, t.northing)).collect()
    };
    let tops =
        xy(run(&read_raster(&chm).unwrap(), &CrownParams { source: Source::Chm, ..Default::default() }).unwrap());
    let rgb = read_raster(&ortho).unwrap();
    let mut edt = CrownParams::default();
    edt.watershed.grey_weight = 0.0;
    let ours = score(&xy(run(&rgb, &CrownParams::default()).unwrap()), &tops, 2.0);
    let base = score(&xy(run(&rgb, &edt).unwrap()), &tops, 2.0);
    eprintln!("kootenay RGB vs {} CHM tops at 2 m: GWDT {ours:?}, EDT {base:?}", tops.len());
    assert!(ours.tp as f64 >= 1.5 * base.tp as f64, "GWDT {} vs EDT {} matched treetops", ours.tp, base.tp);
    assert!(ours.precision >= base.precision, "precision {:.3} vs {:.3}", ours.precision, base.precision);
}

#[test]
fn kootenay_chm_and_ortho_agree_roughly() {
    let Some(chm) = common::data_file("ForestTools/kootenayCHM.tif") else { return };
    let p = CrownParams { source: Source::Auto, ..Default::default() };
    let s = run(&read_raster(&chm).unwrap(), &p).unwrap();
    let n = s.constellation.trees.len();
    eprintln!("kootenay CHM: {n} trees");
    assert!((50..2000).contains(&n), "{n} trees from the CHM");
    assert!(s.constellation.trees.iter().all(|t| t.height_m.unwrap() >= 2.0));
    assert!(s.distance.is_none() && s.green_index.is_none());
}

#[test]
fn spanner_float_ortho_runs() {
    let Some(img) = common::data_file("spanner/UAS_Clip_RGB.tif") else { return };
    let s = run(&read_raster(&img).unwrap(), &CrownParams::default()).unwrap();
    assert_eq!(s.constellation.crs.unwrap().epsg(), 6341);
    assert!(!s.crowns.is_empty());
}

#[test]
fn tiled_run_matches_the_single_tile_run() {
    let Some(img) = common::data_file("DeepForest/OSBS_029.tif") else { return };
    let p = CrownParams::default();
    let whole = canopus::overhead::tiles::run_tiled(&img, &p, 0, false).unwrap();
    let tiled = canopus::overhead::tiles::run_tiled(&img, &p, 100, false).unwrap();
    assert_eq!(tiled.tiles, 16);
    // No duplicates at seams, and the same trees (within a pixel) as the whole-image run.
    let near =
        |a: &canopus::MapTree, b: &canopus::MapTree| (a.easting - b.easting).hypot(a.northing - b.northing) < 0.5;
    let t = &tiled.constellation.trees;
    for (i, a) in t.iter().enumerate() {
        assert!(!t[i + 1..].iter().any(|b| near(a, b)), "duplicate tree at a seam: {a:?}");
    }
    let common_n = whole.constellation.trees.iter().filter(|a| t.iter().any(|b| near(a, b))).count();
    assert!(
        common_n as f64 >= 0.9 * whole.constellation.trees.len() as f64,
        "{common_n} of {}",
        whole.constellation.trees.len()
    );
}

#[test]
fn parallel_tiles_give_the_single_threaded_result() {
    let Some(img) = common::data_file("DeepForest/OSBS_029.tif") else { return };
    let p = CrownParams::default();
    let in_pool = |threads: usize| {
        let pool = rayon::ThreadPoolBuilder::new().num_threads(threads).build().unwrap();
        pool.install(|| canopus::overhead::tiles::run_tiled(&img, &p, 96, false).unwrap())
    };
    let (one, four) = (in_pool(1), in_pool(4));
    assert!(one.tiles >= 16 && !one.constellation.trees.is_empty());
    assert_eq!(one.constellation.trees, four.constellation.trees);
    let labels = |o: &canopus::overhead::tiles::CrownMap| o.crowns.iter().map(|c| c.label).collect::<Vec<_>>();
    assert_eq!(labels(&one), labels(&four));
}

/// `--stats` names every stage once, in pipeline order, and on one thread the stages' times
/// fit within the run's wall clock.
#[test]
fn stats_print_the_time_of_every_stage() {
    let Some(img) = common::data_file("DeepForest/OSBS_029.tif") else { return };
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("map.csv");
    let o = common::canopus()
        .args(["crowns", img.to_str().unwrap(), "-o", out.to_str().unwrap(), "--stats", "--threads", "1"])
        .args(["--tile-px", "150"])
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let text = String::from_utf8_lossy(&o.stdout);
    let line = text.lines().find_map(|l| l.strip_prefix("stage_ms:")).expect("a stage_ms line");
    let stages = canopus::overhead::StageTimes::parse_key_values(line);
    let names: Vec<&str> = stages.iter().map(|s| s.0.as_str()).collect();
    let want = ["read", "green_index", "green_mask", "grey", "blur", "binary", "noise", "edt", "relief"];
    assert_eq!(&names[..want.len()], want, "{line}");
    assert_eq!(&names[want.len()..], ["markers", "flood", "merge", "classify"], "{line}");
    let wall: f64 = text
        .lines()
        .find_map(|l| l.strip_prefix("stats: ms=")?.split_whitespace().next()?.parse().ok())
        .expect("a stats line");
    let sum: f64 = stages.iter().map(|s| s.1).sum();
    assert!(stages.iter().all(|s| s.1 >= 0.0) && sum > 0.0 && sum <= wall, "stages {sum} ms, run {wall} ms");
}

#[test]
fn cli_writes_maps_that_gdal_reads() {
    let Some(img) = common::data_file("DeepForest/OSBS_029.tif") else { return };
    let dir = tempfile::tempdir().unwrap();
    for ext in ["csv", "geojson", "gpkg"] {
        let out = dir.path().join(format!("map.{ext}"));
        let st =
            common::canopus().args(["crowns", img.to_str().unwrap(), "-o", out.to_str().unwrap()]).output().unwrap();
        assert!(st.status.success(), "{}", String::from_utf8_lossy(&st.stderr));
        let back = canopus::io::maps::read_constellation(&out).unwrap();
        assert!(back.trees.len() > 30 && back.crs.unwrap().epsg() == 32617);
    }
    let Some(ogrinfo) = common::tool("ogrinfo") else { return };
    let gpkg = dir.path().join("map.gpkg");
    let o = std::process::Command::new(ogrinfo).args(["-so", gpkg.to_str().unwrap(), "crowns"]).output().unwrap();
    let text = String::from_utf8_lossy(&o.stdout);
    assert!(o.status.success(), "{text}");
    assert!(text.contains("UTM zone 17N") && text.contains("Geometry: Point"), "{text}");
    let n = canopus::io::maps::read_constellation(&gpkg).unwrap().trees.len();
    assert!(text.contains(&format!("Feature Count: {n}")), "{text}");
}

#[test]
fn bad_inputs_are_clear_errors_with_nonzero_exit() {
    let dir = tempfile::tempdir().unwrap();
    let junk = dir.path().join("junk.tif");
    std::fs::write(&junk, b"not a tiff").unwrap();
    let o = common::canopus().args(["crowns", junk.to_str().unwrap(), "-o", "/dev/null"]).output().unwrap();
    assert!(!o.status.success());
    assert!(String::from_utf8_lossy(&o.stderr).contains("junk.tif"));
    let preset = dir.path().join("p.json");
    std::fs::write(&preset, r#"{"blur": {"sigma": 1}}"#).unwrap();
    let Some(img) = common::data_file("DeepForest/OSBS_029.tif") else { return };
    let o = common::canopus()
        .args(["crowns", img.to_str().unwrap(), "-o", "/dev/null", "--params", preset.to_str().unwrap()])
        .output()
        .unwrap();
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(!o.status.success() && err.contains("p.json") && err.contains("unknown field `sigma`"), "{err}");
}

/// `--bbox` reads only the tiles over the box and keeps the crowns a whole-image run finds in
/// it; a box off the image is an error naming the file.
#[test]
fn bbox_gives_the_whole_runs_crowns_inside_it() {
    let Some(img) = common::data_file("DeepForest/OSBS_029.tif") else { return };
    let dir = tempfile::tempdir().unwrap();
    let run = |out: &str, extra: &[&str]| {
        let out = dir.path().join(out);
        let o = common::canopus().arg("crowns").arg(&img).arg("-o").arg(&out).args(extra).output().unwrap();
        (o, out)
    };
    let (o, whole) = run("whole.csv", &["--tile-px", "100"]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let whole = canopus::io::maps::read_constellation(&whole).unwrap();
    let r = canopus::io::geotiff::read_raster(&img).unwrap();
    let (e0, n1) = r.georef.to_map(0.0, 0.0);
    let (e1, n0) = r.georef.to_map(r.width() as f64, r.height() as f64);
    let b = [e0 + 0.3 * (e1 - e0), n0 + 0.25 * (n1 - n0), e0 + 0.8 * (e1 - e0), n0 + 0.7 * (n1 - n0)];
    let arg = format!("{},{},{},{}", b[0], b[1], b[2], b[3]);
    let tiles = |o: &std::process::Output| {
        let text = String::from_utf8_lossy(&o.stdout).to_string();
        let line = text.lines().find(|l| l.starts_with("size")).map(str::to_string).unwrap_or_default();
        line.split(", ").last().and_then(|t| t.split(' ').next()?.parse::<usize>().ok()).unwrap_or(0)
    };
    let whole_tiles = tiles(&o);
    let (o, part) = run("part.csv", &["--tile-px", "100", "--bbox", &arg]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    assert!(tiles(&o) >= 1 && tiles(&o) < whole_tiles, "{} of {whole_tiles} tiles read", tiles(&o));
    let part = canopus::io::maps::read_constellation(&part).unwrap();
    let inside: Vec<_> = whole
        .trees
        .iter()
        .filter(|t| t.easting >= b[0] && t.easting < b[2] && t.northing >= b[1] && t.northing < b[3])
        .collect();
    assert!(inside.len() >= 8 && inside.len() < whole.trees.len(), "{} of {}", inside.len(), whole.trees.len());
    assert_eq!(part.trees.iter().collect::<Vec<_>>(), inside);
    let off = format!("{},{},{},{}", e1 + 10.0, n0, e1 + 20.0, n1);
    let (o, out) = run("off.csv", &["--bbox", &off]);
    let err = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(1), "{err}");
    assert!(err.contains("does not overlap") && err.contains("OSBS_029.tif") && !out.exists(), "{err}");
}
