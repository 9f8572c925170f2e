//! File formats: GeoTIFF rasters, map tables (CSV, GeoJSON, GeoPackage), point clouds.

pub mod cloud;
pub mod csv_table;
pub mod geojson;
pub mod geokeys;
pub mod geotiff;
pub mod geotiff_write;
#[cfg(all(feature = "gpkg", not(target_arch = "wasm32")))]
pub mod gpkg;
pub mod lzw_tiles;
pub mod maps;
pub mod png;
