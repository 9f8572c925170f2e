//! Shared helpers for integration tests.
#![allow(dead_code)]

pub mod hostile;
pub mod region;

use std::path::PathBuf;

/// The real-data folder `../shared/data` beside the crate, or `None` (with a printed notice)
/// when it is absent. Under `CI=true` an absent folder is a failure, never a silent skip.
pub fn data_dir() -> Option<PathBuf> {
    let dir = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../shared/data");
    if dir.is_dir() {
        return Some(dir);
    }
    if std::env::var("CI").map(|v| v == "true").unwrap_or(false) {
        panic!("CI=true but the real-data folder {} is absent", dir.display());
    }
    eprintln!("NOTICE: {} is absent; skipping this real-data test", dir.display());
    None
}

/// A file inside the data folder, or `None` as for [`data_dir`].
pub fn data_file(rel: &str) -> Option<PathBuf> {
    let p = data_dir()?.join(rel);
    assert!(p.is_file(), "expected real-data file {} is missing", p.display());
    Some(p)
}

/// The path of an external tool (e.g. `ogrinfo`), or `None` with a notice; under `CI=true`
/// a missing tool is a failure (`.ci/run` installs them).
pub fn tool(name: &str) -> Option<PathBuf> {
    let found = std::env::var_os("PATH")
        .and_then(|paths| std::env::split_paths(&paths).map(|d| d.join(name)).find(|p| p.is_file()));
    if found.is_none() {
        if std::env::var("CI").map(|v| v == "true").unwrap_or(false) {
            panic!("CI=true but the tool {name} is not installed");
        }
        eprintln!("NOTICE: {name} is not installed; skipping the part of this test that needs it");
    }
    found
}

/// `python3` when it imports `module`, or `None` with a notice; under `CI=true` a missing
/// interpreter or module is a failure (`.ci/run` installs them in its venv).
pub fn python_with(module: &str) -> Option<PathBuf> {
    let py = tool("python3")?;
    let import = format!("import {module}");
    let ok = std::process::Command::new(&py).args(["-c", &import]).status().map(|s| s.success()).unwrap_or(false);
    if !ok {
        assert!(std::env::var("CI").as_deref() != Ok("true"), "CI=true but python3 lacks {module}");
        eprintln!("NOTICE: python3 has no {module}; skipping");
        return None;
    }
    Some(py)
}

/// The `canopus` binary built for these tests.
pub fn canopus() -> std::process::Command {
    std::process::Command::new(env!("CARGO_BIN_EXE_canopus"))
}

/// The default CHM crowns of the 40 m square whose south-west corner lies 20 m south-west of
/// the first crown of the height model `chm`, and that square `[min_e, min_n, max_e, max_n]`:
/// labels with every crown of their area labelled, for checking a mechanism (not a score).
pub fn chm_crowns_in_a_square(chm: &std::path::Path) -> (Vec<(f64, f64)>, [f64; 4]) {
    use canopus::overhead::{run, CrownParams, Source};
    let r = canopus::io::geotiff::read_raster(chm).unwrap();
    let trees = run(&r, &CrownParams { source: Source::Chm, ..CrownParams::default() }).unwrap().constellation.trees;
    let (x0, y0) = (trees[0].easting - 20.0, trees[0].northing - 20.0);
    let area = [x0, y0, x0 + 40.0, y0 + 40.0];
    let inside = trees.iter().map(|t| (t.easting, t.northing));
    (inside.filter(|&(e, n)| e >= area[0] && e < area[2] && n >= area[1] && n < area[3]).collect(), area)
}
