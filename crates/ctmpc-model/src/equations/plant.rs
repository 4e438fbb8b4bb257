//! [`EquationPlant<N, M, P>`]: an [`EquationModel`] as a [`Plant`] of fixed shape.

use std::sync::Arc;

use nalgebra::{SMatrix, SVector};
use num_dual::DualSVec64;

use super::{EquationError, EquationModel};
use crate::plant::affine_step;
use crate::{BoxSet, Jacobians, Plant, Real};

/// A plant written as equations, with the shape `(N, M, P)` checked against the file
/// (paper eq. sys_dist_nom with `f`, `B_u`, `B_nu` from the tapes of an
/// [`EquationModel`]). Cheap to clone (the model is shared).
///
/// The trait's methods run the tapes: [`Plant::drift`], [`Plant::input_matrix`] and
/// [`Plant::exogenous_matrix`] each run the tape of their part; [`Plant::step_over`] and
/// [`Plant::jacobians`] run the tape of `(f, B_u, B_nu)` once (over dual numbers in `x`
/// for the Jacobians) and combine as the trait's default does. Nothing allocates.
#[derive(Debug, Clone, PartialEq)]
pub struct EquationPlant<const N: usize, const M: usize, const P: usize> {
    model: Arc<EquationModel>,
    state_box: BoxSet<N>,
    input_box: BoxSet<M>,
    exogenous_box: BoxSet<P>,
}

fn boxset<const D: usize>(what: &'static str, b: &[[f64; 2]]) -> BoxSet<D> {
    let lo = SVector::<f64, D>::from_fn(|i, _| b[i][0]);
    let hi = SVector::<f64, D>::from_fn(|i, _| b[i][1]);
    // The model checked every box (finite, lo <= hi).
    BoxSet::new_or_empty(what, lo, hi)
}

impl<const N: usize, const M: usize, const P: usize> EquationPlant<N, M, P> {
    /// The plant of a model of shape `(N, M, P)`.
    ///
    /// # Errors
    /// [`EquationError::Shape`] when the model has another shape.
    pub fn new(model: impl Into<Arc<EquationModel>>) -> Result<Self, EquationError> {
        let model = model.into();
        if model.shape() != (N, M, P) {
            return Err(EquationError::Shape {
                expected: (N, M, P),
                got: model.shape(),
            });
        }
        let b = model.bounds();
        Ok(Self {
            state_box: boxset("state box", &b[..N]),
            input_box: boxset("input box", &b[N..N + M]),
            exogenous_box: boxset("exogenous range", &b[N + M..]),
            model,
        })
    }

    /// Read the equations table from TOML text, check and build the plant.
    ///
    /// # Errors
    /// As [`EquationModel::from_toml`], plus [`EquationError::Shape`].
    pub fn from_toml(text: &str) -> Result<Self, EquationError> {
        Self::new(EquationModel::from_toml(text)?)
    }

    /// The model behind the plant.
    pub fn model(&self) -> &Arc<EquationModel> {
        &self.model
    }

    /// `f`, `B_u`, `B_nu` at `x` in one run of the tape.
    fn parts<T: Real>(
        &self,
        x: &SVector<T, N>,
    ) -> (SVector<T, N>, SMatrix<T, N, M>, SMatrix<T, N, P>) {
        let zero = T::from(0.0);
        let mut f = SVector::<T, N>::from_element(zero);
        let mut bu = SMatrix::<T, N, M>::from_element(zero);
        let mut bnu = SMatrix::<T, N, P>::from_element(zero);
        self.model.full.run(x.as_slice(), |k, v| {
            if k < N {
                f[k] = v;
            } else if k < N + N * M {
                let k = k - N;
                bu[(k / M, k % M)] = v;
            } else {
                let k = k - N - N * M;
                bnu[(k / P, k % P)] = v;
            }
        });
        (f, bu, bnu)
    }
}

impl<const N: usize, const M: usize, const P: usize> Plant<N, M, P> for EquationPlant<N, M, P> {
    fn name(&self) -> &str {
        self.model.name()
    }

    fn drift<T: Real>(&self, x: &SVector<T, N>) -> SVector<T, N> {
        let mut f = SVector::<T, N>::from_element(T::from(0.0));
        self.model.drift.run(x.as_slice(), |k, v| f[k] = v);
        f
    }

    fn input_matrix<T: Real>(&self, x: &SVector<T, N>) -> SMatrix<T, N, M> {
        let mut b = SMatrix::<T, N, M>::from_element(T::from(0.0));
        self.model
            .input
            .run(x.as_slice(), |k, v| b[(k / M, k % M)] = v);
        b
    }

    fn exogenous_matrix<T: Real>(&self, x: &SVector<T, N>) -> SMatrix<T, N, P> {
        let mut b = SMatrix::<T, N, P>::from_element(T::from(0.0));
        self.model
            .exogenous
            .run(x.as_slice(), |k, v| b[(k / P, k % P)] = v);
        b
    }

    fn state_box(&self) -> BoxSet<N> {
        self.state_box
    }

    fn input_box(&self) -> BoxSet<M> {
        self.input_box
    }

    fn exogenous_box(&self) -> BoxSet<P> {
        self.exogenous_box
    }

    fn state_labels(&self) -> Vec<String> {
        self.model.spec.states.clone()
    }

    fn identity(&self) -> Option<&str> {
        Some(self.model.identity())
    }

    fn step_over<T: Real>(
        &self,
        x: &SVector<T, N>,
        u: &SVector<T, M>,
        nu: &SVector<T, P>,
    ) -> SVector<T, N> {
        let (f, bu, bnu) = self.parts(x);
        affine_step(f, &bu, &bnu, u, nu)
    }

    fn jacobians(
        &self,
        x: &SVector<f64, N>,
        u: &SVector<f64, M>,
        nu: &SVector<f64, P>,
    ) -> Jacobians<N, M, P> {
        let xd: SVector<DualSVec64<N>, N> =
            SVector::from_fn(|i, _| DualSVec64::<N>::from_re(x[i]).derivative(i));
        let (f, bu, bnu) = self.parts(&xd);
        // d/dx of f + B_u u + B_nu nu with u and nu held as plain numbers.
        let next = affine_step(f, &bu, &bnu, u, nu);
        let mut a = SMatrix::<f64, N, N>::zeros();
        for i in 0..N {
            let row = next[i]
                .eps
                .unwrap_generic(nalgebra::Const::<N>, nalgebra::U1);
            for c in 0..N {
                a[(i, c)] = row[c];
            }
        }
        Jacobians {
            a,
            b_u: bu.map(|v| v.re),
            b_nu: bnu.map(|v| v.re),
        }
    }
}
