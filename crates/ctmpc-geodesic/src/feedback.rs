//! The contracting tracking controller integrated along the geodesic (eq. pre ctl int).

use ctmpc_metric::ContractionMetric;
use ctmpc_model::BoxSet;
use nalgebra::SVector;
use serde::{Deserialize, Serialize};

use crate::solver::check_finite;
use crate::{GeodesicError, GeodesicReport, GeodesicSettings, GeodesicSolver, WarmStart};

/// What one feedback evaluation did.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct FeedbackReport<const N: usize, const M: usize> {
    /// The geodesic solve from `x*` to `x` (status, distance, iterations, ...).
    pub geodesic: GeodesicReport<N>,
    /// `u* + int_0^1 K(gamma) gamma_s ds` before saturation.
    pub u_unsaturated: SVector<f64, M>,
    /// Whether the input box changed the control.
    pub saturated: bool,
}

/// The contracting tracking controller of eq. (pre ctl int),
///
/// ```text
/// u = u* + int_0^1 K(gamma(s)) gamma_s(s) ds,   gamma(0) = x*, gamma(1) = x,
/// ```
///
/// with the integral evaluated by the geodesic solver's quadrature, and each
/// geodesic warm-started from the previous one. With `K = L W^{-1}` from a control
/// contraction metric, the closed loop contracts at rate `beta`:
/// `d(x_{k+1}, x*_{k+1}) <= sqrt(1 - beta) d(x_k, x*_k)` (Theorem pre ctr con).
///
/// Orientation: the paper writes the path from `x` to `x*`; here `gamma(0) = x*` and
/// `gamma(1) = x`, so that for a linear plant with constant `K` the law is
/// `u = u* + K (x - x*)`, the usual sign of a differential feedback
/// `delta u = K delta x` (eq. pre dif fed).
///
/// # Example
/// ```
/// use ctmpc_geodesic::{ContractingFeedback, GeodesicSettings};
/// use ctmpc_metric::ConstantMetric;
/// use ctmpc_model::BoxSet;
/// use nalgebra::{matrix, vector};
/// // A linear design: constant W and K. The geodesic is the straight line and the law
/// // reduces to u = u* + K (x - x*).
/// let domain = BoxSet::cube("X", -2.0, 2.0).unwrap();
/// let k = matrix![-0.5, -0.2];
/// let metric = ConstantMetric::<2, 1>::new(matrix![1.0, 0.0; 0.0, 2.0], k, 0.3, domain).unwrap();
/// let mut feedback = ContractingFeedback::<2, 1>::new(GeodesicSettings::default()).unwrap();
/// let (x, x_star, u_star) = (vector![1.0, -0.5], vector![0.2, 0.1], vector![0.05]);
/// let (u, report) = feedback.control(&metric, &x_star, &x, &u_star, None).unwrap();
/// let expected = u_star + k * (x - x_star);
/// assert!((u - expected).norm() < 1e-12);
/// assert!(!report.saturated);
/// ```
#[derive(Debug, Clone)]
pub struct ContractingFeedback<const N: usize, const M: usize> {
    solver: GeodesicSolver<N>,
}

impl<const N: usize, const M: usize> ContractingFeedback<N, M> {
    /// A controller with its own geodesic workspace.
    ///
    /// # Errors
    /// As [`GeodesicSolver::new`].
    pub fn new(settings: GeodesicSettings) -> Result<Self, GeodesicError> {
        Ok(Self {
            solver: GeodesicSolver::new(settings)?,
        })
    }

    /// The geodesic solver (its last path is the geodesic of the last control call).
    pub fn solver(&self) -> &GeodesicSolver<N> {
        &self.solver
    }

    /// Forget the last geodesic (the next call starts from a straight line).
    pub fn reset(&mut self) {
        self.solver.reset();
    }

    /// The control `u = u* + int_0^1 K(gamma) gamma_s ds` (eq. pre ctl int) at state `x`
    /// for the reference `(x*, u*)`, projected onto `saturate` when given.
    ///
    /// # Errors
    /// [`GeodesicError::NonFinite`] for a NaN in `x`, `x*` or `u*`; the errors of
    /// [`GeodesicSolver::solve`]; [`GeodesicError::Metric`] when the gain cannot be
    /// evaluated at a node; [`GeodesicError::NonFiniteGain`] when it is not finite.
    pub fn control<C: ContractionMetric<N, M> + ?Sized>(
        &mut self,
        metric: &C,
        x_star: &SVector<f64, N>,
        x: &SVector<f64, N>,
        u_star: &SVector<f64, M>,
        saturate: Option<&BoxSet<M>>,
    ) -> Result<(SVector<f64, M>, FeedbackReport<N, M>), GeodesicError> {
        check_finite("u_star", u_star)?;
        let geodesic = self.solver.solve(metric, x_star, x, WarmStart::Previous)?;
        let mut u = *u_star;
        let nodes = self.solver.quadrature_nodes();
        let weights = self.solver.quadrature_weights();
        let path = self.solver.path();
        let dpath = self.solver.path_derivative();
        for (q, ((&w, c), v)) in weights.iter().zip(path).zip(dpath).enumerate() {
            let k = metric.gain(c)?;
            if k.iter().any(|e| !e.is_finite()) {
                return Err(GeodesicError::NonFiniteGain {
                    node: q,
                    s: nodes.get(q).copied().unwrap_or(f64::NAN),
                });
            }
            u += k * v * w;
        }
        let u_unsaturated = u;
        let (u, saturated) = match saturate {
            Some(b) => {
                let p = b.project(&u);
                (p, p != u)
            }
            None => (u, false),
        };
        Ok((
            u,
            FeedbackReport {
                geodesic,
                u_unsaturated,
                saturated,
            },
        ))
    }
}
