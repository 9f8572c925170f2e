//! Regions of many image tiles on one grid (a national orthophoto or CHM cut into files).
//!
//! 1. [`Region::open`] reads every tile's header and checks that they share a CRS, a pixel size,
//!    a band layout and a pixel grid (corners whole pixels apart).
//! 2. [`Region::run_tile`] processes one tile: it reads the tile and a buffer around it from
//!    the neighbouring files (the largest crown diameter plus a margin, as tiled runs of one
//!    image overlap), runs the overhead pipeline on that window, and keeps the crowns whose
//!    centroid lies in the tile itself. Every crown belongs to exactly one tile, so the parts of
//!    all tiles join with no crown lost or doubled at a seam.
//! 3. Cells no tile covers (holes in the region) are no data.

use std::path::PathBuf;

use crate::error::{Error, Result};
use crate::geo::{GeoRef, GeoTransform};
use crate::io::geotiff::{GeoTiff, Raster, SampleKind};
use crate::io::manifest::ManifestTile;
use crate::map::Constellation;
use crate::overhead::scene::{self, CrownSums, GreySums, SceneStats};
use crate::overhead::{resolve_source_of, run_in_scene, tiles, to_constellation, CrownParams, Source};
use crate::raster::Grid;

/// Largest misalignment of two tiles' grids that still counts as one grid, in pixels.
const GRID_TOLERANCE_PX: f64 = 1e-3;

/// One tile of a region: its id and file, and where it lies on the region's pixel grid.
#[derive(Debug, Clone)]
pub struct RegionTile {
    /// The manifest's id.
    pub id: String,
    /// The image file.
    pub path: PathBuf,
    /// Column and row of its top-left pixel on the region grid.
    pub offset: (usize, usize),
    /// Width and height, pixels.
    pub size: (usize, usize),
}

/// The tiles of a region on their common grid.
#[derive(Debug, Clone)]
pub struct Region {
    /// The tiles, in manifest order.
    pub tiles: Vec<RegionTile>,
    /// The georeference of the region's whole grid.
    pub georef: GeoRef,
    /// Width and height of the region grid, pixels.
    pub size: (usize, usize),
    samples: usize,
    kind: SampleKind,
    nodata: Option<f64>,
}

impl Region {
    /// Reads the headers of `tiles`; an error names the first tile that does not fit the grid
    /// of the first one.
    pub fn open(tiles: &[ManifestTile]) -> Result<Region> {
        let first = tiles.first().ok_or_else(|| Error::Invalid("a region needs at least one tile".into()))?;
        let heads: Vec<GeoTiff> = tiles.iter().map(|t| GeoTiff::open(&t.path)).collect::<Result<_>>()?;
        let g0 = heads[0].georef;
        let c = g0.transform.0;
        if c[2] != 0.0 || c[4] != 0.0 || c[1] <= 0.0 || c[5] >= 0.0 {
            return Err(Error::format(&first.path, "region tiles must be north-up images"));
        }
        let mut corners = Vec::with_capacity(tiles.len());
        for (t, h) in tiles.iter().zip(&heads) {
            check_same_grid(t, h, &heads[0])?;
            let (col, row) =
                g0.transform.invert(h.georef.transform.0[0], h.georef.transform.0[3]).unwrap_or((0.0, 0.0));
            corners.push((col.round() as i64, row.round() as i64));
        }
        let (min_c, min_r) = corners.iter().fold((i64::MAX, i64::MAX), |a, c| (a.0.min(c.0), a.1.min(c.1)));
        let placed: Vec<RegionTile> = tiles
            .iter()
            .zip(&heads)
            .zip(&corners)
            .map(|((t, h), c)| RegionTile {
                id: t.id.clone(),
                path: t.path.clone(),
                offset: ((c.0 - min_c) as usize, (c.1 - min_r) as usize),
                size: (h.width, h.height),
            })
            .collect();
        let w = placed.iter().map(|t| t.offset.0 + t.size.0).max().unwrap_or(0);
        let h = placed.iter().map(|t| t.offset.1 + t.size.1).max().unwrap_or(0);
        let (x0, y0) = g0.transform.apply(min_c as f64, min_r as f64);
        let t = GeoTransform([x0, c[1], 0.0, y0, 0.0, c[5]]);
        let mut georef = GeoRef::new(t, g0.crs, w, h);
        georef.map_crs = g0.map_crs;
        let (samples, kind, nodata) = (heads[0].samples, heads[0].kind, heads[0].nodata);
        Ok(Region { tiles: placed, georef, size: (w, h), samples, kind, nodata })
    }

    /// The index of the tile with id `id`.
    pub fn find(&self, id: &str) -> Option<usize> {
        self.tiles.iter().position(|t| t.id == id)
    }

    /// The crowns of tile `i` (see the module docs) with the region's statistics `scene`, as
    /// a map in the region's CRS.
    pub fn run_tile(&self, i: usize, p: &CrownParams, scene: &SceneStats) -> Result<Constellation> {
        let (window, core) = self.window(i, p, true)?;
        let stages = run_in_scene(&window, &self.params_for(p), scene)?;
        let (cx0, cy0, cx1, cy1) = (core.0 as f64, core.1 as f64, (core.0 + core.2) as f64, (core.1 + core.3) as f64);
        let core: Vec<_> = stages
            .crowns
            .into_iter()
            .filter(|c| {
                let (x, y) = c.centroid_px;
                x >= cx0 && x < cx1 && y >= cy0 && y < cy1
            })
            .collect();
        Ok(to_constellation(&core, &window.georef))
    }

    /// Pass 1 of the region's statistics on tile `i` (see `scene`).
    pub fn grey_sums(&self, i: usize, p: &CrownParams) -> Result<GreySums> {
        let (window, core) = self.window(i, p, false)?;
        scene::grey_sums(&window, &self.params_for(p), scene::work_core(core, (0, 0), self.block(p)))
    }

    /// Pass 2 of the region's statistics on tile `i`, with pass 1's statistics `first`.
    pub fn crown_sums(&self, i: usize, p: &CrownParams, first: &SceneStats) -> Result<CrownSums> {
        let (window, core) = self.window(i, p, true)?;
        scene::crown_sums(&window, &self.params_for(p), first, scene::work_core(core, (0, 0), self.block(p)))
    }

    /// Pass 1's statistics of the region from the sums of all its tiles.
    pub fn first_stats(&self, grey: &[GreySums]) -> SceneStats {
        SceneStats::from_grey(&grey.iter().fold(GreySums::default(), |a, b| a + *b), self.kind)
    }

    /// Whether the region is processed as RGB, and so needs the statistics passes (a CHM
    /// uses none).
    pub fn needs_stats(&self, p: &CrownParams) -> bool {
        self.params_for(p).source != Source::Chm
    }

    /// `p` with its source resolved for the region's bands.
    fn params_for(&self, p: &CrownParams) -> CrownParams {
        CrownParams { source: resolve_source_of(self.samples, self.kind, p.source), ..p.clone() }
    }

    /// The working block size of `p` on the region's pixels.
    fn block(&self, p: &CrownParams) -> usize {
        match self.params_for(p).source {
            Source::Chm => 1,
            _ => super::resample::factor(self.georef.pixel_m, &p.resample),
        }
    }

    /// Tile `i`'s window (with the overlap of `p` when `buffered`), in whole working blocks of
    /// the region grid, and the tile's rectangle in the window's pixels.
    fn window(&self, i: usize, p: &CrownParams, buffered: bool) -> Result<(Raster, (usize, usize, usize, usize))> {
        p.validate()?;
        let tile = self.tiles.get(i).ok_or_else(|| Error::Invalid(format!("no tile {i} in the region")))?;
        let k = self.block(p);
        let ov = if buffered { tiles::overlap_px(p, self.georef.pixel_m).div_ceil(k) * k } else { 0 };
        let (tx, ty) = tile.offset;
        let (x0, y0) = (tx.saturating_sub(ov) / k * k, ty.saturating_sub(ov) / k * k);
        let x1 = ((tx + tile.size.0 + ov).div_ceil(k) * k).min(self.size.0);
        let y1 = ((ty + tile.size.1 + ov).div_ceil(k) * k).min(self.size.1);
        let window = self.read_window((x0, y0), (x1 - x0, y1 - y0))?;
        Ok((window, (tx - x0, ty - y0, tile.size.0, tile.size.1)))
    }

    /// The region's pixels in the window at `(x0, y0)` of size `(w, h)`, read from every tile
    /// it touches; cells of no tile are NaN.
    fn read_window(&self, (x0, y0): (usize, usize), (w, h): (usize, usize)) -> Result<Raster> {
        let mut bands = vec![Grid::filled(w, h, f32::NAN); self.samples];
        let mut covered = 0usize;
        for t in &self.tiles {
            let (ax, ay) = (x0.max(t.offset.0), y0.max(t.offset.1));
            let (bx, by) = ((x0 + w).min(t.offset.0 + t.size.0), (y0 + h).min(t.offset.1 + t.size.1));
            if ax >= bx || ay >= by {
                continue;
            }
            let mut tif = GeoTiff::open(&t.path)?;
            let part = tif.read_window(ax - t.offset.0, ay - t.offset.1, bx - ax, by - ay)?;
            for (band, src) in bands.iter_mut().zip(&part.bands) {
                for r in 0..(by - ay) {
                    let row = &src.data[r * src.width..(r + 1) * src.width];
                    let at = (ay - y0 + r) * w + (ax - x0);
                    band.data[at..at + row.len()].copy_from_slice(row);
                }
            }
            covered += (bx - ax) * (by - ay);
        }
        let (ex, ey) = self.georef.transform.apply(x0 as f64, y0 as f64);
        let c = self.georef.transform.0;
        let mut georef = GeoRef::new(GeoTransform([ex, c[1], 0.0, ey, 0.0, c[5]]), self.georef.crs, w, h);
        georef.map_crs = self.georef.map_crs;
        let name = self.tiles.first().map(|t| t.path.display().to_string()).unwrap_or_default();
        let mut r = Raster::from_bands(bands, self.kind, georef, &name);
        // A hole makes integer images hold NaN cells: they then need the no-data checks.
        r.nodata = if covered < w * h { Some(self.nodata.unwrap_or(f64::NAN)) } else { self.nodata };
        Ok(r)
    }
}

/// An error naming `t` unless its image `h` shares the CRS, pixel size, band layout and pixel
/// grid of the first tile's `first`.
fn check_same_grid(t: &ManifestTile, h: &GeoTiff, first: &GeoTiff) -> Result<()> {
    let (a, b) = (&h.georef, &first.georef);
    let bad = |what: String| Err(Error::format(&t.path, format!("tile {:?} {what}", t.id)));
    if a.crs != b.crs {
        return bad(format!("is in EPSG:{}, the region in EPSG:{}", a.crs.epsg(), b.crs.epsg()));
    }
    let (pa, pb) = (a.transform.pixel_size(), b.transform.pixel_size());
    if (pa.0 - pb.0).abs() > 1e-9 * pb.0 || (pa.1 - pb.1).abs() > 1e-9 * pb.1 || a.transform.0[2] != 0.0 {
        return bad(format!("has pixels of {pa:?}, the region {pb:?} (north-up)"));
    }
    if (h.samples, h.kind) != (first.samples, first.kind) {
        return bad(format!(
            "has {} bands of {:?}, the region {} of {:?}",
            h.samples, h.kind, first.samples, first.kind
        ));
    }
    let (col, row) = b.transform.invert(a.transform.0[0], a.transform.0[3]).unwrap_or((f64::NAN, f64::NAN));
    if (col - col.round()).abs() > GRID_TOLERANCE_PX || (row - row.round()).abs() > GRID_TOLERANCE_PX {
        return bad(format!(
            "is off the region's pixel grid by ({:.3}, {:.3}) px",
            col - col.round(),
            row - row.round()
        ));
    }
    Ok(())
}
