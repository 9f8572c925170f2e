//! The overhead images: an RGB orthophoto and a canopy height model on one UTM grid.
//!
//! 1. Rasterise the true top surface (crowns, shrubs, terrain) and its sun shadows
//!    (`super::surface`).
//! 2. Colour each cell: crowns in species greens with a foliage texture (value noise at
//!    0.5 m and 0.2 m) and per-tree tone, shaded by the sun (Lambert plus ambient); shrubs
//!    olive; the ground a mix of brown soil, grey litter and yellowish dry grass, or a green
//!    lawn greener than the crowns (`Ground::GreenGrass`). Shadows keep only the ambient
//!    light.
//! 3. Resample into the image grid through the georeferencing error: image pixel `q` shows
//!    the true point `p` with `p + d(p) = q` (bilinear).
//! 4. Sensor: Gaussian blur (PSF), Gaussian noise per channel, rounding to 8 bits.
//! 5. The canopy height model is the height above the terrain, resampled the same way
//!    (the same overhead survey, the same georeferencing error).
//!
//! Colours are chosen so that the green index `g - r/2 - b/2` is above 13 on lit and
//! shaded crowns and below it on the dry ground (soil ~0, litter ~1, grass ~8); the lawn's is
//! ~60, above the crowns' (~30-50).

use rayon::prelude::*;
use serde::{Deserialize, Serialize};

use super::noise::{fractal, gauss, hash64, value_noise};
use super::surface::{Surface, OWNER_GROUND, OWNER_SHRUB};
use super::warp::InverseWarpGrid;
use super::world::World;
use crate::error::{Error, Result};
use crate::geo::{Crs, GeoRef, GeoTransform};
use crate::raster::Grid;

/// Base colours (linear 0..255) of the scene's materials.
const CONIFER_RGB: [f64; 3] = [52.0, 98.0, 44.0];
const DECIDUOUS_RGB: [f64; 3] = [84.0, 138.0, 60.0];
const SHRUB_RGB: [f64; 3] = [96.0, 122.0, 62.0];
const SOIL_RGB: [f64; 3] = [128.0, 104.0, 80.0];
const LITTER_RGB: [f64; 3] = [114.0, 108.0, 100.0];
const GRASS_RGB: [f64; 3] = [178.0, 160.0, 126.0];
/// A watered lawn or a spring meadow (`Ground::GreenGrass`): greener than the crowns.
const LAWN_RGB: [f64; 3] = [122.0, 176.0, 66.0];
/// Share of light that is ambient (sky) rather than direct sun.
const AMBIENT: f64 = 0.45;
/// Shadowed cells keep this share of the ambient light.
const SHADOW_AMBIENT: f64 = 0.85;
/// Per-tree tone variation, 1 sigma.
const TREE_TONE_SIGMA: f64 = 0.1;
/// Foliage texture wavelengths, metres.
const FOLIAGE_SCALE_M: (f64, f64) = (0.5, 0.2);
/// Ground pattern wavelengths, metres.
const GROUND_SCALE_M: (f64, f64) = (12.0, 2.5);
/// Largest image side, pixels (memory guard).
const MAX_SIDE_PX: usize = 40_000;

/// Orthophoto and CHM rendering parameters.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct RenderParams {
    /// Ground sample distance, metres (default 0.33).
    pub gsd_m: f64,
    /// Sun elevation above the horizon, degrees (default 50).
    pub sun_elevation_deg: f64,
    /// Sun compass azimuth, degrees clockwise from north (default 135, south-east).
    pub sun_azimuth_deg: f64,
    /// Cast sun shadows (default true).
    pub shadows: bool,
    /// Sensor noise 1 sigma, digital numbers (default 3).
    pub noise_dn: f64,
    /// Sensor blur (Gaussian PSF) 1 sigma, pixels (default 0.7; 0 = none).
    pub blur_px: f64,
    /// Foliage texture strength (default 0.25).
    pub texture: f64,
    /// Seed of texture and noise (default 5; combined with the world seed).
    pub seed: u64,
    /// What covers the ground between the trees (default dry ground).
    pub ground: Ground,
}

/// The ground cover of the orthophoto.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "snake_case")]
pub enum Ground {
    /// Brown soil, grey litter and yellowish dry grass: greenness below the crowns'.
    #[default]
    Dry,
    /// Green grass, greener and brighter than the crowns (oak savanna in spring, parkland):
    /// the thesis's green index takes the ground for canopy.
    GreenGrass,
}

impl Default for RenderParams {
    fn default() -> Self {
        RenderParams {
            gsd_m: 0.33,
            sun_elevation_deg: 50.0,
            sun_azimuth_deg: 135.0,
            shadows: true,
            noise_dn: 3.0,
            blur_px: 0.7,
            texture: 0.25,
            seed: 5,
            ground: Ground::Dry,
        }
    }
}

/// The rendered overhead images and their (nominal, error-free-looking) georeference.
pub struct Overhead {
    /// RGB orthophoto, 8 bits per channel.
    pub ortho: Grid<[u8; 3]>,
    /// Canopy height model, metres above the terrain.
    pub chm: Grid<f32>,
    /// Nominal georeference shared by both images (the georeferencing error is not in it).
    pub georef: GeoRef,
}

/// The image grid of `world` at `gsd_m`: width/height and georeference.
pub fn image_grid(world: &World, gsd_m: f64) -> Result<(usize, GeoRef)> {
    if !(gsd_m.is_finite() && gsd_m >= 0.01) {
        return Err(Error::param(None, format!("render.gsd_m = {gsd_m}: must be >= 0.01 m")));
    }
    let n = (world.size_m() / gsd_m).ceil() as usize;
    if n > MAX_SIDE_PX {
        return Err(Error::param(None, format!("render: image of {n} x {n} px is too large (max {MAX_SIDE_PX})")));
    }
    let (e0, n0) = world.origin();
    let t = GeoTransform::north_up(e0, n0 + n as f64 * gsd_m, gsd_m, gsd_m);
    Ok((n, GeoRef::new(t, Crs::from_epsg(world.params.epsg)?, n, n)))
}

/// Renders the orthophoto and the canopy height model.
pub fn render(world: &World, p: &RenderParams) -> Result<Overhead> {
    let (n, georef) = image_grid(world, p.gsd_m)?;
    let margin = max_displacement(world) + 2.0 * p.gsd_m;
    let mut surf = Surface::build(world, p.gsd_m, margin);
    if p.shadows {
        surf.cast_shadows(p.sun_elevation_deg, p.sun_azimuth_deg);
    }
    let seed = hash64(world.params.seed, p.seed, 0x0C0, 0);
    let colour = colour_surface(world, &surf, p, seed);
    let warp = InverseWarpGrid::new(&world.georef_error, -1.0, world.size_m() + 1.0 + p.gsd_m);
    let (rgb, chm) = resample(&warp, &surf, &colour, n, p.gsd_m);
    let rgb = blur(rgb, n, p.blur_px);
    let ortho = quantise(&rgb, n, p.noise_dn, seed);
    Ok(Overhead { ortho, chm: Grid::from_vec(n, n, chm), georef })
}

/// An upper bound of the georeferencing displacement, metres.
fn max_displacement(world: &World) -> f64 {
    let e = &world.georef_error;
    e.offset_m[0].hypot(e.offset_m[1]) + e.waves.iter().map(|w| w.ax.hypot(w.ay)).sum::<f64>()
}

fn sun_vector(p: &RenderParams) -> [f64; 3] {
    let (el, az) = (p.sun_elevation_deg.to_radians(), p.sun_azimuth_deg.to_radians());
    [az.sin() * el.cos(), az.cos() * el.cos(), el.sin()]
}

fn colour_surface(world: &World, s: &Surface, p: &RenderParams, seed: u64) -> Vec<[f32; 3]> {
    let sun = sun_vector(p);
    // Normalise so that flat, sunlit ground has light 1.
    let flat = AMBIENT + (1.0 - AMBIENT) * sun[2];
    (0..s.height)
        .into_par_iter()
        .flat_map_iter(|r| (0..s.width).map(move |c| (c, r)))
        .map(|(c, r)| {
            let i = r * s.width + c;
            let (x, y) = s.centre(c, r);
            let [gx, gy] = s.slope[i];
            let (gx, gy) = (gx as f64, gy as f64);
            let norm = (gx * gx + gy * gy + 1.0).sqrt();
            let cos = ((-gx * sun[0] - gy * sun[1] + sun[2]) / norm).max(0.0);
            let direct = if s.shadow[i] { 0.0 } else { (1.0 - AMBIENT) * cos };
            let ambient = if s.shadow[i] { AMBIENT * SHADOW_AMBIENT } else { AMBIENT };
            let light = (ambient + direct) / flat;
            let base = material(world, s.owner[i], x, y, p, seed);
            [(base[0] * light) as f32, (base[1] * light) as f32, (base[2] * light) as f32]
        })
        .collect()
}

/// Unlit colour of the material `owner` at `(x, y)`.
fn material(world: &World, owner: u32, x: f64, y: f64, p: &RenderParams, seed: u64) -> [f64; 3] {
    let texture = p.texture;
    if owner == OWNER_GROUND {
        return match p.ground {
            Ground::Dry => ground_colour(x, y, seed),
            Ground::GreenGrass => lawn_colour(x, y, seed),
        };
    }
    if owner >= OWNER_SHRUB {
        let t = 1.0 + texture * fractal(seed ^ 0x5, x, y, FOLIAGE_SCALE_M.0);
        return SHRUB_RGB.map(|v| v * t);
    }
    let id = owner - 1;
    let tree = &world.trees[id as usize];
    let base = if tree.species == 0 { CONIFER_RGB } else { DECIDUOUS_RGB };
    let tone = 1.0 + TREE_TONE_SIGMA * gauss(hash64(seed, id as u64, 1, 0)).clamp(-2.5, 2.5);
    let t = 1.0
        + texture * value_noise(seed ^ id as u64, x / FOLIAGE_SCALE_M.0, y / FOLIAGE_SCALE_M.0)
        + 0.5 * texture * value_noise(seed ^ 0x77, x / FOLIAGE_SCALE_M.1, y / FOLIAGE_SCALE_M.1);
    base.map(|v| v * tone * t)
}

fn ground_colour(x: f64, y: f64, seed: u64) -> [f64; 3] {
    let grass = (0.5 + fractal(seed ^ 0x6A55, x, y, GROUND_SCALE_M.0)).clamp(0.0, 1.0);
    let litter = (0.5 + fractal(seed ^ 0x1177, x, y, GROUND_SCALE_M.1)).clamp(0.0, 1.0);
    let fine = 1.0 + 0.08 * value_noise(seed ^ 0xF1, x / 0.3, y / 0.3);
    let mut out = [0.0; 3];
    for k in 0..3 {
        let soil = SOIL_RGB[k] * (1.0 - litter) + LITTER_RGB[k] * litter;
        out[k] = (soil * (1.0 - grass) + GRASS_RGB[k] * grass) * fine;
    }
    out
}

fn lawn_colour(x: f64, y: f64, seed: u64) -> [f64; 3] {
    let patch = 1.0 + 0.12 * fractal(seed ^ 0x6A55, x, y, GROUND_SCALE_M.1);
    let fine = 1.0 + 0.08 * value_noise(seed ^ 0xF1, x / 0.3, y / 0.3);
    LAWN_RGB.map(|v| v * patch * fine)
}

/// Image-grid colour and CHM through the georeferencing error (bilinear in true space).
fn resample(warp: &InverseWarpGrid, s: &Surface, colour: &[[f32; 3]], n: usize, gsd: f64) -> (Vec<[f32; 3]>, Vec<f32>) {
    let px: Vec<([f32; 3], f32)> = (0..n)
        .into_par_iter()
        .flat_map_iter(|r| (0..n).map(move |c| (c, r)))
        .map(|(c, r)| {
            let qx = (c as f64 + 0.5) * gsd;
            let qy = n as f64 * gsd - (r as f64 + 0.5) * gsd;
            let (x, y) = warp.true_point(qx, qy);
            bilinear(s, colour, x, y)
        })
        .collect();
    px.into_iter().unzip()
}

fn bilinear(s: &Surface, colour: &[[f32; 3]], x: f64, y: f64) -> ([f32; 3], f32) {
    let fc = ((x - s.left) / s.cell_m - 0.5).clamp(0.0, (s.width - 1) as f64);
    let fr = ((s.top - y) / s.cell_m - 0.5).clamp(0.0, (s.height - 1) as f64);
    let (c0, r0) = (fc.floor() as usize, fr.floor() as usize);
    let (c1, r1) = ((c0 + 1).min(s.width - 1), (r0 + 1).min(s.height - 1));
    let (tx, ty) = ((fc - c0 as f64) as f32, (fr - r0 as f64) as f32);
    let w = [(1.0 - tx) * (1.0 - ty), tx * (1.0 - ty), (1.0 - tx) * ty, tx * ty];
    let idx = [r0 * s.width + c0, r0 * s.width + c1, r1 * s.width + c0, r1 * s.width + c1];
    let mut rgb = [0.0f32; 3];
    let mut h = 0.0f32;
    for k in 0..4 {
        for (ch, v) in rgb.iter_mut().enumerate() {
            *v += w[k] * colour[idx[k]][ch];
        }
        h += w[k] * s.rel[idx[k]];
    }
    (rgb, h)
}

/// Separable Gaussian blur with clamped borders.
fn blur(img: Vec<[f32; 3]>, n: usize, sigma: f64) -> Vec<[f32; 3]> {
    if sigma <= 0.0 {
        return img;
    }
    let rad = (3.0 * sigma).ceil() as i64;
    let k: Vec<f32> = (-rad..=rad).map(|d| (-(d * d) as f64 / (2.0 * sigma * sigma)).exp() as f32).collect();
    let sum: f32 = k.iter().sum();
    let k: Vec<f32> = k.iter().map(|v| v / sum).collect();
    let pass = |src: &[[f32; 3]], horizontal: bool| -> Vec<[f32; 3]> {
        (0..n * n)
            .into_par_iter()
            .map(|i| {
                let (c, r) = ((i % n) as i64, (i / n) as i64);
                let mut acc = [0.0f32; 3];
                for (t, w) in k.iter().enumerate() {
                    let d = t as i64 - rad;
                    let (cc, rr) = if horizontal {
                        ((c + d).clamp(0, n as i64 - 1), r)
                    } else {
                        (c, (r + d).clamp(0, n as i64 - 1))
                    };
                    let v = src[rr as usize * n + cc as usize];
                    for ch in 0..3 {
                        acc[ch] += w * v[ch];
                    }
                }
                acc
            })
            .collect()
    };
    let h = pass(&img, true);
    pass(&h, false)
}

fn quantise(rgb: &[[f32; 3]], n: usize, noise_dn: f64, seed: u64) -> Grid<[u8; 3]> {
    let data = rgb
        .par_iter()
        .enumerate()
        .map(|(i, v)| {
            let mut out = [0u8; 3];
            for ch in 0..3 {
                let e = noise_dn * gauss(hash64(seed, i as u64, ch as u64, 0x9));
                out[ch] = (v[ch] as f64 + e).round().clamp(0.0, 255.0) as u8;
            }
            out
        })
        .collect();
    Grid::from_vec(n, n, data)
}

/// The green index `g - r/2 - b/2` of a pixel (the crown pipeline's first stage).
pub fn green_index(p: [u8; 3]) -> f64 {
    p[1] as f64 - 0.5 * p[0] as f64 - 0.5 * p[2] as f64
}
