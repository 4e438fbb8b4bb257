//! The checks of the theory on a run (Cor. cccontroller, eq. shrinking_Rdist, Prop. dd_cc).

use ctmpc_metric::MetricBounds;
use serde::{Deserialize, Serialize};

use crate::run::{Run, RunEnd, StepRecord};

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
    /// Steps with a fault that breaks the theory's assumptions ([`Fault::breaks_theory`](ctmpc_mpc::Fault::breaks_theory)):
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
    /// The first disturbance channel (1-based) not in the range of `B_u`
    /// ([`ctmpc_mpc::unmatched_channels`]), if any: with a forecast error on it the
    /// exponential bounds are not guaranteed, and the report says so instead of a ratio.
    #[serde(default)]
    pub unmatched_channel: Option<usize>,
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
    /// The record is replayed through a [`TheoryBuilder`].
    pub fn with_band<const N: usize, const M: usize, const P: usize>(
        run: &Run<N, M, P>,
        beta: f64,
        bounds: MetricBounds,
        alpha: Option<f64>,
        abs_tol: f64,
        band: f64,
    ) -> Self {
        let mut b = TheoryBuilder::new(beta, bounds, alpha, abs_tol, band);
        run.steps.iter().for_each(|r| b.push(r));
        b.finish(&run.end())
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
        let unguaranteed = self
            .unmatched_channel
            .filter(|_| self.forecast_error_sum > 0.0);
        let bound_line = |ratio: f64, violations: usize, start: f64, exact: &str| {
            if let (Some(ch), false) = (unguaranteed, self.checked_steps == 0) {
                format!(
                    "not guaranteed (unmatched disturbance nu{ch}: B_nu not in the range of B_u, forecast error sum|nu - nu_hat| = {:.3e}); observed max ratio {}, {violations} step(s) above the bound\n",
                    self.forecast_error_sum,
                    if ratio.is_nan() {
                        "n/a".to_string()
                    } else {
                        format!("{ratio:.3e}")
                    }
                )
            } else if self.checked_steps == 0 && self.skipped_steps > 0 {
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

/// One bound of [`TheoryBuilder`]: `value(m) <= max(rate^(m - j) scale value(j), floor)`
/// along each chain of fault-free steps `j, ..., m - 1`.
#[derive(Debug, Clone, Copy)]
pub(crate) struct BoundTally {
    scale: f64,
    floor: f64,
    rel: f64,
    ratio: f64,
    violations: usize,
}

impl BoundTally {
    fn new(scale: f64, floor: f64, rel: f64) -> Self {
        Self {
            scale,
            floor,
            rel,
            ratio: f64::NAN,
            violations: 0,
        }
    }

    /// Check `v` at `steps` steps after the chain's first value `base`; a zero start
    /// without a band (an exact start: the bound is 0) or a NaN start is not checked.
    fn check(&mut self, base: f64, v: f64, steps: usize, rate: f64, band: f64, abs_tol: f64) {
        if base.is_nan() || !(base > 0.0 || band > 0.0) {
            return;
        }
        let bound = (rate.powi(steps as i32) * self.scale * base).max(self.floor);
        if bound > 0.0 && v > abs_tol {
            // f64::max ignores the initial NaN.
            self.ratio = f64::max(self.ratio, v / bound);
        }
        if v > bound * (1.0 + self.rel) + abs_tol {
            self.violations += 1;
        }
    }
}

/// The chain of fault-free steps the current values follow from: its first step and the
/// values there.
#[derive(Debug, Clone, Copy)]
pub(crate) struct Chain {
    start: usize,
    error: f64,
    distance: f64,
    counted: bool,
}

/// [`TheoryCheck`] built step by step (the figures of [`TheoryCheck::with_band`], which
/// replays a record through it), in memory that does not grow with the run.
///
/// The values `|x_m - x*_m|` and `d_m` at `m >= 1` are checked when step `m - 1` had no
/// theory-breaking fault ([`Fault::breaks_theory`](ctmpc_mpc::Fault::breaks_theory)), against the first value of the chain
/// of fault-free steps that step belongs to; a faulty step ends its chain and the next
/// fault-free step starts a new one.
#[derive(Debug, Clone)]
pub struct TheoryBuilder {
    beta: f64,
    overshoot: f64,
    rate: f64,
    alpha: Option<f64>,
    abs_tol: f64,
    band: f64,
    euclidean: BoundTally,
    distance: BoundTally,
    values: usize,
    chain: Option<Chain>,
    checked: usize,
    skipped: usize,
    chains: usize,
    e0: f64,
    d0: f64,
    forecast_error: f64,
    tracking: f64,
    unmatched: Option<usize>,
}

impl TheoryBuilder {
    /// A check against the metric's `beta` and bounds with absolute tolerance `abs_tol`
    /// and economic band `band` (see [`TheoryCheck::with_band`]).
    pub fn new(
        beta: f64,
        bounds: MetricBounds,
        alpha: Option<f64>,
        abs_tol: f64,
        band: f64,
    ) -> Self {
        let band = band.max(0.0);
        let overshoot = (bounds.m_hi / bounds.m_lo).sqrt();
        Self {
            beta,
            overshoot,
            rate: (1.0 - beta).max(0.0).sqrt(),
            alpha,
            abs_tol,
            band,
            euclidean: BoundTally::new(overshoot, band / bounds.m_lo.sqrt(), 1e-9),
            distance: BoundTally::new(1.0, band, 1e-6),
            values: 0,
            chain: None,
            checked: 0,
            skipped: 0,
            chains: 0,
            e0: f64::NAN,
            d0: f64::NAN,
            forecast_error: 0.0,
            tracking: 0.0,
            unmatched: None,
        }
    }

    /// Mark the disturbance channel `channel` (1-based) as not in the range of `B_u`
    /// (see [`TheoryCheck::unmatched_channel`]).
    pub fn with_unmatched(mut self, channel: Option<usize>) -> Self {
        self.unmatched = channel;
        self
    }

    /// The next value of the run (`m = self.values`), checked when the previous step was
    /// fault-free (then `self.chain` is its chain).
    fn value(&mut self, error: f64, distance: f64) {
        let m = self.values;
        self.values += 1;
        if m == 0 {
            (self.e0, self.d0) = (error, distance);
        }
        let Some(chain) = self.chain.as_mut() else {
            return;
        };
        if !chain.counted {
            chain.counted = true;
            self.chains += 1;
        }
        self.checked += 1;
        let steps = m - chain.start;
        let (rate, band, tol) = (self.rate, self.band, self.abs_tol);
        self.euclidean
            .check(chain.error, error, steps, rate, band, tol);
        self.distance
            .check(chain.distance, distance, steps, rate, band, tol);
    }

    /// Add a step.
    pub fn push<const N: usize, const M: usize, const P: usize>(
        &mut self,
        r: &StepRecord<N, M, P>,
    ) {
        let k = self.values;
        self.value(r.error_norm, r.distance);
        if r.faults.breaks_theory() {
            self.skipped += 1;
            self.chain = None;
            return;
        }
        self.chain.get_or_insert(Chain {
            start: k,
            error: r.error_norm,
            distance: r.distance,
            counted: false,
        });
        self.forecast_error += (r.disturbance - r.predicted).norm();
        self.tracking += r.error_norm;
    }

    /// The check, once the run has ended: a completed run's `x_T` is its last value.
    pub fn finish<const N: usize>(mut self, end: &RunEnd<N>) -> TheoryCheck {
        if end.completed() {
            self.value(
                (end.final_state - end.final_reference).norm(),
                end.final_distance,
            );
        }
        let fe = self.forecast_error + 0.0;
        TheoryCheck {
            beta: self.beta,
            overshoot: self.overshoot,
            euclidean_bound_ratio: self.euclidean.ratio,
            euclidean_violations: self.euclidean.violations,
            distance_bound_ratio: self.distance.ratio,
            distance_violations: self.distance.violations,
            abs_tol: self.abs_tol,
            forecast_error_sum: fe,
            l2_ratio: if fe > 0.0 {
                (self.tracking + 0.0) / fe
            } else {
                f64::NAN
            },
            alpha: self.alpha,
            checked_steps: self.checked,
            skipped_steps: self.skipped,
            chains: self.chains,
            e0: self.e0,
            d0: self.d0,
            band: self.band,
            unmatched_channel: self.unmatched,
        }
    }
}
