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
//! Each step's record goes to a [`RecordSink`]: [`simulate`] collects them into a [`Run`]
//! (allocated once before the loop, `T` steps and `T H` forecast values, so the loop
//! itself does not touch the heap unless a step falls back because of an error, whose
//! cause becomes the step's note, or a distance fails); [`simulate_into`] hands them to
//! any sink, e.g. [`crate::stream::StreamSink`], which writes them to disk as they come
//! and keeps a bounded selection for the plots, so that the memory of a run does not grow
//! with `T`.

use std::time::Instant;

use ctmpc_model::{Forecast, ForecastModel, Plant, Realisation, Trajectory};
use nalgebra::SVector;

use ctmpc_mpc::{Applied, Controller, Fault, ParameterForecast, StepInput};

use super::inject::Injector;
use super::record::{Outcome, PriceSeries, Run, RunEnd, RunHeader, StepRecord};
use super::sink::{Collect, RecordSink};
use super::DistanceMeasure;
use crate::prepare::Injection;
use crate::SimError;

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

/// Run the closed loop of `setup` with `controller`, recording `d(x_k, x*_k)` by
/// `distance`, and return the whole record ([`simulate_into`] with [`Collect`]).
///
/// # Errors
/// As [`simulate_into`].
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
    let mut sink = Collect::default();
    simulate_into(setup, controller, distance, &mut sink, progress)?;
    sink.into_run().ok_or_else(unended)
}

/// The error of a sink asked for its run before the run ended (a defect of the caller).
pub(crate) fn unended() -> SimError {
    SimError::invalid("record", "the run ended without its end record")
}

/// Run the closed loop of `setup` with `controller`, recording `d(x_k, x*_k)` by
/// `distance` into `sink`. `progress` is ticked once per step. Returns how the run ended
/// (what the sink was given last).
///
/// A step on which the controller fell back is recorded as a fallback step (with the
/// cause, when an error was behind it); a controller error ends the run with
/// [`Outcome::Stopped`], as does a plant step that is not finite. Those are
/// outcomes, not errors: the record up to that step is kept.
///
/// # Errors
/// [`SimError::TooShort`] when the reference or the realisation does not cover
/// `T + H` steps, [`SimError::Invalid`] for `T = 0` or a controller asking for `H = 0`,
/// [`SimError::Model`] for a non-finite initial state; the sink's errors.
pub fn simulate_into<Pl, C, D, S, const N: usize, const M: usize, const P: usize>(
    setup: &RunSetup<'_, Pl, N, M, P>,
    controller: &mut C,
    distance: &mut D,
    sink: &mut S,
    progress: Option<&indicatif::ProgressBar>,
) -> Result<RunEnd<N>, SimError>
where
    Pl: Plant<N, M, P> + ?Sized,
    C: Controller<N, M, P> + ?Sized,
    D: DistanceMeasure<N> + ?Sized,
    S: RecordSink<N, M, P> + ?Sized,
{
    let t = setup.steps;
    let h = controller.horizon();
    check_sizes(t, h, &setup.x0)?;
    if setup.reference.states.len() < t + h + 1 {
        return Err(SimError::TooShort {
            what: "reference trajectory".into(),
            needed: t + h + 1,
            formula: format!("T + N + 1 = {t} + {h} + 1: states 0..=T+N"),
            got: setup.reference.states.len(),
        });
    }
    let r = setup.reference;
    if r.inputs.len() < t + h || r.exogenous.len() < t + h {
        return Err(SimError::TooShort {
            what: "reference inputs / exogenous inputs".into(),
            needed: t + h,
            formula: format!("T + N = {t} + {h}: steps 0..T+N-1"),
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
            formula: match setup.forecast_model {
                ForecastModel::HoldLast => {
                    format!("T = {t}: a hold-last forecast reads no step beyond the run")
                }
                _ => {
                    format!("T + N - 1 = {t} + {h} - 1: the last forecast covers steps T-1..T+N-2")
                }
            },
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
                formula: format!("T + N + 1 = {t} + {h} + 1: steps 0..=T+N"),
                got,
            });
        }
    }
    let spec = LoopSpec {
        scenario: setup.scenario,
        plant: setup.plant,
        x0: setup.x0,
        steps: t,
        forecast_model: setup.forecast_model,
        price_model: setup.prices.map(|p| p.model),
        injection: setup.injection,
    };
    let mut inputs = Materialised {
        reference: setup.reference,
        realisation: setup.realisation,
        prices: setup.prices.map(|p| p.realisation),
    };
    run_loop(&spec, &mut inputs, controller, distance, sink, progress)
}

/// `T >= 1`, `H >= 1`, a finite `x_0`, and sizes that do not overflow.
pub(crate) fn check_sizes<const N: usize>(
    t: usize,
    h: usize,
    x0: &SVector<f64, N>,
) -> Result<(), SimError> {
    if t == 0 {
        return Err(SimError::invalid("steps", "must be at least 1"));
    }
    if h == 0 {
        return Err(SimError::invalid(
            "controller horizon",
            "must be at least 1 (the forecast holds the measurement)",
        ));
    }
    ctmpc_model::check_finite("initial state", x0)?;
    // Every length is at most t + h + 1; the record needs t (H forecast values each):
    // refuse sizes that overflow instead of panicking or aborting in an allocation.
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
    Ok(())
}

/// What a closed-loop run needs besides the controller and its data ([`RunInputs`]).
#[derive(Debug, Clone, Copy)]
pub(crate) struct LoopSpec<'a, Pl: ?Sized, const N: usize, const P: usize> {
    pub(crate) scenario: &'a str,
    pub(crate) plant: &'a Pl,
    pub(crate) x0: SVector<f64, N>,
    pub(crate) steps: usize,
    pub(crate) forecast_model: ForecastModel,
    /// How the price is forecast (`None`: no price).
    pub(crate) price_model: Option<ForecastModel>,
    pub(crate) injection: Injection<N, P>,
}

/// The data of a run read step by step with a look-ahead of `H`: the reference, the
/// disturbance (actual and deterministic) and the price.
pub(crate) trait RunInputs<const N: usize, const M: usize, const P: usize> {
    /// Make step `k`'s data readable: `x*_k..=x*_{k+h}`, `u*_k..u*_{k+h}`, `nu_k..=nu_{k+h}`
    /// and `theta_k..=theta_{k+h}` where the run has them. Called for `k = 0, 1, ...` in
    /// order; the data before `k` may be forgotten.
    fn reach(&mut self, k: usize, h: usize) -> Result<(), SimError>;
    /// `x*_k..x*_{k+len-1}` (empty outside what was reached).
    fn reference_states(&self, k: usize, len: usize) -> &[SVector<f64, N>];
    /// `u*_k..u*_{k+len-1}` (empty outside what was reached).
    fn reference_inputs(&self, k: usize, len: usize) -> &[SVector<f64, M>];
    /// `nu_k`, `None` beyond the data.
    fn actual(&self, k: usize) -> Option<SVector<f64, P>>;
    /// The deterministic part of `nu_k`, `None` beyond the data.
    fn deterministic(&self, k: usize) -> Option<SVector<f64, P>>;
    /// `(theta_k, its deterministic part)`, `None` without a price or beyond it.
    fn price(&self, k: usize) -> Option<(f64, f64)>;
}

/// The data of a [`RunSetup`], all in memory.
pub(crate) struct Materialised<'a, const N: usize, const M: usize, const P: usize> {
    reference: &'a Trajectory<N, M, P>,
    realisation: &'a Realisation<P>,
    prices: Option<&'a Realisation<1>>,
}

impl<const N: usize, const M: usize, const P: usize> RunInputs<N, M, P>
    for Materialised<'_, N, M, P>
{
    fn reach(&mut self, _: usize, _: usize) -> Result<(), SimError> {
        Ok(())
    }

    fn reference_states(&self, k: usize, len: usize) -> &[SVector<f64, N>] {
        self.reference.states.get(k..k + len).unwrap_or(&[])
    }

    fn reference_inputs(&self, k: usize, len: usize) -> &[SVector<f64, M>] {
        self.reference.inputs.get(k..k + len).unwrap_or(&[])
    }

    fn actual(&self, k: usize) -> Option<SVector<f64, P>> {
        self.realisation.actual.get(k).copied()
    }

    fn deterministic(&self, k: usize) -> Option<SVector<f64, P>> {
        self.realisation.deterministic.get(k).copied()
    }

    fn price(&self, k: usize) -> Option<(f64, f64)> {
        let p = self.prices?;
        Some((p.actual.get(k)?[0], p.deterministic.get(k)?[0]))
    }
}

/// A window of a series generated in order: values `base..base + len` held, the oldest
/// forgotten in blocks, in a buffer allocated once (no allocation while it slides).
#[derive(Debug, Clone)]
pub(crate) struct Sliding<T> {
    base: usize,
    buf: Vec<T>,
}

impl<T: Copy> Sliding<T> {
    /// An empty window that holds `look_ahead + 1` values without reallocating.
    pub(crate) fn new(look_ahead: usize) -> Self {
        Self {
            base: 0,
            buf: Vec::with_capacity(4 * (look_ahead + 2)),
        }
    }

    /// The index after the last value held.
    pub(crate) fn end(&self) -> usize {
        self.base + self.buf.len()
    }

    /// Append the value at index [`Sliding::end`].
    pub(crate) fn push(&mut self, v: T) {
        self.buf.push(v);
    }

    /// Forget the values before `k` once they fill half the buffer.
    pub(crate) fn forget_before(&mut self, k: usize) {
        let n = k.saturating_sub(self.base).min(self.buf.len());
        if 2 * n >= self.buf.capacity() {
            self.buf.drain(..n);
            self.base += n;
        }
    }

    /// The value at `k`.
    pub(crate) fn get(&self, k: usize) -> Option<T> {
        k.checked_sub(self.base)
            .and_then(|i| self.buf.get(i))
            .copied()
    }

    /// The values at `k..k + len` (empty unless all are held).
    pub(crate) fn slice(&self, k: usize, len: usize) -> &[T] {
        k.checked_sub(self.base)
            .and_then(|i| self.buf.get(i..i + len))
            .unwrap_or(&[])
    }
}

/// The price forecast at step `k`: element 0 the actual current price, element `i` the
/// model's forecast of `theta_{k+i}` (the deterministic part, the actual value, or the
/// current price held).
pub(crate) fn price_forecast<I, const N: usize, const M: usize, const P: usize>(
    model: ForecastModel,
    inputs: &I,
    k: usize,
    out: &mut [f64],
) -> Result<(), SimError>
where
    I: RunInputs<N, M, P> + ?Sized,
{
    let len = out.len();
    let short = |needed: usize| SimError::TooShort {
        what: "price realisation".into(),
        needed,
        formula: format!("the forecast of {len} prices from step k = {k}"),
        got: needed - 1,
    };
    let (now, _) = inputs.price(k).ok_or_else(|| short(k + 1))?;
    for (i, v) in out.iter_mut().enumerate() {
        *v = if i == 0 {
            now
        } else {
            let (actual, deterministic) = inputs.price(k + i).ok_or_else(|| short(k + i + 1))?;
            match model {
                ForecastModel::Deterministic => deterministic,
                ForecastModel::Perfect => actual,
                ForecastModel::HoldLast => now,
            }
        };
    }
    Ok(())
}

/// The closed loop ([`simulate_into`]) on data read through `inputs`.
pub(crate) fn run_loop<Pl, I, C, D, S, const N: usize, const M: usize, const P: usize>(
    spec: &LoopSpec<'_, Pl, N, P>,
    inputs: &mut I,
    controller: &mut C,
    distance: &mut D,
    sink: &mut S,
    progress: Option<&indicatif::ProgressBar>,
) -> Result<RunEnd<N>, SimError>
where
    Pl: Plant<N, M, P> + ?Sized,
    I: RunInputs<N, M, P> + ?Sized,
    C: Controller<N, M, P> + ?Sized,
    D: DistanceMeasure<N> + ?Sized,
    S: RecordSink<N, M, P> + ?Sized,
{
    let t = spec.steps;
    let h = controller.horizon();
    check_sizes(t, h, &spec.x0)?;
    let missing = |what: &str, k: usize| SimError::TooShort {
        what: what.into(),
        needed: k + 1,
        formula: format!("step k = {k} is read"),
        got: k,
    };
    controller.reset();
    let plant = spec.plant;
    let (xb, ub) = (plant.state_box(), plant.input_box());
    let measures = spec.injection.measures();
    sink.begin(&RunHeader {
        scenario: spec.scenario.to_string(),
        controller: controller.name().to_string(),
        plant: plant.name().to_string(),
        distance_measure: distance.name().to_string(),
        forecast_model: spec.forecast_model,
        horizon: h,
        steps: t,
        measured: measures,
        input_lo: *ub.lo(),
        input_hi: *ub.hi(),
        state_labels: plant.state_labels(),
    })?;
    let mut ran = 0;
    let mut forecast = Forecast::<P>::with_capacity(h);
    let mut x = spec.x0;
    let mut outcome = Outcome::Completed;
    inputs.reach(0, h)?;
    let mut predicted = inputs
        .actual(0)
        .ok_or_else(|| missing("disturbance realisation", 0))?;
    let mut theta = vec![0.0; if spec.price_model.is_some() { h + 1 } else { 0 }];
    let mut injector = Injector::new(spec.injection);
    let corrupts = spec.injection.corrupts_forecast();
    let mut corrupted = Forecast::<P>::with_capacity(if corrupts { h } else { 0 });
    let vb = plant.exogenous_box();
    let _loop = super::own::Interrupt::loop_running();
    for k in 0..t {
        if super::own::Interrupt::requested() {
            outcome = Outcome::Interrupted { step: k };
            super::own::Interrupt::note_stop(k);
            break;
        }
        inputs.reach(k, h)?;
        spec.forecast_model.forecast_from(
            k,
            h,
            |j| inputs.actual(j),
            |j| inputs.deterministic(j),
            &mut forecast,
        )?;
        let mut faults = injector.standing();
        let forecast = if corrupts {
            faults = faults.union(injector.corrupt(&forecast, &mut corrupted));
            &corrupted
        } else {
            &forecast
        };
        let (measured, noise) = injector.measure(&x);
        faults = faults.union(noise);
        let nu = inputs
            .actual(k)
            .ok_or_else(|| missing("disturbance realisation", k))?;
        if !vb.contains(&nu) {
            faults.insert(Fault::Disturbance);
        }
        let window = inputs.reference_states(k, h + 1);
        let reference_inputs = inputs.reference_inputs(k, h);
        let (Some(&xr), Some(&ur)) = (window.first(), reference_inputs.first()) else {
            return Err(missing("reference trajectory", k + h));
        };
        if let Some(model) = spec.price_model {
            price_forecast(model, &*inputs, k, &mut theta)?;
        }
        let input = StepInput::new(k, &measured, forecast, window)
            .with_reference_inputs(reference_inputs)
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
        let record = StepRecord {
            k,
            state: x,
            reference: xr,
            input: u,
            reference_input: ur,
            disturbance: nu,
            deterministic: inputs.deterministic(k).unwrap_or(nu),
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
        };
        sink.step(record, measures.then_some(&measured), forecast.as_slice())?;
        ran += 1;
        predicted = match forecast.as_slice().get(1) {
            Some(v) => *v,
            None => one_step_prediction(spec.forecast_model, k, &*inputs),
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
    if let (Some(p), Outcome::Stopped { .. } | Outcome::Interrupted { .. }) = (progress, &outcome) {
        // Complete the bar's share of this run.
        p.inc(t.saturating_sub(ran) as u64);
    }
    let final_reference = inputs
        .reference_states(ran, 1)
        .first()
        .copied()
        .ok_or_else(|| missing("reference trajectory", ran))?;
    let final_distance = if outcome == Outcome::Completed {
        distance.distance(&final_reference, &x).unwrap_or(f64::NAN)
    } else {
        f64::NAN
    };
    let end = RunEnd {
        steps: ran,
        final_state: x,
        final_state_in_box: xb.contains(&x),
        final_reference,
        final_distance,
        outcome,
    };
    sink.end(&end)?;
    Ok(end)
}

/// The forecast model's prediction of `nu_{k+1}` made at step `k` (for `H = 1`, where the
/// forecast holds only the measurement).
pub(crate) fn one_step_prediction<I, const N: usize, const M: usize, const P: usize>(
    model: ForecastModel,
    k: usize,
    inputs: &I,
) -> SVector<f64, P>
where
    I: RunInputs<N, M, P> + ?Sized,
{
    let now = inputs.actual(k).unwrap_or_else(SVector::zeros);
    match model {
        ForecastModel::Deterministic => inputs.deterministic(k + 1),
        ForecastModel::Perfect => inputs.actual(k + 1),
        ForecastModel::HoldLast => Some(now),
    }
    .unwrap_or(now)
}
