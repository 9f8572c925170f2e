//! The global pattern index (`.idx`).
#![no_main]
use libfuzzer_sys::fuzz_target;

fuzz_target!(|data: &[u8]| {
    let _ = canopus::matching::GlobalIndex::from_bytes(data);
});
