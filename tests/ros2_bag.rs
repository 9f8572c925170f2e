//! `canopus run --bag`: ROS 2 bags written by scripts/make_bag.py (Python `mcap`), from a
//! simulated world and from the real Wild-Places V-04 run, give the track of the same run read
//! from its folder; the output bag, read back by the Python `mcap` reader, holds one fix per
//! fix with the input's stamps; damaged bags give named errors after the frames before the
//! damage.

mod common;

use std::path::{Path, PathBuf};
use std::process::Command;
use std::sync::OnceLock;

use serde_json::Value;

const ROOT: &str = env!("CARGO_MANIFEST_DIR");

/// The Python with `mcap`, `mcap_ros2` and `laspy`, or `None` off CI (a notice is printed).
fn python() -> Option<PathBuf> {
    let py = common::tool("python3")?;
    let ok = Command::new(&py).args(["-c", "import mcap, mcap_ros2, laspy, numpy"]).status();
    if ok.is_ok_and(|s| s.success()) {
        return Some(py);
    }
    assert!(std::env::var("CI").as_deref() != Ok("true"), "CI=true but python3 lacks mcap/mcap-ros2-support/laspy");
    eprintln!("NOTICE: python3 has no mcap, mcap-ros2-support or laspy; skipping");
    None
}

fn run_ok(cmd: &mut Command) -> String {
    let o = cmd.output().unwrap();
    let err = String::from_utf8_lossy(&o.stderr).to_string();
    assert!(o.status.success(), "{cmd:?} failed: {err}");
    err
}

fn make_bag(py: &Path, args: &[&str]) {
    run_ok(Command::new(py).arg(Path::new(ROOT).join("scripts/make_bag.py")).args(args));
}

/// read_bag.py's JSON of a bag.
fn read_back(py: &Path, bag: &Path) -> Value {
    let o = Command::new(py).arg(Path::new(ROOT).join("scripts/read_bag.py")).arg(bag).output().unwrap();
    assert!(o.status.success(), "read_bag.py {}: {}", bag.display(), String::from_utf8_lossy(&o.stderr));
    serde_json::from_slice(&o.stdout).unwrap()
}

/// A synthetic world with 30 scans, its CHM crowns as the map, and its bag.
struct SimBag {
    dir: PathBuf,
    bag: PathBuf,
    odom: PathBuf,
    map: PathBuf,
    prior: String,
}

const SIM_FRAMES: usize = 30;

fn sim_bag(py: &Path) -> &'static SimBag {
    static BAG: OnceLock<SimBag> = OnceLock::new();
    BAG.get_or_init(|| {
        let dir = Path::new(env!("CARGO_TARGET_TMPDIR")).join(format!("ros2_bag_{}", std::process::id()));
        let world = dir.join("world");
        let s = |p: &Path| p.to_str().unwrap().to_string();
        run_ok(common::canopus().args(["synth", "-o", &s(&world), "--poses", "30", "--map-error-m", "0.3"]));
        let map = dir.join("map.csv");
        run_ok(common::canopus().args(["crowns", &s(&world.join("chm.tif")), "--source", "chm", "-o", &s(&map)]));
        let (bag, odom) = (dir.join("sim.mcap"), dir.join("odom.csv"));
        make_bag(py, &["sim", &s(&world), &s(&bag), "--odometry-csv", &s(&odom)]);
        let path = std::fs::read_to_string(world.join("path.csv")).unwrap();
        let first: Vec<&str> = path.lines().nth(1).unwrap().split(',').collect();
        let prior = format!("{},{},{}", first[2], first[3], first[4]);
        SimBag { dir, bag, odom, map, prior }
    })
}

/// track.csv as rows of named cells.
fn track(dir: &Path) -> Vec<std::collections::HashMap<String, String>> {
    let mut r = csv::Reader::from_path(dir.join("track.csv")).unwrap();
    let head: Vec<String> = r.headers().unwrap().iter().map(String::from).collect();
    r.records().map(|rec| head.iter().cloned().zip(rec.unwrap().iter().map(String::from)).collect()).collect()
}

/// Asserts two tracks agree: the same states and fix statuses, numbers within `tol` (time
/// and timing columns aside).
fn assert_same_track(a: &Path, b: &Path, tol: f64) {
    let (ta, tb) = (track(a), track(b));
    assert_eq!(ta.len(), tb.len());
    let mut worst = 0.0f64;
    for (ra, rb) in ta.iter().zip(&tb) {
        for (k, va) in ra {
            if k == "t" || k == "ms" {
                continue;
            }
            let vb = &rb[k];
            match (va.parse::<f64>(), vb.parse::<f64>()) {
                (Ok(x), Ok(y)) if x.is_finite() => worst = worst.max((x - y).abs()),
                _ => assert_eq!(va, vb, "frame {}, column {k}", ra["frame"]),
            }
        }
    }
    assert!(worst <= tol, "tracks differ by {worst} (tolerance {tol})");
}

fn stamps(v: &Value, topic: &str) -> Vec<u64> {
    v["messages"][topic].as_array().unwrap().iter().map(|m| m["stamp_ns"].as_u64().unwrap()).collect()
}

#[test]
fn a_simulated_bag_gives_the_folder_track_and_a_bag_of_its_fixes() {
    let Some(py) = python() else { return };
    let b = sim_bag(&py);
    let (folder_out, bag_out) = (b.dir.join("out_folder"), b.dir.join("out_bag"));
    let s = |p: &Path| p.to_str().unwrap().to_string();
    let common = ["--map", &s(&b.map), "--prior", &b.prior];
    run_ok(
        common::canopus()
            .args(["run", "--run", &s(&b.dir.join("world")), "--odometry", &s(&b.odom)])
            .args(common)
            .args(["-o", &s(&folder_out)]),
    );
    let err = run_ok(common::canopus().args(["run", "--bag", &s(&b.bag)]).args(common).args(["-o", &s(&bag_out)]));
    assert!(err.contains("points/s") && err.contains("ms per frame"), "{err}");
    assert_same_track(&folder_out, &bag_out, 1e-3);

    let input = read_back(&py, &b.bag);
    let cloud_stamps = stamps(&input, "/os_cloud");
    assert_eq!(cloud_stamps.len(), SIM_FRAMES);
    let out = read_back(&py, &bag_out.join("canopus.mcap"));
    assert_eq!(out["profile"], "ros2");
    for c in out["channels"].as_array().unwrap() {
        assert_eq!((c["message_encoding"].as_str(), c["schema_encoding"].as_str()), (Some("cdr"), Some("ros2msg")));
        assert_eq!(c["metadata"]["epsg"], "32617");
        assert_eq!(c["metadata"]["frame_id"], "map");
    }
    assert_eq!(stamps(&out, "/canopus/pose"), cloud_stamps, "one filtered pose per frame, at its cloud's stamp");
    let rows = track(&bag_out);
    let fixed: Vec<&std::collections::HashMap<String, String>> =
        rows.iter().filter(|r| r["fix_status"] == "fix").collect();
    let fixes = out["messages"]["/canopus/fix"].as_array().unwrap();
    assert!(!fixes.is_empty());
    assert_eq!(fixes.len(), fixed.len(), "one fix message per fix");
    for (m, r) in fixes.iter().zip(&fixed) {
        let frame: usize = r["frame"].parse().unwrap();
        assert_eq!(m["stamp_ns"].as_u64(), Some(cloud_stamps[frame]));
        assert_eq!(m["log_time_ns"].as_u64(), Some(cloud_stamps[frame]));
        assert_eq!(m["frame_id"], "map");
        let e: f64 = r["fix_easting"].parse().unwrap();
        assert!((m["x"].as_f64().unwrap() - e).abs() < 1e-4, "fix x {} vs track {e}", m["x"]);
    }
    let markers = out["messages"]["/canopus/markers"].as_array().unwrap();
    assert_eq!(markers.len(), SIM_FRAMES);
}

/// The offsets of the chunk records of an MCAP file.
fn chunk_offsets(bytes: &[u8]) -> Vec<usize> {
    let (mut at, mut out) = (8, Vec::new());
    while at + 9 <= bytes.len() {
        let len = u64::from_le_bytes(bytes[at + 1..at + 9].try_into().unwrap()) as usize;
        if bytes[at] == 0x06 {
            out.push(at);
        }
        if bytes[at] == 0x02 {
            break; // the footer
        }
        at += 9 + len;
    }
    out
}

/// Runs `canopus run --bag` on a damaged bag: it fails naming the file and `what`, and the
/// frames before the damage are in track.csv (`frames`: how many, or a range).
fn assert_damaged(b: &SimBag, bag: &Path, what: &str, frames: std::ops::RangeInclusive<usize>) {
    let out = b.dir.join(format!("out_{}", bag.file_stem().unwrap().to_str().unwrap()));
    let o = common::canopus()
        .args(["run", "--map", b.map.to_str().unwrap(), "--prior", &b.prior, "--bag", bag.to_str().unwrap(), "-o"])
        .arg(&out)
        .output()
        .unwrap();
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(!o.status.success(), "{}: {err}", bag.display());
    assert!(!err.contains("panicked"), "{err}");
    let name = bag.file_name().unwrap().to_str().unwrap();
    assert!(err.contains(name) && err.contains(what), "expected '{what}' naming {name}: {err}");
    if frames.end() > &0 {
        let n = track(&out).len();
        assert!(frames.contains(&n), "{n} frames localized before the damage, expected {frames:?}: {err}");
    }
}

#[test]
fn damaged_bags_give_named_errors_after_the_frames_before_the_damage() {
    let Some(py) = python() else { return };
    let b = sim_bag(&py);
    let bytes = std::fs::read(&b.bag).unwrap();

    let truncated = b.dir.join("truncated.mcap");
    std::fs::write(&truncated, &bytes[..bytes.len() * 6 / 10]).unwrap();
    assert_damaged(b, &truncated, "damaged after", 5..=SIM_FRAMES - 5);

    let chunks = chunk_offsets(&bytes);
    assert!(chunks.len() >= 8, "{} chunks", chunks.len());
    let mut bad_crc = bytes.clone();
    bad_crc[chunks[chunks.len() / 2] + 9 + 24] ^= 0x5a; // the chunk's uncompressed_crc
    let crc_bag = b.dir.join("bad_crc.mcap");
    std::fs::write(&crc_bag, &bad_crc).unwrap();
    assert_damaged(b, &crc_bag, "CRC", 2..=SIM_FRAMES - 2);

    let layout = b.dir.join("unknown_layout.mcap");
    let s = |p: &Path| p.to_str().unwrap().to_string();
    let odom = s(&b.dir.join("odom_layout.csv"));
    make_bag(
        &py,
        &["sim", &s(&b.dir.join("world")), &s(&layout), "--odometry-csv", &odom, "--unknown-layout-from", "10"],
    );
    assert_damaged(b, &layout, "unknown field layout: no float32/float64 field 'x'", 10..=10);

    let no_cloud = b.dir.join("no_cloud.mcap");
    let fixes_of = b.dir.join("out_for_no_cloud");
    run_ok(common::canopus().args([
        "run",
        "--map",
        &s(&b.map),
        "--prior",
        &b.prior,
        "--bag",
        &s(&b.bag),
        "-o",
        &s(&fixes_of),
    ]));
    std::fs::copy(fixes_of.join("canopus.mcap"), &no_cloud).unwrap();
    assert_damaged(b, &no_cloud, "no sensor_msgs/msg/PointCloud2 topic; topics: /canopus/fix", 0..=0);
}

#[test]
fn a_wildplaces_bag_gives_the_folder_track() {
    let Some(data) = common::data_dir() else { return };
    let Some(py) = python() else { return };
    let v04 = data.join("WildPlaces/V04");
    let dir = tempfile::tempdir().unwrap();
    let s = |p: &Path| p.to_str().unwrap().to_string();
    let (bag, odom) = (dir.path().join("v04.mcap"), dir.path().join("odom.csv"));
    make_bag(
        &py,
        &["wildplaces", &s(&v04), &s(&bag), "--odometry-csv", &s(&odom), "--heading-drift-deg-per-m", "0.005"],
    );
    let range = ["--map-frames", "0..300", "--frames", "0..500"];
    let (a, b) = (dir.path().join("folder"), dir.path().join("bag"));
    run_ok(
        common::canopus().args(["run", "--run", &s(&v04), "--odometry", &s(&odom)]).args(range).args(["-o", &s(&a)]),
    );
    run_ok(common::canopus().args(["run", "--bag", &s(&bag)]).args(range).args(["-o", &s(&b)]));
    assert_same_track(&a, &b, 1e-3);
    let fixed = track(&b).iter().filter(|r| r["fix_status"] == "fix").count();
    assert!(fixed > 250, "{fixed} of 500 frames fixed");
}
