//! `canopus-bench crowns`: speed and peak memory of the overhead pipeline on real and
//! generated images, side by side with the scikit-image peer in the same run.

use std::path::{Path, PathBuf};
use std::process::Command;
use std::time::Instant;

use clap::Args;

use canopus::error::{Error, Result};
use canopus::geo::GeoRef;
use canopus::io::geotiff::read_raster;
use canopus::raster::Grid;

/// Arguments of `canopus-bench crowns`.
#[derive(Debug, Args)]
pub struct BenchCrownsArgs {
    /// The real-data folder (../shared/data).
    #[arg(long, default_value = "../shared/data")]
    pub data: PathBuf,
    /// The peers folder with its venv (../shared/peers); the peer is skipped if absent.
    #[arg(long, default_value = "../shared/peers")]
    pub peers: PathBuf,
    /// Also run a 20000 x 20000 image (tiled; about 1.2 GB of pixels).
    #[arg(long)]
    pub big: bool,
    /// Side of the generated image, pixels.
    #[arg(long, default_value_t = 5000)]
    pub size: usize,
    /// The peer's Python; default: the venv that ../shared/peers/setup.sh makes (beside it,
    /// in $PEERS_VENV, or in the temporary folder when the peers folder is read-only).
    #[arg(long)]
    pub python: Option<PathBuf>,
    /// Keep the generated images in this folder and reuse them on the next run.
    #[arg(long)]
    pub keep: Option<PathBuf>,
    /// A crown preset (JSON) for canopus's side.
    #[arg(long)]
    pub params: Option<PathBuf>,
}

/// One measured run.
struct Run {
    seconds: f64,
    peak_mb: f64,
    trees: usize,
    /// canopus only: milliseconds per pipeline stage (`--stats`'s `stage_ms:` line).
    stages: Vec<(String, f64)>,
}

/// Runs the crown benchmark and prints a table.
pub fn run(a: BenchCrownsArgs) -> Result<()> {
    bench_crowns(a)
}

fn bench_crowns(a: BenchCrownsArgs) -> Result<()> {
    let osbs = a.data.join("DeepForest/OSBS_029.tif");
    if !osbs.is_file() {
        return Err(Error::format(&osbs, "benchmark input missing (pass --data DIR)"));
    }
    let tmp = tempdir()?;
    let images = match &a.keep {
        Some(d) => {
            std::fs::create_dir_all(d).map_err(|e| Error::io(d, e))?;
            d.clone()
        }
        None => tmp.clone(),
    };
    let mut cases = vec![("OSBS_029 400x400".to_string(), osbs.clone())];
    let mut sizes = vec![a.size];
    if a.big {
        sizes.push(20000);
    }
    for size in sizes {
        let img = images.join(format!("tiled_{size}.tif"));
        if !img.is_file() {
            eprintln!("bench: writing a {size}x{size} image tiled from OSBS_029 ...");
            tile_image(&osbs, size, &img)?;
        }
        cases.push((format!("OSBS tiled {size}x{size}"), img));
    }
    let python = a.python.clone().unwrap_or_else(|| peer_python(&a.peers));
    let peer = a.peers.join("crowns_skimage.py");
    let have_peer = python.is_file() && peer.is_file();
    if !have_peer {
        eprintln!("bench: peer venv not found in {} (run its setup.sh); peer column skipped", a.peers.display());
    }
    let threads = rayon::current_num_threads();
    println!(
        "{:<24} {:>6} {:>9} {:>7} {:>7} {:>6} | {:>9} {:>7} {:>6} | {:>8} {:>7} {:>6} {:>7} {:>7}",
        "image",
        "Mpx",
        "1-thr s",
        "Mpx/s",
        "peakMB",
        "trees",
        format!("{threads}-thr s"),
        "peakMB",
        "trees",
        "peer s",
        "peer MB",
        "trees",
        "x 1-thr",
        format!("x {threads}-thr")
    );
    let mut breakdowns = Vec::new();
    for (name, path) in &cases {
        let mpx = mpx(path)?;
        let one = run_ours(path, &tmp, a.params.as_deref(), 1)?;
        breakdowns.push((name.clone(), mpx, one.stages.clone()));
        let all = run_ours(path, &tmp, a.params.as_deref(), threads)?;
        let theirs = if have_peer && mpx <= 30.0 { Some(run_peer(&python, &peer, path, &tmp)?) } else { None };
        let (ps, pm, pt, r1, rn) = match &theirs {
            Some(t) => (
                format!("{:.3}", t.seconds),
                format!("{:.0}", t.peak_mb),
                t.trees.to_string(),
                format!("{:.1}x", t.seconds / one.seconds),
                format!("{:.1}x", t.seconds / all.seconds),
            ),
            None => ("-".into(), "-".into(), "-".into(), "-".into(), "-".into()),
        };
        println!(
            "{name:<24} {mpx:>6.2} {:>9.3} {:>7.2} {:>7.0} {:>6} | {:>9.3} {:>7.0} {:>6} | {ps:>8} {pm:>7} {pt:>6} {r1:>7} {rn:>7}",
            one.seconds,
            mpx / one.seconds,
            one.peak_mb,
            one.trees,
            all.seconds,
            all.peak_mb,
            all.trees
        );
    }
    println!(
        "canopus: whole process (read, pipeline, write CSV), wall clock, with `--threads 1` and with one thread per \
         core (tiles in parallel); peer: its own elapsed_s (after imports), single-threaded; x = peer s / canopus s."
    );
    for (name, mpx, stages) in &breakdowns {
        print_stage_breakdown(name, *mpx, stages);
    }
    let _ = std::fs::remove_dir_all(&tmp);
    Ok(())
}

/// One line per stage of a single-threaded run: milliseconds, nanoseconds per input pixel and
/// share of the pipeline's time.
fn print_stage_breakdown(name: &str, mpx: f64, stages: &[(String, f64)]) {
    let total: f64 = stages.iter().map(|s| s.1).sum();
    if stages.is_empty() || total <= 0.0 {
        return;
    }
    println!("{name}, 1 thread, by stage (summed over tiles; overlaps included):");
    for (stage, ms) in stages {
        println!("  {stage:<12} {ms:>9.1} ms {:>7.1} ns/px {:>5.1} %", ms / mpx, 100.0 * ms / total);
    }
    println!("  {:<12} {total:>9.1} ms {:>7.1} ns/px", "all stages", total / mpx);
}

/// Where `setup.sh` puts the peers' venv: beside the script, `$PEERS_VENV`, or the temporary
/// folder's `canopus-peers-venv` (when the peers folder is read-only).
pub(crate) fn peer_python(peers: &Path) -> PathBuf {
    let candidates = [
        Some(peers.join(".venv")),
        std::env::var_os("PEERS_VENV").map(PathBuf::from),
        Some(std::env::temp_dir().join("canopus-peers-venv")),
    ];
    let python = |d: &PathBuf| d.join("bin/python");
    candidates.iter().flatten().map(python).find(|p| p.is_file()).unwrap_or_else(|| python(&peers.join(".venv")))
}

fn tempdir() -> Result<PathBuf> {
    let d = std::env::temp_dir().join(format!("canopus-bench-{}", std::process::id()));
    std::fs::create_dir_all(&d).map_err(|e| Error::io(&d, e))?;
    Ok(d)
}

fn mpx(path: &Path) -> Result<f64> {
    let t = canopus::io::geotiff::GeoTiff::open(path)?;
    Ok((t.width * t.height) as f64 / 1e6)
}

/// Writes a `size x size` RGB GeoTIFF made by repeating (mirrored) the source image.
fn tile_image(src: &Path, size: usize, out: &Path) -> Result<()> {
    let r = read_raster(src)?;
    let (w, h) = (r.width(), r.height());
    let mirror = |i: usize, n: usize| {
        let k = i % (2 * n);
        if k < n {
            k
        } else {
            2 * n - 1 - k
        }
    };
    let mut data = Vec::with_capacity(size * size);
    for y in 0..size {
        let sy = mirror(y, h);
        for x in 0..size {
            let i = sy * w + mirror(x, w);
            data.push([0, 1, 2].map(|b| r.bands[b].data[i] as u8));
        }
    }
    let t = r.georef.transform;
    let georef = GeoRef::new(t, r.georef.crs, size, size);
    canopus::io::geotiff_write::write_rgb8(out, &Grid::from_vec(size, size, data), &georef)
}

fn run_ours(img: &Path, tmp: &Path, params: Option<&Path>, threads: usize) -> Result<Run> {
    let exe = super::canopus_exe()?;
    let out = tmp.join("ours.csv");
    let t0 = Instant::now();
    let mut cmd = Command::new(exe);
    cmd.arg("crowns").arg(img).arg("-o").arg(&out).arg("--stats").arg("--threads").arg(threads.to_string());
    if let Some(p) = params {
        cmd.arg("--params").arg(p);
    }
    let o = cmd.output().map_err(|e| Error::io("canopus", e))?;
    let seconds = t0.elapsed().as_secs_f64();
    let text = String::from_utf8_lossy(&o.stdout).to_string();
    if !o.status.success() {
        return Err(Error::Invalid(format!("canopus crowns failed: {}", String::from_utf8_lossy(&o.stderr))));
    }
    let stages = text
        .lines()
        .find_map(|l| l.strip_prefix("stage_ms:"))
        .map(canopus::overhead::StageTimes::parse_key_values)
        .unwrap_or_default();
    Ok(Run {
        seconds,
        peak_mb: field(&text, "peak_rss_mb").unwrap_or(0.0),
        trees: field(&text, "trees").unwrap_or(0.0) as usize,
        stages,
    })
}

fn run_peer(python: &Path, script: &Path, img: &Path, tmp: &Path) -> Result<Run> {
    let out = tmp.join("peer.csv");
    let o = Command::new("/usr/bin/time")
        .arg("-f")
        .arg("peak_kb=%M")
        .arg(python)
        .arg(script)
        .arg(img)
        .arg("--out")
        .arg(&out)
        .output()
        .map_err(|e| Error::io(python, e))?;
    let (so, se) = (String::from_utf8_lossy(&o.stdout), String::from_utf8_lossy(&o.stderr));
    let seconds = field(&so, "elapsed_s").ok_or_else(|| Error::Invalid(format!("peer printed no elapsed_s: {se}")))?;
    let peak_mb = field(&se, "peak_kb").unwrap_or(0.0) / 1024.0;
    let trees = std::fs::read_to_string(&out).map(|s| s.lines().count().saturating_sub(1)).unwrap_or(0);
    Ok(Run { seconds, peak_mb, trees, stages: Vec::new() })
}

/// The number after `key=` on the last line holding it.
fn field(text: &str, key: &str) -> Option<f64> {
    let pat = format!("{key}=");
    text.lines()
        .rev()
        .find_map(|l| l.split_whitespace().find_map(|w| w.strip_prefix(&pat)).and_then(|v| v.parse().ok()))
}
