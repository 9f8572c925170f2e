//! Export for the field: the constellation map (CSV / GeoJSON / GeoPackage, the CLI's writers),
//! the parameters as one preset file, and the global pattern index for the robot.

use std::path::Path;

use serde::{Deserialize, Serialize};

use crate::lidar::StemParams;
use crate::map::Constellation;
use crate::matching::{GlobalIndex, MatchParams};
use crate::overhead::CrownParams;
use crate::{Error, Result};

use super::state::AppState;

/// Every parameter the app tunes, as one preset file (`--params P.json`).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, Default)]
#[serde(default, deny_unknown_fields)]
pub struct GuiPreset {
    pub crowns: CrownParams,
    pub stems: StemParams,
    pub matching: MatchParams,
}

impl GuiPreset {
    /// The preset of the current state.
    pub fn of(st: &AppState) -> GuiPreset {
        GuiPreset { crowns: st.crowns.clone(), stems: st.stems.clone(), matching: st.matching.clone() }
    }
    /// Copies the preset into the state.
    pub fn apply(self, st: &mut AppState) {
        st.crowns = self.crowns;
        st.stems = self.stems;
        st.matching = self.matching;
    }
}

/// Reads a preset: a [`GuiPreset`], or a bare `CrownParams` file (as in presets).
pub fn read_preset(path: &Path) -> Result<GuiPreset> {
    let text = std::fs::read_to_string(path).map_err(|e| Error::io(path, e))?;
    preset_from_text(path, &text)
}

/// Parses preset text as [`read_preset`] does; `path` names it in errors (a file opened in a
/// browser). The stem and matching parameters are checked as the commands check them.
pub fn preset_from_text(path: &Path, text: &str) -> Result<GuiPreset> {
    if let Ok(p) = crate::params::from_json::<GuiPreset>(text) {
        let named = |e: Error| Error::param(Some(path), e.to_string());
        crate::lidar::validate(&p.stems).map_err(named)?;
        p.matching.validate().map_err(named)?;
        return Ok(p);
    }
    let crowns = crate::params::from_json::<CrownParams>(text)
        .map_err(|msg| Error::param(Some(path), format!("neither a GUI preset nor CrownParams: {msg}")))?;
    Ok(GuiPreset { crowns, ..GuiPreset::default() })
}

/// Writes the preset of the state (atomic).
pub fn write_preset(path: &Path, st: &AppState) -> Result<()> {
    crate::io::maps::write_atomic(path, crate::params::to_json(&GuiPreset::of(st)).as_bytes())
}

/// Writes the map in the format of the extension (.csv, .geojson, .gpkg), as `canopus crowns`.
pub fn write_map(path: &Path, map: &Constellation) -> Result<()> {
    crate::io::maps::write_constellation(path, map)
}

/// Builds and saves the global index of `map` (as `canopus index`).
pub fn write_index(path: &Path, map: &Constellation, p: &MatchParams) -> Result<usize> {
    let idx = GlobalIndex::from_map(map, &p.global.index)
        .ok_or_else(|| Error::param(None, format!("{}: the map has no trees to index", path.display())))?;
    idx.save(path)?;
    Ok(idx.quads.len())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_preset_with_a_zero_gate_is_refused_naming_the_file_and_field() {
        let good = crate::params::to_json(&GuiPreset::default());
        assert!(preset_from_text(Path::new("p.json"), &good).is_ok());
        let bad = good.replacen("\"gate_m\": 1.0", "\"gate_m\": 0.0", 1);
        assert_ne!(bad, good, "the preset holds a consensus gate");
        let e = preset_from_text(Path::new("p.json"), &bad).unwrap_err().to_string();
        assert!(e.contains("p.json") && e.contains("gate_m"), "{e}");
    }
}
