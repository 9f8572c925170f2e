//! Limits on what a TIFF header may make canopus allocate, checked before anything is
//! decoded: a file that declares more image data than it can hold, or more than
//! [`MAX_READ_BYTES`] in one read, is an error naming the file, not an out-of-memory kill.
//!
//! 1. The chunks' stored sizes (`StripByteCounts`/`TileByteCounts`) must fit in the file.
//! 2. The decoded image (width x height x bands x bytes per sample) must fit in what the
//!    stored chunks can decode to: their size uncompressed, at most
//!    [`MAX_COMPRESSION_RATIO`] times it compressed.
//! 3. One decoded chunk, and the `f32` grids of one window read, must each stay below
//!    [`MAX_READ_BYTES`].

use tiff::decoder::Limits;
use tiff::tags::Tag;

use super::geotiff::TiffDecoder;
use crate::error::{Error, Result};
use std::path::Path;

/// The most memory one raster read may take, bytes (8 GiB): the decoded chunk and the
/// window's `f32` grids (4 bytes per pixel and band). Bigger images are read by windows
/// (`canopus crowns` tiles them).
pub const MAX_READ_BYTES: u64 = 8 << 30;
/// A compressed chunk decodes to at most this many times its stored size (LZW's 12-bit codes
/// reach about 2700:1, Deflate about 1030:1, PackBits 64:1).
pub const MAX_COMPRESSION_RATIO: u64 = 4096;
/// The largest TIFF tag value read (offsets and byte counts of every chunk), bytes.
const MAX_TAG_BYTES: usize = 256 << 20;
/// TIFF `Compression` value of uncompressed data.
const COMPRESSION_NONE: u16 = 1;

/// The `tiff` decoder's limits: chunks and tag values below the caps above.
pub fn decoder_limits() -> Limits {
    // On 32-bit targets (the web build) the cap is the whole address space.
    let read = usize::try_from(MAX_READ_BYTES).unwrap_or(usize::MAX);
    let mut l = Limits::unlimited();
    l.decoding_buffer_size = read;
    l.intermediate_buffer_size = read;
    l.ifd_value_size = MAX_TAG_BYTES;
    l
}

/// What the header declares: image size, bands and bits per sample.
pub struct Declared {
    /// Width and height, pixels.
    pub size: (u64, u64),
    /// Samples (bands) per pixel.
    pub samples: u64,
    /// Bits per sample.
    pub bits: u64,
}

/// Checks 1 and 2 of the module docs against the file's length in bytes.
pub fn check_declared(path: &Path, dec: &mut TiffDecoder, d: &Declared, file_len: u64) -> Result<()> {
    let decoded = d.size.0.saturating_mul(d.size.1).saturating_mul(d.samples).saturating_mul(d.bits.div_ceil(8));
    let tag = match dec.get_chunk_type() {
        tiff::decoder::ChunkType::Tile => Tag::TileByteCounts,
        tiff::decoder::ChunkType::Strip => Tag::StripByteCounts,
    };
    let counts = dec
        .get_tag_u64_vec(tag)
        .map_err(|e| Error::tiff(path, "StripByteCounts/TileByteCounts (279/325)", e.to_string()))?;
    let stored = counts.iter().fold(0u64, |a, &c| a.saturating_add(c));
    if stored > file_len {
        return Err(Error::format(
            path,
            format!("TIFF declares {stored} bytes of image data but the file has {file_len}: truncated or corrupt"),
        ));
    }
    let compression = dec.find_tag_unsigned::<u16>(Tag::Compression).ok().flatten().unwrap_or(COMPRESSION_NONE);
    let ratio = if compression == COMPRESSION_NONE { 1 } else { MAX_COMPRESSION_RATIO };
    if decoded > stored.saturating_mul(ratio) {
        return Err(Error::format(
            path,
            format!(
                "TIFF declares {} x {} px x {} band(s) ({decoded} bytes) but holds {stored} bytes of image data, \
                 more than they can decode to: corrupt or hostile header",
                d.size.0, d.size.1, d.samples
            ),
        ));
    }
    Ok(())
}

/// Check 3 for a window read of `w x h` px and `bands` `f32` grids.
pub fn check_window(path: &Path, w: usize, h: usize, bands: usize) -> Result<()> {
    let bytes = (w as u64).saturating_mul(h as u64).saturating_mul(bands as u64).saturating_mul(4);
    if bytes > MAX_READ_BYTES {
        return Err(Error::format(
            path,
            format!(
                "a {w} x {h} px read of {bands} band(s) needs {:.1} GiB, more than the {} GiB one read may take; \
                 read it by windows",
                bytes as f64 / (1u64 << 30) as f64,
                MAX_READ_BYTES >> 30
            ),
        ));
    }
    Ok(())
}
