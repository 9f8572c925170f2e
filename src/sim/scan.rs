//! Ray-cast LiDAR scans from a sensor on the robot.
//!
//! 1. A [`ScanPattern`] gives the beams' elevations and the azimuth step: Velodyne VLP-16
//!    (16 beams, -15..+15 deg, 0.2 deg), Ouster OS1-64 (64 beams over 33.2 deg, 1024
//!    columns) or a panoramic survey scanner (-60..+90 deg, 0.3 deg in both axes).
//! 2. Each ray leaves the sensor (mast height above the ground at the robot) and walks the
//!    scene's 2-D grid index cell by cell (Amanatides-Woo); in each cell it is tested
//!    against stem cylinders (leaning), sapling cylinders, porous crowns (generalised
//!    ellipsoids, Beer-Lambert free path) and porous shrubs (ellipsoids); the walk stops
//!    once the nearest hit lies inside the current cell (occlusion).
//! 3. The terrain is marched along the ray up to that nearest hit and refined by bisection.
//! 4. The hit range gets Gaussian noise; points are returned in the robot frame (x forward,
//!    y left, z up, origin on the ground below the sensor, level).
//!
//! All randomness is hashed from (seed, pose, ray, object), so scans are deterministic and
//! the rayon-parallel loop over azimuth columns gives byte-identical results.

use rayon::prelude::*;
use serde::{Deserialize, Serialize};

use super::index::{Bbox, GridIndex};
use super::noise::{gauss, hash64, unit};
use super::terrain::TerrainGrid;
use super::world::{Tree, World};
use crate::matching::geom::Pose2;

/// Cell size of the ray-casting index, metres.
const RAY_CELL_M: f64 = 2.0;
/// Cell of the ray caster's terrain grid, metres.
const DEM_CELL_M: f64 = 1.0;
/// The terrain grid extends this far beyond the world, metres.
const DEM_MARGIN_M: f64 = 130.0;
/// Smallest step of the terrain march, metres.
const TERRAIN_MIN_STEP_M: f64 = 0.05;
/// Bisection iterations refining a terrain hit.
const BISECT_ITERS: usize = 24;
/// Step of the march through a porous crown, metres.
const CROWN_STEP_M: f64 = 0.25;
/// Stem cylinders start this far below the ground (so slopes leave no gap).
const STEM_BURY_M: f64 = 0.3;
/// Rotation period of spinning sensors, seconds (point time stamps).
const ROTATION_S: f64 = 0.1;
/// Object kinds in the ray index (top bits of an id).
const KIND_SHIFT: u32 = 28;
const KIND_STEM: u32 = 0;
const KIND_CROWN: u32 = 1;
const KIND_SHRUB: u32 = 2;
const KIND_SAPLING: u32 = 3;

/// ASPRS classification codes given to simulated points (truth labels).
pub const CLASS_GROUND: u8 = 2;
/// Shrubs: low vegetation.
pub const CLASS_SHRUB: u8 = 3;
/// Saplings: medium vegetation.
pub const CLASS_SAPLING: u8 = 4;
/// Crowns: high vegetation.
pub const CLASS_CROWN: u8 = 5;
/// Stems of trees (a user class; LAS leaves 64..255 to users in formats 6-10).
pub const CLASS_STEM: u8 = 64;

/// One return: ring, robot-frame point, class, time.
type ScanHit = (u16, [f32; 3], u8, f64);

/// The scanner models.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "snake_case")]
pub enum ScanPattern {
    /// Velodyne VLP-16 (default).
    #[default]
    Vlp16,
    /// Ouster OS1-64.
    Os1_64,
    /// A panoramic terrestrial survey scanner.
    Panoramic,
}

impl ScanPattern {
    /// Beam elevations in degrees.
    pub fn elevations_deg(&self) -> Vec<f64> {
        match self {
            ScanPattern::Vlp16 => (0..16).map(|i| -15.0 + 2.0 * i as f64).collect(),
            ScanPattern::Os1_64 => (0..64).map(|i| -16.6 + 33.2 * i as f64 / 63.0).collect(),
            ScanPattern::Panoramic => (0..=500).map(|i| -60.0 + 0.3 * i as f64).collect(),
        }
    }
    /// Default azimuth step, degrees.
    pub fn azimuth_step_deg(&self) -> f64 {
        match self {
            ScanPattern::Vlp16 => 0.2,
            ScanPattern::Os1_64 => 360.0 / 1024.0,
            ScanPattern::Panoramic => 0.3,
        }
    }
    /// Default maximum range, metres.
    pub fn max_range_m(&self) -> f64 {
        match self {
            ScanPattern::Vlp16 => 100.0,
            ScanPattern::Os1_64 => 120.0,
            ScanPattern::Panoramic => 70.0,
        }
    }
    /// Default range noise (1 sigma), metres.
    pub fn range_noise_m(&self) -> f64 {
        match self {
            ScanPattern::Vlp16 | ScanPattern::Os1_64 => 0.03,
            ScanPattern::Panoramic => 0.005,
        }
    }
}

/// Scanner parameters.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct ScanParams {
    /// Scanner model (default VLP-16).
    pub pattern: ScanPattern,
    /// Sensor height above the ground (default 1 m mast).
    pub mast_m: f64,
    /// Maximum range, metres (0: the model's default).
    pub max_range_m: f64,
    /// Minimum range (blind zone), metres (default 0.5).
    pub min_range_m: f64,
    /// Range noise 1 sigma, metres (negative: the model's default).
    pub range_noise_m: f64,
    /// Azimuth step, degrees (0: the model's default).
    pub azimuth_step_deg: f64,
    /// Crown foliage extinction, per metre of path inside a crown (default 1.0).
    pub crown_extinction_per_m: f64,
    /// Shrub foliage extinction, per metre (default 2.5).
    pub shrub_extinction_per_m: f64,
    /// Seed of the scan noise (default 7).
    pub seed: u64,
}

impl Default for ScanParams {
    fn default() -> Self {
        ScanParams {
            pattern: ScanPattern::Vlp16,
            mast_m: 1.0,
            max_range_m: 0.0,
            min_range_m: 0.5,
            range_noise_m: -1.0,
            azimuth_step_deg: 0.0,
            crown_extinction_per_m: 1.0,
            shrub_extinction_per_m: 2.5,
            seed: 7,
        }
    }
}

impl ScanParams {
    fn max_range(&self) -> f64 {
        if self.max_range_m > 0.0 {
            self.max_range_m
        } else {
            self.pattern.max_range_m()
        }
    }
    fn noise(&self) -> f64 {
        if self.range_noise_m >= 0.0 {
            self.range_noise_m
        } else {
            self.pattern.range_noise_m()
        }
    }
    fn az_step(&self) -> f64 {
        if self.azimuth_step_deg > 0.0 {
            self.azimuth_step_deg
        } else {
            self.pattern.azimuth_step_deg()
        }
    }
}

/// A simulated scan in the robot frame.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct ScanPoints {
    /// Points `[x forward, y left, z up]`, metres, origin on the ground below the sensor.
    pub xyz: Vec<[f32; 3]>,
    /// ASPRS class of the object hit (`CLASS_*`).
    pub class: Vec<u8>,
    /// Beam (ring) index.
    pub ring: Vec<u16>,
    /// Time within the sweep, seconds.
    pub time_s: Vec<f64>,
    /// Terrain height below the sensor (the robot frame's z = 0), metres.
    pub ground_m: f64,
    /// Sensor height in the robot frame, metres.
    pub sensor_z_m: f64,
}

/// The world prepared for ray casting: all objects in one grid index, and the terrain
/// sampled on a fine grid (bilinear; sine-free and with a tight slope bound).
pub struct Scene<'a> {
    /// The world being scanned.
    pub world: &'a World,
    index: GridIndex,
    dem: TerrainGrid,
}

struct Ray {
    o: [f64; 3],
    d: [f64; 3],
    key: u64,
}

impl<'a> Scene<'a> {
    /// Indexes every stem, crown, shrub and sapling of `world`.
    pub fn new(world: &'a World) -> Scene<'a> {
        let mut objs: Vec<(u32, Bbox)> = Vec::new();
        for t in &world.trees {
            objs.push(((KIND_STEM << KIND_SHIFT) | t.id, stem_bbox(t)));
            objs.push(((KIND_CROWN << KIND_SHIFT) | t.id, t.crown_bbox()));
        }
        for (i, s) in world.shrubs.iter().enumerate() {
            let b = [s.x - s.radius_m, s.y - s.radius_m, s.x + s.radius_m, s.y + s.radius_m];
            objs.push(((KIND_SHRUB << KIND_SHIFT) | i as u32, b));
        }
        for (i, s) in world.saplings.iter().enumerate() {
            let b = [s.x - s.radius_m, s.y - s.radius_m, s.x + s.radius_m, s.y + s.radius_m];
            objs.push(((KIND_SAPLING << KIND_SHIFT) | i as u32, b));
        }
        let s = world.size_m();
        Scene {
            world,
            index: GridIndex::build(0.0, 0.0, s, s, RAY_CELL_M, &objs),
            dem: TerrainGrid::new(&world.terrain, world.size_m(), DEM_MARGIN_M, DEM_CELL_M),
        }
    }

    /// Scans from `pose` (pose number `pose_key` seeds the noise).
    pub fn scan(&self, pose: Pose2, pose_key: u64, p: &ScanParams) -> ScanPoints {
        let elev: Vec<f64> = p.pattern.elevations_deg().iter().map(|e| e.to_radians()).collect();
        let step = p.az_step().to_radians();
        let n_cols = (std::f64::consts::TAU / step).round().max(1.0) as usize;
        let ground = self.dem.height(pose.e, pose.n);
        let o = [pose.e, pose.n, ground + p.mast_m];
        let cols: Vec<Vec<ScanHit>> =
            (0..n_cols).into_par_iter().map(|c| self.scan_column(c, n_cols, &elev, o, pose, pose_key, p)).collect();
        let mut out = ScanPoints { ground_m: ground, sensor_z_m: p.mast_m, ..Default::default() };
        for (ring, xyz, class, time) in cols.into_iter().flatten() {
            out.xyz.push(xyz);
            out.class.push(class);
            out.ring.push(ring);
            out.time_s.push(time);
        }
        out
    }

    #[allow(clippy::too_many_arguments)]
    fn scan_column(
        &self,
        c: usize,
        n_cols: usize,
        elev: &[f64],
        o: [f64; 3],
        pose: Pose2,
        pose_key: u64,
        p: &ScanParams,
    ) -> Vec<ScanHit> {
        let az = c as f64 * std::f64::consts::TAU / n_cols as f64;
        let time = c as f64 / n_cols as f64 * ROTATION_S;
        let mut pts = Vec::new();
        for (b, &e) in elev.iter().enumerate() {
            let dr = [e.cos() * az.cos(), e.cos() * az.sin(), e.sin()];
            let (s, co) = pose.theta.sin_cos();
            let d = [co * dr[0] - s * dr[1], s * dr[0] + co * dr[1], dr[2]];
            let key = hash64(p.seed, pose_key, (c * elev.len() + b) as u64, 0);
            let ray = Ray { o, d, key };
            if let Some((t, class)) = self.cast(&ray, p) {
                let t = t + p.noise() * gauss(hash64(key, 1, 0, 0));
                let xyz = [(t * dr[0]) as f32, (t * dr[1]) as f32, (t * dr[2] + p.mast_m) as f32];
                pts.push((b as u16, xyz, class, time));
            }
        }
        pts
    }

    /// The nearest hit of a ray: range and class (terrain first: it bounds the walk).
    fn cast(&self, ray: &Ray, p: &ScanParams) -> Option<(f64, u8)> {
        let max_t = p.max_range();
        let ground = self.terrain_hit(ray, max_t);
        let best = self.walk_objects(ray, p, ground.unwrap_or(max_t)).or(ground.map(|t| (t, CLASS_GROUND)));
        best.filter(|b| b.0 >= p.min_range_m)
    }

    fn walk_objects(&self, ray: &Ray, p: &ScanParams, max_t: f64) -> Option<(f64, u8)> {
        let g = &self.index;
        let (mut i, mut j) = g.cell(ray.o[0], ray.o[1])?;
        let (dx, dy) = (ray.d[0], ray.d[1]);
        let axis = |o: f64, d: f64, i: usize, x0: f64| -> (i64, f64, f64) {
            if d.abs() < 1e-12 {
                return (0, f64::INFINITY, f64::INFINITY);
            }
            let next = x0 + (i as f64 + if d > 0.0 { 1.0 } else { 0.0 }) * g.cell_m;
            (if d > 0.0 { 1 } else { -1 }, (next - o) / d, g.cell_m / d.abs())
        };
        let (sx, mut tx, ddx) = axis(ray.o[0], dx, i, g.x0);
        let (sy, mut ty, ddy) = axis(ray.o[1], dy, j, g.y0);
        let mut best: Option<(f64, u8)> = None;
        loop {
            for &id in g.in_cell(i, j) {
                if let Some(h) = self.hit_object(id, ray, p, best.map_or(max_t, |b| b.0)) {
                    best = Some(h);
                }
            }
            let t_exit = tx.min(ty);
            if best.is_some_and(|b| b.0 <= t_exit) || t_exit > max_t {
                return best;
            }
            let (ni, nj) = if tx < ty {
                tx += ddx;
                (i as i64 + sx, j as i64)
            } else {
                ty += ddy;
                (i as i64, j as i64 + sy)
            };
            if ni < 0 || nj < 0 || ni >= g.nx as i64 || nj >= g.ny as i64 {
                return best;
            }
            (i, j) = (ni as usize, nj as usize);
        }
    }

    /// Hit of object `id` nearer than `t_max`.
    fn hit_object(&self, id: u32, ray: &Ray, p: &ScanParams, t_max: f64) -> Option<(f64, u8)> {
        let idx = (id & ((1 << KIND_SHIFT) - 1)) as usize;
        let w = self.world;
        let hit = match id >> KIND_SHIFT {
            KIND_STEM => stem_hit(&w.trees[idx], ray).map(|t| (t, CLASS_STEM)),
            KIND_CROWN => crown_hit(&w.trees[idx], ray, id, p.crown_extinction_per_m).map(|t| (t, CLASS_CROWN)),
            KIND_SHRUB => {
                let s = &w.shrubs[idx];
                let c = [s.x, s.y, s.ground_m + 0.5 * s.height_m];
                porous_ellipsoid(c, s.radius_m, 0.5 * s.height_m, ray, id, p.shrub_extinction_per_m)
                    .map(|t| (t, CLASS_SHRUB))
            }
            _ => {
                let s = &w.saplings[idx];
                let base = [s.x, s.y, s.ground_m - STEM_BURY_M];
                cylinder_hit(base, [0.0, 0.0, 1.0], s.radius_m, s.height_m + STEM_BURY_M, ray)
                    .map(|t| (t, CLASS_SAPLING))
            }
        };
        hit.filter(|h| h.0 < t_max)
    }

    /// First crossing of the ray below the terrain before `t_max`: safe steps bounded by
    /// the terrain's maximum slope (the ray cannot cross in less), then bisection.
    fn terrain_hit(&self, ray: &Ray, t_max: f64) -> Option<f64> {
        let dem = &self.dem;
        let f = |t: f64| ray.o[2] + t * ray.d[2] - dem.height(ray.o[0] + t * ray.d[0], ray.o[1] + t * ray.d[1]);
        let horiz = ray.d[0].hypot(ray.d[1]);
        // Fastest rate at which the gap between ray and terrain can close, per metre of ray.
        let rate = dem.max_slope * horiz - ray.d[2];
        if rate <= 0.0 {
            return None;
        }
        let (mut t0, mut t) = (0.0, 0.0);
        while t <= t_max {
            let gap = f(t);
            if gap < 0.0 {
                return Some(bisect(&f, t0, t));
            }
            t0 = t;
            t += (gap / rate).max(TERRAIN_MIN_STEP_M);
        }
        let gap = f(t_max);
        (gap < 0.0).then(|| bisect(&f, t0, t_max))
    }
}

fn bisect(f: &impl Fn(f64) -> f64, mut a: f64, mut b: f64) -> f64 {
    for _ in 0..BISECT_ITERS {
        let m = 0.5 * (a + b);
        if f(m) < 0.0 {
            b = m;
        } else {
            a = m;
        }
    }
    0.5 * (a + b)
}

fn stem_bbox(t: &Tree) -> Bbox {
    let (tx, ty) = t.stem_at(t.stem_length_m());
    let r = 0.5 * t.dbh_m;
    [t.x.min(tx) - r, t.y.min(ty) - r, t.x.max(tx) + r, t.y.max(ty) + r]
}

fn stem_hit(t: &Tree, ray: &Ray) -> Option<f64> {
    let n = (t.lean[0] * t.lean[0] + t.lean[1] * t.lean[1] + 1.0).sqrt();
    let axis = [t.lean[0] / n, t.lean[1] / n, 1.0 / n];
    let base = [t.x - axis[0] * STEM_BURY_M, t.y - axis[1] * STEM_BURY_M, t.ground_m - axis[2] * STEM_BURY_M];
    cylinder_hit(base, axis, 0.5 * t.dbh_m, t.stem_length_m() + STEM_BURY_M, ray)
}

fn dot(a: [f64; 3], b: [f64; 3]) -> f64 {
    a[0] * b[0] + a[1] * b[1] + a[2] * b[2]
}

/// Entry range of a ray into a finite cylinder (no caps; `None` from inside).
fn cylinder_hit(base: [f64; 3], axis: [f64; 3], r: f64, len: f64, ray: &Ray) -> Option<f64> {
    let w = [ray.o[0] - base[0], ray.o[1] - base[1], ray.o[2] - base[2]];
    let (da, wa) = (dot(ray.d, axis), dot(w, axis));
    let dp = [ray.d[0] - da * axis[0], ray.d[1] - da * axis[1], ray.d[2] - da * axis[2]];
    let wp = [w[0] - wa * axis[0], w[1] - wa * axis[1], w[2] - wa * axis[2]];
    let a = dot(dp, dp);
    let b = 2.0 * dot(dp, wp);
    let c = dot(wp, wp) - r * r;
    if a < 1e-12 || c < 0.0 {
        return None;
    }
    let disc = b * b - 4.0 * a * c;
    if disc < 0.0 {
        return None;
    }
    let t = (-b - disc.sqrt()) / (2.0 * a);
    let s = wa + t * da;
    (t > 0.0 && (0.0..=len).contains(&s)).then_some(t)
}

/// The free path of a ray through foliage with extinction `k` (per metre).
fn free_path(ray: &Ray, id: u32, k: f64) -> f64 {
    if k <= 0.0 {
        return f64::INFINITY;
    }
    -unit(hash64(ray.key, 2, id as u64, 0)).ln() / k
}

/// Interval of ray ranges inside a vertical cylinder `(cx, cy, r)` between heights `z0..z1`.
fn vertical_interval(ray: &Ray, cx: f64, cy: f64, r: f64, z0: f64, z1: f64) -> Option<(f64, f64)> {
    let (wx, wy) = (ray.o[0] - cx, ray.o[1] - cy);
    let a = ray.d[0] * ray.d[0] + ray.d[1] * ray.d[1];
    let (mut lo, mut hi) = (0.0_f64, f64::INFINITY);
    if a > 1e-12 {
        let b = 2.0 * (wx * ray.d[0] + wy * ray.d[1]);
        let disc = b * b - 4.0 * a * (wx * wx + wy * wy - r * r);
        if disc < 0.0 {
            return None;
        }
        let q = disc.sqrt();
        lo = lo.max((-b - q) / (2.0 * a));
        hi = hi.min((-b + q) / (2.0 * a));
    } else if wx * wx + wy * wy > r * r {
        return None;
    }
    if ray.d[2].abs() > 1e-12 {
        let (ta, tb) = ((z0 - ray.o[2]) / ray.d[2], (z1 - ray.o[2]) / ray.d[2]);
        lo = lo.max(ta.min(tb));
        hi = hi.min(ta.max(tb));
    } else if ray.o[2] < z0 || ray.o[2] > z1 {
        return None;
    }
    (hi > lo).then_some((lo, hi))
}

fn crown_hit(t: &Tree, ray: &Ray, id: u32, k: f64) -> Option<f64> {
    let cr = &t.crown;
    let (lo, hi) =
        vertical_interval(ray, t.crown_x, t.crown_y, cr.radius_m, t.ground_m + cr.base_m, t.ground_m + cr.top_m)?;
    let s = free_path(ray, id, k);
    if s > hi - lo {
        return None;
    }
    let n = ((hi - lo) / CROWN_STEP_M).ceil().max(1.0);
    let step = (hi - lo) / n;
    let mut acc = 0.0;
    for m in 0..n as usize {
        let tm = lo + (m as f64 + 0.5) * step;
        let (px, py, pz) = (ray.o[0] + tm * ray.d[0], ray.o[1] + tm * ray.d[1], ray.o[2] + tm * ray.d[2]);
        let rr = (px - t.crown_x).hypot(py - t.crown_y);
        if rr < cr.radius_at(pz - t.ground_m) {
            acc += step;
            if acc >= s {
                return Some(tm);
            }
        }
    }
    None
}

fn porous_ellipsoid(c: [f64; 3], r: f64, half_h: f64, ray: &Ray, id: u32, k: f64) -> Option<f64> {
    let sz = r / half_h.max(1e-6);
    let w = [ray.o[0] - c[0], ray.o[1] - c[1], (ray.o[2] - c[2]) * sz];
    let d = [ray.d[0], ray.d[1], ray.d[2] * sz];
    let a = dot(d, d);
    let b = 2.0 * dot(w, d);
    let disc = b * b - 4.0 * a * (dot(w, w) - r * r);
    if disc < 0.0 {
        return None;
    }
    let q = disc.sqrt();
    let (t0, t1) = (((-b - q) / (2.0 * a)).max(0.0), (-b + q) / (2.0 * a));
    let s = free_path(ray, id, k);
    (t1 > t0 && t0 + s < t1).then_some(t0 + s)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn cylinder_entry_range() {
        let ray = Ray { o: [0.0, 0.0, 1.0], d: [1.0, 0.0, 0.0], key: 0 };
        let t = cylinder_hit([10.0, 0.0, 0.0], [0.0, 0.0, 1.0], 0.5, 5.0, &ray).unwrap();
        assert!((t - 9.5).abs() < 1e-9);
        let above = Ray { o: [0.0, 0.0, 6.0], d: [1.0, 0.0, 0.0], key: 0 };
        assert!(cylinder_hit([10.0, 0.0, 0.0], [0.0, 0.0, 1.0], 0.5, 5.0, &above).is_none());
    }

    #[test]
    fn vertical_interval_clips_height() {
        let ray = Ray { o: [0.0, 0.0, 0.0], d: [0.6, 0.0, 0.8], key: 0 };
        let (lo, hi) = vertical_interval(&ray, 10.0, 0.0, 10.0, 4.0, 8.0).unwrap();
        assert!((lo - 5.0).abs() < 1e-9 && (hi - 10.0).abs() < 1e-9);
    }
}
