//! `canopus-bench synth`: time world generation, rendering and ray casting.
//!
//! Default: a 1 km x 1 km world, orthophoto + CHM at 0.33 m, a 200-pose path, and ray casts
//! of `--scans` of its poses (VLP-16), printing one line per step.

use std::time::Instant;

use clap::Args;

use canopus::matching::geom::Pose2;
use canopus::sim::output::{synthesize, SynthParams};
use canopus::sim::run::scan_to_cloud;
use canopus::sim::scan::Scene;
use canopus::{Error, Result};

/// Arguments of `canopus-bench synth`.
#[derive(Debug, Args)]
pub struct BenchSynthArgs {
    /// World side, metres.
    #[arg(long, default_value_t = 1000.0)]
    pub size_m: f64,
    /// Orthophoto GSD, metres.
    #[arg(long, default_value_t = 0.33)]
    pub gsd_m: f64,
    /// Poses of the path.
    #[arg(long, default_value_t = 200)]
    pub poses: usize,
    /// Scans to ray-cast (and write as LAZ), from the first poses of the path.
    #[arg(long, default_value_t = 20)]
    pub scans: usize,
    /// Keep the generated files in this folder (default: a temporary folder, removed).
    #[arg(long)]
    pub keep: Option<std::path::PathBuf>,
}

/// Runs the benchmark.
pub fn run(a: BenchSynthArgs) -> Result<()> {
    let dir = a
        .keep
        .clone()
        .unwrap_or_else(|| std::env::temp_dir().join(format!("canopus-bench-synth-{}", std::process::id())));
    let mut p = SynthParams::default();
    p.world.size_m = a.size_m;
    p.render.gsd_m = a.gsd_m;
    p.path.poses = a.poses;
    p.scans = false;
    let t = Instant::now();
    let cpu0 = super::usage::process_cpu_secs();
    let (world, paths, tm) = synthesize(&dir, &p)?;
    let total = t.elapsed().as_secs_f64();
    let cpu = super::usage::process_cpu_secs().zip(cpu0).map(|(b, a)| b - a);
    println!(
        "bench synth: {:.0} m world, {} trees, {} shrubs, gsd {} m ({} px side), {} poses, {} threads",
        a.size_m,
        world.trees.len(),
        world.shrubs.len(),
        a.gsd_m,
        (a.size_m / a.gsd_m).ceil(),
        paths[0].poses.len(),
        rayon::current_num_threads()
    );
    for (name, s) in &tm.steps {
        println!("  {name:<32} {s:>8.3} s");
    }
    println!("  {:<32} {total:>8.3} s wall", "TOTAL world+ortho+chm+path");
    if let Some(c) = cpu {
        println!("  {:<32} {c:>8.3} s CPU (all threads)", "");
    }
    let scene_t = Instant::now();
    let scene = Scene::new(&world);
    println!("  {:<32} {:>8.3} s", "scene index", scene_t.elapsed().as_secs_f64());
    let n = a.scans.min(paths[0].poses.len());
    let (mut cast, mut write, mut points) = (0.0, 0.0, 0usize);
    for (k, pose) in paths[0].poses.iter().take(n).enumerate() {
        let (x, y) = world.to_local(pose.e, pose.n);
        let t = Instant::now();
        let s = scene.scan(Pose2::new(x, y, pose.theta), k as u64, &p.scan);
        cast += t.elapsed().as_secs_f64();
        points += s.xyz.len();
        let t = Instant::now();
        canopus::io::cloud::write_cloud(&dir.join(format!("bench_{k:04}.laz")), &scan_to_cloud(&s))?;
        write += t.elapsed().as_secs_f64();
    }
    if n > 0 {
        let nf = n as f64;
        println!(
            "  {:<32} {:>8.1} ms/scan ({:.0} points/scan)",
            "ray-cast VLP-16",
            1e3 * cast / nf,
            points as f64 / nf
        );
        println!("  {:<32} {:>8.1} ms/scan", "write LAZ", 1e3 * write / nf);
    }
    if a.keep.is_none() {
        std::fs::remove_dir_all(&dir).map_err(|e| Error::io(&dir, e))?;
    }
    Ok(())
}
