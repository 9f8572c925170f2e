//! `canopus tune crowns IMAGE --labels L.csv -o preset.json`: the crown parameters fitted to
//! the user's labels (see `canopus::eval::tune`); prints every setting tried and the winner,
//! writes the preset and the table of trials.

use std::path::{Path, PathBuf};

use clap::{Args, Subcommand};

use canopus::eval::crowns::read_labels;
use canopus::eval::tune::{axes_of, split, tune, Axis, Trial, TuneParams, Tuned};
use canopus::io::geotiff::read_raster_with_height;
use canopus::io::maps::write_atomic;
use canopus::overhead::{resolve_source, Source};
use canopus::Result;

use super::crowns::{crown_params, SourceArg};

/// Arguments of `canopus tune`.
#[derive(Debug, Args)]
pub struct TuneArgs {
    #[command(subcommand)]
    pub what: TuneWhat,
}

/// What to tune.
#[derive(Debug, Subcommand)]
pub enum TuneWhat {
    /// The crown pipeline's parameters against crown labels on an orthophoto.
    Crowns(TuneCrownsArgs),
}

/// Arguments of `canopus tune crowns`.
#[derive(Debug, Args)]
pub struct TuneCrownsArgs {
    /// The orthophoto or canopy height model the labels were made on (a CHM needs
    /// `--source chm`, or `--params` naming `"source": "chm"`).
    pub image: PathBuf,
    /// Crown labels: the GUI's label CSV (kind,x,y,radius_m; its `background` rows are discs
    /// of ground for the canopy classifier), pixel boxes (xmin,ymin,xmax,ymax) or points
    /// (easting,northing). Every crown inside the labelled area should be labelled: the
    /// area's other detections count as false.
    #[arg(long)]
    pub labels: PathBuf,
    /// The preset to write (`{"crowns": {...}}`, for `--params` of crowns, map and gui); the
    /// table of every setting tried goes next to it as `<name>.trials.csv`.
    #[arg(short, long)]
    pub output: PathBuf,
    /// The parameters to start from (a crowns preset); the defaults otherwise.
    #[arg(long)]
    pub params: Option<PathBuf>,
    /// Overhead source (`chm` for a canopy height model); overrides the preset's `source`.
    #[arg(long, value_enum)]
    pub source: Option<SourceArg>,
    /// A canopy height model on the orthophoto's grid: the canopy classifier then also
    /// reads each pixel's height, and the preset needs the same `--height` in `crowns`.
    #[arg(long, value_name = "CHM.tif")]
    pub height: Option<PathBuf>,
    /// Largest number of settings tried, the start included.
    #[arg(long, default_value_t = TuneParams::default().budget)]
    pub budget: usize,
    /// Matching radius of a detection to a label, metres.
    #[arg(long, default_value_t = TuneParams::default().max_dist_m)]
    pub max_dist: f64,
    /// Seed of the search's random design.
    #[arg(long, default_value_t = TuneParams::default().seed)]
    pub seed: u64,
    /// Try the fixed indices only, not the canopy classifier trained from the labels.
    #[arg(long)]
    pub no_classifier: bool,
}

/// Runs `canopus tune`.
pub fn run(a: TuneArgs) -> Result<()> {
    let TuneWhat::Crowns(a) = a.what;
    let start = crown_params(a.params.as_deref(), a.source)?;
    let r = read_raster_with_height(&a.image, a.height.as_deref())?;
    let set = read_labels(&a.labels, &r.georef)?;
    let labels = set.crowns;
    let tp = TuneParams { budget: a.budget.max(1), max_dist_m: a.max_dist, seed: a.seed, classifier: !a.no_classifier };
    let folds = split(&labels, tp.max_dist_m)
        .map_err(|e| canopus::Error::format(&a.labels, e.to_string()))?
        .with_background(&set.background);
    eprintln!(
        "tune: {} labels, {} to train on, {} held out, {} background discs; up to {} settings",
        labels.len(),
        folds.train.truth.len(),
        folds.test.truth.len(),
        folds.background.len(),
        tp.budget
    );
    let t0 = std::time::Instant::now();
    let out = tune(&r, &folds, &start, &tp, &|done, all| {
        eprint!("\rtune: {done}/{all} settings");
        true
    })?;
    let secs = t0.elapsed().as_secs_f64();
    eprintln!();
    let chm = resolve_source(&r, start.source) == Source::Chm;
    let table = table_csv(axes_of(&r, &start), chm, &out.trials);
    print!("{table}");
    let preset = serde_json::json!({ "crowns": out.chosen });
    write_atomic(&a.output, (serde_json::to_string_pretty(&preset).expect("json") + "\n").as_bytes())?;
    write_atomic(&trials_path(&a.output), table.as_bytes())?;
    print_summary(&out, chm, secs, &a.output);
    Ok(())
}

/// `<dir>/<stem>.trials.csv` next to the preset.
fn trials_path(preset: &Path) -> PathBuf {
    let stem = preset.file_stem().map_or("preset".into(), |s| s.to_string_lossy().into_owned());
    preset.with_file_name(format!("{stem}.trials.csv"))
}

/// One row per setting: its phase, first stage (index, classifier, or for a CHM the tree's
/// position), every tuned axis and its scores on both folds.
fn table_csv(axes: &[Axis], chm: bool, trials: &[Trial]) -> String {
    let names: Vec<&str> = axes.iter().map(|a| a.name).collect();
    let mut s = format!("n,phase,stage,{},train_f1,train_p,train_r,test_f1\n", names.join(","));
    for (i, t) in trials.iter().enumerate() {
        let axes: Vec<String> = axes.iter().map(|a| format!("{:.3}", (a.get)(&t.params))).collect();
        let phase = serde_json::to_value(t.phase).ok().and_then(|v| v.as_str().map(String::from)).unwrap_or_default();
        s.push_str(&format!(
            "{i},{phase},{},{},{:.3},{:.3},{:.3},{:.3}\n",
            stage_name(&t.params, chm),
            axes.join(","),
            t.train.f1,
            t.train.precision,
            t.train.recall,
            t.test.f1
        ));
    }
    s
}

/// The first stage of a setting: its index, or `classifier`; for a CHM, the tree's position.
fn stage_name(p: &canopus::overhead::CrownParams, chm: bool) -> &'static str {
    use canopus::overhead::{classify::Position, green::Method};
    match (chm, p.green.method, p.classify.position) {
        (true, _, Position::Marker) => "treetop",
        (true, _, Position::Centroid) => "centroid",
        (_, Method::Classifier, _) if p.green.model.as_ref().is_some_and(|m| m.uses_height()) => "classifier+height",
        (_, Method::Classifier, _) => "classifier",
        (_, Method::Index, _) => p.green.index.name(),
    }
}

fn print_summary(out: &Tuned, chm: bool, secs: f64, preset: &Path) {
    let (start, best) = (out.start(), &out.trials[out.best]);
    println!("settings   {} in {secs:.1} s", out.trials.len());
    println!("start      train F1 {:.3}, held-out F1 {:.3}", start.train.f1, start.test.f1);
    println!(
        "best       #{} ({}): train F1 {:.3}, held-out F1 {:.3}",
        out.best,
        stage_name(&best.params, chm),
        best.train.f1,
        best.test.f1
    );
    if let Some(b) = &out.baseline {
        println!(
            "baseline   local maxima within {} m: train F1 {:.3}, held-out F1 {:.3}",
            b.radius_m, b.train.f1, b.test.f1
        );
    } else if let Some(why) = &out.no_classifier {
        println!("classifier not tried: {why}");
    }
    if out.kept_start {
        println!("kept       the start: the best scores below it on the held-out fold (it fits the train labels only)");
    }
    println!("wrote      {} and {}", preset.display(), trials_path(preset).display());
}
