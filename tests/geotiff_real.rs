//! Every GeoTIFF of the test data opens with the georeference the data's notes state.

mod common;

use canopus::io::geotiff::{read_raster, read_raster_bytes, GeoTiff, SampleKind};

/// Asserts the top-left pixel *centre* is half a pixel inside the stated origin corner.
fn assert_origin(r: &canopus::io::geotiff::Raster, left: f64, top: f64, px: f64) {
    let (e, n) = r.georef.transform.pixel_centre(0, 0);
    assert!((e - (left + px / 2.0)).abs() < 1e-6, "easting {e}");
    assert!((n - (top - px / 2.0)).abs() < 1e-6, "northing {n}");
}

#[test]
fn osbs_029_rgb8_utm17() {
    let Some(p) = common::data_file("DeepForest/OSBS_029.tif") else { return };
    let r = read_raster(&p).unwrap();
    assert_eq!((r.width(), r.height(), r.bands.len(), r.kind), (400, 400, 3, SampleKind::U8));
    assert_eq!(r.georef.crs.epsg(), 32617);
    assert_origin(&r, 404211.9, 3285142.9, 0.1);
    assert!((r.georef.pixel_m - 0.1).abs() < 1e-9);
    let mean_g: f32 = r.bands[1].data.iter().sum::<f32>() / r.bands[1].len() as f32;
    assert!(mean_g > 30.0 && mean_g < 220.0, "green mean {mean_g}");
}

#[test]
fn kootenay_ortho_and_chm_share_a_grid() {
    let Some(o) = common::data_file("ForestTools/kootenayOrtho.tif") else { return };
    let Some(c) = common::data_file("ForestTools/kootenayCHM.tif") else { return };
    let (o, c) = (read_raster(&o).unwrap(), read_raster(&c).unwrap());
    assert_eq!((o.width(), o.height(), o.bands.len()), (287, 218, 3));
    assert_eq!((c.width(), c.height(), c.bands.len(), c.kind), (287, 218, 1, SampleKind::F64));
    assert_origin(&o, 439689.0, 5526562.5, 0.5);
    assert_origin(&c, 439689.0, 5526562.5, 0.5);
    assert_eq!(c.georef.crs.epsg(), 32611);
    let valid: Vec<f32> = (0..c.bands[0].len()).filter(|&i| c.is_valid(i)).map(|i| c.bands[0].data[i]).collect();
    assert!(valid.len() < c.bands[0].len(), "nodata cells must be masked");
    let max = valid.iter().cloned().fold(f32::MIN, f32::max);
    assert!(valid.iter().all(|v| *v >= -0.5) && (13.0..14.0).contains(&max), "CHM range, max {max}");
}

#[test]
fn spanner_float32_four_bands_nad83_2011() {
    let Some(p) = common::data_file("spanner/UAS_Clip_RGB.tif") else { return };
    let r = read_raster(&p).unwrap();
    assert_eq!((r.width(), r.height(), r.bands.len(), r.kind), (77, 75, 4, SampleKind::F32));
    assert_eq!(r.georef.crs.epsg(), 6341);
    let (e, n) = r.georef.transform.apply(0.0, 0.0);
    assert!((e - 470626.9953).abs() < 1e-6 && (n - 3810249.3388012587).abs() < 1e-6);
}

#[test]
fn windows_agree_with_the_whole_image() {
    let Some(p) = common::data_file("DeepForest/OSBS_029.tif") else { return };
    let mut t = GeoTiff::open(&p).unwrap();
    let all = t.read_all().unwrap();
    let win = t.read_window(137, 251, 60, 40).unwrap();
    for b in 0..3 {
        for r in 0..40 {
            for c in 0..60 {
                assert_eq!(win.bands[b].get(c, r), all.bands[b].get(137 + c, 251 + r));
            }
        }
    }
    assert_eq!(win.georef.transform.pixel_centre(0, 0), all.georef.transform.pixel_centre(137, 251));
}

#[test]
fn truncated_and_ungeoreferenced_files_are_clear_errors() {
    let Some(p) = common::data_file("DeepForest/OSBS_029.tif") else { return };
    let dir = tempfile::tempdir().unwrap();
    let bytes = std::fs::read(&p).unwrap();
    let cut = dir.path().join("cut.tif");
    std::fs::write(&cut, &bytes[..bytes.len() / 3]).unwrap();
    let e = read_raster(&cut).unwrap_err().to_string();
    assert!(e.contains("cut.tif"), "{e}");
    let junk = dir.path().join("junk.tif");
    std::fs::write(&junk, b"II*\0garbage").unwrap();
    assert!(read_raster(&junk).unwrap_err().to_string().contains("junk.tif"));
}

#[test]
fn osbs_029_from_bytes_equals_the_file_and_names_a_truncated_drop() {
    let Some(p) = common::data_file("DeepForest/OSBS_029.tif") else { return };
    let bytes = std::fs::read(&p).unwrap();
    let (f, m) = (read_raster(&p).unwrap(), read_raster_bytes(&p, bytes.clone()).unwrap());
    assert!(f.bands.iter().zip(&m.bands).all(|(a, b)| a.data == b.data));
    assert_eq!((m.georef.transform, m.georef.crs.epsg()), (f.georef.transform, 32617));
    let e = read_raster_bytes(std::path::Path::new("dropped.tif"), bytes[..bytes.len() / 3].to_vec()).unwrap_err();
    assert!(e.to_string().contains("dropped.tif"), "{e}");
}
