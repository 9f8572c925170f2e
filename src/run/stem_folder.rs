//! Runs as a folder of stem CSVs with their odometry:
//!
//! - `odometry.csv`: `t,dx,dy,dheading_deg`, one row per frame (row `k`: the motion into frame
//!   `k`, in frame `k-1`'s robot frame; row 0 is the start, its motion ignored);
//! - `stems/*.csv`: one stem map per frame (`x,y[,radius_m,...]`, the levelled robot frame),
//!   taken in file-name order;
//! - `truth.csv` (optional, for evaluation): `easting,northing,heading_deg`, one row per frame.

use std::path::{Path, PathBuf};

use super::{Frame, Run};
use crate::error::{Error, Result};
use crate::io::csv_table::CsvTable;
use crate::matching::geom::Pose2;
use crate::tracking::{read_odometry, Odometry};

/// The odometry file of a stem folder.
pub const ODOMETRY_CSV: &str = "odometry.csv";
/// The stem maps' folder.
pub const STEMS_DIR: &str = "stems";
/// The optional true poses.
pub const TRUTH_CSV: &str = "truth.csv";

/// Whether `dir` holds a run in this layout.
pub fn is_stem_folder(dir: &Path) -> bool {
    dir.join(ODOMETRY_CSV).is_file() && dir.join(STEMS_DIR).is_dir()
}

/// Reads the run and its odometry; every error names the file.
pub fn read_stem_folder(dir: &Path) -> Result<(Run, Vec<Odometry>)> {
    let odom = read_odometry(&dir.join(ODOMETRY_CSV))?;
    let files = stem_files(&dir.join(STEMS_DIR))?;
    if files.len() != odom.len() {
        return Err(Error::format(
            dir.join(ODOMETRY_CSV),
            format!("{} odometry rows for {} stem files in {STEMS_DIR}/", odom.len(), files.len()),
        ));
    }
    let truth_file = dir.join(TRUTH_CSV);
    let truth = if truth_file.is_file() { Some(read_truth(&truth_file, files.len())?) } else { None };
    let frames = files
        .iter()
        .enumerate()
        .map(|(k, f)| {
            let stems = crate::io::maps::read_stems(f)?;
            Ok(Frame { time: odom[k].t, stems, truth: truth.as_ref().map(|t| t[k]) })
        })
        .collect::<Result<Vec<_>>>()?;
    Ok((Run { frames }, odom))
}

fn stem_files(dir: &Path) -> Result<Vec<PathBuf>> {
    let mut files: Vec<PathBuf> = std::fs::read_dir(dir)
        .map_err(|e| Error::io(dir, e))?
        .filter_map(|e| e.ok().map(|e| e.path()))
        .filter(|p| p.extension().is_some_and(|x| x.eq_ignore_ascii_case("csv")))
        .collect();
    files.sort();
    if files.is_empty() {
        return Err(Error::format(dir, "no stem CSV files"));
    }
    Ok(files)
}

fn read_truth(path: &Path, n: usize) -> Result<Vec<Pose2>> {
    let t = CsvTable::read(path)?;
    let c = [t.require(&["easting", "e", "x"])?, t.require(&["northing", "n", "y"])?, t.require(&["heading_deg"])?];
    if t.len() != n {
        return Err(Error::format(path, format!("{} rows for {n} frames", t.len())));
    }
    (0..n).map(|r| Ok(Pose2::new(t.number(r, c[0])?, t.number(r, c[1])?, t.number(r, c[2])?.to_radians()))).collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_folder_reads_back_and_a_missing_frame_is_named() {
        let dir = std::env::temp_dir().join(format!("canopus-stem-folder-{}", std::process::id()));
        std::fs::create_dir_all(dir.join(STEMS_DIR)).unwrap();
        std::fs::write(dir.join(ODOMETRY_CSV), "t,dx,dy,dheading_deg\n0,0,0,0\n1,1.0,0,2\n").unwrap();
        std::fs::write(dir.join(STEMS_DIR).join("f000.csv"), "x,y,radius_m\n3,1,0.1\n4,-2,0.2\n").unwrap();
        std::fs::write(dir.join(STEMS_DIR).join("f001.csv"), "x,y\n2,1\n").unwrap();
        std::fs::write(dir.join(TRUTH_CSV), "easting,northing,heading_deg\n10,20,0\n11,20,2\n").unwrap();
        assert!(is_stem_folder(&dir));
        let (run, odom) = read_stem_folder(&dir).unwrap();
        assert_eq!((run.frames.len(), odom.len()), (2, 2));
        assert_eq!(run.frames[0].stems.stems.len(), 2);
        assert_eq!(run.frames[1].time, 1.0);
        assert!((run.frames[1].truth.unwrap().theta - 2f64.to_radians()).abs() < 1e-12);
        std::fs::remove_file(dir.join(STEMS_DIR).join("f001.csv")).unwrap();
        let e = read_stem_folder(&dir).unwrap_err().to_string();
        assert!(e.contains("odometry.csv") && e.contains("2 odometry rows for 1 stem files"), "{e}");
        let _ = std::fs::remove_dir_all(&dir);
    }
}
