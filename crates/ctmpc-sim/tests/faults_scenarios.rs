//! The shipped fault scenarios (`examples/scenarios/faults/`) end to end through the API of
//! `ctmpc simulate` (load with the command-line overrides, synthesise the metric, run,
//! write): each run completes with finite states and inputs in the input box, and each
//! file shows the fault it is named for.
#![allow(clippy::unwrap_used, clippy::expect_used)] // tests may unwrap

use std::path::{Path, PathBuf};

use ctmpc_sim::app::{load_scenario, simulate_command, CommonOptions};
use ctmpc_sim::Run;

fn faults_dir() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../../examples/scenarios/faults")
}

/// Run `file` as `ctmpc simulate` does (no plots), check the record it wrote and return it
/// with the report.
fn simulate(file: &str) -> (Run<2, 1, 1>, String) {
    let out = std::env::temp_dir().join(format!(
        "ctmpc-faults-scenarios-{}-{file}",
        std::process::id()
    ));
    let _ = std::fs::remove_dir_all(&out);
    let opts = CommonOptions {
        out: Some(out.clone()),
        quiet: true,
        command: format!("ctmpc simulate {file}"),
        ..CommonOptions::default()
    };
    let mut s = load_scenario(&faults_dir().join(file), &opts).unwrap();
    assert_eq!(s.steps, 300);
    s.output.svg = false;
    s.output.png = false;
    let (report, results) = simulate_command(&s, None, 1, &opts).unwrap();
    let row = &results.scenarios[0].rows[0];
    assert_eq!(row.kind.as_str(), "ccmpc", "{row:?}");
    let json = std::fs::read_to_string(out.join(format!("{}_ccmpc.json", s.name))).unwrap();
    let run: Run<2, 1, 1> = serde_json::from_str(&json).unwrap();
    let _ = std::fs::remove_dir_all(&out);
    assert!(run.completed(), "{file}: {:?}", run.outcome);
    assert_eq!(run.steps.len(), 300);
    for r in &run.steps {
        assert!(r.state.iter().all(|x| x.is_finite()), "{file}: k = {}", r.k);
        let u = r.input[0];
        assert!(
            u.is_finite() && (-1.0..=1.0).contains(&u) && r.input_in_box,
            "{file}: u_{} = {u}",
            r.k
        );
    }
    assert!(run.final_state.iter().all(|x| x.is_finite()));
    (run, report)
}

#[test]
fn the_disturbance_step_scenario_runs_with_the_step_in_its_disturbance() {
    let (run, report) = simulate("disturbance_step.toml");
    assert!(!report.contains("MISMATCH"), "{report}");
    // The deterministic part is the paper's sine plus +0.2 from k = 150.
    for k in [0usize, 149, 150, 299] {
        let jump = if k >= 150 { 0.2 } else { 0.0 };
        let det = 0.1 * (0.1 * k as f64).sin() + jump;
        assert!(
            (run.steps[k].deterministic[0] - det).abs() < 1e-15,
            "k = {k}"
        );
    }
    // The exact measurement is compensated by the matched feedforward: the plant stays on
    // the reference and the input carries the step (u_k = -nu_k on average after k = 150).
    let worst = run.steps.iter().map(|r| r.error_norm).fold(0.0, f64::max);
    assert!(worst < 1e-9, "{worst:e}");
    let late: f64 = run.steps[150..].iter().map(|r| r.input[0]).sum::<f64>() / 150.0;
    assert!(
        (late + 0.2).abs() < 0.05,
        "mean input after the step: {late}"
    );
}

#[test]
fn the_plant_mismatch_scenario_runs_and_is_reported_as_such() {
    let (run, report) = simulate("plant_mismatch.toml");
    assert!(
        report.contains("PLANT-MODEL MISMATCH") && report.contains("alpha 1.0 -> 1.05"),
        "{report}"
    );
    // Off the reference at the start; the mismatch leaves an error that does not vanish.
    assert!(run.steps[0].error_norm > 0.5);
    let last = run.steps.last().unwrap().error_norm;
    assert!(last > 1e-6 && last < 0.1, "{last:e}");
}
