//! CCMPC on a linear plant with a constant DCCM certified by a Lyapunov equation: the
//! straight-line oracle is then the exact Riemannian distance, so every result can be
//! checked against closed forms and brute force.

#![allow(clippy::unwrap_used, clippy::expect_used)]

mod common;

use common::{dist, forecast, linear_metric, linear_reference, step, Linear};
use ctmpc_model::Plant;
use ctmpc_mpc::{
    Applied, CcMpc, Controller, EconomicCost, FeedbackController, FeedbackOptions, GeodesicOracle,
    InputEnergy, MpcError, MpcSettings, Status, StepInput, StraightLine, TerminalCost,
};
use nalgebra::{vector, SVector};
use proptest::prelude::*;

const BETA: f64 = 0.3;

fn settings(h: usize) -> MpcSettings {
    MpcSettings {
        horizon: h,
        time_budget: None,
        ..MpcSettings::default()
    }
}

/// The metric certificate itself: `(A+BK)^T M (A+BK) - (1-beta) M < 0` by eigenvalues.
#[test]
fn linear_metric_is_certified() {
    let (_, m) = linear_metric(BETA);
    let ac = common::A + vector![1.0, 0.0] * common::K;
    let lhs = ac.transpose() * m * ac - m * (1.0 - BETA);
    assert!(lhs.symmetric_eigenvalues().max() < 0.0);
}

/// Without the contraction constraint and with l = ||u||^2 the solution is u = 0.
#[test]
fn unconstrained_economic_solution_is_zero() {
    let (metric, _) = linear_metric(BETA);
    let s = MpcSettings {
        contraction: false,
        ..settings(5)
    };
    let mut mpc = CcMpc::new(Linear, metric, InputEnergy, StraightLine, s).unwrap();
    let reference = linear_reference(10);
    let (u, rep) = step(
        &mut mpc,
        0,
        &vector![1.0, 0.5],
        &vector![0.2],
        &forecast(&[0.2; 5]),
        &reference,
    )
    .unwrap();
    assert_eq!(rep.status, Status::Solved);
    assert!(rep.kkt_residual <= 1e-6);
    assert!(u.norm() < 1e-6, "{u}");
    assert!(mpc.predicted_inputs().iter().all(|v| v.norm() < 1e-6));
}

/// Brute force on N = 1: min u^2 s.t. d(x_1(u), x*_1) <= sqrt(1-beta) d_0, u in U, by a
/// fine grid over u; the SQP must agree to the grid resolution (and be no worse).
#[test]
fn brute_force_horizon_one() {
    let (metric, m) = linear_metric(BETA);
    let reference = linear_reference(4);
    let plant = Linear;
    for (x0, nu) in [
        (vector![1.0, 0.5], 0.3),
        (vector![2.5, -1.0], -0.4),
        (vector![3.0, 1.0], 0.0),
    ] {
        let mut mpc = CcMpc::new(
            Linear,
            metric.clone(),
            InputEnergy,
            StraightLine,
            settings(1),
        )
        .unwrap();
        let (u, rep) = step(&mut mpc, 0, &x0, &vector![nu], &forecast(&[nu]), &reference).unwrap();
        assert_eq!(rep.status, Status::Solved, "{rep:?}");
        let d0 = dist(&m, &x0, &reference[0]);
        let bound = (1.0 - BETA).sqrt() * d0;
        let mut best = f64::INFINITY;
        let mut best_u = f64::NAN;
        let n = 600_001;
        for j in 0..n {
            let uu = -3.0 + 6.0 * j as f64 / (n - 1) as f64;
            let x1 = plant.step_unchecked(&x0, &vector![uu], &vector![nu]);
            if dist(&m, &x1, &reference[1]) <= bound && uu * uu < best {
                best = uu * uu;
                best_u = uu;
            }
        }
        assert!((u[0] - best_u).abs() < 2e-5, "sqp {u} grid {best_u}");
        assert!(u[0] * u[0] <= best + 1e-6);
        assert!(rep.max_contraction_residual <= 1e-7, "{rep:?}");
    }
}

/// Brute force on N = 2 over a grid in (u_0, u_1), refined around the best grid point.
#[test]
fn brute_force_horizon_two() {
    let (metric, m) = linear_metric(BETA);
    let reference = linear_reference(4);
    let plant = Linear;
    let x0 = vector![3.0, 0.0];
    let nus = [0.8, 0.8];
    let mut mpc = CcMpc::new(Linear, metric, InputEnergy, StraightLine, settings(2)).unwrap();
    let (_, rep) = step(
        &mut mpc,
        0,
        &x0,
        &vector![nus[0]],
        &forecast(&nus),
        &reference,
    )
    .unwrap();
    assert_eq!(rep.status, Status::Solved, "{rep:?}");
    let sol = [mpc.predicted_inputs()[0][0], mpc.predicted_inputs()[1][0]];
    let d0 = dist(&m, &x0, &reference[0]);
    let feasible = |u0: f64, u1: f64| {
        let x1 = plant.step_unchecked(&x0, &vector![u0], &vector![nus[0]]);
        let x2 = plant.step_unchecked(&x1, &vector![u1], &vector![nus[1]]);
        dist(&m, &x1, &reference[1]) <= (1.0 - BETA).sqrt() * d0
            && dist(&m, &x2, &reference[2]) <= (1.0 - BETA) * d0
    };
    let mut centre = (0.0, 0.0);
    let mut half = 3.0;
    let mut best = f64::INFINITY;
    let mut local = (f64::NAN, f64::NAN);
    for _ in 0..6 {
        let n = 401;
        for a in 0..n {
            for b in 0..n {
                let u0 =
                    (centre.0 - half + 2.0 * half * a as f64 / (n - 1) as f64).clamp(-3.0, 3.0);
                let u1 =
                    (centre.1 - half + 2.0 * half * b as f64 / (n - 1) as f64).clamp(-3.0, 3.0);
                let c = u0 * u0 + u1 * u1;
                if c < best && feasible(u0, u1) {
                    best = c;
                    local = (u0, u1);
                }
            }
        }
        centre = local;
        half *= 0.05;
    }
    let cost = sol[0] * sol[0] + sol[1] * sol[1];
    assert!(
        best > 1e-2,
        "the instance must have an active contraction constraint"
    );
    assert!(
        (cost - best).abs() < 1e-5,
        "sqp {sol:?} ({cost}) brute {centre:?} ({best})"
    );
    assert!(
        (sol[0] - centre.0).abs() < 1e-3 && (sol[1] - centre.1).abs() < 1e-3,
        "sqp {sol:?} ({cost}) brute {centre:?} ({best})"
    );
}

/// On the reference (d_0 = 0) with B_u = B_nu and an unforced reference the feasible set
/// is a point and the first input is -nu_k.
#[test]
fn on_reference_applies_minus_nu() {
    let (metric, _) = linear_metric(BETA);
    let reference = linear_reference(10);
    let mut mpc = CcMpc::new(Linear, metric, InputEnergy, StraightLine, settings(5)).unwrap();
    let nu = [0.3, 0.1, -0.2, 0.0, 0.4];
    let (u, rep) = step(
        &mut mpc,
        0,
        &reference[0],
        &vector![nu[0]],
        &forecast(&nu),
        &reference,
    )
    .unwrap();
    assert_eq!(rep.status, Status::OnReference);
    assert_eq!(rep.applied, Applied::ClosedForm);
    assert!((u[0] + 0.3).abs() < 1e-12);
    for (i, ui) in mpc.predicted_inputs().iter().enumerate() {
        assert!((ui[0] + nu[i]).abs() < 1e-12);
    }
    assert!(rep.max_contraction_residual.abs() < 1e-9);
}

/// Just off the reference (d_0 about 1e-5): with the floor lowered below E_0 the NLP still
/// converges and u_0 is close to -nu_k; with the default floor (1e-8) the same state is
/// handled in closed form (contracting feedback plan) and applies nearly the same input.
#[test]
fn near_reference_converges() {
    let (metric, _) = linear_metric(BETA);
    let reference = linear_reference(10);
    let nu = [0.3, 0.1, -0.2, 0.0, 0.4];
    let x0 = reference[0] + vector![1e-5, -1e-5];
    let mut inputs = Vec::new();
    for (floor, status) in [(1e-12, Status::Solved), (1e-8, Status::OnReference)] {
        let s = MpcSettings {
            e0_floor: floor,
            ..settings(5)
        };
        let mut mpc = CcMpc::new(Linear, metric.clone(), InputEnergy, StraightLine, s).unwrap();
        let (u, rep) = step(
            &mut mpc,
            0,
            &x0,
            &vector![nu[0]],
            &forecast(&nu),
            &reference,
        )
        .unwrap();
        assert!(
            rep.d0 * rep.d0 > 1e-12 && rep.d0 * rep.d0 < 1e-8,
            "{}",
            rep.d0
        );
        assert_eq!(rep.status, status, "{rep:?}");
        assert!((u[0] + 0.3).abs() < 1e-4, "{u}");
        assert!(rep.max_contraction_residual <= 1e-9);
        inputs.push(u[0]);
    }
    assert!((inputs[0] - inputs[1]).abs() < 1e-4, "{inputs:?}");
}

/// Closed loop with exact forecasts: d(x_k, x*_k) <= (1-beta)^{k/2} d_0 at every step,
/// all inputs in U, every solved step verified and below the KKT tolerance. Also with the
/// geodesic oracle (a constant metric's geodesic is the straight line), which must give the
/// same inputs.
#[test]
fn closed_loop_decays_at_the_certified_rate() {
    let (metric, m) = linear_metric(BETA);
    let steps = 30;
    let h = 5;
    let reference = linear_reference(steps + h + 1);
    let nu_true: Vec<f64> = (0..steps + h)
        .map(|k| 0.3 * (0.4 * k as f64).sin())
        .collect();
    let mut mpc = CcMpc::new(
        Linear,
        metric.clone(),
        InputEnergy,
        StraightLine,
        settings(h),
    )
    .unwrap();
    let geo = GeodesicOracle::new(Default::default()).unwrap();
    let mut mpc_geo = CcMpc::new(Linear, metric, InputEnergy, geo, settings(h)).unwrap();
    let mut x = vector![-1.0, 2.5];
    let d0 = dist(&m, &x, &reference[0]);
    let u_box = Linear.input_box();
    let mut iterations = 0;
    for k in 0..steps {
        let f = forecast(&nu_true[k..k + h]);
        let (u, rep) = step(&mut mpc, k, &x, &vector![nu_true[k]], &f, &reference[k..]).unwrap();
        let (ug, repg) = step(
            &mut mpc_geo,
            k,
            &x,
            &vector![nu_true[k]],
            &f,
            &reference[k..],
        )
        .unwrap();
        assert!(u_box.contains(&u));
        assert!(
            (u - ug).norm() < 1e-6,
            "k {k}: {u} vs {ug} ({rep:?} / {repg:?})"
        );
        if rep.status == Status::Solved {
            assert!(rep.kkt_residual <= 1e-6);
            // KKT feasibility 1e-6 on E / r - 1 allows d / sqrt(r) - 1 <= 5e-7.
            assert!(
                rep.max_contraction_residual <= 5e-7 * rep.d0 + 1e-12,
                "{rep:?}"
            );
        }
        assert!(
            matches!(rep.status, Status::Solved | Status::OnReference),
            "{rep:?}"
        );
        iterations += rep.iterations;
        x = Linear.step(&x, &u, &vector![nu_true[k]]).unwrap();
        let d = dist(&m, &x, &reference[k + 1]);
        assert!(
            d <= (1.0 - BETA).powf((k + 1) as f64 / 2.0) * d0 * (1.0 + 1e-6) + 1e-12,
            "k {k}: d {d}"
        );
    }
    assert!(
        iterations < 10 * steps,
        "mean iterations {}",
        iterations as f64 / steps as f64
    );
}

/// The contracting feedback with feedforward compensation satisfies the one-step
/// contraction under exact measurement; without compensation it does not, here.
#[test]
fn feedback_baseline_contracts_with_compensation() {
    let (metric, m) = linear_metric(BETA);
    let reference = linear_reference(4);
    let mut fb = FeedbackController::new(
        Linear,
        metric.clone(),
        StraightLine,
        FeedbackOptions::default(),
    )
    .unwrap();
    let mut plain = FeedbackController::new(
        Linear,
        metric,
        StraightLine,
        FeedbackOptions {
            compensate: false,
            ..FeedbackOptions::default()
        },
    )
    .unwrap();
    let x0 = reference[0] + vector![0.05, -0.05];
    let nu = vector![0.8];
    let (u, rep) = step(&mut fb, 0, &x0, &nu, &forecast(&[0.8]), &reference).unwrap();
    let x1 = Linear.step(&x0, &u, &nu).unwrap();
    let d0 = dist(&m, &x0, &reference[0]);
    assert!((rep.d0 - d0).abs() < 1e-12);
    assert!(dist(&m, &x1, &reference[1]) <= (1.0 - BETA).sqrt() * d0);
    assert!(rep.max_contraction_residual <= 1e-12);
    // u = u* + K (x - x*) with u* = -nu.
    let expect = -0.8 + (common::K * (x0 - reference[0]))[0];
    assert!((u[0] - expect).abs() < 1e-12);
    // Without compensation the feedback acts about the reference input u*_ref = 0 (the
    // reference is unforced), which a step input must carry.
    let f = forecast(&[0.8]);
    let missing = plain.step(&StepInput::new(0, &x0, &f, &reference));
    assert!(
        matches!(missing, Err(MpcError::TooShort { .. })),
        "{missing:?}"
    );
    let u_ref = [vector![0.0]];
    let (u_plain, rep_plain) = plain
        .step(&StepInput::new(0, &x0, &f, &reference).with_reference_inputs(&u_ref))
        .unwrap();
    assert!((u_plain[0] - (common::K * (x0 - reference[0]))[0]).abs() < 1e-12);
    assert!(rep_plain.max_contraction_residual > 0.0);
    assert_eq!(Controller::<2, 1, 1>::name(&fb), "feedback_ff");
}

/// Error paths: short forecast and window, NaN, state outside the metric's domain, bad
/// settings. Never a panic.
#[test]
fn bad_input_is_a_typed_error() {
    let (metric, _) = linear_metric(BETA);
    let reference = linear_reference(10);
    let mut mpc = CcMpc::new(
        Linear,
        metric.clone(),
        InputEnergy,
        StraightLine,
        settings(5),
    )
    .unwrap();
    let x = vector![1.0, 0.0];
    let nu = vector![0.0];
    let f5 = forecast(&[0.0; 5]);
    assert!(matches!(
        step(&mut mpc, 0, &x, &nu, &forecast(&[0.0; 3]), &reference),
        Err(MpcError::TooShort {
            what: "forecast",
            needed: 5,
            got: 3,
            ..
        })
    ));
    assert!(matches!(
        step(&mut mpc, 0, &x, &nu, &f5, &reference[..5]),
        Err(MpcError::TooShort {
            what: "reference window",
            needed: 6,
            got: 5,
            ..
        })
    ));
    assert!(matches!(
        step(&mut mpc, 0, &vector![f64::NAN, 0.0], &nu, &f5, &reference),
        Err(MpcError::NonFinite { .. })
    ));
    assert!(matches!(
        step(&mut mpc, 0, &x, &vector![f64::INFINITY], &f5, &reference),
        Err(MpcError::Model(_))
    ));
    assert!(matches!(
        step(&mut mpc, 0, &vector![7.0, 0.0], &nu, &f5, &reference),
        Err(MpcError::OutsideMetricDomain { component: 0, .. })
    ));
    let mut bad_ref = reference.clone();
    bad_ref[3] = vector![0.0, f64::NAN];
    assert!(matches!(
        step(&mut mpc, 0, &x, &nu, &f5, &bad_ref),
        Err(MpcError::NonFinite { index: 3, .. })
    ));
    for s in [
        MpcSettings {
            horizon: 0,
            ..MpcSettings::default()
        },
        MpcSettings {
            beta: Some(1.5),
            ..MpcSettings::default()
        },
        MpcSettings {
            kkt_tolerance: -1.0,
            ..MpcSettings::default()
        },
        MpcSettings {
            time_budget: Some(f64::NAN),
            ..MpcSettings::default()
        },
    ] {
        assert!(matches!(
            CcMpc::new(Linear, metric.clone(), InputEnergy, StraightLine, s),
            Err(MpcError::InvalidSettings { .. })
        ));
    }
    // Still usable after errors.
    assert!(step(&mut mpc, 0, &x, &nu, &f5, &reference).is_ok());
    let msg = MpcError::TooShort {
        what: "forecast",
        horizon: 5,
        needed: 5,
        got: 3,
    }
    .to_string();
    assert!(msg.contains("shorten the horizon"));
}

/// A time budget that is exhausted at once falls back to the contracting feedback and
/// says so.
#[test]
fn exhausted_budget_falls_back_to_feedback() {
    let (metric, _) = linear_metric(BETA);
    let reference = linear_reference(10);
    let s = MpcSettings {
        time_budget: Some(1e-12),
        ..settings(5)
    };
    let mut mpc = CcMpc::new(Linear, metric, InputEnergy, StraightLine, s).unwrap();
    let x = vector![1.0, 2.0];
    let (u, rep) = step(
        &mut mpc,
        0,
        &x,
        &vector![0.1],
        &forecast(&[0.1; 5]),
        &reference,
    )
    .unwrap();
    assert_eq!(rep.status, Status::TimeBudget);
    assert_eq!(rep.applied, Applied::Fallback);
    let expect = -0.1 + (common::K * (x - reference[0]))[0];
    assert!((u[0] - expect).abs() < 1e-12);
    assert!(rep.max_contraction_residual <= 1e-12);
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(48))]

    /// Random states and disturbances: inputs in U; when solved, KKT below tolerance and
    /// every contraction constraint verified; the optimum is no worse than the feedback
    /// rollout (a feasible point).
    #[test]
    fn solved_steps_satisfy_constraints(
        x1 in -4.0f64..4.0, x2 in -4.0f64..4.0,
        nus in proptest::collection::vec(-0.8f64..0.8, 5),
        h in 1usize..6,
    ) {
        let (metric, m) = linear_metric(BETA);
        let reference = linear_reference(10);
        let mut mpc = CcMpc::new(Linear, metric, InputEnergy, StraightLine, settings(h)).unwrap();
        let x = vector![x1, x2];
        let (u, rep) = step(&mut mpc, 0, &x, &vector![nus[0]], &forecast(&nus[..h]), &reference).unwrap();
        prop_assert!(Linear.input_box().contains(&u));
        if rep.status == Status::Solved {
            prop_assert!(rep.kkt_residual <= 1e-6);
            prop_assert!(rep.max_contraction_residual <= 1e-7 * (1.0 + rep.d0), "{:?}", rep);
            // Cross-check the first constraint independently.
            let x1n = Linear.step(&x, &u, &vector![nus[0]]).unwrap();
            let d0 = dist(&m, &x, &reference[0]);
            // KKT feasibility 1e-6 on E / r - 1 allows a relative excess of 5e-7 in d.
            prop_assert!(dist(&m, &x1n, &reference[1]) <= (1.0 - BETA).sqrt() * d0 * (1.0 + 1e-6) + 1e-12);
        } else {
            prop_assert!(rep.applied == Applied::Fallback || rep.applied == Applied::ClosedForm, "{:?}", rep);
        }
        let _: SVector<f64, 1> = u;
    }
}

/// The linearised state box: without contraction, a disturbance that would push the
/// state out of X is countered by the least input that keeps it in (closed form for
/// N = 1: u_0 = hi - (A x_0)_0 - nu); for N = 5 every predicted state stays in X.
#[test]
fn state_box_is_enforced() {
    let (metric, _) = linear_metric(BETA);
    let reference = linear_reference(10);
    let x0 = vector![4.8, 0.0];
    let s1 = MpcSettings {
        contraction: false,
        ..settings(1)
    };
    let mut mpc = CcMpc::new(Linear, metric.clone(), InputEnergy, StraightLine, s1).unwrap();
    let (u, rep) = step(
        &mut mpc,
        0,
        &x0,
        &vector![1.0],
        &forecast(&[1.0]),
        &reference,
    )
    .unwrap();
    assert_eq!(rep.status, Status::Solved, "{rep:?}");
    let expect = 5.0 - (common::A * x0)[0] - 1.0;
    assert!((u[0] - expect).abs() < 1e-7, "{u} vs {expect}");
    let s5 = MpcSettings {
        contraction: false,
        ..settings(5)
    };
    let mut mpc = CcMpc::new(Linear, metric, InputEnergy, StraightLine, s5).unwrap();
    let (_, rep) = step(
        &mut mpc,
        0,
        &x0,
        &vector![1.0],
        &forecast(&[1.0; 5]),
        &reference,
    )
    .unwrap();
    assert_eq!(rep.status, Status::Solved, "{rep:?}");
    let xb = Linear.state_box();
    for x in mpc.predicted_states() {
        assert!(
            x.iter().zip(xb.hi().iter()).all(|(v, h)| *v <= h + 1e-7),
            "{x}"
        );
    }
    assert!(mpc.predicted_inputs().iter().any(|u| u.norm() > 0.1));
}

/// An economic cost that depends on the state, `l = u^2 + 0.5 (x_1 - 1)^2 + 0.3 x_1 x_2 u`
/// (derivatives by AD, a nonconvex cross term), against brute force on N = 1 (terminal
/// cost `l(x_1, 0)` included).
#[test]
fn economic_cost_brute_force() {
    use ctmpc_model::Real;
    use ctmpc_mpc::{Stage, StageCost};
    struct Economic;
    impl StageCost<2, 1> for Economic {
        fn eval<T: Real>(&self, x: &SVector<T, 2>, u: &SVector<T, 1>, _: &Stage<'_, 2, 1>) -> T {
            u[0] * u[0] + (x[0] - 1.0) * (x[0] - 1.0) * 0.5 + x[0] * x[1] * u[0] * 0.3
        }
        fn terminal<T: Real>(&self, x: &SVector<T, 2>, s: &Stage<'_, 2, 1>) -> T {
            self.eval(x, &SVector::from_element(T::from(0.0)), s)
        }
    }
    let (zx, zu) = (SVector::<f64, 2>::zeros(), SVector::<f64, 1>::zeros());
    let none = Stage {
        index: 0,
        terminal: false,
        reference: &zx,
        reference_input: &zu,
        parameters: &[],
    };
    let (metric, m) = linear_metric(BETA);
    let reference = linear_reference(4);
    let plant = Linear;
    for (x0, nu) in [(vector![2.5, -1.0], -0.4), (vector![0.5, 0.5], 0.2)] {
        let mut mpc =
            CcMpc::new(Linear, metric.clone(), Economic, StraightLine, settings(1)).unwrap();
        let (u, rep) = step(&mut mpc, 0, &x0, &vector![nu], &forecast(&[nu]), &reference).unwrap();
        assert_eq!(rep.status, Status::Solved, "{rep:?}");
        let d0 = dist(&m, &x0, &reference[0]);
        let cost = |uu: f64| {
            let x1 = plant.step_unchecked(&x0, &vector![uu], &vector![nu]);
            Economic.eval(&x0, &vector![uu], &none) + Economic.terminal(&x1, &none)
        };
        let (mut best, mut best_u) = (f64::INFINITY, f64::NAN);
        let n = 600_001;
        for j in 0..n {
            let uu = -3.0 + 6.0 * j as f64 / (n - 1) as f64;
            let x1 = plant.step_unchecked(&x0, &vector![uu], &vector![nu]);
            if dist(&m, &x1, &reference[1]) <= (1.0 - BETA).sqrt() * d0 && cost(uu) < best {
                best = cost(uu);
                best_u = uu;
            }
        }
        assert!((u[0] - best_u).abs() < 1e-4, "sqp {u} grid {best_u}");
        assert!(cost(u[0]) <= best + 1e-8);
        assert!((rep.cost - cost(u[0])).abs() < 1e-12);
    }
}

/// Below the floor but not exactly on the reference: no NLP, the applied input is the
/// contracting feedback at the feedforward, so the distance still contracts.
#[test]
fn below_the_floor_the_feedback_still_contracts() {
    let (metric, m) = linear_metric(BETA);
    let reference = linear_reference(10);
    let mut mpc = CcMpc::new(Linear, metric, InputEnergy, StraightLine, settings(5)).unwrap();
    let x0 = reference[0] + vector![1e-7, -2e-7];
    let nu = 0.2;
    let (u, rep) = step(
        &mut mpc,
        0,
        &x0,
        &vector![nu],
        &forecast(&[nu; 5]),
        &reference,
    )
    .unwrap();
    assert_eq!(rep.status, Status::OnReference);
    let expect = -nu + (common::K * (x0 - reference[0]))[0];
    assert!((u[0] - expect).abs() < 1e-15);
    let x1 = Linear.step(&x0, &u, &vector![nu]).unwrap();
    let d0 = dist(&m, &x0, &reference[0]);
    assert!(d0 > 0.0);
    assert!(dist(&m, &x1, &reference[1]) <= (1.0 - BETA).sqrt() * d0);
}

/// A forecast that drives the prediction out of the metric's domain: the horizon problem
/// cannot be evaluated, the step falls back to the contracting feedback, and the error
/// behind it is kept (not lost in the status); the next normal step clears it.
#[test]
fn fallback_keeps_its_cause() {
    let (metric, _) = linear_metric(BETA);
    let reference = linear_reference(8);
    let mut mpc = CcMpc::new(Linear, metric, InputEnergy, StraightLine, settings(4)).unwrap();
    let x = vector![4.5, 0.0];
    let f = forecast(&[0.0, 50.0, 0.0, 0.0]);
    let (u, rep) = mpc.step(&StepInput::new(0, &x, &f, &reference)).unwrap();
    assert_eq!(rep.status, Status::OracleFailed);
    assert_eq!(rep.applied, Applied::Fallback);
    assert!(u[0].abs() <= 3.0);
    match mpc.fallback_cause() {
        Some(MpcError::OutsideMetricDomain {
            what: "predicted state",
            ..
        }) => {}
        other => panic!("{other:?}"),
    }
    let calm = forecast(&[0.0; 4]);
    let (_, rep) = mpc
        .step(&StepInput::new(1, &x, &calm, &reference[1..]))
        .unwrap();
    assert_eq!(rep.status, Status::Solved, "{rep:?}");
    assert!(Controller::<2, 1, 1>::fallback_cause(&mpc).is_none());
}

/// The straight-line energy; from the second call of each oracle on (every trial point
/// of the line search) an energy so large that the trial is rejected, after a sleep of
/// 20 ms, and counted in `trials` (shared by the duplicates). The first calls (the
/// energies of the initial guess) do not sleep.
struct SlowRejecting {
    calls: usize,
    trials: std::sync::Arc<std::sync::atomic::AtomicUsize>,
}

impl ctmpc_mpc::PathOracle<2, 1> for SlowRejecting {
    fn energy<Me: ctmpc_metric::RiemannianMetric<2>>(
        &mut self,
        metric: &Me,
        x_star: &SVector<f64, 2>,
        x: &SVector<f64, 2>,
        warm: bool,
    ) -> Result<ctmpc_mpc::EnergyValue<2>, MpcError> {
        self.calls += 1;
        let mut v = <StraightLine as ctmpc_mpc::PathOracle<2, 1>>::energy(
            &mut StraightLine,
            metric,
            x_star,
            x,
            warm,
        )?;
        if self.calls > 1 {
            std::thread::sleep(std::time::Duration::from_millis(20));
            self.trials
                .fetch_add(1, std::sync::atomic::Ordering::Relaxed);
            v.energy = 1e6 * (1.0 + v.energy);
        }
        Ok(v)
    }

    fn feedback<Me: ctmpc_metric::ContractionMetric<2, 1>>(
        &mut self,
        metric: &Me,
        x_star: &SVector<f64, 2>,
        x: &SVector<f64, 2>,
        u_star: &SVector<f64, 1>,
        saturate: Option<&ctmpc_model::BoxSet<1>>,
    ) -> Result<(SVector<f64, 1>, f64), MpcError> {
        StraightLine.feedback(metric, x_star, x, u_star, saturate)
    }

    fn duplicate(&self) -> Result<Self, MpcError> {
        Ok(Self {
            calls: 0,
            trials: self.trials.clone(),
        })
    }
}

/// The time budget is enforced inside an SQP iteration: a line search whose trial points
/// are all rejected stops at the first trial point past the budget (`TimeBudget`, not
/// `LineSearchFailed` after the whole search) and falls back to the contracting feedback.
///
/// No wall-clock assertion that load could break: each trial point sleeps 20 ms per
/// stage (60 ms, more than the 50 ms budget, however slow the machine), so the search
/// stops after its first trial point (3 rejected energies; the second-order correction's
/// QP is not solved at that point, so it adds no trial), where the whole search evaluates
/// 21 or more (63 energies, `max_backtracks` 20).
/// A load that made the machine slower could only end the search sooner.
#[test]
fn budget_is_enforced_inside_the_line_search() {
    let (metric, _) = linear_metric(BETA);
    let reference = linear_reference(10);
    let s = MpcSettings {
        time_budget: Some(0.050),
        ..settings(3)
    };
    let trials = std::sync::Arc::new(std::sync::atomic::AtomicUsize::new(0));
    let oracle = SlowRejecting {
        calls: 0,
        trials: trials.clone(),
    };
    let mut mpc = CcMpc::new(Linear, metric, InputEnergy, oracle, s).unwrap();
    let x = vector![1.0, 2.0];
    let (_, rep) = step(
        &mut mpc,
        0,
        &x,
        &vector![0.1],
        &forecast(&[0.1; 3]),
        &reference,
    )
    .unwrap();
    assert_eq!(rep.status, Status::TimeBudget, "{rep:?}");
    assert_eq!(rep.applied, Applied::Fallback);
    assert_eq!(rep.iterations, 1);
    let rejected = trials.load(std::sync::atomic::Ordering::Relaxed);
    // The verifier's one cold check of the fallback's stage 0 is its first call: not a
    // trial. One trial point of 3 stages.
    assert_eq!(rejected, 3, "{rep:?}");
    // The fallback records why: no lower layer failed, the SQP ran out of time.
    match mpc.fallback_cause() {
        Some(MpcError::NotSolved {
            status: "time_budget",
            iterations: 1,
            ..
        }) => {}
        other => panic!("{other:?}"),
    }
}

/// The automatic terminal cost (docs/theory.md, "A terminal cost from the contraction
/// rate"): for a constant metric and gain `w_f = (c_x + c_u |K|^2) / (m_lo beta)`; and,
/// since the unsaturated feedback rollout is feasible and its horizon cost plus
/// `V_f(x_N)` is at most `V_f(x_0) = w_f d_0^2` (the decrease condition, telescoped), the
/// optimal planned cost is at most `w_f d_0^2`: a bound that fails when `w_f` is too
/// small for the tail or the optimiser returns a worse plan than the feedback's.
/// Bad terminal settings are refused with the setting's name.
#[test]
fn auto_terminal_cost_weight_and_value_bound() {
    let (metric, m) = linear_metric(BETA);
    let cost = EconomicCost::<2, 1> {
        input_energy: 0.0,
        state_weights: vector![1.0, 0.5],
        input_weights: vector![0.2],
        terminal_weights: vector![0.0, 0.0],
        ..EconomicCost::default()
    };
    let s = MpcSettings {
        terminal: TerminalCost::Auto,
        ..settings(4)
    };
    let mut mpc = CcMpc::new(Linear, metric.clone(), cost, StraightLine, s.clone()).unwrap();
    let m_lo = m.symmetric_eigenvalues().min();
    let kbar = common::K.norm();
    let want = (1.0 + 0.2 * kbar * kbar) / (m_lo * BETA);
    let w = mpc.terminal_weight();
    assert!((w - want).abs() <= 1e-9 * want, "{w} vs {want}");
    let reference = linear_reference(10);
    for x0 in [vector![2.3, 0.2], vector![1.7, -0.3], vector![2.0, 0.4]] {
        mpc.reset();
        let (_, rep) = step(
            &mut mpc,
            0,
            &x0,
            &vector![0.0],
            &forecast(&[0.0; 4]),
            &reference,
        )
        .unwrap();
        assert_eq!(rep.status, Status::Solved, "{rep:?}");
        let bound = w * rep.d0 * rep.d0;
        assert!(
            rep.cost > 0.0 && rep.cost <= bound * (1.0 + 1e-9),
            "planned cost {} above w_f d_0^2 = {bound}",
            rep.cost
        );
    }
    // The paper's |u|^2 has no tail weights; a negative weight; no contraction constraint.
    let refused =
        |s: MpcSettings| match CcMpc::new(Linear, metric.clone(), InputEnergy, StraightLine, s) {
            Err(MpcError::InvalidSettings { name, .. }) => assert_eq!(name, "terminal"),
            Err(e) => panic!("{e}"),
            Ok(_) => panic!("accepted"),
        };
    refused(s.clone());
    refused(MpcSettings {
        terminal: TerminalCost::Weight(-1.0),
        ..s.clone()
    });
    refused(MpcSettings {
        terminal: TerminalCost::Weight(1.0),
        contraction: false,
        ..s
    });
}
