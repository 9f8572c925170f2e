//! `canopus demo`: the main job on generated data (the steps are [`canopus::run::demo`]'s):
//! a robot drives a loop of about 1 km through a synthetic forest with drifting odometry and
//! localizes against maps made from overhead images. Prints one table (dead reckoning, the
//! tracks, each map's floor) and writes the run picture.

use std::path::PathBuf;

use clap::Args;

use canopus::io::geotiff::read_raster;
use canopus::run::demo::{run_demo, Demo, DemoParams};
use canopus::run::picture::{run_picture, Trace};
use canopus::sim::output::ORTHO_TIF;
use canopus::{Error, Result};

use super::rerun_args::{finish, RerunArgs};

/// Arguments of `canopus demo`.
#[derive(Debug, Args)]
pub struct DemoArgs {
    /// Folder for the world, the tracks and the picture (default: `canopus-demo` in the
    /// system's temporary folder, replaced on each run).
    #[arg(long)]
    pub out: Option<PathBuf>,
    /// World seed (default 1).
    #[arg(long)]
    pub seed: Option<u64>,
    /// Path length, metres, a frame every 1.5 m (default 1000).
    #[arg(long)]
    pub length: Option<f64>,
    /// JSON file of `DemoParams` (the seed and length flags, when given, override it).
    #[arg(long)]
    pub params: Option<PathBuf>,
    /// Rerun sink: the map, the true path and the first track are logged.
    #[command(flatten)]
    pub viz: RerunArgs,
}

/// Colours of the drawn tracks: dead reckoning, then each demo track.
const COLOURS: [[u8; 3]; 4] = [[255, 80, 80], [80, 220, 255], [255, 200, 60], [120, 255, 120]];

/// Runs the demo and prints its table.
pub fn run(a: DemoArgs) -> Result<()> {
    let mut p: DemoParams = canopus::params::load(a.params.as_deref())?;
    p.seed = a.seed.unwrap_or(p.seed);
    p.length_m = a.length.unwrap_or(p.length_m);
    let dir = a.out.clone().unwrap_or_else(|| std::env::temp_dir().join("canopus-demo"));
    std::fs::create_dir_all(&dir).map_err(|e| Error::io(&dir, e))?;
    let mut rec = a.viz.open()?;
    let t0 = web_time::Instant::now();
    let demo = run_demo(&dir, &p)?;
    for (step, secs) in &demo.timings {
        eprintln!("  {step}: {secs:.1} s");
    }
    print_header(&demo, &dir, p.run.submap.length_m);
    print_table(&demo);
    for t in &demo.tracks {
        canopus::run::report::write(&dir.join(slug(&t.name)), &t.frames, Some(&demo.dead_reckoning))?;
    }
    let png = dir.join("demo.png");
    write_picture(&demo, &dir, &png)?;
    if let Some(r) = rec.as_mut() {
        r.log_run(&demo.tracks[0].frames, &demo.dead_reckoning)?;
    }
    finish(rec, &a.viz)?;
    println!("\npicture: {} (white: true path, red: dead reckoning, blue: track on the orthophoto map,", png.display());
    println!("yellow: thesis matcher, green: track on the CHM map; below, error against distance)");
    println!(
        "tracks: {}/<track>/track.csv and summary.json; {:.1} s in all",
        dir.display(),
        t0.elapsed().as_secs_f64()
    );
    Ok(())
}

fn print_header(d: &Demo, dir: &std::path::Path, length_m: f64) {
    let stems: usize = d.run.frames.iter().map(|f| f.stems.stems.len()).sum();
    println!("demo world: {0:.0} m x {0:.0} m, {1} trees ({2})", d.world.size_m(), d.world.trees.len(), dir.display());
    println!(
        "run: {:.0} m in {} frames (one every {:.1} m), {:.1} stems per ray-cast OS1-64 scan, odometry with 2 % drift",
        d.length_m,
        d.run.frames.len(),
        d.length_m / (d.run.frames.len().max(2) - 1) as f64,
        stems as f64 / d.run.frames.len().max(1) as f64
    );
    let submap: f64 = d.tracks[0].frames.iter().map(|f| f.n_submap as f64).sum::<f64>();
    println!(
        "submaps: the last {:.0} m of travel, {:.1} stems on average\n",
        length_m,
        submap / d.run.frames.len().max(1) as f64
    );
}

fn print_table(d: &Demo) {
    println!(
        "| {:<36} | {:>9} | {:>8} | {:>6} | {:>6} | {:>9} | {:>9} |",
        "track", "map trees", "fix rate", "RMSE m", "max m", "map floor", "median ms"
    );
    println!("|{:-<38}|{:->11}|{:->10}|{:->8}|{:->8}|{:->11}|{:->11}|", "", "", "", "", "", "", "");
    let dr_max =
        d.run.frames.iter().zip(&d.dead_reckoning).filter_map(|(f, p)| Some(f.truth?.distance(p))).fold(0.0, f64::max);
    println!(
        "| {:<36} | {:>9} | {:>8} | {:>6.2} | {:>6.2} | {:>9} | {:>9} |",
        "dead reckoning (no map)", "-", "-", d.dead_reckoning_rmse_m, dr_max, "-", "-"
    );
    for t in &d.tracks {
        let s = &t.summary;
        let fixes = s.tracking + s.relocalized;
        println!(
            "| {:<36} | {:>9} | {:>7.0}% | {:>6} | {:>6} | {:>9.2} | {:>9.1} |",
            t.name,
            t.map_trees,
            100.0 * fixes as f64 / s.frames.max(1) as f64,
            dash(s.rmse_m),
            dash(s.max_error_m),
            t.map_floor_m,
            s.median_ms
        );
    }
}

fn dash(v: Option<f64>) -> String {
    v.filter(|x| x.is_finite()).map_or("-".into(), |x| format!("{x:.2}"))
}

fn slug(name: &str) -> String {
    let s: String =
        name.chars().map(|c| if c.is_ascii_alphanumeric() { c.to_ascii_lowercase() } else { '_' }).collect();
    s.split('_').filter(|w| !w.is_empty()).collect::<Vec<_>>().join("_")
}

fn write_picture(d: &Demo, dir: &std::path::Path, png: &std::path::Path) -> Result<()> {
    let r = read_raster(&dir.join(ORTHO_TIF))?;
    let truth: Vec<_> = d.run.frames.iter().filter_map(|f| f.truth).collect();
    let dr: Vec<_> = d.dead_reckoning.iter().copied().map(Some).collect();
    let tracks: Vec<Vec<_>> = d.tracks.iter().map(|t| t.frames.iter().map(|f| f.pose).collect()).collect();
    let mut traces = vec![Trace { colour: COLOURS[0], poses: &dr }];
    traces.extend(tracks.iter().zip(&COLOURS[1..]).map(|(t, c)| Trace { colour: *c, poses: t }));
    let pic = run_picture(&r, &truth, &traces);
    let tmp = png.with_extension("part.png");
    canopus::io::png::write_png(&tmp, &pic)?;
    std::fs::rename(&tmp, png).map_err(|e| Error::io(png, e))
}
