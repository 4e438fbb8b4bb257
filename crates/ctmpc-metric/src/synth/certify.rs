//! After the cutting planes: the sampled certificate over all checked samples and the
//! metric with its report, then the proof on the whole box ([`crate::prove`]), whose
//! failing cells become cutting planes, and the proof record attached to the metric.

use std::time::Instant;

use ctmpc_model::Plant;
use nalgebra::SVector;

use super::round::{LastRound, SdpSolution};
use super::Synthesis;
use crate::error::{PROOF_ADVICE, RELAX_ADVICE};
use crate::grid::Sample;
use crate::report::SynthesisReport;
use crate::verify::{best_alpha, nan_as_neg_inf, SampleCheck};
use crate::{prove_with_progress, Metric, MetricError, ProofFailure, ProofOutcome, ProofReport};

/// A metric certified on the checked samples, not yet proven.
#[derive(Debug, Clone)]
pub(super) struct SampledMetric<const N: usize, const M: usize> {
    /// The metric with its report.
    pub(super) metric: Metric<N, M>,
    /// The smallest eigenvalue of eq. tractable_con over the checked samples.
    margin: f64,
}

/// The worst values over the checked samples (NaN counts as `-inf`).
#[derive(Debug, Clone, PartialEq)]
struct SampledBounds {
    /// The smallest eigenvalue of eq. tractable_con.
    contraction_margin: f64,
    /// Its sample's state.
    contraction_point: Vec<f64>,
    /// The smallest eigenvalue of eq. LMI_dd (L2-gain objective only).
    l2_margin: Option<f64>,
    /// The smallest eigenvalue of `W` at the samples' states and next states.
    w_min: f64,
    /// Its sample's state.
    w_min_point: Vec<f64>,
    /// The largest eigenvalue of `W` there.
    w_max: f64,
}

impl SampledBounds {
    /// The bounds of the `checks` of `samples` (in the same order).
    fn of<const N: usize, const M: usize, const P: usize>(
        checks: &[SampleCheck],
        samples: &[Sample<N, M, P>],
    ) -> Self {
        let mut bounds = Self {
            contraction_margin: f64::INFINITY,
            contraction_point: Vec::new(),
            l2_margin: None,
            w_min: f64::INFINITY,
            w_min_point: Vec::new(),
            w_max: 0.0,
        };
        for (c, s) in checks.iter().zip(samples) {
            let contraction = nan_as_neg_inf(c.contraction);
            if contraction < bounds.contraction_margin {
                bounds.contraction_margin = contraction;
                bounds.contraction_point = s.x.iter().copied().collect();
            }
            if let Some(v) = c.l2 {
                let v = nan_as_neg_inf(v);
                if bounds.l2_margin.is_none_or(|m| v < m) {
                    bounds.l2_margin = Some(v);
                }
            }
            let w_min = nan_as_neg_inf(c.w_min);
            if w_min < bounds.w_min {
                bounds.w_min = w_min;
                bounds.w_min_point = s.x.iter().copied().collect();
            }
            bounds.w_max = bounds.w_max.max(c.w_max);
        }
        bounds
    }
}

/// A witness of a failed proof split into its state, input and exogenous input.
#[derive(Debug, Clone, Copy, PartialEq)]
struct Witness<const N: usize, const M: usize, const P: usize> {
    /// The state `x`.
    state: SVector<f64, N>,
    /// The input `u`.
    input: SVector<f64, M>,
    /// The exogenous input `nu`.
    exogenous: SVector<f64, P>,
}

impl<const N: usize, const M: usize, const P: usize> Witness<N, M, P> {
    /// The witness `(x, u, nu)`; `None` for a vector of another length.
    fn split(values: &[f64]) -> Option<Self> {
        (values.len() == N + M + P).then(|| Self {
            state: SVector::from_column_slice(&values[..N]),
            input: SVector::from_column_slice(&values[N..N + M]),
            exogenous: SVector::from_column_slice(&values[N + M..]),
        })
    }
}

impl<const N: usize, const M: usize, const P: usize, Pl: Plant<N, M, P>>
    Synthesis<'_, N, M, P, Pl>
{
    /// The metric of the last round with the bounds certified on every checked sample
    /// (verification and synthesis), its L2 gain and its report.
    ///
    /// # Errors
    /// [`MetricError::NotCertified`] unless `W > 0` and eq. tractable_con holds at every
    /// checked sample; the errors of [`Metric::new`].
    pub(super) fn sampled_metric(
        &self,
        last: LastRound<N, M>,
    ) -> Result<SampledMetric<N, M>, MetricError> {
        let samples: Vec<Sample<N, M, P>> = self
            .verification
            .samples
            .iter()
            .chain(&self.synthesis.samples)
            .copied()
            .collect();
        let bounds = SampledBounds::of(&last.checks, &samples);
        self.require_certified(&bounds, &last.sdp)?;
        let beta = self.settings.beta;
        let w_lo = self.settings.w_lo.min(bounds.w_min);
        let w_hi = last.sdp.w_hi_sdp.max(bounds.w_max);
        // The L2 gain that the gain K = L W^{-1} certifies on the checked points, with the best
        // scaling t W, t L of the metric (t = 1 up to solver accuracy for the L2 objective).
        let alpha = best_alpha(&last.sdp.w, &last.sdp.l, beta, &samples);
        let margin = bounds.contraction_margin;
        let report = self.report(&last.sdp, bounds, w_lo, w_hi, alpha);
        let SdpSolution { w, l, .. } = last.sdp;
        let mut metric = Metric::new(w, l, beta, self.plan.x_box, w_lo, w_hi)?;
        metric.alpha = alpha.map(|(a, _)| a);
        metric.report = Some(report);
        Ok(SampledMetric { metric, margin })
    }

    /// [`MetricError::NotCertified`] unless `W > 0` and the contraction margin is `>= 0`.
    fn require_certified(
        &self,
        bounds: &SampledBounds,
        sdp: &SdpSolution<N, M>,
    ) -> Result<(), MetricError> {
        let fail = |what, margin, point: &[f64]| MetricError::NotCertified {
            what,
            margin,
            point: point.to_vec(),
            rounds: self.progress.rounds.len() - 1,
            status: sdp.outcome.clarabel_status.clone(),
            advice: RELAX_ADVICE,
        };
        if bounds.w_min.is_nan() || bounds.w_min <= 0.0 {
            return Err(fail("W", bounds.w_min, &bounds.w_min_point));
        }
        let margin = bounds.contraction_margin;
        if margin.is_nan() || margin < 0.0 {
            let what = "contraction LMI (tractable_con)";
            return Err(fail(what, margin, &bounds.contraction_point));
        }
        Ok(())
    }

    /// The report of a sampled metric with the certified bounds `w_lo, w_hi` and the L2
    /// gain `alpha = (alpha, scale)` of [`best_alpha`].
    fn report(
        &self,
        sdp: &SdpSolution<N, M>,
        bounds: SampledBounds,
        w_lo: f64,
        w_hi: f64,
        alpha: Option<(f64, f64)>,
    ) -> SynthesisReport {
        let settings = self.settings;
        let layout = &self.plan.layout;
        let rounds = &self.progress.rounds;
        SynthesisReport {
            plant: self.plant.name().to_string(),
            objective: settings.objective,
            beta: settings.beta,
            w_states: layout.w_basis.vars().to_vec(),
            w_degree: settings.w_degree,
            l_states: layout.l_basis.vars().to_vec(),
            l_degree: settings.l_degree,
            imposed_margin: self.plan.assembly.eps,
            sampled_margin: bounds.contraction_margin,
            proven_margin: None,
            worst_point: bounds.contraction_point,
            l2_margin: bounds.l2_margin,
            w_lo,
            w_hi,
            condition_number: w_hi / w_lo,
            w_hi_sdp: sdp.w_hi_sdp,
            alpha: alpha.map(|(a, _)| a),
            alpha_scale: alpha.map(|(_, t)| t),
            alpha_sdp: sdp.gamma.map(|g| g.max(0.0).sqrt()),
            rounds: rounds.len() - 1,
            proof_rounds: self.progress.proof_rounds,
            proof_time_s: self.progress.proof_time_s,
            synthesis_points: self.synthesis.points.len(),
            verification_points: self.verification.points.len(),
            solve_time_s: rounds.iter().map(|r| r.solve_time_s).sum(),
            iterations: rounds.iter().map(|r| r.iterations).sum(),
            round_reports: rounds.clone(),
            total_time_s: self.start.elapsed().as_secs_f64(),
            status: sdp.outcome.status,
            search: None,
        }
    }

    /// Prove the sampled metric on the whole box ([`crate::prove`]): the proven metric with
    /// its proof record, or `None` once the failing cells' witnesses have been added to the
    /// synthesis points as cutting planes.
    ///
    /// # Errors
    /// [`MetricError::NotProven`] when the proof fails after `max_proof_rounds` or without
    /// usable witnesses; the errors of [`crate::prove`] and of new points.
    pub(super) fn prove_or_cut(
        &mut self,
        sampled: SampledMetric<N, M>,
    ) -> Result<Option<Metric<N, M>>, MetricError> {
        let SampledMetric { mut metric, margin } = sampled;
        let proof_round = self.progress.proof_rounds;
        let t_proof = Instant::now();
        let outcome =
            prove_with_progress(self.plant, &metric, &self.settings.proof, self.observer)?;
        self.progress.proof_time_s += t_proof.elapsed().as_secs_f64();
        match outcome {
            ProofOutcome::Proven(proof) => {
                log::info!(
                    "metric synthesis proof round {proof_round}: proven margin {:e}, {} cells, {:.2} s",
                    proof.proven_margin,
                    proof.cells,
                    proof.time_s
                );
                let total_time = self.start.elapsed().as_secs_f64();
                attach_proof(&mut metric, proof, self.progress.proof_time_s, total_time);
                Ok(Some(metric))
            }
            ProofOutcome::NotProven(failure) => {
                self.cut_failing_cells(failure, margin)?;
                Ok(None)
            }
        }
    }

    /// The witnesses of a failed proof become synthesis points (spread out, at most
    /// `max_cuts_per_round`); where the LMI depends on `u` or `nu` (more than one input
    /// sample per point), the witness's own `(u, nu)` is imposed as well, since it may lie
    /// between the gridded ones.
    ///
    /// # Errors
    /// [`MetricError::NotProven`] (with the sampled margin `sampled_margin`) after
    /// `max_proof_rounds` or when no witness lies in the state box;
    /// [`MetricError::NonFinitePlant`] at a new point.
    fn cut_failing_cells(
        &mut self,
        failure: ProofFailure,
        sampled_margin: f64,
    ) -> Result<(), MetricError> {
        let proof_round = self.progress.proof_rounds;
        let witnesses: Vec<Witness<N, M, P>> = failure
            .witnesses
            .iter()
            .filter_map(|w| Witness::split(w))
            .filter(|w| self.plan.x_box.contains(&w.state))
            .collect();
        let states: Vec<SVector<f64, N>> = witnesses.iter().map(|w| w.state).collect();
        log::info!(
            "metric synthesis proof round {proof_round}: {failure}; {} cutting-plane candidates",
            states.len()
        );
        if proof_round >= self.settings.max_proof_rounds || states.is_empty() {
            return Err(MetricError::NotProven {
                failure: Box::new(failure),
                sampled_margin,
                proof_rounds: proof_round,
                advice: PROOF_ADVICE,
            });
        }
        let order: Vec<usize> = (0..states.len()).collect();
        // Cuts from the proof may be closer together than the verification grid: the
        // failing region can be thinner than a grid cell.
        let grid = &self.plan.grid;
        let count = self.settings.max_cuts_per_round;
        let chosen = grid.spread(&order, &states, grid.normalised / 16.0, count);
        let several_inputs = self.plan.samples_per_point() > 1;
        for x in chosen {
            self.synthesis.add(self.plant, &self.plan.inputs, x)?;
            if several_inputs {
                if let Some(w) = witnesses.iter().find(|w| w.state == x) {
                    let own = Sample::new(self.plant, x, w.input, w.exogenous)?;
                    self.synthesis.samples.push(own);
                }
            }
        }
        self.progress.proof_rounds += 1;
        self.progress.round += 1;
        Ok(())
    }
}

/// Attach a proof to a synthesised metric: the proven bounds replace the sampled ones, the
/// proven `alpha` the sampled one, and the report records both.
fn attach_proof<const N: usize, const M: usize>(
    metric: &mut Metric<N, M>,
    proof: ProofReport,
    proof_time: f64,
    total_time: f64,
) {
    metric.w_lo = proof.w_lo;
    metric.w_hi = proof.w_hi;
    metric.alpha = proof.alpha;
    if let Some(r) = metric.report.as_mut() {
        r.proven_margin = Some(proof.proven_margin);
        r.w_lo = proof.w_lo;
        r.w_hi = proof.w_hi;
        r.condition_number = proof.w_hi / proof.w_lo;
        r.alpha = proof.alpha;
        r.alpha_scale = proof.alpha_scale;
        r.proof_time_s = proof_time;
        r.total_time_s = total_time;
    }
    metric.proof = Some(proof);
}
