//! The MPC layer's controllers (`ctmpc-mpc`) behind this crate's [`Controller`] trait.

use ctmpc_mpc::{Applied, Status};

use crate::{Controller, ControllerFailure, Decision, StepContext};

/// Adapts any controller of the MPC layer (`ctmpc_mpc::Controller`: the CCMPC of eqs.
/// EMPCini, cc_predH, EMPCu, its baselines) to the closed loop.
///
/// The measured disturbance is element 0 of the forecast; the reference window is
/// `x*_k..x*_{k+N}`. The MPC's own fallback (the contracting feedback when the NLP does
/// not converge) is recorded as a fallback step; an [`ctmpc_mpc::MpcError`] is a failure
/// without fallback, which stops the run with its message.
#[derive(Debug, Clone)]
pub struct MpcController<C> {
    inner: C,
}

impl<C> MpcController<C> {
    /// Wrap an MPC-layer controller.
    pub fn new(inner: C) -> Self {
        Self { inner }
    }

    /// The wrapped controller.
    pub fn inner(&self) -> &C {
        &self.inner
    }
}

/// The MPC layer's status as a short name for the record.
pub fn status_name(status: Status) -> &'static str {
    match status {
        Status::Solved => "solved",
        Status::OnReference => "on_reference",
        Status::MaxIterations => "max_iterations",
        Status::TimeBudget => "time_budget",
        Status::LineSearchFailed => "line_search_failed",
        Status::QpFailed => "qp_failed",
        Status::OracleFailed => "oracle_failed",
        Status::NoProblem => "feedback",
    }
}

impl<C, const N: usize, const M: usize, const P: usize> Controller<N, M, P> for MpcController<C>
where
    C: ctmpc_mpc::Controller<N, M, P> + Send,
{
    fn name(&self) -> &str {
        self.inner.name()
    }

    fn horizon(&self) -> usize {
        self.inner.horizon()
    }

    fn reset(&mut self) {
        self.inner.reset();
    }

    fn step(
        &mut self,
        ctx: &StepContext<'_, N, M, P>,
    ) -> Result<Decision<M>, ControllerFailure<M>> {
        let nu = ctx.measured();
        match self
            .inner
            .step(ctx.k, ctx.state, &nu, ctx.forecast, ctx.reference_states)
        {
            Ok((u, report)) => Ok(Decision {
                u,
                status: status_name(report.status),
                fallback: report.applied == Applied::Fallback,
                iterations: report.iterations,
                kkt_residual: report.kkt_residual,
                contraction_residual: report.max_contraction_residual,
                note: None,
            }),
            Err(e) => Err(ControllerFailure {
                message: e.to_string(),
                fallback: None,
            }),
        }
    }
}
