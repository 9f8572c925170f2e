//! Overhead pipeline (thesis ch. 3): an orthophoto or a canopy height model -> crowns -> the
//! constellation map S.
//!
//! RGB source ([`run_rgb`]):
//! 0. area-averaged to the working resolution (`resample`; the thesis preset keeps the
//!    native one), so every later stage, and every grid in [`CrownStages`], is at
//!    [`work_georef`]'s resolution;
//! 1. vegetation index above a threshold ([`green`]; the thesis's `g - r/2 - b/2 > 13` by
//!    default, or ExG, ExG-ExR, VARI, NDVI, darkness), or the canopy probability of a
//!    classifier trained from labels ([`pixel_model`]);
//! 2. luminance grey of the vegetation pixels;
//! 3. Gaussian blur ([`blur`]);
//! 4. binary image, 5. removal of objects below the noise area ([`binary`]);
//! 6. exact Euclidean distance transform ([`distance`]);
//! 7. marker-controlled watershed ([`watershed`]) of the grey-weighted distance transform
//!    (`gwdt`; the thesis floods the EDT itself);
//! 8. crown classifier (diameter, eccentricity), 9. centroids in world coordinates ([`classify`]).
//!
//! CHM source (`run_chm`, see `chm`): treetops as local maxima in a window that grows with
//! height, watershed of the inverted CHM from those tops, then the same classifier.
//!
//! Big images are processed in overlapping tiles by [`tiles::run_tiled`].

pub mod binary;
pub mod blur;
pub(crate) mod chm;
pub mod classify;
pub mod distance;
pub(crate) mod dynamic;
pub(crate) mod entry;
pub mod green;
pub(crate) mod gwdt;
pub mod merge;
pub mod pixel_model;
#[cfg(not(target_arch = "wasm32"))]
pub mod region;
pub mod render;
pub(crate) mod resample;
pub mod resume;
pub mod scene;
pub mod tiles;
pub(crate) mod timing;
mod validate;
pub mod watershed;

use serde::{Deserialize, Serialize};

use crate::error::{Error, Result};
use crate::geo::GeoRef;
use crate::io::geotiff::{Raster, SampleKind};
use crate::map::{Constellation, MapTree};
use crate::raster::Grid;

pub use binary::BinaryParams;
pub use blur::BlurParams;
pub use chm::ChmParams;
pub use classify::{ClassifyParams, Crown, Position, Verdict};
pub use entry::{crowns, CrownOptions, Overhead};
pub use green::{GreenParams, Index};
pub use merge::MergeParams;
pub use resample::ResampleParams;
pub use scene::SceneStats;
pub use timing::StageTimes;
pub use watershed::WatershedParams;

/// Which overhead source to read.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "snake_case")]
pub enum Source {
    /// RGB orthophoto (thesis method).
    #[default]
    Rgb,
    /// Canopy height model (single float band, metres).
    Chm,
    /// RGB when the raster has 3+ bands, CHM when it has one float band.
    Auto,
}

/// All parameters of the overhead pipeline, one struct per stage, lengths in metres.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, Default)]
#[serde(default, deny_unknown_fields)]
pub struct CrownParams {
    /// Which source to read the raster as. Default [`Source::Rgb`].
    pub source: Source,
    /// RGB only: the working resolution (stage 0).
    pub resample: ResampleParams,
    /// RGB only: vegetation index and its threshold (stage 1).
    pub green: GreenParams,
    /// RGB only: Gaussian blur (stage 3).
    pub blur: BlurParams,
    /// RGB only: binary image and noise removal (stages 4 and 5).
    pub binary: BinaryParams,
    /// RGB only: relief and markers of the watershed (stage 7).
    pub watershed: WatershedParams,
    /// RGB only: merging of over-segmented crowns after the watershed (stage 7b).
    pub merge: MergeParams,
    /// Crown classifier and crown position (stages 8 and 9), for both sources.
    pub classify: ClassifyParams,
    /// CHM only: height threshold, treetop window and smoothing of the CHM pipeline.
    pub chm: ChmParams,
}

/// Every intermediate of one run, for the CLI, the GUI and Rerun.
#[derive(Debug, Clone, Default)]
pub struct CrownStages {
    /// The vegetation index of `green.index` (NaN = no data). RGB only.
    pub green_index: Option<Grid<f32>>,
    /// Vegetation mask (RGB: green index > t; CHM: height >= minimum).
    pub mask: Grid<bool>,
    /// Luminance grey of the vegetation pixels (RGB), or the CHM heights.
    pub grey: Grid<f32>,
    /// Blurred grey (RGB) or smoothed CHM.
    pub blurred: Grid<f32>,
    /// Binary image before noise removal.
    pub binary: Grid<bool>,
    /// Binary image after removal of small objects.
    pub cleaned: Grid<bool>,
    /// Distance transform in metres (RGB only; `f32::MAX` when no background exists).
    pub distance: Option<Grid<f32>>,
    /// The relief the watershed floods (RGB only): the grey-weighted distance transform, or
    /// the distance transform itself when `watershed.grey_weight` is 0, plus any brightness
    /// term.
    pub relief: Option<Grid<f32>>,
    /// Watershed markers `(col, row)`; label `k + 1` grew from marker `k`.
    pub markers: Vec<(usize, usize)>,
    /// Watershed labels (0 = background).
    pub labels: Grid<u32>,
    /// Every region with its properties and classifier verdict.
    pub crowns: Vec<Crown>,
    /// The valid crowns as the constellation map.
    pub constellation: Constellation,
    /// Wall-clock milliseconds of each stage of this run.
    pub times: StageTimes,
}

/// Resolves `Source::Auto` for a raster.
pub fn resolve_source(r: &Raster, s: Source) -> Source {
    resolve_source_of(r.bands.len(), r.kind, s)
}

/// Resolves `Source::Auto` for a raster of `bands` bands of `kind` samples.
pub fn resolve_source_of(bands: usize, kind: SampleKind, s: Source) -> Source {
    match s {
        Source::Auto if bands == 1 && matches!(kind, SampleKind::F32 | SampleKind::F64) => Source::Chm,
        Source::Auto => Source::Rgb,
        other => other,
    }
}

/// Runs the pipeline on a decoded raster with the source chosen by `p.source`.
pub fn run(r: &Raster, p: &CrownParams) -> Result<CrownStages> {
    run_in_scene(r, p, &SceneStats::default())
}

/// [`run`] on a window of a bigger image or region, with the whole's statistics `scene`
/// (see [`scene`]; the CHM pipeline uses none).
pub fn run_in_scene(r: &Raster, p: &CrownParams, scene: &SceneStats) -> Result<CrownStages> {
    p.validate()?;
    check_raster(r)?;
    match resolve_source(r, p.source) {
        Source::Chm => chm::run_chm(r, p),
        _ => run_rgb_in(r, p, scene),
    }
}

fn check_raster(r: &Raster) -> Result<()> {
    if r.width() < 2 || r.height() < 2 {
        return Err(Error::format(
            &r.path,
            format!("{}x{} image is too small for crown detection", r.width(), r.height()),
        ));
    }
    if !(r.georef.pixel_m.is_finite() && r.georef.pixel_m > 0.0) {
        return Err(Error::format(&r.path, "pixel size is not a positive number of metres"));
    }
    Ok(())
}

/// The block size of the working resolution for this raster and these parameters (1 = the
/// native resolution; always 1 for a CHM).
pub fn work_factor(r: &Raster, p: &CrownParams) -> usize {
    match resolve_source(r, p.source) {
        Source::Chm => 1,
        _ => resample::factor(r.georef.pixel_m, &p.resample),
    }
}

/// The georeference of the grids in [`CrownStages`] (the working raster's) for a run of `p`
/// on `r`: the raster's own when [`work_factor`] is 1.
pub fn work_georef(r: &Raster, p: &CrownParams) -> GeoRef {
    resample::scaled_georef(&r.georef, work_factor(r, p), r.width(), r.height())
}

/// The thesis's RGB pipeline, stage by stage, at the working resolution. Crown centroids
/// (`Crown::centroid_px`) are given in pixels of `r`; markers and grids in working pixels.
pub fn run_rgb(r: &Raster, p: &CrownParams) -> Result<CrownStages> {
    run_rgb_in(r, p, &SceneStats::default())
}

/// [`run_rgb`] with the statistics `scene`.
fn run_rgb_in(r: &Raster, p: &CrownParams, scene: &SceneStats) -> Result<CrownStages> {
    let own = green::check_green(r, &p.green)?;
    let scene = SceneStats { scale: Some(scene.scale.unwrap_or(own)), ..*scene };
    let k = resample::factor(r.georef.pixel_m, &p.resample);
    if k == 1 {
        return run_rgb_native(r, p, &scene);
    }
    let mut times = StageTimes::default();
    let work = times.time("resample", || resample::downsample(r, k)); // 0. working resolution
    let mut s = run_rgb_native(&work, p, &scene)?;
    times.merge(&s.times);
    s.times = times;
    for c in &mut s.crowns {
        c.centroid_px = (c.centroid_px.0 * k as f64, c.centroid_px.1 * k as f64);
    }
    Ok(s)
}

/// Stages 1-9 on `r` at its own resolution (`scene.scale`, always given, brings its samples
/// to 0-255).
fn run_rgb_native(r: &Raster, p: &CrownParams, scene: &SceneStats) -> Result<CrownStages> {
    let px = r.georef.pixel_m;
    let scale = scene.scale.unwrap_or(1.0);
    let mut t = StageTimes::default();
    let index = t.time("green_index", || green::green_index(r, scale, &p.green)); // 1. index
    let mask = t.time("green_mask", || green::green_mask(&index, &p.green)); //    > t
    let grey = t.time("grey", || green::grey(r, scale, &mask)); // 2. luminance grey
    let blurred = t.time("blur", || blur::blur(&grey, &p.blur, px)); // 3. Gaussian blur
    let level_of = scene.grey_mean.or_else(|| grey.mean_on(&mask));
    let bin = t.time("binary", || binary::binarize_about(&blurred, level_of, &p.binary)); // 4. binary
    let cleaned = t.time("noise", || binary::remove_small(&bin, &p.binary, px)); // 5. noise removal
    let dist = t.time("edt", || distance::distance_transform(&cleaned, px)); // 6. EDT (metres)
    let surface = t.time("relief", || watershed::surface_in(&dist, &grey, &cleaned, &p.watershed, px, scene)); // 7.
    let markers = t.time("markers", || watershed::markers(&surface, &dist, &cleaned, &p.watershed, px));
    let labels = t.time("flood", || watershed::watershed(&surface, &cleaned, &markers, px));
    let max_d_px = p.classify.max_diameter_m / px;
    let (labels, markers) = t.time("merge", || merge::merge(&labels, &surface, &markers, max_d_px, &p.merge));
    let crowns = t.time("classify", || {
        let mut crowns = classify::regions(&labels, markers.len(), &r.georef); // 8. properties
        if p.classify.position == Position::Marker {
            classify::place_at_markers(&mut crowns, &markers, &r.georef);
        }
        classify::classify(&mut crowns, &p.classify); //    classifier
        crowns
    });
    let constellation = to_constellation(&crowns, &r.georef); // 9. world coordinates
    Ok(CrownStages {
        green_index: Some(index),
        mask,
        grey,
        blurred,
        binary: bin,
        cleaned,
        distance: Some(dist),
        relief: Some(surface),
        markers,
        labels,
        crowns,
        constellation,
        times: t,
    })
}

/// The valid crowns as a constellation map in the raster's map CRS.
pub fn to_constellation(crowns: &[Crown], georef: &GeoRef) -> Constellation {
    let trees = crowns
        .iter()
        .filter(|c| c.verdict == Verdict::Valid)
        .map(|c| MapTree {
            easting: c.easting,
            northing: c.northing,
            diameter_m: c.diameter_m,
            eccentricity: c.eccentricity,
            area_m2: c.area_m2,
            height_m: c.height_m,
            stem_radius_m: None,
        })
        .collect();
    Constellation { crs: Some(georef.map_crs), trees }
}
