//! The plant a scenario names: its kind and the one dispatch from a kind to a plant type,
//! the controllers' model and the simulated (true) plant built together.

use std::sync::Arc;

use ctmpc_model::{EquationModel, EquationPlant, Plant};
use serde::{Deserialize, Serialize};

use super::faults::{true_plant, PlantMismatch};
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
    /// A plant written as equations in `[plant.equations]`
    /// ([`EquationPlant`](ctmpc_model::EquationPlant)), of one of the shapes
    /// [`EQUATION_SHAPES`].
    Equations,
}

impl PlantKind {
    /// Every kind, in the order of the scenario-file documentation.
    pub const ALL: [PlantKind; 4] = [
        PlantKind::LotkaVolterra,
        PlantKind::Cstr,
        PlantKind::QuadrupleTank,
        PlantKind::Equations,
    ];

    /// The scenario-file name of the kind (and of its parameter table).
    pub fn as_str(self) -> &'static str {
        match self {
            PlantKind::LotkaVolterra => "lotka_volterra",
            PlantKind::Cstr => "cstr",
            PlantKind::QuadrupleTank => "quadruple_tank",
            PlantKind::Equations => "equations",
        }
    }
}

/// The plants of a run: the controllers' model and the simulated (true) plant of the
/// closed loop, with how they differ. Built together by [`Scenario::dispatch`] (or
/// [`Scenario::plants`]) from `[plant]` and `[faults.plant]`.
#[derive(Debug, Clone, PartialEq)]
pub struct PlantPair<Pl> {
    /// The plant as the controllers model it (`[plant]`): the controllers, their
    /// feedforward, the reference, the metric and the realised cost use it.
    pub model: Pl,
    /// The simulated plant (`model` with the overlay of `[faults.plant]`, or `model`).
    pub truth: Pl,
    /// How `truth` differs from `model` (`None`: they are the same plant).
    pub mismatch: Option<PlantMismatch>,
}

impl Scenario {
    /// Run `runner` with the scenario's plants: the one place that maps a plant kind to a
    /// plant type (and so to its dimensions `N, M, P`) and builds the controllers' model
    /// together with the simulated plant of `[faults.plant]` ([`Scenario::plants`]). A new
    /// plant kind is one arm here (and a [`TruePlant`] impl for its overlay).
    ///
    /// # Errors
    /// The plant's parameter errors, those of its true plant ([`true_plant`]), and the
    /// runner's.
    pub fn dispatch<R: PlantRunner>(&self, runner: R) -> Result<R::Output, SimError> {
        match self.plant.kind {
            PlantKind::LotkaVolterra => runner.run(self, self.plants(self.lotka_volterra()?)?),
            PlantKind::Cstr => runner.run(self, self.plants(self.cstr()?)?),
            PlantKind::QuadrupleTank => runner.run(self, self.plants(self.quadruple_tank()?)?),
            PlantKind::Equations => {
                let model = Arc::new(self.equation_model()?);
                // One arm per supported shape (each compiles the whole stack once): the
                // list is `EQUATION_SHAPES`, which a test keeps equal to these arms.
                macro_rules! by_shape {
                    ($(($n:literal, $m:literal, $p:literal)),* $(,)?) => {
                        match model.shape() {
                            $(($n, $m, $p) => runner.run(
                                self,
                                self.plants(equation_plant::<$n, $m, $p>(model)?)?,
                            ),)*
                            shape => Err(unsupported_shape(shape)),
                        }
                    };
                }
                by_shape!(
                    (2, 1, 1),
                    (3, 1, 1),
                    (3, 2, 1),
                    (4, 2, 1),
                    (4, 2, 2),
                    (5, 2, 1),
                    (6, 3, 2),
                )
            }
        }
    }

    /// The checked model of a `plant.kind = "equations"` scenario (`[plant.equations]`,
    /// issue 22 item 1), of any shape.
    ///
    /// # Errors
    /// [`SimError::Invalid`] at `plant.kind` for another kind, at `plant.equations` for a
    /// missing table or a model that fails a check of [`EquationModel::new`] (the message
    /// names the equation, the column and what to change).
    pub fn equation_model(&self) -> Result<EquationModel, SimError> {
        self.expect_kind(PlantKind::Equations)?;
        let spec = self.plant.equations.as_ref().ok_or_else(|| {
            SimError::invalid(
                "plant.equations",
                "is missing: `plant.kind = \"equations\"` needs a [plant.equations] table with name, time, states, inputs, exogenous, next (or rhs with dt) and a [plant.equations.box]",
            )
        })?;
        EquationModel::new(spec)
            .map_err(|e| SimError::invalid("plant.equations", format!("is not a valid plant: {e}")))
    }

    /// The plants of a run with the controllers' `model`: `model` and its true plant
    /// ([`true_plant`]).
    ///
    /// # Errors
    /// As [`true_plant`].
    pub fn plants<Pl, const N: usize, const M: usize, const P: usize>(
        &self,
        model: Pl,
    ) -> Result<PlantPair<Pl>, SimError>
    where
        Pl: TruePlant<N, M, P>,
    {
        let (truth, mismatch) = true_plant(self, &model)?;
        Ok(PlantPair {
            model,
            truth,
            mismatch,
        })
    }
}

/// The shapes `(n, m, p)` (states, inputs, exogenous inputs) of the equation plants a
/// scenario can run: each is one arm of [`Scenario::dispatch`], compiled into the binary.
pub const EQUATION_SHAPES: [(usize, usize, usize); 7] = [
    (2, 1, 1),
    (3, 1, 1),
    (3, 2, 1),
    (4, 2, 1),
    (4, 2, 2),
    (5, 2, 1),
    (6, 3, 2),
];

/// The error of an equation plant whose shape has no arm.
fn unsupported_shape((n, m, p): (usize, usize, usize)) -> SimError {
    let list = EQUATION_SHAPES
        .iter()
        .map(|(n, m, p)| format!("({n}, {m}, {p})"))
        .collect::<Vec<_>>()
        .join(", ");
    SimError::invalid(
        "plant.equations",
        format!(
            "has {n} states, {m} inputs and {p} exogenous inputs, a shape (n, m, p) = ({n}, {m}, {p}) the scenario runner is not compiled for; the supported shapes are {list} (change the lists `states`, `inputs`, `exogenous`, or load the plant from Rust with `EquationPlant::<N, M, P>` for any shape)"
        ),
    )
}

/// The fixed-shape plant of a model whose shape is `(N, M, P)`.
fn equation_plant<const N: usize, const M: usize, const P: usize>(
    model: Arc<EquationModel>,
) -> Result<EquationPlant<N, M, P>, SimError> {
    EquationPlant::new(model)
        .map_err(|e| SimError::invalid("plant.equations", format!("is not a valid plant: {e}")))
}

/// A plant type whose parameters `[faults.plant.<kind>]` can overlay: the simulated plant
/// of a plant-model mismatch is the model with some parameters replaced.
pub trait TruePlant<const N: usize, const M: usize, const P: usize>:
    Plant<N, M, P> + Clone + Send + Sync + 'static
{
    /// `self` with the parameters of `table` (the scenario's overlay at the dotted `key`)
    /// replaced and checked, and the parameters that changed.
    ///
    /// # Errors
    /// [`SimError::Invalid`] naming the dotted key: an unknown parameter, a value of the
    /// wrong type, parameters the plant refuses, or a change of the plant's boxes.
    fn overlay(
        &self,
        table: &toml::Table,
        key: &str,
    ) -> Result<(Self, Vec<super::ParameterChange>), SimError>;
}

/// Code that runs with a scenario's plants, generic over the plant's type and dimensions
/// ([`Scenario::dispatch`] calls it with the plants the scenario names).
pub trait PlantRunner {
    /// What the runner returns.
    type Output;

    /// Run with `plants` (parameters checked, the true plant built) for `scenario`.
    ///
    /// # Errors
    /// The runner's own.
    fn run<Pl, const N: usize, const M: usize, const P: usize>(
        self,
        scenario: &Scenario,
        plants: PlantPair<Pl>,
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
        _plants: PlantPair<Pl>,
    ) -> Result<(usize, usize, usize), SimError>
    where
        Pl: Plant<N, M, P> + Clone + Send + Sync + 'static,
    {
        Ok((N, M, P))
    }
}
