//! The error type of `ctmpc-metric`.

use ctmpc_model::ModelError;

#[cfg(feature = "synthesis")]
/// The advice attached to a synthesis that is infeasible or cannot be certified.
pub(crate) const RELAX_ADVICE: &str = "relax the problem: a smaller beta, a higher degree of W \
or L, a smaller state box, or let W depend on more states (w_states)";

#[cfg(feature = "synthesis")]
/// The advice attached to a metric whose proof fails after all proof rounds.
pub(crate) const PROOF_ADVICE: &str = "impose a larger margin (margin, relative to w_lo), allow \
more proof rounds (max_proof_rounds) or a deeper search (proof.max_depth, proof.max_cells), or \
relax the problem: a smaller beta, a higher degree of W or L, a smaller state box";

/// What can go wrong in metric evaluation or synthesis.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum MetricError {
    /// Settings that cannot work (bad degree, basis variables, grid, bounds, rate).
    #[error("invalid metric settings: {0}")]
    InvalidSettings(String),
    /// The dual metric `W(x)` is not positive definite at a point (outside the certified
    /// domain, or a bad metric file).
    #[error("W(x) is not positive definite at x = {point:?}; evaluate only inside the certified domain {domain}")]
    NotPositiveDefinite {
        /// The point.
        point: Vec<f64>,
        /// The certified domain, for the message.
        domain: String,
    },
    /// A coefficient array had the wrong length.
    #[error("{what}: expected {expected} coefficients, got {got}")]
    DimensionMismatch {
        /// What was being built.
        what: &'static str,
        /// Required length.
        expected: usize,
        /// Supplied length.
        got: usize,
    },
    /// The plant returned a NaN or an infinity (in a Jacobian or the next state) at a
    /// synthesis or verification point.
    #[error("the plant's {what} is not finite at x = {point:?}, u = {input:?}, nu = {exogenous:?}; fix the model or shrink the state box")]
    NonFinitePlant {
        /// `"A"`, `"B_u"`, `"B_nu"` or `"next state"`.
        what: &'static str,
        /// The state.
        point: Vec<f64>,
        /// The input used at that point.
        input: Vec<f64>,
        /// The exogenous input used at that point.
        exogenous: Vec<f64>,
    },
    /// A user-supplied synthesis point is not usable.
    #[error("extra synthesis point {index} = {point:?} is invalid: {reason}")]
    InvalidPoint {
        /// Its index in `extra_points`.
        index: usize,
        /// The point as given.
        point: Vec<f64>,
        /// What is wrong with it.
        reason: &'static str,
    },
    /// The basis of `W` depends on a state that the input acts on, so `W(x_+)` would
    /// depend on `u`.
    #[error("W depends on state {state}, which the input acts on (row {state} of B_u is nonzero), so W(x+) depends on u; remove state {state} from w_states, or grid the input box explicitly with input_grid_per_dim >= 2")]
    InputDrivenMetric {
        /// The offending state index.
        state: usize,
    },
    /// The SDP is (primal) infeasible: no polynomial `W, L` of the chosen degrees satisfies
    /// the LMIs at the synthesis points.
    #[error("metric synthesis is infeasible (clarabel status {status}, beta = {beta}, round {round}); {advice}")]
    Infeasible {
        /// clarabel's status.
        status: String,
        /// The contraction rate asked for.
        beta: f64,
        /// The cutting-plane round (0 = first solve).
        round: usize,
        /// What to relax.
        advice: &'static str,
    },
    /// The solved metric fails verification on the fine grid (negative smallest eigenvalue
    /// of the LMI, or an indefinite `W`) after all cutting-plane rounds.
    #[error("metric not certified: smallest eigenvalue {margin:e} of the {what} at x = {point:?} after {rounds} rounds (last clarabel status {status}); {advice}, or allow more rounds (max_rounds)")]
    NotCertified {
        /// Which matrix failed (`"contraction LMI (tractable_con)"`, `"LMI_dd"`, `"W"`).
        what: &'static str,
        /// The most negative smallest eigenvalue found.
        margin: f64,
        /// Where.
        point: Vec<f64>,
        /// Rounds used.
        rounds: usize,
        /// clarabel's status in the last round.
        status: String,
        /// What to relax.
        advice: &'static str,
    },
    /// The proof on the whole box failed (a violating or undecided cell) after all
    /// cutting-plane rounds: the metric is not returned.
    #[error("metric not proven: {failure} (sampled margin {sampled_margin:e}, {proof_rounds} proof rounds); {advice}")]
    NotProven {
        /// What the proof found, and where.
        failure: Box<crate::ProofFailure>,
        /// The smallest eigenvalue at the sampled points.
        sampled_margin: f64,
        /// Proof rounds (re-solves with the proof's cuts) used.
        proof_rounds: usize,
        /// What to change.
        advice: &'static str,
    },
    /// A search for the largest provable `beta` found none down to `beta_min`.
    #[error("no beta down to beta_min = {beta_min:e} gives a proven metric with these settings ({} attempts, the last: {}); {advice}", attempts.len(), attempts.last().map_or_else(|| "none".to_string(), |a| a.to_string()))]
    NothingProven {
        /// The smallest `beta` tried.
        beta_min: f64,
        /// Every attempt.
        attempts: Vec<crate::BetaAttempt>,
        /// What to change (the changes that can help here, in order).
        advice: String,
    },
    /// A synthesis at a fixed `beta` that did not prove, with what would help.
    #[error("{0}")]
    Diagnosed(Box<crate::Diagnosis>),
    /// A metric file without a valid proof, loaded with a function that requires one.
    #[error("the metric file is not proven for use: {reason}; re-run `ctmpc synthesize`, or load it explicitly as unproven (Metric::from_json_unproven, --allow-unproven-metric / metric.allow_unproven = true)")]
    Unproven {
        /// What is missing or inconsistent.
        reason: String,
    },
    /// A metric file's `w_lo` or `w_hi` that its `W` does not bear out: checked on load by
    /// interval branch and bound over the whole domain, never trusted (they bound the
    /// Riemannian distance in the theory checks, `m_hi = 1 / w_lo`, `m_lo = 1 / w_hi`).
    #[error("the metric file's `{key}` = {claimed:e} {verdict}; re-run `ctmpc synthesize` (its proof writes bounds that W bears out), or set `{key}` to what W gives")]
    BoundClaim {
        /// `"w_lo"` or `"w_hi"`.
        key: &'static str,
        /// The value in the file.
        claimed: f64,
        /// What the check found.
        verdict: BoundVerdict,
    },
    /// A value in a metric file that cannot be right (a swapped domain, a negative
    /// `alpha`, another plant's dimensions).
    #[error("the metric file's `{key}` {reason}")]
    FileValue {
        /// The key, as a dotted path (`domain.lo[1]`).
        key: String,
        /// What is wrong and what to change.
        reason: String,
    },
    /// clarabel rejected the problem data or its settings.
    #[error("clarabel could not set up the SDP: {0}")]
    Solver(String),
    /// A metric file of another format version.
    #[error("metric file has format version {found}, this build reads version {expected}; re-run the synthesis")]
    FormatVersion {
        /// The version in the file.
        found: u32,
        /// The version this build reads and writes.
        expected: u32,
    },
    /// A metric file that is not valid JSON for a [`crate::Metric`].
    #[error("metric file is not a valid metric: {0}")]
    Json(#[from] serde_json::Error),
    /// An error from the plant layer.
    #[error(transparent)]
    Model(#[from] ModelError),
}

/// What the check of a claimed bound of `W` found ([`MetricError::BoundClaim`]).
#[derive(Debug, Clone, PartialEq)]
#[non_exhaustive]
pub enum BoundVerdict {
    /// The claim is false: at `point`, `W` has an eigenvalue beyond it (floating point, at a
    /// cell centre of the interval search).
    False {
        /// The state.
        point: Vec<f64>,
        /// The eigenvalue of `W(point)` beyond the claim (NaN when `W(point)` is not
        /// finite).
        eigenvalue: f64,
    },
    /// The claim holds but is looser than `W` by more than `factor`: the bound `proven`
    /// (`factor` times tighter) is proven on the whole domain, so the checks the claim
    /// feeds would be vacuous.
    Vacuous {
        /// The tighter bound that is proven.
        proven: f64,
        /// How much tighter.
        factor: f64,
    },
    /// Neither proven nor refuted within the check's budget.
    Unproven {
        /// Why.
        reason: String,
    },
}

impl std::fmt::Display for BoundVerdict {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            BoundVerdict::False { point, eigenvalue } if eigenvalue.is_finite() => write!(
                f,
                "is false: W(x) at x = {point:?} has the eigenvalue {eigenvalue:e}, beyond it"
            ),
            BoundVerdict::False { point, .. } => {
                write!(f, "cannot hold: W(x) at x = {point:?} is not finite")
            }
            BoundVerdict::Vacuous { proven, factor } => write!(
                f,
                "is true but vacuous: even {proven:e} ({factor} times tighter) is proven on the whole domain, so the bound checks it feeds would say nothing"
            ),
            BoundVerdict::Unproven { reason } => {
                write!(f, "cannot be proven on the domain ({reason})")
            }
        }
    }
}
