//! `canopus serve`: the live mode (`canopus::run::live`) on stdin/stdout or a loopback TCP
//! port, for a GN&C loop without ROS.

use std::io::{BufRead, BufReader, Write};
use std::net::TcpListener;
use std::path::PathBuf;

use clap::Args;

use canopus::matching::Prior;
use canopus::run::live::LiveSession;
use canopus::{Error, Result};

use super::localize::load_localizer;
use super::run::RunFileParams;

/// Arguments of `canopus serve`.
#[derive(Debug, Args)]
pub struct ServeArgs {
    /// Map: .csv, .geojson, .gpkg or .idx.
    #[arg(long)]
    pub map: PathBuf,
    /// Prior pose of the first frame E,N[,HEADING]; without it the session starts lost.
    #[arg(long, allow_hyphen_values = true)]
    pub prior: Option<Prior>,
    /// Parameters JSON as for `canopus run --params` (`{"matching": .., "run": ..}`).
    #[arg(long)]
    pub params: Option<PathBuf>,
    /// Listen on this loopback TCP address (e.g. 127.0.0.1:7470; port 0 picks one, printed on
    /// stderr) instead of stdin: each connection's lines are answered on it, one session
    /// across connections.
    #[arg(long)]
    pub listen: Option<String>,
}

/// Runs the command.
pub fn run(a: ServeArgs) -> Result<()> {
    let all: RunFileParams = canopus::params::load(a.params.as_deref())?;
    let loc = load_localizer(&a.map, &all.matching)?;
    let mut session = LiveSession::new(&loc, a.prior.as_ref(), &all.run, &Default::default())?;
    match &a.listen {
        None => serve_lines(&mut session, std::io::stdin().lock(), std::io::stdout().lock(), "stdin")?,
        Some(addr) => serve_tcp(&mut session, addr)?,
    }
    report(&session);
    Ok(())
}

fn serve_lines(s: &mut LiveSession, input: impl BufRead, mut out: impl Write, name: &str) -> Result<()> {
    for line in input.lines() {
        let line = line.map_err(|e| Error::io(name, e))?;
        if let Some(answer) = s.answer(&line) {
            let sent = writeln!(out, "{answer}").and_then(|_| out.flush());
            if sent.is_err() {
                break; // the reader went away
            }
        }
    }
    Ok(())
}

fn serve_tcp(s: &mut LiveSession, addr: &str) -> Result<()> {
    let listener = TcpListener::bind(addr).map_err(|e| Error::param(None, format!("--listen {addr}: {e}")))?;
    let local = listener.local_addr().map_err(|e| Error::io(addr, e))?;
    if !local.ip().is_loopback() {
        return Err(Error::param(None, format!("--listen {addr}: only loopback addresses are served")));
    }
    eprintln!("canopus serve: listening on {local}");
    for conn in listener.incoming() {
        let Ok(conn) = conn else { continue };
        let Ok(reader) = conn.try_clone() else { continue };
        serve_lines(s, BufReader::new(reader), conn, addr)?;
    }
    Ok(())
}

/// Latency figures on stderr.
fn report(s: &LiveSession) {
    let mut l = s.latencies_ms.clone();
    l.sort_by(f64::total_cmp);
    let q = |f: f64| l.get(((l.len() as f64 - 1.0) * f).round() as usize).copied().unwrap_or(f64::NAN);
    eprintln!(
        "canopus serve: {} frames, {} error lines; latency median {:.2} ms, p95 {:.2} ms, max {:.2} ms",
        l.len(),
        s.errors,
        q(0.5),
        q(0.95),
        q(1.0)
    );
}
