//! The comparison table: the baseline set on a scenario, optionally as a Monte Carlo over
//! noise realisations (in parallel with rayon), with mean and standard deviation.

use indicatif::ProgressBar;
use rayon::prelude::*;
use serde::{Deserialize, Serialize};

use ctmpc_model::{ForecastModel, Plant};

use crate::prepare::Prepared;
use crate::run::{Discard, Outcome};
use crate::scenario::ControllerKind;
use crate::tally::{FaultCounts, RunResult, Summary, TheoryCheck};
use crate::SimError;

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

pub(crate) fn nan_stat() -> Stat {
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
                Outcome::Interrupted { step } => Some(format!("interrupted at step {step}")),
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
/// ([`crate::run::stream::StreamSink`]) and [`RunResult::written`] names them.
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
