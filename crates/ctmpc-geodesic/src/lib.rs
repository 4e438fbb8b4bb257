//! # ctmpc-geodesic: pseudospectral geodesics, Riemannian distance, contracting feedback
//!
//! The online kernel of the method (paper Section II). Given a metric `M(x) = W(x)^{-1}`
//! ([`ctmpc_metric::RiemannianMetric`]) on a box `X`, compute for two points the
//! Riemannian energy and distance (eq. Riemannian distance and energy) of the geodesic
//! (eq. geodesic)
//!
//! ```text
//! E(c) = int_0^1 c_s(s)^T M(c(s)) c_s(s) ds,   gamma = argmin_{c(0) = x*, c(1) = x, c(s) in X} E(c),
//! d(x, x*) = sqrt(E(gamma)),
//! ```
//!
//! together with the first variations `dE/dx = 2 M(x) gamma_s(1)` and
//! `dE/dx* = -2 M(x*) gamma_s(0)` that the MPC uses as the gradient of its contraction
//! constraint (eq. cc_predH); and the contracting tracking controller (eq. pre ctl int)
//! `u = u* + int_0^1 K(gamma(s)) gamma_s(s) ds` ([`ContractingFeedback`]).
//!
//! **Orientation.** `gamma(0) = x*` (reference), `gamma(1) = x` (state). The paper writes
//! `c(0) = x, c(1) = x*`; with that orientation the integral in (pre ctl int) changes sign.
//! Ours gives `u = u* + K (x - x*)` for constant `K`, consistent with `delta u = K delta x`.
//!
//! ## Method (pseudospectral, after Leung and Manchester, ACC 2017)
//! - Each coordinate of `c` is a polynomial of degree `D` in `s`, represented by its
//!   values `p_0, ..., p_D` at the `D + 1` **Legendre-Gauss-Lobatto** (LGL) points of
//!   `[0, 1]` (the ends and the roots of `P_D'`). Node values and Chebyshev (or Legendre)
//!   coefficients span the same polynomials; node values make the endpoints
//!   `p_0 = x*`, `p_D = x` exact (they are simply not unknowns) and the domain constraint a
//!   simple bound on the unknowns.
//! - The energy is integrated by the LGL quadrature on the same `K = D + 1` nodes
//!   (Legendre pseudospectral collocation): `E = sum_k w_k c_s(s_k)^T M(p_k) c_s(s_k)`,
//!   `c_s(s_k) = sum_j D_kj p_j`. **Why this quadrature:** (i) `M` is evaluated only at the
//!   node values, which the solver keeps in the certified domain, so `W` is never evaluated
//!   where it may be indefinite and the energy cannot go negative; (ii) LGL on `D + 1`
//!   nodes is exact to degree `2D - 1`, hence exact for `|c_s|^2` (degree `2D - 2`): the
//!   discrete quadratic form has no cheap spurious modes. Chebyshev-Gauss-Lobatto nodes with
//!   Clenshaw-Curtis weights on the same nodes were tried first and rejected: `T_D'`
//!   vanishes at the interior CGL nodes, so the zig-zag mode `T_D` is nearly free, the
//!   optimiser exploits it and the distance converges only algebraically (hyperbolic test
//!   pair: error `-1.1e-7` at `D = 12`, `-1.7e-8` at `D = 16`, against `1.2e-11` and
//!   `1.3e-15` with LGL). Over-integration (`K = 2D + 1`) is as accurate but evaluates `M`
//!   between the nodes, where constrained paths overshoot the box (by up to `0.2` for the
//!   far LV pair). `K > D + 1` is still accepted (over-integration on LGL nodes, not
//!   box-constrained between interpolation nodes).
//! - `E` is minimised over the `(D - 1) N` interior values by a **projected Newton**
//!   method (Bertsekas 1982) with the exact Hessian, built from `dW` and `d^2 W` through
//!   `dM = -M dW M` and `d^2 M = M dW_l M dW_i M + M dW_i M dW_l M - M d^2W_il M`, a
//!   Levenberg shift when the reduced Hessian is indefinite, Armijo backtracking (a trial
//!   with `W` not positive definite at a node is rejected), and a tolerance on the
//!   projected gradient, `min(tol max(1, E), rel_tol sqrt(E))`, which keeps the first
//!   variation's relative accuracy as `d -> 0`. The unknowns are the node offsets
//!   `p_j - x*`, so round-off is relative to `d` at short distances. The `(D - 1) N`
//!   system is dense, stored as `(D - 1)^2` fixed-size `N x N` blocks and factored by block
//!   Cholesky in preallocated storage: a solve does not allocate (checked by a counting
//!   allocator in `tests/no_alloc.rs`).
//! - Warm start ([`WarmStart::Previous`]): the previous node values shifted affinely onto
//!   the new endpoints. A constant metric has the straight line as geodesic; the cold start
//!   is that line and is returned after one iteration (one gradient evaluation).
//! - The first variation is reported as the exact derivative of the *discrete* minimal
//!   energy with respect to the endpoint node (envelope theorem), so it is consistent with
//!   finite differences of the reported energy; it converges to `2 M(x) gamma_s(1)`
//!   spectrally in `D` (both are tested).
//! - **Local minima.** The energy is not convex. Under the synthesised Lotka-Volterra
//!   metric, geodesics between far-apart points run along the box boundary and there are
//!   several local minima (e.g. `(0.84, 0.17) -> (1.55, 1.19)`: `0.6545` and `0.7178` at
//!   `D = 16`, one going round via `x_1 = 2` and `x_1 = 0.1`). The solver returns the
//!   minimum its start leads to; warm starts follow the branch of the previous step.
//!
//! ## Accuracy study
//! See [`accuracy`] for the measured distance error against `D`, which fixes the default
//! `D = 10` in [`GeodesicSettings::default`].
//!
//! # Example
//! ```
//! use ctmpc_geodesic::{GeodesicSettings, GeodesicSolver, WarmStart};
//! use ctmpc_metric::ConstantMetric;
//! use ctmpc_model::BoxSet;
//! use nalgebra::{matrix, vector};
//! let domain = BoxSet::cube("X", -1.0, 1.0).unwrap();
//! let metric = ConstantMetric::<2, 1>::new(
//!     matrix![2.0, 0.0; 0.0, 0.5], matrix![-1.0, 0.0], 0.5, domain,
//! ).unwrap();
//! let mut solver = GeodesicSolver::<2>::new(GeodesicSettings::default()).unwrap();
//! let r = solver
//!     .solve(&metric, &vector![0.0, 0.0], &vector![0.5, 0.5], WarmStart::Cold)
//!     .unwrap();
//! // d^2 = dx^T W^{-1} dx = 0.25 / 2 + 0.25 / 0.5
//! assert!((r.energy - 0.625).abs() < 1e-12);
//! assert_eq!(r.iterations, 1);
//! ```
#![deny(missing_docs)]

pub mod accuracy;
mod error;
mod feedback;
mod linalg;
mod nodes;
mod settings;
mod solver;

pub use error::{Endpoint, GeodesicError};
pub use feedback::{ContractingFeedback, FeedbackReport};
pub use settings::GeodesicSettings;
pub use solver::{GeodesicReport, GeodesicSolver, GeodesicStatus, WarmStart};
