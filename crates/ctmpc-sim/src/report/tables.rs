//! The comparison tables (Markdown and text) and the findings below them.

use std::fmt::Write as _;

use crate::scenario::ControllerKind;
use crate::study::{Row, Stat};
use crate::tally::FaultCounts;

/// `n/a` for a mean that is not a number, `diverged` for one (or a spread) that is
/// infinite: the figures of a run whose plant diverged are not printed as numbers (the
/// sum of a diverged cost is a 300-digit figure ± inf).
pub(crate) fn not_a_figure(s: Stat) -> Option<String> {
    if s.mean.is_nan() {
        Some("n/a".into())
    } else if !(s.mean.is_finite() && s.std.is_finite()) {
        Some("diverged".into())
    } else {
        None
    }
}

pub(crate) fn fmt_stat(s: Stat, runs: usize, digits: usize) -> String {
    if let Some(t) = not_a_figure(s) {
        return t;
    }
    if runs > 1 {
        format!("{:.*} ± {:.*}", digits, s.mean, digits, s.std)
    } else {
        format!("{:.*}", digits, s.mean)
    }
}

pub(crate) fn fmt_sci(s: Stat, runs: usize) -> String {
    if let Some(t) = not_a_figure(s) {
        return t;
    }
    if runs > 1 {
        format!("{:.1e} ± {:.1e}", s.mean, s.std)
    } else {
        format!("{:.1e}", s.mean)
    }
}

pub(crate) fn stopped_note(r: &Row) -> String {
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

pub(crate) fn fmt_time(s: Stat, runs: usize) -> String {
    if let Some(t) = not_a_figure(s) {
        return t;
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
pub(crate) fn fmt_cost(s: Stat, runs: usize) -> String {
    if let Some(t) = not_a_figure(s) {
        return t;
    }
    let digits = |v: f64| {
        if v == 0.0 {
            4
        } else {
            (3 - v.abs().log10().floor() as i32).clamp(0, 8) as usize
        }
    };
    if s.mean.abs() >= 1e9 {
        return fmt_sci(s, runs);
    }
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
    use super::*;

    #[test]
    fn diverged_figures_are_words_not_numbers() {
        let huge = Stat {
            mean: 2.56e302,
            std: f64::INFINITY,
        };
        assert_eq!(fmt_cost(huge, 100), "diverged");
        assert_eq!(fmt_stat(huge, 100, 3), "diverged");
        let inf = Stat {
            mean: f64::INFINITY,
            std: f64::NAN,
        };
        assert_eq!(fmt_cost(inf, 1), "diverged");
        let nan = Stat {
            mean: f64::NAN,
            std: 0.0,
        };
        assert_eq!(fmt_cost(nan, 3), "n/a");
        let big = Stat {
            mean: 3.0e12,
            std: 1.0e11,
        };
        assert_eq!(fmt_cost(big, 2), "3.0e12 ± 1.0e11");
        let fine = Stat {
            mean: 4.5171,
            std: 0.01,
        };
        assert_eq!(fmt_cost(fine, 2), "4.517 ± 0.010");
    }
}
