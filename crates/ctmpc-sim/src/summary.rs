//! What a run amounts to: the comparison-table columns and the checks of the theory.

use ctmpc_metric::MetricBounds;
use ctmpc_mpc::{Fault, Faults};
use serde::{Deserialize, Serialize};

use crate::Run;

/// The comparison-table columns of one run.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Summary {
    /// Steps that ran.
    pub steps: usize,
    /// Whether all steps ran.
    pub completed: bool,
    /// `sum_k |x_k - x*_k|` over the steps that ran.
    #[serde(with = "crate::nan_null")]
    pub tracking: f64,
    /// `sum_k |u_k|^2`.
    #[serde(with = "crate::nan_null")]
    pub input_energy: f64,
    /// `sum_k |u_k - u*_k|^2`, `u*` the reference's input.
    #[serde(with = "crate::nan_null")]
    pub input_deviation: f64,
    /// The scenario's realised cost: for an economic cost the money
    /// `sum_k price_k (c^T u_k + d^T x_k + e)` at the actual prices, otherwise
    /// `sum_k l(x_k, u_k)` ([`crate::Prepared::realised_cost`]); `NaN` until computed.
    #[serde(with = "crate::nan_null")]
    pub cost: f64,
    /// `max_k max_j |u_{k,j}|`.
    #[serde(with = "crate::nan_null")]
    pub max_abs_input: f64,
    /// Share of steps on the fallback, in `[0, 1]`.
    #[serde(with = "crate::nan_null")]
    pub fallback_share: f64,
    /// Median controller step time, seconds.
    #[serde(with = "crate::nan_null")]
    pub median_step_time: f64,
    /// 95th percentile controller step time, seconds.
    #[serde(with = "crate::nan_null")]
    pub p95_step_time: f64,
    /// `|x_T - x*_T|` (the last recorded step's error if the run stopped early).
    #[serde(with = "crate::nan_null")]
    pub final_error: f64,
    /// Whether every applied input was in the input box.
    pub inputs_in_box: bool,
    /// Whether every state was in the state box, `x_T` (or the state that stopped the run)
    /// included.
    pub states_in_box: bool,
    /// The largest contraction-constraint residual the controller verified (eq. cc_predH,
    /// distance units; `<= 0` means every constraint held at every step; `NaN` when the
    /// controller verifies none).
    #[serde(with = "crate::nan_null")]
    pub max_contraction_residual: f64,
    /// Steps with at least one fault ([`crate::StepRecord::faults`]).
    #[serde(default)]
    pub degraded_steps: usize,
    /// The steps with each fault (a step may count under several).
    #[serde(default)]
    pub faults: FaultCounts,
    /// Recorded values that are not finite: inputs of every step, and states of every step
    /// and `x_T` (a diverged plant stops the run before a non-finite state is recorded,
    /// so this is 0 unless a controller or the plant misbehaves).
    #[serde(default)]
    pub nonfinite_values: usize,
    /// Steps whose applied input lies outside the input box `U`.
    #[serde(default)]
    pub inputs_outside_box: usize,
}

/// How many steps of a run had each [`Fault`].
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(default)]
pub struct FaultCounts {
    /// [`Fault::Measurement`]: a lost (non-finite) measurement, input held.
    pub measurement: usize,
    /// [`Fault::Forecast`]: a forecast clamped into `V` or lost.
    pub forecast: usize,
    /// [`Fault::Domain`]: the state outside the metric's domain.
    pub domain: usize,
    /// [`Fault::Controller`]: a controller error.
    pub controller: usize,
    /// [`Fault::Disturbance`]: the actual disturbance outside `V`.
    pub disturbance: usize,
    /// [`Fault::Noise`]: a noisy measurement.
    pub noise: usize,
    /// [`Fault::Mismatch`]: the plant differs from the model.
    pub mismatch: usize,
}

impl FaultCounts {
    /// The count of one fault.
    pub fn get(&self, fault: Fault) -> usize {
        // Through the one map from a fault to its field ([`FaultCounts::slot`]).
        let mut copy = *self;
        *copy.slot(fault)
    }

    /// The field that counts `fault`.
    fn slot(&mut self, fault: Fault) -> &mut usize {
        match fault {
            Fault::Measurement => &mut self.measurement,
            Fault::Forecast => &mut self.forecast,
            Fault::Domain => &mut self.domain,
            Fault::Controller => &mut self.controller,
            Fault::Disturbance => &mut self.disturbance,
            Fault::Noise => &mut self.noise,
            Fault::Mismatch => &mut self.mismatch,
        }
    }

    /// Count a step's faults.
    pub fn add(&mut self, faults: Faults) {
        faults.iter().for_each(|f| *self.slot(f) += 1);
    }

    /// Add another count (e.g. of another run).
    pub fn merge(&mut self, other: &FaultCounts) {
        Fault::ALL
            .into_iter()
            .for_each(|f| *self.slot(f) += other.get(f));
    }

    /// `domain 10, controller 2` (the faults that occurred), `none` without any.
    pub fn describe(&self) -> String {
        let parts: Vec<String> = Fault::ALL
            .into_iter()
            .filter(|f| self.get(*f) > 0)
            .map(|f| format!("{f} {}", self.get(f)))
            .collect();
        if parts.is_empty() {
            "none".into()
        } else {
            parts.join(", ")
        }
    }
}

/// The `q`-quantile (`0 <= q <= 1`) of `values` by linear interpolation; `NaN` if empty.
pub fn quantile(values: &[f64], q: f64) -> f64 {
    let mut v: Vec<f64> = values.iter().copied().filter(|x| !x.is_nan()).collect();
    v.sort_by(f64::total_cmp);
    quantile_of_sorted(&v, q)
}

/// [`quantile`] of values already sorted, without NaN.
fn quantile_of_sorted(v: &[f64], q: f64) -> f64 {
    if v.is_empty() {
        return f64::NAN;
    }
    let pos = q.clamp(0.0, 1.0) * (v.len() - 1) as f64;
    let (lo, hi) = (pos.floor() as usize, pos.ceil() as usize);
    let frac = pos - lo as f64;
    v[lo] * (1.0 - frac) + v[hi] * frac
}

impl Summary {
    /// The columns of a run.
    pub fn of<const N: usize, const M: usize, const P: usize>(run: &Run<N, M, P>) -> Self {
        let s = &run.steps;
        // One sorted copy of the step times serves both quantiles.
        let mut times: Vec<f64> = s
            .iter()
            .map(|r| r.step_time)
            .filter(|t| !t.is_nan())
            .collect();
        times.sort_by(f64::total_cmp);
        let final_error = if run.completed() {
            (run.final_state - run.final_reference).norm()
        } else {
            s.last().map_or(f64::NAN, |r| r.error_norm)
        };
        Self {
            steps: s.len(),
            completed: run.completed(),
            // `+ 0.0`: the sum of no terms is -0.0 in Rust, which would print as "-0.0000".
            tracking: s.iter().map(|r| r.error_norm).sum::<f64>() + 0.0,
            input_energy: s.iter().map(|r| r.input.norm_squared()).sum::<f64>() + 0.0,
            input_deviation: s
                .iter()
                .map(|r| (r.input - r.reference_input).norm_squared())
                .sum::<f64>()
                + 0.0,
            cost: f64::NAN,
            max_abs_input: s.iter().map(|r| r.input.amax()).fold(0.0, f64::max),
            fallback_share: if s.is_empty() {
                0.0
            } else {
                s.iter().filter(|r| r.fallback).count() as f64 / s.len() as f64
            },
            median_step_time: quantile_of_sorted(&times, 0.5),
            p95_step_time: quantile_of_sorted(&times, 0.95),
            final_error,
            inputs_in_box: s.iter().all(|r| r.input_in_box),
            // The state that stopped a run (or x_T) is checked too.
            states_in_box: s.iter().all(|r| r.state_in_box) && run.final_state_in_box,
            max_contraction_residual: s
                .iter()
                .map(|r| r.contraction_residual)
                .fold(f64::NAN, f64::max),
            degraded_steps: s.iter().filter(|r| !r.faults.is_empty()).count(),
            nonfinite_values: s
                .iter()
                .map(|r| {
                    r.input
                        .iter()
                        .chain(r.state.iter())
                        .filter(|v| !v.is_finite())
                        .count()
                })
                .sum::<usize>()
                + run.final_state.iter().filter(|v| !v.is_finite()).count(),
            inputs_outside_box: s.iter().filter(|r| !r.input_in_box).count(),
            faults: s.iter().fold(FaultCounts::default(), |mut c, r| {
                c.add(r.faults);
                c
            }),
        }
    }
}

/// The chains of steps the bounds apply to: `(j, end)` for each maximal run of steps
/// `j, ..., end - 1` without a theory-breaking fault (`valid`), so that the values at
/// `j + 1, ..., end` (of `len` values) follow from the value at `j` by the theory. A
/// faulty step ends a chain; the next chain starts at the next valid step.
fn chains(valid: &[bool], len: usize) -> Vec<(usize, usize)> {
    let mut out = Vec::new();
    let mut j = 0;
    while j < valid.len() && j < len {
        if !valid[j] {
            j += 1;
            continue;
        }
        let mut end = j;
        while end < valid.len() && valid[end] && end + 1 < len {
            end += 1;
        }
        if end > j {
            out.push((j, end));
        }
        j = end.max(j) + 1;
    }
    out
}

/// The checks of the theory on one run (Cor. cccontroller and Prop. dd_cc).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct TheoryCheck {
    /// The contraction rate `beta`.
    #[serde(with = "crate::nan_null")]
    pub beta: f64,
    /// `sqrt(m_hi / m_lo)`, the overshoot factor of the exponential bound.
    #[serde(with = "crate::nan_null")]
    pub overshoot: f64,
    /// `max_{k >= 1} |x_k - x*_k| / ((1-beta)^{k/2} sqrt(m_hi/m_lo) |x_0 - x*_0|)` over the
    /// steps with a positive bound and an error above [`TheoryCheck::abs_tol`] (the bound
    /// of Cor. cccontroller holds when this is `<= 1`). `NaN` when `x_0 = x*_0` or no
    /// error exceeds the tolerance.
    #[serde(with = "crate::nan_null")]
    pub euclidean_bound_ratio: f64,
    /// Steps where the Euclidean bound is violated by more than `1e-9` relative plus
    /// [`TheoryCheck::abs_tol`] absolute.
    pub euclidean_violations: usize,
    /// `max_{k >= 1} d_k / ((1-beta)^{k/2} d_0)` over the steps with `d_k` above
    /// [`TheoryCheck::abs_tol`] (eq. shrinking_Rdist; `<= 1` when it holds).
    #[serde(with = "crate::nan_null")]
    pub distance_bound_ratio: f64,
    /// Steps where the distance bound is violated by more than `1e-6` relative plus
    /// [`TheoryCheck::abs_tol`] absolute.
    pub distance_violations: usize,
    /// The absolute tolerance of both bounds: deviations below it are not counted (the
    /// geodesic solver's accuracy, and the scale below which distances are round-off for
    /// the paper's example; default [`TheoryCheck::DEFAULT_ABS_TOL`]).
    #[serde(with = "crate::nan_null")]
    pub abs_tol: f64,
    /// `sum_k |nu_k - nu_hat_k|` with `nu_hat_k` the one-step-ahead forecast.
    #[serde(with = "crate::nan_null")]
    pub forecast_error_sum: f64,
    /// `sum_k |x_k - x*_k| / sum_k |nu_k - nu_hat_k|` (the empirical incremental L2 gain
    /// of eq. bounded dist response); `NaN` when the forecasts were exact.
    #[serde(with = "crate::nan_null")]
    pub l2_ratio: f64,
    /// The synthesised `alpha` (Cor. dd_synth), if the metric has one.
    pub alpha: Option<f64>,
    /// The steps `k >= 1` the bounds were checked at (0 for a run that stopped at step 0
    /// or 1: nothing was checked). With faults, only the steps that follow a chain of
    /// fault-free steps are checked, against the chain's first value.
    pub checked_steps: usize,
    /// Steps with a fault that breaks the theory's assumptions ([`Fault::breaks_theory`]):
    /// the bounds are not checked at the step after each, and the L2 ratio leaves them
    /// out.
    #[serde(default)]
    pub skipped_steps: usize,
    /// The chains of fault-free steps the bounds were checked along (1 for a run without
    /// faults): each starts its bound afresh from its first state.
    #[serde(default)]
    pub chains: usize,
    /// `|x_0 - x*_0|`.
    #[serde(with = "crate::nan_null")]
    pub e0: f64,
    /// `d_0 = d(x_0, x*_0)` (NaN when the distance could not be computed).
    #[serde(with = "crate::nan_null")]
    pub d0: f64,
    /// The economic band `rho` the bounds were checked with (0: the paper's bounds):
    /// `d_k <= max((1-beta)^{k/2} d_0, rho)` and
    /// `|x_k - x*_k| <= max((1-beta)^{k/2} sqrt(m_hi/m_lo) |x_0 - x*_0|, rho / sqrt(m_lo))`.
    #[serde(default)]
    pub band: f64,
}

impl TheoryCheck {
    /// The default absolute tolerance of the bounds (see [`TheoryCheck::abs_tol`]).
    pub const DEFAULT_ABS_TOL: f64 = 1e-6;

    /// Check a run against the metric's `beta` and bounds, with the default absolute
    /// tolerance.
    pub fn of<const N: usize, const M: usize, const P: usize>(
        run: &Run<N, M, P>,
        beta: f64,
        bounds: MetricBounds,
        alpha: Option<f64>,
    ) -> Self {
        Self::with_tolerance(run, beta, bounds, alpha, Self::DEFAULT_ABS_TOL)
    }

    /// Check a run against the metric's `beta` and bounds; deviations below `abs_tol`
    /// are not counted as violations.
    pub fn with_tolerance<const N: usize, const M: usize, const P: usize>(
        run: &Run<N, M, P>,
        beta: f64,
        bounds: MetricBounds,
        alpha: Option<f64>,
        abs_tol: f64,
    ) -> Self {
        Self::with_band(run, beta, bounds, alpha, abs_tol, 0.0)
    }

    /// Check a run against the bounds with the economic band `rho = band`
    /// (docs/theory.md, "The economic band"): `d_k <= max((1-beta)^{k/2} d_0, rho)`, and its
    /// Euclidean consequence with `rho / sqrt(m_lo)`; `band = 0` is [`TheoryCheck::with_tolerance`].
    pub fn with_band<const N: usize, const M: usize, const P: usize>(
        run: &Run<N, M, P>,
        beta: f64,
        bounds: MetricBounds,
        alpha: Option<f64>,
        abs_tol: f64,
        band: f64,
    ) -> Self {
        let band = band.max(0.0);
        let e_band = band / bounds.m_lo.sqrt();
        let overshoot = (bounds.m_hi / bounds.m_lo).sqrt();
        let rate = (1.0 - beta).max(0.0).sqrt();
        let e0 = run.steps.first().map_or(f64::NAN, |r| r.error_norm);
        // `|x_k - x*_k|` and `d_k` for k = 0..=T (T - 1 for a run that stopped), read
        // from the record (no copies of length T).
        let len = run.steps.len() + usize::from(run.completed());
        let error = |k: usize| {
            run.steps
                .get(k)
                .map_or((run.final_state - run.final_reference).norm(), |r| {
                    r.error_norm
                })
        };
        let distance = |k: usize| run.steps.get(k).map_or(run.final_distance, |r| r.distance);
        let valid: Vec<bool> = run
            .steps
            .iter()
            .map(|r| !r.faults.breaks_theory())
            .collect();
        let chains = chains(&valid, len);
        // Bound checks along each chain: `value(m) <= max(rate^(m - j) scale value(j),
        // floor)` for m in j + 1 ..= end; a chain with a zero start and no band (an
        // exact start: the bound is 0) or a NaN start is not checked.
        let check = |value: &dyn Fn(usize) -> f64, scale: f64, floor: f64, rel: f64| {
            let (mut ratio, mut violations) = (f64::NAN, 0);
            for &(j, end) in &chains {
                let base = value(j);
                if base.is_nan() || !(base > 0.0 || band > 0.0) {
                    continue;
                }
                for m in j + 1..=end {
                    let v = value(m);
                    let bound = (rate.powi((m - j) as i32) * scale * base).max(floor);
                    if bound > 0.0 && v > abs_tol {
                        // f64::max ignores the initial NaN.
                        ratio = f64::max(ratio, v / bound);
                    }
                    if v > bound * (1.0 + rel) + abs_tol {
                        violations += 1;
                    }
                }
            }
            (ratio, violations)
        };
        let (e_ratio, e_viol) = check(&error, overshoot, e_band, 1e-9);
        let d0 = if len > 0 { distance(0) } else { f64::NAN };
        let (d_ratio, d_viol) = check(&distance, 1.0, band, 1e-6);
        let checked_steps: usize = chains.iter().map(|(j, end)| end - j).sum();
        let in_chain = |k: usize| valid.get(k).copied().unwrap_or(false);
        let fe: f64 = run
            .steps
            .iter()
            .enumerate()
            .filter(|(k, _)| in_chain(*k))
            .map(|(_, r)| (r.disturbance - r.predicted).norm())
            .sum::<f64>()
            + 0.0;
        let tracking: f64 = run
            .steps
            .iter()
            .enumerate()
            .filter(|(k, _)| in_chain(*k))
            .map(|(_, r)| r.error_norm)
            .sum::<f64>()
            + 0.0;
        Self {
            beta,
            overshoot,
            euclidean_bound_ratio: e_ratio,
            euclidean_violations: e_viol,
            distance_bound_ratio: d_ratio,
            distance_violations: d_viol,
            abs_tol,
            forecast_error_sum: fe,
            l2_ratio: if fe > 0.0 { tracking / fe } else { f64::NAN },
            alpha,
            checked_steps,
            skipped_steps: valid.iter().filter(|v| !**v).count(),
            chains: chains.len(),
            e0,
            d0,
            band,
        }
    }

    /// A few lines for a terminal report. Each line says what was checked, or why nothing
    /// was (a run that stopped at step 0, an exact start, a distance that failed).
    pub fn report(&self) -> String {
        let mut s = String::new();
        if self.skipped_steps > 0 {
            s.push_str(&format!(
                "theory checked on {} steps in {} chain(s) of fault-free steps, each bound restarted at its chain's first state; {} step(s) with faults skipped\n",
                self.checked_steps, self.chains, self.skipped_steps
            ));
        }
        if self.band > 0.0 {
            s.push_str(&format!(
                "exponential band bound |x_k - x*_k| <= max((1-beta)^(k/2) sqrt(m_hi/m_lo) |x_0 - x*_0|, rho / sqrt(m_lo)) \
                 (beta = {}, sqrt(m_hi/m_lo) = {:.3}): ",
                self.beta, self.overshoot
            ));
        } else {
            s.push_str(&format!(
                "exponential bound |x_k - x*_k| <= (1-beta)^(k/2) sqrt(m_hi/m_lo) |x_0 - x*_0| \
                 (beta = {}, sqrt(m_hi/m_lo) = {:.3}): ",
                self.beta, self.overshoot
            ));
        }
        let bound_line = |ratio: f64, violations: usize, start: f64, exact: &str| {
            if self.checked_steps == 0 && self.skipped_steps > 0 {
                format!(
                    "not checked: every step had a fault that breaks the theory's assumptions ({} skipped)\n",
                    self.skipped_steps
                )
            } else if self.checked_steps == 0 {
                "not checked: the run has no step after k = 0\n".to_string()
            } else if start.is_nan() && self.chains <= 1 {
                "not checked: the initial distance could not be computed\n".to_string()
            } else if start == 0.0 && self.band == 0.0 && self.chains <= 1 {
                format!("{exact}\n")
            } else if ratio.is_nan() {
                format!(
                    "every value below {:.0e} (nothing to compare)\n",
                    self.abs_tol
                )
            } else {
                format!(
                    "max ratio {ratio:.3}, {violations} violation(s) above {:.0e}\n",
                    self.abs_tol
                )
            }
        };
        s.push_str(&bound_line(
            self.euclidean_bound_ratio,
            self.euclidean_violations,
            self.e0,
            "x_0 = x*_0, bound is 0 (exact start)",
        ));
        if self.band > 0.0 {
            s.push_str(&format!(
                "Riemannian band bound d_k <= max((1-beta)^(k/2) d_0, rho), rho = {:.4}: ",
                self.band
            ));
        } else {
            s.push_str("Riemannian bound d_k <= (1-beta)^(k/2) d_0: ");
        }
        s.push_str(&bound_line(
            self.distance_bound_ratio,
            self.distance_violations,
            self.d0,
            "d_0 = 0",
        ));
        s.push_str(&format!(
            "L2 ratio sum|x - x*| / sum|nu - nu_hat| = {} (sum|nu - nu_hat| = {:.4}); alpha = {}\n",
            if !self.l2_ratio.is_nan() {
                format!("{:.4}", self.l2_ratio)
            } else if self.checked_steps == 0 && self.skipped_steps > 0 {
                "n/a (no fault-free steps)".to_string()
            } else if self.checked_steps == 0 {
                "n/a (no steps)".to_string()
            } else {
                "n/a (exact forecasts)".to_string()
            },
            self.forecast_error_sum,
            self.alpha.map_or(
                "not synthesised (set metric.l2_gain = true)".to_string(),
                |a| { format!("{a:.4}") }
            ),
        ));
        s
    }
}

#[cfg(test)]
mod tests {
    use super::{chains, quantile};

    #[test]
    fn chains_restart_after_each_faulty_step() {
        // Steps 0..6, a completed run: 7 values (x_0..x_6).
        let t = true;
        let f = false;
        assert_eq!(chains(&[t; 6], 7), vec![(0, 6)]);
        // Step 2 faulty: x_1, x_2 follow from x_0; x_3 is not bounded (step 2 faulty);
        // the next chain starts at x_3.
        assert_eq!(chains(&[t, t, f, t, t, t], 7), vec![(0, 2), (3, 6)]);
        // A stopped run (no final value): 6 values.
        assert_eq!(chains(&[t, t, f, t, t, t], 6), vec![(0, 2), (3, 5)]);
        assert_eq!(chains(&[f, f, f], 4), vec![]);
        assert_eq!(chains(&[f, t, f, t], 5), vec![(1, 2), (3, 4)]);
        assert_eq!(chains(&[t], 1), vec![]);
    }

    #[test]
    fn quantiles_interpolate() {
        let v = [3.0, 1.0, 2.0, 4.0, 5.0];
        assert_eq!(quantile(&v, 0.5), 3.0);
        assert_eq!(quantile(&v, 0.0), 1.0);
        assert_eq!(quantile(&v, 1.0), 5.0);
        assert!((quantile(&v, 0.95) - 4.8).abs() < 1e-12);
        assert!(quantile(&[], 0.5).is_nan());
    }
}
