//! Constellation maps (CSV, GeoJSON, GeoPackage, chosen by the first byte) and stem CSVs.
#![no_main]
use libfuzzer_sys::fuzz_target;
use std::path::Path;

fuzz_target!(|data: &[u8]| {
    let name = match data.first().map(|b| b % 3) {
        Some(0) => "fuzz.csv",
        Some(1) => "fuzz.geojson",
        _ => "fuzz.gpkg",
    };
    let _ = canopus::io::maps::read_constellation_bytes(Path::new(name), data);
    let _ = canopus::io::maps::read_stems_bytes(Path::new("fuzz.csv"), data);
});
