//! Scenario files: one TOML file describes one closed-loop experiment.
//!
//! ```toml
//! name = "lotka_volterra"
//! steps = 300                      # T
//!
//! [plant]
//! kind = "lotka_volterra"          # or "cstr", "quadruple_tank"
//! [plant.lotka_volterra]           # optional: parameters (defaults are the paper's)
//! growth_beta = 0.001
//!
//! [initial]
//! state = [0.99, 0.99]             # x_0 of the plant
//!
//! [reference]
//! start = [0.99, 0.99]             # x*_0
//! input = [{ kind = "zero" }]      # u*_k, one signal per input
//! exogenous = [{ kind = "zero" }]  # nu*_k, one signal per exogenous input
//!
//! [metric]
//! beta = 0.1                       # contraction rate
//! # file = "metric.json"           # a proven metric file instead of synthesising
//! # allow_unproven = true          # accept a file without a valid proof (reported NOT PROVEN)
//! # [metric.synthesis]             # SynthesisSettings, e.g. w_degree, margin, proof.max_depth
//!
//! [controller]
//! kind = "ccmpc"                   # ccmpc | ccmpc_hold | empc | feedback_ff | open_loop
//! horizon = 5                      # N; every key of ctmpc_mpc::MpcSettings may be given
//! # tolerance = 1e-6               # (kkt_tolerance), max_iterations, time_budget, ...
//! # saturate = true                # the feedback baseline saturates to U
//! # strict = false                 # true: stop at the first fault instead of keeping
//! #                                #   control (the `--strict` flag)
//! # [controller.sqp]               # SqpSettings (armijo, max_backtracks, ...)
//! # [controller.qp]                # QpSettings (tolerance, max_iterations, formulation =
//! #                                #   "riccati" (default) | "condensed", ...)
//! # [controller.geodesic]          # the controllers' geodesic solver (GeodesicSettings)
//! # degree = 10
//!
//! [cost]                           # the MPC's stage cost (default: the paper's |u|^2)
//! kind = "input_energy"            # input_energy | tracking | economic
//! # state_weights = [1.0, 1.0]     # q: sum q_j (x_j - x*_j)^2   (tracking, economic)
//! # input_weights = [0.1]          # r: sum r_j (u_j - u*_j)^2   (tracking, economic)
//! # price_input = [-1.0]           # c, d, e: price_k (c^T u + d^T x + e) (economic)
//! # price_state = [0.0, 1.0]
//! # units = "EUR"                  # the unit of price times amount, for reports
//! # [cost.price]                   # the price signal: a channel like a disturbance's
//! # signal = { kind = "sine", amplitude = 0.1, frequency = 0.05, offset = 0.3 }
//! # noise_std = 0.02               # forecast error (the forecast is the signal)
//! # price_forecast = "deterministic"  # deterministic | perfect | hold_last
//!
//! [disturbance]
//! seed = 1
//! [[disturbance.channels]]
//! noise_std = 0.1
//! signal = { kind = "sine", amplitude = 0.1, frequency = 0.1 }
//! # csv = { path = "nu.csv", column = 0 }   # a recorded series instead of `signal`
//! # signal = { kind = "sum", parts = [       # several parts added up (at most 4 sums
//! #   { kind = "sine", amplitude = 0.1, frequency = 0.1 },   # deep, 64 parts in all;
//! #   { kind = "step", at = 150, before = 0.0, after = 0.2 } ] }  # no `csv` part: give
//! #                                          # a recorded part as kind = "series")
//!
//! [forecast]
//! model = "deterministic"          # deterministic | perfect | hold_last
//!
//! [output]
//! dir = "out"
//!
//! # [faults]                       # injected faults (examples/scenarios/faults/)
//! # disturbance_beyond_v = false   # accept a deterministic nu_k outside V as a fault
//! # [faults.measurement]
//! # noise_std = [0.01, 0.01]       # the controller sees x_k + noise
//! # dropout = 0.02                 # probability a measurement is lost (NaN)
//! # [faults.forecast]
//! # scale = 1.5                    # nu_hat_i <- scale nu_hat_i + bias  (i >= 1)
//! # bias = [0.05]
//! # dropout = 0.1                  # probability the forecast is lost (measurement held)
//! # [faults.plant.lotka_volterra]  # plant-model mismatch: the simulated plant's
//! # alpha = 1.05                   # parameters that differ from [plant.<kind>]
//! ```
//!
//! Every table denies unknown keys. Errors carry the file, line and column of the
//! offending key ([`SimError::Parse`]); values that parse but cannot work are
//! [`SimError::Invalid`] / [`SimError::Dimension`] naming the dotted key.

mod faults;
mod keys;
mod parse;
mod plant;
mod resolve;
mod sections;
pub mod series;
mod validate;

use std::path::{Path, PathBuf};

use ctmpc_model::{Cstr, LotkaVolterra, ModelError, QuadrupleTank, Signal};
use nalgebra::SVector;
use serde::{Deserialize, Serialize};

pub use faults::{
    true_plant, ForecastFaults, MeasurementFaults, ParameterChange, PlantFaults, PlantMismatch,
};
use parse::parse_error;
pub use plant::{Dimensions, PlantKind, PlantPair, PlantRunner, TruePlant, EQUATION_SHAPES};
pub use resolve::{ReferenceGen, SignalFn};
pub use sections::{
    Auto, BetaChoice, ChannelSection, ControllerKind, ControllerSection, CostKind, CostSection,
    DisturbanceSection, FaultsSection, ForecastSection, InitialSection, MetricSection,
    OutputSection, PlantSection, RecordMode, ReferenceSection, TerminalKey, STREAM_ABOVE,
};

use crate::SimError;

/// A whole scenario file.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Scenario {
    /// A short name, used in file names and reports.
    pub name: String,
    /// A one-line description (optional).
    #[serde(default)]
    pub description: String,
    /// The number of closed-loop steps `T`.
    pub steps: usize,
    /// The plant and its parameters.
    pub plant: PlantSection,
    /// The plant's initial state.
    pub initial: InitialSection,
    /// The reference trajectory.
    pub reference: ReferenceSection,
    /// The contraction metric: synthesis settings or a file.
    #[serde(default)]
    pub metric: MetricSection,
    /// The controller.
    pub controller: ControllerSection,
    /// The stage cost of the MPC controllers and the economic figure of the reports.
    #[serde(default)]
    pub cost: CostSection,
    /// The actual exogenous input acting on the plant.
    pub disturbance: DisturbanceSection,
    /// How the controller's forecast is formed.
    #[serde(default)]
    pub forecast: ForecastSection,
    /// What is written where.
    #[serde(default)]
    pub output: OutputSection,
    /// Faults injected into the closed loop (default none).
    #[serde(default)]
    pub faults: FaultsSection,
    /// The folder of the scenario file (relative paths in it are resolved from here).
    /// Not read from the file.
    #[serde(skip)]
    pub base_dir: PathBuf,
}

/// The longest run a scenario may ask for (`steps`): its CSV and JSON files take about
/// 1 kB a step (the memory of a run does not grow with `T`, see [`RecordMode`]).
pub const MAX_STEPS: usize = 1_000_000;

/// The longest scenario `name` (in bytes) a scenario file may give: it names the output
/// files (`{name}_{kind}.interrupted_states.png`, written under a temporary name
/// `.ctmpc-{pid}.part.` longer still), which must fit the usual 255-byte limit of a file
/// name.
pub const MAX_NAME_LEN: usize = 128;

impl Scenario {
    /// Read and validate a scenario file; relative paths inside it are resolved from the
    /// file's folder.
    ///
    /// # Errors
    /// [`SimError::Io`] for a missing file, [`SimError::Parse`] naming line and key for
    /// malformed TOML, unknown keys or wrong types, and the errors of
    /// [`Scenario::validate`].
    pub fn load(path: &Path) -> Result<Self, SimError> {
        let text = std::fs::read_to_string(path).map_err(|e| SimError::io("read", path, e))?;
        let base = path.parent().map(Path::to_path_buf).unwrap_or_default();
        Self::parse(&text, &path.display().to_string(), &base)
    }

    /// Parse and validate a scenario from TOML text. `origin` names it in messages,
    /// `base_dir` resolves relative paths.
    ///
    /// # Errors
    /// As [`Scenario::load`].
    pub fn parse(text: &str, origin: &str, base_dir: &Path) -> Result<Self, SimError> {
        let mut s: Scenario =
            keys::from_str(text).map_err(|(key, e)| parse_error(text, origin, &key, &e))?;
        s.base_dir = base_dir.to_path_buf();
        s.validate()?;
        Ok(s)
    }

    /// The Lotka-Volterra plant of a `plant.kind = "lotka_volterra"` scenario, with its
    /// parameters checked.
    ///
    /// # Errors
    /// [`SimError::Invalid`] for another plant kind, [`SimError::Model`] for invalid
    /// parameters.
    pub fn lotka_volterra(&self) -> Result<LotkaVolterra, SimError> {
        self.expect_kind(PlantKind::LotkaVolterra)?;
        let p = self.plant.lotka_volterra.unwrap_or_default();
        p.validate()?;
        Ok(p)
    }

    /// The CSTR of a `plant.kind = "cstr"` scenario, with its parameters checked.
    ///
    /// # Errors
    /// As [`Scenario::lotka_volterra`].
    pub fn cstr(&self) -> Result<Cstr, SimError> {
        self.expect_kind(PlantKind::Cstr)?;
        let p = self.plant.cstr.unwrap_or_default();
        p.validate()?;
        Ok(p)
    }

    /// The quadruple-tank process of a `plant.kind = "quadruple_tank"` scenario, with its
    /// parameters checked.
    ///
    /// # Errors
    /// As [`Scenario::lotka_volterra`].
    pub fn quadruple_tank(&self) -> Result<QuadrupleTank, SimError> {
        self.expect_kind(PlantKind::QuadrupleTank)?;
        let p = self.plant.quadruple_tank.unwrap_or_default();
        p.validate()?;
        Ok(p)
    }

    pub(crate) fn expect_kind(&self, kind: PlantKind) -> Result<(), SimError> {
        if self.plant.kind == kind {
            Ok(())
        } else {
            Err(SimError::invalid(
                "plant.kind",
                format!("is {:?}, not {kind:?}", self.plant.kind),
            ))
        }
    }

    /// The steps of data a run reads, `T + N` (`steps + controller.horizon`): the
    /// reference, the disturbance and (one more) the price cover them.
    pub fn data_steps(&self) -> usize {
        self.steps + self.controller.horizon
    }

    /// How a run's need of `len` values follows from `T` and `N`, for messages:
    /// `T + N = 200 + 10` for [`Scenario::data_steps`], `T + N + 1 = 200 + 10 + 1` for the
    /// price (read at steps `0..=T+N`), else `len` itself.
    pub fn steps_formula(&self, len: usize) -> String {
        let (t, n) = (self.steps, self.controller.horizon);
        if len == t + n {
            format!("T + N = {t} + {n}: steps 0..T+N-1")
        } else if len == t + n + 1 {
            format!("T + N + 1 = {t} + {n} + 1: steps 0..=T+N")
        } else {
            format!("{len} steps")
        }
    }

    /// The files of a run of controller `kind` are `{output.dir}/{prefix}.csv`, `.json`,
    /// `_states.svg`, ...: the prefix is `{name}_{kind}`.
    pub fn run_prefix(&self, kind: ControllerKind) -> String {
        format!("{}_{}", self.name, kind.as_str())
    }

    /// The plant's initial state `x_0`.
    ///
    /// # Errors
    /// [`SimError::Dimension`] for a wrong length.
    pub fn initial_state<const N: usize>(&self) -> Result<SVector<f64, N>, SimError> {
        vector_of("initial.state", &self.initial.state)
    }
}

/// A signal's error under the dotted `key` of the signal: an invalid part of a `sum` is
/// named by its path (`disturbance.channels[0].signal.parts[1]`).
pub(crate) fn signal_error(key: &str, e: ModelError) -> SimError {
    match e {
        ModelError::InvalidSignal { path, reason } => {
            SimError::invalid(format!("{key}{path}"), reason)
        }
        other => SimError::invalid(key, other.to_string()),
    }
}

/// Require `signal` to be defined for `len` steps: each recorded series in it, also
/// inside a `sum`, must hold `len` values ([`SimError::TooShort`] naming `what`).
pub(crate) fn covers(
    signal: &Signal,
    len: usize,
    formula: &str,
    what: impl FnOnce() -> String,
) -> Result<(), SimError> {
    match signal.defined_steps() {
        Some(got) if got < len => Err(SimError::TooShort {
            what: what(),
            needed: len,
            formula: formula.to_string(),
            got,
        }),
        _ => Ok(()),
    }
}

pub(crate) fn dim(key: &str, expected: usize, got: usize) -> Result<(), SimError> {
    if expected == got {
        Ok(())
    } else {
        Err(SimError::Dimension {
            key: key.to_string(),
            expected,
            got,
        })
    }
}

pub(crate) fn vector_of<const D: usize>(key: &str, v: &[f64]) -> Result<SVector<f64, D>, SimError> {
    if v.len() == D {
        Ok(SVector::<f64, D>::from_column_slice(v))
    } else {
        Err(SimError::Dimension {
            key: key.to_string(),
            expected: D,
            got: v.len(),
        })
    }
}
