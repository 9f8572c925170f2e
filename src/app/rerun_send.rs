//! "Send to Rerun" (File menu): logs what the app holds through the same
//! [`Recorder`] as the CLI's `--rerun` / `--rrd`. Nothing is recomputed.
//!
//! 1. The open orthophoto (`world/ortho`) and its crown stages (`overhead/*`, the constellation).
//! 2. Otherwise a loaded map, or the demo world of the last simulation.
//! 3. The open cloud and its stem stages (`robot/*`), the last fix (`world/robot/fix`,
//!    `world/matching/pairs`), the last simulation's paths, errors and histogram.

use std::path::Path;

use crate::viz::Recorder;
use crate::Result;

use super::data::Data;

/// Spawns a viewer (or connects to the running one) and sends everything; returns what was sent.
pub fn send_to_viewer(data: &Data) -> Result<Vec<&'static str>> {
    let mut rec = Recorder::spawn()?;
    log_all(&mut rec, data)
}

/// Records everything into the `.rrd` file `path`; returns what was written.
pub fn save_recording(data: &Data, path: &Path) -> Result<Vec<&'static str>> {
    let mut rec = Recorder::save(path)?;
    let sent = log_all(&mut rec, data)?;
    rec.finish()?;
    Ok(sent)
}

/// Puts the outcome of a send in the status bar: what was sent, or the error.
pub fn report(data: &mut Data, what: &str, r: Result<Vec<&'static str>>) {
    match r {
        Ok(sent) if sent.is_empty() => data.notice = Some(format!("{what}: nothing loaded yet")),
        Ok(sent) => data.notice = Some(format!("{what}: {}", sent.join(", "))),
        Err(e) => data.log.push(format!("Rerun: {e}")),
    }
}

/// Logs every loaded input and computed output to `rec`.
pub fn log_all(rec: &mut Recorder, data: &Data) -> Result<Vec<&'static str>> {
    let mut sent = log_overhead(rec, data)?;
    if let (Some(cloud), Some(run)) = (&data.cloud, &data.stems) {
        rec.log_stems(cloud, &run.stages)?;
        rec.log_params("stems", &run.params)?;
        sent.push("stems");
    }
    if let Some(m) = &data.fix {
        rec.log_fix(&m.map, &m.stems, &m.fix)?;
        sent.push("fix");
    }
    if let Some(s) = &data.sim {
        rec.log_simulation(&s.world.paths, &s.results, &s.summary)?;
        sent.push("simulation");
    }
    rec.flush()?;
    Ok(sent)
}

/// The overhead part: the ortho with its crowns, else a loaded map, else the demo world.
fn log_overhead(rec: &mut Recorder, data: &Data) -> Result<Vec<&'static str>> {
    let mut sent = Vec::new();
    if let Some(r) = &data.raster {
        rec.log_ortho(r)?;
        sent.push("ortho");
        if let Some(c) = &data.crowns {
            rec.log_crowns(r, &c.stages)?;
            rec.log_params("crowns", &c.params)?;
            sent.push("crowns");
        }
    } else if let Some(w) = data.sim.as_ref().map(|s| &s.world).or(data.demo.as_ref()) {
        rec.log_ortho(&w.ortho)?;
        rec.log_constellation(&w.map)?;
        sent.push("demo world");
    }
    let map_logged = sent.contains(&"crowns") || sent.contains(&"demo world");
    if let Some(m) = data.map.as_ref().filter(|_| !map_logged) {
        rec.log_constellation(m)?;
        sent.push("map");
    }
    Ok(sent)
}
