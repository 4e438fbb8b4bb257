//! Geodesic solve timings (criterion): `geodesic/lv/{cold,cold_far,warm}/dD` for the synthesised
//! Lotka-Volterra metric (the JSON fixture written by `ctmpc_metric::synthesize_lotka_volterra`,
//! stored in `crates/ctmpc-geodesic/tests/data/lv_metric.json`), a synthetic `n = 6` metric,
//! `geodesic/lv_equations/warm/d10` for the metric synthesised on the LV plant written as
//! equations, the contracting feedback, and `geodesic/quadruple_tank/{warm,cold}/d10` (n = 4).
//!
//! `cargo bench --bench geodesic -- --warm-up-time 1 --measurement-time 3`

// `criterion_group!` generates an undocumented `pub fn`.
#![allow(clippy::unwrap_used, clippy::expect_used, missing_docs)]

use criterion::{black_box, criterion_group, criterion_main, Criterion};
use ctmpc::geodesic::{ContractingFeedback, GeodesicSettings, GeodesicSolver, WarmStart};
use ctmpc::metric::{synthesize, Metric, MetricBounds, RiemannianMetric, SynthesisSettings};
use ctmpc::model::{BoxSet, EquationPlant};
use nalgebra::{vector, SMatrix, SVector};

fn lv_metric() -> Metric<2, 1> {
    Metric::from_json_unproven(include_str!(
        "../crates/ctmpc-geodesic/tests/data/lv_metric.json"
    ))
    .expect("LV metric fixture")
}

/// `W(x) = I + 0.1 x x^T + 0.3 diag(x)^2` on `[-1, 1]^6`.
struct Synthetic6;

impl RiemannianMetric<6> for Synthetic6 {
    fn w(&self, x: &SVector<f64, 6>) -> SMatrix<f64, 6, 6> {
        let mut w = SMatrix::<f64, 6, 6>::identity() + x * x.transpose() * 0.1;
        for i in 0..6 {
            w[(i, i)] += 0.3 * x[i] * x[i];
        }
        w
    }
    fn dw(&self, x: &SVector<f64, 6>, i: usize) -> SMatrix<f64, 6, 6> {
        let e = SVector::<f64, 6>::from_fn(|r, _| if r == i { 1.0 } else { 0.0 });
        let mut d = (e * x.transpose() + x * e.transpose()) * 0.1;
        d[(i, i)] += 0.6 * x[i];
        d
    }
    fn d2w(&self, _x: &SVector<f64, 6>, i: usize, l: usize) -> SMatrix<f64, 6, 6> {
        let ei = SVector::<f64, 6>::from_fn(|r, _| if r == i { 1.0 } else { 0.0 });
        let el = SVector::<f64, 6>::from_fn(|r, _| if r == l { 1.0 } else { 0.0 });
        let mut d = (ei * el.transpose() + el * ei.transpose()) * 0.1;
        if i == l {
            d[(i, i)] += 0.6;
        }
        d
    }
    fn domain(&self) -> BoxSet<6> {
        BoxSet::cube("synthetic domain", -1.0, 1.0).expect("box")
    }
    fn bounds(&self) -> MetricBounds {
        MetricBounds {
            m_lo: 1.0 / 1.9,
            m_hi: 1.0,
        }
    }
}

/// Deterministic pseudo-random pairs (fixed seed, LCG) in a box.
fn pairs<const N: usize>(lo: f64, hi: f64, count: usize, seed: u64) -> Vec<[SVector<f64, N>; 2]> {
    let mut state = seed;
    let mut next = || {
        state = state
            .wrapping_mul(6364136223846793005)
            .wrapping_add(1442695040888963407);
        lo + (hi - lo) * ((state >> 11) as f64 / (1u64 << 53) as f64)
    };
    (0..count)
        .map(|_| {
            [
                SVector::from_fn(|_, _| next()),
                SVector::from_fn(|_, _| next()),
            ]
        })
        .collect()
}

fn bench(c: &mut Criterion) {
    let lv = lv_metric();
    // cold_far: random pairs anywhere in the LV box, from the straight line (many such
    // geodesics run along the box boundary).
    let lv_pairs = pairs::<2>(0.2, 1.9, 64, 7);
    // cold and warm: a tracking-like sequence, x* moving on a circle by about 3e-2 per step
    // and x converging to it; cold solves each pair from the straight line, warm from the
    // previous geodesic.
    let x_star_path: Vec<SVector<f64, 2>> = (0..64)
        .map(|k| {
            let t = 0.1 * k as f64;
            vector![1.0 + 0.3 * t.sin(), 1.0 + 0.3 * t.cos()]
        })
        .collect();
    let x_path: Vec<SVector<f64, 2>> = x_star_path
        .iter()
        .enumerate()
        .map(|(k, xs)| xs + vector![0.3, -0.2] * (0.97f64).powi(k as i32))
        .collect();
    for d in [4usize, 6, 8, 10, 12] {
        let settings = GeodesicSettings::with_degree(d);
        let mut solver = GeodesicSolver::<2>::new(settings).expect("settings");
        let mut i = 0;
        c.bench_function(&format!("geodesic/lv/cold/d{d}"), |b| {
            b.iter(|| {
                let j = i % x_path.len();
                i += 1;
                black_box(
                    solver
                        .solve(&lv, &x_star_path[j], &x_path[j], WarmStart::Cold)
                        .expect("solve"),
                )
            })
        });
        let mut i = 0;
        c.bench_function(&format!("geodesic/lv/cold_far/d{d}"), |b| {
            b.iter(|| {
                let [a, bb] = &lv_pairs[i % lv_pairs.len()];
                i += 1;
                black_box(solver.solve(&lv, a, bb, WarmStart::Cold).expect("solve"))
            })
        });
        let mut k = 0;
        c.bench_function(&format!("geodesic/lv/warm/d{d}"), |b| {
            b.iter(|| {
                let j = k % x_path.len();
                k += 1;
                black_box(
                    solver
                        .solve(&lv, &x_star_path[j], &x_path[j], WarmStart::Previous)
                        .expect("solve"),
                )
            })
        });
    }
    // The metric synthesised on the Lotka-Volterra plant written as equations (issue 22),
    // the same warm sequence at degree 10. A geodesic solve evaluates the metric only, so
    // the plant enters through the synthesis: this times the metric the equation plant
    // gives (its coefficients equal the built-in's, see ctmpc-metric's synthesis tests).
    let lv_equations: EquationPlant<2, 1, 1> = EquationPlant::from_toml(include_str!(
        "../crates/ctmpc-model/tests/data/equations/lotka_volterra.toml"
    ))
    .expect("LV equations");
    let eq_metric =
        synthesize(&lv_equations, &SynthesisSettings::lotka_volterra()).expect("synthesis");
    let mut solver = GeodesicSolver::<2>::new(GeodesicSettings::with_degree(10)).expect("settings");
    let mut k = 0;
    c.bench_function("geodesic/lv_equations/warm/d10", |b| {
        b.iter(|| {
            let j = k % x_path.len();
            k += 1;
            black_box(
                solver
                    .solve(&eq_metric, &x_star_path[j], &x_path[j], WarmStart::Previous)
                    .expect("solve"),
            )
        })
    });
    let settings = GeodesicSettings::default();
    let mut feedback = ContractingFeedback::<2, 1>::new(settings).expect("settings");
    let u_box = BoxSet::cube("U", -1.0, 1.0).expect("box");
    let mut k = 0;
    c.bench_function(&format!("geodesic/lv/feedback/d{}", settings.degree), |b| {
        b.iter(|| {
            let j = k % x_path.len();
            k += 1;
            black_box(
                feedback
                    .control(
                        &lv,
                        &x_star_path[j],
                        &x_path[j],
                        &vector![0.0],
                        Some(&u_box),
                    )
                    .expect("control"),
            )
        })
    });
    let syn_pairs = pairs::<6>(-0.9, 0.9, 64, 11);
    for d in [4usize, 6, 8] {
        let mut solver =
            GeodesicSolver::<6>::new(GeodesicSettings::with_degree(d)).expect("settings");
        let mut i = 0;
        c.bench_function(&format!("geodesic/n6/cold/d{d}"), |b| {
            b.iter(|| {
                let [a, bb] = &syn_pairs[i % syn_pairs.len()];
                i += 1;
                black_box(
                    solver
                        .solve(&Synthetic6, a, bb, WarmStart::Cold)
                        .expect("solve"),
                )
            })
        });
        let mut i = 0;
        c.bench_function(&format!("geodesic/n6/warm/d{d}"), |b| {
            b.iter(|| {
                let [a, bb] = &syn_pairs[0];
                let t = 0.01 * (i % 32) as f64;
                i += 1;
                let shift = SVector::<f64, 6>::repeat(t);
                black_box(
                    solver
                        .solve(
                            &Synthetic6,
                            a,
                            &(bb * (1.0 - t) + shift * 0.1),
                            WarmStart::Previous,
                        )
                        .expect("solve"),
                )
            })
        });
    }
}

/// `geodesic/quadruple_tank/{warm,cold}/d10`: the proven constant metric of the
/// quadruple-tank process (n = 4), a tracking-like sequence in the level box.
fn bench_tank(c: &mut Criterion) {
    let metric = Metric::<4, 2>::from_json(include_str!(
        "../crates/ctmpc-mpc/tests/data/quadruple_tank_metric.json"
    ))
    .expect("quadruple-tank metric fixture");
    let x_star: SVector<f64, 4> = vector![14.0, 14.0, 1.69, 1.65];
    let x_path: Vec<SVector<f64, 4>> = (0..64)
        .map(|k| x_star + vector![-1.7, -1.2, -0.05, -0.24] * (0.95f64).powi(k))
        .collect();
    let d = 10;
    let mut solver = GeodesicSolver::<4>::new(GeodesicSettings::with_degree(d)).expect("settings");
    for (name, start) in [("warm", WarmStart::Previous), ("cold", WarmStart::Cold)] {
        let mut k = 0;
        c.bench_function(&format!("geodesic/quadruple_tank/{name}/d{d}"), |b| {
            b.iter(|| {
                let j = k % x_path.len();
                k += 1;
                black_box(
                    solver
                        .solve(&metric, &x_star, &x_path[j], start)
                        .expect("solve"),
                )
            })
        });
    }
}

criterion_group!(benches, bench, bench_tank);
criterion_main!(benches);
