//! The baselines on the same machinery as the CCMPC: the contracting feedback with
//! feedforward (Cor. cccontroller, Cor. tracking offset) and open loop.

use std::time::Instant;

use ctmpc_metric::ContractionMetric;
use ctmpc_model::Plant;
use nalgebra::SVector;
use serde::{Deserialize, Serialize};

use crate::error::{check_finite, in_domain};
use crate::{
    feedforward, Applied, Controller, MpcError, PathOracle, Status, StepInput, StepReport,
};

/// The options of [`FeedbackController`]. `Default`: compensate, saturate, verify (the
/// baseline of the paper's comparison).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct FeedbackOptions {
    /// Feedforward compensation of the measured disturbance: `u*_k` is the least-squares
    /// feedforward of `nu_k` ([`crate::feedforward`], Cor. tracking offset). Without it
    /// `u*_k` is the reference input `u*_ref,k` (element 0 of the step's
    /// `reference_inputs`): the plain contracting feedback about the reference pair.
    pub compensate: bool,
    /// Project the input onto the plant's input box `U`.
    pub saturate: bool,
    /// Check the one-step contraction `d(x_{k+1}, x*_{k+1}) <= sqrt(1 - beta) d_k`
    /// (eq. cc_predH, `i = 0`) with a cold geodesic solve, reported as the step's
    /// `max_contraction_residual`.
    pub verify: bool,
}

impl Default for FeedbackOptions {
    fn default() -> Self {
        Self {
            compensate: true,
            saturate: true,
            verify: true,
        }
    }
}

/// The contracting tracking controller of Cor. cccontroller with feedforward
/// compensation of the measured disturbance (Cor. tracking offset):
///
/// ```text
/// u*_k : x*_{k+1} = f(x*_k) + B_u(x*_k) u*_k + B_nu(x*_k) nu_k   (least squares;
///        u*_k = -nu_k for the paper's plant)       [compensate; else u*_k = u*_ref,k]
/// u_k  = sat_U( u*_k + int_0^1 K(gamma(s)) gamma_s(s) ds )        (eq. pre ctl int)
/// ```
///
/// along the geodesic `gamma` from `x*_k` to `x_k`. Under exact measurement of `nu_k` the
/// closed loop contracts: `d(x_{k+1}, x*_{k+1}) <= sqrt(1 - beta) d(x_k, x*_k)`. It is
/// also the CCMPC's fallback, computed by the same [`PathOracle::feedback`].
pub struct FeedbackController<Pl, Me, O, const N: usize, const M: usize, const P: usize> {
    plant: Pl,
    metric: Me,
    oracle: O,
    verifier: O,
    options: FeedbackOptions,
    name: String,
}

impl<Pl, Me, O, const N: usize, const M: usize, const P: usize>
    FeedbackController<Pl, Me, O, N, M, P>
where
    Pl: Plant<N, M, P>,
    Me: ContractionMetric<N, M>,
    O: PathOracle<N, M>,
{
    /// A feedback controller with the given options; named `feedback_ff` with
    /// compensation, `feedback` without.
    ///
    /// # Errors
    /// Errors of [`PathOracle::duplicate`].
    pub fn new(
        plant: Pl,
        metric: Me,
        oracle: O,
        options: FeedbackOptions,
    ) -> Result<Self, MpcError> {
        Ok(Self {
            plant,
            metric,
            verifier: oracle.duplicate()?,
            oracle,
            options,
            name: if options.compensate {
                "feedback_ff".into()
            } else {
                "feedback".into()
            },
        })
    }

    /// The options.
    pub fn options(&self) -> FeedbackOptions {
        self.options
    }

    /// The reference input `u*_k` the feedback acts about.
    fn reference_input(
        &self,
        input: &StepInput<'_, N, M, P>,
        x_star: &SVector<f64, N>,
        x_star_next: &SVector<f64, N>,
        nu: &SVector<f64, P>,
    ) -> Result<SVector<f64, M>, MpcError> {
        if self.options.compensate {
            return feedforward(&self.plant, x_star, x_star_next, nu);
        }
        let u_ref = input.reference_inputs.first().ok_or(MpcError::TooShort {
            what: "reference inputs (the feedback without compensation acts about u*_k)",
            horizon: 1,
            needed: 1,
            got: 0,
        })?;
        check_finite("reference input", 0, u_ref)?;
        Ok(*u_ref)
    }
}

impl<Pl, Me, O, const N: usize, const M: usize, const P: usize> Controller<N, M, P>
    for FeedbackController<Pl, Me, O, N, M, P>
where
    Pl: Plant<N, M, P>,
    Me: ContractionMetric<N, M>,
    O: PathOracle<N, M>,
{
    fn name(&self) -> &str {
        &self.name
    }

    fn horizon(&self) -> usize {
        1
    }

    fn reset(&mut self) {}

    fn step(
        &mut self,
        input: &StepInput<'_, N, M, P>,
    ) -> Result<(SVector<f64, M>, StepReport), MpcError> {
        let t0 = Instant::now();
        let x = input.x;
        check_finite("measured state", 0, x)?;
        let nu = input.measurement()?;
        let (x_star, x_star_next) = input.reference_pair()?;
        let domain = self.metric.domain();
        in_domain(&domain, "measured state", 0, x)?;
        in_domain(&domain, "reference state", 0, &x_star)?;
        let u_star = self.reference_input(input, &x_star, &x_star_next, &nu)?;
        let u_box = self.plant.input_box();
        let saturate = self.options.saturate.then_some(&u_box);
        let (u, d0) = self
            .oracle
            .feedback(&self.metric, &x_star, x, &u_star, saturate)?;
        let mut residual = f64::NAN;
        if self.options.verify {
            let x1 = self.plant.step(x, &u, &nu)?;
            residual = if domain.contains(&x1) {
                let e = self
                    .verifier
                    .energy(&self.metric, &x_star_next, &x1, false)?
                    .energy;
                e.max(0.0).sqrt() - (1.0 - self.metric.beta()).sqrt() * d0
            } else {
                f64::INFINITY
            };
        }
        Ok((
            u,
            StepReport {
                cost: u.norm_squared(),
                d0,
                max_contraction_residual: residual,
                solve_time: t0.elapsed().as_secs_f64(),
                ..StepReport::new(input.k, Status::NoProblem, Applied::Feedback)
            },
        ))
    }
}

/// Open loop: the reference's input `u_k = u*_k` (element 0 of the step's
/// `reference_inputs`; `0` when none is given) at every step, with no feedback (the first
/// row of the comparison table). For the paper's example `u* = 0`, so `u_k = 0`; for a
/// process held at a nominal input (the CSTR's coolant temperature) it is that input,
/// which lies in `U` where the reference does.
#[derive(Debug, Clone, Copy, Default)]
pub struct OpenLoop;

impl<const N: usize, const M: usize, const P: usize> Controller<N, M, P> for OpenLoop {
    fn name(&self) -> &str {
        "open_loop"
    }

    fn horizon(&self) -> usize {
        1
    }

    fn reset(&mut self) {}

    fn step(
        &mut self,
        input: &StepInput<'_, N, M, P>,
    ) -> Result<(SVector<f64, M>, StepReport), MpcError> {
        let u = match input.reference_inputs.first() {
            Some(u) => {
                check_finite("reference input", 0, u)?;
                *u
            }
            None => SVector::zeros(),
        };
        Ok((
            u,
            StepReport {
                cost: u.norm_squared(),
                ..StepReport::new(input.k, Status::NoProblem, Applied::OpenLoop)
            },
        ))
    }
}
