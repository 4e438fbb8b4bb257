//! Keeping control under faults: a controller wrapper that applies a defined input at
//! every step, whatever the measurement, the forecast or the controller does
//! (docs/design.md, "Keeping control").
//!
//! ```text
//! x_k not finite                 -> hold the last good input            (Fault::Measurement)
//! forecast value outside V       -> clamp it into V                     (Fault::Forecast)
//! x_k outside the metric domain  -> contracting feedback at proj(x_k),
//!                                   saturated to U                      (Fault::Domain)
//! controller error               -> contracting feedback at x_k, else
//!                                   hold the last good input            (Fault::Controller)
//! otherwise                      -> the controller's own step (its own fallback on a
//!                                   non-converged SQP is the paper's Cor. cccontroller)
//! ```
//!
//! Every departure is recorded in the step's [`StepReport::faults`]; nothing is silent.

use ctmpc_model::{BoxSet, Forecast};
use nalgebra::SVector;

use crate::{Applied, Controller, Fault, Faults, MpcError, Status, StepInput, StepReport};

/// A controller that keeps control: the `primary` controller (the CCMPC, say) on the
/// normal path, the contracting feedback `fallback` (a [`crate::FeedbackController`]
/// with saturation) where the primary cannot act, and the last good input where neither
/// can. The policy is in the module documentation and in docs/design.md.
///
/// It allocates only at the first step (the clamped forecast's buffer) and when a fault
/// has an error behind it (kept for [`Controller::fallback_cause`]).
pub struct KeepControl<C, F, const N: usize, const M: usize, const P: usize> {
    primary: C,
    fallback: F,
    domain: BoxSet<N>,
    input_box: BoxSet<M>,
    exogenous_box: BoxSet<P>,
    clamped: Forecast<P>,
    last_good: Option<SVector<f64, M>>,
    cause: Option<MpcError>,
}

impl<C, F, const N: usize, const M: usize, const P: usize> KeepControl<C, F, N, M, P>
where
    C: Controller<N, M, P>,
    F: Controller<N, M, P>,
{
    /// Wrap `primary`, with `fallback` applied where it cannot act. `domain` is the
    /// metric's domain (where the Riemannian distance is defined), `input_box` the
    /// plant's `U` (held inputs are saturated to it), `exogenous_box` the plant's `V`
    /// (forecast values are clamped into it).
    pub fn new(
        primary: C,
        fallback: F,
        domain: BoxSet<N>,
        input_box: BoxSet<M>,
        exogenous_box: BoxSet<P>,
    ) -> Self {
        Self {
            clamped: Forecast::with_capacity(primary.horizon()),
            primary,
            fallback,
            domain,
            input_box,
            exogenous_box,
            last_good: None,
            cause: None,
        }
    }

    /// The wrapped controller.
    pub fn primary(&self) -> &C {
        &self.primary
    }

    /// The input held when no controller can act: the last applied input; before any,
    /// `u*_k` (element 0 of the reference inputs) saturated to `U`, else the centre of
    /// `U`.
    fn held_input(&self, input: &StepInput<'_, N, M, P>) -> SVector<f64, M> {
        if let Some(u) = self.last_good {
            return u;
        }
        match input.reference_inputs.first() {
            Some(u) if u.iter().all(|v| v.is_finite()) => self.input_box.project(u),
            _ => self.input_box.centre(),
        }
    }

    /// Clamp the forecast into `V` when a value lies outside (NaN components, which a
    /// [`Forecast`] built by its constructors cannot hold, become the centre of `V`).
    /// Returns whether anything changed.
    fn clamp_forecast(&mut self, forecast: &Forecast<P>) -> bool {
        let v = &self.exogenous_box;
        let inside = forecast.as_slice().iter().all(|f| v.contains(f));
        if inside {
            return false;
        }
        let centre = v.centre();
        let values = forecast.as_slice();
        // Cannot fail: every value is made finite and inside V.
        let _ = self.clamped.fill(values.len(), |i| {
            let f = values[i];
            Ok(SVector::from_fn(|j, _| {
                if f[j].is_finite() {
                    f[j].clamp(v.lo()[j], v.hi()[j])
                } else {
                    centre[j]
                }
            }))
        });
        true
    }

    /// The contracting feedback at `x` (the projection of the measured state for a
    /// domain fault), else the held input; `fault` is recorded either way.
    fn feedback_or_hold(
        &mut self,
        input: &StepInput<'_, N, M, P>,
        x: &SVector<f64, N>,
        mut faults: Faults,
        fault: Fault,
    ) -> (SVector<f64, M>, StepReport) {
        faults.insert(fault);
        let at = StepInput { x, ..*input };
        match self.fallback.step(&at) {
            Ok((u, report)) if u.iter().all(|v| v.is_finite()) => (
                self.input_box.project(&u),
                StepReport {
                    status: report.status,
                    applied: Applied::Fallback,
                    faults,
                    ..report
                },
            ),
            Ok(_) => {
                faults.insert(Fault::Controller);
                self.hold(input, faults)
            }
            Err(e) => {
                faults.insert(Fault::Controller);
                self.cause = Some(e);
                self.hold(input, faults)
            }
        }
    }

    fn hold(
        &self,
        input: &StepInput<'_, N, M, P>,
        faults: Faults,
    ) -> (SVector<f64, M>, StepReport) {
        (
            self.held_input(input),
            StepReport {
                faults,
                ..StepReport::new(input.k, Status::NoProblem, Applied::Held)
            },
        )
    }
}

impl<C, F, const N: usize, const M: usize, const P: usize> Controller<N, M, P>
    for KeepControl<C, F, N, M, P>
where
    C: Controller<N, M, P>,
    F: Controller<N, M, P>,
{
    fn name(&self) -> &str {
        self.primary.name()
    }

    fn horizon(&self) -> usize {
        self.primary.horizon()
    }

    fn reset(&mut self) {
        self.primary.reset();
        self.fallback.reset();
        self.last_good = None;
        self.cause = None;
    }

    /// One step under the keep-control policy. Never fails on a fault of the data: a
    /// non-finite state, a forecast outside `V`, a state outside the domain and a
    /// controller error each give a defined input and a flag in
    /// [`StepReport::faults`].
    ///
    /// # Errors
    /// Only what no input can be chosen for: an empty forecast (no measured `nu_k`)
    /// or a reference window shorter than two states, as the wrapped controller
    /// reports them.
    fn step(
        &mut self,
        input: &StepInput<'_, N, M, P>,
    ) -> Result<(SVector<f64, M>, StepReport), MpcError> {
        self.cause = None;
        if input.forecast.as_slice().is_empty() || input.reference.len() < 2 {
            // Structural errors of the caller, not faults of a step.
            return self.primary.step(input);
        }
        let mut faults = Faults::NONE;
        if !input.x.iter().all(|v| v.is_finite()) {
            return Ok(self.hold(input, faults.with(Fault::Measurement)));
        }
        let clamped = self.clamp_forecast(input.forecast);
        if clamped {
            faults.insert(Fault::Forecast);
        }
        // The forecast the controllers see: the original, or its clamp into V.
        let buffer = std::mem::take(&mut self.clamped);
        let forecast = if clamped { &buffer } else { input.forecast };
        let step = StepInput { forecast, ..*input };
        let (u, report) = if self.domain.contains(input.x) {
            match self.primary.step(&step) {
                Ok((u, report)) if u.iter().all(|v| v.is_finite()) => (
                    u,
                    StepReport {
                        faults: report.faults.union(faults),
                        ..report
                    },
                ),
                Ok(_) => self.feedback_or_hold(&step, input.x, faults, Fault::Controller),
                Err(e) => {
                    let out = self.feedback_or_hold(&step, input.x, faults, Fault::Controller);
                    // The primary's error is the cause (the fallback's, if it failed too,
                    // is only its consequence).
                    self.cause = Some(e);
                    out
                }
            }
        } else {
            let projected = self.domain.project(input.x);
            self.feedback_or_hold(&step, &projected, faults, Fault::Domain)
        };
        self.clamped = buffer;
        if report.applied != Applied::Held {
            self.last_good = Some(u);
        }
        Ok((u, report))
    }

    fn fallback_cause(&self) -> Option<&MpcError> {
        self.cause
            .as_ref()
            .or_else(|| self.primary.fallback_cause())
    }
}
