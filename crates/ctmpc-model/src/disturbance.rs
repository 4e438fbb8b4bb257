//! Exogenous-input signals: a deterministic part plus seeded Gaussian noise, e.g. the
//! paper's `nu_k = 0.1 sin(0.1 k) + 0.1 w_k` (Section V).

use nalgebra::SVector;
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, StandardNormal};
use serde::{Deserialize, Serialize};

use crate::ModelError;

/// A deterministic scalar signal of the step index `k`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(tag = "kind", rename_all = "snake_case", deny_unknown_fields)]
pub enum Signal {
    /// `0`.
    Zero,
    /// `value`.
    Constant {
        /// The constant.
        value: f64,
    },
    /// `offset + amplitude sin(frequency k + phase)` (the paper's: amplitude 0.1,
    /// frequency 0.1 rad/step).
    Sine {
        /// Amplitude.
        amplitude: f64,
        /// Angular frequency in rad per step.
        frequency: f64,
        /// Phase in rad.
        #[serde(default)]
        phase: f64,
        /// Offset.
        #[serde(default)]
        offset: f64,
    },
    /// `before` for `k < at`, `after` from `k = at` on.
    Step {
        /// The step index of the jump.
        at: usize,
        /// Value before the jump.
        before: f64,
        /// Value from the jump on.
        after: f64,
    },
    /// `initial` up to `start`, then `initial + slope (k - start)`.
    Ramp {
        /// The step index where the ramp starts.
        start: usize,
        /// Value before the ramp.
        initial: f64,
        /// Increase per step.
        slope: f64,
    },
    /// A recorded series, `values[k]`; asking past its end is an error.
    Series {
        /// The recorded values.
        values: Vec<f64>,
    },
}

impl Signal {
    /// The signal at step `k`.
    ///
    /// # Errors
    /// [`ModelError::TooShort`] when a recorded series ends before `k`.
    pub fn value(&self, k: usize) -> Result<f64, ModelError> {
        let kf = k as f64;
        Ok(match self {
            Signal::Zero => 0.0,
            Signal::Constant { value } => *value,
            Signal::Sine {
                amplitude,
                frequency,
                phase,
                offset,
            } => offset + amplitude * (frequency * kf + phase).sin(),
            Signal::Step { at, before, after } => {
                if k < *at {
                    *before
                } else {
                    *after
                }
            }
            Signal::Ramp {
                start,
                initial,
                slope,
            } => {
                if k <= *start {
                    *initial
                } else {
                    initial + slope * (k - start) as f64
                }
            }
            Signal::Series { values } => *values.get(k).ok_or(ModelError::TooShort {
                what: "recorded disturbance series",
                needed: k + 1,
                got: values.len(),
            })?,
        })
    }

    /// Check that every parameter is finite.
    ///
    /// # Errors
    /// [`ModelError::InvalidParameter`] naming the parameter.
    pub fn validate(&self) -> Result<(), ModelError> {
        let check = |name: &'static str, value: f64| {
            if value.is_finite() {
                Ok(())
            } else {
                Err(ModelError::InvalidParameter {
                    name,
                    value,
                    reason: "must be finite",
                })
            }
        };
        match self {
            Signal::Zero => Ok(()),
            Signal::Constant { value } => check("value", *value),
            Signal::Sine {
                amplitude,
                frequency,
                phase,
                offset,
            } => {
                check("amplitude", *amplitude)?;
                check("frequency", *frequency)?;
                check("phase", *phase)?;
                check("offset", *offset)
            }
            Signal::Step { before, after, .. } => {
                check("before", *before)?;
                check("after", *after)
            }
            Signal::Ramp { initial, slope, .. } => {
                check("initial", *initial)?;
                check("slope", *slope)
            }
            Signal::Series { values } => values.iter().try_for_each(|v| check("values", *v)),
        }
    }
}

/// One channel of an exogenous input: `nu_k = signal(k) + noise_std * w_k`, `w_k ~ N(0, 1)`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Channel {
    /// The deterministic part.
    pub signal: Signal,
    /// Standard deviation of the additive Gaussian noise (0.1 in the paper).
    #[serde(default)]
    pub noise_std: f64,
}

/// A model of the `P` exogenous inputs: one [`Channel`] per input and a seed for the
/// noise (ChaCha8, so every run repeats exactly).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Disturbance {
    /// One channel per exogenous input.
    pub channels: Vec<Channel>,
    /// Seed of the noise generator.
    #[serde(default)]
    pub seed: u64,
}

impl Disturbance {
    /// The paper's single-channel disturbance `nu_k = 0.1 sin(0.1 k) + 0.1 w_k`.
    pub fn paper(seed: u64) -> Self {
        Self {
            channels: vec![Channel {
                signal: Signal::Sine {
                    amplitude: 0.1,
                    frequency: 0.1,
                    phase: 0.0,
                    offset: 0.0,
                },
                noise_std: 0.1,
            }],
            seed,
        }
    }

    /// Draw `steps` values: the actual disturbance and its deterministic part.
    ///
    /// # Errors
    /// [`ModelError::DimensionMismatch`] when the number of channels is not `P`,
    /// [`ModelError::InvalidParameter`] for a non-finite or negative noise level or signal
    /// parameter, [`ModelError::TooShort`] for a recorded series shorter than `steps`.
    pub fn realise<const P: usize>(&self, steps: usize) -> Result<Realisation<P>, ModelError> {
        if self.channels.len() != P {
            return Err(ModelError::DimensionMismatch {
                what: "disturbance channels",
                expected: P,
                got: self.channels.len(),
            });
        }
        for ch in &self.channels {
            ch.signal.validate()?;
            if !(ch.noise_std.is_finite() && ch.noise_std >= 0.0) {
                return Err(ModelError::InvalidParameter {
                    name: "noise_std",
                    value: ch.noise_std,
                    reason: "must be finite and non-negative",
                });
            }
        }
        let mut rng = ChaCha8Rng::seed_from_u64(self.seed);
        let mut actual = Vec::with_capacity(steps);
        let mut deterministic = Vec::with_capacity(steps);
        for k in 0..steps {
            let mut det = SVector::<f64, P>::zeros();
            let mut act = SVector::<f64, P>::zeros();
            for (j, ch) in self.channels.iter().enumerate() {
                let w: f64 = StandardNormal.sample(&mut rng);
                det[j] = ch.signal.value(k)?;
                act[j] = det[j] + ch.noise_std * w;
            }
            deterministic.push(det);
            actual.push(act);
        }
        Ok(Realisation {
            actual,
            deterministic,
        })
    }
}

/// One realisation of a [`Disturbance`] over a run.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Realisation<const P: usize> {
    /// The disturbance that acts on the plant, `nu_k`.
    pub actual: Vec<SVector<f64, P>>,
    /// Its deterministic part (the noise-free signal).
    pub deterministic: Vec<SVector<f64, P>>,
}

impl<const P: usize> Realisation<P> {
    /// Number of steps held.
    pub fn len(&self) -> usize {
        self.actual.len()
    }

    /// Whether it holds no step.
    pub fn is_empty(&self) -> bool {
        self.actual.is_empty()
    }
}
