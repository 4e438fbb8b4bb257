//! Streamed records (`[output] record = "stream"`, ctmpc_sim::stream): the files written
//! during the run equal those written from the whole record, the figures tallied on the
//! way equal those of the record, and the selection kept for the plots keeps every
//! series' extremes over every bucket in memory bounded independently of `T`.
#![allow(clippy::unwrap_used, clippy::expect_used)] // tests may unwrap

use std::path::{Path, PathBuf};
use std::sync::OnceLock;

use ctmpc_metric::{Metric, RiemannianMetric};
use ctmpc_model::{ForecastModel, LotkaVolterra};
use ctmpc_mpc::{Applied, Faults, Status};
use ctmpc_sim::app::{simulate_command, CommonOptions};
use ctmpc_sim::output::run_csv;
use ctmpc_sim::scenario::{ControllerKind, RecordMode};
use ctmpc_sim::stream::{StreamSink, Thinned};
use ctmpc_sim::{
    obtain_metric, Collect, Prepared, RecordSink, RunEnd, RunHeader, Scenario, SimError,
    StepRecord, Summary, TheoryCheck,
};
use nalgebra::SVector;
use proptest::prelude::*;

fn dir() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../../examples/scenarios")
}

fn lv_metric() -> &'static Metric<2, 1> {
    static METRIC: OnceLock<Metric<2, 1>> = OnceLock::new();
    METRIC.get_or_init(|| {
        let s = Scenario::load(&dir().join("lotka_volterra.toml")).unwrap();
        obtain_metric(&s, &s.lotka_volterra().unwrap()).unwrap().0
    })
}

fn prepared(file: &str, out: &Path) -> Prepared<LotkaVolterra, 2, 1, 1> {
    let mut s = Scenario::load(&dir().join(file)).unwrap();
    s.output.dir = out.to_path_buf();
    let plant = s.lotka_volterra().unwrap();
    Prepared::new(s, plant, Some(lv_metric().clone())).unwrap()
}

fn scratch(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("ctmpc-stream-{name}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).unwrap();
    d
}

/// Both sinks of one run: the whole record and the stream.
struct Tee<'a>(
    &'a mut dyn RecordSink<2, 1, 1>,
    &'a mut dyn RecordSink<2, 1, 1>,
);

impl RecordSink<2, 1, 1> for Tee<'_> {
    fn begin(&mut self, h: &RunHeader<2, 1>) -> Result<(), SimError> {
        self.0.begin(h)?;
        self.1.begin(h)
    }

    fn step(
        &mut self,
        r: StepRecord<2, 1, 1>,
        y: Option<&SVector<f64, 2>>,
        f: &[SVector<f64, 1>],
    ) -> Result<(), SimError> {
        self.0.step(r.clone(), y, f)?;
        self.1.step(r, y, f)
    }

    fn end(&mut self, e: &RunEnd<2>) -> Result<(), SimError> {
        self.0.end(e)?;
        self.1.end(e)
    }
}

/// The same run into memory and into files: the streamed CSV is byte for byte the CSV of
/// the whole record, the streamed JSON is the same document, the figures tallied during
/// the run are those of the record, and a 300-step run keeps every step for its plots.
/// The scenario has measurement faults (the record's `measured` states) and a forecast.
#[test]
fn streamed_files_equal_the_whole_record() {
    let out = scratch("tee");
    let p = prepared("faults/measurement.toml", &out);
    let mut collect = Collect::default();
    let mut stream = StreamSink::new(&out, "tee", true, true);
    let tallied = p
        .run_into(
            ControllerKind::Ccmpc,
            None,
            None,
            &mut Tee(&mut collect, &mut stream),
        )
        .unwrap();
    let run = collect.into_run().unwrap();
    let (thinned, files) = stream.into_parts().unwrap();
    assert_eq!(files, vec![out.join("tee.csv"), out.join("tee.json")]);
    assert_eq!(run.steps.len(), 300);
    assert_eq!(run.measured.len(), 300, "measurement faults record y_k");
    assert!(
        run.measured.iter().any(|y| y[0].is_nan()),
        "lost measurements"
    );

    let csv = std::fs::read_to_string(out.join("tee.csv")).unwrap();
    assert_eq!(csv, run_csv(&run));
    let streamed: serde_json::Value =
        serde_json::from_reader(std::fs::File::open(out.join("tee.json")).unwrap()).unwrap();
    assert_eq!(streamed, serde_json::to_value(&run).unwrap());
    // No spool file is left beside them.
    let mut left: Vec<_> = std::fs::read_dir(&out)
        .unwrap()
        .map(|e| e.unwrap().file_name().into_string().unwrap())
        .collect();
    left.sort();
    assert_eq!(left, ["tee.csv", "tee.json"]);

    let m = lv_metric();
    let theory = TheoryCheck::of(&run, m.beta, m.bounds(), m.alpha);
    assert_eq!(
        format!("{theory:?}"),
        format!("{:?}", tallied.theory.unwrap())
    );
    let summary = Summary {
        cost: p.realised_cost(&run),
        ..Summary::of(&run)
    };
    assert_eq!(format!("{summary:?}"), format!("{:?}", tallied.summary));
    assert!(summary.degraded_steps > 0);
    assert_eq!(tallied.end, run.end());

    // (Debug text: NaN fields compare unequal.)
    assert_eq!(
        format!("{:?}", thinned.steps),
        format!("{:?}", run.steps),
        "a short run keeps every step"
    );
    assert!(thinned.forecasts.is_empty() && thinned.measured.is_empty());
    assert_eq!(thinned.final_state, run.final_state);
    let _ = std::fs::remove_dir_all(&out);
}

/// `ctmpc simulate` with `record = "stream"`: the files and figures of a memory run except
/// the measured step times, and the plots drawn from the streamed run.
#[test]
fn simulate_streams_the_record_to_the_same_files() {
    let figures = |mode: RecordMode| {
        let out = scratch(&format!("{mode:?}"));
        let mut s = Scenario::load(&dir().join("lotka_volterra_offset.toml")).unwrap();
        s.output.dir = out.clone();
        s.output.record = mode;
        s.steps = 120;
        let opts = CommonOptions {
            quiet: true,
            ..CommonOptions::default()
        };
        let (report, results) = simulate_command(&s, None, 3, &opts).unwrap();
        let csv = std::fs::read_to_string(out.join(format!("{}_ccmpc.csv", s.name))).unwrap();
        assert!(out.join(format!("{}_ccmpc_overview.svg", s.name)).exists());
        let _ = std::fs::remove_dir_all(&out);
        (report, results, csv)
    };
    let (mem_report, mem, mem_csv) = figures(RecordMode::Memory);
    let (stream_report, stream, stream_csv) = figures(RecordMode::Stream);
    assert!(stream_report.contains("streamed"), "{stream_report}");
    assert!(!mem_report.contains("streamed"), "{mem_report}");
    // Every CSV column but the step time (column `step_time_s`) agrees.
    let without_time = |csv: &str| -> Vec<String> {
        let header: Vec<&str> = csv.lines().next().unwrap().split(',').collect();
        let t = header.iter().position(|c| *c == "step_time_s").unwrap();
        csv.lines()
            .map(|l| {
                l.split(',')
                    .enumerate()
                    .filter(|(i, _)| *i != t)
                    .map(|(_, c)| c)
                    .collect::<Vec<_>>()
                    .join(",")
            })
            .collect()
    };
    assert_eq!(without_time(&mem_csv), without_time(&stream_csv));
    // The rows of all three seeds (two of them tallied without a record in both modes).
    let (a, b) = (&mem.scenarios[0].rows[0], &stream.scenarios[0].rows[0]);
    assert_eq!(a.values.len(), 3);
    for (x, y) in a.values.iter().zip(&b.values) {
        let untimed = |s: &Summary| Summary {
            median_step_time: 0.0,
            p95_step_time: 0.0,
            ..*s
        };
        assert_eq!(untimed(&x.summary), untimed(&y.summary), "seed {}", x.seed);
    }
    assert_eq!(
        format!("{:?}", a.theory.unwrap()),
        format!("{:?}", b.theory.unwrap())
    );
}

/// A failing disk ends the run with an error naming the file (no panic), and leaves no
/// spool file.
#[test]
fn a_stream_into_a_file_path_is_an_io_error() {
    let out = scratch("blocked");
    let blocked = out.join("not-a-folder");
    std::fs::write(&blocked, "a file").unwrap();
    let p = prepared("lotka_volterra_offset.toml", &out);
    let mut sink = StreamSink::new(&blocked, "x", true, true);
    let err = p
        .run_into(ControllerKind::FeedbackFf, None, None, &mut sink)
        .unwrap_err();
    assert!(matches!(err, SimError::Io { .. }), "{err}");
    assert!(err.to_string().contains("not-a-folder"), "{err}");
    drop(sink);
    let names: Vec<_> = std::fs::read_dir(&out).unwrap().collect();
    assert_eq!(names.len(), 1);
    let _ = std::fs::remove_dir_all(&out);
}

/// A record with the plotted series given by `v` (one value per series, in
/// `ctmpc_sim::stream`'s order: x1, x2, xref1, xref2, u, nu, nu_pred, nu_det, d, e).
fn record(k: usize, v: [f64; 10], fallback: bool) -> StepRecord<2, 1, 1> {
    StepRecord {
        k,
        state: SVector::from([v[0], v[1]]),
        reference: SVector::from([v[2], v[3]]),
        input: SVector::from([v[4]]),
        reference_input: SVector::zeros(),
        disturbance: SVector::from([v[5]]),
        predicted: SVector::from([v[6]]),
        deterministic: SVector::from([v[7]]),
        price: f64::NAN,
        distance: v[8],
        error_norm: v[9],
        state_in_box: true,
        input_in_box: true,
        status: Status::Solved,
        applied: Applied::Optimal,
        fallback,
        faults: Faults::NONE,
        iterations: 1,
        kkt_residual: 0.0,
        contraction_residual: f64::NAN,
        step_time: 1e-5,
        note: None,
    }
}

/// Values of a series at step `k` from a seed: smooth, noisy, spiky, flat or with NaN.
fn value(seed: u64, s: usize, k: usize) -> f64 {
    let h = (seed
        ^ (s as u64).wrapping_mul(0x9e37_79b9_7f4a_7c15)
        ^ (k as u64).wrapping_mul(0xbf58_476d_1ce4_e5b9))
    .wrapping_mul(0x94d0_49bb_1331_11eb);
    let noise = (h >> 11) as f64 / (1u64 << 53) as f64 - 0.5;
    match (seed as usize + s) % 5 {
        0 => (0.01 * k as f64).sin(),
        1 => noise,
        2 if h.is_multiple_of(997) => 100.0,
        3 => 1.0,
        4 if h.is_multiple_of(101) => f64::NAN,
        _ => 0.5 * noise + (0.001 * k as f64).cos(),
    }
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(12))]

    /// The selection kept for the plots: bounded memory; the first and last step; every
    /// kept step as recorded; and for every bucket of `width` steps and every series, the
    /// least and the largest value over the bucket are among the kept steps (so also the
    /// extremes over the run), as is its first fallback step.
    #[test]
    fn thinning_keeps_every_buckets_extremes(seed in any::<u64>(), t in 1usize..40_000) {
        let records: Vec<_> = (0..t)
            .map(|k| record(k, std::array::from_fn(|s| value(seed, s, k)), value(seed, 99, k) > 0.45))
            .collect();
        let mut thin = Thinned::<2, 1, 1>::default();
        let mut most = 0;
        for r in &records {
            thin.push(r);
            most = most.max(thin.held());
        }
        // 2048 buckets of at most 2 S + 2 = 22 records, S = 10 series.
        prop_assert!(most <= 2048 * 22 + 2, "{most}");
        let width = thin.width();
        prop_assert!(width.is_power_of_two());
        prop_assert!(t.div_ceil(width) <= 2048);
        let kept = thin.into_steps();
        prop_assert!(kept.windows(2).all(|w| w[0].k < w[1].k));
        prop_assert_eq!(kept.first().map(|r| r.k), Some(0));
        prop_assert_eq!(kept.last().map(|r| r.k), Some(t - 1));
        for r in &kept {
            // (Debug text: NaN fields compare unequal.)
            prop_assert_eq!(format!("{r:?}"), format!("{:?}", records[r.k]));
        }
        if t <= 4096 {
            prop_assert_eq!(kept.len(), t, "up to 2 x 2048 steps, every step is kept");
        }
        let series = |r: &StepRecord<2, 1, 1>| {
            [
                r.state[0], r.state[1], r.reference[0], r.reference[1], r.input[0],
                r.disturbance[0], r.predicted[0], r.deterministic[0], r.distance, r.error_norm,
            ]
        };
        for b in 0..t.div_ceil(width) {
            let span = b * width..((b + 1) * width).min(t);
            let here: Vec<&StepRecord<2, 1, 1>> =
                kept.iter().filter(|r| span.contains(&r.k)).collect();
            for s in 0..10 {
                let all = records[span.clone()].iter().map(|r| series(r)[s]).filter(|v| !v.is_nan());
                let got = here.iter().map(|r| series(r)[s]).filter(|v| !v.is_nan());
                let (lo, hi) = all.fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), v| (a.min(v), b.max(v)));
                let (glo, ghi) = got.fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), v| (a.min(v), b.max(v)));
                prop_assert_eq!((lo, hi), (glo, ghi), "bucket {} series {}", b, s);
            }
            if let Some(f) = records[span.clone()].iter().find(|r| r.fallback) {
                prop_assert!(here.iter().any(|r| r.k == f.k), "first fallback of bucket {b}");
            }
        }
    }
}

/// The streamed JSON of a run that stopped at step 0 (no step) is a valid document.
#[test]
fn a_run_without_steps_streams_a_valid_document() {
    let out = scratch("empty");
    let mut sink = StreamSink::<2, 1, 1>::new(&out, "empty", true, true);
    let header = RunHeader {
        scenario: "s".into(),
        controller: "c".into(),
        plant: "p".into(),
        distance_measure: "d".into(),
        forecast_model: ForecastModel::Deterministic,
        horizon: 3,
        steps: 10,
        measured: true,
        input_lo: SVector::from([-1.0]),
        input_hi: SVector::from([1.0]),
        state_labels: vec!["a".into(), "b".into()],
    };
    sink.begin(&header).unwrap();
    let end = RunEnd {
        steps: 0,
        final_state: SVector::from([0.5, 1.0]),
        final_state_in_box: false,
        final_reference: SVector::from([1.0, 1.0]),
        final_distance: f64::NAN,
        outcome: ctmpc_sim::Outcome::Stopped {
            step: 0,
            message: "controller failed".into(),
        },
    };
    sink.end(&end).unwrap();
    let (run, _) = sink.into_parts().unwrap();
    assert!(run.steps.is_empty());
    let text = std::fs::read_to_string(out.join("empty.json")).unwrap();
    let back: ctmpc_sim::Run<2, 1, 1> = serde_json::from_str(&text).unwrap();
    assert!(back.steps.is_empty() && back.measured.is_empty() && back.forecasts.is_empty());
    assert_eq!(back.final_state, end.final_state);
    assert!(back.final_distance.is_nan());
    assert_eq!(back.outcome, end.outcome);
    assert_eq!(
        std::fs::read_to_string(out.join("empty.csv"))
            .unwrap()
            .lines()
            .count(),
        1
    );
    let _ = std::fs::remove_dir_all(&out);
}

/// Runs generate their reference, disturbance and price step by step (in windows of the
/// horizon): the record equals the reference, realisation and prices materialised whole,
/// on the economic CSTR (a price with noise, two seeds).
#[test]
fn generated_inputs_equal_the_materialised_ones() {
    let mut s = Scenario::load(&dir().join("cstr_economic.toml")).unwrap();
    s.steps = 150;
    let plant = s.cstr().unwrap();
    let p = Prepared::new(s, plant, None).unwrap();
    let reference = p.reference().unwrap();
    for seed in [None, Some(77)] {
        let real = p.realise(seed).unwrap();
        let prices = p.prices(seed).unwrap().unwrap();
        // (The open loop of this unstable reactor diverges after some 60 steps.)
        let r = p.run(ControllerKind::OpenLoop, seed, None).unwrap();
        let ran = r.run.steps.len();
        assert!(ran >= 50, "{ran}");
        for (k, st) in r.run.steps.iter().enumerate() {
            assert_eq!(st.reference, reference.states[k], "k {k}");
            assert_eq!(st.reference_input, reference.inputs[k], "k {k}");
            assert_eq!(st.disturbance, real.actual[k], "k {k}");
            assert_eq!(st.deterministic, real.deterministic[k], "k {k}");
            assert_eq!(st.price, prices.actual[k][0], "k {k}");
            // The forecast: the measurement, then the deterministic part.
            let f = r.run.forecast_at(k).unwrap();
            assert_eq!(f[0], real.actual[k]);
            for (i, v) in f.iter().enumerate().skip(1) {
                assert_eq!(*v, real.deterministic[k + i], "k {k} i {i}");
            }
        }
        assert_eq!(r.run.final_reference, reference.states[ran]);
    }
}
