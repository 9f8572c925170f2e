//! The wrong-fix table of global ("lost-in-space") mode, on maps with real structure.
//!
//! (a) Wild-Places V-04: the map is the merged trees of the whole run, the queries are its
//!     frames (levelled, as the reader gives them), every `step`-th one.
//! (b) Synthetic 300 x 300 m maps laid out in clumps and in planted rows at 200-1500
//!     trees/ha (0.3 m map noise), scans of the trees within 20 m from random poses with 30 %
//!     missed and 0, 25 or 50 % of the stems false (at least 8 stems).
//!
//! Each row: trials, right (within 0.5 m and 5 deg), off (0.5-3 m), confident wrong (> 3 m),
//! no fix, and the time per fix. Prints a Markdown table.
//!
//! `cargo run --release --example wrong_fix_table [TRIALS_PER_CELL] [V04_STEP] [RUN_DIR] [ONLY]`
//! (defaults 1000, 1, ../shared/data/WildPlaces/V04; a step of 0 skips (a); `ONLY`, e.g.
//! `clumped-200` or `rows`, runs the synthetic cells whose `layout-density` starts with it).
use std::path::PathBuf;

use canopus::eval::fixes::FixTally;
use canopus::matching::synth::{self, Layout, PointScanParams};
use canopus::matching::{Localizer, MatchParams, Mode};
use canopus::run::{merge, treeloc};
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;

const SIZE_M: f64 = 300.0;
const MARGIN_M: f64 = 20.0;

fn main() -> canopus::Result<()> {
    let mut args = std::env::args().skip(1);
    let trials: usize = args.next().map_or(1000, |a| a.parse().expect("TRIALS_PER_CELL: a number"));
    let step: usize = args.next().map_or(1, |a| a.parse().expect("V04_STEP: a number"));
    let dir = PathBuf::from(args.next().unwrap_or_else(|| "../shared/data/WildPlaces/V04".into()));
    let only = args.next();
    println!("| map | trees/ha | false stems | trials | right | off | wrong | no fix | ms median | ms p95 |");
    println!("|---|---|---|---|---|---|---|---|---|---|");
    if step > 0 {
        let run = treeloc::read_run(&dir)?;
        let map = merge::merge_frames(&run.frames, &merge::MergeParams::default())?;
        let loc = Localizer::new(&map, &MatchParams::default())?;
        let mut t = FixTally::default();
        for f in run.frames.iter().step_by(step) {
            let truth = f.truth.expect("a true pose per frame");
            t.add(&loc.localize_with(&f.stems, None, Mode::Global), &truth);
        }
        row(&format!("V-04 whole run ({} trees)", map.trees.len()), "-", "as detected", &t);
    }
    for layout in [Layout::Clumped, Layout::Rows] {
        for (k, density) in [200.0, 500.0, 1000.0, 1500.0].into_iter().enumerate() {
            if only.as_ref().is_some_and(|o| !format!("{}-{density:.0}", layout.as_str()).starts_with(o.as_str())) {
                continue;
            }
            let mut rng = ChaCha8Rng::seed_from_u64(100 + k as u64 + 10 * layout as u64);
            let w = synth::world_laid_out(layout, [SIZE_M, SIZE_M], density, 0.3, &mut rng);
            let loc = Localizer::new(&w.map, &MatchParams::default())?;
            for false_fraction in [0.0, 0.25, 0.5] {
                let sp = PointScanParams { radius_m: 20.0, false_fraction, ..PointScanParams::default() };
                let t = synthetic_trials(&w, &loc, &sp, trials, &mut rng);
                row(layout.as_str(), &format!("{density:.0}"), &format!("{:.0} %", 100.0 * false_fraction), &t);
            }
        }
    }
    Ok(())
}

fn synthetic_trials(
    w: &synth::PointWorld,
    loc: &Localizer,
    sp: &PointScanParams,
    n: usize,
    rng: &mut ChaCha8Rng,
) -> FixTally {
    let mut t = FixTally::default();
    while t.trials() < n {
        let s = synth::scan(w, synth::random_pose(w, MARGIN_M, rng), sp, rng);
        if s.stems.stems.len() >= 8 {
            t.add(&loc.localize_with(&s.stems, None, Mode::Global), &s.pose);
        }
    }
    t
}

fn row(map: &str, density: &str, false_stems: &str, t: &FixTally) {
    println!(
        "| {map} | {density} | {false_stems} | {} | {} | {} | {} | {} | {:.1} | {:.1} |",
        t.trials(),
        t.right,
        t.off,
        t.wrong,
        t.no_fix,
        t.ms_quantile(0.5),
        t.ms_quantile(0.95)
    );
}
