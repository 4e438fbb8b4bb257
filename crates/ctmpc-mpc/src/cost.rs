//! The economic stage cost `l(x, u)` of eq. EMPCini, with derivatives by automatic
//! differentiation.

use ctmpc_model::Real;
use nalgebra::{SMatrix, SVector};
use num_dual::{hessian, partial_hessian, Dual2SVec64, HyperDualSVec64};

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

/// An economic stage cost `l(x, u)` (eq. EMPCini: the horizon cost is
/// `sum_{i=0}^{N-1} l(x_i, u_i) + l_N(x_N)`, the paper's `sum_{i=0}^{N} l(x_i, u_i)` with
/// the undefined `u_N` dropped: [`StageCost::terminal`] defaults to `l(x_N, 0)`).
///
/// Write [`StageCost::eval`] once, generic over the scalar [`Real`]; first and second
/// derivatives then come from forward-mode automatic differentiation
/// ([`StageCost::derivatives`], which an implementation may override by hand).
///
/// # Example
/// ```
/// use ctmpc_model::Real;
/// use ctmpc_mpc::StageCost;
/// use nalgebra::{vector, SVector};
/// /// A production target: reward predator (x1) and penalise input.
/// struct Harvest;
/// impl StageCost<2, 1> for Harvest {
///     fn eval<T: Real>(&self, x: &SVector<T, 2>, u: &SVector<T, 1>) -> T {
///         u[0] * u[0] - x[0] * 0.1
///     }
/// }
/// let d = Harvest.derivatives(&vector![1.0, 1.0], &vector![0.5]);
/// assert!((d.gu[0] - 1.0).abs() < 1e-12 && (d.gx[0] + 0.1).abs() < 1e-12);
/// ```
pub trait StageCost<const N: usize, const M: usize>: Send + Sync {
    /// The stage cost `l(x, u)`.
    fn eval<T: Real>(&self, x: &SVector<T, N>, u: &SVector<T, M>) -> T;

    /// The terminal cost `l_N(x)`; defaults to `l(x, 0)`.
    fn terminal<T: Real>(&self, x: &SVector<T, N>) -> T {
        self.eval(x, &SVector::from_element(T::from(0.0)))
    }

    /// Value, gradient and Hessian of `l` at `(x, u)` by automatic differentiation
    /// (second-order dual numbers in `x` and in `u`, hyper-dual numbers for the cross
    /// term). No allocation.
    fn derivatives(&self, x: &SVector<f64, N>, u: &SVector<f64, M>) -> StageDerivatives<N, M> {
        let (value, gx, hxx) = hessian(
            |xd: SVector<Dual2SVec64<N>, N>| {
                let ud = u.map(Dual2SVec64::<N>::from_re);
                self.eval(&xd, &ud)
            },
            x,
        );
        let (_, gu, huu) = hessian(
            |ud: SVector<Dual2SVec64<M>, M>| {
                let xd = x.map(Dual2SVec64::<M>::from_re);
                self.eval(&xd, &ud)
            },
            u,
        );
        let (_, _, _, hxu) = partial_hessian(
            |(xd, ud): (
                SVector<HyperDualSVec64<N, M>, N>,
                SVector<HyperDualSVec64<N, M>, M>,
            )| { self.eval(&xd, &ud) },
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
    ) -> (f64, SVector<f64, N>, SMatrix<f64, N, N>) {
        hessian(|xd: SVector<Dual2SVec64<N>, N>| self.terminal(&xd), x)
    }
}

/// The paper's stage cost `l(x, u) = ||u||^2` (Section V: minimal human interaction).
/// Its terminal cost is zero.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct InputEnergy;

impl<const N: usize, const M: usize> StageCost<N, M> for InputEnergy {
    fn eval<T: Real>(&self, _x: &SVector<T, N>, u: &SVector<T, M>) -> T {
        let mut s = T::from(0.0);
        for j in 0..M {
            s += u[j] * u[j];
        }
        s
    }

    fn derivatives(&self, _x: &SVector<f64, N>, u: &SVector<f64, M>) -> StageDerivatives<N, M> {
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

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::vector;

    struct Mixed;
    impl StageCost<2, 1> for Mixed {
        fn eval<T: Real>(&self, x: &SVector<T, 2>, u: &SVector<T, 1>) -> T {
            x[0] * x[1] * u[0] + (x[0] * 0.5).sin() + u[0].powi(3)
        }
    }

    /// AD derivatives against central finite differences.
    #[test]
    fn derivatives_match_finite_differences() {
        let x = vector![0.7, -0.3];
        let u = vector![0.4];
        let d = Mixed.derivatives(&x, &u);
        let f = |x: SVector<f64, 2>, u: SVector<f64, 1>| Mixed.eval(&x, &u);
        let h = 1e-5;
        for i in 0..2 {
            let e = SVector::<f64, 2>::from_fn(|k, _| if k == i { h } else { 0.0 });
            let fd = (f(x + e, u) - f(x - e, u)) / (2.0 * h);
            assert!((fd - d.gx[i]).abs() < 1e-8);
            let fdu =
                (f(x + e, u + vector![h]) - f(x + e, u - vector![h]) - f(x - e, u + vector![h])
                    + f(x - e, u - vector![h]))
                    / (4.0 * h * h);
            assert!(
                (fdu - d.hxu[(i, 0)]).abs() < 1e-5,
                "{fdu} {}",
                d.hxu[(i, 0)]
            );
        }
        let fd = (f(x, u + vector![h]) - 2.0 * f(x, u) + f(x, u - vector![h])) / (h * h);
        assert!((fd - d.huu[(0, 0)]).abs() < 1e-4);
        // The generic AD path and the hand-written one agree for InputEnergy.
        let a = <InputEnergy as StageCost<2, 1>>::derivatives(&InputEnergy, &x, &u);
        let (v, gx, hxx) = hessian(
            |xd: SVector<Dual2SVec64<2>, 2>| {
                InputEnergy.eval(&xd, &u.map(Dual2SVec64::<2>::from_re))
            },
            &x,
        );
        assert_eq!(a.value, v);
        assert_eq!(a.gx, gx);
        assert_eq!(a.hxx, hxx);
    }
}
