//! Exogenous-input signals: a deterministic part plus seeded Gaussian noise, e.g. the
//! paper's `nu_k = 0.1 sin(0.1 k) + 0.1 w_k` (Section V), or a sum of parts such as that
//! sine plus a step ([`Signal::Sum`]).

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
    /// The sum of its parts, `sum_i parts[i](k)`: e.g. the paper's sine plus a step. A
    /// part may be any signal (a recorded series keeps its end: asking past the end of
    /// any part is an error), a sum included, up to [`Signal::MAX_SUM_DEPTH`] sums deep
    /// and [`Signal::MAX_SUM_PARTS`] parts in all; [`Signal::validate`] refuses an empty
    /// or larger sum.
    Sum {
        /// The parts (at least one).
        parts: Vec<Signal>,
    },
}

impl Signal {
    /// The deepest nesting of `sum` signals [`Signal::validate`] accepts: a sum of plain
    /// signals is 1 deep, a sum with a sum among its parts 2 deep.
    pub const MAX_SUM_DEPTH: usize = 4;

    /// The most parts [`Signal::validate`] accepts in one signal, counted over every
    /// sum in it (a sum of a sine and a sum of two steps holds 4 parts).
    pub const MAX_SUM_PARTS: usize = 64;

    /// The signal at step `k`.
    ///
    /// # Errors
    /// [`ModelError::TooShort`] when a recorded series (also one inside a sum) ends
    /// before `k`; [`ModelError::InvalidSignal`] when the value is not a finite number:
    /// the parts of a sum add up beyond the range of `f64` (finite parts of `1e308`
    /// each), or finite parameters give an infinite or undefined value at step `k`
    /// (`frequency = -1e308`: `frequency * k` overflows and its sine is undefined; a ramp
    /// whose `slope * (k - start)` overflows).
    pub fn value(&self, k: usize) -> Result<f64, ModelError> {
        let v = self.raw_value(k)?;
        if v.is_finite() {
            Ok(v)
        } else {
            Err(ModelError::InvalidSignal {
                path: String::new(),
                reason: format!(
                    "is {v} at step {k} (its parameters are finite but the value leaves the range of a number); use smaller parameters (a frequency, slope or amplitude of a size the run can reach)"
                ),
            })
        }
    }

    /// The first step `k < len` at which [`Signal::value`] fails, with its error: a
    /// signal checked over a run before the run (`Ok(())`: defined and finite at every
    /// step `0..len`).
    ///
    /// # Errors
    /// As [`Signal::value`], for the first such step.
    pub fn check_over(&self, len: usize) -> Result<(), ModelError> {
        (0..len).try_for_each(|k| self.value(k).map(|_| ()))
    }

    /// [`Signal::value`] without the finiteness check of the result.
    fn raw_value(&self, k: usize) -> Result<f64, ModelError> {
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
            Signal::Sum { parts } => {
                let sum = parts
                    .iter()
                    .try_fold(0.0, |sum, part| Ok::<_, ModelError>(sum + part.value(k)?))?;
                if !sum.is_finite() {
                    return Err(ModelError::InvalidSignal {
                        path: String::new(),
                        reason: format!(
                            "its parts add up to {sum} at step {k}, beyond the range of a number; use smaller parts"
                        ),
                    });
                }
                sum
            }
        })
    }

    /// The number of steps `k = 0, 1, ...` at which the signal is defined: the length of
    /// its shortest recorded series (also inside a sum), `None` when it is defined at
    /// every step.
    pub fn defined_steps(&self) -> Option<usize> {
        match self {
            Signal::Series { values } => Some(values.len()),
            Signal::Sum { parts } => parts.iter().filter_map(Signal::defined_steps).min(),
            _ => None,
        }
    }

    /// Check that every parameter is finite and that every `sum` has at least one part,
    /// is at most [`Signal::MAX_SUM_DEPTH`] sums deep and holds at most
    /// [`Signal::MAX_SUM_PARTS`] parts in all. The parts are checked before they are
    /// descended into, so that no input makes the check recurse deeper than the limit.
    ///
    /// # Errors
    /// [`ModelError::InvalidParameter`] naming the parameter of a signal that is not a
    /// sum; [`ModelError::InvalidSignal`] for a sum that breaks a limit or holds an
    /// invalid part (naming the part, `parts[1].parts[0]`).
    pub fn validate(&self) -> Result<(), ModelError> {
        let mut count = 0;
        self.validate_within(1, &mut String::new(), &mut count)
    }

    /// [`Signal::validate`] of a signal at sum nesting `depth` (1 at the top) and at
    /// `path` within the top signal; `count` counts the parts seen so far.
    fn validate_within(
        &self,
        depth: usize,
        path: &mut String,
        count: &mut usize,
    ) -> Result<(), ModelError> {
        let Signal::Sum { parts } = self else {
            return self.validate_plain().map_err(|e| {
                if path.is_empty() {
                    e
                } else {
                    ModelError::InvalidSignal {
                        path: path.clone(),
                        reason: e.to_string(),
                    }
                }
            });
        };
        let refuse = |path: &String, reason: String| ModelError::InvalidSignal {
            path: path.clone(),
            reason,
        };
        if parts.is_empty() {
            return Err(refuse(
                path,
                "a `sum` needs at least one signal in `parts`; add one or use `kind = \"zero\"`"
                    .into(),
            ));
        }
        if depth > Self::MAX_SUM_DEPTH {
            return Err(refuse(
                path,
                format!(
                    "`sum` signals are nested more than {} deep; move the parts of the inner sums into the outer `parts`",
                    Self::MAX_SUM_DEPTH
                ),
            ));
        }
        *count += parts.len();
        if *count > Self::MAX_SUM_PARTS {
            return Err(refuse(
                path,
                format!(
                    "holds more than {} parts in all; combine parts (a sum of steps is one step per jump) or record the signal as a `series`",
                    Self::MAX_SUM_PARTS
                ),
            ));
        }
        for (i, part) in parts.iter().enumerate() {
            let len = path.len();
            path.push_str(&format!(".parts[{i}]"));
            part.validate_within(depth + 1, path, count)?;
            path.truncate(len);
        }
        Ok(())
    }

    /// The finiteness check of a signal that is not a sum.
    fn validate_plain(&self) -> Result<(), ModelError> {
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
            // Checked by `validate_within`, which does not call this for a sum.
            Signal::Sum { .. } => Ok(()),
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

    /// Draw `steps` values: the actual disturbance and its deterministic part (the first
    /// `steps` values of [`Disturbance::stream`]).
    ///
    /// # Errors
    /// As [`Disturbance::stream`] and [`RealisationStream::next_values`] (a recorded
    /// series, also inside a sum, shorter than `steps`).
    pub fn realise<const P: usize>(&self, steps: usize) -> Result<Realisation<P>, ModelError> {
        let mut stream = self.stream::<P>()?;
        let mut actual = Vec::with_capacity(steps);
        let mut deterministic = Vec::with_capacity(steps);
        for _ in 0..steps {
            let (act, det) = stream.next_values()?;
            deterministic.push(det);
            actual.push(act);
        }
        Ok(Realisation {
            actual,
            deterministic,
        })
    }

    /// The realisation step by step, in memory that does not grow with the steps drawn.
    ///
    /// # Errors
    /// [`ModelError::DimensionMismatch`] when the number of channels is not `P`,
    /// [`ModelError::InvalidParameter`] for a non-finite or negative noise level or signal
    /// parameter, [`ModelError::InvalidSignal`] for a `sum` that [`Signal::validate`]
    /// refuses.
    pub fn stream<const P: usize>(&self) -> Result<RealisationStream<'_, P>, ModelError> {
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
        Ok(RealisationStream {
            channels: &self.channels,
            rng: ChaCha8Rng::seed_from_u64(self.seed),
            k: 0,
        })
    }
}

/// A [`Disturbance`] drawn step by step ([`Disturbance::stream`]): the same values as
/// [`Disturbance::realise`], one step at a time.
#[derive(Debug, Clone)]
pub struct RealisationStream<'a, const P: usize> {
    channels: &'a [Channel],
    rng: ChaCha8Rng,
    k: usize,
}

impl<const P: usize> RealisationStream<'_, P> {
    /// The step the next values are drawn for.
    pub fn step(&self) -> usize {
        self.k
    }

    /// The actual disturbance and its deterministic part at the next step.
    ///
    /// # Errors
    /// [`ModelError::TooShort`] for a recorded series (also inside a sum) that ends
    /// before this step.
    pub fn next_values(&mut self) -> Result<(SVector<f64, P>, SVector<f64, P>), ModelError> {
        let mut det = SVector::<f64, P>::zeros();
        let mut act = SVector::<f64, P>::zeros();
        for (j, ch) in self.channels.iter().enumerate() {
            let w: f64 = StandardNormal.sample(&mut self.rng);
            det[j] = ch.signal.value(self.k)?;
            act[j] = det[j] + ch.noise_std * w;
        }
        self.k += 1;
        Ok((act, det))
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
