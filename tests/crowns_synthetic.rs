//! Degenerate rasters through the whole pipeline: errors or empty maps, never a panic.

use canopus::geo::{Crs, GeoRef, GeoTransform};
use canopus::io::geotiff::{Raster, SampleKind};
use canopus::overhead::{run, CrownParams, Source};
use canopus::raster::Grid;

fn raster(w: usize, h: usize, bands: Vec<Vec<f32>>, kind: SampleKind) -> Raster {
    Raster {
        bands: bands.into_iter().map(|b| Grid::from_vec(w, h, b)).collect(),
        kind,
        nodata: None,
        georef: GeoRef::new(
            GeoTransform::north_up(500000.0, 4000000.0, 0.1, 0.1),
            Crs::from_epsg(32617).unwrap(),
            w,
            h,
        ),
        path: "mem.tif".into(),
        height: None,
    }
}

#[test]
fn one_pixel_image_is_an_error() {
    let r = raster(1, 1, vec![vec![0.0]; 3], SampleKind::U8);
    assert!(run(&r, &CrownParams::default()).unwrap_err().to_string().contains("too small"));
}

#[test]
fn all_black_image_gives_an_empty_map() {
    let r = raster(50, 40, vec![vec![0.0; 2000]; 3], SampleKind::U8);
    let s = run(&r, &CrownParams::default()).unwrap();
    assert!(s.constellation.trees.is_empty() && s.crowns.is_empty());
}

#[test]
fn nan_chm_gives_an_empty_map() {
    let r = raster(30, 30, vec![vec![f32::NAN; 900]], SampleKind::F32);
    let p = CrownParams { source: Source::Auto, ..Default::default() };
    assert!(run(&r, &p).unwrap().constellation.trees.is_empty());
}

#[test]
fn green_discs_are_found_where_they_are() {
    // Four green discs of 3 m diameter on brown ground at 0.1 m pixels.
    let (w, h) = (200, 200);
    let centres = [(50.0, 50.0), (150.0, 50.0), (50.0, 150.0), (140.0, 140.0)];
    let inside =
        |i: usize| centres.iter().any(|&(cx, cy)| ((i % w) as f64 + 0.5 - cx).hypot((i / w) as f64 + 0.5 - cy) < 15.0);
    let band = |on: f32, off: f32| (0..w * h).map(|i| if inside(i) { on } else { off }).collect::<Vec<_>>();
    let r = raster(w, h, vec![band(60.0, 120.0), band(140.0, 100.0), band(50.0, 80.0)], SampleKind::U8);
    let s = run(&r, &CrownParams::default()).unwrap();
    let t = &s.constellation.trees;
    assert_eq!(t.len(), 4, "{t:?}");
    for &(cx, cy) in &centres {
        let (e, n) = r.georef.to_map(cx, cy);
        assert!(t.iter().any(|x| (x.easting - e).hypot(x.northing - n) < 0.1), "no tree at {cx},{cy}");
        assert!(t.iter().all(|x| (x.diameter_m - 3.0).abs() < 0.2));
    }
}
