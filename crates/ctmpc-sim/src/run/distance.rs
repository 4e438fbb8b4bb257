//! How the runner measures the distance `d(x_k, x*_k)` it records at every step.
//!
//! The record wants the Riemannian distance of eq. (Riemannian distance and energy),
//! `d(x, x*) = min_c int_0^1 sqrt(c_s^T M(c) c_s) ds`, computed by the geodesic layer
//! (see [`crate::GeodesicDistance`]). Two cheaper measures are here for plants without a
//! metric and for checks: the Euclidean norm, and the metric length of the straight line,
//! which is an upper bound of `d` and equals it for a constant metric.

use ctmpc_geodesic::{GeodesicError, GeodesicSettings, GeodesicSolver, WarmStart};
use ctmpc_metric::RiemannianMetric;
use nalgebra::SVector;

/// A distance between the plant state and the reference state.
pub trait DistanceMeasure<const N: usize>: Send {
    /// A short name for records.
    fn name(&self) -> &str;

    /// `d(x, x*)`, arguments in the order of the whole library: the reference `x_star`
    /// first, then the state `x`.
    ///
    /// # Errors
    /// A message when the distance cannot be computed (point outside the metric's
    /// domain, solver failure); the runner records it and writes `NaN`.
    fn distance(&mut self, x_star: &SVector<f64, N>, x: &SVector<f64, N>) -> Result<f64, String>;
}

/// The Euclidean distance `|x - x*|`.
#[derive(Debug, Clone, Copy, Default)]
pub struct Euclidean;

impl<const N: usize> DistanceMeasure<N> for Euclidean {
    fn name(&self) -> &str {
        "euclidean"
    }
    fn distance(&mut self, x_star: &SVector<f64, N>, x: &SVector<f64, N>) -> Result<f64, String> {
        Ok((x - x_star).norm())
    }
}

/// Gauss-Legendre nodes and weights on `[0, 1]`, 8 points (exact for polynomials of
/// degree 15).
pub(crate) const GAUSS_LEGENDRE_8: [(f64, f64); 8] = {
    // Nodes t_i on [-1, 1] and weights w_i; mapped to s = (t + 1) / 2, weight w / 2.
    const T: [f64; 4] = [
        0.183_434_642_495_649_8,
        0.525_532_409_916_329,
        0.796_666_477_413_626_7,
        0.960_289_856_497_536_3,
    ];
    const W: [f64; 4] = [
        0.362_683_783_378_362,
        0.313_706_645_877_887_3,
        0.222_381_034_453_374_5,
        0.101_228_536_290_376_3,
    ];
    [
        ((1.0 - T[3]) * 0.5, W[3] * 0.5),
        ((1.0 - T[2]) * 0.5, W[2] * 0.5),
        ((1.0 - T[1]) * 0.5, W[1] * 0.5),
        ((1.0 - T[0]) * 0.5, W[0] * 0.5),
        ((1.0 + T[0]) * 0.5, W[0] * 0.5),
        ((1.0 + T[1]) * 0.5, W[1] * 0.5),
        ((1.0 + T[2]) * 0.5, W[2] * 0.5),
        ((1.0 + T[3]) * 0.5, W[3] * 0.5),
    ]
};

/// The metric length of the straight line from `x*` to `x`,
/// `int_0^1 sqrt(dx^T M(x* + s dx) dx) ds` (8-point Gauss-Legendre): an upper bound of the
/// Riemannian distance, equal to it when `M` is constant.
#[derive(Debug, Clone)]
pub struct StraightLineLength<Mt> {
    metric: Mt,
}

impl<Mt> StraightLineLength<Mt> {
    /// The measure for a metric.
    pub fn new(metric: Mt) -> Self {
        Self { metric }
    }
}

impl<const N: usize, Mt: RiemannianMetric<N>> DistanceMeasure<N> for StraightLineLength<Mt> {
    fn name(&self) -> &str {
        "straight_line_length"
    }
    fn distance(&mut self, x_star: &SVector<f64, N>, x: &SVector<f64, N>) -> Result<f64, String> {
        let dx = x - x_star;
        let mut len = 0.0;
        for (s, w) in GAUSS_LEGENDRE_8 {
            let c = x_star + dx * s;
            let m = self.metric.m(&c).map_err(|e| e.to_string())?;
            len += w * (dx.dot(&(m * dx))).max(0.0).sqrt();
        }
        Ok(len)
    }
}

/// The Riemannian distance `d(x, x*) = sqrt(E(gamma))` of the geodesic (eqs. Riemannian
/// distance and energy, geodesic), by the pseudospectral solver of `ctmpc-geodesic` with
/// its own workspace (independent of any controller's), started cold (from the straight
/// line) at every call, so that each recorded distance depends on its pair only: far pairs
/// can have several local geodesics, and a warm start follows the branch of the previous
/// step's path.
#[derive(Debug, Clone)]
pub struct GeodesicDistance<Mt, const N: usize> {
    metric: Mt,
    solver: GeodesicSolver<N>,
}

impl<Mt: RiemannianMetric<N>, const N: usize> GeodesicDistance<Mt, N> {
    /// The measure for a metric, with the geodesic solver's settings.
    ///
    /// # Errors
    /// [`GeodesicError::InvalidSettings`].
    pub fn new(metric: Mt, settings: GeodesicSettings) -> Result<Self, GeodesicError> {
        Ok(Self {
            metric,
            solver: GeodesicSolver::new(settings)?,
        })
    }

    /// The metric.
    pub fn metric(&self) -> &Mt {
        &self.metric
    }
}

impl<Mt: RiemannianMetric<N>, const N: usize> DistanceMeasure<N> for GeodesicDistance<Mt, N> {
    fn name(&self) -> &str {
        "geodesic"
    }
    fn distance(&mut self, x_star: &SVector<f64, N>, x: &SVector<f64, N>) -> Result<f64, String> {
        self.solver
            .solve(&self.metric, x_star, x, WarmStart::Cold)
            .map(|r| r.distance)
            .map_err(|e| e.to_string())
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use ctmpc_metric::ConstantMetric;
    use ctmpc_model::BoxSet;
    use nalgebra::{matrix, vector};

    #[test]
    fn gauss_legendre_integrates_degree_15_exactly() {
        let total: f64 = GAUSS_LEGENDRE_8.iter().map(|(_, w)| w).sum();
        assert!((total - 1.0).abs() < 1e-14);
        let i15: f64 = GAUSS_LEGENDRE_8.iter().map(|(s, w)| w * s.powi(15)).sum();
        assert!((i15 - 1.0 / 16.0).abs() < 1e-14, "{i15}");
    }

    #[test]
    fn straight_line_is_exact_for_a_constant_metric() {
        let w = matrix![2.0, 0.5; 0.5, 1.0];
        let domain = BoxSet::cube("box", -10.0, 10.0).unwrap();
        let metric = ConstantMetric::<2, 1>::new(w, matrix![0.0, 0.0], 0.1, domain).unwrap();
        let mut d = StraightLineLength::new(metric);
        let (x, xr) = (vector![1.0, -2.0], vector![0.5, 0.25]);
        let dx = x - xr;
        let m = w.try_inverse().unwrap();
        let exact = dx.dot(&(m * dx)).sqrt();
        let got = d.distance(&xr, &x).unwrap();
        assert!((got - exact).abs() < 1e-12, "{got} vs {exact}");
    }
}
