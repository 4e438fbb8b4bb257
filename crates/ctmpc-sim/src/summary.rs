//! What a run amounts to: the comparison-table columns and the checks of the theory.

use ctmpc_metric::MetricBounds;
use ctmpc_mpc::{Fault, Faults};
use serde::{Deserialize, Serialize};

use crate::{Run, RunEnd, StepRecord};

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

/// Step times of a run for their quantiles, in memory that does not grow with the run:
/// the first [`StepTimes::EXACT`] times are kept (their quantiles are exact); beyond
/// that they are counted in a histogram of 64 logarithmic bins per octave between
/// `2^-40 s` and `2^10 s` (a quantile is then within 0.6 % of the exact one).
#[derive(Debug, Clone, Default)]
pub struct StepTimes {
    exact: Vec<f64>,
    /// Counts per bin once the exact list is full (allocated ahead by
    /// [`StepTimes::with_capacity`] for a long run).
    bins: Vec<u64>,
    histogram: bool,
    count: u64,
    min: f64,
    max: f64,
}

impl StepTimes {
    /// The number of times kept exactly.
    pub const EXACT: usize = 1 << 16;
    const PER_OCTAVE: f64 = 64.0;
    const LOWEST_OCTAVE: f64 = -40.0;
    const BINS: usize = 50 * 64;

    fn bin(t: f64) -> usize {
        let b = ((t.log2() - Self::LOWEST_OCTAVE) * Self::PER_OCTAVE).floor();
        if b.is_nan() || b < 0.0 {
            0
        } else {
            (b as usize).min(Self::BINS - 1)
        }
    }

    /// The geometric centre of bin `b`.
    fn centre(b: usize) -> f64 {
        ((b as f64 + 0.5) / Self::PER_OCTAVE + Self::LOWEST_OCTAVE).exp2()
    }

    /// Room for `steps` times without allocating while they are added.
    pub fn with_capacity(steps: usize) -> Self {
        Self {
            exact: Vec::with_capacity(steps.min(Self::EXACT)),
            bins: if steps > Self::EXACT {
                vec![0; Self::BINS]
            } else {
                Vec::new()
            },
            ..Self::default()
        }
    }

    /// Add a time (`NaN` is left out).
    pub fn push(&mut self, t: f64) {
        if t.is_nan() {
            return;
        }
        if self.count == 0 {
            (self.min, self.max) = (t, t);
        } else {
            (self.min, self.max) = (self.min.min(t), self.max.max(t));
        }
        self.count += 1;
        if !self.histogram && self.exact.len() < Self::EXACT {
            self.exact.push(t);
            return;
        }
        if !self.histogram {
            // The exact list is full: count it into the histogram and free it.
            if self.bins.len() != Self::BINS {
                self.bins = vec![0; Self::BINS];
            }
            for v in std::mem::take(&mut self.exact) {
                self.bins[Self::bin(v)] += 1;
            }
            self.histogram = true;
        }
        self.bins[Self::bin(t)] += 1;
    }

    /// The `q`-quantile (`0 <= q <= 1`) by linear interpolation between order
    /// statistics, as [`quantile`]; `NaN` without times. Exact while at most
    /// [`StepTimes::EXACT`] times were added; otherwise from the bins' centres, kept
    /// within the least and the largest time.
    pub fn quantile(&self, q: f64) -> f64 {
        self.quantiles([q])[0]
    }

    /// Several quantiles ([`StepTimes::quantile`]) from one sorted copy of the times.
    pub fn quantiles<const K: usize>(&self, qs: [f64; K]) -> [f64; K] {
        if !self.histogram {
            let mut v = self.exact.clone();
            // Unstable: no scratch buffer; equal times are indistinguishable.
            v.sort_unstable_by(f64::total_cmp);
            return qs.map(|q| quantile_of_sorted(&v, q));
        }
        qs.map(|q| {
            let pos = q.clamp(0.0, 1.0) * (self.count - 1) as f64;
            let (lo, hi) = (pos.floor() as u64, pos.ceil() as u64);
            let frac = pos - lo as f64;
            let at = |rank: u64| {
                let mut seen = 0;
                for (b, &c) in self.bins.iter().enumerate() {
                    seen += c;
                    if seen > rank {
                        return Self::centre(b).clamp(self.min, self.max);
                    }
                }
                self.max
            };
            at(lo) * (1.0 - frac) + at(hi) * frac
        })
    }
}

/// [`Summary`] built step by step (the same figures as [`Summary::of`], which replays a
/// record through it), in memory that does not grow with the run.
#[derive(Debug, Clone, Default)]
pub struct SummaryBuilder {
    steps: usize,
    tracking: f64,
    input_energy: f64,
    input_deviation: f64,
    max_abs_input: f64,
    fallbacks: usize,
    times: StepTimes,
    last_error: Option<f64>,
    inputs_outside: usize,
    states_outside: usize,
    max_contraction_residual: Option<f64>,
    degraded: usize,
    faults: FaultCounts,
    nonfinite: usize,
}

impl SummaryBuilder {
    /// A builder for a run of `steps` steps (no allocation while they are added).
    pub fn with_capacity(steps: usize) -> Self {
        Self {
            times: StepTimes::with_capacity(steps),
            ..Self::default()
        }
    }

    /// Add a step.
    pub fn push<const N: usize, const M: usize, const P: usize>(
        &mut self,
        r: &StepRecord<N, M, P>,
    ) {
        self.steps += 1;
        self.tracking += r.error_norm;
        self.input_energy += r.input.norm_squared();
        self.input_deviation += (r.input - r.reference_input).norm_squared();
        self.max_abs_input = self.max_abs_input.max(r.input.amax());
        self.fallbacks += usize::from(r.fallback);
        self.times.push(r.step_time);
        self.last_error = Some(r.error_norm);
        self.inputs_outside += usize::from(!r.input_in_box);
        self.states_outside += usize::from(!r.state_in_box);
        // f64::max ignores NaN: the first verified residual replaces the initial NaN.
        self.max_contraction_residual = Some(
            self.max_contraction_residual
                .unwrap_or(f64::NAN)
                .max(r.contraction_residual),
        );
        self.degraded += usize::from(!r.faults.is_empty());
        self.faults.add(r.faults);
        self.nonfinite += r
            .input
            .iter()
            .chain(r.state.iter())
            .filter(|v| !v.is_finite())
            .count();
    }

    /// The columns, once the run has ended (`cost` is `NaN`: the realised cost needs the
    /// scenario, [`crate::Prepared::realised_cost`]).
    pub fn finish<const N: usize>(&self, end: &RunEnd<N>) -> Summary {
        let [median, p95] = self.times.quantiles([0.5, 0.95]);
        let final_error = if end.completed() {
            (end.final_state - end.final_reference).norm()
        } else {
            self.last_error.unwrap_or(f64::NAN)
        };
        Summary {
            steps: self.steps,
            completed: end.completed(),
            // `+ 0.0`: a sum of no terms must not print as "-0.0000".
            tracking: self.tracking + 0.0,
            input_energy: self.input_energy + 0.0,
            input_deviation: self.input_deviation + 0.0,
            cost: f64::NAN,
            max_abs_input: self.max_abs_input,
            fallback_share: if self.steps == 0 {
                0.0
            } else {
                self.fallbacks as f64 / self.steps as f64
            },
            median_step_time: median,
            p95_step_time: p95,
            final_error,
            inputs_in_box: self.inputs_outside == 0,
            // The state that stopped a run (or x_T) is checked too.
            states_in_box: self.states_outside == 0 && end.final_state_in_box,
            max_contraction_residual: self.max_contraction_residual.unwrap_or(f64::NAN),
            degraded_steps: self.degraded,
            faults: self.faults,
            nonfinite_values: self.nonfinite
                + end.final_state.iter().filter(|v| !v.is_finite()).count(),
            inputs_outside_box: self.inputs_outside,
        }
    }
}

impl Summary {
    /// The columns of a run (its record replayed through a [`SummaryBuilder`]).
    pub fn of<const N: usize, const M: usize, const P: usize>(run: &Run<N, M, P>) -> Self {
        let mut b = SummaryBuilder::default();
        run.steps.iter().for_each(|r| b.push(r));
        b.finish(&run.end())
    }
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

/// One bound of [`TheoryBuilder`]: `value(m) <= max(rate^(m - j) scale value(j), floor)`
/// along each chain of fault-free steps `j, ..., m - 1`.
#[derive(Debug, Clone, Copy)]
struct BoundTally {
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
struct Chain {
    start: usize,
    error: f64,
    distance: f64,
    counted: bool,
}

/// [`TheoryCheck`] built step by step (the figures of [`TheoryCheck::with_band`], which
/// replays a record through it), in memory that does not grow with the run.
///
/// The values `|x_m - x*_m|` and `d_m` at `m >= 1` are checked when step `m - 1` had no
/// theory-breaking fault ([`Fault::breaks_theory`]), against the first value of the chain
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
        }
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
        }
    }
}

#[cfg(test)]
mod tests {
    use super::{quantile, quantile_of_sorted, FaultCounts, StepTimes, Summary, TheoryCheck};
    use crate::{Outcome, Run, StepRecord};
    use ctmpc_metric::MetricBounds;
    use ctmpc_model::ForecastModel;
    use ctmpc_mpc::{Applied, Fault, Faults, Status};
    use nalgebra::SVector;
    use proptest::prelude::*;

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

    // The batch check the online `TheoryBuilder` replaced, kept as its oracle.
    /// Check a run against the bounds with the economic band `rho = band`
    /// (docs/theory.md, "The economic band"): `d_k <= max((1-beta)^{k/2} d_0, rho)`, and its
    /// Euclidean consequence with `rho / sqrt(m_lo)`; `band = 0` is [`TheoryCheck::with_tolerance`].
    fn batch_theory<const N: usize, const M: usize, const P: usize>(
        run: &Run<N, M, P>,
        beta: f64,
        bounds: MetricBounds,
        alpha: Option<f64>,
        abs_tol: f64,
        band: f64,
    ) -> TheoryCheck {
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
        TheoryCheck {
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

    /// The batch summary the online `SummaryBuilder` replaced, kept as its oracle.
    fn batch_summary<const N: usize, const M: usize, const P: usize>(
        run: &Run<N, M, P>,
    ) -> Summary {
        let s = &run.steps;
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
        Summary {
            steps: s.len(),
            completed: run.completed(),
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

    /// A step of a synthetic run: `(error, distance, fault)` with a fault code 0 (none),
    /// 1 (noise: keeps the theory) or 2 (domain: breaks it), plus a step time and flags.
    fn record(k: usize, e: f64, d: f64, fault: u8, time: f64, flags: u8) -> StepRecord<2, 1, 1> {
        let faults = match fault {
            1 => Faults::NONE.with(Fault::Noise),
            2 => Faults::NONE.with(Fault::Domain),
            _ => Faults::NONE,
        };
        StepRecord {
            k,
            state: SVector::from([1.0 + e, if flags & 8 != 0 { f64::NAN } else { 1.0 }]),
            reference: SVector::from([1.0, 1.0]),
            input: SVector::from([0.3 * e - 0.1 * d]),
            reference_input: SVector::from([0.05]),
            disturbance: SVector::from([0.01 * k as f64 % 0.3]),
            deterministic: SVector::zeros(),
            price: f64::NAN,
            predicted: SVector::from([0.02 * e]),
            distance: d,
            error_norm: e,
            state_in_box: flags & 1 == 0,
            input_in_box: flags & 2 == 0,
            status: Status::Solved,
            applied: Applied::Optimal,
            fallback: flags & 4 != 0,
            faults,
            iterations: 2,
            kkt_residual: 1e-9,
            contraction_residual: if flags & 16 != 0 { f64::NAN } else { -e },
            step_time: time,
            note: None,
        }
    }

    fn synthetic(
        steps: &[(f64, f64, u8, f64, u8)],
        completed: bool,
        final_e: f64,
        final_d: f64,
    ) -> Run<2, 1, 1> {
        let steps: Vec<_> = steps
            .iter()
            .enumerate()
            .map(|(k, &(e, d, f, t, flags))| record(k, e, d, f, t, flags))
            .collect();
        Run {
            scenario: "synthetic".into(),
            controller: "c".into(),
            plant: "p".into(),
            distance_measure: "d".into(),
            forecast_model: ForecastModel::Deterministic,
            horizon: 1,
            input_lo: SVector::from([-1.0]),
            input_hi: SVector::from([1.0]),
            state_labels: vec!["x1".into(), "x2".into()],
            measured: Vec::new(),
            forecasts: steps.iter().map(|r| r.disturbance).collect(),
            final_state: SVector::from([1.0 + final_e, 1.0]),
            final_state_in_box: final_e < 0.5,
            final_reference: SVector::from([1.0, 1.0]),
            final_distance: final_d,
            outcome: if completed {
                Outcome::Completed
            } else {
                Outcome::Stopped {
                    step: steps.len(),
                    message: "stopped".into(),
                }
            },
            steps,
        }
    }

    /// Bit-for-bit equality of two summaries or checks, NaN equal to NaN (via JSON, where
    /// NaN is `null`, and the debug text of every float).
    fn same<T: std::fmt::Debug>(a: &T, b: &T) -> bool {
        format!("{a:?}") == format!("{b:?}")
    }

    fn value() -> impl Strategy<Value = f64> {
        prop_oneof![
            3 => 0.0..1.0f64,
            1 => Just(0.0),
            1 => Just(f64::NAN),
            1 => 1e-8..1e-5f64,
        ]
    }

    proptest! {
        #![proptest_config(ProptestConfig::with_cases(400))]

        /// The online builders equal the batch computations they replaced, bit for bit,
        /// on runs with faults of both kinds, NaN and zero values, stopped or completed.
        #[test]
        fn builders_equal_the_batch_computations(
            steps in prop::collection::vec(
                (value(), value(), 0u8..3, prop_oneof![1e-6..1e-3f64, Just(f64::NAN)], 0u8..32),
                0..60,
            ),
            completed in any::<bool>(),
            final_e in value(),
            final_d in value(),
            beta in 0.01..0.5f64,
            band in prop_oneof![Just(0.0), 0.0..0.2f64],
        ) {
            let completed = completed && !steps.is_empty();
            let run = synthetic(&steps, completed, final_e, final_d);
            let bounds = MetricBounds { m_lo: 0.5, m_hi: 4.0 };
            let online = TheoryCheck::with_band(&run, beta, bounds, Some(1.2), 1e-6, band);
            let batch = batch_theory(&run, beta, bounds, Some(1.2), 1e-6, band);
            prop_assert!(same(&online, &batch), "{online:?}\n{batch:?}");
            let (a, b) = (Summary::of(&run), batch_summary(&run));
            prop_assert!(same(&a, &b), "{a:?}\n{b:?}");
        }
    }

    #[test]
    fn step_times_are_exact_then_within_the_bin_width() {
        let mut t = StepTimes::default();
        assert!(t.quantile(0.5).is_nan());
        // Times 1..=n microseconds in a scrambled order.
        let n = StepTimes::EXACT + 50_001;
        let time = |i: usize| 1e-6 * (1 + (i * 7919) % n) as f64;
        let mut all = Vec::with_capacity(n);
        for i in 0..n {
            if i == StepTimes::EXACT {
                // Exact while the list holds every time.
                assert_eq!(t.quantile(0.5), quantile(&all, 0.5));
                assert_eq!(t.quantile(0.95), quantile(&all, 0.95));
            }
            t.push(time(i));
            all.push(time(i));
        }
        t.push(f64::NAN);
        for q in [0.0, 0.5, 0.95, 1.0] {
            let (approx, exact) = (t.quantile(q), quantile(&all, q));
            // One bin is 2^(1/64) - 1 = 1.09 % wide; its centre is within 0.55 %.
            assert!(
                (approx / exact - 1.0).abs() < 0.0055,
                "q = {q}: {approx} vs {exact}"
            );
        }
    }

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
