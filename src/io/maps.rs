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

/// Header of the constellation CSV (an `epsg` column carries the CRS). Readers also take a
/// stem size as `dbh_m` or `dbh_cm` (diameter at breast height) in place of `stem_radius_m`.
pub const MAP_CSV_HEADER: &str = "easting,northing,diameter_m,eccentricity,area_m2,height_m,stem_radius_m,epsg";
/// Header of the stem CSV.
pub const STEM_CSV_HEADER: &str = "x,y,radius_m,rmse_m,n_points,z_m";

fn extension(path: &Path) -> String {
    path.extension().and_then(|e| e.to_str()).unwrap_or("").to_ascii_lowercase()
}

/// Reads a constellation map; the format is chosen by extension (`csv`, `geojson`, `gpkg`).
pub fn read_constellation(path: &Path) -> Result<Constellation> {
    match extension(path).as_str() {
        "geojson" | "json" => crate::io::geojson::read_constellation(path),
        "gpkg" => read_gpkg(path),
        _ => read_constellation_csv(path),
    }
}

/// Writes a constellation map; the format is chosen by extension (`csv`, `geojson`, `gpkg`).
pub fn write_constellation(path: &Path, map: &Constellation) -> Result<()> {
    match extension(path).as_str() {
        "geojson" | "json" => crate::io::geojson::write_constellation(path, map),
        "gpkg" => write_gpkg(path, map),
        "csv" => write_constellation_csv(path, map),
        other => Err(Error::format(path, format!("unknown map format '.{other}' (use .csv, .geojson or .gpkg)"))),
    }
}

#[cfg(all(feature = "gpkg", not(target_arch = "wasm32")))]
fn read_gpkg(path: &Path) -> Result<Constellation> {
    crate::io::gpkg::read_constellation(path)
}

#[cfg(all(feature = "gpkg", not(target_arch = "wasm32")))]
fn write_gpkg(path: &Path, map: &Constellation) -> Result<()> {
    crate::io::gpkg::write_constellation(path, map)
}

/// GeoPackage needs SQLite: the web build leaves it out, and a native build has it with the
/// `gpkg` feature only. CSV and GeoJSON work everywhere.
#[cfg(any(not(feature = "gpkg"), target_arch = "wasm32"))]
fn read_gpkg(path: &Path) -> Result<Constellation> {
    let why = if cfg!(target_arch = "wasm32") { "in the web build" } else { "without the `gpkg` feature" };
    Err(Error::format(path, format!("GeoPackage is not available {why} (use .csv or .geojson)")))
}

#[cfg(any(not(feature = "gpkg"), target_arch = "wasm32"))]
fn write_gpkg(path: &Path, _map: &Constellation) -> Result<()> {
    read_gpkg(path).map(|_| ())
}

/// Reads a constellation map held in memory (a file dropped on the web page), the format
/// chosen by the extension of `name` as [`read_constellation`] does (CSV or GeoJSON).
pub fn read_constellation_bytes(name: &Path, bytes: &[u8]) -> Result<Constellation> {
    match extension(name).as_str() {
        "geojson" | "json" => {
            let text = std::str::from_utf8(bytes).map_err(|_| Error::format(name, "GeoJSON is not UTF-8 text"))?;
            crate::io::geojson::constellation_from_text(name, text)
        }
        "gpkg" => Err(Error::format(name, "a GeoPackage cannot be read from memory (open the file, or use CSV)")),
        _ => constellation_from_table(name, &CsvTable::from_reader(name, bytes)?),
    }
}

/// Reads a CSV constellation: `easting,northing` required, other known columns optional.
pub fn read_constellation_csv(path: &Path) -> Result<Constellation> {
    constellation_from_table(path, &CsvTable::read(path)?)
}

fn constellation_from_table(path: &Path, t: &CsvTable) -> Result<Constellation> {
    let (ce, cn) = (t.require(&["easting", "e", "x"])?, t.require(&["northing", "n", "y"])?);
    let cd = t.find(&["diameter_m", "diameter"]);
    let cx = t.find(&["eccentricity"]);
    let ca = t.find(&["area_m2", "area"]);
    let ch = t.find(&["height_m", "height"]);
    let cepsg = t.find(&["epsg"]);
    let radius = stem_radius_column(t);
    let mut trees = Vec::with_capacity(t.len());
    for r in 0..t.len() {
        let h = t.number_or(r, ch, f64::NAN)?;
        let sr = match radius {
            Some((c, scale)) => t.number_or(r, Some(c), f64::NAN)? * scale,
            None => f64::NAN,
        };
        trees.push(MapTree {
            easting: t.number(r, ce)?,
            northing: t.number(r, cn)?,
            diameter_m: t.number_or(r, cd, 0.0)?,
            eccentricity: t.number_or(r, cx, 0.0)?,
            area_m2: t.number_or(r, ca, 0.0)?,
            height_m: h.is_finite().then_some(h),
            stem_radius_m: (sr.is_finite() && sr > 0.0).then_some(sr),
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

/// The stem-size column and its factor to a radius in metres: `stem_radius_m`, `dbh_m` or
/// `dbh_cm`.
fn stem_radius_column(t: &CsvTable) -> Option<(usize, f64)> {
    [("stem_radius_m", 1.0), ("dbh_m", 0.5), ("dbh_cm", 0.005)].into_iter().find_map(|(n, f)| Some((t.find(&[n])?, f)))
}

/// Writes a CSV constellation with [`MAP_CSV_HEADER`].
pub fn write_constellation_csv(path: &Path, map: &Constellation) -> Result<()> {
    write_atomic(path, constellation_csv(map).as_bytes())
}

/// The map as CSV text with [`MAP_CSV_HEADER`] (for a download in the web app).
pub fn constellation_csv(map: &Constellation) -> String {
    let epsg = map.crs.map(|c| c.epsg().to_string()).unwrap_or_default();
    let mut s = String::from(MAP_CSV_HEADER);
    s.push('\n');
    for t in &map.trees {
        let h = t.height_m.map(|h| format!("{h:.3}")).unwrap_or_default();
        let r = t.stem_radius_m.map(|r| format!("{r:.4}")).unwrap_or_default();
        s.push_str(&format!(
            "{:.3},{:.3},{:.3},{:.4},{:.3},{h},{r},{epsg}\n",
            t.easting, t.northing, t.diameter_m, t.eccentricity, t.area_m2
        ));
    }
    s
}

/// Reads a stem map CSV: `x,y` required, other known columns optional.
pub fn read_stems(path: &Path) -> Result<StemMap> {
    stems_from_table(&CsvTable::read(path)?)
}

/// Reads a stem map CSV held in memory; `name` names it in errors.
pub fn read_stems_bytes(name: &Path, bytes: &[u8]) -> Result<StemMap> {
    stems_from_table(&CsvTable::from_reader(name, bytes)?)
}

fn stems_from_table(t: &CsvTable) -> Result<StemMap> {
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
    } else if let Ok(d) = std::fs::File::open(dir) {
        // The rename itself reaches the disk (a power cut after it keeps the new file).
        let _ = d.sync_all();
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
            trees: vec![
                MapTree {
                    easting: 404215.25,
                    northing: 3285140.5,
                    diameter_m: 3.2,
                    eccentricity: 0.4,
                    area_m2: 8.0,
                    height_m: None,
                    stem_radius_m: Some(0.125),
                },
                MapTree::at(404220.5, 3285150.0),
            ],
        };
        write_constellation(&p, &map).unwrap();
        assert_eq!(read_constellation(&p).unwrap(), map);
        // The web app reads dropped files from memory and exports text: the same maps.
        for name in ["m.csv", "m.geojson"] {
            let p = dir.path().join(name);
            write_constellation(&p, &map).unwrap();
            let bytes = std::fs::read(&p).unwrap();
            assert_eq!(read_constellation_bytes(Path::new(name), &bytes).unwrap(), read_constellation(&p).unwrap());
        }
        assert_eq!(constellation_csv(&map).as_bytes(), std::fs::read(dir.path().join("m.csv")).unwrap());
        let e = read_constellation_bytes(Path::new("m.gpkg"), b"SQLite format 3\0").unwrap_err().to_string();
        assert!(e.contains("m.gpkg"), "{e}");
        let s = read_stems_bytes(Path::new("s.csv"), b"x,y\n1,2\n").unwrap();
        assert_eq!(s.stems, vec![Stem::at(1.0, 2.0)]);
    }

    #[test]
    fn an_inventory_dbh_is_a_stem_radius() {
        let m =
            read_constellation_bytes(Path::new("inv.csv"), b"easting,northing,dbh_cm\n1,2,30\n3,4,\n5,6,0\n").unwrap();
        let r: Vec<Option<f64>> = m.trees.iter().map(|t| t.stem_radius_m).collect();
        assert_eq!(r, vec![Some(0.15), None, None]);
        let m = read_constellation_bytes(Path::new("inv.csv"), b"easting,northing,dbh_m\n1,2,0.5\n").unwrap();
        assert_eq!(m.trees[0].stem_radius_m, Some(0.25));
    }
}
