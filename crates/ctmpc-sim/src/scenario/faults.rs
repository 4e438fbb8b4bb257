//! Faults a scenario puts into the simulated plant (issue 14, item 4): plant-model
//! mismatch.
//!
//! ```toml
//! [faults.plant.lotka_volterra]    # the table of the scenario's plant kind only
//! alpha = 1.05                     # the true plant; every other parameter as in
//!                                  # [plant.lotka_volterra]
//! ```
//!
//! The controllers, their feedforward, the reference and the metric keep the model of
//! `[plant]`; only the simulated plant of the closed loop (`x_{k+1} = f(x_k) + B_u u_k +
//! B_nu nu_k`, eq. sys_dist_nom, [`crate::RunSetup::plant`]) has the overlaid
//! parameters. The paper's guarantees (Cor. cccontroller, eq. shrinking_Rdist, Prop.
//! dd_cc) assume that the model is the plant, so a run with a mismatch is reported as
//! such ([`PlantMismatch::report`]). The true plant must pass the plant's own parameter
//! validation and keep the model's state, input and exogenous boxes: the controllers'
//! constraints, the metric's domain and the theory's sets are the model's.
//!
//! The overlay is a TOML table merged key by key into the model's parameters (as the
//! plant type writes them), so every parameter of a plant type can be overlaid without a
//! list kept here; unknown keys and wrong types are refused with the dotted key
//! (`faults.plant.lotka_volterra.gamma`).

//!
//! The faults injected into the closed loop ([`MeasurementFaults`], [`ForecastFaults`])
//! are sections read here too; [`crate::prepare`] resolves them into an injection.

use ctmpc_model::{
    Cstr, EquationModel, EquationPlant, LotkaVolterra, ModelError, Plant, QuadrupleTank,
};
use serde::de::DeserializeOwned;
use serde::{Deserialize, Serialize};

use super::plant::TruePlant;
use super::{PlantKind, Scenario};
use crate::SimError;

/// `[faults.plant]`: the true plant's parameters that differ from the model's, in a
/// sub-table named after the plant kind (only the scenario's kind may be given). Each
/// table is an overlay on `[plant.<kind>]`: a key given here replaces the model's value
/// in the simulated plant.
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct PlantFaults {
    /// The true Lotka-Volterra plant's parameters that differ (keys of
    /// [`LotkaVolterra`]).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub lotka_volterra: Option<toml::Table>,
    /// The true CSTR's parameters that differ (keys of [`Cstr`]).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub cstr: Option<toml::Table>,
    /// The true quadruple-tank process's parameters that differ (keys of
    /// [`QuadrupleTank`]).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub quadruple_tank: Option<toml::Table>,
    /// The true equation plant's `parameters` that differ (names of
    /// `[plant.equations] parameters`; the equations and boxes stay the model's).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub equations: Option<toml::Table>,
}

impl PlantFaults {
    /// The overlay table of a plant kind, if given.
    pub fn table(&self, kind: PlantKind) -> Option<&toml::Table> {
        match kind {
            PlantKind::LotkaVolterra => self.lotka_volterra.as_ref(),
            PlantKind::Cstr => self.cstr.as_ref(),
            PlantKind::QuadrupleTank => self.quadruple_tank.as_ref(),
            PlantKind::Equations => self.equations.as_ref(),
        }
    }
}

/// One parameter in which the simulated plant differs from the controllers' model.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ParameterChange {
    /// The parameter's key (`alpha`).
    pub name: String,
    /// The model's value (that of `[plant]`).
    pub model: serde_json::Value,
    /// The simulated plant's value (that of `[faults.plant]`).
    pub truth: serde_json::Value,
}

/// How the simulated (true) plant differs from the controllers' model.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct PlantMismatch {
    /// The scenario table that gave it (`faults.plant.lotka_volterra`).
    pub table: String,
    /// The parameters that differ (at least one), by name.
    pub changes: Vec<ParameterChange>,
}

impl PlantMismatch {
    /// `alpha 1 -> 1.05 (+5%), tau 0.1 -> 0.11 (+10%)`: each changed parameter, model
    /// value -> true value, with the relative change of a number.
    pub fn describe(&self) -> String {
        self.changes
            .iter()
            .map(|c| {
                let relative = match (c.model.as_f64(), c.truth.as_f64()) {
                    (Some(m), Some(t)) if m != 0.0 && m.is_finite() && t.is_finite() => {
                        format!(" ({:+.3}%)", 100.0 * (t - m) / m.abs())
                    }
                    _ => String::new(),
                };
                format!("{} {} -> {}{relative}", c.name, c.model, c.truth)
            })
            .collect::<Vec<_>>()
            .join(", ")
    }

    /// The report line of a run with this mismatch: what differs, and that the theory's
    /// bounds assume the model is the plant.
    pub fn report(&self) -> String {
        format!(
            "PLANT-MODEL MISMATCH ({}): the simulated plant differs from the controllers' model: {}; the theory's bounds (Cor. cccontroller, eq. shrinking_Rdist, Prop. dd_cc) assume the model is the plant and are not guaranteed here\n",
            self.table,
            self.describe()
        )
    }
}

/// The simulated plant of `scenario` for the controllers' `model`: `model` itself without
/// `[faults.plant]`, else `model` with the overlay's parameters ([`TruePlant::overlay`]),
/// checked, and what differs (`None` when nothing does).
///
/// # Errors
/// [`SimError::Invalid`] naming the dotted key: a table for another plant kind, an
/// unknown parameter or a value of the wrong type, parameters the plant's validation
/// refuses, or a change of the plant's boxes.
pub fn true_plant<Pl, const N: usize, const M: usize, const P: usize>(
    scenario: &Scenario,
    model: &Pl,
) -> Result<(Pl, Option<PlantMismatch>), SimError>
where
    Pl: TruePlant<N, M, P>,
{
    let faults = &scenario.faults.plant;
    let kind = scenario.plant.kind;
    for other in PlantKind::ALL {
        if other != kind && faults.table(other).is_some() {
            return Err(SimError::invalid(
                format!("faults.plant.{}", other.as_str()),
                format!(
                    "is given but `plant.kind = \"{}\"`; the true plant overlays the model's parameters, so give `[faults.plant.{}]` or remove the table",
                    kind.as_str(),
                    kind.as_str()
                ),
            ));
        }
    }
    let Some(table) = faults.table(kind) else {
        return Ok((model.clone(), None));
    };
    let key = format!("faults.plant.{}", kind.as_str());
    let (truth, changes) = model.overlay(table, &key)?;
    let mismatch = (!changes.is_empty()).then_some(PlantMismatch {
        table: key,
        changes,
    });
    Ok((truth, mismatch))
}

/// The built-in plants overlay the keys of their `[plant.<kind>]` table ([`overlay`]).
macro_rules! overlay_by_keys {
    ($($ty:ty => $n:literal, $m:literal, $p:literal;)*) => {$(
        impl TruePlant<$n, $m, $p> for $ty {
            fn overlay(
                &self,
                table: &toml::Table,
                key: &str,
            ) -> Result<(Self, Vec<ParameterChange>), SimError> {
                overlay(self, table, key, <$ty>::validate)
            }
        }
    )*};
}

overlay_by_keys! {
    LotkaVolterra => 2, 1, 1;
    Cstr => 2, 1, 1;
    QuadrupleTank => 4, 2, 1;
}

/// An equation plant overlays its `parameters` (`[faults.plant.equations] k1 = 55.0`):
/// the true plant is the same equations and boxes with those constants replaced, built and
/// checked again ([`EquationModel::new`]: the domain checks run on the new constants).
impl<const N: usize, const M: usize, const P: usize> TruePlant<N, M, P> for EquationPlant<N, M, P> {
    fn overlay(
        &self,
        table: &toml::Table,
        key: &str,
    ) -> Result<(Self, Vec<ParameterChange>), SimError> {
        let spec = self.model().spec();
        let mut truth = spec.clone();
        for (name, value) in table {
            let at = format!("{key}.{name}");
            if !spec.parameters.contains_key(name) {
                let known = spec
                    .parameters
                    .keys()
                    .cloned()
                    .collect::<Vec<_>>()
                    .join(", ");
                let hint = if known.is_empty() {
                    "the plant has no `parameters` to overlay; remove it".to_string()
                } else {
                    format!("remove it or use one of: {known}")
                };
                return Err(SimError::invalid(
                    at,
                    format!("is not a parameter of this plant (of `plant.equations.parameters`); {hint}"),
                ));
            }
            let v = match value {
                toml::Value::Float(v) => *v,
                toml::Value::Integer(v) => *v as f64,
                other => {
                    return Err(SimError::invalid(
                        at,
                        format!("must be a number, not a {}", other.type_str()),
                    ))
                }
            };
            if !v.is_finite() {
                return Err(SimError::invalid(
                    at,
                    format!("= {v} must be a finite number"),
                ));
            }
            truth.parameters.insert(name.clone(), v);
        }
        let model = EquationModel::new(&truth)
            .map_err(|e| SimError::invalid(key, format!("makes an invalid true plant: {e}")))?;
        let plant = EquationPlant::<N, M, P>::new(model)
            .map_err(|e| SimError::invalid(key, format!("makes an invalid true plant: {e}")))?;
        if let Some(which) = changed_box(self, &plant) {
            return Err(SimError::invalid(
                key,
                format!("changes the plant's boxes ({which}); only model parameters may differ"),
            ));
        }
        let json = |v: f64| serde_json::Value::from(v);
        let changes = spec
            .parameters
            .iter()
            .filter_map(|(name, m)| {
                let t = truth.parameters.get(name)?;
                (t != m).then(|| ParameterChange {
                    name: name.clone(),
                    model: json(*m),
                    truth: json(*t),
                })
            })
            .collect();
        Ok((plant, changes))
    }
}

/// The parameters `base` with the keys of `table` replaced, as a `T`, if that
/// deserialises.
pub(crate) fn merge<T: DeserializeOwned>(base: &toml::Table, table: &toml::Table) -> Option<T> {
    let mut merged = base.clone();
    for (k, v) in table {
        merged.insert(k.clone(), v.clone());
    }
    toml::Value::Table(merged).try_into().ok()
}

/// A plant's parameters as a TOML table (the keys of its `[plant.<kind>]`).
pub(crate) fn parameters<T: Serialize>(plant: &T) -> Option<toml::Table> {
    match toml::Value::try_from(plant).ok()? {
        toml::Value::Table(t) => Some(t),
        _ => None,
    }
}

/// Which of the boxes of `truth` differs from the model's (`None`: all equal).
pub(crate) fn changed_box<Pl, const N: usize, const M: usize, const P: usize>(
    model: &Pl,
    truth: &Pl,
) -> Option<String>
where
    Pl: Plant<N, M, P>,
{
    let text = |lo: &[f64], hi: &[f64]| {
        lo.iter()
            .zip(hi)
            .map(|(a, b)| format!("[{a}, {b}]"))
            .collect::<Vec<_>>()
            .join(" x ")
    };
    macro_rules! compare {
        ($name:literal, $get:ident) => {
            let (a, b) = (model.$get(), truth.$get());
            if a != b {
                return Some(format!(
                    "{} {} -> {}",
                    $name,
                    text(a.lo().as_slice(), a.hi().as_slice()),
                    text(b.lo().as_slice(), b.hi().as_slice())
                ));
            }
        };
    }
    compare!("state box X", state_box);
    compare!("input box U", input_box);
    compare!("exogenous range V", exogenous_box);
    None
}

/// `model` with the parameters of `table` (the overlay at `key`) replaced, checked by
/// `validate`, and the parameters that changed.
pub(crate) fn overlay<T, const N: usize, const M: usize, const P: usize>(
    model: &T,
    table: &toml::Table,
    key: &str,
    validate: fn(&T) -> Result<(), ModelError>,
) -> Result<(T, Vec<ParameterChange>), SimError>
where
    T: Plant<N, M, P> + Serialize + DeserializeOwned,
{
    let base = parameters(model).ok_or_else(|| {
        SimError::invalid(key, "the model's parameters cannot be written as a table")
    })?;
    let mut merged = base.clone();
    for (name, value) in table {
        if !base.contains_key(name) {
            let known = base.keys().cloned().collect::<Vec<_>>().join(", ");
            return Err(SimError::invalid(
                format!("{key}.{name}"),
                format!("is not a parameter of this plant; remove it or use one of: {known}"),
            ));
        }
        merged.insert(name.clone(), value.clone());
    }
    let truth: T = serde_path_to_error::deserialize(toml::Value::Table(merged)).map_err(|e| {
        let at = e.path().to_string();
        let message = e.inner().message().trim().replace('\n', "; ");
        SimError::invalid(format!("{key}.{at}"), super::keys::phrase("", &message))
    })?;
    validate(&truth).map_err(|e| {
        let at = match &e {
            // `gamma[0]` names an element of the parameter `gamma`.
            ModelError::InvalidParameter { name, .. }
                if base.contains_key(name.split('[').next().unwrap_or(name)) =>
            {
                format!("{key}.{name}")
            }
            _ => key.to_string(),
        };
        SimError::invalid(at, format!("makes an invalid true plant: {e}"))
    })?;
    if let Some(which) = changed_box(model, &truth) {
        // Name the parameter that moves the box when one does so on its own.
        let culprit = table.iter().find(|(name, value)| {
            let single = toml::Table::from_iter([((*name).clone(), (*value).clone())]);
            merge::<T>(&base, &single).is_some_and(|t| changed_box(model, &t).is_some())
        });
        let at = culprit.map_or(key.to_string(), |(name, _)| format!("{key}.{name}"));
        return Err(SimError::invalid(
            at,
            format!(
                "changes the plant's boxes ({which}); only model parameters may differ: the controllers' constraints, the metric and the theory's sets are the model's"
            ),
        ));
    }
    let after = parameters(&truth).ok_or_else(|| {
        SimError::invalid(
            key,
            "the true plant's parameters cannot be written as a table",
        )
    })?;
    let json = |v: &toml::Value| serde_json::to_value(v).unwrap_or(serde_json::Value::Null);
    let changes = base
        .iter()
        .filter_map(|(name, m)| {
            let t = after.get(name)?;
            (t != m).then(|| ParameterChange {
                name: name.clone(),
                model: json(m),
                truth: json(t),
            })
        })
        .collect();
    Ok((truth, changes))
}

/// `[faults.measurement]`: the controller is given a noisy state, and now and then none.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, Default)]
#[serde(deny_unknown_fields)]
pub struct MeasurementFaults {
    /// Standard deviation of the additive Gaussian noise per state (one value: every
    /// state), in the states' units.
    #[serde(default)]
    pub noise_std: Vec<f64>,
    /// The probability that a step's measurement is lost (the controller gets NaN and the
    /// keep-control policy holds the last good input), in `[0, 1]`.
    #[serde(default)]
    pub dropout: f64,
}

/// `[faults.forecast]`: the forecast `nu_hat_{k+1..}` is scaled, biased and now and then
/// lost (element 0, the measured `nu_k`, is never touched).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ForecastFaults {
    /// A factor on every forecast value (default 1).
    #[serde(default = "one")]
    pub scale: f64,
    /// An offset added to every forecast value after scaling, one per exogenous input
    /// (one value: every input; default 0).
    #[serde(default)]
    pub bias: Vec<f64>,
    /// The probability that a step's forecast is lost: the controller then gets the
    /// measurement held over the horizon (flagged [`Fault::Forecast`](ctmpc_mpc::Fault::Forecast)), in `[0, 1]`.
    #[serde(default)]
    pub dropout: f64,
}

impl Default for ForecastFaults {
    fn default() -> Self {
        Self {
            scale: 1.0,
            bias: Vec::new(),
            dropout: 0.0,
        }
    }
}

pub(crate) fn one() -> f64 {
    1.0
}
