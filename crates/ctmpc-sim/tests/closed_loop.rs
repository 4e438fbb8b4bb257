//! The closed loop end to end on the paper's Lotka-Volterra case (short T), the runner's
//! record against independent recomputation, controller failures, and plot files.
#![allow(clippy::unwrap_used, clippy::expect_used)] // tests may unwrap

use std::path::{Path, PathBuf};
use std::sync::OnceLock;

use ctmpc_metric::Metric;
use ctmpc_model::{
    Channel, Disturbance, Forecast, ForecastModel, LotkaVolterra, Plant, Realisation, Signal,
    Trajectory,
};
use ctmpc_mpc::{Applied, MpcError, Status, StepReport};
use ctmpc_sim::plot::{write_plots, PlotOptions};
use ctmpc_sim::scenario::ControllerKind;
use ctmpc_sim::{
    obtain_metric, simulate, Controller, Euclidean, OpenLoop, Outcome, Prepared, RunSetup,
    Scenario, SimError, StepInput, Summary, TheoryCheck,
};
use nalgebra::{vector, SMatrix, SVector};

fn scenario(file: &str, steps: usize) -> Scenario {
    let dir = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../examples/scenarios");
    let mut s = Scenario::load(&dir.join(file)).unwrap();
    s.steps = steps;
    s
}

/// The paper's metric, synthesised once per test binary (about a second).
fn metric() -> &'static Metric<2, 1> {
    static METRIC: OnceLock<Metric<2, 1>> = OnceLock::new();
    METRIC.get_or_init(|| {
        let s = scenario("lotka_volterra.toml", 1);
        obtain_metric(&s, &s.lotka_volterra().unwrap()).unwrap().0
    })
}

fn prepared(file: &str, steps: usize) -> Prepared<LotkaVolterra, 2, 1, 1> {
    let s = scenario(file, steps);
    let plant = s.lotka_volterra().unwrap();
    Prepared::new(s, plant, Some(metric().clone())).unwrap()
}

#[test]
fn ccmpc_tracks_from_the_offset_start() {
    let p = prepared("lotka_volterra_offset.toml", 60);
    let r = p.run(ControllerKind::Ccmpc, None, None).unwrap();
    let s = &r.summary;
    assert!(r.run.completed(), "{:?}", r.run.outcome);
    assert_eq!(s.steps, 60);
    // Tracking: from |x_0 - x*_0| = 0.56 to below 1e-3 in 60 steps.
    let e0 = r.run.steps[0].error_norm;
    assert!(
        (e0 - (0.41f64.powi(2) + 0.39f64.powi(2)).sqrt()).abs() < 1e-12,
        "{e0}"
    );
    assert!(s.final_error < 1e-3, "final error {}", s.final_error);
    // The Riemannian distance decays at least as fast as the bound (1-beta)^{k/2} d_0
    // (eq. cc_predH at i = 0 uses the exact measurement, so it holds with wrong forecasts).
    let d = r.run.distances();
    assert!(d[60] < 0.01 * d[0], "d_0 = {}, d_T = {}", d[0], d[60]);
    let t = r.theory.unwrap();
    assert_eq!(t.distance_violations, 0, "{}", t.report());
    assert_eq!(t.euclidean_violations, 0, "{}", t.report());
    assert!(t.distance_bound_ratio <= 1.0 + 1e-6, "{}", t.report());
    // Inputs within U = [-1, 1], recomputed from the record.
    assert!(s.inputs_in_box);
    assert!(r.run.steps.iter().all(|st| st.input[0].abs() <= 1.0));
}

#[test]
fn ccmpc_uses_less_input_energy_than_feedforward_compensation() {
    let p = prepared("lotka_volterra_offset.toml", 60);
    let cc = p.run(ControllerKind::Ccmpc, None, None).unwrap().summary;
    let ff = p
        .run(ControllerKind::FeedbackFf, None, None)
        .unwrap()
        .summary;
    assert!(
        cc.input_energy < ff.input_energy,
        "CCMPC {} vs feedback + feedforward {}",
        cc.input_energy,
        ff.input_energy
    );
    // Both converge; the economic controller converges more slowly (it trades tracking
    // speed for input energy inside the contraction constraint).
    assert!(cc.final_error < 1e-3 && ff.final_error < 1e-3);
}

#[test]
fn on_the_reference_ccmpc_is_feedforward() {
    // Why CCMPC cannot save input on the reference: with d_0 = 0 the constraint
    // d(x_1, x*_1) <= sqrt(1 - beta) d_0 forces x_1 = x*_1, i.e. u_0 = -nu_k (B_u = B_nu),
    // exactly the feedforward compensation. The input energies are equal.
    let p = prepared("lotka_volterra.toml", 40);
    let cc = p.run(ControllerKind::Ccmpc, None, None).unwrap();
    let ff = p.run(ControllerKind::FeedbackFf, None, None).unwrap();
    for (a, b) in cc.run.steps.iter().zip(&ff.run.steps) {
        assert!((a.input[0] + a.disturbance[0]).abs() < 1e-9, "k = {}", a.k);
        assert!((a.input[0] - b.input[0]).abs() < 1e-9, "k = {}", a.k);
    }
    assert!(cc.summary.final_error < 1e-12);
}

#[test]
fn record_matches_an_independent_recomputation() {
    let p = prepared("lotka_volterra_offset.toml", 30);
    let r = p.run(ControllerKind::FeedbackFf, Some(11), None).unwrap();
    let real = p.realise(Some(11)).unwrap();
    let reference = p.reference().unwrap();
    let plant = LotkaVolterra::default();
    let run = &r.run;
    for (k, st) in run.steps.iter().enumerate() {
        assert_eq!(st.k, k);
        assert_eq!(st.disturbance, real.actual[k]);
        assert_eq!(st.reference, reference.states[k]);
        // The forecast: element 0 is the exact measurement, then the deterministic part.
        let f = run.forecast_at(k).unwrap();
        assert_eq!(f[0], real.actual[k]);
        assert_eq!(st.error_norm, (st.state - st.reference).norm());
        // Dynamics, recomputed by the model itself.
        let next = plant.step(&st.state, &st.input, &st.disturbance).unwrap();
        let recorded = run.steps.get(k + 1).map_or(run.final_state, |n| n.state);
        assert_eq!(next, recorded, "step {k}");
        // The Riemannian distance lies between sqrt(m_lo)|dx| and sqrt(m_hi)|dx|.
        let b = ctmpc_metric::RiemannianMetric::bounds(metric());
        let e = st.error_norm;
        assert!(
            st.distance >= b.m_lo.sqrt() * e * (1.0 - 1e-6) - 1e-12,
            "k = {k}"
        );
        assert!(
            st.distance <= b.m_hi.sqrt() * e * (1.0 + 1e-6) + 1e-12,
            "k = {k}"
        );
    }
    // The summary columns, by hand.
    let s = Summary::of(run);
    let tracking: f64 = run.steps.iter().map(|st| st.error_norm).sum();
    let energy: f64 = run.steps.iter().map(|st| st.input[0] * st.input[0]).sum();
    assert!((s.tracking - tracking).abs() < 1e-12);
    assert!((s.input_energy - energy).abs() < 1e-12);
}

/// A small deterministic setup for runner tests: the LV plant, a constant disturbance.
struct Small {
    plant: LotkaVolterra,
    reference: Trajectory<2, 1, 1>,
    realisation: Realisation<1>,
}

fn small(steps: usize, h: usize, nu: f64) -> Small {
    let plant = LotkaVolterra::default();
    let reference = Trajectory::generate(
        &plant,
        &vector![0.99, 0.99],
        steps + h,
        |_| SVector::zeros(),
        |_| SVector::zeros(),
        true,
    )
    .unwrap();
    let realisation = Disturbance {
        channels: vec![Channel {
            signal: Signal::Ramp {
                start: 0,
                initial: nu,
                slope: 0.001,
            },
            noise_std: 0.0,
        }],
        seed: 0,
    }
    .realise::<1>(steps + h)
    .unwrap();
    Small {
        plant,
        reference,
        realisation,
    }
}

impl Small {
    fn setup(&self, steps: usize, model: ForecastModel) -> RunSetup<'_, LotkaVolterra, 2, 1, 1> {
        RunSetup {
            scenario: "small",
            plant: &self.plant,
            x0: vector![1.2, 0.8],
            steps,
            reference: &self.reference,
            realisation: &self.realisation,
            forecast_model: model,
            prices: None,
            injection: Default::default(),
        }
    }
}

/// A controller that fails at step `at` (an error without a fallback input, or a
/// fallback step whose cause is an error); otherwise it applies `-nu_k` and checks what it
/// is given.
struct Failing {
    at: usize,
    fallback: Option<f64>,
    horizon: usize,
    cause: Option<MpcError>,
}

fn exploded() -> MpcError {
    MpcError::NonFinite {
        what: "solver exploded",
        index: 0,
        component: 0,
        value: f64::NAN,
    }
}

fn report(k: usize, status: Status, applied: Applied) -> StepReport {
    StepReport::new(k, status, applied)
}

impl Controller<2, 1, 1> for Failing {
    fn name(&self) -> &str {
        "failing"
    }
    fn horizon(&self) -> usize {
        self.horizon
    }
    fn reset(&mut self) {}
    fn step(
        &mut self,
        input: &StepInput<'_, 2, 1, 1>,
    ) -> Result<(SVector<f64, 1>, StepReport), MpcError> {
        assert_eq!(input.forecast.horizon(), self.horizon);
        assert_eq!(input.reference.len(), self.horizon + 1);
        assert_eq!(input.reference_inputs.len(), self.horizon);
        self.cause = None;
        if input.k == self.at {
            return match self.fallback {
                None => Err(exploded()),
                Some(u) => {
                    self.cause = Some(exploded());
                    Ok((
                        SVector::<f64, 1>::new(u),
                        report(input.k, Status::OracleFailed, Applied::Fallback),
                    ))
                }
            };
        }
        Ok((
            -input.measurement()?,
            report(input.k, Status::NoProblem, Applied::Feedback),
        ))
    }
    fn fallback_cause(&self) -> Option<&MpcError> {
        self.cause.as_ref()
    }
}

#[test]
fn controller_failure_without_fallback_stops_the_run() {
    let sm = small(20, 3, 0.05);
    let mut c = Failing {
        at: 7,
        fallback: None,
        horizon: 3,
        cause: None,
    };
    let run = simulate(
        &sm.setup(20, ForecastModel::Deterministic),
        &mut c,
        &mut Euclidean,
        None,
    )
    .unwrap();
    assert_eq!(run.steps.len(), 7);
    match &run.outcome {
        Outcome::Stopped { step, message } => {
            assert_eq!(*step, 7);
            assert!(message.contains("failing") && message.contains("solver exploded"));
        }
        other => panic!("{other:?}"),
    }
    assert!(!Summary::of(&run).completed);
}

#[test]
fn controller_failure_with_fallback_continues() {
    let sm = small(20, 2, 0.05);
    let mut c = Failing {
        at: 4,
        fallback: Some(0.25),
        horizon: 2,
        cause: None,
    };
    let run = simulate(
        &sm.setup(20, ForecastModel::HoldLast),
        &mut c,
        &mut Euclidean,
        None,
    )
    .unwrap();
    assert!(run.completed());
    let st = &run.steps[4];
    assert!(st.fallback);
    assert_eq!(st.input[0], 0.25);
    assert!(st.note.as_deref().unwrap_or("").contains("solver exploded"));
    let s = Summary::of(&run);
    assert!((s.fallback_share - 1.0 / 20.0).abs() < 1e-15);
    // Hold-last forecast: every element is the measurement, and the one-step prediction
    // recorded at k + 1 is nu_k.
    for k in 0..20 {
        let f = run.forecast_at(k).unwrap();
        assert!(f.iter().all(|v| *v == sm.realisation.actual[k]));
        if k > 0 {
            assert_eq!(run.steps[k].predicted, sm.realisation.actual[k - 1]);
        }
    }
}

#[test]
fn l2_ratio_is_tracking_over_forecast_error() {
    let sm = small(10, 2, 0.05);
    let run = simulate(
        &sm.setup(10, ForecastModel::HoldLast),
        &mut OpenLoop,
        &mut Euclidean,
        None,
    )
    .unwrap();
    let bounds = ctmpc_metric::MetricBounds {
        m_lo: 1.0,
        m_hi: 4.0,
    };
    let t = TheoryCheck::of(&run, 0.1, bounds, Some(2.0));
    // Hold-last forecasts of a ramp with slope 0.001 are wrong by 0.001 at each k >= 1.
    assert!(
        (t.forecast_error_sum - 9.0 * 0.001).abs() < 1e-12,
        "{}",
        t.forecast_error_sum
    );
    let tracking: f64 = run.steps.iter().map(|s| s.error_norm).sum();
    assert!((t.l2_ratio - tracking / t.forecast_error_sum).abs() < 1e-9);
    assert_eq!(t.overshoot, 2.0);
}

#[test]
fn short_inputs_are_errors() {
    let sm = small(10, 2, 0.0);
    // The reference covers 12 steps; a run of 11 with H = 2 needs 14 states.
    let err = simulate(
        &sm.setup(11, ForecastModel::Deterministic),
        &mut Failing {
            at: usize::MAX,
            fallback: None,
            horizon: 2,
            cause: None,
        },
        &mut Euclidean,
        None,
    )
    .unwrap_err();
    assert!(
        matches!(err, SimError::TooShort { needed: 14, .. }),
        "{err}"
    );
    let err = simulate(
        &sm.setup(0, ForecastModel::Deterministic),
        &mut OpenLoop,
        &mut Euclidean,
        None,
    )
    .unwrap_err();
    assert!(matches!(err, SimError::Invalid { .. }), "{err}");
    // A forecast shorter than a controller's horizon is the model layer's TooShort.
    let f = Forecast::<1>::new(vec![SVector::zeros()]).unwrap();
    assert!(f.require(5).is_err());
}

#[test]
fn divergence_stops_the_run_with_a_message() {
    // The discrete Lotka-Volterra orbits spiral outwards: in open loop from (1.4, 0.6)
    // under the paper's disturbance the state overflows; the run stops with the plant's
    // message and keeps the record up to there (the metric is only used for distances,
    // which fail with a note once the state leaves the certified box).
    let p = prepared("lotka_volterra_offset.toml", 300);
    let r = p.run(ControllerKind::OpenLoop, None, None).unwrap();
    match &r.run.outcome {
        Outcome::Stopped { step, message } => {
            assert!(message.contains("plant step"), "{message}");
            assert_eq!(r.run.steps.len(), step + 1);
        }
        other => panic!("expected divergence, got {other:?}"),
    }
    assert!(!r.summary.states_in_box);
    let last = r.run.steps.last().unwrap();
    assert!(last.distance.is_nan());
    assert!(last.note.as_deref().unwrap_or("").contains("distance"));
    // NaN and infinite values survive the JSON record as null.
    let json = serde_json::to_string(&r.run).unwrap();
    let back: ctmpc_sim::Run<2, 1, 1> = serde_json::from_str(&json).unwrap();
    assert!(back.steps.last().unwrap().distance.is_nan());
    assert_eq!(back.outcome, r.run.outcome);
}

fn temp_dir(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("ctmpc-sim-plots-{name}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    d
}

#[test]
fn plot_files_are_produced_and_non_empty() {
    let p = prepared("lotka_volterra_offset.toml", 40);
    let r = p.run(ControllerKind::FeedbackFf, None, None).unwrap();
    let dir = temp_dir("lv");
    let files = write_plots(
        &r.run,
        &PlotOptions {
            dir: dir.clone(),
            prefix: "lv".into(),
            svg: true,
            png: true,
            beta: Some(0.1),
            size: (640, 360),
        },
    )
    .unwrap();
    assert_eq!(files.len(), 10);
    for name in ["states", "input", "disturbance", "distance", "overview"] {
        let png = std::fs::read(dir.join(format!("lv_{name}.png"))).unwrap();
        assert!(png.len() > 5_000, "{name}.png has {} bytes", png.len());
        assert_eq!(&png[..8], b"\x89PNG\r\n\x1a\n");
        let svg = std::fs::read_to_string(dir.join(format!("lv_{name}.svg"))).unwrap();
        assert!(svg.starts_with("<svg"), "{name}.svg");
        assert!(svg.contains("step k"), "{name}.svg has no axis label");
    }
    let svg = std::fs::read_to_string(dir.join("lv_distance.svg")).unwrap();
    assert!(svg.contains("bound (1-beta)^(k/2) d_0"), "no bound legend");
    let svg = std::fs::read_to_string(dir.join("lv_states.svg")).unwrap();
    assert!(svg.contains("reference x*_k") && svg.contains("x1 (predator)"));
    // Text is rendered into the PNG: a plot with text has many more distinct dark pixels
    // than the same size without; checked indirectly by file size above and here by a
    // second render being byte-identical (deterministic output).
    let again = write_plots(
        &r.run,
        &PlotOptions {
            dir: dir.join("again"),
            prefix: "lv".into(),
            svg: false,
            png: true,
            beta: Some(0.1),
            size: (640, 360),
        },
    )
    .unwrap();
    assert_eq!(again.len(), 5);
    assert_eq!(
        std::fs::read(dir.join("lv_input.png")).unwrap(),
        std::fs::read(dir.join("again/lv_input.png")).unwrap()
    );
}

#[test]
fn csv_and_json_of_a_run() {
    let p = prepared("lotka_volterra.toml", 15);
    let r = p.run(ControllerKind::OpenLoop, None, None).unwrap();
    let dir = temp_dir("csv");
    let files = ctmpc_sim::output::write_run(&r.run, &dir, "lv", true, true).unwrap();
    assert_eq!(files.len(), 2);
    let csv = std::fs::read_to_string(dir.join("lv.csv")).unwrap();
    let lines: Vec<&str> = csv.lines().collect();
    assert_eq!(lines.len(), 16);
    let header: Vec<&str> = lines[0].split(',').collect();
    let cols = header.len();
    assert!(lines.iter().all(|l| l.split(',').count() == cols));
    let x1 = header.iter().position(|h| *h == "x1").unwrap();
    let v: f64 = lines[5].split(',').nth(x1).unwrap().parse().unwrap();
    assert_eq!(v, r.run.steps[4].state[0]);
    let json = std::fs::read_to_string(dir.join("lv.json")).unwrap();
    let back: ctmpc_sim::Run<2, 1, 1> = serde_json::from_str(&json).unwrap();
    assert_eq!(back.steps.len(), 15);
    assert_eq!(back.steps[3].state, r.run.steps[3].state);
}

/// The contracting feedback with feedforward, written out here independently of the MPC
/// layer (the geodesic layer's integrated feedback, eq. pre ctl int, at a least-squares
/// feedforward computed with nalgebra's Cholesky), for the agreement test below.
struct IndependentFeedback {
    plant: LotkaVolterra,
    metric: Metric<2, 1>,
    feedback: ctmpc_geodesic::ContractingFeedback<2, 1>,
}

impl Controller<2, 1, 1> for IndependentFeedback {
    fn name(&self) -> &str {
        "independent"
    }
    fn horizon(&self) -> usize {
        1
    }
    fn reset(&mut self) {
        self.feedback.reset();
    }
    fn step(
        &mut self,
        input: &StepInput<'_, 2, 1, 1>,
    ) -> Result<(SVector<f64, 1>, StepReport), MpcError> {
        let (xs, xs_next) = (input.reference[0], input.reference[1]);
        let nu = input.forecast.as_slice()[0];
        let bu: SMatrix<f64, 2, 1> = self.plant.input_matrix(&xs);
        let residual = xs_next - self.plant.step_unchecked(&xs, &SVector::zeros(), &nu);
        let u_star = (bu.transpose() * bu)
            .cholesky()
            .unwrap()
            .solve(&(bu.transpose() * residual));
        let ub = self.plant.input_box();
        let (u, _) = self
            .feedback
            .control(&self.metric, &xs, input.x, &u_star, Some(&ub))?;
        Ok((u, report(input.k, Status::NoProblem, Applied::Feedback)))
    }
}

#[test]
fn the_feedback_baseline_agrees_with_an_independent_implementation() {
    // The scenario's feedback_ff (the MPC layer's FeedbackController) against the same
    // law written out above: same inputs to round-off.
    let p = prepared("lotka_volterra_offset.toml", 40);
    let theirs = p.run(ControllerKind::FeedbackFf, Some(5), None).unwrap();
    let real = p.realise(Some(5)).unwrap();
    let mut ours = IndependentFeedback {
        plant: p.plant,
        metric: metric().clone(),
        feedback: ctmpc_geodesic::ContractingFeedback::new(
            ctmpc_geodesic::GeodesicSettings::default(),
        )
        .unwrap(),
    };
    let reference = p.reference().unwrap();
    let setup = RunSetup {
        scenario: "same",
        plant: &p.plant,
        x0: p.x0,
        steps: 40,
        reference: &reference,
        realisation: &real,
        forecast_model: ForecastModel::Deterministic,
        prices: None,
        injection: Default::default(),
    };
    let run = simulate(&setup, &mut ours, &mut Euclidean, None).unwrap();
    assert!(run.completed() && theirs.run.completed());
    for (a, b) in run.steps.iter().zip(&theirs.run.steps) {
        assert!(
            (a.input[0] - b.input[0]).abs() < 1e-10,
            "k = {}: {} vs {}",
            a.k,
            a.input[0],
            b.input[0]
        );
    }
}

/// `compare` writes `summary.json` from the same data as its tables: every run's values
/// (whose mean is the row's), the theory checks, the proof status, the plant's dimensions
/// and the command line; the results page is rendered from the file's data.
#[test]
fn summary_json_holds_the_data_of_the_tables() {
    use ctmpc_sim::app::{compare_command, CommonOptions};
    use ctmpc_sim::ResultsFile;
    let dir = temp_dir("summary");
    std::fs::create_dir_all(&dir).unwrap();
    let metric_file = dir.join("lv_metric.json");
    std::fs::write(&metric_file, metric().to_json().unwrap()).unwrap();
    let opts = CommonOptions {
        out: Some(dir.clone()),
        steps: Some(25),
        metric: Some(metric_file),
        quiet: true,
        command: "ctmpc compare (test)".into(),
        ..CommonOptions::default()
    };
    let mut s = scenario("lotka_volterra_offset.toml", 25);
    s.output.dir = dir.clone();
    s.output.svg = false;
    s.output.png = false;
    s.metric.file = opts.metric.clone();
    let kinds = [ControllerKind::Ccmpc, ControllerKind::FeedbackFf];
    let page = dir.join("results.md");
    let (report, data) = compare_command(&[s.clone()], &kinds, 3, &opts, Some(&page)).unwrap();
    let text = std::fs::read_to_string(dir.join("summary.json")).unwrap();
    let back: ResultsFile = serde_json::from_str(&text).unwrap();
    assert_eq!(back.command, "ctmpc compare (test)");
    assert_eq!(back.seeds, 3);
    let sc = &back.scenarios[0];
    assert_eq!(
        (sc.plant.states, sc.plant.inputs, sc.plant.exogenous),
        (2, 1, 1)
    );
    let m = sc.metric.as_ref().unwrap();
    assert!(m.proven && m.proven_margin.unwrap() > 0.0);
    assert_eq!(sc.rows.len(), 2);
    for row in &sc.rows {
        assert_eq!(row.values.len(), 3);
        assert_eq!(row.values[0].seed, s.disturbance.seed);
        let mean = row.values.iter().map(|v| v.summary.tracking).sum::<f64>() / 3.0;
        assert!(
            (mean - row.tracking.mean).abs() <= 1e-12 * mean.abs(),
            "{row:?}"
        );
        assert!(row.theory.is_some());
    }
    // One run of the file against a fresh run of the same seed.
    let p = prepared("lotka_volterra_offset.toml", 25);
    let again = p
        .run(ControllerKind::Ccmpc, Some(s.disturbance.seed + 1), None)
        .unwrap();
    assert_eq!(
        sc.rows[0].values[1].summary.tracking,
        again.summary.tracking
    );
    // The printed table and the page come from the data.
    assert!(report.contains(&back.text_table()), "{report}");
    let md = std::fs::read_to_string(&page).unwrap();
    assert_eq!(md, back.markdown(s.disturbance.seed));
    assert_eq!(back.text_table(), data.text_table());
}

/// `Tracking` (the few-line experiment of examples/own_plant.rs) is the runner with an
/// unforced reference: the same record as a setup built by hand.
#[test]
fn tracking_equals_a_hand_built_run() {
    use ctmpc_mpc::{FeedbackController, FeedbackOptions, GeodesicOracle};
    use ctmpc_sim::{GeodesicDistance, Tracking};
    let plant = LotkaVolterra::default();
    let feedback = || {
        FeedbackController::new(
            plant,
            metric().clone(),
            GeodesicOracle::new(Default::default()).unwrap(),
            FeedbackOptions::default(),
        )
        .unwrap()
    };
    let disturbance = Disturbance::paper(3);
    let experiment = Tracking {
        plant: &plant,
        x0: vector![1.3, 0.8],
        x_star0: vector![0.99, 0.99],
        steps: 30,
        disturbance: &disturbance,
        forecast_model: ForecastModel::Deterministic,
    };
    let tracked = experiment.run(&mut feedback(), metric()).unwrap();
    let reference = Trajectory::generate(
        &plant,
        &vector![0.99, 0.99],
        31,
        |_| SVector::zeros(),
        |_| SVector::zeros(),
        true,
    )
    .unwrap();
    let realisation = disturbance.realise::<1>(31).unwrap();
    let setup = RunSetup {
        scenario: "tracking",
        plant: &plant,
        x0: vector![1.3, 0.8],
        steps: 30,
        reference: &reference,
        realisation: &realisation,
        forecast_model: ForecastModel::Deterministic,
        prices: None,
        injection: Default::default(),
    };
    let mut distance = GeodesicDistance::new(metric().clone(), Default::default()).unwrap();
    let by_hand = simulate(&setup, &mut feedback(), &mut distance, None).unwrap();
    assert!(tracked.run.completed());
    for (a, b) in tracked.run.steps.iter().zip(&by_hand.steps) {
        assert_eq!(a.state, b.state);
        assert_eq!(a.input, b.input);
        assert_eq!(a.reference, b.reference);
    }
    assert_eq!(
        tracked.theory.distance_violations,
        0,
        "{}",
        tracked.theory.report()
    );
    // As JSON: the cost column is NaN (null) until a scenario's cost computes it.
    assert_eq!(
        serde_json::to_string(&tracked.summary).unwrap(),
        serde_json::to_string(&Summary::of(&tracked.run)).unwrap()
    );
}

/// A run that stops at step 0 does not report checks it never made, and a run stopped by
/// a state outside the box says so.
#[test]
fn stopped_runs_report_what_was_not_checked() {
    let sm = small(10, 2, 0.05);
    let mut c = Failing {
        at: 0,
        fallback: None,
        horizon: 2,
        cause: None,
    };
    let run = simulate(
        &sm.setup(10, ForecastModel::Deterministic),
        &mut c,
        &mut Euclidean,
        None,
    )
    .unwrap();
    assert!(run.steps.is_empty());
    let bounds = ctmpc_metric::MetricBounds {
        m_lo: 1.0,
        m_hi: 1.0,
    };
    let t = TheoryCheck::of(&run, 0.1, bounds, None);
    assert_eq!(t.checked_steps, 0);
    let report = t.report();
    assert!(
        report.contains("not checked") && !report.contains("exact start"),
        "{report}"
    );
    assert!(report.contains("n/a (no steps)"), "{report}");
    let s = Summary::of(&run);
    assert!(s.tracking.is_sign_positive() && s.tracking == 0.0);
    assert!(!report.contains("-0.0000"), "{report}");
    // The divergence run of the paper's offset start: the state that stopped it is outside
    // the box, and the summary says so even though every recorded state was inside.
    let p = prepared("lotka_volterra_offset.toml", 300);
    let r = p.run(ControllerKind::OpenLoop, None, None).unwrap();
    assert!(!r.run.completed());
    assert!(!r.run.final_state_in_box);
    assert!(!r.summary.states_in_box);
}

/// A diverged run (open loop from the paper's start: states grow to ~1e300 before they
/// overflow) is plotted, alone and in the comparison, without a panic in the axis code.
#[test]
fn diverged_runs_are_plotted() {
    let p = prepared("lotka_volterra.toml", 300);
    let open = p.run(ControllerKind::OpenLoop, None, None).unwrap();
    assert!(!open.run.completed());
    let fb = p.run(ControllerKind::FeedbackFf, None, None).unwrap();
    let dir = temp_dir("diverged");
    let opts = PlotOptions {
        dir: dir.clone(),
        prefix: "diverged".into(),
        svg: true,
        png: false,
        beta: Some(0.1),
        size: (640, 360),
    };
    let files = write_plots(&open.run, &opts).unwrap();
    assert_eq!(files.len(), 5);
    for f in &files {
        assert!(
            std::fs::metadata(f).unwrap().len() > 1000,
            "{}",
            f.display()
        );
    }
    ctmpc_sim::plot::write_comparison(&[&open.run, &fb.run], &opts).unwrap();
}

/// A controller that misbehaves on purpose: inputs outside `U` at every third step, a NaN
/// input at step 7 (the plant's step then fails and stops the run).
struct Misbehaving;

impl Controller<2, 1, 1> for Misbehaving {
    fn name(&self) -> &str {
        "misbehaving"
    }
    fn horizon(&self) -> usize {
        1
    }
    fn reset(&mut self) {}
    fn step(
        &mut self,
        input: &StepInput<'_, 2, 1, 1>,
    ) -> Result<(SVector<f64, 1>, StepReport), MpcError> {
        let u = match input.k {
            7 => f64::NAN,
            k if k % 3 == 0 => 5.0,
            _ => 0.1,
        };
        Ok((
            vector![u],
            report(input.k, Status::NoProblem, Applied::Feedback),
        ))
    }
}

/// The robustness counts of item 8 see what a controller does wrong: steps with `u`
/// outside `U` and non-finite recorded values.
#[test]
fn summaries_count_inputs_outside_u_and_non_finite_values() {
    let small = small(20, 1, 0.0);
    let run = simulate(
        &small.setup(20, ForecastModel::Deterministic),
        &mut Misbehaving,
        &mut Euclidean,
        None,
    )
    .unwrap();
    assert!(!run.completed(), "the NaN input must stop the plant");
    assert_eq!(run.steps.len(), 8, "steps 0..=7 recorded");
    let s = Summary::of(&run);
    assert_eq!(s.inputs_outside_box, 4, "k = 0, 3, 6 (outside) and 7 (NaN)");
    assert_eq!(s.nonfinite_values, 1);
    assert!(!s.inputs_in_box);
}
