//! Criterion benches of the contraction-constrained MPC on the paper's Lotka-Volterra
//! example (Section V): one warm step inside a closed loop (the paper's disturbance and
//! forecast, episodes of 60 steps from the offset state (1.4, 0.6)), every geodesic solve
//! of the controller included (E_0, one warm solve per stage and SQP trial, the
//! warm-start feedback).
//!
//! - `mpc/lv/step/N{5,10,20,40}`: default geodesic settings (degree 10), no verification;
//! - `mpc/lv_equations/step/N5`: the same at `N = 5` on the Lotka-Volterra plant written
//!   as equations (`crates/ctmpc-model/tests/data/equations/lotka_volterra.toml`, the
//!   tape of `EquationPlant` instead of the hand-written plant);
//! - `mpc/lv/step_verified/N5`: plus the cold verification solves of the report;
//! - `mpc/lv/step_d6/N5`: geodesic degree 6;
//! - `mpc/lv/step_{condensed,riccati}/N5`: `N = 5` with each QP formulation
//!   (`QpSettings::formulation`; the default is Riccati);
//! - `mpc/quadruple_tank/step/N{10,20,40}`: the quadruple-tank process (4 states, 2
//!   inputs, its proven constant metric), episodes of 60 steps from the P- operating point
//!   towards the lower levels (14, 14) cm under a draw-off of 0.1 cm^3/s (the default
//!   Riccati QP);
//! - `mpc/quadruple_tank/step_condensed/N{10,40}`: the same with the condensed QP.
//!
//! `cargo bench --bench mpc -- --warm-up-time 1 --measurement-time 3`. After each bench an
//! untimed episode prints the mean SQP iterations and the statuses, and the bench panics
//! (non-zero exit) when a step of it ends in anything but `Solved` or `OnReference` (a
//! fallback to the feedback, issue 28); `crates/ctmpc-mpc/tests/long_horizons.rs` tests
//! the same episodes.
#![allow(clippy::unwrap_used, clippy::expect_used, missing_docs)]

use criterion::{criterion_group, criterion_main, Criterion};
use ctmpc::geodesic::GeodesicSettings;
use ctmpc::metric::{synthesize_lotka_volterra, Metric};
use ctmpc::model::{
    Disturbance, EquationPlant, Forecast, ForecastModel, LotkaVolterra, Plant, QuadrupleTank,
    Realisation, Trajectory,
};
use ctmpc::mpc::{
    CcMpc, Ccmpc, InputEnergy, MpcSettings, QpFormulation, QpSettings, Status, StepInput,
    StepReport,
};
use nalgebra::{vector, SVector};

/// Steps per closed-loop episode; each episode restarts from the offset state.
const EPISODE: usize = 60;

struct Loop<Pl: Plant<2, 1, 1>> {
    mpc: Ccmpc<Pl, 2, 1, 1>,
    plant: Pl,
    reference: Vec<SVector<f64, 2>>,
    realisation: Realisation<1>,
    forecast: Forecast<1>,
    h: usize,
    k: usize,
    x: SVector<f64, 2>,
}

impl<Pl: Plant<2, 1, 1> + Clone> Loop<Pl> {
    fn new(
        plant: Pl,
        metric: &Metric<2, 1>,
        h: usize,
        degree: usize,
        verify: bool,
        formulation: QpFormulation,
    ) -> Self {
        let settings = MpcSettings {
            horizon: h,
            time_budget: None,
            verify,
            geodesic: GeodesicSettings::with_degree(degree),
            qp: QpSettings {
                formulation,
                ..QpSettings::default()
            },
            ..MpcSettings::default()
        };
        let mpc =
            CcMpc::with_geodesics(plant.clone(), metric.clone(), InputEnergy, settings).unwrap();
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

#[allow(clippy::too_many_arguments)]
fn run<Pl: Plant<2, 1, 1> + Clone>(
    c: &mut Criterion,
    plant: &Pl,
    metric: &Metric<2, 1>,
    name: &str,
    h: usize,
    degree: usize,
    verify: bool,
    formulation: QpFormulation,
) {
    let mut lp = Loop::new(plant.clone(), metric, h, degree, verify, formulation);
    lp.step(); // past the cold first step
    c.bench_function(name, |b| b.iter(|| lp.step()));
    let mut rec = Loop::new(plant.clone(), metric, h, degree, verify, formulation);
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
    every_step_solved(name, &other);
}

/// Fail loudly when an untimed episode fell back to the feedback at some step (any status
/// other than `Solved` and `OnReference`).
fn every_step_solved(name: &str, statuses: &[Status]) {
    let fell_back: Vec<_> = statuses
        .iter()
        .filter(|s| !matches!(s, Status::Solved | Status::OnReference))
        .collect();
    assert!(
        fell_back.is_empty(),
        "{name}: the untimed episode fell back to the feedback at {} of {EPISODE} steps: {fell_back:?}",
        fell_back.len()
    );
}

fn bench_step(c: &mut Criterion) {
    let metric = synthesize_lotka_volterra().unwrap();
    let lv = LotkaVolterra::default();
    // The same plant written as equations (issue 22), bit-identical to the built-in.
    let lv_equations: EquationPlant<2, 1, 1> = EquationPlant::from_toml(include_str!(
        "../crates/ctmpc-model/tests/data/equations/lotka_volterra.toml"
    ))
    .unwrap();
    // The default geodesic degree, as the docs above say (the first version of this
    // bench used 8 by mistake).
    let d = GeodesicSettings::default().degree;
    let default = QpFormulation::default();
    for h in [5usize, 10, 20, 40] {
        run(
            c,
            &lv,
            &metric,
            &format!("mpc/lv/step/N{h}"),
            h,
            d,
            false,
            default,
        );
        if h == 5 {
            run(
                c,
                &lv_equations,
                &metric,
                "mpc/lv_equations/step/N5",
                h,
                d,
                false,
                default,
            );
        }
    }
    run(
        c,
        &lv,
        &metric,
        "mpc/lv/step_verified/N5",
        5,
        d,
        true,
        default,
    );
    run(c, &lv, &metric, "mpc/lv/step_d6/N5", 5, 6, false, default);
    for (name, f) in [
        ("condensed", QpFormulation::Condensed),
        ("riccati", QpFormulation::Riccati),
    ] {
        run(
            c,
            &lv,
            &metric,
            &format!("mpc/lv/step_{name}/N5"),
            5,
            d,
            false,
            f,
        );
    }
}

/// The quadruple-tank loop: the CCMPC at n = 4, m = 2 from the P- operating point.
struct TankLoop {
    mpc: Ccmpc<QuadrupleTank, 4, 2, 1>,
    plant: QuadrupleTank,
    reference: Vec<SVector<f64, 4>>,
    forecast: Forecast<1>,
    k: usize,
    x: SVector<f64, 4>,
}

const TANK_START: [f64; 4] = [12.262968, 12.783158, 1.633941, 1.409045];

impl TankLoop {
    fn new(h: usize, formulation: QpFormulation) -> Self {
        let metric = Metric::<4, 2>::from_json(include_str!(
            "../crates/ctmpc-mpc/tests/data/quadruple_tank_metric.json"
        ))
        .unwrap();
        let plant = QuadrupleTank::default();
        let settings = MpcSettings {
            horizon: h,
            time_budget: None,
            verify: false,
            qp: QpSettings {
                formulation,
                ..QpSettings::default()
            },
            ..MpcSettings::default()
        };
        let mpc = CcMpc::with_geodesics(plant, metric, InputEnergy, settings).unwrap();
        let x_star = vector![14.0, 14.0, 1.688767, 1.648375];
        Self {
            mpc,
            plant,
            reference: vec![x_star; EPISODE + h + 2],
            forecast: Forecast::new(vec![SVector::<f64, 1>::new(0.1); h]).unwrap(),
            k: 0,
            x: SVector::from(TANK_START),
        }
    }

    fn step(&mut self) -> StepReport {
        if self.k == EPISODE {
            self.k = 0;
            self.x = SVector::from(TANK_START);
            self.mpc.reset();
        }
        let k = self.k;
        let (u, rep) = self
            .mpc
            .step(&StepInput::new(
                k,
                &self.x,
                &self.forecast,
                &self.reference[k..],
            ))
            .unwrap();
        self.x = self.plant.step_unchecked(&self.x, &u, &vector![0.1]);
        self.k += 1;
        rep
    }
}

fn bench_tank(c: &mut Criterion) {
    let runs = [
        (10usize, "step", QpFormulation::default()),
        (20, "step", QpFormulation::default()),
        (40, "step", QpFormulation::default()),
        (10, "step_condensed", QpFormulation::Condensed),
        (40, "step_condensed", QpFormulation::Condensed),
    ];
    for (h, kind, formulation) in runs {
        let name = format!("mpc/quadruple_tank/{kind}/N{h}");
        let mut lp = TankLoop::new(h, formulation);
        lp.step();
        c.bench_function(&name, |b| b.iter(|| lp.step()));
        let mut rec = TankLoop::new(h, formulation);
        let reports: Vec<StepReport> = (0..EPISODE).map(|_| rec.step()).collect();
        let mut times: Vec<f64> = reports.iter().map(|r| r.solve_time).collect();
        times.sort_by(f64::total_cmp);
        let statuses: Vec<Status> = reports.iter().map(|r| r.status).collect();
        eprintln!(
            "{name}: untimed episode of {EPISODE} steps: median {:.1} us, p95 {:.1} us, {} solved",
            1e6 * times[EPISODE / 2],
            1e6 * times[(EPISODE * 95) / 100],
            statuses.iter().filter(|s| **s == Status::Solved).count()
        );
        every_step_solved(&name, &statuses);
    }
}

criterion_group!(benches, bench_step, bench_tank);
criterion_main!(benches);
