//! # ctmpc-mpc: contraction-constrained economic MPC with disturbance forecasts
//!
//! The paper's controller (eqs. EMPCini, cc_predH, EMPCu). At step `k`, given the measured
//! state `x_k`, the measured disturbance `nu_k`, a forecast `nu_hat_{k+1..k+N-1}` and the
//! reference window `x*_k..x*_{k+N}`, solve
//!
//! ```text
//! min_{u_0..u_{N-1}}  sum_{i=0}^{N-1} l(x_i, u_i) + l_N(x_N)
//! s.t.  x_0 = x_k,  x_{i+1} = f(x_i) + B_u u_i + B_nu nu_hat_i,  nu_hat_0 = nu_k   (sys_dist_nom)
//!       u_i in U,  x_{i+1} in X
//!       d(x_{i+1}, x*_{i+1}) <= (1 - beta)^{(i+1)/2} d(x_k, x*_k),   i = 0..N-1      (cc_predH)
//! ```
//!
//! and apply `u_0` (EMPCu). `d` is the Riemannian distance of the DCCM `M = W^{-1}`
//! (eq. Riemannian distance and energy), computed by the pseudospectral geodesic solver
//! of `ctmpc-geodesic` ([`GeodesicOracle`]).
//!
//! ## Formulation and why
//! **Nested geodesic solves, single shooting in `u`** (the issue's option (a)). The
//! decision vector is `u in R^{N M}` only (5 numbers for the paper's example); the
//! contraction constraint is imposed in squared form
//! `c_i(u) = E(x*_{i+1}, x_{i+1}(u)) / ((1-beta)^{i+1} E_0) - 1 <= 0`, `E = d^2`, which is
//! smooth where the square root is not (at `x = x*`). Its gradient is the first variation
//! of the geodesic energy chained through the rollout sensitivities,
//! `grad c_i = S_{i+1}^T dE/dx / r_i`, `S_{i+1} = dx_{i+1}/du = A_i S_i + B_u E_i`,
//! `dE/dx = 2 M(x) gamma_s(1)` (exact for the discrete geodesic by the envelope theorem).
//! Lifting the paths (option (b)) would add `(D-1) n_x` variables per stage (60 for the
//! paper's example at `D = 7`), a dense coupling of each path with its endpoint and an
//! indefinite Hessian, for no gain in exactness: each nested solve returns the minimum
//! energy itself, warm-started per stage from its previous path, so it costs one or two
//! Newton steps of a small system.
//!
//! ## Algorithm (SQP with an l1 merit line search)
//! ```text
//! E_0 = E(x*_k, x_k);  if E_0 <= floor: apply the closed-form feasible input (on the reference)
//! u  = shifted previous solution (last input from the feedback), else the feedback rollout
//! loop:
//!     roll out x_i(u); energies E_{i+1}, dE/dx (one warm geodesic solve per stage)
//!     S_i, grad f, grad c_i;  H = GN(cost) + sum_i lam_i S_{i+1}^T 2 M(x_{i+1}) S_{i+1} / r_i
//!       (lifted QP: the stage blocks, lam_i 2 M(x_{i+1}) / r_i on x_{i+1}, H never formed)
//!     KKT = max(stationarity, feasibility, complementarity) <= tol  ->  Solved
//!     QP:  min 1/2 p^T H p + grad f^T p
//!          s.t. c_i + grad c_i^T p <= 0,  U - u,  X - x_{i+1} <= S_{i+1} p (linearised box)
//!     backtrack on phi = f + rho (sum c_i^+ + box violation), rho >= 1.5 max multiplier
//! fallback (not solved): u_0 = contracting feedback with feedforward (Cor. cccontroller)
//! ```
//! The QP is solved by a Mehrotra interior point on preallocated storage (a hand-written
//! solver costs microseconds and allocates nothing, while clarabel would rebuild sparse KKT
//! data on each call), in one of two formulations of the same QP
//! ([`QpSettings::formulation`]): lifted in `(dx_i, du_i)` with a Riccati recursion per
//! interior-point iteration (the default, `O(N (n_x + n_u)^3)`, linear in the horizon), or
//! condensed in `u` with the Hessian formed through the sensitivities and a dense
//! Cholesky factor (`O((N n_u)^3)`, as fast at the paper's `N n_u = 5` and 8x slower on
//! the quadruple tank at `N = 40`). Both run the same iteration and give the same closed
//! loops (inputs equal to `1e-9`).
//! The Hessian uses the Gauss-Newton model of each energy, `2 M(x)` in `x` (exact for a
//! constant metric and a linear plant), so it is positive semidefinite and the QP convex;
//! nonconvex economic costs are shifted until a Cholesky factor exists.
//!
//! ## On the reference
//! At `d_0 = 0` the feasible set of eq. cc_predH is the single point `x_{i+1} = x*_{i+1}`
//! and constraint qualifications fail. When `E_0 <= MpcSettings::e0_floor` the controller
//! applies the closed-form feasible plan: the contracting feedback (eq. pre ctl int) at the
//! least-squares feedforward `u*_i : x*_{i+1} = f(x*_i) + B_u u*_i + B_nu nu_hat_i` at every
//! stage. At `d_0 = 0` it is the feedforward (with `B_u = B_nu` and an unforced reference,
//! `u_0 = -nu_k`); just off the reference its predictions contract (Theorem pre ctr con),
//! which pure feedforward would not guarantee on an open-loop unstable plant. Status
//! [`Status::OnReference`].
//!
//! ## One controller stack ([`Controller`])
//! Every controller of ctmpc implements [`Controller`]: a typed [`StepInput`] in (the
//! measured state, the forecast whose element 0 is the measured `nu_k`, the reference
//! window), the input and a typed [`StepReport`] out ([`Status`] of the horizon problem,
//! [`Applied`] input, residuals, timing; [`Controller::fallback_cause`] keeps the error
//! behind a fallback). The baselines run on the same machinery: [`CcMpc`] with
//! `contraction = false` (economic MPC of eq. EMPCini without `r <= 0`), with
//! [`ForecastUse::HoldMeasurement`] (no forecasts), [`FeedbackController`] (the
//! contracting feedback with feedforward compensation, Cor. tracking offset, options in
//! [`FeedbackOptions`]) and [`OpenLoop`]. The feedforward least squares is
//! [`feedforward`], with one documented policy for a rank-deficient `B_u`.
//!
//! ## Details that matter for speed and robustness
//! - **Warm start**: the previous solution shifted by one step and corrected by the change
//!   of the least-squares feedforward (`u_i = u^prev_{i+1} + u*_i - u*^prev_{i+1}`), which
//!   for a matched disturbance cancels the previous plan's forecast error; the new last
//!   input is the feedback at the predicted `x_{N-1}`. The stage oracles are rotated with
//!   the shift, so each geodesic warm-starts from the path of the same absolute time.
//! - **Second-order correction** when the full step is rejected (Maratos effect on the
//!   strongly curved constraint `E <= r` near a small `d_0`), and the l1 penalty taken from
//!   the multipliers (`rho = 1.5 max lambda`), not a fixed constant.
//! - **QP**: rows carry their rollout support (a stage-`i` row involves only the first
//!   `i M` inputs, condensed) or act on one stage's state (lifted); a side of the state box enters the QP only when the prediction is
//!   within a quarter of the box width of it (the merit function and the KKT test see
//!   every bound). Relative dual tolerance and a floor on the centring target keep the
//!   interior point stable when barrier weights grow.
//! - **Time budget** is checked between SQP iterations and between the trial points of
//!   the line search, so a step overruns it by at most one QP solve and one trial point.
//!
//! ## Known limitations
//! - Near the reference the energies are tiny: with a floor `E_0 <= 1e-10`, states within
//!   `1e-5` to `1e-4` of the reference made the merit function flat at round-off level and
//!   the SQP stalled (status [`Status::LineSearchFailed`] or [`Status::MaxIterations`],
//!   then the contracting-feedback fallback; about 0.3% of the steps of the paper's
//!   example, 1-2% with the L2-gain metric, `m_hi / m_lo ~ 1e6`). The default floor
//!   [`MpcSettings::e0_floor`] is therefore `1e-8`: those states get the closed-form plan
//!   (the same feedback, now over the whole horizon) without the wasted SQP iterations.
//!   With a badly scaled metric a larger floor may be needed.
//! - The Hessian is Gauss-Newton (no second derivatives of the dynamics, `2 M(x)` for the
//!   energy), so convergence is fast but not exactly quadratic on strongly curved metrics.
//!
//! ## Public API for the closed-loop layer
//! ```text
//! CcMpc::with_geodesics(plant, metric, cost, MpcSettings) -> Result<CcMpc, MpcError>
//! CcMpc::new(plant, metric, cost, oracle, MpcSettings)      (any PathOracle)
//!   cost   = InputEnergy (l = ||u||^2) or any StageCost
//! FeedbackController::new(plant, metric, oracle, FeedbackOptions)
//! Controller::step(&mut self, &StepInput { k, x, forecast, reference, reference_inputs })
//!     -> Result<(u, StepReport), MpcError>   forecast[0] = nu_k, reference = x*_k..x*_{k+N}
//! Controller::{name, horizon, reset, fallback_cause}
//! CcMpc::{verified_constraints, predicted_inputs, predicted_states}
//! ```
//!
//! # Example
//! ```
//! use ctmpc_metric::ConstantMetric;
//! use ctmpc_model::{BoxSet, Forecast, LotkaVolterra, Plant};
//! use ctmpc_mpc::{CcMpc, InputEnergy, MpcSettings, Status, StepInput};
//! use nalgebra::{matrix, vector, SVector};
//! // A constant metric on the LV box (a stand-in here; use the synthesised DCCM).
//! let domain = BoxSet::cube("X", 0.1, 2.0).unwrap();
//! let metric = ConstantMetric::<2, 1>::new(
//!     matrix![1.0, 0.0; 0.0, 1.0], matrix![-0.5, 0.0], 0.01, domain,
//! ).unwrap();
//! let plant = LotkaVolterra::default();
//! let mut mpc = CcMpc::with_geodesics(plant, metric, InputEnergy, MpcSettings::default()).unwrap();
//! let xs = plant.fixed_point(); // a feasible (constant) reference
//! let reference: Vec<SVector<f64, 2>> = vec![xs; 6];
//! let forecast = Forecast::new(vec![vector![0.05]; 5]).unwrap();
//! // On the reference the feasible set is a point: u_0 = -nu_k (B_u = B_nu).
//! let (u, report) = mpc.step(&StepInput::new(0, &xs, &forecast, &reference)).unwrap();
//! assert_eq!(report.status, Status::OnReference);
//! assert!((u[0] + 0.05).abs() < 1e-9);
//! // From an offset start the horizon problem is solved and verified.
//! let x = xs + vector![0.1, -0.05];
//! let (u, report) = mpc.step(&StepInput::new(1, &x, &forecast, &reference)).unwrap();
//! assert_eq!(report.status, Status::Solved);
//! assert!(report.max_contraction_residual <= 1e-6 * report.d0);
//! assert!(plant.input_box().contains(&u));
//! ```
#![deny(missing_docs)]

mod baselines;
mod ccmpc;
mod cost;
mod error;
mod feedforward;
mod geodesic;
mod keep;
mod linalg;
mod oracle;
mod qp;
mod report;
mod settings;
mod step;

pub use baselines::{FeedbackController, FeedbackOptions, OpenLoop};
pub use ccmpc::{unmatched_channels, CcMpc};
pub use cost::{EconomicCost, InputEnergy, ParameterForecast, Stage, StageCost, StageDerivatives};
pub use error::MpcError;
pub use feedforward::feedforward;
pub use geodesic::GeodesicOracle;
pub use keep::KeepControl;
pub use oracle::{EnergyValue, PathOracle, StraightLine};
pub use qp::{QpFormulation, QpSettings};
pub use report::{Applied, Fault, Faults, Status, StepReport};
pub use settings::{ForecastUse, MpcSettings, SqpSettings, TerminalCost, MAX_HORIZON, MIN_BETA};
pub use step::{Controller, StepInput};

/// The usual CCMPC (built by [`CcMpc::with_geodesics`]): a polynomial [`ctmpc_metric::Metric`], the paper's stage cost
/// `l = |u|^2` ([`InputEnergy`]) and geodesic distances ([`GeodesicOracle`]), for a plant
/// `Pl` with `N` states, `M` inputs and `P` exogenous inputs.
pub type Ccmpc<Pl, const N: usize, const M: usize, const P: usize> =
    CcMpc<Pl, ctmpc_metric::Metric<N, M>, InputEnergy, GeodesicOracle<N, M>, N, M, P>;

/// What a user of the CCMPC needs, from one import: `use ctmpc_mpc::prelude::*;`.
///
/// Plants and their data ([`ctmpc_model::Plant`], [`ctmpc_model::Real`],
/// [`ctmpc_model::BoxSet`], forecasts, disturbances, references), metrics
/// ([`ctmpc_metric::Metric`] and its traits, the proof [`ctmpc_metric::prove`]), geodesic
/// settings, and the controllers with their settings. With the feature `synthesis` also
/// [`ctmpc_metric::synthesize`] and its settings.
pub mod prelude {
    pub use crate::{
        Applied, CcMpc, Ccmpc, Controller, EconomicCost, Fault, Faults, FeedbackController,
        FeedbackOptions, ForecastUse, GeodesicOracle, InputEnergy, KeepControl, MpcError,
        MpcSettings, OpenLoop, ParameterForecast, Stage, StageCost, Status, StepInput, StepReport,
    };
    pub use ctmpc_geodesic::GeodesicSettings;
    pub use ctmpc_metric::{
        prove, ContractionMetric, Metric, ProofOutcome, ProofSettings, RiemannianMetric,
    };
    #[cfg(feature = "synthesis")]
    pub use ctmpc_metric::{synthesize, SynthesisSettings};
    pub use ctmpc_model::{
        BoxSet, Disturbance, Forecast, ForecastModel, Plant, Real, Signal, Trajectory,
    };
}
