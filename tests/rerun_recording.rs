//! Rerun sink end to end: `canopus synth` a small world, `canopus simulate --rrd`, then read
//! the recording back with the viewer CLI of the pinned version (`rerun rrd print`, installed
//! by `.ci/run`) and check entity paths, archetypes, the blueprint and the `pose` timeline.

mod common;

#[cfg(feature = "rerun")]
use std::collections::{BTreeMap, BTreeSet};
use std::path::Path;
use std::process::Command;

/// Poses of the small world's one path.
const POSES: usize = 6;

/// Runs `cmd`, panicking with its stderr on failure; returns stdout.
fn run_ok(cmd: &mut Command) -> String {
    let out = cmd.output().expect("command starts");
    assert!(out.status.success(), "{cmd:?} failed:\n{}", String::from_utf8_lossy(&out.stderr));
    String::from_utf8(out.stdout).expect("utf-8 output")
}

/// A small synthetic world (scans are ray cast by `simulate`, not written).
fn small_world(dir: &Path) {
    let w = dir.join("world");
    let n = POSES.to_string();
    // A small, accurate map so that the thesis matcher fixes (and logs pairs and covariances).
    let args = ["synth", "--size-m", "80", "--poses", &n, "--seed", "5", "--map-error-m", "0.3"];
    let args = [&args[..], &["--trees-per-ha", "500", "--no-scans", "-o"]].concat();
    run_ok(common::canopus().args(args).arg(&w));
}

/// Per entity path: archetype:component columns and the row count, from `rerun rrd print`.
#[cfg(feature = "rerun")]
fn chunks(print: &str) -> BTreeMap<String, (BTreeSet<String>, usize)> {
    let mut out: BTreeMap<String, (BTreeSet<String>, usize)> = BTreeMap::new();
    for line in print.lines().filter(|l| l.starts_with("Chunk(")) {
        let rows: usize = line.split(" with ").nth(1).and_then(|s| s.split(' ').next()).unwrap().parse().unwrap();
        let mut parts = line.split(" - ");
        let entity = parts.nth(1).expect("entity path").trim().to_string();
        let cols = line.split("data columns: [").nth(1).map_or("", |s| s.trim_end_matches(']'));
        let e = out.entry(entity).or_default();
        e.0.extend(cols.split([' ', ',']).filter(|c| !c.is_empty()).map(str::to_string));
        e.1 += rows;
    }
    out
}

/// Index (timeline) names of the chunks of `entity`, from `rerun rrd print -vv`.
#[cfg(feature = "rerun")]
fn indexes_of(print_vv: &str, entity: &str) -> BTreeSet<String> {
    let mut out = BTreeSet::new();
    let mut inside = false;
    for line in print_vv.lines() {
        if line.starts_with("Chunk(") {
            inside = line.contains(&format!(" - {entity} - "));
        } else if inside {
            for part in line.split("index_name: ").skip(1) {
                out.insert(part.split_whitespace().next().unwrap_or("").to_string());
            }
        }
    }
    out
}

#[cfg(feature = "rerun")]
#[test]
fn simulate_records_rrd_and_the_viewer_reads_it_back() {
    let dir = tempfile::tempdir().unwrap();
    small_world(dir.path());
    let rrd = dir.path().join("sim.rrd");
    // The thesis's own rule (an estimate at every pose): 7-stem scans at its 2 m match
    // distance never pass the density test on this map, and the fix entities need fixes.
    let params = dir.path().join("thesis.json");
    std::fs::write(&params, r#"{"matching": {"thesis": {"max_false_alarm": 1.0}}}"#).unwrap();
    let sim = ["simulate", "--detector", "lidar", "--localizer", "thesis", "--world"];
    let (world, out) = (dir.path().join("world"), dir.path().join("out"));
    let mut cmd = common::canopus();
    cmd.args(sim).arg(&world).arg("-o").arg(&out).arg("--rrd").arg(&rrd).arg("--params").arg(&params);
    run_ok(&mut cmd);
    let size = std::fs::metadata(&rrd).expect("the .rrd was written").len();
    assert!(size > 10_000, "recording too small: {size} bytes");
    let poses_csv = std::fs::read_to_string(dir.path().join("out/poses.csv")).unwrap();
    let n_poses = poses_csv.lines().count() - 1;
    assert_eq!(n_poses, POSES);
    let fixes = poses_csv.lines().skip(1).filter(|l| l.contains(",fix,")).count();
    assert!(fixes > 0, "the world must give fixes for the fix entities to be logged");

    let Some(rerun) = common::tool("rerun") else { return };
    run_ok(Command::new(&rerun).args(["rrd", "verify"]).arg(&rrd));
    let print = run_ok(Command::new(&rerun).args(["rrd", "print"]).arg(&rrd));
    assert!(print.contains("Blueprint"), "no blueprint store in the recording:\n{print}");
    let ch = chunks(&print);
    let expect: [(&str, &[&str]); 14] = [
        ("/world/ortho", &["Image:buffer", "Transform3D:translation"]),
        ("/world/constellation", &["Points2D:positions", "Points2D:radii"]),
        ("/world/path/true", &["LineStrips2D:strips"]),
        ("/world/path/estimated", &["LineStrips2D:strips"]),
        ("/world/robot/true", &["Points2D:positions"]),
        ("/world/robot/true/heading", &["Arrows2D:vectors"]),
        ("/world/robot/fix/covariance", &["LineStrips2D:strips"]),
        ("/world/matching/pairs", &["LineStrips2D:strips"]),
        ("/robot/scan", &["Points3D:positions", "Points3D:colors"]),
        ("/robot/slice", &["Points3D:positions"]),
        ("/robot/stems", &["Cylinders3D:centers", "Cylinders3D:radii"]),
        ("/metrics/error_m", &["Scalars:scalars"]),
        ("/metrics/histogram", &["BarChart:values"]),
        ("/params/simulate", &["TextDocument:text"]),
    ];
    for (entity, comps) in expect {
        let (cols, _) = ch.get(entity).unwrap_or_else(|| panic!("{entity} not in the recording; have {:?}", ch.keys()));
        for c in comps {
            assert!(cols.contains(*c), "{entity}: no {c}; columns {cols:?}");
        }
    }
    // One true pose and one scan per simulated pose, on the `pose` timeline.
    assert_eq!(ch["/world/robot/true"].1, n_poses, "rows of /world/robot/true");
    assert_eq!(ch["/robot/scan"].1, n_poses, "rows of /robot/scan");
    assert_eq!(ch["/metrics/error_m"].1, fixes, "one error per fix");
    let vv = run_ok(Command::new(&rerun).args(["rrd", "print", "-vv"]).arg(&rrd));
    for entity in ["/world/robot/true", "/robot/scan", "/metrics/error_m"] {
        assert!(indexes_of(&vv, entity).contains("pose"), "{entity} is not on the pose timeline");
    }
    assert!(!indexes_of(&vv, "/world/constellation").contains("pose"), "the map must be static");
}

#[cfg(not(feature = "rerun"))]
#[test]
fn rerun_flags_without_the_feature_are_a_clear_error() {
    let dir = tempfile::tempdir().unwrap();
    small_world(dir.path());
    let out = common::canopus()
        .args(["simulate", "--world"])
        .arg(dir.path().join("world"))
        .arg("-o")
        .arg(dir.path().join("out"))
        .args(["--rrd", "x.rrd"])
        .output()
        .unwrap();
    assert!(!out.status.success());
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(err.contains("without Rerun support"), "{err}");
}
