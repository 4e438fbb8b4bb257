//! Criterion benches of the contraction-constrained MPC on the paper's Lotka-Volterra
//! example (Section V): one warm step inside a closed loop (the paper's disturbance and
//! forecast, episodes of 60 steps from the offset state (1.4, 0.6)), every geodesic solve
//! of the controller included (E_0, one warm solve per stage and SQP trial, the
//! warm-start feedback).
//!
//! - `mpc/lv/step/N{5,10,20,40}`: default geodesic settings (degree 10), no verification;
//! - `mpc/lv/step_verified/N5`: plus the cold verification solves of the report;
//! - `mpc/lv/step_d6/N5`: geodesic degree 6.
//!
//! `cargo bench --bench mpc -- --warm-up-time 1 --measurement-time 3`. After each bench an
//! untimed episode prints the mean SQP iterations and the statuses.
#![allow(clippy::unwrap_used, clippy::expect_used, missing_docs)]

use criterion::{criterion_group, criterion_main, Criterion};
use ctmpc::geodesic::GeodesicSettings;
use ctmpc::metric::{synthesize_lotka_volterra, Metric};
use ctmpc::model::{
    Disturbance, Forecast, ForecastModel, LotkaVolterra, Plant, Realisation, Trajectory,
};
use ctmpc::mpc::{CcMpc, Ccmpc, InputEnergy, MpcSettings, Status, StepInput, StepReport};
use nalgebra::{vector, SVector};

type Lv = Ccmpc<LotkaVolterra, 2, 1, 1>;

/// Steps per closed-loop episode; each episode restarts from the offset state.
const EPISODE: usize = 60;

struct Loop {
    mpc: Lv,
    plant: LotkaVolterra,
    reference: Vec<SVector<f64, 2>>,
    realisation: Realisation<1>,
    forecast: Forecast<1>,
    h: usize,
    k: usize,
    x: SVector<f64, 2>,
}

impl Loop {
    fn new(metric: &Metric<2, 1>, h: usize, degree: usize, verify: bool) -> Self {
        let plant = LotkaVolterra::default();
        let settings = MpcSettings {
            horizon: h,
            time_budget: None,
            verify,
            geodesic: GeodesicSettings::with_degree(degree),
            ..MpcSettings::default()
        };
        let mpc = CcMpc::with_geodesics(plant, metric.clone(), InputEnergy, settings).unwrap();
        let len = EPISODE + h + 2;
        let reference = Trajectory::generate(
            &plant,
            &vector![0.99, 0.99],
            len,
            |_| SVector::zeros(),
            |_| SVector::zeros(),
            true,
        )
        .unwrap()
        .states;
        let realisation = Disturbance::paper(1).realise::<1>(len).unwrap();
        Self {
            mpc,
            plant,
            reference,
            realisation,
            forecast: Forecast::with_capacity(h),
            h,
            k: 0,
            x: vector![1.4, 0.6],
        }
    }

    /// One closed-loop step with the paper's forecast (deterministic part, noise 0).
    fn step(&mut self) -> StepReport {
        if self.k == EPISODE {
            self.k = 0;
            self.x = vector![1.4, 0.6];
            self.mpc.reset();
        }
        let k = self.k;
        ForecastModel::Deterministic
            .forecast(k, self.h, &self.realisation, &mut self.forecast)
            .unwrap();
        // Element 0 of the forecast is the measured nu_k, the disturbance acting now.
        let nu = self.realisation.actual[k];
        let (u, rep) = self
            .mpc
            .step(&StepInput::new(
                k,
                &self.x,
                &self.forecast,
                &self.reference[k..],
            ))
            .unwrap();
        self.x = self.plant.step_unchecked(&self.x, &u, &nu);
        self.k += 1;
        rep
    }
}

fn run(
    c: &mut Criterion,
    metric: &Metric<2, 1>,
    name: &str,
    h: usize,
    degree: usize,
    verify: bool,
) {
    let mut lp = Loop::new(metric, h, degree, verify);
    lp.step(); // past the cold first step
    c.bench_function(name, |b| b.iter(|| lp.step()));
    let mut rec = Loop::new(metric, h, degree, verify);
    let (mut iters, mut solved, mut time) = (0usize, 0usize, 0.0f64);
    let mut other = Vec::new();
    for _ in 0..EPISODE {
        let rep = rec.step();
        time += rep.solve_time;
        if rep.status == Status::Solved {
            solved += 1;
            iters += rep.iterations;
        } else {
            other.push(rep.status);
        }
    }
    eprintln!(
        "{name}: untimed episode of {EPISODE} steps: {solved} solved, mean {:.2} SQP iterations, others {other:?}, mean reported step {:.1} us",
        iters as f64 / solved.max(1) as f64,
        1e6 * time / EPISODE as f64
    );
}

fn bench_step(c: &mut Criterion) {
    let metric = synthesize_lotka_volterra().unwrap();
    // The default geodesic degree, as the docs above say (the first version of this
    // bench used 8 by mistake).
    let d = GeodesicSettings::default().degree;
    for h in [5usize, 10, 20, 40] {
        run(c, &metric, &format!("mpc/lv/step/N{h}"), h, d, false);
    }
    run(c, &metric, "mpc/lv/step_verified/N5", 5, d, true);
    run(c, &metric, "mpc/lv/step_d6/N5", 5, 6, false);
}

criterion_group!(benches, bench_step);
criterion_main!(benches);
