//! The closed loop does not allocate per step: the number of heap allocations of a run is
//! the same for T = 10 and T = 1000 (setup and the final record only).
#![allow(clippy::unwrap_used, clippy::expect_used)] // tests may unwrap

use std::alloc::{GlobalAlloc, Layout, System};
use std::cell::Cell;

use ctmpc_model::{Disturbance, ForecastModel, LotkaVolterra, Signal, Trajectory};
use ctmpc_sim::{simulate, Euclidean, OpenLoop, RunSetup};
use nalgebra::{vector, SVector};

struct Counting;
thread_local! {
    // Count only on the thread under test, into its own counter: the test harness and the
    // other test allocate on their own threads at any time (a global count made this test
    // fail intermittently on a loaded machine).
    static COUNTING: Cell<bool> = const { Cell::new(false) };
    static ALLOCATIONS: Cell<usize> = const { Cell::new(0) };
}

fn allocations() -> usize {
    ALLOCATIONS.with(Cell::get)
}

unsafe impl GlobalAlloc for Counting {
    unsafe fn alloc(&self, layout: Layout) -> *mut u8 {
        if COUNTING.try_with(|c| c.get()).unwrap_or(false) {
            let _ = ALLOCATIONS.try_with(|n| n.set(n.get() + 1));
        }
        // SAFETY: forwarded unchanged to the system allocator.
        unsafe { System.alloc(layout) }
    }
    unsafe fn dealloc(&self, ptr: *mut u8, layout: Layout) {
        // SAFETY: forwarded unchanged to the system allocator.
        unsafe { System.dealloc(ptr, layout) }
    }
}

#[global_allocator]
static GLOBAL: Counting = Counting;

fn allocations_of_a_run(steps: usize) -> usize {
    let plant = LotkaVolterra::default();
    let h = 5;
    let reference = Trajectory::generate(
        &plant,
        &vector![0.99, 0.99],
        steps + h,
        |_| SVector::zeros(),
        |_| SVector::zeros(),
        false,
    )
    .unwrap();
    // A small disturbance: the open loop stays finite for 1000 steps.
    let mut d = Disturbance::paper(3);
    d.channels[0].noise_std = 0.001;
    d.channels[0].signal = Signal::Zero;
    let realisation = d.realise::<1>(steps + h).unwrap();
    let setup = RunSetup {
        scenario: "alloc",
        plant: &plant,
        x0: vector![0.99, 0.99],
        steps,
        reference: &reference,
        realisation: &realisation,
        forecast_model: ForecastModel::Deterministic,
        prices: None,
        injection: Default::default(),
    };
    let before = allocations();
    COUNTING.with(|c| c.set(true));
    let run = simulate(&setup, &mut OpenLoop, &mut Euclidean, None);
    COUNTING.with(|c| c.set(false));
    let after = allocations();
    let run = run.unwrap();
    assert_eq!(run.steps.len(), steps);
    after - before
}

#[test]
fn the_loop_does_not_allocate_per_step() {
    let short = allocations_of_a_run(10);
    let long = allocations_of_a_run(1000);
    assert_eq!(
        short, long,
        "allocations grow with T: {short} for 10 steps, {long} for 1000"
    );
    assert!(short < 20, "{short} allocations of setup");
}

/// The allocations of a scenario run through `Prepared::run_into` with a sink that keeps
/// nothing: the reference, the disturbance and the figures are generated and tallied
/// step by step.
fn allocations_of_a_generated_run(steps: usize) -> usize {
    let dir = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../../examples/scenarios");
    let mut s = ctmpc_sim::Scenario::load(&dir.join("lotka_volterra.toml")).unwrap();
    s.steps = steps;
    s.disturbance.channels[0].noise_std = 0.001;
    s.disturbance.channels[0].signal = Some(Signal::Zero);
    s.initial.state = s.reference.start.clone();
    let plant = s.lotka_volterra().unwrap();
    let p = ctmpc_sim::Prepared::new(s, plant, None).unwrap();
    let before = allocations();
    COUNTING.with(|c| c.set(true));
    let t = p.run_into(
        ctmpc_sim::ControllerKind::OpenLoop,
        None,
        None,
        &mut ctmpc_sim::Discard,
    );
    COUNTING.with(|c| c.set(false));
    let after = allocations();
    let t = t.unwrap();
    assert!(t.end.completed(), "{:?}", t.end.outcome);
    assert_eq!(t.summary.steps, steps);
    after - before
}

#[test]
fn a_generated_run_does_not_allocate_per_step() {
    let short = allocations_of_a_generated_run(10);
    let long = allocations_of_a_generated_run(800);
    assert_eq!(
        short, long,
        "allocations grow with T: {short} for 10 steps, {long} for 800"
    );
}
