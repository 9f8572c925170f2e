//! `canopus ground CLOUD -o classified.laz`: ground points as class 2.
//!
//! When the input already carries class 2, the command also prints Cohen's kappa of the new
//! labels against it and the RMSE of the DTM against a DTM of the class-2 points.

use std::path::PathBuf;

use clap::Args;

use canopus::io::cloud::{read_cloud, write_cloud};
use canopus::lidar::dtm::{build_dtm, dtm_rmse};
use canopus::lidar::grid::lowest_points;
use canopus::lidar::ground::{cohen_kappa, ground_stages, label_points};
use canopus::lidar::svm::SvmModel;
use canopus::lidar::StemParams;
use canopus::{Error, Result};

use super::stems::{parse_xyz, MethodArg};

/// ASPRS class of ground points.
const GROUND: u8 = 2;
/// Class given to points that were ground in the input and are not any more.
const UNCLASSIFIED: u8 = 1;

/// Arguments of `canopus ground`.
#[derive(Debug, Args)]
pub struct GroundArgs {
    /// Input point cloud.
    pub cloud: PathBuf,
    /// Output cloud (.las/.laz) with ground as class 2.
    #[arg(short, long)]
    pub output: PathBuf,
    /// Ground filter (default pmf).
    #[arg(long, value_enum)]
    pub method: Option<MethodArg>,
    /// SVM model JSON (default: the built-in model).
    #[arg(long)]
    pub model: Option<PathBuf>,
    /// Grid cell, metres (default 0.5; with --method svm the model's cell).
    #[arg(long)]
    pub cell: Option<f64>,
    /// Sensor X,Y,Z (the SVM's ray-tracing feature).
    #[arg(long, value_parser = parse_xyz)]
    pub sensor: Option<[f64; 3]>,
    /// Stem parameters JSON, or a combined preset (its `stems` section); the `ground` part is used.
    #[arg(long)]
    pub params: Option<PathBuf>,
}

/// Loads `--model` or the built-in model.
pub fn load_model(path: Option<&std::path::Path>) -> Result<SvmModel> {
    match path {
        None => Ok(SvmModel::builtin()),
        Some(p) => {
            let text = std::fs::read_to_string(p).map_err(|e| Error::io(p, e))?;
            SvmModel::from_json(&text, p)
        }
    }
}

/// Classifies, writes, and scores against existing class-2 labels.
pub fn run(a: GroundArgs) -> Result<()> {
    let sp: StemParams = canopus::params::load_stage(a.params.as_deref(), "stems")?;
    let mut p = sp.ground;
    if let Some(m) = a.method {
        p.method = m.into();
    }
    let model = load_model(a.model.as_deref())?;
    if p.method == canopus::lidar::ground::GroundMethod::Svm {
        p.cell_m = model.cell_m;
    }
    if let Some(c) = a.cell {
        p.cell_m = c;
    }
    let mut cloud = read_cloud(&a.cloud)?;
    let o = cloud.origin;
    let sensor = a.sensor.or(sp.sensor).map(|s| [s[0] - o[0], s[1] - o[1], s[2] - o[2]]);
    let st = ground_stages(&cloud, &p, &model, sensor)?;
    let labels = label_points(&cloud, st.dtm.as_ref(), &p);
    let reference: Vec<bool> = cloud.classification.iter().map(|&k| k == GROUND).collect();
    let n_ground = labels.iter().filter(|&&g| g).count();
    println!(
        "{}: {} points, {} ground ({:?}, cell {} m)",
        a.cloud.display(),
        cloud.len(),
        n_ground,
        p.method,
        p.cell_m
    );
    if reference.iter().any(|&r| r) {
        report_scores(&cloud, &labels, &reference, st.dtm.as_ref(), p.cell_m)?;
    }
    for (k, &g) in cloud.classification.iter_mut().zip(&labels) {
        if g {
            *k = GROUND;
        } else if *k == GROUND {
            *k = UNCLASSIFIED;
        }
    }
    write_cloud(&a.output, &cloud)?;
    println!("wrote {}", a.output.display());
    Ok(())
}

/// Prints kappa against the input's class 2 and the DTM RMSE against a class-2 DTM.
fn report_scores(
    cloud: &canopus::io::cloud::Cloud,
    labels: &[bool],
    reference: &[bool],
    dtm: Option<&canopus::lidar::dtm::Dtm>,
    cell_m: f64,
) -> Result<()> {
    let kappa = cohen_kappa(labels, reference);
    let ref_xyz: Vec<[f32; 3]> = cloud.xyz.iter().zip(reference).filter(|(_, &r)| r).map(|(p, _)| *p).collect();
    let ref_grid = lowest_points(&ref_xyz, cell_m)?;
    let mask: Vec<bool> = (0..ref_grid.len()).map(|i| ref_grid.occupied(i)).collect();
    let ref_dtm = build_dtm(&ref_grid, &ref_xyz, &mask);
    let rmse = match (dtm, ref_dtm) {
        (Some(d), Some(r)) => dtm_rmse(d, &r, &ref_xyz),
        _ => f64::NAN,
    };
    println!("kappa vs input class 2: {kappa:.4}; DTM RMSE vs class-2 DTM at the class-2 points: {rmse:.3} m");
    Ok(())
}
