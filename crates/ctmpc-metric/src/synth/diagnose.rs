//! The diagnosis of a fixed `beta` that does not prove: a quick search for a `beta` that
//! does, where the LMI binds, and the changes that can help here (and only those).

use ctmpc_model::Plant;
use nalgebra::{DMatrix, SVector};

use super::plan::input_driven_states;
use super::search::{Candidate, Runner, QUICK_TOLERANCE};
use crate::grid::{tensor_grid, Sample};
use crate::verify::check_sample;
use crate::{
    Advice, AttemptOutcome, BetaSearch, BindingPoint, Diagnosis, Metric, MetricError, Monomials,
    Uncontrollable,
};

/// The most state points the binding-point scan and the controllability scan visit.
const MAX_SCAN_POINTS: usize = 20_000;

/// Controllability matrices whose smallest singular value is below this fraction of the
/// largest are rank deficient (an uncontrollable direction).
const RANK_TOLERANCE: f64 = 1e-9;

/// [`MetricError::Diagnosed`] for candidate `c`, whose attempt at the settings' `beta` is
/// the last of `runner`'s with that basis.
pub(super) fn diagnose<const N: usize, const M: usize, const P: usize, Pl: Plant<N, M, P>>(
    runner: &mut Runner<'_, N, M, P, Pl>,
    c: &Candidate,
    search: &BetaSearch,
) -> MetricError {
    match diagnosis(runner, c, search) {
        Ok(d) => MetricError::Diagnosed(Box::new(d)),
        Err(e) => e,
    }
}

/// The body of [`diagnose`].
fn diagnosis<const N: usize, const M: usize, const P: usize, Pl: Plant<N, M, P>>(
    runner: &mut Runner<'_, N, M, P, Pl>,
    c: &Candidate,
    search: &BetaSearch,
) -> Result<Diagnosis, MetricError> {
    let beta = runner.settings.beta;
    let failed = runner
        .attempts
        .iter()
        .rev()
        .find(|a| a.beta == beta && a.w_degree == c.w_degree && a.w_states == c.w_states)
        .cloned();
    let failure = failed
        .as_ref()
        .map_or_else(|| "no attempt".to_string(), ToString::to_string);
    let quick = if search.diagnose_search {
        runner.quick_search(c, beta, search)?
    } else {
        None
    };
    let plant = runner.plant;
    let settings = c.settings(runner.settings, beta);
    let binding = match &quick {
        Some((b, metric)) => binding_of_metric(plant, metric, beta, *b, &settings)?,
        None => failed
            .as_ref()
            .and_then(|a| binding_of_failure::<N, M, P>(plant, &a.outcome)),
    };
    let uncontrollable = uncontrollable_direction(plant, &settings)?;
    let advice = advice(
        plant,
        &settings,
        quick.as_ref().map(|(b, _)| *b),
        search.diagnose_search,
        binding.as_ref(),
        uncontrollable,
    )?;
    Ok(Diagnosis {
        beta,
        failure,
        proven_beta: quick.map(|(b, _)| b),
        searched: search.diagnose_search,
        binding,
        advice,
        attempts: std::mem::take(&mut runner.attempts),
    })
}

impl<const N: usize, const M: usize, const P: usize, Pl: Plant<N, M, P>> Runner<'_, N, M, P, Pl> {
    /// The largest `beta` below the refuted `beta` that proves with candidate `c`, to the
    /// relative precision [`QUICK_TOLERANCE`]: divide by 4 until one proves (down to
    /// `beta_min`), then bisect.
    ///
    /// # Errors
    /// As [`Runner::attempt`].
    fn quick_search(
        &mut self,
        c: &Candidate,
        beta: f64,
        search: &BetaSearch,
    ) -> Result<Option<(f64, Metric<N, M>)>, MetricError> {
        let mut refuted = Some(beta);
        let mut proven = None;
        let mut b = beta;
        while proven.is_none() && b > search.beta_min {
            b = (b / 4.0).max(search.beta_min);
            match self.attempt(c, b)? {
                Some(m) => proven = Some((b, m)),
                None => refuted = Some(b),
            }
        }
        self.bisect(c, &mut proven, &mut refuted, QUICK_TOLERANCE, |_| true)?;
        Ok(proven)
    }
}

/// The state points of a scan: the synthesis grid, coarsened to at most
/// [`MAX_SCAN_POINTS`].
fn scan_points<const N: usize>(
    x_box: &ctmpc_model::BoxSet<N>,
    per_dim: usize,
) -> Result<Vec<SVector<f64, N>>, MetricError> {
    let mut per = per_dim.max(2);
    while per > 2 && per.saturating_pow(N as u32) > MAX_SCAN_POINTS {
        per -= 1;
    }
    tensor_grid(x_box, per)
}

/// The inputs of a scan: the input nearest 0 and the corners of the input box.
fn scan_inputs<const M: usize>(u_box: &ctmpc_model::BoxSet<M>) -> Vec<SVector<f64, M>> {
    let mut inputs = vec![u_box.project(&SVector::zeros())];
    inputs.extend(u_box.corners());
    inputs
}

/// Where the proven metric at `proven` falls shortest of eq. tractable_con at the
/// requested `beta`: the smallest eigenvalue over the scan's samples (synthesis grid,
/// inputs nearest 0 and at the corners, nominal exogenous input and the corners of `V`).
fn binding_of_metric<const N: usize, const M: usize, const P: usize, Pl: Plant<N, M, P>>(
    plant: &Pl,
    metric: &Metric<N, M>,
    beta: f64,
    proven: f64,
    settings: &crate::SynthesisSettings,
) -> Result<Option<BindingPoint>, MetricError> {
    let mut exogenous = vec![plant.nominal_exogenous()];
    exogenous.extend(plant.exogenous_box().corners());
    let inputs = scan_inputs(&plant.input_box());
    let mut best: Option<(f64, Sample<N, M, P>)> = None;
    for x in scan_points(&plant.state_box(), settings.grid_per_dim)? {
        for u in &inputs {
            for nu in &exogenous {
                let Ok(s) = Sample::new(plant, x, *u, *nu) else {
                    continue;
                };
                let e = check_sample(&metric.w, &metric.l, beta, None, &s).contraction;
                let e = if e.is_nan() { f64::NEG_INFINITY } else { e };
                if best.as_ref().is_none_or(|(b, _)| e < *b) {
                    best = Some((e, s));
                }
            }
        }
    }
    Ok(best.map(|(e, s)| BindingPoint {
        state: s.x.iter().copied().collect(),
        input: s.u.iter().copied().collect(),
        exogenous: s.nu.iter().copied().collect(),
        eigenvalue: Some(e),
        source: format!(
            "where the metric proven at beta = {proven:.4e} is furthest from rate beta = {beta}"
        ),
    }))
}

/// The point a failed attempt names: the proof's worst witness or the sampled check's
/// worst point (at the input nearest 0 and the nominal exogenous input).
fn binding_of_failure<const N: usize, const M: usize, const P: usize>(
    plant: &impl Plant<N, M, P>,
    outcome: &AttemptOutcome,
) -> Option<BindingPoint> {
    match outcome {
        AttemptOutcome::NotProven { what, witness, .. } if witness.len() == N + M + P => {
            Some(BindingPoint {
                state: witness[..N].to_vec(),
                input: witness[N..N + M].to_vec(),
                exogenous: witness[N + M..].to_vec(),
                eigenvalue: None,
                source: format!("the worst cell of the failed proof of {what}"),
            })
        }
        AttemptOutcome::NotCertified { margin, point } => Some(BindingPoint {
            state: point.clone(),
            input: plant
                .input_box()
                .project(&SVector::zeros())
                .iter()
                .copied()
                .collect(),
            exogenous: plant.nominal_exogenous().iter().copied().collect(),
            eigenvalue: Some(*margin),
            source: "the worst point of the sampled check".into(),
        }),
        _ => None,
    }
}

/// A direction the inputs cannot move at some point of the scan (input nearest 0, nominal
/// exogenous input): the left singular vector of the smallest singular value of the
/// controllability matrix `[B_u, A B_u, ..., A^{n-1} B_u]` where that value is below
/// [`RANK_TOLERANCE`] times the largest (the most deficient point).
fn uncontrollable_direction<const N: usize, const M: usize, const P: usize, Pl: Plant<N, M, P>>(
    plant: &Pl,
    settings: &crate::SynthesisSettings,
) -> Result<Option<Uncontrollable>, MetricError> {
    let u0 = plant.input_box().project(&SVector::zeros());
    let nu0 = plant.nominal_exogenous();
    let mut best: Option<(f64, Uncontrollable)> = None;
    for x in scan_points(&plant.state_box(), settings.grid_per_dim)? {
        let j = plant.jacobians(&x, &u0, &nu0);
        let mut c = DMatrix::<f64>::zeros(N, N * M);
        let mut block = j.b_u;
        for k in 0..N {
            c.view_mut((0, k * M), (N, M)).copy_from(&block);
            block = j.a * block;
        }
        if c.iter().any(|v| !v.is_finite()) {
            continue;
        }
        let svd = c.clone().svd(true, false);
        let Some(u) = svd.u else { continue };
        let (s_max, s_min, k) = svd.singular_values.iter().enumerate().fold(
            (0.0f64, f64::INFINITY, 0),
            |(mx, mn, k), (i, &s)| {
                (
                    mx.max(s),
                    if s < mn { s } else { mn },
                    if s < mn { i } else { k },
                )
            },
        );
        // With M >= 1 and N rows, the matrix has min(N, N M) = N singular values; a zero
        // B_u (s_max = 0) is rank 0.
        let ratio = if s_max > 0.0 { s_min / s_max } else { 0.0 };
        if ratio > RANK_TOLERANCE || best.as_ref().is_some_and(|(r, _)| ratio >= *r) {
            continue;
        }
        let v: SVector<f64, N> = SVector::from_fn(|i, _| u[(i, k)]);
        let rate = (v.transpose() * j.a * v)[(0, 0)];
        best = Some((
            ratio,
            Uncontrollable {
                state: x.iter().copied().collect(),
                input: u0.iter().copied().collect(),
                direction: v.iter().copied().collect(),
                rate,
            },
        ));
    }
    Ok(best.map(|(_, u)| u))
}

/// The changes that can help, in order: lower beta (unless the search found nothing down
/// to `beta_min`), raise `w_degree` (unless `W` is constant in the states it may depend
/// on, or at the largest degree), more states for `W` (unless it has all), grid the input
/// box (only when the LMI depends on `u`: `W` on an input-driven state or an input matrix
/// that depends on `x`), shrink the box, and an uncontrollable direction.
fn advice<const N: usize, const M: usize, const P: usize, Pl: Plant<N, M, P>>(
    plant: &Pl,
    settings: &crate::SynthesisSettings,
    proven: Option<f64>,
    searched: bool,
    binding: Option<&BindingPoint>,
    uncontrollable: Option<Uncontrollable>,
) -> Result<Vec<Advice>, MetricError> {
    let driven = input_driven_states(plant, settings)?;
    let vars: Vec<usize> = match &settings.w_states {
        Some(v) => v.clone(),
        None => (0..N).filter(|&i| !driven[i]).collect(),
    };
    let basis = Monomials::new(N, &vars, settings.w_degree)?;
    let mut out = Vec::new();
    if proven.is_some() || !searched {
        out.push(Advice::LowerBeta { proven });
    }
    if !basis.vars().is_empty() && settings.w_degree < 8 {
        out.push(Advice::RaiseWDegree {
            from: settings.w_degree,
        });
    }
    let missing: Vec<usize> = (0..N).filter(|i| !vars.contains(i)).collect();
    if !missing.is_empty() {
        out.push(Advice::MoreWStates {
            needs_input_grid: settings.input_grid_per_dim == 0
                && missing.iter().any(|&i| driven[i]),
            states: missing,
        });
    }
    if lmi_depends_on_input(plant, settings, &vars, &driven)? {
        out.push(Advice::GridInputs {
            from: settings.input_grid_per_dim,
        });
    }
    out.push(Advice::ShrinkBox {
        near: binding.map(|b| b.state.clone()),
    });
    if let Some(u) = uncontrollable {
        out.push(Advice::UncontrollableDirection(u));
    }
    Ok(out)
}

/// Whether eq. tractable_con depends on `u`: through `W(x_+)` when `W` depends on a state
/// the input drives, or through `A = d(f + B_u u)/dx` when `B_u` depends on `x` (checked
/// on the synthesis grid).
fn lmi_depends_on_input<const N: usize, const M: usize, const P: usize, Pl: Plant<N, M, P>>(
    plant: &Pl,
    settings: &crate::SynthesisSettings,
    w_vars: &[usize],
    driven: &[bool],
) -> Result<bool, MetricError> {
    if settings.w_degree > 0 && w_vars.iter().any(|&i| driven[i]) {
        return Ok(true);
    }
    let points = scan_points(&plant.state_box(), settings.grid_per_dim)?;
    let Some(first) = points.first() else {
        return Ok(false);
    };
    let b0 = plant.input_matrix(first);
    Ok(points.iter().any(|x| plant.input_matrix(x) != b0))
}
