//! The closed loop: plant, actual disturbance, measurement, forecast, reference,
//! controller, and a record of every step.
//!
//! ```text
//! for k in 0..T:
//!     forecast  <- (nu_k measured exactly, nu_hat_{k+1}, ..., nu_hat_{k+H-1})
//!                  (then corrupted by [faults.forecast], if any)
//!     y_k       <- x_k (plus [faults.measurement] noise, or lost)
//!     u_k       <- controller.step(y_k, forecast, x*_k..x*_{k+H})   (timed)
//!     d_k       <- d(x_k, x*_k)                                      (not timed)
//!     record step k with its faults
//!     x_{k+1}   <- f(x_k) + B_u u_k + B_nu nu_k                      (the actual nu_k)
//! ```
//!
//! Every step records its [`Faults`]: those the controller reports (the keep-control
//! policy of [`ctmpc_mpc::KeepControl`]) and those the loop knows of: an actual `nu_k`
//! outside the exogenous box `V` ([`Fault::Disturbance`]), a noisy measurement
//! ([`Fault::Noise`]), a lost forecast ([`Fault::Forecast`]) and a plant that differs
//! from the controllers' model ([`Fault::Mismatch`]).
//!
//! The record is allocated once before the loop (`T` steps and `T H` forecast values), so
//! the loop itself does not touch the heap unless a step falls back because of an error
//! (whose cause becomes the step's note) or a distance fails.

use std::time::Instant;

use ctmpc_model::{Forecast, ForecastModel, Plant, Realisation, Trajectory};
use nalgebra::SVector;
use serde::{Deserialize, Serialize};

use ctmpc_mpc::{Applied, Controller, Fault, Faults, ParameterForecast, Status, StepInput};

use crate::inject::{Injection, Injector};
use crate::{DistanceMeasure, SimError};

/// Everything a closed-loop run needs besides the controller.
#[derive(Debug, Clone, Copy)]
pub struct RunSetup<'a, Pl: ?Sized, const N: usize, const M: usize, const P: usize> {
    /// The scenario's name (for records).
    pub scenario: &'a str,
    /// The plant (the *true* system; controllers carry their own model).
    pub plant: &'a Pl,
    /// The plant's initial state `x_0`.
    pub x0: SVector<f64, N>,
    /// The number of steps `T`.
    pub steps: usize,
    /// The reference; it must hold at least `T + H + 1` states.
    pub reference: &'a Trajectory<N, M, P>,
    /// The disturbance; at least `T + H` values (`T` for a hold-last forecast).
    pub realisation: &'a Realisation<P>,
    /// How the forecast is formed from the realisation.
    pub forecast_model: ForecastModel,
    /// The price of an economic stage cost and how it is forecast (`None`: a cost
    /// without parameters). It must hold `T + H + 1` values.
    pub prices: Option<PriceSeries<'a>>,
    /// The faults injected into the loop (`Injection::default()`: none).
    pub injection: Injection<N, P>,
}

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

impl PriceSeries<'_> {
    /// Fill `out` with the forecast `theta_k..theta_{k+h}` made at step `k`.
    fn forecast(&self, k: usize, out: &mut [f64]) {
        let r = self.realisation;
        for (i, v) in out.iter_mut().enumerate() {
            *v = if i == 0 {
                r.actual[k][0]
            } else {
                match self.model {
                    ForecastModel::Deterministic => r.deterministic[k + i][0],
                    ForecastModel::Perfect => r.actual[k + i][0],
                    ForecastModel::HoldLast => r.actual[k][0],
                }
            };
        }
    }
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
    /// path; see [`Fault`]).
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
}

/// Run the closed loop of `setup` with `controller`, recording `d(x_k, x*_k)` by
/// `distance`. `progress` is ticked once per step.
///
/// A step on which the controller fell back is recorded as a fallback step (with the
/// cause, when an error was behind it); a controller error ends the run with
/// [`Outcome::Stopped`], as does a plant step that is not finite. Those are
/// outcomes, not errors: the record up to that step is returned.
///
/// # Errors
/// [`SimError::TooShort`] when the reference or the realisation does not cover
/// `T + H` steps, [`SimError::Invalid`] for `T = 0` or a controller asking for `H = 0`,
/// [`SimError::Model`] for a non-finite initial state.
pub fn simulate<Pl, C, D, const N: usize, const M: usize, const P: usize>(
    setup: &RunSetup<'_, Pl, N, M, P>,
    controller: &mut C,
    distance: &mut D,
    progress: Option<&indicatif::ProgressBar>,
) -> Result<Run<N, M, P>, SimError>
where
    Pl: Plant<N, M, P> + ?Sized,
    C: Controller<N, M, P> + ?Sized,
    D: DistanceMeasure<N> + ?Sized,
{
    let t = setup.steps;
    let h = controller.horizon();
    if t == 0 {
        return Err(SimError::invalid("steps", "must be at least 1"));
    }
    if h == 0 {
        return Err(SimError::invalid(
            "controller horizon",
            "must be at least 1 (the forecast holds the measurement)",
        ));
    }
    ctmpc_model::check_finite("initial state", &setup.x0)?;
    // Every length below is at most t + h + 1; the record needs t (H forecast values
    // each): refuse sizes that overflow instead of panicking or aborting in an allocation.
    if t.checked_add(h)
        .and_then(|v| v.checked_add(1))
        .and_then(|_| t.checked_mul(h))
        .is_none()
    {
        return Err(SimError::invalid(
            "steps",
            format!("T = {t} with a controller horizon of {h} overflows the record's size"),
        ));
    }
    if setup.reference.states.len() < t + h + 1 {
        return Err(SimError::TooShort {
            what: "reference trajectory".into(),
            needed: t + h + 1,
            got: setup.reference.states.len(),
        });
    }
    let r = setup.reference;
    if r.inputs.len() < t + h || r.exogenous.len() < t + h {
        return Err(SimError::TooShort {
            what: "reference inputs / exogenous inputs".into(),
            needed: t + h,
            got: r.inputs.len().min(r.exogenous.len()),
        });
    }
    let needed = match setup.forecast_model {
        ForecastModel::HoldLast => t,
        _ => t + h - 1,
    };
    let got = setup
        .realisation
        .actual
        .len()
        .min(setup.realisation.deterministic.len());
    if got < needed.max(1) {
        return Err(SimError::TooShort {
            what: "disturbance realisation".into(),
            needed: needed.max(1),
            got,
        });
    }
    if let Some(p) = &setup.prices {
        let got = p
            .realisation
            .actual
            .len()
            .min(p.realisation.deterministic.len());
        if got < t + h + 1 {
            return Err(SimError::TooShort {
                what: "price realisation".into(),
                needed: t + h + 1,
                got,
            });
        }
    }
    controller.reset();
    let plant = setup.plant;
    let (xb, ub) = (plant.state_box(), plant.input_box());
    let mut steps = Vec::with_capacity(t);
    let measures = setup.injection.measures();
    let mut measured_log = Vec::with_capacity(if measures { t } else { 0 });
    let mut forecasts = Vec::with_capacity(t * h);
    let mut forecast = Forecast::<P>::with_capacity(h);
    let mut x = setup.x0;
    let mut outcome = Outcome::Completed;
    let mut predicted = setup.realisation.actual[0];
    let mut theta = vec![0.0; if setup.prices.is_some() { h + 1 } else { 0 }];
    let mut injector = Injector::new(setup.injection);
    let corrupts = setup.injection.corrupts_forecast();
    let mut corrupted = Forecast::<P>::with_capacity(if corrupts { h } else { 0 });
    let vb = plant.exogenous_box();
    for k in 0..t {
        setup
            .forecast_model
            .forecast(k, h, setup.realisation, &mut forecast)?;
        let mut faults = injector.standing();
        let forecast = if corrupts {
            faults = faults.union(injector.corrupt(&forecast, &mut corrupted));
            &corrupted
        } else {
            &forecast
        };
        let (measured, noise) = injector.measure(&x);
        faults = faults.union(noise);
        let nu = setup.realisation.actual[k];
        if !vb.contains(&nu) {
            faults.insert(Fault::Disturbance);
        }
        let xr = setup.reference.states[k];
        if let Some(p) = &setup.prices {
            p.forecast(k, &mut theta);
        }
        let input = StepInput::new(k, &measured, forecast, &setup.reference.states[k..=k + h])
            .with_reference_inputs(&setup.reference.inputs[k..k + h])
            .with_parameters(ParameterForecast::new(
                &theta,
                usize::from(!theta.is_empty()),
            ));
        let t0 = Instant::now();
        let result = controller.step(&input);
        let step_time = t0.elapsed().as_secs_f64();
        let (u, report) = match result {
            Ok(step) => step,
            Err(e) => {
                outcome = Outcome::Stopped {
                    step: k,
                    message: format!("controller `{}` failed at step {k}: {e}", controller.name()),
                };
                break;
            }
        };
        let fallback = report.applied == Applied::Fallback;
        // The cause of a fallback, when an error was behind it (allocates only then).
        let mut note = if fallback {
            controller
                .fallback_cause()
                .map(|e| format!("fallback ({}): {e}", report.status))
        } else {
            None
        };
        let faults = faults.union(report.faults);
        if measures {
            measured_log.push(measured);
        }
        let d = match distance.distance(&xr, &x) {
            Ok(d) => d,
            Err(msg) => {
                note = Some(match note {
                    Some(n) => format!("{n}; distance: {msg}"),
                    None => format!("distance: {msg}"),
                });
                f64::NAN
            }
        };
        steps.push(StepRecord {
            k,
            state: x,
            reference: xr,
            input: u,
            reference_input: setup.reference.inputs[k],
            disturbance: nu,
            deterministic: setup.realisation.deterministic[k],
            price: theta.first().copied().unwrap_or(f64::NAN),
            predicted,
            distance: d,
            error_norm: (x - xr).norm(),
            state_in_box: xb.contains(&x),
            input_in_box: ub.contains(&u),
            status: report.status,
            applied: report.applied,
            fallback,
            faults,
            iterations: report.iterations,
            kkt_residual: report.kkt_residual,
            contraction_residual: report.max_contraction_residual,
            step_time,
            note: note.map(String::into_boxed_str),
        });
        forecasts.extend_from_slice(forecast.as_slice());
        predicted = match forecast.as_slice().get(1) {
            Some(v) => *v,
            None => one_step_prediction(setup.forecast_model, k, setup.realisation),
        };
        progress.inspect(|p| p.inc(1));
        match plant.step(&x, &u, &nu) {
            Ok(next) => x = next,
            Err(e) => {
                outcome = Outcome::Stopped {
                    step: k,
                    message: format!("plant step {k} failed: {e}"),
                };
                break;
            }
        }
    }
    if let (Some(p), Outcome::Stopped { .. }) = (progress, &outcome) {
        // Complete the bar's share of this run.
        p.inc(t.saturating_sub(steps.len()) as u64);
    }
    let final_reference = setup.reference.states[steps.len()];
    let final_distance = if outcome == Outcome::Completed {
        distance.distance(&final_reference, &x).unwrap_or(f64::NAN)
    } else {
        f64::NAN
    };
    Ok(Run {
        scenario: setup.scenario.to_string(),
        controller: controller.name().to_string(),
        plant: plant.name().to_string(),
        distance_measure: distance.name().to_string(),
        forecast_model: setup.forecast_model,
        horizon: h,
        input_lo: *ub.lo(),
        input_hi: *ub.hi(),
        state_labels: plant.state_labels(),
        steps,
        measured: measured_log,
        forecasts,
        final_state: x,
        final_state_in_box: xb.contains(&x),
        final_reference,
        final_distance,
        outcome,
    })
}

/// The forecast model's prediction of `nu_{k+1}` made at step `k` (for `H = 1`, where the
/// forecast holds only the measurement).
fn one_step_prediction<const P: usize>(
    model: ForecastModel,
    k: usize,
    realisation: &Realisation<P>,
) -> SVector<f64, P> {
    let fallback = realisation.actual[k];
    match model {
        ForecastModel::Deterministic => realisation.deterministic.get(k + 1).copied(),
        ForecastModel::Perfect => realisation.actual.get(k + 1).copied(),
        ForecastModel::HoldLast => Some(fallback),
    }
    .unwrap_or(fallback)
}
