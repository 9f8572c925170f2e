//! Hand-label CSV files (the GUI's `X.csv`, read back by `load` and from files dropped in a
//! browser).
#![no_main]
use libfuzzer_sys::fuzz_target;

fuzz_target!(|data: &[u8]| {
    let Ok(text) = std::str::from_utf8(data) else { return };
    if let Ok(labels) = canopus::io::labels::parse(std::path::Path::new("fuzz.csv"), text) {
        let _ = canopus::io::labels::csv_text(&labels);
    }
});
