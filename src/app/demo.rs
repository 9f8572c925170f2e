//! The world behind the matching and simulation views: a folder of `canopus synth`
//! (`--world DIR`), or, without one, a small demo world generated in memory.
//!
//! 1. World + paths (generated, or read from the folder).
//! 2. The orthophoto (rendered, or read) -> crowns with the current `CrownParams` -> map S.

use std::path::Path;

use crate::io::geotiff::{Raster, SampleKind};
use crate::map::Constellation;
use crate::overhead::CrownParams;
use crate::raster::Grid;
use crate::sim::path::{generate_paths, read_paths, PathParams, RobotPath};
use crate::sim::render::{render, RenderParams};
use crate::sim::world::{World, WorldParams};
use crate::Result;

/// Side of the demo world (m): small enough to build in about a second.
pub const DEMO_SIZE_M: f64 = 100.0;
/// Paths in the demo world.
const DEMO_PATHS: usize = 2;

/// A world with its paths and the constellation map of its orthophoto.
pub struct DemoWorld {
    pub world: World,
    pub paths: Vec<RobotPath>,
    pub ortho: Raster,
    pub map: Constellation,
    /// Where it came from, for the status bar.
    pub origin: String,
}

/// Generates the small demo world in memory (no file is written).
pub fn generate(seed: u64, crowns: &CrownParams) -> Result<DemoWorld> {
    let wp = WorldParams { seed, size_m: DEMO_SIZE_M, ..WorldParams::default() };
    let world = World::generate(&wp)?;
    let pp = PathParams { count: DEMO_PATHS, margin_m: 25.0, ..PathParams::default() };
    let paths = generate_paths(&world, &pp)?;
    let over = render(&world, &RenderParams::default())?;
    let ortho = rgb_raster(&over.ortho, over.georef);
    let map = crate::overhead::run(&ortho, crowns)?.constellation;
    Ok(DemoWorld { world, paths, ortho, map, origin: format!("demo world {DEMO_SIZE_M:.0} m, seed {seed}") })
}

/// Reads a world folder written by `canopus synth`.
#[cfg(not(target_arch = "wasm32"))]
pub fn read(dir: &Path, crowns: &CrownParams) -> Result<DemoWorld> {
    use crate::sim::output::{read_world, ORTHO_TIF, PATH_CSV, WORLD_JSON};
    let world = read_world(&dir.join(WORLD_JSON))?;
    let paths = read_paths(&dir.join(PATH_CSV))?;
    let ortho = crate::io::geotiff::read_raster(&dir.join(ORTHO_TIF))?;
    let map = crate::overhead::run(&ortho, crowns)?.constellation;
    Ok(DemoWorld { world, paths, ortho, map, origin: dir.display().to_string() })
}

/// Without a file system there is no world folder.
#[cfg(target_arch = "wasm32")]
pub fn read(dir: &Path, _crowns: &CrownParams) -> Result<DemoWorld> {
    let _ = read_paths;
    Err(crate::Error::param(None, format!("{}: world folders cannot be read in the browser", dir.display())))
}

/// An 8-bit RGB raster from a rendered image.
fn rgb_raster(img: &Grid<[u8; 3]>, georef: crate::geo::GeoRef) -> Raster {
    let band = |b: usize| img.map(|p| p[b] as f32);
    Raster {
        bands: vec![band(0), band(1), band(2)],
        kind: SampleKind::U8,
        nodata: None,
        georef,
        path: "demo-ortho".into(),
        height: None,
    }
}
