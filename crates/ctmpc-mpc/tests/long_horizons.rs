//! Regression (issue 28): long horizons solve every step of the benches' episodes, with
//! both QP formulations.
//!
//! The episodes are those of `benches/mpc.rs`: 60 closed-loop steps of the paper's
//! Lotka-Volterra example from the offset start `(1.4, 0.6)` (disturbance
//! `Disturbance::paper(1)`, deterministic forecast), and of the quadruple tank from the P-
//! operating point towards `(14, 14)` cm under a draw-off of 0.1 cm^3/s (the stored proven
//! metric). Every step must end `Solved` or `OnReference`: a fallback to the feedback at
//! a long horizon is the regression of issue 28 (LV `N = 40` failed 4 of 60 steps).

#![allow(clippy::unwrap_used, clippy::expect_used)]

mod common;

use ctmpc_metric::{synthesize_lotka_volterra, Metric};
use ctmpc_model::{Disturbance, Forecast, ForecastModel, LotkaVolterra, Plant, QuadrupleTank};
use ctmpc_mpc::{
    CcMpc, InputEnergy, MpcSettings, QpFormulation, QpSettings, Status, StepInput, StepReport,
};
use nalgebra::{vector, SVector};

/// Steps per episode (as the benches).
const EPISODE: usize = 60;

const FORMULATIONS: [QpFormulation; 2] = [QpFormulation::Riccati, QpFormulation::Condensed];

fn settings(h: usize, formulation: QpFormulation) -> MpcSettings {
    MpcSettings {
        horizon: h,
        time_budget: None,
        verify: false,
        qp: QpSettings {
            formulation,
            ..QpSettings::default()
        },
        ..MpcSettings::default()
    }
}

/// The tally of one episode: SQP iterations of the solved steps and the steps that did
/// not end `Solved` or `OnReference` (step, status, `d_0`, SQP iterations, KKT residual).
#[derive(Debug, Default)]
struct Tally {
    solved: usize,
    on_reference: usize,
    iterations: usize,
    failed: Vec<(usize, Status, f64, usize, f64)>,
}

impl Tally {
    fn add(&mut self, k: usize, rep: &StepReport) {
        match rep.status {
            Status::Solved => {
                self.solved += 1;
                self.iterations += rep.iterations;
            }
            Status::OnReference => self.on_reference += 1,
            other => self
                .failed
                .push((k, other, rep.d0, rep.iterations, rep.kkt_residual)),
        }
    }

    fn mean_iterations(&self) -> f64 {
        self.iterations as f64 / self.solved.max(1) as f64
    }

    /// Print the episode's figures; `Some` description when a step fell back.
    fn failure(&self, what: &str) -> Option<String> {
        eprintln!(
            "{what}: {} solved, {} on the reference, mean {:.2} SQP iterations, fell back (step, status, d0, iterations, KKT) {:?}",
            self.solved,
            self.on_reference,
            self.mean_iterations(),
            self.failed
        );
        (!self.failed.is_empty()).then(|| format!("{what}: {:?}", self.failed))
    }
}

/// Run `episode` at `N = 10, 20, 40` with both formulations; the descriptions of the
/// episodes with fallbacks. `check` sees each tally (`N`, the tally, its description).
fn every_episode(
    plant: &str,
    mut episode: impl FnMut(usize, QpFormulation) -> Tally,
    mut check: impl FnMut(usize, &Tally, &str),
) -> Vec<String> {
    let mut failures = Vec::new();
    for h in [10usize, 20, 40] {
        for f in FORMULATIONS {
            let what = format!("{plant} N{h} {f:?}");
            let tally = episode(h, f);
            failures.extend(tally.failure(&what));
            check(h, &tally, &what);
        }
    }
    failures
}

/// The benches' LV episode at horizon `h`.
fn lv_episode(metric: &ctmpc_metric::Metric<2, 1>, h: usize, f: QpFormulation) -> Tally {
    let plant = LotkaVolterra::default();
    let mut mpc =
        CcMpc::with_geodesics(plant, metric.clone(), InputEnergy, settings(h, f)).unwrap();
    let len = EPISODE + h + 2;
    let reference = common::lv_reference(len);
    let realisation = Disturbance::paper(1).realise::<1>(len).unwrap();
    let mut forecast = Forecast::with_capacity(h);
    let mut x = vector![1.4, 0.6];
    let mut tally = Tally::default();
    for k in 0..EPISODE {
        ForecastModel::Deterministic
            .forecast(k, h, &realisation, &mut forecast)
            .unwrap();
        let nu = realisation.actual[k];
        let (u, rep) = mpc
            .step(&StepInput::new(k, &x, &forecast, &reference[k..]))
            .unwrap();
        tally.add(k, &rep);
        x = plant.step_unchecked(&x, &u, &nu);
    }
    tally
}

/// Every step of the LV episodes at `N = 10, 20, 40` solves with both formulations (at
/// ab6d374, `N = 40` fell back at steps 17, 53, 54 and 56 with either: `MaxIterations`,
/// then `LineSearchFailed` three times); at `N = 40` the solved steps take at most 5.82
/// SQP iterations on average, the figure of the first landing of the MPC (72087e0).
#[test]
fn lotka_volterra_long_horizons_solve_every_step() {
    let metric = synthesize_lotka_volterra().unwrap();
    let mut failures = Vec::new();
    for h in [10usize, 20, 40] {
        for f in FORMULATIONS {
            let what = format!("LV N{h} {f:?}");
            let tally = lv_episode(&metric, h, f);
            failures.extend(tally.failure(&what));
            if h == 40 {
                let mean = tally.mean_iterations();
                assert!(
                    mean <= 5.82,
                    "{what}: mean {mean:.2} SQP iterations above 5.82"
                );
            }
        }
    }
    assert!(failures.is_empty(), "episodes with fallbacks: {failures:?}");
}

/// The benches' quadruple-tank episode at horizon `h`.
fn tank_episode(metric: &Metric<4, 2>, h: usize, f: QpFormulation) -> Tally {
    let plant = QuadrupleTank::default();
    let mut mpc =
        CcMpc::with_geodesics(plant, metric.clone(), InputEnergy, settings(h, f)).unwrap();
    let x_star = vector![14.0, 14.0, 1.688767, 1.648375];
    let reference = vec![x_star; EPISODE + h + 2];
    let forecast = Forecast::new(vec![SVector::<f64, 1>::new(0.1); h]).unwrap();
    let mut x = vector![12.262968, 12.783158, 1.633941, 1.409045];
    let mut tally = Tally::default();
    for k in 0..EPISODE {
        let (u, rep) = mpc
            .step(&StepInput::new(k, &x, &forecast, &reference[k..]))
            .unwrap();
        tally.add(k, &rep);
        x = plant.step_unchecked(&x, &u, &vector![0.1]);
    }
    tally
}

/// Every step of the quadruple-tank episodes at `N = 10, 20, 40` solves with both
/// formulations.
#[test]
fn quadruple_tank_long_horizons_solve_every_step() {
    let metric =
        Metric::<4, 2>::from_json(include_str!("data/quadruple_tank_metric.json")).unwrap();
    let failures = every_episode("tank", |h, f| tank_episode(&metric, h, f), |_, _, _| {});
    assert!(failures.is_empty(), "episodes with fallbacks: {failures:?}");
}
