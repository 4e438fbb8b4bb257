//! Searches around [`synthesize`]: the largest `beta` whose metric is proven, the ladder of
//! bases of `W`, the usability of a `beta` on a reference region, and the diagnosis of a
//! fixed `beta` that does not prove.
//!
//! Every synthesis of a search is a full [`synthesize`] with the proof on the whole box: a
//! `beta` counts as proven only when its metric is (never on an SDP solve or a sample).

use std::time::Instant;

use ctmpc_model::Plant;
use nalgebra::SVector;

use super::diagnose::diagnose;
use super::plan::input_driven_states;
use super::synthesize_with_progress;
use crate::{
    AttemptOutcome, BetaAttempt, BetaSearch, BetaTarget, ContractionMetric, Metric, MetricError,
    Monomials, NoProgress, Progress, ProgressEvent, SearchReport, SynthesisSettings, UsableRegion,
};

/// The relative precision of the quick search a diagnosis runs (coarser than a
/// `beta = max` search: it only has to name a `beta` that proves).
pub(super) const QUICK_TOLERANCE: f64 = 0.25;

/// The largest `beta` whose metric is proven on the whole box with `settings` (its `beta`
/// is where the search starts), found by a bracketing search to the relative precision
/// `search.beta_tolerance`; the other fields of `search` (the degree ladder) apply as in
/// [`synthesize_search`]. The metric's report records the search
/// ([`SynthesisReport::search`](crate::SynthesisReport::search)).
///
/// # Errors
/// As [`synthesize_search`].
///
/// # Example
/// ```no_run
/// use ctmpc_metric::{synthesize_max_beta, BetaSearch, SynthesisSettings};
/// use ctmpc_model::LotkaVolterra;
/// let metric = synthesize_max_beta(
///     &LotkaVolterra::default(),
///     &SynthesisSettings::lotka_volterra(),
///     &BetaSearch::max(),
/// )?;
/// let search = metric.report.as_ref().and_then(|r| r.search.as_ref()).unwrap();
/// println!("beta in [{}, {:?}]", search.proven_beta, search.refuted_beta);
/// # Ok::<(), ctmpc_metric::MetricError>(())
/// ```
pub fn synthesize_max_beta<const N: usize, const M: usize, const P: usize, Pl: Plant<N, M, P>>(
    plant: &Pl,
    settings: &SynthesisSettings,
    search: &BetaSearch,
) -> Result<Metric<N, M>, MetricError> {
    let search = BetaSearch {
        beta: BetaTarget::Max,
        ..search.clone()
    };
    synthesize_search(plant, settings, &search, None, &NoProgress)
}

/// A synthesis with the searches of `search` around it (see [`BetaSearch`]):
///
/// ```text
/// candidates <- the bases of W: degrees {2, 4, 6} if w_degree_auto else {w_degree},
///               x states {not input-driven, all (input box gridded)} if w_states_auto
///               else {w_states}; duplicates dropped, cheapest (fewest SDP unknowns) first
/// fixed beta: the first candidate that proves at beta; none: MetricError::Diagnosed
/// beta = max: per candidate, a bracket [proven, refuted] with refuted <= proven (1 + tol):
///             b <- beta; proven: b <- min(2 b, 1) until refuted;
///                        refuted: b <- b / 4 until proven (or beta_min: NothingProven);
///             then geometric bisection b <- sqrt(proven refuted);
///             a later candidate first tries best (1 + tol) and is dropped if that fails
///             (ties go to the cheaper candidate)
///             with `usable`: the largest proven beta whose feedback keeps the inputs in U
///             on the region ([`input_demand`] <= 1), by the same bracketing below it
/// ```
///
/// Each attempt is reported to `progress` and recorded in the metric's report.
///
/// # Errors
/// - [`MetricError::InvalidSettings`] for bad settings or a bad region;
/// - [`MetricError::NothingProven`] when no `beta` down to `beta_min` proves (or none is
///   usable);
/// - [`MetricError::Diagnosed`] when a fixed `beta` does not prove with any candidate;
/// - the errors of [`synthesize`](crate::synthesize) other than infeasible, not certified, not proven (a plant
///   that is not finite, a solver failure), at once.
pub fn synthesize_search<const N: usize, const M: usize, const P: usize, Pl: Plant<N, M, P>>(
    plant: &Pl,
    settings: &SynthesisSettings,
    search: &BetaSearch,
    usable: Option<&UsableRegion>,
    progress: &dyn Progress,
) -> Result<Metric<N, M>, MetricError> {
    settings.validate()?;
    search.validate()?;
    if let Some(region) = usable {
        check_region::<N, M>(region)?;
    }
    let candidates = candidates(plant, settings, search)?;
    let mut runner = Runner {
        plant,
        settings,
        progress,
        usable,
        attempts: Vec::new(),
    };
    match search.beta {
        BetaTarget::Fixed => {
            for c in &candidates {
                if let Some(metric) = runner.attempt(c, settings.beta)? {
                    let proven = metric.beta;
                    return Ok(runner.finish(metric, proven, None, None, search));
                }
            }
            let first = candidates
                .first()
                .cloned()
                .unwrap_or_else(|| Candidate::of(settings));
            Err(diagnose(&mut runner, &first, search))
        }
        BetaTarget::Max => max_search(&mut runner, &candidates, search),
    }
}

/// The `beta = max` search over the candidates, then the usability search.
fn max_search<const N: usize, const M: usize, const P: usize, Pl: Plant<N, M, P>>(
    runner: &mut Runner<'_, N, M, P, Pl>,
    candidates: &[Candidate],
    search: &BetaSearch,
) -> Result<Metric<N, M>, MetricError> {
    let mut best: Option<(Candidate, Bracket<N, M>)> = None;
    for c in candidates {
        let bracket = match &best {
            None => runner.bracket(c, runner.settings.beta, None, search)?,
            Some((_, b)) => {
                let floor = b.proven.as_ref().map_or(0.0, |(p, _)| *p);
                let start = (floor * (1.0 + search.beta_tolerance)).min(1.0);
                if start <= floor {
                    break;
                }
                runner.bracket(c, start, Some(floor), search)?
            }
        };
        let better = match (&best, &bracket.proven) {
            (_, None) => false,
            (None, Some(_)) => true,
            (Some((_, b)), Some((p, _))) => b.proven.as_ref().is_none_or(|(q, _)| p > q),
        };
        if better {
            best = Some((c.clone(), bracket));
        }
    }
    let Some((cand, bracket)) = best else {
        return Err(runner.nothing_proven(search, None));
    };
    let Some((proven, metric)) = bracket.proven else {
        return Err(runner.nothing_proven(search, None));
    };
    if runner.usable.is_none() {
        return Ok(runner.finish(metric, proven, bracket.refuted, None, search));
    }
    if runner.last_usable(proven) == Some(true) {
        return Ok(runner.finish(metric, proven, bracket.refuted, Some(proven), search));
    }
    // The largest proven beta is not usable: bracket the usable ones below it.
    let usable = runner.bracket_usable(&cand, proven, search)?;
    match usable {
        Some((b, m)) => Ok(runner.finish(m, proven, bracket.refuted, Some(b), search)),
        None => Err(runner.nothing_proven(search, Some(proven))),
    }
}

/// One basis of `W` a search tries.
#[derive(Debug, Clone, PartialEq)]
pub(super) struct Candidate {
    /// Degree of `W`.
    pub(super) w_degree: u32,
    /// States of `W` as the settings say them.
    pub(super) w_states: Option<Vec<usize>>,
    /// Points per axis of the input grid.
    pub(super) input_grid_per_dim: usize,
}

impl Candidate {
    /// The settings' own basis.
    pub(super) fn of(settings: &SynthesisSettings) -> Self {
        Self {
            w_degree: settings.w_degree,
            w_states: settings.w_states.clone(),
            input_grid_per_dim: settings.input_grid_per_dim,
        }
    }

    /// `settings` with this basis and `beta`.
    pub(super) fn settings(&self, settings: &SynthesisSettings, beta: f64) -> SynthesisSettings {
        SynthesisSettings {
            beta,
            w_degree: self.w_degree,
            w_states: self.w_states.clone(),
            input_grid_per_dim: self.input_grid_per_dim,
            ..settings.clone()
        }
    }
}

/// The candidates of `search`, cheapest first, without duplicates (a `W` on no state is
/// the same constant matrix whatever its degree).
fn candidates<const N: usize, const M: usize, const P: usize, Pl: Plant<N, M, P>>(
    plant: &Pl,
    settings: &SynthesisSettings,
    search: &BetaSearch,
) -> Result<Vec<Candidate>, MetricError> {
    let driven = input_driven_states(plant, settings)?;
    let degrees = if search.w_degree_auto {
        vec![2, 4, 6]
    } else {
        vec![settings.w_degree]
    };
    let all: Vec<usize> = (0..N).collect();
    let states = if search.w_states_auto {
        vec![None, Some(all)]
    } else {
        vec![settings.w_states.clone()]
    };
    let inputs_per_dim = |grid: usize| if grid == 0 { 1 } else { grid };
    let mut out: Vec<(usize, Vec<usize>, Candidate)> = Vec::new();
    for s in &states {
        let vars: Vec<usize> = match s {
            Some(v) => v.clone(),
            None => (0..N).filter(|&i| !driven[i]).collect(),
        };
        let needs_grid = vars.iter().any(|&i| driven[i]);
        let grid = if needs_grid && settings.input_grid_per_dim == 0 {
            3
        } else {
            settings.input_grid_per_dim
        };
        for &d in &degrees {
            let degree = if vars.is_empty() { 0 } else { d };
            let basis = Monomials::new(N, &vars, degree)?;
            let cost = basis.len() * inputs_per_dim(grid).pow(M as u32);
            let c = Candidate {
                w_degree: degree,
                w_states: s.clone(),
                input_grid_per_dim: grid,
            };
            let key = (vars.clone(), degree, grid);
            if !out
                .iter()
                .any(|(_, v, o)| (v.clone(), o.w_degree, o.input_grid_per_dim) == key)
            {
                out.push((cost, vars.clone(), c));
            }
        }
    }
    out.sort_by_key(|(cost, _, _)| *cost);
    Ok(out.into_iter().map(|(_, _, c)| c).collect())
}

/// A search's bracket for one candidate: the largest proven `beta` with its metric and the
/// smallest refuted one above it.
struct Bracket<const N: usize, const M: usize> {
    proven: Option<(f64, Metric<N, M>)>,
    refuted: Option<f64>,
}

/// Runs and records the attempts of a search.
pub(super) struct Runner<'a, const N: usize, const M: usize, const P: usize, Pl: Plant<N, M, P>> {
    pub(super) plant: &'a Pl,
    pub(super) settings: &'a SynthesisSettings,
    pub(super) progress: &'a dyn Progress,
    usable: Option<&'a UsableRegion>,
    pub(super) attempts: Vec<BetaAttempt>,
}

/// What one attempt's failure was, or the error that ends the search.
fn classify(err: MetricError) -> Result<(AttemptOutcome, Option<String>), MetricError> {
    match err {
        MetricError::Infeasible { status, .. } => Ok((AttemptOutcome::Infeasible, Some(status))),
        MetricError::NotCertified {
            margin,
            point,
            status,
            ..
        } => Ok((AttemptOutcome::NotCertified { margin, point }, Some(status))),
        MetricError::NotProven { failure, .. } => Ok((
            AttemptOutcome::NotProven {
                what: failure.what.clone(),
                witness: failure.witnesses.first().cloned().unwrap_or_default(),
                counterexample: failure.counterexample,
            },
            None,
        )),
        other => Err(other),
    }
}

impl<const N: usize, const M: usize, const P: usize, Pl: Plant<N, M, P>> Runner<'_, N, M, P, Pl> {
    /// One synthesis with the candidate's basis at `beta`: the proven metric, or `None`
    /// (recorded) when it is infeasible, not certified or not proven.
    ///
    /// # Errors
    /// The errors of [`synthesize`] that say the problem is ill-posed rather than that
    /// this `beta` fails.
    pub(super) fn attempt(
        &mut self,
        c: &Candidate,
        beta: f64,
    ) -> Result<Option<Metric<N, M>>, MetricError> {
        let t0 = Instant::now();
        self.progress.event(&ProgressEvent::AttemptStarted {
            index: self.attempts.len(),
            beta,
            w_degree: c.w_degree,
            w_states: c.w_states.clone(),
        });
        let settings = c.settings(self.settings, beta);
        let (metric, outcome, sdp_status) =
            match synthesize_with_progress(self.plant, &settings, self.progress) {
                Ok(metric) => {
                    let demand = match self.usable {
                        Some(region) => Some(input_demand(self.plant, &metric, region)?),
                        None => None,
                    };
                    let status = metric
                        .report
                        .as_ref()
                        .and_then(|r| r.round_reports.last())
                        .map(|r| r.clarabel_status.clone());
                    let outcome = match &metric.proof {
                        Some(p) => AttemptOutcome::Proven {
                            margin: p.proven_margin,
                            usable: demand.map(|d| d <= 1.0),
                            input_demand: demand,
                        },
                        // Synthesised without the proof (`prove = false`): a sampled
                        // margin, never reported as proven (and never NaN in a file).
                        None => AttemptOutcome::Sampled {
                            margin: metric.report.as_ref().map(|r| r.sampled_margin),
                            usable: demand.map(|d| d <= 1.0),
                            input_demand: demand,
                        },
                    };
                    (Some(metric), outcome, status)
                }
                Err(e) => {
                    let (outcome, status) = classify(e)?;
                    (None, outcome, status)
                }
            };
        let attempt = BetaAttempt {
            beta,
            w_degree: c.w_degree,
            w_states: c.w_states.clone(),
            input_grid_per_dim: c.input_grid_per_dim,
            outcome,
            sdp_status,
            time_s: t0.elapsed().as_secs_f64(),
        };
        log::info!("metric search attempt {}: {attempt}", self.attempts.len());
        self.progress
            .event(&ProgressEvent::Attempt(attempt.clone()));
        self.attempts.push(attempt);
        Ok(metric)
    }

    /// Whether the last attempt at `beta` was proven and usable.
    fn last_usable(&self, beta: f64) -> Option<bool> {
        self.attempts
            .iter()
            .rev()
            .find(|a| a.beta == beta && a.outcome.is_proven())
            .and_then(|a| match a.outcome {
                AttemptOutcome::Proven { usable, .. } => usable,
                _ => None,
            })
            .or_else(|| {
                self.attempts
                    .iter()
                    .rev()
                    .find(|a| a.beta == beta)
                    .and_then(|a| match a.outcome {
                        AttemptOutcome::Sampled { usable, .. } => usable,
                        _ => None,
                    })
            })
    }

    /// The bracket of one candidate from `start`: grow while proven, shrink by 4 while
    /// not (unless `floor` is set: a candidate that must beat `floor` and fails at `start`
    /// is done), then bisect geometrically to `beta_tolerance`.
    ///
    /// # Errors
    /// As [`Runner::attempt`].
    fn bracket(
        &mut self,
        c: &Candidate,
        start: f64,
        floor: Option<f64>,
        search: &BetaSearch,
    ) -> Result<Bracket<N, M>, MetricError> {
        let mut b = start.clamp(search.beta_min, 1.0);
        let mut proven: Option<(f64, Metric<N, M>)> = None;
        let mut refuted: Option<f64> = None;
        loop {
            match self.attempt(c, b)? {
                Some(m) => {
                    proven = Some((b, m));
                    if refuted.is_some() || b >= 1.0 {
                        break;
                    }
                    b = (2.0 * b).min(1.0);
                }
                None => {
                    refuted = Some(b);
                    if proven.is_some() || floor.is_some() || b <= search.beta_min {
                        break;
                    }
                    b = (b / 4.0).max(search.beta_min);
                }
            }
        }
        self.bisect(c, &mut proven, &mut refuted, search.beta_tolerance, |_| {
            true
        })?;
        Ok(Bracket { proven, refuted })
    }

    /// Bisect `[proven, refuted]` geometrically until `refuted <= proven (1 + tol)`; a
    /// proven attempt counts only when `accept` holds for it.
    pub(super) fn bisect(
        &mut self,
        c: &Candidate,
        proven: &mut Option<(f64, Metric<N, M>)>,
        refuted: &mut Option<f64>,
        tol: f64,
        accept: impl Fn(&Self) -> bool,
    ) -> Result<(), MetricError> {
        while let (Some((lo, _)), Some(hi)) = (proven.as_ref(), *refuted) {
            if hi <= lo * (1.0 + tol) {
                break;
            }
            let b = (lo * hi).sqrt();
            match self.attempt(c, b)? {
                Some(m) if accept(self) => *proven = Some((b, m)),
                _ => *refuted = Some(b),
            }
        }
        Ok(())
    }

    /// The largest proven and usable `beta` below the unusable `proven`: halve until one
    /// is usable (down to `beta_min`), then bisect.
    fn bracket_usable(
        &mut self,
        c: &Candidate,
        proven: f64,
        search: &BetaSearch,
    ) -> Result<Option<(f64, Metric<N, M>)>, MetricError> {
        let usable_last = |r: &Self| {
            matches!(
                r.attempts.last().map(|a| &a.outcome),
                Some(
                    AttemptOutcome::Proven {
                        usable: Some(true),
                        ..
                    } | AttemptOutcome::Sampled {
                        usable: Some(true),
                        ..
                    }
                )
            )
        };
        let mut refuted = Some(proven);
        let mut found: Option<(f64, Metric<N, M>)> = None;
        let mut b = proven;
        while found.is_none() && b > search.beta_min {
            b = (b / 2.0).max(search.beta_min);
            match self.attempt(c, b)? {
                Some(m) if usable_last(self) => found = Some((b, m)),
                _ => refuted = Some(b),
            }
        }
        self.bisect(
            c,
            &mut found,
            &mut refuted,
            search.beta_tolerance,
            usable_last,
        )?;
        Ok(found)
    }

    /// The metric with the search's record in its report.
    fn finish(
        &mut self,
        mut metric: Metric<N, M>,
        proven: f64,
        refuted: Option<f64>,
        usable: Option<f64>,
        search: &BetaSearch,
    ) -> Metric<N, M> {
        let report = SearchReport {
            chosen_beta: metric.beta,
            proven_beta: proven,
            refuted_beta: refuted,
            usable_beta: usable,
            beta_tolerance: search.beta_tolerance,
            attempts: std::mem::take(&mut self.attempts),
        };
        if let Some(r) = metric.report.as_mut() {
            r.search = Some(report);
        }
        metric
    }

    /// [`MetricError::NothingProven`] with the attempts so far (`proven`: the largest
    /// proven `beta`, none of which was usable).
    fn nothing_proven(&mut self, search: &BetaSearch, proven: Option<f64>) -> MetricError {
        let advice = match proven {
            Some(b) => format!(
                "beta up to {b:.4e} proves, but its feedback demands inputs outside the input box on the reference region: widen the input box, move the reference away from its limits or shrink the region's radius"
            ),
            None => "lower beta_min, raise w_degree (w_degree = auto), let W depend on more states (w_states = auto), grid the input box (input_grid_per_dim) or shrink the state box".to_string(),
        };
        MetricError::NothingProven {
            beta_min: search.beta_min,
            attempts: std::mem::take(&mut self.attempts),
            advice,
        }
    }
}

/// A region of the plant's dimensions, with finite values and non-negative radii.
fn check_region<const N: usize, const M: usize>(r: &UsableRegion) -> Result<(), MetricError> {
    let bad = |m: String| Err(MetricError::InvalidSettings(format!("usable region: {m}")));
    if r.states.is_empty() || r.states.len() != r.inputs.len() {
        return bad(format!(
            "{} reference states and {} inputs: give at least one state with one input each",
            r.states.len(),
            r.inputs.len()
        ));
    }
    if r.radius.len() != N || r.radius.iter().any(|v| !(v.is_finite() && *v >= 0.0)) {
        return bad(format!(
            "radius {:?} must have {N} finite non-negative entries",
            r.radius
        ));
    }
    for (k, (x, u)) in r.states.iter().zip(&r.inputs).enumerate() {
        if x.len() != N || u.len() != M || x.iter().chain(u).any(|v| !v.is_finite()) {
            return bad(format!(
                "point {k}: state {x:?} (needs {N} finite values) or input {u:?} (needs {M})"
            ));
        }
    }
    Ok(())
}

/// The input demand of `metric`'s contracting feedback on `region`, relative to the input
/// box: the largest `|u_i - c_i| / r_i` over the inputs `u = u_r + int_0^1 K(x_r + s d) d ds`
/// (Simpson's rule, `d = x - x_r`) at the reference points and the corners of their
/// neighbourhoods (clipped to the state box), `c, r` the centre and half-width of `U`. At
/// most `1`: the feedback keeps the inputs in `U` at every checked point (a sample, not a
/// bound over the whole region).
///
/// # Errors
/// [`MetricError::InvalidSettings`] for a region of other dimensions, a reference input
/// outside `U` or a flat input box; the errors of [`ContractionMetric::gain`].
pub fn input_demand<const N: usize, const M: usize, const P: usize, Pl: Plant<N, M, P>>(
    plant: &Pl,
    metric: &Metric<N, M>,
    region: &UsableRegion,
) -> Result<f64, MetricError> {
    check_region::<N, M>(region)?;
    let (x_box, u_box) = (plant.state_box(), plant.input_box());
    let centre = u_box.centre();
    let half: SVector<f64, M> = (u_box.hi() - u_box.lo()) * 0.5;
    if half.iter().any(|h| h.is_nan() || *h <= 0.0) {
        return Err(MetricError::InvalidSettings(
            "the input box is flat in some input: the usable-beta check needs a box of positive width".into(),
        ));
    }
    let mut worst: f64 = 0.0;
    for (xr, ur) in region.states.iter().zip(&region.inputs) {
        let xr = x_box.project(&SVector::<f64, N>::from_column_slice(xr));
        let ur = SVector::<f64, M>::from_column_slice(ur);
        if !u_box.contains(&ur) {
            return Err(MetricError::InvalidSettings(format!(
                "usable region: the reference input {:?} lies outside the input box",
                ur.as_slice()
            )));
        }
        let r = SVector::<f64, N>::from_column_slice(&region.radius);
        let near = ctmpc_model::BoxSet::new_or_empty("neighbourhood", xr - r, xr + r);
        let mut points = vec![xr];
        points.extend(near.corners().iter().map(|x| x_box.project(x)));
        for x in points {
            let d = x - xr;
            let k0 = metric.gain(&xr)?;
            let k1 = metric.gain(&(xr + d * 0.5))?;
            let k2 = metric.gain(&x)?;
            let u = ur + (k0 + k1 * 4.0 + k2) * d / 6.0;
            for i in 0..M {
                worst = worst.max((u[i] - centre[i]).abs() / half[i]);
            }
        }
    }
    Ok(worst)
}
