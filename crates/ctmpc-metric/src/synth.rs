//! The synthesis driver: grid, SDP, verification, cutting planes, artifact.

use std::sync::OnceLock;
use std::time::Instant;

use ctmpc_model::{BoxSet, LotkaVolterra, Plant};
use nalgebra::SVector;

use crate::error::{PROOF_ADVICE, RELAX_ADVICE};
use crate::grid::{random_points, tensor_grid, InputSet, Sample};
use crate::report::{RoundReport, SynthesisReport};
use crate::sdp::{assemble, solve, AssemblyData, Layout};
use crate::verify::{best_alpha, check_sample, SampleCheck};
use crate::{
    prove, Metric, MetricError, Monomials, Objective, ProofOutcome, ProofReport, SolveStatus,
    SynthesisSettings,
};

/// A proof witness split into `(x, u, nu)`.
type Witness3<const N: usize, const M: usize, const P: usize> =
    (SVector<f64, N>, SVector<f64, M>, SVector<f64, P>);

/// A state box that is not empty and finite.
fn check_box<const D: usize>(b: &BoxSet<D>, what: &str) -> Result<(), MetricError> {
    for i in 0..D {
        let (lo, hi) = (b.lo()[i], b.hi()[i]);
        if !(lo.is_finite() && hi.is_finite() && lo <= hi) {
            return Err(MetricError::InvalidSettings(format!(
                "the plant's {what} has component {i} = [{lo}, {hi}]; it must be a finite, non-empty box (validate the plant's parameters)"
            )));
        }
    }
    Ok(())
}

/// The states whose row of a matrix function is nonzero at some point.
fn driven_states<const N: usize>(
    points: &[SVector<f64, N>],
    row_nonzero: impl Fn(&SVector<f64, N>, usize) -> bool,
) -> Vec<bool> {
    (0..N)
        .map(|i| points.iter().any(|x| row_nonzero(x, i)))
        .collect()
}

/// Up to `count` points from `order` (indices into `points`, best candidates first) that
/// are more than 1.5 verification-grid cells apart (in box-normalised coordinates).
fn spread<const N: usize>(
    order: &[usize],
    points: &[SVector<f64, N>],
    scale: &SVector<f64, N>,
    spacing: f64,
    count: usize,
) -> Vec<SVector<f64, N>> {
    let mut chosen: Vec<SVector<f64, N>> = Vec::new();
    for &i in order {
        if chosen.len() >= count {
            break;
        }
        let Some(x) = points.get(i) else {
            continue;
        };
        let far = chosen
            .iter()
            .all(|y| (x - y).component_mul(scale).amax() > 1.5 * spacing);
        if far {
            chosen.push(*x);
        }
    }
    chosen
}

/// A tensor grid of `per_dim` points per axis over `[c - cell, c + cell]` clipped to the box.
fn local_grid<const N: usize>(
    b: &BoxSet<N>,
    c: &SVector<f64, N>,
    cell: &SVector<f64, N>,
    per_dim: usize,
) -> Result<Vec<SVector<f64, N>>, MetricError> {
    let lo = SVector::<f64, N>::from_fn(|i, _| (c[i] - cell[i]).max(b.lo()[i]));
    let hi = SVector::<f64, N>::from_fn(|i, _| (c[i] + cell[i]).min(b.hi()[i]));
    let local = BoxSet::new("local verification cell", lo, hi)?;
    tensor_grid(&local, per_dim)
}

/// Synthesise a discrete-time control contraction metric `W(x) = M(x)^{-1}` and gain
/// `L(x) = K(x) W(x)` for `plant` on its state box (Cor. cccontroller, eq. tractable_con;
/// with [`Objective::L2Gain`] also Cor. dd_synth, eq. LMI_dd).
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
/// ```
///
/// # Errors
/// - [`MetricError::InvalidSettings`], [`MetricError::InvalidPoint`] for bad settings;
/// - [`MetricError::InputDrivenMetric`] when `W` depends on a state the input acts on and
///   the input box is not gridded;
/// - [`MetricError::NonFinitePlant`] naming the point where the plant returns NaN;
/// - [`MetricError::Infeasible`] when the SDP is infeasible (the message says what to relax);
/// - [`MetricError::NotCertified`] when the verification margin stays negative;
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
    let start = Instant::now();
    settings.validate()?;
    let x_box = plant.state_box();
    let u_box = plant.input_box();
    let v_box = plant.exogenous_box();
    check_box(&x_box, "state box")?;
    check_box(&u_box, "input box")?;
    check_box(&v_box, "exogenous range")?;

    // Synthesis points: the tensor grid and the user's points.
    let mut points = tensor_grid(&x_box, settings.grid_per_dim)?;
    for (index, p) in settings.extra_points.iter().enumerate() {
        let bad = |reason| MetricError::InvalidPoint {
            index,
            point: p.clone(),
            reason,
        };
        if p.len() != N {
            return Err(bad("wrong length (must equal the plant's state dimension)"));
        }
        let x = SVector::<f64, N>::from_column_slice(p);
        if x.iter().any(|v| !v.is_finite()) {
            return Err(bad("not finite"));
        }
        if !x_box.contains(&x) {
            return Err(bad("outside the plant's state box"));
        }
        points.push(x);
    }

    // Which states the input and the exogenous input act on.
    let input_driven = driven_states(&points, |x, i| {
        let b = plant.input_matrix(x);
        (0..M).any(|j| b[(i, j)] != 0.0)
    });
    let exo_driven = driven_states(&points, |x, i| {
        let b = plant.exogenous_matrix(x);
        (0..P).any(|j| b[(i, j)] != 0.0)
    });

    // Bases.
    let w_states: Vec<usize> = match &settings.w_states {
        Some(v) => v.clone(),
        None => (0..N).filter(|&i| !input_driven[i]).collect(),
    };
    let l_states: Vec<usize> = match &settings.l_states {
        Some(v) => v.clone(),
        None => (0..N).collect(),
    };
    let w_basis = Monomials::new(N, &w_states, settings.w_degree)?;
    let l_basis = Monomials::new(N, &l_states, settings.l_degree)?;
    if settings.input_grid_per_dim == 0 {
        if let Some(&state) = w_basis.vars().iter().find(|&&i| input_driven[i]) {
            return Err(MetricError::InputDrivenMetric { state });
        }
    }

    // Inputs and exogenous inputs combined with every state point.
    let inputs = if settings.input_grid_per_dim == 0 {
        vec![u_box.project(&SVector::zeros())]
    } else {
        tensor_grid(&u_box, settings.input_grid_per_dim)?
    };
    let nominal = plant.nominal_exogenous();
    if nominal.iter().any(|v| !v.is_finite()) {
        return Err(MetricError::InvalidSettings(
            "the plant's nominal exogenous input is not finite".into(),
        ));
    }
    let mut exogenous = vec![nominal];
    if w_basis.vars().iter().any(|&i| exo_driven[i]) {
        exogenous.extend(v_box.corners());
    }
    let input_set = InputSet { inputs, exogenous };

    let mut samples = Vec::new();
    for x in &points {
        input_set.samples(plant, *x, &mut samples)?;
    }

    // Verification points: the fine grid and random points.
    let fine = settings
        .verify_refinement
        .saturating_mul(settings.grid_per_dim - 1)
        .saturating_add(1);
    let mut verify_points = tensor_grid(&x_box, fine)?;
    verify_points.extend(random_points(
        &x_box,
        settings.verify_random_points,
        settings.seed,
    ));
    // Half-width of a verification-grid cell per axis (for the local grids).
    let cell = SVector::<f64, N>::from_fn(|i, _| {
        (x_box.hi()[i] - x_box.lo()[i]) / (fine - 1).max(1) as f64
    });
    let mut verify_samples = Vec::new();
    for x in &verify_points {
        input_set.samples(plant, *x, &mut verify_samples)?;
    }
    let per_point = input_set.inputs.len() * input_set.exogenous.len();

    let l2 = matches!(settings.objective, Objective::L2Gain { .. });
    let layout = Layout::new(N, M, P, w_basis, l_basis, l2);
    let eps = settings.margin * settings.w_lo;
    let data = AssemblyData {
        beta: settings.beta,
        eps,
        w_lo: settings.w_lo,
        w_hi_cost: match settings.objective {
            Objective::ConditionNumber => 1.0,
            Objective::L2Gain { w_hi_weight } => w_hi_weight / settings.w_lo,
        },
    };
    let cut_level = settings.cut_fraction * eps;
    // Normalised spacing of the verification grid, for spreading the cuts.
    let spacing = 1.0 / (fine - 1).max(1) as f64;
    let scale = SVector::<f64, N>::from_fn(|i, _| {
        let w = x_box.hi()[i] - x_box.lo()[i];
        if w > 0.0 {
            1.0 / w
        } else {
            0.0
        }
    });

    let mut rounds = Vec::new();
    let mut round = 0;
    let mut proof_round = 0;
    let mut proof_time = 0.0;
    loop {
        // The sampled rounds of this proof round.
        let mut sampled_round = 0;
        let final_state = loop {
            let prob = assemble(&layout, &samples, &data);
            let out = solve(&prob, &settings.solver)?;
            if out.status == SolveStatus::Infeasible {
                return Err(MetricError::Infeasible {
                    status: out.clarabel_status,
                    beta: settings.beta,
                    round,
                    advice: RELAX_ADVICE,
                });
            }
            if out.z.iter().any(|v| !v.is_finite()) {
                return Err(MetricError::Solver(format!(
                "clarabel returned a non-finite solution (status {}); tighten the solver settings or rescale w_lo",
                out.clarabel_status
            )));
            }
            let (w, l) = layout.decode::<N, M>(&out.z)?;
            let w_hi_sdp = out.z.get(layout.w_hi).copied().unwrap_or(f64::NAN);
            let gamma = layout.gamma.and_then(|g| out.z.get(g).copied());
            // eq. LMI_dd has O(1) entries (identity blocks, alpha^2) while its margin is scaled
            // by w_lo: violations below the solver's accuracy only move alpha by as much, and
            // alpha is re-evaluated on the verification points anyway, so they are not cut.
            let l2_slack = 1e-8 * (1.0 + gamma.unwrap_or(0.0).abs());

            // Verify at the verification samples and at the synthesis samples.
            let check = |s: &Sample<N, M, P>| check_sample(&w, &l, settings.beta, gamma, s);
            let mut checks: Vec<SampleCheck> = verify_samples.iter().map(check).collect();
            // Score of each verification state point: how far its worst sample is below the cut
            // level (negative = cut candidate; -inf for a grossly violated bound on W).
            let score_of = |chunk: &[SampleCheck]| -> f64 {
                let mut score = f64::INFINITY;
                for c in chunk {
                    let nan_low = |v: f64| if v.is_nan() { f64::NEG_INFINITY } else { v };
                    score = score.min(nan_low(c.contraction) - cut_level);
                    if let Some(v) = c.l2 {
                        score = score.min(nan_low(v) - (cut_level - l2_slack));
                    }
                    if !(c.w_min >= 0.5 * settings.w_lo && c.w_max <= 2.0 * w_hi_sdp) {
                        score = f64::NEG_INFINITY;
                    }
                }
                score
            };
            let mut scores: Vec<f64> = checks.chunks(per_point.max(1)).map(score_of).collect();
            // Local refinement around the worst points.
            if settings.verify_local_points > 0 {
                let mut order: Vec<usize> = (0..scores.len()).collect();
                order.sort_by(|&a, &b| scores[a].total_cmp(&scores[b]));
                let centres = spread(
                    &order,
                    &verify_points,
                    &scale,
                    spacing,
                    settings.verify_local_points,
                );
                let before = verify_points.len();
                for c in centres {
                    for x in local_grid(&x_box, &c, &cell, settings.verify_local_per_dim)? {
                        verify_points.push(x);
                        input_set.samples(plant, x, &mut verify_samples)?;
                    }
                }
                let first_sample = before * per_point;
                let new_checks: Vec<SampleCheck> =
                    verify_samples[first_sample..].iter().map(check).collect();
                scores.extend(new_checks.chunks(per_point.max(1)).map(score_of));
                checks.extend(new_checks);
            }
            checks.extend(samples.iter().map(check));
            let imposed = |c: &SampleCheck| c.l2.unwrap_or(c.contraction);
            let verified_margin = checks.iter().map(imposed).fold(f64::INFINITY, |a, b| {
                if b.is_nan() {
                    f64::NEG_INFINITY
                } else {
                    a.min(b)
                }
            });

            // Cuts among the verification points.
            let mut candidates: Vec<(f64, usize)> = scores
                .iter()
                .enumerate()
                .filter(|(_, &s)| s < 0.0)
                .map(|(i, &s)| (s, i))
                .collect();
            candidates.sort_by(|a, b| a.0.total_cmp(&b.0));
            let chosen: Vec<SVector<f64, N>> = if sampled_round < settings.max_rounds {
                let order: Vec<usize> = candidates.iter().map(|&(_, i)| i).collect();
                spread(
                    &order,
                    &verify_points,
                    &scale,
                    spacing,
                    settings.max_cuts_per_round,
                )
            } else {
                Vec::new()
            };
            rounds.push(RoundReport {
                round,
                state_points: points.len(),
                samples: samples.len(),
                cones: prob.blocks.len(),
                variables: layout.n_vars,
                status: out.status,
                clarabel_status: out.clarabel_status.clone(),
                iterations: out.iterations,
                solve_time_s: out.solve_time_s,
                wall_time_s: out.wall_time_s,
                objective: out.objective,
                verified_margin,
                cuts_added: chosen.len(),
            });
            log::debug!(
            "metric synthesis round {round}: {} samples, status {}, {} iterations, margin {verified_margin:e}, {} cuts",
            samples.len(),
            out.clarabel_status,
            out.iterations,
            chosen.len()
        );
            if chosen.is_empty() {
                break (w, l, w_hi_sdp, gamma, checks, out);
            }
            for x in chosen {
                points.push(x);
                input_set.samples(plant, x, &mut samples)?;
            }
            round += 1;
            sampled_round += 1;
        };
        let (w, l, w_hi_sdp, gamma, checks, out) = final_state;

        // The certificate over all checked samples (verification + synthesis).
        let all_samples: Vec<&Sample<N, M, P>> =
            verify_samples.iter().chain(samples.iter()).collect();
        let mut margin = f64::INFINITY;
        let mut worst_point = Vec::new();
        let mut l2_margin: Option<f64> = None;
        let mut w_min = f64::INFINITY;
        let mut w_min_point = Vec::new();
        let mut w_max: f64 = 0.0;
        for (c, s) in checks.iter().zip(&all_samples) {
            let cm = if c.contraction.is_nan() {
                f64::NEG_INFINITY
            } else {
                c.contraction
            };
            if cm < margin {
                margin = cm;
                worst_point = s.x.iter().copied().collect();
            }
            if let Some(v) = c.l2 {
                let v = if v.is_nan() { f64::NEG_INFINITY } else { v };
                if l2_margin.is_none_or(|m| v < m) {
                    l2_margin = Some(v);
                }
            }
            let wm = if c.w_min.is_nan() {
                f64::NEG_INFINITY
            } else {
                c.w_min
            };
            if wm < w_min {
                w_min = wm;
                w_min_point = s.x.iter().copied().collect();
            }
            w_max = w_max.max(c.w_max);
        }
        let n_rounds = rounds.len() - 1;
        let fail = |what, margin, point| MetricError::NotCertified {
            what,
            margin,
            point,
            rounds: n_rounds,
            status: out.clarabel_status.clone(),
            advice: RELAX_ADVICE,
        };
        if w_min.is_nan() || w_min <= 0.0 {
            return Err(fail("W", w_min, w_min_point));
        }
        if margin.is_nan() || margin < 0.0 {
            return Err(fail("contraction LMI (tractable_con)", margin, worst_point));
        }

        let w_lo_cert = settings.w_lo.min(w_min);
        let w_hi_cert = w_hi_sdp.max(w_max);
        let owned: Vec<Sample<N, M, P>> = all_samples.iter().map(|s| **s).collect();
        // The L2 gain that the gain K = L W^{-1} certifies on the checked points, with the best
        // scaling t W, t L of the metric (t = 1 up to solver accuracy for the L2 objective).
        let (alpha, alpha_scale) = match best_alpha(&w, &l, settings.beta, &owned) {
            Some((a, t)) => (Some(a), Some(t)),
            None => (None, None),
        };
        let report = SynthesisReport {
            plant: plant.name().to_string(),
            objective: settings.objective,
            beta: settings.beta,
            w_states: layout.w_basis.vars().to_vec(),
            w_degree: settings.w_degree,
            l_states: layout.l_basis.vars().to_vec(),
            l_degree: settings.l_degree,
            imposed_margin: eps,
            sampled_margin: margin,
            proven_margin: None,
            worst_point,
            l2_margin,
            w_lo: w_lo_cert,
            w_hi: w_hi_cert,
            condition_number: w_hi_cert / w_lo_cert,
            w_hi_sdp,
            alpha,
            alpha_scale: if alpha.is_some() { alpha_scale } else { None },
            alpha_sdp: gamma.map(|g| g.max(0.0).sqrt()),
            rounds: n_rounds,
            proof_rounds: proof_round,
            proof_time_s: proof_time,
            synthesis_points: points.len(),
            verification_points: verify_points.len(),
            solve_time_s: rounds.iter().map(|r| r.solve_time_s).sum(),
            iterations: rounds.iter().map(|r| r.iterations).sum(),
            round_reports: rounds.clone(),
            total_time_s: start.elapsed().as_secs_f64(),
            status: out.status,
        };
        let mut metric = Metric::new(w, l, settings.beta, x_box, w_lo_cert, w_hi_cert)?;
        metric.alpha = alpha;
        metric.report = Some(report);
        if !settings.prove {
            return Ok(metric);
        }

        // The proof on the whole box; its failing cells become cutting planes.
        let t_proof = Instant::now();
        let outcome = prove(plant, &metric, &settings.proof)?;
        proof_time += t_proof.elapsed().as_secs_f64();
        match outcome {
            ProofOutcome::Proven(proof) => {
                log::info!(
                "metric synthesis proof round {proof_round}: proven margin {:e}, {} cells, {:.2} s",
                proof.proven_margin,
                proof.cells,
                proof.time_s
            );
                attach_proof(
                    &mut metric,
                    proof,
                    proof_time,
                    start.elapsed().as_secs_f64(),
                );
                return Ok(metric);
            }
            ProofOutcome::NotProven(failure) => {
                // Witnesses as (x, u, nu): the state becomes a synthesis point; where the
                // LMI depends on u or nu (more than one input sample per point), the
                // witness's own (u, nu) is imposed as well, since it may lie between the
                // gridded ones.
                let full: Vec<Witness3<N, M, P>> = failure
                    .witnesses
                    .iter()
                    .filter(|w| w.len() == N + M + P)
                    .map(|w| {
                        (
                            SVector::<f64, N>::from_column_slice(&w[..N]),
                            SVector::<f64, M>::from_column_slice(&w[N..N + M]),
                            SVector::<f64, P>::from_column_slice(&w[N + M..]),
                        )
                    })
                    .filter(|(x, _, _)| x_box.contains(x))
                    .collect();
                let witnesses: Vec<SVector<f64, N>> = full.iter().map(|w| w.0).collect();
                log::info!(
                "metric synthesis proof round {proof_round}: {failure}; {} cutting-plane candidates",
                witnesses.len()
            );
                if proof_round >= settings.max_proof_rounds || witnesses.is_empty() {
                    return Err(MetricError::NotProven {
                        failure: Box::new(failure),
                        sampled_margin: margin,
                        proof_rounds: proof_round,
                        advice: PROOF_ADVICE,
                    });
                }
                let order: Vec<usize> = (0..witnesses.len()).collect();
                // Cuts from the proof may be closer together than the verification grid: the
                // failing region can be thinner than a grid cell.
                let chosen = spread(
                    &order,
                    &witnesses,
                    &scale,
                    spacing / 16.0,
                    settings.max_cuts_per_round,
                );
                for x in chosen {
                    points.push(x);
                    input_set.samples(plant, x, &mut samples)?;
                    if per_point > 1 {
                        if let Some((_, u, nu)) = full.iter().find(|w| w.0 == x) {
                            samples.push(Sample::new(plant, x, *u, *nu)?);
                        }
                    }
                }
                proof_round += 1;
                round += 1;
            }
        }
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
