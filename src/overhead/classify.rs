//! Stages 8-9: region properties of the watershed labels, the crown classifier (equivalent
//! diameter and eccentricity), and centroids in world coordinates.

use serde::{Deserialize, Serialize};

use crate::geo::GeoRef;
use crate::raster::Grid;

/// Crown classifier parameters.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct ClassifyParams {
    /// Smallest equivalent crown diameter kept, metres. Default 1.5 m (thesis).
    pub min_diameter_m: f64,
    /// Largest equivalent crown diameter kept, metres. Default 12 m (thesis).
    pub max_diameter_m: f64,
    /// Largest eccentricity kept (0 circle .. 1 line). Default 0.9 (thesis).
    pub max_eccentricity: f64,
    /// Which point of a crown is the tree: the region centroid (thesis) or its marker (the
    /// centre of the largest inscribed disc for RGB, the treetop for a CHM).
    pub position: Position,
}

/// The point of a crown region that stands for the tree.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "snake_case")]
pub enum Position {
    /// Mean of the region's pixel centres (thesis).
    #[default]
    Centroid,
    /// The watershed marker of the region.
    Marker,
}

impl Default for ClassifyParams {
    fn default() -> Self {
        ClassifyParams {
            min_diameter_m: 1.5,
            max_diameter_m: 12.0,
            max_eccentricity: 0.9,
            position: Position::Centroid,
        }
    }
}

/// Why a region is or is not a crown.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Verdict {
    /// Passes every rule: a crown of the map.
    Valid,
    /// Equivalent diameter at or below `min_diameter_m`.
    TooSmall,
    /// Equivalent diameter at or above `max_diameter_m`.
    TooLarge,
    /// Eccentricity at or above `max_eccentricity`.
    TooEccentric,
}

/// One watershed region with its properties and verdict.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Crown {
    /// Its watershed label.
    pub label: u32,
    /// Area of the region, square metres.
    pub area_m2: f64,
    /// Diameter of the circle of the same area, metres.
    pub diameter_m: f64,
    /// Eccentricity of the ellipse with the region's second moments (0 circle .. 1 line).
    pub eccentricity: f64,
    /// Centroid in pixel-corner coordinates of the image (col, row).
    pub centroid_px: (f64, f64),
    /// Easting of the tree position, metres (map CRS): the centroid, or the marker (the
    /// treetop for a CHM) with `Position::Marker`.
    pub easting: f64,
    /// Northing of the tree position, metres (map CRS), as for `easting`.
    pub northing: f64,
    /// Tree height (CHM source only).
    pub height_m: Option<f64>,
    /// The classifier's verdict (`Valid` until [`classify`] runs).
    pub verdict: Verdict,
}

/// Accumulated moments of one region.
#[derive(Clone, Copy, Default)]
struct Moments {
    n: f64,
    sx: f64,
    sy: f64,
    sxx: f64,
    syy: f64,
    sxy: f64,
}

/// Region properties of every label in `labels` (label `k` at index `k - 1`).
pub fn regions(labels: &Grid<u32>, n_labels: usize, georef: &GeoRef) -> Vec<Crown> {
    let mut m = vec![Moments::default(); n_labels + 1];
    for (i, &l) in labels.data.iter().enumerate() {
        if l == 0 {
            continue;
        }
        let (x, y) = ((i % labels.width) as f64 + 0.5, (i / labels.width) as f64 + 0.5);
        let a = &mut m[l as usize];
        a.n += 1.0;
        a.sx += x;
        a.sy += y;
        a.sxx += x * x;
        a.syy += y * y;
        a.sxy += x * y;
    }
    (1..=n_labels).filter(|&k| m[k].n > 0.0).map(|k| crown_of(k as u32, &m[k], georef)).collect()
}

fn crown_of(label: u32, a: &Moments, georef: &GeoRef) -> Crown {
    let (cx, cy) = (a.sx / a.n, a.sy / a.n);
    let px2 = georef.pixel_m * georef.pixel_m;
    let area_m2 = a.n * px2;
    let (easting, northing) = georef.to_map(cx, cy);
    Crown {
        label,
        area_m2,
        diameter_m: 2.0 * (area_m2 / std::f64::consts::PI).sqrt(),
        eccentricity: eccentricity(a, cx, cy),
        centroid_px: (cx, cy),
        easting,
        northing,
        height_m: None,
        verdict: Verdict::Valid,
    }
}

/// Eccentricity of the ellipse with the region's second moments (pixel units; a single
/// pixel is given the moments of a unit square, so it is round).
fn eccentricity(a: &Moments, cx: f64, cy: f64) -> f64 {
    const SQUARE: f64 = 1.0 / 12.0;
    let mxx = a.sxx / a.n - cx * cx + SQUARE;
    let myy = a.syy / a.n - cy * cy + SQUARE;
    let mxy = a.sxy / a.n - cx * cy;
    let half_tr = (mxx + myy) / 2.0;
    let disc = (((mxx - myy) / 2.0).powi(2) + mxy * mxy).sqrt();
    let (l1, l2) = (half_tr + disc, (half_tr - disc).max(0.0));
    if l1 <= 0.0 {
        0.0
    } else {
        (1.0 - l2 / l1).max(0.0).sqrt()
    }
}

/// Moves each crown's map position to its marker (pixel centre).
pub fn place_at_markers(crowns: &mut [Crown], markers: &[(usize, usize)], georef: &GeoRef) {
    for c in crowns {
        let (x, y) = markers[c.label as usize - 1];
        (c.easting, c.northing) = georef.to_map(x as f64 + 0.5, y as f64 + 0.5);
    }
}

/// Sets each crown's verdict from the classifier rules.
pub fn classify(crowns: &mut [Crown], p: &ClassifyParams) {
    for c in crowns {
        c.verdict = if c.diameter_m <= p.min_diameter_m {
            Verdict::TooSmall
        } else if c.diameter_m >= p.max_diameter_m {
            Verdict::TooLarge
        } else if c.eccentricity >= p.max_eccentricity {
            Verdict::TooEccentric
        } else {
            Verdict::Valid
        };
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::geo::{Crs, GeoTransform};

    fn georef(w: usize, h: usize) -> GeoRef {
        GeoRef::new(GeoTransform::north_up(1000.0, 2000.0, 0.5, 0.5), Crs::from_epsg(32617).unwrap(), w, h)
    }

    #[test]
    fn square_region_properties() {
        let mut l = Grid::filled(10, 10, 0u32);
        for y in 2..6 {
            for x in 3..7 {
                *l.get_mut(x, y) = 1;
            }
        }
        let c = &regions(&l, 1, &georef(10, 10))[0];
        assert_eq!(c.area_m2, 4.0);
        assert!((c.diameter_m - 2.0 * (4.0 / std::f64::consts::PI).sqrt()).abs() < 1e-12);
        assert!(c.eccentricity < 1e-9);
        assert_eq!(c.centroid_px, (5.0, 4.0));
        assert_eq!((c.easting, c.northing), (1002.5, 1998.0));
    }

    #[test]
    fn line_is_eccentric_and_rules_fire() {
        let mut l = Grid::filled(20, 3, 0u32);
        (0..20).for_each(|x| *l.get_mut(x, 1) = 1);
        let mut cs = regions(&l, 1, &georef(20, 3));
        assert!(cs[0].eccentricity > 0.99);
        classify(&mut cs, &ClassifyParams { min_diameter_m: 1.0, ..Default::default() });
        assert_eq!(cs[0].verdict, Verdict::TooEccentric);
        classify(&mut cs, &ClassifyParams { min_diameter_m: 3.0, ..Default::default() });
        assert_eq!(cs[0].verdict, Verdict::TooSmall);
        classify(
            &mut cs,
            &ClassifyParams { min_diameter_m: 0.1, max_diameter_m: 1.0, max_eccentricity: 1.0, ..Default::default() },
        );
        assert_eq!(cs[0].verdict, Verdict::TooLarge);
    }
}
