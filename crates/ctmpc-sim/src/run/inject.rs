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

use crate::prepare::Injection;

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
    use crate::scenario::{ForecastFaults, MeasurementFaults};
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
