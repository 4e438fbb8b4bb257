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
        mut input: impl FnMut(usize) -> SVector<f64, M>,
        mut exogenous: impl FnMut(usize) -> SVector<f64, P>,
        require_box: bool,
    ) -> Result<Self, ModelError> {
        check_finite("reference initial state", x0)?;
        let (xb, ub, vb) = (plant.state_box(), plant.input_box(), plant.exogenous_box());
        let mut states = Vec::with_capacity(steps + 1);
        let mut inputs = Vec::with_capacity(steps);
        let mut exo = Vec::with_capacity(steps);
        let mut x = *x0;
        if require_box {
            xb.check("reference state at step 0", &x)?;
        }
        states.push(x);
        for k in 0..steps {
            let u = input(k);
            let nu = exogenous(k);
            if require_box {
                ub.check(&format!("reference input at step {k}"), &u)?;
                vb.check(&format!("reference exogenous input at step {k}"), &nu)?;
            }
            x = plant.step(&x, &u, &nu)?;
            if require_box {
                xb.check(&format!("reference state at step {}", k + 1), &x)?;
            }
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
