//! GeoTIFF georeference tags: the GeoKey directory, tiepoints, pixel scale, transformation.
//!
//! 1. Parse the GeoKey directory (tag 34735): `GTModelTypeGeoKey` (1024), `GTRasterTypeGeoKey`
//!    (1025), `GeographicTypeGeoKey` (2048), `ProjectedCSTypeGeoKey` (3072).
//! 2. Build the pixel-corner [`GeoTransform`] from `ModelTransformationTag` (34264), or from
//!    `ModelTiepointTag` (33922) + `ModelPixelScaleTag` (33550).
//! 3. Honour `RasterPixelIsPoint`: the tiepoint then names a pixel *centre*, so the corner
//!    transform is shifted by half a pixel (GDAL's convention).

use std::path::Path;

use crate::error::{Error, Result};
use crate::geo::{Crs, GeoTransform};

/// GeoKey id of `GTModelTypeGeoKey` (projected or geographic model).
pub const KEY_MODEL_TYPE: u16 = 1024;
/// GeoKey id of `GTRasterTypeGeoKey` (PixelIsArea or PixelIsPoint).
pub const KEY_RASTER_TYPE: u16 = 1025;
/// GeoKey id of `GeographicTypeGeoKey` (EPSG code of a geographic CRS).
pub const KEY_GEOGRAPHIC_TYPE: u16 = 2048;
/// GeoKey id of `ProjectedCSTypeGeoKey` (EPSG code of a projected CRS).
pub const KEY_PROJECTED_CS_TYPE: u16 = 3072;
/// GeoKey id of `VerticalUnitsGeoKey` (EPSG unit code of heights).
pub const KEY_VERTICAL_UNITS: u16 = 4099;
/// EPSG code of the metre.
const UNIT_METRE: u16 = 9001;
/// `GTModelTypeGeoKey` values.
const MODEL_PROJECTED: u16 = 1;
const MODEL_GEOGRAPHIC: u16 = 2;
/// `GTRasterTypeGeoKey` value for PixelIsPoint.
pub const RASTER_PIXEL_IS_POINT: u16 = 2;
/// GeoKey value meaning "user-defined": canopus cannot interpret it.
const USER_DEFINED: u16 = 32767;

/// The raw georeference tags of one image.
#[derive(Debug, Clone, Default)]
pub struct GeoTags {
    /// `GeoKeyDirectoryTag` (34735) values, if present.
    pub geokeys: Option<Vec<u16>>,
    /// `ModelPixelScaleTag` (33550) values `(sx, sy, sz)`, if present.
    pub pixel_scale: Option<Vec<f64>>,
    /// `ModelTiepointTag` (33922) values, six per tiepoint `(i, j, k, x, y, z)`, if present.
    pub tiepoints: Option<Vec<f64>>,
    /// `ModelTransformationTag` (34264) values (4 x 4 matrix, row-major), if present.
    pub transformation: Option<Vec<f64>>,
}

/// Short-valued GeoKeys `(id, value)` from the directory (keys stored in other tags skipped).
pub fn short_keys(dir: &[u16]) -> Vec<(u16, u16)> {
    let n = dir.get(3).copied().unwrap_or(0) as usize;
    (0..n).filter_map(|i| dir.get(4 + 4 * i..8 + 4 * i)).filter(|e| e[1] == 0).map(|e| (e[0], e[3])).collect()
}

fn key(keys: &[(u16, u16)], id: u16) -> Option<u16> {
    keys.iter().find(|k| k.0 == id).map(|k| k.1)
}

/// Refuses heights declared in a unit other than the metre (`VerticalUnitsGeoKey`, 4099):
/// canopus reads a canopy height model's values as metres.
pub fn check_vertical_units(path: &Path, tags: &GeoTags) -> Result<()> {
    let Some(dir) = tags.geokeys.as_ref() else { return Ok(()) };
    match key(&short_keys(dir), KEY_VERTICAL_UNITS) {
        None | Some(UNIT_METRE) => Ok(()),
        Some(u) => {
            let name = match u {
                9002 => "international feet (EPSG unit 9002)".to_string(),
                9003 => "US survey feet (EPSG unit 9003)".to_string(),
                u => format!("EPSG unit {u}"),
            };
            Err(Error::tiff(
                path,
                "VerticalUnitsGeoKey (4099)",
                format!("heights are in {name}; canopus reads heights in metres: convert the values (for example gdal_calc.py -A IN --calc=\"A*0.3048\") and declare metres"),
            ))
        }
    }
}

/// The CRS named by the GeoKeys, or an error naming the key.
pub fn crs(path: &Path, tags: &GeoTags) -> Result<Crs> {
    let dir = tags
        .geokeys
        .as_ref()
        .ok_or_else(|| Error::tiff(path, "GeoKeyDirectoryTag (34735)", "missing: the CRS is unknown"))?;
    let keys = short_keys(dir);
    let model = key(&keys, KEY_MODEL_TYPE);
    let (id, name) = match model {
        Some(MODEL_GEOGRAPHIC) => (KEY_GEOGRAPHIC_TYPE, "GeographicTypeGeoKey (2048)"),
        Some(MODEL_PROJECTED) | None => (KEY_PROJECTED_CS_TYPE, "ProjectedCSTypeGeoKey (3072)"),
        Some(m) => {
            return Err(Error::tiff(
                path,
                "GTModelTypeGeoKey (1024)",
                format!("model type {m} is not projected (1) or geographic (2)"),
            ))
        }
    };
    let code = match key(&keys, id) {
        Some(USER_DEFINED) => Err("user-defined (32767) CRS; re-export with an EPSG code".into()),
        Some(c) => Ok(c),
        None => Err("missing".to_string()),
    }
    .map_err(|m| Error::tiff(path, name, m))?;
    Crs::from_epsg(code as u32).map_err(|e| Error::tiff(path, name, e.to_string()))
}

/// True when the GeoKeys say `RasterPixelIsPoint`.
pub fn pixel_is_point(tags: &GeoTags) -> bool {
    let keys = tags.geokeys.as_deref().map(short_keys).unwrap_or_default();
    key(&keys, KEY_RASTER_TYPE) == Some(RASTER_PIXEL_IS_POINT)
}

/// The pixel-corner transform from the tags, or an error naming the missing/bad tag.
pub fn transform(path: &Path, tags: &GeoTags) -> Result<GeoTransform> {
    let t = if let Some(m) = &tags.transformation { from_matrix(path, m)? } else { from_tiepoint(path, tags)? };
    Ok(if pixel_is_point(tags) { shift_half_pixel(t) } else { t })
}

fn from_matrix(path: &Path, m: &[f64]) -> Result<GeoTransform> {
    const TAG: &str = "ModelTransformationTag (34264)";
    if m.len() < 16 {
        return Err(Error::tiff(path, TAG, format!("{} values, expected 16", m.len())));
    }
    let t = GeoTransform([m[3], m[0], m[1], m[7], m[4], m[5]]);
    let det = m[0] * m[5] - m[1] * m[4];
    if !det.is_finite() || det == 0.0 || m.iter().any(|v| !v.is_finite()) {
        return Err(Error::tiff(path, TAG, "singular or non-finite transform"));
    }
    Ok(t)
}

fn from_tiepoint(path: &Path, tags: &GeoTags) -> Result<GeoTransform> {
    const TP: &str = "ModelTiepointTag (33922)";
    const PS: &str = "ModelPixelScaleTag (33550)";
    let missing = "missing: the image has no georeference (need ModelTiepointTag + \
                   ModelPixelScaleTag, or ModelTransformationTag)";
    let tp = tags.tiepoints.as_ref().ok_or_else(|| Error::tiff(path, TP, missing))?;
    let ps = tags.pixel_scale.as_ref().ok_or_else(|| Error::tiff(path, PS, missing))?;
    if tp.len() < 6 {
        return Err(Error::tiff(path, TP, format!("{} values, expected 6", tp.len())));
    }
    if tp.len() > 6 {
        return Err(Error::tiff(path, TP, "several tiepoints (a warp grid) are not supported"));
    }
    let ok = ps.len() >= 2 && ps[..2].iter().all(|v| v.is_finite() && *v > 0.0);
    if !ok {
        return Err(Error::tiff(path, PS, format!("{ps:?}: expected two positive scales")));
    }
    if tp.iter().any(|v| !v.is_finite()) {
        return Err(Error::tiff(path, TP, "non-finite tiepoint"));
    }
    let (i, j, x, y) = (tp[0], tp[1], tp[3], tp[4]);
    Ok(GeoTransform([x - i * ps[0], ps[0], 0.0, y + j * ps[1], 0.0, -ps[1]]))
}

fn shift_half_pixel(t: GeoTransform) -> GeoTransform {
    let (x, y) = t.apply(-0.5, -0.5);
    let c = t.0;
    GeoTransform([x, c[1], c[2], y, c[4], c[5]])
}

/// The GeoKey directory canopus writes: projected (or geographic) CRS with PixelIsArea.
pub fn directory_for(crs: &Crs) -> Vec<u16> {
    let code = crs.epsg() as u16;
    let (model, key_id) = match crs {
        Crs::Utm { .. } | Crs::Projected { .. } => (MODEL_PROJECTED, KEY_PROJECTED_CS_TYPE),
        Crs::Geographic { .. } => (MODEL_GEOGRAPHIC, KEY_GEOGRAPHIC_TYPE),
    };
    vec![
        1,
        1,
        0,
        3, // version 1.1.0, 3 keys
        KEY_MODEL_TYPE,
        0,
        1,
        model,
        KEY_RASTER_TYPE,
        0,
        1,
        1, // PixelIsArea
        key_id,
        0,
        1,
        code,
    ]
}

#[cfg(test)]
mod tests {
    use super::*;

    fn tags(keys: Vec<u16>) -> GeoTags {
        GeoTags {
            geokeys: Some(keys),
            pixel_scale: Some(vec![0.5, 0.5, 0.0]),
            tiepoints: Some(vec![0.0, 0.0, 0.0, 1000.0, 2000.0, 0.0]),
            transformation: None,
        }
    }

    #[test]
    fn pixel_is_point_shifts_half_a_pixel() {
        let p = Path::new("x.tif");
        let mut k = directory_for(&Crs::from_epsg(32611).unwrap());
        let area = transform(p, &tags(k.clone())).unwrap();
        assert_eq!(area.pixel_centre(0, 0), (1000.25, 1999.75));
        k[11] = RASTER_PIXEL_IS_POINT;
        let point = transform(p, &tags(k)).unwrap();
        assert_eq!(point.pixel_centre(0, 0), (1000.0, 2000.0));
    }

    #[test]
    fn missing_georeference_names_the_tag() {
        let g = GeoTags { geokeys: Some(directory_for(&Crs::from_epsg(32611).unwrap())), ..Default::default() };
        let e = transform(Path::new("a.tif"), &g).unwrap_err().to_string();
        assert!(e.contains("a.tif") && e.contains("ModelTiepointTag"), "{e}");
    }

    #[test]
    fn user_defined_crs_is_an_error() {
        let mut k = directory_for(&Crs::from_epsg(32611).unwrap());
        k[15] = USER_DEFINED;
        let e = crs(Path::new("b.tif"), &tags(k)).unwrap_err().to_string();
        assert!(e.contains("ProjectedCSTypeGeoKey") && e.contains("user-defined"), "{e}");
    }
}
