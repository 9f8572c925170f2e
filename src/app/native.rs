//! Native-only pieces: the eframe window (persistence, screenshot exit code) and the file
//! dialogs (rfd), which block and so are not used on the web.

use std::path::PathBuf;
use std::sync::{Arc, Mutex};

use super::data::open_by_extension;
use super::screenshot::Screenshot;
use super::state::AppState;
use super::{export, CanopusApp, Launch};

/// Window size in screenshot mode (and the default window).
const WINDOW: [f32; 2] = [1280.0, 800.0];

impl eframe::App for CanopusApp {
    fn ui(&mut self, ui: &mut egui::Ui, _frame: &mut eframe::Frame) {
        CanopusApp::ui(self, ui);
    }
    fn save(&mut self, storage: &mut dyn eframe::Storage) {
        if self.screenshot.is_none() {
            eframe::set_value(storage, eframe::APP_KEY, &self.state);
        }
    }
}

/// Runs the window until closed; with `launch.screenshot`, until the PNG is written.
pub fn run_native(launch: Launch) -> Result<(), String> {
    let outcome: super::screenshot::Outcome = Arc::new(Mutex::new(None));
    let shot = launch.screenshot.clone();
    let taking_screenshot = shot.is_some();
    let opts = eframe::NativeOptions {
        viewport: egui::ViewportBuilder::default().with_inner_size(WINDOW).with_title("canopus"),
        persist_window: shot.is_none(),
        ..Default::default()
    };
    let out2 = outcome.clone();
    eframe::run_native(
        "canopus",
        opts,
        Box::new(move |cc| {
            // A screenshot starts from defaults so that it shows only what the command line names.
            let persisted = match (&shot, cc.storage) {
                (None, Some(s)) => eframe::get_value::<AppState>(s, eframe::APP_KEY),
                _ => None,
            };
            let mut app = CanopusApp::new(persisted.unwrap_or_default(), &launch);
            app.screenshot = shot.map(|p| Screenshot::new(p, out2));
            Ok(Box::new(app))
        }),
    )
    .map_err(|e| format!("cannot open the window: {e}"))?;
    if taking_screenshot {
        let r = outcome.lock().map_err(|_| "screenshot state poisoned".to_string())?.clone();
        return r.unwrap_or_else(|| Err("the window closed before the screenshot was taken".into()));
    }
    Ok(())
}

/// File > Open… entries (native dialog).
pub fn open_menu(app: &mut CanopusApp, ui: &mut egui::Ui) {
    let ctx = ui.ctx().clone();
    if ui.button("Open file… (ortho / cloud / map)").clicked() {
        let pick = rfd::FileDialog::new()
            .add_filter("canopus inputs", &["tif", "tiff", "las", "laz", "csv", "geojson", "gpkg"])
            .pick_file();
        if let Some(p) = pick {
            if let Err(e) = open_by_extension(&mut app.data, &mut app.state, &ctx, p) {
                app.data.log.push(e);
            }
        }
    }
    let beside = ui
        .add_enabled(app.state.files.ortho.is_some(), egui::Button::new("Open CHM beside the orthophoto…"))
        .on_hover_text(
            "a canopy height model on the orthophoto's grid: the canopy classifier then reads each pixel's height",
        );
    if beside.clicked() {
        let pick = rfd::FileDialog::new().add_filter("GeoTIFF", &["tif", "tiff"]).pick_file();
        if let (Some(h), Some(o)) = (pick, app.state.files.ortho.clone()) {
            app.data.open_ortho(&ctx, &o, Some(&h));
            app.state.files.height = Some(h);
        }
    }
    if ui.button("Open run folder… (track.csv, submaps.csv)").clicked() {
        if let Some(p) = rfd::FileDialog::new().pick_folder() {
            app.data.open_run(&ctx, &p);
            app.state.files.run = Some(p);
            app.state.view = super::state::View::Simulation;
        }
    }
    if ui.button("Open stem map…").clicked() {
        if let Some(p) = rfd::FileDialog::new().add_filter("stem map", &["csv"]).pick_file() {
            app.data.open_stem_map(&ctx, &p);
            app.state.files.stems = Some(p);
        }
    }
    if ui.button("Open labels…").clicked() {
        if let Some(p) = rfd::FileDialog::new().add_filter("labels", &["csv"]).pick_file() {
            app.state.files.labels = Some(p.clone());
            app.reload_labels(p);
        }
    }
    if ui.button("Save labels as…").clicked() {
        if let Some(p) = save_dialog("labels.csv", "csv") {
            app.state.files.labels = Some(p);
            app.save_labels();
        }
    }
    if ui.button("Open params preset…").clicked() {
        if let Some(p) = rfd::FileDialog::new().add_filter("preset", &["json"]).pick_file() {
            match export::read_preset(&p) {
                Ok(pr) => pr.apply(&mut app.state),
                Err(e) => app.data.log.push(e.to_string()),
            }
        }
    }
}

fn save_dialog(name: &str, ext: &str) -> Option<PathBuf> {
    rfd::FileDialog::new().set_file_name(name).add_filter(ext, &[ext]).save_file()
}

/// Export > … entries.
pub fn export_menu(app: &mut CanopusApp, ui: &mut egui::Ui) {
    let map = app.data.constellation();
    if ui.add_enabled(map.is_some(), egui::Button::new("Constellation map (.gpkg/.geojson/.csv)…")).clicked() {
        if let (Some(m), Some(p)) = (&map, save_dialog("constellation.gpkg", "gpkg")) {
            report(app, export::write_map(&p, m).map(|_| format!("wrote {}", p.display())));
        }
    }
    if ui.button("Params preset (.json)…").clicked() {
        if let Some(p) = save_dialog("preset.json", "json") {
            report(app, export::write_preset(&p, &app.state).map(|_| format!("wrote {}", p.display())));
        }
    }
    if ui.add_enabled(map.is_some(), egui::Button::new("Global index for the robot (.idx)…")).clicked() {
        if let (Some(m), Some(p)) = (&map, save_dialog("map.idx", "idx")) {
            let r = export::write_index(&p, m, &app.state.matching);
            report(app, r.map(|q| format!("wrote {} ({q} patterns)", p.display())));
        }
    }
}

fn report(app: &mut CanopusApp, r: crate::Result<String>) {
    app.data.log.push(match r {
        Ok(m) => m,
        Err(e) => e.to_string(),
    });
}
