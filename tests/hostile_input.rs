//! Headers that declare more data than their file holds: each is an error naming the file,
//! found before anything is allocated (no out-of-memory abort), and the command that read it
//! exits 1 without writing its output.

mod common;

use common::hostile::{tiny_las, tiny_tiff};
use std::path::Path;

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
