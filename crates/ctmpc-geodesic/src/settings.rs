//! Solver settings.

use serde::{Deserialize, Serialize};

use crate::GeodesicError;

/// Settings of the pseudospectral geodesic solver ([`crate::GeodesicSolver`]).
///
/// The default `D = 10`, `K = D + 1` comes from the measured accuracy study in
/// [`crate::accuracy`]: interior geodesics to `1e-9` or better, far boundary-constrained
/// ones to `1e-4`-`1e-2`, at about 3.6 us per warm-started Lotka-Volterra solve.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct GeodesicSettings {
    /// Polynomial degree `D` of each coordinate of the path (`D >= 2`). The path has
    /// `(D - 1) N` free values (its values at the interior Legendre-Gauss-Lobatto points).
    pub degree: usize,
    /// Number `K` of Legendre-Gauss-Lobatto quadrature nodes for the energy, `K >= D + 1`.
    /// The default `K = D + 1` makes them the interpolation nodes (Legendre pseudospectral
    /// collocation): the domain constraint then holds exactly at every point where `M` is
    /// evaluated. `K > D + 1` over-integrates; the nodes between interpolation nodes are
    /// then not constrained to the domain.
    pub nodes: usize,
    /// Convergence tolerance on the infinity norm of the projected gradient of the discrete
    /// energy with respect to the free node values, in state units, relative to
    /// `max(1, E)`. The solve stops when the projected gradient is below
    /// `min(tolerance max(1, E), relative_tolerance sqrt(E))`.
    pub tolerance: f64,
    /// Tolerance relative to `sqrt(E)`, the scale of the gradient and of the first
    /// variation `dE/dx` (both are linear in the path derivative). With the defaults it
    /// binds at small distances (`sqrt(E) < tolerance / relative_tolerance`, i.e.
    /// `d < 1e-2`), where an absolute tolerance alone would let the first variation lose
    /// its relative accuracy as `d -> 0` (it is what the MPC differentiates near the
    /// reference), and for very long paths (`E > 1e4`).
    pub relative_tolerance: f64,
    /// Cap on Newton iterations (each iteration evaluates the gradient once).
    pub max_iterations: usize,
    /// Cap on backtracking halvings in one line search.
    pub max_line_search: usize,
    /// Armijo sufficient-decrease constant in `(0, 1/2)`.
    pub armijo: f64,
}

impl Default for GeodesicSettings {
    fn default() -> Self {
        Self {
            degree: 10,
            nodes: 11,
            tolerance: 1e-8,
            relative_tolerance: 1e-6,
            max_iterations: 50,
            max_line_search: 30,
            armijo: 1e-4,
        }
    }
}

impl GeodesicSettings {
    /// Settings of degree `D` with `K = D + 1` quadrature nodes, the rest default.
    pub fn with_degree(degree: usize) -> Self {
        Self {
            degree,
            nodes: Self::collocation_nodes(degree),
            ..Self::default()
        }
    }

    /// The default node count for degree `D`: `K = D + 1` (collocation).
    pub fn collocation_nodes(degree: usize) -> usize {
        degree + 1
    }

    /// Check the settings.
    ///
    /// # Errors
    /// [`GeodesicError::InvalidSettings`] naming the field: `degree < 2` or `> 64`,
    /// `nodes < degree + 1` or `> 512`, a tolerance or relative tolerance that is not
    /// finite and positive,
    /// `max_iterations == 0`, or `armijo` outside `(0, 1/2)`.
    pub fn validate(&self) -> Result<(), GeodesicError> {
        let bad = |field, value: f64, reason| {
            Err(GeodesicError::InvalidSettings {
                field,
                value,
                reason,
            })
        };
        if self.degree < 2 || self.degree > 64 {
            return bad(
                "degree",
                self.degree as f64,
                "the path degree D must lie in 2..=64",
            );
        }
        if self.nodes < self.degree + 1 || self.nodes > 512 {
            return bad(
                "nodes",
                self.nodes as f64,
                "the quadrature needs degree + 1 <= K <= 512 nodes",
            );
        }
        if !(self.tolerance.is_finite() && self.tolerance > 0.0) {
            return bad(
                "tolerance",
                self.tolerance,
                "must be finite and positive (e.g. 1e-8)",
            );
        }
        if !(self.relative_tolerance.is_finite() && self.relative_tolerance > 0.0) {
            return bad(
                "relative_tolerance",
                self.relative_tolerance,
                "must be finite and positive (e.g. 1e-6)",
            );
        }
        if self.max_iterations == 0 {
            return bad("max_iterations", 0.0, "must be at least 1");
        }
        if !(self.armijo > 0.0 && self.armijo < 0.5) {
            return bad("armijo", self.armijo, "must lie in (0, 0.5), e.g. 1e-4");
        }
        Ok(())
    }
}
