//! Settings of the horizon solver.

use serde::{Deserialize, Serialize};

use crate::MpcError;

/// Which disturbance sequence the prediction uses.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum ForecastUse {
    /// The forecast `(nu_k, nu_hat_{k+1}, ..., nu_hat_{k+N-1})` (the paper's CCMPC).
    #[default]
    Forecast,
    /// The measurement `nu_k` held over the horizon (a baseline: CCMPC without forecasts).
    HoldMeasurement,
}

/// Settings of [`crate::CcMpc`]: plain data with defaults, checked by
/// [`MpcSettings::validate`] when the controller is built.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct MpcSettings {
    /// Prediction horizon `N` (number of predicted inputs). Default 5 (the paper's).
    pub horizon: usize,
    /// Contraction rate `beta` of eq. cc_predH; `None` takes the metric's rate (the
    /// only value for which the contracting feedback is certified feasible).
    pub beta: Option<f64>,
    /// Whether the contraction constraint eq. cc_predH is imposed (false: the plain
    /// economic MPC baseline of eq. EMPCini without `r <= 0`).
    pub contraction: bool,
    /// Whether the linearised state box `x_hat_i in X` (intersected with the metric's
    /// domain) is imposed.
    pub state_constraints: bool,
    /// Which disturbance sequence the predictions use.
    pub forecast_use: ForecastUse,
    /// Stopping tolerance on the KKT residual (max of stationarity, complementarity and
    /// feasibility, infinity norms; the contraction constraints in the scaled form
    /// `E_{i+1} / ((1-beta)^{i+1} E_0) - 1 <= 0`). Default `1e-6`.
    pub kkt_tolerance: f64,
    /// SQP iteration cap. Default 25 (warm steps need about 5).
    pub max_iterations: usize,
    /// Wall-clock budget of one step's NLP solve in seconds (`None`: unlimited).
    /// Default `Some(0.05)`.
    pub time_budget: Option<f64>,
    /// Floor on the squared initial distance `E_0 = d(x_k, x*_k)^2`: at or below it the
    /// state is taken to be on the reference, the feasible set of eq. cc_predH collapses
    /// to (a neighbourhood of) the reference itself: no NLP is solved, and the plan is the
    /// contracting feedback at the least-squares feedforward at every stage (equal to the
    /// feedforward at `d_0 = 0`; a feasible point of eq. cc_predH by Theorem pre ctr con,
    /// not the economic optimum). Default `1e-8` (`d_0 <= 1e-4`): between about `1e-10`
    /// and `1e-8` the energies are so small that the SQP's merit function is flat at
    /// round-off level and the NLP stalls before the KKT tolerance, after which the step
    /// fell back to the same contracting feedback anyway (0.3% of the steps of the paper's
    /// example with a floor of `1e-10`); the economic gain available within `d_0 <= 1e-4`
    /// is of that order too.
    pub e0_floor: f64,
    /// Armijo constant of the backtracking line search on the l1 merit function.
    pub armijo: f64,
    /// Maximum number of step halvings per line search.
    pub max_backtracks: usize,
    /// Whether the contraction constraints at the applied input sequence are verified by
    /// fresh, cold-started geodesic solves (reported in [`crate::StepReport`]).
    pub verify: bool,
}

impl Default for MpcSettings {
    fn default() -> Self {
        Self {
            horizon: 5,
            beta: None,
            contraction: true,
            state_constraints: true,
            forecast_use: ForecastUse::Forecast,
            kkt_tolerance: 1e-6,
            max_iterations: 25,
            time_budget: Some(0.05),
            e0_floor: 1e-8,
            armijo: 1e-4,
            max_backtracks: 20,
            verify: true,
        }
    }
}

impl MpcSettings {
    /// Check the settings.
    ///
    /// # Errors
    /// [`MpcError::InvalidSettings`] naming the first bad field: horizon 0, `beta` outside
    /// `(0, 1]`, non-positive or non-finite tolerance, budget, floor or Armijo constant
    /// outside `(0, 1/2)`, zero iteration cap.
    pub fn validate(&self) -> Result<(), MpcError> {
        let bad = |name, value: f64, reason| {
            Err(MpcError::InvalidSettings {
                name,
                value,
                reason,
            })
        };
        if self.horizon == 0 {
            return bad("horizon", 0.0, "must be at least 1");
        }
        if let Some(b) = self.beta {
            if !(b > 0.0 && b <= 1.0) {
                return bad("beta", b, "must lie in (0, 1]");
            }
        }
        if !(self.kkt_tolerance > 0.0 && self.kkt_tolerance.is_finite()) {
            return bad(
                "kkt_tolerance",
                self.kkt_tolerance,
                "must be finite and positive",
            );
        }
        if self.max_iterations == 0 {
            return bad("max_iterations", 0.0, "must be at least 1");
        }
        if let Some(t) = self.time_budget {
            if t.is_nan() || t <= 0.0 {
                return bad("time_budget", t, "must be positive (or None for no limit)");
            }
        }
        if !(self.e0_floor >= 0.0 && self.e0_floor.is_finite()) {
            return bad("e0_floor", self.e0_floor, "must be finite and nonnegative");
        }
        if !(self.armijo > 0.0 && self.armijo < 0.5) {
            return bad("armijo", self.armijo, "must lie in (0, 0.5)");
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn defaults_validate_and_round_trip() {
        let s = MpcSettings::default();
        s.validate().unwrap();
        let json = serde_json::to_string(&s).unwrap();
        let back: MpcSettings = serde_json::from_str(&json).unwrap();
        assert_eq!(s, back);
        // Partial files take defaults; unknown keys are rejected.
        let partial: MpcSettings =
            serde_json::from_str(r#"{"horizon": 10, "forecast_use": "hold_measurement"}"#).unwrap();
        assert_eq!(partial.horizon, 10);
        assert_eq!(partial.forecast_use, ForecastUse::HoldMeasurement);
        assert!(serde_json::from_str::<MpcSettings>(r#"{"horizn": 10}"#).is_err());
    }

    #[test]
    fn bad_values_name_the_field() {
        let cases = [
            (
                MpcSettings {
                    armijo: 0.7,
                    ..MpcSettings::default()
                },
                "armijo",
            ),
            (
                MpcSettings {
                    e0_floor: -1.0,
                    ..MpcSettings::default()
                },
                "e0_floor",
            ),
            (
                MpcSettings {
                    max_iterations: 0,
                    ..MpcSettings::default()
                },
                "max_iterations",
            ),
            (
                MpcSettings {
                    time_budget: Some(0.0),
                    ..MpcSettings::default()
                },
                "time_budget",
            ),
        ];
        for (s, field) in cases {
            match s.validate() {
                Err(MpcError::InvalidSettings { name, .. }) => assert_eq!(name, field),
                other => panic!("{field}: {other:?}"),
            }
        }
    }
}
