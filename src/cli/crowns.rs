//! `canopus crowns IMAGE.tif -o OUT.{csv,geojson,gpkg}`: the overhead pipeline.

use std::path::{Path, PathBuf};

use clap::{Args, ValueEnum};

use canopus::geo::Crs;
use canopus::io::geotiff::read_raster_with_height;
use canopus::io::maps::write_constellation;
use canopus::overhead::{tiles, CrownParams, Source, Verdict};
use canopus::{params, Result};

use super::rerun_args::{finish, RerunArgs};

/// Arguments of `canopus crowns`.
#[derive(Debug, Args)]
pub struct CrownsArgs {
    /// Orthophoto (RGB GeoTIFF) or canopy height model (single-band float GeoTIFF).
    pub image: PathBuf,
    /// Output map; the format follows the extension: .csv, .geojson or .gpkg.
    #[arg(short, long)]
    pub output: PathBuf,
    /// JSON of `CrownParams` (any subset of fields; see `canopus params crowns`), or a combined preset such as presets/basic.json (its `crowns` section).
    #[arg(long)]
    pub params: Option<PathBuf>,
    /// Only the crowns inside this box of map coordinates (the image's own CRS, or UTM for a
    /// geographic image): min_easting,min_northing,max_easting,max_northing. Only the tiles
    /// covering it are read.
    #[arg(long, value_name = "MIN_E,MIN_N,MAX_E,MAX_N", value_parser = parse_bbox, allow_hyphen_values = true)]
    pub bbox: Option<tiles::MapBox>,
    /// Write the map in this CRS (an EPSG code of a metric CRS) instead of the image's own.
    #[arg(long, value_name = "EPSG")]
    pub to_epsg: Option<u32>,
    /// Overhead source; overrides the preset's `source`.
    #[arg(long, value_enum)]
    pub source: Option<SourceArg>,
    /// A canopy height model on the image's grid (one band; same size, CRS and transform),
    /// read beside it for a canopy classifier trained with the height (`tune crowns --height`).
    #[arg(long, value_name = "CHM.tif")]
    pub height: Option<PathBuf>,
    /// Also write a PNG of every stage into this folder (whole image in one tile).
    #[arg(long)]
    pub stages: Option<PathBuf>,
    /// Print machine-readable `key=value` figures (time, trees, peak memory) at the end, and
    /// a `stage_ms:` line with the milliseconds of each stage summed over the tiles.
    #[arg(long)]
    pub stats: bool,
    /// Tile size in pixels for big images (each side is cut into equal cores of about this
    /// size; tiles overlap by the largest crown diameter).
    #[arg(long, default_value_t = tiles::DEFAULT_TILE_PX)]
    pub tile_px: usize,
    /// Worker threads for the tiles (0 = one per core; 1 = single-threaded).
    #[arg(long, default_value_t = 0)]
    pub threads: usize,
    /// Rerun sink: every stage of the whole image (in one tile, as `--stages`) and the map.
    #[command(flatten)]
    pub viz: RerunArgs,
}

/// Parses `--bbox`: four comma-separated numbers.
fn parse_bbox(s: &str) -> std::result::Result<tiles::MapBox, String> {
    let v: Vec<f64> = s
        .split(',')
        .map(|x| x.trim().parse::<f64>())
        .collect::<std::result::Result<_, _>>()
        .map_err(|e| format!("{s:?}: {e}"))?;
    <[f64; 4]>::try_from(v).map_err(|v| format!("{s:?}: {} numbers, not 4 (min_e,min_n,max_e,max_n)", v.len()))
}

/// `--source` values.
#[derive(Debug, Clone, Copy, ValueEnum)]
pub enum SourceArg {
    Rgb,
    Chm,
    Auto,
}

/// The crown parameters of `--params` (or the defaults) with `--source` over them.
pub fn crown_params(params: Option<&Path>, source: Option<SourceArg>) -> Result<CrownParams> {
    let mut p: CrownParams = params::load_stage(params, "crowns")?;
    if let Some(s) = source {
        p.source = match s {
            SourceArg::Rgb => Source::Rgb,
            SourceArg::Chm => Source::Chm,
            SourceArg::Auto => Source::Auto,
        };
    }
    Ok(p)
}

/// Runs the pipeline and writes the map; prints a summary table on stdout.
pub fn run(a: CrownsArgs) -> Result<()> {
    let p = crown_params(a.params.as_deref(), a.source)?;
    if let Some(dir) = &a.stages {
        write_stage_pictures(&a.image, a.height.as_deref(), &p, dir)?;
    }
    if let Some(mut rec) = a.viz.open()? {
        let r = read_raster_with_height(&a.image, a.height.as_deref())?;
        rec.log_params("crowns", &p)?;
        rec.log_crowns(&r, &canopus::overhead::run(&r, &p)?)?;
        finish(Some(rec), &a.viz)?;
    }
    let pool = rayon::ThreadPoolBuilder::new()
        .num_threads(a.threads)
        .build()
        .map_err(|e| canopus::Error::Invalid(format!("--threads {}: {e}", a.threads)))?;
    let to = a.to_epsg.map(Crs::from_epsg).transpose()?;
    let mut out = pool.install(|| tiles::run_tiled_with(&a.image, a.height.as_deref(), &p, a.tile_px, true, a.bbox))?;
    if let Some(to) = to {
        out.constellation = out.constellation.reprojected(to)?;
    }
    write_constellation(&a.output, &out.constellation)?;
    print_summary(&a, &out);
    if a.stats {
        println!(
            "stats: ms={:.1} cpu_s={:.3} threads={} trees={} peak_rss_mb={:.1}",
            out.ms,
            super::usage::process_cpu_secs().unwrap_or(f64::NAN),
            pool.current_num_threads(),
            out.constellation.trees.len(),
            super::usage::peak_rss_mb().unwrap_or(0.0)
        );
        println!("stage_ms: {}", out.times.key_values());
    }
    Ok(())
}

fn print_summary(a: &CrownsArgs, out: &tiles::CrownMap) {
    let count = |v: Verdict| out.crowns.iter().filter(|c| c.verdict == v).count();
    println!("image      {}", a.image.display());
    println!("size       {} x {} px, {:.3} m/px, {} tile(s)", out.width, out.height, out.pixel_m, out.tiles);
    println!("regions    {}", out.crowns.len());
    println!("crowns     {} valid", count(Verdict::Valid));
    println!(
        "rejected   {} too small, {} too large, {} too eccentric",
        count(Verdict::TooSmall),
        count(Verdict::TooLarge),
        count(Verdict::TooEccentric)
    );
    println!(
        "map        {} ({} trees, EPSG:{})",
        a.output.display(),
        out.constellation.trees.len(),
        out.constellation.crs.map_or(0, |c| c.epsg())
    );
    println!("time       {:.1} ms", out.ms);
}

/// Writes `green_index.png`, `mask.png`, ... `overlay.png` into `dir`.
fn write_stage_pictures(image: &Path, height: Option<&Path>, p: &CrownParams, dir: &Path) -> Result<()> {
    use canopus::overhead::render;
    std::fs::create_dir_all(dir).map_err(|e| canopus::Error::io(dir, e))?;
    let r = read_raster_with_height(image, height)?;
    let s = canopus::overhead::run(&r, p)?;
    let base = if r.bands.len() >= 3 {
        let k = canopus::overhead::green::rgb_scale(&r);
        let px = |i: usize| [0, 1, 2].map(|b| (r.bands[b].data[i] * k).clamp(0.0, 255.0) as u8);
        canopus::raster::Grid::from_vec(r.width(), r.height(), (0..r.bands[0].len()).map(px).collect())
    } else {
        render::scalar(&s.grey)
    };
    let mut pics = vec![
        ("mask", render::mask(&s.mask)),
        ("grey", render::scalar(&s.grey)),
        ("blurred", render::scalar(&s.blurred)),
    ];
    pics.push(("binary", render::mask(&s.binary)));
    pics.push(("cleaned", render::mask(&s.cleaned)));
    if let Some(g) = &s.green_index {
        pics.push(("green_index", render::scalar(g)));
    }
    if let Some(d) = &s.distance {
        pics.push(("distance", render::scalar(d)));
    }
    if let Some(d) = &s.relief {
        pics.push(("relief", render::scalar(d)));
    }
    pics.push(("labels", render::labels(&s.labels)));
    pics.push(("overlay", render::overlay(&base, &s)));
    for (name, pic) in pics {
        canopus::io::png::write_png(&dir.join(format!("{name}.png")), &pic)?;
    }
    Ok(())
}
