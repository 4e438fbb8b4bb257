//! A solve and a feedback evaluation after set-up do not touch the heap (counting
//! global allocator).

#![allow(clippy::unwrap_used, clippy::expect_used)]

mod common;

use std::alloc::{GlobalAlloc, Layout, System};
use std::cell::Cell;
use std::sync::atomic::{AtomicUsize, Ordering};

use common::*;
use ctmpc_geodesic::{ContractingFeedback, GeodesicSettings, GeodesicSolver, WarmStart};
use nalgebra::{vector, Vector1};

struct Counting;

static ALLOCATIONS: AtomicUsize = AtomicUsize::new(0);

thread_local! {
    // Count only on the thread under test (the test harness allocates on its own threads).
    static COUNTING: Cell<bool> = const { Cell::new(false) };
}

unsafe impl GlobalAlloc for Counting {
    unsafe fn alloc(&self, layout: Layout) -> *mut u8 {
        if COUNTING.try_with(|c| c.get()).unwrap_or(false) {
            ALLOCATIONS.fetch_add(1, Ordering::SeqCst);
        }
        unsafe { System.alloc(layout) }
    }
    unsafe fn dealloc(&self, ptr: *mut u8, layout: Layout) {
        unsafe { System.dealloc(ptr, layout) }
    }
}

#[global_allocator]
static GLOBAL: Counting = Counting;

#[test]
fn solve_and_control_do_not_allocate() {
    let lv = lv_fixture();
    let syn = Synthetic6;
    let mut s = GeodesicSolver::<2>::new(GeodesicSettings::default()).unwrap();
    let mut s6 = GeodesicSolver::<6>::new(GeodesicSettings::with_degree(6)).unwrap();
    let mut fb = ContractingFeedback::<2, 1>::new(GeodesicSettings::default()).unwrap();
    let u_box = ctmpc_model::BoxSet::cube("U", -1.0, 1.0).unwrap();
    let (a, b) = (vector![0.5, 0.5], vector![1.8, 1.8]);
    let a6 = nalgebra::SVector::<f64, 6>::repeat(-0.5);
    let b6 = nalgebra::SVector::<f64, 6>::from_fn(|i, _| 0.1 * i as f64);
    let before = ALLOCATIONS.load(Ordering::SeqCst);
    COUNTING.with(|c| c.set(true));
    let mut total = 0.0;
    for k in 0..20 {
        let t = 0.01 * k as f64;
        total += s.solve(&lv, &a, &b, WarmStart::Cold).unwrap().distance;
        total += s
            .solve(&lv, &a, &(b - vector![t, t]), WarmStart::Previous)
            .unwrap()
            .distance;
        total += s6.solve(&syn, &a6, &b6, WarmStart::Cold).unwrap().distance;
        let (u, _) = fb
            .control(
                &lv,
                &vector![1.0, 1.0],
                &vector![1.2 + t, 0.9],
                &Vector1::new(0.0),
                Some(&u_box),
            )
            .unwrap();
        total += u[0];
    }
    COUNTING.with(|c| c.set(false));
    let after = ALLOCATIONS.load(Ordering::SeqCst);
    assert!(total.is_finite());
    assert_eq!(
        after - before,
        0,
        "{} allocations in the hot path",
        after - before
    );
}
