//! The sections of a scenario file, as they are read (every table denies unknown keys).

use std::path::{Path, PathBuf};

use ctmpc_geodesic::GeodesicSettings;
use ctmpc_metric::{BetaSearch, BetaTarget, Objective, SynthesisSettings};
use ctmpc_model::{
    Channel, Cstr, EquationSpec, ForecastModel, LotkaVolterra, QuadrupleTank, Signal,
};
use ctmpc_mpc::{ForecastUse, MpcSettings, QpSettings, SqpSettings, TerminalCost};
use serde::{Deserialize, Serialize};

use super::faults::{ForecastFaults, MeasurementFaults, PlantFaults};
use super::series::CsvSource;
use super::{signal_error, PlantKind};
use crate::SimError;

/// `[output] record = "auto"` streams runs of more than this many steps.
pub const STREAM_ABOVE: usize = 10_000;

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
    /// The plant's equations when `kind = "equations"` (required then; issue 22 item 1):
    /// every vector of the scenario is ordered as its `states`, `inputs` and `exogenous`.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub equations: Option<EquationSpec>,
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

pub(crate) fn yes() -> bool {
    true
}

/// `[metric] beta`: a fixed contraction rate, or `"max"`: the largest one whose metric is
/// proven (and usable on the reference region), found by a bracketing search
/// ([`ctmpc_metric::synthesize_search`]).
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum BetaChoice {
    /// This `beta` in `(0, 1]`.
    Value(f64),
    /// The largest `beta` that proves; the search starts at the synthesis settings' `beta`.
    Max,
}

impl BetaChoice {
    /// The fixed `beta`, or `None` for `"max"`.
    pub fn value(self) -> Option<f64> {
        match self {
            BetaChoice::Value(b) => Some(b),
            BetaChoice::Max => None,
        }
    }

    /// Read `"max"` or a number (the command line's `--beta`).
    ///
    /// # Errors
    /// A message saying what to give.
    pub fn parse(text: &str) -> Result<Self, String> {
        let t = text.trim();
        if t.eq_ignore_ascii_case("max") {
            return Ok(BetaChoice::Max);
        }
        t.parse::<f64>().map(BetaChoice::Value).map_err(|_| {
            format!("`{t}` is neither a number in (0, 1] nor `max` (the largest beta that proves)")
        })
    }
}

impl PartialEq<f64> for BetaChoice {
    fn eq(&self, other: &f64) -> bool {
        self.value() == Some(*other)
    }
}

impl std::fmt::Display for BetaChoice {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            BetaChoice::Value(b) => write!(f, "{b}"),
            BetaChoice::Max => write!(f, "max"),
        }
    }
}

impl Serialize for BetaChoice {
    fn serialize<S: serde::Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
        match self {
            BetaChoice::Value(b) => s.serialize_f64(*b),
            BetaChoice::Max => s.serialize_str("max"),
        }
    }
}

impl<'de> Deserialize<'de> for BetaChoice {
    fn deserialize<D: serde::Deserializer<'de>>(d: D) -> Result<Self, D::Error> {
        use serde::de::Error;
        match toml::Value::deserialize(d)? {
            toml::Value::Float(b) => Ok(BetaChoice::Value(b)),
            toml::Value::Integer(b) => Ok(BetaChoice::Value(b as f64)),
            toml::Value::String(s) if s == "max" => Ok(BetaChoice::Max),
            other => Err(D::Error::custom(format!(
                "expected a number in (0, 1] or \"max\" (the largest beta that proves), got {other}"
            ))),
        }
    }
}

/// A setting that is either given or `"auto"` (`[metric] w_degree`, `w_states`): with
/// `"auto"` the synthesis tries a ladder of values and keeps the best
/// ([`ctmpc_metric::BetaSearch::w_degree_auto`], [`ctmpc_metric::BetaSearch::w_states_auto`]).
#[derive(Debug, Clone, PartialEq)]
pub enum Auto<T> {
    /// Try the ladder.
    Auto,
    /// This value.
    Fixed(T),
}

impl<T: Serialize> Serialize for Auto<T> {
    fn serialize<S: serde::Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
        match self {
            Auto::Auto => s.serialize_str("auto"),
            Auto::Fixed(v) => v.serialize(s),
        }
    }
}

impl<'de, T: serde::de::DeserializeOwned> Deserialize<'de> for Auto<T> {
    fn deserialize<D: serde::Deserializer<'de>>(d: D) -> Result<Self, D::Error> {
        use serde::de::Error;
        match toml::Value::deserialize(d)? {
            toml::Value::String(s) if s == "auto" => Ok(Auto::Auto),
            toml::Value::String(s) => Err(D::Error::custom(format!(
                "expected \"auto\" or a value, got \"{s}\""
            ))),
            v => T::deserialize(v).map(Auto::Fixed).map_err(|e| {
                D::Error::custom(format!("expected \"auto\" or a value: {}", e.message()))
            }),
        }
    }
}

/// `[metric]`: where the contraction metric comes from.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct MetricSection {
    /// The contraction rate `beta` in `(0, 1]` (0.1 in the paper), or `"max"`: the largest
    /// `beta` whose metric is proven on the whole box (and whose feedback keeps the inputs
    /// in `U` on the reference region, see [`crate::prepare::usable_region`]). A number
    /// overrides `beta` of the synthesis settings (set it here only); with `"max"` the
    /// search starts at the settings' `beta`.
    #[serde(default = "default_beta_choice")]
    pub beta: BetaChoice,
    /// With `beta = "max"`: the relative precision of the bracket `[proven, refuted]`
    /// (default 0.05).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub beta_tolerance: Option<f64>,
    /// With `beta = "max"`: the smallest `beta` tried before the search gives up
    /// (default 1e-4).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub beta_min: Option<f64>,
    /// The degree of `W`: a number (the same as `synthesis.w_degree`) or `"auto"`: try 2,
    /// 4 and 6, cheapest first.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub w_degree: Option<Auto<u32>>,
    /// The states `W` depends on: a list (the same as `synthesis.w_states`) or `"auto"`:
    /// try the states the inputs do not drive, then all states (with a gridded input box).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub w_states: Option<Auto<Vec<usize>>>,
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

pub(crate) fn default_beta() -> f64 {
    0.1
}

fn default_beta_choice() -> BetaChoice {
    BetaChoice::Value(default_beta())
}

impl Default for MetricSection {
    fn default() -> Self {
        Self {
            beta: default_beta_choice(),
            beta_tolerance: None,
            beta_min: None,
            w_degree: None,
            w_states: None,
            file: None,
            allow_unproven: false,
            l2_gain: false,
            synthesis: None,
        }
    }
}

impl MetricSection {
    /// The synthesis settings for a plant kind: `synthesis` or the preset, with `beta`
    /// (a number; with `"max"` the settings' own `beta` is where the search starts),
    /// `w_degree` and `w_states` (when given as values) and the objective from this
    /// section.
    pub fn settings(&self, kind: PlantKind) -> SynthesisSettings {
        let mut s = match (&self.synthesis, kind) {
            (Some(s), _) => s.clone(),
            (None, PlantKind::LotkaVolterra) => SynthesisSettings::lotka_volterra(),
            (None, PlantKind::Cstr | PlantKind::Equations) => SynthesisSettings::default(),
            (None, PlantKind::QuadrupleTank) => SynthesisSettings::quadruple_tank(),
        };
        if let Some(b) = self.beta.value() {
            s.beta = b;
        }
        if let Some(Auto::Fixed(d)) = self.w_degree {
            s.w_degree = d;
        }
        if let Some(Auto::Fixed(v)) = &self.w_states {
            s.w_states = Some(v.clone());
        }
        if self.l2_gain && !matches!(s.objective, Objective::L2Gain { .. }) {
            s = s.with_l2_gain();
        }
        s
    }

    /// The search around the synthesis: `beta = "max"`, `beta_tolerance`, `beta_min`,
    /// `w_degree = "auto"`, `w_states = "auto"` (a fixed `beta` that does not prove is
    /// diagnosed, with a quick search for one that does unless `diagnose_search` is off).
    pub fn search(&self) -> BetaSearch {
        let d = BetaSearch::default();
        BetaSearch {
            beta: match self.beta {
                BetaChoice::Max => BetaTarget::Max,
                BetaChoice::Value(_) => BetaTarget::Fixed,
            },
            beta_tolerance: self.beta_tolerance.unwrap_or(d.beta_tolerance),
            beta_min: self.beta_min.unwrap_or(d.beta_min),
            w_degree_auto: matches!(self.w_degree, Some(Auto::Auto)),
            w_states_auto: matches!(self.w_states, Some(Auto::Auto)),
            diagnose_search: d.diagnose_search,
        }
    }

    /// Whether the scenario asks for a search (`beta = "max"` or an `"auto"` basis), as
    /// opposed to one synthesis at a fixed `beta`.
    pub fn searches(&self) -> bool {
        let s = self.search();
        s.beta == BetaTarget::Max || s.w_degree_auto || s.w_states_auto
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
    /// Opt-in wall-clock deadline of one MPC step in seconds (default: none, so that a
    /// run's record does not depend on the machine's load); past it the step returns the
    /// best verified plan or falls back to the contracting feedback, and the summary
    /// counts the step (`deadline_hits`). [`MpcSettings::time_budget`].
    #[serde(default = "defaults::time_budget")]
    pub time_budget: Option<f64>,
    /// The same deadline in microseconds (real-time use); give `deadline_us` or
    /// `time_budget`, not both.
    #[serde(default)]
    pub deadline_us: Option<f64>,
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
pub(crate) mod defaults {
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
            time_budget: self
                .deadline_us
                .map_or(self.time_budget, |us| Some(us * 1e-6)),
            e0_floor: self.e0_floor,
            verify: self.verify,
            band: if kind == ControllerKind::CcmpcBand {
                self.band
            } else {
                0.0
            },
            // A `[cost]` key: set by `Prepared::controller` (prepare/controllers.rs).
            terminal: TerminalCost::None,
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
    pub(crate) fn validate(&self, key: &str) -> Result<(), SimError> {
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
    pub(crate) fn channel(&self, key: &str, base: &Path) -> Result<Channel, SimError> {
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
    /// The terminal energy cost of the contraction-constrained MPCs,
    /// `w_f E(x*_{k+N}, x_N)`: `"auto"` (the bound of the feedback's cost-to-go,
    /// [`ctmpc_mpc::TerminalCost::Auto`]), `"none"` or a weight (default: none, the
    /// paper's controller). The EMPC baseline runs without it.
    #[serde(default)]
    pub terminal: Option<TerminalKey>,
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

/// `[cost] terminal`: a word (`"auto"`, `"none"`) or a weight.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(untagged)]
pub enum TerminalKey {
    /// A terminal energy weight.
    Weight(f64),
    /// `"auto"` or `"none"`.
    Word(String),
}

impl CostSection {
    /// The terminal energy cost `[cost] terminal` asks for.
    ///
    /// # Errors
    /// [`SimError::Invalid`] for a word other than `auto` and `none`.
    pub fn terminal(&self) -> Result<TerminalCost, SimError> {
        match &self.terminal {
            None => Ok(TerminalCost::None),
            Some(TerminalKey::Weight(w)) => Ok(TerminalCost::Weight(*w)),
            Some(TerminalKey::Word(w)) if w == "auto" => Ok(TerminalCost::Auto),
            Some(TerminalKey::Word(w)) if w == "none" => Ok(TerminalCost::None),
            Some(TerminalKey::Word(w)) => Err(SimError::invalid(
                "cost.terminal",
                format!("is \"{w}\"; give \"auto\", \"none\" or a nonnegative weight"),
            )),
        }
    }
}

/// The salt that separates the price noise from the disturbance noise of the same seed.
pub(crate) const PRICE_SEED_SALT: u64 = 0x7072_6963_655f_6e6f;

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
    pub(crate) fn validate(&self) -> Result<(), SimError> {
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
    /// Stream runs of more than [`STREAM_ABOVE`] steps, hold shorter ones.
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
            Self::Auto => steps > STREAM_ABOVE,
            Self::Memory => false,
            Self::Stream => true,
        }
    }
}

pub(crate) fn default_out() -> PathBuf {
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
