//! Headers that declare more data than their file holds: each is an error naming the file,
//! found before anything is allocated (no out-of-memory abort), and the command that read it
//! exits 1 without writing its output.

mod common;

use std::path::Path;

/// One IFD entry: tag, type, count, and its value or the bytes it points to.
type Entry = (u16, u16, u32, Result<u32, Vec<u8>>);

/// A little-endian TIFF of one IFD georeferenced in EPSG:32617 whose single strip (or
/// 256 px tile) is one byte long, whatever `w x h` it declares.
fn tiny_tiff(w: u32, h: u32, tiled: bool, compression: u16) -> Vec<u8> {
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
fn tiny_las(points: u32, body: usize) -> Vec<u8> {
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

/// Runs `canopus ARGS` and returns its exit code and stderr.
fn run(args: &[&str]) -> (Option<i32>, String) {
    let out = common::canopus().args(args).output().expect("runs canopus");
    (out.status.code(), String::from_utf8_lossy(&out.stderr).into_owned())
}

fn write(dir: &Path, name: &str, bytes: &[u8]) -> String {
    let p = dir.join(name);
    std::fs::write(&p, bytes).unwrap();
    p.to_str().unwrap().to_string()
}

#[test]
fn a_tiny_tiff_claiming_a_terapixel_is_an_error_not_an_abort() {
    let dir = tempfile::tempdir().unwrap();
    for (name, tiled, compression) in [("strip.tif", false, 1), ("tiled.tif", true, 1), ("deflate.tif", true, 8)] {
        let bytes = tiny_tiff(1_000_000, 1_000_000, tiled, compression);
        assert!(bytes.len() < 400, "{}", bytes.len());
        let path = write(dir.path(), name, &bytes);
        // A strip is checked here; a tile grid this big needs millions of offsets, so the
        // `tiff` crate's own consistency check refuses the one-entry list first.
        let why = if tiled { "inconsistent sizes" } else { "1000000 x 1000000 px" };
        let e = canopus::read_raster(Path::new(&path)).unwrap_err().to_string();
        assert!(e.contains(name) && e.contains(why), "{e}");
        let out = dir.path().join(format!("{name}.csv"));
        let (code, err) = run(&["crowns", &path, "-o", out.to_str().unwrap()]);
        assert_eq!(code, Some(1), "{err}");
        assert!(err.contains(name) && err.contains(why), "{err}");
        assert!(!out.exists(), "nothing is written on failure");
    }
}

#[test]
fn a_tiff_whose_chunks_overrun_the_file_is_truncated() {
    let dir = tempfile::tempdir().unwrap();
    let mut bytes = tiny_tiff(64, 64, false, 1);
    // StripByteCounts (279) says 10^9 bytes; the file has a few hundred.
    let at = bytes.windows(4).position(|w| w == [0x17, 0x01, 0x04, 0x00]).expect("tag 279") + 8;
    bytes[at..at + 4].copy_from_slice(&1_000_000_000u32.to_le_bytes());
    let path = write(dir.path(), "overrun.tif", &bytes);
    let e = canopus::read_raster(Path::new(&path)).unwrap_err().to_string();
    assert!(e.contains("overrun.tif") && e.contains("truncated"), "{e}");
}

#[test]
fn a_window_beyond_the_memory_cap_is_refused_and_a_small_one_reads() {
    let dir = tempfile::tempdir().unwrap();
    // 50 000 x 50 000 px Deflate, declared with one byte of data: refused at open.
    let path = write(dir.path(), "wide.tif", &tiny_tiff(50_000, 50_000, false, 8));
    let e = canopus::io::geotiff::GeoTiff::open(Path::new(&path)).err().expect("refused").to_string();
    assert!(e.contains("wide.tif") && e.contains("50000 x 50000 px"), "{e}");
    // A real image: a window read is checked against the cap, a small one passes.
    let Some(p) = common::data_file("DeepForest/OSBS_029.tif") else { return };
    let mut g = canopus::io::geotiff::GeoTiff::open(&p).unwrap();
    assert_eq!(g.read_window(10, 20, 30, 40).unwrap().width(), 30);
    let cap = canopus::io::tiff_limits::MAX_READ_BYTES;
    assert!(canopus::io::tiff_limits::check_window(&p, 1 << 20, 1 << 20, 3).is_err() && cap >= 1 << 30);
}

#[test]
fn a_las_header_claiming_billions_of_points_is_an_error_not_an_abort() {
    let dir = tempfile::tempdir().unwrap();
    let huge = write(dir.path(), "huge.las", &tiny_las(4_000_000_000, 0));
    let e = canopus::read_cloud(Path::new(&huge)).unwrap_err().to_string();
    assert!(e.contains("huge.las") && e.contains("4000000000 points") && e.contains("GiB"), "{e}");
    let (code, err) = run(&["stems", &huge, "-o", dir.path().join("s.csv").to_str().unwrap()]);
    assert_eq!(code, Some(1), "{err}");
    assert!(err.contains("huge.las") && err.contains("4000000000 points"), "{err}");
    assert!(!dir.path().join("s.csv").exists());
    // Under the cap but more than the file holds: truncated, before reading.
    let short = write(dir.path(), "short.las", &tiny_las(50_000_000, 200));
    let e = canopus::read_cloud(Path::new(&short)).unwrap_err().to_string();
    assert!(e.contains("short.las") && e.contains("truncated") && e.contains("at most"), "{e}");
    // What the file holds reads: ten zero points.
    let ten = write(dir.path(), "ten.las", &tiny_las(10, 200));
    assert_eq!(canopus::read_cloud(Path::new(&ten)).unwrap().len(), 10);
}
