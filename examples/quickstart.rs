//! World -> crowns -> stems -> fix, in memory and in seconds: a synthetic 150 m forest (its
//! overhead image georeferenced to 0.3 m) is rendered as a canopy height model, its crowns
//! become the map, four ray-cast scans of a panoramic terrestrial scanner around a pose in
//! the middle become stems, and the stems are matched against the map with a prior 5 m off and
//! without one. Prints both fixes and their distances from the true pose.
//!
//! `cargo run --release --example quickstart`
use canopus::io::geotiff::SampleKind;
use canopus::overhead::Source;
use canopus::sim::render::{render, RenderParams};
use canopus::sim::run::scan_to_cloud;
use canopus::sim::scan::{ScanParams, ScanPattern, Scene};
use canopus::sim::warp::GeorefErrorParams;
use canopus::sim::world::{World, WorldParams};
use canopus::{
    crowns, CrownOptions, CrownParams, Fix, Localizer, MatchParams, Overhead, Pose2, Prior, Raster, Status, Stem,
    StemMap, StemParams,
};

fn main() -> canopus::Result<()> {
    let q = quickstart()?;
    println!("{} map trees, {} stems", q.trees, q.stems);
    for (what, fix, error_m) in
        [("prior 5 m off", &q.with_prior, q.with_prior_error_m), ("no prior", &q.lost, q.lost_error_m)]
    {
        println!("{what}: {} ({:?} mode) {}", fix.status.as_str(), fix.mode, fix.reason);
        if fix.status == Status::Fix {
            let (e, n) = (fix.easting.unwrap_or(f64::NAN), fix.northing.unwrap_or(f64::NAN));
            println!("  at E {e:.2} N {n:.2}, {error_m:.2} m from the truth");
        }
    }
    Ok(())
}

/// The scan stations in the robot's frame, metres.
const STATIONS: [[f64; 2]; 4] = [[0.0, 0.0], [8.0, 0.0], [8.0, 8.0], [0.0, 8.0]];

/// The stems of a panoramic scan from `at` (the robot's frame at `truth`), in that frame.
fn station_stems(world: &World, truth: &Pose2, at: [f64; 2]) -> canopus::Result<Vec<Stem>> {
    let [x, y] = truth.apply(at);
    let pose = Pose2 { e: x, n: y, ..*truth };
    let scanner = ScanParams { pattern: ScanPattern::Panoramic, ..ScanParams::default() };
    let scan = Scene::new(world).scan(pose, 1, &scanner);
    let p = StemParams { sensor: Some([0.0, 0.0, scan.sensor_z_m]), ..StemParams::default() };
    let found = canopus::stems(&scan_to_cloud(&scan), &p)?.stems;
    Ok(found.stems.into_iter().map(|st| Stem { x: st.x + at[0], y: st.y + at[1], ..st }).collect())
}

/// `m` with the stems closer than `tol_m` to an earlier one dropped (a stem seen twice).
fn merged(m: StemMap, tol_m: f64) -> StemMap {
    let mut out: Vec<Stem> = Vec::new();
    for st in m.stems {
        if out.iter().all(|o| (o.x - st.x).hypot(o.y - st.y) >= tol_m) {
            out.push(st);
        }
    }
    StemMap { stems: out }
}

/// What the quickstart found.
pub struct Quickstart {
    /// Trees in the crown map.
    pub trees: usize,
    /// Stems in the scan.
    pub stems: usize,
    /// The fix with a prior 5 m off (consensus mode), and its distance from the truth.
    pub with_prior: Fix,
    pub with_prior_error_m: f64,
    /// The fix without a prior (global mode: a fix, or an honest no fix), and its distance.
    pub lost: Fix,
    pub lost_error_m: f64,
}

/// The chain of the module docs.
pub fn quickstart() -> canopus::Result<Quickstart> {
    // A forest whose overhead image is georeferenced to 0.3 m (a good map).
    let georef_error = GeorefErrorParams { rms_m: 0.3, ..GeorefErrorParams::default() };
    let world = World::generate(&WorldParams { size_m: 150.0, georef_error, ..WorldParams::default() })?;
    // The overhead image: the world's canopy height model, in memory, and its crowns.
    let over = render(&world, &RenderParams::default())?;
    let chm = Raster::from_bands(vec![over.chm], SampleKind::F32, over.georef, "world CHM");
    let chm_params = CrownParams { source: Source::Chm, ..CrownParams::default() };
    let map = crowns(Overhead::Raster(&chm), &chm_params, &CrownOptions::default())?.constellation;
    // The robot's stems: four panoramic scans on an 8 m square, registered to the first
    // (as a survey's stations are), the stems of each in the first scan's frame.
    let truth = Pose2::new(75.0, 75.0, 0.5);
    let stems =
        StemMap { stems: STATIONS.iter().flat_map(|&at| station_stems(&world, &truth, at)).flatten().collect() };
    let stems = merged(stems, 0.5);
    // The fixes.
    let loc = Localizer::new(&map, &MatchParams::default())?;
    let (e, n) = world.to_world(truth.e, truth.n);
    let with_prior = loc.localize(&stems, Some(&Prior::new(e + 4.0, n - 3.0, None)));
    let lost = loc.localize(&stems, None);
    let error = |f: &Fix| f.pose().map_or(f64::NAN, |p| (p.e - e).hypot(p.n - n));
    Ok(Quickstart {
        trees: map.trees.len(),
        stems: stems.stems.len(),
        with_prior_error_m: error(&with_prior),
        with_prior,
        lost_error_m: error(&lost),
        lost,
    })
}
