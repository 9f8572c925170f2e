//! Crash-safe outputs: every writer (maps as CSV, GeoJSON and GeoPackage, stems, the index,
//! labels, tracks, clouds, `.rrd` recordings) is killed with SIGKILL at random points while it
//! saves, over and over; after each kill the file is checked: still the old version, or the
//! new one complete, never a mix or a torn file.
//!
//! The writing process is this test binary run again with `CRASH_WRITER` set: it rewrites one
//! file with version A, then B, then A, ... until killed. The parent writes A and B once
//! itself to know them, reads every file back with the library's own reader, and counts the
//! kills that landed inside a save (a temporary file left behind) so that the test shows it
//! interrupted writes, not only the pauses between them.

mod common;

use std::io::BufRead;
use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

use canopus::io::labels::{Label, LabelKind};
use canopus::matching::{GlobalIndex, IndexParams};
use canopus::tracking::{FixUse, TrackPoint};
use canopus::{Cloud, Constellation, MapTree, Stem, StemMap};

/// Kills per writer: at least `MIN_KILLS`, more until `WANT_INSIDE` of them landed inside a
/// save, at most `MAX_KILLS`.
const MIN_KILLS: usize = 8;
const WANT_INSIDE: usize = 3;
const MAX_KILLS: usize = 40;

/// The writers under test, by name and output file name.
const WRITERS: [(&str, &str); 9] = [
    ("map_csv", "map.csv"),
    ("map_geojson", "map.geojson"),
    ("map_gpkg", "map.gpkg"),
    ("stems", "stems.csv"),
    ("index", "map.idx"),
    ("labels", "labels.csv"),
    ("track", "track.csv"),
    ("cloud", "cloud.laz"),
    ("rrd", "run.rrd"),
];

/// Deterministic points for version `v` (0 = A, 1 = B): a map, stems, a cloud.
fn points(v: u64, n: usize) -> Vec<[f64; 2]> {
    let mut s = 0x9e37_79b9_7f4a_7c15u64 ^ (v + 1).wrapping_mul(0x2545_f491_4f6c_dd1d);
    let mut next = move || {
        s ^= s << 13;
        s ^= s >> 7;
        s ^= s << 17;
        (s >> 11) as f64 / (1u64 << 53) as f64
    };
    (0..n).map(|_| [500_000.0 + 2_000.0 * next(), 5_000_000.0 + 2_000.0 * next()]).collect()
}

fn map(v: u64) -> Constellation {
    let trees = points(v, 40_000 + 5_000 * v as usize).iter().map(|p| MapTree::at(p[0], p[1])).collect();
    Constellation { crs: canopus::geo::Crs::from_epsg(32633).ok(), trees }
}

/// Writes version `v` of `writer`'s file at `path`.
fn write(writer: &str, path: &Path, v: u64) {
    let r = match writer {
        "map_csv" | "map_geojson" | "map_gpkg" => canopus::write_constellation(path, &map(v)),
        "stems" => {
            let stems = points(v, 60_000).iter().map(|p| Stem::at(p[0] - 500_000.0, p[1] - 5_000_000.0)).collect();
            canopus::write_stems(path, &StemMap { stems })
        }
        "index" => {
            let trees = points(v, 4_000 + 500 * v as usize);
            GlobalIndex::build(&trees, 32633, &IndexParams::default()).save(path)
        }
        "labels" => {
            let kind = |i: usize| if i.is_multiple_of(3) { LabelKind::Crown } else { LabelKind::Stem };
            let l: Vec<Label> = points(v, 50_000 + 1_000 * v as usize)
                .iter()
                .enumerate()
                .map(|(i, p)| Label { kind: kind(i), x: p[0], y: p[1], radius_m: 0.2 })
                .collect();
            canopus::io::labels::save(path, &l, Some(32633))
        }
        "track" => canopus::tracking::write_track(path, &track(v)),
        "cloud" => {
            let xyz: Vec<[f64; 3]> = points(v, 150_000).iter().map(|p| [p[0], p[1], 100.0 + p[0] % 7.0]).collect();
            canopus::io::cloud::write_cloud(path, &Cloud::from_world(&xyz))
        }
        "rrd" => record(path, v),
        other => panic!("no writer '{other}'"),
    };
    r.unwrap_or_else(|e| panic!("{writer}: {e}"));
}

fn track(v: u64) -> Vec<TrackPoint> {
    let c = [[0.04, 0.0, 0.0], [0.0, 0.04, 0.0], [0.0, 0.0, 1.0]];
    let p = |(i, q): (usize, &[f64; 2])| TrackPoint {
        t: i as f64 * 0.1,
        easting: q[0],
        northing: q[1],
        heading_deg: (i % 360) as f64,
        covariance: c,
        fix: if i.is_multiple_of(5) { FixUse::Used } else { FixUse::None },
    };
    points(v, 40_000).iter().enumerate().map(p).collect()
}

/// A recording of version `v`'s map; B also logs its params, so A and B differ in entities.
fn record(path: &Path, v: u64) -> canopus::Result<()> {
    let mut rec = canopus::viz::Recorder::save(path)?;
    rec.log_constellation(&map(v))?;
    if v == 1 {
        rec.log_params("matching", &canopus::MatchParams::default())?;
    }
    rec.finish()
}

/// What a file holds, read back with the library's reader (the `rerun` CLI for `.rrd`);
/// `Err` when it cannot be read.
fn fingerprint(writer: &str, path: &Path) -> Result<String, String> {
    let sums = |n: usize, it: &mut dyn Iterator<Item = (f64, f64)>| {
        let (a, b) = it.fold((0.0, 0.0), |s, p| (s.0 + p.0, s.1 + p.1));
        format!("{n} {a:.3} {b:.3}")
    };
    let e = |e: canopus::Error| e.to_string();
    Ok(match writer {
        "map_csv" | "map_geojson" | "map_gpkg" => {
            let m = canopus::read_constellation(path).map_err(e)?;
            sums(m.trees.len(), &mut m.trees.iter().map(|t| (t.easting, t.northing)))
        }
        "stems" => {
            let m = canopus::read_stems(path).map_err(e)?;
            sums(m.stems.len(), &mut m.stems.iter().map(|s| (s.x, s.y)))
        }
        "index" => format!("{:016x}", fnv(&GlobalIndex::load(path).map_err(e)?.to_bytes())),
        "labels" => {
            let l = canopus::io::labels::load(path).map_err(e)?;
            sums(l.len(), &mut l.iter().map(|l| (l.x, l.y)))
        }
        "labels_geojson" => {
            let g = std::fs::read_to_string(canopus::io::labels::geojson_path(path)).map_err(|e| e.to_string())?;
            let v: serde_json::Value = serde_json::from_str(&g).map_err(|e| format!("labels GeoJSON: {e}"))?;
            format!("{} features", v["features"].as_array().map_or(0, Vec::len))
        }
        "track" => std::fs::read_to_string(path).map_err(|e| e.to_string())?,
        "cloud" => {
            let c = canopus::read_cloud(path).map_err(e)?;
            sums(c.len(), &mut (0..c.len()).map(|i| (c.world(i)[0], c.world(i)[2])))
        }
        "rrd" => rrd_entities(path)?,
        other => panic!("no writer '{other}'"),
    })
}

/// FNV-1a of `b`.
fn fnv(b: &[u8]) -> u64 {
    b.iter().fold(0xcbf2_9ce4_8422_2325, |h, &x| (h ^ u64::from(x)).wrapping_mul(0x0100_0000_01b3))
}

/// The entity paths of a recording's chunks (its own, not the blueprint's), from `rerun rrd print` (which fails on a torn file).
fn rrd_entities(path: &Path) -> Result<String, String> {
    let rerun = common::tool("rerun").ok_or("no rerun CLI")?;
    let out = Command::new(rerun).args(["rrd", "print"]).arg(path).output().map_err(|e| e.to_string())?;
    if !out.status.success() {
        return Err(String::from_utf8_lossy(&out.stderr).into_owned());
    }
    let text = String::from_utf8_lossy(&out.stdout);
    // The blueprint's entities carry random ids: keep the recording's own.
    let ours = |e: &&str| e.starts_with("/world") || e.starts_with("/params");
    let mut entities: Vec<&str> = text
        .lines()
        .filter(|l| l.starts_with("Chunk("))
        .filter_map(|l| l.split(" - ").nth(1))
        .map(str::trim)
        .filter(ours)
        .collect();
    entities.sort_unstable();
    entities.dedup();
    Ok(entities.join(" "))
}

/// The files one save writes, each replaced on its own: labels write a CSV and a GeoJSON.
fn parts(writer: &str) -> Vec<&str> {
    if writer == "labels" {
        vec!["labels", "labels_geojson"]
    } else {
        vec![writer]
    }
}

/// Whether a temporary file appears in `dir` before `deadline` (polled every 0.1 ms).
fn wait_for_temporary(dir: &Path, deadline: Instant) -> bool {
    while Instant::now() < deadline {
        let names = std::fs::read_dir(dir).unwrap().filter_map(|e| e.ok()?.file_name().into_string().ok());
        if names.into_iter().any(|n| is_temporary(&n)) {
            return true;
        }
        std::thread::sleep(Duration::from_micros(100));
    }
    false
}

fn is_temporary(name: &str) -> bool {
    name.starts_with('.') && name.contains(".tmp")
}

/// Temporary files in `dir` (a save under way when the process died), removed.
fn take_temporaries(dir: &Path) -> usize {
    let temps: Vec<PathBuf> = std::fs::read_dir(dir)
        .unwrap()
        .map(|e| e.unwrap().path())
        .filter(|p| p.file_name().and_then(|n| n.to_str()).is_some_and(is_temporary))
        .collect();
    temps.iter().for_each(|t| std::fs::remove_file(t).unwrap());
    temps.len()
}

/// The child: rewrites `CRASH_PATH` with A, B, A, ... and says "saved" after each.
#[test]
fn crash_writer_child_rewrites_its_file_until_killed() {
    let Ok(writer) = std::env::var("CRASH_WRITER") else {
        // Run as a plain test: one save of each writer reads back as what was written.
        let dir = tempfile::tempdir().unwrap();
        for (w, name) in WRITERS.iter().filter(|(w, _)| *w != "rrd" || common::tool("rerun").is_some()) {
            let (a, b) = (dir.path().join(format!("a-{name}")), dir.path().join(format!("b-{name}")));
            write(w, &a, 0);
            write(w, &b, 1);
            for part in parts(w) {
                let (fa, fb) = (fingerprint(part, &a).unwrap(), fingerprint(part, &b).unwrap());
                assert_ne!(fa, fb, "{part}: versions A and B must differ");
            }
        }
        return;
    };
    let path = PathBuf::from(std::env::var("CRASH_PATH").unwrap());
    for v in (0..2).cycle() {
        write(&writer, &path, v);
        println!("saved");
    }
}

/// Kills one writer again and again; returns the kills and how many landed inside a save.
fn kill_repeatedly(writer: &str, dir: &Path, name: &str, rng: &mut u64) -> (usize, usize) {
    let path = dir.join(name);
    let (ref_a, ref_b) = (dir.join(format!("ref-a-{name}")), dir.join(format!("ref-b-{name}")));
    let t = Instant::now();
    write(writer, &ref_a, 0);
    let save = t.elapsed();
    write(writer, &ref_b, 1);
    let known: Vec<[String; 2]> =
        parts(writer).iter().map(|p| [fingerprint(p, &ref_a).unwrap(), fingerprint(p, &ref_b).unwrap()]).collect();
    write(writer, &path, 0);
    let (mut inside, mut k) = (0, 0);
    while k < MIN_KILLS || (inside < WANT_INSIDE && k < MAX_KILLS) {
        k += 1;
        let mut child = Command::new(std::env::current_exe().unwrap())
            .args(["--exact", "crash_writer_child_rewrites_its_file_until_killed", "--nocapture", "--test-threads=1"])
            .env("CRASH_WRITER", writer)
            .env("CRASH_PATH", &path)
            .stdout(Stdio::piped())
            .stderr(Stdio::null())
            .spawn()
            .unwrap();
        // Wait for a first save. Then every other kill comes at a random point of the next
        // save; the others once its temporary file appears (the writing itself, which is a
        // small part of a save that formats first), after a random delay of up to 2 ms.
        let mut lines = std::io::BufReader::new(child.stdout.take().unwrap()).lines();
        while let Some(Ok(l)) = lines.next() {
            if l.contains("saved") {
                break;
            }
        }
        *rng = rng.wrapping_mul(6364136223846793005).wrapping_add(1442695040888963407);
        let frac = (*rng >> 33) as f64 / (1u64 << 31) as f64;
        if k % 2 == 0 && wait_for_temporary(dir, Instant::now() + 4 * save) {
            std::thread::sleep(Duration::from_secs_f64(0.002 * frac));
        } else {
            std::thread::sleep(Duration::from_secs_f64(save.as_secs_f64() * frac));
        }
        child.kill().unwrap();
        let status = child.wait().unwrap();
        assert!(!status.success(), "{writer}: the writer ended by itself: {status:?}");
        inside += usize::from(take_temporaries(dir) > 0);
        for (part, known) in parts(writer).iter().zip(&known) {
            let got = fingerprint(part, &path)
                .unwrap_or_else(|e| panic!("{part}: kill {k} left {} unreadable: {e}", path.display()));
            assert!(
                known.contains(&got),
                "{part}: kill {k} left a file that is neither the old nor the new version: {:.300} vs {:.300?}",
                got,
                known
            );
        }
    }
    (k, inside)
}

#[test]
fn a_save_killed_at_random_points_leaves_the_old_file_or_the_new_one_complete() {
    let dir = tempfile::tempdir().unwrap();
    let mut rng = 7u64;
    let mut report = Vec::new();
    for (writer, name) in WRITERS {
        if writer == "rrd" && common::tool("rerun").is_none() {
            continue;
        }
        let (kills, inside) = kill_repeatedly(writer, dir.path(), name, &mut rng);
        report.push(format!("{writer} {inside}/{kills}"));
        assert!(inside > 0, "{writer}: no kill of {kills} landed inside a save; the test showed nothing");
    }
    eprintln!("kills inside a save: {}", report.join(", "));
}
