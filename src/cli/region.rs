//! `canopus map --manifest M -o OUT/` (one tile, or all, of a region) and `canopus merge OUT/ -o
//! REGION.gpkg` (the parts joined, and the region's global index).

use std::path::{Path, PathBuf};

use clap::{Args, ValueEnum};
use rayon::prelude::*;
use serde::{Deserialize, Serialize};

use canopus::io::manifest::read_manifest;
use canopus::io::maps::{read_constellation, write_atomic, write_constellation};
use canopus::map::Constellation;
use canopus::matching::{GlobalIndex, MatchParams};
use canopus::overhead::region::Region;
use canopus::overhead::scene::{self, CrownSums, GreySums};
use canopus::overhead::{CrownParams, SceneStats};
use canopus::{params, Error, Result};

use super::crowns::{crown_params, SourceArg};

/// Environment variables that carry a job-array index, in the order they are read.
const INDEX_VARS: [&str; 2] = ["SLURM_ARRAY_TASK_ID", "JOB_COMPLETION_INDEX"];

/// Arguments of `canopus map`.
#[derive(Debug, Args)]
pub struct MapArgs {
    /// The region's tiles: a STAC ItemCollection (.json) or a CSV with a `path` column (and
    /// optionally `id`); relative paths are relative to the manifest.
    #[arg(long)]
    pub manifest: PathBuf,
    /// Process the tile at this 0-based position in the manifest, or `env` for the job
    /// array's index (SLURM_ARRAY_TASK_ID, else Kubernetes' JOB_COMPLETION_INDEX).
    #[arg(long, conflicts_with = "tile")]
    pub index: Option<String>,
    /// Process the tile with this id.
    #[arg(long)]
    pub tile: Option<String>,
    /// Check the manifest's tiles share one grid and print how many there are (for the size
    /// of a job array); processes nothing.
    #[arg(long, conflicts_with_all = ["index", "tile"])]
    pub count: bool,
    /// The STAC asset key of the image (default: the asset with the role `data`, else the
    /// first GeoTIFF asset).
    #[arg(long)]
    pub asset: Option<String>,
    /// Output folder: one `<tile id>.csv` per tile processed, and the statistics of the
    /// passes in `OUT/scene/`.
    #[arg(short, long)]
    pub output: PathBuf,
    /// Which pass to run for the chosen tiles. An RGB region takes three: `grey` and
    /// `sums` (the region's statistics, each needing the previous pass of every tile), then
    /// `crowns`. `all` runs, for the chosen tiles, each pass whose output is missing.
    #[arg(long, value_enum, default_value = "all")]
    pub pass: Pass,
    /// JSON of `CrownParams`, or a combined preset (its `crowns` section).
    #[arg(long)]
    pub params: Option<PathBuf>,
    /// Overhead source; overrides the preset's `source`.
    #[arg(long, value_enum)]
    pub source: Option<SourceArg>,
}

/// `--pass` values.
#[derive(Debug, Clone, Copy, PartialEq, Eq, ValueEnum)]
pub enum Pass {
    /// Pass 1: the vegetation grey of each tile.
    Grey,
    /// Pass 2: the blurred greys of each tile's cleaned crowns.
    Sums,
    /// Pass 3: the crowns of each tile.
    Crowns,
    /// Every pass whose output is missing or stale.
    All,
}

/// Arguments of `canopus merge`.
#[derive(Debug, Args)]
pub struct MergeArgs {
    /// The output folder of `canopus map` (every `.csv` in it is a part).
    pub parts: PathBuf,
    /// The region's map (.csv, .geojson or .gpkg); its global index is written beside it
    /// with the extension `.idx`.
    #[arg(short, long)]
    pub output: PathBuf,
    /// JSON of `MatchParams` for the index (its `global.index` section).
    #[arg(long)]
    pub params: Option<PathBuf>,
    /// The manifest the parts were made from: every tile must have its part, and the parts
    /// of other tiles are an error.
    #[arg(long)]
    pub manifest: Option<PathBuf>,
    /// The STAC asset key of the image, as given to `canopus map`.
    #[arg(long)]
    pub asset: Option<String>,
}

/// Runs the pipeline on the chosen tiles of the manifest.
pub fn run_map(a: MapArgs) -> Result<()> {
    let p = crown_params(a.params.as_deref(), a.source)?;
    p.validate()?;
    let tiles = read_manifest(&a.manifest, a.asset.as_deref())?;
    let region = Region::open(&tiles)?;
    if a.count {
        println!("{}", region.tiles.len());
        return Ok(());
    }
    let chosen = chosen_tiles(&a, &region)?;
    let store = SceneStore { dir: a.output.join("scene"), params: p.clone() };
    std::fs::create_dir_all(&store.dir).map_err(|e| Error::io(&store.dir, e))?;
    let rgb = region.needs_stats(&p);
    let run = |pass: Pass| a.pass == pass || a.pass == Pass::All;
    if rgb && run(Pass::Grey) {
        for_tiles(
            &chosen,
            |i| !store.current(&region, i, GREY) || a.pass == Pass::Grey,
            |i| store.write(&region, i, GREY, &region.grey_sums(i, &p)?),
        )?;
    }
    if rgb && run(Pass::Sums) {
        let first = region.first_stats(&store.read_all::<GreySums>(&region, GREY, "grey")?);
        for_tiles(
            &chosen,
            |i| !store.current(&region, i, SUMS) || a.pass == Pass::Sums,
            |i| store.write(&region, i, SUMS, &region.crown_sums(i, &p, &first)?),
        )?;
    }
    if run(Pass::Crowns) {
        let scene = if rgb {
            let first = region.first_stats(&store.read_all::<GreySums>(&region, GREY, "grey")?);
            let sums = store.read_all::<CrownSums>(&region, SUMS, "sums")?;
            first.with_crowns(&sums.iter().fold(CrownSums::default(), |x, y| x + *y))
        } else {
            SceneStats::default()
        };
        for_tiles(
            &chosen,
            |_| true,
            |i| {
                let t = &region.tiles[i];
                let part = region.run_tile(i, &p, &scene)?;
                let out = a.output.join(format!("{}.csv", t.id));
                write_constellation(&out, &part)?;
                println!("tile {} ({i}): {} trees -> {}", t.id, part.trees.len(), out.display());
                Ok(())
            },
        )?;
    }
    Ok(())
}

/// Runs `f` on the chosen tiles that `wanted` selects, in parallel; the first error stops it.
fn for_tiles(
    chosen: &[usize],
    wanted: impl Fn(usize) -> bool + Sync,
    f: impl Fn(usize) -> Result<()> + Sync,
) -> Result<()> {
    chosen.par_iter().filter(|&&i| wanted(i)).try_for_each(|&i| f(i))
}

/// The file suffixes of the two statistics passes.
const GREY: &str = "grey";
const SUMS: &str = "sums";

/// The statistics of each tile and pass, in `OUT/scene/<tile id>.<pass>.json`, each with the
/// parameters it was computed with.
struct SceneStore {
    dir: PathBuf,
    params: CrownParams,
}

/// One tile's statistics file.
#[derive(Serialize, Deserialize)]
struct SceneFile<T> {
    tile: String,
    params: CrownParams,
    sums: T,
}

impl SceneStore {
    fn path(&self, region: &Region, i: usize, pass: &str) -> PathBuf {
        self.dir.join(format!("{}.{pass}.json", region.tiles[i].id))
    }

    fn missing(&self, region: &Region, i: usize, pass: &str) -> bool {
        !self.path(region, i, pass).exists()
    }

    /// True when tile `i` has sums of `pass` made with parameters that they hold for.
    fn current(&self, region: &Region, i: usize, pass: &str) -> bool {
        std::fs::read_to_string(self.path(region, i, pass))
            .ok()
            .and_then(|t| serde_json::from_str::<SceneFile<serde_json::Value>>(&t).ok())
            .is_some_and(|f| scene::same_inputs(&f.params, &self.params))
    }

    fn write<T: Serialize>(&self, region: &Region, i: usize, pass: &str, sums: &T) -> Result<()> {
        let path = self.path(region, i, pass);
        let file = SceneFile { tile: region.tiles[i].id.clone(), params: self.params.clone(), sums };
        let text = serde_json::to_string_pretty(&file).map_err(|e| Error::format(&path, e.to_string()))?;
        write_atomic(&path, text.as_bytes())?;
        println!("tile {} ({i}): pass {pass} -> {}", region.tiles[i].id, path.display());
        Ok(())
    }

    /// Every tile's sums of `pass`; an error lists the tiles without them, or names a file
    /// computed with other parameters.
    fn read_all<T: for<'de> Deserialize<'de>>(&self, region: &Region, pass: &str, flag: &str) -> Result<Vec<T>> {
        let absent: Vec<&str> = (0..region.tiles.len())
            .filter(|&i| self.missing(region, i, pass))
            .map(|i| region.tiles[i].id.as_str())
            .collect();
        if !absent.is_empty() {
            return Err(Error::format(
                &self.dir,
                format!(
                    "{} of {} tiles have no {pass} statistics yet ({}): run `canopus map --pass {flag}` for every tile first",
                    absent.len(),
                    region.tiles.len(),
                    id_list(&absent)
                ),
            ));
        }
        (0..region.tiles.len())
            .map(|i| {
                let path = self.path(region, i, pass);
                let text = std::fs::read_to_string(&path).map_err(|e| Error::io(&path, e))?;
                let f: SceneFile<T> = serde_json::from_str(&text)
                    .map_err(|e| Error::format(&path, format!("not a statistics file: {e}")))?;
                if !scene::same_inputs(&f.params, &self.params) {
                    return Err(Error::format(
                        &path,
                        "was computed with other crown parameters: remove OUT/scene and run the passes again",
                    ));
                }
                Ok(f.sums)
            })
            .collect()
    }
}

/// The tiles `--index` or `--tile` name, or all of them.
fn chosen_tiles(a: &MapArgs, region: &Region) -> Result<Vec<usize>> {
    let n = region.tiles.len();
    if let Some(id) = &a.tile {
        let i = region.find(id).ok_or_else(|| Error::format(&a.manifest, format!("no tile with id {id:?}")))?;
        return Ok(vec![i]);
    }
    let Some(spec) = &a.index else { return Ok((0..n).collect()) };
    let (text, from) = if spec == "env" {
        INDEX_VARS
            .iter()
            .find_map(|v| std::env::var(v).ok().map(|s| (s, *v)))
            .ok_or_else(|| Error::Invalid(format!("--index env: none of {} is set", INDEX_VARS.join(", "))))?
    } else {
        (spec.clone(), "--index")
    };
    let i: usize = text.trim().parse().map_err(|_| Error::Invalid(format!("{from}={text:?} is not a tile index")))?;
    if i >= n {
        return Err(Error::format(&a.manifest, format!("{from}={i}, but the manifest has {n} tiles (0..{})", n - 1)));
    }
    Ok(vec![i])
}

/// Joins the parts and writes the region's map and global index.
pub fn run_merge(a: MergeArgs) -> Result<()> {
    let mp: MatchParams = params::load_stage(a.params.as_deref(), "matching")?;
    mp.validate()?;
    let parts = part_files(&a.parts, &a.output)?;
    if let Some(m) = &a.manifest {
        check_complete(m, a.asset.as_deref(), &a.parts, &parts)?;
    }
    let map = merge_parts(&parts)?;
    write_constellation(&a.output, &map)?;
    let idx_path = a.output.with_extension("idx");
    let idx = GlobalIndex::from_map(&map, &mp.global.index)
        .ok_or_else(|| Error::format(&a.parts, "the parts hold no trees"))?;
    idx.save(&idx_path)?;
    println!("merged {} trees -> {} and {}", map.trees.len(), a.output.display(), idx_path.display());
    Ok(())
}

/// The parts in `dir`: its `.csv` files in name order, but `output`.
fn part_files(dir: &Path, output: &Path) -> Result<Vec<PathBuf>> {
    let out = output.canonicalize().ok();
    let mut parts: Vec<PathBuf> = std::fs::read_dir(dir)
        .map_err(|e| Error::io(dir, e))?
        .filter_map(|e| e.ok().map(|e| e.path()))
        .filter(|p| p.extension().is_some_and(|x| x == "csv") && p.canonicalize().ok() != out)
        .collect();
    parts.sort();
    if parts.is_empty() {
        return Err(Error::format(dir, "no parts (.csv) to merge"));
    }
    Ok(parts)
}

/// An error unless `parts` are exactly one `<tile id>.csv` per tile of the manifest `m`.
fn check_complete(m: &Path, asset: Option<&str>, dir: &Path, parts: &[PathBuf]) -> Result<()> {
    let ids: Vec<String> = read_manifest(m, asset)?.into_iter().map(|t| t.id).collect();
    let stems: std::collections::BTreeSet<String> =
        parts.iter().filter_map(|p| p.file_stem().map(|s| s.to_string_lossy().into_owned())).collect();
    let missing: Vec<&str> = ids.iter().filter(|i| !stems.contains(*i)).map(String::as_str).collect();
    let known: std::collections::BTreeSet<&str> = ids.iter().map(String::as_str).collect();
    let foreign: Vec<&str> = stems.iter().map(String::as_str).filter(|s| !known.contains(s)).collect();
    if !missing.is_empty() {
        return Err(Error::format(
            dir,
            format!("{} of the manifest's {} tiles have no part: {}", missing.len(), ids.len(), id_list(&missing)),
        ));
    }
    if !foreign.is_empty() {
        return Err(Error::format(dir, format!("parts of tiles not in {}: {}", m.display(), id_list(&foreign))));
    }
    Ok(())
}

/// The first five of `ids`, and how many more.
fn id_list(ids: &[&str]) -> String {
    let more = if ids.len() > 5 { format!(" and {} more", ids.len() - 5) } else { String::new() };
    format!("{}{more}", ids.iter().take(5).copied().collect::<Vec<_>>().join(", "))
}

/// The parts joined; they must share a CRS.
fn merge_parts(parts: &[PathBuf]) -> Result<Constellation> {
    let mut map = Constellation::default();
    for p in parts {
        let part = read_constellation(p)?;
        match (map.crs, part.crs) {
            (Some(a), Some(b)) if a != b => {
                return Err(Error::format(p, format!("is in EPSG:{}, the other parts in EPSG:{}", b.epsg(), a.epsg())))
            }
            (None, c) => map.crs = c,
            _ => {}
        }
        map.trees.extend(part.trees);
    }
    Ok(map)
}
