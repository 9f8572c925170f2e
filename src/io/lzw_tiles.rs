//! Lenient decoding of LZW tiles.
//!
//! The `tiff` crate (0.11) rejects LZW tiles whose code stream ends without an
//! EndOfInformation code, which common writers produce for padded edge tiles (an open issue
//! upstream, image-rs/image-tiff#395). libtiff and GDAL accept them: they stop once the tile's
//! bytes are filled. This module does the same for a tile the crate refused:
//!
//! 1. read the tile's raw bytes (TileOffsets / TileByteCounts);
//! 2. LZW-decode until the tile is full, ignoring a missing end code;
//! 3. undo horizontal differencing (Predictor 2) and return the samples of the data area.

use std::io::{Read, Seek, SeekFrom};
use std::path::Path;

use tiff::tags::Tag;

use crate::error::{Error, Result};
use crate::io::geotiff::TiffDecoder;

/// TIFF compression code of LZW.
pub const COMPRESSION_LZW: u16 = 5;

/// Layout of the tile to decode.
pub struct TileLayout {
    /// Full (padded) tile size in pixels.
    pub tile_w: usize,
    /// Full (padded) tile height in pixels.
    pub tile_h: usize,
    /// Data area of this tile (edge tiles are smaller).
    pub data_w: usize,
    /// Height of the data area in pixels.
    pub data_h: usize,
    /// Samples per pixel in this chunk (1 for planar images).
    pub samples: usize,
    /// Bits per sample.
    pub bits: usize,
}

/// Decodes tile `index` leniently; returns `data_w * data_h * samples` values.
pub fn decode_tile(path: &Path, dec: &mut TiffDecoder, index: u32, l: &TileLayout) -> Result<Vec<f32>> {
    let fmt = |m: String| Error::format(path, format!("LZW tile {index}: {m}"));
    let offsets = dec.get_tag_u64_vec(Tag::TileOffsets).map_err(|e| fmt(e.to_string()))?;
    let counts = dec.get_tag_u64_vec(Tag::TileByteCounts).map_err(|e| fmt(e.to_string()))?;
    let (off, len) = match (offsets.get(index as usize), counts.get(index as usize)) {
        (Some(&o), Some(&c)) => (o, c as usize),
        _ => return Err(fmt("no offset for this tile".into())),
    };
    let predictor = dec.find_tag_unsigned::<u16>(Tag::Predictor).ok().flatten().unwrap_or(1);
    let little = matches!(dec.byte_order(), tiff::tags::ByteOrder::LittleEndian);
    let mut raw = vec![0u8; len];
    // The decoder seeks before each chunk it reads, so borrowing its input here is safe.
    let f = dec.inner();
    f.seek(SeekFrom::Start(off))
        .and_then(|_| f.read_exact(&mut raw))
        .map_err(|_| fmt("file ends inside the tile".into()))?;
    let bytes_per = l.bits / 8;
    let mut out = vec![0u8; l.tile_w * l.tile_h * l.samples * bytes_per];
    lzw_fill(&raw, &mut out).map_err(fmt)?;
    let mut vals = samples(&out, l.bits, little).ok_or_else(|| fmt(format!("{}-bit samples unsupported", l.bits)))?;
    match predictor {
        1 => {}
        2 => undo_horizontal(&mut vals, l, bytes_per),
        p => return Err(fmt(format!("predictor {p} is not supported for lenient LZW"))),
    }
    Ok(crop(&vals, l))
}

/// LZW-decodes `raw` until `out` is full; a missing end code is not an error.
fn lzw_fill(raw: &[u8], out: &mut [u8]) -> std::result::Result<(), String> {
    let mut d = weezl::decode::Decoder::with_tiff_size_switch(weezl::BitOrder::Msb, 8);
    let (mut i, mut o) = (0, 0);
    while o < out.len() {
        let r = d.decode_bytes(&raw[i..], &mut out[o..]);
        i += r.consumed_in;
        o += r.consumed_out;
        match r.status {
            Ok(weezl::LzwStatus::Ok) if r.consumed_in + r.consumed_out > 0 => continue,
            Ok(_) => break,
            Err(e) => return Err(format!("{e:?}")),
        }
    }
    if o < out.len() {
        return Err(format!("stream holds {o} of {} bytes", out.len()));
    }
    Ok(())
}

fn samples(b: &[u8], bits: usize, little: bool) -> Option<Vec<f32>> {
    Some(match bits {
        8 => b.iter().map(|&v| v as f32).collect(),
        16 => b
            .chunks_exact(2)
            .map(|c| if little { u16::from_le_bytes([c[0], c[1]]) } else { u16::from_be_bytes([c[0], c[1]]) } as f32)
            .collect(),
        _ => return None,
    })
}

/// Undoes Predictor 2 (each sample is the difference to the same sample of the left pixel),
/// wrapping at the sample width as the encoder did.
fn undo_horizontal(v: &mut [f32], l: &TileLayout, bytes_per: usize) {
    let modulo = if bytes_per == 1 { 256.0 } else { 65536.0 };
    for row in v.chunks_mut(l.tile_w * l.samples) {
        for i in l.samples..row.len() {
            row[i] = (row[i] + row[i - l.samples]) % modulo;
        }
    }
}

fn crop(v: &[f32], l: &TileLayout) -> Vec<f32> {
    let row = l.tile_w * l.samples;
    (0..l.data_h).flat_map(|r| v[r * row..r * row + l.data_w * l.samples].iter().copied()).collect()
}
