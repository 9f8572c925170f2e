//! File formats: GeoTIFF rasters, map tables (CSV, GeoJSON, GeoPackage), point clouds, hand labels.

pub mod cloud;
pub(crate) mod csv_table;
pub(crate) mod geojson;
pub(crate) mod geokeys;
pub mod geotiff;
pub mod geotiff_write;
#[cfg(all(feature = "gpkg", not(target_arch = "wasm32")))]
pub(crate) mod gpkg;
pub mod labels;
pub(crate) mod lzw_tiles;
#[cfg(not(target_arch = "wasm32"))]
pub mod manifest;
pub mod maps;
pub mod png;
pub mod tiff_limits;
