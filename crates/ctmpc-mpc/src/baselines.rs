//! One controller interface for the closed loop, and the contracting-feedback baseline.

use std::time::Instant;

use ctmpc_metric::ContractionMetric;
use ctmpc_model::{Forecast, Plant};
use nalgebra::SVector;

use crate::error::check_finite;
use crate::{feedforward, Applied, CcMpc, MpcError, PathOracle, StageCost, Status, StepReport};

/// What the closed-loop layer calls at every sampling instant: any of the paper's
/// controllers and baselines.
///
/// `reference_window` is `x*_k, x*_{k+1}, ...` (at least [`Controller::horizon`]` + 1`
/// states), `forecast` holds `nu_k, nu_hat_{k+1}, ...` (at least `horizon` values, element
/// 0 the measurement; `nu` is the measurement itself and takes precedence).
pub trait Controller<const N: usize, const M: usize, const P: usize> {
    /// A short name for reports and files.
    fn name(&self) -> &str;

    /// The prediction horizon (1 for a pure feedback).
    fn horizon(&self) -> usize;

    /// The input to apply at step `k` and the step's report.
    ///
    /// # Errors
    /// [`MpcError`] for bad input (short forecast or window, NaN, a state outside the
    /// metric's domain) or a failure of a lower layer; not converging is a status.
    fn step(
        &mut self,
        k: usize,
        x: &SVector<f64, N>,
        nu: &SVector<f64, P>,
        forecast: &Forecast<P>,
        reference_window: &[SVector<f64, N>],
    ) -> Result<(SVector<f64, M>, StepReport), MpcError>;

    /// Forget warm starts (start of a new run).
    fn reset(&mut self);
}

impl<Pl, Me, C, O, const N: usize, const M: usize, const P: usize> Controller<N, M, P>
    for CcMpc<Pl, Me, C, O, N, M, P>
where
    Pl: Plant<N, M, P>,
    Me: ContractionMetric<N, M>,
    C: StageCost<N, M>,
    O: PathOracle<N, M>,
{
    fn name(&self) -> &str {
        CcMpc::name(self)
    }

    fn horizon(&self) -> usize {
        self.settings().horizon
    }

    fn step(
        &mut self,
        k: usize,
        x: &SVector<f64, N>,
        nu: &SVector<f64, P>,
        forecast: &Forecast<P>,
        reference_window: &[SVector<f64, N>],
    ) -> Result<(SVector<f64, M>, StepReport), MpcError> {
        CcMpc::step(self, k, x, nu, forecast, reference_window)
    }

    fn reset(&mut self) {
        CcMpc::reset(self);
    }
}

/// The contracting tracking controller of Cor. cccontroller with feedforward
/// compensation of the measured disturbance (Cor. tracking offset):
///
/// ```text
/// u*_k : x*_{k+1} = f(x*_k) + B_u(x*_k) u*_k + B_nu(x*_k) nu_k   (least squares;
///        u*_k = u*_ref - nu_k when B_u = B_nu)
/// u_k  = sat_U( u*_k + int_0^1 K(gamma(s)) gamma_s(s) ds )        (eq. pre ctl int)
/// ```
///
/// With `compensate = false`, the feedforward ignores the disturbance (`nu = 0` in the
/// least squares): the plain contracting feedback.
pub struct FeedbackController<Pl, Me, O, const N: usize, const M: usize, const P: usize> {
    plant: Pl,
    metric: Me,
    oracle: O,
    verifier: O,
    compensate: bool,
    verify: bool,
    name: String,
}

impl<Pl, Me, O, const N: usize, const M: usize, const P: usize>
    FeedbackController<Pl, Me, O, N, M, P>
where
    Pl: Plant<N, M, P>,
    Me: ContractionMetric<N, M>,
    O: PathOracle<N, M>,
{
    /// A feedback controller; `compensate` selects feedforward compensation of `nu_k`,
    /// `verify` a cold geodesic check of the one-step contraction (eq. cc_predH, `i = 0`)
    /// in the report.
    ///
    /// # Errors
    /// Errors of [`PathOracle::duplicate`].
    pub fn new(
        plant: Pl,
        metric: Me,
        oracle: O,
        compensate: bool,
        verify: bool,
    ) -> Result<Self, MpcError> {
        Ok(Self {
            plant,
            metric,
            verifier: oracle.duplicate()?,
            oracle,
            compensate,
            verify,
            name: if compensate {
                "feedback_ff".into()
            } else {
                "feedback".into()
            },
        })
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

    fn step(
        &mut self,
        k: usize,
        x: &SVector<f64, N>,
        nu: &SVector<f64, P>,
        _forecast: &Forecast<P>,
        reference_window: &[SVector<f64, N>],
    ) -> Result<(SVector<f64, M>, StepReport), MpcError> {
        let t0 = Instant::now();
        check_finite("measured state", 0, x)?;
        check_finite("measured disturbance", 0, nu)?;
        let (xs, xs_next) = match reference_window {
            [a, b, ..] => (a, b),
            _ => {
                return Err(MpcError::TooShort {
                    what: "reference window",
                    horizon: 1,
                    needed: 2,
                    got: reference_window.len(),
                })
            }
        };
        check_finite("reference state", 0, xs)?;
        check_finite("reference state", 1, xs_next)?;
        let nu_ff = if self.compensate {
            *nu
        } else {
            SVector::zeros()
        };
        let u_star = feedforward(&self.plant, xs, xs_next, &nu_ff)?;
        let u_box = self.plant.input_box();
        let (u, d0) = self
            .oracle
            .feedback(&self.metric, x, xs, &u_star, Some(&u_box))?;
        let mut residual = f64::NAN;
        if self.verify {
            let x1 = self.plant.step(x, &u, nu)?;
            if self.metric.domain().contains(&x1) {
                let e = self
                    .verifier
                    .energy(&self.metric, xs_next, &x1, false)?
                    .energy;
                residual = e.max(0.0).sqrt() - (1.0 - self.metric.beta()).sqrt() * d0;
            } else {
                residual = f64::INFINITY;
            }
        }
        Ok((
            u,
            StepReport {
                k,
                status: Status::NoProblem,
                applied: Applied::Feedback,
                iterations: 0,
                qp_iterations: 0,
                kkt_residual: f64::NAN,
                cost: u.norm_squared(),
                d0,
                max_contraction_residual: residual,
                warm_started: false,
                solve_time: t0.elapsed().as_secs_f64(),
            },
        ))
    }

    fn reset(&mut self) {}
}
