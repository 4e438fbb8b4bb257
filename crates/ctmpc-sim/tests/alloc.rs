//! The closed loop does not allocate per step: the number of heap allocations of a run is
//! the same for T = 10 and T = 1000 (setup and the final record only).
#![allow(clippy::unwrap_used, clippy::expect_used)] // tests may unwrap

use std::alloc::{GlobalAlloc, Layout, System};
use std::cell::Cell;
use std::sync::atomic::{AtomicUsize, Ordering};

use ctmpc_model::{Disturbance, ForecastModel, LotkaVolterra, Signal, Trajectory};
use ctmpc_sim::{simulate, Euclidean, OpenLoop, RunSetup};
use nalgebra::{vector, SVector};

struct Counting;
static ALLOCATIONS: AtomicUsize = AtomicUsize::new(0);

thread_local! {
    // Count only on the thread under test: the test harness allocates on its own threads
    // at any time (a global count made this test fail intermittently on a loaded machine).
    static COUNTING: Cell<bool> = const { Cell::new(false) };
}

unsafe impl GlobalAlloc for Counting {
    unsafe fn alloc(&self, layout: Layout) -> *mut u8 {
        if COUNTING.try_with(|c| c.get()).unwrap_or(false) {
            ALLOCATIONS.fetch_add(1, Ordering::Relaxed);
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
    let before = ALLOCATIONS.load(Ordering::Relaxed);
    COUNTING.with(|c| c.set(true));
    let run = simulate(&setup, &mut OpenLoop, &mut Euclidean, None);
    COUNTING.with(|c| c.set(false));
    let after = ALLOCATIONS.load(Ordering::Relaxed);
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
