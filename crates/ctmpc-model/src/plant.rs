//! The plant trait: `x_{k+1} = f(x_k) + B_u(x_k) u_k + B_nu(x_k) nu_k` (eq. sys_dist_nom)
//! and its Jacobians (eq. dsys_dist_nom) by forward-mode automatic differentiation.

use nalgebra::{SMatrix, SVector};
use num_dual::{DualNum, DualSVec64};

use crate::{check_finite, BoxSet, ModelError};

/// The scalars a plant's dynamics are written over: `f64` for evaluation, dual numbers
/// (`num_dual::DualSVec64<N>` and friends) for automatic differentiation.
///
/// Write constants as `T::from(c)` and use the methods of [`num_dual::DualNum`]
/// (`exp`, `powi`, `sqrt`, ...), so one body of code serves both.
pub trait Real: DualNum<Primitive = f64> + Copy {}
impl<T: DualNum<Primitive = f64> + Copy> Real for T {}

/// The Jacobians of one step of a plant at `(x, u, nu)` (eq. dsys_dist_nom):
/// `delta x_{k+1} = A delta x_k + B_u delta u_k + B_nu delta nu_k`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Jacobians<const N: usize, const M: usize, const P: usize> {
    /// `A = d/dx [f(x) + B_u(x) u + B_nu(x) nu]`, `N x N`.
    pub a: SMatrix<f64, N, N>,
    /// `B_u = d x_{k+1} / d u = B_u(x)`, `N x M`.
    pub b_u: SMatrix<f64, N, M>,
    /// `B_nu = d x_{k+1} / d nu = B_nu(x)`, `N x P`.
    pub b_nu: SMatrix<f64, N, P>,
}

/// A discrete-time control-affine plant with an exogenous input (paper eq. sys_dist_nom)
///
/// ```text
/// x_{k+1} = f(x_k) + B_u(x_k) u_k + B_nu(x_k) nu_k,
/// x in X (state box), u in U (input box), nu in V (exogenous range),
/// ```
///
/// with `N` states, `M` inputs and `P` exogenous inputs (disturbances). Implement
/// [`Plant::drift`], [`Plant::input_matrix`] and [`Plant::exogenous_matrix`] once, generic
/// over the scalar [`Real`]; the Jacobians of eq. dsys_dist_nom then come from forward-mode
/// automatic differentiation in [`Plant::jacobians`], which a plant may override with
/// hand-written derivatives. Everything is fixed-size: nothing here allocates.
///
/// # Example
/// ```
/// use ctmpc_model::{LotkaVolterra, Plant};
/// use nalgebra::{vector, SVector};
/// let plant = LotkaVolterra::default();
/// let x = vector![1.2, 0.8];
/// let next = plant.step(&x, &SVector::zeros(), &SVector::zeros()).unwrap();
/// let jac = plant.jacobians(&x, &SVector::zeros(), &SVector::zeros());
/// assert!((next - x).norm() < 0.1);
/// assert_eq!(jac.b_u[(0, 0)], 1.0);
/// ```
pub trait Plant<const N: usize, const M: usize, const P: usize>: Send + Sync {
    /// A short name for reports and files.
    fn name(&self) -> &str;

    /// The drift `f(x)`.
    fn drift<T: Real>(&self, x: &SVector<T, N>) -> SVector<T, N>;

    /// The input matrix `B_u(x)`.
    fn input_matrix<T: Real>(&self, x: &SVector<T, N>) -> SMatrix<T, N, M>;

    /// The exogenous-input matrix `B_nu(x)`.
    fn exogenous_matrix<T: Real>(&self, x: &SVector<T, N>) -> SMatrix<T, N, P>;

    /// The state box `X`.
    fn state_box(&self) -> BoxSet<N>;

    /// The input box `U`.
    fn input_box(&self) -> BoxSet<M>;

    /// The range `V` of the exogenous input.
    fn exogenous_box(&self) -> BoxSet<P>;

    /// The nominal exogenous input (used where a single value is needed, e.g. in metric
    /// synthesis). Defaults to zero.
    fn nominal_exogenous(&self) -> SVector<f64, P> {
        SVector::zeros()
    }

    /// A canonical description of everything that defines the plant, when its name,
    /// boxes and sampled steps may not tell two plants apart (a plant written as
    /// equations: [`EquationModel::identity`](crate::EquationModel::identity)). The metric
    /// proof's plant fingerprint includes it when present. Defaults to `None`.
    fn identity(&self) -> Option<&str> {
        None
    }

    /// Labels of the states for reports and plots. Defaults to `x1, x2, ...`.
    fn state_labels(&self) -> Vec<String> {
        (1..=N).map(|i| format!("x{i}")).collect()
    }

    /// One step `f(x) + B_u(x) u + B_nu(x) nu` over any scalar, with `u` and `nu` held as
    /// plain numbers. Used by [`Plant::step`] and by automatic differentiation in `x`.
    fn step_generic<T: Real>(
        &self,
        x: &SVector<T, N>,
        u: &SVector<f64, M>,
        nu: &SVector<f64, P>,
    ) -> SVector<T, N> {
        self.step_over(x, &u.map(T::from), &nu.map(T::from))
    }

    /// One step `f(x) + B_u(x) u + B_nu(x) nu` with every argument over the same scalar
    /// (intervals and dual numbers in `u` and `nu` as well: the metric proof's enclosures).
    fn step_over<T: Real>(
        &self,
        x: &SVector<T, N>,
        u: &SVector<T, M>,
        nu: &SVector<T, P>,
    ) -> SVector<T, N> {
        affine_step(
            self.drift(x),
            &self.input_matrix(x),
            &self.exogenous_matrix(x),
            u,
            nu,
        )
    }

    /// One step of eq. sys_dist_nom without any check (hot loops, after the caller has
    /// validated its data).
    fn step_unchecked(
        &self,
        x: &SVector<f64, N>,
        u: &SVector<f64, M>,
        nu: &SVector<f64, P>,
    ) -> SVector<f64, N> {
        self.step_generic(x, u, nu)
    }

    /// One step of eq. sys_dist_nom, checking that the inputs and the result are finite.
    /// The state is *not* required to be in the box (use [`Plant::step_in_box`] for that).
    ///
    /// # Errors
    /// [`ModelError::NonFinite`] naming `state`, `input`, `exogenous input` or `next state`.
    fn step(
        &self,
        x: &SVector<f64, N>,
        u: &SVector<f64, M>,
        nu: &SVector<f64, P>,
    ) -> Result<SVector<f64, N>, ModelError> {
        check_finite("state", x)?;
        check_finite("input", u)?;
        check_finite("exogenous input", nu)?;
        let next = self.step_unchecked(x, u, nu);
        check_finite("next state", &next)?;
        Ok(next)
    }

    /// As [`Plant::step`], and also requires `x` in `X`, `u` in `U` and `nu` in `V`.
    ///
    /// # Errors
    /// As [`Plant::step`], plus [`ModelError::OutOfBox`].
    fn step_in_box(
        &self,
        x: &SVector<f64, N>,
        u: &SVector<f64, M>,
        nu: &SVector<f64, P>,
    ) -> Result<SVector<f64, N>, ModelError> {
        self.state_box().check("state", x)?;
        self.input_box().check("input", u)?;
        self.exogenous_box().check("exogenous input", nu)?;
        self.step(x, u, nu)
    }

    /// The Jacobians `A, B_u, B_nu` at `(x, u, nu)` (eq. dsys_dist_nom): `A` by
    /// forward-mode automatic differentiation of [`Plant::step_generic`] in `x`, `B_u` and
    /// `B_nu` by evaluating the input matrices (the step is affine in `u` and `nu`).
    fn jacobians(
        &self,
        x: &SVector<f64, N>,
        u: &SVector<f64, M>,
        nu: &SVector<f64, P>,
    ) -> Jacobians<N, M, P> {
        Jacobians {
            a: state_jacobian(|xd| self.step_generic(xd, u, nu), x),
            b_u: self.input_matrix(x),
            b_nu: self.exogenous_matrix(x),
        }
    }
}

/// `f + B_u u + B_nu nu` (eq. sys_dist_nom) from the parts, in the one order of
/// operations every plant uses (row by row: `f_i`, then the inputs, then the exogenous
/// inputs), over any scalars that multiply.
pub(crate) fn affine_step<T, U, const N: usize, const M: usize, const P: usize>(
    mut next: SVector<T, N>,
    bu: &SMatrix<T, N, M>,
    bnu: &SMatrix<T, N, P>,
    u: &SVector<U, M>,
    nu: &SVector<U, P>,
) -> SVector<T, N>
where
    T: Real + std::ops::Mul<U, Output = T>,
    U: Copy,
{
    for i in 0..N {
        for j in 0..M {
            next[i] += bu[(i, j)] * u[j];
        }
        for j in 0..P {
            next[i] += bnu[(i, j)] * nu[j];
        }
    }
    next
}

/// The Jacobian `d g / d x` of a map `g: R^N -> R^K` at `x` by forward-mode automatic
/// differentiation with `N`-vector dual numbers (no allocation).
pub fn state_jacobian<const N: usize, const K: usize>(
    g: impl Fn(&SVector<DualSVec64<N>, N>) -> SVector<DualSVec64<N>, K>,
    x: &SVector<f64, N>,
) -> SMatrix<f64, K, N> {
    let xd: SVector<DualSVec64<N>, N> =
        SVector::from_fn(|i, _| DualSVec64::<N>::from_re(x[i]).derivative(i));
    let out = g(&xd);
    let mut jac = SMatrix::<f64, K, N>::zeros();
    for r in 0..K {
        let row = out[r]
            .eps
            .unwrap_generic(nalgebra::Const::<N>, nalgebra::U1);
        for c in 0..N {
            jac[(r, c)] = row[c];
        }
    }
    jac
}
