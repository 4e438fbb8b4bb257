//! The horizon solver's per-step data and scratch, allocated once in
//! [`super::CcMpc::new`].

use nalgebra::{SMatrix, SVector};

use crate::qp::riccati::Riccati;
use crate::qp::{DenseQp, QpFormulation, QpSettings, QpStatus, RiccatiQp};
use crate::Stage;

/// Per-step data and scratch of the horizon solver. Vectors of length `N_h` (the horizon)
/// are indexed by stage `i = 0..N_h` unless said otherwise; flat `f64` vectors are
/// row-major over the `N_h M` input variables.
pub(super) struct Workspace<const N: usize, const M: usize, const P: usize> {
    /// The horizon `N_h`.
    pub(super) horizon: usize,
    /// The number of decision variables `N_h M`.
    pub(super) n_vars: usize,
    /// The iterate `u_0..u_{N_h-1}`.
    pub(super) u: Vec<SVector<f64, M>>,
    /// The line search's trial inputs.
    pub(super) u_trial: Vec<SVector<f64, M>>,
    /// The previous step's solution (for the shifted warm start).
    pub(super) u_prev: Vec<SVector<f64, M>>,
    /// The previous step's feedforward `u*_i` (for the warm start's correction).
    pub(super) u_ff_prev: Vec<SVector<f64, M>>,
    /// Whether `u_prev` holds a solution.
    pub(super) have_prev: bool,
    /// Multipliers `lambda_i` of the contraction constraints.
    pub(super) lambda: Vec<f64>,
    /// The previous step's `lambda_i`.
    pub(super) lambda_prev: Vec<f64>,
    /// Multipliers of the lower state bounds, `N_h N` (stage-major).
    pub(super) state_mult_lo: Vec<f64>,
    /// Multipliers of the upper state bounds, `N_h N`.
    pub(super) state_mult_hi: Vec<f64>,
    /// Multipliers of the lower input bounds, `N_h M`.
    pub(super) input_mult_lo: Vec<f64>,
    /// Multipliers of the upper input bounds, `N_h M`.
    pub(super) input_mult_hi: Vec<f64>,
    /// Predicted states `x_0..x_{N_h}` of the iterate.
    pub(super) x: Vec<SVector<f64, N>>,
    /// Predicted states of the trial point.
    pub(super) x_trial: Vec<SVector<f64, N>>,
    /// The disturbance sequence of the prediction, `nu_0 = nu_k`.
    pub(super) nu: Vec<SVector<f64, P>>,
    /// The reference window `x*_k..x*_{k+N_h}`.
    pub(super) x_ref: Vec<SVector<f64, N>>,
    /// The least-squares feedforward `u*_i` of each stage (Cor. tracking offset).
    pub(super) u_ff: Vec<SVector<f64, M>>,
    /// The cost parameters `theta_0..theta_{N_h}`, stage-major, `theta_width` per stage.
    pub(super) theta: Vec<f64>,
    /// Parameters per stage ([`crate::StageCost::parameters`]).
    pub(super) theta_width: usize,
    /// Energies `E(x*_{i+1}, x_{i+1})` of the iterate.
    pub(super) energy: Vec<f64>,
    /// Energies of the trial point.
    pub(super) energy_trial: Vec<f64>,
    /// `dE/dx` at `x_{i+1}` (first variation) of the iterate.
    pub(super) energy_grad: Vec<SVector<f64, N>>,
    /// `dE/dx` of the trial point.
    pub(super) energy_grad_trial: Vec<SVector<f64, N>>,
    /// The bounds `r_i = (1 - beta)^{i+1} E_0` of eq. cc_predH (squared form).
    pub(super) energy_bound: Vec<f64>,
    /// The scaled constraint values `c_i = E_{i+1} / r_i - 1`.
    pub(super) constraint: Vec<f64>,
    /// Jacobians `A_i = df/dx` along the prediction.
    pub(super) jac_a: Vec<SMatrix<f64, N, N>>,
    /// Input matrices `B_u(x_i)` along the prediction.
    pub(super) jac_bu: Vec<SMatrix<f64, N, M>>,
    /// Rollout sensitivities `S_i = dx_i/du`, `(N_h + 1) N x N_h M`, row-major per stage.
    pub(super) sensitivity: Vec<f64>,
    /// Gradient of the horizon cost in `u`.
    pub(super) cost_grad: Vec<f64>,
    /// The QP's step `p`.
    pub(super) qp_step: Vec<f64>,
    /// The second-order correction's step.
    pub(super) correction_step: Vec<f64>,
    /// Gradients of `c_i` in `u`, `N_h x N_h M` row-major.
    pub(super) constraint_grad: Vec<f64>,
    /// The Gauss-Newton Hessian, `N_h M x N_h M` (condensed formulation; empty for the
    /// Riccati one, whose stage matrices live in its QP).
    pub(super) hessian: Vec<f64>,
    /// Scratch for its Cholesky factor (the convexifying shift).
    pub(super) hessian_factor: Vec<f64>,
    /// The stationarity residual of the KKT test.
    pub(super) stationarity: Vec<f64>,
    /// Verified residuals of eq. cc_predH of the last step.
    pub(super) verified: Vec<f64>,
    /// The status and iteration count of the last failed QP solve of the step (for the
    /// fallback's cause).
    pub(super) qp_failure: Option<(QpStatus, usize)>,
    /// The QP subproblem's data and scratch.
    pub(super) qp: Subproblem<N, M>,
}

/// The SQP's QP subproblem in the formulation chosen by [`QpSettings::formulation`]: the
/// same QP (variables `p = du`, rows `0..N_h` contraction, `N_h + i N + r` state box)
/// either way.
pub(super) enum Subproblem<const N: usize, const M: usize> {
    /// Dense in the `N_h M` inputs (the Hessian formed through the sensitivities).
    Condensed(Box<DenseQp>),
    /// Lifted stage by stage, Riccati recursion.
    Riccati(Box<RiccatiQp<N, M>>),
}

impl<const N: usize, const M: usize> Subproblem<N, M> {
    /// Solve; the status and the interior-point iterations.
    pub(super) fn solve(&mut self, settings: &QpSettings) -> (QpStatus, usize) {
        match self {
            Self::Condensed(qp) => qp.solve(settings),
            Self::Riccati(qp) => qp.solve(settings),
        }
    }

    /// The lifted QP's stage data, `None` for the condensed formulation.
    pub(super) fn lifted(&mut self) -> Option<&mut Riccati<N, M>> {
        match self {
            Self::Condensed(_) => None,
            Self::Riccati(qp) => Some(&mut qp.sys),
        }
    }

    /// The step `p`.
    pub(super) fn p(&self) -> &[f64] {
        match self {
            Self::Condensed(qp) => &qp.p,
            Self::Riccati(qp) => &qp.p,
        }
    }

    /// The multipliers of the bounds on `p`, lower and upper.
    pub(super) fn bound_multipliers(&self) -> (&[f64], &[f64]) {
        match self {
            Self::Condensed(qp) => qp.bound_multipliers(),
            Self::Riccati(qp) => qp.bound_multipliers(),
        }
    }

    /// The multipliers of the rows, lower and upper (the caller's scaling).
    pub(super) fn row_multipliers(&self) -> (&[f64], &[f64]) {
        match self {
            Self::Condensed(qp) => qp.row_multipliers(),
            Self::Riccati(qp) => qp.row_multipliers(),
        }
    }

    /// The bounds on `p`, lower and upper.
    pub(super) fn bounds_mut(&mut self) -> (&mut [f64], &mut [f64]) {
        match self {
            Self::Condensed(qp) => (&mut qp.lo, &mut qp.hi),
            Self::Riccati(qp) => (&mut qp.lo, &mut qp.hi),
        }
    }

    /// The row bounds, lower and upper.
    pub(super) fn row_bounds_mut(&mut self) -> (&mut [f64], &mut [f64]) {
        match self {
            Self::Condensed(qp) => (&mut qp.rl, &mut qp.ru),
            Self::Riccati(qp) => (&mut qp.rl, &mut qp.ru),
        }
    }
}

impl<const N: usize, const M: usize, const P: usize> Workspace<N, M, P> {
    /// Storage for horizon `h`, `theta_width` cost parameters per stage and the QP
    /// `formulation` (the only allocation of the controller's workspace).
    pub(super) fn new(h: usize, theta_width: usize, formulation: QpFormulation) -> Self {
        let n = h * M;
        let rows = h + h * N;
        let (qp, dense) = match formulation {
            QpFormulation::Riccati => (Subproblem::Riccati(Box::new(RiccatiQp::new(h))), 0),
            QpFormulation::Condensed => (
                Subproblem::Condensed(Box::new(DenseQp::new(n, rows))),
                n * n,
            ),
        };
        Self {
            horizon: h,
            n_vars: n,
            u: vec![SVector::zeros(); h],
            u_trial: vec![SVector::zeros(); h],
            u_prev: vec![SVector::zeros(); h],
            u_ff_prev: vec![SVector::zeros(); h],
            have_prev: false,
            lambda: vec![0.0; h],
            lambda_prev: vec![0.0; h],
            state_mult_lo: vec![0.0; h * N],
            state_mult_hi: vec![0.0; h * N],
            input_mult_lo: vec![0.0; n],
            input_mult_hi: vec![0.0; n],
            x: vec![SVector::zeros(); h + 1],
            x_trial: vec![SVector::zeros(); h + 1],
            nu: vec![SVector::zeros(); h],
            x_ref: vec![SVector::zeros(); h + 1],
            u_ff: vec![SVector::zeros(); h],
            theta: vec![0.0; (h + 1) * theta_width],
            theta_width,
            energy: vec![0.0; h],
            energy_trial: vec![0.0; h],
            energy_grad: vec![SVector::zeros(); h],
            energy_grad_trial: vec![SVector::zeros(); h],
            energy_bound: vec![0.0; h],
            constraint: vec![0.0; h],
            jac_a: vec![SMatrix::zeros(); h],
            jac_bu: vec![SMatrix::zeros(); h],
            sensitivity: vec![0.0; (h + 1) * N * n],
            cost_grad: vec![0.0; n],
            qp_step: vec![0.0; n],
            correction_step: vec![0.0; n],
            constraint_grad: vec![0.0; h * n],
            hessian: vec![0.0; dense],
            hessian_factor: vec![0.0; dense],
            stationarity: vec![0.0; n],
            verified: vec![f64::NAN; h],
            qp_failure: None,
            qp,
        }
    }
}

/// The KKT residual split into its parts.
#[derive(Debug, Clone, Copy)]
pub(super) struct Kkt {
    /// Infinity norm of the Lagrangian's gradient.
    pub(super) stationarity: f64,
    /// Largest constraint violation.
    pub(super) feasibility: f64,
    /// Largest `|multiplier * slack|`.
    pub(super) complementarity: f64,
}

impl Kkt {
    /// `max(stationarity, feasibility, complementarity)`.
    pub(super) fn residual(&self) -> f64 {
        self.stationarity
            .max(self.feasibility)
            .max(self.complementarity)
    }
}

impl<const N: usize, const M: usize, const P: usize> Workspace<N, M, P> {
    /// What the stage cost sees at stage `i` (`0..=N_h`; `N_h` is the terminal stage):
    /// the reference `x*_{k+i}`, the feedforward (stage `N_h - 1`'s at the terminal
    /// stage) and `theta_{k+i}`.
    pub(super) fn stage(&self, i: usize) -> Stage<'_, N, M> {
        stage_of(&self.x_ref, &self.u_ff, &self.theta, self.theta_width, i)
    }
}

/// [`Workspace::stage`] from the fields it reads (so that the other fields stay free to
/// be borrowed mutably).
pub(super) fn stage_of<'a, const N: usize, const M: usize>(
    x_ref: &'a [SVector<f64, N>],
    u_ff: &'a [SVector<f64, M>],
    theta: &'a [f64],
    width: usize,
    i: usize,
) -> Stage<'a, N, M> {
    let h = u_ff.len();
    Stage {
        index: i,
        terminal: i == h,
        reference: &x_ref[i],
        reference_input: &u_ff[i.min(h.saturating_sub(1))],
        parameters: &theta[i * width..(i + 1) * width],
    }
}
