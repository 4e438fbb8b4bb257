//! Settings of the metric synthesis: basis, grid, objective, verification, solver.

use serde::{Deserialize, Serialize};

use crate::{MetricError, ProofSettings};

/// The most verification points that get a local grid ([`SynthesisSettings::verify_local_points`]).
pub(crate) const MAX_LOCAL_POINTS: usize = 10_000;
/// The most points per axis of a local grid ([`SynthesisSettings::verify_local_per_dim`]).
pub(crate) const MAX_LOCAL_PER_DIM: usize = 64;
/// The most cutting-plane re-solves ([`SynthesisSettings::max_rounds`]).
pub(crate) const MAX_ROUNDS: usize = 1_000;

/// What the SDP optimises.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(tag = "kind", rename_all = "snake_case", deny_unknown_fields)]
pub enum Objective {
    /// (a) The smallest condition-number bound: fix `w_lo` ([`SynthesisSettings::w_lo`],
    /// 1 by default) and minimise `w_hi` subject to eq. tractable_con and
    /// `w_lo I <= W(x) <= w_hi I`. This makes `sqrt(m_hi / m_lo) = sqrt(w_hi / w_lo)` in the
    /// exponential bound of Cor. cccontroller small.
    ConditionNumber,
    /// (b) The L2 gain of Cor. dd_synth: minimise `alpha^2 + w_hi_weight * w_hi / w_lo`
    /// subject to eq. LMI_dd (which contains eq. tractable_con as a principal block) and
    /// `w_lo I <= W(x) <= w_hi I`. eq. LMI_dd is not scale invariant (its identity blocks fix
    /// the scale of `W`), so `w_lo` must suit the problem: `1e-6` for Lotka-Volterra
    /// (`1e-3` is infeasible there).
    L2Gain {
        /// Weight of `w_hi / w_lo` in the objective; a small positive value keeps `w_hi`
        /// from drifting on the flat optimal face (`0` minimises `alpha^2` alone).
        w_hi_weight: f64,
    },
}

/// clarabel's settings that matter here (everything else keeps clarabel's default).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct SolverSettings {
    /// Interior-point iteration limit.
    pub max_iter: u32,
    /// Time limit per solve in seconds (`0` = none).
    pub time_limit_s: f64,
    /// Absolute and relative duality-gap tolerance.
    pub tol_gap: f64,
    /// Primal/dual feasibility tolerance.
    pub tol_feas: f64,
    /// Print clarabel's iteration log.
    pub verbose: bool,
}

impl Default for SolverSettings {
    fn default() -> Self {
        Self {
            max_iter: 200,
            time_limit_s: 0.0,
            tol_gap: 1e-8,
            tol_feas: 1e-8,
            verbose: false,
        }
    }
}

/// Settings of [`crate::synthesize`]. Plain data: `Default`, [`SynthesisSettings::validate`],
/// serde. Dimension checks against the plant happen in [`crate::synthesize`].
///
/// The defaults are the condition-number objective with `W` of degree 2 over the states the
/// input does not act on, `L` of degree 2 over all states, `beta = 0.1` and a 10-per-axis
/// synthesis grid; [`SynthesisSettings::lotka_volterra`] is the tuned preset for the paper's
/// example.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct SynthesisSettings {
    /// Contraction rate `beta` in `(0, 1)` of eq. tractable_con.
    pub beta: f64,
    /// What to optimise.
    pub objective: Objective,
    /// Total degree of the monomial basis `phi_j` of `W(x)`.
    pub w_degree: u32,
    /// The states `W` depends on. `None`: the states the input does not act on (zero rows
    /// of `B_u` at every synthesis point), so that `W_+ = W(x_{k+1})` does not depend on
    /// `u`. Naming an input-driven state requires [`SynthesisSettings::input_grid_per_dim`].
    pub w_states: Option<Vec<usize>>,
    /// Total degree of the monomial basis `psi_j` of `L(x)`.
    pub l_degree: u32,
    /// The states `L` depends on. `None`: all states.
    pub l_states: Option<Vec<usize>>,
    /// Points per axis of the tensor synthesis grid over the state box (`>= 2`).
    pub grid_per_dim: usize,
    /// Extra synthesis points (each of the plant's state dimension, inside the state box).
    pub extra_points: Vec<Vec<f64>>,
    /// Points per axis of a tensor grid over the input box at which the LMI is imposed for
    /// every state point. `0`: a single input (the point of the input box nearest to 0),
    /// which is exact when `W` does not depend on input-driven states and `B_u` is
    /// constant. Must be `>= 2` (or `0`) and is required when `W` depends on an
    /// input-driven state.
    pub input_grid_per_dim: usize,
    /// Fixed lower bound `w_lo` in `w_lo I <= W(x)`: it fixes the scale of `W`. `1` for the
    /// condition-number objective; about `1e-6` for the L2-gain objective.
    pub w_lo: f64,
    /// Margin of the LMIs, relative to `w_lo`: the LMI is imposed as `>= margin * w_lo * I`
    /// at every synthesis point (the strict inequality of eq. tractable_con).
    pub margin: f64,
    /// Refinement of the verification grid: `verify_refinement * (grid_per_dim - 1) + 1`
    /// points per axis (`>= 4`).
    pub verify_refinement: usize,
    /// Number of seeded random verification points in the state box.
    pub verify_random_points: usize,
    /// Seed of the random verification points.
    pub seed: u64,
    /// Local refinement: after each solve, the worst `verify_local_points` verification
    /// points (spread out) get a local tensor grid of `verify_local_per_dim` points per
    /// axis over their verification-grid cell, which finds dips of the LMI between the
    /// verification points. These points stay in the verification set.
    pub verify_local_points: usize,
    /// Points per axis of each local grid (`>= 3` when local refinement is on).
    pub verify_local_per_dim: usize,
    /// Maximum number of cutting-plane re-solves after the first solve.
    pub max_rounds: usize,
    /// Maximum number of violating verification points added per round.
    pub max_cuts_per_round: usize,
    /// A verification point becomes a cut when the smallest eigenvalue of its LMI is below
    /// `cut_fraction * margin * w_lo` (in `[0, 1]`): `0` cuts only violations, larger
    /// values keep a safety margin between the verification points.
    pub cut_fraction: f64,
    /// clarabel's settings.
    pub solver: SolverSettings,
    /// End the synthesis with a proof on the whole box ([`crate::prove`]); `false` returns
    /// a metric that is only sampled (it carries no proof, and loading its file requires
    /// the explicit unproven loader).
    pub prove: bool,
    /// Re-solves with cuts at the cells the proof could not decide, before giving up with
    /// [`MetricError::NotProven`].
    pub max_proof_rounds: usize,
    /// Settings of the proof.
    pub proof: ProofSettings,
}

impl Default for SynthesisSettings {
    fn default() -> Self {
        Self {
            beta: 0.1,
            objective: Objective::ConditionNumber,
            w_degree: 2,
            w_states: None,
            l_degree: 2,
            l_states: None,
            grid_per_dim: 10,
            extra_points: Vec::new(),
            input_grid_per_dim: 0,
            w_lo: 1.0,
            margin: 1e-3,
            verify_refinement: 4,
            verify_random_points: 500,
            seed: 1,
            verify_local_points: 24,
            verify_local_per_dim: 9,
            max_rounds: 8,
            max_cuts_per_round: 64,
            cut_fraction: 0.5,
            solver: SolverSettings::default(),
            prove: true,
            max_proof_rounds: 8,
            proof: ProofSettings::default(),
        }
    }
}

impl SynthesisSettings {
    /// The tuned preset for the paper's Lotka-Volterra example (`x in [0.1, 2]^2`,
    /// `u in [-1, 1]`, `beta = 0.1`): `W(x_2)` of degree 4, `L(x)` of degree 2, a
    /// 12 x 12 grid, condition-number objective. Use [`SynthesisSettings::with_l2_gain`]
    /// for the L2-gain objective.
    pub fn lotka_volterra() -> Self {
        Self {
            w_degree: 4,
            l_degree: 2,
            grid_per_dim: 12,
            ..Self::default()
        }
    }

    /// The preset for the quadruple-tank process (4 states, 2 inputs): `beta = 0.05` per
    /// sampling period, `L(x)` affine in the four levels, a coarse 3^4 grid (81 points) that
    /// the cutting planes and the proof refine. Every level is moved by a pump, so `W`
    /// may not depend on any state (`W_+ = W(x_+)` would depend on `u`): the synthesis
    /// makes it constant (docs/theory.md, "Metrics for fully actuated plants").
    pub fn quadruple_tank() -> Self {
        Self {
            beta: 0.05,
            w_degree: 0,
            l_degree: 1,
            grid_per_dim: 3,
            ..Self::default()
        }
    }

    /// The same settings with the L2-gain objective of Cor. dd_synth, `w_lo = 1e-6` (the
    /// scale eq. LMI_dd needs for Lotka-Volterra) and a small weight on `w_hi`.
    pub fn with_l2_gain(self) -> Self {
        Self {
            objective: Objective::L2Gain { w_hi_weight: 1e-8 },
            w_lo: 1e-6,
            ..self
        }
    }

    /// Check the settings that do not depend on the plant.
    ///
    /// # Errors
    /// [`MetricError::InvalidSettings`] saying which field to change.
    pub fn validate(&self) -> Result<(), MetricError> {
        let bad = |msg: String| Err(MetricError::InvalidSettings(msg));
        if !(self.beta > 0.0 && self.beta <= 1.0) {
            return bad(format!("beta = {} must lie in (0, 1]", self.beta));
        }
        if self.w_degree > 8 || self.l_degree > 8 {
            return bad(format!(
                "w_degree = {} and l_degree = {} must be at most 8",
                self.w_degree, self.l_degree
            ));
        }
        if self.grid_per_dim < 2 {
            return bad(format!(
                "grid_per_dim = {} must be at least 2",
                self.grid_per_dim
            ));
        }
        if self.input_grid_per_dim == 1 {
            return bad("input_grid_per_dim must be 0 (nominal input) or >= 2".into());
        }
        if !(self.w_lo.is_finite() && self.w_lo > 0.0) {
            return bad(format!("w_lo = {} must be finite and positive", self.w_lo));
        }
        if !(self.margin.is_finite() && self.margin >= 0.0) {
            return bad(format!(
                "margin = {} must be finite and non-negative",
                self.margin
            ));
        }
        if self.verify_refinement < 4 {
            return bad(format!(
                "verify_refinement = {} must be at least 4 (the verification grid is at least 4x finer)",
                self.verify_refinement
            ));
        }
        if self.verify_local_points > 0 && self.verify_local_per_dim < 3 {
            return bad(format!(
                "verify_local_per_dim = {} must be at least 3 when verify_local_points > 0",
                self.verify_local_per_dim
            ));
        }
        if self.max_cuts_per_round == 0 {
            return bad("max_cuts_per_round must be at least 1".into());
        }
        // Counts that size allocations or loops: sane limits before any work (a count
        // such as verify_random_points = 4294967296 would allocate 64 GB).
        let max_points = crate::grid::MAX_GRID_POINTS;
        for (name, value, limit) in [
            ("grid_per_dim", self.grid_per_dim, max_points),
            ("input_grid_per_dim", self.input_grid_per_dim, max_points),
            ("verify_refinement", self.verify_refinement, max_points),
            (
                "verify_random_points",
                self.verify_random_points,
                max_points,
            ),
            (
                "verify_local_points",
                self.verify_local_points,
                MAX_LOCAL_POINTS,
            ),
            (
                "verify_local_per_dim",
                self.verify_local_per_dim,
                MAX_LOCAL_PER_DIM,
            ),
            ("extra_points", self.extra_points.len(), max_points),
            ("max_rounds", self.max_rounds, MAX_ROUNDS),
            ("max_cuts_per_round", self.max_cuts_per_round, max_points),
        ] {
            if value > limit {
                return bad(format!("{name} = {value} must be at most {limit}"));
            }
        }
        if !(0.0..=1.0).contains(&self.cut_fraction) {
            return bad(format!(
                "cut_fraction = {} must lie in [0, 1]",
                self.cut_fraction
            ));
        }
        if let Objective::L2Gain { w_hi_weight } = self.objective {
            if !(w_hi_weight.is_finite() && w_hi_weight >= 0.0) {
                return bad(format!(
                    "L2Gain w_hi_weight = {w_hi_weight} must be finite and non-negative"
                ));
            }
        }
        self.proof.validate()?;
        if self.max_proof_rounds > 100 {
            return bad(format!(
                "max_proof_rounds = {} must be at most 100",
                self.max_proof_rounds
            ));
        }
        let s = &self.solver;
        if s.max_iter == 0 {
            return bad("solver.max_iter must be at least 1".into());
        }
        if !(s.time_limit_s.is_finite() && s.time_limit_s >= 0.0) {
            return bad("solver.time_limit_s must be finite and >= 0 (0 = none)".into());
        }
        if !(s.tol_gap > 0.0 && s.tol_gap < 1.0 && s.tol_feas > 0.0 && s.tol_feas < 1.0) {
            return bad("solver tolerances must lie in (0, 1)".into());
        }
        for (name, states) in [("w_states", &self.w_states), ("l_states", &self.l_states)] {
            if let Some(v) = states {
                let mut s = v.clone();
                s.sort_unstable();
                s.dedup();
                if s.len() != v.len() {
                    return bad(format!("{name} = {v:?} repeats a state"));
                }
            }
        }
        Ok(())
    }
}

/// Which `beta` a search looks for ([`BetaSearch::beta`]).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum BetaTarget {
    /// The settings' own `beta` ([`SynthesisSettings::beta`]); a failure is diagnosed.
    #[default]
    Fixed,
    /// The largest `beta` that proves (and, with a [`UsableRegion`], the largest usable
    /// one), starting from the settings' `beta`.
    Max,
}

/// A search over `beta` and the basis of `W` around [`crate::synthesize`]
/// ([`crate::synthesize_search`]). Plain data: `Default`, [`BetaSearch::validate`], serde.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct BetaSearch {
    /// The settings' `beta`, or the largest that proves.
    pub beta: BetaTarget,
    /// Relative precision of the bracket `[proven, refuted]`: the search stops once
    /// `refuted <= proven * (1 + beta_tolerance)`.
    pub beta_tolerance: f64,
    /// The smallest `beta` tried: when nothing down to it proves, the search ends with
    /// [`MetricError::NothingProven`].
    pub beta_min: f64,
    /// Try `W` of degree 2, 4 and 6 instead of the settings' `w_degree`.
    pub w_degree_auto: bool,
    /// Try `W` on the states the input does not act on and on all states (with a gridded
    /// input box) instead of the settings' `w_states`.
    pub w_states_auto: bool,
    /// When a fixed `beta` fails: search for the largest `beta` that proves with the same
    /// settings, to name it in the error (`false` skips it: a faster, less helpful error).
    pub diagnose_search: bool,
}

impl Default for BetaSearch {
    fn default() -> Self {
        Self {
            beta: BetaTarget::Fixed,
            beta_tolerance: 0.05,
            beta_min: 1e-4,
            w_degree_auto: false,
            w_states_auto: false,
            diagnose_search: true,
        }
    }
}

impl BetaSearch {
    /// The search for the largest provable `beta` with the defaults otherwise.
    pub fn max() -> Self {
        Self {
            beta: BetaTarget::Max,
            ..Self::default()
        }
    }

    /// Check the settings.
    ///
    /// # Errors
    /// [`MetricError::InvalidSettings`] naming the field.
    pub fn validate(&self) -> Result<(), MetricError> {
        let bad = |m: String| Err(MetricError::InvalidSettings(m));
        if !(self.beta_tolerance > 0.0 && self.beta_tolerance <= 1.0) {
            return bad(format!(
                "beta_tolerance = {} must lie in (0, 1] (a relative precision, 0.05 = 5%)",
                self.beta_tolerance
            ));
        }
        if !(self.beta_min > 0.0 && self.beta_min < 1.0) {
            return bad(format!("beta_min = {} must lie in (0, 1)", self.beta_min));
        }
        Ok(())
    }
}

/// Where the contracting feedback must stay inside the input box for a `beta` to be
/// *usable*: reference states with their inputs, and a neighbourhood of each.
///
/// The check ([`crate::input_demand`]) integrates the differential feedback along the
/// straight line from the reference state `x_r` to each corner `x` of the neighbourhood
/// `x_r + [-radius, radius]` (clipped to the state box): `u = u_r + int_0^1 K(x_r + s (x -
/// x_r)) (x - x_r) ds` (Simpson's rule), and compares `u` with `U`. It samples: a `beta`
/// that passes is usable at the checked points, not proven usable everywhere.
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct UsableRegion {
    /// Reference states (each of the plant's state dimension).
    pub states: Vec<Vec<f64>>,
    /// The reference input at each state (each of the plant's input dimension).
    pub inputs: Vec<Vec<f64>>,
    /// Half-width of the neighbourhood per state (non-negative).
    pub radius: Vec<f64>,
}
