//! `canopus-bench stems CLOUD`: points/s per stage and end to end, peak memory, and the numpy
//! peer on the same file.
//!
//! 1. Decode CLOUD (LAZ/LAS) and time it alone.
//! 2. Time every stem stage on the decoded cloud, then `lidar::run` end to end (one thread),
//!    each the fastest of `--repeat` runs.
//! 3. Tile the cloud `tiles x tiles` at `offset_m` spacing (7 x 7 at 30 m: ~20 M points for
//!    TLS_Clip), write it as uncompressed LAS into a fresh temporary folder, decode it and time
//!    the stages again.
//! 4. Run `canopus stems` and the peer `stems_slice_fit.py` (if its venv exists) on that LAS as
//!    whole processes, and print wall times, peak memory (VmHWM / ru_maxrss) and the ratios.
//! 5. Remove the temporary folder.

use std::path::{Path, PathBuf};
use std::process::Command;
use std::time::Instant;

use clap::Args;

use canopus::io::cloud::{read_cloud_with, write_cloud, Cloud, ReadOptions};
use canopus::lidar::{self, dtm, grid, pmf, reject, slice, StemParams};
use canopus::{Error, Result};

/// Arguments of `canopus-bench stems`.
#[derive(Debug, Args)]
pub struct BenchStemsArgs {
    /// Input cloud (e.g. ../shared/data/spanner/TLS_Clip.laz).
    pub cloud: PathBuf,
    /// Tiles per side of the big cloud (0 skips it).
    #[arg(long, default_value_t = 7)]
    pub tiles: usize,
    /// Tile spacing, metres.
    #[arg(long, default_value_t = 30.0)]
    pub offset_m: f64,
    /// Folder of the Python peers (its venv: `.venv` beside the scripts, `$PEERS_VENV`, or the
    /// temporary folder's `canopus-peers-venv`, as `setup.sh` makes it).
    #[arg(long, default_value = "../shared/peers")]
    pub peers: PathBuf,
    /// Keep the tiled LAS at this path, and reuse it when it already exists (repeated runs skip
    /// the 10 s write).
    #[arg(long)]
    pub las: Option<PathBuf>,
    /// Runs of every stage; the fastest (least wall time) is printed, which on a shared machine
    /// is the closest to the cost of the code itself.
    #[arg(long, default_value_t = 3)]
    pub repeat: usize,
}

fn rate(n: usize, secs: f64) -> String {
    format!("{:>8.1} M pts/s", n as f64 / secs.max(1e-12) / 1e6)
}

/// Wall and CPU seconds of one call.
#[derive(Debug, Clone, Copy)]
struct Took {
    wall: f64,
    cpu: f64,
}

impl Took {
    fn line(&self, n: usize) -> String {
        format!("wall {:>8.4} s {} | cpu {:>8.4} s {}", self.wall, rate(n, self.wall), self.cpu, rate(n, self.cpu))
    }
}

fn timed<T>(f: impl FnOnce() -> T) -> (T, Took) {
    let (t, c) = (Instant::now(), super::usage::thread_cpu_secs());
    let v = f();
    (v, Took { wall: t.elapsed().as_secs_f64(), cpu: super::usage::thread_cpu_secs() - c })
}

/// `f` run `runs` times (at least once): the last result, and the run of least wall time (the
/// least disturbed by other processes; its CPU time is printed beside it).
fn fastest<T>(runs: usize, mut f: impl FnMut() -> T) -> (T, Took) {
    let (mut v, mut best) = timed(&mut f);
    for _ in 1..runs {
        let (w, t) = timed(&mut f);
        v = w;
        if t.wall < best.wall {
            best = t;
        }
    }
    (v, best)
}

/// Times each stage and the whole run on a decoded cloud, each the fastest of `runs`.
fn stage_table(name: &str, cloud: &Cloud, runs: usize) -> Result<()> {
    let p = StemParams::default();
    let n = cloud.len();
    let (g, t_grid) = fastest(runs, || grid::lowest_points_within(&cloud.xyz, p.ground.cell_m, cloud.xy_bounds));
    let g = g?;
    let (gc, t_pmf) = fastest(runs, || pmf::pmf_ground(&g, &p.ground.pmf));
    let (d, t_dtm) = fastest(runs, || dtm::build_dtm(&g, &cloud.xyz, &gc));
    let d = d.ok_or_else(|| Error::Invalid(format!("{name}: no ground")))?;
    let (sl, t_slice) = fastest(runs, || slice::slice_and_cluster(&cloud.xyz, &g, &d, &p.slice));
    let (cands, t_fit) = fastest(runs, || reject::candidates(&sl, None, &p.reject));
    let (st, t_all) = fastest(runs, || lidar::run(cloud, &p));
    let st = st?;
    let bh = p.slice.breast_height_m;
    let (cyl, t_cyl) =
        fastest(runs, || lidar::cylinder::cylinders(&cloud.xyz, &g, &d, &st.candidates, bh, &p.cylinder));
    let n_cyl = cyl.iter().filter(|c| c.reason.is_none()).count();
    println!(
        "{name}: {n} points, {} grid cells, {} slice points, {} candidates, {} stems",
        g.len(),
        sl.points.len(),
        cands.len(),
        st.stems.stems.len()
    );
    for (stage, t) in [
        ("grid minima", t_grid),
        ("ground (PMF)", t_pmf),
        ("DTM (Delaunay)", t_dtm),
        ("slice + cluster", t_slice),
        ("circle fits + rejections", t_fit),
        ("END TO END (lidar::run)", t_all),
    ] {
        println!("  {stage:<26} {}", t.line(n));
    }
    println!("  with fit=cylinder, adds: {n_cyl} cylinders of {} stems in {}", cyl.len(), t_cyl.line(n));
    Ok(())
}

/// The cloud repeated `k x k` times at `offset_m` spacing (attributes kept).
fn tile(c: &Cloud, k: usize, offset_m: f64) -> Cloud {
    let mut out = Cloud::empty(c.origin);
    out.crs = c.crs;
    let n = c.len() * k * k;
    out.xyz.reserve_exact(n);
    for i in 0..k {
        for j in 0..k {
            let (dx, dy) = ((i as f64 * offset_m) as f32, (j as f64 * offset_m) as f32);
            out.xyz.extend(c.xyz.iter().map(|p| [p[0] + dx, p[1] + dy, p[2]]));
            out.classification.extend_from_slice(&c.classification);
            out.return_number.extend_from_slice(&c.return_number);
            out.number_of_returns.extend_from_slice(&c.number_of_returns);
        }
    }
    out
}

/// GNU time, used to measure a child's CPU time and peak memory.
const GNU_TIME: &str = "/usr/bin/time";

/// A finished child process: wall seconds, CPU seconds (user + sys), peak RSS MB, stdout.
struct Proc {
    wall: f64,
    cpu: f64,
    peak_mb: f64,
    stdout: String,
}

/// Runs `program args` under GNU time when it exists.
fn run_process(program: &Path, args: &[&std::ffi::OsStr]) -> Result<Proc> {
    let gnu = Path::new(GNU_TIME).is_file();
    let mut cmd = if gnu { Command::new(GNU_TIME) } else { Command::new(program) };
    if gnu {
        cmd.arg("-f").arg("GNUTIME %e %U %S %M").arg(program);
    }
    cmd.args(args);
    let t = Instant::now();
    let out = cmd.output().map_err(|e| Error::Invalid(format!("cannot run {cmd:?}: {e}")))?;
    let wall = t.elapsed().as_secs_f64();
    let stderr = String::from_utf8_lossy(&out.stderr);
    if !out.status.success() {
        return Err(Error::Invalid(format!("{cmd:?} failed: {stderr}")));
    }
    let v: Vec<f64> = stderr
        .lines()
        .rfind(|l| l.starts_with("GNUTIME"))
        .map(|l| l.split_whitespace().skip(1).filter_map(|x| x.parse().ok()).collect())
        .unwrap_or_default();
    let (cpu, peak_mb) = if v.len() == 4 { (v[1] + v[2], v[3] / 1024.0) } else { (f64::NAN, f64::NAN) };
    Ok(Proc { wall, cpu, peak_mb, stdout: String::from_utf8_lossy(&out.stdout).into_owned() })
}

fn field(text: &str, key: &str) -> Option<f64> {
    text.split(|c: char| c.is_whitespace() || c == ',').find_map(|w| w.strip_prefix(key)).and_then(|v| v.parse().ok())
}

/// Whole-process comparison of `canopus stems` and the numpy peer on `las`.
fn processes(las: &Path, dir: &Path, peers: &Path) -> Result<()> {
    let exe = super::canopus_exe()?;
    let ours_csv = dir.join("ours.csv");
    let ours = run_process(&exe, &["stems".as_ref(), las.as_os_str(), "-o".as_ref(), ours_csv.as_os_str()])?;
    println!("process canopus stems: wall {:.3} s, cpu {:.3} s, peak {:.0} MB", ours.wall, ours.cpu, ours.peak_mb);
    let python = super::crowns::peer_python(peers);
    let script = peers.join("stems_slice_fit.py");
    if !python.is_file() || !script.is_file() {
        println!("peer: {} not found (run ../shared/peers/setup.sh); skipped", python.display());
        return Ok(());
    }
    let peer_csv = dir.join("peer.csv");
    let peer = run_process(&python, &[script.as_os_str(), las.as_os_str(), "--out".as_ref(), peer_csv.as_os_str()])?;
    let peer_clock = field(&peer.stdout, "elapsed_s=").unwrap_or(f64::NAN);
    println!(
        "process peer stems_slice_fit.py: wall {:.3} s ({peer_clock:.3} s by its own clock, imports excluded), cpu {:.3} s, peak {:.0} MB",
        peer.wall, peer.cpu, peer.peak_mb
    );
    println!(
        "ratio peer/ours: wall {:.2}x, cpu {:.2}x, peer-own-clock/ours-wall {:.2}x, peak memory {:.2}x",
        peer.wall / ours.wall,
        peer.cpu / ours.cpu,
        peer_clock / ours.wall,
        peer.peak_mb / ours.peak_mb
    );
    Ok(())
}

/// Runs the benchmark.
pub fn run(a: BenchStemsArgs) -> Result<()> {
    let opts = ReadOptions { gps_time: false };
    let (cloud, t_dec) = timed(|| read_cloud_with(&a.cloud, &opts));
    let cloud = cloud?;
    println!("decode {}: {}", a.cloud.display(), t_dec.line(cloud.len()));
    println!("every stage below: the fastest of {} runs (least wall time)", a.repeat.max(1));
    stage_table("small", &cloud, a.repeat)?;
    if a.tiles == 0 {
        return Ok(());
    }
    let dir = std::env::temp_dir().join(format!("canopus-bench-{}", std::process::id()));
    std::fs::create_dir_all(&dir).map_err(|e| Error::io(&dir, e))?;
    let result = big(&cloud, &a, &dir, &opts);
    let _ = std::fs::remove_dir_all(&dir);
    result
}

fn big(cloud: &Cloud, a: &BenchStemsArgs, dir: &Path, opts: &ReadOptions) -> Result<()> {
    let las = a.las.clone().unwrap_or_else(|| dir.join("tiled.las"));
    if las.is_file() && a.las.is_some() {
        println!("reusing {}", las.display());
    } else {
        let tiled = tile(cloud, a.tiles, a.offset_m);
        let (w, t_w) = timed(|| write_cloud(&las, &tiled));
        w?;
        println!("wrote {} points to {} in {:.2} s", tiled.len(), las.display(), t_w.wall);
    }
    let (big, t_dec) = timed(|| read_cloud_with(&las, opts));
    let big = big?;
    println!("decode tiled LAS: {} ({} MB of columns)", t_dec.line(big.len()), big.heap_bytes() / 1_000_000);
    stage_table("tiled", &big, a.repeat)?;
    drop(big);
    println!("bench process peak memory so far: {:.0} MB", super::usage::peak_rss_mb().unwrap_or(f64::NAN));
    processes(&las, dir, &a.peers)
}
