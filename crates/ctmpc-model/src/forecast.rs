//! Disturbance forecasts (Section III.A): `H` values whose element 0 is the current
//! measurement, `(nu*_k, nu_hat_{k+1}, ..., nu_hat_{k+H-1})`.

use nalgebra::SVector;
use serde::{Deserialize, Serialize};

use crate::{check_finite, ModelError, Realisation};

/// An `H`-step forecast of the exogenous input. Element 0 is the measurement at the
/// current step (the paper's convention), elements `1..H` the predictions. The buffer is
/// reused by [`Forecast::fill`]: after the first fill of a given length it does not
/// allocate.
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
pub struct Forecast<const P: usize> {
    values: Vec<SVector<f64, P>>,
}

impl<const P: usize> Forecast<P> {
    /// A forecast from its values (element 0 the current measurement).
    ///
    /// # Errors
    /// [`ModelError::TooShort`] for an empty forecast, [`ModelError::NonFinite`] for NaN.
    pub fn new(values: Vec<SVector<f64, P>>) -> Result<Self, ModelError> {
        if values.is_empty() {
            return Err(ModelError::TooShort {
                what: "forecast",
                needed: 1,
                got: 0,
            });
        }
        for v in &values {
            check_finite("forecast value", v)?;
        }
        Ok(Self { values })
    }

    /// An empty buffer with room for `horizon` values.
    pub fn with_capacity(horizon: usize) -> Self {
        Self {
            values: Vec::with_capacity(horizon),
        }
    }

    /// The number of values `H`.
    pub fn horizon(&self) -> usize {
        self.values.len()
    }

    /// The current measurement (element 0), if any.
    pub fn measurement(&self) -> Option<&SVector<f64, P>> {
        self.values.first()
    }

    /// All values.
    pub fn as_slice(&self) -> &[SVector<f64, P>] {
        &self.values
    }

    /// `Ok(())` when the forecast holds at least `needed` values.
    ///
    /// # Errors
    /// [`ModelError::TooShort`].
    pub fn require(&self, needed: usize) -> Result<(), ModelError> {
        if self.values.len() < needed {
            Err(ModelError::TooShort {
                what: "forecast",
                needed,
                got: self.values.len(),
            })
        } else {
            Ok(())
        }
    }

    /// Refill with `horizon` values from `value(i)`, reusing the buffer.
    ///
    /// # Errors
    /// [`ModelError::NonFinite`] when a value is not finite (the buffer is then cleared).
    pub fn fill(
        &mut self,
        horizon: usize,
        mut value: impl FnMut(usize) -> Result<SVector<f64, P>, ModelError>,
    ) -> Result<(), ModelError> {
        self.values.clear();
        for i in 0..horizon {
            let v = match value(i) {
                Ok(v) => v,
                Err(e) => {
                    self.values.clear();
                    return Err(e);
                }
            };
            if let Err(e) = check_finite("forecast value", &v) {
                self.values.clear();
                return Err(e);
            }
            self.values.push(v);
        }
        Ok(())
    }
}

/// How the controller's forecast of the exogenous input is formed from what is known.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum ForecastModel {
    /// The deterministic part of the disturbance model, noise set to zero (the paper's
    /// forecast: "incorrectly modeled with `w = 0`").
    #[default]
    Deterministic,
    /// The true future disturbance (an oracle; for checking the theory).
    Perfect,
    /// The current measurement held over the horizon.
    HoldLast,
}

impl ForecastModel {
    /// Form the forecast at step `k` of `horizon` values: element 0 is the measured
    /// `realisation.actual[k]`, elements `i >= 1` follow the model.
    ///
    /// # Errors
    /// [`ModelError::TooShort`] when the realisation ends before `k + horizon`.
    pub fn forecast<const P: usize>(
        &self,
        k: usize,
        horizon: usize,
        realisation: &Realisation<P>,
        out: &mut Forecast<P>,
    ) -> Result<(), ModelError> {
        let needed = match self {
            ForecastModel::HoldLast => k + 1,
            _ => k + horizon,
        };
        if realisation.len() < needed {
            return Err(ModelError::TooShort {
                what: "disturbance realisation",
                needed,
                got: realisation.len(),
            });
        }
        self.forecast_from(
            k,
            horizon,
            |j| realisation.actual.get(j).copied(),
            |j| realisation.deterministic.get(j).copied(),
            out,
        )
    }

    /// [`ForecastModel::forecast`] from the actual and deterministic values by step
    /// (`None` where they end): a realisation read in windows.
    ///
    /// # Errors
    /// [`ModelError::TooShort`] when a value the model needs is `None`.
    pub fn forecast_from<const P: usize>(
        &self,
        k: usize,
        horizon: usize,
        actual: impl Fn(usize) -> Option<SVector<f64, P>>,
        deterministic: impl Fn(usize) -> Option<SVector<f64, P>>,
        out: &mut Forecast<P>,
    ) -> Result<(), ModelError> {
        let short = |needed: usize| ModelError::TooShort {
            what: "disturbance realisation",
            needed,
            got: needed - 1,
        };
        let now = actual(k).ok_or(short(k + 1))?;
        out.fill(horizon, |i| {
            if i == 0 {
                return Ok(now);
            }
            match self {
                ForecastModel::Deterministic => deterministic(k + i),
                ForecastModel::Perfect => actual(k + i),
                ForecastModel::HoldLast => Some(now),
            }
            .ok_or(short(k + i + 1))
        })
    }
}
