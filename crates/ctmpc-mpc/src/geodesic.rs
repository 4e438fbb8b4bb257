//! The production path oracle: pseudospectral geodesics and the contracting feedback of
//! `ctmpc-geodesic`.

use ctmpc_geodesic::{ContractingFeedback, GeodesicSettings, GeodesicSolver, WarmStart};
use ctmpc_metric::{ContractionMetric, RiemannianMetric};
use ctmpc_model::BoxSet;
use nalgebra::SVector;

use crate::{EnergyValue, MpcError, PathOracle};

/// The Riemannian energy and the contracting feedback from `ctmpc-geodesic`: a
/// [`GeodesicSolver`] (eq. geodesic; its first variation `de_dx` is the exact derivative of
/// the discrete minimal energy) and a [`ContractingFeedback`] (eq. pre ctl int), each
/// with its own workspace and warm start.
#[derive(Debug, Clone)]
pub struct GeodesicOracle<const N: usize, const M: usize> {
    settings: GeodesicSettings,
    solver: GeodesicSolver<N>,
    feedback: ContractingFeedback<N, M>,
}

impl<const N: usize, const M: usize> GeodesicOracle<N, M> {
    /// An oracle with the given geodesic settings.
    ///
    /// # Errors
    /// [`MpcError::Geodesic`] for invalid settings.
    pub fn new(settings: GeodesicSettings) -> Result<Self, MpcError> {
        Ok(Self {
            settings,
            solver: GeodesicSolver::new(settings)?,
            feedback: ContractingFeedback::new(settings)?,
        })
    }

    /// The geodesic settings.
    pub fn settings(&self) -> &GeodesicSettings {
        &self.settings
    }
}

impl<const N: usize, const M: usize> PathOracle<N, M> for GeodesicOracle<N, M> {
    fn energy<Me: RiemannianMetric<N>>(
        &mut self,
        metric: &Me,
        x_star: &SVector<f64, N>,
        x: &SVector<f64, N>,
        warm: bool,
    ) -> Result<EnergyValue<N>, MpcError> {
        let start = if warm {
            WarmStart::Previous
        } else {
            WarmStart::Cold
        };
        let r = self.solver.solve(metric, x_star, x, start)?;
        Ok(EnergyValue {
            energy: r.energy,
            de_dx: r.de_dx,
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
        let (u, report) = self.feedback.control(metric, x_star, x, u_star, saturate)?;
        Ok((u, report.geodesic.distance))
    }

    fn duplicate(&self) -> Result<Self, MpcError> {
        Self::new(self.settings)
    }
}
