//! The synthesis driver: grid, SDP, verification, cutting planes, artifact.
//!
//! One file per stage:
//! - `plan.rs`: before the first SDP (the plant's boxes, the synthesis and verification
//!   points, the bases of `W` and `L`, the data every round shares);
//! - `round.rs`: one cutting-plane round (solve the SDP, verify it, choose new points);
//! - `certify.rs`: the sampled certificate and the metric, then the proof, whose failing
//!   cells become cutting planes.

mod certify;
mod diagnose;
mod plan;
mod round;
mod search;

pub use search::{input_demand, synthesize_max_beta, synthesize_search};

use std::sync::OnceLock;
use std::time::Instant;

use ctmpc_model::{LotkaVolterra, Plant};

use crate::report::RoundReport;
use crate::{Metric, MetricError, NoProgress, SynthesisSettings};
use plan::{Plan, PointSet};

/// Synthesise a discrete-time control contraction metric `W(x) = M(x)^{-1}` and gain
/// `L(x) = K(x) W(x)` for `plant` on its state box (Cor. cccontroller, eq. tractable_con;
/// with [`Objective::L2Gain`](crate::Objective::L2Gain) also Cor. dd_synth, eq. LMI_dd).
///
/// # Algorithm
/// ```text
/// points  <- tensor grid (grid_per_dim per axis) + extra_points
/// samples <- (x, u, nu) for x in points, u in the input samples, nu in the exogenous
///            samples (nominal, plus the corners of V when nu moves a state W depends on)
/// repeat (at most 1 + max_rounds times):
///     solve the SDP: LMI(x) >= eps I at every sample (eps = margin * w_lo),
///                    w_lo I <= W(y) <= w_hi I at every state and next state y,
///                    minimise w_hi  (or alpha^2 + w_hi_weight * w_hi / w_lo)
///     check the smallest eigenvalues on the verification grid (verify_refinement times
///     finer per axis), at random points, and on local grids around the worst of them
///     cuts <- verification points whose LMI eigenvalue < cut_fraction * eps (or whose W
///             leaves [w_lo / 2, 2 w_hi]), at most max_cuts_per_round, spread out
///     if no cuts: stop; else add the cuts to the points
/// fail unless the certified margin >= 0 and W > 0 at every checked point
/// if prove: prove the metric on the whole box (crate::prove); if that fails, the
///           failing cells' witnesses become points and the rounds start again
///           (at most max_proof_rounds times)
/// ```
///
/// # Errors
/// - [`MetricError::InvalidSettings`], [`MetricError::InvalidPoint`] for bad settings;
/// - [`MetricError::InputDrivenMetric`] when `W` depends on a state the input acts on and
///   the input box is not gridded;
/// - [`MetricError::NonFinitePlant`] naming the point where the plant returns NaN;
/// - [`MetricError::Infeasible`] when the SDP is infeasible (the message says what to relax);
/// - [`MetricError::NotCertified`] when the verification margin stays negative;
/// - [`MetricError::NotProven`] when the proof still fails after `max_proof_rounds`;
/// - [`MetricError::Solver`] when clarabel rejects the problem.
///
/// # Example
/// ```no_run
/// use ctmpc_metric::{synthesize, SynthesisSettings, RiemannianMetric};
/// use ctmpc_model::LotkaVolterra;
/// let metric = synthesize(&LotkaVolterra::default(), &SynthesisSettings::lotka_volterra())?;
/// let report = metric.report.as_ref().unwrap();
/// println!("w_hi/w_lo = {}, alpha = {:?}", report.condition_number, report.alpha);
/// # Ok::<(), ctmpc_metric::MetricError>(())
/// ```
pub fn synthesize<const N: usize, const M: usize, const P: usize, Pl: Plant<N, M, P>>(
    plant: &Pl,
    settings: &SynthesisSettings,
) -> Result<Metric<N, M>, MetricError> {
    synthesize_with_progress(plant, settings, &NoProgress)
}

/// [`synthesize`], reporting every SDP round ([`ProgressEvent::Round`](crate::ProgressEvent))
/// and the proof's cells to `progress`.
///
/// # Errors
/// As [`synthesize`].
pub fn synthesize_with_progress<
    const N: usize,
    const M: usize,
    const P: usize,
    Pl: Plant<N, M, P>,
>(
    plant: &Pl,
    settings: &SynthesisSettings,
    progress: &dyn crate::Progress,
) -> Result<Metric<N, M>, MetricError> {
    let start = Instant::now();
    settings.validate()?;
    let mut synthesis = Synthesis::plan(plant, settings, start, progress)?;
    loop {
        let last_round = synthesis.cutting_plane_rounds()?;
        let sampled = synthesis.sampled_metric(last_round)?;
        if !settings.prove {
            return Ok(sampled.metric);
        }
        if let Some(proven) = synthesis.prove_or_cut(sampled)? {
            return Ok(proven);
        }
    }
}

/// A synthesis in progress: what is fixed, the points so far and the rounds so far. Its
/// stages are methods, one file each (`plan.rs`, `round.rs`, `certify.rs`).
struct Synthesis<'a, const N: usize, const M: usize, const P: usize, Pl: Plant<N, M, P>> {
    /// The plant.
    plant: &'a Pl,
    /// The settings (validated).
    settings: &'a SynthesisSettings,
    /// When the synthesis started (for the report's total time).
    start: Instant,
    /// What stays fixed over the rounds.
    plan: Plan<N, M, P>,
    /// The points where the SDP imposes the LMIs (grid, user points and cuts).
    synthesis: PointSet<N, M, P>,
    /// The points where each solution is checked (fine grid, random points, local grids).
    verification: PointSet<N, M, P>,
    /// The rounds so far.
    progress: Progress,
    /// Who hears of each round and proof.
    observer: &'a dyn crate::Progress,
}

/// The rounds of a synthesis so far.
#[derive(Debug, Clone, Default)]
struct Progress {
    /// The reports of the SDP rounds, sampled ones and those after a failed proof.
    rounds: Vec<RoundReport>,
    /// The number of the next SDP round.
    round: usize,
    /// The failed proofs whose cells became cutting planes.
    proof_rounds: usize,
    /// The time spent in proofs (s).
    proof_time_s: f64,
}

/// The paper's Lotka-Volterra example in one call: [`LotkaVolterra::default`] with
/// [`SynthesisSettings::lotka_volterra`] (condition-number objective, `beta = 0.1`,
/// `W(x_2)` of degree 4, `L(x)` of degree 2, 12 x 12 grid).
///
/// The synthesis is deterministic, so the first successful result is cached for the life
/// of the process and later calls return a clone (about 1.5 s for the first call, a copy
/// afterwards). Call [`synthesize`] with the same arguments to force a fresh synthesis.
///
/// # Errors
/// As [`synthesize`].
pub fn synthesize_lotka_volterra() -> Result<Metric<2, 1>, MetricError> {
    static CACHE: OnceLock<Metric<2, 1>> = OnceLock::new();
    if let Some(m) = CACHE.get() {
        return Ok(m.clone());
    }
    let m = synthesize(
        &LotkaVolterra::default(),
        &SynthesisSettings::lotka_volterra(),
    )?;
    Ok(CACHE.get_or_init(|| m).clone())
}
