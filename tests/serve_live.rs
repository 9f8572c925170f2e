//! `canopus serve`: frames of the real Wild-Places V-04 run streamed as JSON lines get the
//! answers `canopus run` gives on the same frames, bad lines get error lines and the loop goes
//! on; the loopback TCP face answers on its connection.

mod common;

use std::io::{BufRead, BufReader, Write};
use std::process::{Command, Stdio};

use canopus::run::merge::{merge_frames, MergeParams};
use canopus::run::odometry::{drifted, DriftParams};
use canopus::run::treeloc::read_run;
use serde_json::{json, Value};

fn frame_line(t: f64, odom: Option<&canopus::tracking::Odometry>, stems: &canopus::map::StemMap) -> String {
    let stems: Vec<[f64; 3]> = stems.stems.iter().map(|s| [s.x, s.y, s.radius_m]).collect();
    let mut v = json!({ "t": t, "stems": stems });
    if let Some(o) = odom {
        v["odom"] = json!({ "dx": o.dx, "dy": o.dy, "dheading_deg": o.dheading_deg });
    }
    v.to_string()
}

fn answers(out: &[u8]) -> Vec<Value> {
    String::from_utf8_lossy(out).lines().map(|l| serde_json::from_str(l).unwrap()).collect()
}

#[test]
fn streamed_wildplaces_frames_get_the_run_answers_and_bad_lines_get_errors() {
    let Some(data) = common::data_dir() else { return };
    let v04 = data.join("WildPlaces/V04");
    let run = read_run(&v04).unwrap();
    let dir = tempfile::tempdir().unwrap();
    let map = dir.path().join("map.csv");
    canopus::io::maps::write_constellation(&map, &merge_frames(&run.frames[..400], &MergeParams::default()).unwrap())
        .unwrap();
    let truth: Vec<_> = run.frames.iter().map(|f| f.truth.unwrap()).collect();
    let times: Vec<f64> = run.frames.iter().map(|f| f.time).collect();
    let odom = drifted(&truth, &times, &DriftParams::default()).unwrap();
    let mut csv = String::from("t,dx,dy,dheading_deg\n");
    odom.iter().for_each(|o| csv.push_str(&format!("{:?},{:?},{:?},{:?}\n", o.t, o.dx, o.dy, o.dheading_deg)));
    std::fs::write(dir.path().join("odom.csv"), csv).unwrap();
    let out = dir.path().join("run");
    let o = common::canopus()
        .args(["run", "--map", map.to_str().unwrap(), "--run", v04.to_str().unwrap(), "--frames", "200..500"])
        .args(["--odometry", dir.path().join("odom.csv").to_str().unwrap(), "-o", out.to_str().unwrap()])
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));

    let mut input = String::new();
    for (k, (f, o)) in run.frames.iter().zip(&odom).enumerate().take(500).skip(200) {
        input.push_str(&frame_line(f.time, (k > 200).then_some(o), &f.stems));
        input.push('\n');
        if k % 50 == 0 {
            input.push_str("{\"t\": \"soon\"}\n");
        }
    }
    let mut child = common::canopus()
        .args(["serve", "--map", map.to_str().unwrap()])
        .stdin(Stdio::piped())
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    let mut stdin = child.stdin.take().unwrap();
    let feeder = std::thread::spawn(move || stdin.write_all(input.as_bytes()).unwrap());
    let o = child.wait_with_output().unwrap();
    feeder.join().unwrap();
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(o.status.success(), "{err}");
    assert!(err.contains("300 frames, 6 error lines; latency median"), "{err}");
    let all = answers(&o.stdout);
    assert_eq!(all.len(), 306, "one answer per line");
    assert!(all
        .iter()
        .filter(|a| a.get("error").is_some())
        .all(|a| a["error"].as_str().unwrap().contains("not a frame")));
    let good: Vec<&Value> = all.iter().filter(|a| a.get("error").is_none()).collect();

    let mut track = csv::Reader::from_path(out.join("track.csv")).unwrap();
    let head = track.headers().unwrap().clone();
    let col = |name: &str| head.iter().position(|h| h == name).unwrap();
    let (state, e, fix) = (col("state"), col("easting"), col("fix_status"));
    let rows: Vec<csv::StringRecord> = track.records().map(|r| r.unwrap()).collect();
    assert_eq!(rows.len(), good.len());
    let mut fixed = 0;
    for (a, r) in good.iter().zip(&rows) {
        assert_eq!(a["state"].as_str(), Some(&r[state]), "frame {}", a["frame"]);
        assert_eq!(a["fix"]["status"].as_str(), Some(&r[fix]), "frame {}", a["frame"]);
        if let Some(easting) = a["pose"]["easting"].as_f64() {
            assert!((easting - r[e].parse::<f64>().unwrap()).abs() < 1e-3, "frame {}", a["frame"]);
        }
        assert!(a["latency_ms"]["total"].as_f64().unwrap() >= 0.0);
        fixed += usize::from(r[fix] == *"fix");
    }
    assert!(fixed > 150, "{fixed} of 300 frames fixed");
}

#[test]
fn the_tcp_face_answers_on_its_connection() {
    let dir = tempfile::tempdir().unwrap();
    let map = dir.path().join("map.csv");
    let mut csv = String::from("easting,northing\n");
    (0..60).for_each(|i| {
        csv.push_str(&format!("{},{}\n", f64::from(i % 10) * 6.5, f64::from(i / 10) * 7.0 + f64::from(i % 4)))
    });
    std::fs::write(&map, csv).unwrap();
    let mut child = common::canopus()
        .args(["serve", "--map", map.to_str().unwrap(), "--listen", "127.0.0.1:0"])
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    let mut stderr = BufReader::new(child.stderr.take().unwrap());
    let mut line = String::new();
    stderr.read_line(&mut line).unwrap();
    let addr = line.trim().rsplit(' ').next().unwrap().to_string();
    assert!(line.contains("listening on 127.0.0.1:"), "{line}");
    let conn = std::net::TcpStream::connect(&addr).unwrap();
    let mut w = conn.try_clone().unwrap();
    w.write_all(b"{\"t\": 0, \"stems\": [[1, 2]]}\nnonsense\n{\"t\": 1, \"odom\": {\"dx\": 1, \"dy\": 0, \"dheading_deg\": 0}, \"stems\": []}\n").unwrap();
    let mut r = BufReader::new(conn);
    let got: Vec<Value> = (0..3)
        .map(|_| {
            let mut l = String::new();
            r.read_line(&mut l).unwrap();
            serde_json::from_str(&l).unwrap()
        })
        .collect();
    child.kill().unwrap();
    let _ = child.wait();
    assert_eq!(got[0]["frame"], 0);
    assert!(got[1]["error"].as_str().unwrap().contains("not a frame"));
    assert_eq!((got[2]["frame"].as_u64(), got[2]["state"].as_str()), (Some(1), Some("lost")));
}

#[test]
fn a_bad_listen_address_is_a_named_error() {
    let dir = tempfile::tempdir().unwrap();
    let map = dir.path().join("map.csv");
    std::fs::write(&map, "easting,northing\n1,2\n3,4\n5,6\n7,9\n").unwrap();
    let o = Command::new(env!("CARGO_BIN_EXE_canopus"))
        .args(["serve", "--map", map.to_str().unwrap(), "--listen", "nowhere"])
        .output()
        .unwrap();
    assert!(!o.status.success());
    assert!(String::from_utf8_lossy(&o.stderr).contains("--listen nowhere"));
}
