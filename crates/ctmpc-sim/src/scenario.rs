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

use std::path::{Path, PathBuf};

use ctmpc_geodesic::GeodesicSettings;
use ctmpc_metric::{Objective, SynthesisSettings};
use ctmpc_model::{
    Channel, Cstr, Disturbance, ForecastModel, LotkaVolterra, ModelError, Plant, QuadrupleTank,
    Realisation, Signal, Trajectory, TrajectoryGen,
};
use ctmpc_mpc::{EconomicCost, ForecastUse, MpcError, MpcSettings, QpSettings, SqpSettings};
use nalgebra::SVector;
use serde::{Deserialize, Serialize};

use crate::faults::PlantFaults;
use crate::inject::{ForecastFaults, MeasurementFaults};
use crate::series::CsvSource;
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

/// Which plant model.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum PlantKind {
    /// The paper's Lotka-Volterra model ([`LotkaVolterra`]).
    LotkaVolterra,
    /// The non-isothermal CSTR ([`Cstr`]).
    Cstr,
    /// The quadruple-tank process ([`QuadrupleTank`], 4 states, 2 inputs).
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

/// `[plant]`: the kind and, in a sub-table named after the kind, its parameters.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct PlantSection {
    /// Which model.
    pub kind: PlantKind,
    /// Parameters when `kind = "lotka_volterra"` (defaults: the paper's).
    #[serde(default)]
    pub lotka_volterra: Option<LotkaVolterra>,
    /// Parameters when `kind = "cstr"` (defaults: the textbook CSTR).
    #[serde(default)]
    pub cstr: Option<Cstr>,
    /// Parameters when `kind = "quadruple_tank"` (defaults: Johansson's P- setting).
    #[serde(default)]
    pub quadruple_tank: Option<QuadrupleTank>,
}

/// `[initial]`: the plant's initial state `x_0`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct InitialSection {
    /// `x_0`.
    pub state: Vec<f64>,
}

/// `[reference]`: a feasible reference generated from `x*_0` under `u*_k`, `nu*_k`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ReferenceSection {
    /// `x*_0`.
    pub start: Vec<f64>,
    /// `u*_k`, one signal per input (default: all zero, the paper's).
    #[serde(default)]
    pub input: Vec<Signal>,
    /// `nu*_k`, one signal per exogenous input (default: all zero, the paper's).
    #[serde(default)]
    pub exogenous: Vec<Signal>,
    /// Require the reference to stay in the plant's boxes (default `true`).
    #[serde(default = "yes")]
    pub require_box: bool,
}

fn yes() -> bool {
    true
}

/// `[metric]`: where the contraction metric comes from.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct MetricSection {
    /// The contraction rate `beta` in `(0, 1]` (0.1 in the paper). It overrides `beta` of
    /// the synthesis settings (set it here only).
    #[serde(default = "default_beta")]
    pub beta: f64,
    /// A metric JSON file (written by `ctmpc synthesize`); when given, no synthesis runs.
    /// A relative path is taken relative to the scenario file's folder.
    #[serde(default)]
    pub file: Option<PathBuf>,
    /// Accept a metric file that carries no valid proof (default `false`: such a file is
    /// refused). Named so that nobody takes the result for proven.
    #[serde(default)]
    pub allow_unproven: bool,
    /// Use the L2-gain objective of Cor. dd_synth (eq. LMI_dd, minimise `alpha`) instead
    /// of the condition number `w_hi / w_lo` (default `false`).
    #[serde(default)]
    pub l2_gain: bool,
    /// Synthesis settings of the metric layer (`ctmpc_metric::SynthesisSettings`; every
    /// key optional, unknown keys are errors). Default: the tuned Lotka-Volterra preset
    /// for that plant, the metric layer's defaults otherwise.
    #[serde(default)]
    pub synthesis: Option<SynthesisSettings>,
}

fn default_beta() -> f64 {
    0.1
}

impl Default for MetricSection {
    fn default() -> Self {
        Self {
            beta: default_beta(),
            file: None,
            allow_unproven: false,
            l2_gain: false,
            synthesis: None,
        }
    }
}

impl MetricSection {
    /// The synthesis settings for a plant kind: `synthesis` or the preset, with `beta`
    /// and the objective from this section.
    pub fn settings(&self, kind: PlantKind) -> SynthesisSettings {
        let mut s = match (&self.synthesis, kind) {
            (Some(s), _) => s.clone(),
            (None, PlantKind::LotkaVolterra) => SynthesisSettings::lotka_volterra(),
            (None, PlantKind::Cstr) => SynthesisSettings::default(),
            (None, PlantKind::QuadrupleTank) => SynthesisSettings::quadruple_tank(),
        };
        s.beta = self.beta;
        if self.l2_gain && !matches!(s.objective, Objective::L2Gain { .. }) {
            s = s.with_l2_gain();
        }
        s
    }
}

/// Which controller.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum ControllerKind {
    /// The paper's contraction-constrained MPC with forecasts (eqs. EMPCini, cc_predH).
    Ccmpc,
    /// CCMPC with the forecast replaced by holding the measured `nu_k` over the horizon.
    CcmpcHold,
    /// CCMPC with the economic band of `controller.band` / `band_fraction`:
    /// `d(x_hat_{i+1}, x*_{i+1}) <= max((1-beta)^{(i+1)/2} d_0, rho)` (beyond the paper).
    CcmpcBand,
    /// Economic MPC without the contraction constraint.
    Empc,
    /// The contracting feedback (eq. pre ctl int) with feedforward compensation
    /// `u* := u* - nu_k` (least squares in general).
    FeedbackFf,
    /// Open loop: the reference's input `u*_k` (`u = 0` in the paper's example).
    OpenLoop,
}

impl ControllerKind {
    /// All kinds, in the order of the comparison table.
    pub const ALL: [ControllerKind; 6] = [
        ControllerKind::OpenLoop,
        ControllerKind::FeedbackFf,
        ControllerKind::Ccmpc,
        ControllerKind::CcmpcBand,
        ControllerKind::CcmpcHold,
        ControllerKind::Empc,
    ];

    /// The name used in files and tables.
    pub fn as_str(self) -> &'static str {
        match self {
            ControllerKind::Ccmpc => "ccmpc",
            ControllerKind::CcmpcHold => "ccmpc_hold",
            ControllerKind::CcmpcBand => "ccmpc_band",
            ControllerKind::Empc => "empc",
            ControllerKind::FeedbackFf => "feedback_ff",
            ControllerKind::OpenLoop => "open_loop",
        }
    }

    /// A human description for tables.
    pub fn describe(self) -> &'static str {
        match self {
            ControllerKind::Ccmpc => "CCMPC with forecasts (paper)",
            ControllerKind::CcmpcHold => "CCMPC holding nu_k",
            ControllerKind::CcmpcBand => "CCMPC with the economic band",
            ControllerKind::Empc => "economic MPC, no contraction constraint",
            ControllerKind::FeedbackFf => "contracting feedback + feedforward",
            ControllerKind::OpenLoop => "open loop u = u*_k",
        }
    }

    /// Whether the controller needs a contraction metric.
    pub fn needs_metric(self) -> bool {
        !matches!(self, ControllerKind::OpenLoop | ControllerKind::Empc)
    }
}

/// `[controller]`: the controller and its settings.
///
/// Besides `kind` and `saturate`, the keys are the fields of the MPC layer's
/// [`MpcSettings`] (`tolerance` is its `kkt_tolerance`), with its defaults, mapped onto it
/// by [`ControllerSection::mpc_settings`] and checked by its one validation
/// ([`MpcSettings::validate`]); `contraction` and `forecast_use` follow from `kind`. The
/// distance the reports and theory checks measure keeps the default geodesic settings.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ControllerSection {
    /// Which controller.
    pub kind: ControllerKind,
    /// Saturate the feedback controller's input to the input box (default `true`).
    #[serde(default = "yes")]
    pub saturate: bool,
    /// The prediction horizon `N` (5 in the paper); [`MpcSettings::horizon`].
    #[serde(default = "defaults::horizon")]
    pub horizon: usize,
    /// The NLP's KKT tolerance (default `1e-6`); [`MpcSettings::kkt_tolerance`].
    #[serde(default = "defaults::tolerance", alias = "kkt_tolerance")]
    pub tolerance: f64,
    /// The NLP's iteration cap per step (default 25); [`MpcSettings::max_iterations`].
    #[serde(default = "defaults::max_iterations")]
    pub max_iterations: usize,
    /// Wall-clock budget of one MPC step in seconds (default 0.05 s); past it the step
    /// falls back to the contracting feedback. [`MpcSettings::time_budget`].
    #[serde(default = "defaults::time_budget")]
    pub time_budget: Option<f64>,
    /// The on-reference floor of `E_0` (default `1e-8`); [`MpcSettings::e0_floor`].
    #[serde(default = "defaults::e0_floor")]
    pub e0_floor: f64,
    /// Verify the contraction constraints at the applied input by fresh geodesic solves
    /// (default `true`); [`MpcSettings::verify`].
    #[serde(default = "yes")]
    pub verify: bool,
    /// The contraction rate of eq. cc_predH (default: the metric's);
    /// [`MpcSettings::beta`].
    #[serde(default)]
    pub beta: Option<f64>,
    /// Impose the linearised state box (default `true`);
    /// [`MpcSettings::state_constraints`].
    #[serde(default = "yes")]
    pub state_constraints: bool,
    /// The economic band `rho`, a Riemannian radius (default 0: the paper's constraint);
    /// [`MpcSettings::band`]. At most one of `band` and `band_fraction`.
    #[serde(default)]
    pub band: f64,
    /// The economic band as a fraction of the state box's metric diameter (the largest
    /// Riemannian distance between opposite corners of the box), in `(0, 1]`.
    #[serde(default)]
    pub band_fraction: Option<f64>,
    /// `[controller.sqp]`: the SQP's constants ([`ctmpc_mpc::SqpSettings`]).
    #[serde(default)]
    pub sqp: SqpSettings,
    /// `[controller.qp]`: the QP solver's constants ([`ctmpc_mpc::QpSettings`]).
    #[serde(default)]
    pub qp: QpSettings,
    /// `[controller.geodesic]`: the controllers' geodesic solver (`degree`, `nodes`,
    /// tolerances, ...; every key optional, default the geodesic layer's).
    #[serde(default)]
    pub geodesic: GeodesicSettings,
    /// Stop the run at the first fault the controller cannot handle itself (a state
    /// outside the metric's domain, a NaN measurement, a failed solve) instead of keeping
    /// control ([`ctmpc_mpc::KeepControl`]); the command-line flag `--strict` sets it.
    /// Default `false`.
    #[serde(default)]
    pub strict: bool,
}

/// The defaults of `[controller]`: the MPC layer's.
mod defaults {
    use ctmpc_mpc::MpcSettings;

    pub(super) fn horizon() -> usize {
        MpcSettings::default().horizon
    }
    pub(super) fn tolerance() -> f64 {
        MpcSettings::default().kkt_tolerance
    }
    pub(super) fn max_iterations() -> usize {
        MpcSettings::default().max_iterations
    }
    pub(super) fn time_budget() -> Option<f64> {
        MpcSettings::default().time_budget
    }
    pub(super) fn e0_floor() -> f64 {
        MpcSettings::default().e0_floor
    }
}

impl ControllerSection {
    /// Whether the scenario gives an economic band (`band > 0` or `band_fraction`).
    pub fn has_band(&self) -> bool {
        self.band > 0.0 || self.band_fraction.is_some()
    }

    /// The MPC settings for a controller kind: this section's values, with
    /// `contraction`, `forecast_use` and `band` as the kind says (only `ccmpc_band` has
    /// the band; a `band_fraction` is resolved by [`crate::Prepared::band`]). (A struct literal without
    /// defaults: a new MPC setting must be mapped here.)
    pub fn mpc_settings(&self, kind: ControllerKind) -> MpcSettings {
        MpcSettings {
            horizon: self.horizon,
            beta: self.beta,
            contraction: kind != ControllerKind::Empc,
            state_constraints: self.state_constraints,
            forecast_use: if kind == ControllerKind::CcmpcHold {
                ForecastUse::HoldMeasurement
            } else {
                ForecastUse::Forecast
            },
            kkt_tolerance: self.tolerance,
            max_iterations: self.max_iterations,
            time_budget: self.time_budget,
            e0_floor: self.e0_floor,
            verify: self.verify,
            band: if kind == ControllerKind::CcmpcBand {
                self.band
            } else {
                0.0
            },
            sqp: self.sqp,
            qp: self.qp,
            geodesic: self.geodesic,
        }
    }
}

/// `[faults]`: faults injected into the closed loop, to see the keep-control policy at
/// work (docs/design.md, "Keeping control"). Every part is optional.
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct FaultsSection {
    /// `[faults.plant.<kind>]`: plant-model mismatch, the simulated plant's parameters
    /// that differ from the controllers' model ([`crate::faults`]).
    #[serde(default)]
    pub plant: PlantFaults,
    /// `[faults.measurement]`: measurement noise on the state and lost measurements.
    #[serde(default)]
    pub measurement: Option<MeasurementFaults>,
    /// `[faults.forecast]`: a scaled, biased or lost forecast.
    #[serde(default)]
    pub forecast: Option<ForecastFaults>,
    /// Accept a disturbance whose deterministic part leaves the exogenous box `V` (where
    /// the metric is proven): such steps are then faults ([`ctmpc_mpc::Fault::Disturbance`])
    /// instead of a refused scenario. Default `false`.
    #[serde(default)]
    pub disturbance_beyond_v: bool,
}

/// `[disturbance]`: the actual exogenous input `nu_k`, one channel per exogenous input.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct DisturbanceSection {
    /// Seed of the Gaussian noise (ChaCha8).
    #[serde(default)]
    pub seed: u64,
    /// One channel per exogenous input.
    pub channels: Vec<ChannelSection>,
}

/// One channel: a deterministic `signal` or a recorded `csv` series, plus Gaussian noise.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ChannelSection {
    /// The deterministic part (a [`Signal`]); exactly one of `signal` and `csv`.
    #[serde(default)]
    pub signal: Option<Signal>,
    /// A recorded series from a CSV file, as the deterministic part.
    #[serde(default)]
    pub csv: Option<CsvSource>,
    /// Standard deviation of the additive Gaussian noise `w_k` (0.1 in the paper).
    #[serde(default)]
    pub noise_std: f64,
}

impl ChannelSection {
    /// Check that exactly one of `signal`/`csv` is given, with finite parameters, and a
    /// finite nonnegative noise level; `key` names the channel in the errors.
    fn validate(&self, key: &str) -> Result<(), SimError> {
        match (&self.signal, &self.csv) {
            (Some(s), None) => s
                .validate()
                .map_err(|e| signal_error(&format!("{key}.signal"), e))?,
            (None, Some(_)) => {}
            (Some(_), Some(_)) => {
                return Err(SimError::invalid(
                    key,
                    "has both `signal` and `csv`; give exactly one",
                ))
            }
            (None, None) => {
                return Err(SimError::invalid(
                    key,
                    "has neither `signal` nor `csv`; give exactly one",
                ))
            }
        }
        if !(self.noise_std.is_finite() && self.noise_std >= 0.0) {
            return Err(SimError::invalid(
                format!("{key}.noise_std"),
                format!("= {} must be finite and non-negative", self.noise_std),
            ));
        }
        Ok(())
    }

    /// The channel with a recorded series read from its CSV file (relative to `base`).
    fn channel(&self, key: &str, base: &Path) -> Result<Channel, SimError> {
        let signal = match (&self.signal, &self.csv) {
            (Some(s), _) => s.clone(),
            (None, Some(csv)) => Signal::Series {
                values: csv.read(base)?,
            },
            (None, None) => {
                return Err(SimError::invalid(key, "has neither `signal` nor `csv`"));
            }
        };
        Ok(Channel {
            signal,
            noise_std: self.noise_std,
        })
    }
}

/// Which stage cost the MPC controllers minimise (`[cost] kind`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum CostKind {
    /// The paper's `w |u|^2` (`input_energy`, default `w = 1`).
    #[default]
    InputEnergy,
    /// Weighted deviations from the reference: `sum q (x - x*)^2 + sum r (u - u*)^2`,
    /// terminal `sum qN (x_N - x*_N)^2` (default `qN = q`).
    Tracking,
    /// A price-weighted amount `price_k (c^T u + d^T x + e)` with a forecast price, plus
    /// optional tracking weights and input energy as regularisation.
    Economic,
}

/// `[cost]`: the stage cost `l(x, u, theta_i)` of the MPC controllers (eq. EMPCini,
/// [`ctmpc_mpc::EconomicCost`]) and, for `economic`, the price signal `theta` with its
/// forecast model. The reports show every controller's realised cost: for `economic` the
/// money `sum_k price_k (c^T u_k + d^T x_k + e)` in `units`, otherwise `sum_k l`.
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct CostSection {
    /// Which cost.
    #[serde(default)]
    pub kind: CostKind,
    /// `w`, the weight of `|u|^2` (default 1 for `input_energy`, 0 otherwise).
    #[serde(default)]
    pub input_energy: Option<f64>,
    /// `q`, one weight per state (default 0).
    #[serde(default)]
    pub state_weights: Option<Vec<f64>>,
    /// `r`, one weight per input (default 0); `u*` is the controller's feedforward.
    #[serde(default)]
    pub input_weights: Option<Vec<f64>>,
    /// `qN`, the terminal weights (default `q`).
    #[serde(default)]
    pub terminal_weights: Option<Vec<f64>>,
    /// `c`, the priced amount per unit input (economic).
    #[serde(default)]
    pub price_input: Option<Vec<f64>>,
    /// `d`, the priced amount per unit state (economic).
    #[serde(default)]
    pub price_state: Option<Vec<f64>>,
    /// `e`, the priced amount per step (economic).
    #[serde(default)]
    pub price_constant: f64,
    /// The unit of price times amount (economic; default `"cost units"`).
    #[serde(default)]
    pub units: Option<String>,
    /// The price signal (economic): a deterministic signal or a CSV series plus noise;
    /// the noise is the forecast error of the `deterministic` forecast.
    #[serde(default)]
    pub price: Option<ChannelSection>,
    /// How the controllers' price forecast is formed (default: the signal without its
    /// noise).
    #[serde(default)]
    pub price_forecast: ForecastModel,
}

/// The salt that separates the price noise from the disturbance noise of the same seed.
const PRICE_SEED_SALT: u64 = 0x7072_6963_655f_6e6f;

impl CostSection {
    /// What the reports call the realised cost: the unit for `economic`, else a formula.
    pub fn label(&self) -> String {
        match self.kind {
            CostKind::InputEnergy => "sum_k w |u_k|^2".into(),
            CostKind::Tracking => "sum_k l(x_k, u_k)".into(),
            CostKind::Economic => self.units.clone().unwrap_or_else(|| "cost units".into()),
        }
    }

    /// Check the keys against the kind (dimensions are checked by [`Scenario::cost`]).
    fn validate(&self) -> Result<(), SimError> {
        let present = |v: &Option<Vec<f64>>| v.is_some();
        let tracking_keys = [
            ("cost.state_weights", present(&self.state_weights)),
            ("cost.input_weights", present(&self.input_weights)),
            ("cost.terminal_weights", present(&self.terminal_weights)),
        ];
        let price_keys = [
            ("cost.price_input", present(&self.price_input)),
            ("cost.price_state", present(&self.price_state)),
            ("cost.price_constant", self.price_constant != 0.0),
            ("cost.price", self.price.is_some()),
            ("cost.units", self.units.is_some()),
        ];
        let kind = match self.kind {
            CostKind::InputEnergy => "input_energy",
            CostKind::Tracking => "tracking",
            CostKind::Economic => "economic",
        };
        let refuse = |key: &str| {
            Err(SimError::invalid(
                key,
                format!(
                    "is not a key of the `{kind}` cost; remove it or set cost.kind = \"economic\""
                ),
            ))
        };
        if self.kind == CostKind::InputEnergy {
            if let Some((k, _)) = tracking_keys.iter().find(|(_, p)| *p) {
                return refuse(k);
            }
        }
        if self.kind != CostKind::Economic {
            if let Some((k, _)) = price_keys.iter().find(|(_, p)| *p) {
                return refuse(k);
            }
            if self.price_forecast != ForecastModel::default() {
                return refuse("cost.price_forecast");
            }
        } else {
            let Some(price) = &self.price else {
                return Err(SimError::invalid(
                    "cost.price",
                    "is missing: an economic cost needs a price signal ([cost.price] with `signal` or `csv`)",
                ));
            };
            price.validate("cost.price")?;
            let nonzero =
                |v: &Option<Vec<f64>>| v.as_ref().is_some_and(|v| v.iter().any(|x| *x != 0.0));
            if !(nonzero(&self.price_input)
                || nonzero(&self.price_state)
                || self.price_constant != 0.0)
            {
                return Err(SimError::invalid(
                    "cost.price_input",
                    "an economic cost needs a priced amount: give a non-zero `price_input`, `price_state` or `price_constant`",
                ));
            }
        }
        Ok(())
    }
}
/// `[forecast]`: how the controller's forecast is formed.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ForecastSection {
    /// The forecast model (default: the deterministic part, the paper's).
    #[serde(default)]
    pub model: ForecastModel,
}

/// `[output]`: what is written.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct OutputSection {
    /// Output folder (default `out`; the command line's `--out` wins).
    #[serde(default = "default_out")]
    pub dir: PathBuf,
    /// Write the run as CSV (default `true`).
    #[serde(default = "yes")]
    pub csv: bool,
    /// Write the run as JSON (default `true`).
    #[serde(default = "yes")]
    pub json: bool,
    /// Write SVG plots (default `true`).
    #[serde(default = "yes")]
    pub svg: bool,
    /// Write PNG plots (default `true`).
    #[serde(default = "yes")]
    pub png: bool,
    /// Where the record of the run whose files are written goes (default `"auto"`).
    #[serde(default)]
    pub record: RecordMode,
}

/// `output.record`: whether the record of a run is held in memory until the files are
/// written, or streamed to them as the run goes ([`crate::stream::StreamSink`]).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum RecordMode {
    /// Stream runs of more than [`crate::stream::STREAM_ABOVE`] steps, hold shorter ones.
    #[default]
    Auto,
    /// Hold the whole record in memory (about 200 bytes a step and `H` forecast values).
    Memory,
    /// Stream it: CSV and JSON written during the run, the plots drawn from a bounded
    /// selection of the steps ([`crate::stream::Thinned`]); memory does not grow with
    /// the record.
    Stream,
}

impl RecordMode {
    /// Whether a run of `steps` steps is streamed.
    pub fn streams(self, steps: usize) -> bool {
        match self {
            Self::Auto => steps > crate::stream::STREAM_ABOVE,
            Self::Memory => false,
            Self::Stream => true,
        }
    }
}

fn default_out() -> PathBuf {
    PathBuf::from("out")
}

impl Default for OutputSection {
    fn default() -> Self {
        Self {
            dir: default_out(),
            csv: true,
            json: true,
            svg: true,
            png: true,
            record: RecordMode::Auto,
        }
    }
}

/// 1-based line and column of a byte offset in `text`.
fn line_col(text: &str, offset: usize) -> (usize, usize) {
    let offset = offset.min(text.len());
    let before = text.get(..offset).unwrap_or(text);
    let line = before.matches('\n').count() + 1;
    let col = before.rfind('\n').map_or(offset, |p| offset - p - 1) + 1;
    (line, col)
}

/// Turn a TOML error at the dotted `key` into [`SimError::Parse`] with the line of the
/// key, in the words of [`crate::keys::phrase`]. For errors found inside a buffered
/// (tagged) table, the reader only knows the table's span; when the message names the key
/// (`unknown field `x``), the key's own line within that span is found and reported
/// instead.
fn parse_error(text: &str, path: &str, key: &str, err: &toml::de::Error) -> SimError {
    let message = err.message().trim().replace('\n', "; ");
    let (mut start, end) = err.span().map_or((0, 0), |s| (s.start, s.end));
    if let Some(key) = message
        .strip_prefix("unknown field `")
        .and_then(|r| r.split('`').next())
    {
        if let Some(region) = text.get(start..end.min(text.len())) {
            let mut offset = 0;
            for l in region.split_inclusive('\n') {
                if let Some(pos) = find_key(l, key) {
                    start += offset + pos;
                    break;
                }
                offset += l.len();
            }
        }
    }
    let (line, column) = line_col(text, start);
    // The reader has no words for some faults (a control character in a comment).
    let message = if message.is_empty() {
        crate::keys::unexpected(text, start)
    } else {
        message
    };
    // Errors of the reader itself come without a serde path: read the key from the text.
    let serde_level = [
        "missing field",
        "unknown field",
        "unknown variant",
        "duplicate",
    ]
    .iter()
    .any(|p| message.starts_with(p));
    let found;
    let key = if key.is_empty() && !serde_level {
        found = crate::keys::key_at(text, start).unwrap_or_default();
        found.as_str()
    } else {
        key
    };
    SimError::Parse {
        path: path.to_string(),
        line,
        column,
        message: crate::keys::phrase(key, &message),
    }
}

/// The byte position of `key` used as a key (`key = ...`, also inside an inline table) in
/// one line, if any.
fn find_key(line: &str, key: &str) -> Option<usize> {
    if line.trim_start().starts_with('#') || key.is_empty() {
        return None;
    }
    let mut from = 0;
    while let Some(rel) = line.get(from..).and_then(|l| l.find(key)) {
        let pos = from + rel;
        let before_ok = line[..pos]
            .chars()
            .next_back()
            .is_none_or(|c| c.is_whitespace() || c == '{' || c == ',' || c == '.');
        let after_ok = line[pos + key.len()..].trim_start().starts_with('=');
        if before_ok && after_ok {
            return Some(pos);
        }
        from = pos + key.len();
    }
    None
}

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
            crate::keys::from_str(text).map_err(|(key, e)| parse_error(text, origin, &key, &e))?;
        s.base_dir = base_dir.to_path_buf();
        s.validate()?;
        Ok(s)
    }

    /// Check every value that parsed but may not work: positive `steps` and `horizon`,
    /// `beta` in `(0, 1]`, dimensions of the states and of the signal lists, plant
    /// parameters, the true plant of `[faults.plant]` ([`crate::faults::true_plant`]),
    /// exactly one of `signal`/`csv` per channel, finite noise levels.
    /// Recorded series are read and checked for length in [`Scenario::realise`].
    ///
    /// # Errors
    /// [`SimError::Invalid`] or [`SimError::Dimension`] naming the key,
    /// [`SimError::Model`] for invalid plant parameters.
    pub fn validate(&self) -> Result<(), SimError> {
        if self.steps == 0 {
            return Err(SimError::invalid("steps", "must be at least 1"));
        }
        if self.steps > MAX_STEPS {
            return Err(SimError::invalid(
                "steps",
                format!(
                    "= {} is more than {MAX_STEPS} (its files would take about 1 kB a step); split the run or shorten T",
                    self.steps
                ),
            ));
        }
        if self.name.trim().is_empty()
            || self
                .name
                .chars()
                .any(|c| !(c.is_ascii_alphanumeric() || c == '_' || c == '-'))
        {
            return Err(SimError::invalid(
                "name",
                format!(
                    "= {:?} must be non-empty and use only letters, digits, `_` and `-` (it names output files)",
                    self.name
                ),
            ));
        }
        let given = [
            (
                PlantKind::LotkaVolterra,
                self.plant.lotka_volterra.is_some(),
            ),
            (PlantKind::Cstr, self.plant.cstr.is_some()),
            (
                PlantKind::QuadrupleTank,
                self.plant.quadruple_tank.is_some(),
            ),
        ];
        for (kind, present) in given {
            if present && kind != self.plant.kind {
                return Err(SimError::invalid(
                    format!("plant.{}", kind.as_str()),
                    format!(
                        "is given but `plant.kind = \"{}\"`; remove it or change the kind",
                        self.plant.kind.as_str()
                    ),
                ));
            }
        }
        // The plant's parameters are checked here, and its dimensions come from its type.
        let (n, m, p) = self.dispatch(Dimensions)?;
        // So is the true plant of a plant-model mismatch.
        self.dispatch(crate::faults::CheckTruePlant)?;
        dim("initial.state", n, self.initial.state.len())?;
        dim("reference.start", n, self.reference.start.len())?;
        if !self.reference.input.is_empty() {
            dim("reference.input", m, self.reference.input.len())?;
        }
        if !self.reference.exogenous.is_empty() {
            dim("reference.exogenous", p, self.reference.exogenous.len())?;
        }
        for (key, v) in [
            ("initial.state", &self.initial.state),
            ("reference.start", &self.reference.start),
        ] {
            if let Some(i) = v.iter().position(|x| !x.is_finite()) {
                return Err(SimError::invalid(
                    format!("{key}[{i}]"),
                    "must be a finite number",
                ));
            }
        }
        for (table, list) in [
            ("reference.input", &self.reference.input),
            ("reference.exogenous", &self.reference.exogenous),
        ] {
            for (i, s) in list.iter().enumerate() {
                s.validate()
                    .map_err(|e| signal_error(&format!("{table}[{i}]"), e))?;
            }
        }
        if !(self.metric.beta >= ctmpc_mpc::MIN_BETA && self.metric.beta <= 1.0) {
            return Err(SimError::invalid(
                "metric.beta",
                format!(
                    "= {} must lie in [1e-6, 1] (the paper uses 0.1; a smaller rate contracts by e only after 2e6 steps)",
                    self.metric.beta
                ),
            ));
        }
        if let Some(syn) = &self.metric.synthesis {
            if syn.beta != self.metric.beta && syn.beta != default_beta() {
                return Err(SimError::invalid(
                    "metric.synthesis.beta",
                    format!(
                        "= {} conflicts with metric.beta = {}; set beta once, in [metric]",
                        syn.beta, self.metric.beta
                    ),
                ));
            }
        }
        self.metric
            .settings(self.plant.kind)
            .validate()
            .map_err(|e| SimError::invalid("metric.synthesis", e.to_string()))?;
        self.controller
            .mpc_settings(self.controller.kind)
            .validate()
            .map_err(|e| match e {
                MpcError::InvalidSettings { name, .. } => {
                    let key = if name == "kkt_tolerance" {
                        "tolerance"
                    } else {
                        name
                    };
                    SimError::invalid(format!("controller.{key}"), e.to_string())
                }
                MpcError::Geodesic(_) => SimError::invalid("controller.geodesic", e.to_string()),
                other => SimError::invalid("controller", other.to_string()),
            })?;
        if let Some(f) = self.controller.band_fraction {
            if self.controller.band != 0.0 {
                return Err(SimError::invalid(
                    "controller.band_fraction",
                    "and controller.band are both given; give the band once",
                ));
            }
            if !(f > 0.0 && f <= 1.0) {
                return Err(SimError::invalid(
                    "controller.band_fraction",
                    format!(
                        "= {f} must lie in (0, 1] (a fraction of the state box's metric diameter)"
                    ),
                ));
            }
        }
        if self.controller.kind == ControllerKind::CcmpcBand && !self.controller.has_band() {
            return Err(SimError::invalid(
                "controller.kind",
                "= \"ccmpc_band\" needs an economic band: give controller.band (a Riemannian radius) or controller.band_fraction",
            ));
        }
        self.cost.validate()?;
        dim("disturbance.channels", p, self.disturbance.channels.len())?;
        for (i, ch) in self.disturbance.channels.iter().enumerate() {
            ch.validate(&format!("disturbance.channels[{i}]"))?;
        }
        Ok(())
    }

    /// The MPC controllers' stage cost for a plant with `N` states and `M` inputs.
    ///
    /// # Errors
    /// [`SimError::Dimension`] for a weight or price list of the wrong length,
    /// [`SimError::Invalid`] for a negative or non-finite weight, a non-finite price
    /// coefficient.
    pub fn cost<const N: usize, const M: usize>(&self) -> Result<EconomicCost<N, M>, SimError> {
        let c = &self.cost;
        let vec_or_zero =
            |key: &str, v: &Option<Vec<f64>>, d: usize| -> Result<Vec<f64>, SimError> {
                match v {
                    Some(v) => {
                        dim(key, d, v.len())?;
                        Ok(v.clone())
                    }
                    None => Ok(vec![0.0; d]),
                }
            };
        let q = vector_of::<N>(
            "cost.state_weights",
            &vec_or_zero("cost.state_weights", &c.state_weights, N)?,
        )?;
        let qn = match &c.terminal_weights {
            Some(v) => vector_of::<N>("cost.terminal_weights", v)?,
            None => q,
        };
        let cost = EconomicCost {
            input_energy: c
                .input_energy
                .unwrap_or(if c.kind == CostKind::InputEnergy {
                    1.0
                } else {
                    0.0
                }),
            state_weights: q,
            input_weights: vector_of::<M>(
                "cost.input_weights",
                &vec_or_zero("cost.input_weights", &c.input_weights, M)?,
            )?,
            terminal_weights: qn,
            price_input: vector_of::<M>(
                "cost.price_input",
                &vec_or_zero("cost.price_input", &c.price_input, M)?,
            )?,
            price_state: vector_of::<N>(
                "cost.price_state",
                &vec_or_zero("cost.price_state", &c.price_state, N)?,
            )?,
            price_constant: c.price_constant,
        };
        cost.validate().map_err(|e| match e {
            MpcError::InvalidSettings { name, .. } => SimError::invalid(name, e.to_string()),
            other => SimError::invalid("cost", other.to_string()),
        })?;
        Ok(cost)
    }

    /// The realised price of an `economic` cost over `len` steps (actual and
    /// deterministic part), its noise seeded by `seed` (default the disturbance's) mixed
    /// with a fixed salt; `None` for a cost without a price.
    ///
    /// # Errors
    /// [`SimError::TooShort`] for a recorded price series shorter than `len`,
    /// [`SimError::Io`] / [`SimError::Csv`] reading it.
    pub fn prices(
        &self,
        len: usize,
        seed: Option<u64>,
    ) -> Result<Option<Realisation<1>>, SimError> {
        self.checked_prices(len, seed)?
            .map(|d| d.realise::<1>(len).map_err(SimError::from))
            .transpose()
    }

    /// The price model of [`Scenario::prices`] as a one-channel disturbance (`None`
    /// without a price), its recorded series checked to cover `len` steps.
    ///
    /// # Errors
    /// As [`Scenario::prices`].
    pub fn checked_prices(
        &self,
        len: usize,
        seed: Option<u64>,
    ) -> Result<Option<Disturbance>, SimError> {
        let Some(ch) = &self.cost.price else {
            return Ok(None);
        };
        let channel = ch.channel("cost.price", &self.base_dir)?;
        covers(&channel.signal, len, || {
            "recorded price series of cost.price".into()
        })?;
        Ok(Some(Disturbance {
            channels: vec![channel],
            seed: seed.unwrap_or(self.disturbance.seed) ^ PRICE_SEED_SALT,
        }))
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

    fn expect_kind(&self, kind: PlantKind) -> Result<(), SimError> {
        if self.plant.kind == kind {
            Ok(())
        } else {
            Err(SimError::invalid(
                "plant.kind",
                format!("is {:?}, not {kind:?}", self.plant.kind),
            ))
        }
    }

    /// Run `runner` with the scenario's plant: the one place that maps a plant kind to a
    /// plant type (and so to its dimensions `N, M, P`). A new plant kind is one arm here
    /// (and one in [`crate::faults::true_plant`], for its plant-model mismatch).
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

    /// The steps of data a run reads, `T + N` (`steps + controller.horizon`): the
    /// reference, the disturbance and (one more) the price cover them.
    pub fn data_steps(&self) -> usize {
        self.steps + self.controller.horizon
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

    /// The reference `x*_0, ..., x*_len` of `plant` (`len` steps; the runner asks for
    /// `T + N`).
    ///
    /// # Errors
    /// [`SimError::Dimension`], [`SimError::Model`] when the reference leaves the plant's
    /// boxes (with `require_box`) or is not finite.
    pub fn reference<Pl, const N: usize, const M: usize, const P: usize>(
        &self,
        plant: &Pl,
        len: usize,
    ) -> Result<Trajectory<N, M, P>, SimError>
    where
        Pl: Plant<N, M, P>,
    {
        let (x0, input, exo) = self.reference_parts::<N, M, P>(len)?;
        Ok(Trajectory::generate(
            plant,
            &x0,
            len,
            input,
            exo,
            self.reference.require_box,
        )?)
    }

    /// The reference of [`Scenario::reference`] step by step (the same states), with the
    /// box checks of `reference.require_box` when `check_boxes`; it is defined for `len`
    /// steps (recorded series are checked for that length).
    ///
    /// # Errors
    /// As [`Scenario::reference`] for its start.
    pub fn reference_gen<'a, Pl, const N: usize, const M: usize, const P: usize>(
        &self,
        plant: &'a Pl,
        len: usize,
        check_boxes: bool,
    ) -> Result<ReferenceGen<'a, Pl, N, M, P>, SimError>
    where
        Pl: Plant<N, M, P>,
    {
        let (x0, input, exo) = self.reference_parts::<N, M, P>(len)?;
        Ok(TrajectoryGen::new(
            plant,
            &x0,
            input,
            exo,
            check_boxes && self.reference.require_box,
        )?)
    }

    /// The reference's start and its input and exogenous sequences, checked to cover `len`
    /// steps.
    fn reference_parts<const N: usize, const M: usize, const P: usize>(
        &self,
        len: usize,
    ) -> Result<(SVector<f64, N>, SignalFn<M>, SignalFn<P>), SimError> {
        let x0 = vector_of("reference.start", &self.reference.start)?;
        let signals = |given: &[Signal], count: usize| -> Vec<Signal> {
            (0..count)
                .map(|i| given.get(i).cloned().unwrap_or(Signal::Zero))
                .collect()
        };
        let input = signals(&self.reference.input, M);
        let exo = signals(&self.reference.exogenous, P);
        for (key, list) in [("reference.input", &input), ("reference.exogenous", &exo)] {
            for s in list {
                covers(s, len, || format!("recorded series `{key}`"))?;
            }
        }
        // Signals are validated and series are long enough: `value` cannot fail here (a
        // NaN would be reported by the reference generator as a non-finite input).
        fn value(s: &Signal, k: usize) -> f64 {
            s.value(k).unwrap_or(f64::NAN)
        }
        Ok((
            x0,
            Box::new(move |k| SVector::<f64, M>::from_fn(|i, _| value(&input[i], k))),
            Box::new(move |k| SVector::<f64, P>::from_fn(|i, _| value(&exo[i], k))),
        ))
    }

    /// The disturbance model with recorded series read from their CSV files.
    ///
    /// # Errors
    /// [`SimError::Io`] / [`SimError::Csv`] for a recorded series.
    pub fn disturbance(&self) -> Result<Disturbance, SimError> {
        let mut channels = Vec::with_capacity(self.disturbance.channels.len());
        for (i, ch) in self.disturbance.channels.iter().enumerate() {
            channels.push(ch.channel(&format!("disturbance.channels[{i}]"), &self.base_dir)?);
        }
        Ok(Disturbance {
            channels,
            seed: self.disturbance.seed,
        })
    }

    /// Realise the disturbance for `len` steps (the runner asks for `T + N`, so that the
    /// last forecast is covered), with the seed replaced by `seed` when given.
    ///
    /// # Errors
    /// [`SimError::TooShort`] when a recorded series (also a part of a `sum`) is shorter
    /// than `len`, and the errors of [`Scenario::disturbance`].
    pub fn realise<const P: usize>(
        &self,
        len: usize,
        seed: Option<u64>,
    ) -> Result<Realisation<P>, SimError> {
        Ok(self.checked_disturbance(len, seed)?.realise::<P>(len)?)
    }

    /// The disturbance model of [`Scenario::realise`] (seed overridden by `seed`), its
    /// recorded series checked to cover `len` steps: draw it with
    /// [`Disturbance::stream`] to read it step by step.
    ///
    /// # Errors
    /// As [`Scenario::realise`].
    pub fn checked_disturbance(
        &self,
        len: usize,
        seed: Option<u64>,
    ) -> Result<Disturbance, SimError> {
        let mut d = self.disturbance()?;
        if let Some(seed) = seed {
            d.seed = seed;
        }
        for (i, ch) in d.channels.iter().enumerate() {
            covers(&ch.signal, len, || {
                format!("recorded series of disturbance.channels[{i}]")
            })?;
        }
        Ok(d)
    }
}

/// A boxed signal sequence of the reference ([`Scenario::reference_gen`]).
pub type SignalFn<const D: usize> = Box<dyn FnMut(usize) -> SVector<f64, D> + Send>;

/// The reference generated step by step ([`Scenario::reference_gen`]).
pub type ReferenceGen<'a, Pl, const N: usize, const M: usize, const P: usize> =
    TrajectoryGen<'a, Pl, SignalFn<M>, SignalFn<P>, N, M, P>;

/// A signal's error under the dotted `key` of the signal: an invalid part of a `sum` is
/// named by its path (`disturbance.channels[0].signal.parts[1]`).
fn signal_error(key: &str, e: ModelError) -> SimError {
    match e {
        ModelError::InvalidSignal { path, reason } => {
            SimError::invalid(format!("{key}{path}"), reason)
        }
        other => SimError::invalid(key, other.to_string()),
    }
}

/// Require `signal` to be defined for `len` steps: each recorded series in it, also
/// inside a `sum`, must hold `len` values ([`SimError::TooShort`] naming `what`).
fn covers(signal: &Signal, len: usize, what: impl FnOnce() -> String) -> Result<(), SimError> {
    match signal.defined_steps() {
        Some(got) if got < len => Err(SimError::TooShort {
            what: what(),
            needed: len,
            got,
        }),
        _ => Ok(()),
    }
}

fn dim(key: &str, expected: usize, got: usize) -> Result<(), SimError> {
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

fn vector_of<const D: usize>(key: &str, v: &[f64]) -> Result<SVector<f64, D>, SimError> {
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
