//! Why a synthesis did not prove, and what to change: the data of
//! [`MetricError::Diagnosed`](crate::MetricError::Diagnosed).

use serde::{Deserialize, Serialize};

use crate::BetaAttempt;

/// A point `(x, u, nu)` of the boxes where the LMI binds, with its smallest eigenvalue.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct BindingPoint {
    /// The state.
    pub state: Vec<f64>,
    /// The input.
    pub input: Vec<f64>,
    /// The exogenous input.
    pub exogenous: Vec<f64>,
    /// The smallest eigenvalue of eq. tractable_con there at the requested `beta` (of the
    /// failing metric, or of the best proven one at a smaller `beta`), when known.
    pub eigenvalue: Option<f64>,
    /// Where it comes from (`"proof witness"`, `"sampled check"`, `"proven metric at beta
    /// = ..."`).
    pub source: String,
}

/// A combination `v^T x` of the states that the inputs cannot move at a point: `v` is
/// orthogonal to the controllability matrix `[B_u, A B_u, ..., A^{n-1} B_u]` of the
/// linearisation there, so `v^T dx_+ = lambda v^T dx` whatever the feedback.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Uncontrollable {
    /// The state.
    pub state: Vec<f64>,
    /// The input.
    pub input: Vec<f64>,
    /// The direction `v` (unit length).
    pub direction: Vec<f64>,
    /// `lambda = v^T A v`, the rate of that combination (contraction at rate `beta` needs
    /// `lambda^2 <= 1 - beta` there).
    pub rate: f64,
}

/// One change that can help, in the order of [`Diagnosis::advice`].
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(tag = "kind", rename_all = "snake_case")]
#[non_exhaustive]
pub enum Advice {
    /// A smaller `beta` (`proven`: one that proved with these settings).
    LowerBeta {
        /// A proven `beta`, when the search found one.
        proven: Option<f64>,
    },
    /// A higher degree of `W` (it depends on states, so its degree matters).
    RaiseWDegree {
        /// The degree now.
        from: u32,
    },
    /// Let `W` depend on more states (`needs_input_grid`: they are driven by the input, so
    /// the input box must be gridded too).
    MoreWStates {
        /// The states that could be added.
        states: Vec<usize>,
        /// Whether they need `input_grid_per_dim >= 2`.
        needs_input_grid: bool,
    },
    /// Grid the input box (the LMI depends on `u`, and is imposed only at the input nearest
    /// 0, or on a coarse grid).
    GridInputs {
        /// `input_grid_per_dim` now.
        from: usize,
    },
    /// Shrink the state box around the operating region (the LMI binds at `near`).
    ShrinkBox {
        /// The binding state, if known.
        near: Option<Vec<f64>>,
    },
    /// A direction the inputs cannot move: a model or box issue, no metric setting fixes it
    /// at that point.
    UncontrollableDirection(Uncontrollable),
}

impl std::fmt::Display for Advice {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            Advice::LowerBeta { proven: Some(b) } => {
                write!(f, "lower beta to {b:.4e} (proven with these settings)")
            }
            Advice::LowerBeta { proven: None } => write!(f, "lower beta"),
            Advice::RaiseWDegree { from } => {
                write!(f, "raise w_degree (now {from}; try {})", from + 2)
            }
            Advice::MoreWStates {
                states,
                needs_input_grid,
            } => {
                write!(f, "let W depend on more states (w_states: add {states:?})")?;
                if *needs_input_grid {
                    write!(f, ", which the input drives: with input_grid_per_dim >= 2")?;
                }
                Ok(())
            }
            Advice::GridInputs { from: 0 } => write!(
                f,
                "grid the input box (input_grid_per_dim = 3: the LMI depends on u and is imposed only at the input nearest 0)"
            ),
            Advice::GridInputs { from } => write!(
                f,
                "grid the input box finer (input_grid_per_dim = {}: the LMI depends on u)",
                from + 2
            ),
            Advice::ShrinkBox { near: Some(x) } => write!(
                f,
                "shrink the state box around the operating region (the LMI binds at x = {x:?})"
            ),
            Advice::ShrinkBox { near: None } => {
                write!(f, "shrink the state box around the operating region")
            }
            Advice::UncontrollableDirection(u) => write!(
                f,
                "the inputs cannot move the combination {:?} . x at x = {:?}, u = {:?} (rate {:.4}: contraction at rate beta needs rate^2 <= 1 - beta); change the model, the input or the box there",
                u.direction, u.state, u.input, u.rate
            ),
        }
    }
}

/// Why a synthesis at a fixed `beta` did not prove, and what to change.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Diagnosis {
    /// The `beta` asked for.
    pub beta: f64,
    /// What failed, in the synthesis' own words.
    pub failure: String,
    /// The largest `beta` the quick search proved with the same settings (`None`: none, or
    /// the search was skipped, see `searched`).
    pub proven_beta: Option<f64>,
    /// Whether the quick search ran.
    pub searched: bool,
    /// Where the LMI binds, when known.
    pub binding: Option<BindingPoint>,
    /// The changes that can help here, most promising first.
    pub advice: Vec<Advice>,
    /// The quick search's attempts.
    pub attempts: Vec<BetaAttempt>,
}

impl std::fmt::Display for Diagnosis {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(
            f,
            "no proven metric at beta = {}: {}",
            self.beta, self.failure
        )?;
        match (self.proven_beta, self.searched) {
            (Some(b), _) => write!(
                f,
                "; the largest beta that proved with these settings is {b:.4e} ({} attempts)",
                self.attempts.len()
            )?,
            (None, true) => write!(
                f,
                "; no smaller beta proved with these settings either ({} attempts)",
                self.attempts.len()
            )?,
            (None, false) => write!(f, "; the search for a smaller beta was skipped")?,
        }
        if let Some(b) = &self.binding {
            write!(
                f,
                "; the LMI binds at x = {:?}, u = {:?}, nu = {:?} ({}",
                b.state, b.input, b.exogenous, b.source
            )?;
            match b.eigenvalue {
                Some(e) => write!(f, ", smallest eigenvalue {e:.3e})")?,
                None => write!(f, ")")?,
            }
        }
        if !self.advice.is_empty() {
            write!(f, "; what can help, in order:")?;
            for (i, a) in self.advice.iter().enumerate() {
                write!(f, " ({}) {a}", i + 1)?;
            }
        }
        Ok(())
    }
}
