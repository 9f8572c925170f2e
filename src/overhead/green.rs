//! Stage 1-2: green index `g - r/2 - b/2` (0-255 scale) thresholded at `t`, and the luminance
//! grey image of the vegetation pixels.

use serde::{Deserialize, Serialize};

use crate::error::{Error, Result};
use crate::io::geotiff::{Raster, SampleKind};
use crate::raster::Grid;

/// Luminance weights (ITU-R BT.601, as MATLAB's `rgb2gray`).
const LUMA: [f32; 3] = [0.299, 0.587, 0.114];

/// Green-index stage parameters.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct GreenParams {
    /// Vegetation when `g - r/2 - b/2 > threshold` on a 0-255 scale. Default 13 (thesis).
    pub threshold: f32,
}

impl Default for GreenParams {
    fn default() -> Self {
        GreenParams { threshold: 13.0 }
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
    if r.bands.len() < 3 {
        return Err(Error::format(
            &r.path,
            format!(
                "{} band(s): the RGB crown pipeline needs 3 or more (use --source chm for a height model)",
                r.bands.len()
            ),
        ));
    }
    Ok(rgb_scale(r))
}

/// The green index `g - r/2 - b/2` on a 0-255 scale; NaN where the pixel holds no data.
pub fn green_index(r: &Raster, scale: f32) -> Grid<f32> {
    let n = r.bands[0].len();
    let (rb, gb, bb) = (&r.bands[0].data, &r.bands[1].data, &r.bands[2].data);
    let index = |i: usize| scale * (gb[i] - 0.5 * rb[i] - 0.5 * bb[i]);
    let data = if r.all_valid() {
        (0..n).map(index).collect() // no test per pixel: this loop vectorises
    } else {
        (0..n).map(|i| if r.is_valid(i) { index(i) } else { f32::NAN }).collect()
    };
    Grid::from_vec(r.width(), r.height(), data)
}

/// Vegetation mask: green index above the threshold.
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

    fn raster(px: &[[f32; 3]]) -> Raster {
        let w = px.len();
        let band = |b: usize| Grid::from_vec(w, 1, px.iter().map(|p| p[b]).collect());
        Raster {
            bands: vec![band(0), band(1), band(2)],
            kind: SampleKind::U8,
            nodata: None,
            georef: GeoRef::new(GeoTransform::north_up(0.0, 0.0, 1.0, 1.0), Crs::from_epsg(32617).unwrap(), w, 1),
            path: "t.tif".into(),
        }
    }

    #[test]
    fn index_and_threshold() {
        let r = raster(&[[100.0, 120.0, 100.0], [100.0, 114.0, 100.0], [10.0, 200.0, 10.0]]);
        let gi = green_index(&r, 1.0);
        assert_eq!(gi.data, vec![20.0, 14.0, 190.0]);
        let m = green_mask(&gi, &GreenParams { threshold: 14.0 });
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
}
