//! The true-space top surface seen from above, rasterised for the renderer.
//!
//! 1. For each cell centre of a grid covering the world plus a margin, the highest of
//!    crown surfaces, shrub tops and the terrain: absolute height, owner, slope.
//! 2. Sun shadows: sweep lines of cells away from the sun, carrying the envelope of the
//!    casters' heights lowered by `tan(elevation)` per metre; a cell below it is in shadow.

use rayon::prelude::*;

use super::index::{Bbox, GridIndex};
use super::terrain::TerrainGrid;
use super::world::{World, INDEX_CELL_M};

/// Owner code of bare ground.
pub const OWNER_GROUND: u32 = 0;
/// Owner codes of shrubs start here (trees are `1 + tree id`).
pub const OWNER_SHRUB: u32 = 1 << 30;
/// The surface must rise this much above the sun ray to cast a shadow, metres.
const SHADOW_EPS_M: f64 = 0.3;
/// Cell of the terrain grid used for the surface, metres.
const TERRAIN_CELL_M: f64 = 1.0;

/// The top of one cell: absolute z, z above terrain, owner, slope.
type TopCell = (f32, f32, u32, [f32; 2]);

/// One rasterised top surface in true (undistorted) local coordinates.
pub struct Surface {
    /// Local x of the left edge, metres.
    pub left: f64,
    /// Local y of the top edge, metres.
    pub top: f64,
    /// Cell side, metres.
    pub cell_m: f64,
    /// Number of columns (cells along x).
    pub width: usize,
    /// Number of rows (cells along y).
    pub height: usize,
    /// Absolute surface height.
    pub z: Vec<f32>,
    /// Height above the terrain (the true canopy height model).
    pub rel: Vec<f32>,
    /// [`OWNER_GROUND`], `1 + tree id`, or `OWNER_SHRUB + shrub index`.
    pub owner: Vec<u32>,
    /// Surface slope `(dz/dx, dz/dy)`.
    pub slope: Vec<[f32; 2]>,
    /// True where the cell is in the sun's shadow.
    pub shadow: Vec<bool>,
}

impl Surface {
    /// Local coordinates of the centre of cell `(c, r)`.
    #[inline]
    pub fn centre(&self, c: usize, r: usize) -> (f64, f64) {
        (self.left + (c as f64 + 0.5) * self.cell_m, self.top - (r as f64 + 0.5) * self.cell_m)
    }

    /// Rasterises the world's top surface with `margin_m` around it.
    pub fn build(world: &World, cell_m: f64, margin_m: f64) -> Surface {
        let s = world.size_m();
        let n = ((s + 2.0 * margin_m) / cell_m).ceil() as usize;
        let (left, top) = (-margin_m, s + margin_m);
        let crowns = world.crown_index();
        let shrub_boxes: Vec<(u32, Bbox)> = world
            .shrubs
            .iter()
            .enumerate()
            .map(|(i, b)| (i as u32, [b.x - b.radius_m, b.y - b.radius_m, b.x + b.radius_m, b.y + b.radius_m]))
            .collect();
        let shrubs = GridIndex::build(0.0, 0.0, s, s, INDEX_CELL_M, &shrub_boxes);
        let terrain = TerrainGrid::new(&world.terrain, s, margin_m + 2.0 * TERRAIN_CELL_M, TERRAIN_CELL_M);
        let rows: Vec<Vec<TopCell>> = (0..n)
            .into_par_iter()
            .map(|r| {
                (0..n)
                    .map(|c| {
                        let x = left + (c as f64 + 0.5) * cell_m;
                        let y = top - (r as f64 + 0.5) * cell_m;
                        top_at(world, &terrain, &crowns, &shrubs, x, y)
                    })
                    .collect()
            })
            .collect();
        let mut out = Surface {
            left,
            top,
            cell_m,
            width: n,
            height: n,
            z: Vec::with_capacity(n * n),
            rel: Vec::with_capacity(n * n),
            owner: Vec::with_capacity(n * n),
            slope: Vec::with_capacity(n * n),
            shadow: vec![false; n * n],
        };
        for (z, rel, o, sl) in rows.into_iter().flatten() {
            out.z.push(z);
            out.rel.push(rel);
            out.owner.push(o);
            out.slope.push(sl);
        }
        out
    }

    /// Marks shadows for a sun at `elevation_deg` and compass `azimuth_deg` (from north,
    /// clockwise). One sweep per line of cells running away from the sun keeps the shadow
    /// envelope `max(caster z - distance * tan(elevation))`, so each cell costs O(1).
    pub fn cast_shadows(&mut self, elevation_deg: f64, azimuth_deg: f64) {
        let el = elevation_deg.clamp(1.0, 90.0).to_radians();
        let az = azimuth_deg.to_radians();
        // Shadow direction in (column, row) units: away from the sun; rows grow southwards.
        let (vc, vr) = (-az.sin(), az.cos());
        let along_cols = vc.abs() >= vr.abs();
        let (sc, sr) = if along_cols { (vc.signum(), vr / vc.abs()) } else { (vc / vr.abs(), vr.signum()) };
        let rise = self.cell_m * sc.hypot(sr) * el.tan();
        let (len, across, slope) =
            if along_cols { (self.width, self.height, sr) } else { (self.height, self.width, sc) };
        let spill = (len as f64 * slope.abs()).ceil() as i64 + 1;
        let lines: Vec<Vec<u32>> = (-spill..across as i64 + spill)
            .into_par_iter()
            .map(|o| self.sweep(o, len, along_cols, (sc, sr), rise))
            .collect();
        self.shadow = vec![false; self.width * self.height];
        for i in lines.into_iter().flatten() {
            self.shadow[i as usize] = true;
        }
    }

    /// Shadowed cells of the sweep line with offset `o`.
    fn sweep(&self, o: i64, len: usize, along_cols: bool, (sc, sr): (f64, f64), rise: f64) -> Vec<u32> {
        let mut out = Vec::new();
        let mut env = f64::NEG_INFINITY;
        for t in 0..len {
            let (c, r) = if along_cols {
                let c = if sc > 0.0 { t as i64 } else { (len - 1 - t) as i64 };
                (c, o + (t as f64 * sr).round() as i64)
            } else {
                let r = if sr > 0.0 { t as i64 } else { (len - 1 - t) as i64 };
                (o + (t as f64 * sc).round() as i64, r)
            };
            env -= rise;
            if c < 0 || r < 0 || c >= self.width as i64 || r >= self.height as i64 {
                continue;
            }
            let i = r as usize * self.width + c as usize;
            let z = self.z[i] as f64;
            if env > z + SHADOW_EPS_M {
                out.push(i as u32);
            }
            // Only objects above the terrain cast shadows (the terrain itself is shaded).
            if self.rel[i] > 0.0 {
                env = env.max(z);
            }
        }
        out
    }
}

/// The top of the scene at local `(x, y)`: (z, z above terrain, owner, slope).
fn top_at(world: &World, terrain: &TerrainGrid, crowns: &GridIndex, shrubs: &GridIndex, x: f64, y: f64) -> TopCell {
    let ground = terrain.height(x, y);
    let (gx, gy) = terrain.gradient(x, y);
    let mut best = (ground, OWNER_GROUND, gx, gy);
    if let Some((id, z, sx, sy)) = world.top_crown(crowns.at(x, y), x, y) {
        if z > best.0 {
            best = (z, 1 + id, sx, sy);
        }
    }
    for &i in shrubs.at(x, y) {
        let s = &world.shrubs[i as usize];
        let (dx, dy) = (x - s.x, y - s.y);
        let q = 1.0 - (dx * dx + dy * dy) / (s.radius_m * s.radius_m);
        if q > 0.0 {
            let h = 0.5 * s.height_m;
            let z = s.ground_m + h + h * q.sqrt();
            if z > best.0 {
                let k = -h / (s.radius_m * s.radius_m * q.sqrt().max(0.1));
                best = (z, OWNER_SHRUB + i, k * dx, k * dy);
            }
        }
    }
    let rel = (best.0 - ground).max(0.0);
    (best.0 as f32, rel as f32, best.1, [best.2 as f32, best.3 as f32])
}
