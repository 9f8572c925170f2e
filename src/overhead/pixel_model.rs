//! The canopy classifier of the first stage (`green.method = "classifier"`), for scenes where
//! no fixed index tells canopy from ground: a linear SVM on per-pixel colour and texture,
//! trained from the user's crown labels, kept in the preset as a few numbers.
//!
//! 1. Features of a pixel ([`FEATURE_NAMES`]): its chromatic red and green, VARI, the
//!    thesis's `g - r/2 - b/2` and its luminance (0-255), and the mean and standard deviation
//!    of the luminance over a square of about [`WINDOW_M`] (local brightness and texture);
//!    and [`HEIGHT_FEATURE`], the canopy height in metres, when the raster carries a canopy
//!    height model on its grid ([`Raster::height`]; no data counts as 0 m).
//! 2. [`train`]: the pixels within [`CANOPY_SHARE`] of a label's radius of its centre are
//!    canopy; the pixels of the labelled area farther than [`GROUND_FACTOR`] radii from every
//!    label are not (label every crown of the area you label). At most [`MAX_SAMPLES`] of
//!    each, drawn with a seed; standardised; then the linear SVM solver of the ground filter
//!    (`lidar::svm::train_dcd`, classes weighted equally).
//! 3. [`PixelModel::probability`]: the logistic of twice the decision value (0.5 on the
//!    hyperplane, 0.88 on the canopy margin), the map the GUI shows and the mask thresholds.

use rand::seq::SliceRandom;
use rand::SeedableRng;
use serde::{Deserialize, Serialize};

use crate::error::{Error, Result};
use crate::io::geotiff::Raster;
use crate::lidar::svm::{standardisation, train_dcd};
use crate::raster::Grid;

use super::green::{luma, Index};

/// Number of colour and texture features.
pub const N: usize = 7;
/// The colour and texture features, in the order of the model's weights.
pub const FEATURE_NAMES: [&str; N] = ["r_chroma", "g_chroma", "vari", "gmr", "luma", "luma_mean", "luma_std"];
/// The height feature, after the others, in a model trained on a raster with a height model.
pub const HEIGHT_FEATURE: &str = "chm_height_m";
/// Side of the square of the texture features, metres.
pub const WINDOW_M: f64 = 1.0;
/// Canopy samples lie within this share of a label's radius of its centre.
pub const CANOPY_SHARE: f64 = 0.4;
/// Ground samples lie farther than this many radii from every label.
pub const GROUND_FACTOR: f64 = 1.5;
/// Most samples of each class.
pub const MAX_SAMPLES: usize = 4000;
/// Soft-margin constant of the SVM.
const C: f64 = 1.0;

/// A trained canopy classifier.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct PixelModel {
    /// Feature names, in order (checked on load): [`FEATURE_NAMES`], then
    /// [`HEIGHT_FEATURE`] when the model reads a height model.
    pub features: Vec<String>,
    /// Feature means of the training pixels.
    pub mean: Vec<f64>,
    /// Feature standard deviations of the training pixels.
    pub scale: Vec<f64>,
    /// Hyperplane weights on the standardised features.
    pub weights: Vec<f64>,
    /// Hyperplane offset: canopy when `w . x + bias > 0`.
    pub bias: f64,
    /// Side of the texture square, metres.
    pub window_m: f64,
    /// Canopy and ground pixels trained on.
    pub samples: [usize; 2],
}

/// A labelled crown: centre (map coordinates) and radius, metres.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Disc {
    /// Easting.
    pub x: f64,
    /// Northing.
    pub y: f64,
    /// Radius, metres.
    pub r: f64,
}

impl PixelModel {
    /// `Err` naming the problem when the model does not fit this version's features.
    pub fn check(&self) -> Result<()> {
        let n = if self.uses_height() { N + 1 } else { N };
        if self.features.iter().take(N).map(String::as_str).ne(FEATURE_NAMES) || self.features.len() != n {
            return Err(Error::param(
                None,
                format!(
                    "crowns.green.model: features {:?} differ from {FEATURE_NAMES:?} (and {HEIGHT_FEATURE:?} last, if any)",
                    self.features
                ),
            ));
        }
        if [&self.mean, &self.scale, &self.weights].iter().any(|v| v.len() != n) {
            return Err(Error::param(
                None,
                format!("crowns.green.model: mean, scale and weights need {n} numbers each"),
            ));
        }
        let mut numbers = self.mean.iter().chain(&self.scale).chain(&self.weights).chain([&self.bias, &self.window_m]);
        if numbers.any(|v| !v.is_finite()) || self.scale.iter().any(|&s| s <= 0.0) || self.window_m <= 0.0 {
            return Err(Error::param(None, "crowns.green.model: its numbers must be finite, scales and window > 0"));
        }
        Ok(())
    }

    /// True when the model reads the canopy height ([`HEIGHT_FEATURE`]).
    pub fn uses_height(&self) -> bool {
        self.features.last().is_some_and(|f| f == HEIGHT_FEATURE)
    }

    /// The SVM's decision value of one feature vector (> 0: canopy); the height, last, is
    /// read only by a model that uses it.
    pub fn decision(&self, f: &[f32; N + 1]) -> f64 {
        let k = self.weights.len().min(N + 1);
        (0..k).map(|k| self.weights[k] * (f64::from(f[k]) - self.mean[k]) / self.scale[k]).sum::<f64>() + self.bias
    }

    /// `Err` naming the file when the model reads the canopy height and `r` carries none.
    pub fn check_input(&self, r: &Raster) -> Result<()> {
        if self.uses_height() && r.height.is_none() {
            return Err(Error::format(
                &r.path,
                "the canopy classifier was trained with a canopy height model: give the CHM on this image's grid (--height CHM.tif)",
            ));
        }
        Ok(())
    }

    /// The canopy probability of every pixel of `r` (samples times `scale` on 0-255); NaN
    /// where the pixel holds no data.
    pub fn probability(&self, r: &Raster, scale: f32) -> Grid<f32> {
        let t = Texture::of(r, scale, self.window_m);
        let data = (0..r.bands[0].len())
            .map(|i| {
                if r.is_valid(i) {
                    (1.0 / (1.0 + (-2.0 * self.decision(&t.features(r, scale, i))).exp())) as f32
                } else {
                    f32::NAN
                }
            })
            .collect();
        Grid::from_vec(r.width(), r.height(), data)
    }
}

/// Luminance and its local mean and standard deviation.
struct Texture {
    luma: Vec<f32>,
    mean: Vec<f32>,
    std: Vec<f32>,
}

impl Texture {
    fn of(r: &Raster, scale: f32, window_m: f64) -> Texture {
        let (rb, gb, bb) = (&r.bands[0].data, &r.bands[1].data, &r.bands[2].data);
        let luma: Vec<f32> = (0..rb.len()).map(|i| scale * luma(rb[i], gb[i], bb[i])).collect();
        let half = ((0.5 * window_m / r.georef.pixel_m).round() as usize).max(1);
        let mean = box_mean(&luma, r.width(), r.height(), half, f64::from);
        let sq = box_mean(&luma, r.width(), r.height(), half, |v| f64::from(v) * f64::from(v));
        let std = mean.iter().zip(&sq).map(|(&m, &s)| (s - m * m).max(0.0).sqrt() as f32).collect();
        Texture { luma, mean: mean.iter().map(|&m| m as f32).collect(), std }
    }

    fn features(&self, r: &Raster, scale: f32, i: usize) -> [f32; N + 1] {
        let px = [r.bands[0].data[i], r.bands[1].data[i], r.bands[2].data[i], 0.0];
        let sum = px[0] + px[1] + px[2];
        let chroma = |v: f32| if sum > 0.0 { v / sum } else { 1.0 / 3.0 };
        [
            chroma(px[0]),
            chroma(px[1]),
            Index::Vari.of(px, scale),
            Index::Gmr.of(px, scale),
            self.luma[i],
            self.mean[i],
            self.std[i],
            r.height.as_ref().map_or(0.0, |h| h.data[i]).max(0.0), // NaN (no data) counts as 0
        ]
    }
}

/// The mean of `f(v)` over the square of half-side `half` around each cell (clipped at the
/// edges), by summed-area table.
fn box_mean(v: &[f32], w: usize, h: usize, half: usize, f: impl Fn(f32) -> f64) -> Vec<f64> {
    let mut sat = vec![0.0f64; (w + 1) * (h + 1)];
    for y in 0..h {
        let mut row = 0.0;
        for x in 0..w {
            let x_ = v[y * w + x];
            row += if x_.is_finite() { f(x_) } else { 0.0 };
            sat[(y + 1) * (w + 1) + x + 1] = sat[y * (w + 1) + x + 1] + row;
        }
    }
    let mut out = Vec::with_capacity(w * h);
    for y in 0..h {
        let (y0, y1) = (y.saturating_sub(half), (y + half + 1).min(h));
        for x in 0..w {
            let (x0, x1) = (x.saturating_sub(half), (x + half + 1).min(w));
            let s = sat[y1 * (w + 1) + x1] - sat[y0 * (w + 1) + x1] - sat[y1 * (w + 1) + x0] + sat[y0 * (w + 1) + x0];
            out.push(s / ((y1 - y0) * (x1 - x0)) as f64);
        }
    }
    out
}

/// Trains the classifier on `r` (0-255 `scale`) from the crown labels `crowns` of the map
/// box `area` `[min_e, min_n, max_e, max_n]`, with the pixels of the `background` discs
/// (anywhere in the image) as more ground.
pub fn train(
    r: &Raster,
    scale: f32,
    crowns: &[Disc],
    background: &[Disc],
    area: [f64; 4],
    seed: u64,
) -> Result<PixelModel> {
    let (canopy, mut ground) = samples(r, crowns, area);
    ground.extend(background_pixels(r, background));
    ground.sort_unstable();
    ground.dedup();
    if canopy.is_empty() || ground.is_empty() {
        return Err(Error::Invalid(format!(
            "{}: the canopy classifier needs canopy and ground pixels in the labelled area ({} and {})",
            r.path.display(),
            canopy.len(),
            ground.len()
        )));
    }
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(seed);
    let pick = |mut v: Vec<usize>, rng: &mut rand_chacha::ChaCha8Rng| {
        v.shuffle(rng);
        v.truncate(MAX_SAMPLES);
        v
    };
    let (canopy, ground) = (pick(canopy, &mut rng), pick(ground, &mut rng));
    let t = Texture::of(r, scale, WINDOW_M);
    let f: Vec<[f32; N + 1]> = canopy.iter().chain(&ground).map(|&i| t.features(r, scale, i)).collect();
    let y: Vec<bool> = (0..f.len()).map(|k| k < canopy.len()).collect();
    let mut features = FEATURE_NAMES.map(String::from).to_vec();
    let (weights, bias, mean, sd) = if r.height.is_some() {
        features.push(HEIGHT_FEATURE.into());
        fit::<{ N + 1 }, { N + 2 }>(&f, &y, seed)
    } else {
        let colour: Vec<[f32; N]> = f.iter().map(|v| std::array::from_fn(|k| v[k])).collect();
        fit::<N, { N + 1 }>(&colour, &y, seed)
    };
    let m = PixelModel {
        features,
        mean,
        scale: sd,
        weights,
        bias,
        window_m: WINDOW_M,
        samples: [canopy.len(), ground.len()],
    };
    m.check()?;
    Ok(m)
}

/// The linear SVM on the standardised features `f` of `D` (with the bias, `B = D + 1`)
/// columns: weights, bias, feature means and standard deviations.
fn fit<const D: usize, const B: usize>(f: &[[f32; D]], y: &[bool], seed: u64) -> (Vec<f64>, f64, Vec<f64>, Vec<f64>) {
    let (mean, sd) = standardisation(f);
    let x: Vec<[f64; B]> = f
        .iter()
        .map(|v| {
            let mut row = [1.0; B];
            (0..D).for_each(|k| row[k] = (f64::from(v[k]) - mean[k]) / sd[k]);
            row
        })
        .collect();
    let w = train_dcd(&x, y, C, seed);
    (w[..D].to_vec(), w[D], mean.to_vec(), sd.to_vec())
}

/// The valid pixels within any of `discs` (at least the pixel under each centre).
fn background_pixels(r: &Raster, discs: &[Disc]) -> Vec<usize> {
    let px = r.georef.pixel_m;
    let mut out = Vec::new();
    for d in discs {
        let area = [d.x - d.r, d.y - d.r, d.x + d.r, d.y + d.r];
        let Some(((c0, r0), (c1, r1))) = pixel_box(r, area) else { continue };
        for row in r0..r1 {
            for col in c0..c1 {
                let (x, y) = r.georef.to_map(col as f64 + 0.5, row as f64 + 0.5);
                let i = row * r.width() + col;
                if r.is_valid(i) && (x - d.x).hypot(y - d.y) <= d.r.max(px) {
                    out.push(i);
                }
            }
        }
    }
    out
}

/// The valid pixels of `area` that are canopy (near a label's centre) and ground (far from
/// every label).
fn samples(r: &Raster, crowns: &[Disc], area: [f64; 4]) -> (Vec<usize>, Vec<usize>) {
    let (mut canopy, mut ground) = (Vec::new(), Vec::new());
    let Some(((c0, r0), (c1, r1))) = pixel_box(r, area) else { return (canopy, ground) };
    let px = r.georef.pixel_m;
    for row in r0..r1 {
        for col in c0..c1 {
            let i = row * r.width() + col;
            let (x, y) = r.georef.to_map(col as f64 + 0.5, row as f64 + 0.5);
            if !r.is_valid(i) || x < area[0] || x >= area[2] || y < area[1] || y >= area[3] {
                continue;
            }
            let near = |d: &Disc, k: f64| (x - d.x).hypot(y - d.y) <= (k * d.r).max(px);
            if crowns.iter().any(|d| near(d, CANOPY_SHARE)) {
                canopy.push(i);
            } else if !crowns.iter().any(|d| near(d, GROUND_FACTOR)) {
                ground.push(i);
            }
        }
    }
    (canopy, ground)
}

/// The pixel rectangle `((col0, row0), (col1, row1))` (end exclusive) covering a map box.
fn pixel_box(r: &Raster, area: [f64; 4]) -> Option<((usize, usize), (usize, usize))> {
    let corners = [(area[0], area[1]), (area[0], area[3]), (area[2], area[1]), (area[2], area[3])];
    let px: Vec<(f64, f64)> = corners.iter().filter_map(|&(e, n)| r.georef.from_map(e, n)).collect();
    if px.len() < 4 {
        return None;
    }
    let clamp = |v: f64, hi: usize| (v.max(0.0) as usize).min(hi);
    let (lo_c, hi_c) = px.iter().fold((f64::MAX, f64::MIN), |(a, b), p| (a.min(p.0), b.max(p.0)));
    let (lo_r, hi_r) = px.iter().fold((f64::MAX, f64::MIN), |(a, b), p| (a.min(p.1), b.max(p.1)));
    let (w, h) = (r.width(), r.height());
    let out = ((clamp(lo_c.floor(), w), clamp(lo_r.floor(), h)), (clamp(hi_c.ceil(), w), clamp(hi_r.ceil(), h)));
    (out.0 .0 < out.1 .0 && out.0 .1 < out.1 .1).then_some(out)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::geo::{Crs, GeoRef, GeoTransform};
    use crate::io::geotiff::SampleKind;

    const CENTRES: [(f64, f64); 4] = [(40.0, 40.0), (140.0, 60.0), (60.0, 150.0), (150.0, 150.0)];

    /// True when pixel `i` of a `w`-wide image lies within 12 px of one of `centres`.
    fn in_crown(w: usize, centres: &[(f64, f64)], i: usize) -> bool {
        centres.iter().any(|&(cx, cy)| ((i % w) as f64 + 0.5 - cx).hypot((i / w) as f64 + 0.5 - cy) < 12.0)
    }

    /// Labels of 1.2 m at the crown centres (pixels) of `r`.
    fn discs_at(r: &Raster, centres: &[(f64, f64)]) -> Vec<Disc> {
        centres
            .iter()
            .map(|&(c, rw)| {
                let (x, y) = r.georef.to_map(c, rw);
                Disc { x, y, r: 1.2 }
            })
            .collect()
    }

    /// Dark green discs on a brighter, greener lawn (the thesis index prefers the lawn).
    fn lawn(w: usize, centres: &[(f64, f64)]) -> Raster {
        let inside = |i: usize| in_crown(w, centres, i);
        let band = |on: f32, off: f32| {
            Grid::from_vec(w, w, (0..w * w).map(|i| if inside(i) { on } else { off + (i % 7) as f32 }).collect())
        };
        Raster {
            bands: vec![band(50.0, 120.0), band(96.0, 176.0), band(42.0, 64.0)],
            kind: SampleKind::U8,
            nodata: None,
            georef: GeoRef::new(GeoTransform::north_up(0.0, 20.0, 0.1, 0.1), Crs::from_epsg(32617).unwrap(), w, w),
            path: "lawn.tif".into(),
            height: None,
        }
    }

    #[test]
    fn learns_dark_canopy_on_a_greener_lawn_and_checks_its_features() {
        let r = lawn(200, &CENTRES);
        let discs = discs_at(&r, &CENTRES);
        let m = train(&r, 1.0, &discs, &[], [0.0, 0.0, 20.0, 20.0], 1).unwrap();
        let p = m.probability(&r, 1.0);
        assert!(*p.get(40, 40) > 0.8 && *p.get(100, 100) < 0.2, "{} {}", p.get(40, 40), p.get(100, 100));
        let mut bad = m.clone();
        bad.features[0] = "red".into();
        assert!(bad.check().unwrap_err().to_string().contains("red"));
        let far: Vec<Disc> = discs.iter().map(|d| Disc { r: 50.0, ..*d }).collect();
        assert!(train(&r, 1.0, &far, &[], [0.0, 0.0, 20.0, 20.0], 1).unwrap_err().to_string().contains("lawn.tif"));
        // The labels leave no ground in the labelled area: a background stroke on the lawn
        // gives the classifier its ground.
        let (x, y) = r.georef.to_map(100.0, 100.0);
        let stroke = [Disc { x, y, r: 1.0 }, Disc { x: x + 1.0, y, r: 1.0 }];
        let m = train(&r, 1.0, &far, &stroke, [0.0, 0.0, 20.0, 20.0], 1).unwrap();
        assert!(m.samples[1] > 0 && *m.probability(&r, 1.0).get(100, 100) < 0.5, "{:?}", m.samples);
    }

    #[test]
    fn a_height_model_separates_canopy_from_ground_of_the_same_colour() {
        let mut r = lawn(200, &CENTRES);
        // The same colour and texture inside and outside the crowns: only the height differs.
        r.bands = r
            .bands
            .iter()
            .map(|b| Grid::from_vec(200, 200, (0..b.len()).map(|i| 90.0 + (i % 7) as f32).collect()))
            .collect();
        let inside = |i: usize| in_crown(200, &CENTRES, i);
        let heights = (0..200 * 200).map(|i| {
            if inside(i) {
                15.0
            } else if i % 11 == 0 {
                f32::NAN
            } else {
                0.3
            }
        });
        let discs = discs_at(&r, &CENTRES);
        let area = [0.0, 0.0, 20.0, 20.0];
        // The mean probability over the crowns' pixels and over the ground's.
        let means = |p: &Grid<f32>| {
            let mean = |crown: bool| {
                let v: Vec<f64> = (0..p.len()).filter(|&i| inside(i) == crown).map(|i| f64::from(p.data[i])).collect();
                v.iter().sum::<f64>() / v.len() as f64
            };
            (mean(true), mean(false))
        };
        let colour_only = train(&r, 1.0, &discs, &[], area, 1).unwrap();
        let (crown, ground) = means(&colour_only.probability(&r, 1.0));
        assert!((crown - ground).abs() < 0.2, "colour alone told them apart: {crown:.2} {ground:.2}");
        r.height = Some(Grid::from_vec(200, 200, heights.collect()));
        let m = train(&r, 1.0, &discs, &[], area, 1).unwrap();
        assert!(m.uses_height() && m.features.len() == N + 1 && m.weights.len() == N + 1);
        let (crown, ground) = means(&m.probability(&r, 1.0));
        assert!(crown > 0.8 && ground < 0.2, "with the height: {crown:.2} {ground:.2}");
        // A model with the height needs a raster with one; a colour model loads from its JSON.
        r.height = None;
        assert!(m.check_input(&r).unwrap_err().to_string().contains("--height"));
        let back: PixelModel = serde_json::from_str(&serde_json::to_string(&colour_only).unwrap()).unwrap();
        assert!(!back.uses_height() && back.check().is_ok() && colour_only.check_input(&r).is_ok());
        let mut short = m.clone();
        short.weights.pop();
        assert!(short.check().unwrap_err().to_string().contains("8 numbers"));
    }

    #[test]
    fn box_mean_is_the_window_mean_clipped_at_edges() {
        let v: Vec<f32> = (0..12).map(|i| i as f32).collect();
        let m = box_mean(&v, 4, 3, 1, f64::from);
        assert_eq!(m[0], (0.0 + 1.0 + 4.0 + 5.0) / 4.0);
        assert_eq!(m[5], (0..=10).filter(|i| ![3, 7].contains(i)).map(|i| i as f64).sum::<f64>() / 9.0);
    }
}
