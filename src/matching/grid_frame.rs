//! The ground frame of a map whose grid is not the ground. A projected CRS stretches the
//! ground by its scale `k` (2 for Web Mercator at 60 N, 0.9999 for Lambert-93 at 44 N), while
//! stems and every `...Params` length are ground metres. The localizer therefore holds the
//! map shrunk by `k` about its centroid, matches there, and maps each fix back onto the grid.

use super::{Fix, Prior};
use crate::geo::Crs;

/// A map's centroid and its grid scale there.
#[derive(Debug, Clone, Copy, PartialEq)]
pub(crate) struct GridFrame {
    centre: [f64; 2],
    k: f64,
}

impl GridFrame {
    /// The frame of map points `pts` (grid or ground: both have the same centroid) in `epsg`:
    /// the CRS's own scale at the centroid for a projected CRS other than UTM (whose scale,
    /// within 0.9996..1.001, is taken as 1), else 1.
    pub fn of(epsg: u32, pts: &[[f64; 2]]) -> GridFrame {
        let n = pts.len().max(1) as f64;
        let centre = pts.iter().fold([0.0, 0.0], |a, p| [a[0] + p[0] / n, a[1] + p[1] / n]);
        let k = match Crs::from_epsg(epsg) {
            Ok(crs @ Crs::Projected { .. }) if !pts.is_empty() => {
                crs.ground_scale(centre[0], centre[1]).map_or(1.0, |s| s.k())
            }
            _ => 1.0,
        };
        GridFrame { centre, k }
    }

    /// Grid metres per ground metre.
    pub fn k(&self) -> f64 {
        self.k
    }

    /// True when grid and ground coincide.
    pub fn is_identity(&self) -> bool {
        self.k == 1.0
    }

    /// A grid point in the ground frame.
    pub fn to_ground(self, p: [f64; 2]) -> [f64; 2] {
        let c = self.centre;
        [c[0] + (p[0] - c[0]) / self.k, c[1] + (p[1] - c[1]) / self.k]
    }

    /// A ground-frame point on the grid.
    pub fn to_grid(self, p: [f64; 2]) -> [f64; 2] {
        let c = self.centre;
        [c[0] + (p[0] - c[0]) * self.k, c[1] + (p[1] - c[1]) * self.k]
    }

    /// A prior given on the grid, in the ground frame (sigmas are ground metres already).
    pub fn prior_to_ground(&self, p: &Prior) -> Prior {
        let [easting, northing] = self.to_ground([p.easting, p.northing]);
        Prior { easting, northing, ..*p }
    }

    /// A fix found in the ground frame, on the grid: its position moved, its position
    /// covariance scaled by `k^2` (the residual RMSE stays in ground metres).
    pub fn fix_to_grid(&self, mut fix: Fix) -> Fix {
        if let (Some(e), Some(n)) = (fix.easting, fix.northing) {
            let [e, n] = self.to_grid([e, n]);
            (fix.easting, fix.northing) = (Some(e), Some(n));
        }
        if let Some(c) = fix.covariance.as_mut() {
            for (i, row) in c.iter_mut().enumerate() {
                for (j, v) in row.iter_mut().enumerate() {
                    *v *= if i < 2 { self.k } else { 1.0 } * if j < 2 { self.k } else { 1.0 };
                }
            }
        }
        fix
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn utm_and_unknown_maps_are_their_own_ground() {
        let pts = [[500_000.0, 5_000_000.0], [500_100.0, 5_000_100.0]];
        assert!(GridFrame::of(32633, &pts).is_identity());
        assert!(GridFrame::of(0, &pts).is_identity());
        assert!(GridFrame::of(3857, &[]).is_identity());
    }

    #[test]
    fn ground_and_grid_round_trip() {
        let crs = Crs::from_epsg(3857).unwrap();
        let (x, y) = crs.from_lon_lat(10.0, 60.0).unwrap();
        let f = GridFrame::of(3857, &[[x - 50.0, y], [x + 50.0, y]]);
        assert!((f.k() - 2.0).abs() < 0.01, "{f:?}");
        let g = f.to_ground([x + 40.0, y - 20.0]);
        assert!((g[0] - x - 40.0 / f.k()).abs() < 1e-9 && (g[1] - y + 20.0 / f.k()).abs() < 1e-9);
        let back = f.to_grid(g);
        assert!((back[0] - x - 40.0).abs() < 1e-6 && (back[1] - y + 20.0).abs() < 1e-6);
    }
}
