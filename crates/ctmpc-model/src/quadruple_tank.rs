//! The quadruple-tank process (Johansson 2000), discretised: 4 states, 2 inputs.

use nalgebra::{SMatrix, SVector};
use serde::{Deserialize, Serialize};

use crate::bounds::{box_or_degenerate, require_positive};
use crate::{BoxSet, ModelError, Plant, Real};

/// The quadruple-tank process of K. H. Johansson, "The quadruple-tank process: a
/// multivariable laboratory process with an adjustable zero", *IEEE Trans. Control Syst.
/// Technol.* 8(3), 456-465, 2000:
///
/// ```text
/// dh1/dt = -a1/A1 sqrt(2 g h1) + a3/A1 sqrt(2 g h3) + gamma1 k1 v1 / A1
/// dh2/dt = -a2/A2 sqrt(2 g h2) + a4/A2 sqrt(2 g h4) + gamma2 k2 v2 / A2
/// dh3/dt = -a3/A3 sqrt(2 g h3) + (1 - gamma2) k2 v2 / A3 - q_d / (2 A3)
/// dh4/dt = -a4/A4 sqrt(2 g h4) + (1 - gamma1) k1 v1 / A4 - q_d / (2 A4)
/// ```
///
/// States `x = (h1, h2, h3, h4)` (cm; tanks 1 and 2 are the lower ones), inputs
/// `u = (v1, v2)` (pump voltages, V), one measured disturbance `nu = q_d` (cm^3/s): a
/// draw-off from the two upper tanks, half from each (a consumer that takes product
/// batch-wise on a known schedule, so it is forecast).
///
/// **Discretisation.** Explicit Euler with sampling time `tau` (s), which keeps the
/// control-affine form of eq. sys_dist_nom with constant `B_u` and `B_nu` and has exactly
/// the continuous model's steady states. The default `tau = 5 s` is below a fifth of the
/// fastest time constant on the state box (`2 sqrt(h) A / (a sqrt(2 g))`: 24 s for tank 3
/// at the P- level 1.8 cm, 18 s at the box's floor 1 cm; the slowest, tanks 1 and 2 near
/// 20 cm, are 60-90 s as the paper says).
///
/// **Boxes.** Levels in `[1, 20] cm` (the tanks are 20 cm high; the floor keeps every
/// level away from 0, where the square root's derivative is unbounded), pump voltages in
/// `[0, 6] V` and the draw-off in `[0, 1.5] cm^3/s` (a seventh of the pumps' flow at the
/// operating point).
///
/// Parameters of the paper's Table I and operating points P- (minimum phase, the default,
/// [`QuadrupleTank::minimum_phase`]) and P+ ([`QuadrupleTank::non_minimum_phase`]).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct QuadrupleTank {
    /// Cross-sections of the tanks `A1..A4` (cm^2).
    pub tank_area: [f64; 4],
    /// Cross-sections of the outlet holes `a1..a4` (cm^2).
    pub outlet_area: [f64; 4],
    /// Gravitational acceleration `g` (cm/s^2).
    pub g: f64,
    /// Pump gains `k1, k2` (cm^3/(V s)).
    pub pump_gain: [f64; 2],
    /// Valve splits `gamma1, gamma2` (the share of pump `i`'s flow into lower tank `i`).
    pub gamma: [f64; 2],
    /// Sampling time `tau` (s).
    pub tau: f64,
    /// Level range of every tank `[h_lo, h_hi]` (cm).
    pub level_range: [f64; 2],
    /// Voltage range of both pumps `[v_lo, v_hi]` (V).
    pub voltage_range: [f64; 2],
    /// Range of the draw-off `q_d` (cm^3/s).
    pub draw_off_range: [f64; 2],
}

impl Default for QuadrupleTank {
    fn default() -> Self {
        Self::minimum_phase()
    }
}

impl QuadrupleTank {
    /// The minimum-phase setting P- of the paper: `k = (3.33, 3.35)`,
    /// `gamma = (0.70, 0.60)`; operating point `h = (12.4, 12.7, 1.8, 1.4)` cm at
    /// `v = (3.0, 3.0)` V.
    pub fn minimum_phase() -> Self {
        Self {
            tank_area: [28.0, 32.0, 28.0, 32.0],
            outlet_area: [0.071, 0.057, 0.071, 0.057],
            g: 981.0,
            pump_gain: [3.33, 3.35],
            gamma: [0.70, 0.60],
            tau: 5.0,
            level_range: [1.0, 20.0],
            voltage_range: [0.0, 6.0],
            draw_off_range: [0.0, 1.5],
        }
    }

    /// The non-minimum-phase setting P+ of the paper: `k = (3.14, 3.29)`,
    /// `gamma = (0.43, 0.34)`; operating point `h = (12.6, 13.0, 4.8, 4.9)` cm at
    /// `v = (3.15, 3.15)` V.
    pub fn non_minimum_phase() -> Self {
        Self {
            // The paper's k1 = 3.14 cm^3/(V s), not pi.
            #[allow(clippy::approx_constant)]
            pump_gain: [3.14, 3.29],
            gamma: [0.43, 0.34],
            ..Self::minimum_phase()
        }
    }

    /// Check the parameters.
    ///
    /// # Errors
    /// [`ModelError::InvalidParameter`] for a non-finite or non-positive area, gain, `g` or
    /// `tau`, a valve split outside `(0, 1)`, a level floor at or below 0, or
    /// [`ModelError::InvalidBox`] for an empty range.
    pub fn validate(&self) -> Result<(), ModelError> {
        const AREA: [&str; 4] = [
            "tank_area[0]",
            "tank_area[1]",
            "tank_area[2]",
            "tank_area[3]",
        ];
        const HOLE: [&str; 4] = [
            "outlet_area[0]",
            "outlet_area[1]",
            "outlet_area[2]",
            "outlet_area[3]",
        ];
        let mut positive: Vec<(&'static str, f64)> = vec![
            ("g", self.g),
            ("tau", self.tau),
            ("pump_gain[0]", self.pump_gain[0]),
            ("pump_gain[1]", self.pump_gain[1]),
        ];
        for i in 0..4 {
            positive.push((AREA[i], self.tank_area[i]));
            positive.push((HOLE[i], self.outlet_area[i]));
        }
        require_positive(&positive)?;
        for (name, value) in [("gamma[0]", self.gamma[0]), ("gamma[1]", self.gamma[1])] {
            if !(value > 0.0 && value < 1.0) {
                return Err(ModelError::InvalidParameter {
                    name,
                    value,
                    reason: "a valve split must lie in (0, 1)",
                });
            }
        }
        if self.level_range[0].is_nan() || self.level_range[0] <= 0.0 {
            return Err(ModelError::InvalidParameter {
                name: "level_range[0]",
                value: self.level_range[0],
                reason: "the level floor must be above 0 cm (sqrt(h) is not differentiable at 0)",
            });
        }
        BoxSet::<4>::cube("level range", self.level_range[0], self.level_range[1])?;
        BoxSet::<2>::cube(
            "voltage range",
            self.voltage_range[0],
            self.voltage_range[1],
        )?;
        BoxSet::<1>::cube(
            "draw-off range",
            self.draw_off_range[0],
            self.draw_off_range[1],
        )?;
        Ok(())
    }

    /// The outflow coefficients `a_i / A_i sqrt(2 g)` (1/sqrt(s^2/cm)): tank `i` drains at
    /// `c_i sqrt(h_i)` cm/s.
    pub fn outflow_coefficients(&self) -> [f64; 4] {
        let s = (2.0 * self.g).sqrt();
        [0, 1, 2, 3].map(|i| self.outlet_area[i] / self.tank_area[i] * s)
    }

    /// The continuous-time vector field `dh/dt` at `(h, v, q_d)` (cm/s).
    pub fn vector_field(
        &self,
        h: &SVector<f64, 4>,
        v: &SVector<f64, 2>,
        q_d: f64,
    ) -> SVector<f64, 4> {
        let c = self.outflow_coefficients();
        let [a1, a2, a3, a4] = self.tank_area;
        let [k1, k2] = self.pump_gain;
        let [g1, g2] = self.gamma;
        let q = |i: usize| c[i] * h[i].sqrt();
        SVector::<f64, 4>::new(
            -q(0) + self.outlet_area[2] / a1 * (2.0 * self.g * h[2]).sqrt() + g1 * k1 * v[0] / a1,
            -q(1) + self.outlet_area[3] / a2 * (2.0 * self.g * h[3]).sqrt() + g2 * k2 * v[1] / a2,
            -q(2) + (1.0 - g2) * k2 * v[1] / a3 - q_d / (2.0 * a3),
            -q(3) + (1.0 - g1) * k1 * v[0] / a4 - q_d / (2.0 * a4),
        )
    }

    /// The steady levels for constant voltages `v` and draw-off `q_d` (where the upper
    /// tanks' inflow exceeds the draw-off), from `dh/dt = 0`: the upper tanks first, then
    /// the lower ones.
    pub fn steady_levels(&self, v: &SVector<f64, 2>, q_d: f64) -> Option<SVector<f64, 4>> {
        let [k1, k2] = self.pump_gain;
        let [g1, g2] = self.gamma;
        let two_g = 2.0 * self.g;
        // Outflow of tank i at rest: a_i sqrt(2 g h_i) = inflow_i  =>  h_i = (inflow/a_i)^2/(2g).
        let level =
            |inflow: f64, hole: f64| (inflow >= 0.0).then(|| (inflow / hole).powi(2) / two_g);
        let in3 = (1.0 - g2) * k2 * v[1] - q_d / 2.0;
        let in4 = (1.0 - g1) * k1 * v[0] - q_d / 2.0;
        let h3 = level(in3, self.outlet_area[2])?;
        let h4 = level(in4, self.outlet_area[3])?;
        let in1 = g1 * k1 * v[0] + in3;
        let in2 = g2 * k2 * v[1] + in4;
        let h1 = level(in1, self.outlet_area[0])?;
        let h2 = level(in2, self.outlet_area[1])?;
        Some(SVector::<f64, 4>::new(h1, h2, h3, h4))
    }

    /// The voltages that hold the lower levels `(h1, h2)` at rest under the draw-off `q_d`
    /// (the inverse of [`QuadrupleTank::steady_levels`] on the lower tanks): a 2x2 linear
    /// system in `v`, solved in closed form. `None` when it is singular or needs a level
    /// below 0 in an upper tank.
    pub fn steady_voltages(&self, h1: f64, h2: f64, q_d: f64) -> Option<SVector<f64, 2>> {
        let two_g = 2.0 * self.g;
        let [k1, k2] = self.pump_gain;
        let [g1, g2] = self.gamma;
        // Lower tank i at rest: a_i sqrt(2 g h_i) = gamma_i k_i v_i + (1 - gamma_j) k_j v_j - q_d/2.
        let q1 = self.outlet_area[0] * (two_g * h1).sqrt() + q_d / 2.0;
        let q2 = self.outlet_area[1] * (two_g * h2).sqrt() + q_d / 2.0;
        // [g1 k1, (1-g2) k2; (1-g1) k1, g2 k2] v = (q1, q2)
        let m = nalgebra::Matrix2::new(g1 * k1, (1.0 - g2) * k2, (1.0 - g1) * k1, g2 * k2);
        let v = m.try_inverse()? * nalgebra::Vector2::new(q1, q2);
        let levels = self.steady_levels(&v, q_d)?;
        ((levels[0] - h1).abs() < 1e-9 * (1.0 + h1)).then_some(v)
    }
}

impl Plant<4, 2, 1> for QuadrupleTank {
    fn name(&self) -> &str {
        "quadruple_tank"
    }

    fn drift<T: Real>(&self, x: &SVector<T, 4>) -> SVector<T, 4> {
        let c = self.outflow_coefficients();
        let [a1, a2, _, _] = self.tank_area;
        let s = (2.0 * self.g).sqrt();
        let root = [0, 1, 2, 3].map(|i| x[i].sqrt());
        let dh = [
            -(root[0] * c[0]) + root[2] * (self.outlet_area[2] / a1 * s),
            -(root[1] * c[1]) + root[3] * (self.outlet_area[3] / a2 * s),
            -(root[2] * c[2]),
            -(root[3] * c[3]),
        ];
        SVector::<T, 4>::from_fn(|i, _| x[i] + dh[i] * self.tau)
    }

    fn input_matrix<T: Real>(&self, _x: &SVector<T, 4>) -> SMatrix<T, 4, 2> {
        let [a1, a2, a3, a4] = self.tank_area;
        let [k1, k2] = self.pump_gain;
        let [g1, g2] = self.gamma;
        let t = self.tau;
        SMatrix::<T, 4, 2>::from_row_slice(&[
            T::from(t * g1 * k1 / a1),
            T::from(0.0),
            T::from(0.0),
            T::from(t * g2 * k2 / a2),
            T::from(0.0),
            T::from(t * (1.0 - g2) * k2 / a3),
            T::from(t * (1.0 - g1) * k1 / a4),
            T::from(0.0),
        ])
    }

    fn exogenous_matrix<T: Real>(&self, _x: &SVector<T, 4>) -> SMatrix<T, 4, 1> {
        let [_, _, a3, a4] = self.tank_area;
        let t = self.tau;
        SMatrix::<T, 4, 1>::new(
            T::from(0.0),
            T::from(0.0),
            T::from(-t / (2.0 * a3)),
            T::from(-t / (2.0 * a4)),
        )
    }

    fn state_box(&self) -> BoxSet<4> {
        box_or_degenerate(BoxSet::cube(
            "level range",
            self.level_range[0],
            self.level_range[1],
        ))
    }

    fn input_box(&self) -> BoxSet<2> {
        box_or_degenerate(BoxSet::cube(
            "voltage range",
            self.voltage_range[0],
            self.voltage_range[1],
        ))
    }

    fn exogenous_box(&self) -> BoxSet<1> {
        box_or_degenerate(BoxSet::cube(
            "draw-off range",
            self.draw_off_range[0],
            self.draw_off_range[1],
        ))
    }

    fn state_labels(&self) -> Vec<String> {
        (1..=4).map(|i| format!("h{i} [cm]")).collect()
    }
}
