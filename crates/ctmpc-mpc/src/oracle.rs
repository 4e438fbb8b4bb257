//! Path oracles: the Riemannian energy `E(x*, x) = d(x, x*)^2` with its first variation,
//! and the contracting feedback of eq. pre ctl int. The horizon solver only sees this
//! small trait, so it is tested against the exact straight-line oracle of a constant
//! metric and runs in production on the pseudospectral geodesic solver of
//! `ctmpc-geodesic` ([`crate::GeodesicOracle`]).

use ctmpc_metric::{ContractionMetric, RiemannianMetric};
use ctmpc_model::BoxSet;
use nalgebra::SVector;

use crate::MpcError;

/// The Riemannian energy of the geodesic between `x*` and `x` and its gradient with
/// respect to the `x` endpoint (eqs. Riemannian distance and energy, geodesic):
/// `energy = E(gamma) = d(x, x*)^2`, `de_dx = 2 M(x) gamma_s(1)` (first variation, with
/// `gamma(0) = x*`, `gamma(1) = x`).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct EnergyValue<const N: usize> {
    /// `E = d(x, x*)^2`.
    pub energy: f64,
    /// `dE/dx`.
    pub de_dx: SVector<f64, N>,
}

/// What the horizon solver needs from the geometry: geodesic energies with their first
/// variation, and the contracting tracking feedback. One oracle is held per prediction
/// stage, so a warm start (`warm = true`) continues from that stage's previous path.
pub trait PathOracle<const N: usize, const M: usize>: Send {
    /// The energy `E(x*, x) = d(x, x*)^2` of the geodesic from `x_star` to `x` and its
    /// gradient in `x` (eqs. Riemannian distance and energy, geodesic). With `warm`, the
    /// solve may start from this oracle's previous path; without, it must start cold
    /// (independent verification).
    ///
    /// # Errors
    /// [`MpcError::Geodesic`] when the geodesic solve fails (for example a point outside
    /// the metric's domain); [`MpcError::Metric`] from the metric.
    fn energy<Me: RiemannianMetric<N>>(
        &mut self,
        metric: &Me,
        x_star: &SVector<f64, N>,
        x: &SVector<f64, N>,
        warm: bool,
    ) -> Result<EnergyValue<N>, MpcError>;

    /// The contracting tracking feedback (eq. pre ctl int)
    /// `u = u* + int_0^1 K(gamma(s)) gamma_s(s) ds` along the geodesic from `x_star` to
    /// `x`, optionally saturated to the box. Returns the input and the distance
    /// `d(x, x*)` of the geodesic used.
    ///
    /// # Errors
    /// As [`PathOracle::energy`].
    fn feedback<Me: ContractionMetric<N, M>>(
        &mut self,
        metric: &Me,
        x_star: &SVector<f64, N>,
        x: &SVector<f64, N>,
        u_star: &SVector<f64, M>,
        saturate: Option<&BoxSet<M>>,
    ) -> Result<(SVector<f64, M>, f64), MpcError>;

    /// A fresh oracle with the same settings (one is made per stage at construction).
    ///
    /// # Errors
    /// As the oracle's constructor.
    fn duplicate(&self) -> Result<Self, MpcError>
    where
        Self: Sized;
}

/// The exact oracle of a *constant* metric, whose geodesics are straight lines:
/// `E = (x - x*)^T M (x - x*)`, `dE/dx = 2 M (x - x*)`, `u = u* + K (x - x*)`.
///
/// It evaluates `M` and `K` at `x*`, so for a state-dependent metric it is **not** the
/// Riemannian distance: use it only with [`ctmpc_metric::ConstantMetric`] (tests, linear
/// designs), and [`crate::GeodesicOracle`] otherwise.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct StraightLine;

impl<const N: usize, const M: usize> PathOracle<N, M> for StraightLine {
    fn energy<Me: RiemannianMetric<N>>(
        &mut self,
        metric: &Me,
        x_star: &SVector<f64, N>,
        x: &SVector<f64, N>,
        _warm: bool,
    ) -> Result<EnergyValue<N>, MpcError> {
        let m = metric.m(x_star)?;
        let dx = x - x_star;
        let mdx = m * dx;
        Ok(EnergyValue {
            energy: dx.dot(&mdx),
            de_dx: mdx * 2.0,
        })
    }

    fn feedback<Me: ContractionMetric<N, M>>(
        &mut self,
        metric: &Me,
        x_star: &SVector<f64, N>,
        x: &SVector<f64, N>,
        u_star: &SVector<f64, M>,
        saturate: Option<&BoxSet<M>>,
    ) -> Result<(SVector<f64, M>, f64), MpcError> {
        let k = metric.gain(x_star)?;
        let dx = x - x_star;
        let d = dx.dot(&(metric.m(x_star)? * dx)).max(0.0).sqrt();
        let u = u_star + k * dx;
        Ok((
            match saturate {
                Some(b) => b.project(&u),
                None => u,
            },
            d,
        ))
    }

    fn duplicate(&self) -> Result<Self, MpcError> {
        Ok(StraightLine)
    }
}
