//! Global localization on the revisits of a real run (Wild-Places Venman V-04).
//!
//! Map: the merged trees of the first half of the run; queries: every later frame whose true
//! pose lies within 5 m of a first-half pose. Prints, per mode, how many fixes land within
//! 0.5 m and 5 deg, how many are confident and more than 3 m off, how many say no fix, and the
//! time per fix. Consensus runs with a prior 8 m and 10 deg off, on the 30 stems nearest the
//! robot (`consensus.max_stems`, the default); `consensus-every` runs it on every stem too, for
//! the ratio (slow: seconds per fix). Each mode's times are also given by the frame's stem
//! count (the consensus speed at 200 stems).
//!
//! `radii` compares global mode with and without the stem radii on the revisit frames cut to
//! the 10-24 stems nearest the robot, after the share of true and of chance pairs whose
//! radii agree.
//!
//! `cargo run --release --example wildplaces_revisits [RUN_DIR] [global|consensus|consensus-every|both|trials|mirrored|radii]`
//! (`MATCH_PARAMS='{"consensus":{"max_stems":30}}'` sets matching parameters.)
use std::path::PathBuf;

use canopus::matching::{Localizer, MatchParams, Mode, Prior, Status};
use canopus::run::{merge, treeloc};
use canopus::Pose2;

fn main() -> canopus::Result<()> {
    let mut args = std::env::args().skip(1);
    let dir = PathBuf::from(args.next().unwrap_or_else(|| "../shared/data/WildPlaces/V04".into()));
    let which = args.next().unwrap_or_else(|| "both".into());
    let verbose = std::env::var_os("VERBOSE").is_some();
    let run = treeloc::read_run(&dir)?;
    let half = run.frames.len() / 2;
    let map = merge::merge_frames(&run.frames[..half], &merge::MergeParams::default())?;
    let queries = run.revisits(half..run.frames.len(), 0..half, 5.0);
    println!(
        "{} frames, map of frames 0..{half}: {} trees; {} revisit queries",
        run.frames.len(),
        map.trees.len(),
        queries.len()
    );
    // MATCH_PARAMS: matching parameters as JSON (the `matching` section of a preset).
    let params: MatchParams = match std::env::var("MATCH_PARAMS") {
        Ok(j) => serde_json::from_str(&j).map_err(|e| canopus::Error::Invalid(format!("MATCH_PARAMS: {e}")))?,
        Err(_) => MatchParams::default(),
    };
    let loc = Localizer::new(&map, &params)?;
    let gate = loc.gate_for(params.global.gate_m);
    println!("tree spacing {:.2} m, global gate {gate:.2} m", loc.spacing_m());
    let kd = canopus::matching::kd::TreeIndex::new(map.trees.iter().map(|t| [t.easting, t.northing]).collect());
    let t0 = std::time::Instant::now();
    let _ = loc.global_index();
    println!("index: {} quads in {:.2} s", loc.global_index().keys.len(), t0.elapsed().as_secs_f64());
    let all_stems = {
        let mut p = params.clone();
        p.consensus.max_stems = 0;
        Localizer::new(&map, &p)?
    };
    let modes: Vec<(Mode, &str)> = match which.as_str() {
        "global" => vec![(Mode::Global, "")],
        "trials" | "mirrored" | "radii" => vec![],
        "consensus" => vec![(Mode::Consensus, "")],
        "consensus-every" => vec![(Mode::Consensus, ""), (Mode::Consensus, " (every stem)")],
        _ => vec![(Mode::Global, ""), (Mode::Consensus, ""), (Mode::Consensus, " (every stem)")],
    };
    for (mode, label) in modes {
        let loc = if label.is_empty() { &loc } else { &all_stems };
        let (mut good, mut wrong, mut nofix, mut other) = (0, 0, 0, 0);
        let mut ms = Vec::new();
        let mut by_stems: Vec<(usize, f64)> = Vec::new();
        let mut ratios: Vec<(f64, bool)> = Vec::new();
        for &i in &queries {
            let f = &run.frames[i];
            let truth = f.truth.expect("true pose");
            let prior = (mode != Mode::Global).then(|| {
                let a = i as f64 * 2.399;
                Prior::new(truth.e + 8.0 * a.cos(), truth.n + 8.0 * a.sin(), Some(truth.theta.to_degrees() + 10.0))
            });
            let fix = loc.localize_with(&f.stems, prior.as_ref(), mode);
            ms.push(fix.ms);
            by_stems.push((f.stems.stems.len(), fix.ms));
            let pose = fix.pose().unwrap_or(Pose2::new(f64::NAN, f64::NAN, f64::NAN));
            let d = pose.distance(&truth);
            let h = pose.heading_diff(&truth).to_degrees();
            let ok = fix.status == Status::Fix && d <= 0.5 && h <= 5.0;
            if !ok && verbose {
                let pts: Vec<[f64; 2]> = f.stems.stems.iter().map(|s| [s.x, s.y]).collect();
                let at_truth = canopus::matching::verify::refine(&kd, &pts, truth, gate);
                println!(
                    "  at the truth: {} inliers, refined {:.2} m from it",
                    at_truth.inliers.len(),
                    at_truth.pose.distance(&truth)
                );
                println!(
                    "  frame {i}: {} stems, {} ({}), matched {}, {d:.2} m, {h:.1} deg, fa {:.1e}, runner-up {:.2}, {:.1} ms",
                    fix.n_stems, fix.status.as_str(), fix.reason, fix.matched, fix.false_alarm.unwrap_or(f64::NAN), fix.runner_up_ratio, fix.ms
                );
            }
            if fix.status == Status::Fix {
                ratios.push((fix.runner_up_ratio, ok));
            }
            if fix.status != Status::Fix {
                nofix += 1;
            } else if ok {
                good += 1;
            } else if d > 3.0 {
                wrong += 1;
            } else {
                other += 1;
            }
        }
        ms.sort_by(f64::total_cmp);
        let n = queries.len();
        println!(
            "{mode:?}{label}: {good}/{n} within 0.5 m & 5 deg, {wrong} confident > 3 m off, {other} in between, {nofix} no fix; ms median {:.1}, p95 {:.1}, max {:.1}",
            ms[n / 2], ms[n * 95 / 100], ms[n - 1]
        );
        print_by_stem_count(&by_stems);
        ratios.sort_by(|a, b| a.0.total_cmp(&b.0));
        for q in [0.5, 0.9, 0.95, 0.98] {
            let right = ratios.iter().filter(|r| r.1 && r.0 >= q).count();
            let other = ratios.iter().filter(|r| !r.1 && r.0 >= q).count();
            println!("  fixes with a runner-up ratio >= {q}: {right} right, {other} not");
        }
    }
    if which == "radii" {
        radii_on_sparse_scans(&run, &map, &queries, &params)?;
    }
    if which == "trials" || which == "both" || which == "mirrored" {
        let covered = run.revisits(half..run.frames.len(), 0..half, 40.0);
        let outside: Vec<usize> = if which == "mirrored" {
            Vec::new()
        } else {
            (half..run.frames.len()).filter(|i| !covered.contains(i)).collect()
        };
        let mut fixes = 0;
        let mut ms = Vec::new();
        for &i in &outside {
            let f = loc.localize(&run.frames[i].stems, None);
            if verbose {
                println!(
                    "  outside frame {i}: {} stems, {} ({}), {:.1} ms",
                    f.n_stems,
                    f.status.as_str(),
                    f.reason,
                    f.ms
                );
            }
            ms.push(f.ms);
            fixes += usize::from(f.status == Status::Fix);
        }
        for &i in &queries {
            let stems = canopus::StemMap {
                stems: run.frames[i].stems.stems.iter().map(|s| canopus::Stem { y: -s.y, ..*s }).collect(),
            };
            let f = loc.localize(&stems, None);
            if f.status == Status::Fix {
                let t = run.frames[i].truth.expect("true pose");
                println!(
                    "  mirrored frame {i}: {} stems, fix {:.1} m from the truth, matched {}, fa {:.1e}, runner-up {:.2}",
                    f.n_stems, f.pose().map_or(f64::NAN, |p| p.distance(&t)), f.matched, f.false_alarm.unwrap_or(f64::NAN), f.runner_up_ratio
                );
            }
            ms.push(f.ms);
            fixes += usize::from(f.status == Status::Fix);
        }
        ms.sort_by(f64::total_cmp);
        println!(
            "wrong-by-construction trials: {} outside the map + {} mirrored: {fixes} fixes; ms median {:.1}, max {:.1}",
            outside.len(),
            queries.len(),
            ms[ms.len() / 2],
            ms[ms.len() - 1]
        );
    }
    Ok(())
}

/// The time per fix by the frame's stem count: frames, median and p95 ms per band.
fn print_by_stem_count(by_stems: &[(usize, f64)]) {
    for (lo, hi) in [(0, 120), (120, 180), (180, 250), (250, usize::MAX)] {
        let mut ms: Vec<f64> = by_stems.iter().filter(|x| x.0 >= lo && x.0 < hi).map(|x| x.1).collect();
        if ms.is_empty() {
            continue;
        }
        ms.sort_by(f64::total_cmp);
        let n = ms.len();
        let band = if hi == usize::MAX { format!(">= {lo}") } else { format!("{lo}-{}", hi - 1) };
        println!("  {band} stems: {n} frames, ms median {:.1}, p95 {:.1}", ms[n / 2], ms[n * 95 / 100]);
    }
}

/// The share of pairs whose radii agree (true pairs at the true pose; chance pairs: the tree
/// nearest a point 7 m east and 3 m north of each stem's true place), then global mode with
/// and without the radii on the revisit frames cut to their nearest stems.
fn radii_on_sparse_scans(
    run: &canopus::run::Run,
    map: &canopus::Constellation,
    queries: &[usize],
    params: &MatchParams,
) -> canopus::Result<()> {
    let kd = canopus::matching::kd::TreeIndex::new(map.trees.iter().map(|t| [t.easting, t.northing]).collect());
    let ln_r = |j: usize| map.trees[j].stem_radius_m.unwrap_or(f64::NAN).ln();
    let (mut pairs, mut chance) = (Vec::new(), Vec::new());
    for &i in queries {
        let t = run.frames[i].truth.expect("true pose");
        for s in &run.frames[i].stems.stems {
            let w = t.apply([s.x, s.y]);
            if let Some((j, _)) = kd.nearest_sq(w).filter(|x| x.1 < 0.16) {
                pairs.push(s.radius_m.ln() - ln_r(j));
            }
            if let Some((j, _)) = kd.nearest_sq([w[0] + 7.0, w[1] + 3.0]) {
                chance.push(s.radius_m.ln() - ln_r(j));
            }
        }
    }
    let tol = params.stem_radius.max_ratio.ln();
    let agree = |v: &[f64]| v.iter().filter(|x| x.abs() <= tol).count() as f64 / v.len().max(1) as f64;
    println!(
        "radii within a factor {}: {:.3} of {} true pairs, {:.3} of {} chance pairs",
        params.stem_radius.max_ratio,
        agree(&pairs),
        pairs.len(),
        agree(&chance),
        chance.len()
    );
    let mut off = params.clone();
    off.stem_radius.enabled = false;
    let (with, without) = (Localizer::new(map, params)?, Localizer::new(map, &off)?);
    for k in [10usize, 12, 16, 24] {
        for (name, loc) in [("with radii", &with), ("without", &without)] {
            let mut t = canopus::eval::fixes::FixTally::default();
            for &i in queries {
                let f = &run.frames[i];
                let mut stems = f.stems.clone();
                stems.stems.sort_by(|a, b| a.x.hypot(a.y).total_cmp(&b.x.hypot(b.y)));
                stems.stems.truncate(k);
                t.add(&loc.localize(&stems, None), &f.truth.expect("true pose"));
            }
            println!(
                "{k} nearest stems, {name}: {} right, {} off, {} confident > 3 m off, {} no fix of {}",
                t.right,
                t.off,
                t.wrong,
                t.no_fix,
                queries.len()
            );
        }
    }
    Ok(())
}
