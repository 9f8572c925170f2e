//! GeoTIFF reader: header, GeoKeys, every compression and layout, the whole image.
#![no_main]
use libfuzzer_sys::fuzz_target;

fuzz_target!(|data: &[u8]| {
    let _ = canopus::io::geotiff::read_raster_bytes(std::path::Path::new("fuzz.tif"), data.to_vec());
});
