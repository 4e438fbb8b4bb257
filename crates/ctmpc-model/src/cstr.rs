//! A discretised non-isothermal continuous stirred-tank reactor (CSTR).

use nalgebra::{SMatrix, SVector};
use serde::{Deserialize, Serialize};

use crate::bounds::{box_or_degenerate, require_positive};
use crate::{BoxSet, ModelError, Plant, Real};

/// Which measured disturbance enters the CSTR as the exogenous input `nu`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum CstrDisturbance {
    /// `nu` is the deviation of the feed concentration from `c_af`, in mol/L: it enters the
    /// concentration balance, `B_nu = tau q / V e_1` (not matched with the input).
    FeedConcentration,
    /// `nu` is the deviation of the feed temperature from `t_f`, in K: it enters the energy
    /// balance, `B_nu = tau q / V e_2` (matched with the input up to a factor).
    FeedTemperature,
}

/// A non-isothermal CSTR with an exothermic, irreversible first-order reaction `A -> B`,
/// cooled through a jacket whose temperature `T_c` is the input:
///
/// ```text
/// dC_A/dt = q/V (C_Af + nu_c - C_A) - k0 exp(-E/(R T)) C_A
/// dT/dt   = q/V (T_f + nu_T - T) + (-dH)/(rho C_p) k0 exp(-E/(R T)) C_A
///           + UA/(V rho C_p) (T_c - T)
/// ```
///
/// States `x = (C_A (mol/L), T (K))`, input `u = T_c (K)`, one measured disturbance
/// (feed concentration or feed temperature deviation, [`CstrDisturbance`]). Discretised by
/// explicit Euler with sampling time `tau` (min), which keeps the control-affine form of
/// eq. sys_dist_nom with constant `B_u = (0, tau UA/(V rho C_p))` and constant `B_nu`.
///
/// Default parameters are the textbook non-isothermal CSTR of Seborg, Edgar, Mellichamp and
/// Doyle, *Process Dynamics and Control* (Wiley, 3rd ed. 2011, the exothermic CSTR of the
/// modelling chapter; also Pottmann and Seborg, *J. Process Control* 2(4), 1992):
/// `q = 100 L/min`, `V = 100 L`, `rho = 1000 g/L`, `C_p = 0.239 J/(g K)`,
/// `dH = -5e4 J/mol`, `E/R = 8750 K`, `k0 = 7.2e10 1/min`, `UA = 5e4 J/(min K)`,
/// `C_Af = 1 mol/L`, `T_f = 350 K`; its steady state `(C_A, T) = (0.5 mol/L, 350 K)` at
/// `T_c = 300 K`. That steady state is open-loop unstable: the linearisation there has
/// eigenvalues `+2.83` and `-0.45` 1/min, so the reactor needs feedback, which makes it a
/// good test of the method. `tau = 0.05 min` resolves both time constants
/// (`tau |lambda| < 0.15`), so explicit Euler is an accurate discretisation.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct Cstr {
    /// Volumetric flow rate `q` (L/min).
    pub q: f64,
    /// Reactor volume `V` (L).
    pub volume: f64,
    /// Density `rho` (g/L).
    pub rho: f64,
    /// Heat capacity `C_p` (J/(g K)).
    pub cp: f64,
    /// Heat of reaction `dH` (J/mol) (negative: exothermic).
    pub delta_h: f64,
    /// Activation temperature `E/R` (K).
    pub e_over_r: f64,
    /// Pre-exponential factor `k0` (1/min).
    pub k0: f64,
    /// Heat transfer coefficient times area `UA` (J/(min K)).
    pub ua: f64,
    /// Nominal feed concentration `C_Af` (mol/L).
    pub c_af: f64,
    /// Nominal feed temperature `T_f` (K).
    pub t_f: f64,
    /// Sampling time `tau` (min).
    pub tau: f64,
    /// Which disturbance is the exogenous input.
    pub disturbance: CstrDisturbance,
    /// State box lower corner `(C_A, T)`.
    pub x_lo: [f64; 2],
    /// State box upper corner `(C_A, T)`.
    pub x_hi: [f64; 2],
    /// Coolant temperature range `[T_c_lo, T_c_hi]` (K).
    pub u_range: [f64; 2],
    /// Range of the disturbance deviation.
    pub nu_range: [f64; 2],
}

impl Default for Cstr {
    fn default() -> Self {
        Self {
            q: 100.0,
            volume: 100.0,
            rho: 1000.0,
            cp: 0.239,
            delta_h: -5.0e4,
            e_over_r: 8750.0,
            k0: 7.2e10,
            ua: 5.0e4,
            c_af: 1.0,
            t_f: 350.0,
            tau: 0.05,
            disturbance: CstrDisturbance::FeedTemperature,
            x_lo: [0.1, 320.0],
            x_hi: [0.9, 380.0],
            u_range: [270.0, 330.0],
            nu_range: [-10.0, 10.0],
        }
    }
}

impl Cstr {
    /// Check the parameters.
    ///
    /// # Errors
    /// [`ModelError::InvalidParameter`] for a non-finite or non-positive physical constant
    /// (the heat of reaction may have either sign), or [`ModelError::InvalidBox`].
    pub fn validate(&self) -> Result<(), ModelError> {
        let positive = [
            ("q", self.q),
            ("volume", self.volume),
            ("rho", self.rho),
            ("cp", self.cp),
            ("e_over_r", self.e_over_r),
            ("k0", self.k0),
            ("ua", self.ua),
            ("tau", self.tau),
            ("t_f", self.t_f),
        ];
        require_positive(&positive)?;
        for (name, value) in [("delta_h", self.delta_h), ("c_af", self.c_af)] {
            if !value.is_finite() {
                return Err(ModelError::InvalidParameter {
                    name,
                    value,
                    reason: "must be finite",
                });
            }
        }
        if self.x_lo[1] <= 0.0 {
            return Err(ModelError::InvalidParameter {
                name: "x_lo[1]",
                value: self.x_lo[1],
                reason: "the temperature box must be above 0 K",
            });
        }
        BoxSet::new("state box", self.x_lo.into(), self.x_hi.into())?;
        BoxSet::<1>::cube("input box", self.u_range[0], self.u_range[1])?;
        BoxSet::<1>::cube("exogenous range", self.nu_range[0], self.nu_range[1])?;
        Ok(())
    }

    /// The reaction rate constant `k(T) = k0 exp(-E/(R T))` (1/min).
    pub fn rate<T: Real>(&self, temperature: T) -> T {
        (-(temperature.recip() * self.e_over_r)).exp() * self.k0
    }

    /// The coolant temperature that holds `x` at rest under `nu = 0`, or `None` where the
    /// concentration balance alone is not at rest (a helper for steady-state references).
    pub fn steady_input(&self, x: &SVector<f64, 2>) -> Option<f64> {
        let k = self.rate(x[1]);
        let dc = self.q / self.volume * (self.c_af - x[0]) - k * x[0];
        if dc.abs() > 1e-9 {
            return None;
        }
        let heat = self.q / self.volume * (self.t_f - x[1])
            + (-self.delta_h) / (self.rho * self.cp) * k * x[0];
        Some(x[1] - heat * self.volume * self.rho * self.cp / self.ua)
    }
}

impl Plant<2, 1, 1> for Cstr {
    fn name(&self) -> &str {
        "cstr"
    }

    fn drift<T: Real>(&self, x: &SVector<T, 2>) -> SVector<T, 2> {
        let dil = self.q / self.volume;
        let k = self.rate(x[1]);
        let r = k * x[0];
        let dc = (-x[0] + self.c_af) * dil - r;
        let dt = (-x[1] + self.t_f) * dil + r * ((-self.delta_h) / (self.rho * self.cp))
            - x[1] * (self.ua / (self.volume * self.rho * self.cp));
        SVector::<T, 2>::new(x[0] + dc * self.tau, x[1] + dt * self.tau)
    }

    fn input_matrix<T: Real>(&self, _x: &SVector<T, 2>) -> SMatrix<T, 2, 1> {
        let gain = self.tau * self.ua / (self.volume * self.rho * self.cp);
        SMatrix::<T, 2, 1>::new(T::from(0.0), T::from(gain))
    }

    fn exogenous_matrix<T: Real>(&self, _x: &SVector<T, 2>) -> SMatrix<T, 2, 1> {
        let gain = self.tau * self.q / self.volume;
        match self.disturbance {
            CstrDisturbance::FeedConcentration => {
                SMatrix::<T, 2, 1>::new(T::from(gain), T::from(0.0))
            }
            CstrDisturbance::FeedTemperature => {
                SMatrix::<T, 2, 1>::new(T::from(0.0), T::from(gain))
            }
        }
    }

    fn state_box(&self) -> BoxSet<2> {
        box_or_degenerate(BoxSet::new("state box", self.x_lo.into(), self.x_hi.into()))
    }

    fn input_box(&self) -> BoxSet<1> {
        box_or_degenerate(BoxSet::cube("input box", self.u_range[0], self.u_range[1]))
    }

    fn exogenous_box(&self) -> BoxSet<1> {
        box_or_degenerate(BoxSet::cube(
            "exogenous range",
            self.nu_range[0],
            self.nu_range[1],
        ))
    }

    fn state_labels(&self) -> Vec<String> {
        vec!["C_A [mol/L]".into(), "T [K]".into()]
    }
}
