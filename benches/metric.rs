//! Metric synthesis and evaluation timings (criterion):
//!
//! - `metric/lv/synthesis`: the synthesis of [`ctmpc::metric::synthesize_lotka_volterra`]
//!   (condition-number objective, 12 x 12 grid, verification and cutting planes included;
//!   called through `synthesize`, since the preset function caches its result);
//! - `metric/lv/synthesis_l2`: the same with the L2-gain objective (eq. LMI_dd);
//! - `metric/lv/proof`, `metric/lv_equations/proof`, `metric/cstr/proof`: the proof on the whole box
//!   ([`ctmpc::metric::prove`]: eq. tractable_con, the bounds of `W`, eq. LMI_dd at the
//!   metric's `alpha`) of the synthesised LV metric and of the CSTR metric of
//!   `examples/scenarios/cstr.toml` (`beta = 0.05`, default settings); `lv_equations` is
//!   the LV proof on the plant written as equations (the tape of `EquationPlant`);
//! - `metric/lv/w`, `metric/lv/dw`, `metric/lv/gain`: one evaluation of `W(x)`, `dW/dx_2`
//!   and `K(x) = L(x) W(x)^{-1}` (the calls of the geodesic and MPC inner loops).
//!
//! - `metric/quadruple_tank/synthesis`, `metric/quadruple_tank/proof`: the preset
//!   `SynthesisSettings::quadruple_tank()` for the P- plant (4 states, 2 inputs), the
//!   proof included in the first, alone in the second (seconds per iteration since the
//!   proof's vertex tests stop early and its interval products go by sign; the
//!   `quadruple_tank_proof` example of ctmpc-metric prints the same figures per part;
//!   filter them out with `-- lv` when not needed).
//!
//! `cargo bench --bench metric -- --warm-up-time 1 --measurement-time 10`

// `criterion_group!` generates an undocumented `pub fn`.
#![allow(missing_docs, clippy::unwrap_used, clippy::expect_used)]

use criterion::{black_box, criterion_group, criterion_main, Criterion};
use ctmpc::metric::{
    prove, synthesize, synthesize_lotka_volterra, ContractionMetric, ProofOutcome, ProofSettings,
    RiemannianMetric, SynthesisSettings,
};
use ctmpc::model::{Cstr, EquationPlant, LotkaVolterra, QuadrupleTank};
use nalgebra::vector;

fn synthesis(c: &mut Criterion) {
    let mut g = c.benchmark_group("metric/lv");
    g.sample_size(10);
    let plant = LotkaVolterra::default();
    // `synthesize_lotka_volterra` caches its result; time the synthesis itself.
    let preset = SynthesisSettings::lotka_volterra();
    g.bench_function("synthesis", |b| {
        b.iter(|| black_box(synthesize(&plant, &preset).expect("LV synthesis")))
    });
    let l2 = SynthesisSettings::lotka_volterra().with_l2_gain();
    g.bench_function("synthesis_l2", |b| {
        b.iter(|| black_box(synthesize(&plant, &l2).expect("LV L2 synthesis")))
    });
    g.finish();
}

fn proof(c: &mut Criterion) {
    let mut g = c.benchmark_group("metric");
    g.sample_size(10);
    let lv = LotkaVolterra::default();
    let metric = synthesize_lotka_volterra().expect("LV synthesis");
    let settings = ProofSettings::default();
    g.bench_function("lv/proof", |b| {
        b.iter(|| {
            let out = prove(&lv, black_box(&metric), &settings).expect("LV proof");
            assert!(matches!(out, ProofOutcome::Proven(_)));
        })
    });
    // The same proof on the Lotka-Volterra plant written as equations (issue 22).
    let lv_equations: EquationPlant<2, 1, 1> = EquationPlant::from_toml(include_str!(
        "../crates/ctmpc-model/tests/data/equations/lotka_volterra.toml"
    ))
    .expect("LV equations");
    g.bench_function("lv_equations/proof", |b| {
        b.iter(|| {
            let out = prove(&lv_equations, black_box(&metric), &settings).expect("LV proof");
            assert!(matches!(out, ProofOutcome::Proven(_)));
        })
    });
    let cstr = Cstr::default();
    let cstr_settings = SynthesisSettings {
        beta: 0.05,
        ..SynthesisSettings::default()
    };
    let cstr_metric = synthesize(&cstr, &cstr_settings).expect("CSTR synthesis");
    g.bench_function("cstr/proof", |b| {
        b.iter(|| {
            let out = prove(&cstr, black_box(&cstr_metric), &settings).expect("CSTR proof");
            assert!(matches!(out, ProofOutcome::Proven(_)));
        })
    });
    g.finish();
}

fn evaluation(c: &mut Criterion) {
    let metric = synthesize_lotka_volterra().expect("LV synthesis");
    let x = vector![0.8, 1.3];
    let mut g = c.benchmark_group("metric/lv");
    g.bench_function("w", |b| b.iter(|| black_box(metric.w(black_box(&x)))));
    g.bench_function("dw", |b| b.iter(|| black_box(metric.dw(black_box(&x), 1))));
    g.bench_function("gain", |b| {
        b.iter(|| black_box(metric.gain(black_box(&x)).expect("gain")))
    });
    g.finish();
}

fn tank(c: &mut Criterion) {
    let mut g = c.benchmark_group("metric/quadruple_tank");
    g.sample_size(10);
    let plant = QuadrupleTank::default();
    let settings = SynthesisSettings::quadruple_tank();
    g.bench_function("synthesis", |b| {
        b.iter(|| black_box(synthesize(&plant, &settings).expect("tank synthesis")))
    });
    let metric = synthesize(&plant, &settings).expect("tank synthesis");
    let proof_settings = ProofSettings::default();
    g.bench_function("proof", |b| {
        b.iter(|| {
            let out = prove(&plant, black_box(&metric), &proof_settings).expect("tank proof");
            assert!(matches!(out, ProofOutcome::Proven(_)));
        })
    });
    g.finish();
}

criterion_group!(benches, synthesis, proof, evaluation, tank);
criterion_main!(benches);
