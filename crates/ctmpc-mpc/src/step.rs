//! The one controller interface of ctmpc: what a controller is given at a sampling instant
//! ([`StepInput`]) and what it must do with it ([`Controller`]).

use ctmpc_model::Forecast;
use nalgebra::SVector;

use crate::error::check_finite;
use crate::{MpcError, ParameterForecast, StepReport};

/// What a controller is given at step `k` (Section III.A of the paper).
///
/// The forecast carries the measurement: element 0 is the exactly measured disturbance
/// `nu_k` acting now, elements `1..` the forecast `nu_hat_{k+1}, nu_hat_{k+2}, ...`. Nothing
/// else carries `nu_k`. The reference window starts at the current reference state:
/// `reference[i] = x*_{k+i}`; `reference_inputs[i] = u*_{k+i}` where a controller needs
/// the reference input (the plain contracting feedback without feedforward).
///
/// Stage `i` of a horizon problem uses `reference[i]`, `reference_inputs[i]`,
/// `forecast[i]` and `parameters.stage(i)` (the same absolute time `k + i`); the terminal
/// stage uses `reference[N]` and `parameters.stage(N)` (see [`crate::Stage`] for the
/// indexing of cost parameters).
#[derive(Debug, Clone, Copy)]
pub struct StepInput<'a, const N: usize, const M: usize, const P: usize> {
    /// The step index `k` (for the record).
    pub k: usize,
    /// The measured state `x_k`.
    pub x: &'a SVector<f64, N>,
    /// `(nu_k, nu_hat_{k+1}, ..., nu_hat_{k+H-1})`, element 0 the measurement; at least
    /// one value, and [`Controller::horizon`] values for a controller that uses forecasts.
    pub forecast: &'a Forecast<P>,
    /// `x*_k, ..., x*_{k+H}`: at least [`Controller::horizon`]` + 1` states.
    pub reference: &'a [SVector<f64, N>],
    /// `u*_k, ..., u*_{k+H-1}` (may be empty for controllers that do not use it).
    pub reference_inputs: &'a [SVector<f64, M>],
    /// The forecast of the stage cost's parameters `theta_k, ..., theta_{k+H}` (element 0
    /// the current value; [`crate::StageCost::parameters`] values per stage, `H + 1`
    /// stages); empty for a cost without parameters.
    pub parameters: ParameterForecast<'a>,
}

impl<'a, const N: usize, const M: usize, const P: usize> StepInput<'a, N, M, P> {
    /// A step input without reference inputs.
    pub fn new(
        k: usize,
        x: &'a SVector<f64, N>,
        forecast: &'a Forecast<P>,
        reference: &'a [SVector<f64, N>],
    ) -> Self {
        Self {
            k,
            x,
            forecast,
            reference,
            reference_inputs: &[],
            parameters: ParameterForecast::default(),
        }
    }

    /// The same input with the reference inputs `u*_k, ...`.
    pub fn with_reference_inputs(self, reference_inputs: &'a [SVector<f64, M>]) -> Self {
        Self {
            reference_inputs,
            ..self
        }
    }

    /// The same input with the cost parameters' forecast `theta_k, ..., theta_{k+H}`.
    pub fn with_parameters(self, parameters: ParameterForecast<'a>) -> Self {
        Self { parameters, ..self }
    }

    /// The measured disturbance `nu_k` (element 0 of the forecast), checked finite.
    ///
    /// # Errors
    /// [`MpcError::TooShort`] for an empty forecast, [`MpcError::NonFinite`] for a NaN.
    pub fn measurement(&self) -> Result<SVector<f64, P>, MpcError> {
        let nu = self
            .forecast
            .measurement()
            .copied()
            .ok_or(MpcError::TooShort {
                what: "forecast (element 0 is the measured nu_k)",
                horizon: 1,
                needed: 1,
                got: 0,
            })?;
        check_finite("measured disturbance (forecast element 0)", 0, &nu)?;
        Ok(nu)
    }

    /// `x*_k` and `x*_{k+1}`, checked finite.
    ///
    /// # Errors
    /// [`MpcError::TooShort`] for a window of fewer than 2 states,
    /// [`MpcError::NonFinite`] for a NaN.
    pub fn reference_pair(&self) -> Result<(SVector<f64, N>, SVector<f64, N>), MpcError> {
        match self.reference {
            [now, next, ..] => {
                check_finite("reference state", 0, now)?;
                check_finite("reference state", 1, next)?;
                Ok((*now, *next))
            }
            _ => Err(MpcError::TooShort {
                what: "reference window",
                horizon: 1,
                needed: 2,
                got: self.reference.len(),
            }),
        }
    }
}

/// A closed-loop controller for a plant with `N` states, `M` inputs and `P` exogenous
/// inputs: the CCMPC ([`crate::CcMpc`]), its baselines ([`crate::FeedbackController`],
/// [`crate::OpenLoop`]) or a user's own. The closed loop of `ctmpc-sim` drives any of them.
///
/// Implementations should not allocate in [`Controller::step`] on the normal path.
pub trait Controller<const N: usize, const M: usize, const P: usize> {
    /// A short name for reports, files and tables.
    fn name(&self) -> &str;

    /// How many forecast values and reference steps the controller wants, `H >= 1` (the
    /// MPC's horizon `N`; 1 for a one-step feedback).
    fn horizon(&self) -> usize;

    /// Forget warm starts (called before each run).
    fn reset(&mut self);

    /// The input `u_k` to apply and the step's report. Not converging is not an error:
    /// the report's [`crate::Status`] says so and [`crate::Applied`] says which input was
    /// applied instead.
    ///
    /// # Errors
    /// [`MpcError`] for bad input (short forecast or window, NaN, a state outside the
    /// metric's domain) or a failure of a lower layer that leaves no input to apply.
    fn step(
        &mut self,
        input: &StepInput<'_, N, M, P>,
    ) -> Result<(SVector<f64, M>, StepReport), MpcError>;

    /// Why the last step fell back, when the cause was an error inside the solver (a
    /// failed geodesic solve at an iterate, say) rather than a plain status; `None` on
    /// the normal path.
    fn fallback_cause(&self) -> Option<&MpcError> {
        None
    }
}

impl<const N: usize, const M: usize, const P: usize, C: Controller<N, M, P> + ?Sized>
    Controller<N, M, P> for Box<C>
{
    fn name(&self) -> &str {
        (**self).name()
    }
    fn horizon(&self) -> usize {
        (**self).horizon()
    }
    fn reset(&mut self) {
        (**self).reset()
    }
    fn step(
        &mut self,
        input: &StepInput<'_, N, M, P>,
    ) -> Result<(SVector<f64, M>, StepReport), MpcError> {
        (**self).step(input)
    }
    fn fallback_cause(&self) -> Option<&MpcError> {
        (**self).fallback_cause()
    }
}
