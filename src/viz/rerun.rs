//! The Rerun sink: logs stage outputs to a Rerun viewer or an `.rrd` file.
//!
//! 1. [`Recorder::spawn`] / [`Recorder::connect`] / [`Recorder::save`] open a recording
//!    (application id `canopus`) and send the [blueprint](blueprint): a 2D map view, a 3D
//!    scan view, the error plot, the error histogram, the params and the overhead stages.
//! 2. Static data: [`Recorder::log_ortho`] (`world/ortho`), [`Recorder::log_constellation`]
//!    (`world/constellation`), [`Recorder::log_params`] (`params/<name>`).
//! 3. Per stage: [`Recorder::log_crowns`] (`overhead/*`), [`Recorder::log_stems`]
//!    (`robot/scan`, `robot/slice`, `robot/stems`, `robot/candidates`),
//!    [`Recorder::log_fix`] (`world/robot/fix`, `world/stems`, `world/matching/pairs`).
//! 4. Per simulated pose (the [`PoseObserver`]), one tick of the `pose` sequence timeline
//!    (and of the `time` timeline when the scan has absolute GPS times): the scan, slice and
//!    stems, the true pose (`world/robot/true`), the fix with its covariance and the error
//!    (`metrics/error_m`); [`Recorder::log_simulation`] then logs the true and estimated paths
//!    (`world/path/true`, `world/path/estimated`), the error histogram (`metrics/histogram`)
//!    and Table 9 (`report/table9`).
//! 5. A localized run ([`Recorder::log_run`]), on the `frame` timeline: the paths, the
//!    filtered pose and the submap (`world/submap`).
//!
//! Frames: the map frame of `world/**` is `x = easting - E0`, `y = -(northing - N0)` in
//! metres, so north is up in Rerun's y-down 2D view and f32 keeps centimetres; `(E0, N0)` is
//! the first coordinate logged rounded down to 100 m, logged in `params/origin`. `robot/**` is
//! the scan's frame (x forward, y left, z up, metres; origin-relative for real clouds).

use std::path::{Path, PathBuf};

use rerun::blueprint::{
    Blueprint, ContainerLike, Horizontal, Spatial2DView, Spatial3DView, Tabs, TextDocumentView, TimeSeriesView,
    Vertical,
};
use rerun::{RecordingStream, RecordingStreamBuilder};
use serde::Serialize;

use crate::error::{Error, Result};
use crate::eval::metrics::{table9, PoseResult, Summary};
use crate::io::cloud::Cloud;
use crate::io::geotiff::Raster;
use crate::lidar::StemStages;
use crate::map::{Constellation, StemMap};
use crate::matching::geom::Pose2;
use crate::matching::{Fix, Status};
use crate::overhead::{render, CrownStages, Verdict};
use crate::raster::Grid;
use crate::run::pipeline::FrameResult;
use crate::sim::path::RobotPath;
use crate::sim::run::{PoseDetail, PoseObserver};

/// Application id of every canopus recording.
pub const RECORDING_ID_APP: &str = "canopus";
/// Longest image side logged; bigger rasters are subsampled (nearest pixel).
const MAX_IMAGE_PX: usize = 2048;
/// The map-frame origin is the first coordinate rounded down to this many metres.
const ORIGIN_ROUND_M: f64 = 100.0;
/// Scan colour ramp: heights above ground (m) and colours.
const HEIGHT_RAMP: [(f32, [u8; 3]); 4] =
    [(0.0, [140, 100, 60]), (1.5, [70, 170, 70]), (8.0, [40, 120, 210]), (25.0, [235, 235, 235])];
/// Length of the stem cylinders, metres.
const STEM_CYLINDER_M: f32 = 1.0;
/// Covariance ellipses are drawn at this many sigma.
const ELLIPSE_SIGMA: f64 = 2.0;
/// Vertices of a drawn circle or ellipse.
const CIRCLE_VERTICES: usize = 48;
/// Length of the heading arrows in the map, metres.
const ARROW_M: f32 = 3.0;
/// Smallest drawn stem radius in the map, metres (real stems are a few cm: invisible).
const MIN_MAP_STEM_RADIUS_M: f32 = 0.25;

const GREEN: [u8; 3] = [60, 220, 60];
const RED: [u8; 3] = [240, 60, 50];
const ORANGE: [u8; 3] = [255, 160, 0];
const CYAN: [u8; 3] = [0, 220, 255];
const WHITE: [u8; 3] = [255, 255, 255];
const YELLOW: [u8; 3] = [255, 230, 0];

/// Entity paths, one place.
mod path {
    pub const ORTHO: &str = "world/ortho";
    pub const CONSTELLATION: &str = "world/constellation";
    pub const PATH_TRUE: &str = "world/path/true";
    pub const PATH_EST: &str = "world/path/estimated";
    pub const PATH_DR: &str = "world/path/dead_reckoning";
    pub const SUBMAP: &str = "world/submap";
    pub const ROBOT_TRUE: &str = "world/robot/true";
    pub const ROBOT_FIX: &str = "world/robot/fix";
    pub const FIX_COV: &str = "world/robot/fix/covariance";
    pub const WORLD_STEMS: &str = "world/stems";
    pub const PAIRS: &str = "world/matching/pairs";
    pub const SCAN: &str = "robot/scan";
    pub const SLICE: &str = "robot/slice";
    pub const STEMS: &str = "robot/stems";
    pub const CANDIDATES: &str = "robot/candidates";
    pub const ERROR: &str = "metrics/error_m";
    pub const HISTOGRAM: &str = "metrics/histogram";
    pub const TABLE9: &str = "report/table9";
    pub const OVERHEAD: &str = "overhead";
    pub const CROWNS: &str = "overhead/crowns";
}

/// The overhead stages shown as tabs, in pipeline order.
const OVERHEAD_STAGES: [&str; 8] = ["image", "grey", "blurred", "binary", "distance", "relief", "labels", "overlay"];

/// A Rerun recording with the map frame and the map needed to draw matched pairs.
pub struct Recorder {
    rec: RecordingStream,
    origin: Option<[f64; 2]>,
    map: Option<Constellation>,
    pose_tick: i64,
    /// The `.rrd` being written: its temporary path and the path [`Recorder::finish`] renames
    /// it to, so a killed run leaves the previous recording intact.
    file: Option<(PathBuf, PathBuf)>,
}

impl Recorder {
    /// Spawns a Rerun viewer (the `rerun` executable on PATH), or connects to one already
    /// listening on the default port (9876).
    pub fn spawn() -> Result<Recorder> {
        let rec = builder().spawn().map_err(|e| viewer_error(&e))?;
        Ok(Recorder::new(rec))
    }

    /// Connects to a running viewer at `url` (default `rerun+http://127.0.0.1:9876/proxy`).
    pub fn connect(url: Option<&str>) -> Result<Recorder> {
        let rec = match url {
            Some(u) => builder().connect_grpc_opts(u.to_string()),
            None => builder().connect_grpc(),
        }
        .map_err(|e| viewer_error(&e))?;
        Ok(Recorder::new(rec))
    }

    /// Records into the `.rrd` file `path` (open it with `rerun FILE.rrd`). The recording
    /// goes to a temporary file beside `path`; [`Recorder::finish`] renames it into place.
    pub fn save(path: &Path) -> Result<Recorder> {
        let tmp = rrd_temp(path)?;
        let rec = builder().save(&tmp).map_err(|e| Error::format(path, format!("cannot record: {e}")))?;
        Ok(Recorder::new(rec).writing(tmp, path))
    }

    /// Both a viewer ([`Recorder::spawn`]) and a file ([`Recorder::save`]) at once.
    pub fn spawn_and_save(path: &Path) -> Result<Recorder> {
        rerun::spawn(&rerun::SpawnOptions::default()).map_err(|e| viewer_error(&e))?;
        let tmp = rrd_temp(path)?;
        let file = rerun::sink::FileSink::new(&tmp).map_err(|e| Error::format(path, format!("cannot record: {e}")))?;
        let rec = builder()
            .set_sinks((rerun::sink::GrpcSink::default(), file))
            .map_err(|e| Error::format(path, format!("cannot record: {e}")))?;
        Ok(Recorder::new(rec).writing(tmp, path))
    }

    fn new(rec: RecordingStream) -> Recorder {
        Recorder { rec, origin: None, map: None, pose_tick: 0, file: None }
    }

    fn writing(mut self, tmp: PathBuf, path: &Path) -> Recorder {
        self.file = Some((tmp, path.to_path_buf()));
        self
    }

    /// Waits until everything logged so far reached the viewer or the file.
    pub fn flush(&self) -> Result<()> {
        self.rec.flush_blocking().map_err(|e| Error::Invalid(format!("rerun: flush failed: {e}")))
    }

    /// Flushes, closes the sinks and, when recording to a file, renames the finished
    /// recording into place. A recorder dropped without `finish` leaves no `.rrd` behind and
    /// the previous one (if any) as it was.
    pub fn finish(mut self) -> Result<()> {
        self.flush()?;
        let file = self.file.take();
        drop(self);
        match file {
            Some((tmp, path)) => std::fs::rename(&tmp, &path).map_err(|e| Error::io(&path, e)),
            None => Ok(()),
        }
    }

    /// Logs any serialisable params as a JSON text document `params/<name>` (static).
    pub fn log_params(&self, name: &str, params: &impl Serialize) -> Result<()> {
        let json = serde_json::to_string_pretty(params).map_err(|e| Error::Invalid(format!("params {name}: {e}")))?;
        let doc = rerun::TextDocument::from_markdown(format!("# {name}\n\n```json\n{json}\n```\n"));
        log_static(&self.rec, &format!("params/{name}"), &doc)
    }

    /// Logs the orthophoto (or CHM, grey) as `world/ortho`, placed in the map frame (static).
    pub fn log_ortho(&mut self, r: &Raster) -> Result<()> {
        let t = r.georef.transform.0;
        self.set_origin(t[0], t[3])?;
        let (pic, step) = subsample(&raster_picture(r));
        let xy = self.xy(t[0], t[3]);
        let s = step as f32;
        let place =
            rerun::Transform3D::from_translation_scale([xy[0], xy[1], 0.0], [t[1] as f32 * s, -t[5] as f32 * s, 1.0]);
        log_static(&self.rec, path::ORTHO, &place)?;
        log_static(&self.rec, path::ORTHO, &image(&pic).with_draw_order(-10.0))
    }

    /// Logs the constellation map as `world/constellation` points with crown radii (static),
    /// and keeps it to draw matched pairs of later fixes.
    pub fn log_constellation(&mut self, c: &Constellation) -> Result<()> {
        if let Some(t) = c.trees.iter().find(|t| t.easting.is_finite() && t.northing.is_finite()) {
            self.set_origin(t.easting, t.northing)?;
        }
        let pts: Vec<[f32; 2]> = c.trees.iter().map(|t| self.xy(t.easting, t.northing)).collect();
        let radii: Vec<f32> = c.trees.iter().map(|t| (0.5 * t.diameter_m) as f32).collect();
        let crowns = rerun::Points2D::new(pts).with_radii(radii).with_colors([rgba(GREEN, 110)]).with_draw_order(5.0);
        log_static(&self.rec, path::CONSTELLATION, &crowns)?;
        self.map = Some(c.clone());
        Ok(())
    }

    /// Logs the overhead pipeline of `r`: every stage picture under `overhead/<stage>` in
    /// pixel coordinates with the crowns (`overhead/crowns`, coloured by verdict), the image in
    /// the map, and the constellation.
    pub fn log_crowns(&mut self, r: &Raster, s: &CrownStages) -> Result<()> {
        let base = raster_picture(r);
        let mut pics = vec![("image", base.clone()), ("grey", render::scalar(&s.grey))];
        pics.push(("blurred", render::scalar(&s.blurred)));
        pics.push(("binary", render::mask(&s.cleaned)));
        if let Some(d) = &s.distance {
            pics.push(("distance", render::scalar(d)));
        }
        if let Some(d) = &s.relief {
            pics.push(("relief", render::scalar(d)));
        }
        pics.push(("labels", render::labels(&s.labels)));
        pics.push(("overlay", render::overlay(&base, s)));
        for (name, pic) in &pics {
            log_static(&self.rec, &format!("{}/{name}", path::OVERHEAD), &image(pic))?;
        }
        let verdict_colour = |v: Verdict| if v == Verdict::Valid { GREEN } else { RED };
        let crowns = rerun::Points2D::new(s.crowns.iter().map(|c| [c.centroid_px.0 as f32, c.centroid_px.1 as f32]))
            .with_radii(s.crowns.iter().map(|c| (0.5 * c.diameter_m / r.georef.pixel_m) as f32))
            .with_colors(s.crowns.iter().map(|c| rgba(verdict_colour(c.verdict), 90)))
            .with_labels(s.crowns.iter().map(|c| format!("{:?} {:.1} m", c.verdict, c.diameter_m)))
            .with_show_labels(false);
        log_static(&self.rec, path::CROWNS, &crowns)?;
        self.log_ortho(r)?;
        self.log_constellation(&s.constellation)
    }

    /// Logs the stem pipeline of `cloud`: the scan coloured by height above ground
    /// (`robot/scan`), the breast-height slice by cluster (`robot/slice`), the stems as
    /// cylinders (`robot/stems`) and the rejected fits as red circles labelled with the reason
    /// (`robot/candidates`), all in the scan's frame.
    pub fn log_stems(&self, cloud: &Cloud, s: &StemStages) -> Result<()> {
        let hag: Vec<f32> = match &s.ground.dtm {
            Some(d) => crate::lidar::dtm::height_above_ground(&cloud.xyz, d),
            None => cloud.xyz.iter().map(|p| p[2]).collect(),
        };
        log_scan(&self.rec, &cloud.xyz, &hag)?;
        let slice = rerun::Points3D::new(s.slice.points.iter().map(|p| cloud.xyz[p.index as usize]))
            .with_colors(s.slice.cluster.iter().map(|&k| rgba(render::colour(k + 1), 255)))
            .with_radii([rerun::Radius::new_ui_points(2.5)]);
        log(&self.rec, path::SLICE, &slice)?;
        self.log_robot_stems(&s.stems, cloud.origin)?;
        let rejected: Vec<_> = s.candidates.iter().filter_map(|c| Some((c.circle?, c.reason?))).collect();
        let z = s.stems.stems.first().map_or(0.0, |t| (t.z_m - cloud.origin[2]) as f32);
        let strips = rejected.iter().map(|(f, _)| {
            circle(f.cx as f32, f.cy as f32, f.r as f32).into_iter().map(move |p| [p[0], p[1], z]).collect::<Vec<_>>()
        });
        let labels = rejected.iter().map(|(_, r)| format!("{r:?}"));
        let cands = rerun::LineStrips3D::new(strips).with_colors([RED]).with_labels(labels).with_show_labels(false);
        log(&self.rec, path::CANDIDATES, &cands)
    }

    /// Logs the stems of a stem map as cylinders in the robot frame (`robot/stems`).
    fn log_robot_stems(&self, stems: &StemMap, o: [f64; 3]) -> Result<()> {
        let st = &stems.stems;
        let cyl = rerun::Cylinders3D::from_lengths_and_radii(
            st.iter().map(|_| STEM_CYLINDER_M),
            st.iter().map(|s| s.radius_m.max(0.02) as f32),
        )
        .with_centers(st.iter().map(|s| [(s.x - o[0]) as f32, (s.y - o[1]) as f32, (s.z_m - o[2]) as f32]))
        .with_colors([ORANGE])
        .with_fill_mode(rerun::FillMode::Solid);
        log(&self.rec, path::STEMS, &cyl)
    }

    /// Logs a fix: the pose and heading (`world/robot/fix`), its 2-sigma covariance ellipse
    /// (`world/robot/fix/covariance`), the stems placed by the fix (`world/stems`) and the
    /// matched stem-tree pairs (`world/matching/pairs`). A fix without a pose clears them.
    pub fn log_fix(&mut self, map: &Constellation, stems: &StemMap, fix: &Fix) -> Result<()> {
        let Some(pose) = fix.pose().filter(|p| fix.status == Status::Fix && p.e.is_finite() && p.n.is_finite()) else {
            for p in [path::ROBOT_FIX, path::WORLD_STEMS, path::PAIRS] {
                log(&self.rec, p, &rerun::Clear::recursive())?;
            }
            return Ok(());
        };
        self.set_origin(pose.e, pose.n)?;
        let rmse = fix.rmse_m.unwrap_or(f64::NAN);
        let label = format!("fix: {} matched, rmse {rmse:.2} m, quality {:.2}", fix.matched, fix.quality);
        self.log_pose_marker(path::ROBOT_FIX, [pose.e, pose.n, pose.heading_deg()], CYAN, &label)?;
        if let Some(c) = fix.covariance {
            let ell = self.ellipse(pose.e, pose.n, [[c[0][0], c[0][1]], [c[1][0], c[1][1]]]);
            log(&self.rec, path::FIX_COV, &rerun::LineStrips2D::new([ell]).with_colors([CYAN]).with_draw_order(40.0))?;
        }
        let world: Vec<[f64; 2]> = stems.stems.iter().map(|s| pose.apply([s.x, s.y])).collect();
        let pts = rerun::Points2D::new(world.iter().map(|w| self.xy(w[0], w[1])))
            .with_radii(stems.stems.iter().map(|s| (s.radius_m as f32).max(MIN_MAP_STEM_RADIUS_M)))
            .with_colors([ORANGE])
            .with_draw_order(20.0);
        log(&self.rec, path::WORLD_STEMS, &pts)?;
        let pairs = fix.inliers.iter().filter_map(|&[s, t]| {
            let (w, tree) = (world.get(s)?, map.trees.get(t)?);
            Some(vec![self.xy(w[0], w[1]), self.xy(tree.easting, tree.northing)])
        });
        let lines = rerun::LineStrips2D::new(pairs.collect::<Vec<_>>()).with_colors([YELLOW]).with_draw_order(30.0);
        log(&self.rec, path::PAIRS, &lines)
    }

    /// Logs the true and estimated paths (`world/path/true`, `world/path/estimated`, one strip
    /// per path), the final error histogram (`metrics/histogram`, bin centres as abscissa) and
    /// Table 9 (`report/table9`), all static.
    pub fn log_simulation(&mut self, paths: &[RobotPath], results: &[PoseResult], summary: &Summary) -> Result<()> {
        if let Some(p) = paths.iter().flat_map(|p| p.poses.first()).next() {
            self.set_origin(p.e, p.n)?;
        }
        let truth: Vec<Vec<[f32; 2]>> =
            paths.iter().map(|p| p.poses.iter().map(|q| self.xy(q.e, q.n)).collect()).collect();
        let names: Vec<String> = paths.iter().map(|p| p.name.clone()).collect();
        let t = rerun::LineStrips2D::new(truth).with_colors([WHITE]).with_labels(names.clone()).with_draw_order(10.0);
        log_static(&self.rec, path::PATH_TRUE, &t)?;
        let est: Vec<Vec<[f32; 2]>> = paths
            .iter()
            .map(|p| {
                let of_path = results.iter().filter(|r| r.path == p.name);
                of_path.filter_map(|r| r.est.map(|e| self.xy(e[0], e[1]))).collect()
            })
            .collect();
        let e = rerun::LineStrips2D::new(est).with_colors([CYAN]).with_labels(names).with_draw_order(11.0);
        log_static(&self.rec, path::PATH_EST, &e)?;
        let h = &summary.all.histogram;
        let centres: Vec<f64> = h.edges_m.windows(2).map(|w| 0.5 * (w[0] + w[1])).collect();
        let counts: Vec<f64> = h.counts.iter().map(|&c| c as f64).collect();
        let chart = rerun::BarChart::new(counts).with_abscissa(centres).with_color(rerun::Color::from_rgb(0, 170, 255));
        log_static(&self.rec, path::HISTOGRAM, &chart)?;
        let text = format!("# Table 9\n\n```\n{}```\n\noverflow (>= last edge): {}\n", table9(summary), h.overflow);
        log_static(&self.rec, path::TABLE9, &rerun::TextDocument::from_markdown(text))
    }

    /// Logs a localized run: the true path, dead reckoning and the track as static strips
    /// (`world/path/{true,dead_reckoning,estimated}`), then per frame of the `frame`
    /// timeline the true pose, the filtered pose, the submap at the filtered pose
    /// (`world/submap`) and the error (`metrics/error_m`).
    pub fn log_run(&mut self, frames: &[FrameResult], dead_reckoning: &[Pose2]) -> Result<()> {
        if let Some(t) = frames.iter().find_map(|f| f.truth) {
            self.set_origin(t.e, t.n)?;
        }
        let strip =
            |poses: &mut dyn Iterator<Item = Pose2>| -> Vec<[f32; 2]> { poses.map(|p| self.xy(p.e, p.n)).collect() };
        let truth = strip(&mut frames.iter().filter_map(|f| f.truth));
        let est = strip(&mut frames.iter().filter_map(|f| f.pose));
        let dr = strip(&mut dead_reckoning.iter().copied());
        for (entity, line, colour) in
            [(path::PATH_TRUE, truth, WHITE), (path::PATH_DR, dr, RED), (path::PATH_EST, est, CYAN)]
        {
            log_static(
                &self.rec,
                entity,
                &rerun::LineStrips2D::new([line]).with_colors([colour]).with_draw_order(10.0),
            )?;
        }
        for f in frames {
            self.rec.set_time_sequence("frame", f.frame as i64);
            if let Some(t) = f.truth {
                self.log_pose_marker(path::ROBOT_TRUE, [t.e, t.n, t.theta.to_degrees()], WHITE, "true")?;
            }
            let Some(p) = f.pose else {
                log(&self.rec, path::ROBOT_FIX, &rerun::Clear::recursive())?;
                log(&self.rec, path::SUBMAP, &rerun::Clear::recursive())?;
                continue;
            };
            self.log_pose_marker(path::ROBOT_FIX, [p.e, p.n, p.theta.to_degrees()], CYAN, f.state.as_str())?;
            let pts: Vec<[f32; 2]> =
                f.submap.stems.iter().map(|s| p.apply([s.x, s.y])).map(|w| self.xy(w[0], w[1])).collect();
            let n = pts.len();
            log(&self.rec, path::SUBMAP, &rerun::Points2D::new(pts).with_radii(vec![0.4; n]).with_colors([ORANGE]))?;
            if let Some(e) = f.error_m() {
                log(&self.rec, path::ERROR, &rerun::Scalars::single(e))?;
            }
        }
        Ok(())
    }

    /// Fixes the map-frame origin at the first coordinate seen (rounded) and logs it.
    fn set_origin(&mut self, e: f64, n: f64) -> Result<()> {
        if self.origin.is_some() || !e.is_finite() || !n.is_finite() {
            return Ok(());
        }
        let o = [(e / ORIGIN_ROUND_M).floor() * ORIGIN_ROUND_M, (n / ORIGIN_ROUND_M).floor() * ORIGIN_ROUND_M];
        self.origin = Some(o);
        let doc = format!("# map frame\n\nx = easting - {:.0}, y = -(northing - {:.0}), metres\n", o[0], o[1]);
        log_static(&self.rec, "params/origin", &rerun::TextDocument::from_markdown(doc))
    }

    /// Map-frame coordinates of `(easting, northing)`.
    fn xy(&self, e: f64, n: f64) -> [f32; 2] {
        let o = self.origin.unwrap_or([0.0, 0.0]);
        [(e - o[0]) as f32, -(n - o[1]) as f32]
    }

    /// A point with a heading arrow at `pose = [e, n, heading_deg]`.
    fn log_pose_marker(&self, entity: &str, pose: [f64; 3], colour: [u8; 3], label: &str) -> Result<()> {
        let at = self.xy(pose[0], pose[1]);
        let pt = rerun::Points2D::new([at])
            .with_radii([0.6])
            .with_colors([colour])
            .with_labels([label.to_string()])
            .with_draw_order(50.0);
        log(&self.rec, entity, &pt)?;
        let (s, c) = pose[2].to_radians().sin_cos();
        let arrow = rerun::Arrows2D::from_vectors([[ARROW_M * c as f32, -ARROW_M * s as f32]])
            .with_origins([at])
            .with_colors([colour])
            .with_draw_order(50.0);
        log(&self.rec, &format!("{entity}/heading"), &arrow)
    }

    /// The `ELLIPSE_SIGMA` ellipse of a 2x2 (easting, northing) covariance, map frame.
    fn ellipse(&self, e: f64, n: f64, c: [[f64; 2]; 2]) -> Vec<[f32; 2]> {
        let (a, b, d) = (c[0][0], 0.5 * (c[0][1] + c[1][0]), c[1][1]);
        let mid = 0.5 * (a + d);
        let rad = (0.25 * (a - d).powi(2) + b * b).sqrt();
        let (l1, l2) = ((mid + rad).max(0.0).sqrt(), (mid - rad).max(0.0).sqrt());
        let th = 0.5 * (2.0 * b).atan2(a - d);
        let (st, ct) = th.sin_cos();
        (0..=CIRCLE_VERTICES)
            .map(|k| {
                let u = std::f64::consts::TAU * k as f64 / CIRCLE_VERTICES as f64;
                let (x, y) = (ELLIPSE_SIGMA * l1 * u.cos(), ELLIPSE_SIGMA * l2 * u.sin());
                self.xy(e + x * ct - y * st, n + x * st + y * ct)
            })
            .collect()
    }
}

impl PoseObserver for Recorder {
    fn observe(&mut self, d: &PoseDetail) -> Result<()> {
        self.rec.set_time_sequence("pose", self.pose_tick);
        self.pose_tick += 1;
        if let Some(t) = d.scan.and_then(|c| c.gps_time.as_ref()).and_then(|t| t.first()).filter(|t| **t > 0.0) {
            self.rec.set_duration_secs("time", *t);
        }
        match (d.scan, d.stages) {
            (Some(cloud), Some(st)) => self.log_stems(cloud, st)?,
            (Some(cloud), None) => {
                let z: Vec<f32> = cloud.xyz.iter().map(|p| p[2]).collect();
                log_scan(&self.rec, &cloud.xyz, &z)?;
                self.log_robot_stems(d.stems, cloud.origin)?;
            }
            (None, _) => self.log_robot_stems(d.stems, [0.0; 3])?,
        }
        let r = d.result;
        self.set_origin(r.true_e, r.true_n)?;
        let label = format!("{} pose {}: {:?}", r.path, r.pose, r.status);
        self.log_pose_marker(path::ROBOT_TRUE, [r.true_e, r.true_n, r.true_heading_deg], WHITE, &label)?;
        match (d.fix, self.map.take()) {
            (Some(fix), Some(map)) => {
                let out = self.log_fix(&map, d.stems, fix);
                self.map = Some(map);
                out?;
            }
            (_, map) => {
                self.map = map;
                if let Some(e) = r.est {
                    self.log_pose_marker(path::ROBOT_FIX, e, CYAN, &format!("{:?}", r.status))?;
                } else {
                    log(&self.rec, path::ROBOT_FIX, &rerun::Clear::recursive())?;
                }
            }
        }
        match r.error_m() {
            Some(e) => log(&self.rec, path::ERROR, &rerun::Scalars::single(e)),
            None => Ok(()),
        }
    }
}

/// The temporary `.rrd` beside `path` (its folder created when missing).
fn rrd_temp(path: &Path) -> Result<PathBuf> {
    let dir = path.parent().filter(|d| !d.as_os_str().is_empty()).unwrap_or(Path::new("."));
    std::fs::create_dir_all(dir).map_err(|e| Error::io(dir, e))?;
    let name = path.file_name().and_then(|n| n.to_str()).unwrap_or("recording.rrd");
    Ok(dir.join(format!(".{name}.tmp{}", std::process::id())))
}

impl Drop for Recorder {
    fn drop(&mut self) {
        if let Some((tmp, _)) = self.file.take() {
            let _ = std::fs::remove_file(tmp);
        }
    }
}

/// The recording builder with the default blueprint.
fn builder() -> RecordingStreamBuilder {
    RecordingStreamBuilder::new(RECORDING_ID_APP).with_blueprint(blueprint())
}

/// The layout: the map (left), the scan in 3D over tabs of error plot / histogram / Table 9 /
/// params / overhead stages (right).
pub fn blueprint() -> Blueprint {
    let map = Spatial2DView::new("Map").with_origin("/world");
    let scan = Spatial3DView::new("Scan (robot frame)").with_origin("/robot");
    let error = TimeSeriesView::new("Position error (m)").with_origin("/metrics").with_contents(["/metrics/error_m"]);
    let hist = rerun::blueprint::BarChartView::new("Error histogram").with_origin("/metrics/histogram");
    let table = TextDocumentView::new("Table 9").with_origin("/report/table9");
    let params = TextDocumentView::new("Params").with_origin("/params");
    let mut tabs: Vec<ContainerLike> = vec![error.into(), hist.into(), table.into(), params.into()];
    for s in OVERHEAD_STAGES {
        let contents = [format!("/{}/{s}", path::OVERHEAD), format!("/{}", path::CROWNS)];
        tabs.push(Spatial2DView::new(format!("Crowns: {s}")).with_origin("/overhead").with_contents(contents).into());
    }
    let right = Vertical::new([scan.into(), Tabs::new(tabs).into()]);
    Blueprint::new(Horizontal::new([map.into(), right.into()]).with_column_shares([0.55, 0.45]))
}

/// The scan as 3D points coloured by `height` (height above ground, metres).
fn log_scan(rec: &RecordingStream, xyz: &[[f32; 3]], height: &[f32]) -> Result<()> {
    let pts = rerun::Points3D::new(xyz.iter().copied())
        .with_colors(height.iter().map(|&h| height_colour(h)))
        .with_radii([rerun::Radius::new_ui_points(1.0)]);
    log(rec, path::SCAN, &pts)
}

/// A closed polygon approximating a circle.
fn circle(cx: f32, cy: f32, r: f32) -> Vec<[f32; 2]> {
    (0..=CIRCLE_VERTICES)
        .map(|k| {
            let u = std::f32::consts::TAU * k as f32 / CIRCLE_VERTICES as f32;
            [cx + r * u.cos(), cy + r * u.sin()]
        })
        .collect()
}

/// Colour of a height above ground on [`HEIGHT_RAMP`].
fn height_colour(h: f32) -> rerun::Color {
    let last = HEIGHT_RAMP[HEIGHT_RAMP.len() - 1];
    let c = HEIGHT_RAMP.windows(2).find(|w| h < w[1].0).map_or(last.1, |w| {
        let t = ((h - w[0].0) / (w[1].0 - w[0].0)).clamp(0.0, 1.0);
        let mix = |i: usize| (w[0].1[i] as f32 + t * (w[1].1[i] as f32 - w[0].1[i] as f32)) as u8;
        [mix(0), mix(1), mix(2)]
    });
    rerun::Color::from_rgb(c[0], c[1], c[2])
}

fn rgba(c: [u8; 3], a: u8) -> rerun::Color {
    rerun::Color::from_unmultiplied_rgba(c[0], c[1], c[2], a)
}

/// The raster as RGB: its first three bands, or its one band stretched to grey.
fn raster_picture(r: &Raster) -> render::Picture {
    if r.bands.len() >= 3 {
        let k = crate::overhead::green::rgb_scale(r);
        let px = |i: usize| [0, 1, 2].map(|b| (r.bands[b].data[i] * k).clamp(0.0, 255.0) as u8);
        Grid::from_vec(r.width(), r.height(), (0..r.bands[0].len()).map(px).collect())
    } else {
        render::scalar(&r.bands[0])
    }
}

/// `pic` subsampled so its longest side is at most [`MAX_IMAGE_PX`], and the step used.
fn subsample(pic: &render::Picture) -> (render::Picture, usize) {
    let step = pic.width.max(pic.height).div_ceil(MAX_IMAGE_PX).max(1);
    if step == 1 {
        return (pic.clone(), 1);
    }
    let (w, h) = (pic.width.div_ceil(step), pic.height.div_ceil(step));
    let data = (0..h).flat_map(|y| (0..w).map(move |x| pic.data[y * step * pic.width + x * step])).collect();
    (Grid::from_vec(w, h, data), step)
}

fn image(pic: &render::Picture) -> rerun::Image {
    let bytes: Vec<u8> = pic.data.iter().flatten().copied().collect();
    rerun::Image::from_rgb24(bytes, [pic.width as u32, pic.height as u32])
}

fn log(rec: &RecordingStream, entity: &str, a: &impl rerun::AsComponents) -> Result<()> {
    rec.log(entity, a).map_err(|e| Error::Invalid(format!("rerun: logging {entity}: {e}")))
}

fn log_static(rec: &RecordingStream, entity: &str, a: &impl rerun::AsComponents) -> Result<()> {
    rec.log_static(entity, a).map_err(|e| Error::Invalid(format!("rerun: logging {entity}: {e}")))
}

fn viewer_error(e: &dyn std::fmt::Display) -> Error {
    Error::Invalid(format!(
        "rerun: cannot reach a viewer ({e}); install the matching one with `pip install rerun-sdk==0.36.3`, or use --rrd FILE"
    ))
}
