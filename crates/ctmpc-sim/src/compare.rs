//! The comparison table: the baseline set on a scenario, optionally as a Monte Carlo over
//! noise realisations (in parallel with rayon), with mean and standard deviation.

use std::fmt::Write as _;

use indicatif::{ProgressBar, ProgressDrawTarget, ProgressStyle};
use rayon::prelude::*;
use serde::{Deserialize, Serialize};

use ctmpc_model::{ForecastModel, Plant};

use crate::scenario::ControllerKind;
use crate::{Discard, FaultCounts, Outcome, Prepared, RunResult, SimError, Summary, TheoryCheck};

/// Mean and (sample) standard deviation of one column over the runs.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Stat {
    /// Mean.
    #[serde(with = "crate::nan_null")]
    pub mean: f64,
    /// Sample standard deviation (0 for a single run).
    #[serde(with = "crate::nan_null")]
    pub std: f64,
}

impl Stat {
    /// The statistics of the finite `values` (NaN for none: a diverged run's sums are
    /// infinite and are left out).
    pub fn of(values: &[f64]) -> Self {
        let values: Vec<f64> = values.iter().copied().filter(|v| v.is_finite()).collect();
        let n = values.len() as f64;
        if values.is_empty() {
            return Self {
                mean: f64::NAN,
                std: f64::NAN,
            };
        }
        let mean = values.iter().sum::<f64>() / n;
        let var = if values.len() > 1 {
            values.iter().map(|v| (v - mean).powi(2)).sum::<f64>() / (n - 1.0)
        } else {
            0.0
        };
        Self {
            mean,
            std: var.sqrt(),
        }
    }
}

/// One row of the comparison table: a controller on a scenario over `runs` realisations.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Row {
    /// The scenario.
    pub scenario: String,
    /// The controller kind.
    pub kind: ControllerKind,
    /// Realisations run.
    pub runs: usize,
    /// Realisations that did not complete (controller failure without fallback).
    pub stopped: usize,
    /// `sum_k |x_k - x*_k|`.
    pub tracking: Stat,
    /// `sum_k u_k^2`.
    pub input_energy: Stat,
    /// `sum_k |u_k - u*_k|^2`.
    #[serde(default = "nan_stat")]
    pub input_deviation: Stat,
    /// The scenario's realised cost ([`Summary::cost`]), in [`Row::cost_label`].
    #[serde(default = "nan_stat")]
    pub cost: Stat,
    /// What the cost is: the unit of an economic cost, else its formula.
    #[serde(default)]
    pub cost_label: String,
    /// `max_k |u_k|`.
    pub max_abs_input: Stat,
    /// Share of fallback steps.
    pub fallback_share: Stat,
    /// Median step time (s).
    pub median_step_time: Stat,
    /// 95th percentile step time (s).
    pub p95_step_time: Stat,
    /// `|x_T - x*_T|`.
    pub final_error: Stat,
    /// Whether all inputs of all runs stayed in the input box.
    pub inputs_in_box: bool,
    /// The first stop message, if any.
    pub stop_message: Option<String>,
    /// The steps at which the stopped runs stopped (mean and std), if any stopped.
    pub stopped_at: Option<Stat>,
    /// Every run's figures, in the order of the seeds (the first is the scenario's own).
    pub values: Vec<RunValues>,
    /// The checks of the theory on the scenario's own seed (with a metric).
    pub theory: Option<TheoryCheck>,
    /// The forecast model the controller ran with (on the scenario's own seed).
    pub forecast_model: Option<ForecastModel>,
    /// Runs that panicked (a defect; their figures are missing from the row).
    #[serde(default)]
    pub panics: usize,
    /// Runs with at least one degraded step (a fault; control kept).
    #[serde(default)]
    pub degraded_runs: usize,
    /// The steps with each fault, summed over the runs.
    #[serde(default)]
    pub faults: FaultCounts,
    /// Non-finite recorded inputs and states, summed over the runs.
    #[serde(default)]
    pub nonfinite_values: usize,
    /// Steps with an input outside `U`, summed over the runs.
    #[serde(default)]
    pub inputs_outside_box: usize,
}

/// One run of a row: its seed, its figures and how it ended.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct RunValues {
    /// The noise seed.
    pub seed: u64,
    /// The run's figures (the columns of the table).
    pub summary: Summary,
    /// How the run ended.
    pub outcome: Outcome,
}

fn nan_stat() -> Stat {
    Stat {
        mean: f64::NAN,
        std: f64::NAN,
    }
}

impl Row {
    fn of(
        scenario: &str,
        cost_label: String,
        kind: ControllerKind,
        values: Vec<RunValues>,
        first: Option<(Option<TheoryCheck>, ForecastModel)>,
    ) -> Self {
        let col = |f: fn(&Summary) -> f64| {
            Stat::of(&values.iter().map(|v| f(&v.summary)).collect::<Vec<_>>())
        };
        let stopped: Vec<&RunValues> = values.iter().filter(|v| !v.summary.completed).collect();
        Self {
            scenario: scenario.to_string(),
            kind,
            runs: values.len(),
            stopped: stopped.len(),
            tracking: col(|s| s.tracking),
            input_energy: col(|s| s.input_energy),
            input_deviation: col(|s| s.input_deviation),
            cost: col(|s| s.cost),
            cost_label,
            max_abs_input: col(|s| s.max_abs_input),
            fallback_share: col(|s| s.fallback_share),
            median_step_time: col(|s| s.median_step_time),
            p95_step_time: col(|s| s.p95_step_time),
            final_error: col(|s| s.final_error),
            inputs_in_box: values.iter().all(|v| v.summary.inputs_in_box),
            stop_message: values.iter().find_map(|v| match &v.outcome {
                Outcome::Stopped { message, .. } => Some(message.clone()),
                Outcome::Completed => None,
            }),
            stopped_at: (!stopped.is_empty()).then(|| {
                Stat::of(
                    &stopped
                        .iter()
                        .map(|v| v.summary.steps as f64)
                        .collect::<Vec<_>>(),
                )
            }),
            panics: 0,
            degraded_runs: values
                .iter()
                .filter(|v| v.summary.degraded_steps > 0)
                .count(),
            faults: values.iter().fold(FaultCounts::default(), |mut c, v| {
                c.merge(&v.summary.faults);
                c
            }),
            nonfinite_values: values.iter().map(|v| v.summary.nonfinite_values).sum(),
            inputs_outside_box: values.iter().map(|v| v.summary.inputs_outside_box).sum(),
            values,
            theory: first.and_then(|(t, _)| t),
            forecast_model: first.map(|(_, m)| m),
        }
    }
}

/// A progress bar of `len` ticks on standard error; indicatif hides it when standard
/// error is not a terminal, and `hidden` hides it always.
pub fn progress_bar(len: u64, message: &str, hidden: bool) -> ProgressBar {
    let target = if hidden {
        ProgressDrawTarget::hidden()
    } else {
        ProgressDrawTarget::stderr()
    };
    let bar = ProgressBar::with_draw_target(Some(len), target);
    if let Ok(style) = ProgressStyle::with_template(
        "{msg:>24} [{bar:40}] {pos}/{len} steps ({elapsed}, eta {eta})",
    ) {
        bar.set_style(style.progress_chars("=> "));
    }
    bar.set_message(message.to_string());
    bar
}

/// The seeds of a Monte Carlo of `count` realisations: the scenario's seed `base`, then
/// the following ones.
pub fn seeds(base: u64, count: usize) -> Vec<u64> {
    (0..count.max(1) as u64)
        .map(|i| base.wrapping_add(i))
        .collect()
}

/// Run each controller kind on each seed (in parallel) and return one row per kind, plus
/// the result of the first seed of each kind (for plots and files).
///
/// Only the first seed's record is kept (the other runs are tallied on the way,
/// [`Prepared::run_into`]). With `stream` and a scenario whose `output.record` streams
/// its `T` ([`crate::scenario::RecordMode::streams`]), the first seed's record is
/// written to the CSV and JSON files of `output` during the run
/// ([`crate::stream::StreamSink`]) and [`RunResult::written`] names them.
///
/// A run that cannot start (e.g. a kind whose layer is unavailable) is an error; a run
/// that stops is counted in [`Row::stopped`].
///
/// # Errors
/// The first error of [`Prepared::run_into`].
pub fn compare<Pl, const N: usize, const M: usize, const P: usize>(
    prepared: &Prepared<Pl, N, M, P>,
    kinds: &[ControllerKind],
    seed_count: usize,
    progress: &ProgressBar,
    stream: bool,
) -> Result<(Vec<Row>, Vec<RunResult<N, M, P>>), SimError>
where
    Pl: Plant<N, M, P> + Clone + Send + Sync + 'static,
{
    let o = &prepared.scenario.output;
    let streams = stream && o.record.streams(prepared.scenario.steps);
    let first_seed = prepared.scenario.disturbance.seed;
    // A job's figures and how it ended, with the whole result for the first seed.
    type Done<const N: usize, const M: usize, const P: usize> =
        (Summary, Outcome, Option<RunResult<N, M, P>>);
    let run = |kind: ControllerKind, seed: u64| -> Result<Done<N, M, P>, SimError> {
        let done = |r: RunResult<N, M, P>| (r.summary, r.run.outcome.clone(), Some(r));
        if seed == first_seed && streams {
            return prepared
                .run_streamed(kind, Some(seed), Some(progress))
                .map(done);
        }
        if seed == first_seed {
            return prepared.run(kind, Some(seed), Some(progress)).map(done);
        }
        // Only the figures of the other seeds are kept.
        let t = prepared.run_into(kind, Some(seed), Some(progress), &mut Discard)?;
        Ok((t.summary, t.end.outcome, None))
    };
    let seeds = seeds(prepared.scenario.disturbance.seed, seed_count);
    let jobs: Vec<(usize, ControllerKind, u64)> = kinds
        .iter()
        .enumerate()
        .flat_map(|(i, &k)| seeds.iter().map(move |&s| (i, k, s)))
        .collect();
    // A panic is a defect: it is caught per run, logged and counted in `Row::panics`
    // (the other runs go on), never hidden in a stopped run.
    type Job<const N: usize, const M: usize, const P: usize> =
        Result<Result<(usize, u64, Done<N, M, P>), SimError>, (usize, u64, String)>;
    let results: Vec<Job<N, M, P>> = jobs
        .par_iter()
        .map(|&(i, kind, seed)| {
            std::panic::catch_unwind(std::panic::AssertUnwindSafe(|| {
                run(kind, seed).map(|r| (i, seed, r))
            }))
            .map_err(|payload| {
                let msg = payload
                    .downcast_ref::<&str>()
                    .map(|s| s.to_string())
                    .or_else(|| payload.downcast_ref::<String>().cloned())
                    .unwrap_or_else(|| "(no message)".into());
                (i, seed, msg)
            })
        })
        .collect();
    let mut per_kind: Vec<Vec<RunValues>> = vec![Vec::new(); kinds.len()];
    let mut panics = vec![0usize; kinds.len()];
    let mut firsts: Vec<Option<RunResult<N, M, P>>> = (0..kinds.len()).map(|_| None).collect();
    for r in results {
        let r = match r {
            Ok(r) => r,
            Err((i, seed, msg)) => {
                log::error!(
                    "{} / {} (seed {seed}) panicked: {msg}",
                    prepared.scenario.name,
                    kinds[i].as_str()
                );
                panics[i] += 1;
                continue;
            }
        };
        let (i, seed, (summary, outcome, result)) = r?;
        per_kind[i].push(RunValues {
            seed,
            summary,
            outcome,
        });
        if result.is_some() {
            firsts[i] = result;
        }
    }
    let rows = kinds
        .iter()
        .zip(per_kind)
        .zip(&firsts)
        .zip(panics)
        .map(|(((&k, values), first), panics)| Row {
            panics,
            ..Row::of(
                &prepared.scenario.name,
                prepared.scenario.cost.label(),
                k,
                values,
                first.as_ref().map(|f| (f.theory, f.run.forecast_model)),
            )
        })
        .collect();
    Ok((rows, firsts.into_iter().flatten().collect()))
}

fn fmt_stat(s: Stat, runs: usize, digits: usize) -> String {
    if s.mean.is_nan() {
        return "n/a".into();
    }
    if runs > 1 {
        format!("{:.*} ± {:.*}", digits, s.mean, digits, s.std)
    } else {
        format!("{:.*}", digits, s.mean)
    }
}

fn fmt_sci(s: Stat, runs: usize) -> String {
    if s.mean.is_nan() {
        return "n/a".into();
    }
    if runs > 1 {
        format!("{:.1e} ± {:.1e}", s.mean, s.std)
    } else {
        format!("{:.1e}", s.mean)
    }
}

fn stopped_note(r: &Row) -> String {
    let why = match &r.stop_message {
        Some(m) if m.contains("plant step") => "diverged",
        Some(m) if m.contains("outside") => "left the metric's domain",
        _ => "stopped",
    };
    match (r.runs, r.stopped_at) {
        (1, Some(k)) => format!("{why} at k = {:.0}", k.mean),
        (_, Some(k)) => format!(
            "{why} in {}/{} runs, at k = {:.0} ± {:.0}",
            r.stopped, r.runs, k.mean, k.std
        ),
        _ => String::new(),
    }
}

fn fmt_time(s: Stat, runs: usize) -> String {
    if s.mean.is_nan() {
        return "n/a".into();
    }
    let us = |v: f64| v * 1e6;
    if runs > 1 {
        format!("{:.1} ± {:.1}", us(s.mean), us(s.std))
    } else {
        format!("{:.1}", us(s.mean))
    }
}

/// The rows as a Markdown table.
pub fn markdown_table(rows: &[Row]) -> String {
    let mut s = String::new();
    s.push_str("| scenario | controller | sum_k \\|x_k - x*_k\\| | cost (below) | sum_k \\|u_k - u*_k\\|^2 | max \\|u_k\\| | fallback steps | median step [µs] | p95 step [µs] | final \\|x_T - x*_T\\| |\n");
    s.push_str("|---|---|---:|---:|---:|---:|---:|---:|---:|---:|\n");
    for r in rows {
        let mut name = format!("{} ({})", r.kind.as_str(), r.kind.describe());
        if r.stopped > 0 {
            let _ = write!(name, " — {}", stopped_note(r));
        }
        if !r.inputs_in_box {
            name.push_str(" — input left U");
        }
        if r.degraded_runs > 0 && r.faults.domain > 0 {
            let _ = write!(
                name,
                " — left the metric's domain in {}/{} runs (control kept)",
                r.values
                    .iter()
                    .filter(|v| v.summary.faults.domain > 0)
                    .count(),
                r.runs
            );
        }
        let _ = writeln!(
            s,
            "| {} | {} | {} | {} | {} | {} | {} | {} | {} | {} |",
            r.scenario,
            name,
            fmt_stat(r.tracking, r.runs, 3),
            fmt_cost(r.cost, r.runs),
            fmt_stat(r.input_deviation, r.runs, 3),
            fmt_stat(r.max_abs_input, r.runs, 3),
            if r.fallback_share.mean.is_nan() {
                "n/a".to_string()
            } else if r.runs > 1 {
                format!(
                    "{:.1}% ± {:.1}%",
                    100.0 * r.fallback_share.mean,
                    100.0 * r.fallback_share.std
                )
            } else {
                format!("{:.1}%", 100.0 * r.fallback_share.mean)
            },
            fmt_time(r.median_step_time, r.runs),
            fmt_time(r.p95_step_time, r.runs),
            fmt_sci(r.final_error, r.runs),
        );
    }
    s.push('\n');
    s.push_str(&cost_legend(rows));
    s
}

/// A cost with four significant digits (costs range from cents to 1e5).
fn fmt_cost(s: Stat, runs: usize) -> String {
    if s.mean.is_nan() {
        return "n/a".into();
    }
    let digits = |v: f64| {
        if v == 0.0 {
            4
        } else {
            (3 - v.abs().log10().floor() as i32).clamp(0, 8) as usize
        }
    };
    let d = digits(s.mean);
    if runs > 1 {
        format!("{:.*} ± {:.*}", d, s.mean, d, s.std)
    } else {
        format!("{:.*}", d, s.mean)
    }
}

/// One line per scenario saying what its cost column is (`u*` is the reference input).
pub fn cost_legend(rows: &[Row]) -> String {
    let mut out = String::from("cost: ");
    let mut seen: Vec<&str> = Vec::new();
    for r in rows {
        if !seen.contains(&r.scenario.as_str()) {
            if !seen.is_empty() {
                out.push_str("; ");
            }
            let _ = write!(out, "`{}`: {}", r.scenario, r.cost_label);
            seen.push(&r.scenario);
        }
    }
    out.push('\n');
    out
}

/// The rows as plain text for a terminal (same columns, aligned).
pub fn text_table(rows: &[Row]) -> String {
    let header = [
        "scenario",
        "controller",
        "sum|x-x*|",
        "cost",
        "sum|u-u*|^2",
        "max|u|",
        "fallback",
        "median us",
        "p95 us",
        "final |x-x*|",
    ];
    let mut cells: Vec<Vec<String>> = vec![header.iter().map(|h| h.to_string()).collect()];
    for r in rows {
        cells.push(vec![
            r.scenario.clone(),
            format!(
                "{}{}",
                r.kind.as_str(),
                if r.stopped > 0 {
                    format!(" ({})", stopped_note(r))
                } else {
                    String::new()
                }
            ),
            fmt_stat(r.tracking, r.runs, 3),
            fmt_cost(r.cost, r.runs),
            fmt_stat(r.input_deviation, r.runs, 3),
            fmt_stat(r.max_abs_input, r.runs, 3),
            format!("{:.1}%", 100.0 * r.fallback_share.mean),
            fmt_time(r.median_step_time, r.runs),
            fmt_time(r.p95_step_time, r.runs),
            fmt_sci(r.final_error, r.runs),
        ]);
    }
    let widths: Vec<usize> = (0..header.len())
        .map(|c| {
            cells
                .iter()
                .map(|r| r[c].chars().count())
                .max()
                .unwrap_or(0)
        })
        .collect();
    let mut s = String::new();
    for row in &cells {
        for (c, cell) in row.iter().enumerate() {
            let pad = widths[c] - cell.chars().count();
            if c < 2 {
                let _ = write!(s, "{cell}{}  ", " ".repeat(pad));
            } else {
                let _ = write!(s, "{}{cell}  ", " ".repeat(pad));
            }
        }
        s.push('\n');
    }
    s.push_str(&cost_legend(rows));
    s
}

/// What every run survived, as a Markdown table: per scenario and controller the runs,
/// panics, stopped runs, non-finite values, inputs outside `U`, and the degraded steps by
/// fault (summed over the runs), with a last line of totals.
pub fn robustness_table(rows: &[Row]) -> String {
    let mut s = String::from(
        "| scenario | controller | runs | panics | stopped | non-finite values | steps with u outside U | runs with degraded steps | degraded steps by fault (all runs) |\n|---|---|---:|---:|---:|---:|---:|---:|---|\n",
    );
    let mut total = (0, 0, 0, 0, 0, 0, FaultCounts::default());
    for r in rows {
        let _ = writeln!(
            s,
            "| {} | {} | {} | {} | {} | {} | {} | {} | {} |",
            r.scenario,
            r.kind.as_str(),
            r.runs + r.panics,
            r.panics,
            r.stopped,
            r.nonfinite_values,
            r.inputs_outside_box,
            r.degraded_runs,
            r.faults.describe()
        );
        total.0 += r.runs + r.panics;
        total.1 += r.panics;
        total.2 += r.stopped;
        total.3 += r.nonfinite_values;
        total.4 += r.inputs_outside_box;
        total.5 += r.degraded_runs;
        total.6.merge(&r.faults);
    }
    let _ = writeln!(
        s,
        "| **all** | | **{}** | **{}** | **{}** | **{}** | **{}** | **{}** | {} |",
        total.0,
        total.1,
        total.2,
        total.3,
        total.4,
        total.5,
        total.6.describe()
    );
    s
}

/// The checks of the theory (scenario's own seed) as a Markdown table, one line per
/// metric-based controller.
pub fn checks_table(rows: &[Row]) -> String {
    let mut checks = String::from(
        "| scenario | controller | forecast | band rho | max_k \\|x_k - x*_k\\| / bound | violations | max_k d_k / max((1-beta)^(k/2) d_0, rho) | violations | sum\\|x - x*\\| / sum\\|nu - nu_hat\\| | alpha |\n|---|---|---|---:|---:|---:|---:|---:|---:|---:|\n",
    );
    let num = |v: f64| {
        if v.is_nan() {
            "n/a".to_string()
        } else {
            format!("{v:.3}")
        }
    };
    for r in rows {
        let (Some(t), Some(model)) = (&r.theory, r.forecast_model) else {
            continue;
        };
        // Metric-free controllers have no guarantee; they are shown against a band only
        // (the negative control of the band's guarantee).
        if !r.kind.needs_metric() && t.band == 0.0 {
            continue;
        }
        let _ = writeln!(
            checks,
            "| {} | {} | {:?} | {} | {} | {} | {} | {} | {} | {} |",
            r.scenario,
            r.kind.as_str(),
            model,
            if t.band > 0.0 {
                format!("{:.4}", t.band)
            } else {
                "0".into()
            },
            num(t.euclidean_bound_ratio),
            t.euclidean_violations,
            num(t.distance_bound_ratio),
            t.distance_violations,
            num(t.l2_ratio),
            t.alpha.map_or("n/a".into(), |a| format!("{a:.4}")),
        );
    }
    checks
}

/// Sentences that read the table: per scenario, the realised cost of CCMPC (and of the
/// banded CCMPC and the unconstrained EMPC, where run) against the contracting feedback
/// with feedforward, and against CCMPC holding `nu_k` (generated, so the text never
/// disagrees with the numbers).
pub fn findings(rows: &[Row]) -> String {
    let mut out = String::new();
    let mut scenarios: Vec<&str> = rows.iter().map(|r| r.scenario.as_str()).collect();
    scenarios.dedup();
    for sc in scenarios {
        let get = |k: ControllerKind| rows.iter().find(|r| r.scenario == sc && r.kind == k);
        let (Some(cc), Some(ff)) = (get(ControllerKind::Ccmpc), get(ControllerKind::FeedbackFf))
        else {
            continue;
        };
        let rel = |a: f64, b: f64| 100.0 * (a - b) / b.abs();
        let e = rel(cc.cost.mean, ff.cost.mean);
        let unit = &cc.cost_label;
        let _ = write!(
            out,
            "- `{sc}`: CCMPC cost {} vs {} for feedback + feedforward ({e:+.2}%; {unit})",
            fmt_cost(cc.cost, 1),
            fmt_cost(ff.cost, 1),
        );
        if e.abs() < 1e-6 {
            out.push_str(
                ": identical, because on the reference (d_0 = 0) the contraction constraint \
                 forces x_1 = x*_1, i.e. u_0 = -nu_k, which is the feedforward compensation",
            );
        }
        if let Some(b) = get(ControllerKind::CcmpcBand) {
            let _ = write!(
                out,
                "; banded CCMPC {} ({:+.2}% vs feedback + feedforward)",
                fmt_cost(b.cost, 1),
                rel(b.cost.mean, ff.cost.mean)
            );
        }
        if let Some(em) = get(ControllerKind::Empc) {
            let _ = write!(
                out,
                "; EMPC without the constraint {} ({:+.2}%)",
                fmt_cost(em.cost, 1),
                rel(em.cost.mean, ff.cost.mean)
            );
        }
        if let Some(h) = get(ControllerKind::CcmpcHold) {
            let _ = write!(
                out,
                "; CCMPC holding nu_k {} ({:+.2}% vs forecasts)",
                fmt_cost(h.cost, 1),
                rel(h.cost.mean, cc.cost.mean)
            );
        }
        let _ = writeln!(
            out,
            "; tracking sum_k |x_k - x*_k| {:.4} (CCMPC) vs {:.4} (feedback).",
            cc.tracking.mean, ff.tracking.mean
        );
    }
    out
}

#[cfg(test)]
mod tests {
    use super::Stat;

    #[test]
    fn stat_is_mean_and_sample_std() {
        let s = Stat::of(&[1.0, 2.0, 3.0, 4.0]);
        assert_eq!(s.mean, 2.5);
        assert!((s.std - (5.0f64 / 3.0).sqrt()).abs() < 1e-15);
        assert_eq!(Stat::of(&[7.0]).std, 0.0);
        assert!(Stat::of(&[]).mean.is_nan());
    }
}
