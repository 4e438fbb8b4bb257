//! Criterion benches of the contraction-constrained MPC on the paper's Lotka-Volterra
//! example (Section V): one warm step inside a closed loop, every geodesic solve
//! (per-stage energies, E_0, warm-start feedback, cold verification) included.
//!
//! `cargo bench --bench mpc` ; names `mpc/lv/step/N{5,10,20,40}`. After each group the
//! bench prints the mean SQP iterations and the status counts of an untimed closed loop.

use criterion::{criterion_group, criterion_main, BenchmarkId, Criterion};
use ctmpc::geodesic::GeodesicSettings;
use ctmpc::metric::{synthesize_lotka_volterra, Metric};
use ctmpc::model::{Disturbance, Forecast, ForecastModel, LotkaVolterra, Plant, Realisation, Trajectory};
use ctmpc::mpc::{CcMpc, GeodesicOracle, InputEnergy, MpcSettings, Status};
use nalgebra::{vector, SVector};

type Lv = CcMpc<LotkaVolterra, Metric<2, 1>, InputEnergy, GeodesicOracle<2, 1>, 2, 1, 1>;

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
    fn new(metric: &Metric<2, 1>, h: usize) -> Self {
        let plant = LotkaVolterra::default();
        let settings = MpcSettings {
            horizon: h,
            time_budget: None,
            ..MpcSettings::default()
        };
        let oracle = GeodesicOracle::new(GeodesicSettings::default()).expect("geodesic settings");
        let mpc = CcMpc::new(plant, metric.clone(), InputEnergy, oracle, settings).expect("controller");
        let len = EPISODE + h + 2;
        let reference = Trajectory::generate(&plant, &vector![0.99, 0.99], len, |_| SVector::zeros(), |_| SVector::zeros(), true)
            .expect("reference")
            .states;
        let realisation = Disturbance::paper(1).realise::<1>(len).expect("disturbance");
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

    /// One closed-loop step (the paper's forecast: deterministic part, noise set to 0).
    fn step(&mut self) -> Status {
        if self.k == EPISODE {
            self.k = 0;
            self.x = vector![1.4, 0.6];
            self.mpc.reset();
        }
        let k = self.k;
        ForecastModel::Deterministic
            .forecast(k, self.h, &self.realisation, &mut self.forecast)
            .expect("forecast");
        let nu = self.realisation.actual[k];
        let (u, rep) = self
            .mpc
            .step(k, &self.x, &nu, &self.forecast, &self.reference[k..])
            .expect("step");
        self.x = self.plant.step_unchecked(&self.x, &u, &nu);
        self.k += 1;
        rep.status
    }
}

fn bench_step(c: &mut Criterion) {
    let metric = synthesize_lotka_volterra().expect("LV metric synthesis");
    let mut group = c.benchmark_group("mpc/lv/step");
    for h in [5usize, 10, 20, 40] {
        let mut lp = Loop::new(&metric, h);
        // Warm up past the cold first step.
        lp.step();
        group.bench_function(BenchmarkId::from_parameter(format!("N{h}")), |b| b.iter(|| lp.step()));
        let (mut iters, mut solved, mut other, mut time) = (0usize, 0usize, 0usize, 0.0f64);
        // One untimed episode, recording the reports.
        let mut rec = Loop::new(&metric, h);
        for _ in 0..EPISODE {
            let k = rec.k;
            ForecastModel::Deterministic
                .forecast(k, h, &rec.realisation, &mut rec.forecast)
                .expect("forecast");
            let nu = rec.realisation.actual[k];
            let (u, rep) = rec
                .mpc
                .step(k, &rec.x, &nu, &rec.forecast, &rec.reference[k..])
                .expect("step");
            rec.x = rec.plant.step_unchecked(&rec.x, &u, &nu);
            rec.k += 1;
            time += rep.solve_time;
            if rep.status == Status::Solved {
                solved += 1;
                iters += rep.iterations;
            } else {
                other += 1;
            }
        }
        eprintln!(
            "mpc/lv/step/N{h}: episode of {EPISODE} steps: {solved} solved (mean {:.2} SQP iterations), {other} other, mean step {:.1} us",
            iters as f64 / solved.max(1) as f64,
            1e6 * time / EPISODE as f64
        );
    }
    group.finish();
}

criterion_group!(benches, bench_step);
criterion_main!(benches);
