//! Every preset shipped in presets parses (no unknown keys) and differs from the defaults.

use canopus::overhead::CrownParams;

#[test]
fn shipped_crown_presets_load() {
    let dir = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("presets");
    let mut n = 0;
    for e in std::fs::read_dir(&dir).unwrap() {
        let p = e.unwrap().path();
        if p.file_name().unwrap().to_str().unwrap().starts_with("crowns") {
            let c: CrownParams = canopus::params::load(Some(&p)).unwrap();
            assert_ne!(c, CrownParams::default(), "{} equals the defaults", p.display());
            c.validate().unwrap_or_else(|e| panic!("{}: {e}", p.display()));
            n += 1;
        }
    }
    assert!(n >= 1);
}

mod common;

use canopus::lidar::StemParams;
use canopus::matching::MatchParams;
use canopus::params::{load_stage, stage_from_json};

fn basic() -> std::path::PathBuf {
    std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("presets/basic.json")
}

/// presets/basic.json holds the knobs worth touching at their defaults: each section loads
/// and equals its stage's defaults (a changed default that the file does not follow fails).
#[test]
fn the_basic_preset_holds_the_defaults_of_every_stage() {
    let c: CrownParams = load_stage(Some(&basic()), "crowns").unwrap();
    assert_eq!(c, CrownParams::default());
    let s: StemParams = load_stage(Some(&basic()), "stems").unwrap();
    assert_eq!(s, StemParams::default());
    let m: MatchParams = load_stage(Some(&basic()), "matching").unwrap();
    assert_eq!(m, MatchParams::default());
}

#[test]
fn a_combined_preset_gives_each_stage_its_section_and_names_a_bad_key() {
    let text = r#"{"crowns": {"green": {"threshold": 20.0}}, "matching": {"search_box_m": 50.0}}"#;
    let c: CrownParams = stage_from_json(text, "crowns").unwrap();
    assert_eq!(c.green.threshold, 20.0);
    let m: MatchParams = stage_from_json(text, "matching").unwrap();
    assert_eq!(m.search_box_m, 50.0);
    // No stems section: the stem defaults.
    let s: StemParams = stage_from_json(text, "stems").unwrap();
    assert_eq!(s, StemParams::default());
    // A bare stage file still loads as that stage.
    let bare: MatchParams = stage_from_json(r#"{"search_box_m": 20.0}"#, "matching").unwrap();
    assert_eq!(bare.search_box_m, 20.0);
    let e = stage_from_json::<MatchParams>(r#"{"matching": {"serch_box_m": 1.0}}"#, "matching").unwrap_err();
    assert!(e.contains("section matching") && e.contains("serch_box_m"), "{e}");
}

/// The CLI takes the combined preset: `crowns --params presets/basic.json` on OSBS_029 writes
/// the same map as the defaults, and a preset with a misspelt key is refused with the file named.
#[test]
fn the_cli_reads_its_section_of_a_combined_preset() {
    let Some(tif) = common::data_file("DeepForest/OSBS_029.tif") else { return };
    let dir = tempfile::tempdir().unwrap();
    let (a, b) = (dir.path().join("default.csv"), dir.path().join("basic.csv"));
    let ok = common::canopus().args(["crowns"]).arg(&tif).arg("-o").arg(&a).output().unwrap();
    assert!(ok.status.success(), "{}", String::from_utf8_lossy(&ok.stderr));
    let ok =
        common::canopus().args(["crowns"]).arg(&tif).arg("-o").arg(&b).arg("--params").arg(basic()).output().unwrap();
    assert!(ok.status.success(), "{}", String::from_utf8_lossy(&ok.stderr));
    assert_eq!(std::fs::read(&a).unwrap(), std::fs::read(&b).unwrap());
    let bad = dir.path().join("bad.json");
    std::fs::write(&bad, r#"{"crowns": {"gren": {}}}"#).unwrap();
    let out =
        common::canopus().args(["crowns"]).arg(&tif).arg("-o").arg(&b).arg("--params").arg(&bad).output().unwrap();
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(!out.status.success() && err.contains("bad.json") && err.contains("gren"), "{err}");
}

/// The crown pipeline checks its parameters itself: a negative blur from a preset stops
/// `canopus crowns` with the field named, before the image is read.
#[test]
fn crowns_refuses_out_of_range_parameters_with_the_field_named() {
    let dir = tempfile::tempdir().unwrap();
    let bad = dir.path().join("neg.json");
    std::fs::write(&bad, r#"{"crowns": {"blur": {"sigma_m": -0.5}}}"#).unwrap();
    let out = dir.path().join("out.csv");
    let tif = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/fixtures/plot_ortho.tif");
    let run = common::canopus().args(["crowns"]).arg(&tif).arg("-o").arg(&out).arg("--params").arg(&bad).output();
    let run = run.unwrap();
    let err = String::from_utf8_lossy(&run.stderr);
    assert!(!run.status.success() && err.contains("blur.sigma_m"), "{err}");
    assert!(!out.exists());
    let p = CrownParams { blur: canopus::overhead::blur::BlurParams { sigma_m: f64::NAN }, ..CrownParams::default() };
    let r = canopus::read_raster(&tif).unwrap();
    let e = canopus::crowns(canopus::Overhead::Raster(&r), &p, &Default::default()).unwrap_err();
    assert!(e.to_string().contains("blur.sigma_m"), "{e}");
}
