//! From a scenario to what a run needs: the metric, the controllers, the model and the
//! true plant with its faults.

mod cache;
mod controllers;
mod faults;
mod metric;

use ctmpc_metric::Metric;
use ctmpc_model::{ForecastModel, Plant, Realisation, Trajectory};
use ctmpc_mpc::EconomicCost;
use nalgebra::SVector;

pub use cache::CACHE_FORMAT_VERSION;
pub use faults::Injection;
pub use metric::{
    metric_diameter, obtain_metric, obtain_metric_with, usable_region, MetricOptions, MetricOrigin,
    ObtainedMetric,
};

use crate::scenario::{
    signal_error, ControllerKind, PlantMismatch, PlantPair, Scenario, TruePlant,
};
use crate::SimError;

/// A scenario made ready to run: plant, initial state, reference and metric, for a plant
/// `Pl` with `N` states, `M` inputs and `P` exogenous inputs.
#[derive(Debug, Clone)]
pub struct Prepared<Pl, const N: usize, const M: usize, const P: usize> {
    /// The scenario.
    pub scenario: Scenario,
    /// Its plant as the controllers model it: the controllers, their feedforward, the
    /// reference, the metric and the realised cost use it.
    pub plant: Pl,
    /// The simulated (true) plant of the closed loop ([`crate::RunSetup::plant`]): `plant`
    /// unless `[faults.plant]` gives a plant-model mismatch.
    pub true_plant: Pl,
    /// How `true_plant` differs from `plant` (`None`: they are the same).
    pub plant_mismatch: Option<PlantMismatch>,
    /// `x_0`.
    pub x0: SVector<f64, N>,
    /// The metric (absent when only metric-free controllers are run).
    pub metric: Option<Metric<N, M>>,
    /// The MPC controllers' stage cost (`[cost]`).
    pub cost: EconomicCost<N, M>,
}

impl<Pl, const N: usize, const M: usize, const P: usize> Prepared<Pl, N, M, P>
where
    Pl: Plant<N, M, P> + Clone + Send + Sync + 'static,
{
    /// Prepare a scenario for its plant (the controllers' model): the simulated plant
    /// (`plant` with the overlay of `[faults.plant]`, [`Scenario::plants`]), then as
    /// [`Prepared::with_plants`].
    ///
    /// # Errors
    /// Those of [`crate::scenario::true_plant`] and of [`Prepared::with_plants`].
    pub fn new(
        scenario: Scenario,
        plant: Pl,
        metric: Option<Metric<N, M>>,
    ) -> Result<Self, SimError>
    where
        Pl: TruePlant<N, M, P>,
    {
        let plants = scenario.plants(plant)?;
        Self::with_plants(scenario, plants, metric)
    }

    /// Prepare a scenario for its plants (as [`Scenario::dispatch`] gives them): the
    /// initial state (in the model's state box), the reference over `T + N` steps (in the
    /// model's boxes), and take the given metric. Cheap: commands call it before they
    /// synthesise a metric.
    ///
    /// # Errors
    /// The errors of [`Scenario::initial_state`]; [`SimError::Invalid`] for an initial
    /// state outside the box (`initial.state`) or a reference that leaves it (`reference`,
    /// naming the step); the other errors of [`Scenario::reference`].
    pub fn with_plants(
        scenario: Scenario,
        plants: PlantPair<Pl>,
        metric: Option<Metric<N, M>>,
    ) -> Result<Self, SimError> {
        let PlantPair {
            model: plant,
            truth: true_plant,
            mismatch: plant_mismatch,
        } = plants;
        let x0: SVector<f64, N> = scenario.initial_state()?;
        plant.state_box().check("initial state", &x0).map_err(|e| {
            SimError::invalid(
                "initial.state",
                format!("{e}; start inside the plant's state box"),
            )
        })?;
        let len = scenario.data_steps();
        check_signals(&scenario)?;
        // The reference over the whole run, checked without keeping it (each run
        // generates it again step by step: the memory of a run does not grow with T).
        let in_boxes = |e: SimError| {
            match e {
            SimError::Model(m @ ctmpc_model::ModelError::OutOfBox { .. }) => SimError::invalid(
                "reference",
                format!(
                    "{m}: the reference must stay in the plant's boxes for T + N = {len} steps; shorten `steps`, start elsewhere (`reference.start`) or change the reference signals"
                ),
            ),
            other => other,
        }
        };
        let mut reference = scenario
            .reference_gen::<Pl, N, M, P>(&plant, len, true)
            .map_err(in_boxes)?;
        for _ in 0..len {
            reference
                .next_step()
                .map_err(|e| in_boxes(SimError::from(e)))?;
        }
        let cost = scenario.cost::<N, M>()?;
        let prepared = Self {
            scenario,
            plant,
            true_plant,
            plant_mismatch,
            x0,
            metric,
            cost,
        };
        prepared.injection(None)?;
        if !prepared.scenario.faults.disturbance_beyond_v {
            prepared.check_disturbance_in_v()?;
        }
        Ok(prepared)
    }

    /// The deterministic part of the disturbance must stay in the exogenous box `V` (the
    /// metric is proven there) over the `T + N` steps a run reads; its noise cannot be
    /// bounded and is left to the keep-control policy.
    fn check_disturbance_in_v(&self) -> Result<(), SimError> {
        let v = self.plant.exogenous_box();
        let len = self.scenario.data_steps();
        let disturbance = self.scenario.checked_disturbance(len, None)?;
        let mut stream = disturbance.stream::<P>()?;
        for k in 0..len {
            let (_, nu) = stream.next_values()?;
            match v.check("disturbance", &nu) {
                Ok(()) => {}
                Err(ctmpc_model::ModelError::OutOfBox {
                    index,
                    value,
                    lo,
                    hi,
                    ..
                }) => {
                    return Err(SimError::invalid(
                        format!("disturbance.channels[{index}]"),
                        format!(
                            "the deterministic part is {value} at k = {k}, outside V = [{lo}, {hi}] where the metric is proven; keep the signal inside V, widen the plant's exogenous box and re-synthesise, or set faults.disturbance_beyond_v = true to run it as a fault"
                        ),
                    ))
                }
                Err(e) => {
                    return Err(SimError::invalid(
                        "disturbance.channels",
                        format!("the deterministic part at k = {k}: {e}"),
                    ))
                }
            }
        }
        Ok(())
    }

    /// The economic band `rho` (`controller.band`, or `controller.band_fraction` times the
    /// state box's metric diameter: the largest geodesic distance between opposite
    /// corners of the box, one solve per diagonal).
    ///
    /// # Errors
    /// [`SimError::Unavailable`] for a fraction without a metric; [`SimError::Invalid`]
    /// when a diagonal's geodesic cannot be computed.
    pub fn band(&self) -> Result<f64, SimError> {
        let c = &self.scenario.controller;
        let Some(fraction) = c.band_fraction else {
            return Ok(c.band);
        };
        let metric = self.metric.as_ref().ok_or_else(|| SimError::Unavailable {
            what: "controller.band_fraction".into(),
            reason: "it is a fraction of the metric diameter; give [metric] settings or a metric file, or give `band`".into(),
        })?;
        Ok(fraction * metric_diameter(metric, &self.plant.state_box())?)
    }

    /// The band a kind's run is checked against: the scenario's band for `ccmpc_band` and
    /// for the controllers without a guarantee of their own (`empc`, `open_loop`: a
    /// violation shows what the band's guarantee is worth), 0 (the paper's bounds, which
    /// they guarantee) for the others.
    ///
    /// # Errors
    /// As [`Prepared::band`].
    pub fn checked_band(&self, kind: ControllerKind) -> Result<f64, SimError> {
        match kind {
            ControllerKind::CcmpcBand | ControllerKind::Empc | ControllerKind::OpenLoop
                if self.scenario.controller.has_band() =>
            {
                self.band()
            }
            _ => Ok(0.0),
        }
    }
}

/// Every signal a run reads, checked over the whole run before any work (issue 25): the
/// recorded disturbance and price series are read (the file exists and parses, every
/// value finite) and cover the run (`T + N` disturbance values, `T + N + 1` prices, the
/// count and its formula in the message), and every signal, recorded or not, is a finite
/// number at every step the run reads (a sine with `frequency = -1e308` is not from
/// step 2 on). The reference signals are checked the same way where they are defined
/// over the run (a short recorded series is refused by the reference's own check).
///
/// # Errors
/// [`SimError::Io`] / [`SimError::Csv`] reading a series, [`SimError::TooShort`] for a
/// short one, [`SimError::Invalid`] naming the signal and the first step whose value is
/// not finite.
fn check_signals(scenario: &Scenario) -> Result<(), SimError> {
    let len = scenario.data_steps();
    let disturbance = scenario.checked_disturbance(len, None)?;
    for (i, ch) in disturbance.channels.iter().enumerate() {
        ch.signal
            .check_over(len)
            .map_err(|e| signal_error(&format!("disturbance.channels[{i}]"), e))?;
    }
    if let Some(price) = scenario.checked_prices(len + 1, None)? {
        for ch in &price.channels {
            ch.signal
                .check_over(len + 1)
                .map_err(|e| signal_error("cost.price", e))?;
        }
    }
    for (key, list) in [
        ("reference.input", &scenario.reference.input),
        ("reference.exogenous", &scenario.reference.exogenous),
    ] {
        for (i, s) in list.iter().enumerate() {
            if s.defined_steps().is_none_or(|d| d >= len) {
                s.check_over(len)
                    .map_err(|e| signal_error(&format!("{key}[{i}]"), e))?;
            }
        }
    }
    Ok(())
}

impl<Pl, const N: usize, const M: usize, const P: usize> Prepared<Pl, N, M, P>
where
    Pl: Plant<N, M, P> + Clone + Send + Sync + 'static,
{
    /// The metric, or an error naming the controller that needs it.
    ///
    /// # Errors
    /// [`SimError::Unavailable`].
    pub fn metric(&self, who: ControllerKind) -> Result<&Metric<N, M>, SimError> {
        self.metric.as_ref().ok_or_else(|| SimError::Unavailable {
            what: format!("controller `{}`", who.as_str()),
            reason: "it needs a contraction metric; give [metric] settings or a metric file".into(),
        })
    }

    /// The forecast model a controller kind runs with: the scenario's, except that
    /// `ccmpc_hold` holds the measurement.
    pub fn forecast_model(&self, kind: ControllerKind) -> ForecastModel {
        match kind {
            ControllerKind::CcmpcHold => ForecastModel::HoldLast,
            _ => self.scenario.forecast.model,
        }
    }
}

impl<Pl, const N: usize, const M: usize, const P: usize> Prepared<Pl, N, M, P>
where
    Pl: Plant<N, M, P> + Clone + Send + Sync + 'static,
{
    /// The faults `[faults]` injects into a run whose disturbance seed is `seed`
    /// (default the scenario's): the fault draws are seeded from it.
    ///
    /// # Errors
    /// As [`Injection::resolve`].
    pub fn injection(&self, seed: Option<u64>) -> Result<Injection<N, P>, SimError> {
        let f = &self.scenario.faults;
        Ok(Injection {
            model_mismatch: self.plant_mismatch.is_some(),
            ..Injection::resolve(
                f.measurement.as_ref(),
                f.forecast.as_ref(),
                seed.unwrap_or(self.scenario.disturbance.seed),
            )?
        })
    }

    /// The reference over `T + N` steps (`T + N + 1` states), in memory: runs generate it
    /// step by step ([`Scenario::reference_gen`]); this is for reading it whole.
    ///
    /// # Errors
    /// As [`Scenario::reference`] (it was checked by [`Prepared::new`]).
    pub fn reference(&self) -> Result<Trajectory<N, M, P>, SimError> {
        self.scenario
            .reference(&self.plant, self.scenario.data_steps())
    }

    /// Realise the disturbance for `T + N` steps with an optional seed override.
    ///
    /// # Errors
    /// As [`Scenario::realise`].
    pub fn realise(&self, seed: Option<u64>) -> Result<Realisation<P>, SimError> {
        self.scenario.realise(self.scenario.data_steps(), seed)
    }

    /// Realise the price of an economic cost for `T + N + 1` steps (the last forecast
    /// reaches `theta_{T-1+N}`), its noise seeded by `seed` (default the scenario's).
    ///
    /// # Errors
    /// As [`Scenario::prices`].
    pub fn prices(&self, seed: Option<u64>) -> Result<Option<Realisation<1>>, SimError> {
        self.scenario.prices(self.scenario.data_steps() + 1, seed)
    }

    /// The plant's name.
    pub fn plant_name(&self) -> &str {
        self.plant.name()
    }
}
