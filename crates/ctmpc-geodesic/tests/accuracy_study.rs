//! Accuracy study (prints the tables in the crate docs, `ctmpc_geodesic::accuracy`):
//! `cargo test --release -p ctmpc-geodesic --test accuracy_study -- --ignored --nocapture`

#![allow(clippy::unwrap_used, clippy::expect_used)]
mod common;
use common::*;
use ctmpc_geodesic::*;
use nalgebra::{vector, Vector1};

#[test]
#[ignore]
fn accuracy_study() {
    let lv = lv_fixture();
    let hyp = hyperbolic();
    let sep = separable();
    let mut near_ref = 0.0;
    let mut far_ref = 0.0;
    for d in [48usize, 4, 5, 6, 7, 8, 9, 10, 12, 14, 16, 20, 24, 32] {
        let k = d + 1;
        let mut s = GeodesicSolver::<2>::new(GeodesicSettings {
            degree: d,
            nodes: k,
            ..Default::default()
        })
        .unwrap();
        let mut s1 = GeodesicSolver::<1>::new(GeodesicSettings {
            degree: d,
            nodes: k,
            ..Default::default()
        })
        .unwrap();
        let a = vector![-1.0, 0.5];
        let b = vector![1.5, 3.0];
        let r = s.solve(&hyp, &a, &b, WarmStart::Cold).unwrap();
        let eh = r.distance - hyperbolic_distance(&a, &b);
        let a2 = vector![-1.8, 1.5];
        let b2 = vector![1.9, -1.7];
        let r2 = s.solve(&sep, &a2, &b2, WarmStart::Cold).unwrap();
        let es = r2.distance - separable_distance(&a2, &b2);
        let r3 = s1
            .solve(
                &ExpMetric,
                &Vector1::new(-2.0),
                &Vector1::new(2.0),
                WarmStart::Cold,
            )
            .unwrap();
        let ee = r3.distance - exp_distance(-2.0, 2.0);
        let near = s
            .solve(
                &lv,
                &vector![0.9, 1.0],
                &vector![1.1, 1.05],
                WarmStart::Cold,
            )
            .unwrap();
        let far = s
            .solve(&lv, &vector![0.5, 0.5], &vector![1.8, 1.8], WarmStart::Cold)
            .unwrap();
        if d == 48 {
            near_ref = near.distance;
            far_ref = far.distance;
            println!("reference D=48: near {near_ref:.14} far {far_ref:.14}");
            continue;
        }
        println!("| {d:2} | {eh:+.1e} ({} it) | {es:+.1e} | {ee:+.1e} | {:+.1e} ({:?}, {} it) | {:+.1e} ({:?}, {} it, {} active) |",
          r.iterations, (near.distance - near_ref) / near_ref, near.status, near.iterations, (far.distance - far_ref) / far_ref, far.status, far.iterations, far.active_bounds);
    }
}

/// The second table of the crate docs: more Lotka-Volterra pairs against `D = 48`.
#[test]
#[ignore]
fn accuracy_study_lv_pairs() {
    let lv = lv_fixture();
    let pairs = [
        ((0.7, 1.3), (1.2, 0.9)),
        ((0.5, 1.0), (1.0, 0.5)),
        ((0.99, 0.99), (1.8, 0.3)),
        ((1.0, 1.0), (1.5, 1.4)),
        ((1.0, 1.0), (1.9, 1.9)),
        ((1.0, 1.0), (0.4, 0.4)),
    ];
    let solve = |d: usize, xs, x| {
        GeodesicSolver::<2>::new(GeodesicSettings::with_degree(d))
            .unwrap()
            .solve(&lv, &xs, &x, WarmStart::Cold)
            .unwrap()
    };
    for (a, b) in pairs {
        let (xs, x) = (vector![a.0, a.1], vector![b.0, b.1]);
        let reference = solve(48, xs, x);
        let mut row = format!(
            "| ({:?}, {:?}) -> ({:?}, {:?}) | {:.4} | {} |",
            a.0, a.1, b.0, b.1, reference.distance, reference.active_bounds
        );
        for d in [6, 8, 10, 12] {
            let r = solve(d, xs, x);
            row += &format!(
                " {:+.1e} |",
                (r.distance - reference.distance) / reference.distance
            );
        }
        println!("{row}");
    }
}

/// Cycle-count harness for profiling under load (`perf stat -e cycles:u` on this test):
/// 20000 warm solves of the bench's tracking sequence at the default degree.
#[test]
#[ignore]
fn warm_loop_for_profiling() {
    use nalgebra::SVector;
    let lv = lv_fixture();
    let xs: Vec<SVector<f64, 2>> = (0..64)
        .map(|k| {
            let t = 0.1 * k as f64;
            vector![1.0 + 0.3 * t.sin(), 1.0 + 0.3 * t.cos()]
        })
        .collect();
    let x: Vec<SVector<f64, 2>> = xs
        .iter()
        .enumerate()
        .map(|(k, p)| p + vector![0.3, -0.2] * 0.97f64.powi(k as i32))
        .collect();
    let mut s = GeodesicSolver::<2>::new(GeodesicSettings::default()).unwrap();
    let mut total = 0.0;
    for i in 0..20000 {
        let j = i % 64;
        total += s
            .solve(&lv, &xs[j], &x[j], WarmStart::Previous)
            .unwrap()
            .distance;
    }
    println!("{total}");
}
