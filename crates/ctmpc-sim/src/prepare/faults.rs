//! Faults a scenario injects into the closed loop: a noisy or lost measurement of the
//! state (`[faults.measurement]`) and a corrupted or lost forecast (`[faults.forecast]`).
//!
//! ```text
//! y_k      = x_k + diag(noise_std) w_k,  w_k ~ N(0, I)     (the controller sees y_k)
//! y_k      = NaN                        with probability measurement.dropout
//! nu_hat_i = scale nu_hat_i + bias      (i >= 1; element 0 stays the measurement)
//! nu_hat_i = nu_k (held)                with probability forecast.dropout per step
//! ```
//!
//! The draws come from a ChaCha8 generator seeded from the run's disturbance seed (so a
//! Monte Carlo over seeds varies the faults too), drawn every step whether used or not,
//! so a dropout probability does not change the noise sequence.

use nalgebra::SVector;

use crate::scenario::{ForecastFaults, MeasurementFaults};
use crate::SimError;

/// A per-component value list of length 1 (broadcast) or `D`, checked finite and with
/// `ok`.
pub(crate) fn per_component<const D: usize>(
    key: &str,
    values: &[f64],
    default: f64,
    ok: impl Fn(f64) -> bool,
    requirement: &str,
) -> Result<SVector<f64, D>, SimError> {
    let v: SVector<f64, D> = match values {
        [] => SVector::repeat(default),
        [one] => SVector::repeat(*one),
        many if many.len() == D => SVector::from_column_slice(many),
        many => {
            return Err(SimError::invalid(
                key,
                format!(
                    "has {} values; give one (for every component) or {D}",
                    many.len()
                ),
            ))
        }
    };
    match v.iter().find(|x| !(x.is_finite() && ok(**x))) {
        Some(bad) => Err(SimError::invalid(
            key,
            format!("contains {bad}; every value must be {requirement}"),
        )),
        None => Ok(v),
    }
}

pub(crate) fn probability(key: &str, p: f64) -> Result<f64, SimError> {
    if (0.0..=1.0).contains(&p) {
        Ok(p)
    } else {
        Err(SimError::invalid(
            key,
            format!("= {p} is not a probability; give a value in [0, 1]"),
        ))
    }
}

/// The faults of one run, resolved for a plant with `N` states and `P` exogenous inputs.
/// `Injection::default()` injects nothing.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Injection<const N: usize, const P: usize> {
    /// Standard deviation of the measurement noise per state.
    pub measurement_noise: SVector<f64, N>,
    /// Probability that a measurement is lost.
    pub measurement_dropout: f64,
    /// Factor on the forecast values `nu_hat_{k+1..}`.
    pub forecast_scale: f64,
    /// Offset on the forecast values.
    pub forecast_bias: SVector<f64, P>,
    /// Probability that a step's forecast is lost.
    pub forecast_dropout: f64,
    /// Whether the simulated plant differs from the controllers' model (every step is
    /// flagged [`Fault::Mismatch`](ctmpc_mpc::Fault::Mismatch)).
    pub model_mismatch: bool,
    /// The seed of the fault draws.
    pub seed: u64,
}

impl<const N: usize, const P: usize> Default for Injection<N, P> {
    fn default() -> Self {
        Self {
            measurement_noise: SVector::zeros(),
            measurement_dropout: 0.0,
            forecast_scale: 1.0,
            forecast_bias: SVector::zeros(),
            forecast_dropout: 0.0,
            model_mismatch: false,
            seed: 0,
        }
    }
}

impl<const N: usize, const P: usize> Injection<N, P> {
    /// Resolve the scenario's fault sections (checked: lengths, finite, non-negative
    /// noise, probabilities in `[0, 1]`); `seed` is the run's disturbance seed.
    ///
    /// # Errors
    /// [`SimError::Invalid`] naming the key.
    pub fn resolve(
        measurement: Option<&MeasurementFaults>,
        forecast: Option<&ForecastFaults>,
        seed: u64,
    ) -> Result<Self, SimError> {
        let mut inj = Self {
            // A fixed salt: the fault draws are not the disturbance's draws.
            seed: seed ^ 0x5eed_fa17_0000_0001,
            ..Self::default()
        };
        if let Some(m) = measurement {
            inj.measurement_noise = per_component(
                "faults.measurement.noise_std",
                &m.noise_std,
                0.0,
                |x| x >= 0.0,
                "finite and non-negative",
            )?;
            inj.measurement_dropout = probability("faults.measurement.dropout", m.dropout)?;
        }
        if let Some(f) = forecast {
            if !f.scale.is_finite() {
                return Err(SimError::invalid(
                    "faults.forecast.scale",
                    format!("= {} must be finite", f.scale),
                ));
            }
            inj.forecast_scale = f.scale;
            inj.forecast_bias =
                per_component("faults.forecast.bias", &f.bias, 0.0, |_| true, "finite")?;
            inj.forecast_dropout = probability("faults.forecast.dropout", f.dropout)?;
        }
        Ok(inj)
    }

    /// A report line naming the injected measurement and forecast faults (`None` without
    /// any).
    pub fn describe(&self) -> Option<String> {
        let mut parts = Vec::new();
        if self.measures() {
            parts.push(format!(
                "the controller is given x_k + noise of std {:?} per state, {}% of measurements lost",
                self.measurement_noise.as_slice(),
                100.0 * self.measurement_dropout
            ));
        }
        if self.corrupts_forecast() {
            parts.push(format!(
                "forecast nu_hat_(k+i) -> {} nu_hat_(k+i) + {:?}, {}% of forecasts lost (the measurement held)",
                self.forecast_scale,
                self.forecast_bias.as_slice(),
                100.0 * self.forecast_dropout
            ));
        }
        (!parts.is_empty()).then(|| format!("INJECTED FAULTS: {}\n", parts.join("; ")))
    }

    /// Whether the measurement is touched.
    pub(crate) fn measures(&self) -> bool {
        self.measurement_noise.iter().any(|s| *s > 0.0) || self.measurement_dropout > 0.0
    }

    /// Whether the forecast is touched.
    pub(crate) fn corrupts_forecast(&self) -> bool {
        self.forecast_scale != 1.0
            || self.forecast_bias.iter().any(|b| *b != 0.0)
            || self.forecast_dropout > 0.0
    }
}
