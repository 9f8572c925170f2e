//! Big images in overlapping tiles, so memory stays bounded.
//!
//! 1. Cut the image into `tile_px` cores; read each core plus an overlap of at least the
//!    largest crown diameter on every side (only the TIFF chunks it needs are decoded).
//! 2. Run the pipeline on the window, with the statistics of the whole image (`scene`; two
//!    passes over the cores before the crowns, for an RGB image of more than one tile).
//! 3. Keep the crowns whose centroid lies in the core: a crown cut by one tile's window is
//!    whole in the neighbour whose core holds its centroid, so seams give no duplicates.
//!
//! Tiles run in parallel on the current rayon pool; the crowns are joined in tile order, so
//! the output is the same for any number of threads.

use std::io::Write;
use std::path::Path;
use std::sync::atomic::{AtomicUsize, Ordering};

use rayon::prelude::*;
use web_time::Instant;

use crate::error::{Error, Result};
use crate::geo::GeoRef;
use crate::io::geotiff::{check_height_grid, GeoTiff, Raster, SampleKind};
use crate::map::Constellation;
use crate::overhead::resample::block_mean;
use crate::overhead::scene::{self, CrownSums, GreySums, Rect, SceneStats};
use crate::overhead::{resolve_source_of, run_in_scene, to_constellation, Crown, CrownParams, Source, StageTimes};

/// Default tile core size in pixels.
pub const DEFAULT_TILE_PX: usize = 2048;
/// Extra overlap beyond the largest crown diameter, pixels.
const OVERLAP_MARGIN_PX: usize = 8;

/// The merged result of a tiled run.
#[derive(Debug, Clone)]
pub struct CrownMap {
    /// Every region of every tile core (verdicts included), centroids in image pixels.
    pub crowns: Vec<Crown>,
    /// The valid crowns as the constellation map.
    pub constellation: Constellation,
    /// Image width, input pixels.
    pub width: usize,
    /// Image height, input pixels.
    pub height: usize,
    /// Ground size of one input pixel, metres.
    pub pixel_m: f64,
    /// Number of tiles processed.
    pub tiles: usize,
    /// Wall-clock time of the whole run, milliseconds.
    pub ms: f64,
    /// Milliseconds per stage summed over the tiles (the time of every thread), with the
    /// window reads as `read`.
    pub times: StageTimes,
}

/// Runs the overhead pipeline over `path` in tile cores of about `tile_px` input pixels
/// (balanced, see `spans`, in whole working-resolution blocks; 0 = one tile). Smaller
/// working tiles stay in cache: bigger ones were slower in the watershed. Tiles run in parallel on the current rayon pool
/// (each worker reads its windows through its own TIFF handle); the output does not depend on
/// the number of threads, and peak memory grows with it (one window per thread).
pub fn run_tiled(path: &Path, p: &CrownParams, tile_px: usize, progress: bool) -> Result<CrownMap> {
    run_tiled_in(path, p, tile_px, progress, None)
}

/// A box in map coordinates: `[min_easting, min_northing, max_easting, max_northing]`.
pub type MapBox = [f64; 4];

/// [`run_tiled`] over the part of the image inside `bbox` (map coordinates; `None` = all of
/// it): only the tiles of the whole image's grid that cover the box are read, each with its
/// overlap, and only the crowns whose centroid lies in the box are kept, so they are the
/// crowns a whole-image run with the same `tile_px` finds there.
pub fn run_tiled_in(
    path: &Path,
    p: &CrownParams,
    tile_px: usize,
    progress: bool,
    bbox: Option<MapBox>,
) -> Result<CrownMap> {
    run_tiled_with(path, None, p, tile_px, progress, bbox)
}

/// [`run_tiled_in`] with the canopy height model `height` (a GeoTIFF on the image's grid)
/// read beside each window as its [`Raster::height`], for a canopy classifier trained with
/// one.
pub fn run_tiled_with(
    path: &Path,
    height: Option<&Path>,
    p: &CrownParams,
    tile_px: usize,
    progress: bool,
    bbox: Option<MapBox>,
) -> Result<CrownMap> {
    let t0 = Instant::now();
    p.validate()?;
    let tif = GeoTiff::open(path)?;
    let (w, h, px) = (tif.width, tif.height, tif.georef.pixel_m);
    if let Some(hp) = height {
        let chm = GeoTiff::open(hp)?;
        let chm_grid = (hp, &chm.georef, (chm.width, chm.height), chm.samples);
        check_height_grid((path, &tif.georef, (w, h)), chm_grid)?;
    }
    // Cores and overlaps in whole working-resolution blocks, so that every tile averages the
    // same blocks as a whole-image run.
    let k = super::resample::factor(px, &p.resample);
    let window = match bbox {
        Some(b) => window_px(&tif.georef, (w, h), b).map_err(|m| Error::format(path, m))?,
        None => (0, 0, w, h),
    };
    let tile = if tile_px == 0 { w.max(h) } else { tile_px };
    let ov = overlap_px(p, px).div_ceil(k) * k;
    let cores: Vec<_> = cores(w, h, tile, k).into_iter().filter(|c| overlaps(*c, window)).collect();
    let mut params = p.clone();
    params.source = resolve_source_of(tif.samples, tif.kind, p.source);
    // RGB windows are averaged to the working resolution while they are decoded.
    let bin = if params.source != Source::Chm && tif.samples >= 3 && tif.can_bin() { k } else { 1 };
    let mut job = TileJob {
        path,
        height,
        params: &params,
        ov,
        k,
        bin,
        scene: SceneStats::default(),
        done: AtomicUsize::new(0),
        total: cores.len(),
        progress,
    };
    if params.source != Source::Chm && (cores.len() > 1 || window != (0, 0, w, h)) {
        job.scene = job.scene_of(&self::cores(w, h, tile, k), tif.kind)?;
    }
    let per_core: Vec<Result<(Vec<Crown>, StageTimes)>> =
        cores.par_iter().map_init(Handles::default, |handles, core| job.run_core(handles, *core)).collect();
    if progress && cores.len() > 1 {
        eprintln!();
    }
    let (mut crowns, mut times) = (Vec::new(), StageTimes::default());
    for c in per_core {
        let (c, t) = c?;
        crowns.extend(c);
        times.merge(&t);
    }
    if let Some([e0, n0, e1, n1]) = bbox {
        crowns.retain(|c| c.easting >= e0 && c.easting < e1 && c.northing >= n0 && c.northing < n1);
    }
    for (i, c) in crowns.iter_mut().enumerate() {
        c.label = i as u32 + 1;
    }
    let constellation = to_constellation(&crowns, &tif.georef);
    let ms = t0.elapsed().as_secs_f64() * 1e3;
    Ok(CrownMap { crowns, constellation, width: w, height: h, pixel_m: px, tiles: cores.len(), ms, times })
}

/// One worker's open files: the image and the height model beside it.
#[derive(Default)]
struct Handles {
    image: Option<GeoTiff>,
    height: Option<GeoTiff>,
}

/// What every tile of one run shares.
struct TileJob<'a> {
    path: &'a Path,
    /// The canopy height model on the image's grid, read beside each window.
    height: Option<&'a Path>,
    params: &'a CrownParams,
    /// Overlap and decode binning, input pixels, and the working block size.
    ov: usize,
    bin: usize,
    k: usize,
    /// The whole image's statistics.
    scene: SceneStats,
    /// Tiles finished so far, for the progress line.
    done: AtomicUsize,
    total: usize,
    progress: bool,
}

impl TileJob<'_> {
    /// The crowns whose centroid lies in the core `(x0, y0, cw, ch)`, centroids in image
    /// pixels, and the time of each stage.
    fn run_core(
        &self,
        handle: &mut Handles,
        (x0, y0, cw, ch): (usize, usize, usize, usize),
    ) -> Result<(Vec<Crown>, StageTimes)> {
        let mut times = StageTimes::default();
        let (win, (wx, wy)) = times.time("read", || self.read(handle, (x0, y0, cw, ch), self.ov))?;
        let bin = self.bin;
        let stages = run_in_scene(&win, self.params, &self.scene)?;
        times.merge(&stages.times);
        let b = bin as f64;
        let crowns = stages
            .crowns
            .into_iter()
            .filter_map(|mut c| {
                c.centroid_px = (c.centroid_px.0 * b + wx as f64, c.centroid_px.1 * b + wy as f64);
                let (cx, cy) = c.centroid_px;
                let inside = cx >= x0 as f64 && cx < (x0 + cw) as f64 && cy >= y0 as f64 && cy < (y0 + ch) as f64;
                inside.then_some(c)
            })
            .collect();
        let n = self.done.fetch_add(1, Ordering::Relaxed) + 1;
        if self.progress && self.total > 1 {
            eprint!("\rcrowns: tile {n}/{}", self.total);
            let _ = std::io::stderr().flush();
        }
        Ok((crowns, times))
    }

    /// The window of `core` with `ov` pixels around it (clipped at the image's top and left),
    /// and its top-left pixel.
    fn read(&self, handles: &mut Handles, (x0, y0, cw, ch): Rect, ov: usize) -> Result<(Raster, (usize, usize))> {
        let tif = match &mut handles.image {
            Some(t) => t,
            none => none.insert(GeoTiff::open(self.path)?),
        };
        let (wx, wy) = (x0.saturating_sub(ov), y0.saturating_sub(ov));
        let (ww, wh) = (cw + (x0 - wx) + ov, ch + (y0 - wy) + ov);
        let mut win = if self.bin > 1 {
            tif.read_window_binned(wx, wy, ww, wh, self.bin)?
        } else {
            tif.read_window(wx, wy, ww, wh)?
        };
        if let Some(hp) = self.height {
            let chm = match &mut handles.height {
                Some(t) => t,
                none => none.insert(GeoTiff::open(hp)?),
            };
            let h = chm.read_window(wx, wy, ww, wh)?.band_or_nan(0);
            win.height = Some(if self.bin > 1 { block_mean(&h, self.bin) } else { h });
        }
        Ok((win, (wx, wy)))
    }

    /// The statistics of the image whose cores are `cores` (see `scene`): pass 1 on the cores
    /// alone, pass 2 on the cores with their overlap.
    fn scene_of(&self, cores: &[Rect], kind: SampleKind) -> Result<SceneStats> {
        let p = self.params;
        let grey = cores
            .par_iter()
            .map_init(Handles::default, |h, &c| {
                let (win, at) = self.read(h, c, 0)?;
                scene::grey_sums(&win, p, scene::work_core(c, at, self.k))
            })
            .collect::<Result<Vec<_>>>()?
            .into_iter()
            .fold(GreySums::default(), |a, b| a + b); // in tile order: the same sums on any pool
        let first = SceneStats::from_grey(&grey, kind);
        let crowns = cores
            .par_iter()
            .map_init(Handles::default, |h, &c| {
                let (win, at) = self.read(h, c, self.ov)?;
                scene::crown_sums(&win, p, &first, scene::work_core(c, at, self.k))
            })
            .collect::<Result<Vec<_>>>()?
            .into_iter()
            .fold(CrownSums::default(), |a, b| a + b);
        Ok(first.with_crowns(&crowns))
    }
}

/// True when two pixel rectangles share a pixel.
fn overlaps(a: Rect, b: Rect) -> bool {
    a.0 < b.0 + b.2 && b.0 < a.0 + a.2 && a.1 < b.1 + b.3 && b.1 < a.1 + a.3
}

/// The pixel window `(x0, y0, w, h)` holding the map box `b`; an error message when the box
/// is not a box or misses the image.
fn window_px(g: &GeoRef, (w, h): (usize, usize), b: MapBox) -> std::result::Result<Rect, String> {
    if !(b.iter().all(|v| v.is_finite()) && b[0] < b[2] && b[1] < b[3]) {
        return Err(format!("--bbox {b:?} is not min_e,min_n,max_e,max_n with min < max"));
    }
    let corners = [(b[0], b[1]), (b[0], b[3]), (b[2], b[1]), (b[2], b[3])].map(|(e, n)| g.from_map(e, n));
    let Some(c) = corners.into_iter().collect::<Option<Vec<_>>>() else {
        return Err("the image's transform cannot be inverted".into());
    };
    let lo = |f: fn(&(f64, f64)) -> f64| c.iter().map(f).fold(f64::INFINITY, f64::min).floor().max(0.0) as usize;
    let hi = |f: fn(&(f64, f64)) -> f64, max: usize| {
        (c.iter().map(f).fold(f64::NEG_INFINITY, f64::max).ceil().max(0.0) as usize).min(max)
    };
    let (x0, y0) = (lo(|p| p.0), lo(|p| p.1));
    let (x1, y1) = (hi(|p| p.0, w), hi(|p| p.1, h));
    if x1 <= x0 || y1 <= y0 {
        let (a, z) = (g.to_map(0.0, 0.0), g.to_map(w as f64, h as f64));
        return Err(format!("--bbox {b:?} does not overlap the image (corners {a:?} and {z:?})"));
    }
    Ok((x0, y0, x1 - x0, y1 - y0))
}

/// Overlap in pixels: the largest crown diameter plus a margin (CHM windows included).
pub(crate) fn overlap_px(p: &CrownParams, pixel_m: f64) -> usize {
    let mut reach = p.classify.max_diameter_m;
    if p.source != Source::Rgb {
        reach = reach.max(2.0 * (p.chm.window_base_m + p.chm.window_slope * 100.0));
    }
    (reach / pixel_m).ceil() as usize + OVERLAP_MARGIN_PX
}

/// Tile cores `(x0, y0, w, h)` covering a `w x h` image, row by row, each side cut into
/// [`spans`] of about `tile` pixels that are multiples of `k`.
fn cores(w: usize, h: usize, tile: usize, k: usize) -> Vec<(usize, usize, usize, usize)> {
    let (xs, ys) = (spans(w, tile, k), spans(h, tile, k));
    ys.iter().flat_map(|&(y0, ch)| xs.iter().map(move |&(x0, cw)| (x0, y0, cw, ch))).collect()
}

/// `(start, length)` of the fewest equal spans (the nearest whole number of `tile`, rounded
/// up to multiples of `k`, the last one shorter) covering `len`: no sliver of a last span that
/// would cost a whole overlap, so a 5000 px side is two spans of 2500, not 2048 + 2048 + 904.
/// Spans stay within 0.8-1.25 times `tile` (up to the rounding to `k`).
fn spans(len: usize, tile: usize, k: usize) -> Vec<(usize, usize)> {
    let n = ((len as f64 / tile.max(1) as f64).round() as usize).max(1);
    let step = len.div_ceil(n).div_ceil(k.max(1)) * k.max(1);
    (0..len).step_by(step.max(1)).map(|s| (s, step.min(len - s))).collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn cores_cover_the_image_once() {
        let c = cores(10, 7, 4, 1);
        assert_eq!(c.len(), 6);
        assert_eq!(c.iter().map(|t| t.2 * t.3).sum::<usize>(), 70);
        assert_eq!(c[5], (8, 4, 2, 3));
    }

    #[test]
    fn spans_are_balanced_and_whole_blocks() {
        assert_eq!(spans(5000, 2048, 1), vec![(0, 2500), (2500, 2500)]);
        assert_eq!(spans(20000, 2048, 1).len(), 10);
        assert_eq!(spans(100, 2048, 1), vec![(0, 100)]);
        for (len, tile, k) in [(5000, 2048, 3), (7, 2, 2), (4097, 2048, 4), (1, 5, 1)] {
            let s = spans(len, tile, k);
            assert_eq!(s.iter().map(|t| t.1).sum::<usize>(), len, "{len} {tile} {k}");
            assert!(s.windows(2).all(|p| p[0].0 + p[0].1 == p[1].0 && p[0].1 % k == 0), "{s:?}");
        }
    }
}
