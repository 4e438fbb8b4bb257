//! The economic stage cost `l(x, u, theta_i)` of eq. EMPCini, with parameters `theta` that
//! come as a forecast over the horizon (prices, weights), and derivatives by automatic
//! differentiation.
//!
//! **Stage indexing.** Stage `i` of the horizon problem solved at step `k` stands for the
//! absolute time `k + i`: it sees `x_i` (the prediction of `x_{k+i}`), `u_i`, the reference
//! `x*_{k+i}`, the feedforward `u*_i` and the parameters `theta_{k+i}`, element `i` of the
//! parameter forecast (element 0 the current value, as for the disturbance forecast). The
//! terminal stage `i = N` sees `x_N`, `x*_{k+N}` and `theta_{k+N}` (element `N`); it has no
//! input of its own. A parameter forecast therefore holds `N + 1` values per parameter.
//! [`Stage`] carries all of it; nothing is filled with the current value behind the
//! user's back.

use ctmpc_model::Real;
use nalgebra::{SMatrix, SVector};
use num_dual::{hessian, partial_hessian, Dual2SVec64, HyperDualSVec64};
use serde::{Deserialize, Serialize};

/// What a stage cost sees besides `(x, u)`: where in the horizon it is, the reference
/// there and the forecast parameters for that time (see the module documentation for the
/// indexing).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Stage<'a, const N: usize, const M: usize> {
    /// The stage index `i`, `0..=N_h`.
    pub index: usize,
    /// Whether this is the terminal stage `i = N_h` (no input of its own).
    pub terminal: bool,
    /// The reference state `x*_{k+i}`.
    pub reference: &'a SVector<f64, N>,
    /// The feedforward `u*_i` that moves `x*_{k+i}` to `x*_{k+i+1}` under the forecast
    /// `nu_hat_i` (least squares, Cor. tracking offset); at the terminal stage that of
    /// stage `N_h - 1`.
    pub reference_input: &'a SVector<f64, M>,
    /// The parameters `theta_{k+i}` ([`StageCost::parameters`] values).
    pub parameters: &'a [f64],
}

impl<const N: usize, const M: usize> Stage<'_, N, M> {
    /// Parameter `j` of this stage, `0` when the stage has none (a cost with no
    /// parameters).
    pub fn parameter(&self, j: usize) -> f64 {
        self.parameters.get(j).copied().unwrap_or(0.0)
    }
}

/// The parameter forecast of one step: `width` parameters per stage for the stages
/// `0..=N_h`, stage-major (`values[i * width + j]` is parameter `j` at time `k + i`;
/// stage 0 is the current value).
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct ParameterForecast<'a> {
    /// The values, stage-major.
    pub values: &'a [f64],
    /// Parameters per stage.
    pub width: usize,
}

impl<'a> ParameterForecast<'a> {
    /// A forecast of `width` parameters per stage.
    pub fn new(values: &'a [f64], width: usize) -> Self {
        Self { values, width }
    }

    /// The number of stages it covers (`values.len() / width`; `usize::MAX` for a width
    /// of 0: a cost without parameters needs none).
    pub fn stages(&self) -> usize {
        self.values
            .len()
            .checked_div(self.width)
            .unwrap_or(usize::MAX)
    }

    /// The parameters of stage `i` (empty beyond the end or for width 0).
    pub fn stage(&self, i: usize) -> &'a [f64] {
        let (a, b) = (i * self.width, (i + 1) * self.width);
        self.values.get(a..b).unwrap_or(&[])
    }
}

/// Value, gradient and Hessian of a stage cost at one `(x, u)`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct StageDerivatives<const N: usize, const M: usize> {
    /// `l(x, u)`.
    pub value: f64,
    /// `dl/dx`.
    pub gx: SVector<f64, N>,
    /// `dl/du`.
    pub gu: SVector<f64, M>,
    /// `d^2 l / dx^2`.
    pub hxx: SMatrix<f64, N, N>,
    /// `d^2 l / (dx du)`, `N x M`.
    pub hxu: SMatrix<f64, N, M>,
    /// `d^2 l / du^2`.
    pub huu: SMatrix<f64, M, M>,
}

/// An economic stage cost `l(x, u, theta_i)` (eq. EMPCini: the horizon cost is
/// `sum_{i=0}^{N-1} l(x_i, u_i, theta_i) + l_N(x_N, theta_N)`, the paper's
/// `sum_{i=0}^{N} l(x_i, u_i)` with the undefined `u_N` replaced by a terminal cost).
///
/// Write [`StageCost::eval`] once, generic over the scalar [`Real`]; first and second
/// derivatives in `(x, u)` then come from forward-mode automatic differentiation
/// ([`StageCost::derivatives`], which an implementation may override by hand). The
/// parameters of the stage (a price, a weight) arrive in [`Stage::parameters`], one value
/// per parameter for the stage's own time (module documentation).
///
/// # Example
/// ```
/// use ctmpc_model::Real;
/// use ctmpc_mpc::{Stage, StageCost};
/// use nalgebra::{vector, SVector};
/// /// Input energy bought at a forecast price theta_0, and a reward for predator (x1).
/// struct Harvest;
/// impl StageCost<2, 1> for Harvest {
///     fn parameters(&self) -> usize {
///         1
///     }
///     fn eval<T: Real>(&self, x: &SVector<T, 2>, u: &SVector<T, 1>, stage: &Stage<'_, 2, 1>) -> T {
///         u[0] * u[0] * stage.parameter(0) - x[0] * 0.1
///     }
/// }
/// let (r, ff) = (vector![1.0, 1.0], vector![0.0]);
/// let stage = Stage { index: 0, terminal: false, reference: &r, reference_input: &ff, parameters: &[2.0] };
/// let d = Harvest.derivatives(&vector![1.0, 1.0], &vector![0.5], &stage);
/// assert!((d.gu[0] - 2.0).abs() < 1e-12 && (d.gx[0] + 0.1).abs() < 1e-12);
/// ```
pub trait StageCost<const N: usize, const M: usize>: Send + Sync {
    /// The number of parameters per stage (`theta_i` has this many values); default 0.
    fn parameters(&self) -> usize {
        0
    }

    /// Constants `(c_x, c_u)` with `l(x, u, theta) <= c_x |x - x*|^2 + c_u |u - u*|^2` at
    /// every stage and every parameter value (`x*` the stage's reference, `u*` its
    /// feedforward), as the automatic terminal cost needs them
    /// ([`crate::TerminalCost::Auto`]); `None` (the default) when the cost has no such
    /// bound (an input energy `|u|^2`, a price term).
    fn tail_weights(&self) -> Option<(f64, f64)> {
        None
    }

    /// The stage cost `l(x, u, theta_i)` at stage `stage`.
    fn eval<T: Real>(&self, x: &SVector<T, N>, u: &SVector<T, M>, stage: &Stage<'_, N, M>) -> T;

    /// The terminal cost `l_N(x_N, theta_N)`; defaults to `l(x_N, u*_{N-1}, theta_N)`
    /// (the stage cost with the last feedforward as the undefined `u_N`, a constant in
    /// the decision variables).
    fn terminal<T: Real>(&self, x: &SVector<T, N>, stage: &Stage<'_, N, M>) -> T {
        self.eval(x, &stage.reference_input.map(T::from), stage)
    }

    /// Value, gradient and Hessian of `l` at `(x, u)` by automatic differentiation
    /// (second-order dual numbers in `x` and in `u`, hyper-dual numbers for the cross
    /// term). No allocation.
    fn derivatives(
        &self,
        x: &SVector<f64, N>,
        u: &SVector<f64, M>,
        stage: &Stage<'_, N, M>,
    ) -> StageDerivatives<N, M> {
        let (value, gx, hxx) = hessian(
            |xd: SVector<Dual2SVec64<N>, N>| {
                let ud = u.map(Dual2SVec64::<N>::from_re);
                self.eval(&xd, &ud, stage)
            },
            x,
        );
        let (_, gu, huu) = hessian(
            |ud: SVector<Dual2SVec64<M>, M>| {
                let xd = x.map(Dual2SVec64::<M>::from_re);
                self.eval(&xd, &ud, stage)
            },
            u,
        );
        let (_, _, _, hxu) = partial_hessian(
            |(xd, ud): (
                SVector<HyperDualSVec64<N, M>, N>,
                SVector<HyperDualSVec64<N, M>, M>,
            )| { self.eval(&xd, &ud, stage) },
            (x, u),
        );
        StageDerivatives {
            value,
            gx,
            gu,
            hxx,
            hxu,
            huu,
        }
    }

    /// Value, gradient and Hessian of the terminal cost `l_N` at `x` (automatic
    /// differentiation).
    fn terminal_derivatives(
        &self,
        x: &SVector<f64, N>,
        stage: &Stage<'_, N, M>,
    ) -> (f64, SVector<f64, N>, SMatrix<f64, N, N>) {
        hessian(
            |xd: SVector<Dual2SVec64<N>, N>| self.terminal(&xd, stage),
            x,
        )
    }
}

/// The paper's stage cost `l(x, u) = ||u||^2` (Section V: minimal human interaction).
/// Its terminal cost is zero.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct InputEnergy;

impl<const N: usize, const M: usize> StageCost<N, M> for InputEnergy {
    fn eval<T: Real>(&self, _x: &SVector<T, N>, u: &SVector<T, M>, _: &Stage<'_, N, M>) -> T {
        let mut s = T::from(0.0);
        for j in 0..M {
            s += u[j] * u[j];
        }
        s
    }

    fn terminal<T: Real>(&self, _x: &SVector<T, N>, _: &Stage<'_, N, M>) -> T {
        T::from(0.0)
    }

    fn derivatives(
        &self,
        _x: &SVector<f64, N>,
        u: &SVector<f64, M>,
        _: &Stage<'_, N, M>,
    ) -> StageDerivatives<N, M> {
        StageDerivatives {
            value: u.norm_squared(),
            gx: SVector::zeros(),
            gu: u * 2.0,
            hxx: SMatrix::zeros(),
            hxu: SMatrix::zeros(),
            huu: SMatrix::identity() * 2.0,
        }
    }
}

/// A stage cost for process operation: input energy, weighted tracking and a
/// price-weighted linear term,
///
/// ```text
/// l(x, u, theta_i)   = w |u|^2 + sum_j q_j (x_j - x*_j)^2 + sum_j r_j (u_j - u*_j)^2
///                      + theta_i,0 (c^T u + d^T x + e)
/// l_N(x_N, theta_N)  = sum_j qN_j (x_N,j - x*_N,j)^2
/// ```
///
/// `theta_i,0` is the forecast price at stage `i` (one parameter when any of `c`, `d`, `e`
/// is non-zero, none otherwise), `x*` the reference and `u*` the feedforward of the
/// stage ([`Stage`]). The price term has the units of the price times those of
/// `c^T u + d^T x + e` (e.g. EUR/kWh times kWh per step); the terminal cost has no price
/// term (its interval lies beyond the horizon). With `w = 1` and every other coefficient
/// zero it is [`InputEnergy`].
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct EconomicCost<const N: usize, const M: usize> {
    /// `w`, the weight of `|u|^2`.
    pub input_energy: f64,
    /// `q`, the weights of `(x - x*)^2`.
    pub state_weights: SVector<f64, N>,
    /// `r`, the weights of `(u - u*)^2`.
    pub input_weights: SVector<f64, M>,
    /// `qN`, the terminal weights of `(x_N - x*_N)^2`.
    pub terminal_weights: SVector<f64, N>,
    /// `c`, the priced amount per unit input.
    pub price_input: SVector<f64, M>,
    /// `d`, the priced amount per unit state.
    pub price_state: SVector<f64, N>,
    /// `e`, the priced amount per step at `x = 0, u = 0`.
    pub price_constant: f64,
}

impl<const N: usize, const M: usize> Default for EconomicCost<N, M> {
    /// The paper's `|u|^2`.
    fn default() -> Self {
        Self {
            input_energy: 1.0,
            state_weights: SVector::zeros(),
            input_weights: SVector::zeros(),
            terminal_weights: SVector::zeros(),
            price_input: SVector::zeros(),
            price_state: SVector::zeros(),
            price_constant: 0.0,
        }
    }
}

impl<const N: usize, const M: usize> EconomicCost<N, M> {
    /// Whether the cost has a price term (and so one parameter per stage).
    pub fn priced(&self) -> bool {
        self.price_input.iter().any(|v| *v != 0.0)
            || self.price_state.iter().any(|v| *v != 0.0)
            || self.price_constant != 0.0
    }

    /// The priced amount `c^T u + d^T x + e` of one step (what the price multiplies).
    pub fn priced_amount(&self, x: &SVector<f64, N>, u: &SVector<f64, M>) -> f64 {
        self.price_input.dot(u) + self.price_state.dot(x) + self.price_constant
    }

    /// Check that every coefficient is finite and every weight nonnegative (a negative
    /// weight makes the horizon problem unbounded).
    ///
    /// # Errors
    /// [`crate::MpcError::InvalidSettings`] naming the coefficient.
    pub fn validate(&self) -> Result<(), crate::MpcError> {
        let weights = std::iter::once(("cost.input_energy", self.input_energy))
            .chain(
                self.state_weights
                    .iter()
                    .map(|v| ("cost.state_weights", *v)),
            )
            .chain(
                self.input_weights
                    .iter()
                    .map(|v| ("cost.input_weights", *v)),
            )
            .chain(
                self.terminal_weights
                    .iter()
                    .map(|v| ("cost.terminal_weights", *v)),
            );
        for (name, value) in weights {
            if !(value.is_finite() && value >= 0.0) {
                return Err(crate::MpcError::InvalidSettings {
                    name,
                    value,
                    reason: "a weight must be finite and nonnegative",
                });
            }
        }
        let prices = std::iter::once(("cost.price_constant", self.price_constant))
            .chain(self.price_input.iter().map(|v| ("cost.price_input", *v)))
            .chain(self.price_state.iter().map(|v| ("cost.price_state", *v)));
        for (name, value) in prices {
            if !value.is_finite() {
                return Err(crate::MpcError::InvalidSettings {
                    name,
                    value,
                    reason: "must be finite",
                });
            }
        }
        Ok(())
    }
}

impl<const N: usize, const M: usize> StageCost<N, M> for EconomicCost<N, M> {
    fn parameters(&self) -> usize {
        usize::from(self.priced())
    }

    /// `(max q_j, max r_j)` for a pure tracking cost (no input energy, no price term);
    /// `None` otherwise.
    fn tail_weights(&self) -> Option<(f64, f64)> {
        if self.priced() || self.input_energy != 0.0 {
            return None;
        }
        let q = self.state_weights.iter().fold(0.0f64, |m, v| m.max(*v));
        let r = self.input_weights.iter().fold(0.0f64, |m, v| m.max(*v));
        Some((q, r))
    }

    /// Terms with a zero weight are left out, not multiplied by 0: a zero weight adds
    /// exactly 0 even where the deviation's square overflows (a diverged state), where
    /// `0 * inf` would make the cost NaN.
    fn eval<T: Real>(&self, x: &SVector<T, N>, u: &SVector<T, M>, stage: &Stage<'_, N, M>) -> T {
        let mut s = T::from(0.0);
        for j in 0..M {
            if self.input_energy != 0.0 {
                s += u[j] * u[j] * self.input_energy;
            }
            if self.input_weights[j] != 0.0 {
                let du = u[j] - stage.reference_input[j];
                s += du * du * self.input_weights[j];
            }
        }
        for j in 0..N {
            if self.state_weights[j] != 0.0 {
                let dx = x[j] - stage.reference[j];
                s += dx * dx * self.state_weights[j];
            }
        }
        if self.priced() {
            let mut amount = T::from(self.price_constant);
            for j in 0..M {
                amount += u[j] * self.price_input[j];
            }
            for j in 0..N {
                amount += x[j] * self.price_state[j];
            }
            s += amount * stage.parameter(0);
        }
        s
    }

    fn terminal<T: Real>(&self, x: &SVector<T, N>, stage: &Stage<'_, N, M>) -> T {
        let mut s = T::from(0.0);
        for j in 0..N {
            if self.terminal_weights[j] != 0.0 {
                let dx = x[j] - stage.reference[j];
                s += dx * dx * self.terminal_weights[j];
            }
        }
        s
    }

    /// Closed form (the cost is quadratic plus linear; checked against automatic and
    /// finite differences in the tests).
    fn derivatives(
        &self,
        x: &SVector<f64, N>,
        u: &SVector<f64, M>,
        stage: &Stage<'_, N, M>,
    ) -> StageDerivatives<N, M> {
        let price = if self.priced() {
            stage.parameter(0)
        } else {
            0.0
        };
        let dx = x - stage.reference;
        let du = u - stage.reference_input;
        StageDerivatives {
            value: self.eval(x, u, stage),
            gx: dx.component_mul(&self.state_weights) * 2.0 + self.price_state * price,
            gu: u * (2.0 * self.input_energy)
                + du.component_mul(&self.input_weights) * 2.0
                + self.price_input * price,
            hxx: SMatrix::from_diagonal(&(self.state_weights * 2.0)),
            hxu: SMatrix::zeros(),
            huu: SMatrix::from_diagonal(&self.input_weights.map(|r| 2.0 * (r + self.input_energy))),
        }
    }

    fn terminal_derivatives(
        &self,
        x: &SVector<f64, N>,
        stage: &Stage<'_, N, M>,
    ) -> (f64, SVector<f64, N>, SMatrix<f64, N, N>) {
        let dx = x - stage.reference;
        (
            self.terminal(x, stage),
            dx.component_mul(&self.terminal_weights) * 2.0,
            SMatrix::from_diagonal(&(self.terminal_weights * 2.0)),
        )
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::vector;

    /// A zero weight adds exactly 0, also where the deviation's square overflows (the
    /// realised input energy of a diverged open loop was NaN: 0 * inf).
    #[test]
    fn zero_weights_add_nothing_at_a_diverged_state() {
        let cost = EconomicCost::<2, 1>::default();
        let (xr, ur) = (vector![1.0, 1.0], vector![0.0]);
        let stage = Stage {
            index: 0,
            terminal: false,
            reference: &xr,
            reference_input: &ur,
            parameters: &[],
        };
        let x = vector![3e200, -1e250];
        assert_eq!(cost.eval(&x, &vector![0.5], &stage), 0.25);
        assert_eq!(cost.terminal(&x, &stage), 0.0);
        let tracking = EconomicCost {
            state_weights: vector![0.0, 2.0],
            ..cost
        };
        assert_eq!(
            tracking.eval(&vector![3e200, 2.0], &vector![0.5], &stage),
            2.25
        );
    }

    /// A nonlinear cost that uses its parameter, the reference and the feedforward.
    struct Mixed;
    impl StageCost<2, 1> for Mixed {
        fn parameters(&self) -> usize {
            1
        }
        fn eval<T: Real>(&self, x: &SVector<T, 2>, u: &SVector<T, 1>, st: &Stage<'_, 2, 1>) -> T {
            x[0] * x[1] * u[0] * st.parameter(0)
                + ((x[0] - st.reference[0]) * 0.5).sin()
                + (u[0] - st.reference_input[0]).powi(3)
        }
    }

    /// Central finite differences of `l(., ., stage)`: gradient, `d2l/du2` and the cross
    /// term, against the automatic derivatives.
    fn check_against_finite_differences<C: StageCost<2, 1>>(
        cost: &C,
        x: SVector<f64, 2>,
        u: SVector<f64, 1>,
        stage: &Stage<'_, 2, 1>,
    ) {
        let d = cost.derivatives(&x, &u, stage);
        let f = |x: SVector<f64, 2>, u: SVector<f64, 1>| cost.eval(&x, &u, stage);
        assert_eq!(d.value, f(x, u));
        let h = 1e-5;
        for i in 0..2 {
            let e = SVector::<f64, 2>::from_fn(|k, _| if k == i { h } else { 0.0 });
            let fd = (f(x + e, u) - f(x - e, u)) / (2.0 * h);
            assert!((fd - d.gx[i]).abs() < 1e-8, "gx[{i}]: {fd} vs {}", d.gx[i]);
            let fdu =
                (f(x + e, u + vector![h]) - f(x + e, u - vector![h]) - f(x - e, u + vector![h])
                    + f(x - e, u - vector![h]))
                    / (4.0 * h * h);
            assert!(
                (fdu - d.hxu[(i, 0)]).abs() < 1e-5,
                "{fdu} {}",
                d.hxu[(i, 0)]
            );
            for j in 0..2 {
                let e2 = SVector::<f64, 2>::from_fn(|k, _| if k == j { h } else { 0.0 });
                let fxx = (f(x + e + e2, u) - f(x + e - e2, u) - f(x - e + e2, u)
                    + f(x - e - e2, u))
                    / (4.0 * h * h);
                assert!((fxx - d.hxx[(i, j)]).abs() < 1e-5, "hxx[{i},{j}]");
            }
        }
        let fd = (f(x, u + vector![h]) - f(x, u - vector![h])) / (2.0 * h);
        assert!((fd - d.gu[0]).abs() < 1e-8);
        let fd = (f(x, u + vector![h]) - 2.0 * f(x, u) + f(x, u - vector![h])) / (h * h);
        assert!((fd - d.huu[(0, 0)]).abs() < 1e-4);
    }

    /// AD derivatives of parametric costs against central finite differences, at two
    /// parameter values (the derivatives must follow the parameter).
    #[test]
    fn derivatives_match_finite_differences() {
        let (x, u) = (vector![0.7, -0.3], vector![0.4]);
        let (r, ff) = (vector![0.2, 0.1], vector![-0.3]);
        for theta in [0.0, 1.7] {
            let params = [theta];
            let stage = Stage {
                index: 1,
                terminal: false,
                reference: &r,
                reference_input: &ff,
                parameters: &params,
            };
            check_against_finite_differences(&Mixed, x, u, &stage);
            let economic = EconomicCost::<2, 1> {
                input_energy: 0.5,
                state_weights: vector![2.0, 3.0],
                input_weights: vector![0.7],
                terminal_weights: vector![1.0, 1.0],
                price_input: vector![-1.5],
                price_state: vector![0.0, 2.5],
                price_constant: 4.0,
            };
            check_against_finite_differences(&economic, x, u, &stage);
            // The closed form against the generic automatic derivatives.
            let d = economic.derivatives(&x, &u, &stage);
            let (v, gx, hxx) = hessian(
                |xd: SVector<Dual2SVec64<2>, 2>| {
                    economic.eval(&xd, &u.map(Dual2SVec64::<2>::from_re), &stage)
                },
                &x,
            );
            let (_, gu, huu) = hessian(
                |ud: SVector<Dual2SVec64<1>, 1>| {
                    economic.eval(&x.map(Dual2SVec64::<1>::from_re), &ud, &stage)
                },
                &u,
            );
            assert!((d.value - v).abs() < 1e-12);
            assert!((d.gx - gx).norm() < 1e-12 && (d.hxx - hxx).norm() < 1e-12);
            assert!((d.gu - gu).norm() < 1e-12 && (d.huu - huu).norm() < 1e-12);
            let (tv, tg, th) = economic.terminal_derivatives(&x, &stage);
            let (av, ag, ah) = hessian(
                |xd: SVector<Dual2SVec64<2>, 2>| economic.terminal(&xd, &stage),
                &x,
            );
            assert!(
                (tv - av).abs() < 1e-12 && (tg - ag).norm() < 1e-12 && (th - ah).norm() < 1e-12
            );
            // The price term is the parameter times the priced amount, exactly.
            let plain = EconomicCost {
                price_input: vector![0.0],
                price_state: vector![0.0, 0.0],
                price_constant: 0.0,
                ..economic
            };
            let amount = economic.priced_amount(&x, &u);
            assert!(
                (economic.eval(&x, &u, &stage) - plain.eval(&x, &u, &stage) - theta * amount).abs()
                    < 1e-12
            );
        }
        // The generic AD path and the hand-written one agree for InputEnergy, and
        // EconomicCost's default is InputEnergy.
        let stage = Stage {
            index: 0,
            terminal: false,
            reference: &x,
            reference_input: &u,
            parameters: &[],
        };
        let a = <InputEnergy as StageCost<2, 1>>::derivatives(&InputEnergy, &x, &u, &stage);
        let b = EconomicCost::<2, 1>::default().derivatives(&x, &u, &stage);
        assert_eq!(a, b);
        assert_eq!(
            <EconomicCost<2, 1> as StageCost<2, 1>>::parameters(&EconomicCost::default()),
            0
        );
    }
}
