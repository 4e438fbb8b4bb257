//! Writing a run as CSV and JSON (streamed to the files).

use std::fs::File;
use std::io::{BufWriter, Write};
use std::path::{Path, PathBuf};

use nalgebra::SVector;

use super::record::{Run, StepRecord};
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

/// A buffered writer of a new file at `path` (its folder created).
pub(crate) fn create(path: &Path) -> Result<BufWriter<File>, SimError> {
    if let Some(dir) = path.parent() {
        if !dir.as_os_str().is_empty() {
            std::fs::create_dir_all(dir).map_err(|e| SimError::io("create directory", dir, e))?;
        }
    }
    File::create(path)
        .map(BufWriter::new)
        .map_err(|e| SimError::io("write", path, e))
}

/// Write `text` to `path`, creating the folder.
///
/// # Errors
/// [`SimError::Io`].
pub fn write_text(path: &Path, text: &str) -> Result<(), SimError> {
    if let Some(dir) = path.parent() {
        if !dir.as_os_str().is_empty() {
            std::fs::create_dir_all(dir).map_err(|e| SimError::io("create directory", dir, e))?;
        }
    }
    std::fs::write(path, text).map_err(|e| SimError::io("write", path, e))
}

/// Write `{dir}/{prefix}.csv` and/or `{dir}/{prefix}.json`; returns the files written.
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
    let mut out = Vec::new();
    if csv {
        let p = dir.join(format!("{prefix}.csv"));
        let mut w = create(&p)?;
        write_csv(run, &mut w)
            .and_then(|()| w.flush())
            .map_err(|e| SimError::io("write", &p, e))?;
        out.push(p);
    }
    if json {
        let p = dir.join(format!("{prefix}.json"));
        let mut w = create(&p)?;
        serde_json::to_writer_pretty(&mut w, run).map_err(|source| SimError::Json {
            path: p.clone(),
            source,
        })?;
        w.flush().map_err(|e| SimError::io("write", &p, e))?;
        out.push(p);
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
