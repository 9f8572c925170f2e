//! Commands never write over one of their own inputs: `canopus stems a.laz -o a.laz` would
//! replace the cloud by a stem table. The output path is compared with every input file.

use std::path::Path;

use canopus::{Error, Result};

use super::Command;

/// The input files and the output files of `c` (none for commands that write folders or
/// print).
fn files_of(c: &Command) -> (Vec<&Path>, Vec<&Path>) {
    let (mut ins, outs): (Vec<&Path>, Vec<&Path>) = match c {
        Command::Chm(a) => (vec![&a.cloud], vec![&a.output]),
        Command::Crowns(a) => (vec![&a.image], vec![&a.output]),
        Command::Stems(a) => {
            (vec![&a.cloud], [Some(a.output.as_path()), a.candidates.as_deref()].into_iter().flatten().collect())
        }
        Command::Ground(a) => {
            ([Some(a.cloud.as_path()), a.model.as_deref()].into_iter().flatten().collect(), vec![&a.output])
        }
        Command::TrainGround(a) => (vec![&a.cloud], vec![&a.output]),
        Command::Index(a) => (vec![&a.map], vec![&a.output]),
        Command::Track(a) => (vec![&a.fixes, &a.odometry], vec![&a.output]),
        Command::Tune(super::tune::TuneArgs { what: super::tune::TuneWhat::Crowns(a) }) => {
            (vec![&a.image, &a.labels], vec![&a.output])
        }
        _ => (Vec::new(), Vec::new()),
    };
    ins.extend(params_of(c));
    (ins, outs)
}

fn params_of(c: &Command) -> Option<&Path> {
    match c {
        Command::Chm(a) => a.params.as_deref(),
        Command::Crowns(a) => a.params.as_deref(),
        Command::Stems(a) => a.params.as_deref(),
        Command::Ground(a) => a.params.as_deref(),
        Command::Index(a) => a.params.as_deref(),
        Command::Track(a) => a.params.as_deref(),
        Command::Tune(super::tune::TuneArgs { what: super::tune::TuneWhat::Crowns(a) }) => a.params.as_deref(),
        _ => None,
    }
}

/// Whether `a` and `b` name the same existing file.
fn same_file(a: &Path, b: &Path) -> bool {
    match (a.canonicalize(), b.canonicalize()) {
        (Ok(x), Ok(y)) => x == y,
        _ => false,
    }
}

/// `Err` naming the output when it is also an input of `c`.
pub fn refuse_overwriting_inputs(c: &Command) -> Result<()> {
    let (ins, outs) = files_of(c);
    for out in outs {
        if let Some(i) = ins.iter().find(|i| same_file(i, out)) {
            return Err(Error::format(
                out,
                format!(
                    "is also the input {}: canopus does not write over its inputs; choose another output",
                    i.display()
                ),
            ));
        }
    }
    Ok(())
}
