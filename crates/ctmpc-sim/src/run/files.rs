//! Writing a run as CSV and JSON (streamed to the files).

use std::io::Write;
use std::path::{Path, PathBuf};

use nalgebra::SVector;

use super::own::{write_atomic, Staged};
use super::record::{Outcome, Run, StepRecord};
use crate::SimError;

/// The run as CSV text: one header line, one line per step ([`write_csv`] into a string).
///
/// Columns: `k`, `x1..xN`, `xref1..xrefN`, `u1..uM`, `uref1..urefM`, `nu1..nuP` (actual,
/// measured), `nu_det1..` (deterministic part), `nu_pred1..` (one-step-ahead forecast),
/// `y1..yN` (the state the controller was given), `price` (the actual price of an
/// economic cost, `NaN` without one), `distance`, `error_norm`, `status` (of the horizon
/// problem), `applied` (which input), `fallback`, `iterations`, `kkt_residual`,
/// `contraction_residual`, `step_time_s`, `state_in_box`, `input_in_box`, `faults` (the
/// step's faults joined by `+`, `-` for none), `note`.
pub fn run_csv<const N: usize, const M: usize, const P: usize>(run: &Run<N, M, P>) -> String {
    let mut buf = Vec::new();
    // Writing into a Vec cannot fail.
    let _ = write_csv(run, &mut buf);
    String::from_utf8_lossy(&buf).into_owned()
}

/// Write the run as CSV ([`run_csv`]'s columns) into `w`, line by line (a file writer
/// keeps the memory flat in the number of steps).
///
/// # Errors
/// The writer's I/O errors.
pub fn write_csv<const N: usize, const M: usize, const P: usize, W: Write>(
    run: &Run<N, M, P>,
    w: &mut W,
) -> std::io::Result<()> {
    write_csv_header::<N, M, P, W>(w)?;
    for (i, r) in run.steps.iter().enumerate() {
        write_csv_row(w, r, &run.measured_at(i).unwrap_or(r.state))?;
    }
    Ok(())
}

/// The header line of [`run_csv`].
///
/// # Errors
/// The writer's I/O errors.
pub fn write_csv_header<const N: usize, const M: usize, const P: usize, W: Write>(
    w: &mut W,
) -> std::io::Result<()> {
    write!(w, "k")?;
    for (prefix, n) in [
        ("x", N),
        ("xref", N),
        ("u", M),
        ("uref", M),
        ("nu", P),
        ("nu_det", P),
        ("nu_pred", P),
        ("y", N),
    ] {
        for i in 1..=n {
            write!(w, ",{prefix}{i}")?;
        }
    }
    writeln!(w, ",price,distance,error_norm,status,applied,fallback,iterations,kkt_residual,contraction_residual,step_time_s,state_in_box,input_in_box,faults,note")
}

/// One step's line of [`run_csv`]; `measured` is the state the controller was given.
///
/// # Errors
/// The writer's I/O errors.
pub fn write_csv_row<const N: usize, const M: usize, const P: usize, W: Write>(
    w: &mut W,
    r: &StepRecord<N, M, P>,
    measured: &SVector<f64, N>,
) -> std::io::Result<()> {
    write!(w, "{}", r.k)?;
    let cols = r
        .state
        .iter()
        .chain(r.reference.iter())
        .chain(r.input.iter())
        .chain(r.reference_input.iter())
        .chain(r.disturbance.iter())
        .chain(r.deterministic.iter())
        .chain(r.predicted.iter())
        .chain(measured.iter());
    for v in cols {
        write!(w, ",{v:e}")?;
    }
    write!(
        w,
        ",{:e},{:e},{:e},{},{},{},{},{:e},{:e},{:e},{},{},{},",
        r.price,
        r.distance,
        r.error_norm,
        r.status,
        r.applied.as_str(),
        r.fallback,
        r.iterations,
        r.kkt_residual,
        r.contraction_residual,
        r.step_time,
        r.state_in_box,
        r.input_in_box,
        r.faults,
    )?;
    // The note without the characters that would break the CSV (no copy of it).
    if let Some(note) = r.note.as_deref() {
        for part in note.split([',', '\n', '"']).enumerate() {
            if part.0 > 0 {
                w.write_all(b" ")?;
            }
            w.write_all(part.1.as_bytes())?;
        }
    }
    writeln!(w)
}

/// Write `text` to `path` (its folder created), complete or not at all: through a
/// temporary file renamed into place ([`Staged`]).
///
/// # Errors
/// [`SimError::Io`].
pub fn write_text(path: &Path, text: &str) -> Result<(), SimError> {
    write_atomic(path, text.as_bytes()).map(|_| ())
}

/// `{prefix}` for a run that ended by itself, `{prefix}.interrupted` for one that an
/// interrupt stopped (so the previous complete results under `{prefix}` stay).
pub fn outcome_prefix(prefix: &str, outcome: &Outcome) -> String {
    if outcome.is_interrupted() {
        format!("{prefix}.interrupted")
    } else {
        prefix.to_string()
    }
}

/// The CSV comment line that marks an interrupted record (after its last step).
pub(crate) fn interrupted_mark(outcome: &Outcome) -> Option<String> {
    match outcome {
        Outcome::Interrupted { step } => Some(format!(
            "# interrupted at step {step}: the steps 0..{step} that ran are above\n"
        )),
        _ => None,
    }
}

/// Write `{dir}/{prefix}.csv` and/or `{dir}/{prefix}.json` (`{prefix}.interrupted.*` for
/// an interrupted run, [`outcome_prefix`]), each complete or not at all; returns the files
/// written.
///
/// # Errors
/// [`SimError::Io`], [`SimError::Json`].
pub fn write_run<const N: usize, const M: usize, const P: usize>(
    run: &Run<N, M, P>,
    dir: &Path,
    prefix: &str,
    csv: bool,
    json: bool,
) -> Result<Vec<PathBuf>, SimError> {
    // Streamed to the files: no copy of the record as text in memory (a JSON string of
    // a 1e5-step run is about 100 MB).
    let prefix = outcome_prefix(prefix, &run.outcome);
    let mut out = Vec::new();
    if csv {
        let p = dir.join(format!("{prefix}.csv"));
        let staged = Staged::new(&p)?;
        let mut w = staged.writer()?;
        write_csv(run, &mut w)
            .and_then(|()| match interrupted_mark(&run.outcome) {
                Some(mark) => w.write_all(mark.as_bytes()),
                None => Ok(()),
            })
            .and_then(|()| w.flush())
            .map_err(|e| SimError::io("write", &p, e))?;
        drop(w);
        out.push(staged.commit()?);
    }
    if json {
        let p = dir.join(format!("{prefix}.json"));
        let staged = Staged::new(&p)?;
        let mut w = staged.writer()?;
        serde_json::to_writer_pretty(&mut w, run).map_err(|source| SimError::Json {
            path: p.clone(),
            source,
        })?;
        w.flush().map_err(|e| SimError::io("write", &p, e))?;
        drop(w);
        out.push(staged.commit()?);
    }
    Ok(out)
}

/// Check before any work that `dir` can be created and written: a probe file is written
/// and removed.
///
/// # Errors
/// [`SimError::Io`] naming the folder.
pub fn check_writable(dir: &Path) -> Result<(), SimError> {
    std::fs::create_dir_all(dir).map_err(|e| SimError::io("create directory", dir, e))?;
    let probe = dir.join(".ctmpc-write-check");
    std::fs::write(&probe, b"ok").map_err(|e| SimError::io("write into", dir, e))?;
    let _ = std::fs::remove_file(&probe);
    Ok(())
}

/// Check before any work that the file `path` (a `--results` page) can be written: its
/// folder can be created (not under a regular file) and its temporary name, the longest
/// name the write uses, can be created there (and is removed again).
///
/// # Errors
/// [`SimError::Invalid`] for a path that is a folder or names no file, [`SimError::Io`]
/// naming the path otherwise.
pub fn check_file_writable(path: &Path) -> Result<(), SimError> {
    if path.file_name().is_none() || path.is_dir() {
        return Err(SimError::invalid(
            path.display().to_string(),
            "is a folder or names no file; give the path of a file, e.g. docs/results.md",
        ));
    }
    if let Some(file) = path.ancestors().skip(1).find(|a| a.exists() && !a.is_dir()) {
        return Err(SimError::invalid(
            path.display().to_string(),
            format!(
                "lies under `{}`, which is a regular file, not a folder; give a path in a folder",
                file.display()
            ),
        ));
    }
    let staged = Staged::new(path)?;
    drop(staged.writer()?);
    // Dropped without a commit: the probe is removed, `path` is left as it was.
    drop(staged);
    Ok(())
}
