//! The commands of the `ctmpc` binary as library functions (the binary and the root
//! examples are thin wrappers around these).

use std::fmt::Write as _;
use std::path::{Path, PathBuf};

use ctmpc_metric::{Metric, RiemannianMetric};
use ctmpc_model::Plant;

use crate::compare::{compare, progress_bar};
use crate::output::{check_writable, write_run, write_text};
use crate::plot::{write_plots, PlotOptions};
use crate::results::{MetricInfo, PlantInfo, ResultsFile, ScenarioResults};
use crate::scenario::{ControllerKind, PlantRunner};
use crate::{obtain_metric, MetricOrigin, Prepared, RunResult, Scenario, SimError};

/// Options shared by the commands.
#[derive(Debug, Clone, Default)]
pub struct CommonOptions {
    /// Output folder (overrides the scenario's `output.dir`).
    pub out: Option<PathBuf>,
    /// Override the number of steps `T`.
    pub steps: Option<usize>,
    /// Use this metric file instead of the scenario's metric settings.
    pub metric: Option<PathBuf>,
    /// Accept a metric file without a valid proof (`--allow-unproven-metric`).
    pub allow_unproven_metric: bool,
    /// Hide progress bars.
    pub quiet: bool,
    /// Stop each run at its first fault instead of keeping control (`--strict`: sets
    /// `controller.strict`).
    pub strict: bool,
    /// The command line, recorded in `summary.json` and the results page.
    pub command: String,
}

/// Load a scenario and apply the command-line overrides.
///
/// # Errors
/// As [`Scenario::load`], and [`SimError::Invalid`] for `--steps 0`.
pub fn load_scenario(path: &Path, opts: &CommonOptions) -> Result<Scenario, SimError> {
    let mut s = Scenario::load(path)?;
    if let Some(t) = opts.steps {
        s.steps = t;
    }
    if let Some(m) = &opts.metric {
        s.metric.file = Some(
            std::env::current_dir()
                .map(|d| d.join(m))
                .unwrap_or(m.clone()),
        );
    }
    if opts.allow_unproven_metric {
        s.metric.allow_unproven = true;
    }
    if opts.strict {
        s.controller.strict = true;
    }
    if let Some(out) = &opts.out {
        s.output.dir = out.clone();
    }
    s.validate()?;
    Ok(s)
}

/// A few lines describing a metric.
pub fn metric_report<const N: usize, const M: usize>(
    metric: &Metric<N, M>,
    origin: &MetricOrigin,
) -> String {
    let b = metric.bounds();
    let mut s = String::new();
    let _ = writeln!(
        s,
        "metric: beta = {}, W(x) of degree {} in states {:?}, L(x) of degree {} in states {:?}",
        metric.beta,
        metric.w.basis().degree(),
        metric.w.basis().vars(),
        metric.l.basis().degree(),
        metric.l.basis().vars()
    );
    let _ = writeln!(
        s,
        "  bounds: m_lo = {:.4e}, m_hi = {:.4e}, m_hi/m_lo = {:.3}, sqrt(m_hi/m_lo) = {:.3}; alpha = {}",
        b.m_lo,
        b.m_hi,
        b.m_hi / b.m_lo,
        (b.m_hi / b.m_lo).sqrt(),
        metric.alpha.map_or("none".into(), |a| format!("{a:.4}"))
    );
    if let Some(r) = &metric.report {
        let _ = writeln!(
            s,
            "  synthesis: status {:?}, sampled margin {:.3e} at {:?}, {} rounds ({} from the proof), {} points, {} verification points, {:.2} s",
            r.status, r.sampled_margin, r.worst_point, r.rounds, r.proof_rounds, r.synthesis_points, r.verification_points, r.total_time_s
        );
    }
    match &metric.proof {
        Some(p) => {
            let _ = writeln!(
                s,
                "  proven on X = {}, U = {}, V = {} with margin {:.3e} (eq. tractable_con), {:.4e} <= lambda(W) <= {:.4e}{}: {} cells, depth {}, {:.2} s",
                box_text(&p.state_box),
                box_text(&p.input_box),
                box_text(&p.exogenous_box),
                p.proven_margin,
                p.w_lo,
                p.w_hi,
                p.alpha
                    .map_or(String::new(), |a| format!(", L2 gain alpha = {a:.4} (eq. LMI_dd)")),
                p.cells,
                p.max_depth,
                p.time_s
            );
        }
        None => {
            let _ = writeln!(
                s,
                "  NOT PROVEN: this metric was only sampled (allowed by allow_unproven); the contraction guarantee does not hold"
            );
        }
    }
    match origin {
        MetricOrigin::File { path } => {
            let _ = writeln!(s, "  read from {}", path.display());
        }
        MetricOrigin::Synthesised { seconds } => {
            let _ = writeln!(s, "  synthesised in {seconds:.2} s");
        }
    }
    s
}

/// A box given by its corners as a product of intervals, `[lo_1, hi_1] x [lo_2, hi_2]`.
fn box_text((lo, hi): &(Vec<f64>, Vec<f64>)) -> String {
    lo.iter()
        .zip(hi)
        .map(|(a, b)| format!("[{a}, {b}]"))
        .collect::<Vec<_>>()
        .join(" x ")
}

fn spinner(msg: &str, quiet: bool) -> indicatif::ProgressBar {
    let bar = if quiet {
        indicatif::ProgressBar::hidden()
    } else {
        indicatif::ProgressBar::new_spinner()
    };
    bar.set_message(msg.to_string());
    bar.enable_steady_tick(std::time::Duration::from_millis(120));
    bar
}

/// `ctmpc synthesize`: synthesise (or read) the scenario's metric and write it as
/// `{out}/{name}_metric.json`. Returns the report text and the file.
///
/// # Errors
/// As [`obtain_metric`], plus [`SimError::Io`] for the output.
pub fn synthesize_command(
    scenario: &Scenario,
    opts: &CommonOptions,
) -> Result<(String, PathBuf), SimError> {
    scenario.dispatch(SynthesizeCommand { opts })
}

struct SynthesizeCommand<'a> {
    opts: &'a CommonOptions,
}

impl PlantRunner for SynthesizeCommand<'_> {
    type Output = (String, PathBuf);

    fn run<Pl, const N: usize, const M: usize, const P: usize>(
        self,
        scenario: &Scenario,
        plant: Pl,
    ) -> Result<(String, PathBuf), SimError>
    where
        Pl: Plant<N, M, P> + Clone + Send + Sync + 'static,
    {
        check_writable(&scenario.output.dir)?;
        let bar = spinner("synthesising the metric", self.opts.quiet);
        let (metric, origin) = obtain_metric(scenario, &plant)?;
        bar.finish_and_clear();
        let path = scenario
            .output
            .dir
            .join(format!("{}_metric.json", scenario.name));
        let json = metric.to_json()?;
        write_text(&path, &json)?;
        let mut report = metric_report(&metric, &origin);
        let _ = writeln!(report, "  wrote {}", path.display());
        Ok((report, path))
    }
}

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
                prefix,
                svg: o.svg,
                png: o.png,
                beta,
                size: (900, 420),
            },
        )?);
    }
    Ok(files)
}

/// The report of one run: summary, checks, stop message.
pub fn run_report<const N: usize, const M: usize, const P: usize>(
    result: &RunResult<N, M, P>,
) -> String {
    let s = &result.summary;
    let mut out = String::new();
    let _ = writeln!(
        out,
        "{} / {}: {} steps{}",
        result.run.scenario,
        result.kind.as_str(),
        s.steps,
        if s.completed { "" } else { " (STOPPED)" }
    );
    let _ = writeln!(
        out,
        "  sum|x - x*| = {:.4}, cost = {:.4} ({}), sum|u - u*|^2 = {:.4}, max|u| = {:.4}, fallback {:.1}%, final |x - x*| = {:.3e}, step median {}, p95 {}",
        s.tracking,
        s.cost,
        result.cost_label,
        s.input_deviation,
        s.max_abs_input,
        100.0 * s.fallback_share,
        s.final_error,
        micros(s.median_step_time),
        micros(s.p95_step_time)
    );
    let _ = writeln!(
        out,
        "  inputs in U: {}, states in X: {}; forecast: {}",
        s.inputs_in_box,
        s.states_in_box,
        match result.run.forecast_model {
            ctmpc_model::ForecastModel::Deterministic =>
                "deterministic part (w = 0: wrong by the noise)",
            ctmpc_model::ForecastModel::Perfect => "perfect (exact)",
            ctmpc_model::ForecastModel::HoldLast => "hold the measurement nu_k",
        }
    );
    if s.degraded_steps > 0 {
        let _ = writeln!(
            out,
            "  degraded steps (control kept, docs/design.md): {} of {} ({})",
            s.degraded_steps,
            s.steps,
            s.faults.describe()
        );
    }
    if !s.max_contraction_residual.is_nan() {
        let _ = writeln!(
            out,
            "  verified contraction constraints (eq. cc_predH, fresh geodesic solves): max residual {:.2e}",
            s.max_contraction_residual
        );
    }
    if let Some(files) = &result.written {
        let _ = writeln!(
            out,
            "  record streamed to {} file(s) during the run (output.record); plots drawn from {} kept steps, every bucket's extremes",
            files.len(),
            result.run.steps.len()
        );
    }
    if let crate::Outcome::Stopped { message, .. } = &result.run.outcome {
        let _ = writeln!(out, "  stopped: {message}");
    }
    if let Some(t) = &result.theory {
        for line in t.report().lines() {
            let _ = writeln!(out, "  {line}");
        }
    }
    out
}

/// One scenario run for the commands: its metric, the controllers over the seeds, the
/// files, the text report and the data.
struct ScenarioRun<'a> {
    kinds: &'a [ControllerKind],
    seeds: usize,
    opts: &'a CommonOptions,
    /// `simulate`: a controller that needs no metric runs on without one.
    metric_optional: bool,
}

/// What [`ScenarioRun`] returns.
struct ScenarioOutput {
    report: String,
    results: ScenarioResults,
    files: usize,
}

impl PlantRunner for ScenarioRun<'_> {
    type Output = ScenarioOutput;

    fn run<Pl, const N: usize, const M: usize, const P: usize>(
        self,
        scenario: &Scenario,
        plant: Pl,
    ) -> Result<ScenarioOutput, SimError>
    where
        Pl: Plant<N, M, P> + Clone + Send + Sync + 'static,
    {
        let mut report = String::new();
        let mut metric_info = None;
        let plant_info = PlantInfo::of(&plant);
        // Everything cheap is checked before the metric is synthesised (seconds to a
        // minute): the initial state and the reference over the whole run.
        let mut prepared = Prepared::new(scenario.clone(), plant.clone(), None)?;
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
            let bar = spinner("synthesising the metric", self.opts.quiet);
            let got = obtain_metric(scenario, &plant);
            bar.finish_and_clear();
            match got {
                Ok((m, origin)) => {
                    let text = metric_report(&m, &origin);
                    metric_info = Some(MetricInfo::of(&m, &origin, &text));
                    report.push_str(&text);
                    Some(m)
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
            let runs: Vec<&crate::Run<N, M, P>> = firsts.iter().map(|f| &f.run).collect();
            crate::plot::write_comparison(
                &runs,
                &PlotOptions {
                    dir: o.dir.clone(),
                    prefix: scenario.name.clone(),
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

/// Write `summary.json` into `dir`; returns its path.
fn write_summary(dir: &Path, results: &ResultsFile) -> Result<PathBuf, SimError> {
    let path = dir.join("summary.json");
    let json = serde_json::to_string_pretty(results).map_err(|source| SimError::Json {
        path: path.clone(),
        source,
    })?;
    write_text(&path, &json)?;
    Ok(path)
}

/// A step time in microseconds, `n/a` when there was no step.
fn micros(seconds: f64) -> String {
    if seconds.is_nan() {
        "n/a".into()
    } else {
        format!("{:.1} us", 1e6 * seconds)
    }
}

/// `ctmpc simulate`: run the scenario's controller (or `kind`), write CSV + JSON + plots
/// and `summary.json`, and return the report and the data. With `seeds > 1`, also a
/// Monte Carlo of that controller over `seeds` realisations (mean and std); files are
/// written for the scenario's own seed.
///
/// # Errors
/// As [`obtain_metric`], [`Prepared::run`], [`write_result`].
pub fn simulate_command(
    scenario: &Scenario,
    kind: Option<ControllerKind>,
    seeds: usize,
    opts: &CommonOptions,
) -> Result<(String, ResultsFile), SimError> {
    let kind = kind.unwrap_or(scenario.controller.kind);
    let n = seeds.max(1);
    let out = scenario.dispatch(ScenarioRun {
        kinds: &[kind],
        seeds: n,
        opts,
        metric_optional: true,
    })?;
    let mut report = out.report;
    let results = ResultsFile {
        command: opts.command.clone(),
        seeds: n,
        threads: rayon::current_num_threads(),
        scenarios: vec![out.results],
    };
    if n > 1 {
        let _ = writeln!(
            report,
            "Monte Carlo over {n} noise realisations (mean ± std):"
        );
        report.push_str(&results.text_table());
    }
    write_summary(&scenario.output.dir, &results)?;
    let _ = writeln!(
        report,
        "wrote {} files to {}",
        out.files + 1,
        scenario.output.dir.display()
    );
    Ok((report, results))
}

/// `ctmpc compare`: the baseline set on each scenario; returns the text report and the
/// data, writes one overview plot per scenario and controller and `summary.json` (into
/// the first scenario's output folder). With `results`, also writes the Markdown page
/// there, headed by `opts.command` (the command that regenerates it).
///
/// # Errors
/// As [`simulate_command`].
pub fn compare_command(
    scenarios: &[Scenario],
    kinds: &[ControllerKind],
    seeds: usize,
    opts: &CommonOptions,
    results: Option<&Path>,
) -> Result<(String, ResultsFile), SimError> {
    let mut report = String::new();
    let n = seeds.max(1);
    let mut data = ResultsFile {
        command: opts.command.clone(),
        seeds: n,
        threads: rayon::current_num_threads(),
        scenarios: Vec::new(),
    };
    for scenario in scenarios {
        let out = scenario.dispatch(ScenarioRun {
            kinds,
            seeds: n,
            opts,
            metric_optional: false,
        })?;
        report.push_str(&out.report);
        data.scenarios.push(out.results);
    }
    report.push('\n');
    report.push_str(&data.text_table());
    if let Some(first) = scenarios.first() {
        write_summary(&first.output.dir, &data)?;
    }
    if let Some(path) = results {
        let first_seed = scenarios.first().map_or(0, |s| s.disturbance.seed);
        write_text(path, &data.markdown(first_seed))?;
        let _ = writeln!(report, "wrote {}", path.display());
    }
    Ok((report, data))
}
