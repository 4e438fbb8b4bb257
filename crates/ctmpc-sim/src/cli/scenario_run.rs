//! One scenario run for the commands: its metric, the controllers over the seeds, the
//! files, the text report and the data.

use std::fmt::Write as _;
use std::path::{Path, PathBuf};

use ctmpc_model::Plant;

use super::metric::{metric_text, scenario_metric};
use super::options::CommonOptions;
use super::progress::progress_bar;
use crate::plot::{write_comparison, write_plots, PlotOptions};
use crate::prepare::{metric_diameter, Prepared};
use crate::report::{run_report, MetricInfo, PlantInfo, ResultsFile, ScenarioResults};
use crate::run::files::{check_writable, outcome_prefix, write_run, write_text};
use crate::run::Run;
use crate::scenario::{ControllerKind, PlantPair, PlantRunner, Scenario};
use crate::study::compare;
use crate::tally::RunResult;
use crate::SimError;

/// Write the CSV, JSON (unless they were streamed during the run) and plots of a run;
/// returns the files.
///
/// # Errors
/// [`SimError::Io`], [`SimError::Json`], [`SimError::Plot`].
pub fn write_result<const N: usize, const M: usize, const P: usize>(
    scenario: &Scenario,
    result: &RunResult<N, M, P>,
    beta: Option<f64>,
) -> Result<Vec<PathBuf>, SimError> {
    let o = &scenario.output;
    let prefix = scenario.run_prefix(result.kind);
    // An interrupted run's plots go beside its `.interrupted` record, not over the
    // previous complete run's.
    let plot_prefix = outcome_prefix(&prefix, &result.run.outcome);
    // A streamed record is in its files already ([`RunResult::written`]).
    let mut files = match &result.written {
        Some(written) => written.clone(),
        None => write_run(&result.run, &o.dir, &prefix, o.csv, o.json)?,
    };
    if o.svg || o.png {
        files.extend(write_plots(
            &result.run,
            &PlotOptions {
                dir: o.dir.clone(),
                prefix: plot_prefix,
                svg: o.svg,
                png: o.png,
                beta,
                size: (900, 420),
            },
        )?);
    }
    Ok(files)
}

/// One scenario run for the commands: its metric, the controllers over the seeds, the
/// files, the text report and the data.
pub(crate) struct ScenarioRun<'a> {
    pub(crate) kinds: &'a [ControllerKind],
    pub(crate) seeds: usize,
    pub(crate) opts: &'a CommonOptions,
    /// `simulate`: a controller that needs no metric runs on without one.
    pub(crate) metric_optional: bool,
}

/// The checks of [`ScenarioRun`] before its metric, without the run: a command over
/// several scenarios checks them all before the first one's work.
pub(crate) struct Preflight;

impl PlantRunner for Preflight {
    type Output = ();

    fn run<Pl, const N: usize, const M: usize, const P: usize>(
        self,
        scenario: &Scenario,
        plants: PlantPair<Pl>,
    ) -> Result<(), SimError>
    where
        Pl: Plant<N, M, P> + Clone + Send + Sync + 'static,
    {
        Prepared::with_plants(scenario.clone(), plants, None)?;
        check_writable(&scenario.output.dir)
    }
}

/// What [`ScenarioRun`] returns.
pub(crate) struct ScenarioOutput {
    pub(crate) report: String,
    pub(crate) results: ScenarioResults,
    pub(crate) files: usize,
}

impl PlantRunner for ScenarioRun<'_> {
    type Output = ScenarioOutput;

    fn run<Pl, const N: usize, const M: usize, const P: usize>(
        self,
        scenario: &Scenario,
        plants: PlantPair<Pl>,
    ) -> Result<ScenarioOutput, SimError>
    where
        Pl: Plant<N, M, P> + Clone + Send + Sync + 'static,
    {
        let mut report = String::new();
        let mut metric_info = None;
        let plant = plants.model.clone();
        let plant_info = PlantInfo::of(&plant);
        // Everything cheap is checked before the metric is synthesised (seconds to a
        // minute): the initial state and the reference over the whole run.
        let mut prepared = Prepared::with_plants(scenario.clone(), plants, None)?;
        check_writable(&scenario.output.dir)?;
        if let Some(m) = &prepared.plant_mismatch {
            report.push_str(&m.report());
        }
        if let Some(line) = prepared.injection(None)?.describe() {
            report.push_str(&line);
        }
        // The metric is needed by the metric-based controllers, and by every run for the
        // Riemannian distance in the record; a metric-free controller runs on without it.
        let metric = if self.kinds.iter().any(|k| k.needs_metric()) || self.metric_optional {
            match scenario_metric(scenario, &plant, self.opts) {
                Ok(got) => {
                    let text = metric_text(&got);
                    metric_info = Some(MetricInfo::of(&got.metric, &got.origin, &text));
                    report.push_str(&text);
                    Some(got.metric)
                }
                Err(e) if self.metric_optional && !self.kinds.iter().any(|k| k.needs_metric()) => {
                    let _ = writeln!(report, "no metric ({e}); distances are Euclidean");
                    None
                }
                Err(e) => return Err(e),
            }
        } else {
            None
        };
        let beta = metric.as_ref().map(|m| m.beta);
        prepared.metric = metric;
        let band = scenario.controller.band;
        if band > 0.0 {
            if let Some(m) = &prepared.metric {
                let diameter = metric_diameter(m, &plant.state_box())?;
                if band > diameter {
                    log::warn!(
                        "controller.band = {band} exceeds the metric diameter {diameter:.4} of the state box: the band constrains nothing (every state is within it); give a band below {diameter:.4}"
                    );
                }
            }
        }
        let n = self.seeds.max(1);
        // `ccmpc_band` runs only where the scenario gives a band (else it is `ccmpc`).
        let kinds: Vec<ControllerKind> = self
            .kinds
            .iter()
            .copied()
            .filter(|k| *k != ControllerKind::CcmpcBand || scenario.controller.has_band())
            .collect();
        if kinds.is_empty() {
            return Err(SimError::invalid(
                "controller.kind",
                "= \"ccmpc_band\" needs an economic band: give controller.band or controller.band_fraction",
            ));
        }
        let label = match self.kinds {
            [one] => one.as_str(),
            _ => &scenario.name,
        };
        let bar = progress_bar(
            (n * kinds.len() * scenario.steps) as u64,
            label,
            self.opts.quiet,
        );
        let (rows, firsts) = compare(&prepared, &kinds, n, &bar, true)?;
        bar.finish_and_clear();
        // The prepared scenario (its metric, the controllers' model) is not needed for the
        // files: free it before the plots' bitmaps are allocated (a run's peak memory is
        // reached while they are drawn).
        let plant_mismatch = prepared.plant_mismatch.clone();
        drop(prepared);
        let mut files = 0;
        for f in &firsts {
            report.push_str(&run_report(f));
            files += write_result(scenario, f, beta)?.len();
        }
        let o = &scenario.output;
        // `compare` draws every controller of a scenario into one overview.
        if !self.metric_optional && (o.svg || o.png) {
            let runs: Vec<&Run<N, M, P>> = firsts.iter().map(|f| &f.run).collect();
            let interrupted = firsts.iter().any(|f| f.run.outcome.is_interrupted());
            write_comparison(
                &runs,
                &PlotOptions {
                    dir: o.dir.clone(),
                    prefix: if interrupted {
                        format!("{}.interrupted", scenario.name)
                    } else {
                        scenario.name.clone()
                    },
                    svg: o.svg,
                    png: o.png,
                    beta,
                    size: (900, 420),
                },
            )?;
        }
        Ok(ScenarioOutput {
            report,
            results: ScenarioResults {
                scenario: scenario.name.clone(),
                plant: plant_info,
                plant_mismatch,
                metric: metric_info,
                rows,
            },
            files,
        })
    }
}

/// Write `summary.json` into `dir` (`summary.interrupted.json` when an interrupt stopped
/// a run, so the previous complete summary stays), and beside it one
/// `{scenario}.summary.json` (`.summary.interrupted.json`) per scenario of `results`,
/// holding that scenario alone: `summary.json` is the last command's, a scenario's own
/// file stays when another scenario's run writes into the same folder. Returns the
/// paths, `summary.json` first.
pub(crate) fn write_summary(dir: &Path, results: &ResultsFile) -> Result<Vec<PathBuf>, SimError> {
    let suffix = match results.outcome {
        Some(_) => "summary.interrupted.json",
        None => "summary.json",
    };
    let write = |path: PathBuf, results: &ResultsFile| -> Result<PathBuf, SimError> {
        let json = serde_json::to_string_pretty(results).map_err(|source| SimError::Json {
            path: path.clone(),
            source,
        })?;
        write_text(&path, &json)?;
        Ok(path)
    };
    let mut paths = vec![write(dir.join(suffix), results)?];
    for scenario in &results.scenarios {
        let own = ResultsFile {
            scenarios: vec![scenario.clone()],
            ..results.clone()
        };
        paths.push(write(
            dir.join(format!("{}.{suffix}", scenario.scenario)),
            &own,
        )?);
    }
    Ok(paths)
}
