//! Evaluating a plant written as equations does not touch the heap: a counting global
//! allocator sees no allocation in steps, Jacobians and interval enclosures after the
//! plant is built (the tape's scratch is a stack array).

#![allow(clippy::unwrap_used, clippy::expect_used)]

use std::alloc::{GlobalAlloc, Layout, System};
use std::cell::Cell;
use std::sync::atomic::{AtomicUsize, Ordering};

use ctmpc_model::{EquationModel, EquationPlant, Interval, Plant};
use nalgebra::{vector, SVector};
use num_dual::DualSVec;

struct Counting;
static ALLOCS: AtomicUsize = AtomicUsize::new(0);

thread_local! {
    // Count only on the thread under test (the harness allocates on its own threads).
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

fn counted<R>(f: impl FnOnce() -> R) -> (R, usize) {
    let before = ALLOCS.load(Ordering::Relaxed);
    COUNTING.with(|c| c.set(true));
    let r = f();
    COUNTING.with(|c| c.set(false));
    (r, ALLOCS.load(Ordering::Relaxed) - before)
}

fn load(file: &str) -> String {
    std::fs::read_to_string(format!(
        "{}/tests/data/equations/{file}",
        env!("CARGO_MANIFEST_DIR")
    ))
    .unwrap()
}

#[test]
fn the_counter_counts() {
    // A test that cannot fail is a defect: the counter must see an allocation.
    let (v, n) = counted(|| vec![1.0f64; 100]);
    assert_eq!(v.len(), 100);
    assert!(n >= 1);
}

#[test]
fn evaluations_do_not_allocate() {
    let cstr: EquationPlant<2, 1, 1> = EquationPlant::from_toml(&load("cstr_euler.toml")).unwrap();
    let tank: EquationPlant<4, 2, 1> =
        EquationPlant::from_toml(&load("quadruple_tank_euler.toml")).unwrap();
    let (_, n) = counted(|| {
        let mut acc = 0.0;
        for k in 0..200 {
            let t = f64::from(k) / 200.0;
            let x = vector![0.2 + 0.5 * t, 330.0 + 40.0 * t];
            let next = cstr.step(&x, &vector![300.0], &vector![1.0]).unwrap();
            let jac = cstr.jacobians(&x, &vector![300.0], &vector![1.0]);
            acc += next[0] + jac.a[(0, 1)] + cstr.drift(&x)[1] + cstr.input_matrix(&x)[(1, 0)];
            let h = vector![2.0 + 10.0 * t, 3.0, 4.0, 5.0];
            let j = tank.jacobians(&h, &vector![3.0, 3.0], &vector![0.5]);
            acc += j.a[(0, 2)] + tank.step_unchecked(&h, &vector![3.0, 3.0], &vector![0.5])[3];
        }
        // Interval enclosures and dual numbers of intervals (the proof's scalars).
        let xb = SVector::<Interval, 2>::from_fn(|i, _| {
            Interval::new(cstr.state_box().lo()[i], cstr.state_box().hi()[i])
        });
        let e = cstr.step_over(
            &xb,
            &vector![Interval::new(270.0, 330.0)],
            &vector![Interval::new(-10.0, 10.0)],
        );
        let xd = SVector::<DualSVec<Interval, 2>, 2>::from_fn(|i, _| {
            DualSVec::from_re(xb[i]).derivative(i)
        });
        let d = cstr.drift(&xd);
        acc + e[0].hi() + d[1].re.hi()
    });
    assert_eq!(n, 0, "allocations in evaluations of equation plants");
}

#[test]
fn the_shape_agnostic_evaluation_does_not_allocate() {
    let model = EquationModel::from_toml(&load("quadruple_tank_euler.toml")).unwrap();
    let (mut f, mut bu, mut bnu) = ([0.0; 4], [0.0; 8], [0.0; 4]);
    let (r, n) = counted(|| model.evaluate(&[2.0, 3.0, 4.0, 5.0], &mut f, &mut bu, &mut bnu));
    r.unwrap();
    assert_eq!(n, 0);
    assert!(bu[0] > 0.0 && bnu[2] < 0.0);
}
