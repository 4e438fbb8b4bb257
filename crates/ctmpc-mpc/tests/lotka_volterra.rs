//! The paper's Lotka-Volterra example (Section V) with the synthesised DCCM and the
//! pseudospectral geodesic oracle: the production configuration.

#![allow(clippy::unwrap_used, clippy::expect_used)]

mod common;

use common::step;
use ctmpc_geodesic::{GeodesicSettings, GeodesicSolver, WarmStart};
use ctmpc_metric::{synthesize_lotka_volterra, ContractionMetric, Metric};
use ctmpc_model::{Disturbance, Forecast, ForecastModel, LotkaVolterra, Plant};
use ctmpc_mpc::{
    Applied, CcMpc, Controller, FeedbackController, FeedbackOptions, ForecastUse, InputEnergy,
    MpcSettings, Status,
};
use nalgebra::{vector, SVector};

fn metric() -> Metric<2, 1> {
    synthesize_lotka_volterra().unwrap()
}

use common::lv_reference as reference;

/// Independent Riemannian distance: a fresh solver, cold start.
fn distance(metric: &Metric<2, 1>, x_star: &SVector<f64, 2>, x: &SVector<f64, 2>) -> f64 {
    let mut s = GeodesicSolver::<2>::new(GeodesicSettings::default()).unwrap();
    s.solve(metric, x_star, x, WarmStart::Cold)
        .unwrap()
        .distance
}

use common::lv_oracle as oracle;

/// Closed loop with exact (perfect) forecasts from an offset start: the Riemannian
/// distance decays at least as (1-beta)^{k/2} d_0, every input is in U, every solved step
/// has its contraction constraints verified and its KKT residual below tolerance. The
/// SQP should need only a few iterations from the shifted warm start.
#[test]
fn closed_loop_rate_with_exact_forecasts() {
    let metric = metric();
    let beta = metric.beta();
    let lv = LotkaVolterra::default();
    let steps = 60;
    let h = 5;
    let reference = reference(steps + h + 1);
    let realisation = Disturbance::paper(7).realise::<1>(steps + h + 1).unwrap();
    let settings = MpcSettings {
        horizon: h,
        time_budget: None,
        ..MpcSettings::default()
    };
    let mut mpc = CcMpc::new(lv, metric.clone(), InputEnergy, oracle(), settings).unwrap();
    let mut forecast = Forecast::with_capacity(h);
    let mut x = vector![1.4, 0.6];
    let d0 = distance(&metric, &reference[0], &x);
    let mut iterations = 0;
    let mut solved = 0;
    for k in 0..steps {
        ForecastModel::Perfect
            .forecast(k, h, &realisation, &mut forecast)
            .unwrap();
        let nu = realisation.actual[k];
        let (u, rep) = step(&mut mpc, k, &x, &nu, &forecast, &reference[k..]).unwrap();
        assert!(lv.input_box().contains(&u), "{u}");
        if rep.status == Status::Solved {
            solved += 1;
            assert!(rep.kkt_residual <= 1e-6);
            assert!(
                rep.max_contraction_residual <= 1e-6 * rep.d0 + 1e-9,
                "k {k}: {rep:?}"
            );
            iterations += rep.iterations;
        }
        x = lv.step(&x, &u, &nu).unwrap();
        let d = distance(&metric, &reference[k + 1], &x);
        let bound = (1.0 - beta).powf((k + 1) as f64 / 2.0) * d0;
        assert!(
            d <= bound * (1.0 + 1e-5) + 1e-9,
            "k {k}: d = {d}, bound {bound}, {rep:?}"
        );
    }
    assert!(solved >= steps * 9 / 10, "solved {solved} of {steps}");
    let mean = iterations as f64 / solved as f64;
    assert!(mean < 6.0, "mean SQP iterations {mean}");
}

/// With the paper's forecast (noise-free model, inexact) the controller still keeps every
/// applied input in U and reports honestly; the held-measurement variant and the
/// feedforward feedback run through the same trait.
#[test]
fn baselines_run_through_the_controller_trait() {
    let metric = metric();
    let lv = LotkaVolterra::default();
    let steps = 30;
    let h = 5;
    let reference = reference(steps + h + 1);
    let realisation = Disturbance::paper(3).realise::<1>(steps + h + 1).unwrap();
    let base = MpcSettings {
        horizon: h,
        time_budget: None,
        ..MpcSettings::default()
    };
    let mut controllers: Vec<Box<dyn Controller<2, 1, 1>>> = vec![
        Box::new(CcMpc::new(lv, metric.clone(), InputEnergy, oracle(), base.clone()).unwrap()),
        Box::new(
            CcMpc::new(
                lv,
                metric.clone(),
                InputEnergy,
                oracle(),
                MpcSettings {
                    forecast_use: ForecastUse::HoldMeasurement,
                    ..base.clone()
                },
            )
            .unwrap(),
        ),
        Box::new(
            CcMpc::new(
                lv,
                metric.clone(),
                InputEnergy,
                oracle(),
                MpcSettings {
                    contraction: false,
                    state_constraints: false,
                    ..base.clone()
                },
            )
            .unwrap(),
        ),
        Box::new(
            FeedbackController::new(lv, metric.clone(), oracle(), FeedbackOptions::default())
                .unwrap(),
        ),
    ];
    let names: Vec<String> = controllers.iter().map(|c| c.name().to_string()).collect();
    assert_eq!(
        names,
        ["ccmpc_n5", "ccmpc_hold_n5", "empc_n5", "feedback_ff"]
    );
    let mut forecast = Forecast::with_capacity(h);
    for c in controllers.iter_mut() {
        let mut x = vector![1.3, 0.8];
        for k in 0..steps {
            ForecastModel::Deterministic
                .forecast(k, h, &realisation, &mut forecast)
                .unwrap();
            let nu = realisation.actual[k];
            let (u, rep) = step(c, k, &x, &nu, &forecast, &reference[k..]).unwrap();
            assert!(lv.input_box().contains(&u));
            if rep.status == Status::Solved {
                assert!(rep.kkt_residual <= 1e-6);
                assert!(
                    rep.max_contraction_residual <= 1e-6 * rep.d0 + 1e-9 || c.name() == "empc_n5"
                );
            }
            if c.name() == "empc_n5" {
                // l = ||u||^2 without contraction and state constraints: u = 0.
                assert!(u.norm() < 1e-6, "{u}");
            }
            x = lv.step(&x, &u, &nu).unwrap();
            if !lv.state_box().contains(&x) {
                assert_eq!(c.name(), "empc_n5", "left the state box");
                break;
            }
        }
    }
}

/// On the reference with a matched, exactly measured disturbance (B_u = B_nu), the first
/// constraint forces u_0 = -nu_k: CCMPC reduces to feedforward. Just off it (E_0 below the
/// floor, d_0 = 4e-6) on the open-loop unstable LV plant, the closed-form plan is the
/// contracting feedback at every stage, so the predicted distances contract (checked by
/// fresh geodesic solves, `verify`) where pure feedforward lets them drift away (residual
/// 6e-6, more than d_0, before the plan used the feedback).
#[test]
fn on_and_just_off_the_reference_the_closed_form_plan() {
    let reference = reference(20);
    let nu = vector![0.07];
    let forecast = Forecast::new(vec![nu; 5]).unwrap();
    for offset in [0.0, 2e-5] {
        let lv = LotkaVolterra::default();
        let settings = MpcSettings::default();
        let mut mpc = CcMpc::new(lv, metric(), InputEnergy, oracle(), settings).unwrap();
        let x = reference[0] + vector![offset, -offset];
        let (u, rep) = step(&mut mpc, 0, &x, &nu, &forecast, &reference).unwrap();
        assert_eq!(rep.status, Status::OnReference);
        assert_eq!(rep.applied, Applied::ClosedForm);
        if offset == 0.0 {
            assert!((u[0] + 0.07).abs() < 1e-12);
            assert!(rep.max_contraction_residual.abs() < 1e-9);
        } else {
            assert!(rep.d0 > 1e-6 && rep.d0 < 1e-5, "{}", rep.d0);
            assert!(
                rep.max_contraction_residual <= 1e-3 * rep.d0,
                "residual {:e} at d0 {:e}",
                rep.max_contraction_residual,
                rep.d0
            );
            // The contracting feedback at the feedforward: near -nu_k.
            assert!((u[0] + 0.07).abs() < 1e-3, "{u}");
        }
    }
}
