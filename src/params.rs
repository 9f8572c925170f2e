//! Loading `...Params` structs from JSON preset files.
//!
//! Every params struct is `#[serde(default, deny_unknown_fields)]`: a preset may set any subset
//! of fields, and a misspelt key is an error naming the file and the key.
//!
//! A command's `--params` file is either that stage's struct alone or a combined preset of
//! the stages (`{"crowns": {...}, "stems": {...}, "matching": {...}}`, as the GUI saves and
//! as `presets/basic.json` holds), of which the command reads its own section
//! ([`load_stage`]).

use std::path::Path;

use serde::de::DeserializeOwned;
use serde::Serialize;

use crate::error::{Error, Result};

/// Reads params of type `T` from a JSON file, or the defaults when `path` is `None`.
pub fn load<T: DeserializeOwned + Default>(path: Option<&Path>) -> Result<T> {
    let Some(path) = path else {
        return Ok(T::default());
    };
    let text = std::fs::read_to_string(path).map_err(|e| Error::io(path, e))?;
    from_json(&text).map_err(|msg| Error::param(Some(path), msg))
}

/// The sections of a combined preset.
pub const PRESET_SECTIONS: [&str; 3] = ["crowns", "stems", "matching"];

/// Reads the params of one stage: the `section` of a combined preset (its defaults when the
/// preset has no such section), or a file of that stage's struct alone; the defaults when
/// `path` is `None`. A file is a combined preset when it is a JSON object whose keys are all
/// [`PRESET_SECTIONS`].
pub fn load_stage<T: DeserializeOwned + Default>(path: Option<&Path>, section: &str) -> Result<T> {
    let Some(path) = path else {
        return Ok(T::default());
    };
    let text = std::fs::read_to_string(path).map_err(|e| Error::io(path, e))?;
    stage_from_json(&text, section).map_err(|msg| Error::param(Some(path), msg))
}

/// [`load_stage`] on JSON text; the error is serde's message, prefixed by the section.
pub fn stage_from_json<T: DeserializeOwned + Default>(text: &str, section: &str) -> std::result::Result<T, String> {
    let value: serde_json::Value = serde_json::from_str(text).map_err(|e| e.to_string())?;
    let combined =
        value.as_object().is_some_and(|o| !o.is_empty() && o.keys().all(|k| PRESET_SECTIONS.contains(&k.as_str())));
    if !combined {
        return serde_json::from_value(value).map_err(|e| e.to_string());
    }
    match value.get(section) {
        Some(v) => serde_json::from_value(v.clone()).map_err(|e| format!("section {section}: {e}")),
        None => Ok(T::default()),
    }
}

/// Parses params from JSON text; the error is serde's message (unknown field, wrong type...).
pub fn from_json<T: DeserializeOwned>(text: &str) -> std::result::Result<T, String> {
    serde_json::from_str(text).map_err(|e| e.to_string())
}

/// Pretty JSON of a params struct (what `canopus params NAME` prints).
pub fn to_json<T: Serialize>(p: &T) -> String {
    serde_json::to_string_pretty(p).expect("params serialize")
}
