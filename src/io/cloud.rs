//! Point clouds: the [`Cloud`] type and LAS/LAZ, text (`x y z`) and PLY reading and writing.
//!
//! 1. [`read_cloud`] sniffs the content: `LASF` magic -> LAS/LAZ through the `las` crate (1.2-1.4,
//!    point formats 0-10, scale/offset honoured, compression detected from the header); `ply`
//!    magic -> PLY (ascii or binary little/big endian, vertex `x y z`); otherwise a text file
//!    with the extension `.xyz`, `.txt`, `.csv` or `.pts` (first three numeric columns).
//! 2. LAS points are decoded in chunks of [`READ_CHUNK_POINTS`] straight into the columns, so the
//!    decoded byte slab of the whole file is never held in memory.
//! 3. Coordinates are stored as `f32` relative to an `f64` origin (the floor of the header's
//!    minimum, or of the first point): at 1 km from the origin an `f32` still resolves 0.06 mm.
//! 4. Points with a NaN/inf coordinate are dropped and counted in [`Cloud::dropped_non_finite`].
//! 5. The CRS is read from a GeoKey directory VLR or an EPSG `AUTHORITY` in a WKT VLR; a code
//!    outside the EPSG table is kept as `None` (the points still load); a CRS in feet is an
//!    error (the points would be read as metres).
//! 6. [`write_cloud`] writes `.las`/`.laz` (by extension; classification, return numbers and GPS
//!    time kept, CRS as a GeoKey VLR) and `.xyz`/`.txt` text.
//!
//! Memory budget: 12 bytes of xyz + 3 bytes of attributes = **15 bytes per point**, plus 8 bytes
//! when GPS time is loaded ([`ReadOptions::gps_time`]). A 20 M-point cloud takes 300 MB (460 MB
//! with GPS time), plus one decode chunk (1 M records, at most 67 MB).

use std::fs::File;
use std::io::{BufRead, BufReader, BufWriter, Cursor, Read, Seek, SeekFrom, Write};
use std::path::Path;

use crate::error::{Error, Result};
use crate::geo::Crs;

/// Points decoded per LAS read call (bounds the transient memory of a read).
pub const READ_CHUNK_POINTS: u64 = 1 << 20;
/// The most bytes of raw point records decoded at once (fewer points per chunk when the
/// records are long).
const READ_BUFFER_BYTES: u64 = 64 << 20;
/// LAS scale written for coordinates (0.1 mm).
const WRITE_SCALE_FINE: f64 = 1e-4;
/// Coarser LAS scale used when the cloud spans more than [`FINE_SCALE_SPAN_M`].
const WRITE_SCALE_COARSE: f64 = 1e-3;
/// Largest offset from the origin representable at the fine scale (i32 range, with margin).
const FINE_SCALE_SPAN_M: f64 = 2.0e5;
/// GeoKey ids (GeoTIFF 1.1).
const KEY_MODEL_TYPE: u16 = 1024;
const KEY_RASTER_TYPE: u16 = 1025;
const KEY_GEODETIC_CRS: u16 = 2048;
const KEY_PROJECTED_CRS: u16 = 3072;
/// VLR user id and record id of the GeoKey directory.
const PROJECTION_USER_ID: &str = "LASF_Projection";
const GEOKEY_RECORD_ID: u16 = 34735;
/// Largest return number a LAS 1.2 header can count (returns 6-15 need LAS 1.4).
const LEGACY_MAX_RETURN: u8 = 5;
/// Largest class a legacy point format can hold.
const LEGACY_MAX_CLASS: u8 = 31;

/// A point cloud: `f32` coordinates relative to an `f64` origin plus per-point attributes.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct Cloud {
    /// World (file) coordinates of the local origin, metres.
    pub origin: [f64; 3],
    /// Point coordinates relative to `origin`, metres.
    pub xyz: Vec<[f32; 3]>,
    /// ASPRS class per point (2 = ground); 0 when the source has none.
    pub classification: Vec<u8>,
    /// Return number per point (1-based; 1 when the source has none).
    pub return_number: Vec<u8>,
    /// Number of returns of the pulse per point (1 when the source has none).
    pub number_of_returns: Vec<u8>,
    /// GPS time per point, when the source has it and it was asked for.
    pub gps_time: Option<Vec<f64>>,
    /// The horizontal CRS, when the file declares one canopus handles.
    pub crs: Option<Crs>,
    /// Points dropped while reading because a coordinate was NaN or infinite.
    pub dropped_non_finite: usize,
    /// `[xmin, ymin, xmax, ymax]` of `xyz` when the reader computed it while decoding (as a
    /// LAS header holds bounds), else `None`. Only a hint: the ground grid checks it during its
    /// pass over the points, and a stale value costs one more pass, never a wrong grid.
    pub xy_bounds: Option<[f32; 4]>,
}

/// What [`read_cloud_with`] loads besides coordinates.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ReadOptions {
    /// Load GPS time when the file has it (8 bytes per point). Default true.
    pub gps_time: bool,
}

impl Default for ReadOptions {
    fn default() -> Self {
        ReadOptions { gps_time: true }
    }
}

impl Cloud {
    /// An empty cloud at `origin`.
    pub fn empty(origin: [f64; 3]) -> Cloud {
        Cloud { origin, ..Cloud::default() }
    }

    /// A cloud from world points (class 0, single returns); non-finite points are dropped and
    /// counted. The origin is the floor of the first finite point.
    pub fn from_world(points: &[[f64; 3]]) -> Cloud {
        let mut c = Cloud::empty(first_origin(points));
        for p in points {
            c.push_world(*p, 0, 1, 1);
        }
        c
    }

    /// A cloud from world points with a class per point (`classes.len() == points.len()`).
    pub fn from_world_classified(points: &[[f64; 3]], classes: &[u8]) -> Result<Cloud> {
        if classes.len() != points.len() {
            return Err(Error::Invalid(format!("{} points but {} classes", points.len(), classes.len())));
        }
        let mut c = Cloud::empty(first_origin(points));
        for (p, &k) in points.iter().zip(classes) {
            c.push_world(*p, k, 1, 1);
        }
        Ok(c)
    }

    /// Appends one world point; returns false (and counts it) if a coordinate is not finite.
    pub fn push_world(&mut self, p: [f64; 3], class: u8, ret: u8, nret: u8) -> bool {
        if !p.iter().all(|v| v.is_finite()) {
            self.dropped_non_finite += 1;
            return false;
        }
        let o = self.origin;
        self.xyz.push([(p[0] - o[0]) as f32, (p[1] - o[1]) as f32, (p[2] - o[2]) as f32]);
        self.xy_bounds = None;
        self.classification.push(class);
        self.return_number.push(ret);
        self.number_of_returns.push(nret);
        true
    }

    /// Number of points.
    pub fn len(&self) -> usize {
        self.xyz.len()
    }

    /// True when the cloud holds no point.
    pub fn is_empty(&self) -> bool {
        self.xyz.is_empty()
    }

    /// World coordinates of point `i`.
    pub fn world(&self, i: usize) -> [f64; 3] {
        let p = self.xyz[i];
        [self.origin[0] + p[0] as f64, self.origin[1] + p[1] as f64, self.origin[2] + p[2] as f64]
    }

    /// Bytes held by the point columns (the memory budget of the cloud).
    pub fn heap_bytes(&self) -> usize {
        let gps = self.gps_time.as_ref().map_or(0, |g| g.capacity() * 8);
        self.xyz.capacity() * 12
            + self.classification.capacity()
            + self.return_number.capacity()
            + self.number_of_returns.capacity()
            + gps
    }

    /// Checks that every attribute column has one entry per point.
    pub fn validate(&self) -> Result<()> {
        let n = self.len();
        let ok = self.classification.len() == n
            && self.return_number.len() == n
            && self.number_of_returns.len() == n
            && self.gps_time.as_ref().is_none_or(|g| g.len() == n);
        if ok {
            Ok(())
        } else {
            Err(Error::Invalid(format!("cloud columns differ in length ({n} points)")))
        }
    }

    /// A new cloud holding the points whose `keep` flag is true.
    pub fn select(&self, keep: &[bool]) -> Cloud {
        let pick = |v: &Vec<u8>| -> Vec<u8> { v.iter().zip(keep).filter(|(_, &k)| k).map(|(a, _)| *a).collect() };
        Cloud {
            origin: self.origin,
            xyz: self.xyz.iter().zip(keep).filter(|(_, &k)| k).map(|(a, _)| *a).collect(),
            classification: pick(&self.classification),
            return_number: pick(&self.return_number),
            number_of_returns: pick(&self.number_of_returns),
            gps_time: self.gps_time.as_ref().map(|g| g.iter().zip(keep).filter(|(_, &k)| k).map(|(a, _)| *a).collect()),
            crs: self.crs,
            dropped_non_finite: self.dropped_non_finite,
            xy_bounds: None,
        }
    }
}

/// The floor of the first finite point (the origin of clouds built from world points).
fn first_origin(points: &[[f64; 3]]) -> [f64; 3] {
    points
        .iter()
        .find(|p| p.iter().all(|v| v.is_finite()))
        .map(|p| [p[0].floor(), p[1].floor(), p[2].floor()])
        .unwrap_or([0.0; 3])
}

/// Reads a point cloud with the default [`ReadOptions`] (GPS time loaded).
pub fn read_cloud(path: &Path) -> Result<Cloud> {
    read_cloud_with(path, &ReadOptions::default())
}

/// Reads a point cloud; the format is chosen by content (LAS/LAZ, PLY) or by extension (text).
pub fn read_cloud_with(path: &Path, opts: &ReadOptions) -> Result<Cloud> {
    let f = File::open(path).map_err(|e| Error::io(path, e))?;
    read_cloud_from(path, BufReader::new(f), opts)
}

/// Reads a point cloud held in memory (a file dropped on the web page), chosen as
/// [`read_cloud_with`] does; `name` stands for its path in errors and for the extension.
pub fn read_cloud_bytes(name: &Path, bytes: Vec<u8>, opts: &ReadOptions) -> Result<Cloud> {
    read_cloud_from(name, Cursor::new(bytes), opts)
}

/// What a cloud is read from: a buffered file or bytes in memory.
trait CloudInput: BufRead + Seek + Send + Sync + 'static {}
impl<T: BufRead + Seek + Send + Sync + 'static> CloudInput for T {}

fn read_cloud_from(path: &Path, mut r: impl CloudInput, opts: &ReadOptions) -> Result<Cloud> {
    let mut magic = [0u8; 4];
    let n = read_up_to(&mut r, &mut magic).map_err(|e| Error::io(path, e))?;
    r.rewind().map_err(|e| Error::io(path, e))?;
    if n == 0 {
        return Err(Error::format(path, "empty file (0 bytes): not a point cloud"));
    }
    if &magic[..n] == b"LASF" {
        return read_las(path, r, opts);
    }
    if n >= 3 && &magic[..3] == b"ply" {
        return read_ply(path, r);
    }
    match extension(path).as_str() {
        "xyz" | "txt" | "csv" | "pts" => read_text(path, r),
        other => Err(Error::format(
            path,
            format!(
                "not a LAS/LAZ file (no 'LASF' signature) nor PLY, and '.{other}' is not a \
                 text cloud extension (.xyz, .txt, .csv, .pts)"
            ),
        )),
    }
}

fn read_up_to(f: &mut impl Read, buf: &mut [u8]) -> std::io::Result<usize> {
    let mut n = 0;
    while n < buf.len() {
        let k = f.read(&mut buf[n..])?;
        if k == 0 {
            break;
        }
        n += k;
    }
    Ok(n)
}

fn extension(path: &Path) -> String {
    path.extension().and_then(|e| e.to_str()).unwrap_or("").to_ascii_lowercase()
}

fn las_err(path: &Path, what: &str, e: las::Error) -> Error {
    Error::format(path, format!("{what}: {e}"))
}

/// LAS/LAZ through the `las` crate, decoded chunk by chunk into the columns.
fn read_las(path: &Path, input: impl CloudInput, opts: &ReadOptions) -> Result<Cloud> {
    // The laz decoder may panic on corrupt input; turn that into an error naming the file.
    let result = std::panic::catch_unwind(std::panic::AssertUnwindSafe(|| read_las_inner(path, input, opts)));
    result.unwrap_or_else(|_| Err(Error::format(path, "the LAS/LAZ decoder failed (corrupt or truncated point data)")))
}

fn read_las_inner(path: &Path, mut file: impl CloudInput, opts: &ReadOptions) -> Result<Cloud> {
    let file_len =
        file.seek(SeekFrom::End(0)).and_then(|n| file.rewind().map(|_| n)).map_err(|e| Error::io(path, e))?;
    check_first_evlr(path, &mut file, file_len)?;
    check_laz_chunk_table(path, &mut file, file_len)?;
    let mut reader = las::Reader::new(file)
        .map_err(|e| las_err(path, "cannot read the LAS/LAZ header (truncated or corrupt file?)", e))?;
    let header = reader.header().clone();
    let total = header.number_of_points();
    check_point_count(path, &header, file_len)?;
    let mut cloud = Cloud::empty(las_origin(&header));
    cloud.crs = las_crs(path, &header)?;
    // A LAZ file's size does not bound its point count: reserve a first part and grow.
    let first = if header.point_format().is_compressed { total.min(READ_CHUNK_POINTS * 16) } else { total };
    reserve(&mut cloud, first as usize, opts.gps_time && header.point_format().has_gps_time);
    let mut chunk = las::PointDataBuilder::new().for_header(&header).build();
    let mut read = 0u64;
    // The decoder holds a chunk's raw records: at most READ_BUFFER_BYTES of them, whatever
    // record length the header declares.
    let per_read = READ_CHUNK_POINTS.min((READ_BUFFER_BYTES / u64::from(header.point_format().len().max(1))).max(1));
    while read < total {
        let want = (total - read).min(per_read);
        let got = reader
            .fill_points(want, &mut chunk)
            .map_err(|e| las_err(path, &format!("point data unreadable after {read} of {total} points"), e))?;
        if got == 0 {
            return Err(Error::format(
                path,
                format!("truncated: the header declares {total} points but only {read} could be read"),
            ));
        }
        append_chunk(&mut cloud, &chunk);
        read += got;
    }
    Ok(cloud)
}

/// The most memory the columns of one cloud may take, bytes (16 GiB): a header declaring
/// more points is refused before any is read.
pub const MAX_CLOUD_BYTES: u64 = 16 << 30;
/// Memory per point of a [`Cloud`] with GPS time: position (12), class, return number and
/// count (3), time (8).
const BYTES_PER_POINT: u64 = 23;

/// Refuses a header whose point count exceeds [`MAX_CLOUD_BYTES`] or, uncompressed, what the
/// file's `file_len` bytes can hold.
fn check_point_count(path: &Path, header: &las::Header, file_len: u64) -> Result<()> {
    let total = header.number_of_points();
    let bytes = total.saturating_mul(BYTES_PER_POINT);
    if bytes > MAX_CLOUD_BYTES {
        let gib = bytes as f64 / (1u64 << 30) as f64;
        return Err(Error::format(
            path,
            format!(
                "the header declares {total} points ({gib:.1} GiB in memory), more than the {} GiB one cloud may take",
                MAX_CLOUD_BYTES >> 30
            ),
        ));
    }
    let room = file_len / u64::from(header.point_format().len().max(1));
    if !header.point_format().is_compressed && total > room {
        return Err(Error::format(
            path,
            format!(
                "truncated: the header declares {total} points but the file's {file_len} bytes hold at most {room}"
            ),
        ));
    }
    Ok(())
}

/// Refuses a LAS 1.4 header whose first extended VLR declares more bytes than the file holds:
/// the `las` reader allocates the declared length (a u64) before reading it. Leaves `r` at the
/// start of the file.
fn check_first_evlr(path: &Path, r: &mut impl CloudInput, file_len: u64) -> Result<()> {
    let io = |e| Error::io(path, e);
    let mut head = [0u8; 247];
    let got = read_up_to(r, &mut head).map_err(io)?;
    let u64_at = |i: usize| u64::from_le_bytes(head[i..i + 8].try_into().unwrap_or([0; 8]));
    let (start, count) = (u64_at(235), u32::from_le_bytes([head[243], head[244], head[245], head[246]]));
    if got == head.len() && &head[..4] == b"LASF" && head[25] >= 4 && start > 0 && count > 0 {
        if let Some(declared) = i64_at(r, SeekFrom::Start(start.saturating_add(20))).map_err(io)? {
            let declared = declared as u64;
            if start.saturating_add(60).saturating_add(declared) > file_len {
                return Err(Error::format(
                    path,
                    format!("corrupt LAS header: an extended VLR of {declared} bytes declared at byte {start} of a file of {file_len}"),
                ));
            }
        }
    }
    r.rewind().map_err(io)
}

/// Refuses a LAZ chunk table that declares more chunks than the point data has bytes (each
/// chunk holds at least one): the `laz` decoder reserves the declared count before reading.
/// Leaves `r` at the start of the file.
fn check_laz_chunk_table(path: &Path, r: &mut impl CloudInput, file_len: u64) -> Result<()> {
    let io = |e| Error::io(path, e);
    let mut head = [0u8; 107];
    if read_up_to(r, &mut head).map_err(io)? < head.len() || head[104] & 0x80 == 0 {
        return r.rewind().map_err(io);
    }
    let data_start = u64::from(u32::from_le_bytes([head[96], head[97], head[98], head[99]]));
    check_first_layers(path, r, &head, data_start, file_len)?;
    let at_start = i64_at(r, SeekFrom::Start(data_start)).map_err(io)?;
    let table = match at_start.filter(|&o| o > data_start as i64) {
        Some(o) => Some(o),
        None if file_len >= 8 => i64_at(r, SeekFrom::End(-8)).map_err(io)?.filter(|&o| o > data_start as i64),
        None => None,
    };
    if let Some(table) = table.map(|t| t as u64) {
        let mut counts = [0u8; 8];
        r.seek(SeekFrom::Start(table.min(file_len))).map_err(io)?;
        let got = read_up_to(r, &mut counts).map_err(io)?;
        let chunks = u64::from(u32::from_le_bytes([counts[4], counts[5], counts[6], counts[7]]));
        if got < 8 || chunks > table - data_start {
            let bytes = table.saturating_sub(data_start);
            return Err(Error::format(
                path,
                format!("corrupt LAZ chunk table: {chunks} chunks declared in {bytes} bytes of point data"),
            ));
        }
    }
    r.rewind().map_err(io)
}

/// Point formats 6 to 10 compress each field of a chunk in its own layer, and the `laz`
/// decoder reserves each layer's declared size: the first chunk's nine base layers must fit
/// in the file. (A chunk starts after the chunk-table offset with one raw point, its point
/// count and the layer sizes.)
fn check_first_layers(
    path: &Path,
    r: &mut impl CloudInput,
    head: &[u8; 107],
    data_start: u64,
    file_len: u64,
) -> Result<()> {
    const BASE_LAYERS: usize = 9;
    if head[104] & 0x3f < 6 {
        return Ok(());
    }
    let record = u64::from(u16::from_le_bytes([head[105], head[106]]));
    let mut sizes = [0u8; 4 * (1 + BASE_LAYERS)];
    r.seek(SeekFrom::Start(data_start.saturating_add(8 + record))).map_err(|e| Error::io(path, e))?;
    let got = read_up_to(r, &mut sizes).map_err(|e| Error::io(path, e))?;
    let layer = |k: usize| u64::from(u32::from_le_bytes(sizes[4 * k..4 * k + 4].try_into().unwrap_or([0; 4])));
    if let Some(big) = (1..=BASE_LAYERS).filter(|&k| 4 * k + 4 <= got).map(layer).find(|&n| n > file_len) {
        return Err(Error::format(
            path,
            format!("corrupt LAZ chunk: a layer of {big} bytes declared in a file of {file_len}"),
        ));
    }
    Ok(())
}

/// The little-endian i64 at `from`, if the file has 8 bytes there.
fn i64_at(r: &mut impl CloudInput, from: SeekFrom) -> std::io::Result<Option<i64>> {
    let mut word = [0u8; 8];
    r.seek(from)?;
    Ok((read_up_to(r, &mut word)? == 8).then(|| i64::from_le_bytes(word)))
}

fn reserve(c: &mut Cloud, n: usize, gps: bool) {
    c.xyz.reserve_exact(n);
    c.classification.reserve_exact(n);
    c.return_number.reserve_exact(n);
    c.number_of_returns.reserve_exact(n);
    if gps {
        c.gps_time = Some(Vec::with_capacity(n));
    }
}

/// The floor of the header's minimum corner, or 0 when the bounds are not finite.
fn las_origin(h: &las::Header) -> [f64; 3] {
    let b = h.bounds();
    let m = [b.min.x, b.min.y, b.min.z];
    if m.iter().all(|v| v.is_finite() && v.abs() < 1e12) && h.number_of_points() > 0 {
        [m[0].floor(), m[1].floor(), m[2].floor()]
    } else {
        let t = h.transforms();
        [t.x.offset, t.y.offset, t.z.offset]
    }
}

/// Little-endian i32 at `o` of a record.
#[inline]
fn i32_at(rec: &[u8], o: usize) -> i32 {
    i32::from_le_bytes([rec[o], rec[o + 1], rec[o + 2], rec[o + 3]])
}

/// Appends one decoded chunk in a single pass over the raw records (coordinates, returns,
/// class, the running xy bounds), dropping non-finite points; GPS time, when loaded, in a
/// second pass.
fn append_chunk(c: &mut Cloud, pd: &las::PointData) {
    let o = c.origin;
    let t = *pd.transforms();
    let extended = pd.format().is_extended;
    let rl = pd.record_len();
    let start = c.xyz.len();
    // the xy bounds of this chunk, kept while the values are in registers (no extra pass)
    let (mut lo, mut hi) = ([f32::INFINITY; 2], [f32::NEG_INFINITY; 2]);
    for rec in pd.raw_bytes().chunks_exact(rl) {
        let x = t.x.direct(i32_at(rec, 0));
        let y = t.y.direct(i32_at(rec, 4));
        let z = t.z.direct(i32_at(rec, 8));
        let ok = x.is_finite() && y.is_finite() && z.is_finite();
        if !ok {
            c.dropped_non_finite += 1;
            continue;
        }
        let p = [(x - o[0]) as f32, (y - o[1]) as f32, (z - o[2]) as f32];
        (lo[0], lo[1], hi[0], hi[1]) = (lo[0].min(p[0]), lo[1].min(p[1]), hi[0].max(p[0]), hi[1].max(p[1]));
        c.xyz.push(p);
        let (ret, nret, class) = if extended {
            (rec[14] & 15, rec[14] >> 4, rec[16])
        } else {
            (rec[14] & 7, (rec[14] >> 3) & 7, rec[15] & 0b0001_1111)
        };
        c.return_number.push(ret);
        c.number_of_returns.push(nret);
        c.classification.push(class);
    }
    if c.xyz.len() > start && (start == 0 || c.xy_bounds.is_some()) {
        let b = c.xy_bounds.unwrap_or([f32::INFINITY, f32::INFINITY, f32::NEG_INFINITY, f32::NEG_INFINITY]);
        c.xy_bounds = Some([b[0].min(lo[0]), b[1].min(lo[1]), b[2].max(hi[0]), b[3].max(hi[1])]);
    }
    if let (Some(out), Some(g)) = (c.gps_time.as_mut(), pd.gps_time()) {
        let (tx, ty, tz) = (t.x, t.y, t.z);
        let finite = pd.raw_bytes().chunks_exact(rl).map(|rec| {
            tx.direct(i32_at(rec, 0)).is_finite()
                && ty.direct(i32_at(rec, 4)).is_finite()
                && tz.direct(i32_at(rec, 8)).is_finite()
        });
        out.extend(g.zip(finite).filter(|(_, k)| *k).map(|(v, _)| v));
    }
}

/// The CRS of a LAS header: GeoKeys first, then an EPSG authority in the WKT. A code outside
/// the EPSG table is `None`; a CRS in feet is an error naming the file (its points are feet).
fn las_crs(path: &Path, h: &las::Header) -> Result<Option<Crs>> {
    let geokey = h.get_geotiff_crs().ok().flatten().and_then(|g| {
        g.get_projected_crs_geo_key_value().or_else(|| g.get_geodetic_crs_geo_key_value()).map(u32::from)
    });
    let wkt = || h.get_wkt_crs_bytes().and_then(|b| wkt_epsg(&String::from_utf8_lossy(b)));
    let Some(code) = geokey.filter(|&c| Crs::from_epsg(c).is_ok()).or_else(wkt).or(geokey) else { return Ok(None) };
    match Crs::from_epsg(code) {
        Ok(c) => Ok(Some(c)),
        Err(e) if crate::geo::projection::unit_m(code).is_ok_and(|u| u != 1.0) => {
            Err(Error::format(path, e.to_string()))
        }
        Err(_) => Ok(None),
    }
}

/// The EPSG code of the horizontal part of a WKT (the last `AUTHORITY`/`ID` before any
/// `VERT_CS`/`VERTCRS`, which is the projected CRS's own).
pub fn wkt_epsg(wkt: &str) -> Option<u32> {
    let horizontal = ["VERT_CS", "VERTCRS"].iter().filter_map(|k| wkt.find(k)).min().map_or(wkt, |i| &wkt[..i]);
    let compound_inner =
        horizontal.find("PROJCS").or_else(|| horizontal.find("PROJCRS")).map_or(horizontal, |i| &horizontal[i..]);
    let mut best = None;
    for key in ["AUTHORITY[\"EPSG\",", "ID[\"EPSG\","] {
        for (i, _) in compound_inner.match_indices(key) {
            let rest = &compound_inner[i + key.len()..];
            let digits: String =
                rest.chars().skip_while(|c| !c.is_ascii_digit()).take_while(|c| c.is_ascii_digit()).collect();
            if let Ok(code) = digits.parse::<u32>() {
                best = Some((i, code));
            }
        }
    }
    // The projected CRS's own authority closes the PROJCS: the last one in the horizontal part.
    best.map(|(_, c)| c)
}

/// Plain text: one point per line, the first three numeric columns (space, tab or comma).
fn read_text(path: &Path, r: impl BufRead) -> Result<Cloud> {
    let mut pts = Vec::new();
    let mut dropped = 0usize;
    for (ln, line) in r.lines().enumerate() {
        let line = line.map_err(|e| Error::io(path, e))?;
        let t = line.trim();
        if t.is_empty() || t.starts_with('#') || t.starts_with("//") {
            continue;
        }
        let vals: Vec<&str> =
            t.split(|c: char| c.is_whitespace() || c == ',' || c == ';').filter(|s| !s.is_empty()).take(3).collect();
        let parsed: Option<Vec<f64>> = vals.iter().map(|s| s.parse::<f64>().ok()).collect();
        match parsed {
            Some(v) if v.len() == 3 => pts.push([v[0], v[1], v[2]]),
            _ if pts.is_empty() && dropped == 0 && ln == 0 => {} // a header line
            _ => {
                return Err(Error::format(path, format!("line {}: expected three numbers 'x y z', got '{t}'", ln + 1)))
            }
        }
        if pts.last().is_some_and(|p: &[f64; 3]| !p.iter().all(|v| v.is_finite())) {
            pts.pop();
            dropped += 1;
        }
    }
    let mut c = Cloud::from_world(&pts);
    c.dropped_non_finite += dropped;
    Ok(c)
}

/// A PLY property: its name and byte size / kind.
#[derive(Debug, Clone)]
struct PlyProp {
    name: String,
    kind: String,
}

/// PLY header facts needed to read the vertex element.
#[derive(Debug)]
struct PlyHeader {
    format: String,
    n_vertex: usize,
    props: Vec<PlyProp>,
    vertex_first: bool,
}

fn ply_header(path: &Path, r: &mut impl BufRead) -> Result<PlyHeader> {
    let mut h = PlyHeader { format: String::new(), n_vertex: 0, props: Vec::new(), vertex_first: true };
    let (mut in_vertex, mut seen_element) = (false, false);
    loop {
        let mut line = String::new();
        if r.read_line(&mut line).map_err(|e| Error::io(path, e))? == 0 {
            return Err(Error::format(path, "PLY header has no 'end_header'"));
        }
        let w: Vec<&str> = line.split_whitespace().collect();
        match w.as_slice() {
            ["end_header"] => break,
            ["format", f, ..] => h.format = f.to_string(),
            ["element", name, n] => {
                in_vertex = *name == "vertex";
                if in_vertex {
                    h.vertex_first = !seen_element;
                    h.n_vertex = n.parse().map_err(|_| Error::format(path, format!("PLY: bad vertex count '{n}'")))?;
                }
                seen_element = true;
            }
            ["property", "list", ..] if in_vertex => {
                return Err(Error::format(path, "PLY: list properties on vertices are not supported"))
            }
            ["property", kind, name] if in_vertex => {
                h.props.push(PlyProp { name: name.to_string(), kind: kind.to_string() })
            }
            _ => {}
        }
    }
    if !h.vertex_first {
        return Err(Error::format(path, "PLY: the vertex element must come first"));
    }
    Ok(h)
}

fn ply_size(path: &Path, kind: &str) -> Result<usize> {
    Ok(match kind {
        "char" | "uchar" | "int8" | "uint8" => 1,
        "short" | "ushort" | "int16" | "uint16" => 2,
        "int" | "uint" | "int32" | "uint32" | "float" | "float32" => 4,
        "double" | "float64" => 8,
        _ => return Err(Error::format(path, format!("PLY: unknown property type '{kind}'"))),
    })
}

fn ply_value(kind: &str, b: &[u8], big: bool) -> f64 {
    macro_rules! num {
        ($t:ty, $n:expr) => {{
            let mut a = [0u8; $n];
            a.copy_from_slice(&b[..$n]);
            (if big { <$t>::from_be_bytes(a) } else { <$t>::from_le_bytes(a) }) as f64
        }};
    }
    match kind {
        "char" | "int8" => b[0] as i8 as f64,
        "uchar" | "uint8" => b[0] as f64,
        "short" | "int16" => num!(i16, 2),
        "ushort" | "uint16" => num!(u16, 2),
        "int" | "int32" => num!(i32, 4),
        "uint" | "uint32" => num!(u32, 4),
        "float" | "float32" => num!(f32, 4),
        _ => num!(f64, 8),
    }
}

/// PLY (ascii, binary_little_endian, binary_big_endian): the vertex `x`, `y`, `z`.
fn read_ply(path: &Path, mut r: impl BufRead) -> Result<Cloud> {
    let h = ply_header(path, &mut r)?;
    let idx = |n: &str| {
        h.props
            .iter()
            .position(|p| p.name == n)
            .ok_or_else(|| Error::format(path, format!("PLY: vertex has no '{n}' property")))
    };
    let (ix, iy, iz) = (idx("x")?, idx("y")?, idx("z")?);
    let mut pts = Vec::with_capacity(h.n_vertex.min(1 << 26));
    if h.format == "ascii" {
        for i in 0..h.n_vertex {
            let mut line = String::new();
            if r.read_line(&mut line).map_err(|e| Error::io(path, e))? == 0 {
                return Err(Error::format(path, format!("PLY truncated at vertex {i} of {}", h.n_vertex)));
            }
            let v: Vec<f64> = line.split_whitespace().filter_map(|s| s.parse().ok()).collect();
            if v.len() < h.props.len() {
                return Err(Error::format(path, format!("PLY vertex {i}: too few values")));
            }
            pts.push([v[ix], v[iy], v[iz]]);
        }
    } else {
        let big = match h.format.as_str() {
            "binary_little_endian" => false,
            "binary_big_endian" => true,
            other => return Err(Error::format(path, format!("PLY: unknown format '{other}'"))),
        };
        let sizes: Vec<usize> = h.props.iter().map(|p| ply_size(path, &p.kind)).collect::<Result<_>>()?;
        let offs: Vec<usize> = sizes
            .iter()
            .scan(0, |s, &z| {
                let o = *s;
                *s += z;
                Some(o)
            })
            .collect();
        let stride: usize = sizes.iter().sum();
        let mut rec = vec![0u8; stride];
        for i in 0..h.n_vertex {
            r.read_exact(&mut rec)
                .map_err(|_| Error::format(path, format!("PLY truncated at vertex {i} of {}", h.n_vertex)))?;
            let get = |k: usize| ply_value(&h.props[k].kind, &rec[offs[k]..], big);
            pts.push([get(ix), get(iy), get(iz)]);
        }
    }
    Ok(Cloud::from_world(&pts))
}

/// Writes a cloud: `.las` / `.laz` (by extension) or `.xyz` / `.txt` text.
pub fn write_cloud(path: &Path, cloud: &Cloud) -> Result<()> {
    cloud.validate()?;
    match extension(path).as_str() {
        "las" | "laz" => crate::io::maps::write_via_temp(path, |tmp| write_las(path, tmp, cloud)),
        "xyz" | "txt" => crate::io::maps::write_via_temp(path, |tmp| write_text(path, tmp, cloud)),
        other => {
            Err(Error::format(path, format!("unknown point cloud format '.{other}' (write .las, .laz, .xyz or .txt)")))
        }
    }
}

/// The LAS header for a cloud: LAS 1.2 PF0/1 when the attributes fit, else LAS 1.4 PF6.
fn las_header(cloud: &Cloud, compressed: bool) -> Result<las::Header> {
    let extended = cloud.return_number.iter().chain(&cloud.number_of_returns).any(|&r| r > LEGACY_MAX_RETURN)
        || cloud.classification.iter().any(|&k| k > LEGACY_MAX_CLASS);
    let gps = cloud.gps_time.is_some();
    let (version, fmt) = match (extended, gps) {
        (true, _) => ((1, 4), 6),
        (false, true) => ((1, 2), 1),
        (false, false) => ((1, 2), 0),
    };
    let mut b = las::Builder::from(las::Version::new(version.0, version.1));
    b.point_format = las::point::Format::new(fmt).map_err(|e| Error::Invalid(e.to_string()))?;
    b.point_format.is_compressed = compressed;
    b.generating_software = "canopus".into();
    let span = cloud.xyz.iter().flat_map(|p| p.iter()).fold(0.0f64, |m, &v| m.max((v as f64).abs()));
    let scale = if span < FINE_SCALE_SPAN_M { WRITE_SCALE_FINE } else { WRITE_SCALE_COARSE };
    let t = |offset: f64| las::Transform { scale, offset };
    b.transforms = las::Vector { x: t(cloud.origin[0]), y: t(cloud.origin[1]), z: t(cloud.origin[2]) };
    if let Some(crs) = cloud.crs {
        b.vlrs.push(geokey_vlr(crs));
    }
    b.into_header().map_err(|e| Error::Invalid(format!("LAS header: {e}")))
}

/// A GeoKey directory VLR declaring the EPSG code of `crs`.
fn geokey_vlr(crs: Crs) -> las::Vlr {
    let (model, key) = match crs {
        Crs::Utm { .. } | Crs::Projected { .. } => (1u16, KEY_PROJECTED_CRS),
        Crs::Geographic { .. } => (2u16, KEY_GEODETIC_CRS),
    };
    let keys: [[u16; 4]; 4] =
        [[1, 1, 0, 3], [KEY_MODEL_TYPE, 0, 1, model], [KEY_RASTER_TYPE, 0, 1, 1], [key, 0, 1, crs.epsg() as u16]];
    let data = keys.iter().flatten().flat_map(|v| v.to_le_bytes()).collect();
    las::Vlr {
        user_id: PROJECTION_USER_ID.into(),
        record_id: GEOKEY_RECORD_ID,
        description: "GeoKeyDirectoryTag".into(),
        data,
    }
}

/// Writes the LAS/LAZ file `tmp`; errors name `path`, the file it becomes.
fn write_las(path: &Path, tmp: &Path, cloud: &Cloud) -> Result<()> {
    let header = las_header(cloud, extension(path) == "laz")?;
    let werr = |e: las::Error| Error::format(path, format!("writing LAS: {e}"));
    let file = File::create(tmp).map_err(|e| Error::io(path, e))?;
    let mut w = las::Writer::new(BufWriter::new(file), header).map_err(|e| match e {
        las::Error::Io(io) => Error::io(path, io),
        other => werr(other),
    })?;
    let written = write_points(&mut w, cloud).map_err(werr);
    let closed = written.and_then(|()| w.close().map_err(werr));
    if closed.is_err() {
        // The writer's Drop would close again and panic inside the laz encoder: skip it.
        std::mem::forget(w);
    }
    closed
}

fn write_points<W: 'static + std::io::Write + std::io::Seek + Send + Sync>(
    w: &mut las::Writer<W>,
    cloud: &Cloud,
) -> std::result::Result<(), las::Error> {
    // extended formats (6-10) always carry GPS time
    let extended = w.header().point_format().is_extended;
    for i in 0..cloud.len() {
        let p = cloud.world(i);
        let point = las::Point {
            x: p[0],
            y: p[1],
            z: p[2],
            return_number: cloud.return_number[i],
            number_of_returns: cloud.number_of_returns[i],
            classification: las::point::Classification::new(cloud.classification[i])?,
            gps_time: cloud.gps_time.as_ref().map(|g| g[i]).or(extended.then_some(0.0)),
            ..Default::default()
        };
        w.write_point(point)?;
    }
    Ok(())
}

/// Writes the text cloud `tmp`; errors name `path`, the file it becomes.
fn write_text(path: &Path, tmp: &Path, cloud: &Cloud) -> Result<()> {
    let f = File::create(tmp).map_err(|e| Error::io(path, e))?;
    let mut w = BufWriter::new(f);
    for i in 0..cloud.len() {
        let p = cloud.world(i);
        writeln!(w, "{:.4} {:.4} {:.4}", p[0], p[1], p[2]).map_err(|e| Error::io(path, e))?;
    }
    let f = w.into_inner().map_err(|e| Error::io(path, e.into_error()))?;
    f.sync_all().map_err(|e| Error::io(path, e))
}

#[cfg(test)]
mod tests {
    use super::*;

    fn sample() -> Cloud {
        let pts = [[500_000.5, 4_000_000.25, 100.0], [500_010.0, 4_000_020.0, 101.5], [500_001.0, 4_000_001.0, 99.0]];
        let mut c = Cloud::from_world_classified(&pts, &[2, 1, 5]).unwrap();
        c.return_number = vec![1, 2, 1];
        c.number_of_returns = vec![1, 2, 3];
        c.gps_time = Some(vec![1.5, 2.5, 3.5]);
        c.crs = Some(Crs::from_epsg(32633).unwrap());
        c
    }

    fn close(a: [f64; 3], b: [f64; 3]) -> bool {
        a.iter().zip(&b).all(|(x, y)| (x - y).abs() < 2e-4)
    }

    #[test]
    fn national_grids_load_and_feet_are_refused() {
        let dir = tempfile::tempdir().unwrap();
        let mut c = sample();
        let p = dir.path().join("l93.las");
        c.crs = Some(Crs::from_epsg(2154).unwrap());
        write_cloud(&p, &c).unwrap();
        assert_eq!(read_cloud(&p).unwrap().crs, Some(Crs::Projected { epsg: 2154 }));
        // A GeoKey naming California zone 3 in US survey feet: its coordinates are feet.
        let p = dir.path().join("feet.las");
        c.crs = Some(Crs::Projected { epsg: 2227 });
        write_cloud(&p, &c).unwrap();
        let e = read_cloud(&p).unwrap_err().to_string();
        assert!(e.contains("feet.las") && e.contains("US survey feet"), "{e}");
    }

    #[test]
    fn las_and_laz_round_trip_keep_attributes_and_crs() {
        let dir = tempfile::tempdir().unwrap();
        let c = sample();
        for name in ["a.las", "a.laz"] {
            let p = dir.path().join(name);
            write_cloud(&p, &c).unwrap();
            let r = read_cloud(&p).unwrap();
            assert_eq!(r.len(), 3);
            for i in 0..3 {
                assert!(close(r.world(i), c.world(i)), "{name} point {i}");
            }
            assert_eq!(r.classification, c.classification);
            assert_eq!(r.return_number, c.return_number);
            assert_eq!(r.number_of_returns, c.number_of_returns);
            assert_eq!(r.gps_time, c.gps_time);
            assert_eq!(r.crs, c.crs);
            let b = crate::lidar::grid::bbox(&r.xyz).unwrap();
            assert_eq!(r.xy_bounds, Some([b.0, b.1, b.2, b.3]), "{name}: the bounds kept while decoding");
            let format_byte = std::fs::read(&p).unwrap()[104];
            assert_eq!(format_byte & 0x80 != 0, name.ends_with(".laz"), "{name}: compressed by its extension");
        }
        let left: Vec<_> = std::fs::read_dir(dir.path()).unwrap().map(|e| e.unwrap().file_name()).collect();
        assert_eq!(left.len(), 2, "only the two clouds, no temporary files: {left:?}");
    }

    #[test]
    fn bytes_in_memory_read_as_the_file_does() {
        let dir = tempfile::tempdir().unwrap();
        let c = sample();
        for name in ["b.las", "b.laz", "b.xyz"] {
            let p = dir.path().join(name);
            write_cloud(&p, &c).unwrap();
            let from_file = read_cloud(&p).unwrap();
            let bytes = std::fs::read(&p).unwrap();
            let from_bytes = read_cloud_bytes(Path::new(name), bytes.clone(), &ReadOptions::default()).unwrap();
            assert_eq!(from_bytes, from_file, "{name}");
            let cut = read_cloud_bytes(Path::new(name), bytes[..bytes.len() * 2 / 3].to_vec(), &ReadOptions::default());
            if name != "b.xyz" {
                assert!(cut.unwrap_err().to_string().contains(name), "{name}: a truncated file names it");
            }
        }
    }

    #[test]
    fn extended_returns_write_las14() {
        let dir = tempfile::tempdir().unwrap();
        let mut c = sample();
        c.return_number[0] = 9;
        c.number_of_returns[0] = 12;
        c.gps_time = None;
        let p = dir.path().join("e.las");
        write_cloud(&p, &c).unwrap();
        let r = read_cloud(&p).unwrap();
        assert_eq!(r.return_number[0], 9);
        assert_eq!(r.number_of_returns[0], 12);
    }

    #[test]
    fn empty_and_garbage_files_are_clear_errors() {
        let dir = tempfile::tempdir().unwrap();
        let e = dir.path().join("empty.laz");
        std::fs::write(&e, b"").unwrap();
        let msg = read_cloud(&e).unwrap_err().to_string();
        assert!(msg.contains("empty.laz") && msg.contains("empty"), "{msg}");
        let g = dir.path().join("junk.bin");
        std::fs::write(&g, b"hello world").unwrap();
        let msg = read_cloud(&g).unwrap_err().to_string();
        assert!(msg.contains("junk.bin") && msg.contains("LASF"), "{msg}");
        let missing = dir.path().join("nope.las");
        assert!(read_cloud(&missing).unwrap_err().to_string().contains("nope.las"));
    }

    #[test]
    fn truncated_las_and_laz_are_errors_naming_the_file() {
        let dir = tempfile::tempdir().unwrap();
        let pts: Vec<[f64; 3]> = (0..5000).map(|i| [i as f64 * 0.01, (i % 7) as f64, (i % 13) as f64]).collect();
        let c = Cloud::from_world(&pts);
        for name in ["t.las", "t.laz"] {
            let full = dir.path().join(name);
            write_cloud(&full, &c).unwrap();
            let bytes = std::fs::read(&full).unwrap();
            for cut in [bytes.len() / 2, bytes.len() - 10, 200, 50] {
                let p = dir.path().join(format!("cut_{cut}_{name}"));
                std::fs::write(&p, &bytes[..cut]).unwrap();
                let msg = read_cloud(&p).unwrap_err().to_string();
                assert!(msg.contains(&format!("cut_{cut}_{name}")), "{msg}");
            }
        }
    }

    #[test]
    fn text_reader_skips_header_and_drops_non_finite() {
        let dir = tempfile::tempdir().unwrap();
        let p = dir.path().join("c.xyz");
        std::fs::write(&p, "x y z\n1 2 3\n# comment\n4,5,6\nnan 1 1\n7 8 inf\n9 9 9 255 0 0\n").unwrap();
        let c = read_cloud(&p).unwrap();
        assert_eq!(c.len(), 3);
        assert_eq!(c.dropped_non_finite, 2);
        assert_eq!(c.world(2), [9.0, 9.0, 9.0]);
        std::fs::write(&p, "1 2 3\n1 2 oops\n").unwrap();
        assert!(read_cloud(&p).unwrap_err().to_string().contains("line 2"));
    }

    #[test]
    fn text_write_read_round_trip() {
        let dir = tempfile::tempdir().unwrap();
        let p = dir.path().join("c.txt");
        let c = sample();
        write_cloud(&p, &c).unwrap();
        let r = read_cloud(&p).unwrap();
        assert!(close(r.world(1), c.world(1)));
    }

    #[test]
    fn ply_ascii_and_binary() {
        let dir = tempfile::tempdir().unwrap();
        let p = dir.path().join("a.ply");
        std::fs::write(&p, "ply\nformat ascii 1.0\nelement vertex 2\nproperty float x\nproperty float y\nproperty float z\nproperty uchar red\nend_header\n1 2 3 255\n4 5 6 0\n").unwrap();
        let c = read_cloud(&p).unwrap();
        assert_eq!(c.len(), 2);
        assert_eq!(c.world(1), [4.0, 5.0, 6.0]);
        let mut b = b"ply\nformat binary_little_endian 1.0\nelement vertex 2\nproperty double x\nproperty double y\nproperty float z\nend_header\n".to_vec();
        for v in [[1.0f64, 2.0], [f64::NAN, 3.0]] {
            b.extend(v[0].to_le_bytes());
            b.extend(v[1].to_le_bytes());
            b.extend(7.5f32.to_le_bytes());
        }
        let q = dir.path().join("b.ply");
        std::fs::write(&q, &b).unwrap();
        let c = read_cloud(&q).unwrap();
        assert_eq!(c.len(), 1);
        assert_eq!(c.dropped_non_finite, 1);
        assert_eq!(c.world(0), [1.0, 2.0, 7.5]);
        std::fs::write(&q, &b[..b.len() - 5]).unwrap();
        assert!(read_cloud(&q).unwrap_err().to_string().contains("truncated"));
    }

    #[test]
    fn from_world_drops_non_finite_and_select_filters() {
        let c = Cloud::from_world(&[[1.0, 2.0, 3.0], [f64::NAN, 0.0, 0.0], [2.0, 2.0, 2.0]]);
        assert_eq!((c.len(), c.dropped_non_finite), (2, 1));
        let s = c.select(&[false, true]);
        assert_eq!(s.len(), 1);
        assert_eq!(s.world(0), [2.0, 2.0, 2.0]);
    }

    #[test]
    fn wkt_epsg_takes_the_projected_authority() {
        let wkt = r#"COMPD_CS["x",PROJCS["NAD83(2011) / UTM zone 12N",GEOGCS["NAD83(2011)",AUTHORITY["EPSG","6318"]],AUTHORITY["EPSG","6341"]],VERT_CS["NAVD88",AUTHORITY["EPSG","5703"]]]"#;
        assert_eq!(wkt_epsg(wkt), Some(6341));
        assert_eq!(wkt_epsg("PROJCRS[\"WGS 84 / UTM 33N\",ID[\"EPSG\",32633]]"), Some(32633));
    }
}
