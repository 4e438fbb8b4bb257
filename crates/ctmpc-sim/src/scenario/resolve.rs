//! From a scenario's sections to what a run reads: the stage cost, the reference, the
//! disturbance and the price.

use ctmpc_model::{Disturbance, Plant, Realisation, Signal, Trajectory, TrajectoryGen};
use ctmpc_mpc::{EconomicCost, MpcError};
use nalgebra::SVector;

use super::sections::{CostKind, PRICE_SEED_SALT};
use super::{covers, dim, vector_of, Scenario};
use crate::SimError;

impl Scenario {
    /// The MPC controllers' stage cost for a plant with `N` states and `M` inputs.
    ///
    /// # Errors
    /// [`SimError::Dimension`] for a weight or price list of the wrong length,
    /// [`SimError::Invalid`] for a negative or non-finite weight, a non-finite price
    /// coefficient.
    pub fn cost<const N: usize, const M: usize>(&self) -> Result<EconomicCost<N, M>, SimError> {
        let c = &self.cost;
        let vec_or_zero =
            |key: &str, v: &Option<Vec<f64>>, d: usize| -> Result<Vec<f64>, SimError> {
                match v {
                    Some(v) => {
                        dim(key, d, v.len())?;
                        Ok(v.clone())
                    }
                    None => Ok(vec![0.0; d]),
                }
            };
        let q = vector_of::<N>(
            "cost.state_weights",
            &vec_or_zero("cost.state_weights", &c.state_weights, N)?,
        )?;
        let qn = match &c.terminal_weights {
            Some(v) => vector_of::<N>("cost.terminal_weights", v)?,
            None => q,
        };
        let cost = EconomicCost {
            input_energy: c
                .input_energy
                .unwrap_or(if c.kind == CostKind::InputEnergy {
                    1.0
                } else {
                    0.0
                }),
            state_weights: q,
            input_weights: vector_of::<M>(
                "cost.input_weights",
                &vec_or_zero("cost.input_weights", &c.input_weights, M)?,
            )?,
            terminal_weights: qn,
            price_input: vector_of::<M>(
                "cost.price_input",
                &vec_or_zero("cost.price_input", &c.price_input, M)?,
            )?,
            price_state: vector_of::<N>(
                "cost.price_state",
                &vec_or_zero("cost.price_state", &c.price_state, N)?,
            )?,
            price_constant: c.price_constant,
        };
        cost.validate().map_err(|e| match e {
            MpcError::InvalidSettings { name, .. } => SimError::invalid(name, e.to_string()),
            other => SimError::invalid("cost", other.to_string()),
        })?;
        Ok(cost)
    }

    /// The realised price of an `economic` cost over `len` steps (actual and
    /// deterministic part), its noise seeded by `seed` (default the disturbance's) mixed
    /// with a fixed salt; `None` for a cost without a price.
    ///
    /// # Errors
    /// [`SimError::TooShort`] for a recorded price series shorter than `len`,
    /// [`SimError::Io`] / [`SimError::Csv`] reading it.
    pub fn prices(
        &self,
        len: usize,
        seed: Option<u64>,
    ) -> Result<Option<Realisation<1>>, SimError> {
        self.checked_prices(len, seed)?
            .map(|d| d.realise::<1>(len).map_err(SimError::from))
            .transpose()
    }

    /// The price model of [`Scenario::prices`] as a one-channel disturbance (`None`
    /// without a price), its recorded series checked to cover `len` steps.
    ///
    /// # Errors
    /// As [`Scenario::prices`].
    pub fn checked_prices(
        &self,
        len: usize,
        seed: Option<u64>,
    ) -> Result<Option<Disturbance>, SimError> {
        let Some(ch) = &self.cost.price else {
            return Ok(None);
        };
        let channel = ch.channel("cost.price", &self.base_dir)?;
        covers(&channel.signal, len, &self.steps_formula(len), || {
            "recorded price series of cost.price".into()
        })?;
        Ok(Some(Disturbance {
            channels: vec![channel],
            seed: seed.unwrap_or(self.disturbance.seed) ^ PRICE_SEED_SALT,
        }))
    }

    /// The reference `x*_0, ..., x*_len` of `plant` (`len` steps; the runner asks for
    /// `T + N`).
    ///
    /// # Errors
    /// [`SimError::Dimension`], [`SimError::Model`] when the reference leaves the plant's
    /// boxes (with `require_box`) or is not finite.
    pub fn reference<Pl, const N: usize, const M: usize, const P: usize>(
        &self,
        plant: &Pl,
        len: usize,
    ) -> Result<Trajectory<N, M, P>, SimError>
    where
        Pl: Plant<N, M, P>,
    {
        let (x0, input, exo) = self.reference_parts::<N, M, P>(len)?;
        Ok(Trajectory::generate(
            plant,
            &x0,
            len,
            input,
            exo,
            self.reference.require_box,
        )?)
    }

    /// The reference of [`Scenario::reference`] step by step (the same states), with the
    /// box checks of `reference.require_box` when `check_boxes`; it is defined for `len`
    /// steps (recorded series are checked for that length).
    ///
    /// # Errors
    /// As [`Scenario::reference`] for its start.
    pub fn reference_gen<'a, Pl, const N: usize, const M: usize, const P: usize>(
        &self,
        plant: &'a Pl,
        len: usize,
        check_boxes: bool,
    ) -> Result<ReferenceGen<'a, Pl, N, M, P>, SimError>
    where
        Pl: Plant<N, M, P>,
    {
        let (x0, input, exo) = self.reference_parts::<N, M, P>(len)?;
        Ok(TrajectoryGen::new(
            plant,
            &x0,
            input,
            exo,
            check_boxes && self.reference.require_box,
        )?)
    }

    /// The reference's start and its input and exogenous sequences, checked to cover `len`
    /// steps.
    fn reference_parts<const N: usize, const M: usize, const P: usize>(
        &self,
        len: usize,
    ) -> Result<(SVector<f64, N>, SignalFn<M>, SignalFn<P>), SimError> {
        let x0 = vector_of("reference.start", &self.reference.start)?;
        let signals = |given: &[Signal], count: usize| -> Vec<Signal> {
            (0..count)
                .map(|i| given.get(i).cloned().unwrap_or(Signal::Zero))
                .collect()
        };
        let input = signals(&self.reference.input, M);
        let exo = signals(&self.reference.exogenous, P);
        for (key, list) in [("reference.input", &input), ("reference.exogenous", &exo)] {
            for s in list {
                covers(s, len, &self.steps_formula(len), || {
                    format!("recorded series `{key}`")
                })?;
            }
        }
        // Signals are validated and series are long enough: `value` cannot fail here (a
        // NaN would be reported by the reference generator as a non-finite input).
        fn value(s: &Signal, k: usize) -> f64 {
            s.value(k).unwrap_or(f64::NAN)
        }
        Ok((
            x0,
            Box::new(move |k| SVector::<f64, M>::from_fn(|i, _| value(&input[i], k))),
            Box::new(move |k| SVector::<f64, P>::from_fn(|i, _| value(&exo[i], k))),
        ))
    }

    /// The disturbance model with recorded series read from their CSV files.
    ///
    /// # Errors
    /// [`SimError::Io`] / [`SimError::Csv`] for a recorded series.
    pub fn disturbance(&self) -> Result<Disturbance, SimError> {
        let mut channels = Vec::with_capacity(self.disturbance.channels.len());
        for (i, ch) in self.disturbance.channels.iter().enumerate() {
            channels.push(ch.channel(&format!("disturbance.channels[{i}]"), &self.base_dir)?);
        }
        Ok(Disturbance {
            channels,
            seed: self.disturbance.seed,
        })
    }

    /// Realise the disturbance for `len` steps (the runner asks for `T + N`, so that the
    /// last forecast is covered), with the seed replaced by `seed` when given.
    ///
    /// # Errors
    /// [`SimError::TooShort`] when a recorded series (also a part of a `sum`) is shorter
    /// than `len`, and the errors of [`Scenario::disturbance`].
    pub fn realise<const P: usize>(
        &self,
        len: usize,
        seed: Option<u64>,
    ) -> Result<Realisation<P>, SimError> {
        Ok(self.checked_disturbance(len, seed)?.realise::<P>(len)?)
    }

    /// The disturbance model of [`Scenario::realise`] (seed overridden by `seed`), its
    /// recorded series checked to cover `len` steps: draw it with
    /// [`Disturbance::stream`] to read it step by step.
    ///
    /// # Errors
    /// As [`Scenario::realise`].
    pub fn checked_disturbance(
        &self,
        len: usize,
        seed: Option<u64>,
    ) -> Result<Disturbance, SimError> {
        let mut d = self.disturbance()?;
        if let Some(seed) = seed {
            d.seed = seed;
        }
        for (i, ch) in d.channels.iter().enumerate() {
            covers(&ch.signal, len, &self.steps_formula(len), || {
                format!("recorded series of disturbance.channels[{i}]")
            })?;
        }
        Ok(d)
    }
}

/// A boxed signal sequence of the reference ([`Scenario::reference_gen`]).
pub type SignalFn<const D: usize> = Box<dyn FnMut(usize) -> SVector<f64, D> + Send>;

/// The reference generated step by step ([`Scenario::reference_gen`]).
pub type ReferenceGen<'a, Pl, const N: usize, const M: usize, const P: usize> =
    TrajectoryGen<'a, Pl, SignalFn<M>, SignalFn<P>, N, M, P>;
