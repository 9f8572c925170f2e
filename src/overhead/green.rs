//! Stage 1-2: a vegetation index thresholded into the vegetation mask (the thesis's green
//! index `g - r/2 - b/2 > 13` by default; see [`Index`] for the others), or the canopy
//! probability of a classifier trained from labels ([`Method::Classifier`]), and the
//! luminance grey image of the vegetation pixels.

use serde::{Deserialize, Serialize};

use crate::error::{Error, Result};
use crate::io::geotiff::{Raster, SampleKind};
use crate::raster::Grid;

use super::pixel_model::PixelModel;

/// Luminance weights (ITU-R BT.601, as MATLAB's `rgb2gray`).
const LUMA: [f32; 3] = [0.299, 0.587, 0.114];

/// The vegetation index of the first stage. Each is free of units and of the sensor's bit
/// depth except `Gmr` and `Dark`, which are on a 0-255 scale; a pixel is vegetation when its
/// index is above [`GreenParams::threshold`].
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize, Default)]
#[serde(rename_all = "snake_case")]
pub enum Index {
    /// `g - r/2 - b/2` on a 0-255 scale (thesis); sunlit canopy on darker or browner ground.
    #[default]
    Gmr,
    /// Excess green `2g - r - b` of the chromatic coordinates (each band over `r + g + b`),
    /// -1..2.
    Exg,
    /// Excess green minus excess red (`1.4r - g`) of the chromatic coordinates, -2.4..3.
    ExgExr,
    /// `(g - r) / (g + r - b)`, the visible atmospherically resistant index, clipped to -1..1.
    Vari,
    /// `(nir - r) / (nir + r)` with the fourth band as near infrared, -1..1.
    Ndvi,
    /// Darkness `255 - luminance` (0-255): dark canopy on a bright ground, whatever its colour.
    Dark,
}

impl Index {
    /// Every index, in the order above.
    pub const ALL: [Index; 6] = [Index::Gmr, Index::Exg, Index::ExgExr, Index::Vari, Index::Ndvi, Index::Dark];

    /// The threshold a preset gets when it names the index without one.
    pub fn default_threshold(self) -> f32 {
        match self {
            Index::Gmr => 13.0,
            Index::Exg => 0.05,
            Index::ExgExr | Index::Vari => 0.0,
            Index::Ndvi => 0.2,
            Index::Dark => 140.0,
        }
    }

    /// The span of thresholds worth trying (the tuner's range).
    pub fn threshold_range(self) -> (f32, f32) {
        match self {
            Index::Gmr => (0.0, 40.0),
            Index::Exg => (-0.05, 0.3),
            Index::ExgExr => (-0.4, 0.4),
            Index::Vari => (-0.3, 0.4),
            Index::Ndvi => (0.0, 0.6),
            Index::Dark => (60.0, 220.0),
        }
    }

    /// The bands the index reads (3, or 4 with a near-infrared band).
    pub fn bands(self) -> usize {
        if self == Index::Ndvi {
            4
        } else {
            3
        }
    }

    /// Its name in presets and on the command line.
    pub fn name(self) -> &'static str {
        match self {
            Index::Gmr => "gmr",
            Index::Exg => "exg",
            Index::ExgExr => "exg_exr",
            Index::Vari => "vari",
            Index::Ndvi => "ndvi",
            Index::Dark => "dark",
        }
    }

    /// The index of one pixel: `px` holds r, g, b (and nir for `Ndvi`) in the raster's own
    /// scale, `scale` brings them to 0-255.
    #[inline]
    pub fn of(self, px: [f32; 4], scale: f32) -> f32 {
        let [r, g, b, nir] = px;
        let ratio = |num: f32, den: f32| if den.abs() > 1e-6 { num / den } else { 0.0 };
        match self {
            Index::Gmr => scale * (g - 0.5 * r - 0.5 * b),
            Index::Exg => ratio(2.0 * g - r - b, r + g + b),
            Index::ExgExr => ratio(3.0 * g - 2.4 * r - b, r + g + b),
            Index::Vari => ratio(g - r, g + r - b).clamp(-1.0, 1.0),
            Index::Ndvi => ratio(nir - r, nir + r),
            Index::Dark => 255.0 - scale * luma(r, g, b),
        }
    }
}

/// How the first stage tells vegetation from the rest.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize, Default)]
#[serde(rename_all = "snake_case")]
pub enum Method {
    /// A fixed vegetation index ([`GreenParams::index`]) above the threshold.
    #[default]
    Index,
    /// The canopy probability of a classifier trained from labels ([`GreenParams::model`],
    /// see [`super::pixel_model`]) above the threshold.
    Classifier,
}

/// The classifier's default probability threshold.
pub const CLASSIFIER_THRESHOLD: f32 = 0.5;

/// Vegetation stage parameters.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(from = "GreenSpec")]
pub struct GreenParams {
    /// Index or classifier (default index).
    pub method: Method,
    /// Which index (default [`Index::Gmr`], the thesis's).
    pub index: Index,
    /// Vegetation when the index (or the canopy probability) is above this, in the index's
    /// units. Default 13 for `Gmr` (thesis), [`Index::default_threshold`] for the others and
    /// 0.5 for the classifier when a preset leaves it out.
    pub threshold: f32,
    /// The trained classifier of `method = "classifier"` (`canopus tune crowns` writes it).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub model: Option<PixelModel>,
}

/// [`GreenParams`] as a preset writes it: the threshold may be left out.
#[derive(Deserialize, Default)]
#[serde(default, deny_unknown_fields)]
struct GreenSpec {
    method: Method,
    index: Index,
    threshold: Option<f32>,
    model: Option<PixelModel>,
}

impl From<GreenSpec> for GreenParams {
    fn from(s: GreenSpec) -> Self {
        let default = match s.method {
            Method::Index => s.index.default_threshold(),
            Method::Classifier => CLASSIFIER_THRESHOLD,
        };
        GreenParams { method: s.method, index: s.index, threshold: s.threshold.unwrap_or(default), model: s.model }
    }
}

impl Default for GreenParams {
    fn default() -> Self {
        GreenParams::of(Index::Gmr)
    }
}

impl GreenParams {
    /// `index` at its default threshold.
    pub fn of(index: Index) -> Self {
        GreenParams { method: Method::Index, index, threshold: index.default_threshold(), model: None }
    }

    /// The classifier `model` at its default threshold.
    pub fn classifier(model: PixelModel) -> Self {
        GreenParams {
            method: Method::Classifier,
            threshold: CLASSIFIER_THRESHOLD,
            model: Some(model),
            ..Self::default()
        }
    }

    /// The span of thresholds worth trying (the tuner's range).
    pub fn threshold_range(&self) -> (f32, f32) {
        match self.method {
            Method::Index => self.index.threshold_range(),
            Method::Classifier => (0.2, 0.8),
        }
    }

    /// The first stage these params run: the method, and the index when it is one.
    pub fn stage(&self) -> (Method, Option<Index>) {
        (self.method, (self.method == Method::Index).then_some(self.index))
    }

    /// After an edit from `was`: a new first stage (method or index) takes its own default
    /// threshold, since one index's threshold means nothing on another's scale.
    pub fn follow_stage(&mut self, was: &GreenParams) {
        if self.stage() != was.stage() {
            self.threshold = match self.method {
                Method::Index => self.index.default_threshold(),
                Method::Classifier => CLASSIFIER_THRESHOLD,
            };
        }
    }

    /// `Err` when the classifier is chosen without a valid model.
    pub fn check(&self) -> Result<()> {
        match (self.method, &self.model) {
            (Method::Classifier, None) => Err(Error::param(
                None,
                "crowns.green.method classifier needs crowns.green.model: train one with `canopus tune crowns`",
            )),
            (Method::Classifier, Some(m)) => m.check(),
            (Method::Index, _) => Ok(()),
        }
    }
}

/// The factor that brings the raster's samples to a 0-255 scale: 8-bit as is, 16-bit /257,
/// float rasters by their range (0-1 reflectance -> x255).
pub fn rgb_scale(r: &Raster) -> f32 {
    let max = || {
        (0..r.bands[0].len())
            .filter(|&i| r.is_valid(i))
            .map(|i| r.bands[..3].iter().map(|b| b.data[i]).fold(0.0f32, f32::max))
            .fold(0.0f32, f32::max)
    };
    match r.kind {
        SampleKind::U8 | SampleKind::U16 => scale_for(r.kind, 0.0),
        _ => scale_for(r.kind, max()),
    }
}

/// The 0-255 scale of samples of `kind` whose largest valid value is `max` (read only for
/// float and signed kinds).
pub fn scale_for(kind: SampleKind, max: f32) -> f32 {
    match kind {
        SampleKind::U8 => 1.0,
        SampleKind::U16 => 255.0 / 65535.0,
        _ if max <= 1.0 => 255.0,
        _ if max <= 255.0 => 1.0,
        _ => 255.0 / 65535.0,
    }
}

/// Checks the raster is colour (>= 3 bands) and returns its 0-255 scale factor.
pub fn check_rgb(r: &Raster) -> Result<f32> {
    check_bands(r, Index::Gmr)
}

/// Checks the raster has what the first stage `p` reads (the bands of its index, or the
/// height model its classifier was trained with) and returns its 0-255 scale factor.
pub fn check_green(r: &Raster, p: &GreenParams) -> Result<f32> {
    if let (Method::Classifier, Some(m)) = (p.method, &p.model) {
        m.check_input(r)?;
    }
    check_bands(r, p.index)
}

/// Checks the raster has the bands `index` reads and returns its 0-255 scale factor.
pub fn check_bands(r: &Raster, index: Index) -> Result<f32> {
    if r.bands.len() < 3 {
        return Err(Error::format(
            &r.path,
            format!(
                "{} band(s): the RGB crown pipeline needs 3 or more (use --source chm for a height model)",
                r.bands.len()
            ),
        ));
    }
    if r.bands.len() < index.bands() {
        return Err(Error::format(
            &r.path,
            format!(
                "{} bands: green.index {} needs a near-infrared fourth band (choose another index)",
                r.bands.len(),
                index.name()
            ),
        ));
    }
    Ok(rgb_scale(r))
}

/// The vegetation index of `p` of every pixel, or its classifier's canopy probability; NaN
/// where the pixel holds no data.
pub fn green_index(r: &Raster, scale: f32, p: &GreenParams) -> Grid<f32> {
    match (p.method, &p.model) {
        (Method::Classifier, Some(m)) => m.probability(r, scale),
        _ => index_grid(r, scale, p.index),
    }
}

/// The vegetation index `index` of every pixel; NaN where the pixel holds no data.
pub fn index_grid(r: &Raster, scale: f32, index: Index) -> Grid<f32> {
    let n = r.bands[0].len();
    let (rb, gb, bb) = (&r.bands[0].data, &r.bands[1].data, &r.bands[2].data);
    let nir = r.bands.get(3).filter(|_| index == Index::Ndvi).map(|b| &b.data);
    let at = |i: usize| index.of([rb[i], gb[i], bb[i], nir.map_or(0.0, |b| b[i])], scale);
    let data = if r.all_valid() && index == Index::Gmr {
        (0..n).map(|i| scale * (gb[i] - 0.5 * rb[i] - 0.5 * bb[i])).collect() // this loop vectorises
    } else if r.all_valid() {
        (0..n).map(at).collect()
    } else {
        (0..n).map(|i| if r.is_valid(i) { at(i) } else { f32::NAN }).collect()
    };
    Grid::from_vec(r.width(), r.height(), data)
}

/// Vegetation mask: index above the threshold.
pub fn green_mask(index: &Grid<f32>, p: &GreenParams) -> Grid<bool> {
    index.map(|&v| v > p.threshold)
}

/// Luminance grey (0-255) of the vegetation pixels, 0 elsewhere.
pub fn grey(r: &Raster, scale: f32, mask: &Grid<bool>) -> Grid<f32> {
    let (rb, gb, bb) = (&r.bands[0].data, &r.bands[1].data, &r.bands[2].data);
    let data =
        mask.data.iter().enumerate().map(|(i, &m)| if m { scale * luma(rb[i], gb[i], bb[i]) } else { 0.0 }).collect();
    Grid::from_vec(mask.width, mask.height, data)
}

/// The luminance of one pixel, in its samples' scale.
pub fn luma(r: f32, g: f32, b: f32) -> f32 {
    LUMA[0] * r + LUMA[1] * g + LUMA[2] * b
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::geo::{Crs, GeoRef, GeoTransform};

    #[test]
    fn a_new_index_takes_its_own_threshold_and_an_edit_keeps_it() {
        let was = GreenParams::default();
        let mut g = GreenParams { index: Index::Exg, ..was.clone() };
        g.follow_stage(&was);
        assert_eq!(g.threshold, Index::Exg.default_threshold());
        let was = g.clone();
        g.threshold = 0.12;
        g.follow_stage(&was);
        assert_eq!(g.threshold, 0.12);
    }

    fn raster(px: &[[f32; 3]]) -> Raster {
        let w = px.len();
        let band = |b: usize| Grid::from_vec(w, 1, px.iter().map(|p| p[b]).collect());
        Raster {
            bands: vec![band(0), band(1), band(2)],
            kind: SampleKind::U8,
            nodata: None,
            georef: GeoRef::new(GeoTransform::north_up(0.0, 0.0, 1.0, 1.0), Crs::from_epsg(32617).unwrap(), w, 1),
            path: "t.tif".into(),
            height: None,
        }
    }

    #[test]
    fn index_and_threshold() {
        let r = raster(&[[100.0, 120.0, 100.0], [100.0, 114.0, 100.0], [10.0, 200.0, 10.0]]);
        let gi = index_grid(&r, 1.0, Index::Gmr);
        assert_eq!(gi.data, vec![20.0, 14.0, 190.0]);
        let m = green_mask(&gi, &GreenParams { threshold: 14.0, ..GreenParams::default() });
        assert_eq!(m.data, vec![true, false, true]);
        let g = grey(&r, 1.0, &m);
        assert!((g.data[0] - (29.9 + 70.44 + 11.4)).abs() < 1e-3 && g.data[1] == 0.0);
    }

    #[test]
    fn grey_image_has_no_rgb_bands_error() {
        let mut r = raster(&[[1.0, 2.0, 3.0]]);
        r.bands.truncate(1);
        assert!(check_rgb(&r).unwrap_err().to_string().contains("t.tif"));
    }

    #[test]
    fn every_index_separates_a_leaf_from_grass_or_soil_as_documented() {
        let (leaf, soil, bright_grass) =
            ([52.0, 98.0, 44.0, 200.0], [128.0, 104.0, 80.0, 140.0], [150.0, 200.0, 90.0, 0.0]);
        for i in [Index::Gmr, Index::Exg, Index::ExgExr, Index::Vari, Index::Ndvi] {
            let t = i.default_threshold();
            assert!(i.of(leaf, 1.0) > t && i.of(soil, 1.0) <= t, "{i:?}: {} {}", i.of(leaf, 1.0), i.of(soil, 1.0));
        }
        // The grass is greener than the leaf: only darkness tells the dark leaf from it.
        assert!(Index::Gmr.of(bright_grass, 1.0) > Index::Gmr.of(leaf, 1.0));
        let t = Index::Dark.default_threshold();
        assert!(Index::Dark.of(leaf, 1.0) > t && Index::Dark.of(bright_grass, 1.0) <= t);
        // Ratios do not depend on the bit depth; black gives 0, not NaN.
        assert!((Index::Exg.of(leaf.map(|v| v * 257.0), 1.0) - Index::Exg.of(leaf, 1.0)).abs() < 1e-6);
        assert_eq!(Index::Vari.of([0.0; 4], 1.0), 0.0);
    }

    #[test]
    fn a_preset_naming_an_index_alone_gets_its_threshold_and_ndvi_needs_four_bands() {
        let p: GreenParams = serde_json::from_str(r#"{"index": "exg"}"#).unwrap();
        assert_eq!(p, GreenParams::of(Index::Exg));
        let p: GreenParams = serde_json::from_str(r#"{"threshold": 20}"#).unwrap();
        assert_eq!(p, GreenParams { threshold: 20.0, ..GreenParams::default() });
        let p: GreenParams = serde_json::from_str(r#"{"method": "classifier"}"#).unwrap();
        assert!(p.threshold == 0.5 && p.check().unwrap_err().to_string().contains("tune crowns"));
        assert!(serde_json::from_str::<GreenParams>(r#"{"treshold": 20}"#)
            .unwrap_err()
            .to_string()
            .contains("treshold"));
        let back: GreenParams =
            serde_json::from_str(&serde_json::to_string(&GreenParams::of(Index::Dark)).unwrap()).unwrap();
        assert_eq!(back, GreenParams::of(Index::Dark));
        let e = check_bands(&raster(&[[1.0, 2.0, 3.0], [1.0, 2.0, 3.0]]), Index::Ndvi).unwrap_err().to_string();
        assert!(e.contains("t.tif") && e.contains("ndvi"), "{e}");
    }
}
