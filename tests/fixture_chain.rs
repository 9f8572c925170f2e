//! The whole chain on the tiny committed fixtures (tests/fixtures, written by tifffile and
//! laspy: `scripts/make_fixtures.py`), so the file readers and every stage run in each test
//! build, with or without ../shared/data: a 0.2 m orthophoto -> crowns, a ground scan ->
//! stems, the stems in a robot frame -> a fix, through the library and through the CLI.

mod common;

use std::path::{Path, PathBuf};

use canopus::{crowns, read_cloud, stems, Localizer, Overhead, Prior, Status, Stem, StemMap};

fn fixture(name: &str) -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/fixtures").join(name)
}

/// The plot's trees: (easting, northing, stem radius).
fn truth() -> Vec<(f64, f64, f64)> {
    let text = std::fs::read_to_string(fixture("plot_trees.csv")).unwrap();
    text.lines()
        .skip(1)
        .map(|l| {
            let v: Vec<f64> = l.split(',').map(|x| x.parse().unwrap()).collect();
            (v[0], v[1], v[3])
        })
        .collect()
}

fn nearest(t: &[(f64, f64, f64)], e: f64, n: f64) -> (f64, f64) {
    t.iter().map(|&(te, tn, r)| ((te - e).hypot(tn - n), r)).min_by(|a, b| a.0.total_cmp(&b.0)).unwrap()
}

/// Where the robot stands in the plot (map frame).
const ROBOT: [f64; 2] = [404220.0, 3285141.0];

/// The stems turned by `heading` and moved to a robot at `robot` (map frame).
fn in_robot_frame(m: &StemMap, robot: [f64; 2], heading: f64) -> StemMap {
    let (s, c) = heading.sin_cos();
    let stems = m
        .stems
        .iter()
        .map(|st| {
            let (dx, dy) = (st.x - robot[0], st.y - robot[1]);
            Stem { x: c * dx + s * dy, y: -s * dx + c * dy, ..*st }
        })
        .collect();
    StemMap { stems }
}

#[test]
fn orthophoto_and_scan_fixtures_give_the_trees_and_a_fix() {
    let t = truth();
    let map = crowns(Overhead::File(&fixture("plot_ortho.tif")), &Default::default(), &Default::default()).unwrap();
    let map = map.constellation;
    assert_eq!(map.crs.map(|c| c.epsg()), Some(32617));
    assert_eq!(map.trees.len(), t.len());
    for tree in &map.trees {
        assert!(nearest(&t, tree.easting, tree.northing).0 < 0.5, "crown at {} {}", tree.easting, tree.northing);
    }
    let cloud = read_cloud(&fixture("plot_tls.laz")).unwrap();
    assert_eq!(cloud.crs.map(|c| c.epsg()), Some(32617));
    let found = stems(&cloud, &Default::default()).unwrap().stems;
    assert_eq!(found.stems.len(), t.len());
    for s in &found.stems {
        let (d, r) = nearest(&t, s.x, s.y);
        assert!(d < 0.05 && (s.radius_m - r).abs() < 0.02, "stem at {} {}: {d} m, r {}", s.x, s.y, s.radius_m);
    }
    let robot = ROBOT;
    let heading = 40f64.to_radians();
    let scan = in_robot_frame(&found, robot, heading);
    let loc = Localizer::new(&map, &Default::default()).unwrap();
    let prior = Prior::new(robot[0] + 4.0, robot[1] - 3.0, None);
    let fix = loc.localize(&scan, Some(&prior));
    assert_eq!(fix.status, Status::Fix, "{}", fix.reason);
    let pose = fix.pose().expect("a pose");
    assert!((pose.e - robot[0]).hypot(pose.n - robot[1]) < 0.3, "{fix:?}");
    assert!((pose.heading_deg() - 40.0).abs() < 1.0, "{}", pose.heading_deg());
    // Without a prior, eight trees may not prove a place: a fix must be right, or no fix.
    let lost = loc.localize(&scan, None);
    if lost.status == Status::Fix {
        assert!(lost.pose().is_some_and(|p| (p.e - robot[0]).hypot(p.n - robot[1]) < 0.3), "{lost:?}");
    }
}

#[test]
fn the_cli_maps_detects_and_localizes_on_the_fixtures() {
    let dir = tempfile::tempdir().unwrap();
    let (map, stems) = (dir.path().join("map.geojson"), dir.path().join("stems.csv"));
    let run = |args: &[&std::ffi::OsStr]| {
        let o = common::canopus().args(args).output().unwrap();
        assert!(o.status.success(), "{args:?}: {}", String::from_utf8_lossy(&o.stderr));
        String::from_utf8_lossy(&o.stdout).into_owned()
    };
    let ortho = fixture("plot_ortho.tif");
    let laz = fixture("plot_tls.laz");
    run(&["crowns".as_ref(), ortho.as_ref(), "-o".as_ref(), map.as_ref()]);
    run(&["stems".as_ref(), laz.as_ref(), "-o".as_ref(), stems.as_ref()]);
    // The CLI's stems moved into the robot frame of the library test, the prior 5 m off.
    let robot_stems = dir.path().join("robot.csv");
    let scan = in_robot_frame(&canopus::read_stems(&stems).unwrap(), ROBOT, 40f64.to_radians());
    canopus::write_stems(&robot_stems, &scan).unwrap();
    let prior = format!("{},{}", ROBOT[0] + 4.0, ROBOT[1] - 3.0);
    let args = [
        "--map".as_ref(),
        map.as_os_str(),
        "--stems".as_ref(),
        robot_stems.as_os_str(),
        "--prior".as_ref(),
        prior.as_ref(),
    ];
    let out = run(&[&["localize".as_ref()], &args[..]].concat());
    let fix: serde_json::Value = serde_json::from_str(&out).unwrap();
    assert_eq!(fix["status"], "fix", "{out}");
    let (e, n) = (fix["easting"].as_f64().unwrap(), fix["northing"].as_f64().unwrap());
    assert!((e - ROBOT[0]).hypot(n - ROBOT[1]) < 0.3, "{out}");
    assert_eq!(fix["matched"], 8, "{out}");
}
