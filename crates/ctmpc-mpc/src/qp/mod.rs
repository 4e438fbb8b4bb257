//! Primal-dual interior-point solvers (Mehrotra predictor-corrector) for the convex QP
//! subproblems of the SQP method, in the condensed form
//!
//! ```text
//! min_p  1/2 p^T H p + g^T p
//! s.t.   lo <= p <= hi            (bounds; a side may be infinite)
//!        rl <= A p <= ru          (rows;   a side may be infinite)
//! ```
//!
//! One interior-point iteration ([`ipm::InteriorPoint::solve`], written once) generic over
//! the Newton system ([`ipm::KktSystem`]), with two systems for the two formulations of
//! the same QP ([`QpFormulation`], `QpSettings::formulation`): the same row scaling,
//! starting point, stopping tests and steps, so that their iterates agree up to round-off:
//!
//! - [`dense::Dense`] ([`DenseQp`]), condensed: `p = du` in `R^{N_h M}`, `H` and the rows `A` formed through
//!   the rollout sensitivities `S_{i+1} = dx_{i+1}/du`, the Newton matrix factorised by a
//!   dense Cholesky, `O((N_h M)^3)` per iteration.
//! - [`riccati::Riccati`] ([`RiccatiQp`]), lifted: the stage data `Q_i, S_i, R_i, A_i, B_i` as they are
//!   (the condensed `H`, `A` are never formed); the barrier terms are folded into the
//!   stage matrices and the Newton system is solved by a Riccati recursion, `O(N_h (N +
//!   M)^3)` per iteration on fixed-size matrices. The default.
//!
//! Why hand-written solvers and not clarabel: the subproblems have `N_h M` variables (5
//! for the paper's example) and a few dozen rows. A clarabel solve builds sparse CSC data,
//! a KKT symbolic factorisation and its own workspace on every call (allocation), while
//! these interior points work on workspaces allocated once: microseconds per QP and no
//! heap traffic. Interior point (rather than active set) because it is robust to the
//! degenerate and nearly parallel constraint rows the linearised state box and
//! contraction constraints produce.
//!
//! Why the dense solver first, and why the Riccati one now: at the paper's size the dense
//! factor of a `5 x 5` matrix is as cheap as anything, but the condensed cost grows like
//! `(N_h M)^3`: on the quadruple tank (`N = 4`, `M = 2`) at `N_h = 40` the condensed QP,
//! its Cholesky factors and the forming of `H` were 54% of a 18.6 ms step, and the step
//! time grew 22-fold from `N_h = 10` to 40. With the Riccati QP the step grows about
//! linearly (3-4x from `N_h = 10` to 40, the geodesic solves and the `O(N_h^2)`
//! sensitivities of the SQP's gradients included) and is as fast as the condensed one at
//! `N_h M = 5` (`docs/design.md`, "The hot path", has the figures).
//!
//! The files: `settings` (the [`QpSettings`] and the [`QpFormulation`]), `ipm` (the
//! iteration and the [`ipm::KktSystem`] trait), `dense` and `riccati` (the two systems).

mod dense;
pub(crate) mod ipm;
pub(crate) mod riccati;
mod settings;

pub(crate) use dense::DenseQp;
pub(crate) use riccati::RiccatiQp;
pub use settings::{QpFormulation, QpSettings};

/// The outcome of one QP solve.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(crate) enum QpStatus {
    /// Converged to the tolerance.
    Solved,
    /// Ran out of iterations (often a sign of an infeasible QP).
    MaxIterations,
    /// The Newton matrix could not be factorised or a number became non-finite.
    NumericalFailure,
}
