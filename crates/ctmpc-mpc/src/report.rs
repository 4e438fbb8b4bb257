//! What one control step reports.

use serde::{Deserialize, Serialize};

/// The outcome of the horizon problem at one step.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Status {
    /// The SQP converged: KKT residual below the tolerance.
    Solved,
    /// `E_0` at or below the floor: the state is on the reference; the predictions are the
    /// closed-form feasible inputs and the applied input is the contracting feedback at
    /// the feedforward (the feedforward itself at `d_0 = 0`).
    OnReference,
    /// The iteration cap was reached.
    MaxIterations,
    /// The time budget ran out.
    TimeBudget,
    /// The line search could not decrease the merit function, or stalled (three
    /// consecutive steps below 1% of the QP step): an infeasible horizon problem, or a
    /// `d_0` just above the floor where the merit is flat at round-off level.
    LineSearchFailed,
    /// A QP subproblem could not be solved (infeasible linearisation or numerical
    /// failure).
    QpFailed,
    /// A geodesic solve failed at the iterate (e.g. a predicted state left the metric's
    /// domain).
    OracleFailed,
    /// The controller has no horizon problem (the contracting feedback baseline, open
    /// loop).
    NoProblem,
}

impl Status {
    /// The status as a short name for records (`solved`, `on_reference`, ...), the same
    /// as its serde name.
    pub fn as_str(self) -> &'static str {
        match self {
            Status::Solved => "solved",
            Status::OnReference => "on_reference",
            Status::MaxIterations => "max_iterations",
            Status::TimeBudget => "time_budget",
            Status::LineSearchFailed => "line_search_failed",
            Status::QpFailed => "qp_failed",
            Status::OracleFailed => "oracle_failed",
            Status::NoProblem => "no_problem",
        }
    }
}

impl std::fmt::Display for Status {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.as_str())
    }
}

/// Which input was applied, and so why.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Applied {
    /// `u_hat_0` of the converged NLP (eq. EMPCu).
    Optimal,
    /// On the reference: the contracting feedback at the least-squares feedforward
    /// (exactly the feedforward at `d_0 = 0`).
    ClosedForm,
    /// The contracting feedback with feedforward (Cor. cccontroller), because the NLP
    /// did not converge; the reason is the [`Status`].
    Fallback,
    /// The contracting feedback is the controller itself (baseline).
    Feedback,
    /// The zero input (open loop, no controller).
    OpenLoop,
}

impl Applied {
    /// A short name for records (`optimal`, `closed_form`, `fallback`, `feedback`,
    /// `open_loop`), the same as its serde name.
    pub fn as_str(self) -> &'static str {
        match self {
            Applied::Optimal => "optimal",
            Applied::ClosedForm => "closed_form",
            Applied::Fallback => "fallback",
            Applied::Feedback => "feedback",
            Applied::OpenLoop => "open_loop",
        }
    }
}

/// The report of one control step. Plain data (no allocation); the per-stage verified
/// constraint values are available from the controller
/// ([`crate::CcMpc::verified_constraints`]).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct StepReport {
    /// The step index `k` the caller passed.
    pub k: usize,
    /// The outcome of the horizon problem.
    pub status: Status,
    /// Which input was applied.
    pub applied: Applied,
    /// SQP iterations.
    pub iterations: usize,
    /// Total interior-point iterations over all QP subproblems.
    pub qp_iterations: usize,
    /// Final KKT residual (NaN when no NLP was solved).
    pub kkt_residual: f64,
    /// Horizon cost at the final iterate.
    pub cost: f64,
    /// The initial Riemannian distance `d_0 = d(x_k, x*_k)`.
    pub d0: f64,
    /// `max_i [ d(x_hat_{i+1}, x*_{i+1}) - (1-beta)^{(i+1)/2} d_0 ]` over the horizon
    /// (eq. cc_predH in distance form) at the input sequence whose first element was
    /// applied, from fresh cold-started geodesic solves; `<= 0` means every contraction
    /// constraint holds. NaN when verification is off.
    pub max_contraction_residual: f64,
    /// Whether the initial guess was the shifted previous solution (else the
    /// contracting-feedback rollout).
    pub warm_started: bool,
    /// Wall-clock time of the step in seconds, every geodesic solve included.
    pub solve_time: f64,
}

impl StepReport {
    /// A report of step `k` with `status` and `applied` and nothing measured yet: no
    /// iterations, NaN residuals, cost and `d_0`, no warm start, zero time.
    pub fn new(k: usize, status: Status, applied: Applied) -> Self {
        Self {
            k,
            status,
            applied,
            iterations: 0,
            qp_iterations: 0,
            kkt_residual: f64::NAN,
            cost: f64::NAN,
            d0: f64::NAN,
            max_contraction_residual: f64::NAN,
            warm_started: false,
            solve_time: 0.0,
        }
    }
}
