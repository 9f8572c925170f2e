//! Resuming the RGB overhead pipeline from a given stage (for live tuning in the GUI).
//!
//! 1. [`first_changed`] compares two [`CrownParams`] and names the earliest stage whose
//!    parameters differ.
//! 2. [`resume`] reuses every intermediate of the previous [`CrownStages`] before that stage
//!    and recomputes only the stages after it, with the same stage functions as [`run_rgb`].
//!
//! A change of source, a CHM raster or missing intermediates fall back to a full [`run`].

use crate::error::Result;
use crate::io::geotiff::Raster;
use crate::raster::Grid;

use super::{
    binary, blur, classify, distance, green, merge, resolve_source, run, run_rgb, to_constellation, watershed,
    CrownParams, CrownStages, Position, Source, StageTimes,
};

/// The first stage a parameter change affects, in pipeline order.
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord)]
pub enum Stage {
    /// Vegetation index or classifier: the index grid and everything after.
    Index,
    /// Green threshold: mask, grey and everything after (the green index is kept).
    Green,
    /// Gaussian blur and after.
    Blur,
    /// Binary level, noise removal and after.
    Binary,
    /// Watershed relief, markers, flood and after.
    Watershed,
    /// Merge by shape (needs the un-merged labels, so it re-floods: same as `Watershed`).
    Merge,
    /// Region properties and the classifier only.
    Classify,
}

/// The earliest stage whose parameters differ between `old` and `new`, `None` when equal.
/// A change of `source` or of the CHM parameters is reported as `Green` (a full run).
pub fn first_changed(old: &CrownParams, new: &CrownParams) -> Option<Stage> {
    if old.source != new.source || old.chm != new.chm {
        Some(Stage::Green)
    } else if (old.green.method, old.green.index, &old.green.model)
        != (new.green.method, new.green.index, &new.green.model)
    {
        Some(Stage::Index)
    } else if old.green != new.green {
        Some(Stage::Green)
    } else if old.blur != new.blur {
        Some(Stage::Blur)
    } else if old.binary != new.binary {
        Some(Stage::Binary)
    } else if old.watershed != new.watershed {
        Some(Stage::Watershed)
    } else if old.merge != new.merge {
        Some(Stage::Merge)
    } else if old.classify != new.classify {
        Some(Stage::Classify)
    } else {
        None
    }
}

/// Recomputes the stages from `from` on, reusing `prev` (computed on the same raster) before it.
pub fn resume(r: &Raster, p: &CrownParams, prev: &CrownStages, from: Stage) -> Result<CrownStages> {
    p.validate()?;
    if resolve_source(r, p.source) == Source::Chm || !same_shape(r, prev) {
        return run(r, p);
    }
    if prev.green_index.is_none() {
        return run_rgb(r, p);
    }
    let px = r.georef.pixel_m;
    let mut st = prev.clone();
    let mut t = StageTimes::default(); // only the stages run again
    let scale = green::check_green(r, &p.green)?;
    if from <= Stage::Index {
        st.green_index = Some(t.time("green_index", || green::green_index(r, scale, &p.green)));
        // 1.
    }
    if from <= Stage::Green {
        let index = st.green_index.as_ref().expect("kept or computed above");
        st.mask = t.time("green_mask", || green::green_mask(index, &p.green)); // 1. index > t
        st.grey = t.time("grey", || green::grey(r, scale, &st.mask)); // 2. luminance grey
    }
    if from <= Stage::Blur {
        st.blurred = t.time("blur", || blur::blur(&st.grey, &p.blur, px)); // 3. Gaussian blur
    }
    if from <= Stage::Binary {
        st.binary = t.time("binary", || binary::binarize(&st.blurred, &st.grey, &st.mask, &p.binary)); // 4.
        st.cleaned = t.time("noise", || binary::remove_small(&st.binary, &p.binary, px)); // 5. noise removal
        st.distance = Some(t.time("edt", || distance::distance_transform(&st.cleaned, px)));
        // 6. EDT
    }
    if from <= Stage::Merge {
        flood(&mut st, p, px, &mut t); // 7. watershed + merge
    }
    t.time("classify", || classify_crowns(&mut st, r, p)); // 8-9. classifier, world coordinates
    st.times = t;
    Ok(st)
}

/// Whether `prev` was computed on a raster of this size.
fn same_shape(r: &Raster, prev: &CrownStages) -> bool {
    prev.mask.width == r.width() && prev.mask.height == r.height()
}

/// Watershed relief, markers, flood and merge by shape into `st.labels` / `st.markers`.
fn flood(st: &mut CrownStages, p: &CrownParams, px: f64, t: &mut StageTimes) {
    let empty = Grid::filled(st.cleaned.width, st.cleaned.height, 0.0f32);
    let dist = st.distance.as_ref().unwrap_or(&empty);
    let surface = t.time("relief", || watershed::surface(dist, &st.grey, &st.cleaned, &p.watershed, px));
    let markers = t.time("markers", || watershed::markers(&surface, dist, &st.cleaned, &p.watershed, px));
    let labels = t.time("flood", || watershed::watershed(&surface, &st.cleaned, &markers, px));
    let max_d_px = p.classify.max_diameter_m / px;
    let (labels, markers) = t.time("merge", || merge::merge(&labels, &surface, &markers, max_d_px, &p.merge));
    st.labels = labels;
    st.markers = markers;
    st.relief = Some(surface);
}

/// Region properties, the classifier and the constellation from `st.labels`.
fn classify_crowns(st: &mut CrownStages, r: &Raster, p: &CrownParams) {
    let mut crowns = classify::regions(&st.labels, st.markers.len(), &r.georef);
    if p.classify.position == Position::Marker {
        classify::place_at_markers(&mut crowns, &st.markers, &r.georef);
    }
    classify::classify(&mut crowns, &p.classify);
    st.constellation = to_constellation(&crowns, &r.georef);
    st.crowns = crowns;
}
