//! `canopus chm CLOUD -o CHM.tif`: a canopy height model from an airborne or drone cloud, for
//! `canopus crowns --source chm`.

use std::path::PathBuf;

use clap::Args;

use canopus::geo::Crs;
use canopus::io::cloud::read_cloud;
use canopus::io::geotiff_write::write_f32;
use canopus::lidar::canopy::{canopy_height_model, CanopyParams};
use canopus::Result;

/// The nodata value written for cells without a return.
const NODATA: f32 = -9999.0;

/// Arguments of `canopus chm`.
#[derive(Debug, Args)]
pub struct ChmArgs {
    /// Input point cloud (.las/.laz).
    pub cloud: PathBuf,
    /// Output GeoTIFF (single-band float32, GDAL_NODATA -9999).
    #[arg(short, long)]
    pub output: PathBuf,
    /// CHM cell, metres (default 0.5).
    #[arg(long)]
    pub cell: Option<f64>,
    /// EPSG code of the cloud's horizontal CRS, when the file declares none.
    #[arg(long)]
    pub epsg: Option<u32>,
    /// Canopy parameters JSON (`cell_m`, `ground`).
    #[arg(long)]
    pub params: Option<PathBuf>,
}

/// Builds and writes the CHM, printing its size and height range.
pub fn run(a: ChmArgs) -> Result<()> {
    let mut p: CanopyParams = canopus::params::load(a.params.as_deref())?;
    if let Some(c) = a.cell {
        p.cell_m = c;
    }
    let crs = a.epsg.map(Crs::from_epsg).transpose()?;
    let cloud = read_cloud(&a.cloud)?;
    let r = canopy_height_model(&cloud, &a.cloud, crs, &p)?;
    let mut g = r.bands[0].clone();
    let valid: Vec<f32> = g.data.iter().copied().filter(|v| v.is_finite()).collect();
    let max = valid.iter().copied().fold(0.0f32, f32::max);
    g.data.iter_mut().filter(|v| v.is_nan()).for_each(|v| *v = NODATA);
    write_f32(&a.output, &g, &r.georef, Some(NODATA))?;
    eprintln!(
        "{}: {} x {} cells of {} m, {} with returns, heights 0-{max:.1} m",
        a.output.display(),
        g.width,
        g.height,
        p.cell_m,
        valid.len()
    );
    Ok(())
}
