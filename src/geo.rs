//! Georeference: pixel <-> world transforms, coordinate reference systems, UTM.
//!
//! 1. A [`GeoTransform`] maps *pixel-corner* coordinates `(col, row)` to the raster's own CRS:
//!    `(0, 0)` is the outer corner of the top-left pixel, the centre of pixel `(i, j)` is
//!    `(i + 0.5, j + 0.5)`, and rows grow southwards for a north-up image.
//! 2. A [`Crs`] is either projected (UTM, metres) or geographic (degrees).
//! 3. [`GeoRef::to_map`] returns map coordinates in metres: the raster's own UTM coordinates,
//!    or, for geographic rasters, the UTM zone of the raster centre.

use serde::{Deserialize, Serialize};

use crate::error::{Error, Result};

/// Metres per degree of latitude (mean, WGS84), used for the local ground scale.
const M_PER_DEG_LAT: f64 = 110_574.0;
/// Metres per degree of longitude at the equator (WGS84).
const M_PER_DEG_LON_EQ: f64 = 111_320.0;

/// Affine pixel-corner -> CRS transform, GDAL order:
/// `x = c[0] + c[1]*col + c[2]*row`, `y = c[3] + c[4]*col + c[5]*row`.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct GeoTransform(pub [f64; 6]);

impl GeoTransform {
    /// A north-up transform from the top-left corner and the pixel size.
    pub fn north_up(left: f64, top: f64, pixel_w: f64, pixel_h: f64) -> Self {
        GeoTransform([left, pixel_w, 0.0, top, 0.0, -pixel_h])
    }
    /// CRS coordinates of pixel-corner coordinates `(col, row)`.
    pub fn apply(&self, col: f64, row: f64) -> (f64, f64) {
        let c = &self.0;
        (c[0] + c[1] * col + c[2] * row, c[3] + c[4] * col + c[5] * row)
    }
    /// Pixel-corner coordinates of CRS coordinates `(x, y)`; `None` if singular.
    pub fn invert(&self, x: f64, y: f64) -> Option<(f64, f64)> {
        let c = &self.0;
        let det = c[1] * c[5] - c[2] * c[4];
        if det.abs() < 1e-300 {
            return None;
        }
        let (dx, dy) = (x - c[0], y - c[3]);
        Some(((c[5] * dx - c[2] * dy) / det, (-c[4] * dx + c[1] * dy) / det))
    }
    /// CRS coordinates of the centre of pixel `(col, row)`.
    pub fn pixel_centre(&self, col: usize, row: usize) -> (f64, f64) {
        self.apply(col as f64 + 0.5, row as f64 + 0.5)
    }
    /// Width and height of one pixel in CRS units.
    pub fn pixel_size(&self) -> (f64, f64) {
        let c = &self.0;
        (c[1].hypot(c[4]), c[2].hypot(c[5]))
    }
}

/// A coordinate reference system canopus can work in.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub enum Crs {
    /// UTM in metres: EPSG code, zone 1..=60, northern hemisphere or not.
    Utm {
        /// EPSG code of the CRS.
        epsg: u32,
        /// UTM zone, 1..=60.
        zone: u8,
        /// True for a northern-hemisphere zone (false northing 0), false for a southern one.
        north: bool,
    },
    /// Geographic longitude/latitude in degrees (EPSG:4326, 4269, 4258).
    Geographic {
        /// EPSG code of the CRS.
        epsg: u32,
    },
}

impl Crs {
    /// The CRS for an EPSG code, or an error naming the code.
    pub fn from_epsg(epsg: u32) -> Result<Crs> {
        let utm = |zone: u32, north: bool| Crs::Utm { epsg, zone: zone as u8, north };
        match epsg {
            32601..=32660 => Ok(utm(epsg - 32600, true)),
            32701..=32760 => Ok(utm(epsg - 32700, false)),
            // NAD83 / UTM zones 1N..23N and ETRS89 / UTM 28N..38N (WGS84-compatible at 1 m).
            26901..=26923 => Ok(utm(epsg - 26900, true)),
            // NAD83(2011) / UTM zones 1N..19N (6330..6348).
            6330..=6348 => Ok(utm(epsg - 6329, true)),
            25828..=25838 => Ok(utm(epsg - 25800, true)),
            4326 | 4269 | 4258 => Ok(Crs::Geographic { epsg }),
            _ => Err(Error::Invalid(format!(
                "EPSG:{epsg} is not supported (canopus handles UTM: 326xx, 327xx, 269xx, 258xx, \
                 and geographic 4326/4269/4258)"
            ))),
        }
    }
    /// The WGS84 UTM CRS of the zone holding `(lon, lat)`.
    pub fn utm_for_lon_lat(lon: f64, lat: f64) -> Crs {
        let zone = utm::lat_lon_to_zone_number(lat, lon);
        let north = lat >= 0.0;
        let epsg = if north { 32600 } else { 32700 } + zone as u32;
        Crs::Utm { epsg, zone, north }
    }
    /// The EPSG code.
    pub fn epsg(&self) -> u32 {
        match *self {
            Crs::Utm { epsg, .. } | Crs::Geographic { epsg } => epsg,
        }
    }
    /// Longitude/latitude (degrees, WGS84) of UTM coordinates in this CRS.
    pub fn to_lon_lat(&self, e: f64, n: f64) -> Result<(f64, f64)> {
        match *self {
            Crs::Geographic { .. } => Ok((e, n)),
            Crs::Utm { zone, north, .. } => {
                let letter = if north { 'N' } else { 'M' };
                let (lat, lon) = utm::wsg84_utm_to_lat_lon(e, n, zone, letter)
                    .map_err(|err| Error::Invalid(format!("UTM ({e}, {n}) zone {zone}: {err:?}")))?;
                Ok((lon, lat))
            }
        }
    }
    /// UTM coordinates in this (UTM) CRS of a WGS84 `(lon, lat)`.
    pub fn from_lon_lat(&self, lon: f64, lat: f64) -> (f64, f64) {
        match *self {
            Crs::Geographic { .. } => (lon, lat),
            Crs::Utm { zone, north, .. } => {
                let (mut n, e, _) = utm::to_utm_wgs84(lat, lon, zone);
                // utm picks the false northing from the point's own hemisphere.
                if north && lat < 0.0 {
                    n -= 10_000_000.0;
                } else if !north && lat >= 0.0 {
                    n += 10_000_000.0;
                }
                (e, n)
            }
        }
    }
}

/// A raster's georeference: its transform, its CRS, and the metric map CRS it outputs to.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct GeoRef {
    /// Pixel-corner -> `crs` transform.
    pub transform: GeoTransform,
    /// The raster's own CRS.
    pub crs: Crs,
    /// The CRS of map coordinates: `crs` itself when projected, else the UTM zone of the
    /// raster centre.
    pub map_crs: Crs,
    /// Ground size of one pixel in metres (geometric mean of width and height).
    pub pixel_m: f64,
}

impl GeoRef {
    /// Builds the georeference of a `width x height` raster.
    pub fn new(transform: GeoTransform, crs: Crs, width: usize, height: usize) -> GeoRef {
        let (pw, ph) = transform.pixel_size();
        let (cx, cy) = transform.apply(width as f64 / 2.0, height as f64 / 2.0);
        let (map_crs, pixel_m) = match crs {
            Crs::Utm { .. } => (crs, (pw * ph).sqrt()),
            Crs::Geographic { .. } => {
                let mx = pw * M_PER_DEG_LON_EQ * cy.to_radians().cos();
                let my = ph * M_PER_DEG_LAT;
                (Crs::utm_for_lon_lat(cx, cy), (mx * my).sqrt())
            }
        };
        GeoRef { transform, crs, map_crs, pixel_m }
    }
    /// Map coordinates (easting, northing in `map_crs`) of pixel-corner coordinates.
    pub fn to_map(&self, col: f64, row: f64) -> (f64, f64) {
        let (x, y) = self.transform.apply(col, row);
        match self.crs {
            Crs::Utm { .. } => (x, y),
            Crs::Geographic { .. } => self.map_crs.from_lon_lat(x, y),
        }
    }
    /// Pixel-corner coordinates of map coordinates, if the transform is invertible.
    pub fn from_map(&self, e: f64, n: f64) -> Option<(f64, f64)> {
        let (x, y) = match self.crs {
            Crs::Utm { .. } => (e, n),
            Crs::Geographic { .. } => self.map_crs.to_lon_lat(e, n).ok()?,
        };
        self.transform.invert(x, y)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn pixel_centre_of_north_up() {
        let t = GeoTransform::north_up(404211.9, 3285142.9, 0.1, 0.1);
        let (e, n) = t.pixel_centre(0, 0);
        assert!((e - 404211.95).abs() < 1e-9 && (n - 3285142.85).abs() < 1e-9);
        let (c, r) = t.invert(e, n).unwrap();
        assert!((c - 0.5).abs() < 1e-6 && (r - 0.5).abs() < 1e-6);
    }

    #[test]
    fn utm_round_trip() {
        let crs = Crs::from_epsg(32617).unwrap();
        let (lon, lat) = crs.to_lon_lat(404211.9, 3285142.9).unwrap();
        let (e, n) = crs.from_lon_lat(lon, lat);
        assert!((e - 404211.9).abs() < 0.05 && (n - 3285142.9).abs() < 0.05, "{e} {n}");
        assert!(lon > -82.0 && lon < -81.0 && lat > 29.0 && lat < 30.0);
    }

    #[test]
    fn unknown_epsg_is_an_error_naming_it() {
        let e = Crs::from_epsg(2154).unwrap_err().to_string();
        assert!(e.contains("EPSG:2154"), "{e}");
    }

    #[test]
    fn geographic_ground_scale() {
        let t = GeoTransform::north_up(-81.0, 30.0, 1e-5, 1e-5);
        let g = GeoRef::new(t, Crs::from_epsg(4326).unwrap(), 100, 100);
        assert!(g.pixel_m > 1.0 && g.pixel_m < 1.1, "{}", g.pixel_m);
        assert_eq!(g.map_crs.epsg(), 32617);
    }
}
