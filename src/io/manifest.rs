//! Tile manifests: the list of images that make a region.
//!
//! 1. A STAC ItemCollection (`.json`, read with the `stac` crate): one tile per item, its id the
//!    item's id, its image the asset named by `asset`, else the first asset with the role
//!    `data`, else the first GeoTIFF asset (`image/tiff` media type).
//! 2. A CSV (`.csv`) with a `path` column and an optional `id` column (default: the file stem).
//! 3. Relative paths and hrefs are relative to the manifest's folder; `file://` hrefs are local
//!    paths; remote hrefs are refused (canopus does not download).

use std::path::{Path, PathBuf};

use crate::error::{Error, Result};
use crate::io::csv_table::CsvTable;

/// One image of a region.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct ManifestTile {
    /// The tile's id (unique in the manifest).
    pub id: String,
    /// The image file.
    pub path: PathBuf,
}

/// The tiles of a manifest, in its order; errors name the manifest and the item or row.
pub fn read_manifest(path: &Path, asset: Option<&str>) -> Result<Vec<ManifestTile>> {
    let text = std::fs::read_to_string(path).map_err(|e| Error::io(path, e))?;
    let dir = path.parent().unwrap_or(Path::new("."));
    let tiles = match path.extension().and_then(|e| e.to_str()).map(str::to_ascii_lowercase).as_deref() {
        Some("json") | Some("geojson") => stac_tiles(path, &text, asset)?,
        Some("csv") => csv_tiles(path, &text)?,
        _ => return Err(Error::format(path, "a tile manifest is a STAC ItemCollection (.json) or a CSV (.csv)")),
    };
    let tiles: Vec<ManifestTile> = tiles
        .into_iter()
        .map(|(id, href)| Ok(ManifestTile { path: local_path(path, dir, &id, &href)?, id }))
        .collect::<Result<_>>()?;
    if tiles.is_empty() {
        return Err(Error::format(path, "the manifest lists no tiles"));
    }
    if let Some(t) = tiles.iter().find(|t| !names_a_file(&t.id)) {
        return Err(Error::format(
            path,
            format!("tile id {:?} cannot name the tile's output files (empty, a path, or a control character)", t.id),
        ));
    }
    let mut ids: Vec<&str> = tiles.iter().map(|t| t.id.as_str()).collect();
    ids.sort_unstable();
    if let Some(w) = ids.windows(2).find(|w| w[0] == w[1]) {
        return Err(Error::format(path, format!("tile id {:?} appears twice", w[0])));
    }
    Ok(tiles)
}

/// True for an id that is a plain file name: not empty, no separator or control character,
/// not `.` or `..`.
fn names_a_file(id: &str) -> bool {
    !id.is_empty() && id != "." && id != ".." && !id.chars().any(|c| c == '/' || c == '\\' || c.is_control())
}

fn stac_tiles(path: &Path, text: &str, asset: Option<&str>) -> Result<Vec<(String, String)>> {
    let items: stac::ItemCollection =
        serde_json::from_str(text).map_err(|e| Error::format(path, format!("not a STAC ItemCollection: {e}")))?;
    items
        .items
        .iter()
        .map(|item| {
            let chosen = match asset {
                Some(key) => item.assets.get(key),
                None => item
                    .assets
                    .values()
                    .find(|a| a.roles.iter().any(|r| r == "data"))
                    .or_else(|| item.assets.values().find(|a| a.r#type.as_deref().is_some_and(is_tiff))),
            };
            let a = chosen.ok_or_else(|| {
                let want = asset.map_or("a `data` or image/tiff asset".to_string(), |k| format!("an asset {k:?}"));
                Error::format(path, format!("item {:?} has no {want}", item.id))
            })?;
            Ok((item.id.clone(), a.href.clone()))
        })
        .collect()
}

fn is_tiff(media_type: &str) -> bool {
    media_type.starts_with("image/tiff")
}

fn csv_tiles(path: &Path, text: &str) -> Result<Vec<(String, String)>> {
    let table = CsvTable::from_reader(path, text.as_bytes())?;
    let p = table.require(&["path"])?;
    let id = table.find(&["id"]);
    (0..table.len())
        .map(|i| {
            let href = Some(table.text(i, p)).filter(|s| !s.is_empty());
            let href = href.ok_or_else(|| Error::format(path, format!("line {}: empty path", i + 2)))?;
            let stem = Path::new(href).file_stem().and_then(|s| s.to_str()).unwrap_or(href);
            let id = id.map(|c| table.text(i, c)).filter(|s| !s.is_empty()).unwrap_or(stem);
            Ok((id.to_string(), href.to_string()))
        })
        .collect()
}

/// The local file of an href, relative to the manifest's folder `dir`.
fn local_path(manifest: &Path, dir: &Path, id: &str, href: &str) -> Result<PathBuf> {
    let href = href.strip_prefix("file://").unwrap_or(href);
    if href.contains("://") {
        return Err(Error::format(
            manifest,
            format!("tile {id:?}: {href} is remote; canopus reads local files (download the tiles first)"),
        ));
    }
    let p = Path::new(href);
    Ok(if p.is_absolute() { p.to_path_buf() } else { dir.join(p) })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn stac_and_csv_manifests() {
        let dir = tempfile::tempdir().unwrap();
        let stac = r#"{"type":"FeatureCollection","features":[
          {"type":"Feature","stac_version":"1.0.0","id":"t0","geometry":null,"properties":{"datetime":null},"links":[],
           "assets":{"thumb":{"href":"t0.png","type":"image/png"},"img":{"href":"tiles/t0.tif","roles":["data"]}}},
          {"type":"Feature","stac_version":"1.0.0","id":"t1","geometry":null,"properties":{"datetime":null},"links":[],
           "assets":{"img":{"href":"file:///abs/t1.tif","type":"image/tiff; application=geotiff"}}}]}"#;
        let p = dir.path().join("m.json");
        std::fs::write(&p, stac).unwrap();
        let t = read_manifest(&p, None).unwrap();
        assert_eq!(t[0], ManifestTile { id: "t0".into(), path: dir.path().join("tiles/t0.tif") });
        assert_eq!(t[1].path, PathBuf::from("/abs/t1.tif"));
        assert!(read_manifest(&p, Some("nope")).unwrap_err().to_string().contains("an asset \"nope\""));
        let c = dir.path().join("m.csv");
        std::fs::write(&c, "path,id\na/x.tif,\nb/y.tif,yy\n").unwrap();
        let t = read_manifest(&c, None).unwrap();
        assert_eq!((t[0].id.as_str(), t[1].id.as_str()), ("x", "yy"));
        std::fs::write(&c, "path\nx.tif\nsub/x.tif\n").unwrap();
        assert!(read_manifest(&c, None).unwrap_err().to_string().contains("appears twice"));
        std::fs::write(&c, "path\nhttps://host/x.tif\n").unwrap();
        assert!(read_manifest(&c, None).unwrap_err().to_string().contains("remote"));
    }
}
