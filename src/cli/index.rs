//! `canopus index`: build the global pattern index of a map and save it.

use std::path::PathBuf;
use std::time::Instant;

use clap::Args;

use canopus::io::maps::read_constellation;
use canopus::matching::{GlobalIndex, MatchParams};
use canopus::{Error, Result};

/// Arguments of `canopus index`.
#[derive(Debug, Args)]
pub struct IndexArgs {
    /// Constellation map (.csv, .geojson, .gpkg).
    pub map: PathBuf,
    /// Output index file (e.g. map.idx).
    #[arg(short, long)]
    pub output: PathBuf,
    /// Matching parameters JSON, or a combined preset (its `matching` section); uses `global.index`.
    #[arg(long)]
    pub params: Option<PathBuf>,
}

/// Runs the command; prints a one-line summary on stderr.
pub fn run(a: IndexArgs) -> Result<()> {
    let p: MatchParams = canopus::params::load_stage(a.params.as_deref(), "matching")?;
    p.validate()?;
    let map = read_constellation(&a.map)?;
    let t0 = Instant::now();
    let idx =
        GlobalIndex::from_map(&map, &p.global.index).ok_or_else(|| Error::format(&a.map, "the map has no trees"))?;
    let ms = t0.elapsed().as_secs_f64() * 1e3;
    idx.save(&a.output)?;
    eprintln!(
        "canopus index: {} trees, {} quads of side <= {:.2} m, {} bytes ({:.1} B/tree), built in {ms:.0} ms -> {}",
        idx.trees.len(),
        idx.quads.len(),
        idx.side_m,
        idx.bytes(),
        idx.bytes() as f64 / idx.trees.len() as f64,
        a.output.display()
    );
    Ok(())
}
