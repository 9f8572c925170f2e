//! Menu bar, view tabs, status bar, keyboard shortcuts and drag-and-drop.

#[cfg(not(target_arch = "wasm32"))]
use super::data::open_by_extension;
use super::state::View;
use super::CanopusApp;

/// The top bar: File / Edit / Export menus, the view tabs, the label-mode switch.
pub fn top_bar(app: &mut CanopusApp, ui: &mut egui::Ui) {
    egui::Panel::top("menu").show(ui, |ui| {
        egui::MenuBar::new().ui(ui, |ui| {
            ui.menu_button("File", |ui| file_menu(app, ui));
            ui.menu_button("Edit", |ui| edit_menu(app, ui));
            ui.menu_button("Export", |ui| export_menu(app, ui));
            ui.separator();
            for v in View::ALL {
                ui.selectable_value(&mut app.state.view, v, v.title());
            }
            ui.separator();
            ui.toggle_value(&mut app.state.label_mode, "Label mode")
                .on_hover_text("click: add or select, drag: move, right click: delete, Del: delete selected");
            if ui.button("Save labels").clicked() {
                #[cfg(not(target_arch = "wasm32"))]
                app.save_labels();
                #[cfg(target_arch = "wasm32")]
                super::web::download_labels(app, ui.ctx());
            }
            ui.separator();
            if ui
                .button("Demo world")
                .on_hover_text("generate a small synthetic world in memory and simulate the robot on it")
                .clicked()
            {
                app.state.view = View::Simulation;
            }
        });
    });
}

fn file_menu(app: &mut CanopusApp, ui: &mut egui::Ui) {
    #[cfg(not(target_arch = "wasm32"))]
    super::native::open_menu(app, ui);
    #[cfg(target_arch = "wasm32")]
    super::web::open_menu(app, ui);
    if ui.button("Reload labels").clicked() {
        if let Some(p) = app.state.files.labels.clone() {
            app.reload_labels(p);
        }
    }
    rerun_items(app, ui);
}

/// "Send to Rerun" (spawn or reach a viewer) and "Save Rerun recording": the CLI's recorder.
fn rerun_items(app: &mut CanopusApp, ui: &mut egui::Ui) {
    let hint = if crate::viz::RERUN_ENABLED { "needs the `rerun` viewer on PATH" } else { "built without Rerun" };
    let send = ui.add_enabled(crate::viz::RERUN_ENABLED, egui::Button::new("Send to Rerun"));
    if send.on_hover_text(hint).clicked() {
        let r = super::rerun_send::send_to_viewer(&app.data);
        super::rerun_send::report(&mut app.data, "sent to Rerun", r);
    }
    #[cfg(not(target_arch = "wasm32"))]
    if ui.add_enabled(crate::viz::RERUN_ENABLED, egui::Button::new("Save Rerun recording…")).clicked() {
        if let Some(p) = rfd::FileDialog::new().set_file_name("canopus.rrd").add_filter("rrd", &["rrd"]).save_file() {
            let r = super::rerun_send::save_recording(&app.data, &p);
            super::rerun_send::report(&mut app.data, &format!("recorded {}", p.display()), r);
        }
    }
}

fn edit_menu(app: &mut CanopusApp, ui: &mut egui::Ui) {
    if ui.add_enabled(app.labels.can_undo(), egui::Button::new("Undo (Ctrl+Z)")).clicked() {
        app.labels.undo();
    }
    if ui.add_enabled(app.labels.can_redo(), egui::Button::new("Redo (Ctrl+Y)")).clicked() {
        app.labels.redo();
    }
    super::labels::selected_ui(ui, &mut app.labels);
}

fn export_menu(app: &mut CanopusApp, ui: &mut egui::Ui) {
    #[cfg(not(target_arch = "wasm32"))]
    super::native::export_menu(app, ui);
    #[cfg(target_arch = "wasm32")]
    super::web::export_menu(app, ui);
}

/// Bottom bar: running jobs (progress, cancel), pointer coordinates, the last message.
pub fn status_bar(app: &mut CanopusApp, ui: &mut egui::Ui) {
    egui::Panel::bottom("status").show(ui, |ui| {
        ui.horizontal(|ui| {
            let running: Vec<(String, f32)> =
                app.data.jobs.running().iter().map(|(n, f)| (n.to_string(), *f)).collect();
            for (name, f) in &running {
                ui.add(egui::ProgressBar::new(*f).desired_width(80.0).text(name.as_str()).animate(true));
            }
            if !running.is_empty() && ui.button("Cancel").clicked() {
                app.data.jobs.cancel_all();
            }
            pointer_readout(app, ui);
            if let Some(m) = app.data.log.last() {
                ui.colored_label(egui::Color32::LIGHT_RED, m);
            } else if let Some(m) = &app.data.notice {
                ui.label(m);
            }
        });
    });
}

fn pointer_readout(app: &CanopusApp, ui: &mut egui::Ui) {
    let (p, crs) = match app.state.view {
        View::Overhead => (app.overhead.pointer, app.data.raster.as_ref().map(|r| r.georef.map_crs)),
        View::Lidar => (app.lidar.pointer, app.data.cloud.as_ref().and_then(|c| c.crs)),
        _ => (None, None),
    };
    if let Some((x, y)) = p {
        let crs = crs.map_or("local frame".to_string(), |c| format!("{}, EPSG:{}", c.name(), c.epsg()));
        ui.monospace(format!("E {x:.2}  N {y:.2}  ({crs})"));
    }
}

/// Keyboard shortcuts and dropped files.
pub fn handle_input(app: &mut CanopusApp, ctx: &egui::Context) {
    let (undo, redo, del, dropped) = ctx.input(|i| {
        let cmd = i.modifiers.command;
        (
            cmd && !i.modifiers.shift && i.key_pressed(egui::Key::Z),
            cmd && (i.key_pressed(egui::Key::Y) || (i.modifiers.shift && i.key_pressed(egui::Key::Z))),
            i.key_pressed(egui::Key::Delete),
            i.raw.dropped_files.clone(),
        )
    });
    if undo {
        app.labels.undo();
    }
    if redo {
        app.labels.redo();
    }
    if let (true, Some(i)) = (del && !ctx.egui_wants_keyboard_input(), app.labels.selected) {
        app.labels.delete(i);
    }
    open_dropped(app, ctx, dropped);
}

/// Dropped files: by path on the desktop.
#[cfg(not(target_arch = "wasm32"))]
fn open_dropped(app: &mut CanopusApp, ctx: &egui::Context, dropped: Vec<egui::DroppedFileHandle>) {
    let paths = dropped.iter().map(|f| f.path().to_path_buf()).filter(|p| !p.as_os_str().is_empty());
    for p in paths {
        if let Err(e) = open_by_extension(&mut app.data, &mut app.state, ctx, p) {
            app.data.log.push(e);
        }
    }
}

/// Dropped files: read as bytes in the browser (a page sees no paths).
#[cfg(target_arch = "wasm32")]
fn open_dropped(_app: &mut CanopusApp, ctx: &egui::Context, dropped: Vec<egui::DroppedFileHandle>) {
    if !dropped.is_empty() {
        super::web::read_dropped(ctx, dropped);
    }
}
