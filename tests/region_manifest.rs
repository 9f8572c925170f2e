//! A region cut into 4 x 4 GeoTIFF tiles: `canopus map --manifest` per tile (by index, by the
//! job array's environment, by id; from a CSV and from a STAC ItemCollection) and `canopus
//! merge` give the trees of one `canopus crowns` over the whole image: within a pixel at the
//! seams, none lost, none doubled.

mod common;

use std::path::{Path, PathBuf};

use canopus::geo::{GeoRef, GeoTransform};
use canopus::io::geotiff::read_raster;
use canopus::io::geotiff_write::write_rgb8;
use canopus::io::maps::read_constellation;
use canopus::map::Constellation;
use canopus::raster::Grid;

const SIDE: usize = 4;

fn ok(cmd: &mut std::process::Command) -> String {
    let o = cmd.output().unwrap();
    assert!(o.status.success(), "{:?}: {}", cmd, String::from_utf8_lossy(&o.stderr));
    String::from_utf8_lossy(&o.stdout).into_owned()
}

/// The world's orthophoto cut into SIDE x SIDE tiles; their paths and ids, row by row.
fn cut(ortho: &Path, dir: &Path) -> Vec<(String, PathBuf)> {
    let r = read_raster(ortho).unwrap();
    let (w, h) = (r.width(), r.height());
    let (tw, th) = (w.div_ceil(SIDE), h.div_ceil(SIDE));
    let c = r.georef.transform.0;
    let mut out = Vec::new();
    for ty in 0..SIDE {
        for tx in 0..SIDE {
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

fn stac(tiles: &[(String, PathBuf)]) -> String {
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
fn compare(region: &Constellation, whole: &Constellation, tol: f64) -> (usize, usize, usize) {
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

#[test]
fn tiles_of_a_manifest_give_the_crowns_of_the_mosaic() {
    let dir = tempfile::tempdir().unwrap();
    let world = dir.path().join("world");
    ok(common::canopus().args(["synth", "--no-scans", "--size-m", "200", "--seed", "3", "-o"]).arg(&world));
    let ortho = world.join("ortho.tif");
    std::fs::create_dir_all(dir.path().join("tiles")).unwrap();
    let tiles = cut(&ortho, dir.path());
    let csv = dir.path().join("tiles.csv");
    let rows: Vec<String> = tiles.iter().map(|(id, p)| format!("{},{id}", p.display())).collect();
    std::fs::write(&csv, format!("path,id\n{}\n", rows.join("\n"))).unwrap();
    let json = dir.path().join("tiles.json");
    std::fs::write(&json, stac(&tiles)).unwrap();

    let whole_csv = dir.path().join("whole.csv");
    ok(common::canopus().arg("crowns").arg(&ortho).arg("-o").arg(&whole_csv));
    let whole = read_constellation(&whole_csv).unwrap();

    // canopus crowns in 150 px tiles (16 of them) gives the whole-image run's trees.
    let tiled_csv = dir.path().join("tiled.csv");
    ok(common::canopus().arg("crowns").arg(&ortho).args(["--tile-px", "150", "-o"]).arg(&tiled_csv));
    let px = read_raster(&ortho).unwrap().georef.pixel_m;
    let (matched, extra, lost) = compare(&read_constellation(&tiled_csv).unwrap(), &whole, px);
    eprintln!("crowns --tile-px 150: {matched} of {} within 1 px, {extra} extra, {lost} lost", whole.trees.len());
    assert_eq!((extra, lost), (0, 0));

    // A job array: each pass one job per tile, by index, through SLURM's variable, by id.
    let parts = dir.path().join("parts");
    let n = tiles.len();
    let job = |pass: &str, i: usize| {
        let mut c = common::canopus();
        c.args(["map", "--manifest"]).arg(&csv).args(["--pass", pass, "-o"]).arg(&parts);
        match i {
            i if i == n - 1 => c.args(["--tile", &tiles[i].0]),
            i if i == n - 2 => c.args(["--index", "env"]).env("SLURM_ARRAY_TASK_ID", i.to_string()),
            i => c.args(["--index", &i.to_string()]),
        };
        c
    };
    for i in 0..n - 1 {
        ok(&mut job("grey", i));
    }
    // The next pass needs every tile's first: the missing one is named.
    let o = job("sums", 0).output().unwrap();
    let err = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(1), "{err}");
    assert!(err.contains("1 of 16 tiles") && err.contains(&tiles[n - 1].0) && err.contains("--pass grey"), "{err}");
    ok(&mut job("grey", n - 1));
    for pass in ["sums", "crowns"] {
        for i in 0..n {
            ok(&mut job(pass, i));
        }
    }
    let region_map = dir.path().join("region.gpkg");
    ok(common::canopus().arg("merge").arg(&parts).arg("-o").arg(&region_map));
    let region = read_constellation(&region_map).unwrap();
    assert!(dir.path().join("region.idx").is_file());

    let (matched, extra, lost) = compare(&region, &whole, px);
    eprintln!(
        "region {} trees, whole {}: {matched} within 1 px, {extra} extra, {lost} lost",
        region.trees.len(),
        whole.trees.len()
    );
    assert!(whole.trees.len() > 100);
    assert_eq!((extra, lost), (0, 0), "{} region trees vs {} whole-image trees", region.trees.len(), whole.trees.len());

    // The STAC manifest names the same tiles: the same parts.
    let stac_parts = dir.path().join("stac_parts");
    ok(common::canopus().args(["map", "--manifest"]).arg(&json).arg("-o").arg(&stac_parts));
    for (id, _) in &tiles {
        let a = std::fs::read(parts.join(format!("{id}.csv"))).unwrap();
        assert_eq!(a, std::fs::read(stac_parts.join(format!("{id}.csv"))).unwrap(), "tile {id}");
    }
}

#[test]
fn bad_manifests_and_indices_are_named() {
    let dir = tempfile::tempdir().unwrap();
    let m = dir.path().join("m.csv");
    std::fs::write(&m, "path\nnowhere.tif\n").unwrap();
    let run = |args: &[&str], env: Option<(&str, &str)>| {
        let mut c = common::canopus();
        c.args(["map", "--manifest"]).arg(&m).args(args).arg("-o").arg(dir.path().join("out"));
        c.env_remove("SLURM_ARRAY_TASK_ID").env_remove("JOB_COMPLETION_INDEX");
        if let Some((k, v)) = env {
            c.env(k, v);
        }
        let o = c.output().unwrap();
        (o.status.code(), String::from_utf8_lossy(&o.stderr).into_owned())
    };
    let (code, err) = run(&[], None);
    assert_eq!(code, Some(1));
    assert!(err.contains("nowhere.tif"), "{err}");
    let (code, err) = run(&["--index", "env"], None);
    assert_eq!(code, Some(1));
    assert!(err.contains("SLURM_ARRAY_TASK_ID") || err.contains("nowhere.tif"), "{err}");
    std::fs::write(&m, "id\nx\n").unwrap();
    let (code, err) = run(&[], None);
    assert_eq!(code, Some(1));
    assert!(err.contains("path") && err.contains("m.csv"), "{err}");
}
