//! Reading and writing the constellation map S and the stem map M.
//!
//! The output format is chosen by the file extension: `.csv`, `.geojson`/`.json`, `.gpkg`.
//! Readers need only the coordinate columns (`easting,northing` for maps, `x,y` for stems)
//! and ignore any others, so tables from other tools load as they are.

use std::io::Write;
use std::path::Path;

use crate::error::{Error, Result};
use crate::io::csv_table::CsvTable;
use crate::map::{Constellation, MapTree, Stem, StemMap};

/// Header of the constellation CSV (an `epsg` column carries the CRS).
pub const MAP_CSV_HEADER: &str = "easting,northing,diameter_m,eccentricity,area_m2,height_m,epsg";
/// Header of the stem CSV.
pub const STEM_CSV_HEADER: &str = "x,y,radius_m,rmse_m,n_points,z_m";

fn extension(path: &Path) -> String {
    path.extension().and_then(|e| e.to_str()).unwrap_or("").to_ascii_lowercase()
}

/// Reads a constellation map; the format is chosen by extension (`csv`, `geojson`, `gpkg`).
pub fn read_constellation(path: &Path) -> Result<Constellation> {
    match extension(path).as_str() {
        "geojson" | "json" => crate::io::geojson::read_constellation(path),
        "gpkg" => crate::io::gpkg::read_constellation(path),
        _ => read_constellation_csv(path),
    }
}

/// Writes a constellation map; the format is chosen by extension (`csv`, `geojson`, `gpkg`).
pub fn write_constellation(path: &Path, map: &Constellation) -> Result<()> {
    match extension(path).as_str() {
        "geojson" | "json" => crate::io::geojson::write_constellation(path, map),
        "gpkg" => crate::io::gpkg::write_constellation(path, map),
        "csv" => write_constellation_csv(path, map),
        other => Err(Error::format(path, format!("unknown map format '.{other}' (use .csv, .geojson or .gpkg)"))),
    }
}

/// Reads a CSV constellation: `easting,northing` required, other known columns optional.
pub fn read_constellation_csv(path: &Path) -> Result<Constellation> {
    let t = CsvTable::read(path)?;
    let (ce, cn) = (t.require(&["easting", "e", "x"])?, t.require(&["northing", "n", "y"])?);
    let cd = t.find(&["diameter_m", "diameter"]);
    let cx = t.find(&["eccentricity"]);
    let ca = t.find(&["area_m2", "area"]);
    let ch = t.find(&["height_m", "height"]);
    let cepsg = t.find(&["epsg"]);
    let mut trees = Vec::with_capacity(t.len());
    for r in 0..t.len() {
        let h = t.number_or(r, ch, f64::NAN)?;
        trees.push(MapTree {
            easting: t.number(r, ce)?,
            northing: t.number(r, cn)?,
            diameter_m: t.number_or(r, cd, 0.0)?,
            eccentricity: t.number_or(r, cx, 0.0)?,
            area_m2: t.number_or(r, ca, 0.0)?,
            height_m: h.is_finite().then_some(h),
        });
    }
    let crs = match cepsg {
        Some(c) if !t.is_empty() && !t.text(0, c).is_empty() => {
            let code = t.number(0, c)? as u32;
            Some(crate::geo::Crs::from_epsg(code).map_err(|e| Error::format(path, e.to_string()))?)
        }
        _ => None,
    };
    Ok(Constellation { crs, trees })
}

/// Writes a CSV constellation with [`MAP_CSV_HEADER`].
pub fn write_constellation_csv(path: &Path, map: &Constellation) -> Result<()> {
    let epsg = map.crs.map(|c| c.epsg().to_string()).unwrap_or_default();
    let mut s = String::from(MAP_CSV_HEADER);
    s.push('\n');
    for t in &map.trees {
        let h = t.height_m.map(|h| format!("{h:.3}")).unwrap_or_default();
        s.push_str(&format!(
            "{:.3},{:.3},{:.3},{:.4},{:.3},{h},{epsg}\n",
            t.easting, t.northing, t.diameter_m, t.eccentricity, t.area_m2
        ));
    }
    write_atomic(path, s.as_bytes())
}

/// Reads a stem map CSV: `x,y` required, other known columns optional.
pub fn read_stems(path: &Path) -> Result<StemMap> {
    let t = CsvTable::read(path)?;
    let (cx, cy) = (t.require(&["x"])?, t.require(&["y"])?);
    let cr = t.find(&["radius_m", "radius", "r"]);
    let ce = t.find(&["rmse_m", "rmse"]);
    let cn = t.find(&["n_points", "n"]);
    let cz = t.find(&["z_m", "z"]);
    let mut stems = Vec::with_capacity(t.len());
    for r in 0..t.len() {
        stems.push(Stem {
            x: t.number(r, cx)?,
            y: t.number(r, cy)?,
            radius_m: t.number_or(r, cr, 0.0)?,
            rmse_m: t.number_or(r, ce, 0.0)?,
            n_points: t.number_or(r, cn, 0.0)? as usize,
            z_m: t.number_or(r, cz, 0.0)?,
        });
    }
    Ok(StemMap { stems })
}

/// Writes a stem map CSV with [`STEM_CSV_HEADER`].
pub fn write_stems(path: &Path, map: &StemMap) -> Result<()> {
    let mut s = String::from(STEM_CSV_HEADER);
    s.push('\n');
    for st in &map.stems {
        s.push_str(&format!(
            "{:.4},{:.4},{:.4},{:.4},{},{:.3}\n",
            st.x, st.y, st.radius_m, st.rmse_m, st.n_points, st.z_m
        ));
    }
    write_atomic(path, s.as_bytes())
}

/// Writes a stem map CSV with [`STEM_CSV_HEADER`] then `lean_deg,axis_azimuth_deg` (the
/// cylinder fit's lean; empty fields for a stem without one); `lean` is per stem.
pub fn write_stems_with_lean(path: &Path, map: &StemMap, lean: &[Option<(f64, f64)>]) -> Result<()> {
    let mut s = format!("{STEM_CSV_HEADER},lean_deg,axis_azimuth_deg\n");
    for (i, st) in map.stems.iter().enumerate() {
        let extra = lean.get(i).copied().flatten().map_or(",".to_string(), |(l, a)| format!("{l:.2},{a:.1}"));
        s.push_str(&format!(
            "{:.4},{:.4},{:.4},{:.4},{},{:.3},{extra}\n",
            st.x, st.y, st.radius_m, st.rmse_m, st.n_points, st.z_m
        ));
    }
    write_atomic(path, s.as_bytes())
}

/// Writes `bytes` to `path` through a temporary file in the same folder and a rename, so a
/// crash never leaves a half-written file.
pub fn write_atomic(path: &Path, bytes: &[u8]) -> Result<()> {
    write_via_temp(path, |tmp| {
        let mut f = std::fs::File::create(tmp).map_err(|e| Error::io(path, e))?;
        f.write_all(bytes).and_then(|_| f.sync_all()).map_err(|e| Error::io(path, e))
    })
}

/// Runs `write` on a temporary path beside `path`, then renames it into place; on failure the
/// temporary file is removed and `path` is left as it was.
pub fn write_via_temp(path: &Path, write: impl FnOnce(&Path) -> Result<()>) -> Result<()> {
    let dir = path.parent().filter(|p| !p.as_os_str().is_empty()).unwrap_or(Path::new("."));
    let name = path.file_name().and_then(|n| n.to_str()).unwrap_or("out");
    let tmp = dir.join(format!(".{name}.tmp{}", std::process::id()));
    let _ = std::fs::remove_file(&tmp);
    let res = write(&tmp).and_then(|_| std::fs::rename(&tmp, path).map_err(|e| Error::io(path, e)));
    if res.is_err() {
        let _ = std::fs::remove_file(&tmp);
    }
    res
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn stems_ignore_extra_columns_and_name_missing_ones() {
        let dir = tempfile::tempdir().unwrap();
        let p = dir.path().join("s.csv");
        std::fs::write(&p, "id,y,x,foo\n1,2.5,1.5,a\n").unwrap();
        let m = read_stems(&p).unwrap();
        assert_eq!(m.stems, vec![Stem::at(1.5, 2.5)]);
        std::fs::write(&p, "a,b\n1,2\n").unwrap();
        let e = read_stems(&p).unwrap_err().to_string();
        assert!(e.contains("s.csv") && e.contains("missing column 'x'"), "{e}");
    }

    #[test]
    fn bad_cell_names_line_and_column() {
        let dir = tempfile::tempdir().unwrap();
        let p = dir.path().join("m.csv");
        std::fs::write(&p, "easting,northing\n1,2\n3,NaN\n").unwrap();
        let e = read_constellation(&p).unwrap_err().to_string();
        assert!(e.contains("line 3") && e.contains("northing"), "{e}");
    }

    #[test]
    fn constellation_csv_round_trip() {
        let dir = tempfile::tempdir().unwrap();
        let p = dir.path().join("m.csv");
        let map = Constellation {
            crs: Some(crate::geo::Crs::from_epsg(32617).unwrap()),
            trees: vec![MapTree {
                easting: 404215.25,
                northing: 3285140.5,
                diameter_m: 3.2,
                eccentricity: 0.4,
                area_m2: 8.0,
                height_m: None,
            }],
        };
        write_constellation(&p, &map).unwrap();
        assert_eq!(read_constellation(&p).unwrap(), map);
    }
}
