//! Closed-loop contraction (Theorem pre ctr con) under the contracting feedback
//! (eq. pre ctl int), with the Lotka-Volterra DCCM synthesised by `ctmpc-metric`:
//! `d(x_{k+1}, x*_{k+1}) <= sqrt(1 - beta) d(x_k, x*_k)`.

#![allow(clippy::unwrap_used, clippy::expect_used)]

use std::sync::OnceLock;

use ctmpc_geodesic::{
    ContractingFeedback, GeodesicSettings, GeodesicSolver, GeodesicStatus, WarmStart,
};
use ctmpc_metric::{synthesize_lotka_volterra, ContractionMetric, Metric};
use ctmpc_model::{LotkaVolterra, Plant};
use nalgebra::{vector, Vector1, Vector2};
use proptest::prelude::*;

fn metric() -> &'static Metric<2, 1> {
    static METRIC: OnceLock<Metric<2, 1>> = OnceLock::new();
    METRIC.get_or_init(|| synthesize_lotka_volterra().unwrap())
}

/// One closed-loop step from `(x, x*)` with `u* = 0` (so `x*_{k+1} = f(x*_k)` is a
/// feasible reference). Returns `(d_k, d_{k+1} with the feedback, d_{k+1} with the sign of
/// the integral flipped)`, or `None` when a state leaves the box or the input its box.
fn step(x: Vector2<f64>, x_star: Vector2<f64>) -> Option<(f64, f64, f64)> {
    let lv = LotkaVolterra::default();
    let m = metric();
    let settings = GeodesicSettings::with_degree(12);
    let mut fb = ContractingFeedback::<2, 1>::new(settings).unwrap();
    let u_star = Vector1::new(0.0);
    let (u, report) = fb.control(m, &x_star, &x, &u_star, None).unwrap();
    assert_eq!(report.geodesic.status, GeodesicStatus::Converged);
    if !lv.input_box().contains(&u) {
        return None;
    }
    let nu = Vector1::new(0.0);
    let x_next = lv.step(&x, &u, &nu).unwrap();
    let x_star_next = lv.step(&x_star, &u_star, &nu).unwrap();
    let u_flipped = u_star * 2.0 - u;
    let x_flipped = lv.step(&x, &u_flipped, &nu).unwrap();
    let dom = lv.state_box();
    if !(dom.contains(&x_next) && dom.contains(&x_star_next) && dom.contains(&x_flipped)) {
        return None;
    }
    let mut s = GeodesicSolver::<2>::new(settings).unwrap();
    let d1 = s
        .solve(m, &x_star_next, &x_next, WarmStart::Cold)
        .unwrap()
        .distance;
    let d1_flipped = s
        .solve(m, &x_star_next, &x_flipped, WarmStart::Cold)
        .unwrap()
        .distance;
    Some((report.geodesic.distance, d1, d1_flipped))
}

proptest! {
    #![proptest_config(ProptestConfig {
        cases: 32,
        rng_seed: proptest::test_runner::RngSeed::Fixed(7),
        failure_persistence: None,
        ..ProptestConfig::default()
    })]

    #[test]
    fn closed_loop_contracts_at_rate_beta(
        xs in (0.3f64..1.7, 0.3f64..1.7), dx in (-0.25f64..0.25, -0.25f64..0.25),
    ) {
        let x_star = vector![xs.0, xs.1];
        let x = LotkaVolterra::default().state_box().project(&vector![xs.0 + dx.0, xs.1 + dx.1]);
        let out = step(x, x_star);
        prop_assume!(out.is_some());
        let (d0, d1, _) = out.unwrap();
        prop_assume!(d0 > 1e-6);
        let rate = (1.0 - metric().beta()).sqrt();
        // Tolerance: geodesic and feedback-integral discretisation (interior pairs,
        // D = 12: below 1e-9 relative) plus the verification margin of the metric.
        eprintln!("contraction: d0 = {d0:.3e}, d1 / (sqrt(1 - beta) d0) = {:.6}", d1 / (rate * d0));
        prop_assert!(d1 <= rate * d0 * (1.0 + 1e-6), "d1 = {d1} > sqrt(1 - beta) d0 = {}", rate * d0);
    }
}

#[test]
fn flipping_the_sign_of_the_feedback_breaks_contraction() {
    // Negative control for the orientation gamma(0) = x*, gamma(1) = x: with the integral
    // subtracted instead of added, the distance does not shrink at rate beta.
    let rate = (1.0 - metric().beta()).sqrt();
    let mut checked = 0;
    let mut violated = 0;
    for i in 0..5 {
        for j in 0..5 {
            let x_star = vector![0.5 + 0.25 * i as f64, 0.5 + 0.25 * j as f64];
            let x = x_star + vector![0.1, -0.08];
            if let Some((d0, d1, d1_flipped)) = step(x, x_star) {
                checked += 1;
                assert!(d1 <= rate * d0 * (1.0 + 1e-6));
                if d1_flipped > rate * d0 {
                    violated += 1;
                }
            }
        }
    }
    assert!(checked >= 10, "only {checked} pairs stayed in the boxes");
    assert!(
        violated * 2 > checked,
        "flipped sign violated contraction in {violated} of {checked}"
    );
}
