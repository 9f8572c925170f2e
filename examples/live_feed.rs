//! Feeds a recorded run to `canopus serve` as its frames would arrive live: writes the map
//! merged from frames A..B of the run, then prints one JSON frame per line (levelled stems and
//! the drifted odometry since the previous frame, canopus's drift model with its defaults).
//!
//! ```sh
//! cargo run --release --example live_feed -- ../shared/data/WildPlaces/V04 /tmp/v04_map.csv 0..600 > /tmp/frames.jsonl
//! target/release/canopus serve --map /tmp/v04_map.csv < /tmp/frames.jsonl > /tmp/answers.jsonl
//! ```

use canopus::run::merge::{merge_frames, MergeParams};
use canopus::run::odometry::{drifted, DriftParams};
use canopus::run::treeloc::read_run;
use std::io::Write;

fn main() -> canopus::Result<()> {
    let args: Vec<String> = std::env::args().collect();
    let [_, run_dir, map_path, range] = args.as_slice() else {
        eprintln!("usage: live_feed RUN_DIR MAP_OUT.csv A..B");
        std::process::exit(2);
    };
    let run = read_run(run_dir.as_ref())?;
    let (a, b) = range.split_once("..").expect("A..B");
    let map_frames = &run.frames[a.parse::<usize>().expect("A")..b.parse::<usize>().expect("B")];
    canopus::io::maps::write_constellation(map_path.as_ref(), &merge_frames(map_frames, &MergeParams::default())?)?;
    let truth: Vec<_> = run.frames.iter().filter_map(|f| f.truth).collect();
    let times: Vec<f64> = run.frames.iter().map(|f| f.time).collect();
    let odom = drifted(&truth, &times, &DriftParams::default())?;
    let mut out = std::io::stdout().lock();
    for (k, f) in run.frames.iter().enumerate() {
        let stems: Vec<[f64; 3]> = f.stems.stems.iter().map(|s| [s.x, s.y, s.radius_m]).collect();
        let mut line = serde_json::json!({ "t": f.time, "stems": stems });
        if k > 0 {
            line["odom"] =
                serde_json::json!({ "dx": odom[k].dx, "dy": odom[k].dy, "dheading_deg": odom[k].dheading_deg });
        }
        if writeln!(out, "{line}").is_err() {
            break;
        }
    }
    Ok(())
}
