//! The inspection tool driven through its UI with egui_kittest (headless, no GPU):
//! the green-threshold slider changes the crown count on OSBS_029; a label added by a click is
//! saved and found again after reopening, and so is a radius edited in the side panel (with
//! undo and redo); a loaded cloud gets its stems drawn; the thesis matcher's grid starts and
//! ICP iterates are stepped through and the shown E follows; the Simulation view plays the demo
//! world's run and a run folder written like `canopus run`'s; "Fit parameters to my labels"
//! runs the tuner on OSBS_029's boxes and the app takes its choice; a drag in background mode
//! lays a stroke of background discs that save as `background` rows; a CHM opened runs the
//! CHM pipeline and its fit shows the local-maximum filter's score; a CHM opened beside the
//! orthophoto reaches the canopy classifier of the fit.
#![cfg(feature = "gui")]

mod common;

use std::time::{Duration, Instant};

use canopus::app::state::{AppState, Files, View};
use canopus::app::{CanopusApp, Launch};
use egui::accesskit::Role;
use egui_kittest::kittest::Queryable;
use egui_kittest::Harness;

/// Longest wait for the app's jobs (dev profile, shared machine).
const WAIT: Duration = Duration::from_secs(300);

fn harness(files: Files, view: View) -> Harness<'static, CanopusApp> {
    harness_with(AppState::default(), files, view)
}

fn harness_with(state: AppState, files: Files, view: View) -> Harness<'static, CanopusApp> {
    let app = CanopusApp::new(state, &Launch { files, view: Some(view), screenshot: None });
    Harness::builder().with_size(egui::vec2(1280.0, 800.0)).build_ui_state(|ui, app: &mut CanopusApp| app.ui(ui), app)
}

/// Steps the UI until the shown view has finished computing.
fn settle(h: &mut Harness<'static, CanopusApp>) {
    let t0 = Instant::now();
    h.step();
    while h.state().busy() {
        assert!(t0.elapsed() < WAIT, "the app was still busy after {WAIT:?}: {:?}", h.state().data.log);
        std::thread::sleep(Duration::from_millis(20));
        h.step();
    }
    h.run_steps(3);
    assert!(h.state().data.log.is_empty(), "errors: {:?}", h.state().data.log);
    // Every input must be reachable by name. The harness checks this only when the frames
    // settle, and a busy app may not settle, so the check is run here every time.
    h.check_accessibility();
}

fn valid_crowns(h: &Harness<'static, CanopusApp>) -> usize {
    h.state().data.crowns.as_ref().expect("crowns computed").stages.constellation.trees.len()
}

#[test]
fn green_threshold_slider_changes_the_crown_count() {
    let Some(tif) = common::data_file("DeepForest/OSBS_029.tif") else { return };
    let mut h = harness(Files { ortho: Some(tif), ..Files::default() }, View::Overhead);
    settle(&mut h);
    let before = valid_crowns(&h);
    assert!(before > 0, "no crown on OSBS_029 with the defaults");
    h.get_by_label_contains(&format!("crowns: {before} valid"));
    // Raise the threshold far: less vegetation, fewer crowns.
    h.get_by_role_and_label(Role::Slider, "threshold").set_value_accesskit(45.0);
    settle(&mut h);
    assert_eq!(h.state().state.crowns.green.threshold, 45.0, "the slider did not reach the params");
    let after = valid_crowns(&h);
    assert_ne!(before, after, "moving the green threshold from 13 to 45 left {before} crowns");
    h.get_by_label_contains(&format!("crowns: {after} valid"));
}

#[test]
fn fit_parameters_to_my_labels_runs_from_the_button_and_takes_its_choice() {
    use canopus::app::labels::{save, Label, LabelKind};
    let Some(tif) = common::data_file("DeepForest/OSBS_029.tif") else { return };
    let Some(boxes) = common::data_file("DeepForest/OSBS_029.csv") else { return };
    let georef = canopus::io::geotiff::GeoTiff::open(&tif).unwrap().georef;
    let dir = tempfile::tempdir().unwrap();
    let csv = dir.path().join("crowns.csv");
    let crowns = canopus::eval::crowns::box_discs(&boxes, &georef).unwrap();
    let labels: Vec<Label> =
        crowns.iter().map(|d| Label { kind: LabelKind::Crown, x: d.x, y: d.y, radius_m: d.r }).collect();
    save(&csv, &labels, Some(32617)).unwrap();
    let state = AppState { tune_budget: canopus::app::state::TuneBudget(16), ..AppState::default() };
    let mut h = harness_with(state, Files { ortho: Some(tif), labels: Some(csv), ..Files::default() }, View::Overhead);
    settle(&mut h);
    h.get_by_label("Fit parameters to my labels").click();
    settle(&mut h);
    let tuned = &h.state().data.tune.as_ref().expect("the fit ended").tuned;
    assert_eq!(tuned.trials.len(), 16);
    assert_eq!(h.state().state.crowns, tuned.chosen, "the app did not take the fit's parameters");
    let line = canopus::app::overhead_view::fit_summary(tuned);
    eprintln!("{line}");
    h.get_by_label_contains("held-out F1");
}

#[test]
fn a_chm_opened_runs_the_chm_pipeline_and_its_fit_shows_the_local_maximum_filter() {
    use canopus::app::labels::{save, Label, LabelKind};
    let Some(chm) = common::data_file("ForestTools/kootenayCHM.tif") else { return };
    // Labels: the default CHM crowns of a 40 m square (a mechanism check, not a score).
    let labels: Vec<Label> = common::chm_crowns_in_a_square(&chm)
        .0
        .into_iter()
        .map(|(x, y)| Label { kind: LabelKind::Crown, x, y, radius_m: 1.0 })
        .collect();
    assert!(labels.len() >= 8, "{} labels", labels.len());
    let dir = tempfile::tempdir().unwrap();
    let csv = dir.path().join("tops.csv");
    save(&csv, &labels, Some(26911)).unwrap();
    let state = AppState { tune_budget: canopus::app::state::TuneBudget(20), ..AppState::default() };
    let mut h = harness_with(state, Files { ortho: Some(chm), labels: Some(csv), ..Files::default() }, View::Overhead);
    settle(&mut h);
    assert_eq!(h.state().state.crowns.source, canopus::overhead::Source::Chm);
    assert!(valid_crowns(&h) > 100, "{} crowns on the CHM", valid_crowns(&h));
    h.get_by_label("Fit parameters to my labels").click();
    settle(&mut h);
    let tuned = &h.state().data.tune.as_ref().expect("the fit ended").tuned;
    assert!(tuned.baseline.is_some() && tuned.trials.len() == 20);
    h.get_by_label_contains("local maxima within");
}

#[test]
fn a_chm_opened_beside_the_orthophoto_reaches_the_classifier_of_the_fit() {
    use canopus::app::labels::{save, Label, LabelKind};
    let Some(ortho) = common::data_file("ForestTools/kootenayOrtho.tif") else { return };
    let Some(chm) = common::data_file("ForestTools/kootenayCHM.tif") else { return };
    // Labels: the default CHM crowns of a 40 m square (a mechanism check, not a score).
    let labels: Vec<Label> = common::chm_crowns_in_a_square(&chm)
        .0
        .into_iter()
        .map(|(x, y)| Label { kind: LabelKind::Crown, x, y, radius_m: 1.0 })
        .collect();
    let dir = tempfile::tempdir().unwrap();
    let csv = dir.path().join("tops.csv");
    save(&csv, &labels, Some(26911)).unwrap();
    let state = AppState { tune_budget: canopus::app::state::TuneBudget(16), ..AppState::default() };
    let files = Files { ortho: Some(ortho), height: Some(chm), labels: Some(csv), ..Files::default() };
    let mut h = harness_with(state, files, View::Overhead);
    settle(&mut h);
    let raster = h.state().data.raster.clone().expect("the orthophoto is read");
    assert!(raster.height.is_some() && raster.bands.len() == 3, "the CHM did not come beside the orthophoto");
    h.get_by_label_contains("height beside it: kootenayCHM.tif");
    h.get_by_label("Fit parameters to my labels").click();
    settle(&mut h);
    let tuned = &h.state().data.tune.as_ref().expect("the fit ended").tuned;
    let reads_height = |t: &canopus::eval::tune::Trial| t.params.green.model.as_ref().is_some_and(|m| m.uses_height());
    assert!(tuned.trials.iter().any(reads_height), "no setting of the fit read the height");
}

/// Clicks at `pos` (press and release without movement).
fn click_at(h: &mut Harness<'static, CanopusApp>, pos: egui::Pos2) {
    h.hover_at(pos);
    h.step();
    for pressed in [true, false] {
        h.event(egui::Event::PointerButton {
            pos,
            button: egui::PointerButton::Primary,
            pressed,
            modifiers: egui::Modifiers::NONE,
        });
        h.step();
    }
}

/// Opens `files` in the overhead view, switches label mode on and clicks the plot's centre.
fn label_at_centre(files: &Files) -> Harness<'static, CanopusApp> {
    let mut h = harness(files.clone(), View::Overhead);
    settle(&mut h);
    h.get_by_label("Label mode").click();
    h.run_steps(2);
    assert!(h.state().state.label_mode);
    let rect = h.state().overhead.plot_rect.expect("the overhead plot was drawn");
    click_at(&mut h, rect.center());
    h.run_steps(2);
    h
}

/// Presses at `from`, moves to `to` in `steps` and releases.
fn drag(h: &mut Harness<'static, CanopusApp>, from: egui::Pos2, to: egui::Pos2, steps: usize) {
    let button = |pos, pressed| egui::Event::PointerButton {
        pos,
        button: egui::PointerButton::Primary,
        pressed,
        modifiers: egui::Modifiers::NONE,
    };
    h.hover_at(from);
    h.step();
    h.event(button(from, true));
    h.step();
    for k in 1..=steps {
        h.event(egui::Event::PointerMoved(from + (to - from) * (k as f32 / steps as f32)));
        h.step();
    }
    h.event(button(to, false));
    h.step();
}

#[test]
fn a_background_stroke_lays_discs_along_the_drag_and_saves_them() {
    use canopus::app::labels::LabelKind;
    let Some(tif) = common::data_file("DeepForest/OSBS_029.tif") else { return };
    let dir = tempfile::tempdir().unwrap();
    let csv = dir.path().join("labels.csv");
    let mut h = harness(Files { ortho: Some(tif), labels: Some(csv.clone()), ..Files::default() }, View::Overhead);
    settle(&mut h);
    h.get_by_label("Label mode").click();
    h.get_by_label("background").click();
    h.run_steps(2);
    assert!(h.state().overhead.background, "the background radio did not switch the label kind");
    let rect = h.state().overhead.plot_rect.expect("the overhead plot was drawn");
    let (from, to) = (rect.center(), rect.center() + egui::vec2(rect.width() / 4.0, 0.0));
    drag(&mut h, from, to, 40);
    h.run_steps(2);
    let discs: Vec<_> = h.state().labels.items.iter().filter(|l| l.kind == LabelKind::Background).copied().collect();
    assert!(discs.len() >= 3, "a quarter of the plot's width laid {} background discs", discs.len());
    assert_eq!(discs.len(), h.state().labels.items.len(), "the stroke also made other labels");
    // Along the drag (east), about one radius apart.
    let spacing = overhead_spacing(&discs);
    assert!(discs.windows(2).all(|w| w[1].x > w[0].x), "{discs:?}");
    assert!(spacing >= canopus::app::overhead_view::BACKGROUND_RADIUS_M * 0.99, "spacing {spacing}");
    h.get_by_label("Save labels").click();
    h.run_steps(2);
    let saved = std::fs::read_to_string(&csv).unwrap();
    assert_eq!(saved.lines().filter(|l| l.starts_with("background,")).count(), discs.len(), "{saved}");
}

/// The smallest distance between consecutive discs.
fn overhead_spacing(discs: &[canopus::app::labels::Label]) -> f64 {
    discs.windows(2).map(|w| (w[1].x - w[0].x).hypot(w[1].y - w[0].y)).fold(f64::MAX, f64::min)
}

#[test]
fn a_label_added_by_click_is_saved_and_found_after_reopening() {
    let Some(tif) = common::data_file("DeepForest/OSBS_029.tif") else { return };
    let dir = tempfile::tempdir().unwrap();
    let csv = dir.path().join("labels.csv");
    let files = Files { ortho: Some(tif), labels: Some(csv.clone()), ..Files::default() };
    let mut h = label_at_centre(&files);
    let added = *h.state().labels.items.first().expect("the click added no label");
    h.get_by_label("Save labels").click();
    h.run_steps(2);
    assert!(csv.is_file() && csv.with_extension("geojson").is_file(), "save wrote no CSV + GeoJSON");

    let mut h2 = harness(files, View::Overhead);
    settle(&mut h2);
    let found = &h2.state().labels.items;
    assert_eq!(found.len(), 1, "reopened labels: {found:?}");
    assert!((found[0].x - added.x).abs() < 1e-3 && (found[0].y - added.y).abs() < 1e-3, "{found:?} vs {added:?}");
    h2.get_by_label_contains("vs 1 labels: precision");
}

#[test]
fn a_loaded_cloud_gets_its_stems_drawn() {
    let Some(laz) = common::data_file("TreeLS/pine_plot.laz") else { return };
    let mut h = harness(Files { cloud: Some(laz), ..Files::default() }, View::Lidar);
    settle(&mut h);
    let n = h.state().data.stems.as_ref().expect("stems computed").stages.stems.stems.len();
    assert!(n > 0, "no stem found in pine_plot.laz");
    h.get_by_label_contains(&format!("stems: {n} ("));
    assert!(h.state().lidar.drawn_stems == n, "the top-down plot drew {} of {n} stems", h.state().lidar.drawn_stems);
}

/// "Save Rerun recording" writes what the app shows: the ortho and its crown stages, the cloud
/// and its stems; the pinned viewer CLI reads the entities back.
#[cfg(feature = "rerun")]
#[test]
fn the_app_records_its_stages_for_rerun() {
    let (Some(tif), Some(laz)) =
        (common::data_file("DeepForest/OSBS_029.tif"), common::data_file("TreeLS/pine_plot.laz"))
    else {
        return;
    };
    let mut h = harness(Files { ortho: Some(tif), cloud: Some(laz), ..Files::default() }, View::Overhead);
    settle(&mut h);
    h.state_mut().state.view = View::Lidar;
    settle(&mut h);
    let dir = tempfile::tempdir().unwrap();
    let rrd = dir.path().join("app.rrd");
    let sent = canopus::app::rerun_send::save_recording(&h.state().data, &rrd).expect("recording written");
    assert_eq!(sent, ["ortho", "crowns", "stems"], "what the app sent");
    let Some(rerun) = common::tool("rerun") else { return };
    let out = std::process::Command::new(rerun).args(["rrd", "print"]).arg(&rrd).output().unwrap();
    assert!(out.status.success(), "rerun rrd print: {}", String::from_utf8_lossy(&out.stderr));
    let print = String::from_utf8_lossy(&out.stdout);
    for entity in
        ["/world/ortho", "/world/constellation", "/overhead/binary", "/overhead/crowns", "/robot/scan", "/robot/stems"]
    {
        assert!(print.contains(&format!(" - {entity} - ")), "{entity} not in the app's recording:\n{print}");
    }
}

#[test]
fn a_label_radius_edited_in_the_side_panel_is_undone_saved_and_reopened() {
    let Some(tif) = common::data_file("DeepForest/OSBS_029.tif") else { return };
    let dir = tempfile::tempdir().unwrap();
    let csv = dir.path().join("labels.csv");
    let files = Files { ortho: Some(tif), labels: Some(csv.clone()), ..Files::default() };
    let mut h = label_at_centre(&files);
    let first = *h.state().labels.items.first().expect("the click added no label");
    assert_eq!(h.state().labels.selected, Some(0), "the new label is not selected");
    h.get_by_role_and_label(Role::SpinButton, "radius").set_value_accesskit(2.75);
    h.run_steps(2);
    assert_eq!(h.state().labels.items[0].radius_m, 2.75, "the radius field did not reach the label");
    h.get_by_label_contains("selected crown label");
    // One undo step for the edit: undo gives the old radius back, redo the new one.
    h.key_press_modifiers(egui::Modifiers::COMMAND, egui::Key::Z);
    h.run_steps(2);
    assert_eq!(h.state().labels.items[0].radius_m, first.radius_m, "undo did not restore the radius");
    assert_eq!(h.state().labels.items.len(), 1, "one undo removed more than the radius edit");
    h.key_press_modifiers(egui::Modifiers::COMMAND, egui::Key::Y);
    h.run_steps(2);
    assert_eq!(h.state().labels.items[0].radius_m, 2.75, "redo did not reapply the radius");
    h.get_by_label("Save labels").click();
    h.run_steps(2);

    let mut h2 = harness(files, View::Overhead);
    settle(&mut h2);
    let found = &h2.state().labels.items;
    assert_eq!(found.len(), 1, "reopened labels: {found:?}");
    assert!((found[0].radius_m - 2.75).abs() < 1e-9, "reopened radius {} (wanted 2.75)", found[0].radius_m);
}

#[test]
fn thesis_starts_and_icp_iterates_are_stepped_through() {
    let mut st = AppState::default();
    st.matching.mode = canopus::matching::Mode::Thesis;
    let mut h = harness_with(st, Files::default(), View::Matching);
    settle(&mut h);
    let n = h.state().data.fix.as_ref().and_then(|m| m.grid.as_ref()).map_or(0, |g| g.len());
    assert_eq!(n, 1296, "the thesis grid of the demo pose");
    let best = h.state().steps.shown_error.expect("an iterate is shown");
    let best_start = h.state().steps.shown_start.unwrap();
    h.get_by_label_contains(&format!("E = {best:.3} m"));
    // Next start (by final E): another start is shown.
    h.get_by_label("next >").click();
    h.run_steps(2);
    assert_ne!(h.state().steps.shown_start, Some(best_start), "next > did not change the start");
    // The worst start: a larger final E than the best one, shown in the panel.
    h.get_by_role_and_label(Role::Slider, "start").set_value_accesskit((n - 1) as f64);
    h.run_steps(2);
    let worst = h.state().steps.shown_error.unwrap();
    assert!(worst > best, "worst start E {worst} not above the best {best}");
    h.get_by_label_contains(&format!("E = {worst:.3} m"));
    // Its first iterate (the start pose itself) has another E than its last.
    h.get_by_label("|<").click();
    h.run_steps(2);
    assert_eq!(h.state().steps.iteration, 0);
    let e0 = h.state().steps.shown_error.unwrap();
    assert_ne!(e0, worst, "iterate 0 and the last iterate show the same E");
    h.get_by_label_contains("iterate 0 of");
    h.get_by_label_contains(&format!("E = {e0:.3} m"));
}

#[test]
fn the_matching_views_first_look_at_the_demo_world_is_a_working_fix() {
    let mut h = harness_with(AppState::default(), Files::default(), View::Matching);
    settle(&mut h);
    let m = h.state().data.fix.as_ref().expect("a fix was computed");
    let f = &m.fix;
    assert_eq!(
        f.status,
        canopus::matching::Status::Fix,
        "first look: {:?} ({}), {} of {} matched, fa {:e}, {}",
        f.status,
        f.reason,
        f.matched,
        f.n_stems,
        f.false_alarm.unwrap_or(f64::NAN),
        m.source
    );
    let t = m.truth.expect("the demo pose's truth");
    let err = f.pose().map_or(f64::NAN, |p| p.distance(&t));
    eprintln!("first look: {} of {} matched, fa {:?}, {err:.2} m from the truth", f.matched, f.n_stems, f.false_alarm);
    assert!(err < 3.0, "first-look fix {err:.2} m from the truth (the map's own error is about 2 m)");
    h.get_by_label_contains(&format!("E {:.2}", f.easting.expect("a fix has an easting")));
    assert!(h.query_by_label_contains("NaN").is_none(), "a missing value reads NaN");
}

/// The shown run's playback and the player's frame.
fn shown(h: &Harness<'static, CanopusApp>) -> (canopus::run::playback::Playback, usize) {
    let run = canopus::app::sim_view::shown_run(&h.state().data).expect("a run to play");
    (run.playback.clone(), h.state().player.frame)
}

#[test]
fn the_simulation_view_plays_the_demo_worlds_run() {
    let mut h = harness(Files::default(), View::Simulation);
    settle(&mut h);
    let (pb, frame) = shown(&h);
    assert!(pb.frames.len() > 200, "{} frames", pb.frames.len());
    assert_eq!(frame, pb.frames.len() - 1, "the first look shows the whole run");
    let fixed = pb.frames.iter().filter(|f| f.fix.is_some()).count();
    assert!(fixed * 2 > pb.frames.len(), "{fixed} fixes in {} frames", pb.frames.len());
    let rmse = pb.rmse_m().expect("errors against the truth");
    let dr: Vec<f64> = pb.frames.iter().filter_map(|f| f.dead_reckoning_error_m()).collect();
    let dr_rmse = (dr.iter().map(|e| e * e).sum::<f64>() / dr.len() as f64).sqrt();
    assert!(rmse < 0.7 * dr_rmse, "track RMSE {rmse:.2} m, dead reckoning {dr_rmse:.2} m");
    // The slider moves the player; the side panel shows that frame.
    h.get_by_role_and_label(Role::Slider, "frame").set_value_accesskit(120.0);
    h.run_steps(2);
    assert_eq!(h.state().player.frame, 120);
    let f = &pb.frames[120];
    h.get_by_label_contains(&format!("frame 120: {}, submap {} stems", f.state.as_str(), f.n_submap));
    assert!(!f.submap.is_empty(), "frame 120 draws no submap");
    // Play advances by itself.
    h.get_by_label("Play").click();
    let t0 = Instant::now();
    while h.state().player.frame == 120 && t0.elapsed() < Duration::from_secs(20) {
        std::thread::sleep(Duration::from_millis(30));
        h.step();
    }
    assert!(h.state().player.frame > 120, "Play did not advance the frame");
    // The frame that took the click drew the button before it; the next one reads "Pause".
    h.step();
    h.get_by_label("Pause").click();
    h.step();
    assert!(!h.state().player.playing);
}

#[test]
fn a_run_folder_written_like_canopus_run_is_opened_and_played() {
    let w = canopus::app::demo::generate(3, &canopus::overhead::CrownParams::default()).unwrap();
    let (frames, dr) = canopus::app::sim_view::demo_run_frames(&w, &Default::default()).unwrap();
    let tmp = tempfile::tempdir().unwrap();
    let dir = tmp.path().to_path_buf();
    canopus::run::report::write(&dir, &frames, Some(&dr)).unwrap();
    let mut h = harness(Files { run: Some(dir.clone()), ..Files::default() }, View::Simulation);
    settle(&mut h);
    let run = h.state().data.run.as_ref().expect("the run folder was read");
    assert_eq!(run.source, dir.display().to_string());
    let pb = &run.playback;
    assert_eq!(pb.frames.len(), frames.len());
    let placed =
        |f: &&canopus::run::pipeline::FrameResult| f.fix.status == canopus::matching::Status::Fix || f.pose.is_some();
    let subs: usize = frames.iter().filter(placed).map(|f| f.submap.stems.len()).sum();
    assert_eq!(pb.frames.iter().map(|f| f.submap.len()).sum::<usize>(), subs, "submaps.csv lost stems");
    h.get_by_label_contains(&format!("Run: {}", dir.display()));
    // A broken track.csv is an error naming the file, and the app goes on.
    std::fs::write(dir.join("track.csv"), "frame,state\n0,flying\n").unwrap();
    let mut h = harness(Files { run: Some(dir.clone()), ..Files::default() }, View::Simulation);
    h.step();
    let t0 = Instant::now();
    while h.state().data.log.is_empty() && t0.elapsed() < WAIT {
        std::thread::sleep(Duration::from_millis(20));
        h.step();
    }
    let log = h.state().data.log.join("\n");
    assert!(log.contains("track.csv") && log.contains("unknown state 'flying'"), "{log}");
}
