//! Sliders generated from any `...Params` struct through its serde form.
//!
//! 1. The struct and its `Default` are turned into `serde_json::Value`s.
//! 2. Each object becomes a collapsible group; each number a slider (integer or real) with the
//!    unit taken from the field-name suffix (`_m`, `_m2`, `_deg`, ...), the default shown and a
//!    reset button; each bool a checkbox; each string (an enum) a text field.
//! 3. An edit is written back through `serde_json::from_value`; an invalid value is refused.

use serde::de::DeserializeOwned;
use serde::Serialize;
use serde_json::Value;

/// Suffix -> unit shown after the value.
const UNITS: [(&str, &str); 7] =
    [("_m2", "m²"), ("_m", "m"), ("_deg", "°"), ("_ms", "ms"), ("_px", "px"), ("_ha", "/ha"), ("_s", "s")];

/// Draws the editor for `value`; returns true when the user changed it.
pub fn params_ui<T: Serialize + DeserializeOwned + Default>(ui: &mut egui::Ui, id: &str, value: &mut T) -> bool {
    let (Ok(mut v), Ok(d)) = (serde_json::to_value(&*value), serde_json::to_value(T::default())) else {
        ui.label("(parameters cannot be shown)");
        return false;
    };
    let changed = ui.push_id(id, |ui| object_ui(ui, "", &mut v, &d)).inner;
    if changed {
        match serde_json::from_value::<T>(v) {
            Ok(t) => *value = t,
            Err(e) => {
                ui.colored_label(egui::Color32::RED, format!("refused: {e}"));
                return false;
            }
        }
    }
    changed
}

/// The unit of a field from its name.
pub fn unit_of(name: &str) -> &'static str {
    UNITS.iter().find(|(s, _)| name.ends_with(s)).map_or("", |(_, u)| u)
}

fn object_ui(ui: &mut egui::Ui, path: &str, v: &mut Value, d: &Value) -> bool {
    let Value::Object(map) = v else { return false };
    let mut changed = false;
    for (key, val) in map.iter_mut() {
        let def = d.get(key).unwrap_or(&Value::Null);
        let full = if path.is_empty() { key.clone() } else { format!("{path}.{key}") };
        changed |= field_ui(ui, key, &full, val, def);
    }
    changed
}

fn field_ui(ui: &mut egui::Ui, key: &str, full: &str, v: &mut Value, d: &Value) -> bool {
    match v {
        Value::Object(_) => egui::CollapsingHeader::new(key)
            .id_salt(full)
            .default_open(true)
            .show(ui, |ui| object_ui(ui, full, v, d))
            .body_returned
            .unwrap_or(false),
        Value::Number(_) => number_ui(ui, key, v, d),
        Value::Bool(b) => bool_ui(ui, key, b, d),
        Value::String(s) => string_ui(ui, key, s, d),
        Value::Null => {
            ui.label(format!("{key}: none"));
            false
        }
        Value::Array(_) => {
            ui.label(format!("{key}: {v}"));
            false
        }
    }
}

/// Slider range from the default: `[0, 4 d]` (or symmetric for negative defaults).
fn range_for(d: f64, key: &str) -> (f64, f64) {
    if key.ends_with("_deg") {
        return (0.0, 180.0_f64.max(d.abs() * 2.0));
    }
    let hi = if d.abs() > 0.0 { d.abs() * 4.0 } else { 1.0 };
    let lo = if d < 0.0 { -hi } else { 0.0 };
    (lo, hi)
}

fn number_ui(ui: &mut egui::Ui, key: &str, v: &mut Value, d: &Value) -> bool {
    let is_int = v.is_u64() || v.is_i64();
    let mut x = v.as_f64().unwrap_or(0.0);
    let def = d.as_f64();
    let (lo, hi) = range_for(def.unwrap_or(x), key);
    let mut changed = false;
    ui.horizontal(|ui| {
        let mut s = egui::Slider::new(&mut x, lo..=hi).text(key).clamping(egui::SliderClamping::Never);
        s = if is_int { s.integer() } else { s.max_decimals(3) };
        let unit = unit_of(key);
        if !unit.is_empty() {
            s = s.suffix(format!(" {unit}"));
        }
        changed |= ui.add(s).changed();
        if let Some(def) = def {
            if reset_button(ui, x != def, &format!("{def}")) {
                x = def;
                changed = true;
            }
        }
    });
    if changed {
        *v = to_number(x, is_int, v);
    }
    changed
}

fn to_number(x: f64, is_int: bool, old: &Value) -> Value {
    if is_int && old.is_u64() {
        Value::from(x.round().max(0.0) as u64)
    } else if is_int {
        Value::from(x.round() as i64)
    } else {
        serde_json::Number::from_f64(x).map_or(old.clone(), Value::Number)
    }
}

fn bool_ui(ui: &mut egui::Ui, key: &str, b: &mut bool, d: &Value) -> bool {
    ui.horizontal(|ui| {
        let mut changed = ui.checkbox(b, key).changed();
        if let Some(def) = d.as_bool() {
            if reset_button(ui, *b != def, &def.to_string()) {
                *b = def;
                changed = true;
            }
        }
        changed
    })
    .inner
}

fn string_ui(ui: &mut egui::Ui, key: &str, s: &mut String, d: &Value) -> bool {
    ui.horizontal(|ui| {
        let label = ui.label(key);
        let id = ui.scope_id().with(key);
        let mut buf = ui.data_mut(|m| m.get_temp::<String>(id)).unwrap_or_else(|| s.clone());
        let resp = ui.add(egui::TextEdit::singleline(&mut buf).desired_width(90.0)).labelled_by(label.id);
        let mut changed = false;
        if resp.lost_focus() {
            changed = buf != *s;
            *s = buf;
            ui.data_mut(|m| m.remove::<String>(id));
        } else if resp.has_focus() {
            ui.data_mut(|m| m.insert_temp(id, buf));
        }
        if let Some(def) = d.as_str() {
            if reset_button(ui, s != def, def) {
                *s = def.to_string();
                changed = true;
            }
        }
        changed
    })
    .inner
}

/// A small "reset to default" button, enabled when the value differs; shows the default.
fn reset_button(ui: &mut egui::Ui, differs: bool, default: &str) -> bool {
    ui.add_enabled(differs, egui::Button::new("reset").small())
        .on_hover_text(format!("reset to default {default}"))
        .clicked()
}
