//! The synthesis report stored in the metric artifact.

use serde::{Deserialize, Serialize};

use crate::Objective;

/// One SDP solve of the cutting-plane loop.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct RoundReport {
    /// Round number (0 = the first solve on the synthesis grid).
    pub round: usize,
    /// Number of state points in the SDP.
    pub state_points: usize,
    /// Number of samples `(x, u, nu)` (one LMI block each).
    pub samples: usize,
    /// Number of PSD cones (LMI blocks plus bound blocks).
    pub cones: usize,
    /// Number of decision variables.
    pub variables: usize,
    /// The mapped solver status.
    pub status: SolveStatus,
    /// clarabel's status, verbatim.
    pub clarabel_status: String,
    /// clarabel's interior-point iterations.
    pub iterations: u32,
    /// clarabel's solve time in seconds.
    pub solve_time_s: f64,
    /// Assembly + setup + solve wall time in seconds.
    pub wall_time_s: f64,
    /// The SDP's objective value.
    pub objective: f64,
    /// Smallest eigenvalue of the imposed LMI over the verification points after this solve.
    pub verified_margin: f64,
    /// Number of verification points added as cuts after this round.
    pub cuts_added: usize,
}

/// What the synthesis did and what it certified. Margins are smallest eigenvalues of the
/// LMI matrices (not divided by anything), over the synthesis points, the verification
/// grid (`verify_refinement` times finer per axis) and the random verification points.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct SynthesisReport {
    /// The plant's name.
    pub plant: String,
    /// The objective that was optimised.
    pub objective: Objective,
    /// Contraction rate `beta`.
    pub beta: f64,
    /// States `W` depends on.
    pub w_states: Vec<usize>,
    /// Total degree of `W`.
    pub w_degree: u32,
    /// States `L` depends on.
    pub l_states: Vec<usize>,
    /// Total degree of `L`.
    pub l_degree: u32,
    /// The absolute margin `eps` imposed at the synthesis points (`LMI >= eps I`).
    pub imposed_margin: f64,
    /// Sampled margin: the smallest eigenvalue of eq. tractable_con over all checked
    /// points (the synthesis, verification and local points). A sample, not a proof.
    #[serde(alias = "margin")]
    pub sampled_margin: f64,
    /// Proven margin: a lower bound of the smallest eigenvalue of eq. tractable_con at
    /// every point of the box ([`crate::prove`]); `None` when no proof ran.
    #[serde(default)]
    pub proven_margin: Option<f64>,
    /// Where `margin` is attained.
    pub worst_point: Vec<f64>,
    /// For the L2-gain objective: the smallest eigenvalue of eq. LMI_dd at the SDP's
    /// `alpha^2` over all checked points.
    pub l2_margin: Option<f64>,
    /// Lower bound `w_lo` of `W`: the proven one when a proof ran, else the fixed one (or
    /// the smallest eigenvalue observed at the checked states when that is lower).
    pub w_lo: f64,
    /// Upper bound `w_hi` of `W`: the proven one when a proof ran, else the SDP's (or the
    /// largest eigenvalue observed when that is higher).
    pub w_hi: f64,
    /// `w_hi / w_lo`, the bound on the condition number of `W` (and of `M`).
    pub condition_number: f64,
    /// The SDP's `w_hi` in the last round.
    pub w_hi_sdp: f64,
    /// The L2 gain `alpha` of Cor. dd_synth that the gain `K = L W^{-1}` certifies at the
    /// checked points: the smallest `alpha` for which eq. LMI_dd holds (`>= 0`) at all of
    /// them with `(t W, t L)`, over the scalings `t > 0` (the L2-gain objective gives
    /// `t = 1` up to solver accuracy). `None` when eq. LMI_dd holds for no scaling.
    pub alpha: Option<f64>,
    /// The scale `t` at which `alpha` holds.
    pub alpha_scale: Option<f64>,
    /// For the L2-gain objective: `sqrt(gamma)` of the SDP in the last round.
    pub alpha_sdp: Option<f64>,
    /// Number of cutting-plane re-solves after the first solve (sampled and proof cuts).
    pub rounds: usize,
    /// Number of re-solves caused by cells the proof could not decide.
    #[serde(default)]
    pub proof_rounds: usize,
    /// Wall time of the proofs over all proof rounds (s).
    #[serde(default)]
    pub proof_time_s: f64,
    /// Per-solve details.
    pub round_reports: Vec<RoundReport>,
    /// State points in the final SDP (grid, user and cut points).
    pub synthesis_points: usize,
    /// Verification state points (fine grid and random).
    pub verification_points: usize,
    /// Total clarabel solve time over all rounds (s).
    pub solve_time_s: f64,
    /// Total clarabel iterations over all rounds.
    pub iterations: u32,
    /// Wall time of the whole synthesis, verification included (s).
    pub total_time_s: f64,
    /// The status of the last solve.
    pub status: SolveStatus,
    /// The search that chose `beta` and the basis of `W` ([`crate::synthesize_search`]);
    /// `None` for a single synthesis (and in files written before searches existed).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub search: Option<SearchReport>,
}

/// What a search over `beta` and the basis of `W` tried and found
/// ([`crate::synthesize_search`]).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct SearchReport {
    /// The `beta` of the returned metric.
    pub chosen_beta: f64,
    /// The largest `beta` whose metric was proven (on the whole box), over all bases tried.
    pub proven_beta: f64,
    /// The smallest `beta` above `proven_beta` that was tried and not proven, with the same
    /// basis (`None` when none was tried above it, e.g. a fixed `beta` or `beta = 1`
    /// proven): the search's bracket is `[proven_beta, refuted_beta]`.
    pub refuted_beta: Option<f64>,
    /// The largest `beta` whose metric was proven and passed the usability check (inputs
    /// inside `U` on the reference region); `None` when no check was asked for or none
    /// passed.
    pub usable_beta: Option<f64>,
    /// The relative precision of the bracket that was asked for.
    pub beta_tolerance: f64,
    /// Every synthesis the search ran, in order.
    pub attempts: Vec<BetaAttempt>,
}

/// One synthesis of a search: its settings that the search varies, what came of it, and
/// its wall time.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct BetaAttempt {
    /// Contraction rate tried.
    pub beta: f64,
    /// Degree of `W` tried.
    pub w_degree: u32,
    /// The states `W` could depend on (`None`: those the input does not act on).
    pub w_states: Option<Vec<usize>>,
    /// Points per axis of the input grid.
    pub input_grid_per_dim: usize,
    /// What came of it.
    pub outcome: AttemptOutcome,
    /// The status of the last SDP solve, where one is known (clarabel's words).
    pub sdp_status: Option<String>,
    /// Wall time of the attempt (s).
    pub time_s: f64,
}

/// The result of one [`BetaAttempt`].
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(tag = "kind", rename_all = "snake_case")]
#[non_exhaustive]
pub enum AttemptOutcome {
    /// Proven on the whole box with this margin (the smallest eigenvalue of
    /// eq. tractable_con, a proven lower bound).
    Proven {
        /// The proven margin.
        margin: f64,
        /// Whether the usability check passed (`None`: not checked).
        usable: Option<bool>,
        /// The worst input demand relative to the input box (`<= 1` inside `U`), when
        /// checked.
        input_demand: Option<f64>,
    },
    /// Solved and accepted by the sampled check, with no proof asked for
    /// (`prove = false`): not a proven metric.
    Sampled {
        /// The sampled margin (smallest eigenvalue of eq. tractable_con at the checked
        /// points), where the report has one.
        margin: Option<f64>,
        /// Whether the usability check passed (`None`: not checked).
        usable: Option<bool>,
        /// The worst input demand relative to the input box, when checked.
        input_demand: Option<f64>,
    },
    /// The SDP is infeasible at the synthesis points.
    Infeasible,
    /// The solved metric fails the sampled check at `point`.
    NotCertified {
        /// The smallest eigenvalue found.
        margin: f64,
        /// Where.
        point: Vec<f64>,
    },
    /// The proof failed: a violated or undecided cell.
    NotProven {
        /// The inequality that failed.
        what: String,
        /// The worst witness `(x, u, nu)`.
        witness: Vec<f64>,
        /// Whether a cell centre violates it (a counterexample).
        counterexample: bool,
    },
}

impl AttemptOutcome {
    /// Whether the attempt proved a metric.
    pub fn is_proven(&self) -> bool {
        matches!(self, AttemptOutcome::Proven { .. })
    }
}

impl std::fmt::Display for BetaAttempt {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(
            f,
            "beta = {:.4e}, W of degree {} on ",
            self.beta, self.w_degree
        )?;
        match &self.w_states {
            Some(s) => write!(f, "states {s:?}")?,
            None => write!(f, "the states the input does not act on")?,
        }
        write!(f, ": ")?;
        match &self.outcome {
            AttemptOutcome::Proven {
                margin,
                usable,
                input_demand,
            } => {
                write!(f, "proven, margin {margin:.3e}")?;
                match (usable, input_demand) {
                    (Some(true), Some(d)) => write!(f, ", usable (input demand {d:.3})")?,
                    (Some(false), Some(d)) => {
                        write!(f, ", not usable (input demand {d:.3} of the input box)")?
                    }
                    _ => {}
                }
            }
            AttemptOutcome::Sampled { margin, .. } => match margin {
                Some(m) => write!(
                    f,
                    "solved, NOT PROVEN (no proof asked), sampled margin {m:.3e}"
                )?,
                None => write!(f, "solved, NOT PROVEN (no proof asked)")?,
            },
            AttemptOutcome::Infeasible => write!(f, "SDP infeasible")?,
            AttemptOutcome::NotCertified { margin, point } => {
                write!(f, "not certified, eigenvalue {margin:.3e} at x = {point:?}")?
            }
            AttemptOutcome::NotProven {
                what,
                witness,
                counterexample,
            } => write!(
                f,
                "{what} {} at (x, u, nu) = {witness:?}",
                if *counterexample {
                    "violated"
                } else {
                    "undecided"
                }
            )?,
        }
        if let Some(s) = &self.sdp_status {
            write!(f, " (SDP {s})")?;
        }
        write!(f, ", {:.2} s", self.time_s)
    }
}

/// The outcome of one SDP solve, mapped from clarabel's status.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
#[non_exhaustive]
pub enum SolveStatus {
    /// Solved to the requested tolerances.
    Solved,
    /// Solved to clarabel's reduced tolerances.
    AlmostSolved,
    /// Primal infeasible (certificate found, at full or reduced accuracy).
    Infeasible,
    /// Iteration or time limit reached.
    IterationLimit,
    /// Numerical error, insufficient progress, or a dual-infeasibility certificate (which
    /// cannot happen for a bounded objective and signals trouble).
    NumericalTrouble,
}
