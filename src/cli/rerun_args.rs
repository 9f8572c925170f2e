//! `--rerun` / `--rrd FILE`: the flags every subcommand with a Rerun sink shares.

use std::path::PathBuf;

use clap::Args;

use canopus::viz::Recorder;
use canopus::Result;

/// Where to send a Rerun recording (needs the feature `rerun`).
#[derive(Debug, Args, Clone, Default)]
pub struct RerunArgs {
    /// Stream to a Rerun viewer: spawn `rerun` from PATH, or use one already listening on
    /// port 9876 (`pip install rerun-sdk==0.36.3`).
    #[arg(long)]
    pub rerun: bool,
    /// Connect to a running viewer at this URL instead (e.g. rerun+http://host:9876/proxy).
    #[arg(long, value_name = "URL")]
    pub rerun_url: Option<String>,
    /// Record to this .rrd file (open it later with `rerun FILE.rrd`).
    #[arg(long, value_name = "FILE")]
    pub rrd: Option<PathBuf>,
}

impl RerunArgs {
    /// The recorder the flags ask for (`None` without flags); an error if this build has no
    /// Rerun support or the viewer cannot be reached.
    pub fn open(&self) -> Result<Option<Recorder>> {
        let viewer = self.rerun || self.rerun_url.is_some();
        Ok(Some(match (&self.rrd, viewer, &self.rerun_url) {
            (None, false, _) => return Ok(None),
            (Some(f), false, _) => Recorder::save(f)?,
            (None, true, Some(url)) => Recorder::connect(Some(url))?,
            (None, true, None) => Recorder::spawn()?,
            (Some(f), true, _) => Recorder::spawn_and_save(f)?,
        }))
    }
}

/// Finishes the recording (the `.rrd` appears only now, complete) and says where it went.
pub fn finish(rec: Option<Recorder>, a: &RerunArgs) -> Result<()> {
    let Some(rec) = rec else { return Ok(()) };
    rec.finish()?;
    if let Some(f) = &a.rrd {
        eprintln!("rerun: wrote {}", f.display());
    }
    Ok(())
}
