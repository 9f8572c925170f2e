//! The bad-input table: each row runs one command on a bad or degenerate input made from the
//! committed fixture, and checks its exit code, a phrase of its message (stderr, or stdout
//! for an answer), and that it wrote no output. The same table is in the README ("Bad input"),
//! and a test checks it holds every row.

mod common;

use std::path::Path;

/// One row: a name, the arguments (`@` stands for the work folder), the exit code, a phrase
/// the output must hold, and an output file that must not exist afterwards.
struct Case {
    name: &'static str,
    args: &'static str,
    code: i32,
    says: &'static str,
    leaves_no: Option<&'static str>,
}

const fn case(name: &'static str, args: &'static str, code: i32, says: &'static str) -> Case {
    Case { name, args, code, says, leaves_no: None }
}

const fn writes(name: &'static str, args: &'static str, says: &'static str, out: &'static str) -> Case {
    Case { name, args, code: 1, says, leaves_no: Some(out) }
}

const CASES: &[Case] = &[
    writes("empty TIFF", "crowns @/empty.tif -o @/o1.csv", "TIFF signature not found", "o1.csv"),
    writes("TIFF cut at 8 bytes", "crowns @/cut8.tif -o @/o2.csv", "cut8.tif", "o2.csv"),
    writes("TIFF cut at 200 bytes", "crowns @/cut200.tif -o @/o3.csv", "cut200.tif", "o3.csv"),
    writes("TIFF cut at 3000 bytes", "crowns @/cut3000.tif -o @/o4.csv", "truncated", "o4.csv"),
    writes("TIFF cut at 90 %", "crowns @/cut90.tif -o @/o5.csv", "truncated", "o5.csv"),
    writes("PNG named .tif", "crowns @/png.tif -o @/o6.csv", "TIFF signature not found", "o6.csv"),
    writes("TIFF magic then garbage", "crowns @/junk.tif -o @/o7.csv", "junk.tif", "o7.csv"),
    writes("TIFF without georeference", "crowns @/nogeo.tif -o @/o8.csv", "GeoKeyDirectoryTag", "o8.csv"),
    writes("TIFF in a CRS in feet", "crowns @/epsg2227.tif -o @/o9.csv", "US survey feet", "o9.csv"),
    writes(
        "TIFF in a code outside the EPSG table",
        "crowns @/epsg1.tif -o @/o9b.csv",
        "EPSG:1 is not a CRS",
        "o9b.csv",
    ),
    writes("TIFF declaring 10^12 px", "crowns @/huge.tif -o @/o10.csv", "hostile header", "o10.csv"),
    writes("crowns into an unknown format", "crowns @/in.tif -o @/o11.txt", "unknown map format", "o11.txt"),
    writes(
        "crowns into a missing folder",
        "crowns @/in.tif -o @/no/such/dir/o.csv",
        "No such file",
        "no/such/dir/o.csv",
    ),
    writes("crowns into a path under a file", "crowns @/in.tif -o @/in.tif/o.csv", "Not a directory", "in.tif/o.csv"),
    writes(
        "preset value of the wrong type",
        "crowns @/in.tif -o @/o14.csv --params @/type.json",
        "type.json",
        "o14.csv",
    ),
    writes("preset with an unknown key", "crowns @/in.tif -o @/o15.csv --params @/unknown.json", "gren", "o15.csv"),
    writes("preset that is an array", "crowns @/in.tif -o @/o16.csv --params @/array.json", "array.json", "o16.csv"),
    writes("preset out of range", "crowns @/in.tif -o @/o17.csv --params @/negative.json", "blur.sigma_m", "o17.csv"),
    writes(
        "classifier preset without its model",
        "crowns @/in.tif -o @/o18.csv --params @/nomodel.json",
        "tune crowns",
        "o18.csv",
    ),
    writes(
        "height model off the image's grid",
        "crowns @/in.tif -o @/o19.csv --height @/in.tif",
        "must lie on the image's grid",
        "o19.csv",
    ),
    writes("tuning from three labels", "tune crowns @/in.tif --labels @/few.csv -o @/p1.json", "at least 4", "p1.json"),
    writes(
        "tuning from stem labels",
        "tune crowns @/in.tif --labels @/stemlabels.csv -o @/p2.json",
        "stem labels only",
        "p2.json",
    ),
    writes("empty cloud", "stems @/empty.laz -o @/s1.csv", "empty file", "s1.csv"),
    writes("LAZ cut at 100 bytes", "stems @/cut100.laz -o @/s2.csv", "cut100.laz", "s2.csv"),
    writes("LAZ cut at 2000 bytes", "stems @/cut2000.laz -o @/s3.csv", "cut2000.laz", "s3.csv"),
    writes("LAZ cut at 50 %", "stems @/cut50.laz -o @/s4.csv", "cut50.laz", "s4.csv"),
    writes("LAS declaring 4e9 points", "stems @/huge.las -o @/s5.csv", "4000000000 points", "s5.csv"),
    writes("unknown cloud extension", "stems @/cloud.bin -o @/s6.csv", "not a LAS/LAZ file", "s6.csv"),
    writes("text cloud with a bad number", "stems @/oops.xyz -o @/s7.csv", "oops.xyz", "s7.csv"),
    case("NaN and Inf points only", "stems @/nan.xyz -o @/s8.csv", 0, "2 non-finite dropped"),
    case("1000 copies of one point", "stems @/dup.xyz -o @/s9.csv", 0, "0 stems"),
    writes("output equal to the input cloud", "stems @/in.laz -o @/in.laz", "does not write over its inputs", "never"),
    writes("output equal to the input map", "index @/map.csv -o @/map.csv", "does not write over its inputs", "never"),
    writes("map without easting", "index @/cols.csv -o @/i1.idx", "missing column 'easting'", "i1.idx"),
    writes("map with a NaN cell", "index @/mapnan.csv -o @/i2.idx", "not finite", "i2.idx"),
    writes("index cut in half", "localize --map @/cut.idx --stems @/stems.csv --global", "cut.idx", "never"),
    case("map of one tree", "localize --map @/one.csv --stems @/stems.csv --global", 0, "\"status\":\"no_fix\""),
    case("stems all at one point", "localize --map @/map.csv --stems @/same.csv --global", 0, "\"easting\":null"),
    case("stems file without stems", "localize --map @/map.csv --stems @/nostems.csv --global", 0, "too_few"),
    case("prior that is not a number", "localize --map @/map.csv --stems @/stems.csv --prior a,b", 1, "--prior"),
    case("no prior and no --global", "localize --map @/map.csv --stems @/stems.csv", 1, "no --prior given"),
    case("missing map file", "localize --map @/missing.csv --stems @/stems.csv --global", 1, "No such file"),
    writes(
        "fixes file with no columns",
        "track --fixes @/empty.laz --odometry @/empty.laz -o @/t.csv",
        "missing column",
        "t.csv",
    ),
    writes(
        "run folder that does not exist",
        "run --run @/nowhere --map @/map.csv -o @/runout",
        "trajectory.txt",
        "runout",
    ),
];

/// The work folder: the fixture's orthophoto and scan, the map and stems made from them, and
/// every bad file of the table.
fn work_folder() -> tempfile::TempDir {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    let fixtures = Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/fixtures");
    let tif = std::fs::read(fixtures.join("plot_ortho.tif")).unwrap();
    let laz = std::fs::read(fixtures.join("plot_tls.laz")).unwrap();
    let put = |name: &str, bytes: &[u8]| std::fs::write(d.join(name), bytes).unwrap();
    put("in.tif", &tif);
    put("in.laz", &laz);
    put("empty.tif", b"");
    put("empty.laz", b"");
    for (name, n) in [("cut8.tif", 8), ("cut200.tif", 200), ("cut3000.tif", 3000), ("cut90.tif", tif.len() * 9 / 10)] {
        put(name, &tif[..n]);
    }
    for (name, n) in [("cut100.laz", 100), ("cut2000.laz", 2000), ("cut50.laz", laz.len() / 2)] {
        put(name, &laz[..n]);
    }
    put("png.tif", b"\x89PNG\r\n\x1a\n\0\0\0\rIHDR");
    put("junk.tif", b"II*\0garbage");
    put("cloud.bin", b"\x01\x02\x03\x04");
    put("oops.xyz", b"1 2 3\n1 2 oops\n");
    put("nan.xyz", b"1 2 3\nnan nan nan\ninf 1 1\n");
    put("dup.xyz", "5 5 1.3\n".repeat(1000).as_bytes());
    put("type.json", br#"{"crowns": {"blur": {"sigma_m": "wide"}}}"#);
    put("unknown.json", br#"{"crowns": {"gren": {}}}"#);
    put("array.json", b"[1, 2]");
    put("negative.json", br#"{"crowns": {"blur": {"sigma_m": -0.5}}}"#);
    put("nomodel.json", br#"{"crowns": {"green": {"method": "classifier"}}}"#);
    put("few.csv", b"easting,northing\n1,2\n3,4\n5,6\n");
    put("stemlabels.csv", b"kind,x,y,radius_m\nstem,1,2,0.15\n");
    put("cols.csv", b"a,b\n1,2\n");
    put("mapnan.csv", b"easting,northing\n1,2\nNaN,3\n");
    put("one.csv", b"easting,northing\n404207,3285154\n");
    put("same.csv", format!("x,y\n{}", "1,1\n".repeat(12)).as_bytes());
    put("nostems.csv", b"x,y\n");
    rewrite_tiff_tags(d, &tif);
    run_ok(&["crowns", "@/in.tif", "-o", "@/map.csv"], d);
    run_ok(&["stems", "@/in.laz", "-o", "@/stems.csv"], d);
    run_ok(&["index", "@/map.csv", "-o", "@/map.idx"], d);
    let idx = std::fs::read(d.join("map.idx")).unwrap();
    put("cut.idx", &idx[..idx.len() / 2]);
    put("huge.tif", &common::hostile::tiny_tiff(1_000_000, 1_000_000, false, 1));
    put("huge.las", &common::hostile::tiny_las(4_000_000_000, 0));
    dir
}

/// `nogeo.tif` (the GeoKeyDirectory tag renumbered to an unknown private tag), `epsg2227.tif`
/// (its projected CRS key set to California zone 3 in US survey feet) and `epsg1.tif` (set to
/// a code outside the EPSG table), all from the fixture's bytes.
fn rewrite_tiff_tags(d: &Path, tif: &[u8]) {
    assert_eq!(&tif[..4], b"II*\0", "the fixture is a little-endian TIFF");
    let ifd = u32::from_le_bytes(tif[4..8].try_into().unwrap()) as usize;
    let n = u16::from_le_bytes(tif[ifd..ifd + 2].try_into().unwrap()) as usize;
    let entry = |k: usize| ifd + 2 + 12 * k;
    let tag_at = |k: usize| u16::from_le_bytes(tif[entry(k)..entry(k) + 2].try_into().unwrap());
    let geo = (0..n).find(|&k| tag_at(k) == 34735).expect("GeoKeyDirectoryTag");
    let mut nogeo = tif.to_vec();
    nogeo[entry(geo)..entry(geo) + 2].copy_from_slice(&65000u16.to_le_bytes());
    std::fs::write(d.join("nogeo.tif"), nogeo).unwrap();
    let count = u32::from_le_bytes(tif[entry(geo) + 4..entry(geo) + 8].try_into().unwrap()) as usize;
    let at = u32::from_le_bytes(tif[entry(geo) + 8..entry(geo) + 12].try_into().unwrap()) as usize;
    let keys: Vec<u16> = (0..count).map(|i| u16::from_le_bytes([tif[at + 2 * i], tif[at + 2 * i + 1]])).collect();
    let k = (1..keys.len() / 4).find(|&k| keys[4 * k] == 3072).expect("ProjectedCSTypeGeoKey");
    for code in [2227u16, 1] {
        let mut relabelled = tif.to_vec();
        relabelled[at + 2 * (4 * k + 3)..at + 2 * (4 * k + 3) + 2].copy_from_slice(&code.to_le_bytes());
        std::fs::write(d.join(format!("epsg{code}.tif")), relabelled).unwrap();
    }
}

fn args_in(args: &[&str], d: &Path) -> Vec<String> {
    args.iter().map(|a| a.replace('@', d.to_str().unwrap())).collect()
}

fn run_ok(args: &[&str], d: &Path) {
    let out = common::canopus().args(args_in(args, d)).output().unwrap();
    assert!(out.status.success(), "{args:?}: {}", String::from_utf8_lossy(&out.stderr));
}

#[test]
fn every_bad_input_gets_its_exit_code_and_message_and_writes_nothing() {
    assert!(CASES.len() >= 30, "{} rows", CASES.len());
    let dir = work_folder();
    let d = dir.path();
    let inputs: Vec<(String, Vec<u8>)> =
        ["in.laz", "map.csv", "in.tif"].iter().map(|n| (n.to_string(), std::fs::read(d.join(n)).unwrap())).collect();
    let mut failed = Vec::new();
    for c in CASES {
        let args: Vec<&str> = c.args.split(' ').collect();
        let out = common::canopus().args(args_in(&args, d)).output().unwrap();
        let text = format!("{}{}", String::from_utf8_lossy(&out.stdout), String::from_utf8_lossy(&out.stderr));
        let code_ok = out.status.code() == Some(c.code);
        let said = text.contains(c.says);
        let panicked = text.contains("panicked");
        let left = c.leaves_no.is_some_and(|o| d.join(o).exists());
        if !code_ok || !said || panicked || left {
            failed.push(format!(
                "{}: exit {:?} (want {}), wrote {left}: {}",
                c.name,
                out.status.code(),
                c.code,
                text.trim()
            ));
        }
    }
    for (name, bytes) in &inputs {
        assert_eq!(&std::fs::read(d.join(name)).unwrap(), bytes, "{name} was changed");
    }
    assert!(failed.is_empty(), "{} of {} rows failed:\n{}", failed.len(), CASES.len(), failed.join("\n"));
}

#[test]
fn the_readme_shows_every_row_of_the_table() {
    let readme = std::fs::read_to_string(Path::new(env!("CARGO_MANIFEST_DIR")).join("README.md")).unwrap();
    for c in CASES {
        let args = c.args.replace('@', "DIR").replace('|', "\\|");
        let row = format!("| {} | `canopus {}` | {} | {} |", c.name, args, c.code, c.says);
        assert!(readme.contains(&row), "README.md lacks the row of '{}': {row}", c.name);
    }
}
