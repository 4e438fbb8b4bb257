//! The two formulations of the SQP's QP subproblem (`QpSettings::formulation`: condensed
//! dense interior point, lifted Riccati interior point) solve the same QP by the same
//! iteration, so the closed loops they drive coincide: the same applied inputs (to 1e-6),
//! statuses and SQP iteration counts, on the quadruple tank (n = 4, m = 2, constant
//! proven metric; with and without the contraction constraint) and on the paper's
//! Lotka-Volterra example (state-dependent DCCM, active state-box rows).

#![allow(clippy::unwrap_used, clippy::expect_used)]

mod common;

use common::step;
use ctmpc_metric::{synthesize_lotka_volterra, Metric};
use ctmpc_model::{
    Disturbance, Forecast, ForecastModel, LotkaVolterra, Plant, QuadrupleTank, Real, Trajectory,
};
use ctmpc_mpc::{
    CcMpc, InputEnergy, MpcSettings, QpFormulation, QpSettings, Stage, StageCost, Status,
    StepInput, StepReport,
};
use nalgebra::{vector, SVector};

fn with_formulation(settings: &MpcSettings, formulation: QpFormulation) -> MpcSettings {
    MpcSettings {
        qp: QpSettings {
            formulation,
            ..settings.qp
        },
        ..settings.clone()
    }
}

/// Compare two closed loops step by step: inputs, statuses, SQP iterations.
fn assert_same<const M: usize>(
    what: &str,
    k: usize,
    (uc, rc): &(SVector<f64, M>, StepReport),
    (ur, rr): &(SVector<f64, M>, StepReport),
) -> f64 {
    let diff = (uc - ur).amax();
    assert!(diff <= 1e-6, "{what} step {k}: inputs {uc} vs {ur}");
    assert_eq!(rc.status, rr.status, "{what} step {k}");
    assert_eq!(
        rc.iterations, rr.iterations,
        "{what} step {k}: SQP iterations"
    );
    diff
}

#[test]
fn quadruple_tank_closed_loops_coincide() {
    let metric =
        Metric::<4, 2>::from_json(include_str!("data/quadruple_tank_metric.json")).unwrap();
    let plant = QuadrupleTank::default();
    let x_star = vector![14.0, 14.0, 1.688767, 1.648375];
    let reference = vec![x_star; 80];
    for (h, contraction) in [(10usize, true), (20, true), (20, false)] {
        let base = MpcSettings {
            horizon: h,
            time_budget: None,
            contraction,
            verify: false,
            ..MpcSettings::default()
        };
        let build = |f| {
            CcMpc::with_geodesics(
                plant,
                metric.clone(),
                InputEnergy,
                with_formulation(&base, f),
            )
            .unwrap()
        };
        let mut condensed = build(QpFormulation::Condensed);
        let mut riccati = build(QpFormulation::Riccati);
        let forecast = Forecast::new(vec![SVector::<f64, 1>::new(0.1); h]).unwrap();
        let mut x = vector![12.262968, 12.783158, 1.633941, 1.409045];
        let (mut solved, mut worst, mut qp_iterations) = (0, 0.0f64, 0);
        for k in 0..30 {
            let input = StepInput::new(k, &x, &forecast, &reference[k..]);
            let c = condensed.step(&input).unwrap();
            let r = riccati.step(&input).unwrap();
            worst = worst.max(assert_same(&format!("tank N{h}"), k, &c, &r));
            solved += usize::from(c.1.status == Status::Solved);
            qp_iterations += r.1.qp_iterations;
            x = plant.step_unchecked(&x, &c.0, &vector![0.1]);
        }
        assert!(solved >= 25, "tank N{h}: {solved} of 30 solved");
        assert!(qp_iterations > 0);
        eprintln!("tank N{h} contraction {contraction}: largest input difference {worst:e}");
    }
}

#[test]
fn lotka_volterra_closed_loops_coincide() {
    let metric = synthesize_lotka_volterra().unwrap();
    let lv = LotkaVolterra::default();
    let steps = 40;
    for h in [5usize, 10] {
        let reference = Trajectory::generate(
            &lv,
            &vector![0.99, 0.99],
            steps + h + 1,
            |_| SVector::zeros(),
            |_| SVector::zeros(),
            true,
        )
        .unwrap()
        .states;
        let realisation = Disturbance::paper(5).realise::<1>(steps + h + 1).unwrap();
        let base = MpcSettings {
            horizon: h,
            time_budget: None,
            verify: false,
            ..MpcSettings::default()
        };
        let build = |f| {
            CcMpc::with_geodesics(lv, metric.clone(), InputEnergy, with_formulation(&base, f))
                .unwrap()
        };
        let mut condensed = build(QpFormulation::Condensed);
        let mut riccati = build(QpFormulation::Riccati);
        let mut forecast = Forecast::with_capacity(h);
        let mut x = vector![1.4, 0.6];
        let (mut solved, mut worst) = (0, 0.0f64);
        for k in 0..steps {
            ForecastModel::Deterministic
                .forecast(k, h, &realisation, &mut forecast)
                .unwrap();
            let nu = realisation.actual[k];
            let c = step(&mut condensed, k, &x, &nu, &forecast, &reference[k..]).unwrap();
            let r = step(&mut riccati, k, &x, &nu, &forecast, &reference[k..]).unwrap();
            worst = worst.max(assert_same(&format!("LV N{h}"), k, &c, &r));
            solved += usize::from(c.1.status == Status::Solved);
            x = lv.step(&x, &c.0, &nu).unwrap();
        }
        assert!(
            solved >= steps * 9 / 10,
            "LV N{h}: {solved} of {steps} solved"
        );
        eprintln!("LV N{h}: largest input difference {worst:e}");
    }
}

/// An economic cost with negative curvature in the state, `l = |u|^2 - 2 |x - 1|^2`:
/// the Gauss-Newton Hessian is indefinite and the SQP shifts it (the condensed solver
/// decides by a Cholesky factor of `H`, the Riccati one by the pivots of its recursion).
/// The closed loops still coincide.
struct Nonconvex;

impl StageCost<2, 1> for Nonconvex {
    fn eval<T: Real>(&self, x: &SVector<T, 2>, u: &SVector<T, 1>, _: &Stage<'_, 2, 1>) -> T {
        let (a, b) = (x[0] - 1.0, x[1] - 1.0);
        u[0] * u[0] - (a * a + b * b) * 2.0
    }
}

#[test]
fn nonconvex_cost_closed_loops_coincide() {
    let metric = synthesize_lotka_volterra().unwrap();
    let lv = LotkaVolterra::default();
    let (steps, h) = (25, 8);
    let reference = Trajectory::generate(
        &lv,
        &vector![0.99, 0.99],
        steps + h + 1,
        |_| SVector::zeros(),
        |_| SVector::zeros(),
        true,
    )
    .unwrap()
    .states;
    let base = MpcSettings {
        horizon: h,
        time_budget: None,
        verify: false,
        ..MpcSettings::default()
    };
    let build = |f| {
        CcMpc::with_geodesics(lv, metric.clone(), Nonconvex, with_formulation(&base, f)).unwrap()
    };
    let mut condensed = build(QpFormulation::Condensed);
    let mut riccati = build(QpFormulation::Riccati);
    let forecast = Forecast::new(vec![SVector::<f64, 1>::zeros(); h]).unwrap();
    let mut x = vector![1.4, 0.6];
    let mut solved = 0;
    for k in 0..steps {
        let input = StepInput::new(k, &x, &forecast, &reference[k..]);
        let c = condensed.step(&input).unwrap();
        let r = riccati.step(&input).unwrap();
        assert_same("LV nonconvex", k, &c, &r);
        solved += usize::from(c.1.status == Status::Solved);
        x = lv.step(&x, &c.0, &SVector::zeros()).unwrap();
    }
    assert!(solved >= steps * 4 / 5, "{solved} of {steps} solved");
}

/// Regression: the economic MPC without the contraction constraint (the `empc`
/// baseline) on the paper's scenario started on the reference (`ctmpc simulate
/// examples/scenarios/lotka_volterra.toml --controller empc`: seed 1, deterministic
/// forecast, `N = 5`). The Riccati QP failed at steps 0 and 1 (status `QpFailed`, the
/// step fell back) where the condensed one solved; now the closed loops coincide.
#[test]
fn lotka_volterra_empc_closed_loops_coincide() {
    let metric = synthesize_lotka_volterra().unwrap();
    let lv = LotkaVolterra::default();
    let (steps, h) = (12, 5);
    let reference = Trajectory::generate(
        &lv,
        &vector![0.99, 0.99],
        steps + h + 1,
        |_| SVector::zeros(),
        |_| SVector::zeros(),
        true,
    )
    .unwrap()
    .states;
    let realisation = Disturbance::paper(1).realise::<1>(steps + h + 1).unwrap();
    let base = MpcSettings {
        horizon: h,
        contraction: false,
        time_budget: None,
        verify: false,
        ..MpcSettings::default()
    };
    let build = |f| {
        CcMpc::with_geodesics(lv, metric.clone(), InputEnergy, with_formulation(&base, f)).unwrap()
    };
    let mut condensed = build(QpFormulation::Condensed);
    let mut riccati = build(QpFormulation::Riccati);
    let mut forecast = Forecast::with_capacity(h);
    let mut x = vector![0.99, 0.99];
    for k in 0..steps {
        ForecastModel::Deterministic
            .forecast(k, h, &realisation, &mut forecast)
            .unwrap();
        let nu = realisation.actual[k];
        let c = step(&mut condensed, k, &x, &nu, &forecast, &reference[k..]).unwrap();
        let r = step(&mut riccati, k, &x, &nu, &forecast, &reference[k..]).unwrap();
        assert_ne!(r.1.status, Status::QpFailed, "LV EMPC step {k}: riccati");
        assert_ne!(c.1.status, Status::QpFailed, "LV EMPC step {k}: condensed");
        assert_same("LV EMPC", k, &c, &r);
        x = lv.step(&x, &c.0, &nu).unwrap();
    }
}
