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

use ctmpc_model::Forecast;
use ctmpc_mpc::{Fault, Faults};
use nalgebra::SVector;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rand_distr::StandardNormal;
use serde::{Deserialize, Serialize};

use crate::SimError;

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
    /// measurement held over the horizon (flagged [`Fault::Forecast`]), in `[0, 1]`.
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

fn one() -> f64 {
    1.0
}

/// A per-component value list of length 1 (broadcast) or `D`, checked finite and with
/// `ok`.
fn per_component<const D: usize>(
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

fn probability(key: &str, p: f64) -> Result<f64, SimError> {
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
    /// flagged [`Fault::Mismatch`]).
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

/// The per-run state of an [`Injection`]: its generator.
pub(crate) struct Injector<const N: usize, const P: usize> {
    injection: Injection<N, P>,
    rng: ChaCha8Rng,
}

impl<const N: usize, const P: usize> Injector<N, P> {
    pub(crate) fn new(injection: Injection<N, P>) -> Self {
        Self {
            rng: ChaCha8Rng::seed_from_u64(injection.seed),
            injection,
        }
    }

    /// The faults every step of the run carries (a model mismatch).
    pub(crate) fn standing(&self) -> Faults {
        if self.injection.model_mismatch {
            Faults::NONE.with(Fault::Mismatch)
        } else {
            Faults::NONE
        }
    }

    /// The measurement `y_k` of `x_k` the controller is given, and [`Fault::Noise`] when
    /// it differs from `x_k` (a lost measurement is NaN; the controller flags it).
    pub(crate) fn measure(&mut self, x: &SVector<f64, N>) -> (SVector<f64, N>, Faults) {
        let inj = &self.injection;
        if !inj.measures() {
            return (*x, Faults::NONE);
        }
        let mut y = *x;
        for (j, yj) in y.iter_mut().enumerate() {
            let w: f64 = self.rng.sample(StandardNormal);
            *yj += inj.measurement_noise[j] * w;
        }
        let lost = self.rng.random::<f64>() < inj.measurement_dropout;
        if lost {
            return (SVector::repeat(f64::NAN), Faults::NONE);
        }
        let faults = if y == *x {
            Faults::NONE
        } else {
            Faults::NONE.with(Fault::Noise)
        };
        (y, faults)
    }

    /// Corrupt `clean` into `out` (scale, bias; a lost forecast holds element 0);
    /// [`Fault::Forecast`] when it was lost. `out` is `clean` unchanged when the forecast
    /// is not corrupted.
    pub(crate) fn corrupt(&mut self, clean: &Forecast<P>, out: &mut Forecast<P>) -> Faults {
        let inj = self.injection;
        let lost = inj.forecast_dropout > 0.0 && self.rng.random::<f64>() < inj.forecast_dropout;
        let values = clean.as_slice();
        let nu = values.first().copied().unwrap_or_else(SVector::zeros);
        // Cannot fail for finite data; a scale or bias that overflows to infinity is
        // refused by `fill` and leaves the clean forecast.
        let filled = out.fill(values.len(), |i| {
            Ok(if i == 0 || lost {
                nu
            } else {
                values[i] * inj.forecast_scale + inj.forecast_bias
            })
        });
        if filled.is_err() {
            let _ = out.fill(values.len(), |i| Ok(values[i]));
        }
        if lost {
            Faults::NONE.with(Fault::Forecast)
        } else {
            Faults::NONE
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::vector;

    #[test]
    fn sections_are_checked_with_their_keys() {
        let m = MeasurementFaults {
            noise_std: vec![0.1, 0.2, 0.3],
            dropout: 0.0,
        };
        let e = Injection::<2, 1>::resolve(Some(&m), None, 1).unwrap_err();
        assert!(
            e.to_string().contains("faults.measurement.noise_std"),
            "{e}"
        );
        let m = MeasurementFaults {
            noise_std: vec![-0.1],
            dropout: 0.0,
        };
        assert!(Injection::<2, 1>::resolve(Some(&m), None, 1).is_err());
        let m = MeasurementFaults {
            noise_std: vec![0.1],
            dropout: 1.5,
        };
        let e = Injection::<2, 1>::resolve(Some(&m), None, 1).unwrap_err();
        assert!(e.to_string().contains("faults.measurement.dropout"), "{e}");
        let f = ForecastFaults {
            scale: f64::NAN,
            ..ForecastFaults::default()
        };
        assert!(Injection::<2, 1>::resolve(None, Some(&f), 1).is_err());
        let inj = Injection::<2, 1>::resolve(
            Some(&MeasurementFaults {
                noise_std: vec![0.5],
                dropout: 0.0,
            }),
            None,
            1,
        )
        .unwrap();
        assert_eq!(inj.measurement_noise, vector![0.5, 0.5]);
    }

    /// The noise has the asked-for spread; dropout loses about the asked-for share and
    /// does not change the noise sequence.
    #[test]
    fn measurement_noise_and_dropout_have_their_statistics() {
        let base = Injection::<2, 1> {
            measurement_noise: vector![0.1, 0.0],
            seed: 3,
            ..Injection::default()
        };
        let x = vector![1.0, 1.0];
        let mut a = Injector::new(base);
        let mut b = Injector::new(Injection {
            measurement_dropout: 0.25,
            ..base
        });
        let (mut sum2, mut lost, n) = (0.0, 0, 20_000);
        for _ in 0..n {
            let (ya, fa) = a.measure(&x);
            let (yb, _) = b.measure(&x);
            assert_eq!(ya[1], 1.0);
            assert!(fa.contains(Fault::Noise));
            sum2 += (ya[0] - 1.0).powi(2);
            if yb[0].is_nan() {
                lost += 1;
            } else {
                assert_eq!(ya, yb, "dropout must not shift the noise draws");
            }
        }
        let std = (sum2 / n as f64).sqrt();
        assert!((std - 0.1).abs() < 0.003, "std {std}");
        let share = lost as f64 / n as f64;
        assert!((share - 0.25).abs() < 0.015, "share {share}");
    }

    #[test]
    fn forecasts_are_scaled_biased_and_lost() {
        let clean = Forecast::new(vec![vector![0.1], vector![0.2], vector![0.3]]).unwrap();
        let mut out = Forecast::with_capacity(3);
        let mut inj = Injector::new(Injection::<2, 1> {
            forecast_scale: 2.0,
            forecast_bias: vector![0.05],
            ..Injection::default()
        });
        assert!(inj.corrupt(&clean, &mut out).is_empty());
        let got: Vec<f64> = out.as_slice().iter().map(|v| v[0]).collect();
        assert_eq!(got, vec![0.1, 0.45, 0.65]);
        let mut lost = Injector::new(Injection::<2, 1> {
            forecast_dropout: 1.0,
            ..Injection::default()
        });
        assert!(lost.corrupt(&clean, &mut out).contains(Fault::Forecast));
        assert!(out.as_slice().iter().all(|v| v[0] == 0.1));
    }
}
