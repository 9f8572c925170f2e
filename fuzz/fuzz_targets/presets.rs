//! Presets: every stage's section of a combined preset, or a bare stage file.
#![no_main]
use canopus::params::stage_from_json;
use libfuzzer_sys::fuzz_target;

fuzz_target!(|data: &[u8]| {
    let Ok(text) = std::str::from_utf8(data) else { return };
    if let Ok(p) = stage_from_json::<canopus::CrownParams>(text, "crowns") {
        let _ = p.validate();
    }
    let _ = stage_from_json::<canopus::StemParams>(text, "stems");
    if let Ok(p) = stage_from_json::<canopus::MatchParams>(text, "matching") {
        let _ = p.validate();
    }
});
