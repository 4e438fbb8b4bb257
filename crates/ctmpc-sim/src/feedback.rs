//! The contracting feedback with feedforward compensation as a closed-loop controller,
//! written here directly on the geodesic layer's [`ContractingFeedback`] (eq. pre ctl int).

use ctmpc_geodesic::{ContractingFeedback, GeodesicError, GeodesicSettings};
use ctmpc_metric::ContractionMetric;
use ctmpc_model::Plant;
use nalgebra::SVector;

use crate::{feedforward_input, Controller, ControllerFailure, Decision, StepContext};

/// The contracting tracking controller of Cor. cccontroller, eq. (pre ctl int),
///
/// ```text
/// u*_k = argmin_u |x*_{k+1} - f(x*_k) - B_u u - B_nu nu_k|     (feedforward of the measured nu_k)
/// u_k  = sat_U( u*_k + int_0^1 K(gamma(s)) gamma_s(s) ds ),   gamma(0) = x*_k, gamma(1) = x_k
/// ```
///
/// With `compensate = false` the reference input `u*_k` is used as it is (plain
/// contracting feedback, no feedforward). Under exact measurement of `nu_k` the closed
/// loop contracts: `d(x_{k+1}, x*_{k+1}) <= sqrt(1 - beta) d(x_k, x*_k)`.
#[derive(Debug, Clone)]
pub struct FeedbackFf<Pl, Mt, const N: usize, const M: usize, const P: usize> {
    plant: Pl,
    metric: Mt,
    feedback: ContractingFeedback<N, M>,
    compensate: bool,
    saturate: bool,
    name: String,
}

impl<Pl, Mt, const N: usize, const M: usize, const P: usize> FeedbackFf<Pl, Mt, N, M, P>
where
    Pl: Plant<N, M, P>,
    Mt: ContractionMetric<N, M>,
{
    /// The controller for a plant model and a contraction metric.
    ///
    /// # Errors
    /// [`GeodesicError::InvalidSettings`] for bad geodesic settings.
    pub fn new(
        plant: Pl,
        metric: Mt,
        settings: GeodesicSettings,
        compensate: bool,
        saturate: bool,
    ) -> Result<Self, GeodesicError> {
        Ok(Self {
            plant,
            metric,
            feedback: ContractingFeedback::new(settings)?,
            compensate,
            saturate,
            name: if compensate {
                "feedback_ff"
            } else {
                "feedback"
            }
            .into(),
        })
    }
}

impl<Pl, Mt, const N: usize, const M: usize, const P: usize> Controller<N, M, P>
    for FeedbackFf<Pl, Mt, N, M, P>
where
    Pl: Plant<N, M, P>,
    Mt: ContractionMetric<N, M>,
{
    fn name(&self) -> &str {
        &self.name
    }

    fn reset(&mut self) {
        self.feedback.reset();
    }

    fn step(
        &mut self,
        ctx: &StepContext<'_, N, M, P>,
    ) -> Result<Decision<M>, ControllerFailure<M>> {
        let (xr, xr_next) = match ctx.reference_states {
            [a, b, ..] => (a, b),
            _ => {
                return Err(ControllerFailure {
                    message: "the reference window needs x*_k and x*_{k+1}".into(),
                    fallback: None,
                })
            }
        };
        let u_ref = ctx
            .reference_inputs
            .first()
            .copied()
            .unwrap_or_else(SVector::zeros);
        let u_star = if self.compensate {
            feedforward_input(&self.plant, xr, xr_next, &u_ref, &ctx.measured())
        } else {
            u_ref
        };
        let ub = self.plant.input_box();
        let saturate = self.saturate.then_some(&ub);
        match self
            .feedback
            .control(&self.metric, ctx.state, xr, &u_star, saturate)
        {
            Ok((u, report)) => Ok(Decision::new(
                u,
                if report.saturated {
                    "saturated"
                } else {
                    "feedback"
                },
                report.geodesic.iterations,
            )),
            Err(e) => Err(ControllerFailure {
                message: format!("contracting feedback: {e}"),
                fallback: None,
            }),
        }
    }
}
