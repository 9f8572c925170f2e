//! GeoTIFF layouts written by an independent writer (Python tifffile): 8/16-bit, float32,
//! strips and tiles, planar bands, LZW/Deflate/PackBits, PixelIsPoint, ModelTransformation.
//! canopus must read the same pixels and the same pixel-centre coordinates.

mod common;

use std::process::Command;

use canopus::io::geotiff::{read_raster, read_raster_bytes};

const WRITER: &str = r#"
import sys, numpy as np, tifffile
out, dtype, bands, tiled, planar, comp, point, matrix = sys.argv[1:9]
h, w = 37, 53
a = (np.arange(h * w * int(bands)).reshape(h, w, int(bands)) % 251).astype(dtype)
keys = [1, 1, 0, 3, 1024, 0, 1, 1, 1025, 0, 1, 2 if point == '1' else 1, 3072, 0, 1, 32611]
tags = [(34735, 'H', len(keys), keys, False)]
if matrix == '1':
    m = [0.5, 0, 0, 439689.0, 0, -0.25, 0, 5526562.5, 0, 0, 0, 0, 0, 0, 0, 1]
    tags.append((34264, 'd', 16, m, False))
else:
    tags += [(33550, 'd', 3, (0.5, 0.25, 0.0), False), (33922, 'd', 6, (0, 0, 0, 439689.0, 5526562.5, 0), False)]
kw = dict(extratags=tags, compression=None if comp == 'none' else comp)
if tiled == '1': kw['tile'] = (16, 16)
if planar == '1': kw['planarconfig'] = 'separate'
elif int(bands) > 1: kw['planarconfig'] = 'contig'
data = np.moveaxis(a, 2, 0) if planar == '1' else a
photo = 'rgb' if int(bands) in (3, 4) and dtype == 'uint8' else 'minisblack'
tifffile.imwrite(out, data, photometric=photo, **kw)
"#;

fn python_with_tifffile() -> Option<std::path::PathBuf> {
    let py = common::tool("python3")?;
    let ok =
        Command::new(&py).args(["-c", "import tifffile, imagecodecs"]).status().map(|s| s.success()).unwrap_or(false);
    if !ok {
        assert!(std::env::var("CI").as_deref() != Ok("true"), "CI=true but python3 lacks tifffile/imagecodecs");
        eprintln!("NOTICE: python3 has no tifffile/imagecodecs; skipping GeoTIFF layout tests");
        return None;
    }
    Some(py)
}

#[test]
fn every_layout_reads_the_same_pixels_and_georeference() {
    let Some(py) = python_with_tifffile() else { return };
    let dir = tempfile::tempdir().unwrap();
    let cases = [
        ("uint8", 3, "0", "0", "none", "0", "0"),
        ("uint8", 4, "1", "0", "lzw", "0", "0"),
        ("uint16", 3, "0", "1", "zlib", "0", "0"),
        ("uint16", 3, "1", "1", "packbits", "0", "0"),
        ("float32", 4, "1", "0", "zlib", "0", "0"),
        ("float32", 1, "0", "0", "lzw", "1", "0"),
        ("uint8", 3, "0", "0", "packbits", "0", "1"),
    ];
    for (k, (dtype, bands, tiled, planar, comp, point, matrix)) in cases.iter().enumerate() {
        let p = dir.path().join(format!("case{k}.tif"));
        let st = Command::new(&py)
            .args(["-c", WRITER, p.to_str().unwrap(), dtype, &bands.to_string(), tiled, planar, comp, point, matrix])
            .output()
            .unwrap();
        assert!(st.status.success(), "writer failed: {}", String::from_utf8_lossy(&st.stderr));
        let r =
            read_raster(&p).unwrap_or_else(|e| panic!("case {k} ({dtype} {comp} tiled={tiled} planar={planar}): {e}"));
        assert_eq!((r.width(), r.height(), r.bands.len()), (53, 37, *bands), "case {k}");
        // The web app parses dropped files from memory: the same pixels and georeference.
        let m = read_raster_bytes(&p, std::fs::read(&p).unwrap()).unwrap();
        assert!(m.bands.iter().zip(&r.bands).all(|(a, b)| a.data == b.data), "case {k}: bytes differ from file");
        assert_eq!(m.georef.transform, r.georef.transform, "case {k}");
        for (i, b) in (0..37 * 53).step_by(97).flat_map(|i| (0..*bands).map(move |b| (i, b))) {
            let want = ((i * bands + b) % 251) as f32;
            assert_eq!(r.bands[b].data[i], want, "case {k} pixel {i} band {b}");
        }
        let (e, n) = r.georef.transform.pixel_centre(0, 0);
        let (pw, ph) = (0.5, 0.25); // both georeference forms encode the same 0.5 x 0.25 m pixels
        let (we, wn) = if *point == "1" { (439689.0, 5526562.5) } else { (439689.0 + pw / 2.0, 5526562.5 - ph / 2.0) };
        assert!((e - we).abs() < 1e-9 && (n - wn).abs() < 1e-9, "case {k}: centre ({e}, {n}) != ({we}, {wn})");
        assert_eq!(r.georef.crs.epsg(), 32611);
    }
}

#[test]
fn gdal_reads_our_geotiffs_with_their_georeference() {
    let Some(gdalinfo) = common::tool("gdalinfo") else { return };
    use canopus::geo::{Crs, GeoRef, GeoTransform};
    let dir = tempfile::tempdir().unwrap();
    let p = dir.path().join("chm.tif");
    let g = GeoRef::new(GeoTransform::north_up(500000.0, 4000000.0, 0.5, 0.5), Crs::from_epsg(32617).unwrap(), 4, 3);
    canopus::io::geotiff_write::write_f32(&p, &canopus::raster::Grid::filled(4, 3, 2.5), &g, Some(-9999.0)).unwrap();
    let o = Command::new(gdalinfo).arg(&p).output().unwrap();
    let text = String::from_utf8_lossy(&o.stdout);
    assert!(o.status.success(), "{text}");
    assert!(
        text.contains("UTM zone 17N") && text.contains("Origin = (500000.000000000000000,4000000.000000000000000)"),
        "{text}"
    );
    assert!(
        text.contains("Pixel Size = (0.500000000000000,-0.500000000000000)") && text.contains("NoData Value=-9999"),
        "{text}"
    );
}
