//! The record of a run: its header, one record per step, how it ended.

use ctmpc_model::{ForecastModel, Realisation};
use ctmpc_mpc::{Applied, Faults, Status};
use nalgebra::SVector;
use serde::{Deserialize, Serialize};

/// A realised price (the one parameter of [`ctmpc_mpc::EconomicCost`]) and its forecast
/// model. At step `k` the controller is given `theta_k, ..., theta_{k+H}`: element 0 the
/// actual current price, element `i` the model's forecast of `theta_{k+i}` (the
/// deterministic part, the actual value, or the current price held).
#[derive(Debug, Clone, Copy)]
pub struct PriceSeries<'a> {
    /// The realised price.
    pub realisation: &'a Realisation<1>,
    /// How it is forecast.
    pub model: ForecastModel,
}

/// One step of the record.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct StepRecord<const N: usize, const M: usize, const P: usize> {
    /// The step index `k`.
    pub k: usize,
    /// The plant state `x_k`.
    pub state: SVector<f64, N>,
    /// The reference state `x*_k`.
    pub reference: SVector<f64, N>,
    /// The applied input `u_k`.
    pub input: SVector<f64, M>,
    /// The reference input `u*_k`.
    pub reference_input: SVector<f64, M>,
    /// The actual disturbance `nu_k` (measured exactly and given to the controller).
    pub disturbance: SVector<f64, P>,
    /// Its noise-free (deterministic) part.
    pub deterministic: SVector<f64, P>,
    /// The actual price `theta_k` of an economic cost (`NaN` without one).
    #[serde(with = "crate::nan_null")]
    pub price: f64,
    /// The one-step-ahead forecast of `nu_k` made at step `k - 1` (`nu_k` itself at
    /// `k = 0`): what the controller expected to act now.
    pub predicted: SVector<f64, P>,
    /// `d(x_k, x*_k)` by the run's distance measure (`NaN` if it failed).
    #[serde(with = "crate::nan_null")]
    pub distance: f64,
    /// `|x_k - x*_k|`.
    #[serde(with = "crate::nan_null")]
    pub error_norm: f64,
    /// Whether `x_k` lies in the plant's state box.
    pub state_in_box: bool,
    /// Whether `u_k` lies in the plant's input box.
    pub input_in_box: bool,
    /// The status of the controller's horizon problem.
    pub status: Status,
    /// Which input the controller applied (and so why).
    pub applied: Applied,
    /// Whether `u_k` was a fallback input (`applied == Applied::Fallback`).
    pub fallback: bool,
    /// What departed from the theory's assumptions at this step (empty on the normal
    /// path; see [`Fault`](ctmpc_mpc::Fault)).
    pub faults: Faults,
    /// Solver iterations.
    pub iterations: usize,
    /// The controller's KKT residual (`NaN` when none).
    #[serde(with = "crate::nan_null")]
    pub kkt_residual: f64,
    /// The controller's verified contraction residual (eq. cc_predH; `<= 0` holds, `NaN`
    /// when not verified).
    #[serde(with = "crate::nan_null")]
    pub contraction_residual: f64,
    /// Wall time of the controller's step, in seconds.
    #[serde(with = "crate::nan_null")]
    pub step_time: f64,
    /// A note (why a fallback was taken, a distance failure, ...).
    pub note: Option<Box<str>>,
}

/// How a run ended.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(tag = "outcome", rename_all = "snake_case")]
#[non_exhaustive]
pub enum Outcome {
    /// All `T` steps ran.
    Completed,
    /// The run stopped at `step` (a controller failure without fallback, or a plant step
    /// that was not finite). The steps before it are recorded.
    Stopped {
        /// The step at which it stopped.
        step: usize,
        /// Why.
        message: String,
    },
    /// An interrupt (SIGINT, SIGTERM, SIGHUP; [`crate::run::own::Interrupt`]) stopped the
    /// run at the boundary of `step`: steps `0..step` ran and are recorded.
    Interrupted {
        /// The first step that did not run.
        step: usize,
    },
}

impl Outcome {
    /// Whether an interrupt ended the run.
    pub fn is_interrupted(&self) -> bool {
        matches!(self, Outcome::Interrupted { .. })
    }
}

/// The record of a closed-loop run.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Run<const N: usize, const M: usize, const P: usize> {
    /// The scenario's name.
    pub scenario: String,
    /// The controller's name.
    pub controller: String,
    /// The plant's name.
    pub plant: String,
    /// The distance measure's name.
    pub distance_measure: String,
    /// The forecast model.
    pub forecast_model: ForecastModel,
    /// The forecast length `H` the controller asked for.
    pub horizon: usize,
    /// The input box, lower corner.
    pub input_lo: SVector<f64, M>,
    /// The input box, upper corner.
    pub input_hi: SVector<f64, M>,
    /// State labels for plots.
    pub state_labels: Vec<String>,
    /// One record per step that ran.
    pub steps: Vec<StepRecord<N, M, P>>,
    /// The states the controller was given, `y_k`, one per step, when the scenario
    /// injects measurement faults (NaN components for a lost measurement); empty
    /// otherwise, when the controller was given `x_k` itself (see [`Run::measured_at`]).
    #[serde(default, with = "crate::nan_null::vectors")]
    pub measured: Vec<SVector<f64, N>>,
    /// The forecasts, `H` values per step, step after step (`forecasts[k H + i]` is
    /// element `i` of the forecast at step `k`; element 0 is the measurement).
    pub forecasts: Vec<SVector<f64, P>>,
    /// The state after the last step, `x_T`; for a run that stopped, the state at the step
    /// that stopped it (not in `steps`).
    pub final_state: SVector<f64, N>,
    /// Whether `final_state` lies in the plant's state box.
    pub final_state_in_box: bool,
    /// `x*_T`.
    pub final_reference: SVector<f64, N>,
    /// `d(x_T, x*_T)`.
    #[serde(with = "crate::nan_null")]
    pub final_distance: f64,
    /// How the run ended.
    pub outcome: Outcome,
}

impl<const N: usize, const M: usize, const P: usize> Run<N, M, P> {
    /// The forecast made at step `k` (`H` values), if that step ran.
    pub fn forecast_at(&self, k: usize) -> Option<&[SVector<f64, P>]> {
        self.forecasts.get(k * self.horizon..(k + 1) * self.horizon)
    }

    /// The state the controller was given at step `k` (`x_k` without measurement
    /// faults), if that step ran.
    pub fn measured_at(&self, k: usize) -> Option<SVector<f64, N>> {
        self.measured
            .get(k)
            .copied()
            .or_else(|| self.steps.get(k).map(|r| r.state))
    }

    /// The distances `d_0, ..., d_T` (the last one after the final step).
    pub fn distances(&self) -> Vec<f64> {
        let last = (self.outcome == Outcome::Completed).then_some(self.final_distance);
        // Allocated once at its length (a push after a `collect` would double it).
        let mut d = Vec::with_capacity(self.steps.len() + usize::from(last.is_some()));
        d.extend(self.steps.iter().map(|s| s.distance).chain(last));
        d
    }

    /// Whether all `T` steps ran.
    pub fn completed(&self) -> bool {
        self.outcome == Outcome::Completed
    }

    /// A run from its header, its records and how it ended.
    pub fn from_parts(
        h: RunHeader<N, M>,
        steps: Vec<StepRecord<N, M, P>>,
        measured: Vec<SVector<f64, N>>,
        forecasts: Vec<SVector<f64, P>>,
        e: RunEnd<N>,
    ) -> Self {
        Self {
            scenario: h.scenario,
            controller: h.controller,
            plant: h.plant,
            distance_measure: h.distance_measure,
            forecast_model: h.forecast_model,
            horizon: h.horizon,
            input_lo: h.input_lo,
            input_hi: h.input_hi,
            state_labels: h.state_labels,
            steps,
            measured,
            forecasts,
            final_state: e.final_state,
            final_state_in_box: e.final_state_in_box,
            final_reference: e.final_reference,
            final_distance: e.final_distance,
            outcome: e.outcome,
        }
    }

    /// How the run ended (the parts of the record after its last step).
    pub fn end(&self) -> RunEnd<N> {
        RunEnd {
            steps: self.steps.len(),
            final_state: self.final_state,
            final_state_in_box: self.final_state_in_box,
            final_reference: self.final_reference,
            final_distance: self.final_distance,
            outcome: self.outcome.clone(),
        }
    }
}

/// The parts of a run's record known before its first step (a [`RecordSink`](crate::run::RecordSink)'s
/// [`RecordSink::begin`](crate::run::RecordSink::begin)).
#[derive(Debug, Clone, PartialEq)]
pub struct RunHeader<const N: usize, const M: usize> {
    /// The scenario's name.
    pub scenario: String,
    /// The controller's name.
    pub controller: String,
    /// The plant's name.
    pub plant: String,
    /// The distance measure's name.
    pub distance_measure: String,
    /// The forecast model.
    pub forecast_model: ForecastModel,
    /// The forecast length `H` the controller asked for.
    pub horizon: usize,
    /// The number of steps `T` the run is asked to take (fewer run if it stops).
    pub steps: usize,
    /// Whether each step comes with the measured state `y_k` (measurement faults are
    /// injected; otherwise the controller is given `x_k` itself).
    pub measured: bool,
    /// The input box, lower corner.
    pub input_lo: SVector<f64, M>,
    /// The input box, upper corner.
    pub input_hi: SVector<f64, M>,
    /// State labels for plots.
    pub state_labels: Vec<String>,
}

/// The parts of a run's record known after its last step ([`RecordSink::end`](crate::run::RecordSink::end)).
#[derive(Debug, Clone, PartialEq)]
pub struct RunEnd<const N: usize> {
    /// The steps that ran (`T` for a completed run).
    pub steps: usize,
    /// The state after the last step, `x_T`; for a run that stopped, the state at the step
    /// that stopped it.
    pub final_state: SVector<f64, N>,
    /// Whether `final_state` lies in the plant's state box.
    pub final_state_in_box: bool,
    /// `x*_T` (the reference at the step that stopped a run).
    pub final_reference: SVector<f64, N>,
    /// `d(x_T, x*_T)` (`NaN` for a run that stopped).
    pub final_distance: f64,
    /// How the run ended.
    pub outcome: Outcome,
}

impl<const N: usize> RunEnd<N> {
    /// Whether all `T` steps ran.
    pub fn completed(&self) -> bool {
        self.outcome == Outcome::Completed
    }
}
