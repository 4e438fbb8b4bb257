//! The plant a scenario names: its kind and the one dispatch from a kind to a plant type.

use ctmpc_model::Plant;
use serde::{Deserialize, Serialize};

use super::Scenario;
use crate::SimError;

/// Which plant model.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum PlantKind {
    /// The paper's Lotka-Volterra model ([`LotkaVolterra`](ctmpc_model::LotkaVolterra)).
    LotkaVolterra,
    /// The non-isothermal CSTR ([`Cstr`](ctmpc_model::Cstr)).
    Cstr,
    /// The quadruple-tank process ([`QuadrupleTank`](ctmpc_model::QuadrupleTank), 4 states, 2 inputs).
    QuadrupleTank,
}

impl PlantKind {
    /// The scenario-file name of the kind (and of its parameter table).
    pub fn as_str(self) -> &'static str {
        match self {
            PlantKind::LotkaVolterra => "lotka_volterra",
            PlantKind::Cstr => "cstr",
            PlantKind::QuadrupleTank => "quadruple_tank",
        }
    }
}

impl Scenario {
    /// Run `runner` with the scenario's plant: the one place that maps a plant kind to a
    /// plant type (and so to its dimensions `N, M, P`). A new plant kind is one arm here
    /// (and one in [`crate::scenario::true_plant`], for its plant-model mismatch).
    ///
    /// # Errors
    /// The plant's parameter errors, and the runner's.
    pub fn dispatch<R: PlantRunner>(&self, runner: R) -> Result<R::Output, SimError> {
        match self.plant.kind {
            PlantKind::LotkaVolterra => runner.run(self, self.lotka_volterra()?),
            PlantKind::Cstr => runner.run(self, self.cstr()?),
            PlantKind::QuadrupleTank => runner.run(self, self.quadruple_tank()?),
        }
    }
}

/// Code that runs with a scenario's plant, generic over the plant's type and dimensions
/// ([`Scenario::dispatch`] calls it with the plant the scenario names).
pub trait PlantRunner {
    /// What the runner returns.
    type Output;

    /// Run with `plant` (parameters checked) for `scenario`.
    ///
    /// # Errors
    /// The runner's own.
    fn run<Pl, const N: usize, const M: usize, const P: usize>(
        self,
        scenario: &Scenario,
        plant: Pl,
    ) -> Result<Self::Output, SimError>
    where
        Pl: Plant<N, M, P> + Clone + Send + Sync + 'static;
}

/// The plant's dimensions `(N, M, P)`.
#[derive(Debug, Clone, Copy)]
pub struct Dimensions;

impl PlantRunner for Dimensions {
    type Output = (usize, usize, usize);

    fn run<Pl, const N: usize, const M: usize, const P: usize>(
        self,
        _scenario: &Scenario,
        _plant: Pl,
    ) -> Result<(usize, usize, usize), SimError>
    where
        Pl: Plant<N, M, P> + Clone + Send + Sync + 'static,
    {
        Ok((N, M, P))
    }
}
