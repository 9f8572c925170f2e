//! Tiny files whose headers declare far more data than they hold (tests/hostile_input.rs,
//! tests/bad_input_table.rs).

/// One IFD entry: tag, type, count, and its value or the bytes it points to.
type Entry = (u16, u16, u32, Result<u32, Vec<u8>>);

/// A little-endian TIFF of one IFD georeferenced in EPSG:32617 whose single strip (or
/// 256 px tile) is one byte long, whatever `w x h` it declares.
pub fn tiny_tiff(w: u32, h: u32, tiled: bool, compression: u16) -> Vec<u8> {
    let scale: Vec<u8> = [0.1f64, 0.1, 0.0].iter().flat_map(|v| v.to_le_bytes()).collect();
    let tie: Vec<u8> = [0.0f64, 0.0, 0.0, 400_000.0, 3_000_000.0, 0.0].iter().flat_map(|v| v.to_le_bytes()).collect();
    let keys: [u16; 16] = [1, 1, 0, 3, 1024, 0, 1, 1, 1025, 0, 1, 1, 3072, 0, 1, 32617];
    let geokeys: Vec<u8> = keys.iter().flat_map(|v| v.to_le_bytes()).collect();
    // (tag, type, count, value or blob); type 3 = SHORT, 4 = LONG, 12 = DOUBLE.
    let mut tags: Vec<Entry> = vec![
        (256, 4, 1, Ok(w)),
        (257, 4, 1, Ok(h)),
        (258, 3, 1, Ok(8)),
        (259, 3, 1, Ok(u32::from(compression))),
        (262, 3, 1, Ok(1)),
        (277, 3, 1, Ok(1)),
        (339, 3, 1, Ok(1)),
        (33550, 12, 3, Err(scale)),
        (33922, 12, 6, Err(tie)),
        (34735, 3, 16, Err(geokeys)),
    ];
    let data_tag = if tiled { 324 } else { 273 };
    if tiled {
        tags.extend([(322, 3, 1, Ok(256)), (323, 3, 1, Ok(256)), (324, 4, 1, Ok(0)), (325, 4, 1, Ok(1))]);
    } else {
        tags.extend([(273, 4, 1, Ok(0)), (278, 4, 1, Ok(h)), (279, 4, 1, Ok(1))]);
    }
    tags.sort_by_key(|t| t.0);
    let blobs_at = 8 + 2 + 12 * tags.len() as u32 + 4;
    let blob_len: u32 = tags.iter().map(|t| t.3.as_ref().err().map_or(0, |b| b.len() as u32)).sum();
    let (mut ifd, mut blobs) = (Vec::new(), Vec::new());
    ifd.extend((tags.len() as u16).to_le_bytes());
    for (tag, ty, count, v) in &tags {
        ifd.extend(tag.to_le_bytes());
        ifd.extend(ty.to_le_bytes());
        ifd.extend(count.to_le_bytes());
        let value = match v {
            Ok(_) if *tag == data_tag => blobs_at + blob_len,
            Ok(x) => *x,
            Err(b) => {
                blobs.extend_from_slice(b);
                blobs_at + (blobs.len() - b.len()) as u32
            }
        };
        ifd.extend(value.to_le_bytes());
    }
    ifd.extend(0u32.to_le_bytes());
    let mut out = b"II*\0".to_vec();
    out.extend(8u32.to_le_bytes());
    out.extend(ifd);
    out.extend(blobs);
    out.push(0);
    out
}

/// A LAS 1.2 header (point format 0, 20-byte records) declaring `points`, followed by
/// `body` bytes of point data.
pub fn tiny_las(points: u32, body: usize) -> Vec<u8> {
    let mut h = vec![0u8; 227];
    h[..4].copy_from_slice(b"LASF");
    (h[24], h[25]) = (1, 2);
    h[94..96].copy_from_slice(&227u16.to_le_bytes());
    h[96..100].copy_from_slice(&227u32.to_le_bytes());
    h[105..107].copy_from_slice(&20u16.to_le_bytes());
    h[107..111].copy_from_slice(&points.to_le_bytes());
    for (i, s) in [0.001f64, 0.001, 0.001].iter().enumerate() {
        h[131 + 8 * i..139 + 8 * i].copy_from_slice(&s.to_le_bytes());
    }
    for (i, v) in [10.0f64, 0.0, 10.0, 0.0, 10.0, 0.0].iter().enumerate() {
        h[179 + 8 * i..187 + 8 * i].copy_from_slice(&v.to_le_bytes());
    }
    h.resize(227 + body, 0);
    h
}
