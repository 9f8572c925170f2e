//! The files of a synthetic world folder (what `canopus synth` writes).
//!
//! 1. `world.json`: the full world description (params, terrain, georeferencing error,
//!    every tree, shrub and sapling) from which `simulate` ray-casts any path.
//! 2. `truth_trees.csv`: `easting,northing,dbh_m,height_m,crown_radius_m,visible_from_above`
//!    (stem positions at the ground), then `species,crown_easting,crown_northing,
//!    image_easting,image_northing` (crown axis, and where the crown appears in the image).
//! 3. `path.csv`: the default paths.
//! 4. `ortho.tif` (RGB) and `chm.tif` (float32, metres above ground) on one UTM grid.
//! 5. `scans/<path>_<pose>.laz` in the robot frame, each with a sidecar `.json` holding the
//!    true pose (`--no-scans` skips them).

use std::path::{Path, PathBuf};
use web_time::Instant;

use rayon::prelude::*;
use serde::{Deserialize, Serialize};

use super::path::{generate_paths, write_paths, PathParams, RobotPath};
use super::render::{render, RenderParams};
use super::run::scan_to_cloud;
use super::scan::{ScanParams, Scene};
use super::world::{World, WorldParams, WORLD_VERSION};
use crate::error::{Error, Result};
use crate::io::maps::write_atomic;
use crate::matching::geom::Pose2;

/// World description file inside a world folder (file names here are relative to the folder).
pub const WORLD_JSON: &str = "world.json";
/// Truth table of the trees ([`TRUTH_CSV_HEADER`]).
pub const TRUTH_CSV: &str = "truth_trees.csv";
/// Default robot paths.
pub const PATH_CSV: &str = "path.csv";
/// RGB orthophoto (GeoTIFF).
pub const ORTHO_TIF: &str = "ortho.tif";
/// Canopy height model (float32 GeoTIFF, metres above ground).
pub const CHM_TIF: &str = "chm.tif";
/// Folder of the scans and their sidecars.
pub const SCANS_DIR: &str = "scans";
/// Header of `truth_trees.csv`.
pub const TRUTH_CSV_HEADER: &str = "easting,northing,dbh_m,height_m,crown_radius_m,visible_from_above,species,\
crown_easting,crown_northing,image_easting,image_northing";

/// Everything `canopus synth` needs.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct SynthParams {
    /// World generation parameters.
    pub world: WorldParams,
    /// Orthophoto and CHM rendering parameters.
    pub render: RenderParams,
    /// Default path generation parameters.
    pub path: PathParams,
    /// Scanner parameters of the written scans.
    pub scan: ScanParams,
    /// Write the scans of the default paths (default true).
    pub scans: bool,
}

impl Default for SynthParams {
    fn default() -> Self {
        SynthParams {
            world: WorldParams::default(),
            render: RenderParams::default(),
            path: PathParams::default(),
            scan: ScanParams::default(),
            scans: true,
        }
    }
}

/// The sidecar of one scan: its true pose and frame.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ScanSidecar {
    /// Name of the path the scan belongs to.
    pub path: String,
    /// Pose index along the path.
    pub pose: usize,
    /// True easting of the robot, metres (CRS `epsg`).
    pub easting: f64,
    /// True northing of the robot, metres (CRS `epsg`).
    pub northing: f64,
    /// Robot x axis, counter-clockwise from east, degrees.
    pub heading_deg: f64,
    /// Terrain elevation at the robot (z = 0 of the scan's frame), metres.
    pub ground_elevation_m: f64,
    /// Sensor height in the scan's frame, metres.
    pub sensor_z_m: f64,
    /// EPSG code of the world's CRS.
    pub epsg: u32,
    /// Scanner model of the scan.
    pub pattern: super::scan::ScanPattern,
    /// Number of points in the scan.
    pub points: usize,
    /// Description of the scan's coordinate frame (axes and origin).
    pub frame: String,
}

/// Wall time per step of [`synthesize`], seconds.
#[derive(Debug, Clone, Default, Serialize)]
pub struct Timings {
    /// `(step name, wall time in seconds)`, in execution order.
    pub steps: Vec<(String, f64)>,
}

impl Timings {
    fn lap(&mut self, name: &str, t: Instant) {
        self.steps.push((name.to_string(), t.elapsed().as_secs_f64()));
    }
}

/// Generates a world and writes its folder; returns the world, its paths and timings.
pub fn synthesize(dir: &Path, p: &SynthParams) -> Result<(World, Vec<RobotPath>, Timings)> {
    std::fs::create_dir_all(dir).map_err(|e| Error::io(dir, e))?;
    let mut tm = Timings::default();
    let t = Instant::now();
    let world = World::generate(&p.world)?;
    let paths = generate_paths(&world, &p.path)?;
    tm.lap("world + paths", t);
    let t = Instant::now();
    write_world_json(&dir.join(WORLD_JSON), &world)?;
    write_truth_csv(&dir.join(TRUTH_CSV), &world)?;
    write_paths(&dir.join(PATH_CSV), &paths)?;
    tm.lap("world.json + truth + path CSV", t);
    let t = Instant::now();
    let over = render(&world, &p.render)?;
    tm.lap("render ortho + chm", t);
    let t = Instant::now();
    crate::io::geotiff_write::write_rgb8(&dir.join(ORTHO_TIF), &over.ortho, &over.georef)?;
    crate::io::geotiff_write::write_f32(&dir.join(CHM_TIF), &over.chm, &over.georef, None)?;
    tm.lap("write GeoTIFFs", t);
    if p.scans {
        let t = Instant::now();
        write_scans(&dir.join(SCANS_DIR), &world, &paths, &p.scan)?;
        tm.lap("ray-cast + write scans", t);
    }
    Ok((world, paths, tm))
}

/// Ray-casts and writes the scans of every pose of `paths` into `dir`.
pub fn write_scans(dir: &Path, world: &World, paths: &[RobotPath], sp: &ScanParams) -> Result<()> {
    std::fs::create_dir_all(dir).map_err(|e| Error::io(dir, e))?;
    let scene = Scene::new(world);
    let jobs: Vec<(usize, &RobotPath, usize)> =
        paths.iter().enumerate().flat_map(|(pi, p)| (0..p.poses.len()).map(move |k| (pi, p, k))).collect();
    jobs.par_iter().try_for_each(|&(pi, path, k)| write_one_scan(dir, world, &scene, path, pi, k, sp))
}

/// File stem of the scan of pose `k` of `path`.
pub fn scan_stem(path: &RobotPath, k: usize) -> String {
    format!("{}_{k:04}", path.name)
}

fn write_one_scan(
    dir: &Path,
    world: &World,
    scene: &Scene,
    path: &RobotPath,
    pi: usize,
    k: usize,
    sp: &ScanParams,
) -> Result<()> {
    let pose = path.poses[k];
    let (x, y) = world.to_local(pose.e, pose.n);
    let key = crate::sim::noise::hash64(pi as u64, k as u64, 0x5CA, 0);
    let pts = scene.scan(Pose2::new(x, y, pose.theta), key, sp);
    let stem = scan_stem(path, k);
    crate::io::cloud::write_cloud(&dir.join(format!("{stem}.laz")), &scan_to_cloud(&pts))?;
    let side = ScanSidecar {
        path: path.name.clone(),
        pose: k,
        easting: pose.e,
        northing: pose.n,
        heading_deg: pose.heading_deg(),
        ground_elevation_m: pts.ground_m,
        sensor_z_m: pts.sensor_z_m,
        epsg: world.params.epsg,
        pattern: sp.pattern,
        points: pts.xyz.len(),
        frame: "robot: x forward, y left, z up; origin on the ground below the sensor".into(),
    };
    write_json(&dir.join(format!("{stem}.json")), &side)
}

fn write_json<T: Serialize>(path: &Path, v: &T) -> Result<()> {
    let text = serde_json::to_string_pretty(v).map_err(|e| Error::format(path, format!("JSON: {e}")))?;
    write_atomic(path, format!("{text}\n").as_bytes())
}

/// Writes `world.json`.
pub fn write_world_json(path: &Path, world: &World) -> Result<()> {
    let text = serde_json::to_string(world).map_err(|e| Error::format(path, format!("JSON: {e}")))?;
    write_atomic(path, text.as_bytes())
}

/// Reads a world from `world.json` (or from a folder holding it).
pub fn read_world(path: &Path) -> Result<World> {
    let file: PathBuf = if path.is_dir() { path.join(WORLD_JSON) } else { path.to_path_buf() };
    let text = std::fs::read_to_string(&file).map_err(|e| Error::io(&file, e))?;
    let w: World =
        serde_json::from_str(&text).map_err(|e| Error::format(&file, format!("not a canopus world: {e}")))?;
    if w.version != WORLD_VERSION {
        return Err(Error::format(&file, format!("world version {} (this canopus reads {WORLD_VERSION})", w.version)));
    }
    w.params.validate().map_err(|e| Error::format(&file, e.to_string()))?;
    Ok(w)
}

/// Writes `truth_trees.csv` ([`TRUTH_CSV_HEADER`]).
pub fn write_truth_csv(path: &Path, world: &World) -> Result<()> {
    let mut s = format!("{TRUTH_CSV_HEADER}\n");
    for t in &world.trees {
        let (e, n) = world.to_world(t.x, t.y);
        let (ce, cn) = world.to_world(t.crown_x, t.crown_y);
        let (ix, iy) = world.imaged_position(t);
        let (ie, inn) = world.to_world(ix, iy);
        let sp = if t.species == 0 { &world.params.conifer.name } else { &world.params.deciduous.name };
        s.push_str(&format!(
            "{e:.3},{n:.3},{:.3},{:.2},{:.2},{},{sp},{ce:.3},{cn:.3},{ie:.3},{inn:.3}\n",
            t.dbh_m,
            t.crown.top_m,
            t.crown.radius_m,
            u8::from(t.visible_from_above)
        ));
    }
    write_atomic(path, s.as_bytes())
}
