//! One cutting-plane round: assemble and solve the SDP at the synthesis samples, verify
//! the solution at the verification samples (with local grids around the worst points),
//! choose the violated points as new synthesis points.

use ctmpc_model::{BoxSet, Plant};
use nalgebra::SVector;

use super::Synthesis;
use crate::error::RELAX_ADVICE;
use crate::grid::{tensor_grid, Sample};
use crate::report::RoundReport;
use crate::sdp::{assemble, solve, SolveOutcome};
use crate::verify::{check_sample, nan_as_neg_inf, SampleCheck};
use crate::{MetricError, PolyMatrix, SolveStatus};

/// The SDP's solution in one round.
#[derive(Debug, Clone)]
pub(super) struct SdpSolution<const N: usize, const M: usize> {
    /// `W(x)`.
    pub(super) w: PolyMatrix<N, N>,
    /// `L(x) = K(x) W(x)`.
    pub(super) l: PolyMatrix<M, N>,
    /// The SDP's upper bound `w_hi` on `W`.
    pub(super) w_hi_sdp: f64,
    /// The SDP's `gamma = alpha^2` (L2-gain objective only).
    pub(super) gamma: Option<f64>,
    /// The number of cones of the problem.
    pub(super) cones: usize,
    /// What clarabel returned.
    pub(super) outcome: SolveOutcome,
}

/// The last round of a sequence of cutting-plane rounds: the round that added no cut.
#[derive(Debug, Clone)]
pub(super) struct LastRound<const N: usize, const M: usize> {
    /// The SDP's solution.
    pub(super) sdp: SdpSolution<N, M>,
    /// The checks of the verification samples, then of the synthesis samples, in the
    /// order of the samples.
    pub(super) checks: Vec<SampleCheck>,
}

/// The checks of one round's solution.
#[derive(Debug, Clone)]
struct Verification {
    /// The checks of the verification samples (this round's local grids included), then of
    /// the synthesis samples.
    checks: Vec<SampleCheck>,
    /// The [`CutScore`] of each verification point.
    scores: Vec<f64>,
    /// The smallest eigenvalue of the imposed LMI over all checks (NaN counts as `-inf`).
    margin: f64,
}

/// The score of a verification point: how far its worst sample is below the cut level
/// (negative = cut candidate; `-inf` for a grossly violated bound on `W`).
#[derive(Debug, Clone, Copy)]
struct CutScore {
    /// The cut level of the smallest eigenvalue of eq. tractable_con.
    contraction_level: f64,
    /// The cut level of the smallest eigenvalue of eq. LMI_dd (lowered by the solver's
    /// accuracy).
    l2_level: f64,
    /// `W` with an eigenvalue below this (`w_lo / 2`) is grossly violated.
    w_floor: f64,
    /// `W` with an eigenvalue above this (`2 w_hi`) is grossly violated.
    w_ceiling: f64,
}

impl CutScore {
    /// The score for a solution with the cut level `cut_level`.
    fn new<const N: usize, const M: usize>(
        cut_level: f64,
        w_lo: f64,
        sdp: &SdpSolution<N, M>,
    ) -> Self {
        // eq. LMI_dd has O(1) entries (identity blocks, alpha^2) while its margin is scaled
        // by w_lo: violations below the solver's accuracy only move alpha by as much, and
        // alpha is re-evaluated on the verification points anyway, so they are not cut.
        let l2_slack = 1e-8 * (1.0 + sdp.gamma.unwrap_or(0.0).abs());
        Self {
            contraction_level: cut_level,
            l2_level: cut_level - l2_slack,
            w_floor: 0.5 * w_lo,
            w_ceiling: 2.0 * sdp.w_hi_sdp,
        }
    }

    /// The score of the checks of one verification point's samples.
    fn of(&self, checks: &[SampleCheck]) -> f64 {
        let mut score = f64::INFINITY;
        for c in checks {
            score = score.min(nan_as_neg_inf(c.contraction) - self.contraction_level);
            if let Some(v) = c.l2 {
                score = score.min(nan_as_neg_inf(v) - self.l2_level);
            }
            if !(c.w_min >= self.w_floor && c.w_max <= self.w_ceiling) {
                score = f64::NEG_INFINITY;
            }
        }
        score
    }
}

impl<const N: usize, const M: usize, const P: usize, Pl: Plant<N, M, P>>
    Synthesis<'_, N, M, P, Pl>
{
    /// Cutting-plane rounds until one adds no cut (at most `1 + max_rounds` of them): solve
    /// the SDP, verify it, add the cuts to the synthesis points.
    ///
    /// # Errors
    /// [`MetricError::Infeasible`], [`MetricError::Solver`] from the SDP;
    /// [`MetricError::NonFinitePlant`] at a new point.
    pub(super) fn cutting_plane_rounds(&mut self) -> Result<LastRound<N, M>, MetricError> {
        let mut sampled_round = 0;
        loop {
            let sdp = self.solve_sdp()?;
            let verification = self.verify(&sdp)?;
            let cuts = if sampled_round < self.settings.max_rounds {
                self.choose_cuts(&verification.scores)
            } else {
                Vec::new()
            };
            self.record_round(&sdp, verification.margin, cuts.len());
            if cuts.is_empty() {
                return Ok(LastRound {
                    sdp,
                    checks: verification.checks,
                });
            }
            for x in cuts {
                self.synthesis.add(self.plant, &self.plan.inputs, x)?;
            }
            self.progress.round += 1;
            sampled_round += 1;
        }
    }

    /// Assemble the SDP at the synthesis samples, solve it and decode `W, L`.
    ///
    /// # Errors
    /// [`MetricError::Infeasible`] for an infeasible SDP, [`MetricError::Solver`] when
    /// clarabel fails or returns a non-finite solution.
    fn solve_sdp(&self) -> Result<SdpSolution<N, M>, MetricError> {
        let layout = &self.plan.layout;
        let problem = assemble(layout, &self.synthesis.samples, &self.plan.assembly);
        let outcome = solve(&problem, &self.settings.solver)?;
        if outcome.status == SolveStatus::Infeasible {
            return Err(MetricError::Infeasible {
                status: outcome.clarabel_status,
                beta: self.settings.beta,
                round: self.progress.round,
                advice: RELAX_ADVICE,
            });
        }
        if outcome.z.iter().any(|v| !v.is_finite()) {
            return Err(MetricError::Solver(format!(
                "clarabel returned a non-finite solution (status {}); tighten the solver settings or rescale w_lo",
                outcome.clarabel_status
            )));
        }
        let (w, l) = layout.decode::<N, M>(&outcome.z)?;
        Ok(SdpSolution {
            w,
            l,
            w_hi_sdp: outcome.z.get(layout.w_hi).copied().unwrap_or(f64::NAN),
            gamma: layout.gamma.and_then(|g| outcome.z.get(g).copied()),
            cones: problem.blocks.len(),
            outcome,
        })
    }

    /// Check a solution at the verification samples, at local grids around the worst
    /// verification points (which join the verification points) and at the synthesis
    /// samples.
    ///
    /// # Errors
    /// [`MetricError::NonFinitePlant`] at a point of a local grid.
    fn verify(&mut self, sdp: &SdpSolution<N, M>) -> Result<Verification, MetricError> {
        let beta = self.settings.beta;
        let check = |s: &Sample<N, M, P>| check_sample(&sdp.w, &sdp.l, beta, sdp.gamma, s);
        let cut_score = CutScore::new(self.plan.cut_level, self.settings.w_lo, sdp);
        let per_point = self.plan.samples_per_point().max(1);
        let mut checks: Vec<SampleCheck> = self.verification.samples.iter().map(check).collect();
        let mut scores: Vec<f64> = checks.chunks(per_point).map(|c| cut_score.of(c)).collect();
        if self.settings.verify_local_points > 0 {
            let first_new = self.verification.samples.len();
            self.refine_around_worst(&scores)?;
            let new_checks: Vec<SampleCheck> = self.verification.samples[first_new..]
                .iter()
                .map(check)
                .collect();
            scores.extend(new_checks.chunks(per_point).map(|c| cut_score.of(c)));
            checks.extend(new_checks);
        }
        checks.extend(self.synthesis.samples.iter().map(check));
        let imposed = |c: &SampleCheck| c.l2.unwrap_or(c.contraction);
        let margin = checks
            .iter()
            .map(imposed)
            .fold(f64::INFINITY, |a, b| a.min(nan_as_neg_inf(b)));
        Ok(Verification {
            checks,
            scores,
            margin,
        })
    }

    /// Add local grids around the verification points with the lowest `scores` (spread
    /// out) to the verification points.
    ///
    /// # Errors
    /// [`MetricError::InvalidSettings`] for a local grid that is too large,
    /// [`MetricError::NonFinitePlant`] at one of its points.
    fn refine_around_worst(&mut self, scores: &[f64]) -> Result<(), MetricError> {
        let mut order: Vec<usize> = (0..scores.len()).collect();
        order.sort_by(|&a, &b| scores[a].total_cmp(&scores[b]));
        let grid = &self.plan.grid;
        let centres = grid.spread(
            &order,
            &self.verification.points,
            grid.normalised,
            self.settings.verify_local_points,
        );
        for centre in centres {
            let per_dim = self.settings.verify_local_per_dim;
            for x in local_grid(&self.plan.x_box, &centre, &grid.cell, per_dim)? {
                self.verification.add(self.plant, &self.plan.inputs, x)?;
            }
        }
        Ok(())
    }

    /// The new synthesis points: the verification points with a negative score, worst
    /// first, spread out, at most `max_cuts_per_round`.
    fn choose_cuts(&self, scores: &[f64]) -> Vec<SVector<f64, N>> {
        let mut candidates: Vec<(f64, usize)> = scores
            .iter()
            .enumerate()
            .filter(|(_, &s)| s < 0.0)
            .map(|(i, &s)| (s, i))
            .collect();
        candidates.sort_by(|a, b| a.0.total_cmp(&b.0));
        let order: Vec<usize> = candidates.iter().map(|&(_, i)| i).collect();
        let grid = &self.plan.grid;
        grid.spread(
            &order,
            &self.verification.points,
            grid.normalised,
            self.settings.max_cuts_per_round,
        )
    }

    /// Record the report of this round (before its cuts join the synthesis points).
    fn record_round(&mut self, sdp: &SdpSolution<N, M>, verified_margin: f64, cuts: usize) {
        let round = self.progress.round;
        let out = &sdp.outcome;
        self.progress.rounds.push(RoundReport {
            round,
            state_points: self.synthesis.points.len(),
            samples: self.synthesis.samples.len(),
            cones: sdp.cones,
            variables: self.plan.layout.n_vars,
            status: out.status,
            clarabel_status: out.clarabel_status.clone(),
            iterations: out.iterations,
            solve_time_s: out.solve_time_s,
            wall_time_s: out.wall_time_s,
            objective: out.objective,
            verified_margin,
            cuts_added: cuts,
        });
        self.observer.event(&crate::ProgressEvent::Round {
            round,
            samples: self.synthesis.samples.len(),
            status: out.status,
            verified_margin,
            cuts,
            elapsed_s: self.start.elapsed().as_secs_f64(),
        });
        log::debug!(
            "metric synthesis round {round}: {} samples, status {}, {} iterations, margin {verified_margin:e}, {} cuts",
            self.synthesis.samples.len(),
            out.clarabel_status,
            out.iterations,
            cuts
        );
    }
}

/// A tensor grid of `per_dim` points per axis over `[centre - cell, centre + cell]`
/// clipped to the box.
fn local_grid<const N: usize>(
    x_box: &BoxSet<N>,
    centre: &SVector<f64, N>,
    cell: &SVector<f64, N>,
    per_dim: usize,
) -> Result<Vec<SVector<f64, N>>, MetricError> {
    let lo = SVector::<f64, N>::from_fn(|i, _| (centre[i] - cell[i]).max(x_box.lo()[i]));
    let hi = SVector::<f64, N>::from_fn(|i, _| (centre[i] + cell[i]).min(x_box.hi()[i]));
    let local = BoxSet::new("local verification cell", lo, hi)?;
    tensor_grid(&local, per_dim)
}
