//! `canopus index`: a map's pattern index is written, and an empty map is a clear error
//! naming the file.

mod common;
use common::canopus;

#[test]
fn index_of_a_map_is_written_and_an_empty_map_is_an_error() {
    let dir = tempfile::tempdir().unwrap();
    let map = dir.path().join("map.csv");
    let mut csv = String::from("easting,northing\n");
    for i in 0..60u32 {
        let (x, y) = ((i * 37 % 101) as f64 * 0.7, (i * 53 % 97) as f64 * 0.7);
        csv.push_str(&format!("{:.2},{:.2}\n", 400_000.0 + x, 3_000_000.0 + y));
    }
    std::fs::write(&map, csv).unwrap();
    let idx = dir.path().join("map.idx");
    let out = canopus().args(["index"]).arg(&map).arg("-o").arg(&idx).output().unwrap();
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    assert!(String::from_utf8_lossy(&out.stderr).contains("60 trees"));
    assert!(std::fs::metadata(&idx).unwrap().len() > 0);

    let empty = dir.path().join("empty.csv");
    std::fs::write(&empty, "easting,northing\n").unwrap();
    let out = canopus().args(["index"]).arg(&empty).arg("-o").arg(dir.path().join("e.idx")).output().unwrap();
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(!out.status.success() && err.contains("empty.csv"), "{err}");
}
