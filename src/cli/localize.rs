//! `canopus localize`: one stem map against a constellation map; prints the fix as JSON.

use std::path::{Path, PathBuf};

use clap::{Args, ValueEnum};

use canopus::io::maps::{read_constellation, read_stems};
use canopus::matching::{GlobalIndex, Localizer, MatchParams, Mode, Prior};
use canopus::{Error, Result};

use super::rerun_args::{finish, RerunArgs};

/// Arguments of `canopus localize`.
#[derive(Debug, Args)]
pub struct LocalizeArgs {
    /// Constellation map: .csv, .geojson, .gpkg, or a pattern index .idx (`canopus index`).
    #[arg(long)]
    pub map: PathBuf,
    /// Stem map CSV in the robot frame (columns x,y; others ignored).
    #[arg(long)]
    pub stems: PathBuf,
    /// Prior pose E,N[,HEADING] (metres, metres, degrees counter-clockwise from east).
    #[arg(long, allow_hyphen_values = true)]
    pub prior: Option<String>,
    /// 1-sigma uncertainty of the prior, SIGMA_M[,HEADING_SIGMA_DEG]: consensus then searches
    /// +- `consensus.sigma_box_k` sigmas (never more than the box) instead of the whole box.
    #[arg(long)]
    pub prior_sigma: Option<String>,
    /// Side of the search box around the prior, metres (default from params: 35).
    #[arg(long = "box")]
    pub box_m: Option<f64>,
    /// Local matcher.
    #[arg(long, value_enum)]
    pub mode: Option<LocalMode>,
    /// Lost in space: no prior, match against the whole map.
    #[arg(long)]
    pub global: bool,
    /// Matching parameters JSON (`canopus params matching` prints the defaults), or a combined preset such as presets/basic.json (its `matching` section).
    #[arg(long)]
    pub params: Option<PathBuf>,
    #[command(flatten)]
    pub viz: RerunArgs,
}

/// The local modes selectable on the command line.
#[derive(Debug, Clone, Copy, ValueEnum)]
pub enum LocalMode {
    /// The thesis baseline: grid of ICP starts + outlier loop.
    Thesis,
    /// Exhaustive consensus in the box (default).
    Consensus,
}

/// Loads a localizer from a map file or an index file (by extension `.idx`).
pub fn load_localizer(map: &Path, params: &MatchParams) -> Result<Localizer> {
    let is_idx = map.extension().and_then(|e| e.to_str()).is_some_and(|e| e.eq_ignore_ascii_case("idx"));
    if is_idx {
        return Localizer::from_index(GlobalIndex::load(map)?, params);
    }
    let c = read_constellation(map)?;
    if c.trees.is_empty() {
        return Err(Error::format(map, "the map has no trees"));
    }
    Localizer::new(&c, params)
}

/// Runs the command.
pub fn run(a: LocalizeArgs) -> Result<()> {
    let mut p: MatchParams = canopus::params::load_stage(a.params.as_deref(), "matching")?;
    if let Some(b) = a.box_m {
        p.search_box_m = b;
    }
    if let Some(m) = a.mode {
        p.mode = match m {
            LocalMode::Thesis => Mode::Thesis,
            LocalMode::Consensus => Mode::Consensus,
        };
    }
    let sigma = a.prior_sigma.as_deref().map(parse_sigma).transpose()?;
    let prior = match &a.prior {
        Some(s) => Some(s.parse::<Prior>().map_err(|m| Error::param(None, m))?),
        None => None,
    }
    .map(|p| sigma.map_or(p, |(s, h)| p.with_sigma(Some(s), h)));
    if prior.is_none() && !a.global {
        return Err(Error::param(
            None,
            "no --prior given: pass --prior E,N[,HEADING], or --global to search the whole map",
        ));
    }
    let stems = read_stems(&a.stems)?;
    let loc = load_localizer(&a.map, &p)?;
    let fix =
        if a.global { loc.localize_with(&stems, None, Mode::Global) } else { loc.localize(&stems, prior.as_ref()) };
    println!("{}", fix.to_json());
    if let Some(mut rec) = a.viz.open()? {
        rec.log_params("matching", &p)?;
        // An index file holds no crown radii: the map is then drawn from nothing (pairs omitted).
        let is_idx = a.map.extension().is_some_and(|e| e.eq_ignore_ascii_case("idx"));
        let map = if is_idx { canopus::Constellation::default() } else { read_constellation(&a.map)? };
        rec.log_constellation(&map)?;
        rec.log_fix(&map, &stems, &fix)?;
        finish(Some(rec), &a.viz)?;
    }
    Ok(())
}

/// Parses `SIGMA_M[,HEADING_SIGMA_DEG]` (positive numbers).
fn parse_sigma(s: &str) -> Result<(f64, Option<f64>)> {
    let bad =
        || Error::param(None, format!("--prior-sigma '{s}': expected SIGMA_M[,HEADING_SIGMA_DEG], positive numbers"));
    let v: Vec<f64> =
        s.split(',').map(|x| x.trim().parse::<f64>()).collect::<std::result::Result<_, _>>().map_err(|_| bad())?;
    if v.is_empty() || v.len() > 2 || v.iter().any(|x| !(x.is_finite() && *x > 0.0)) {
        return Err(bad());
    }
    Ok((v[0], v.get(1).copied()))
}
