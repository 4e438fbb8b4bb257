//! The checks of a scenario's values that parse but may not work.

use ctmpc_mpc::MpcError;

use super::plant::Dimensions;
use super::sections::{default_beta, Auto};
use super::{dim, signal_error, ControllerKind, PlantKind, Scenario, MAX_NAME_LEN, MAX_STEPS};
use crate::SimError;

impl Scenario {
    /// Check every value that parsed but may not work: positive `steps` and `horizon`,
    /// `beta` in `(0, 1]`, dimensions of the states and of the signal lists, plant
    /// parameters, the true plant of `[faults.plant]` ([`super::faults::true_plant`]),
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
        if self.name.len() > MAX_NAME_LEN {
            return Err(SimError::invalid(
                "name",
                format!(
                    "is {} characters long; give at most {MAX_NAME_LEN} (it names output files such as `{{name}}_feedback_ff.interrupted_states.png`, which must fit the file system's 255-byte limit with their temporary prefix)",
                    self.name.len()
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
            (PlantKind::Equations, self.plant.equations.is_some()),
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
        // The plant's parameters and its true plant (a plant-model mismatch) are checked
        // here, and its dimensions come from its type.
        let (n, m, p) = self.dispatch(Dimensions)?;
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
        if let Some(beta) = self.metric.beta.value() {
            if !(ctmpc_mpc::MIN_BETA..=1.0).contains(&beta) {
                return Err(SimError::invalid(
                    "metric.beta",
                    format!(
                        "= {beta} must lie in [1e-6, 1] (the paper uses 0.1; a smaller rate contracts by e only after 2e6 steps), or be \"max\" (the largest beta that proves)"
                    ),
                ));
            }
        }
        if let Some(syn) = &self.metric.synthesis {
            if let Some(beta) = self.metric.beta.value() {
                if syn.beta != beta && syn.beta != default_beta() {
                    return Err(SimError::invalid(
                        "metric.synthesis.beta",
                        format!(
                            "= {} conflicts with metric.beta = {beta}; set beta once, in [metric]",
                            syn.beta
                        ),
                    ));
                }
            }
            let preset = ctmpc_metric::SynthesisSettings::default();
            if let Some(Auto::Fixed(d)) = self.metric.w_degree {
                if syn.w_degree != d && syn.w_degree != preset.w_degree {
                    return Err(SimError::invalid(
                        "metric.synthesis.w_degree",
                        format!(
                            "= {} conflicts with metric.w_degree = {d}; set w_degree once",
                            syn.w_degree
                        ),
                    ));
                }
            }
            if let Some(Auto::Fixed(v)) = &self.metric.w_states {
                if syn.w_states.as_ref().is_some_and(|w| w != v) {
                    return Err(SimError::invalid(
                        "metric.synthesis.w_states",
                        format!(
                            "= {:?} conflicts with metric.w_states = {v:?}; set w_states once",
                            syn.w_states
                        ),
                    ));
                }
            }
        }
        if let Some(t) = self.metric.beta_tolerance {
            if !(t > 0.0 && t <= 1.0) {
                return Err(SimError::invalid(
                    "metric.beta_tolerance",
                    format!("= {t} must lie in (0, 1] (a relative precision: 0.05 stops the search once refuted <= 1.05 proven)"),
                ));
            }
        }
        if let Some(b) = self.metric.beta_min {
            if !(ctmpc_mpc::MIN_BETA..1.0).contains(&b) {
                return Err(SimError::invalid(
                    "metric.beta_min",
                    format!("= {b} must lie in [1e-6, 1) (the smallest beta the search tries; default 1e-4)"),
                ));
            }
        }
        self.metric
            .search()
            .validate()
            .map_err(|e| SimError::invalid("metric", e.to_string()))?;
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
        let c = &self.controller;
        if !(c.band.is_finite() && c.band >= 0.0) {
            return Err(SimError::invalid(
                "controller.band",
                format!(
                    "= {} must be a finite Riemannian radius >= 0 (0: the paper's CCMPC)",
                    c.band
                ),
            ));
        }
        if c.has_band() && c.kind != ControllerKind::CcmpcBand {
            log::warn!(
                "controller.{} applies to kind = \"ccmpc_band\" only: kind = \"{}\" runs without it (compare and sweep use it for their ccmpc_band runs)",
                if c.band_fraction.is_some() { "band_fraction" } else { "band" },
                c.kind.as_str()
            );
        }
        if let Some(us) = c.deadline_us {
            if c.time_budget.is_some() {
                return Err(SimError::invalid(
                    "controller.deadline_us",
                    "and controller.time_budget are both given; give the deadline once (deadline_us in microseconds or time_budget in seconds)",
                ));
            }
            if !(us.is_finite() && us > 0.0) {
                return Err(SimError::invalid(
                    "controller.deadline_us",
                    format!("= {us} must be a positive number of microseconds (leave it out for no deadline)"),
                ));
            }
        }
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
}
