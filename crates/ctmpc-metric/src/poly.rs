//! Polynomial matrix functions `W(x) = sum_j W_j phi_j(x)` and `L(x) = sum_j L_j psi_j(x)`.

use ctmpc_model::Real;
use nalgebra::{SMatrix, SVector};
use serde::{Deserialize, Serialize};

use crate::{MetricError, Monomials};

/// A polynomial `R x C` matrix function `P(x) = sum_j P_j phi_j(x)` over a [`Monomials`]
/// basis. Evaluation of the value and of first and second partial derivatives does not
/// allocate.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct PolyMatrix<const R: usize, const C: usize> {
    basis: Monomials,
    coeffs: Vec<SMatrix<f64, R, C>>,
}

impl<const N: usize> PolyMatrix<N, N> {
    /// Whether every coefficient matrix is exactly symmetric (then `P(x)` is symmetric for
    /// every `x`, whichever triangle a caller reads).
    pub fn is_symmetric(&self) -> bool {
        self.coeffs
            .iter()
            .all(|c| (0..N).all(|i| (0..i).all(|j| c[(i, j)] == c[(j, i)])))
    }
}

impl<const R: usize, const C: usize> PolyMatrix<R, C> {
    /// A polynomial matrix from its basis and one coefficient matrix per basis function.
    ///
    /// # Errors
    /// [`MetricError::DimensionMismatch`] when the counts differ,
    /// [`MetricError::InvalidSettings`] for non-finite coefficients.
    pub fn new(basis: Monomials, coeffs: Vec<SMatrix<f64, R, C>>) -> Result<Self, MetricError> {
        if coeffs.len() != basis.len() {
            return Err(MetricError::DimensionMismatch {
                what: "polynomial matrix coefficients",
                expected: basis.len(),
                got: coeffs.len(),
            });
        }
        if coeffs.iter().any(|c| c.iter().any(|v| !v.is_finite())) {
            return Err(MetricError::InvalidSettings(
                "polynomial matrix coefficients must be finite".into(),
            ));
        }
        Ok(Self { basis, coeffs })
    }

    /// The constant function `P(x) = value`.
    ///
    /// # Errors
    /// As [`PolyMatrix::new`].
    pub fn constant(n_states: usize, value: SMatrix<f64, R, C>) -> Result<Self, MetricError> {
        Self::new(Monomials::new(n_states, &[], 0)?, vec![value])
    }

    /// The basis.
    pub fn basis(&self) -> &Monomials {
        &self.basis
    }

    /// The coefficient matrices, one per basis function.
    pub fn coeffs(&self) -> &[SMatrix<f64, R, C>] {
        &self.coeffs
    }

    /// `P(x)`; `x` has the basis' `n_states` entries.
    pub fn eval(&self, x: &[f64]) -> SMatrix<f64, R, C> {
        let mut out = SMatrix::zeros();
        for (j, c) in self.coeffs.iter().enumerate() {
            out += c * self.basis.value(j, x);
        }
        out
    }

    /// `P(x)` over any scalar of the plant layer (interval and dual numbers, for the proof
    /// of [`crate::prove`]); `x` has the basis' `n_states` entries.
    pub fn eval_generic<T: Real>(&self, x: &[T]) -> SMatrix<T, R, C> {
        let mut out = SMatrix::<T, R, C>::from_element(T::from(0.0));
        for (j, c) in self.coeffs.iter().enumerate() {
            let phi = self.basis.value_generic(j, x);
            for r in 0..R {
                for k in 0..C {
                    let coef = c[(r, k)];
                    if coef != 0.0 {
                        out[(r, k)] += phi * coef;
                    }
                }
            }
        }
        out
    }

    /// `d P / d x_i` at `x`.
    pub fn partial(&self, i: usize, x: &[f64]) -> SMatrix<f64, R, C> {
        let mut out = SMatrix::zeros();
        if !self.basis.depends_on(i) {
            return out;
        }
        for (j, c) in self.coeffs.iter().enumerate() {
            let d = self.basis.partial(j, i, x);
            if d != 0.0 {
                out += c * d;
            }
        }
        out
    }

    /// `d^2 P / (d x_i d x_l)` at `x`.
    pub fn second_partial(&self, i: usize, l: usize, x: &[f64]) -> SMatrix<f64, R, C> {
        let mut out = SMatrix::zeros();
        if !(self.basis.depends_on(i) && self.basis.depends_on(l)) {
            return out;
        }
        for (j, c) in self.coeffs.iter().enumerate() {
            let d = self.basis.second_partial(j, i, l, x);
            if d != 0.0 {
                out += c * d;
            }
        }
        out
    }

    /// `out[i] = (d P / d x_i)(x) y` for every state `i < out.len()`, in one pass over the
    /// basis (each coefficient is applied to `y` once). Entries for states the basis does
    /// not contain are zero.
    pub fn partials_apply(&self, x: &[f64], y: &SVector<f64, C>, out: &mut [SVector<f64, R>]) {
        for o in out.iter_mut() {
            *o = SVector::zeros();
        }
        for (j, c) in self.coeffs.iter().enumerate() {
            let mut cy: Option<SVector<f64, R>> = None;
            self.basis.for_each_partial(j, x, |i, d| {
                if let Some(o) = out.get_mut(i) {
                    let v = *cy.get_or_insert_with(|| c * y);
                    *o += v * d;
                }
            });
        }
    }

    /// The bilinear forms `out[i + n l] = z^T (d^2 P / (d x_i d x_l))(x) y` for all states
    /// `i, l < n` (`out.len() >= n * n`; symmetric in `(i, l)`), in one pass over the
    /// basis. With `n = R` the layout is that of a column-major `R x R` matrix.
    pub fn second_partials_form(
        &self,
        x: &[f64],
        z: &SVector<f64, R>,
        y: &SVector<f64, C>,
        n: usize,
        out: &mut [f64],
    ) {
        for o in out.iter_mut() {
            *o = 0.0;
        }
        for (j, c) in self.coeffs.iter().enumerate() {
            let mut zcy: Option<f64> = None;
            self.basis.for_each_second_partial(j, x, |i, l, d| {
                if i < n && l < n {
                    let v = *zcy.get_or_insert_with(|| z.dot(&(c * y)));
                    if let Some(o) = out.get_mut(i + n * l) {
                        *o += v * d;
                    }
                    if i != l {
                        if let Some(o) = out.get_mut(l + n * i) {
                            *o += v * d;
                        }
                    }
                }
            });
        }
    }
}
