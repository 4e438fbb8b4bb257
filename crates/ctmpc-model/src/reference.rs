//! Feasible reference trajectories `x*_{k+1} = f(x*_k) + B_u u*_k + B_nu nu*_k`.

use nalgebra::SVector;
use serde::{Deserialize, Serialize};

use crate::{check_finite, ModelError, Plant};

/// A state-input-exogenous trajectory of a plant: `states[k+1] = step(states[k],
/// inputs[k], exogenous[k])`, with `states.len() = inputs.len() + 1`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Trajectory<const N: usize, const M: usize, const P: usize> {
    /// `x*_0, ..., x*_T`.
    pub states: Vec<SVector<f64, N>>,
    /// `u*_0, ..., u*_{T-1}`.
    pub inputs: Vec<SVector<f64, M>>,
    /// `nu*_0, ..., nu*_{T-1}`.
    pub exogenous: Vec<SVector<f64, P>>,
}

impl<const N: usize, const M: usize, const P: usize> Trajectory<N, M, P> {
    /// Generate a feasible reference of `steps` steps from `x0` under the input and
    /// exogenous sequences `input(k)`, `exogenous(k)` (the paper's reference: Lotka-Volterra
    /// from `(0.99, 0.99)` with `u* = nu* = 0`). With `require_box`, every state, input and
    /// exogenous value must lie in the plant's boxes.
    ///
    /// # Errors
    /// [`ModelError::NonFinite`] for NaN data, [`ModelError::OutOfBox`] naming the step
    /// when `require_box` and the trajectory leaves a box.
    pub fn generate<Pl: Plant<N, M, P>>(
        plant: &Pl,
        x0: &SVector<f64, N>,
        steps: usize,
        input: impl FnMut(usize) -> SVector<f64, M>,
        exogenous: impl FnMut(usize) -> SVector<f64, P>,
        require_box: bool,
    ) -> Result<Self, ModelError> {
        let mut gen = TrajectoryGen::new(plant, x0, input, exogenous, require_box)?;
        let mut states = Vec::with_capacity(steps + 1);
        let mut inputs = Vec::with_capacity(steps);
        let mut exo = Vec::with_capacity(steps);
        states.push(*x0);
        for _ in 0..steps {
            let (u, nu, x) = gen.next_step()?;
            states.push(x);
            inputs.push(u);
            exo.push(nu);
        }
        Ok(Self {
            states,
            inputs,
            exogenous: exo,
        })
    }

    /// Number of steps `T` (the trajectory holds `T + 1` states).
    pub fn steps(&self) -> usize {
        self.inputs.len()
    }

    /// The window `x*_k, ..., x*_{k+len-1}` of states.
    ///
    /// # Errors
    /// [`ModelError::TooShort`] when the trajectory ends before `k + len`.
    pub fn state_window(&self, k: usize, len: usize) -> Result<&[SVector<f64, N>], ModelError> {
        self.states
            .get(k..k.saturating_add(len))
            .ok_or(ModelError::TooShort {
                what: "reference trajectory",
                needed: k.saturating_add(len),
                got: self.states.len(),
            })
    }

    /// The largest one-step residual `|x_{k+1} - step(x_k, u_k, nu_k)|` (0 for a
    /// trajectory of the plant; a check that a reference loaded from elsewhere is feasible).
    pub fn feasibility_residual<Pl: Plant<N, M, P>>(&self, plant: &Pl) -> f64 {
        (0..self.steps())
            .map(|k| {
                let pred =
                    plant.step_unchecked(&self.states[k], &self.inputs[k], &self.exogenous[k]);
                (self.states[k + 1] - pred).norm()
            })
            .fold(0.0, f64::max)
    }
}

/// One step of a [`TrajectoryGen`]: `(u*_k, nu*_k, x*_{k+1})`.
pub type TrajectoryStep<const N: usize, const M: usize, const P: usize> =
    (SVector<f64, M>, SVector<f64, P>, SVector<f64, N>);

/// A reference trajectory generated step by step ([`Trajectory::generate`] one step at a
/// time, in memory that does not grow with the steps): `x*_{k+1} = step(x*_k, u*_k, nu*_k)`.
#[derive(Debug, Clone)]
pub struct TrajectoryGen<'a, Pl, FI, FE, const N: usize, const M: usize, const P: usize> {
    plant: &'a Pl,
    input: FI,
    exogenous: FE,
    require_box: bool,
    x: SVector<f64, N>,
    k: usize,
}

impl<'a, Pl, FI, FE, const N: usize, const M: usize, const P: usize>
    TrajectoryGen<'a, Pl, FI, FE, N, M, P>
where
    Pl: Plant<N, M, P>,
    FI: FnMut(usize) -> SVector<f64, M>,
    FE: FnMut(usize) -> SVector<f64, P>,
{
    /// Start at `x*_0 = x0` under the input and exogenous sequences `input(k)`,
    /// `exogenous(k)`; with `require_box`, every state, input and exogenous value must
    /// lie in the plant's boxes.
    ///
    /// # Errors
    /// [`ModelError::NonFinite`] for a NaN start, [`ModelError::OutOfBox`] for a start
    /// outside the state box (with `require_box`).
    pub fn new(
        plant: &'a Pl,
        x0: &SVector<f64, N>,
        input: FI,
        exogenous: FE,
        require_box: bool,
    ) -> Result<Self, ModelError> {
        check_finite("reference initial state", x0)?;
        if require_box {
            plant.state_box().check("reference state at step 0", x0)?;
        }
        Ok(Self {
            plant,
            input,
            exogenous,
            require_box,
            x: *x0,
            k: 0,
        })
    }

    /// The step `k` whose input comes next (`x*_k` is the current state).
    pub fn step(&self) -> usize {
        self.k
    }

    /// The current state `x*_k`.
    pub fn state(&self) -> SVector<f64, N> {
        self.x
    }

    /// Take step `k`: returns `(u*_k, nu*_k, x*_{k+1})`.
    ///
    /// # Errors
    /// [`ModelError::NonFinite`] for NaN data, [`ModelError::OutOfBox`] naming the step
    /// when `require_box` and the trajectory leaves a box.
    pub fn next_step(&mut self) -> Result<TrajectoryStep<N, M, P>, ModelError> {
        let k = self.k;
        let u = (self.input)(k);
        let nu = (self.exogenous)(k);
        if self.require_box {
            self.plant
                .input_box()
                .check(&format!("reference input at step {k}"), &u)?;
            self.plant
                .exogenous_box()
                .check(&format!("reference exogenous input at step {k}"), &nu)?;
        }
        let x = self.plant.step(&self.x, &u, &nu)?;
        if self.require_box {
            self.plant
                .state_box()
                .check(&format!("reference state at step {}", k + 1), &x)?;
        }
        self.x = x;
        self.k += 1;
        Ok((u, nu, x))
    }
}
