//! The live mode: frames arrive one at a time as JSON lines, each is answered with one JSON
//! line, and a bad frame gets an error line while the session goes on.
//!
//! A frame ([`LiveFrame`]), one JSON object per line:
//!
//! ```json
//! {"t": 12.5, "odom": {"dx": 0.98, "dy": 0.01, "dheading_deg": 0.4}, "stems": [[3.1, -2.0, 0.15], [8.4, 1.2]]}
//! ```
//!
//! - `t`: the frame's time, seconds, increasing;
//! - `odom`: the motion since the previous frame, in that frame's robot frame (x forward, y left,
//!   metres, heading counter-clockwise); required from the second frame on;
//! - `stems`: stems in the levelled robot frame, `[x, y]` or `[x, y, radius_m]`; or `points`:
//!   the raw levelled cloud `[[x, y, z], ...]` (z up from the ground below the robot) with
//!   `sensor_z_m`, whose stems the stem pipeline finds.
//!
//! The answer: `{"frame", "t", "state", "pose": {"easting", "northing", "heading_deg",
//! "covariance"} | null, "fix": <the matcher's fix JSON>, "latency_ms": {"stems", "localize",
//! "total"}}`; for a bad frame `{"error": "...", "line": n}`.

use serde::Deserialize;
use serde_json::{json, Value};

use super::pipeline::{RunParams, RunState};
use super::Frame;
use crate::error::Result;
use crate::io::cloud::Cloud;
use crate::lidar::StemParams;
use crate::map::{Stem, StemMap};
use crate::matching::{Localizer, Prior};
use crate::sim::lidar_stems::LidarStems;
use crate::tracking::Odometry;

/// The motion since the previous frame.
#[derive(Debug, Clone, Copy, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct LiveOdometry {
    /// Forward, metres.
    pub dx: f64,
    /// Leftward, metres.
    pub dy: f64,
    /// Heading change, degrees counter-clockwise.
    pub dheading_deg: f64,
}

/// One frame on the wire (module docs).
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct LiveFrame {
    /// Time, seconds.
    pub t: f64,
    /// Motion since the previous frame.
    #[serde(default)]
    pub odom: Option<LiveOdometry>,
    /// Stems `[x, y]` or `[x, y, radius_m]`.
    #[serde(default)]
    pub stems: Option<Vec<Vec<f64>>>,
    /// A raw levelled cloud.
    #[serde(default)]
    pub points: Option<Vec<[f64; 3]>>,
    /// The sensor's height above the robot frame's origin, with `points`.
    #[serde(default)]
    pub sensor_z_m: Option<f64>,
}

/// A live session over one map.
pub struct LiveSession<'a> {
    state: RunState<'a>,
    detector: LidarStems,
    frames: usize,
    lines: usize,
    last_t: f64,
    /// Total latency of each answered frame, milliseconds.
    pub latencies_ms: Vec<f64>,
    /// Error lines written.
    pub errors: usize,
}

impl<'a> LiveSession<'a> {
    /// A session over `loc`'s map, started at `prior` (lost without one).
    pub fn new(
        loc: &'a Localizer,
        prior: Option<&Prior>,
        run: &RunParams,
        stems: &StemParams,
    ) -> Result<LiveSession<'a>> {
        let state = RunState::new(loc, prior, run)?;
        let detector = LidarStems::new(stems)?;
        Ok(LiveSession {
            state,
            detector,
            frames: 0,
            lines: 0,
            last_t: f64::NEG_INFINITY,
            latencies_ms: Vec::new(),
            errors: 0,
        })
    }

    /// The answer to one input line (module docs); blank lines get none.
    pub fn answer(&mut self, line: &str) -> Option<String> {
        self.lines += 1;
        if line.trim().is_empty() {
            return None;
        }
        let t0 = web_time::Instant::now();
        let out = match self.frame_of(line) {
            Ok((frame, odom, stems_ms)) => self.step(&frame, &odom, stems_ms, t0),
            Err(why) => {
                self.errors += 1;
                json!({ "error": why, "line": self.lines })
            }
        };
        Some(out.to_string())
    }

    fn frame_of(&mut self, line: &str) -> std::result::Result<(Frame, Odometry, f64), String> {
        let f: LiveFrame = serde_json::from_str(line).map_err(|e| format!("not a frame: {e}"))?;
        if !(f.t.is_finite() && f.t > self.last_t) {
            return Err(format!("t {} is not a finite time after the previous frame's {}", f.t, self.last_t));
        }
        let odom = match (f.odom, self.frames) {
            (Some(o), _) if [o.dx, o.dy, o.dheading_deg].iter().all(|v| v.is_finite()) => o,
            (Some(_), _) => return Err("odom has a non-finite value".into()),
            (None, 0) => LiveOdometry { dx: 0.0, dy: 0.0, dheading_deg: 0.0 },
            (None, _) => return Err("odom (the motion since the previous frame) is missing".into()),
        };
        let t0 = web_time::Instant::now();
        let stems = self.stems_of(&f)?;
        let stems_ms = t0.elapsed().as_secs_f64() * 1e3;
        self.last_t = f.t;
        let odom = Odometry { t: f.t, dx: odom.dx, dy: odom.dy, dheading_deg: odom.dheading_deg };
        Ok((Frame { time: f.t, stems, truth: None }, odom, stems_ms))
    }

    fn stems_of(&self, f: &LiveFrame) -> std::result::Result<StemMap, String> {
        match (&f.stems, &f.points) {
            (Some(s), None) => stem_list(s),
            (None, Some(p)) => {
                let z = f.sensor_z_m.filter(|z| z.is_finite()).ok_or("points need a finite sensor_z_m")?;
                if p.iter().flatten().any(|v| !v.is_finite()) {
                    return Err("a point has a non-finite coordinate".into());
                }
                Ok(self.detector.stems_of(&Cloud::from_world(p), z).0)
            }
            _ => Err("give exactly one of stems or points".into()),
        }
    }

    fn step(&mut self, frame: &Frame, odom: &Odometry, stems_ms: f64, t0: web_time::Instant) -> Value {
        let t1 = web_time::Instant::now();
        let r = self.state.step_frame(self.frames, frame, odom);
        let localize_ms = t1.elapsed().as_secs_f64() * 1e3;
        self.frames += 1;
        let total_ms = t0.elapsed().as_secs_f64() * 1e3;
        self.latencies_ms.push(total_ms);
        let pose = r.pose.map(|p| {
            json!({ "easting": p.e, "northing": p.n, "heading_deg": p.theta.to_degrees().rem_euclid(360.0), "covariance": r.covariance })
        });
        let fix: Value = serde_json::from_str(&r.fix.to_json()).expect("a fix is JSON");
        json!({
            "frame": r.frame, "t": r.time, "state": r.state.as_str(), "pose": pose, "fix": fix,
            "latency_ms": { "stems": stems_ms, "localize": localize_ms, "total": total_ms },
        })
    }
}

fn stem_list(s: &[Vec<f64>]) -> std::result::Result<StemMap, String> {
    let stem = |(i, v): (usize, &Vec<f64>)| match v.as_slice() {
        [x, y, rest @ ..] if rest.len() <= 1 && v.iter().all(|c| c.is_finite()) => {
            Ok(Stem { radius_m: rest.first().copied().unwrap_or(0.0).max(0.0), ..Stem::at(*x, *y) })
        }
        _ => Err(format!("stem {i}: expected [x, y] or [x, y, radius_m] of finite numbers")),
    };
    Ok(StemMap { stems: s.iter().enumerate().map(stem).collect::<std::result::Result<_, _>>()? })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::map::{Constellation, MapTree};

    #[test]
    fn bad_lines_get_error_lines_and_the_session_goes_on() {
        let trees: Vec<MapTree> =
            (0..40).map(|i| MapTree::at(f64::from(i % 8) * 7.0, f64::from(i / 8) * 6.0 + f64::from(i % 3))).collect();
        let loc = Localizer::new(&Constellation { crs: None, trees }, &Default::default()).unwrap();
        let mut s = LiveSession::new(&loc, None, &RunParams::default(), &StemParams::default()).unwrap();
        let answers: Vec<Value> = [
            r#"{"t": 0, "stems": [[1, 2], [3, 4, 0.2]]}"#,
            "not json",
            r#"{"t": 1, "stems": [[1, 2]]}"#,
            r#"{"t": 0, "odom": {"dx": 1, "dy": 0, "dheading_deg": 0}, "stems": []}"#,
            r#"{"t": 2, "odom": {"dx": 1, "dy": 0, "dheading_deg": 0}, "stems": [[1]]}"#,
            r#"{"t": 3, "odom": {"dx": 1, "dy": 0, "dheading_deg": 0}, "stems": [[1, 2]]}"#,
        ]
        .iter()
        .filter_map(|l| s.answer(l))
        .map(|a| serde_json::from_str(&a).unwrap())
        .collect();
        let errors: Vec<&str> = answers.iter().filter_map(|a| a["error"].as_str()).collect();
        assert_eq!(errors.len(), 4, "{answers:?}");
        assert!(
            errors[0].contains("not a frame") && errors[1].contains("odom") && errors[2].contains("after"),
            "{errors:?}"
        );
        assert!(errors[3].contains("stem 0"), "{errors:?}");
        assert_eq!((answers[0]["frame"].as_u64(), answers[5]["frame"].as_u64()), (Some(0), Some(1)));
        assert_eq!(answers[5]["state"], "lost");
        assert_eq!(s.errors, 4);
    }
}
