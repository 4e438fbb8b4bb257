//! The per-step hot path does not touch the heap: a counting global allocator sees no
//! allocation during warm steps of the production configuration (geodesic oracle), with
//! either QP formulation (condensed and Riccati, `QpSettings::formulation`).

#![allow(clippy::unwrap_used, clippy::expect_used)]

mod common;

use std::alloc::{GlobalAlloc, Layout, System};
use std::cell::Cell;
use std::sync::atomic::{AtomicUsize, Ordering};

use common::{forecast, linear_metric, linear_reference, Linear};
use ctmpc_model::Plant;
use ctmpc_mpc::{
    CcMpc, Controller, Fault, FeedbackController, FeedbackOptions, GeodesicOracle, InputEnergy,
    KeepControl, MpcSettings, QpFormulation, QpSettings, Status, StepInput,
};
use nalgebra::vector;

struct Counting;
static ALLOCS: AtomicUsize = AtomicUsize::new(0);

thread_local! {
    // Count only on the thread under test: the test harness allocates on its own threads
    // at any time (a global count made this test fail intermittently on a loaded machine).
    static COUNTING: Cell<bool> = const { Cell::new(false) };
}

unsafe impl GlobalAlloc for Counting {
    unsafe fn alloc(&self, layout: Layout) -> *mut u8 {
        if COUNTING.try_with(|c| c.get()).unwrap_or(false) {
            ALLOCS.fetch_add(1, Ordering::Relaxed);
        }
        unsafe { System.alloc(layout) }
    }
    unsafe fn dealloc(&self, ptr: *mut u8, layout: Layout) {
        unsafe { System.dealloc(ptr, layout) }
    }
}

#[global_allocator]
static GLOBAL: Counting = Counting;

const FORMULATIONS: [QpFormulation; 2] = [QpFormulation::Condensed, QpFormulation::Riccati];

fn qp(formulation: QpFormulation) -> QpSettings {
    QpSettings {
        formulation,
        ..QpSettings::default()
    }
}

#[test]
fn warm_steps_do_not_allocate() {
    for formulation in FORMULATIONS {
        warm_steps_of_the_linear_plant(formulation);
    }
}

fn warm_steps_of_the_linear_plant(formulation: QpFormulation) {
    let (metric, _) = linear_metric(0.3);
    let reference = linear_reference(40);
    let settings = MpcSettings {
        horizon: 5,
        time_budget: None,
        qp: qp(formulation),
        ..MpcSettings::default()
    };
    let oracle = GeodesicOracle::new(Default::default()).unwrap();
    let mut mpc = CcMpc::new(Linear, metric, InputEnergy, oracle, settings).unwrap();
    let nus: Vec<f64> = (0..40).map(|k| 0.2 * (0.3 * k as f64).sin()).collect();
    let forecasts: Vec<_> = (0..30).map(|k| forecast(&nus[k..k + 5])).collect();
    let mut x = vector![-1.0, 2.5];
    let mut solved = 0;
    for k in 0..30 {
        let nu = vector![nus[k]];
        let before = ALLOCS.load(Ordering::Relaxed);
        COUNTING.with(|c| c.set(true));
        let (u, rep) = mpc
            .step(&StepInput::new(k, &x, &forecasts[k], &reference[k..]))
            .unwrap();
        COUNTING.with(|c| c.set(false));
        let during = ALLOCS.load(Ordering::Relaxed) - before;
        if rep.status == Status::Solved {
            solved += 1;
        }
        assert_eq!(
            during, 0,
            "{formulation:?}: step {k} allocated {during} times ({rep:?})"
        );
        x = Linear.step_unchecked(&x, &u, &nu);
    }
    assert!(solved > 25, "{formulation:?}");
}

/// The keep-control policy adds no allocation: warm steps of the wrapped CCMPC, steps
/// with a forecast clamped into `V` and steps outside the metric's domain (the feedback
/// at the projection) do not touch the heap after the first step.
#[test]
fn keep_control_does_not_allocate() {
    let (metric, _) = linear_metric(0.3);
    let domain = ctmpc_metric::RiemannianMetric::domain(&metric);
    let reference = linear_reference(40);
    let settings = MpcSettings {
        horizon: 5,
        time_budget: None,
        ..MpcSettings::default()
    };
    let oracle = || GeodesicOracle::new(Default::default()).unwrap();
    let mpc = CcMpc::new(Linear, metric.clone(), InputEnergy, oracle(), settings).unwrap();
    let fallback =
        FeedbackController::new(Linear, metric, oracle(), FeedbackOptions::default()).unwrap();
    let mut kept = KeepControl::new(
        mpc,
        fallback,
        domain,
        Linear.input_box(),
        Linear.exogenous_box(),
    );
    let v_hi = Linear.exogenous_box().hi()[0];
    let nus: Vec<f64> = (0..40).map(|k| 0.2 * (0.3 * k as f64).sin()).collect();
    let mut x = vector![-1.0, 2.5];
    let mut seen = [false; 2];
    for k in 0..30 {
        // Every fifth forecast reaches beyond V; steps 12 and 20 measure a state outside
        // the domain (the plant itself stays where it is).
        let mut values = nus[k..k + 5].to_vec();
        if k % 5 == 1 {
            values[3] = 3.0 * v_hi;
        }
        let f = forecast(&values);
        let measured = if k == 12 || k == 20 {
            vector![9.0, -7.0]
        } else {
            x
        };
        let before = ALLOCS.load(Ordering::Relaxed);
        COUNTING.with(|c| c.set(true));
        let (u, rep) = kept
            .step(&StepInput::new(k, &measured, &f, &reference[k..]))
            .unwrap();
        COUNTING.with(|c| c.set(false));
        let during = ALLOCS.load(Ordering::Relaxed) - before;
        seen[0] |= rep.faults.contains(Fault::Forecast);
        seen[1] |= rep.faults.contains(Fault::Domain);
        if k > 0 {
            assert_eq!(during, 0, "step {k} allocated {during} times ({rep:?})");
        }
        x = Linear.step_unchecked(&x, &u, &vector![nus[k]]);
    }
    assert_eq!(seen, [true, true], "both faults must have been exercised");
}

/// The same at n = 4, m = 2: warm steps of the CCMPC on the quadruple-tank process (its
/// proven metric from `ctmpc synthesize examples/scenarios/quadruple_tank.toml`) do not
/// allocate, with either formulation.
#[test]
fn quadruple_tank_warm_steps_do_not_allocate() {
    for formulation in FORMULATIONS {
        warm_steps_of_the_quadruple_tank(formulation);
    }
}

fn warm_steps_of_the_quadruple_tank(formulation: QpFormulation) {
    use ctmpc_metric::Metric;
    use ctmpc_model::{Forecast, QuadrupleTank};
    use nalgebra::SVector;
    let metric =
        Metric::<4, 2>::from_json(include_str!("data/quadruple_tank_metric.json")).unwrap();
    let plant = QuadrupleTank::default();
    let settings = MpcSettings {
        horizon: 10,
        time_budget: None,
        qp: qp(formulation),
        ..MpcSettings::default()
    };
    let mut mpc = CcMpc::with_geodesics(plant, metric, InputEnergy, settings).unwrap();
    let x_star = vector![14.0, 14.0, 1.688767, 1.648375];
    let reference = vec![x_star; 60];
    let forecast = Forecast::new(vec![SVector::<f64, 1>::new(0.1); 10]).unwrap();
    let mut x = vector![12.262968, 12.783158, 1.633941, 1.409045];
    let mut solved = 0;
    for k in 0..40 {
        let before = ALLOCS.load(Ordering::Relaxed);
        COUNTING.with(|c| c.set(k > 0));
        let (u, rep) = mpc
            .step(&StepInput::new(k, &x, &forecast, &reference[k..]))
            .unwrap();
        COUNTING.with(|c| c.set(false));
        let during = ALLOCS.load(Ordering::Relaxed) - before;
        assert_eq!(
            during, 0,
            "{formulation:?}: step {k} allocated {during} times ({rep:?})"
        );
        if rep.status == Status::Solved {
            solved += 1;
        }
        x = plant.step_unchecked(&x, &u, &vector![0.1]);
    }
    assert!(solved > 30, "{formulation:?}: {solved} of 40 solved");
}
