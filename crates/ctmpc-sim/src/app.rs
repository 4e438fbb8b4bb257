//! The commands of the `ctmpc` binary as library functions (the binary and the root
//! examples are thin wrappers around these).

use std::fmt::Write as _;
use std::path::{Path, PathBuf};

use ctmpc_metric::RiemannianMetric;

use crate::compare::{compare, markdown_table, progress_bar, text_table, Row};
use crate::output::{write_run, write_text};
use crate::plot::{write_plots, PlotOptions};
use crate::scenario::ControllerKind;
use crate::{obtain_metric, MetricOrigin, Prepared, RunResult, Scenario, ScenarioMetric, SimError};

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
    if let Some(out) = &opts.out {
        s.output.dir = out.clone();
    }
    s.validate()?;
    Ok(s)
}

/// A few lines describing a metric.
pub fn metric_report(metric: &ScenarioMetric, origin: &MetricOrigin) -> String {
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
) -> Result<(String, PathBuf, ScenarioMetric), SimError> {
    let bar = spinner("synthesising the metric", opts.quiet);
    let (metric, origin) = obtain_metric(scenario)?;
    bar.finish_and_clear();
    let path = scenario
        .output
        .dir
        .join(format!("{}_metric.json", scenario.name));
    let json = metric.to_json()?;
    write_text(&path, &json)?;
    let mut report = metric_report(&metric, &origin);
    let _ = writeln!(report, "  wrote {}", path.display());
    Ok((report, path, metric))
}

/// Write the CSV, JSON and plots of a run; returns the files.
///
/// # Errors
/// [`SimError::Io`], [`SimError::Json`], [`SimError::Plot`].
pub fn write_result(
    scenario: &Scenario,
    result: &RunResult,
    beta: Option<f64>,
) -> Result<Vec<PathBuf>, SimError> {
    let o = &scenario.output;
    let prefix = format!("{}_{}", scenario.name, result.kind.as_str());
    let mut files = write_run(&result.run, &o.dir, &prefix, o.csv, o.json)?;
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
pub fn run_report(result: &RunResult) -> String {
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
        "  sum|x - x*| = {:.4}, sum u^2 = {:.4}, max|u| = {:.4}, fallback {:.1}%, final |x - x*| = {:.3e}, step median {:.1} us, p95 {:.1} us",
        s.tracking,
        s.input_energy,
        s.max_abs_input,
        100.0 * s.fallback_share,
        s.final_error,
        1e6 * s.median_step_time,
        1e6 * s.p95_step_time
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
    if !s.max_contraction_residual.is_nan() {
        let _ = writeln!(
            out,
            "  verified contraction constraints (eq. cc_predH, fresh geodesic solves): max residual {:.2e}",
            s.max_contraction_residual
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

/// `ctmpc simulate`: run the scenario's controller (or `kind`), write CSV + JSON + plots,
/// and return the report. With `seeds > 1`, also a Monte Carlo of that controller over
/// `seeds` realisations (mean and std); files are written for the scenario's own seed.
///
/// # Errors
/// As [`obtain_metric`], [`Prepared::run`], [`write_result`].
pub fn simulate_command(
    scenario: &Scenario,
    kind: Option<ControllerKind>,
    seeds: usize,
    opts: &CommonOptions,
) -> Result<(String, RunResult), SimError> {
    let kind = kind.unwrap_or(scenario.controller.kind);
    let mut report = String::new();
    // The metric is needed by the metric-based controllers, and by every run for the
    // Riemannian distance in the record; a metric-free controller runs on without it.
    let bar = spinner("synthesising the metric", opts.quiet);
    let got = obtain_metric(scenario);
    bar.finish_and_clear();
    let metric = match got {
        Ok((m, origin)) => {
            report.push_str(&metric_report(&m, &origin));
            Some(m)
        }
        Err(e) if !kind.needs_metric() => {
            let _ = writeln!(report, "no metric ({e}); distances are Euclidean");
            None
        }
        Err(e) => return Err(e),
    };
    let beta = metric.as_ref().map(|m| m.beta);
    let prepared = Prepared::new(scenario.clone(), metric)?;
    let n = seeds.max(1);
    let bar = progress_bar((n * scenario.steps) as u64, kind.as_str(), opts.quiet);
    let (rows, firsts) = compare(&prepared, &[kind], n, &bar)?;
    bar.finish_and_clear();
    let first = firsts
        .into_iter()
        .next()
        .ok_or_else(|| SimError::Unavailable {
            what: "the run".into(),
            reason: "no result".into(),
        })?;
    report.push_str(&run_report(&first));
    if n > 1 {
        let _ = writeln!(
            report,
            "Monte Carlo over {n} noise realisations (mean ± std):"
        );
        report.push_str(&text_table(&rows));
    }
    let files = write_result(scenario, &first, beta)?;
    let _ = writeln!(
        report,
        "wrote {} files to {}",
        files.len(),
        scenario.output.dir.display()
    );
    Ok((report, first))
}

/// `ctmpc compare`: the baseline set on each scenario; returns the text report and rows,
/// and writes one overview plot per scenario and controller. With `results`, also writes
/// the Markdown table there, headed by `command` (the command that regenerates it).
///
/// # Errors
/// As [`simulate_command`].
pub fn compare_command(
    scenarios: &[Scenario],
    kinds: &[ControllerKind],
    seeds: usize,
    opts: &CommonOptions,
    results: Option<(&Path, &str)>,
) -> Result<(String, Vec<Row>), SimError> {
    let mut report = String::new();
    let mut rows = Vec::new();
    let mut metric_lines = String::new();
    let mut checks = String::from(
        "| scenario | controller | forecast | max_k \\|x_k - x*_k\\| / bound | violations | max_k d_k / ((1-beta)^(k/2) d_0) | violations | sum\\|x - x*\\| / sum\\|nu - nu_hat\\| | alpha |\n|---|---|---|---:|---:|---:|---:|---:|---:|\n",
    );
    for scenario in scenarios {
        let needs = kinds.iter().any(|k| k.needs_metric());
        let metric = if needs {
            let bar = spinner("synthesising the metric", opts.quiet);
            let (m, origin) = obtain_metric(scenario)?;
            bar.finish_and_clear();
            let text = metric_report(&m, &origin);
            let _ = writeln!(
                metric_lines,
                "`{}`: {}",
                scenario.name,
                text.lines()
                    .enumerate()
                    .filter(|(i, l)| {
                        let l = l.trim_start();
                        *i < 2 || l.starts_with("proven on") || l.starts_with("NOT PROVEN")
                    })
                    .map(|(_, l)| l.trim().trim_start_matches("metric: "))
                    .collect::<Vec<_>>()
                    .join("; ")
            );
            report.push_str(&text);
            Some(m)
        } else {
            None
        };
        let beta = metric.as_ref().map(|m| m.beta);
        let prepared = Prepared::new(scenario.clone(), metric)?;
        let n = seeds.max(1);
        let bar = progress_bar(
            (n * kinds.len() * scenario.steps) as u64,
            &scenario.name,
            opts.quiet,
        );
        let (r, firsts) = compare(&prepared, kinds, n, &bar)?;
        bar.finish_and_clear();
        for f in &firsts {
            report.push_str(&run_report(f));
            write_result(scenario, f, beta)?;
            if let (Some(t), true) = (&f.theory, f.kind.needs_metric()) {
                let num = |v: f64| {
                    if v.is_nan() {
                        "n/a".to_string()
                    } else {
                        format!("{v:.3}")
                    }
                };
                let _ = writeln!(
                    checks,
                    "| {} | {} | {:?} | {} | {} | {} | {} | {} | {} |",
                    scenario.name,
                    f.kind.as_str(),
                    f.run.forecast_model,
                    num(t.euclidean_bound_ratio),
                    t.euclidean_violations,
                    num(t.distance_bound_ratio),
                    t.distance_violations,
                    num(t.l2_ratio),
                    t.alpha.map_or("n/a".into(), |a| format!("{a:.4}")),
                );
            }
        }
        let o = &scenario.output;
        if o.svg || o.png {
            let runs: Vec<&crate::Run<2, 1, 1>> = firsts.iter().map(|f| &f.run).collect();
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
        rows.extend(r);
    }
    report.push('\n');
    report.push_str(&text_table(&rows));
    if let Some((path, command)) = results {
        let mut md = String::new();
        md.push_str("# Results: the paper's Lotka-Volterra example and baselines\n\n");
        md.push_str("Generated by a command, never edited by hand. To regenerate:\n\n");
        let _ = writeln!(md, "```sh\n{command}\n```\n");
        let n = seeds.max(1);
        if n > 1 {
            let _ = writeln!(
                md,
                "Mean ± standard deviation over {n} noise realisations (seeds {}..{}); step times are wall-clock per controller call on this machine ({} worker thread(s)).\n",
                scenarios.first().map_or(0, |s| s.disturbance.seed),
                scenarios.first().map_or(0, |s| s.disturbance.seed) + n as u64 - 1,
                rayon::current_num_threads()
            );
        } else {
            md.push_str("One noise realisation (the scenario's seed); step times are wall-clock per controller call.\n\n");
        }
        md.push_str(&markdown_table(&rows));
        md.push_str(
            "\nSums run over the steps that ran: a run that diverged or left the metric's \
             domain stopped early, and its sums cover only the steps before (diverged runs, \
             whose sums are infinite, are left out of the means).\n",
        );
        md.push_str("\nReading the table (generated from the numbers above):\n\n");
        md.push_str(&crate::compare::findings(&rows));
        md.push_str(
            "\nChecks of the theory on the scenario's own seed (Cor. cccontroller: \
             `|x_k - x*_k| <= (1-beta)^(k/2) sqrt(m_hi/m_lo) |x_0 - x*_0|`; eq. shrinking_Rdist: \
             `d_k <= (1-beta)^(k/2) d_0`; Prop. dd_cc: the L2 ratio against `alpha`). Ratios are \
             maxima over `k >= 1` of the value over its bound (`<= 1` when the bound holds); \
             deviations below an absolute 1e-6 are not counted (geodesic accuracy; once \
             `d_0^2 <= e0_floor` the MPC's plan is the contracting feedback at the feedforward). \
             `n/a`: the bound is 0 (exact start) or the \
             forecasts were exact.\n\n",
        );
        md.push_str(&checks);
        md.push_str("\nMetrics:\n\n");
        for l in metric_lines.lines() {
            let _ = writeln!(md, "- {l}");
        }
        write_text(path, &md)?;
        let _ = writeln!(report, "wrote {}", path.display());
    }
    Ok((report, rows))
}
