//! The discrete-time Lotka-Volterra model of the paper's Section V (eq. sim:sys).

use nalgebra::{SMatrix, SVector};
use serde::{Deserialize, Serialize};

use crate::bounds::{box_or_degenerate, require_positive};
use crate::{BoxSet, ModelError, Plant, Real};

/// The paper's discrete Lotka-Volterra predator-prey model (Section V, eq. sim:sys):
///
/// ```text
/// x1+ = (1 + tau alpha) x1 + tau beta x1 - tau alpha x1 x2 + u + nu
/// x2+ = (1 - tau alpha) x2 + tau beta x2 + tau alpha x1 x2
/// ```
///
/// `x1` is the predator (product), `x2` the prey, `u` the human interaction and `nu` an
/// environmental disturbance, so `B_u = B_nu = e_1`. Defaults are the paper's:
/// `alpha = 1`, `beta = 0.001` (here `growth_beta`, not to be confused with the
/// contraction rate), `tau = 0.1`, `x in [0.1, 2]^2`, `u in [-1, 1]`; the exogenous range
/// defaults to `[-0.5, 0.5]`, which holds the paper's `0.1 sin(0.1 k) + 0.1 w_k` for
/// `|w_k| <= 4`.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct LotkaVolterra {
    /// Normalised growth/interaction rate `alpha`.
    pub alpha: f64,
    /// Normalised growth parameter `beta` of eq. sim:sys (0.001 in the paper).
    pub growth_beta: f64,
    /// Sampling time `tau`.
    pub tau: f64,
    /// State box lower bound (both states).
    pub x_lo: f64,
    /// State box upper bound (both states).
    pub x_hi: f64,
    /// Input bound: `u in [-u_max, u_max]`.
    pub u_max: f64,
    /// Exogenous range: `nu in [-nu_max, nu_max]`.
    pub nu_max: f64,
}

impl Default for LotkaVolterra {
    fn default() -> Self {
        Self {
            alpha: 1.0,
            growth_beta: 0.001,
            tau: 0.1,
            x_lo: 0.1,
            x_hi: 2.0,
            u_max: 1.0,
            nu_max: 0.5,
        }
    }
}

impl LotkaVolterra {
    /// Check the parameters.
    ///
    /// # Errors
    /// [`ModelError::InvalidParameter`] for a non-finite or non-positive `alpha`, `tau`,
    /// `u_max`, `nu_max`; a growth parameter outside `[0, 1/tau]` (a per-step growth
    /// `tau growth_beta` above 1 more than doubles the populations each step); a
    /// disturbance range `nu_max > u_max` (the matched disturbance must be compensable:
    /// the feedforward `-nu_k` has to fit in `U`); or an empty state box.
    pub fn validate(&self) -> Result<(), ModelError> {
        let positive = [
            ("alpha", self.alpha),
            ("tau", self.tau),
            ("u_max", self.u_max),
            ("nu_max", self.nu_max),
        ];
        require_positive(&positive)?;
        if !(self.growth_beta >= 0.0 && self.tau * self.growth_beta <= 1.0) {
            return Err(ModelError::InvalidParameter {
                name: "growth_beta",
                value: self.growth_beta,
                reason: "must lie in [0, 1/tau] (the paper's is 0.001)",
            });
        }
        if self.nu_max > self.u_max {
            return Err(ModelError::InvalidParameter {
                name: "nu_max",
                value: self.nu_max,
                reason: "must not exceed u_max: the input must be able to compensate the matched disturbance (-nu_k in U)",
            });
        }
        BoxSet::<2>::cube("state box", self.x_lo, self.x_hi)?;
        Ok(())
    }

    /// The interior fixed point `(1 - beta/alpha, 1 + beta/alpha)` under `u = nu = 0`.
    pub fn fixed_point(&self) -> SVector<f64, 2> {
        let r = self.growth_beta / self.alpha;
        SVector::<f64, 2>::new(1.0 - r, 1.0 + r)
    }
}

impl Plant<2, 1, 1> for LotkaVolterra {
    fn name(&self) -> &str {
        "lotka_volterra"
    }

    fn drift<T: Real>(&self, x: &SVector<T, 2>) -> SVector<T, 2> {
        let ta = self.tau * self.alpha;
        let tb = self.tau * self.growth_beta;
        let x1x2 = x[0] * x[1];
        SVector::<T, 2>::new(
            x[0] * (1.0 + ta + tb) - x1x2 * ta,
            x[1] * (1.0 - ta + tb) + x1x2 * ta,
        )
    }

    fn input_matrix<T: Real>(&self, _x: &SVector<T, 2>) -> SMatrix<T, 2, 1> {
        SMatrix::<T, 2, 1>::new(T::from(1.0), T::from(0.0))
    }

    fn exogenous_matrix<T: Real>(&self, _x: &SVector<T, 2>) -> SMatrix<T, 2, 1> {
        SMatrix::<T, 2, 1>::new(T::from(1.0), T::from(0.0))
    }

    fn state_box(&self) -> BoxSet<2> {
        box_or_degenerate(BoxSet::cube("state box", self.x_lo, self.x_hi))
    }

    fn input_box(&self) -> BoxSet<1> {
        box_or_degenerate(BoxSet::cube("input box", -self.u_max, self.u_max))
    }

    fn exogenous_box(&self) -> BoxSet<1> {
        box_or_degenerate(BoxSet::cube("exogenous range", -self.nu_max, self.nu_max))
    }

    fn state_labels(&self) -> Vec<String> {
        vec!["x1 (predator)".into(), "x2 (prey)".into()]
    }
}
