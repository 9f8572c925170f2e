//! Point cloud readers: LAS/LAZ and PLY by content, text clouds by extension (chosen by the
//! first byte so the same input also reaches the text parser).
//!
//! The `laz` decoder panics on some corrupt headers and point data (an empty item list, say);
//! the reader catches such a panic and returns an error naming the file
//! (`tests/fuzz_regressions.rs` keeps examples). libFuzzer's panic hook aborts on every panic,
//! so this target lets a panic raised inside the `laz` crate unwind to that catch and keeps
//! the abort for every other panic. A stack overflow, which no catch stops, still ends the run
//! (vendor/laz/PATCHES.md lists the ones fixed).
#![no_main]
use libfuzzer_sys::fuzz_target;

fn panic_in_laz(info: &std::panic::PanicHookInfo) -> bool {
    info.location().is_some_and(|l| l.file().contains("vendor/laz/src/") || l.file().contains("/laz-"))
}

fn install_hook() {
    let fuzzer_hook = std::panic::take_hook();
    std::panic::set_hook(Box::new(move |info| {
        if !panic_in_laz(info) {
            fuzzer_hook(info);
        }
    }));
}

fuzz_target!(|data: &[u8]| {
    static HOOK: std::sync::Once = std::sync::Once::new();
    HOOK.call_once(install_hook);
    let name = match data.first() {
        Some(b) if b % 2 == 0 => "fuzz.xyz",
        _ => "fuzz.laz",
    };
    let opts = canopus::io::cloud::ReadOptions::default();
    let _ = canopus::io::cloud::read_cloud_bytes(std::path::Path::new(name), data.to_vec(), &opts);
});
