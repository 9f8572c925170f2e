//! GeoTIFF rasters: reading (whole or by window, for tiled processing) and writing.
//!
//! 1. Open with the `tiff` crate; strips or tiles; uncompressed, LZW, Deflate, PackBits;
//!    8/16-bit integer or 32/64-bit float samples; chunky or planar bands.
//! 2. Read the georeference (`crate::io::geokeys`) and `GDAL_NODATA` (tag 42113).
//! 3. Decode only the chunks a window needs, into one `f32` grid per band, so a big image can
//!    be processed tile by tile in bounded memory.

use std::fs::File;
use std::io::{BufReader, Cursor, Read, Seek};
use std::path::{Path, PathBuf};

use tiff::decoder::{Decoder, DecodingResult};
use tiff::tags::{PlanarConfiguration, Tag};

use crate::error::{Error, Result};
use crate::geo::GeoRef;
use crate::io::geokeys::{self, GeoTags};
use crate::io::tiff_limits::{self, Declared};
use crate::raster::Grid;

/// The numeric type of the samples in the file.
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
pub enum SampleKind {
    /// 8-bit unsigned integer.
    U8,
    /// 16-bit unsigned integer.
    U16,
    /// 16-bit signed integer.
    I16,
    /// 32-bit unsigned integer.
    U32,
    /// 32-bit IEEE float.
    F32,
    /// 64-bit IEEE float.
    F64,
}

impl SampleKind {
    /// The value that means "full intensity" for colour images (255 for 8-bit).
    pub fn full_scale(&self) -> f32 {
        match self {
            SampleKind::U8 => 255.0,
            SampleKind::U16 => 65535.0,
            _ => 1.0,
        }
    }
}

/// A decoded window of a GeoTIFF: one `f32` grid per band plus its georeference.
#[derive(Debug, Clone)]
pub struct Raster {
    /// One grid per band, all of the same size, holding the sample values as `f32`.
    pub bands: Vec<Grid<f32>>,
    /// The numeric type of the samples in the file.
    pub kind: SampleKind,
    /// `GDAL_NODATA` if the file has it.
    pub nodata: Option<f64>,
    /// Georeference of *this window* (its top-left corner is pixel (0, 0)).
    pub georef: GeoRef,
    /// The file it came from.
    pub path: PathBuf,
    /// A canopy height model on this raster's grid, metres (NaN where it holds no data),
    /// read beside an orthophoto for the canopy classifier (see [`Raster::with_height`]).
    pub height: Option<Grid<f32>>,
}

/// True when sample `v` is the no-data value `nd`: equal to 1e-6 relative, any value below
/// -1e30 for a huge negative `nd` (-1.7e308 becomes -inf in f32), and only itself for an
/// infinite `nd`.
fn is_nodata(v: f32, nd: f64) -> bool {
    if nd.is_infinite() {
        return f64::from(v) == nd;
    }
    (f64::from(v) - nd).abs() <= 1e-6 * nd.abs().max(1.0) || (nd < -1e30 && v < -1e30)
}

impl Raster {
    /// A raster built in memory: `bands` of equal size holding `kind` samples, no `GDAL_NODATA`
    /// (NaN cells are no data), `name` standing for the file in messages.
    pub fn from_bands(bands: Vec<Grid<f32>>, kind: SampleKind, georef: GeoRef, name: &str) -> Raster {
        Raster { bands, kind, nodata: None, georef, path: PathBuf::from(name), height: None }
    }

    /// Width in pixels.
    pub fn width(&self) -> usize {
        self.bands.first().map_or(0, |b| b.width)
    }
    /// Height in pixels.
    pub fn height(&self) -> usize {
        self.bands.first().map_or(0, |b| b.height)
    }
    /// True when every pixel holds data: integer samples (never NaN) and no `GDAL_NODATA`.
    pub fn all_valid(&self) -> bool {
        self.nodata.is_none() && matches!(self.kind, SampleKind::U8 | SampleKind::U16)
    }

    /// True when pixel `i` (row-major index) holds data in every band: not NaN, and not all
    /// bands equal to `GDAL_NODATA`.
    pub fn is_valid(&self, i: usize) -> bool {
        let mut all_nodata = self.nodata.is_some();
        for b in &self.bands {
            let v = b.data[i];
            if v.is_nan() {
                return false;
            }
            if let Some(nd) = self.nodata {
                all_nodata &= is_nodata(v, nd);
            }
        }
        !all_nodata
    }
}

/// What a [`GeoTiff`] decodes from: a buffered file, or bytes in memory (a file dropped on
/// the web page).
pub trait TiffInput: Read + Seek + Send {}
impl<T: Read + Seek + Send> TiffInput for T {}

/// The decoder over any [`TiffInput`].
pub type TiffDecoder = Decoder<Box<dyn TiffInput>>;

/// An open GeoTIFF: header, georeference, and the decoder for windowed reads.
pub struct GeoTiff {
    path: PathBuf,
    decoder: TiffDecoder,
    /// Image width, pixels.
    pub width: usize,
    /// Image height, pixels.
    pub height: usize,
    /// Samples (bands) per pixel (`SamplesPerPixel`, 1 if absent).
    pub samples: usize,
    /// The numeric type of the samples.
    pub kind: SampleKind,
    /// `GDAL_NODATA` if the file has it.
    pub nodata: Option<f64>,
    /// Georeference of the whole image.
    pub georef: GeoRef,
    planar: bool,
    chunk_w: usize,
    chunk_h: usize,
    tiled: bool,
    lzw: bool,
    bits: usize,
}

fn tiff_err(path: &Path, e: tiff::TiffError) -> Error {
    match e {
        tiff::TiffError::IoError(io) if io.kind() == std::io::ErrorKind::UnexpectedEof => {
            Error::format(path, "TIFF is truncated (unexpected end of file)")
        }
        other => Error::format(path, format!("TIFF: {other}")),
    }
}

impl GeoTiff {
    /// Opens `path` and reads its header and georeference.
    pub fn open(path: &Path) -> Result<GeoTiff> {
        let file = File::open(path).map_err(|e| Error::io(path, e))?;
        let len = file.metadata().map_err(|e| Error::io(path, e))?.len();
        GeoTiff::from_input(path, Box::new(BufReader::new(file)), len)
    }

    /// Reads a GeoTIFF held in memory (a file dropped on the web page); `name` stands for its
    /// path in errors and in [`Raster::path`].
    pub fn from_bytes(name: &Path, bytes: Vec<u8>) -> Result<GeoTiff> {
        let len = bytes.len() as u64;
        GeoTiff::from_input(name, Box::new(Cursor::new(bytes)), len)
    }

    fn from_input(path: &Path, input: Box<dyn TiffInput>, file_len: u64) -> Result<GeoTiff> {
        let limits = tiff_limits::decoder_limits();
        let mut dec = Decoder::new(input).map_err(|e| tiff_err(path, e))?.with_limits(limits);
        let (w, h) = dec.dimensions().map_err(|e| tiff_err(path, e))?;
        let (kind, samples) = sample_layout(path, &mut dec)?;
        let bits = dec.colortype().map(|c| c.bit_depth() as usize).unwrap_or(8);
        let declared = Declared { size: (w.into(), h.into()), samples: samples as u64, bits: bits as u64 };
        tiff_limits::check_declared(path, &mut dec, &declared, file_len)?;
        let tags = read_geotags(path, &mut dec)?;
        let crs = geokeys::crs(path, &tags)?;
        geokeys::check_vertical_units(path, &tags)?;
        let transform = geokeys::transform(path, &tags)?;
        let georef = GeoRef::new(transform, crs, w as usize, h as usize);
        let nodata = read_nodata(&mut dec);
        let planar = dec.find_tag_unsigned::<u16>(Tag::PlanarConfiguration).ok().flatten()
            == Some(PlanarConfiguration::Planar.to_u16());
        let (cw, ch) = dec.chunk_dimensions();
        let tiled = matches!(dec.get_chunk_type(), tiff::decoder::ChunkType::Tile);
        let compression = dec.find_tag_unsigned::<u16>(Tag::Compression).ok().flatten();
        Ok(GeoTiff {
            path: path.to_path_buf(),
            decoder: dec,
            width: w as usize,
            height: h as usize,
            samples,
            kind,
            nodata,
            georef,
            planar,
            chunk_w: cw as usize,
            chunk_h: ch as usize,
            tiled,
            lzw: compression == Some(crate::io::lzw_tiles::COMPRESSION_LZW),
            bits,
        })
    }

    /// Reads the whole image.
    pub fn read_all(&mut self) -> Result<Raster> {
        self.read_window(0, 0, self.width, self.height)
    }

    /// Reads the window of `w x h` pixels whose top-left pixel is `(x0, y0)`; clipped to the
    /// image. Only the chunks that overlap the window are decoded.
    pub fn read_window(&mut self, x0: usize, y0: usize, w: usize, h: usize) -> Result<Raster> {
        let w = w.min(self.width.saturating_sub(x0));
        let h = h.min(self.height.saturating_sub(y0));
        if w == 0 || h == 0 {
            return Err(Error::format(&self.path, "empty window or empty image"));
        }
        tiff_limits::check_window(&self.path, w, h, self.samples)?;
        let mut bands = vec![Grid::filled(w, h, 0.0f32); self.samples];
        for chunk in self.chunks_overlapping(x0, y0, w, h) {
            self.copy_chunk(chunk, (x0, y0), (w, h), &mut bands, 1)?;
        }
        Ok(self.window_raster(bands, x0, y0))
    }

    /// True when [`GeoTiff::read_window_binned`] can average blocks while decoding: integer
    /// samples and no `GDAL_NODATA` (every pixel holds data).
    pub fn can_bin(&self) -> bool {
        self.nodata.is_none() && matches!(self.kind, SampleKind::U8 | SampleKind::U16)
    }

    /// Reads a window as [`GeoTiff::read_window`] and averages it over `k x k` blocks while
    /// decoding (partial blocks at the window's right and bottom edges average what they
    /// hold), so the full-resolution window is never held. `Err` unless [`GeoTiff::can_bin`].
    pub fn read_window_binned(&mut self, x0: usize, y0: usize, w: usize, h: usize, k: usize) -> Result<Raster> {
        let w = w.min(self.width.saturating_sub(x0));
        let h = h.min(self.height.saturating_sub(y0));
        if w == 0 || h == 0 {
            return Err(Error::format(&self.path, "empty window or empty image"));
        }
        if !self.can_bin() {
            return Err(Error::format(&self.path, "block averaging while reading needs integer samples, no nodata"));
        }
        let k = k.max(1);
        let (ow, oh) = (w.div_ceil(k), h.div_ceil(k));
        tiff_limits::check_window(&self.path, ow, oh, self.samples)?;
        let mut bands = vec![Grid::filled(ow, oh, 0.0f32); self.samples];
        for chunk in self.chunks_overlapping(x0, y0, w, h) {
            self.copy_chunk(chunk, (x0, y0), (w, h), &mut bands, k)?;
        }
        for b in &mut bands {
            for (i, v) in b.data.iter_mut().enumerate() {
                let (bx, by) = (i % ow, i / ow);
                let n = (k.min(w - bx * k) * k.min(h - by * k)) as f32;
                *v /= n;
            }
        }
        let mut r = self.window_raster(bands, x0, y0);
        for i in [1, 2, 4, 5] {
            r.georef.transform.0[i] *= k as f64;
        }
        let map_crs = r.georef.map_crs;
        r.georef = GeoRef::new(r.georef.transform, r.georef.crs, ow, oh);
        r.georef.map_crs = map_crs;
        Ok(r)
    }

    /// The raster of window bands whose top-left pixel is `(x0, y0)` of the image.
    fn window_raster(&self, bands: Vec<Grid<f32>>, x0: usize, y0: usize) -> Raster {
        let (ox, oy) = (x0 as f64, y0 as f64);
        let mut t = self.georef.transform;
        let (e, n) = t.apply(ox, oy);
        t.0[0] = e;
        t.0[3] = n;
        let mut georef = self.georef;
        georef.transform = t;
        Raster { bands, kind: self.kind, nodata: self.nodata, georef, path: self.path.clone(), height: None }
    }

    fn chunks_across(&self) -> usize {
        if self.tiled {
            self.width.div_ceil(self.chunk_w)
        } else {
            1
        }
    }

    fn chunks_per_plane(&self) -> usize {
        self.chunks_across() * self.height.div_ceil(self.chunk_h)
    }

    /// (chunk index within a plane, its top-left pixel) for every chunk meeting the window.
    fn chunks_overlapping(&self, x0: usize, y0: usize, w: usize, h: usize) -> Vec<(usize, usize, usize)> {
        let across = self.chunks_across();
        let (cw, ch) = if self.tiled { (self.chunk_w, self.chunk_h) } else { (self.width, self.chunk_h) };
        let mut out = Vec::new();
        for cy in y0 / ch..=(y0 + h - 1) / ch {
            for cx in x0 / cw..=(x0 + w - 1) / cw {
                out.push((cy * across + cx, cx * cw, cy * ch));
            }
        }
        out
    }

    fn copy_chunk(
        &mut self,
        (idx, cx, cy): (usize, usize, usize),
        win: (usize, usize),
        size: (usize, usize),
        bands: &mut [Grid<f32>],
        k: usize,
    ) -> Result<()> {
        let planes = if self.planar { self.samples } else { 1 };
        for plane in 0..planes {
            let ci = (plane * self.chunks_per_plane() + idx) as u32;
            let (dw, dh) = self.decoder.chunk_data_dimensions(ci);
            let stride = if self.planar { 1 } else { self.samples };
            let first_band = if self.planar { plane } else { 0 };
            let geom = ChunkGeom { cx, cy, dw: dw as usize, dh: dh as usize, stride };
            let put = Put { g: &geom, win, size, first_band, k };
            match self.decoder.read_chunk(ci) {
                Ok(DecodingResult::U8(v)) => put.run(&v, f32::from, bands),
                Ok(DecodingResult::U16(v)) => put.run(&v, f32::from, bands),
                Ok(DecodingResult::F32(v)) => put.run(&v, |x| x, bands),
                Ok(data) => put.run(&to_f32(data), |x| x, bands),
                Err(e) if self.tiled && self.lzw => {
                    let v = self.lenient_lzw(ci, dw as usize, dh as usize).map_err(|_| tiff_err(&self.path, e))?;
                    put.run(&v, |x| x, bands)
                }
                Err(e) => return Err(tiff_err(&self.path, e)),
            }
        }
        Ok(())
    }
}

impl GeoTiff {
    /// Decodes an LZW tile the `tiff` crate refused (see [`crate::io::lzw_tiles`]).
    fn lenient_lzw(&mut self, ci: u32, dw: usize, dh: usize) -> Result<Vec<f32>> {
        let layout = crate::io::lzw_tiles::TileLayout {
            tile_w: self.chunk_w,
            tile_h: self.chunk_h,
            data_w: dw,
            data_h: dh,
            samples: if self.planar { 1 } else { self.samples },
            bits: self.bits,
        };
        crate::io::lzw_tiles::decode_tile(&self.path, &mut self.decoder, ci, &layout)
    }
}

/// Where a decoded chunk sits and how its samples are interleaved.
struct ChunkGeom {
    cx: usize,
    cy: usize,
    dw: usize,
    dh: usize,
    stride: usize,
}

/// Where one decoded chunk goes: the window's band grids, each input pixel as is (`k` = 1)
/// or summed into its `k x k` block.
struct Put<'a> {
    g: &'a ChunkGeom,
    win: (usize, usize),
    /// Window size in input pixels.
    size: (usize, usize),
    first_band: usize,
    k: usize,
}

impl Put<'_> {
    /// Copies (or sums) the chunk's samples that fall inside the window, row by row (a short
    /// chunk fills what it holds).
    fn run<T: Copy>(&self, vals: &[T], conv: impl Fn(T) -> f32, bands: &mut [Grid<f32>]) {
        let (g, (x0, y0), k) = (self.g, self.win, self.k);
        let (w, h) = self.size;
        let (xa, xb) = (g.cx.max(x0), (g.cx + g.dw).min(x0 + w));
        let (ya, yb) = (g.cy.max(y0), (g.cy + g.dh).min(y0 + h));
        if xa >= xb {
            return;
        }
        let nb = g.stride.min(bands.len().saturating_sub(self.first_band));
        for y in ya..yb {
            let start = ((y - g.cy) * g.dw + (xa - g.cx)) * g.stride;
            let src = vals.get(start..).unwrap_or(&[]);
            for b in 0..nb {
                let band = &mut bands[self.first_band + b];
                if k == 1 {
                    let row = (y - y0) * band.width;
                    let samples = src.iter().skip(b).step_by(g.stride).map(|&v| conv(v));
                    for (d, v) in band.data[row + xa - x0..row + xb - x0].iter_mut().zip(samples) {
                        *d = v;
                    }
                } else {
                    let cols = Cols { src, stride: g.stride, band: b, x0: xa - x0, x1: xb - x0 };
                    bin_row(&cols, &conv, (y - y0) / k, k, band);
                }
            }
        }
    }
}

/// The samples of one band along one decoded row, window columns `x0..x1`.
struct Cols<'a, T> {
    src: &'a [T],
    stride: usize,
    band: usize,
    x0: usize,
    x1: usize,
}

/// Adds the samples of `c` into block row `by` of `band` (`k` columns per block).
fn bin_row<T: Copy>(c: &Cols<T>, conv: &impl Fn(T) -> f32, by: usize, k: usize, band: &mut Grid<f32>) {
    let ow = band.width;
    if by >= band.height {
        return;
    }
    let row = &mut band.data[by * ow..(by + 1) * ow];
    let mut x = c.x0;
    while x < c.x1 {
        let bx = x / k;
        let end = ((bx + 1) * k).min(c.x1);
        let mut acc = 0.0f32;
        for xx in x..end {
            if let Some(&v) = c.src.get((xx - c.x0) * c.stride + c.band) {
                acc += conv(v);
            }
        }
        if let Some(d) = row.get_mut(bx) {
            *d += acc;
        }
        x = end;
    }
}

fn to_f32(d: DecodingResult) -> Vec<f32> {
    match d {
        DecodingResult::U8(v) => v.into_iter().map(f32::from).collect(),
        DecodingResult::U16(v) => v.into_iter().map(f32::from).collect(),
        DecodingResult::I16(v) => v.into_iter().map(f32::from).collect(),
        DecodingResult::U32(v) => v.into_iter().map(|x| x as f32).collect(),
        DecodingResult::I32(v) => v.into_iter().map(|x| x as f32).collect(),
        DecodingResult::F32(v) => v,
        DecodingResult::F64(v) => {
            v.into_iter().map(|x| if x < f32::MIN as f64 { f32::MIN } else { x as f32 }).collect()
        }
        DecodingResult::I8(v) => v.into_iter().map(f32::from).collect(),
        DecodingResult::U64(v) => v.into_iter().map(|x| x as f32).collect(),
        DecodingResult::I64(v) => v.into_iter().map(|x| x as f32).collect(),
        DecodingResult::F16(v) => v.into_iter().map(f32::from).collect(),
    }
}

fn sample_layout(path: &Path, dec: &mut TiffDecoder) -> Result<(SampleKind, usize)> {
    let ct = dec.colortype().map_err(|e| tiff_err(path, e))?;
    let samples = dec.find_tag_unsigned::<u16>(Tag::SamplesPerPixel).ok().flatten().unwrap_or(1) as usize;
    let format = dec
        .find_tag_unsigned_vec::<u16>(Tag::SampleFormat)
        .ok()
        .flatten()
        .and_then(|v| v.first().copied())
        .unwrap_or(1);
    let kind = match (ct.bit_depth(), format) {
        (8, 1) => SampleKind::U8,
        (16, 1) => SampleKind::U16,
        (16, 2) => SampleKind::I16,
        (32, 1) => SampleKind::U32,
        (32, 3) => SampleKind::F32,
        (64, 3) => SampleKind::F64,
        (bits, fmt) => {
            return Err(Error::tiff(
                path,
                "BitsPerSample/SampleFormat (258/339)",
                format!("{bits}-bit samples of format {fmt} are not supported"),
            ))
        }
    };
    Ok((kind, samples))
}

fn read_geotags(path: &Path, dec: &mut TiffDecoder) -> Result<GeoTags> {
    let f64s = |dec: &mut TiffDecoder, tag: Tag| -> Result<Option<Vec<f64>>> {
        match dec.find_tag(tag).map_err(|e| tiff_err(path, e))? {
            Some(v) => Ok(Some(v.into_f64_vec().map_err(|e| tiff_err(path, e))?)),
            None => Ok(None),
        }
    };
    let geokeys = match dec.find_tag(Tag::GeoKeyDirectoryTag).map_err(|e| tiff_err(path, e))? {
        Some(v) => Some(v.into_u16_vec().map_err(|e| tiff_err(path, e))?),
        None => None,
    };
    Ok(GeoTags {
        geokeys,
        pixel_scale: f64s(dec, Tag::ModelPixelScaleTag)?,
        tiepoints: f64s(dec, Tag::ModelTiepointTag)?,
        transformation: f64s(dec, Tag::ModelTransformationTag)?,
    })
}

fn read_nodata(dec: &mut TiffDecoder) -> Option<f64> {
    let v = dec.find_tag(Tag::GdalNodata).ok().flatten()?;
    let s = v.into_string().ok()?;
    s.trim().trim_end_matches('\0').parse::<f64>().ok()
}

/// Reads a whole GeoTIFF.
pub fn read_raster(path: &Path) -> Result<Raster> {
    GeoTiff::open(path)?.read_all()
}

/// Reads a whole GeoTIFF and, when `height` is given, the canopy height model on its grid
/// beside it (see [`Raster::with_height`]).
pub fn read_raster_with_height(path: &Path, height: Option<&Path>) -> Result<Raster> {
    let r = read_raster(path)?;
    match height {
        Some(h) => r.with_height(&read_raster(h)?),
        None => Ok(r),
    }
}

/// `Err` naming both files unless the height model `chm` (`samples` bands, `size` pixels,
/// georeference `g`) is one band on the image's grid: same size, CRS and pixel corners (to a
/// thousandth of a pixel).
pub fn check_height_grid(
    image: (&Path, &GeoRef, (usize, usize)),
    chm: (&Path, &GeoRef, (usize, usize), usize),
) -> Result<()> {
    let (ip, ig, isize) = image;
    let (cp, cg, csize, samples) = chm;
    let tol = 1e-3 * ig.transform.0[1].abs().max(ig.transform.0[5].abs());
    let same_corners = ig.transform.0.iter().zip(&cg.transform.0).all(|(a, b)| (a - b).abs() <= tol);
    let problem = if samples != 1 {
        format!("{samples} bands, a canopy height model has one")
    } else if csize != isize {
        format!("{} x {} px, the image {} x {}", csize.0, csize.1, isize.0, isize.1)
    } else if cg.crs != ig.crs {
        format!("CRS {:?}, the image {:?}", cg.crs, ig.crs)
    } else if !same_corners {
        format!("transform {:?}, the image {:?}", cg.transform.0, ig.transform.0)
    } else {
        return Ok(());
    };
    let msg = format!("as the height model of {}: {problem}; it must lie on the image's grid", ip.display());
    Err(Error::format(cp, msg))
}

impl Raster {
    /// This raster with the one band of `chm` as its [`Raster::height`] (NaN where `chm` holds
    /// no data); `Err` naming both files unless `chm` lies on this raster's grid.
    pub fn with_height(mut self, chm: &Raster) -> Result<Raster> {
        check_height_grid(
            (&self.path, &self.georef, (self.width(), self.height())),
            (&chm.path, &chm.georef, (chm.width(), chm.height()), chm.bands.len()),
        )?;
        self.height = Some(chm.band_or_nan(0));
        Ok(self)
    }

    /// Band `b`, NaN where the pixel holds no data.
    pub fn band_or_nan(&self, b: usize) -> Grid<f32> {
        let g = &self.bands[b];
        Grid::from_vec(
            g.width,
            g.height,
            (0..g.len()).map(|i| if self.is_valid(i) { g.data[i] } else { f32::NAN }).collect(),
        )
    }
}

/// Reads a whole GeoTIFF from its bytes; `name` names it in errors.
pub fn read_raster_bytes(name: &Path, bytes: Vec<u8>) -> Result<Raster> {
    GeoTiff::from_bytes(name, bytes)?.read_all()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_height_model_off_the_image_grid_is_refused_naming_both_files() {
        use crate::geo::{Crs, GeoTransform};
        let g = |w: usize, e0: f64| {
            GeoRef::new(GeoTransform::north_up(e0, 100.0, 0.5, 0.5), Crs::from_epsg(32611).unwrap(), w, 4)
        };
        let ortho = Raster::from_bands(vec![Grid::filled(4, 4, 9.0); 3], SampleKind::U8, g(4, 0.0), "ortho.tif");
        let chm = |w: usize, e0: f64, b: usize| {
            Raster::from_bands(vec![Grid::filled(w, 4, 12.0); b], SampleKind::F32, g(w, e0), "chm.tif")
        };
        for (bad, what) in [(chm(5, 0.0, 1), "5 x 4 px"), (chm(4, 0.25, 1), "transform"), (chm(4, 0.0, 2), "2 bands")] {
            let e = ortho.clone().with_height(&bad).unwrap_err().to_string();
            assert!(e.contains("chm.tif") && e.contains("ortho.tif") && e.contains(what), "{e}");
        }
        let mut good = chm(4, 0.0, 1);
        good.bands[0].data[5] = f32::NAN;
        let h = ortho.with_height(&good).unwrap().height.unwrap();
        assert!(h.data[5].is_nan() && h.data[0] == 12.0);
    }

    #[test]
    fn infinite_and_huge_nodata_values() {
        assert!(is_nodata(f32::NEG_INFINITY, f64::NEG_INFINITY));
        assert!(!is_nodata(13.5, f64::NEG_INFINITY), "-inf no-data must not swallow every pixel");
        assert!(is_nodata(-1.7e308_f64 as f32, -1.7e308));
        assert!(is_nodata(-9999.0, -9999.0) && !is_nodata(0.0, -9999.0));
    }
}
