//! The lidar subcommands as a user runs them, on a small synthetic forest.

use std::path::Path;
use std::process::Command;

use canopus::io::cloud::{read_cloud, write_cloud, Cloud};

fn canopus(args: &[&str]) -> (bool, String, String) {
    let out = Command::new(env!("CARGO_BIN_EXE_canopus")).args(args).output().unwrap();
    (
        out.status.success(),
        String::from_utf8_lossy(&out.stdout).into_owned(),
        String::from_utf8_lossy(&out.stderr).into_owned(),
    )
}

/// Flat ground (class 2) on 15 x 15 m with two ring stems (class 1).
fn forest(path: &Path) {
    let (mut pts, mut cls) = (Vec::new(), Vec::new());
    for i in 0..60 {
        for j in 0..60 {
            // a 2 x 2 m roof of class-1 points 1 m up, with no ground seen beneath it
            let roof = (40..48).contains(&i) && (40..48).contains(&j);
            pts.push([1000.0 + i as f64 * 0.25, 2000.0 + j as f64 * 0.25, if roof { 51.0 } else { 50.0 }]);
            cls.push(if roof { 1 } else { 2 });
        }
    }
    for (cx, cy, r) in [(1004.0, 2004.0, 0.15), (1010.0, 2009.0, 0.25)] {
        for k in 0..40 {
            for a in 0..90 {
                let t = a as f64 * std::f64::consts::TAU / 90.0;
                pts.push([cx + r * t.cos(), cy + r * t.sin(), 50.5 + k as f64 * 0.1]);
                cls.push(1);
            }
        }
    }
    write_cloud(path, &Cloud::from_world_classified(&pts, &cls).unwrap()).unwrap();
}

#[test]
fn stems_ground_train_and_params_commands() {
    let dir = tempfile::tempdir().unwrap();
    let cloud = dir.path().join("forest.laz");
    forest(&cloud);
    let csv = dir.path().join("stems.csv");
    let (ok, out, err) = canopus(&["stems", cloud.to_str().unwrap(), "-o", csv.to_str().unwrap()]);
    assert!(ok, "{out}{err}");
    let text = std::fs::read_to_string(&csv).unwrap();
    assert!(text.starts_with("x,y,radius_m,rmse_m,n_points,z_m\n"), "{text}");
    assert_eq!(text.lines().count(), 3, "{text}");
    // full rings cannot be seen from one sensor position: the far-side rule rejects them
    let (ok, out, err) =
        canopus(&["stems", cloud.to_str().unwrap(), "-o", csv.to_str().unwrap(), "--sensor", "1000,2000,51.5"]);
    assert!(ok && out.contains("FarSide"), "{out}{err}");
    assert_eq!(std::fs::read_to_string(&csv).unwrap().lines().count(), 1);

    let classified = dir.path().join("classified.laz");
    for method in ["pmf", "svm"] {
        let (ok, out, err) =
            canopus(&["ground", cloud.to_str().unwrap(), "-o", classified.to_str().unwrap(), "--method", method]);
        assert!(ok && out.contains("kappa"), "{out}{err}");
        let c = read_cloud(&classified).unwrap();
        let ground = c.classification.iter().filter(|&&k| k == 2).count();
        assert!(ground >= 3400, "{method}: {ground} ground points");
    }

    let model = dir.path().join("model.json");
    let (ok, out, err) = canopus(&["train-ground", cloud.to_str().unwrap(), "-o", model.to_str().unwrap()]);
    assert!(ok, "{out}{err}");
    let (ok, out, err) = canopus(&[
        "ground",
        cloud.to_str().unwrap(),
        "-o",
        classified.to_str().unwrap(),
        "--method",
        "svm",
        "--model",
        model.to_str().unwrap(),
    ]);
    assert!(ok, "{out}{err}");

    let (ok, out, _) = canopus(&["params", "stems"]);
    assert!(ok && out.contains("breast_height_m") && out.contains("max_far_side_fraction"), "{out}");
}

#[test]
fn bad_inputs_are_errors_naming_the_file() {
    let dir = tempfile::tempdir().unwrap();
    let junk = dir.path().join("junk.laz");
    std::fs::write(&junk, b"not a cloud").unwrap();
    let (ok, _, err) = canopus(&["stems", junk.to_str().unwrap(), "-o", "/dev/null"]);
    assert!(!ok && err.contains("junk.laz") && !err.contains("panicked"), "{err}");
    let params = dir.path().join("p.json");
    std::fs::write(&params, r#"{"slice": {"breast_heigt_m": 1.3}}"#).unwrap();
    let cloud = dir.path().join("c.xyz");
    std::fs::write(&cloud, "0 0 0\n1 1 0\n").unwrap();
    let (ok, _, err) =
        canopus(&["stems", cloud.to_str().unwrap(), "-o", "/dev/null", "--params", params.to_str().unwrap()]);
    assert!(!ok && err.contains("p.json") && err.contains("breast_heigt_m"), "{err}");
    let (ok, _, err) = canopus(&["stems", cloud.to_str().unwrap(), "-o", "/dev/null", "--sensor", "1,2"]);
    assert!(!ok && err.contains("X,Y,Z"), "{err}");
}

#[test]
fn chm_command_writes_a_georeferenced_height_model() {
    let dir = tempfile::tempdir().unwrap();
    let cloud = dir.path().join("forest.laz");
    forest(&cloud);
    let tif = dir.path().join("chm.tif");
    let (c, t) = (cloud.to_str().unwrap(), tif.to_str().unwrap());
    // The synthetic cloud declares no CRS: a clear error naming the file, and no output.
    let (ok, _, err) = canopus(&["chm", c, "-o", t]);
    assert!(!ok && err.contains("forest.laz") && err.contains("CRS") && !tif.exists(), "{err}");
    let preset = dir.path().join("canopy.json");
    let (ok, json, _) = canopus(&["params", "canopy"]);
    assert!(ok && json.contains("\"cell_m\": 0.5"), "{json}");
    std::fs::write(&preset, json.replace("\"cell_m\": 0.5", "\"cell_m\": 0.5, \"cel_m\": 1")).unwrap();
    let (ok, _, err) = canopus(&["chm", c, "-o", t, "--epsg", "32612", "--params", preset.to_str().unwrap()]);
    assert!(!ok && err.contains("cel_m") && err.contains("canopy.json"), "unknown key: {err}");
    let (ok, out, err) = canopus(&["chm", c, "-o", t, "--epsg", "32612", "--cell", "0.5"]);
    assert!(ok, "{out}{err}");
    let r = canopus::io::geotiff::read_raster(&tif).unwrap();
    assert_eq!(r.georef.map_crs, canopus::geo::Crs::from_epsg(32612).unwrap());
    assert_eq!((r.nodata, r.georef.pixel_m), (Some(-9999.0), 0.5));
    let (x0, y0) = r.georef.transform.apply(0.0, 0.0);
    assert_eq!((x0, y0), (1000.0, 2015.0), "cell edges on whole multiples of the cell");
    // Heights above the flat ground at 50 m: 0 on open ground, the 1 m roof, stem tops 4.4 m.
    let at = |e: f64, n: f64| {
        let (col, row) = r.georef.transform.invert(e, n).unwrap();
        r.bands[0].data[row as usize * r.width() + col as usize]
    };
    assert!(at(1001.1, 2001.1).abs() < 1e-3 && (at(1010.6, 2010.6) - 1.0).abs() < 1e-3);
    assert!((at(1004.1, 2004.1) - 4.4).abs() < 0.05, "{}", at(1004.1, 2004.1));
    let (ok, out, err) = canopus(&["crowns", t, "--source", "chm", "-o", dir.path().join("m.csv").to_str().unwrap()]);
    assert!(ok, "{out}{err}");
}
