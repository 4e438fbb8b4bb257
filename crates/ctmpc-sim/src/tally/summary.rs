//! What a run amounts to: the comparison-table columns and the checks of the theory.

use ctmpc_mpc::{Fault, Faults, Status};
use serde::{Deserialize, Serialize};

use super::times::StepTimes;
use crate::run::{Run, RunEnd, StepRecord};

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
    /// Steps that hit the opt-in wall-clock deadline (`controller.deadline_us` /
    /// `time_budget`; status `time_budget`): their result depends on the machine's load.
    /// Absent from the JSON when 0 (always, without a deadline).
    #[serde(default, skip_serializing_if = "is_zero")]
    pub deadline_hits: usize,
}

fn is_zero(n: &usize) -> bool {
    *n == 0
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
pub(crate) fn quantile_of_sorted(v: &[f64], q: f64) -> f64 {
    if v.is_empty() {
        return f64::NAN;
    }
    let pos = q.clamp(0.0, 1.0) * (v.len() - 1) as f64;
    let (lo, hi) = (pos.floor() as usize, pos.ceil() as usize);
    let frac = pos - lo as f64;
    v[lo] * (1.0 - frac) + v[hi] * frac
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
    deadline_hits: usize,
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
        self.deadline_hits += usize::from(r.status == Status::TimeBudget);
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
            deadline_hits: self.deadline_hits,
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
