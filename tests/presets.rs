//! Every preset shipped in assets/presets parses (no unknown keys) and differs from the defaults.

use canopus::overhead::CrownParams;

#[test]
fn shipped_crown_presets_load() {
    let dir = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("assets/presets");
    let mut n = 0;
    for e in std::fs::read_dir(&dir).unwrap() {
        let p = e.unwrap().path();
        if p.file_name().unwrap().to_str().unwrap().starts_with("crowns") {
            let c: CrownParams = canopus::params::load(Some(&p)).unwrap();
            assert_ne!(c, CrownParams::default(), "{} equals the defaults", p.display());
            n += 1;
        }
    }
    assert!(n >= 1);
}
