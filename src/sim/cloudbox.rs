//! The thesis's way of driving a real survey: cut a big cloud into boxes around each pose.
//!
//! 1. Index the big cloud's points on a 2-D grid (world easting/northing).
//! 2. For a pose, take every point in the axis-aligned `box_m` square (default 35 m)
//!    centred on it.
//! 3. The ground height at the pose is a low percentile of the point heights within
//!    [`GROUND_RADIUS_M`] (the robot stands on the ground).
//! 4. Transform into the robot frame: subtract the pose and the ground height, rotate by
//!    minus the heading (x forward, y left, z up).

use crate::io::cloud::Cloud;
use crate::matching::geom::Pose2;

/// Radius around the pose used to find the ground height, metres.
pub const GROUND_RADIUS_M: f64 = 2.0;
/// Percentile of point heights taken as the ground.
const GROUND_PERCENTILE: f64 = 0.05;
/// Index cell, metres.
const CELL_M: f64 = 5.0;
/// Default box side, metres (the thesis's 35 m boxes).
pub const DEFAULT_BOX_M: f64 = 35.0;

/// A big cloud prepared for box queries.
pub struct CloudBoxes {
    cloud: Cloud,
    /// Box side, metres.
    pub box_m: f64,
    x0: f64,
    y0: f64,
    nx: usize,
    ny: usize,
    starts: Vec<usize>,
    order: Vec<u32>,
}

impl CloudBoxes {
    /// Indexes `cloud` (world coordinates) for boxes of side `box_m`.
    pub fn new(cloud: Cloud, box_m: f64) -> CloudBoxes {
        let (mut lo, mut hi) = ([f64::INFINITY; 2], [f64::NEG_INFINITY; 2]);
        for i in 0..cloud.len() {
            let p = cloud.world(i);
            for k in 0..2 {
                lo[k] = lo[k].min(p[k]);
                hi[k] = hi[k].max(p[k]);
            }
        }
        if cloud.is_empty() {
            (lo, hi) = ([0.0; 2], [0.0; 2]);
        }
        let nx = (((hi[0] - lo[0]) / CELL_M).floor() as usize + 1).max(1);
        let ny = (((hi[1] - lo[1]) / CELL_M).floor() as usize + 1).max(1);
        let cell_of = |p: [f64; 3]| {
            let i = (((p[0] - lo[0]) / CELL_M) as usize).min(nx - 1);
            let j = (((p[1] - lo[1]) / CELL_M) as usize).min(ny - 1);
            j * nx + i
        };
        let mut keyed: Vec<(usize, u32)> = (0..cloud.len()).map(|i| (cell_of(cloud.world(i)), i as u32)).collect();
        keyed.sort_unstable();
        let mut starts = vec![0usize; nx * ny + 1];
        for &(c, _) in &keyed {
            starts[c + 1] += 1;
        }
        for k in 0..nx * ny {
            starts[k + 1] += starts[k];
        }
        let order = keyed.into_iter().map(|(_, i)| i).collect();
        CloudBoxes { cloud, box_m, x0: lo[0], y0: lo[1], nx, ny, starts, order }
    }

    fn points_in(&self, e0: f64, n0: f64, e1: f64, n1: f64) -> Vec<usize> {
        let ci = |v: f64, o: f64, n: usize| (((v - o) / CELL_M).floor().max(0.0) as usize).min(n - 1);
        let (i0, i1) = (ci(e0, self.x0, self.nx), ci(e1, self.x0, self.nx));
        let (j0, j1) = (ci(n0, self.y0, self.ny), ci(n1, self.y0, self.ny));
        let mut out = Vec::new();
        for j in j0..=j1 {
            for i in i0..=i1 {
                let c = j * self.nx + i;
                for &p in &self.order[self.starts[c]..self.starts[c + 1]] {
                    let w = self.cloud.world(p as usize);
                    if w[0] >= e0 && w[0] <= e1 && w[1] >= n0 && w[1] <= n1 {
                        out.push(p as usize);
                    }
                }
            }
        }
        out.sort_unstable();
        out
    }

    /// Ground height under `pose` (low percentile near it), if any point is near.
    pub fn ground_at(&self, pose: &Pose2) -> Option<f64> {
        let r = GROUND_RADIUS_M;
        let (e, n) = (pose.e, pose.n);
        let mut z: Vec<f64> = self
            .points_in(e - r, n - r, e + r, n + r)
            .into_iter()
            .map(|i| self.cloud.world(i))
            .filter(|p| (p[0] - e).hypot(p[1] - n) <= r)
            .map(|p| p[2])
            .collect();
        if z.is_empty() {
            return None;
        }
        z.sort_by(f64::total_cmp);
        Some(z[((z.len() - 1) as f64 * GROUND_PERCENTILE).round() as usize])
    }

    /// The box around `pose` in the robot frame (empty when the pose is off the cloud).
    pub fn cut(&self, pose: &Pose2) -> Cloud {
        let h = 0.5 * self.box_m;
        let (e, n) = (pose.e, pose.n);
        let idx = self.points_in(e - h, n - h, e + h, n + h);
        let ground = self.ground_at(pose).unwrap_or(0.0);
        let (s, c) = pose.theta.sin_cos();
        let mut out = Cloud::empty([0.0; 3]);
        out.crs = None;
        for i in idx {
            let w = self.cloud.world(i);
            let (dx, dy) = (w[0] - e, w[1] - n);
            out.xyz.push([(c * dx + s * dy) as f32, (-s * dx + c * dy) as f32, (w[2] - ground) as f32]);
            out.classification.push(self.cloud.classification[i]);
            out.return_number.push(self.cloud.return_number[i]);
            out.number_of_returns.push(self.cloud.number_of_returns[i]);
        }
        out
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn box_is_cut_and_rotated_into_the_robot_frame() {
        let mut pts = Vec::new();
        for i in 0..60 {
            for j in 0..60 {
                pts.push([1000.0 + i as f64, 2000.0 + j as f64, 50.0]);
            }
        }
        pts.push([1030.0, 2015.0, 51.3]);
        let boxes = CloudBoxes::new(Cloud::from_world(&pts), 35.0);
        let pose = Pose2::from_deg(1030.0, 2030.0, 90.0);
        let c = boxes.cut(&pose);
        assert_eq!(c.len(), 35 * 35 + 1);
        assert!((boxes.ground_at(&pose).unwrap() - 50.0).abs() < 1e-6);
        // The raised point is 15 m south of the pose: behind a robot facing north.
        let k = c.xyz.iter().position(|p| p[2] > 1.0).unwrap();
        let p = c.xyz[k];
        assert!((p[0] + 15.0).abs() < 1e-3 && p[1].abs() < 1e-3 && (p[2] - 1.3).abs() < 1e-3, "{p:?}");
    }
}
