//! The two maps canopus matches: the overhead constellation **S** and the ground stem map **M**.

use serde::{Deserialize, Serialize};

use crate::geo::Crs;

/// One tree of the overhead map (a crown centroid or a CHM treetop), in map coordinates.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct MapTree {
    /// Easting in metres (map CRS).
    pub easting: f64,
    /// Northing in metres (map CRS).
    pub northing: f64,
    /// Equivalent crown diameter in metres (0 when unknown).
    pub diameter_m: f64,
    /// Crown eccentricity, 0 (circle) .. 1 (line); 0 when unknown.
    pub eccentricity: f64,
    /// Crown area in square metres (0 when unknown).
    pub area_m2: f64,
    /// Tree height in metres when the source is a canopy height model.
    pub height_m: Option<f64>,
    /// Stem radius at breast height, metres, when the map knows it (a tree inventory's DBH,
    /// the stems of a mapping run); matching uses it as evidence (`crate::matching::radius`).
    #[serde(default)]
    pub stem_radius_m: Option<f64>,
}

impl MapTree {
    /// A tree known only by its position.
    pub fn at(easting: f64, northing: f64) -> MapTree {
        MapTree {
            easting,
            northing,
            diameter_m: 0.0,
            eccentricity: 0.0,
            area_m2: 0.0,
            height_m: None,
            stem_radius_m: None,
        }
    }
}

/// The constellation map S: overhead trees in one metric CRS.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct Constellation {
    /// The metric CRS of `easting`/`northing`, if known.
    pub crs: Option<Crs>,
    /// The trees of the map.
    pub trees: Vec<MapTree>,
}

/// One stem of the local map, in the robot frame (x forward, y left, metres).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Stem {
    /// Forward coordinate, metres.
    pub x: f64,
    /// Leftward coordinate, metres.
    pub y: f64,
    /// Fitted stem radius at breast height, metres (0 when unknown).
    pub radius_m: f64,
    /// RMS of the circle-fit residuals, metres.
    pub rmse_m: f64,
    /// Number of slice points in the fit.
    pub n_points: usize,
    /// Height of the slice centre (robot frame z), metres.
    pub z_m: f64,
}

impl Stem {
    /// A stem known only by its position.
    pub fn at(x: f64, y: f64) -> Stem {
        Stem { x, y, radius_m: 0.0, rmse_m: 0.0, n_points: 0, z_m: 0.0 }
    }
}

/// The local stem map M, in the robot frame.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct StemMap {
    /// The detected stems.
    pub stems: Vec<Stem>,
}

impl Constellation {
    /// The map with every tree moved into `to` (datums shifted by their EPSG definitions);
    /// sizes stay in ground metres. An error names the first tree that cannot be moved, or
    /// a map without a CRS.
    pub fn reprojected(&self, to: Crs) -> crate::Result<Constellation> {
        let from =
            self.crs.ok_or_else(|| crate::Error::Invalid("the map has no CRS, so it cannot be reprojected".into()))?;
        if !to.is_projected() {
            return Err(crate::Error::Invalid(format!("EPSG:{} is geographic; maps need a metric CRS", to.epsg())));
        }
        let trees = self
            .trees
            .iter()
            .enumerate()
            .map(|(i, t)| {
                let (easting, northing) = from
                    .transform_to(&to, t.easting, t.northing)
                    .map_err(|e| crate::Error::Invalid(format!("tree {i} ({}, {}): {e}", t.easting, t.northing)))?;
                Ok(MapTree { easting, northing, ..*t })
            })
            .collect::<crate::Result<Vec<_>>>()?;
        Ok(Constellation { crs: Some(to), trees })
    }
}
