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
//! - Each coordinate of `c` is a polynomial of degree `D` in `s` (a Chebyshev series),
//!   represented by its values at the `D + 1` Chebyshev-Gauss-Lobatto (CGL) points
//!   `s_j = (1 - cos(pi j / D)) / 2`. Values and coefficients are related by a DCT, so this
//!   is the same polynomial space; node values make the endpoints `p_0 = x*`, `p_D = x`
//!   exact (they are simply not unknowns) and make the domain constraint a simple bound.
//! - The energy is integrated by **Clenshaw-Curtis** quadrature on `K >= D + 1` CGL nodes
//!   of `[0, 1]`. Why Clenshaw-Curtis rather than Gauss-Legendre: its nodes include the
//!   endpoints (so `M(x)`, `M(x*)` and `gamma_s(0)`, `gamma_s(1)` are node values), and
//!   with `K = D + 1` (the default) the quadrature nodes *are* the interpolation nodes, so
//!   the box constraint on the unknowns is exactly "every point where `M` is evaluated lies
//!   in the certified domain" (Gauss nodes lie between interpolation nodes, where the
//!   interpolant can overshoot the box), and the interpolation matrix is the identity,
//!   which makes the Hessian assembly four times cheaper. For smooth integrands
//!   Clenshaw-Curtis converges at essentially the rate of Gauss (Trefethen, SIAM Rev. 2008);
//!   the accuracy study below measures it.
//! - `E` is minimised over the `(D - 1) N` interior values by a **projected Newton**
//!   method (Bertsekas 1982) with the exact Hessian, built from `dW` and `d^2 W` through
//!   `dM = -M dW M` and `d^2 M = M dW_l M dW_i M + M dW_i M dW_l M - M d^2W_il M`, a
//!   Levenberg shift when the Hessian is indefinite, Armijo backtracking that also rejects
//!   any trial path with a quadrature node outside the domain or `W` not positive
//!   definite, and a tolerance on the projected gradient. The `(D - 1) N` system is dense,
//!   stored and Cholesky-factored in preallocated storage: a solve does not allocate.
//! - Warm start ([`WarmStart::Previous`]): the previous node values shifted affinely onto
//!   the new endpoints. A constant metric has the straight line as geodesic; the cold start
//!   is that line and is returned after one iteration (one gradient evaluation).
//! - The first variation is reported as the exact derivative of the *discrete* minimal
//!   energy with respect to the endpoint node (envelope theorem), so it is consistent with
//!   finite differences of the reported energy to round-off; it converges to
//!   `2 M(x) gamma_s(1)` spectrally in `D` (both are tested).
//!
//! ## Accuracy study
//! See [`accuracy`] for the measured distance error against `D`, which fixes the default
//! `D` in [`GeodesicSettings::default`].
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
