//! Maps in national grids: the ForestTools CHM (a 0.5 m grid, as an IGN Lambert-93 tile) declared
//! as EPSG:2154 gives the crowns of its UTM twin at its own Lambert-93 positions; `--to-epsg`
//! moves the map; a CRS in feet and heights in feet are refused by name; matching works on a
//! Web Mercator map, whose grid is twice the ground at 60 N.

mod common;

use std::path::Path;
use std::process::Command;

use canopus::geo::{Crs, GeoRef, GeoTransform};
use canopus::io::geotiff::read_raster;
use canopus::io::geotiff_write::write_f32;
use canopus::io::maps::read_constellation;
use canopus::map::{Constellation, MapTree, StemMap};
use canopus::matching::{synth, GlobalIndex, Localizer, MatchParams, Status};
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;

/// Top-left corner of the Lambert-93 twin: a 1 km IGN tile corner in the Landes forest.
const L93_ORIGIN: (f64, f64) = (395_000.0, 6_346_000.0);

/// The Kootenay CHM written again on its own grid with the CRS `crs` and top-left `origin`.
fn twin(dir: &Path, name: &str, crs: u32, origin: (f64, f64)) -> std::path::PathBuf {
    let chm = common::data_file("ForestTools/kootenayCHM.tif").unwrap();
    let r = read_raster(&chm).unwrap();
    let (pw, ph) = r.georef.transform.pixel_size();
    let t = GeoTransform::north_up(origin.0, origin.1, pw, ph);
    let g = GeoRef::new(t, Crs::from_epsg(crs).unwrap(), r.width(), r.height());
    let out = dir.join(name);
    write_f32(&out, &r.bands[0], &g, r.nodata.map(|v| v as f32)).unwrap();
    out
}

fn crowns(image: &Path, out: &Path, extra: &[&str]) -> Constellation {
    let o = common::canopus()
        .arg("crowns")
        .arg(image)
        .args(["--source", "chm", "-o"])
        .arg(out)
        .args(extra)
        .output()
        .unwrap();
    assert!(o.status.success(), "crowns failed: {}", String::from_utf8_lossy(&o.stderr));
    read_constellation(out).unwrap()
}

#[test]
fn lambert_93_chm_gives_the_crowns_of_its_utm_twin() {
    if common::data_dir().is_none() {
        return;
    }
    let dir = tempfile::tempdir().unwrap();
    let chm = common::data_file("ForestTools/kootenayCHM.tif").unwrap();
    let utm_origin = read_raster(&chm).unwrap().georef.transform.apply(0.0, 0.0);
    let utm = crowns(&twin(dir.path(), "utm.tif", 32611, utm_origin), &dir.path().join("utm.csv"), &[]);
    let l93_tif = twin(dir.path(), "l93.tif", 2154, L93_ORIGIN);
    let l93 = crowns(&l93_tif, &dir.path().join("l93.csv"), &[]);
    assert_eq!(l93.crs, Some(Crs::Projected { epsg: 2154 }));
    assert!(utm.trees.len() > 500, "{} crowns", utm.trees.len());
    assert_eq!(l93.trees.len(), utm.trees.len(), "same crowns in both CRSs");
    for (a, b) in l93.trees.iter().zip(&utm.trees) {
        let da = (a.easting - L93_ORIGIN.0, a.northing - L93_ORIGIN.1);
        let db = (b.easting - utm_origin.0, b.northing - utm_origin.1);
        assert!((da.0 - db.0).abs() < 1e-3 && (da.1 - db.1).abs() < 1e-3, "{a:?} vs {b:?}");
        assert!((a.height_m.unwrap() - b.height_m.unwrap()).abs() < 1e-3);
        // Lambert-93's scale at 44.15 N is 0.99989 (pyproj): sizes agree to 0.1 %.
        assert!((a.area_m2 - b.area_m2).abs() <= 1e-3 * b.area_m2.max(1.0), "{a:?} vs {b:?}");
    }
    // The GeoJSON lies in the Landes (WGS84), and maps back onto the Lambert-93 positions.
    let gj = crowns(&l93_tif, &dir.path().join("l93.geojson"), &[]);
    let l93_crs = Crs::from_epsg(2154).unwrap();
    for (a, b) in gj.trees.iter().zip(&l93.trees) {
        assert!((a.easting - b.easting).abs() < 2e-3 && (a.northing - b.northing).abs() < 2e-3, "{a:?} {b:?}");
        let (lon, lat) = l93_crs.to_lon_lat(b.easting, b.northing).unwrap();
        assert!((-1.0..0.0).contains(&lon) && (44.0..44.5).contains(&lat), "{lon} {lat}");
    }
    // --to-epsg: the same trees in UTM 30N, each at its Lambert-93 position.
    let moved = crowns(&l93_tif, &dir.path().join("utm30.csv"), &["--to-epsg", "32630"]);
    let utm30 = Crs::from_epsg(32630).unwrap();
    assert_eq!(moved.crs, Some(utm30));
    for (a, b) in moved.trees.iter().zip(&l93.trees) {
        let (e, n) = utm30.transform_to(&l93_crs, a.easting, a.northing).unwrap();
        assert!((e - b.easting).hypot(n - b.northing) < 2e-3, "{a:?} -> ({e}, {n}) vs {b:?}");
        assert!((a.diameter_m - b.diameter_m).abs() < 1e-3, "{a:?} vs {b:?}");
    }
}

/// GDAL's own Lambert-93 files: a BigTIFF cloud-optimised GeoTIFF with two overviews (the
/// full-resolution level is read), and the GeoPackage srs that ogrinfo names.
#[test]
fn gdal_lambert_93_cog_gives_the_same_crowns() {
    if common::data_dir().is_none() {
        return;
    }
    let Some(translate) = common::tool("gdal_translate") else { return };
    let Some(ogrinfo) = common::tool("ogrinfo") else { return };
    let dir = tempfile::tempdir().unwrap();
    let l93 = crowns(&twin(dir.path(), "l93.tif", 2154, L93_ORIGIN), &dir.path().join("l93.gpkg"), &[]);
    let chm = common::data_file("ForestTools/kootenayCHM.tif").unwrap();
    let r = read_raster(&chm).unwrap();
    let (pw, ph) = r.georef.transform.pixel_size();
    let (e1, n1) = (L93_ORIGIN.0 + pw * r.width() as f64, L93_ORIGIN.1 - ph * r.height() as f64);
    let cog = dir.path().join("l93_cog.tif");
    let ullr = [L93_ORIGIN.0, L93_ORIGIN.1, e1, n1].map(|v| v.to_string());
    let o = Command::new(translate)
        .args(["-q", "-a_srs", "EPSG:2154", "-a_ullr"])
        .args(&ullr)
        .args(["-of", "COG", "-co", "BLOCKSIZE=64", "-co", "OVERVIEW_COUNT=2", "-co", "BIGTIFF=YES"])
        .arg(&chm)
        .arg(&cog)
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let from_gdal = crowns(&cog, &dir.path().join("cog.gpkg"), &[]);
    assert_eq!(from_gdal.crs, l93.crs);
    assert_eq!(from_gdal.trees.len(), l93.trees.len());
    for (a, b) in from_gdal.trees.iter().zip(&l93.trees) {
        assert!((a.easting - b.easting).hypot(a.northing - b.northing) < 1e-3, "{a:?} vs {b:?}");
    }
    let o = Command::new(ogrinfo).arg("-so").arg(dir.path().join("cog.gpkg")).arg("crowns").output().unwrap();
    let text = String::from_utf8_lossy(&o.stdout);
    assert!(o.status.success() && text.contains("Lambert-93") && text.contains("2154"), "{text}");
}

const FEET_WRITER: &str = r#"
import sys, numpy as np, tifffile
out, code, vunit = sys.argv[1], int(sys.argv[2]), int(sys.argv[3])
keys = [1, 1, 0, 3, 1024, 0, 1, 1, 1025, 0, 1, 1, 3072, 0, 1, code]
if vunit:
    keys[3] = 4
    keys += [4099, 0, 1, vunit]
tags = [(34735, 'H', len(keys), keys, False), (33550, 'd', 3, (1.0, 1.0, 0.0), False),
        (33922, 'd', 6, (0, 0, 0, 6000000.0, 2000000.0, 0), False)]
tifffile.imwrite(out, (np.random.default_rng(1).random((64, 64)) * 30).astype('float32'), extratags=tags)
"#;

#[test]
fn feet_are_refused_by_name() {
    let Some(py) = common::python_with("tifffile") else { return };
    let dir = tempfile::tempdir().unwrap();
    // California zone 3 in US survey feet; then a metric CRS with heights in US survey feet.
    for (code, vunit, expect) in [(2227, 0, "US survey feet"), (2154, 9003, "VerticalUnitsGeoKey")] {
        let tif = dir.path().join(format!("f{code}.tif"));
        let ok = Command::new(&py)
            .args(["-c", FEET_WRITER])
            .arg(&tif)
            .args([code.to_string(), vunit.to_string()])
            .status()
            .unwrap();
        assert!(ok.success());
        let o = common::canopus()
            .arg("crowns")
            .arg(&tif)
            .args(["--source", "chm", "-o"])
            .arg(dir.path().join("m.csv"))
            .output()
            .unwrap();
        let err = String::from_utf8_lossy(&o.stderr);
        assert_eq!(o.status.code(), Some(1), "{err}");
        assert!(err.contains(expect) && err.contains(tif.to_str().unwrap()), "{err}");
        assert!(!err.contains("panicked"), "{err}");
        assert!(!dir.path().join("m.csv").exists());
    }
}

/// Ground metres around (10 E, 60 N) -> Web Mercator, through the ellipsoid's radii (not
/// through canopus's ground scale).
fn to_web_mercator(crs: &Crs, local: [f64; 2]) -> [f64; 2] {
    let (a, e2, lat0) = (6_378_137.0_f64, 0.006_694_379_990_14, 60f64.to_radians());
    let w = (1.0 - e2 * lat0.sin().powi(2)).sqrt();
    let (m, n) = (a * (1.0 - e2) / w.powi(3), a / w);
    let lat = 60.0 + (local[1] / m).to_degrees();
    let lon = 10.0 + (local[0] / (n * lat0.cos())).to_degrees();
    let (x, y) = crs.from_lon_lat(lon, lat).unwrap();
    [x, y]
}

#[test]
fn global_fixes_on_a_web_mercator_map() {
    let crs = Crs::from_epsg(3857).unwrap();
    let mut rng = ChaCha8Rng::seed_from_u64(7);
    let w = synth::world([300.0, 300.0], 400.0, 0.3, &mut rng);
    let o = synth::ORIGIN;
    let local = |p: [f64; 2]| [p[0] - o[0] - 150.0, p[1] - o[1] - 150.0];
    let trees = w.map.trees.iter().map(|t| {
        let [e, n] = to_web_mercator(&crs, local([t.easting, t.northing]));
        MapTree { easting: e, northing: n, ..*t }
    });
    let map = Constellation { crs: Some(crs), trees: trees.collect() };
    let loc = Localizer::new(&map, &MatchParams::default()).unwrap();
    assert!((loc.grid_scale() - 2.0).abs() < 0.01, "grid scale {}", loc.grid_scale());
    let unscaled = Localizer::new(&Constellation { crs: None, ..map.clone() }, &MatchParams::default()).unwrap();
    // The same map through a saved index file, as a robot loads it at boot.
    let dir = tempfile::tempdir().unwrap();
    let idx_path = dir.path().join("map.idx");
    GlobalIndex::from_map(&map, &MatchParams::default().global.index).unwrap().save(&idx_path).unwrap();
    let from_file = Localizer::from_index(GlobalIndex::load(&idx_path).unwrap(), &MatchParams::default()).unwrap();
    assert!((from_file.grid_scale() - loc.grid_scale()).abs() < 1e-9);
    let (mut right, mut wrong, mut unscaled_right, mut file_right) = (0, 0, 0, 0);
    for _ in 0..20 {
        let pose = synth::random_pose(&w, 25.0, &mut rng);
        let scan = synth::scan(&w, pose, &synth::PointScanParams::default(), &mut rng);
        let truth = to_web_mercator(&crs, local([pose.e, pose.n]));
        let judge = |stems: &StemMap, l: &Localizer| {
            let fix = l.localize(stems, None);
            let off = fix.pose().map(|p| (p.e - truth[0]).hypot(p.n - truth[1]) / 2.0);
            (fix.status == Status::Fix, off)
        };
        match judge(&scan.stems, &loc) {
            (true, Some(d)) if d < 0.5 => right += 1,
            (true, _) => wrong += 1,
            _ => {}
        }
        if let (true, Some(d)) = judge(&scan.stems, &unscaled) {
            unscaled_right += usize::from(d < 0.5);
        }
        match judge(&scan.stems, &from_file) {
            (true, Some(d)) if d < 0.5 => file_right += 1,
            (true, _) => wrong += 1,
            _ => {}
        }
    }
    eprintln!(
        "web mercator: {right}/20 right, {file_right}/20 from the index file, {wrong} wrong; \
         without the grid scale {unscaled_right}/20"
    );
    assert!(right >= 18 && file_right >= 18 && wrong == 0, "{right} and {file_right} of 20 right, {wrong} wrong");
    assert_eq!(unscaled_right, 0, "a map at twice the ground must not match unscaled stems");
}
