//! `canopus-bench matching`: timings of the matchers, printed as a table.
//!
//! 1. Thesis mode (1296 starts) on the Python peer's synthetic test (`make_icp_test.py`),
//!    and the peer `icp2d_grid.py` on the same files in the same run, when the peers' venv
//!    exists; otherwise on a synthetic scan only.
//! 2. A 1 km2 synthetic world (Poisson trees, map noise): index build time and bytes per
//!    tree; global fix time and consensus fix time over random poses (30 % missed and 30 %
//!    false stems).

use std::path::{Path, PathBuf};
use std::process::Command;
use std::time::Instant;

use clap::Args;
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;

use canopus::io::maps::{read_constellation, read_stems};
use canopus::matching::synth::{self, PointScanParams};
use canopus::matching::{GlobalIndex, Localizer, MatchParams, Mode, Prior, Status};
use canopus::{Error, Result};

/// Which parts of the benchmark run.
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub enum Part {
    /// Everything.
    All,
    /// Thesis mode against the Python peer only.
    Thesis,
    /// The 1 km2 world only (index, global and consensus fixes).
    World,
}

/// Arguments of `canopus-bench matching`.
#[derive(Debug, Args)]
pub struct BenchArgs {
    /// Folder of the Python peers (with `.venv` made by its `setup.sh`).
    #[arg(long, default_value = concat!(env!("CARGO_MANIFEST_DIR"), "/../shared/peers"))]
    pub peers: PathBuf,
    /// Random poses for the global and consensus timings.
    #[arg(long, default_value_t = 200)]
    pub poses: usize,
    /// Trees per hectare of the 1 km2 world.
    #[arg(long, default_value_t = 350.0)]
    pub density: f64,
    /// Map noise per axis, metres.
    #[arg(long, default_value_t = 0.3)]
    pub map_sigma: f64,
    /// Scan radius of the 1 km2 world's poses, metres (repeat for several).
    #[arg(long, default_values_t = [15.0])]
    pub radius: Vec<f64>,
    /// Repetitions of the thesis-mode fix (the median is reported).
    #[arg(long, default_value_t = 21)]
    pub reps: usize,
    /// Which parts run.
    #[arg(long, value_enum, default_value_t = Part::All)]
    pub part: Part,
    /// Random seed.
    #[arg(long, default_value_t = 1)]
    pub seed: u64,
}

fn median(mut v: Vec<f64>) -> f64 {
    if v.is_empty() {
        return f64::NAN;
    }
    v.sort_by(f64::total_cmp);
    v[v.len() / 2]
}

fn row(name: &str, value: String, note: &str) {
    println!("| {name:<34} | {value:>14} | {note} |");
}

/// Runs the command.
pub fn run(a: BenchArgs) -> Result<()> {
    println!("| measurement                        |          value | note |");
    println!("|---|---|---|");
    if a.part != Part::World {
        thesis_vs_peer(&a)?;
    }
    if a.part != Part::Thesis {
        world_benches(&a);
    }
    Ok(())
}

fn peer_python(peers: &Path) -> Option<PathBuf> {
    let venv = std::env::var_os("PEERS_VENV").map(PathBuf::from).unwrap_or_else(|| peers.join(".venv"));
    let py = venv.join("bin/python");
    py.exists().then_some(py)
}

fn thesis_vs_peer(a: &BenchArgs) -> Result<()> {
    let Some(py) = peer_python(&a.peers) else {
        row("thesis fix (peer input)", "skipped".into(), "no peer venv: run setup.sh in the peers folder");
        return Ok(());
    };
    let dir = tempfile_dir()?;
    let out = Command::new(&py)
        .arg(a.peers.join("make_icp_test.py"))
        .args(["--outdir", dir.to_str().unwrap_or("."), "--seed", &a.seed.to_string()])
        .output()
        .map_err(|e| Error::io(&py, e))?;
    if !out.status.success() {
        return Err(Error::Invalid(format!("make_icp_test.py failed: {}", String::from_utf8_lossy(&out.stderr))));
    }
    let truth: serde_json::Value = serde_json::from_str(
        &std::fs::read_to_string(dir.join("truth.json")).map_err(|e| Error::io(dir.join("truth.json"), e))?,
    )
    .map_err(|e| Error::format(dir.join("truth.json"), e.to_string()))?;
    let pr = [truth["prior"][0].as_f64().unwrap_or(0.0), truth["prior"][1].as_f64().unwrap_or(0.0)];
    let te = [truth["easting"].as_f64().unwrap_or(0.0), truth["northing"].as_f64().unwrap_or(0.0)];
    // Ours: read + build + match, like the peer's elapsed_s; median of `reps` runs.
    let (mut ms, mut cpu_ms, mut read_ms) = (Vec::new(), Vec::new(), Vec::new());
    let p = MatchParams { mode: Mode::Thesis, ..MatchParams::default() };
    let prior = Prior::new(pr[0], pr[1], Some(0.0));
    let mut fix = None;
    for _ in 0..a.reps.max(1) {
        let (t0, c0) = (Instant::now(), super::usage::thread_cpu_secs());
        let map = read_constellation(&dir.join("MAP.csv"))?;
        let stems = read_stems(&dir.join("LOCAL.csv"))?;
        read_ms.push((super::usage::thread_cpu_secs() - c0) * 1e3);
        let f = Localizer::new(&map, &p)?.localize(&stems, Some(&prior));
        ms.push(t0.elapsed().as_secs_f64() * 1e3);
        cpu_ms.push((super::usage::thread_cpu_secs() - c0) * 1e3);
        fix = Some(f);
    }
    let f = fix.expect("ran");
    let ours = median(ms);
    let matcher = matcher_only(&dir, &p, &prior, a.reps.max(1))?;
    let m = &matcher.fix;
    if (m.easting, m.northing, m.heading_deg, m.rmse_m, &m.inliers)
        != (f.easting, f.northing, f.heading_deg, f.rmse_m, &f.inliers)
    {
        return Err(Error::Invalid("thesis fix of a reused Localizer differs from a fresh one".into()));
    }
    let peer = Command::new(&py)
        .arg(a.peers.join("icp2d_grid.py"))
        .arg(dir.join("MAP.csv"))
        .arg(dir.join("LOCAL.csv"))
        .args(["--prior", &pr[0].to_string(), &pr[1].to_string()])
        .output()
        .map_err(|e| Error::io(&py, e))?;
    let text = String::from_utf8_lossy(&peer.stdout);
    let peer_s = text.lines().find_map(|l| l.strip_prefix("elapsed_s=")).and_then(|v| v.trim().parse::<f64>().ok());
    let peer_json: Option<serde_json::Value> = text.lines().next().and_then(|l| serde_json::from_str(l).ok());
    let err = f.pose().map_or(f64::NAN, |p| (p.e - te[0]).hypot(p.n - te[1]));
    let (cpu, read) = (median(cpu_ms), median(read_ms));
    row(
        "thesis fix, 1296 starts (read+match)",
        format!("{ours:.2} ms"),
        &format!(
            "wall, median of {}; cpu {:.2} ms; error {err:.3} m; fix {:.6} {:.6} {:.6} deg, rmse {:.6} m, {} matched",
            a.reps.max(1),
            cpu,
            f.easting.unwrap_or(f64::NAN),
            f.northing.unwrap_or(f64::NAN),
            f.heading_deg.unwrap_or(f64::NAN),
            f.rmse_m.unwrap_or(f64::NAN),
            f.matched
        ),
    );
    row(
        "thesis fix, matcher only (cpu)",
        format!("{:.2} ms", median(matcher.cpu.clone())),
        &format!(
            "per fix, Localizer built once and reused, median of {}; wall {:.2} ms; reading the CSVs {read:.2} ms \
             cpu = {:.0} % of read+build+match",
            matcher.cpu.len(),
            median(matcher.wall.clone()),
            100.0 * read / cpu
        ),
    );
    if let (Some(s), Some(j)) = (peer_s, peer_json) {
        let pe = (j["easting"].as_f64().unwrap_or(f64::NAN) - te[0])
            .hypot(j["northing"].as_f64().unwrap_or(f64::NAN) - te[1]);
        row(
            "python peer icp2d_grid.py",
            format!("{:.2} ms", s * 1e3),
            &format!("1 run; error {pe:.3} m, {} starts", j["n_starts"]),
        );
        row(
            "speed-up vs peer",
            format!("{:.0}x", s * 1e3 / ours),
            &format!("same input, same run; wall vs wall (read+build+match); {:.0}x on our cpu", s * 1e3 / cpu),
        );
    } else {
        row("python peer icp2d_grid.py", "failed".into(), &String::from_utf8_lossy(&peer.stderr));
    }
    let _ = std::fs::remove_dir_all(&dir);
    Ok(())
}

/// Thesis fixes of one reused [`Localizer`] (map read and indexed once, one warm-up fix).
fn matcher_only(dir: &Path, p: &MatchParams, prior: &Prior, reps: usize) -> Result<MatcherTimes> {
    let map = read_constellation(&dir.join("MAP.csv"))?;
    let stems = read_stems(&dir.join("LOCAL.csv"))?;
    let loc = Localizer::new(&map, p)?;
    let fix = loc.localize(&stems, Some(prior));
    let mut t = Times::default();
    for _ in 0..reps {
        t.time(|| loc.localize(&stems, Some(prior)));
    }
    Ok(MatcherTimes { fix, wall: t.wall, cpu: t.cpu })
}

/// The result of [`matcher_only`].
struct MatcherTimes {
    fix: canopus::matching::Fix,
    wall: Vec<f64>,
    cpu: Vec<f64>,
}

fn tempfile_dir() -> Result<PathBuf> {
    let d = std::env::temp_dir().join(format!("canopus-bench-{}", std::process::id()));
    std::fs::create_dir_all(&d).map_err(|e| Error::io(&d, e))?;
    Ok(d)
}

fn world_benches(a: &BenchArgs) {
    let mut rng = ChaCha8Rng::seed_from_u64(a.seed);
    let w = synth::world([1000.0, 1000.0], a.density, a.map_sigma, &mut rng);
    let p = MatchParams::default();
    let pts: Vec<[f64; 2]> = w.map.trees.iter().map(|t| [t.easting, t.northing]).collect();
    let t0 = Instant::now();
    let idx = GlobalIndex::build(&pts, 0, &p.global.index);
    let build_ms = t0.elapsed().as_secs_f64() * 1e3;
    row("1 km2 world", format!("{} trees", pts.len()), &format!("{} trees/ha, map sigma {} m", a.density, a.map_sigma));
    row("index build", format!("{build_ms:.0} ms"), &format!("{} quads", idx.quads.len()));
    row(
        "index bytes per tree",
        format!("{:.1} B", idx.bytes() as f64 / pts.len() as f64),
        &format!("{} bytes total (file = RAM payload)", idx.bytes()),
    );
    let loc = Localizer::from_index(idx, &p).expect("the default parameters are valid");
    for &radius in &a.radius {
        poses_bench(a, &w, &loc, radius, &mut rng);
    }
}

/// Per-fix wall and CPU times, milliseconds.
#[derive(Default)]
struct Times {
    wall: Vec<f64>,
    cpu: Vec<f64>,
}

impl Times {
    fn time<T>(&mut self, f: impl FnOnce() -> T) -> T {
        let (t0, c0) = (Instant::now(), super::usage::thread_cpu_secs());
        let v = f();
        self.wall.push(t0.elapsed().as_secs_f64() * 1e3);
        self.cpu.push((super::usage::thread_cpu_secs() - c0) * 1e3);
        v
    }
    fn summary(&self) -> String {
        let mean = |v: &[f64]| v.iter().sum::<f64>() / v.len().max(1) as f64;
        let max = |v: &[f64]| v.iter().copied().fold(0.0, f64::max);
        format!(
            "wall mean {:.2} max {:.1} ms; cpu median {:.2} mean {:.2} ms",
            mean(&self.wall),
            max(&self.wall),
            median(self.cpu.clone()),
            mean(&self.cpu)
        )
    }
}

fn poses_bench(a: &BenchArgs, w: &synth::PointWorld, loc: &Localizer, radius: f64, rng: &mut ChaCha8Rng) {
    let sp = PointScanParams { radius_m: radius, ..PointScanParams::default() };
    let (mut g, mut c) = (Times::default(), Times::default());
    let (mut g_ok, mut g_wrong, mut c_ok, mut n) = (0, 0, 0, 0);
    while n < a.poses {
        let pose = synth::random_pose(w, 20.0, rng);
        let s = synth::scan(w, pose, &sp, rng);
        if s.stems.stems.len() < 8 {
            continue;
        }
        n += 1;
        let f = g.time(|| loc.localize(&s.stems, None));
        let e = f.pose().map_or(f64::NAN, |p| p.distance(&pose));
        g_ok += usize::from(f.status == Status::Fix && e < 2.0);
        g_wrong += usize::from(f.status == Status::Fix && e >= 2.0);
        let prior = Prior::new(pose.e + 8.0, pose.n - 5.0, None);
        let f = c.time(|| loc.localize(&s.stems, Some(&prior)));
        c_ok += usize::from(f.status == Status::Fix && f.pose().is_some_and(|p| p.distance(&pose) < 1.0));
    }
    row(
        &format!("global fix, 1 km2, r {radius} m (median)"),
        format!("{:.2} ms", median(g.wall.clone())),
        &format!("{}; {g_ok}/{n} correct (<2 m), {g_wrong} wrong fixes, {} no fix", g.summary(), n - g_ok - g_wrong),
    );
    row(
        &format!("consensus fix, 35 m box, r {radius} m"),
        format!("{:.2} ms", median(c.wall.clone())),
        &format!("{}; {c_ok}/{n} within 1 m", c.summary()),
    );
}
