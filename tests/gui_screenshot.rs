//! `canopus gui ... --view V --screenshot OUT.png` for all four views, under Xvfb with Mesa's
//! software GL (started here when DISPLAY is unset): each run exits 0 and writes a PNG that is
//! not one colour. With CANOPUS_SCREENSHOT_DIR set, the PNGs are also copied there (README).
#![cfg(feature = "gui")]

mod common;

use std::path::{Path, PathBuf};
use std::process::{Child, Command};
use std::time::Duration;

/// Display number used when this test starts its own Xvfb.
const DISPLAY_NUM: &str = ":97";
/// A screenshot with fewer distinct colours than this is "trivial".
const MIN_COLOURS: usize = 64;

/// Kills the Xvfb this test started.
struct Xvfb(Option<Child>);

impl Drop for Xvfb {
    fn drop(&mut self) {
        if let Some(c) = &mut self.0 {
            let _ = c.kill();
            let _ = c.wait();
        }
    }
}

/// The X display to use: $DISPLAY, or a fresh Xvfb (None when Xvfb is missing outside CI).
fn display() -> Option<(String, Xvfb)> {
    if let Ok(d) = std::env::var("DISPLAY") {
        if !d.is_empty() {
            return Some((d, Xvfb(None)));
        }
    }
    let xvfb = common::tool("Xvfb")?;
    let child = Command::new(xvfb)
        .args([DISPLAY_NUM, "-screen", "0", "1280x800x24", "-nolisten", "tcp"])
        .spawn()
        .expect("start Xvfb");
    std::thread::sleep(Duration::from_millis(1500));
    Some((DISPLAY_NUM.to_string(), Xvfb(Some(child))))
}

fn distinct_colours(png: &Path) -> usize {
    let img = image::open(png).unwrap_or_else(|e| panic!("{}: {e}", png.display())).to_rgb8();
    let mut seen = std::collections::HashSet::new();
    for p in img.pixels() {
        seen.insert(p.0);
        if seen.len() >= 4096 {
            break;
        }
    }
    seen.len()
}

fn shoot(display: &str, view: &str, files: &[(&str, PathBuf)], out: &Path) {
    let mut cmd = common::canopus();
    cmd.arg("gui");
    for (flag, p) in files {
        cmd.arg(flag).arg(p);
    }
    let status = cmd
        .args(["--view", view, "--screenshot"])
        .arg(out)
        .env("DISPLAY", display)
        .env("LIBGL_ALWAYS_SOFTWARE", "1")
        .env_remove("WAYLAND_DISPLAY")
        .status()
        .expect("run canopus gui");
    assert!(status.success(), "canopus gui --view {view} --screenshot failed: {status}");
    let n = distinct_colours(out);
    assert!(n >= MIN_COLOURS, "{view} screenshot {} has only {n} colours", out.display());
}

#[test]
fn every_view_screenshots_under_xvfb() {
    let (Some(tif), Some(laz)) =
        (common::data_file("DeepForest/OSBS_029.tif"), common::data_file("TreeLS/pine_plot.laz"))
    else {
        return;
    };
    let Some((display, _xvfb)) = display() else { return };
    let dir = tempfile::tempdir().unwrap();
    let keep = std::env::var_os("CANOPUS_SCREENSHOT_DIR").map(PathBuf::from);
    // The thesis matcher, answering as the thesis does (an estimate whatever its chance): its
    // fix shows matched pairs and the covariance ellipse.
    let thesis = dir.path().join("thesis.json");
    std::fs::write(&thesis, r#"{"matching": {"mode": "thesis", "thesis": {"max_false_alarm": 1.0}}}"#).unwrap();
    for view in ["overhead", "lidar", "matching", "simulation"] {
        let out = dir.path().join(format!("{view}.png"));
        let files = match view {
            "overhead" => vec![("--ortho", tif.clone())],
            "lidar" => vec![("--ortho", tif.clone()), ("--cloud", laz.clone())],
            "matching" => vec![("--params", thesis.clone())],
            _ => vec![],
        };
        shoot(&display, view, &files, &out);
        if let Some(k) = &keep {
            std::fs::create_dir_all(k).unwrap();
            std::fs::copy(&out, k.join(format!("{view}.png"))).unwrap();
        }
    }
}
