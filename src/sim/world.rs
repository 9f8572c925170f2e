//! The synthetic forest world: terrain, trees, understorey, and the overhead image's error.
//!
//! 1. Terrain: a smooth DEM with a regional slope ([`super::terrain`]).
//! 2. Stem positions that are not a grid: a clustered (Thomas) process, an inhomogeneous
//!    Poisson process, plain Poisson, or plantation rows (the hard, repetitive case); then a
//!    hard-core thinning so no two stems are closer than `min_spacing_m`.
//! 3. Species mix (conifer / deciduous) with DBH, height, crown ([`super::species`]), stem
//!    lean and a crown apex offset from the stem.
//! 4. Understorey: porous shrubs and thin saplings (saplings make false stems for the stem
//!    detector; neither is a truth tree).
//! 5. Visibility from above: a tree is `visible_from_above` when at least
//!    [`VISIBLE_FRACTION`] of its crown disc is not covered by a taller crown.
//! 6. The georeferencing error of the overhead image ([`super::warp`]).
//!
//! Everything is drawn from ChaCha8 streams derived from one seed, one stream per step, so
//! changing the shrub density does not move the trees. Coordinates inside the world are
//! local metres from the south-west corner (`x` east, `y` north); [`World::origin`] converts.

use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, Normal, Poisson};
use serde::{Deserialize, Serialize};

use super::index::{Bbox, GridIndex};
use super::noise::{fractal, hash64};
use super::species::{Crown, Species};
use super::terrain::Terrain;
use super::warp::{GeorefError, GeorefErrorParams};
use crate::error::{Error, Result};

/// Share of a crown's disc that must be the top surface for the tree to count as visible.
pub const VISIBLE_FRACTION: f64 = 0.5;
/// Rings and spokes of the polar sample pattern used for visibility.
const VIS_RINGS: usize = 4;
const VIS_SPOKES: usize = 12;
/// Cell size of the scene index, metres.
pub const INDEX_CELL_M: f64 = 4.0;
/// Largest world side accepted, metres (memory guard: 10 km).
const MAX_SIZE_M: f64 = 10_000.0;
/// Wavelength of the inhomogeneous intensity field, metres.
const INTENSITY_SCALE_M: f64 = 60.0;
/// Stem cylinders stop this far below the tree top (hidden in the crown anyway).
const STEM_TOP_FRACTION: f64 = 0.9;

/// How stem positions are drawn.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Layout {
    /// Thomas cluster process plus a homogeneous background.
    Clustered,
    /// Poisson with an intensity modulated by smooth noise.
    Inhomogeneous,
    /// Homogeneous Poisson.
    Poisson,
    /// Plantation rows with jitter and gaps.
    Rows,
}

/// Parameters of a synthetic world. All lengths in metres.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct WorldParams {
    /// Random seed (default 1).
    pub seed: u64,
    /// Side of the square world (default 200 m).
    pub size_m: f64,
    /// Easting of the south-west corner (default 404000, a round UTM easting).
    pub origin_easting: f64,
    /// Northing of the south-west corner (default 3285000).
    pub origin_northing: f64,
    /// EPSG code of the UTM CRS (default 32617).
    pub epsg: u32,
    /// Mean stem density before hard-core thinning (default 400 / ha).
    pub trees_per_ha: f64,
    /// Stem position process (default clustered).
    pub layout: Layout,
    /// Clustered: share of trees in clusters (default 0.6).
    pub cluster_fraction: f64,
    /// Clustered: mean trees per cluster (default 6).
    pub trees_per_cluster: f64,
    /// Clustered: Gaussian spread of a cluster (default 5 m).
    pub cluster_sigma_m: f64,
    /// Rows: distance between rows (default 5 m; in-row spacing follows from the density).
    pub row_spacing_m: f64,
    /// Rows: positional jitter, 1 sigma (default 0.3 m).
    pub row_jitter_m: f64,
    /// Rows: share of planting spots left empty (default 0.1).
    pub row_gap_fraction: f64,
    /// Minimum distance between stems (default 1.2 m).
    pub min_spacing_m: f64,
    /// Share of conifers (default 0.7).
    pub conifer_fraction: f64,
    /// Conifer species.
    pub conifer: Species,
    /// Deciduous species.
    pub deciduous: Species,
    /// Stem lean from vertical, 1 sigma (default 3 deg).
    pub lean_deg: f64,
    /// Horizontal offset of the crown axis from the stem axis, 1 sigma per axis (default 0.4 m).
    pub apex_offset_m: f64,
    /// Shrub density (default 150 / ha).
    pub shrubs_per_ha: f64,
    /// Shrub height range (default 0.5..2.5 m).
    pub shrub_height_m: [f64; 2],
    /// Shrub radius range (default 0.4..1.5 m).
    pub shrub_radius_m: [f64; 2],
    /// Sapling (thin false stem) density (default 80 / ha).
    pub saplings_per_ha: f64,
    /// Terrain slope (default 4 %).
    pub slope_pct: f64,
    /// Terrain undulation amplitude (default 2 m).
    pub relief_m: f64,
    /// Terrain base elevation (default 40 m).
    pub base_elevation_m: f64,
    /// Georeferencing error of the overhead image.
    pub georef_error: GeorefErrorParams,
}

impl Default for WorldParams {
    fn default() -> Self {
        WorldParams {
            seed: 1,
            size_m: 200.0,
            origin_easting: 404_000.0,
            origin_northing: 3_285_000.0,
            epsg: 32617,
            trees_per_ha: 400.0,
            layout: Layout::Clustered,
            cluster_fraction: 0.6,
            trees_per_cluster: 6.0,
            cluster_sigma_m: 5.0,
            row_spacing_m: 5.0,
            row_jitter_m: 0.3,
            row_gap_fraction: 0.1,
            min_spacing_m: 1.2,
            conifer_fraction: 0.7,
            conifer: Species::pine(),
            deciduous: Species::oak(),
            lean_deg: 3.0,
            apex_offset_m: 0.4,
            shrubs_per_ha: 150.0,
            shrub_height_m: [0.5, 2.5],
            shrub_radius_m: [0.4, 1.5],
            saplings_per_ha: 80.0,
            slope_pct: 4.0,
            relief_m: 2.0,
            base_elevation_m: 40.0,
            georef_error: GeorefErrorParams::default(),
        }
    }
}

impl WorldParams {
    /// Checks ranges; the error names the field.
    pub fn validate(&self) -> Result<()> {
        let bad = |f: &str, why: &str| Err(Error::param(None, format!("world.{f}: {why}")));
        if !(self.size_m.is_finite() && self.size_m >= 10.0 && self.size_m <= MAX_SIZE_M) {
            return bad("size_m", "must be between 10 and 10000 m");
        }
        for (name, v) in [
            ("trees_per_ha", self.trees_per_ha),
            ("shrubs_per_ha", self.shrubs_per_ha),
            ("saplings_per_ha", self.saplings_per_ha),
        ] {
            if !(v.is_finite() && (0.0..=5000.0).contains(&v)) {
                return bad(name, "must be between 0 and 5000 per ha");
            }
        }
        if !(0.0..=1.0).contains(&self.conifer_fraction) {
            return bad("conifer_fraction", "must be in 0..1");
        }
        if self.layout == Layout::Rows && self.row_spacing_m < 0.5 {
            return bad("row_spacing_m", "must be at least 0.5 m");
        }
        crate::geo::Crs::from_epsg(self.epsg).map_err(|e| Error::param(None, format!("world.epsg: {e}")))?;
        Ok(())
    }
}

/// One tree. Positions are local metres (see the module docs).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Tree {
    /// Index in [`World::trees`].
    pub id: u32,
    /// Index of the species: 0 conifer, 1 deciduous.
    pub species: u8,
    /// Stem base x (east), local metres.
    pub x: f64,
    /// Stem base y (north), local metres.
    pub y: f64,
    /// Terrain height at the stem base.
    pub ground_m: f64,
    /// Diameter at breast height, metres.
    pub dbh_m: f64,
    /// Stem lean: horizontal offset per metre of height `(dx/dz, dy/dz)`.
    pub lean: [f64; 2],
    /// Crown axis x (east), local metres.
    pub crown_x: f64,
    /// Crown axis y (north), local metres.
    pub crown_y: f64,
    /// Crown shape, heights above the ground at the stem base.
    pub crown: Crown,
    /// At least half of the crown is the top surface seen from above.
    pub visible_from_above: bool,
}

impl Tree {
    /// Tree height, metres.
    pub fn height_m(&self) -> f64 {
        self.crown.top_m
    }
    /// Stem centre at height `h` above the base (lean included).
    pub fn stem_at(&self, h: f64) -> (f64, f64) {
        (self.x + self.lean[0] * h, self.y + self.lean[1] * h)
    }
    /// Length of the stem cylinder, metres.
    pub fn stem_length_m(&self) -> f64 {
        self.crown.top_m * STEM_TOP_FRACTION
    }
    /// Crown footprint.
    pub fn crown_bbox(&self) -> Bbox {
        let r = self.crown.radius_m;
        [self.crown_x - r, self.crown_y - r, self.crown_x + r, self.crown_y + r]
    }
    /// Absolute height of the crown's top surface at local `(x, y)`, with its slope vector
    /// `(dz/dx, dz/dy)`; `None` outside the crown.
    #[inline]
    pub fn crown_top(&self, x: f64, y: f64) -> Option<(f64, f64, f64)> {
        let (dx, dy) = (x - self.crown_x, y - self.crown_y);
        let r = (dx * dx + dy * dy).sqrt();
        let (h, s) = self.crown.top_at(r)?;
        let (ux, uy) = if r > 1e-9 { (dx / r, dy / r) } else { (0.0, 0.0) };
        Some((self.ground_m + h, s * ux, s * uy))
    }
}

/// A shrub: a porous ellipsoid standing on the ground.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Shrub {
    /// Centre x (east), local metres.
    pub x: f64,
    /// Centre y (north), local metres.
    pub y: f64,
    /// Terrain elevation at the centre, metres.
    pub ground_m: f64,
    /// Horizontal radius, metres.
    pub radius_m: f64,
    /// Height from the ground to the top, metres.
    pub height_m: f64,
}

/// A sapling: a thin vertical stem with no crown seen from above.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Sapling {
    /// Stem x (east), local metres.
    pub x: f64,
    /// Stem y (north), local metres.
    pub y: f64,
    /// Terrain elevation at the stem, metres.
    pub ground_m: f64,
    /// Stem radius, metres.
    pub radius_m: f64,
    /// Stem height above the ground, metres.
    pub height_m: f64,
}

/// The whole synthetic world (what `world.json` holds).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct World {
    /// Format version of this description.
    pub version: u32,
    /// Parameters the world was generated from.
    pub params: WorldParams,
    /// Terrain surface.
    pub terrain: Terrain,
    /// Georeferencing error of the overhead image.
    pub georef_error: GeorefError,
    /// Trees, indexed by [`Tree::id`].
    pub trees: Vec<Tree>,
    /// Shrubs.
    pub shrubs: Vec<Shrub>,
    /// Saplings.
    pub saplings: Vec<Sapling>,
}

/// Version of the world description format.
pub const WORLD_VERSION: u32 = 1;

/// A ChaCha8 stream for step `stream` of the world with `seed`.
pub fn stream(seed: u64, stream: u64) -> ChaCha8Rng {
    ChaCha8Rng::seed_from_u64(hash64(seed, stream, 0x57A7E, 0))
}

impl World {
    /// Generates the world described by `p`.
    pub fn generate(p: &WorldParams) -> Result<World> {
        p.validate()?;
        let terrain = Terrain::generate(&mut stream(p.seed, 1), p.size_m, p.slope_pct, p.relief_m, p.base_elevation_m);
        let positions = hard_core(draw_positions(p, &mut stream(p.seed, 2)), p.min_spacing_m);
        let trees = grow_trees(p, &terrain, &positions, &mut stream(p.seed, 3));
        let shrubs = draw_shrubs(p, &terrain, &mut stream(p.seed, 4));
        let saplings = draw_saplings(p, &terrain, &mut stream(p.seed, 5));
        let georef_error = GeorefError::generate(&mut stream(p.seed, 6), &p.georef_error, p.size_m);
        let mut w = World { version: WORLD_VERSION, params: p.clone(), terrain, georef_error, trees, shrubs, saplings };
        w.mark_visibility();
        Ok(w)
    }

    /// Easting and northing of the south-west corner.
    pub fn origin(&self) -> (f64, f64) {
        (self.params.origin_easting, self.params.origin_northing)
    }
    /// Side length, metres.
    pub fn size_m(&self) -> f64 {
        self.params.size_m
    }
    /// World (easting, northing) of local `(x, y)`.
    pub fn to_world(&self, x: f64, y: f64) -> (f64, f64) {
        (self.params.origin_easting + x, self.params.origin_northing + y)
    }
    /// Local `(x, y)` of world (easting, northing).
    pub fn to_local(&self, e: f64, n: f64) -> (f64, f64) {
        (e - self.params.origin_easting, n - self.params.origin_northing)
    }
    /// Tallest tree, metres above its ground.
    pub fn max_tree_height_m(&self) -> f64 {
        self.trees.iter().map(|t| t.crown.top_m).fold(0.0, f64::max)
    }
    /// Grid index of crown footprints (ids into `trees`).
    pub fn crown_index(&self) -> GridIndex {
        let objs: Vec<(u32, Bbox)> = self.trees.iter().map(|t| (t.id, t.crown_bbox())).collect();
        let s = self.size_m();
        GridIndex::build(0.0, 0.0, s, s, INDEX_CELL_M, &objs)
    }

    /// The highest crown surface at `(x, y)` among `ids`: `(tree id, z, dz/dx, dz/dy)`.
    pub fn top_crown(&self, ids: &[u32], x: f64, y: f64) -> Option<(u32, f64, f64, f64)> {
        let mut best: Option<(u32, f64, f64, f64)> = None;
        for &id in ids {
            if let Some((z, gx, gy)) = self.trees[id as usize].crown_top(x, y) {
                if best.is_none_or(|b| z > b.1) {
                    best = Some((id, z, gx, gy));
                }
            }
        }
        best
    }

    fn mark_visibility(&mut self) {
        let index = self.crown_index();
        let flags: Vec<bool> = self.trees.iter().map(|t| self.is_visible(&index, t)).collect();
        for (t, v) in self.trees.iter_mut().zip(flags) {
            t.visible_from_above = v;
        }
    }

    fn is_visible(&self, index: &GridIndex, t: &Tree) -> bool {
        let mut own = 0usize;
        for ring in 0..VIS_RINGS {
            let r = t.crown.radius_m * ((ring as f64 + 0.5) / VIS_RINGS as f64).sqrt();
            for k in 0..VIS_SPOKES {
                let a = std::f64::consts::TAU * (k as f64 + 0.5 * ring as f64) / VIS_SPOKES as f64;
                let (x, y) = (t.crown_x + r * a.cos(), t.crown_y + r * a.sin());
                let ids = index.at(x.clamp(0.0, self.size_m()), y.clamp(0.0, self.size_m()));
                if self.top_crown(ids, x, y).is_some_and(|b| b.0 == t.id) {
                    own += 1;
                }
            }
        }
        own as f64 >= VISIBLE_FRACTION * (VIS_RINGS * VIS_SPOKES) as f64
    }

    /// The truth trees as a constellation map in world coordinates: stem positions, or
    /// (with `as_imaged`) where their crown apex appears in the overhead image (crown offset
    /// plus georeferencing error). `visible_only` keeps trees visible from above.
    pub fn truth_constellation(&self, visible_only: bool, as_imaged: bool) -> Result<crate::map::Constellation> {
        let crs = crate::geo::Crs::from_epsg(self.params.epsg)?;
        let trees = self
            .trees
            .iter()
            .filter(|t| !visible_only || t.visible_from_above)
            .map(|t| {
                let (x, y) = if as_imaged { self.imaged_position(t) } else { (t.x, t.y) };
                let (e, n) = self.to_world(x, y);
                let mut m = crate::map::MapTree::at(e, n);
                m.diameter_m = 2.0 * t.crown.radius_m;
                m.height_m = Some(t.crown.top_m);
                m
            })
            .collect();
        Ok(crate::map::Constellation { crs: Some(crs), trees })
    }

    /// Local position where the tree's crown apex appears in the overhead image.
    pub fn imaged_position(&self, t: &Tree) -> (f64, f64) {
        let (dx, dy) = self.georef_error.displacement(t.crown_x, t.crown_y);
        (t.crown_x + dx, t.crown_y + dy)
    }
}

fn poisson_count(rng: &mut impl Rng, mean: f64) -> usize {
    if mean <= 0.0 {
        return 0;
    }
    Poisson::new(mean).map(|d| d.sample(rng) as usize).unwrap_or(0)
}

fn draw_positions(p: &WorldParams, rng: &mut ChaCha8Rng) -> Vec<(f64, f64)> {
    let s = p.size_m;
    let mean = p.trees_per_ha * s * s / 10_000.0;
    match p.layout {
        Layout::Poisson => poisson_points(rng, mean, s),
        Layout::Inhomogeneous => inhomogeneous(rng, mean, s, p.seed),
        Layout::Clustered => clustered(p, rng, mean, s),
        Layout::Rows => rows(p, rng, s),
    }
}

fn poisson_points(rng: &mut impl Rng, mean: f64, s: f64) -> Vec<(f64, f64)> {
    let n = poisson_count(rng, mean);
    (0..n).map(|_| (rng.gen_range(0.0..s), rng.gen_range(0.0..s))).collect()
}

fn inhomogeneous(rng: &mut ChaCha8Rng, mean: f64, s: f64, seed: u64) -> Vec<(f64, f64)> {
    let keep = |x: f64, y: f64| (0.5 + 0.8 * fractal(seed ^ 0x1A7E, x, y, INTENSITY_SCALE_M)).clamp(0.05, 1.0);
    // Oversample by the mean retention (about 0.5) so the expected count stays `mean`.
    let cand = poisson_points(rng, mean * 2.0, s);
    cand.into_iter().filter(|&(x, y)| rng.gen::<f64>() < keep(x, y)).collect()
}

fn clustered(p: &WorldParams, rng: &mut ChaCha8Rng, mean: f64, s: f64) -> Vec<(f64, f64)> {
    let frac = p.cluster_fraction.clamp(0.0, 1.0);
    let per = p.trees_per_cluster.max(1.0);
    let mut pts = poisson_points(rng, mean * (1.0 - frac), s);
    let parents = poisson_points(rng, mean * frac / per, s);
    let spread = Normal::new(0.0, p.cluster_sigma_m.max(0.1)).expect("positive sigma");
    for (px, py) in parents {
        for _ in 0..poisson_count(rng, per) {
            // Wrap around the edges so the density stays even near the border.
            let x = (px + spread.sample(rng)).rem_euclid(s);
            let y = (py + spread.sample(rng)).rem_euclid(s);
            pts.push((x, y));
        }
    }
    pts
}

fn rows(p: &WorldParams, rng: &mut ChaCha8Rng, s: f64) -> Vec<(f64, f64)> {
    let dr = p.row_spacing_m;
    let di = (10_000.0 / p.trees_per_ha.max(1.0) / dr).max(0.5);
    let angle = rng.gen_range(0.0..std::f64::consts::PI);
    let (c, sn) = (angle.cos(), angle.sin());
    let jitter = Normal::new(0.0, p.row_jitter_m.max(1e-6)).expect("positive sigma");
    let half = s * std::f64::consts::FRAC_1_SQRT_2 + dr;
    let (nu, nv) = ((2.0 * half / dr) as i64, (2.0 * half / di) as i64);
    let mut pts = Vec::new();
    for iu in 0..=nu {
        for iv in 0..=nv {
            let (u, v) = (-half + iu as f64 * dr, -half + iv as f64 * di);
            let x = s / 2.0 + u * c - v * sn + jitter.sample(rng);
            let y = s / 2.0 + u * sn + v * c + jitter.sample(rng);
            let gap = rng.gen::<f64>() < p.row_gap_fraction;
            if !gap && (0.0..s).contains(&x) && (0.0..s).contains(&y) {
                pts.push((x, y));
            }
        }
    }
    pts
}

/// Drops points closer than `d` to an earlier kept point (grid-accelerated, order kept).
fn hard_core(pts: Vec<(f64, f64)>, d: f64) -> Vec<(f64, f64)> {
    if d <= 0.0 {
        return pts;
    }
    let mut cells: std::collections::HashMap<(i64, i64), Vec<(f64, f64)>> = Default::default();
    let mut out = Vec::with_capacity(pts.len());
    for (x, y) in pts {
        let (ci, cj) = ((x / d).floor() as i64, (y / d).floor() as i64);
        let clash = (-1..=1).any(|a| {
            (-1..=1)
                .any(|b| cells.get(&(ci + a, cj + b)).is_some_and(|v| v.iter().any(|q| (q.0 - x).hypot(q.1 - y) < d)))
        });
        if !clash {
            cells.entry((ci, cj)).or_default().push((x, y));
            out.push((x, y));
        }
    }
    out
}

fn grow_trees(p: &WorldParams, terrain: &Terrain, pos: &[(f64, f64)], rng: &mut ChaCha8Rng) -> Vec<Tree> {
    let lean_sigma = p.lean_deg.max(0.0).to_radians();
    pos.iter()
        .enumerate()
        .map(|(i, &(x, y))| {
            let conifer = rng.gen::<f64>() < p.conifer_fraction;
            let sp = if conifer { &p.conifer } else { &p.deciduous };
            let dbh = sp.draw_dbh(rng);
            let crown = sp.draw_crown(rng, dbh);
            let tilt = (lean_sigma * rng.sample::<f64, _>(rand_distr::StandardNormal)).abs().tan();
            let az = rng.gen_range(0.0..std::f64::consts::TAU);
            let lean = [tilt * az.cos(), tilt * az.sin()];
            let ox = p.apex_offset_m * rng.sample::<f64, _>(rand_distr::StandardNormal);
            let oy = p.apex_offset_m * rng.sample::<f64, _>(rand_distr::StandardNormal);
            Tree {
                id: i as u32,
                species: u8::from(!conifer),
                x,
                y,
                ground_m: terrain.height(x, y),
                dbh_m: dbh,
                lean,
                crown_x: x + lean[0] * crown.base_m + ox,
                crown_y: y + lean[1] * crown.base_m + oy,
                crown,
                visible_from_above: false,
            }
        })
        .collect()
}

fn draw_shrubs(p: &WorldParams, terrain: &Terrain, rng: &mut ChaCha8Rng) -> Vec<Shrub> {
    let s = p.size_m;
    let n = poisson_count(rng, p.shrubs_per_ha * s * s / 10_000.0);
    let range = |rng: &mut ChaCha8Rng, r: [f64; 2]| if r[1] > r[0] { rng.gen_range(r[0]..r[1]) } else { r[0] };
    (0..n)
        .map(|_| {
            let (x, y) = (rng.gen_range(0.0..s), rng.gen_range(0.0..s));
            Shrub {
                x,
                y,
                ground_m: terrain.height(x, y),
                radius_m: range(rng, p.shrub_radius_m).max(0.05),
                height_m: range(rng, p.shrub_height_m).max(0.1),
            }
        })
        .collect()
}

fn draw_saplings(p: &WorldParams, terrain: &Terrain, rng: &mut ChaCha8Rng) -> Vec<Sapling> {
    let s = p.size_m;
    let n = poisson_count(rng, p.saplings_per_ha * s * s / 10_000.0);
    (0..n)
        .map(|_| {
            let (x, y) = (rng.gen_range(0.0..s), rng.gen_range(0.0..s));
            Sapling {
                x,
                y,
                ground_m: terrain.height(x, y),
                radius_m: rng.gen_range(0.02..0.06),
                height_m: rng.gen_range(2.0..5.0),
            }
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn density_and_spacing_are_respected() {
        for layout in [Layout::Clustered, Layout::Inhomogeneous, Layout::Poisson, Layout::Rows] {
            let p = WorldParams { size_m: 150.0, layout, ..Default::default() };
            let w = World::generate(&p).unwrap();
            let expected = 400.0 * 2.25;
            let n = w.trees.len() as f64;
            assert!(n > 0.6 * expected && n < 1.3 * expected, "{layout:?}: {n}");
            for (i, a) in w.trees.iter().enumerate().take(200) {
                for b in &w.trees[i + 1..] {
                    assert!((a.x - b.x).hypot(a.y - b.y) >= p.min_spacing_m - 1e-9);
                }
            }
            let vis = w.trees.iter().filter(|t| t.visible_from_above).count() as f64 / n;
            assert!(vis > 0.4 && vis < 1.0, "{layout:?}: visible share {vis}");
        }
    }

    #[test]
    fn bad_params_name_the_field() {
        let p = WorldParams { size_m: -3.0, ..Default::default() };
        let e = World::generate(&p).unwrap_err().to_string();
        assert!(e.contains("size_m"), "{e}");
    }
}
