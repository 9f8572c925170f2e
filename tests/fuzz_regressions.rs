//! Every input a fuzz target (`scripts/fuzz.sh`) found to crash, kept in tests/fixtures/fuzz
//! and named `<target>-<what>.<ext>`: its reader now returns, and an error names the file.
//! Before its fix, each made the reader allocate what its header declared: an abort, or
//! gigabytes and seconds for a file of a few hundred bytes.

use std::path::Path;

fn read_with(target: &str, path: &Path) -> Result<(), String> {
    let bytes = std::fs::read(path).unwrap();
    let r = match target {
        "cloud" => canopus::io::cloud::read_cloud_bytes(path, bytes, &Default::default()).map(|_| ()),
        "geotiff" => canopus::io::geotiff::read_raster_bytes(path, bytes).map(|_| ()),
        "maps" => canopus::io::maps::read_constellation_bytes(path, &bytes).map(|_| ()),
        "index" => {
            canopus::matching::GlobalIndex::from_bytes(&bytes).map(|_| ()).map_err(|e| canopus::Error::format(path, e))
        }
        other => panic!("{}: no reader for target '{other}'", path.display()),
    };
    r.map_err(|e| e.to_string())
}

#[test]
fn every_kept_crash_input_returns_with_its_file_named() {
    let dir = Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/fixtures/fuzz");
    let mut n = 0;
    for e in std::fs::read_dir(&dir).unwrap() {
        let path = e.unwrap().path();
        let name = path.file_name().unwrap().to_str().unwrap().to_string();
        let target = name.split('-').next().unwrap();
        if let Err(e) = read_with(target, &path) {
            assert!(e.contains(&name), "{name}: {e}");
        }
        n += 1;
    }
    assert!(n >= 1, "no kept inputs in {}", dir.display());
}

#[test]
fn a_laz_chunk_table_declaring_billions_of_chunks_is_refused() {
    let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/fixtures/fuzz/cloud-laz-chunk-count.laz");
    let e = read_with("cloud", &path).unwrap_err();
    assert!(e.contains("corrupt LAZ chunk table") && e.contains("3928802138 chunks"), "{e}");
}

#[test]
fn a_laz_layer_declaring_gigabytes_is_refused() {
    let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/fixtures/fuzz/cloud-laz-layer-size.laz");
    let e = read_with("cloud", &path).unwrap_err();
    assert!(e.contains("corrupt LAZ chunk: a layer of 3123263698 bytes"), "{e}");
}

#[test]
fn a_laz_with_long_records_is_decoded_in_bounded_chunks() {
    let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/fixtures/fuzz/cloud-laz-record-length.laz");
    let e = read_with("cloud", &path).unwrap_err();
    assert!(e.contains("point data unreadable after 0 of 2621474 points"), "{e}");
}

#[test]
fn a_laz_whose_gps_times_switch_sequence_without_end_is_an_error_not_a_stack_overflow() {
    let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/fixtures/fuzz/cloud-laz-gps-switches.laz");
    let e = read_with("cloud", &path).unwrap_err();
    assert!(e.contains("repeated sequence switches"), "{e}");
}

#[test]
fn a_laz_whose_laszip_record_lists_no_items_is_an_error() {
    let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/fixtures/fuzz/cloud-laz-no-items.laz");
    let e = read_with("cloud", &path).unwrap_err();
    assert!(e.contains("the LAS/LAZ decoder failed"), "{e}");
}

#[test]
fn a_las_whose_extended_vlr_declares_more_than_the_file_is_refused() {
    let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/fixtures/fuzz/cloud-las-evlr-length.laz");
    let e = read_with("cloud", &path).unwrap_err();
    assert!(e.contains("corrupt LAS header: an extended VLR of"), "{e}");
}

#[test]
fn a_laz_chunk_declaring_a_huge_extra_bytes_layer_is_read_without_allocating_it() {
    // Before the fix the decoder zeroed the declared 4 GiB, then failed to fill it.
    let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/fixtures/fuzz/cloud-laz-extra-layer-size.laz");
    let e = read_with("cloud", &path).unwrap_err();
    assert!(e.contains("a compressed layer is shorter than its declared size"), "{e}");
}
