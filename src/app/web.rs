//! The browser side of the app (wasm32): files arrive as bytes, never as paths.
//!
//! 1. File > Open… shows the browser's file picker (rfd, async); a file dropped on the page is
//!    read through the browser's file API. Both land in the inbox once read.
//! 2. Each frame [`open_received`] hands what arrived to the same readers as the desktop uses,
//!    on bytes (`read_raster_bytes`, `read_cloud_bytes`, the map and label parsers), as jobs.
//! 3. Export > … and "Save labels" offer downloads (CSV / GeoJSON / JSON): a page cannot
//!    write files. GeoPackage and the binary index need SQLite / a file: desktop only.
//! 4. [`eframe::App`] for the web runner; the state persists in the page's local storage.

use std::cell::RefCell;
use std::path::PathBuf;

use egui::DroppedFileHandle;

use super::state::AppState;
use super::{export, labels, CanopusApp};

/// What a received file is opened as.
#[derive(Debug, Clone, Copy, PartialEq)]
enum Want {
    /// Orthophoto, cloud or constellation map, by extension.
    ByExtension,
    StemMap,
    Labels,
    Preset,
}

/// A file read by the browser.
struct Received {
    name: PathBuf,
    want: Want,
    bytes: Result<Vec<u8>, String>,
}

thread_local! {
    /// Files read by the browser, waiting for the next frame (the page has one thread).
    static INBOX: RefCell<Vec<Received>> = const { RefCell::new(Vec::new()) };
}

impl eframe::App for CanopusApp {
    fn ui(&mut self, ui: &mut egui::Ui, _frame: &mut eframe::Frame) {
        CanopusApp::ui(self, ui);
    }
    fn save(&mut self, storage: &mut dyn eframe::Storage) {
        eframe::set_value(storage, eframe::APP_KEY, &self.state);
    }
}

/// Opens the files the browser has finished reading (called once per frame).
pub fn open_received(app: &mut CanopusApp, ctx: &egui::Context) {
    let received = INBOX.with(|q| std::mem::take(&mut *q.borrow_mut()));
    for r in received {
        let name = r.name.display().to_string();
        let msg = match r.bytes.and_then(|b| open_bytes(app, ctx, r.name, r.want, b)) {
            Ok(what) => format!("opened {name} as {what}"),
            Err(e) => e,
        };
        log::info!("canopus: {msg}");
        app.data.log.push(msg);
    }
}

/// Starts the job that parses `bytes`; returns what the file is taken for.
fn open_bytes(
    app: &mut CanopusApp,
    ctx: &egui::Context,
    name: PathBuf,
    want: Want,
    bytes: Vec<u8>,
) -> Result<&'static str, String> {
    let jobs = &mut app.data.jobs;
    let text = |b: Vec<u8>, n: &PathBuf| String::from_utf8(b).map_err(|_| format!("{}: not UTF-8 text", n.display()));
    match want {
        Want::StemMap => {
            jobs.stem_map.start("read stems", ctx, move |_| crate::io::maps::read_stems_bytes(&name, &bytes));
            Ok("stem map")
        }
        Want::Labels => {
            let items = labels::parse(&name, &text(bytes, &name)?).map_err(|e| e.to_string())?;
            app.labels.replace(items);
            Ok("labels")
        }
        Want::Preset => {
            let preset = export::preset_from_text(&name, &text(bytes, &name)?).map_err(|e| e.to_string())?;
            preset.apply(&mut app.state);
            Ok("params preset")
        }
        Want::ByExtension => open_by_extension(app, ctx, name, bytes),
    }
}

/// The web twin of [`super::data::open_by_extension`]: the same readers, on bytes.
fn open_by_extension(
    app: &mut CanopusApp,
    ctx: &egui::Context,
    name: PathBuf,
    bytes: Vec<u8>,
) -> Result<&'static str, String> {
    use crate::run::playback::{Playback, SUBMAPS_CSV, TRACK_CSV};
    let ext = name.extension().and_then(|e| e.to_str()).unwrap_or("").to_ascii_lowercase();
    let file = name.file_name().and_then(|n| n.to_str()).unwrap_or("");
    if file == TRACK_CSV {
        app.state.view = super::state::View::Simulation;
        app.data.jobs.run.start("read run", ctx, move |_| {
            let playback = Playback::parse(&name, &bytes, None)?;
            Ok(super::run_view::ShownRun { playback, source: name.display().to_string() })
        });
        return Ok("run");
    }
    if file == SUBMAPS_CSV {
        app.data.add_submaps(name, bytes);
        return Ok("run submaps");
    }
    let jobs = &mut app.data.jobs;
    match ext.as_str() {
        "tif" | "tiff" => {
            jobs.raster.start("read raster", ctx, move |_| crate::io::geotiff::read_raster_bytes(&name, bytes));
            Ok("orthophoto")
        }
        "las" | "laz" | "ply" | "txt" | "xyz" => {
            let opts = crate::io::cloud::ReadOptions::default();
            jobs.cloud.start("read cloud", ctx, move |_| crate::io::cloud::read_cloud_bytes(&name, bytes, &opts));
            Ok("cloud")
        }
        "geojson" | "json" | "csv" | "gpkg" => {
            jobs.map.start("read map", ctx, move |_| crate::io::maps::read_constellation_bytes(&name, &bytes));
            Ok("constellation map")
        }
        _ => Err(format!("{}: unknown file type (want .tif, .las/.laz, .csv/.geojson)", name.display())),
    }
}

/// Reads dropped files asynchronously (the browser only reads files that way).
pub fn read_dropped(ctx: &egui::Context, files: Vec<DroppedFileHandle>) {
    for f in files {
        let ctx = ctx.clone();
        wasm_bindgen_futures::spawn_local(async move {
            let name = PathBuf::from(f.path());
            let bytes = f.bytes_async().await.map_err(|e| format!("{}: cannot read: {e}", name.display()));
            deliver(&ctx, Received { name, want: Want::ByExtension, bytes });
        });
    }
}

fn deliver(ctx: &egui::Context, r: Received) {
    INBOX.with(|q| q.borrow_mut().push(r));
    ctx.request_repaint();
}

/// Shows the browser's file picker for `exts`; the file is opened when read.
fn pick(ctx: &egui::Context, what: &str, exts: &'static [&'static str], want: Want) {
    let (ctx, dialog) = (ctx.clone(), rfd::AsyncFileDialog::new().add_filter(what, exts));
    wasm_bindgen_futures::spawn_local(async move {
        if let Some(h) = dialog.pick_file().await {
            let bytes = h.read().await;
            deliver(&ctx, Received { name: PathBuf::from(h.file_name()), want, bytes: Ok(bytes) });
        }
    });
}

/// Offers `bytes` as a download named `name` (rfd shows a small dialog with the link).
fn download(ctx: &egui::Context, name: &str, bytes: Vec<u8>) {
    let (ctx, dialog) = (ctx.clone(), rfd::AsyncFileDialog::new().set_file_name(name));
    let name = name.to_string();
    wasm_bindgen_futures::spawn_local(async move {
        if let Some(h) = dialog.save_file().await {
            if let Err(e) = h.write(&bytes).await {
                log::error!("canopus: download of {name} failed: {e}");
            }
            ctx.request_repaint();
        }
    });
}

/// File > Open… entries (the browser's picker).
pub fn open_menu(app: &mut CanopusApp, ui: &mut egui::Ui) {
    let ctx = ui.ctx().clone();
    if ui.button("Open file… (ortho / cloud / map)").clicked() {
        pick(&ctx, "canopus inputs", &["tif", "tiff", "las", "laz", "csv", "geojson"], Want::ByExtension);
    }
    if ui.button("Open stem map…").clicked() {
        pick(&ctx, "stem map", &["csv"], Want::StemMap);
    }
    if ui.button("Open labels…").clicked() {
        pick(&ctx, "labels", &["csv"], Want::Labels);
    }
    if ui.button("Download labels (.csv, .geojson)").clicked() {
        download_labels(app, &ctx);
    }
    if ui.button("Open params preset…").clicked() {
        pick(&ctx, "preset", &["json"], Want::Preset);
    }
    if ui.button("Open run… (track.csv, then submaps.csv)").clicked() {
        pick(&ctx, "run", &["csv"], Want::ByExtension);
    }
    ui.label("files can also be dropped on the page");
}

/// The labels as CSV and GeoJSON downloads (a page has no label file to save to).
pub fn download_labels(app: &mut CanopusApp, ctx: &egui::Context) {
    let epsg = app.label_epsg();
    download(ctx, "labels.csv", labels::csv_text(&app.labels.items).into_bytes());
    download(ctx, "labels.geojson", labels::geojson_text(&app.labels.items, epsg).into_bytes());
    app.labels.dirty = false;
}

/// Export > … entries: downloads of the map and the preset.
pub fn export_menu(app: &mut CanopusApp, ui: &mut egui::Ui) {
    let ctx = ui.ctx().clone();
    let map = app.data.constellation();
    if ui.add_enabled(map.is_some(), egui::Button::new("Constellation map (.csv)")).clicked() {
        if let Some(m) = &map {
            download(&ctx, "constellation.csv", crate::io::maps::constellation_csv(m).into_bytes());
        }
    }
    if ui.add_enabled(map.is_some(), egui::Button::new("Constellation map (.geojson)")).clicked() {
        if let Some(m) = &map {
            match crate::io::geojson::constellation_text(std::path::Path::new("constellation.geojson"), m) {
                Ok(t) => download(&ctx, "constellation.geojson", t.into_bytes()),
                Err(e) => app.data.log.push(e.to_string()),
            }
        }
    }
    if ui.button("Params preset (.json)").clicked() {
        let text = crate::params::to_json(&export::GuiPreset::of(&app.state));
        download(&ctx, "preset.json", text.into_bytes());
    }
    ui.label("GeoPackage and the global index: desktop only");
}

/// The persisted state, without file paths (a page cannot reopen files by name).
pub fn restored_state(storage: Option<&dyn eframe::Storage>) -> AppState {
    let mut st: AppState = storage.and_then(|s| eframe::get_value(s, eframe::APP_KEY)).unwrap_or_default();
    st.files = Default::default();
    st
}
