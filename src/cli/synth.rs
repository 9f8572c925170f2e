//! `canopus synth -o DIR`: generate a synthetic forest world and its files.

use std::path::PathBuf;

use clap::{Args, ValueEnum};

use canopus::sim::output::{synthesize, SynthParams};
use canopus::sim::render::Ground;
use canopus::sim::scan::ScanPattern;
use canopus::sim::world::Layout;
use canopus::Result;

/// Arguments of `canopus synth`.
#[derive(Debug, Args)]
pub struct SynthArgs {
    /// Output folder (created if missing).
    #[arg(short, long)]
    pub out: PathBuf,
    /// JSON file of `SynthParams` (world, render, path, scan); flags below override it.
    #[arg(long)]
    pub params: Option<PathBuf>,
    /// Random seed of the world.
    #[arg(long)]
    pub seed: Option<u64>,
    /// Side of the square world, metres (default 200).
    #[arg(long)]
    pub size_m: Option<f64>,
    /// Stem density, trees per hectare (default 400).
    #[arg(long)]
    pub trees_per_ha: Option<f64>,
    /// Stem layout (default clustered).
    #[arg(long)]
    pub layout: Option<LayoutArg>,
    /// Share of conifers, 0..1 (default 0.7).
    #[arg(long)]
    pub conifer_fraction: Option<f64>,
    /// Orthophoto / CHM ground sample distance, metres (default 0.33).
    #[arg(long)]
    pub gsd_m: Option<f64>,
    /// RMS georeferencing error of the overhead images, metres (default 2.1).
    #[arg(long)]
    pub map_error_m: Option<f64>,
    /// Render without sun shadows.
    #[arg(long)]
    pub no_shadows: bool,
    /// Ground cover of the orthophoto: dry (soil, litter, dry grass) or green-grass (a lawn
    /// greener than the crowns).
    #[arg(long, value_enum)]
    pub ground: Option<GroundArg>,
    /// Number of default paths (default 1).
    #[arg(long)]
    pub paths: Option<usize>,
    /// Poses per path, 0 = one full loop (default 60).
    #[arg(long)]
    pub poses: Option<usize>,
    /// Scanner model (default vlp16).
    #[arg(long)]
    pub pattern: Option<PatternArg>,
    /// Do not ray-cast and write the scans.
    #[arg(long)]
    pub no_scans: bool,
}

/// Stem layouts on the command line.
#[derive(Debug, Clone, Copy, ValueEnum)]
pub enum LayoutArg {
    Clustered,
    Inhomogeneous,
    Poisson,
    Rows,
}

/// Scanner models on the command line.
#[derive(Debug, Clone, Copy, ValueEnum)]
pub enum PatternArg {
    Vlp16,
    #[value(name = "os1-64")]
    Os1_64,
    Panoramic,
}

impl From<PatternArg> for ScanPattern {
    fn from(p: PatternArg) -> Self {
        match p {
            PatternArg::Vlp16 => ScanPattern::Vlp16,
            PatternArg::Os1_64 => ScanPattern::Os1_64,
            PatternArg::Panoramic => ScanPattern::Panoramic,
        }
    }
}

/// `--ground` values.
#[derive(Debug, Clone, Copy, ValueEnum)]
pub enum GroundArg {
    Dry,
    GreenGrass,
}

/// The params of a `synth` invocation: file, then flags.
pub fn params_of(a: &SynthArgs) -> Result<SynthParams> {
    let mut p: SynthParams = canopus::params::load(a.params.as_deref())?;
    let w = &mut p.world;
    a.seed.inspect(|&v| w.seed = v);
    a.size_m.inspect(|&v| w.size_m = v);
    a.trees_per_ha.inspect(|&v| w.trees_per_ha = v);
    a.conifer_fraction.inspect(|&v| w.conifer_fraction = v);
    a.map_error_m.inspect(|&v| w.georef_error.rms_m = v);
    if let Some(l) = a.layout {
        w.layout = match l {
            LayoutArg::Clustered => Layout::Clustered,
            LayoutArg::Inhomogeneous => Layout::Inhomogeneous,
            LayoutArg::Poisson => Layout::Poisson,
            LayoutArg::Rows => Layout::Rows,
        };
    }
    a.gsd_m.inspect(|&v| p.render.gsd_m = v);
    if a.no_shadows {
        p.render.shadows = false;
    }
    if let Some(g) = a.ground {
        p.render.ground = match g {
            GroundArg::Dry => Ground::Dry,
            GroundArg::GreenGrass => Ground::GreenGrass,
        };
    }
    a.paths.inspect(|&v| p.path.count = v);
    a.poses.inspect(|&v| p.path.poses = v);
    if let Some(pt) = a.pattern {
        p.scan.pattern = pt.into();
    }
    if a.no_scans {
        p.scans = false;
    }
    Ok(p)
}

/// Runs `canopus synth`.
pub fn run(a: SynthArgs) -> Result<()> {
    let p = params_of(&a)?;
    let (world, paths, tm) = synthesize(&a.out, &p)?;
    let visible = world.trees.iter().filter(|t| t.visible_from_above).count();
    let poses: usize = paths.iter().map(|p| p.poses.len()).sum();
    println!(
        "world {:.0} m x {:.0} m (seed {}): {} trees ({} visible from above), {} shrubs, {} saplings",
        world.size_m(),
        world.size_m(),
        world.params.seed,
        world.trees.len(),
        visible,
        world.shrubs.len(),
        world.saplings.len()
    );
    println!(
        "georeferencing error: offset ({:.2}, {:.2}) m, RMS {:.2} m; {} path(s), {poses} poses",
        world.georef_error.offset_m[0],
        world.georef_error.offset_m[1],
        world.georef_error.rms(world.size_m()),
        paths.len()
    );
    for (name, s) in &tm.steps {
        println!("  {name:<32} {s:>8.3} s");
    }
    println!("wrote {}", a.out.display());
    Ok(())
}
