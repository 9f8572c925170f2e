//! canopus's CRS handling against pyproj (PROJ 9): the national grids of issue 22 and a few
//! more, 16 points each across the CRS's area of use, projected both ways to 1 mm, and the
//! WGS84 shift of each definition to 1 mm on the ground.

mod common;

use std::collections::BTreeMap;
use std::io::Write;
use std::process::{Command, Stdio};

use canopus::geo::{projection, Crs};

/// Lambert-93, LV95, British National Grid, ETRS89-LAEA, Gauss-Krüger zone 3, ETRS89 / UTM 32N,
/// NZTM, CONUS Albers, metric State Plane (California III), WGS84 / UTM 33N, Web Mercator,
/// Dutch RD New, Poland CS92, ETRS-TM35FIN.
const CODES: [u32; 14] = [2154, 2056, 27700, 3035, 31467, 25832, 2193, 5070, 26943, 32633, 3857, 28992, 2180, 3067];
/// Metres per degree of latitude, for differences of geographic coordinates.
const M_PER_DEG: f64 = 111_320.0;

fn reference() -> Option<Vec<serde_json::Value>> {
    let py = common::python_with("pyproj")?;
    let defs: BTreeMap<String, &str> =
        CODES.iter().map(|&c| (c.to_string(), projection::definition(c).unwrap())).collect();
    let script = concat!(env!("CARGO_MANIFEST_DIR"), "/scripts/crs_reference.py");
    let mut child =
        Command::new(&py).arg(script).stdin(Stdio::piped()).stdout(Stdio::piped()).spawn().expect("run python3");
    let input = serde_json::to_vec(&defs).unwrap();
    let mut stdin = child.stdin.take().unwrap();
    let feeder = std::thread::spawn(move || stdin.write_all(&input));
    let out = child.wait_with_output().unwrap();
    feeder.join().unwrap().unwrap();
    assert!(out.status.success(), "crs_reference.py failed");
    let rows: Vec<serde_json::Value> =
        String::from_utf8(out.stdout).unwrap().lines().map(|l| serde_json::from_str(l).unwrap()).collect();
    assert_eq!(rows.len(), 16 * CODES.len());
    Some(rows)
}

fn f(v: &serde_json::Value, k: &str) -> f64 {
    v[k].as_f64().unwrap_or_else(|| panic!("{k} missing in {v}"))
}

/// Ground distance in metres between two longitude/latitude points a few mm apart.
fn ground(lon: f64, lat: f64, lon2: f64, lat2: f64) -> f64 {
    ((lon2 - lon) * lat.to_radians().cos()).hypot(lat2 - lat) * M_PER_DEG
}

#[test]
fn national_grids_match_pyproj_to_a_millimetre() {
    let Some(rows) = reference() else { return };
    let mut worst: BTreeMap<u32, [f64; 4]> = BTreeMap::new();
    let mut named = BTreeMap::new();
    for r in &rows {
        let code = f(r, "code") as u32;
        let crs = Crs::from_epsg(code).unwrap();
        let (lon, lat, x, y) = (f(r, "lon"), f(r, "lat"), f(r, "x"), f(r, "y"));
        let (px, py) = crs.from_geodetic(lon, lat).unwrap();
        let (ilon, ilat) = crs.to_geodetic(x, y).unwrap();
        let (wlon, wlat) = crs.to_lon_lat(x, y).unwrap();
        let errs = [
            (px - x).hypot(py - y),
            ground(lon, lat, ilon, ilat),
            ground(f(r, "wgs_lon"), f(r, "wgs_lat"), wlon, wlat),
            ground(f(r, "best_lon"), f(r, "best_lat"), wlon, wlat),
        ];
        named.insert(code, r["named"].as_bool().unwrap());
        let w = worst.entry(code).or_insert([0.0; 4]);
        for (a, b) in w.iter_mut().zip(errs) {
            *a = a.max(b);
        }
    }
    eprintln!("EPSG   forward_m  inverse_m  wgs84_m   PROJ's best transformation (m)");
    for (code, w) in &worst {
        let shift = if named[code] { "named datum".to_string() } else { format!("{:.2e}", w[2]) };
        eprintln!("{code:>5}  {:.2e}   {:.2e}   {shift:<9} {:.3}", w[0], w[1], w[3]);
    }
    for (code, w) in &worst {
        assert!(w[0] <= 1e-3 && w[1] <= 1e-3, "EPSG:{code}: projection off by {w:?}");
        assert!(named[code] || w[2] <= 1e-3, "EPSG:{code}: WGS84 shift of its definition off by {} m", w[2]);
        // A named datum's PROJ.4 Helmert against PROJ 9's grid or EPSG transformation.
        assert!(w[3] <= 2.0, "EPSG:{code}: {} m from PROJ's own transformation", w[3]);
    }
}

/// The ground scale (areal) and grid-north azimuth against PROJ's `get_factors`, at every point
/// of the projected CRSs.
#[test]
fn ground_scale_and_convergence_match_pyproj() {
    let Some(rows) = reference() else { return };
    for r in &rows {
        let crs = Crs::from_epsg(f(r, "code") as u32).unwrap();
        let g = crs.ground_scale(f(r, "x"), f(r, "y")).unwrap();
        let (k, conv) = (f(r, "areal").sqrt(), f(r, "convergence"));
        assert!((g.k() - k).abs() < 1e-6, "{r}: scale {} vs PROJ {k}", g.k());
        assert!((g.convergence_deg - conv).abs() < 1e-4, "{r}: grid north {} vs PROJ {conv}", g.convergence_deg);
    }
}

#[test]
fn lambert_93_raster_coordinates_reproject_like_pyproj() {
    let Some(rows) = reference() else { return };
    let l93 = Crs::from_epsg(2154).unwrap();
    let utm = Crs::from_epsg(32631).unwrap();
    for r in rows.iter().filter(|r| f(r, "code") == 2154.0) {
        let (x, y) = (f(r, "x"), f(r, "y"));
        let (e, n) = l93.transform_to(&utm, x, y).unwrap();
        let (bx, by) = utm.transform_to(&l93, e, n).unwrap();
        assert!((bx - x).hypot(by - y) < 1e-3, "round trip through UTM 31N: {x} {y} -> {bx} {by}");
        let (lon, lat) = utm.to_lon_lat(e, n).unwrap();
        assert!(ground(f(r, "wgs_lon"), f(r, "wgs_lat"), lon, lat) < 1e-3, "{r}");
    }
}
