//! The one entry to the crown pipeline for library users: an overhead raster in memory or a
//! GeoTIFF on disk in, the crowns and their constellation map out.

use std::path::Path;

use web_time::Instant;

use super::tiles::{self, CrownMap, DEFAULT_TILE_PX};
use super::{run, CrownParams};
use crate::error::Result;
use crate::io::geotiff::Raster;

/// Where the overhead image comes from.
#[derive(Debug, Clone, Copy)]
pub enum Overhead<'a> {
    /// A decoded raster ([`crate::read_raster`], or built in memory).
    Raster(&'a Raster),
    /// A GeoTIFF file, read tile by tile (images larger than memory work).
    File(&'a Path),
    /// A GeoTIFF image and a canopy height model on its grid, read tile by tile side by side
    /// (for a canopy classifier trained with the height, `pixel_model::HEIGHT_FEATURE`).
    FileAndHeight(&'a Path, &'a Path),
}

/// How a run is carried out (not what it computes: the output does not depend on these).
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct CrownOptions {
    /// Tile cores of about this many input pixels for a file (0 = one tile); default
    /// [`DEFAULT_TILE_PX`].
    pub tile_px: usize,
    /// Print the tiles done to stderr.
    pub progress: bool,
}

impl Default for CrownOptions {
    fn default() -> Self {
        CrownOptions { tile_px: DEFAULT_TILE_PX, progress: false }
    }
}

/// The crowns of an overhead image and their constellation map.
///
/// ```no_run
/// use canopus::{crowns, CrownOptions, CrownParams, Overhead};
/// let out = crowns(Overhead::File("OSBS_029.tif".as_ref()), &CrownParams::default(), &CrownOptions::default())?;
/// println!("{} trees", out.constellation.trees.len());
/// # Ok::<(), canopus::Error>(())
/// ```
pub fn crowns(input: Overhead<'_>, p: &CrownParams, o: &CrownOptions) -> Result<CrownMap> {
    match input {
        Overhead::File(path) => tiles::run_tiled(path, p, o.tile_px, o.progress),
        Overhead::FileAndHeight(path, h) => tiles::run_tiled_with(path, Some(h), p, o.tile_px, o.progress, None),
        Overhead::Raster(r) => {
            let t0 = Instant::now();
            let st = run(r, p)?;
            Ok(CrownMap {
                crowns: st.crowns,
                constellation: st.constellation,
                width: r.width(),
                height: r.height(),
                pixel_m: r.georef.pixel_m,
                tiles: 1,
                ms: t0.elapsed().as_secs_f64() * 1e3,
                times: st.times,
            })
        }
    }
}
