//! GeoJSON constellation maps (RFC 7946): WGS84 longitude/latitude point geometry, with the
//! UTM easting/northing, EPSG code and crown properties in each feature's properties.

use std::path::Path;

use serde_json::{json, Value};

use crate::error::{Error, Result};
use crate::geo::Crs;
use crate::io::maps::write_atomic;
use crate::map::{Constellation, MapTree};

/// Writes the map as a GeoJSON FeatureCollection (the map must carry its CRS).
pub fn write_constellation(path: &Path, map: &Constellation) -> Result<()> {
    write_atomic(path, constellation_text(path, map)?.as_bytes())
}

/// The map as GeoJSON text (for a download in the web app); `name` names it in errors.
pub fn constellation_text(path: &Path, map: &Constellation) -> Result<String> {
    let crs =
        map.crs.ok_or_else(|| Error::format(path, "GeoJSON needs the map's CRS (EPSG), and this map has none"))?;
    let features = map
        .trees
        .iter()
        .map(|t| feature(t, &crs))
        .collect::<Result<Vec<_>>>()
        .map_err(|e| Error::format(path, e.to_string()))?;
    let doc = json!({ "type": "FeatureCollection", "features": features });
    Ok(serde_json::to_string_pretty(&doc).expect("json"))
}

fn feature(t: &MapTree, crs: &Crs) -> Result<Value> {
    let (lon, lat) = crs.to_lon_lat(t.easting, t.northing)?;
    Ok(json!({
        "type": "Feature",
        "geometry": { "type": "Point", "coordinates": [round(lon, 1e8), round(lat, 1e8)] },
        "properties": {
            "easting": t.easting, "northing": t.northing, "epsg": crs.epsg(),
            "diameter_m": t.diameter_m, "eccentricity": t.eccentricity, "area_m2": t.area_m2,
            "height_m": t.height_m, "stem_radius_m": t.stem_radius_m,
        }
    }))
}

fn round(v: f64, k: f64) -> f64 {
    (v * k).round() / k
}

/// Reads a GeoJSON FeatureCollection of points. Easting/northing come from the properties
/// when present (exact), else from the lon/lat geometry projected to the `epsg` property's
/// UTM zone, or to the UTM zone of the first point.
pub fn read_constellation(path: &Path) -> Result<Constellation> {
    let text = std::fs::read_to_string(path).map_err(|e| Error::io(path, e))?;
    constellation_from_text(path, &text)
}

/// Parses GeoJSON text as [`read_constellation`] does; `path` names it in errors.
pub fn constellation_from_text(path: &Path, text: &str) -> Result<Constellation> {
    let doc: Value = serde_json::from_str(text).map_err(|e| Error::format(path, format!("JSON: {e}")))?;
    let feats = doc["features"]
        .as_array()
        .ok_or_else(|| Error::format(path, "no 'features' array (expected a FeatureCollection)"))?;
    let mut crs: Option<Crs> = None;
    let mut trees = Vec::with_capacity(feats.len());
    for (i, f) in feats.iter().enumerate() {
        let t = read_feature(f, &mut crs).map_err(|m| Error::format(path, format!("feature {i}: {m}")))?;
        trees.push(t);
    }
    Ok(Constellation { crs, trees })
}

fn read_feature(f: &Value, crs: &mut Option<Crs>) -> std::result::Result<MapTree, String> {
    let props = &f["properties"];
    let num = |k: &str| props[k].as_f64();
    if crs.is_none() {
        if let Some(code) = props["epsg"].as_u64() {
            *crs = Some(Crs::from_epsg(code as u32).map_err(|e| e.to_string())?);
        }
    }
    let (e, n) = match (num("easting"), num("northing")) {
        (Some(e), Some(n)) => (e, n),
        _ => {
            let c = f["geometry"]["coordinates"].as_array().ok_or("no point coordinates")?;
            let (lon, lat) = (
                c.first().and_then(Value::as_f64).ok_or("bad longitude")?,
                c.get(1).and_then(Value::as_f64).ok_or("bad latitude")?,
            );
            let z = *crs.get_or_insert_with(|| Crs::utm_for_lon_lat(lon, lat));
            z.from_lon_lat(lon, lat).map_err(|e| e.to_string())?
        }
    };
    if !e.is_finite() || !n.is_finite() {
        return Err("coordinates are not finite".into());
    }
    Ok(MapTree {
        easting: e,
        northing: n,
        diameter_m: num("diameter_m").unwrap_or(0.0),
        eccentricity: num("eccentricity").unwrap_or(0.0),
        area_m2: num("area_m2").unwrap_or(0.0),
        height_m: num("height_m"),
        stem_radius_m: num("stem_radius_m")
            .or_else(|| num("dbh_m").map(|d| d / 2.0))
            .or_else(|| num("dbh_cm").map(|d| d / 200.0))
            .filter(|r| r.is_finite() && *r > 0.0),
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn round_trip_and_lon_lat_only() {
        let dir = tempfile::tempdir().unwrap();
        let p = dir.path().join("m.geojson");
        let crs = Crs::from_epsg(32617).unwrap();
        let map = Constellation {
            crs: Some(crs),
            trees: vec![MapTree { diameter_m: 3.0, stem_radius_m: Some(0.2), ..MapTree::at(404215.0, 3285140.0) }],
        };
        write_constellation(&p, &map).unwrap();
        assert_eq!(read_constellation(&p).unwrap(), map);
        let doc: Value = serde_json::from_str(&std::fs::read_to_string(&p).unwrap()).unwrap();
        let lon = doc["features"][0]["geometry"]["coordinates"][0].as_f64().unwrap();
        assert!((-82.0..-81.0).contains(&lon));
        std::fs::write(&p, r#"{"type":"FeatureCollection","features":[{"type":"Feature","geometry":{"type":"Point","coordinates":[-81.99,29.69]},"properties":{}}]}"#).unwrap();
        let m = read_constellation(&p).unwrap();
        assert_eq!(m.crs.unwrap().epsg(), 32617);
        assert!(m.trees[0].easting > 403_000.0 && m.trees[0].easting < 406_000.0, "{}", m.trees[0].easting);
    }

    #[test]
    fn not_a_collection_is_an_error() {
        let dir = tempfile::tempdir().unwrap();
        let p = dir.path().join("x.geojson");
        std::fs::write(&p, "{}").unwrap();
        assert!(read_constellation(&p).unwrap_err().to_string().contains("x.geojson"));
    }
}
