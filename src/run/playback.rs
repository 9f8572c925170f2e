//! A localized run to look at frame by frame (the GUI's Simulation view, in the desktop app
//! and on the web page): per frame the true pose, dead reckoning, the filtered pose, the fix,
//! the state and the submap's stems in the map frame.
//!
//! A [`Playback`] is built from the pipeline's results ([`Playback::from_frames`]) or read
//! back from what `canopus run` and `canopus demo` write ([`Playback::parse`] on bytes,
//! [`Playback::read`] on a folder): `track.csv` ([`super::report`]) and `submaps.csv`
//! ([`submaps_csv`]: one row per submap stem, placed at the frame's fix when it has one, else
//! at its filtered pose).

use std::fmt::Write as _;
use std::path::Path;

use super::pipeline::{FrameResult, FrameState};
use crate::error::{Error, Result};
use crate::io::csv_table::CsvTable;
use crate::matching::geom::Pose2;
use crate::matching::Status;

/// Header of `submaps.csv`.
pub const SUBMAPS_HEADER: &str = "frame,easting,northing,radius_m";
/// File names in a run's output folder.
pub const TRACK_CSV: &str = "track.csv";
/// See [`TRACK_CSV`].
pub const SUBMAPS_CSV: &str = "submaps.csv";

/// One frame to show.
#[derive(Debug, Clone, PartialEq)]
pub struct PlaybackFrame {
    /// Frame number in the run.
    pub frame: usize,
    /// What the pipeline did.
    pub state: FrameState,
    /// The filtered pose, when there is a filter.
    pub pose: Option<Pose2>,
    /// The matcher's fix, when it gave one.
    pub fix: Option<Pose2>,
    /// The true pose, when known.
    pub truth: Option<Pose2>,
    /// Dead reckoning, when known.
    pub dead_reckoning: Option<Pose2>,
    /// Stems in the submap.
    pub n_submap: usize,
    /// The submap's stems in the map frame (at the fix, else at the filtered pose).
    pub submap: Vec<[f64; 2]>,
    /// Travel from the first frame along the true path (else the filtered one), metres.
    pub distance_m: f64,
}

impl PlaybackFrame {
    /// Error of the filtered pose, metres.
    pub fn error_m(&self) -> Option<f64> {
        Some(self.pose?.distance(&self.truth?))
    }
    /// Error of dead reckoning, metres.
    pub fn dead_reckoning_error_m(&self) -> Option<f64> {
        Some(self.dead_reckoning?.distance(&self.truth?))
    }
}

/// A localized run, frame by frame.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Playback {
    /// The frames in run order.
    pub frames: Vec<PlaybackFrame>,
}

/// Where a frame's submap is drawn: at its fix, else at its filtered pose.
fn submap_pose(f: &FrameResult) -> Option<Pose2> {
    match f.fix.status {
        Status::Fix => f.fix.pose(),
        _ => f.pose,
    }
}

impl Playback {
    /// From the pipeline's results; `dead_reckoning[k]` is frame `k`'s dead-reckoned pose.
    pub fn from_frames(frames: &[FrameResult], dead_reckoning: Option<&[Pose2]>) -> Playback {
        let out = frames
            .iter()
            .map(|f| PlaybackFrame {
                frame: f.frame,
                state: f.state,
                pose: f.pose,
                fix: f.fix.pose().filter(|_| f.fix.status == Status::Fix),
                truth: f.truth,
                dead_reckoning: dead_reckoning.and_then(|d| d.get(f.frame).copied()),
                n_submap: f.n_submap,
                submap: placed(f),
                distance_m: 0.0,
            })
            .collect();
        with_distances(Playback { frames: out })
    }

    /// Reads `dir/track.csv` and, when present, `dir/submaps.csv`.
    #[cfg(not(target_arch = "wasm32"))]
    pub fn read(dir: &Path) -> Result<Playback> {
        let track = dir.join(TRACK_CSV);
        let bytes = std::fs::read(&track).map_err(|e| Error::io(&track, e))?;
        let sub = dir.join(SUBMAPS_CSV);
        let sub_bytes = match std::fs::read(&sub) {
            Ok(b) => Some(b),
            Err(e) if e.kind() == std::io::ErrorKind::NotFound => None,
            Err(e) => return Err(Error::io(&sub, e)),
        };
        Playback::parse(&track, &bytes, sub_bytes.as_deref().map(|b| (sub.as_path(), b)))
    }

    /// Parses a `track.csv` (named `track_name` in errors) and optionally a `submaps.csv`.
    pub fn parse(track_name: &Path, track: &[u8], submaps: Option<(&Path, &[u8])>) -> Result<Playback> {
        let mut pb = parse_track(track_name, track)?;
        if let Some((name, bytes)) = submaps {
            add_submaps(&mut pb, name, bytes)?;
        }
        Ok(with_distances(pb))
    }

    /// Adds the stems of a `submaps.csv` to a playback read without them.
    pub fn add_submaps(&mut self, name: &Path, bytes: &[u8]) -> Result<()> {
        add_submaps(self, name, bytes)
    }

    /// RMS error of the filtered pose over the frames with a pose and a truth.
    pub fn rmse_m(&self) -> Option<f64> {
        let e: Vec<f64> = self.frames.iter().filter_map(PlaybackFrame::error_m).collect();
        (!e.is_empty()).then(|| (e.iter().map(|x| x * x).sum::<f64>() / e.len() as f64).sqrt())
    }
}

/// The submap's stems of `f` in the map frame.
fn placed(f: &FrameResult) -> Vec<[f64; 2]> {
    match submap_pose(f) {
        Some(p) => f.submap.stems.iter().map(|s| p.apply([s.x, s.y])).collect(),
        None => Vec::new(),
    }
}

/// `submaps.csv` text of `frames` (the stems of each frame's submap in the map frame).
pub fn submaps_csv(frames: &[FrameResult]) -> String {
    let mut s = String::from(SUBMAPS_HEADER);
    s.push('\n');
    for f in frames {
        let Some(p) = submap_pose(f) else { continue };
        for st in &f.submap.stems {
            let [e, n] = p.apply([st.x, st.y]);
            let _ = writeln!(s, "{},{e:.3},{n:.3},{:.3}", f.frame, st.radius_m);
        }
    }
    s
}

/// Fills [`PlaybackFrame::distance_m`].
fn with_distances(mut pb: Playback) -> Playback {
    let mut d = 0.0;
    let mut last: Option<Pose2> = None;
    for f in &mut pb.frames {
        let here = f.truth.or(f.pose);
        if let (Some(a), Some(b)) = (last, here) {
            d += a.distance(&b);
        }
        last = here.or(last);
        f.distance_m = d;
    }
    pb
}

/// A pose from three optional columns (all present and non-empty, or none).
fn pose_at(t: &CsvTable, row: usize, cols: [Option<usize>; 3]) -> Result<Option<Pose2>> {
    let [Some(e), Some(n), Some(h)] = cols else { return Ok(None) };
    if t.text(row, e).is_empty() || t.text(row, n).is_empty() {
        return Ok(None);
    }
    let heading = t.number_or(row, Some(h), 0.0)?;
    Ok(Some(Pose2::new(t.number(row, e)?, t.number(row, n)?, heading.to_radians())))
}

fn parse_track(name: &Path, bytes: &[u8]) -> Result<Playback> {
    let t = CsvTable::from_reader(name, bytes)?;
    let (frame, state) = (t.require(&["frame"])?, t.require(&["state"])?);
    let three = |a: &str, b: &str, c: &str| [t.find(&[a]), t.find(&[b]), t.find(&[c])];
    let pose_c = three("easting", "northing", "heading_deg");
    let fix_c = three("fix_easting", "fix_northing", "fix_heading_deg");
    let true_c = three("true_easting", "true_northing", "true_heading_deg");
    let dr_c = three("dr_easting", "dr_northing", "dr_heading_deg");
    let n_submap = t.find(&["n_submap"]);
    let mut frames = Vec::with_capacity(t.len());
    for r in 0..t.len() {
        let st = t.text(r, state);
        let state = FrameState::parse(st)
            .ok_or_else(|| Error::format(name, format!("line {}: unknown state '{st}'", r + 2)))?;
        frames.push(PlaybackFrame {
            frame: t.number(r, frame)? as usize,
            state,
            pose: pose_at(&t, r, pose_c)?,
            fix: pose_at(&t, r, fix_c)?,
            truth: pose_at(&t, r, true_c)?,
            dead_reckoning: pose_at(&t, r, dr_c)?,
            n_submap: t.number_or(r, n_submap, 0.0)? as usize,
            submap: Vec::new(),
            distance_m: 0.0,
        });
    }
    if frames.is_empty() {
        return Err(Error::format(name, "no frames (only a header)"));
    }
    Ok(Playback { frames })
}

fn add_submaps(pb: &mut Playback, name: &Path, bytes: &[u8]) -> Result<()> {
    let t = CsvTable::from_reader(name, bytes)?;
    let (fc, ec, nc) = (t.require(&["frame"])?, t.require(&["easting"])?, t.require(&["northing"])?);
    let index: std::collections::HashMap<usize, usize> =
        pb.frames.iter().enumerate().map(|(i, f)| (f.frame, i)).collect();
    for r in 0..t.len() {
        let frame = t.number(r, fc)? as usize;
        let i = *index
            .get(&frame)
            .ok_or_else(|| Error::format(name, format!("line {}: frame {frame} is not in the track", r + 2)))?;
        pb.frames[i].submap.push([t.number(r, ec)?, t.number(r, nc)?]);
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::map::{Stem, StemMap};
    use crate::matching::{Fix, Mode};

    fn frame(k: usize, fixed: bool) -> FrameResult {
        let truth = Pose2::new(100.0 + k as f64, 200.0, 0.5);
        let mut fix = Fix::refused(Status::NoFix, Mode::Consensus, 3, "too few inliers");
        if fixed {
            fix = Fix {
                status: Status::Fix,
                easting: Some(truth.e + 0.1),
                northing: Some(truth.n),
                heading_deg: Some(30.0),
                ..fix
            };
        }
        FrameResult {
            frame: k,
            time: k as f64,
            state: if fixed { FrameState::Tracking } else { FrameState::Coasting },
            pose: Some(Pose2::new(truth.e + 0.2, truth.n, truth.theta)),
            covariance: [[0.04, 0.0, 0.0], [0.0, 0.09, 0.0], [0.0, 0.0, 1.0]],
            fix,
            n_stems: 3,
            n_submap: 2,
            submap: StemMap { stems: vec![Stem::at(1.0, 0.0), Stem::at(0.0, 2.0)] },
            ms: 1.0,
            truth: Some(truth),
            odometry_calibration: (1.0, 0.0),
        }
    }

    #[test]
    fn track_and_submaps_read_back_as_the_pipeline_gave_them() {
        let frames: Vec<FrameResult> = (0..4).map(|k| frame(k, k % 2 == 0)).collect();
        let dr: Vec<Pose2> = frames.iter().map(|f| Pose2::new(f.truth.unwrap().e, 201.0, 0.5)).collect();
        let direct = Playback::from_frames(&frames, Some(&dr));
        let track = crate::run::report::track_csv(&frames, Some(&dr));
        let subs = submaps_csv(&frames);
        let read = Playback::parse(
            Path::new("track.csv"),
            track.as_bytes(),
            Some((Path::new("submaps.csv"), subs.as_bytes())),
        )
        .unwrap();
        assert_eq!(read.frames.len(), 4);
        for (a, b) in direct.frames.iter().zip(&read.frames) {
            assert_eq!(a.state, b.state);
            assert_eq!(a.fix.is_some(), b.fix.is_some());
            assert!((a.error_m().unwrap() - b.error_m().unwrap()).abs() < 1e-3);
            assert!((a.dead_reckoning_error_m().unwrap() - 1.0).abs() < 1e-3);
            assert!((a.distance_m - b.distance_m).abs() < 1e-3);
            assert_eq!(a.submap.len(), 2);
            for (p, q) in a.submap.iter().zip(&b.submap) {
                assert!((p[0] - q[0]).abs() < 1e-2 && (p[1] - q[1]).abs() < 1e-2, "{p:?} {q:?}");
            }
        }
        // A fixed frame's submap sits at the fix (heading 30 deg), a coasting one at the track.
        let f0 = &read.frames[0];
        assert!((f0.submap[0][0] - (100.1 + 30f64.to_radians().cos())).abs() < 1e-2);
        assert!((read.frames[1].submap[0][0] - 101.2 - 0.5f64.cos()).abs() < 1e-2);
        assert!((read.frames[3].distance_m - 3.0).abs() < 1e-9);
    }

    #[test]
    fn bad_track_files_are_named_errors() {
        let e = Playback::parse(Path::new("t.csv"), b"frame,state\n", None).unwrap_err().to_string();
        assert!(e.contains("t.csv") && e.contains("no frames"), "{e}");
        let e = Playback::parse(Path::new("t.csv"), b"frame,state\n0,flying\n", None).unwrap_err().to_string();
        assert!(e.contains("unknown state 'flying'"), "{e}");
        let track = crate::run::report::track_csv(&[frame(0, true)], None);
        let e = Playback::parse(
            Path::new("t.csv"),
            track.as_bytes(),
            Some((Path::new("s.csv"), b"frame,easting,northing\n7,1,2\n")),
        )
        .unwrap_err()
        .to_string();
        assert!(e.contains("s.csv") && e.contains("frame 7 is not in the track"), "{e}");
    }
}
