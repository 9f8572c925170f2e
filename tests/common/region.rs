//! A region for the tests of `canopus map` and `canopus merge`: an orthophoto cut into tiles,
//! their manifests, and the comparison of two maps.

use std::path::{Path, PathBuf};

use canopus::geo::{GeoRef, GeoTransform};
use canopus::io::geotiff::read_raster;
use canopus::io::geotiff_write::write_rgb8;
use canopus::map::Constellation;
use canopus::raster::Grid;

/// Runs `cmd` and returns its stdout; fails the test with its stderr when it fails.
pub fn ok(cmd: &mut std::process::Command) -> String {
    let o = cmd.output().unwrap();
    assert!(o.status.success(), "{:?}: {}", cmd, String::from_utf8_lossy(&o.stderr));
    String::from_utf8_lossy(&o.stdout).into_owned()
}

/// The orthophoto `ortho` cut into `side` x `side` tiles (files in `dir/tiles/`); their ids
/// and paths, row by row.
pub fn cut(ortho: &Path, dir: &Path, side: usize) -> Vec<(String, PathBuf)> {
    std::fs::create_dir_all(dir.join("tiles")).unwrap();
    let r = read_raster(ortho).unwrap();
    let (w, h) = (r.width(), r.height());
    let (tw, th) = (w.div_ceil(side), h.div_ceil(side));
    let c = r.georef.transform.0;
    let mut out = Vec::new();
    for ty in 0..side {
        for tx in 0..side {
            let (x0, y0) = (tx * tw, ty * th);
            let (cw, ch) = (tw.min(w - x0), th.min(h - y0));
            let px = |i: usize| {
                let (x, y) = (x0 + i % cw, y0 + i / cw);
                let v = |b: usize| r.bands[b].data[y * w + x] as u8;
                [v(0), v(1), v(2)]
            };
            let img = Grid::from_vec(cw, ch, (0..cw * ch).map(px).collect());
            let (e, n) = r.georef.transform.apply(x0 as f64, y0 as f64);
            let g = GeoRef::new(GeoTransform([e, c[1], 0.0, n, 0.0, c[5]]), r.georef.crs, cw, ch);
            let id = format!("r{ty}c{tx}");
            let path = dir.join("tiles").join(format!("{id}.tif"));
            write_rgb8(&path, &img, &g).unwrap();
            out.push((id, path));
        }
    }
    out
}

pub fn stac(tiles: &[(String, PathBuf)]) -> String {
    let items: Vec<String> = tiles
        .iter()
        .map(|(id, p)| {
            let href = format!("tiles/{}", p.file_name().unwrap().to_str().unwrap());
            format!(
                r#"{{"type":"Feature","stac_version":"1.0.0","id":"{id}","geometry":null,"properties":{{"datetime":null}},"links":[],"assets":{{"image":{{"href":"{href}","type":"image/tiff; application=geotiff","roles":["data"]}}}}}}"#
            )
        })
        .collect();
    format!(r#"{{"type":"FeatureCollection","features":[{}]}}"#, items.join(","))
}

/// One-to-one within `tol` metres: (matched, region trees left over, whole-image trees left);
/// prints the largest offset of a matched pair.
pub fn compare(region: &Constellation, whole: &Constellation, tol: f64) -> (usize, usize, usize) {
    let mut used = vec![false; region.trees.len()];
    let (mut matched, mut worst) = (0, 0.0f64);
    for t in &whole.trees {
        let best = region
            .trees
            .iter()
            .enumerate()
            .filter(|(i, _)| !used[*i])
            .map(|(i, r)| (i, (r.easting - t.easting).hypot(r.northing - t.northing)))
            .min_by(|a, b| a.1.total_cmp(&b.1));
        if let Some((i, d)) = best.filter(|b| b.1 <= tol) {
            used[i] = true;
            matched += 1;
            worst = worst.max(d);
        }
    }
    eprintln!("largest offset of a matched pair: {worst:.4} m");
    (matched, used.iter().filter(|u| !**u).count(), whole.trees.len() - matched)
}

/// A generated region in `dir`: the world's orthophoto (`canopus synth`, `size_m` wide) cut
/// into `side` x `side` tiles, with a CSV manifest `tiles.csv` and a STAC one `tiles.json`.
pub struct TestRegion {
    pub ortho: PathBuf,
    pub tiles: Vec<(String, PathBuf)>,
    pub csv: PathBuf,
    pub json: PathBuf,
}

impl TestRegion {
    pub fn new(dir: &Path, size_m: u32, seed: u32, side: usize) -> TestRegion {
        let world = dir.join("world");
        ok(super::canopus()
            .args(["synth", "--no-scans", "--size-m", &size_m.to_string(), "--seed", &seed.to_string(), "-o"])
            .arg(&world));
        let ortho = world.join("ortho.tif");
        let tiles = cut(&ortho, dir, side);
        let csv = dir.join("tiles.csv");
        let rows: Vec<String> = tiles.iter().map(|(id, p)| format!("{},{id}", p.display())).collect();
        std::fs::write(&csv, format!("path,id\n{}\n", rows.join("\n"))).unwrap();
        let json = dir.join("tiles.json");
        std::fs::write(&json, stac(&tiles)).unwrap();
        TestRegion { ortho, tiles, csv, json }
    }

    /// The trees of one `canopus crowns` over the whole orthophoto.
    pub fn whole(&self, dir: &Path) -> Constellation {
        let out = dir.join("whole.csv");
        ok(super::canopus().arg("crowns").arg(&self.ortho).arg("-o").arg(&out));
        canopus::io::maps::read_constellation(&out).unwrap()
    }

    /// The orthophoto's pixel size, metres.
    pub fn pixel_m(&self) -> f64 {
        read_raster(&self.ortho).unwrap().georef.pixel_m
    }
}
