//! The searches around the synthesis: the largest proven `beta` against known answers, the
//! degree ladder, the diagnosis of a `beta` that does not prove, the usability check and
//! the progress events.

#![allow(clippy::unwrap_used, clippy::expect_used)]

use std::sync::atomic::{AtomicUsize, Ordering};
use std::sync::Mutex;

use ctmpc_metric::{
    input_demand, prove, sample_margin, synthesize, synthesize_max_beta, synthesize_search,
    synthesize_with_progress, Advice, BetaSearch, ContractionMetric, Metric, MetricError,
    NoProgress, ProgressEvent, ProofOutcome, ProofSettings, SynthesisSettings, UsableRegion,
};
use ctmpc_model::{BoxSet, LotkaVolterra, Plant, Real};
use nalgebra::{SMatrix, SVector};

/// A linear plant `x+ = A x + B_u u` on `[-1, 1]^2` (no exogenous input).
#[derive(Debug, Clone, Copy)]
struct Linear2 {
    a: SMatrix<f64, 2, 2>,
    b_u: SMatrix<f64, 2, 1>,
}

impl Plant<2, 1, 1> for Linear2 {
    fn name(&self) -> &str {
        "linear2"
    }
    fn drift<T: Real>(&self, x: &SVector<T, 2>) -> SVector<T, 2> {
        SVector::<T, 2>::new(
            x[0] * self.a[(0, 0)] + x[1] * self.a[(0, 1)],
            x[0] * self.a[(1, 0)] + x[1] * self.a[(1, 1)],
        )
    }
    fn input_matrix<T: Real>(&self, _x: &SVector<T, 2>) -> SMatrix<T, 2, 1> {
        SMatrix::<T, 2, 1>::new(T::from(self.b_u[0]), T::from(self.b_u[1]))
    }
    fn exogenous_matrix<T: Real>(&self, _x: &SVector<T, 2>) -> SMatrix<T, 2, 1> {
        SMatrix::<T, 2, 1>::zeros()
    }
    fn state_box(&self) -> BoxSet<2> {
        BoxSet::cube("state box", -1.0, 1.0).unwrap()
    }
    fn input_box(&self) -> BoxSet<1> {
        BoxSet::cube("input box", -1.0, 1.0).unwrap()
    }
    fn exogenous_box(&self) -> BoxSet<1> {
        BoxSet::cube("exogenous range", 0.0, 0.0).unwrap()
    }
}

/// `A = diag(0.9, 0.5)`, input on state 2 only: state 1 is stable but uncontrollable with
/// rate 0.9, so contraction at rate `beta` needs `0.81 <= 1 - beta`: the largest `beta` is
/// `0.19` (approached from below as the margin's share shrinks).
fn slow_mode() -> Linear2 {
    Linear2 {
        a: SMatrix::<f64, 2, 2>::new(0.9, 0.0, 0.0, 0.5),
        b_u: SMatrix::<f64, 2, 1>::new(0.0, 1.0),
    }
}

/// Constant `W` and `L` on a small grid (the plant is linear).
fn constant_settings() -> SynthesisSettings {
    SynthesisSettings {
        w_degree: 0,
        l_degree: 0,
        grid_per_dim: 3,
        verify_random_points: 20,
        ..SynthesisSettings::default()
    }
}

/// Whether a single synthesis at `beta` fails for the search's reasons (not proven).
fn refuted<const N: usize, const M: usize, const P: usize>(
    plant: &impl Plant<N, M, P>,
    settings: &SynthesisSettings,
    beta: f64,
) -> bool {
    let s = SynthesisSettings {
        beta,
        ..settings.clone()
    };
    match synthesize(plant, &s) {
        Ok(_) => false,
        Err(
            MetricError::Infeasible { .. }
            | MetricError::NotCertified { .. }
            | MetricError::NotProven { .. },
        ) => true,
        Err(e) => panic!("unexpected error at beta = {beta}: {e}"),
    }
}

/// The proven `beta` of a search's metric, checked: the proof holds again, and the LMI at
/// random points the synthesis never saw has a positive smallest eigenvalue.
fn check_proven<const N: usize, const M: usize, const P: usize>(
    plant: &impl Plant<N, M, P>,
    metric: &Metric<N, M>,
) -> f64 {
    let search = metric.report.as_ref().unwrap().search.as_ref().unwrap();
    assert_eq!(search.chosen_beta, metric.beta);
    check_proof(plant, metric);
    search.proven_beta
}

/// The proof of `metric` holds again, and the LMI at points the synthesis never saw has a
/// positive smallest eigenvalue.
fn check_proof<const N: usize, const M: usize, const P: usize>(
    plant: &impl Plant<N, M, P>,
    metric: &Metric<N, M>,
) {
    assert!(matches!(
        prove(plant, metric, &ProofSettings::default()).unwrap(),
        ProofOutcome::Proven(_)
    ));
    let sampled = sample_margin(plant, metric, 7, 500, 77).unwrap();
    assert!(sampled.margin > 0.0, "{sampled:?}");
}

#[test]
fn max_beta_of_an_uncontrollable_slow_mode_is_just_below_0_19() {
    let plant = slow_mode();
    let settings = constant_settings();
    let search = BetaSearch::max();
    let metric = synthesize_max_beta(&plant, &settings, &search).unwrap();
    let b = check_proven(&plant, &metric);
    let report = metric.report.as_ref().unwrap().search.clone().unwrap();
    // Known answer: beta < 0.19, and within the search's precision of it.
    assert!(
        b < 0.19 && b > 0.19 / (1.0 + 2.0 * search.beta_tolerance),
        "{b}"
    );
    let hi = report.refuted_beta.unwrap();
    eprintln!(
        "slow mode: bracket [{b}, {hi}], {} attempts",
        report.attempts.len()
    );
    assert!(hi > b && hi <= b * (1.0 + search.beta_tolerance) * (1.0 + 1e-12));
    // Neither timid nor claiming what it cannot prove.
    assert!(refuted(
        &plant,
        &settings,
        b * (1.0 + 2.0 * search.beta_tolerance)
    ));
    // Every attempt is recorded, with the bracket's ends among them.
    assert!(report
        .attempts
        .iter()
        .any(|a| a.beta == b && a.outcome.is_proven()));
    assert!(report
        .attempts
        .iter()
        .any(|a| a.beta == hi && !a.outcome.is_proven()));
    // And the report survives the metric file.
    let back = Metric::<2, 1>::from_json(&metric.to_json().unwrap()).unwrap();
    assert_eq!(back.report.unwrap().search.unwrap(), report);
}

/// Heavy (LV proves up to beta close to 1, where each attempt's proof takes about a minute:
/// several minutes in all on 2 cores): run with `--ignored`.
#[test]
#[ignore]
fn lotka_volterra_max_beta_proves_and_the_next_step_does_not() {
    let plant = LotkaVolterra::default();
    let settings = SynthesisSettings::lotka_volterra();
    let search = BetaSearch::max();
    let metric = synthesize_max_beta(&plant, &settings, &search).unwrap();
    let b = check_proven(&plant, &metric);
    let report = metric.report.as_ref().unwrap().search.clone().unwrap();
    eprintln!(
        "LV bracket [{b}, {:?}], {} attempts:",
        report.refuted_beta,
        report.attempts.len()
    );
    for a in &report.attempts {
        eprintln!("  {a}");
    }
    assert!(
        b >= settings.beta,
        "the preset's beta 0.1 proves, so the max is at least it"
    );
    assert!(refuted(
        &plant,
        &settings,
        b * (1.0 + 2.0 * search.beta_tolerance)
    ));
}

#[test]
fn a_beta_that_does_not_prove_is_diagnosed() {
    // The slow mode limits beta to 0.19: beta = 0.5 cannot prove.
    let plant = slow_mode();
    let settings = SynthesisSettings {
        beta: 0.5,
        ..constant_settings()
    };
    let err = synthesize_search(&plant, &settings, &BetaSearch::default(), None, &NoProgress)
        .unwrap_err();
    let msg = err.to_string();
    eprintln!("{msg}");
    let MetricError::Diagnosed(d) = err else {
        panic!("expected a diagnosis, got {msg}")
    };
    let b = d.proven_beta.expect("a smaller beta proves");
    assert!(b < 0.19 && b > 0.19 / 2.0, "{b}");
    assert!(
        msg.contains(&format!("{b:.4e}")),
        "names the proven beta: {msg}"
    );
    // The named beta really proves, independently of the search's own record.
    let proven = synthesize(
        &plant,
        &SynthesisSettings {
            beta: b,
            ..settings.clone()
        },
    )
    .unwrap();
    check_proof(&plant, &proven);
    // The binding point is in the box and the LMI at beta = 0.5 fails there for the
    // metric proven at b (A is the same everywhere, so any point binds equally).
    let binding = d.binding.as_ref().expect("a binding point");
    assert!(msg.contains("binds at x ="), "{msg}");
    assert!(plant
        .state_box()
        .contains(&SVector::<f64, 2>::from_column_slice(&binding.state)));
    assert!(binding.eigenvalue.unwrap() < 0.0);
    // Advice in order, starting with the beta that proved; B_u constant and W on no driven
    // state: no input-grid advice; x1 is uncontrollable (rate 0.9), named last.
    assert!(matches!(d.advice.first(), Some(Advice::LowerBeta { proven: Some(p) }) if *p == b));
    assert!(!d
        .advice
        .iter()
        .any(|a| matches!(a, Advice::GridInputs { .. })));
    assert!(matches!(
        d.advice.last(),
        Some(Advice::UncontrollableDirection(u)) if (u.rate - 0.9).abs() < 1e-9
    ));
    // With the search skipped, the error says so and names no beta.
    let quick = BetaSearch {
        diagnose_search: false,
        ..BetaSearch::default()
    };
    let err = synthesize_search(&plant, &settings, &quick, None, &NoProgress).unwrap_err();
    let MetricError::Diagnosed(d) = err else {
        panic!("expected a diagnosis")
    };
    assert!(!d.searched && d.proven_beta.is_none() && d.attempts.len() == 1);
    assert!(d.to_string().contains("skipped"));
}

#[test]
fn an_uncontrollable_unstable_mode_is_named_and_only_useful_advice_given() {
    // A = diag(1.2, 0.5): state 1 unstable and uncontrollable: nothing proves.
    let plant = Linear2 {
        a: SMatrix::<f64, 2, 2>::new(1.2, 0.0, 0.0, 0.5),
        b_u: SMatrix::<f64, 2, 1>::new(0.0, 1.0),
    };
    let settings = SynthesisSettings {
        w_states: Some(vec![]),
        ..constant_settings()
    };
    let search = BetaSearch {
        beta_min: 1e-2,
        ..BetaSearch::default()
    };
    let err = synthesize_search(&plant, &settings, &search, None, &NoProgress).unwrap_err();
    let msg = err.to_string();
    let MetricError::Diagnosed(d) = err else {
        panic!("expected a diagnosis, got {msg}")
    };
    assert!(d.searched && d.proven_beta.is_none(), "{msg}");
    // Nothing proved down to beta_min: "lower beta" cannot help; W is constant in no
    // state: its degree cannot help; B_u is constant and W on no driven state: no input grid.
    assert!(!d.advice.iter().any(|a| matches!(
        a,
        Advice::LowerBeta { .. } | Advice::RaiseWDegree { .. } | Advice::GridInputs { .. }
    )));
    assert!(d
        .advice
        .iter()
        .any(|a| matches!(a, Advice::MoreWStates { .. })));
    let u = d
        .advice
        .iter()
        .find_map(|a| match a {
            Advice::UncontrollableDirection(u) => Some(u.clone()),
            _ => None,
        })
        .expect("the uncontrollable direction");
    assert!((u.direction[0].abs() - 1.0).abs() < 1e-9 && u.direction[1].abs() < 1e-9);
    assert!((u.rate - 1.2).abs() < 1e-9);
    assert!(msg.contains("cannot move"), "{msg}");
    // A search for the max reports that nothing proves, with every attempt.
    let max = BetaSearch {
        beta_min: 1e-2,
        ..BetaSearch::max()
    };
    match synthesize_search(&plant, &settings, &max, None, &NoProgress) {
        Err(MetricError::NothingProven { attempts, .. }) => {
            assert!(attempts.iter().all(|a| !a.outcome.is_proven()));
            assert_eq!(attempts.last().unwrap().beta, 1e-2);
        }
        other => panic!("expected NothingProven, got {other:?}"),
    }
}

#[test]
fn the_degree_ladder_keeps_the_cheapest_basis_that_proves() {
    // The cheapest candidate (W of degree 2 on x1) proves at beta = 0.15 < 0.19: the ladder
    // stops there.
    let plant = slow_mode();
    let settings = SynthesisSettings {
        beta: 0.15,
        l_degree: 0,
        grid_per_dim: 3,
        verify_random_points: 20,
        ..SynthesisSettings::default()
    };
    let search = BetaSearch {
        w_degree_auto: true,
        w_states_auto: true,
        ..BetaSearch::default()
    };
    let metric = synthesize_search(&plant, &settings, &search, None, &NoProgress).unwrap();
    let report = metric.report.as_ref().unwrap();
    let attempts = &report.search.as_ref().unwrap().attempts;
    // Cheapest first: W on x1 (the state the input does not drive) of degree 2.
    assert_eq!(attempts[0].w_degree, 2);
    assert_eq!(attempts[0].w_states, None);
    assert!(attempts.last().unwrap().outcome.is_proven());
    assert!(attempts[..attempts.len() - 1]
        .iter()
        .all(|a| !a.outcome.is_proven()));
    assert_eq!(report.w_degree, attempts.last().unwrap().w_degree);
    check_proven(&plant, &metric);
}

#[test]
fn input_demand_of_a_constant_gain_matches_the_hand_computation() {
    let plant = Linear2 {
        a: SMatrix::<f64, 2, 2>::new(1.0, 0.1, 0.0, 1.0),
        b_u: SMatrix::<f64, 2, 1>::new(0.0, 0.1),
    };
    let settings = SynthesisSettings {
        beta: 0.05,
        ..constant_settings()
    };
    let metric = synthesize(&plant, &settings).unwrap();
    let k = metric.gain(&SVector::zeros()).unwrap();
    let region = UsableRegion {
        states: vec![vec![0.2, -0.1]],
        inputs: vec![vec![0.3]],
        radius: vec![0.1, 0.05],
    };
    // u = u_r + K d at the corners d = (+-0.1, +-0.05): |u| / 1 at worst.
    let mut expect: f64 = 0.3f64.abs();
    for s0 in [-1.0, 1.0] {
        for s1 in [-1.0, 1.0] {
            let u = 0.3 + k[(0, 0)] * 0.1 * s0 + k[(0, 1)] * 0.05 * s1;
            expect = expect.max(u.abs());
        }
    }
    let got = input_demand(&plant, &metric, &region).unwrap();
    assert!((got - expect).abs() < 1e-12, "{got} vs {expect}");
    // A region outside the input box or of the wrong size is an error, not a number.
    let bad = UsableRegion {
        inputs: vec![vec![3.0]],
        ..region.clone()
    };
    assert!(matches!(
        input_demand(&plant, &metric, &bad),
        Err(MetricError::InvalidSettings(_))
    ));
    let bad = UsableRegion {
        radius: vec![0.1],
        ..region
    };
    assert!(matches!(
        input_demand(&plant, &metric, &bad),
        Err(MetricError::InvalidSettings(_))
    ));
}

#[test]
fn max_search_with_a_region_returns_the_largest_usable_beta() {
    // The double integrator-like plant: a larger beta needs a larger gain, so a wide region
    // caps the usable beta below the proven one.
    let plant = Linear2 {
        a: SMatrix::<f64, 2, 2>::new(1.0, 0.1, 0.0, 1.0),
        b_u: SMatrix::<f64, 2, 1>::new(0.0, 0.1),
    };
    let settings = SynthesisSettings {
        beta: 0.05,
        ..constant_settings()
    };
    let region = UsableRegion {
        states: vec![vec![0.0, 0.0]],
        inputs: vec![vec![0.0]],
        radius: vec![0.05, 0.05],
    };
    let search = BetaSearch::max();
    let metric = synthesize_search(&plant, &settings, &search, Some(&region), &NoProgress).unwrap();
    let report = metric.report.as_ref().unwrap().search.clone().unwrap();
    let usable = report.usable_beta.expect("a usable beta");
    assert_eq!(metric.beta, usable);
    assert!(usable <= report.proven_beta);
    assert!(input_demand(&plant, &metric, &region).unwrap() <= 1.0);
    eprintln!(
        "proven {} usable {usable}: {:#?}",
        report.proven_beta,
        report
            .attempts
            .iter()
            .map(ToString::to_string)
            .collect::<Vec<_>>()
    );
}

#[test]
fn progress_reaches_the_caller() {
    let plant = slow_mode();
    let rounds = AtomicUsize::new(0);
    let cells = AtomicUsize::new(0);
    let done = Mutex::new(Vec::new());
    let progress = |e: &ProgressEvent| match e {
        ProgressEvent::Round { .. } => {
            rounds.fetch_add(1, Ordering::Relaxed);
        }
        ProgressEvent::ProofCells { .. } => {
            cells.fetch_add(1, Ordering::Relaxed);
        }
        ProgressEvent::ProofDone { proven, .. } => done.lock().unwrap().push(*proven),
        _ => {}
    };
    let metric = synthesize_with_progress(&plant, &constant_settings(), &progress).unwrap();
    let report = metric.report.as_ref().unwrap();
    assert_eq!(rounds.load(Ordering::Relaxed), report.round_reports.len());
    assert!(cells.load(Ordering::Relaxed) >= 1);
    assert_eq!(*done.lock().unwrap(), vec![true]);
    // A search reports each attempt as it ends.
    let attempts = AtomicUsize::new(0);
    let on_attempt = |e: &ProgressEvent| {
        if let ProgressEvent::Attempt(_) = e {
            attempts.fetch_add(1, Ordering::Relaxed);
        }
    };
    let metric = synthesize_search(
        &plant,
        &constant_settings(),
        &BetaSearch::max(),
        None,
        &on_attempt,
    )
    .unwrap();
    let n = metric.report.unwrap().search.unwrap().attempts.len();
    assert_eq!(attempts.load(Ordering::Relaxed), n);
}

#[test]
fn bad_search_settings_are_typed_errors() {
    let plant = slow_mode();
    for search in [
        BetaSearch {
            beta_tolerance: 0.0,
            ..BetaSearch::max()
        },
        BetaSearch {
            beta_min: 0.0,
            ..BetaSearch::max()
        },
        BetaSearch {
            beta_min: f64::NAN,
            ..BetaSearch::max()
        },
    ] {
        let err = synthesize_search(&plant, &constant_settings(), &search, None, &NoProgress)
            .unwrap_err();
        assert!(matches!(err, MetricError::InvalidSettings(_)), "{err}");
    }
}
