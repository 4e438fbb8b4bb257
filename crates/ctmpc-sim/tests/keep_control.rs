//! Keeping control end to end (docs/design.md, "Keeping control"): the fault scenarios of
//! examples/scenarios/faults/ run to `T` with every degraded step recorded and counted,
//! `controller.strict` stops where the policy keeps control, and the theory checks skip
//! exactly the steps whose faults break the theory's assumptions.
#![allow(clippy::unwrap_used, clippy::expect_used)] // tests may unwrap

use std::path::Path;
use std::sync::OnceLock;

use ctmpc_metric::Metric;
use ctmpc_model::LotkaVolterra;
use ctmpc_mpc::{Applied, Fault};
use ctmpc_sim::scenario::ControllerKind;
use ctmpc_sim::{obtain_metric, Prepared, RunResult, Scenario, Summary};

fn dir() -> std::path::PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../../examples/scenarios")
}

fn lv_metric() -> &'static Metric<2, 1> {
    static METRIC: OnceLock<Metric<2, 1>> = OnceLock::new();
    METRIC.get_or_init(|| {
        let s = Scenario::load(&dir().join("lotka_volterra.toml")).unwrap();
        obtain_metric(&s, &s.lotka_volterra().unwrap()).unwrap().0
    })
}

fn prepared(file: &str, edit: impl FnOnce(&mut Scenario)) -> Prepared<LotkaVolterra, 2, 1, 1> {
    let mut s = Scenario::load(&dir().join(file)).unwrap();
    edit(&mut s);
    let plant = s.lotka_volterra().unwrap();
    Prepared::new(s, plant, Some(lv_metric().clone())).unwrap()
}

/// What every kept run must satisfy: all `T` steps, inputs finite and in `U`, the
/// summary's counts equal to a recount of the record.
fn check_kept(r: &RunResult<2, 1, 1>) {
    let run = &r.run;
    assert!(run.completed(), "{:?}", run.outcome);
    assert!(run
        .steps
        .iter()
        .all(|s| s.input[0].is_finite() && s.input_in_box));
    let s = &r.summary;
    assert_eq!(s.steps, run.steps.len());
    assert_eq!(
        s.degraded_steps,
        run.steps.iter().filter(|x| !x.faults.is_empty()).count()
    );
    for f in Fault::ALL {
        let n = run.steps.iter().filter(|x| x.faults.contains(f)).count();
        assert_eq!(s.faults.get(f), n, "{f}");
    }
    let t = r.theory.as_ref().unwrap();
    let breaking = run
        .steps
        .iter()
        .filter(|x| x.faults.breaks_theory())
        .count();
    assert_eq!(t.skipped_steps, breaking);
}

/// Lost measurements hold the last good input (the previous step's applied input); the
/// other steps see `x_k` plus noise of about the asked-for spread; nothing is checked
/// against the theory (a noisy measurement breaks its assumptions).
#[test]
fn lost_measurements_hold_the_last_input() {
    let p = prepared("faults/measurement.toml", |_| {});
    let r = p.run(ControllerKind::Ccmpc, None, None).unwrap();
    check_kept(&r);
    let steps = &r.run.steps;
    assert_eq!(
        r.run.measured.len(),
        steps.len(),
        "the measurements are recorded"
    );
    let measured = |k: usize| r.run.measured_at(k).unwrap();
    let lost: Vec<usize> = (0..steps.len())
        .filter(|&k| measured(k)[0].is_nan())
        .collect();
    assert!(
        (5..=30).contains(&lost.len()),
        "5 % of 300 steps: {}",
        lost.len()
    );
    for &k in &lost {
        let s = &steps[k];
        assert_eq!(s.applied, Applied::Held, "k {k}");
        assert!(s.faults.contains(Fault::Measurement));
        if k > 0 {
            assert_eq!(s.input, steps[k - 1].input, "k {k}: the last input held");
        }
    }
    let noise: Vec<f64> = (0..steps.len())
        .filter(|&k| measured(k)[0].is_finite())
        .map(|k| measured(k)[0] - steps[k].state[0])
        .collect();
    let std = (noise.iter().map(|e| e * e).sum::<f64>() / noise.len() as f64).sqrt();
    assert!((std - 0.005).abs() < 0.001, "noise std {std}");
    let t = r.theory.unwrap();
    assert_eq!((t.checked_steps, t.skipped_steps), (0, 300));
    let line = p.injection(None).unwrap().describe().unwrap();
    assert!(
        line.contains("[0.005, 0.005]") && line.contains("5% of measurements lost"),
        "{line}"
    );
}

/// A scaled, biased and now and then lost forecast: the controller gets exactly the
/// corrupted values (recomputed here from the deterministic part), lost forecasts hold
/// the measurement, and the paper's bounds hold at every step (forecast errors enter
/// only the L2 gain), with none skipped.
#[test]
fn corrupted_forecasts_keep_the_bounds() {
    let p = prepared("faults/forecast.toml", |_| {});
    let r = p.run(ControllerKind::Ccmpc, None, None).unwrap();
    check_kept(&r);
    let realisation = p.realise(None).unwrap();
    let h = r.run.horizon;
    let (mut lost, mut clamped) = (0, 0);
    for (k, s) in r.run.steps.iter().enumerate() {
        let f = r.run.forecast_at(k).unwrap();
        assert_eq!(
            f[0], realisation.actual[k],
            "element 0 is the exact measurement"
        );
        let held = (1..h).all(|i| f[i] == f[0]);
        let corrupted = (1..h)
            .all(|i| (f[i][0] - (3.0 * realisation.deterministic[k + i][0] + 0.25)).abs() < 1e-15);
        assert!(held || corrupted, "k {k}: {f:?}");
        if held && !corrupted {
            lost += 1;
            assert!(s.faults.contains(Fault::Forecast), "k {k}");
        }
        if corrupted && f.iter().any(|v| v[0].abs() > 0.5) {
            clamped += 1;
            assert!(s.faults.contains(Fault::Forecast), "k {k}: clamped into V");
        }
    }
    assert!((40..=80).contains(&lost), "20 % of 300: {lost}");
    assert!(clamped > 0, "scale 3 must push some forecasts outside V");
    let t = r.theory.unwrap();
    assert_eq!(t.skipped_steps, 0);
    assert_eq!(t.checked_steps, 300);
    assert_eq!(
        (t.distance_violations, t.euclidean_violations),
        (0, 0),
        "{}",
        t.report()
    );
}

/// The case: a disturbance beyond `V` drives the state out of the metric's
/// domain. The scenario is refused unless `faults.disturbance_beyond_v` is set; with it
/// every controller runs to `T`, the domain steps get the feedback at the projection, and
/// the loop is back on the reference's neighbourhood after the step ends. Strict mode
/// stops the same run (negative control).
#[test]
fn a_disturbance_beyond_v_is_survived() {
    let mut s = Scenario::load(&dir().join("faults/disturbance_beyond_v.toml")).unwrap();
    s.faults.disturbance_beyond_v = false;
    let plant = s.lotka_volterra().unwrap();
    let e = Prepared::new(s, plant, None).unwrap_err().to_string();
    assert!(
        e.contains("disturbance.channels[0]") && e.contains("k = 100"),
        "{e}"
    );

    let p = prepared("faults/disturbance_beyond_v.toml", |_| {});
    for kind in [ControllerKind::Ccmpc, ControllerKind::FeedbackFf] {
        let r = p.run(kind, None, None).unwrap();
        check_kept(&r);
        let steps = &r.run.steps;
        let domain: Vec<usize> = (0..steps.len())
            .filter(|&k| steps[k].faults.contains(Fault::Domain))
            .collect();
        assert!(
            !domain.is_empty(),
            "{kind:?}: the state must leave the domain"
        );
        for &k in &domain {
            assert_eq!(steps[k].applied, Applied::Fallback, "{kind:?} k {k}");
            assert!(!lv_metric().domain.contains(&steps[k].state));
        }
        assert!(
            domain.iter().all(|&k| (100..230).contains(&k)),
            "{domain:?}"
        );
        assert!(
            r.summary.final_error < 1e-3,
            "{kind:?}: back on the reference, {}",
            r.summary.final_error
        );
        let t = r.theory.unwrap();
        assert!(t.skipped_steps >= 40 && t.chains >= 2, "{}", t.report());
        assert_eq!(t.distance_violations, 0, "{kind:?}: {}", t.report());
    }
    let strict = prepared("faults/disturbance_beyond_v.toml", |s| {
        s.controller.strict = true;
    });
    let r = strict.run(ControllerKind::Ccmpc, None, None).unwrap();
    assert!(
        !r.run.completed(),
        "strict mode must stop at the first fault"
    );
    assert_eq!(Summary::of(&r.run).degraded_steps, r.summary.degraded_steps);
}

/// Item 8's "every input in U" holds for the open loop too: it applies the reference's
/// input `u*_k` (the CSTR's nominal coolant temperature; `u = 0`, outside U, before).
#[test]
fn the_open_loop_applies_the_reference_input() {
    let mut s = Scenario::load(&dir().join("cstr.toml")).unwrap();
    s.steps = 60;
    let plant = s.cstr().unwrap();
    let p = Prepared::new(s, plant, None).unwrap();
    let r = p.run(ControllerKind::OpenLoop, None, None).unwrap();
    assert_eq!(r.summary.inputs_outside_box, 0);
    let reference = p.reference().unwrap();
    for (k, step) in r.run.steps.iter().enumerate() {
        assert_eq!(step.input, reference.inputs[k], "k {k}");
    }
    assert!(r.run.steps.iter().any(|s| s.input[0] != 0.0));
}
