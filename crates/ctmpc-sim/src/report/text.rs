//! Text reports: a metric, a run, the checks of the theory.

use std::fmt::Write as _;

use ctmpc_metric::{Metric, RiemannianMetric};

use crate::prepare::MetricOrigin;
use crate::tally::RunResult;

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
    if let Some(search) = metric
        .report
        .as_ref()
        .and_then(|r| r.search.as_ref())
        .filter(|s| super::results::searched(s))
    {
        s.push_str(&search_report(search));
    }
    match origin {
        MetricOrigin::File { path } => {
            let _ = writeln!(s, "  read from {}", path.display());
        }
        MetricOrigin::Synthesised { seconds } => {
            let _ = writeln!(s, "  synthesised in {seconds:.2} s");
        }
        MetricOrigin::Cached { key, path, seconds } => {
            let _ = writeln!(
                s,
                "  from cache: key {key} ({}), proof record and W bounds checked again in {seconds:.2} s",
                path.display()
            );
        }
    }
    s
}

/// The lines of a search ([`ctmpc_metric::SearchReport`]): the chosen `beta`, the bracket
/// `[proven, refuted]`, the usable `beta` and every attempt.
pub fn search_report(search: &ctmpc_metric::SearchReport) -> String {
    let mut s = String::new();
    let refuted = search
        .refuted_beta
        .map_or("none tried above it".to_string(), |r| format!("{r:.4e}"));
    let usable = match search.usable_beta {
        Some(u) => format!(", largest usable (inputs in U on the reference region) {u:.4e}"),
        None => String::new(),
    };
    let _ = writeln!(
        s,
        "  search: chose beta = {:.4e}; bracket [proven {:.4e}, refuted {refuted}] (tolerance {}){usable}; {} attempt(s):",
        search.chosen_beta,
        search.proven_beta,
        search.beta_tolerance,
        search.attempts.len()
    );
    for (i, a) in search.attempts.iter().enumerate() {
        let _ = writeln!(s, "    {i}: {a}");
    }
    s
}

/// A box given by its corners as a product of intervals, `[lo_1, hi_1] x [lo_2, hi_2]`.
pub(crate) fn box_text((lo, hi): &(Vec<f64>, Vec<f64>)) -> String {
    lo.iter()
        .zip(hi)
        .map(|(a, b)| format!("[{a}, {b}]"))
        .collect::<Vec<_>>()
        .join(" x ")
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
    if s.deadline_hits > 0 {
        let _ = writeln!(
            out,
            "  DEADLINE hit at {} of {} steps (controller.deadline_us / time_budget): those steps depend on the machine's load",
            s.deadline_hits, s.steps
        );
    }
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
    match &result.run.outcome {
        crate::run::Outcome::Stopped { message, .. } => {
            let _ = writeln!(out, "  stopped: {message}");
        }
        crate::run::Outcome::Interrupted { step } => {
            let _ = writeln!(
                out,
                "  INTERRUPTED at step {step}: the record holds steps 0..{step} only"
            );
        }
        crate::run::Outcome::Completed => {}
    }
    if let Some(t) = &result.theory {
        for line in t.report().lines() {
            let _ = writeln!(out, "  {line}");
        }
    }
    out
}

/// A step time in microseconds, `n/a` when there was no step.
pub(crate) fn micros(seconds: f64) -> String {
    if seconds.is_nan() {
        "n/a".into()
    } else {
        format!("{:.1} us", 1e6 * seconds)
    }
}
