//! A canopy height model from an airborne or drone point cloud: the overhead source made from
//! LiDAR instead of a camera (`canopus chm`, then `canopus crowns --source chm`).
//!
//! 1. The terrain: the ground stages of the stem pipeline (lowest point per cell, the ground
//!    filter, the Delaunay DTM), so one ground method serves both.
//! 2. Each point's height above that terrain; a CHM cell holds the highest, on a north-up
//!    grid of `cell_m` whose edges are whole multiples of the cell in the cloud's CRS.
//! 3. Cells without a point are nodata (NaN); heights below the terrain are 0.

use std::path::Path;

use serde::{Deserialize, Serialize};

use super::ground::{ground_stages, GroundParams};
use super::svm::SvmModel;
use crate::error::{Error, Result};
use crate::geo::{Crs, GeoRef, GeoTransform};
use crate::io::cloud::Cloud;
use crate::io::geotiff::{Raster, SampleKind};
use crate::raster::Grid;

/// Parameters of [`canopy_height_model`].
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct CanopyParams {
    /// CHM cell size, metres (default 0.5: about 10 returns per cell at the 43 pts/m2 of the
    /// spanner ALS, and well below the 1.5 m smallest crown).
    pub cell_m: f64,
    /// The terrain (step 1); the stem pipeline's ground defaults.
    pub ground: GroundParams,
}

impl Default for CanopyParams {
    fn default() -> Self {
        CanopyParams { cell_m: 0.5, ground: GroundParams::default() }
    }
}

/// The CHM of `cloud` (read from `path`, named in errors) in `crs`, the cloud's own CRS when
/// `None`; see the module docs.
pub fn canopy_height_model(cloud: &Cloud, path: &Path, crs: Option<Crs>, p: &CanopyParams) -> Result<Raster> {
    if !(p.cell_m.is_finite() && p.cell_m > 0.0) {
        return Err(Error::param(None, "canopy.cell_m must be a positive number of metres"));
    }
    let crs = crs
        .or(cloud.crs)
        .ok_or_else(|| Error::format(path, "the cloud declares no CRS canopus handles; give one with --epsg"))?;
    if cloud.is_empty() {
        return Err(Error::format(path, "the cloud holds no points"));
    }
    let st = ground_stages(cloud, &p.ground, &SvmModel::builtin(), None)?;
    let dtm = st.dtm.ok_or_else(|| Error::format(path, "no ground found: cannot make a canopy height model"))?;
    let (grid, left, top) = highest_above(cloud, p.cell_m, |x, y| dtm.height(x, y));
    let transform = GeoTransform::north_up(left, top, p.cell_m, p.cell_m);
    let georef = GeoRef::new(transform, crs, grid.width, grid.height);
    Ok(Raster {
        bands: vec![grid],
        kind: SampleKind::F32,
        nodata: None,
        georef,
        path: path.to_path_buf(),
        height: None,
    })
}

/// Step 2: the highest height above `terrain` per cell, with the world left and top edges.
fn highest_above(cloud: &Cloud, cell: f64, terrain: impl Fn(f32, f32) -> f32) -> (Grid<f32>, f64, f64) {
    let o = cloud.origin;
    let (mut lo, mut hi) = ([f64::INFINITY; 2], [f64::NEG_INFINITY; 2]);
    for q in &cloud.xyz {
        for k in 0..2 {
            lo[k] = lo[k].min(o[k] + q[k] as f64);
            hi[k] = hi[k].max(o[k] + q[k] as f64);
        }
    }
    let left = (lo[0] / cell).floor() * cell;
    let top = (hi[1] / cell).floor() * cell + cell;
    let width = (((hi[0] - left) / cell).floor() as usize + 1).max(1);
    let height = (((top - lo[1]) / cell).ceil() as usize).max(1);
    let mut g = Grid::filled(width, height, f32::NAN);
    for q in &cloud.xyz {
        let col = (((o[0] + q[0] as f64 - left) / cell) as usize).min(width - 1);
        let row = (((top - o[1] - q[1] as f64) / cell) as usize).min(height - 1);
        let h = (q[2] - terrain(q[0], q[1])).max(0.0);
        let v = &mut g.data[row * width + col];
        if v.is_nan() || h > *v {
            *v = h;
        }
    }
    (g, left, top)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn cloud(pts: &[[f32; 3]]) -> Cloud {
        Cloud { origin: [500_000.0, 4_000_000.0, 100.0], xyz: pts.to_vec(), ..Cloud::default() }
    }

    #[test]
    fn cells_hold_the_highest_point_above_the_terrain() {
        let c = cloud(&[[0.1, 0.1, 1.0], [0.2, 0.3, 5.0], [1.2, 0.1, 2.0], [1.9, 1.9, -1.0]]);
        let (g, left, top) = highest_above(&c, 1.0, |_, _| 0.5);
        assert_eq!((g.width, g.height, left, top), (2, 2, 500_000.0, 4_000_002.0));
        // Row 0 is the top (north) row.
        assert!(g.data[0].is_nan());
        assert_eq!(g.data[1], 0.0, "below the terrain is 0");
        assert_eq!(&g.data[2..], &[4.5, 1.5]);
    }

    #[test]
    fn no_crs_or_no_points_is_an_error_naming_the_file() {
        let p = Path::new("cloud.laz");
        let e = canopy_height_model(&cloud(&[[0.0, 0.0, 0.0]]), p, None, &CanopyParams::default()).unwrap_err();
        assert!(e.to_string().contains("cloud.laz") && e.to_string().contains("CRS"), "{e}");
        let utm = Crs::from_epsg(32612).unwrap();
        let e = canopy_height_model(&cloud(&[]), p, Some(utm), &CanopyParams::default()).unwrap_err();
        assert!(e.to_string().contains("no points"), "{e}");
    }
}
