//! The traits the online layers use: a Riemannian metric given by its dual `W(x) = M(x)^-1`,
//! and a control contraction metric that also has a differential gain `K(x)`.

use ctmpc_model::BoxSet;
use nalgebra::{SMatrix, SVector};
use serde::{Deserialize, Serialize};

use crate::MetricError;

/// Uniform bounds `m_lo I <= M(x) <= m_hi I` of a metric on its domain (Theorem
/// pre ctr con); equivalently `1/m_hi I <= W(x) <= 1/m_lo I`.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct MetricBounds {
    /// Lower bound `m_lo` of the metric `M`.
    pub m_lo: f64,
    /// Upper bound `m_hi` of the metric `M`.
    pub m_hi: f64,
}

/// A Riemannian metric on a box, given by its *dual* `W(x) = M(x)^{-1}` (the quantity the
/// synthesis LMI is linear in) and the derivatives of `W`. Used by the geodesic layer
/// (eqs. Riemannian distance, geodesic).
///
/// Implementations must not allocate in these methods: they run in the innermost loop of
/// every geodesic solve.
pub trait RiemannianMetric<const N: usize>: Send + Sync {
    /// The dual metric `W(x)`, symmetric.
    fn w(&self, x: &SVector<f64, N>) -> SMatrix<f64, N, N>;

    /// The partial derivative `d W / d x_i` at `x`.
    fn dw(&self, x: &SVector<f64, N>, i: usize) -> SMatrix<f64, N, N>;

    /// The second partial derivative `d^2 W / (d x_i d x_l)` at `x`.
    fn d2w(&self, x: &SVector<f64, N>, i: usize, l: usize) -> SMatrix<f64, N, N>;

    /// The matrix whose column `i` is `(d W / d x_i)(x) y`: the first partials applied to
    /// one vector, as the geodesic gradient uses them. The default makes `N` calls of
    /// [`RiemannianMetric::dw`]; polynomial metrics override it with one pass over their
    /// basis.
    fn dw_apply(&self, x: &SVector<f64, N>, y: &SVector<f64, N>) -> SMatrix<f64, N, N> {
        let mut q = SMatrix::<f64, N, N>::zeros();
        for i in 0..N {
            q.set_column(i, &(self.dw(x, i) * y));
        }
        q
    }

    /// The symmetric matrix `[y^T (d^2 W / (d x_i d x_l))(x) y]_{il}`, as the geodesic
    /// Hessian uses it. The default makes `N (N + 1) / 2` calls of
    /// [`RiemannianMetric::d2w`]; polynomial metrics override it.
    fn d2w_quadratic(&self, x: &SVector<f64, N>, y: &SVector<f64, N>) -> SMatrix<f64, N, N> {
        let mut h = SMatrix::<f64, N, N>::zeros();
        for i in 0..N {
            for l in i..N {
                let v = y.dot(&(self.d2w(x, i, l) * y));
                h[(i, l)] = v;
                h[(l, i)] = v;
            }
        }
        h
    }

    /// The box on which the metric is certified (positive definite with
    /// [`RiemannianMetric::bounds`]). Outside it, `W` may be indefinite.
    fn domain(&self) -> BoxSet<N>;

    /// Uniform bounds of `M` on [`RiemannianMetric::domain`].
    fn bounds(&self) -> MetricBounds;

    /// The metric `M(x) = W(x)^{-1}`.
    ///
    /// # Errors
    /// [`MetricError::NotPositiveDefinite`] when `W(x)` has no Cholesky factor.
    fn m(&self, x: &SVector<f64, N>) -> Result<SMatrix<f64, N, N>, MetricError> {
        let w = self.w(x);
        match w.cholesky() {
            Some(ch) => Ok(ch.inverse()),
            None => Err(MetricError::NotPositiveDefinite {
                point: x.iter().copied().collect(),
                domain: format!("{:?}", self.domain()),
            }),
        }
    }
}

/// A discrete-time control contraction metric (Corollary cccontroller): a metric with a
/// contraction rate `beta` and a differential feedback gain `K(x) = L(x) W(x)^{-1}` such
/// that `(A + B_u K)^T M(x_+) (A + B_u K) <= (1 - beta) M(x)` (eq. pre ctr con).
pub trait ContractionMetric<const N: usize, const M: usize>: RiemannianMetric<N> {
    /// The contraction rate `beta` in `(0, 1]`.
    fn beta(&self) -> f64;

    /// The differential feedback gain `K(x) = L(x) W(x)^{-1}` (eq. pre dif fed).
    ///
    /// # Errors
    /// [`MetricError::NotPositiveDefinite`] when `W(x)` is not positive definite.
    fn gain(&self, x: &SVector<f64, N>) -> Result<SMatrix<f64, M, N>, MetricError>;
}

/// A constant metric `W(x) = W` with a constant gain `K`: the metric of a linear
/// (Lyapunov) design, and the case where geodesics are straight lines.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ConstantMetric<const N: usize, const M: usize> {
    w: SMatrix<f64, N, N>,
    k: SMatrix<f64, M, N>,
    beta: f64,
    domain: BoxSet<N>,
    bounds: MetricBounds,
}

impl<const N: usize, const M: usize> ConstantMetric<N, M> {
    /// A constant metric from its dual `W` (symmetrised), gain `K`, rate `beta`, domain.
    ///
    /// # Errors
    /// [`MetricError::NotPositiveDefinite`] when `W` is not positive definite;
    /// [`MetricError::InvalidSettings`] for `beta` outside `(0, 1]` or non-finite data.
    pub fn new(
        w: SMatrix<f64, N, N>,
        k: SMatrix<f64, M, N>,
        beta: f64,
        domain: BoxSet<N>,
    ) -> Result<Self, MetricError> {
        if !(beta > 0.0 && beta <= 1.0) {
            return Err(MetricError::InvalidSettings(format!(
                "beta = {beta} must lie in (0, 1]"
            )));
        }
        if w.iter().chain(k.iter()).any(|v| !v.is_finite()) {
            return Err(MetricError::InvalidSettings(
                "constant metric data must be finite".into(),
            ));
        }
        let w = (w + w.transpose()) * 0.5;
        let eig = nalgebra::DMatrix::from_column_slice(N, N, w.as_slice()).symmetric_eigenvalues();
        let (w_lo, w_hi) = (eig.min(), eig.max());
        if w_lo <= 0.0 {
            return Err(MetricError::NotPositiveDefinite {
                point: Vec::new(),
                domain: format!("{domain:?}"),
            });
        }
        Ok(Self {
            w,
            k,
            beta,
            domain,
            bounds: MetricBounds {
                m_lo: 1.0 / w_hi,
                m_hi: 1.0 / w_lo,
            },
        })
    }
}

impl<const N: usize, const M: usize> RiemannianMetric<N> for ConstantMetric<N, M> {
    fn w(&self, _x: &SVector<f64, N>) -> SMatrix<f64, N, N> {
        self.w
    }
    fn dw(&self, _x: &SVector<f64, N>, _i: usize) -> SMatrix<f64, N, N> {
        SMatrix::zeros()
    }
    fn d2w(&self, _x: &SVector<f64, N>, _i: usize, _l: usize) -> SMatrix<f64, N, N> {
        SMatrix::zeros()
    }
    fn domain(&self) -> BoxSet<N> {
        self.domain
    }
    fn bounds(&self) -> MetricBounds {
        self.bounds
    }
}

impl<const N: usize, const M: usize> ContractionMetric<N, M> for ConstantMetric<N, M> {
    fn beta(&self) -> f64 {
        self.beta
    }
    fn gain(&self, _x: &SVector<f64, N>) -> Result<SMatrix<f64, M, N>, MetricError> {
        Ok(self.k)
    }
}
