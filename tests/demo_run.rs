//! `canopus demo` as a user runs it: a 1 km loop with drifting odometry, ray-cast OS1-64
//! scans, submaps, maps from the orthophoto (2.1 m georeferencing error) and from a CHM
//! (0.3 m). The test reads the table the demo prints and the files it writes.

use std::process::Command;

/// One row of the printed table: name, fix rate (fraction), RMSE, max, map floor (NaN for "-").
fn rows(stdout: &str) -> Vec<(String, f64, f64, f64, f64)> {
    let num = |s: &str| s.trim().trim_end_matches('%').parse::<f64>().unwrap_or(f64::NAN);
    stdout
        .lines()
        .filter(|l| l.starts_with("| ") && !l.starts_with("| track"))
        .map(|l| {
            let c: Vec<&str> = l.split('|').map(str::trim).collect();
            (c[1].to_string(), num(c[3]) / 100.0, num(c[4]), num(c[5]), num(c[6]))
        })
        .collect()
}

#[test]
fn the_demo_beats_dead_reckoning_and_comes_near_each_maps_floor() {
    let out = std::env::temp_dir().join(format!("canopus-demo-test-{}", std::process::id()));
    let run = Command::new(env!("CARGO_BIN_EXE_canopus")).args(["demo", "--out"]).arg(&out).output().unwrap();
    let stdout = String::from_utf8_lossy(&run.stdout).to_string();
    eprintln!("{stdout}\n{}", String::from_utf8_lossy(&run.stderr));
    assert!(run.status.success());
    let t = rows(&stdout);
    let get = |name: &str| t.iter().find(|r| r.0.starts_with(name)).unwrap_or_else(|| panic!("no row {name}")).clone();
    let dr = get("dead reckoning");
    let ortho = get("consensus, orthophoto");
    let thesis = get("thesis matcher");
    let chm = get("consensus, CHM");
    assert!(dr.2 > 5.0, "dead reckoning drifts over 1 km: {dr:?}");
    assert!(ortho.2 <= 0.5 * dr.2, "track {} vs dead reckoning {}", ortho.2, dr.2);
    assert!(ortho.2 <= ortho.4 + 0.3, "track {} vs the map floor {}", ortho.2, ortho.4);
    assert!(ortho.1 >= 0.5, "fix rate {}", ortho.1);
    // The fixes on this map are about 0.5 m RMS against a 0.23 m floor: the crown tops stand
    // about 1 m from the stems in this world (3 deg lean over 20-30 m, 0.4 m apex offset).
    assert!(chm.2 <= 0.5, "track on the CHM map {}", chm.2);
    assert!(chm.1 >= 0.8, "fix rate on the CHM map {}", chm.1);
    assert!(thesis.2.is_finite(), "the thesis matcher's RMSE is reported: {thesis:?}");
    let png = std::fs::read(out.join("demo.png")).unwrap();
    assert_eq!(&png[1..4], b"PNG");
    assert!(stdout.contains(&out.join("demo.png").display().to_string()), "the demo prints the picture's path");
    let summary: serde_json::Value =
        serde_json::from_slice(&std::fs::read(out.join("consensus_orthophoto_crowns/summary.json")).unwrap()).unwrap();
    assert_eq!(summary["frames"].as_u64(), Some(668));
    // The drift model's scale is 1 +- 2 % (sign from the seed): the run learns its inverse from
    // the fixes on the CHM map to within 1 % (measured 0.9 %: the map's smooth warp stretches
    // the distances between fixes too).
    let chm_summary: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("consensus_chm_crowns_good_map/summary.json")).unwrap())
            .unwrap();
    let scale = chm_summary["odometry_scale"].as_f64().expect("odometry_scale");
    let off = (scale * 1.02 - 1.0).abs().min((scale * 0.98 - 1.0).abs());
    assert!(off < 0.01, "learnt odometry scale {scale}");
    let drift = chm_summary["odometry_heading_drift_deg_per_m"].as_f64().expect("heading drift");
    assert!((drift.abs() - 0.05).abs() < 0.02, "learnt heading drift {drift} deg/m (the model's: +-0.05)");
    let track = std::fs::read_to_string(out.join("consensus_orthophoto_crowns/track.csv")).unwrap();
    assert_eq!(track.lines().count(), 669);
    let _ = std::fs::remove_dir_all(&out);
}
