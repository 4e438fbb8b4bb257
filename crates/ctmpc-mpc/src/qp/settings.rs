//! Settings of the interior-point QP solvers ([`QpSettings`]) and the choice of the Newton
//! system ([`QpFormulation`]).

use serde::{Deserialize, Serialize};

use crate::MpcError;

/// Settings of the interior-point QP solvers of the SQP subproblems: plain data,
/// `Default` = the values the controller has always used, checked by
/// [`QpSettings::validate`] (through [`crate::MpcSettings::validate`]).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct QpSettings {
    /// Tolerance on the primal residual and the complementarity `mu`; the dual residual
    /// is tested against `dual_tolerance_factor * tolerance` relative to the gradient's
    /// scale. Default `1e-11`: the duality gap left, up to `mu` times the number of
    /// sides, must stay below the SQP's merit changes near its solution. With `1e-10` the
    /// gap of the LV episode at `N_h = 40` (about 130 sides, up to `1.3e-8`) was as large
    /// as those changes and 4 of 60 steps fell back (issue 28); a test on the summed gap
    /// `s^T z <= tolerance` instead was too strict for the quadruple tank's QPs (round-off
    /// floor: `QpFailed` at 1 to 4 of 60 steps).
    pub tolerance: f64,
    /// Interior-point iteration cap. Default 60.
    pub max_iterations: usize,
    /// Factor on `tolerance` for the (relative) dual residual. Default 10.
    pub dual_tolerance_factor: f64,
    /// Floor on the centring target `sigma mu`, as a fraction of `tolerance`: driving `mu`
    /// far below the tolerance only makes the Newton matrix ill-conditioned. Default 0.01.
    pub centring_floor: f64,
    /// Fraction of the step to the boundary of the positive orthant taken. Default 0.99.
    pub step_to_boundary: f64,
    /// A solve that stalls is accepted when every residual meets
    /// `acceptable_factor * tolerance`. Default 100.
    pub acceptable_factor: f64,
    /// Diagonal regularisation of the Newton matrix (for a merely semidefinite Hessian),
    /// and the first shift (relative to its largest diagonal) when it is numerically
    /// indefinite. Default `1e-12`.
    pub regularisation: f64,
    /// How the subproblem is formulated and factorised: condensed (dense in `N_h M`
    /// inputs) or lifted with a Riccati recursion (linear in the horizon); both solve the
    /// same QP by the same iteration. Default [`QpFormulation::Riccati`].
    pub formulation: QpFormulation,
}

/// The formulation of the SQP's QP subproblem: the same QP and the same interior-point
/// iteration either way (iterates equal up to round-off), only the linear algebra
/// differs (the crate documentation, "Algorithm", says why two).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum QpFormulation {
    /// Condensed in the `N_h M` inputs: the Hessian `H = S^T Q S + ...` is formed through
    /// the rollout sensitivities `S` (`O(N_h^3)` per SQP iteration) and the Newton matrix
    /// is factorised densely, `O((N_h M)^3)` per interior-point iteration.
    Condensed,
    /// Lifted in `(dx_i, du_i)` with the linearised dynamics as equality constraints; each
    /// interior-point iteration factorises the Newton system by a Riccati recursion,
    /// `O(N_h (N + M)^3)`, on fixed-size stage matrices. The default: as fast as the
    /// condensed QP at the paper's `N_h M = 5` and faster beyond (a step of the CCMPC on
    /// the quadruple tank 1.6-1.7x faster at `N_h = 10`, 8x at `N_h = 40`).
    #[default]
    Riccati,
}

impl Default for QpSettings {
    fn default() -> Self {
        Self {
            tolerance: 1e-11,
            max_iterations: 60,
            dual_tolerance_factor: 10.0,
            centring_floor: 0.01,
            step_to_boundary: 0.99,
            acceptable_factor: 100.0,
            regularisation: 1e-12,
            formulation: QpFormulation::Riccati,
        }
    }
}

impl QpSettings {
    /// Check the settings.
    ///
    /// # Errors
    /// [`MpcError::InvalidSettings`] naming the first bad field (`qp.` prefix).
    pub fn validate(&self) -> Result<(), MpcError> {
        let positive = [
            ("qp.tolerance", self.tolerance),
            ("qp.dual_tolerance_factor", self.dual_tolerance_factor),
            ("qp.acceptable_factor", self.acceptable_factor),
        ];
        for (name, value) in positive {
            if !(value > 0.0 && value.is_finite()) {
                return Err(MpcError::InvalidSettings {
                    name,
                    value,
                    reason: "must be finite and positive",
                });
            }
        }
        if self.max_iterations == 0 {
            return Err(MpcError::InvalidSettings {
                name: "qp.max_iterations",
                value: 0.0,
                reason: "must be at least 1",
            });
        }
        if !(self.centring_floor >= 0.0 && self.centring_floor <= 1.0) {
            return Err(MpcError::InvalidSettings {
                name: "qp.centring_floor",
                value: self.centring_floor,
                reason: "must lie in [0, 1]",
            });
        }
        if !(self.step_to_boundary > 0.0 && self.step_to_boundary < 1.0) {
            return Err(MpcError::InvalidSettings {
                name: "qp.step_to_boundary",
                value: self.step_to_boundary,
                reason: "must lie in (0, 1)",
            });
        }
        if !(self.regularisation >= 0.0 && self.regularisation < 1e-3) {
            return Err(MpcError::InvalidSettings {
                name: "qp.regularisation",
                value: self.regularisation,
                reason: "must lie in [0, 1e-3)",
            });
        }
        Ok(())
    }
}
