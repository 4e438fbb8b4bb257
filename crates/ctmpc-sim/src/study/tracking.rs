//! A closed-loop experiment in a few lines, for a plant of your own.

use ctmpc_geodesic::GeodesicSettings;
use ctmpc_metric::{Metric, RiemannianMetric};
use ctmpc_model::{Disturbance, ForecastModel, Plant, Trajectory};
use ctmpc_mpc::Controller;
use nalgebra::SVector;

use crate::run::{simulate, GeodesicDistance, Run, RunSetup};
use crate::tally::{Summary, TheoryCheck};
use crate::SimError;

/// Track the unforced reference from `x_star0` (`u*_k = 0`, `nu*_k` the plant's nominal
/// exogenous input) from the initial state `x0` for `steps` steps, under `disturbance`
/// (measured exactly, forecast by `forecast_model`), recording the Riemannian distance of
/// a metric and checking the theory (Cor. cccontroller, eq. shrinking_Rdist, Prop.
/// dd_cc). The reference and the realisation cover the controller's horizon.
///
/// # Example
/// See `examples/own_plant.rs`.
#[derive(Debug, Clone, Copy)]
pub struct Tracking<'a, Pl, const N: usize, const M: usize, const P: usize> {
    /// The plant (the true system).
    pub plant: &'a Pl,
    /// The initial state `x_0`.
    pub x0: SVector<f64, N>,
    /// The reference's start `x*_0`.
    pub x_star0: SVector<f64, N>,
    /// The number of steps `T`.
    pub steps: usize,
    /// The disturbance acting on the plant.
    pub disturbance: &'a Disturbance,
    /// How the controller's forecast is formed.
    pub forecast_model: ForecastModel,
}

/// What [`Tracking::run`] returns.
#[derive(Debug, Clone)]
pub struct Tracked<const N: usize, const M: usize, const P: usize> {
    /// The record of every step.
    pub run: Run<N, M, P>,
    /// The table's figures.
    pub summary: Summary,
    /// The checks of the theory.
    pub theory: TheoryCheck,
}

impl<Pl, const N: usize, const M: usize, const P: usize> Tracking<'_, Pl, N, M, P>
where
    Pl: Plant<N, M, P>,
{
    /// Run `controller` in closed loop; distances by the geodesics of `metric`.
    ///
    /// # Errors
    /// The errors of the reference generation (a reference leaving the plant's box), of
    /// the disturbance realisation, of the geodesic settings and of [`simulate`].
    pub fn run<C: Controller<N, M, P> + ?Sized>(
        &self,
        controller: &mut C,
        metric: &Metric<N, M>,
    ) -> Result<Tracked<N, M, P>, SimError> {
        let len = self
            .steps
            .checked_add(controller.horizon())
            .ok_or_else(|| SimError::invalid("steps", "steps + horizon overflows"))?;
        let nominal = self.plant.nominal_exogenous();
        let reference = Trajectory::generate(
            self.plant,
            &self.x_star0,
            len,
            |_| SVector::zeros(),
            |_| nominal,
            true,
        )?;
        let realisation = self.disturbance.realise::<P>(len)?;
        let setup = RunSetup {
            scenario: "tracking",
            plant: self.plant,
            x0: self.x0,
            steps: self.steps,
            reference: &reference,
            realisation: &realisation,
            forecast_model: self.forecast_model,
            prices: None,
            injection: Default::default(),
        };
        let mut distance = GeodesicDistance::new(metric.clone(), GeodesicSettings::default())
            .map_err(|e| SimError::invalid("geodesic settings", e.to_string()))?;
        let run = simulate(&setup, controller, &mut distance, None)?;
        let theory = TheoryCheck::of(&run, metric.beta, metric.bounds(), metric.alpha);
        Ok(Tracked {
            summary: Summary::of(&run),
            theory,
            run,
        })
    }
}
