//! `canopus stems CLOUD -o stems.csv`: the stem map M of a ground scan.

use std::collections::BTreeMap;
use std::path::PathBuf;

use clap::Args;

use canopus::io::cloud::{read_cloud_with, ReadOptions};
use canopus::lidar::{self, cylinder::StemFit, ground::GroundMethod, StemParams};
use canopus::{Error, Result};

use super::rerun_args::{finish, RerunArgs};

/// Arguments of `canopus stems`.
#[derive(Debug, Args)]
pub struct StemsArgs {
    /// Input point cloud (LAS/LAZ, .xyz/.txt, .ply).
    pub cloud: PathBuf,
    /// Output stem map (.csv: x,y,radius_m,rmse_m,n_points,z_m).
    #[arg(short, long)]
    pub output: PathBuf,
    /// Sensor position X,Y,Z in the cloud's frame (enables the far-side rule).
    #[arg(long, value_parser = parse_xyz)]
    pub sensor: Option<[f64; 3]>,
    /// Parameters (JSON, any subset of `canopus params stems`), or a combined preset such as presets/basic.json (its `stems` section).
    #[arg(long)]
    pub params: Option<PathBuf>,
    /// Ground filter (overrides the params file).
    #[arg(long, value_enum)]
    pub method: Option<MethodArg>,
    /// Also write every candidate (accepted and rejected, with its reason) as CSV.
    #[arg(long)]
    pub candidates: Option<PathBuf>,
    /// Breast height above ground, metres (overrides the params file; thesis 2.0, forestry 1.3).
    #[arg(long)]
    pub breast_height: Option<f64>,
    /// Stem model (overrides the params file): `cylinder` adds the columns lean_deg and
    /// axis_azimuth_deg and puts x, y at the axis at breast height.
    #[arg(long, value_enum)]
    pub fit: Option<FitArg>,
    #[command(flatten)]
    pub viz: RerunArgs,
}

/// Stem models selectable on the command line.
#[derive(Debug, Clone, Copy, clap::ValueEnum)]
pub enum FitArg {
    /// A circle in the breast-height slice (default).
    Circle,
    /// A cylinder over a stack of slices (lean, axis at breast height).
    Cylinder,
}

/// Ground filters selectable on the command line.
#[derive(Debug, Clone, Copy, clap::ValueEnum)]
pub enum MethodArg {
    /// Progressive morphological filter (default, no training).
    Pmf,
    /// The thesis's linear SVM (built-in model).
    Svm,
}

impl From<MethodArg> for GroundMethod {
    fn from(m: MethodArg) -> Self {
        match m {
            MethodArg::Pmf => GroundMethod::Pmf,
            MethodArg::Svm => GroundMethod::Svm,
        }
    }
}

/// Parses `X,Y,Z`.
pub fn parse_xyz(s: &str) -> std::result::Result<[f64; 3], String> {
    let v: Vec<f64> = s
        .split(',')
        .map(|t| t.trim().parse::<f64>())
        .collect::<std::result::Result<_, _>>()
        .map_err(|e| format!("'{s}': {e}"))?;
    match v.as_slice() {
        [x, y, z] if v.iter().all(|a| a.is_finite()) => Ok([*x, *y, *z]),
        _ => Err(format!("expected X,Y,Z (three finite numbers), got '{s}'")),
    }
}

/// Runs the pipeline and writes the stems.
pub fn run(a: StemsArgs) -> Result<()> {
    let mut p: StemParams = canopus::params::load_stage(a.params.as_deref(), "stems")?;
    if a.sensor.is_some() {
        p.sensor = a.sensor;
    }
    if let Some(m) = a.method {
        p.ground.method = m.into();
    }
    if let Some(h) = a.breast_height {
        p.slice.breast_height_m = h;
    }
    if let Some(f) = a.fit {
        p.fit = match f {
            FitArg::Circle => StemFit::Circle,
            FitArg::Cylinder => StemFit::Cylinder,
        };
    }
    let cloud = read_cloud_with(&a.cloud, &ReadOptions { gps_time: false })?;
    let st = lidar::run(&cloud, &p).map_err(|e| match e {
        Error::Param { msg, .. } => Error::param(a.params.as_deref(), msg),
        other => other,
    })?;
    if p.fit == StemFit::Cylinder {
        canopus::io::maps::write_stems_with_lean(&a.output, &st.stems, &lidar::stem_leans(&st))?;
        let fitted = st.cylinders.iter().filter(|c| c.reason.is_none()).count();
        let mut why: BTreeMap<String, usize> = BTreeMap::new();
        for r in st.cylinders.iter().filter_map(|c| c.reason) {
            *why.entry(format!("{r:?}")).or_default() += 1;
        }
        println!("cylinders: {fitted} of {} stems, no cylinder: {why:?}", st.cylinders.len());
    } else {
        canopus::io::maps::write_stems(&a.output, &st.stems)?;
    }
    if let Some(rec) = a.viz.open()? {
        rec.log_params("stems", &p)?;
        rec.log_stems(&cloud, &st)?;
        finish(Some(rec), &a.viz)?;
    }
    if let Some(path) = &a.candidates {
        write_candidates(path, &cloud.origin, &st.candidates)?;
    }
    let mut reasons: BTreeMap<String, usize> = BTreeMap::new();
    for c in st.candidates.iter().filter_map(|c| c.reason) {
        *reasons.entry(format!("{c:?}")).or_default() += 1;
    }
    println!(
        "{}: {} points ({} non-finite dropped), {} slice points, {} clusters, {} candidates, {} stems -> {} (status {:?})",
        a.cloud.display(),
        cloud.len(),
        cloud.dropped_non_finite,
        st.slice.points.len(),
        st.slice.n_clusters,
        st.candidates.len(),
        st.stems.stems.len(),
        a.output.display(),
        st.status
    );
    println!("rejected: {reasons:?}");
    if let Some(mb) = super::usage::peak_rss_mb() {
        println!("peak_rss_mb={mb:.1}");
    }
    Ok(())
}

/// Writes the candidates as CSV (world x, y; radius; rmse; points; reason).
fn write_candidates(path: &std::path::Path, o: &[f64; 3], cands: &[lidar::reject::Candidate]) -> Result<()> {
    let mut s = String::from(
        "x,y,radius_m,rmse_m,n_points,n_inner,inner_radius_m,outer_radius_m,spacing_m,far_side_fraction,reason\n",
    );
    let opt = |v: Option<f64>| v.map_or(String::new(), |x| format!("{x:.4}"));
    for c in cands {
        let (x, y, r, e) =
            c.circle.map_or((f64::NAN, f64::NAN, f64::NAN, f64::NAN), |f| (o[0] + f.cx, o[1] + f.cy, f.r, f.rmse));
        let reason = c.reason.map_or("accepted".to_string(), |r| format!("{r:?}"));
        s.push_str(&format!(
            "{x:.4},{y:.4},{r:.4},{e:.4},{},{},{},{},{:.4},{},{reason}\n",
            c.n_points,
            c.n_inner,
            opt(c.inner_radius_m),
            opt(c.outer_radius_m),
            c.spacing_m,
            opt(c.far_side_fraction)
        ));
    }
    canopus::io::maps::write_atomic(path, s.as_bytes())
}
