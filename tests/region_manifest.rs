//! A region cut into 4 x 4 GeoTIFF tiles: `canopus map --manifest` per tile (by index, by the
//! job array's environment, by id; from a CSV and from a STAC ItemCollection) and `canopus
//! merge` give the trees of one `canopus crowns` over the whole image: within a pixel at the
//! seams, none lost, none doubled.

mod common;

use canopus::io::maps::read_constellation;
use common::region::{compare, ok, TestRegion};

const SIDE: usize = 4;

#[test]
fn tiles_of_a_manifest_give_the_crowns_of_the_mosaic() {
    let dir = tempfile::tempdir().unwrap();
    let r = TestRegion::new(dir.path(), 200, 3, SIDE);
    let (ortho, tiles, csv, json) = (&r.ortho, &r.tiles, &r.csv, &r.json);
    let whole = r.whole(dir.path());

    // canopus crowns in 150 px tiles (16 of them) gives the whole-image run's trees.
    let tiled_csv = dir.path().join("tiled.csv");
    ok(common::canopus().arg("crowns").arg(ortho).args(["--tile-px", "150", "-o"]).arg(&tiled_csv));
    let px = r.pixel_m();
    let (matched, extra, lost) = compare(&read_constellation(&tiled_csv).unwrap(), &whole, px);
    eprintln!("crowns --tile-px 150: {matched} of {} within 1 px, {extra} extra, {lost} lost", whole.trees.len());
    assert_eq!((extra, lost), (0, 0));

    // A job array: each pass one job per tile, by index, through SLURM's variable, by id.
    let parts = dir.path().join("parts");
    let n = tiles.len();
    let job = |pass: &str, i: usize| {
        let mut c = common::canopus();
        c.args(["map", "--manifest"]).arg(csv).args(["--pass", pass, "-o"]).arg(&parts);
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
    ok(common::canopus().args(["map", "--manifest"]).arg(json).arg("-o").arg(&stac_parts));
    for (id, _) in tiles {
        let a = std::fs::read(parts.join(format!("{id}.csv"))).unwrap();
        assert_eq!(a, std::fs::read(stac_parts.join(format!("{id}.csv"))).unwrap(), "tile {id}");
    }

    // Statistics of other parameters are refused, naming the file.
    let preset = dir.path().join("preset.json");
    std::fs::write(&preset, r#"{"blur": {"sigma_m": 0.9}}"#).unwrap();
    let o = job("crowns", 0).arg("--params").arg(&preset).output().unwrap();
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(
        o.status.code() == Some(1) && err.contains("other crown parameters") && err.contains(".grey.json"),
        "{err}"
    );

    // merge --manifest: every tile's part, and only those.
    let checked = dir.path().join("checked.gpkg");
    let merge = |m: &std::path::Path| {
        let mut c = common::canopus();
        c.arg("merge").arg(&parts).arg("-o").arg(&checked).arg("--manifest").arg(m);
        c.output().unwrap()
    };
    assert!(merge(csv).status.success());
    std::fs::remove_file(parts.join(format!("{}.csv", tiles[5].0))).unwrap();
    let o = merge(csv);
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(
        o.status.code() == Some(1) && err.contains("1 of the manifest's 16 tiles") && err.contains(&tiles[5].0),
        "{err}"
    );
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

/// A tile beside `like` (same size and pixels), its corner moved by `shift` pixels, in `epsg`.
fn tile_beside(like: &std::path::Path, out: &std::path::Path, shift: (f64, f64), epsg: u32) {
    use canopus::geo::{Crs, GeoRef, GeoTransform};
    let r = canopus::io::geotiff::read_raster(like).unwrap();
    let c = r.georef.transform.0;
    let (e, n) = (c[0] + shift.0 * c[1], c[3] + shift.1 * c[5]);
    let g =
        GeoRef::new(GeoTransform([e, c[1], 0.0, n, 0.0, c[5]]), Crs::from_epsg(epsg).unwrap(), r.width(), r.height());
    let px = (0..r.width() * r.height()).map(|i| [0, 1, 2].map(|b| r.bands[b].data[i] as u8)).collect();
    canopus::io::geotiff_write::write_rgb8(out, &canopus::raster::Grid::from_vec(r.width(), r.height(), px), &g)
        .unwrap();
}

/// Every bad region gives exit code 1 and an error naming the file and the problem.
#[test]
fn bad_regions_are_named() {
    let dir = tempfile::tempdir().unwrap();
    let r = TestRegion::new(dir.path(), 100, 2, 2);
    let d = dir.path();
    let (t0, t1) = (&r.tiles[0].1, &r.tiles[1].1);
    let epsg = canopus::io::geotiff::read_raster(t0).unwrap().georef.crs.epsg();
    tile_beside(t0, &d.join("half.tif"), (0.5, 0.0), epsg);
    tile_beside(t0, &d.join("other_crs.tif"), (0.0, 0.0), if epsg == 32617 { 32618 } else { 32617 });
    let csv = |name: &str, rows: &[String]| {
        let p = d.join(name);
        std::fs::write(&p, format!("path,id\n{}\n", rows.join("\n"))).unwrap();
        p
    };
    let row = |p: &std::path::Path, id: &str| format!("{},{id}", p.display());
    let stac_item = |id: &str, href: &str, role: &str| {
        format!(
            r#"{{"type":"Feature","stac_version":"1.0.0","id":"{id}","geometry":null,"properties":{{"datetime":null}},"links":[],"assets":{{"a":{{"href":"{href}","type":"text/plain","roles":["{role}"]}}}}}}"#
        )
    };
    let stac = |name: &str, items: &[String]| {
        let p = d.join(name);
        std::fs::write(&p, format!(r#"{{"type":"FeatureCollection","features":[{}]}}"#, items.join(","))).unwrap();
        p
    };
    let cases: Vec<(std::path::PathBuf, Vec<&str>, &str)> = vec![
        (csv("twice.csv", &[row(t0, "a"), row(t1, "a")]), vec![], "tile id \"a\" appears twice"),
        (csv("empty.csv", &[]), vec![], "lists no tiles"),
        (csv("half.csv", &[row(t0, "a"), row(&d.join("half.tif"), "b")]), vec![], "off the region's pixel grid"),
        (csv("crs.csv", &[row(t0, "a"), row(&d.join("other_crs.tif"), "b")]), vec![], "is in EPSG:"),
        (
            csv("four.csv", &r.tiles.iter().map(|(id, p)| row(p, id)).collect::<Vec<_>>()),
            vec!["--index", "99"],
            "but the manifest has 4 tiles",
        ),
        (
            csv("four_id.csv", &r.tiles.iter().map(|(id, p)| row(p, id)).collect::<Vec<_>>()),
            vec!["--tile", "nope"],
            "no tile with id \"nope\"",
        ),
        (
            stac("no_data.json", &[stac_item("a", "notes.txt", "metadata")]),
            vec![],
            "has no a `data` or image/tiff asset",
        ),
        (stac("remote.json", &[stac_item("a", "https://example.com/a.tif", "data")]), vec![], "is remote"),
        (stac("not_stac.json", &["42".to_string()]), vec![], "not a STAC ItemCollection"),
        (csv("slash.csv", &[row(t0, "a/b")]), vec![], "tile id \"a/b\" cannot name"),
    ];
    for (manifest, extra, expect) in &cases {
        let o = common::canopus()
            .args(["map", "--manifest"])
            .arg(manifest)
            .args(extra)
            .arg("-o")
            .arg(d.join("out"))
            .output()
            .unwrap();
        let err = String::from_utf8_lossy(&o.stderr);
        assert_eq!(o.status.code(), Some(1), "{}: {err}", manifest.display());
        assert!(err.contains(expect), "{}: expected {expect:?} in {err}", manifest.display());
        assert!(!err.contains("panicked"), "{err}");
        let named = manifest.file_name().unwrap().to_str().unwrap();
        assert!(err.contains(named) || err.contains(".tif"), "{} not named: {err}", manifest.display());
    }
    // merge: an empty folder, and parts in two CRSs.
    let empty = d.join("empty_parts");
    std::fs::create_dir_all(&empty).unwrap();
    let o = common::canopus().arg("merge").arg(&empty).arg("-o").arg(d.join("m.gpkg")).output().unwrap();
    assert!(o.status.code() == Some(1) && String::from_utf8_lossy(&o.stderr).contains("no parts"));
    let mixed = d.join("mixed");
    std::fs::create_dir_all(&mixed).unwrap();
    std::fs::write(mixed.join("a.csv"), "easting,northing,epsg\n1,2,32617\n").unwrap();
    std::fs::write(mixed.join("b.csv"), "easting,northing,epsg\n1,2,32618\n").unwrap();
    let o = common::canopus().arg("merge").arg(&mixed).arg("-o").arg(d.join("m.gpkg")).output().unwrap();
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(o.status.code() == Some(1) && err.contains("b.csv") && err.contains("EPSG:32618"), "{err}");
    assert!(!d.join("m.gpkg").exists());
}

/// Real orthophotos cut into 4 x 4 tiles: `canopus map --manifest` (every pass, every tile)
/// and `canopus merge` give the crowns of one `canopus crowns` over the whole image.
#[test]
fn real_orthophotos_cut_into_tiles_give_their_crowns() {
    for rel in ["DeepForest/OSBS_029.tif", "ForestTools/kootenayOrtho.tif"] {
        let Some(ortho) = common::data_file(rel) else { return };
        let dir = tempfile::tempdir().unwrap();
        let tiles = common::region::cut(&ortho, dir.path(), SIDE);
        let csv = dir.path().join("tiles.csv");
        let rows: Vec<String> = tiles.iter().map(|(id, p)| format!("{},{id}", p.display())).collect();
        std::fs::write(&csv, format!("path,id\n{}\n", rows.join("\n"))).unwrap();
        let whole_csv = dir.path().join("whole.csv");
        ok(common::canopus().arg("crowns").arg(&ortho).arg("-o").arg(&whole_csv));
        let whole = read_constellation(&whole_csv).unwrap();
        let parts = dir.path().join("parts");
        ok(common::canopus().args(["map", "--manifest"]).arg(&csv).arg("-o").arg(&parts));
        let region_map = dir.path().join("region.csv");
        ok(common::canopus().arg("merge").arg(&parts).arg("-o").arg(&region_map).arg("--manifest").arg(&csv));
        let region = read_constellation(&region_map).unwrap();
        let px = canopus::io::geotiff::read_raster(&ortho).unwrap().georef.pixel_m;
        let (matched, extra, lost) = compare(&region, &whole, px);
        eprintln!("{rel} in 16 tiles: {matched} of {} within 1 px, {extra} extra, {lost} lost", whole.trees.len());
        assert!(whole.trees.len() >= 40, "{rel}: {} crowns", whole.trees.len());
        assert_eq!((extra, lost), (0, 0), "{rel}");
    }
}
