//! Runs whose memory does not grow with `T`: the record streamed to disk as it comes.
//!
//! [`StreamSink`] is a [`RecordSink`] that writes each step's CSV line and JSON record
//! while the loop runs (the same columns and the same JSON document as
//! [`crate::run::files::write_run`] writes from a whole [`Run`]; the measured states and the
//! forecasts, which the JSON document holds after the steps, are spooled to hidden files
//! next to it and copied in at the end), and keeps for the plots only a bounded
//! selection of the steps ([`Thinned`]). The figures of the run ([`crate::Summary`],
//! [`crate::TheoryCheck`], the realised cost) are tallied on the way by
//! [`crate::Prepared::run_into`].
//!
//! Scenarios choose it with `[output] record = "stream"`, or `"auto"` (the default)
//! for runs of more than [`STREAM_ABOVE`] steps.

use std::fs::File;
use std::io::{BufWriter, Write};
use std::path::{Path, PathBuf};

use nalgebra::SVector;
use serde::Serialize;

use super::files::{interrupted_mark, outcome_prefix, write_csv_header, write_csv_row};
use super::own::Staged;
use super::record::{Outcome, Run, RunEnd, RunHeader, StepRecord};
use super::sink::RecordSink;
use crate::SimError;

pub use crate::scenario::STREAM_ABOVE;

/// The records [`Thinned`] may hold at most (2048 buckets of the Lotka-Volterra
/// example's 22 records; fewer buckets for a plant with more series).
const THIN_RECORDS: usize = 2048 * 22;

/// The buckets of [`Thinned`]: the largest power of two, between 256 and 2048, of buckets
/// of `records` records within [`THIN_RECORDS`].
fn thin_buckets(records: usize) -> usize {
    let fit = THIN_RECORDS / records.max(1);
    let mut b = 2048;
    while b > 256 && b > fit {
        b /= 2;
    }
    b
}

/// The steps of a run kept for its plots, in memory bounded independently of `T`.
///
/// The steps are grouped into buckets of `w` consecutive steps (`w` a power of two, at
/// most `B` buckets: when they are full, neighbours are merged and `w` doubles). A
/// bucket keeps at most `2 S + 2` records (`S` plotted series: 10 for the
/// Lotka-Volterra example, 15 for the quadruple tank), and `B` is the largest power of
/// two from 256 to 2048 with `B (2 S + 2) <= 45056` (2048 for the Lotka-Volterra
/// example, 1024 for the quadruple tank). A bucket keeps, for every plotted series (each state and reference
/// component, input, disturbance, its forecast and its deterministic part, the distance
/// and the error), the step of its least value (the first of equals) and of its largest
/// value (the last of equals), its first fallback step and its first step with a NaN
/// value; the first and the last step of the run are always kept. So every series keeps
/// its least and largest value over every bucket (and over the run), in `x` order, and
/// a run of up to `2 B` steps (buckets of one or two steps) keeps every step.
#[derive(Debug, Clone)]
pub struct Thinned<const N: usize, const M: usize, const P: usize> {
    width: usize,
    /// Records of the closed buckets, in step order.
    kept: Vec<StepRecord<N, M, P>>,
    /// Where each closed bucket starts in `kept`.
    starts: Vec<usize>,
    open: Selection<N, M, P>,
    in_open: usize,
    first: Option<StepRecord<N, M, P>>,
    last: Option<StepRecord<N, M, P>>,
}

impl<const N: usize, const M: usize, const P: usize> Default for Thinned<N, M, P> {
    fn default() -> Self {
        Self {
            width: 1,
            kept: Vec::new(),
            starts: Vec::new(),
            open: Selection::default(),
            in_open: 0,
            first: None,
            last: None,
        }
    }
}

/// The plotted series of a record, in a fixed order.
fn series<const N: usize, const M: usize, const P: usize>(
    r: &StepRecord<N, M, P>,
) -> impl Iterator<Item = f64> + '_ {
    r.state
        .iter()
        .chain(r.reference.iter())
        .chain(r.input.iter())
        .chain(r.disturbance.iter())
        .chain(r.predicted.iter())
        .chain(r.deterministic.iter())
        .copied()
        .chain([r.distance, r.error_norm])
}

/// The records one bucket keeps ([`Thinned`]).
#[derive(Debug, Clone)]
struct Selection<const N: usize, const M: usize, const P: usize> {
    /// Per series: the step of its least value, then of its largest.
    extremes: Vec<Option<(f64, StepRecord<N, M, P>)>>,
    fallback: Option<StepRecord<N, M, P>>,
    nan: Option<StepRecord<N, M, P>>,
}

impl<const N: usize, const M: usize, const P: usize> Default for Selection<N, M, P> {
    fn default() -> Self {
        Self {
            extremes: vec![None; 2 * (2 * N + M + 3 * P + 2)],
            fallback: None,
            nan: None,
        }
    }
}

impl<const N: usize, const M: usize, const P: usize> Selection<N, M, P> {
    fn push(&mut self, r: &StepRecord<N, M, P>) {
        if r.fallback && self.fallback.is_none() {
            self.fallback = Some(r.clone());
        }
        for (s, v) in series(r).enumerate() {
            if v.is_nan() {
                if self.nan.is_none() {
                    self.nan = Some(r.clone());
                }
                continue;
            }
            if self.extremes[2 * s].as_ref().is_none_or(|(lo, _)| v < *lo) {
                self.extremes[2 * s] = Some((v, r.clone()));
            }
            if self.extremes[2 * s + 1]
                .as_ref()
                .is_none_or(|(hi, _)| v >= *hi)
            {
                self.extremes[2 * s + 1] = Some((v, r.clone()));
            }
        }
    }

    /// Move the kept records, each once and in step order, onto `out`; the selection is
    /// empty afterwards.
    fn drain_into(&mut self, out: &mut Vec<StepRecord<N, M, P>>) {
        let start = out.len();
        out.extend(
            self.extremes
                .iter_mut()
                .filter_map(|e| e.take().map(|(_, r)| r)),
        );
        out.extend(self.fallback.take());
        out.extend(self.nan.take());
        out[start..].sort_unstable_by_key(|r| r.k);
        dedup_tail(out, start);
    }
}

/// Remove repeated steps (equal `k`, adjacent) from `out[start..]`, in place.
fn dedup_tail<const N: usize, const M: usize, const P: usize>(
    out: &mut Vec<StepRecord<N, M, P>>,
    start: usize,
) {
    let mut kept = start;
    for i in start..out.len() {
        if kept > start && out[kept - 1].k == out[i].k {
            continue;
        }
        out.swap(kept, i);
        kept += 1;
    }
    out.truncate(kept);
}

impl<const N: usize, const M: usize, const P: usize> Thinned<N, M, P> {
    /// Add the next step.
    pub fn push(&mut self, r: &StepRecord<N, M, P>) {
        if self.first.is_none() {
            self.first = Some(r.clone());
        }
        self.last = Some(r.clone());
        self.open.push(r);
        self.in_open += 1;
        if self.in_open == self.width {
            self.close();
        }
    }

    fn close(&mut self) {
        if self.in_open == 0 {
            return;
        }
        self.starts.push(self.kept.len());
        self.open.drain_into(&mut self.kept);
        self.in_open = 0;
        if self.starts.len() == thin_buckets(self.open.extremes.len() + 2) {
            self.merge();
        }
    }

    /// Merge neighbouring buckets: the extremes over two buckets are among the extremes
    /// of each.
    fn merge(&mut self) {
        let old = std::mem::take(&mut self.kept);
        let old_starts = std::mem::take(&mut self.starts);
        let mut selection = Selection::default();
        for i in (0..old_starts.len()).step_by(2) {
            let to = old_starts.get(i + 2).copied().unwrap_or(old.len());
            old[old_starts[i]..to]
                .iter()
                .for_each(|r| selection.push(r));
            self.starts.push(self.kept.len());
            selection.drain_into(&mut self.kept);
        }
        self.width *= 2;
    }

    /// The kept steps in step order (the first and the last step of the run included).
    pub fn into_steps(mut self) -> Vec<StepRecord<N, M, P>> {
        self.close();
        let mut steps = self.kept;
        steps.extend(self.first);
        steps.extend(self.last);
        steps.sort_by_key(|r| r.k);
        steps.dedup_by_key(|r| r.k);
        steps
    }

    /// The steps per bucket now (a power of two).
    pub fn width(&self) -> usize {
        self.width
    }

    /// The records held now (at most `B` buckets of `2 S + 2` records, `S` the plotted
    /// series, plus the first and last step: at most 45058).
    pub fn held(&self) -> usize {
        self.kept.len()
            + self.open.extremes.iter().flatten().count()
            + usize::from(self.open.fallback.is_some())
            + usize::from(self.open.nan.is_some())
    }
}

/// The head of the JSON document of a run (the fields of [`Run`] before `steps`).
#[derive(Serialize)]
struct JsonHead<'a, const M: usize> {
    scenario: &'a str,
    controller: &'a str,
    plant: &'a str,
    distance_measure: &'a str,
    forecast_model: ctmpc_model::ForecastModel,
    horizon: usize,
    input_lo: &'a SVector<f64, M>,
    input_hi: &'a SVector<f64, M>,
    state_labels: &'a [String],
}

/// The tail of the JSON document of a run (the fields of [`Run`] after `forecasts`).
#[derive(Serialize)]
struct JsonTail<'a, const N: usize> {
    final_state: &'a SVector<f64, N>,
    final_state_in_box: bool,
    final_reference: &'a SVector<f64, N>,
    #[serde(with = "crate::nan_null")]
    final_distance: f64,
    outcome: &'a Outcome,
}

/// A file being written under its temporary name ([`Staged`]), with its final path for
/// errors; dropped without [`Out::commit`], the temporary file goes.
#[derive(Debug)]
struct Out {
    path: PathBuf,
    w: BufWriter<File>,
    staged: Staged,
}

impl Out {
    fn create(path: PathBuf) -> Result<Self, SimError> {
        let staged = Staged::new(&path)?;
        Ok(Self {
            w: staged.writer()?,
            staged,
            path,
        })
    }

    /// Flush and rename into place as `{dir}/{prefix}.{ext}` (`prefix` as
    /// [`outcome_prefix`] gives it).
    fn commit(mut self, dir: &Path, prefix: &str, ext: &str) -> Result<PathBuf, SimError> {
        self.w.flush().map_err(|e| self.io(e))?;
        drop(self.w);
        self.staged.commit_as(&dir.join(format!("{prefix}.{ext}")))
    }

    fn io(&self, e: std::io::Error) -> SimError {
        SimError::io("write", &self.path, e)
    }

    fn json<T: Serialize + ?Sized>(&mut self, v: &T) -> Result<(), SimError> {
        serde_json::to_writer(&mut self.w, v).map_err(|source| SimError::Json {
            path: self.path.clone(),
            source,
        })
    }

    fn bytes(&mut self, b: &[u8]) -> Result<(), SimError> {
        self.w.write_all(b).map_err(|e| self.io(e))
    }
}

/// The JSON document streamed: the steps into the file, the measured states and the
/// forecasts into hidden spool files beside it.
#[derive(Debug)]
struct JsonStream {
    file: Out,
    measured: Out,
    forecasts: Out,
    steps: usize,
    measured_count: usize,
    forecast_count: usize,
}

/// A [`RecordSink`] that writes the record to `{dir}/{prefix}.csv` and
/// `{dir}/{prefix}.json` during the run and keeps a [`Thinned`] selection for the plots.
#[derive(Debug)]
pub struct StreamSink<const N: usize, const M: usize, const P: usize> {
    dir: PathBuf,
    prefix: String,
    csv_wanted: bool,
    json_wanted: bool,
    csv: Option<Out>,
    json: Option<JsonStream>,
    thinned: Thinned<N, M, P>,
    header: Option<RunHeader<N, M>>,
    end: Option<RunEnd<N>>,
    files: Vec<PathBuf>,
}

impl<const N: usize, const M: usize, const P: usize> StreamSink<N, M, P> {
    /// A sink writing `{dir}/{prefix}.csv` (with `csv`) and `{dir}/{prefix}.json` (with
    /// `json`); the files are created at the run's start.
    pub fn new(dir: &Path, prefix: &str, csv: bool, json: bool) -> Self {
        Self {
            dir: dir.to_path_buf(),
            prefix: prefix.to_string(),
            csv_wanted: csv,
            json_wanted: json,
            csv: None,
            json: None,
            thinned: Thinned::default(),
            header: None,
            end: None,
            files: Vec::new(),
        }
    }

    /// The files written, and the run with the steps kept for its plots
    /// ([`Thinned`]; `measured` and `forecasts` empty); `None` before the run has ended.
    pub fn into_parts(mut self) -> Option<(Run<N, M, P>, Vec<PathBuf>)> {
        let (h, e) = (self.header.take()?, self.end.take()?);
        let thinned = std::mem::take(&mut self.thinned);
        let files = std::mem::take(&mut self.files);
        Some((
            Run::from_parts(h, thinned.into_steps(), Vec::new(), Vec::new(), e),
            files,
        ))
    }

    /// A spool file beside the JSON document (a temporary file, never committed: it goes
    /// when dropped).
    fn spool(&self, what: &str) -> Result<Out, SimError> {
        Out::create(self.dir.join(format!("{}.{what}", self.prefix)))
    }
}

impl<const N: usize, const M: usize, const P: usize> RecordSink<N, M, P> for StreamSink<N, M, P> {
    fn begin(&mut self, h: &RunHeader<N, M>) -> Result<(), SimError> {
        self.header = Some(h.clone());
        if self.csv_wanted {
            let mut out = Out::create(self.dir.join(format!("{}.csv", self.prefix)))?;
            write_csv_header::<N, M, P, _>(&mut out.w).map_err(|e| out.io(e))?;
            self.csv = Some(out);
        }
        if self.json_wanted {
            let mut file = Out::create(self.dir.join(format!("{}.json", self.prefix)))?;
            let head = serde_json::to_vec(&JsonHead {
                scenario: &h.scenario,
                controller: &h.controller,
                plant: &h.plant,
                distance_measure: &h.distance_measure,
                forecast_model: h.forecast_model,
                horizon: h.horizon,
                input_lo: &h.input_lo,
                input_hi: &h.input_hi,
                state_labels: &h.state_labels,
            })
            .map_err(|source| SimError::Json {
                path: file.path.clone(),
                source,
            })?;
            // `{...}` without its closing brace, then the steps.
            file.bytes(&head[..head.len().saturating_sub(1)])?;
            file.bytes(b",\"steps\":[")?;
            self.json = Some(JsonStream {
                file,
                measured: self.spool("measured")?,
                forecasts: self.spool("forecasts")?,
                steps: 0,
                measured_count: 0,
                forecast_count: 0,
            });
        }
        Ok(())
    }

    fn step(
        &mut self,
        record: StepRecord<N, M, P>,
        measured: Option<&SVector<f64, N>>,
        forecast: &[SVector<f64, P>],
    ) -> Result<(), SimError> {
        if let Some(out) = &mut self.csv {
            write_csv_row(&mut out.w, &record, measured.unwrap_or(&record.state))
                .map_err(|e| out.io(e))?;
        }
        if let Some(j) = &mut self.json {
            if j.steps > 0 {
                j.file.bytes(b",")?;
            }
            j.file.json(&record)?;
            j.steps += 1;
            if let Some(y) = measured {
                // As `Run::measured`: non-finite components as null.
                j.measured
                    .bytes(if j.measured_count > 0 { b",[" } else { b"[" })?;
                for (i, c) in y.iter().enumerate() {
                    if i > 0 {
                        j.measured.bytes(b",")?;
                    }
                    match c.is_finite() {
                        true => j.measured.json(c)?,
                        false => j.measured.bytes(b"null")?,
                    }
                }
                j.measured.bytes(b"]")?;
                j.measured_count += 1;
            }
            for v in forecast {
                if j.forecast_count > 0 {
                    j.forecasts.bytes(b",")?;
                }
                j.forecasts.json(v)?;
                j.forecast_count += 1;
            }
        }
        self.thinned.push(&record);
        Ok(())
    }

    fn end(&mut self, end: &RunEnd<N>) -> Result<(), SimError> {
        self.end = Some(end.clone());
        let prefix = outcome_prefix(&self.prefix, &end.outcome);
        if let Some(mut out) = self.csv.take() {
            if let Some(mark) = interrupted_mark(&end.outcome) {
                out.bytes(mark.as_bytes())?;
            }
            self.files.push(out.commit(&self.dir, &prefix, "csv")?);
        }
        if let Some(mut j) = self.json.take() {
            j.file.bytes(b"],\"measured\":[")?;
            for spool in [&mut j.measured, &mut j.forecasts] {
                spool.w.flush().map_err(|e| spool.io(e))?;
            }
            copy_spool(j.measured.staged.part(), &mut j.file)?;
            j.file.bytes(b"],\"forecasts\":[")?;
            copy_spool(j.forecasts.staged.part(), &mut j.file)?;
            j.file.bytes(b"],")?;
            let tail = serde_json::to_vec(&JsonTail {
                final_state: &end.final_state,
                final_state_in_box: end.final_state_in_box,
                final_reference: &end.final_reference,
                final_distance: end.final_distance,
                outcome: &end.outcome,
            })
            .map_err(|source| SimError::Json {
                path: j.file.path.clone(),
                source,
            })?;
            // `{...}` without its opening brace closes the document.
            j.file.bytes(tail.get(1..).unwrap_or_default())?;
            self.files.push(j.file.commit(&self.dir, &prefix, "json")?);
        }
        Ok(())
    }
}

/// Append the spool file at `path` to `out`.
fn copy_spool(path: &Path, out: &mut Out) -> Result<(), SimError> {
    let mut f = File::open(path).map_err(|e| SimError::io("read", path, e))?;
    std::io::copy(&mut f, &mut out.w).map_err(|e| out.io(e))?;
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::{thin_buckets, Selection, THIN_RECORDS};

    #[test]
    fn buckets_shrink_with_the_series_of_the_plant() {
        // Lotka-Volterra (N, M, P) = (2, 1, 1): 10 series, 22 records a bucket.
        let lv = Selection::<2, 1, 1>::default().extremes.len() + 2;
        assert_eq!((lv, thin_buckets(lv)), (22, 2048));
        // Quadruple tank (4, 2, 1): 15 series, 32 records a bucket.
        let qt = Selection::<4, 2, 1>::default().extremes.len() + 2;
        assert_eq!((qt, thin_buckets(qt)), (32, 1024));
        assert!(thin_buckets(qt) * qt <= THIN_RECORDS);
        assert_eq!(thin_buckets(10_000), 256);
    }
}
