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
//!     KKT = max(stationarity, feasibility, complementarity) <= tol  ->  Solved
//!     QP:  min 1/2 p^T H p + grad f^T p
//!          s.t. c_i + grad c_i^T p <= 0,  U - u,  X - x_{i+1} <= S_{i+1} p (linearised box)
//!     backtrack on phi = f + rho (sum c_i^+ + box violation), rho >= 1.5 max multiplier
//! fallback (not solved): u_0 = contracting feedback with feedforward (Cor. cccontroller)
//! ```
//! The QP is solved by a dense Mehrotra interior point on preallocated storage: with
//! `N M = 5` variables a hand-written dense solver costs microseconds and allocates
//! nothing, while clarabel would rebuild sparse KKT data on each call.
//! The Hessian uses the Gauss-Newton model of each energy, `2 M(x)` in `x` (exact for a
//! constant metric and a linear plant), so it is positive semidefinite and the QP convex;
//! nonconvex economic costs are shifted until a Cholesky factor exists.
//!
//! ## On the reference
//! At `d_0 = 0` the feasible set of eq. cc_predH is the single point `x_{i+1} = x*_{i+1}`
//! and constraint qualifications fail. When `E_0 <= MpcSettings::e0_floor` the controller
//! applies the closed-form feasible input, the least-squares feedforward
//! `u*_i : x*_{i+1} = f(x*_i) + B_u u*_i + B_nu nu_hat_i` (with `B_u = B_nu` and an unforced
//! reference, `u_0 = -nu_k`), status [`Status::OnReference`].
//!
//! ## Baselines on the same machinery ([`Controller`])
//! [`CcMpc`] with `contraction = false` (economic MPC of eq. EMPCini without `r <= 0`),
//! with [`ForecastUse::HoldMeasurement`] (no forecasts), and [`FeedbackController`]: the
//! contracting feedback with feedforward compensation (Cor. tracking offset).
#![deny(missing_docs)]

mod baselines;
mod controller;
mod cost;
mod error;
mod geodesic;
mod linalg;
mod oracle;
mod qp;
mod report;
mod settings;

pub use baselines::{Controller, FeedbackController};
pub use controller::{feedforward, CcMpc};
pub use cost::{InputEnergy, StageCost, StageDerivatives};
pub use error::MpcError;
pub use geodesic::GeodesicOracle;
pub use oracle::{EnergyValue, PathOracle, StraightLine};
pub use report::{Applied, Status, StepReport};
pub use settings::{ForecastUse, MpcSettings};
