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
