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

/// The kept cloud input `file` is an error that says `says`.
fn assert_cloud_error(file: &str, says: &str) {
    let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/fixtures/fuzz").join(file);
    let e = read_with("cloud", &path).unwrap_err();
    assert!(e.contains(says), "{file}: {e}");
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
    assert_cloud_error("cloud-laz-chunk-count.laz", "corrupt LAZ chunk table: 3928802138 chunks");
}

#[test]
fn a_laz_layer_declaring_gigabytes_is_refused() {
    assert_cloud_error("cloud-laz-layer-size.laz", "corrupt LAZ chunk: a layer of 3123263698 bytes");
}

#[test]
fn a_laz_with_long_records_is_decoded_in_bounded_chunks() {
    assert_cloud_error("cloud-laz-record-length.laz", "point data unreadable after 0 of 2621474 points");
}

#[test]
fn a_laz_whose_gps_times_switch_sequence_without_end_is_an_error_not_a_stack_overflow() {
    assert_cloud_error("cloud-laz-gps-switches.laz", "repeated sequence switches");
}

#[test]
fn a_laz_whose_laszip_record_lists_no_items_is_an_error() {
    assert_cloud_error("cloud-laz-no-items.laz", "the LAS/LAZ decoder failed");
}

#[test]
fn a_las_whose_extended_vlr_declares_more_than_the_file_is_refused() {
    assert_cloud_error("cloud-las-evlr-length.laz", "corrupt LAS header: an extended VLR of");
}

#[test]
fn a_laz_chunk_declaring_a_huge_extra_bytes_layer_is_read_without_allocating_it() {
    // Before the fix the decoder zeroed the declared 4 GiB, then failed to fill it.
    assert_cloud_error("cloud-laz-extra-layer-size.laz", "a compressed layer is shorter than its declared size");
}
