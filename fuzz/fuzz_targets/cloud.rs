//! Point cloud readers: LAS/LAZ and PLY by content, text clouds by extension (chosen by the
//! first byte so the same input also reaches the text parser). libFuzzer's panic hook reports
//! a panic inside the `laz` decoder too, which the reader turns into an error on real input.
#![no_main]
use libfuzzer_sys::fuzz_target;

fuzz_target!(|data: &[u8]| {
    let name = match data.first() {
        Some(b) if b % 2 == 0 => "fuzz.xyz",
        _ => "fuzz.laz",
    };
    let opts = canopus::io::cloud::ReadOptions::default();
    let _ = canopus::io::cloud::read_cloud_bytes(std::path::Path::new(name), data.to_vec(), &opts);
});
