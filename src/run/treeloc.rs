//! Reader of the RealtimeTrees / TreeLoc++ run layout.
//!
//! - `trajectory.txt`: a `#` header line, then one line per frame `timestamp x y z qx qy qz qw`,
//!   the sensor's pose in one metric frame (`world = R(q) * p + t`).
//! - `TreeManagerState_<i>.csv`: the trees seen at frame `i` (line `i` of the trajectory), in the
//!   sensor frame: columns `location_x, location_y, location_z` (a stem point near the ground,
//!   metres) and `dbh_approximation` (metres; `dbh` is used when given); other columns are ignored.
//!
//! Frames are levelled: each tree is rotated by the pose's roll and pitch only, so that x, y lie
//! in the horizontal plane with x along the sensor's heading. The true 2-D pose is (x, y,
//! heading of the sensor's x axis).

use std::path::Path;

use super::{Frame, Run};
use crate::error::{Error, Result};
use crate::io::csv_table::CsvTable;
use crate::map::{Stem, StemMap};
use crate::matching::geom::Pose2;

/// A 3-D pose from the trajectory: translation and rotation matrix (row-major).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Pose3 {
    /// Time stamp, seconds.
    pub time: f64,
    /// Translation, metres.
    pub t: [f64; 3],
    /// Rotation, sensor to world, row-major.
    pub r: [[f64; 3]; 3],
}

impl Pose3 {
    /// From a unit quaternion (normalised here) and a translation.
    pub fn from_quaternion(time: f64, t: [f64; 3], q: [f64; 4]) -> Option<Pose3> {
        let [x, y, z, w] = q;
        let norm = (x * x + y * y + z * z + w * w).sqrt();
        if !(norm.is_finite() && norm > 1e-9 && t.iter().all(|v| v.is_finite())) {
            return None;
        }
        let (x, y, z, w) = (x / norm, y / norm, z / norm, w / norm);
        let r = [
            [1.0 - 2.0 * (y * y + z * z), 2.0 * (x * y - z * w), 2.0 * (x * z + y * w)],
            [2.0 * (x * y + z * w), 1.0 - 2.0 * (x * x + z * z), 2.0 * (y * z - x * w)],
            [2.0 * (x * z - y * w), 2.0 * (y * z + x * w), 1.0 - 2.0 * (x * x + y * y)],
        ];
        Some(Pose3 { time, t, r })
    }
    /// Heading of the sensor's x axis in the horizontal plane, radians counter-clockwise from +x.
    pub fn heading(&self) -> f64 {
        self.r[1][0].atan2(self.r[0][0])
    }
    /// The 2-D pose: translation x, y and the heading.
    pub fn pose2(&self) -> Pose2 {
        Pose2::new(self.t[0], self.t[1], self.heading())
    }
    /// A sensor-frame point in the levelled frame (roll and pitch removed, heading kept out).
    pub fn level(&self, p: [f64; 3]) -> [f64; 3] {
        let r = &self.r;
        let w = [0, 1, 2].map(|i| r[i][0] * p[0] + r[i][1] * p[1] + r[i][2] * p[2]);
        let (s, c) = self.heading().sin_cos();
        [c * w[0] + s * w[1], -s * w[0] + c * w[1], w[2]]
    }
}

/// Reads `trajectory.txt`; every malformed line is an error naming the file and the line.
pub fn read_trajectory(path: &Path) -> Result<Vec<Pose3>> {
    let text = std::fs::read_to_string(path).map_err(|e| Error::io(path, e))?;
    let mut out = Vec::new();
    for (k, line) in text.lines().enumerate() {
        let line = line.trim();
        if line.is_empty() || line.starts_with('#') {
            continue;
        }
        let v: Vec<f64> = line.split_whitespace().filter_map(|s| s.parse().ok()).collect();
        let bad = |why: &str| Error::format(path, format!("line {}: {why}", k + 1));
        if v.len() != 8 {
            return Err(bad("expected 8 numbers: timestamp x y z qx qy qz qw"));
        }
        let pose = Pose3::from_quaternion(v[0], [v[1], v[2], v[3]], [v[4], v[5], v[6], v[7]]);
        out.push(pose.ok_or_else(|| bad("non-finite translation or a zero quaternion"))?);
    }
    Ok(out)
}

/// Reads one `TreeManagerState_<i>.csv`: trees in the sensor frame as `([x, y, z], radius_m)`
/// (radius 0 when neither `dbh` nor `dbh_approximation` gives a positive diameter). A bad
/// location cell is an error naming the file, line and column.
pub fn read_trees(path: &Path) -> Result<Vec<([f64; 3], f64)>> {
    let table = CsvTable::read(path)?;
    let [ix, iy, iz] = ["location_x", "location_y", "location_z"].map(|c| table.require(&[c]));
    let (ix, iy, iz) = (ix?, iy?, iz?);
    let (i_dbh, i_approx) = (table.find(&["dbh"]), table.find(&["dbh_approximation"]));
    let mut out = Vec::with_capacity(table.len());
    for row in 0..table.len() {
        let p = [table.number(row, ix)?, table.number(row, iy)?, table.number(row, iz)?];
        let dbh = table.number_or(row, i_dbh, 0.0)?;
        let dbh = if dbh > 0.0 { dbh } else { table.number_or(row, i_approx, 0.0)? };
        out.push((p, dbh.max(0.0) / 2.0));
    }
    Ok(out)
}

/// Reads a run folder: `trajectory.txt` and one `TreeManagerState_<i>.csv` per trajectory line
/// (a missing CSV is an error naming it). Stems are levelled; each frame carries its true pose.
pub fn read_run(dir: &Path) -> Result<Run> {
    let traj = read_trajectory(&dir.join("trajectory.txt"))?;
    let mut frames = Vec::with_capacity(traj.len());
    for (i, pose) in traj.iter().enumerate() {
        let trees = read_trees(&dir.join(format!("TreeManagerState_{i}.csv")))?;
        let stems = trees
            .iter()
            .map(|(p, radius)| {
                let l = pose.level(*p);
                Stem { radius_m: *radius, z_m: l[2], ..Stem::at(l[0], l[1]) }
            })
            .collect();
        frames.push(Frame { time: pose.time, stems: StemMap { stems }, truth: Some(pose.pose2()) });
    }
    Ok(Run { frames })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn levelling_keeps_the_world_position() {
        // Roll 10 deg, pitch -5 deg, yaw 130 deg as a quaternion (ZYX).
        let (r, p, y) = (10f64.to_radians(), (-5f64).to_radians(), 130f64.to_radians());
        let (cr, sr, cp, sp, cy, sy) =
            ((r / 2.0).cos(), (r / 2.0).sin(), (p / 2.0).cos(), (p / 2.0).sin(), (y / 2.0).cos(), (y / 2.0).sin());
        let q = [
            sr * cp * cy - cr * sp * sy,
            cr * sp * cy + sr * cp * sy,
            cr * cp * sy - sr * sp * cy,
            cr * cp * cy + sr * sp * sy,
        ];
        let pose = Pose3::from_quaternion(0.0, [5.0, -3.0, 1.0], q).unwrap();
        assert!((pose.heading() - y).abs() < 1e-12);
        let p = [4.0, 2.0, -1.5];
        let world = [0, 1, 2].map(|i| (0..3).map(|j| pose.r[i][j] * p[j]).sum::<f64>() + pose.t[i]);
        let l = pose.level(p);
        let w2 = pose.pose2().apply([l[0], l[1]]);
        assert!((w2[0] - world[0]).abs() < 1e-12 && (w2[1] - world[1]).abs() < 1e-12);
        assert!((l[2] + pose.t[2] - world[2]).abs() < 1e-12);
    }

    #[test]
    fn malformed_trajectory_names_the_line() {
        let dir = tempfile::tempdir().unwrap();
        let p = dir.path().join("trajectory.txt");
        std::fs::write(&p, "# header\n1 2 3 4 0 0 0 1\n1 2 3\n").unwrap();
        let e = read_trajectory(&p).unwrap_err().to_string();
        assert!(e.contains("line 3") && e.contains("trajectory.txt"), "{e}");
    }
}
