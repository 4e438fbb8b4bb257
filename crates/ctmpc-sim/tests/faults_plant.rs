//! Plant-model mismatch (issue 14, item 4): `[faults.plant.<kind>]` changes the simulated
//! plant and nothing else. The recorded states are those of the true plant under the
//! recorded inputs (stepped here by hand), the controllers keep the model, and overlays
//! that change the boxes, name unknown parameters or another plant kind are refused with
//! the dotted key.
#![allow(clippy::unwrap_used, clippy::expect_used)] // tests may unwrap

use std::path::{Path, PathBuf};

use ctmpc_metric::Metric;
use ctmpc_model::{Cstr, LotkaVolterra, QuadrupleTank};
use ctmpc_sim::app::{simulate_command, CommonOptions};
use ctmpc_sim::faults::PlantFaults;
use ctmpc_sim::scenario::ControllerKind;
use ctmpc_sim::{Prepared, Scenario, SimError};

fn repo() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../..")
}

fn scenarios_dir() -> PathBuf {
    repo().join("examples/scenarios")
}

/// The proven Lotka-Volterra metric of the paper's settings (a fixture: no synthesis).
fn lv_metric_file() -> PathBuf {
    repo().join("crates/ctmpc-metric/tests/data/lv_metric_proven.json")
}

fn lv_metric() -> Metric<2, 1> {
    Metric::from_json(&std::fs::read_to_string(lv_metric_file()).unwrap()).unwrap()
}

fn text(file: &str) -> String {
    std::fs::read_to_string(scenarios_dir().join(file)).unwrap()
}

fn parse(text: &str) -> Result<Scenario, SimError> {
    Scenario::parse(text, "test.toml", &scenarios_dir())
}

/// The offset scenario with `overlay` appended (a `[faults...]` table).
fn offset_with(overlay: &str) -> String {
    format!("{}\n{overlay}\n", text("lotka_volterra_offset.toml"))
}

/// One step of eq. sim:sys written out here (not through the `Plant` trait).
fn lv_step(p: &LotkaVolterra, x: [f64; 2], u: f64, nu: f64) -> [f64; 2] {
    let (a, b, tau) = (p.alpha, p.growth_beta, p.tau);
    [
        (1.0 + tau * a) * x[0] + tau * b * x[0] - tau * a * x[0] * x[1] + u + nu,
        (1.0 - tau * a) * x[1] + tau * b * x[1] + tau * a * x[0] * x[1],
    ]
}

/// The largest deviation of the recorded states `x_1, ..., x_T` from the states of `p`
/// stepped by hand from the recorded `x_0` under the recorded `u_k` and `nu_k`.
fn replay_error(run: &ctmpc_sim::Run<2, 1, 1>, p: &LotkaVolterra) -> f64 {
    let mut x = [run.steps[0].state[0], run.steps[0].state[1]];
    let mut worst: f64 = 0.0;
    for (k, s) in run.steps.iter().enumerate() {
        x = lv_step(p, x, s.input[0], s.disturbance[0]);
        let recorded = run.steps.get(k + 1).map_or(run.final_state, |n| n.state);
        worst = worst.max((recorded[0] - x[0]).abs().max((recorded[1] - x[1]).abs()));
    }
    worst
}

#[test]
fn the_recorded_states_are_the_true_plants_under_the_recorded_inputs() {
    let mut s = Scenario::load(&scenarios_dir().join("faults/plant_mismatch.toml")).unwrap();
    s.steps = 60;
    let model = s.lotka_volterra().unwrap();
    let mut clean = s.clone();
    clean.faults.plant = PlantFaults::default();
    let p = Prepared::new(s, model, Some(lv_metric())).unwrap();
    let q = Prepared::new(clean, model, Some(lv_metric())).unwrap();
    // The model is [plant.lotka_volterra]; only the simulated plant has alpha = 1.05.
    assert_eq!(p.plant, LotkaVolterra::default());
    assert_eq!(
        p.true_plant,
        LotkaVolterra {
            alpha: 1.05,
            ..LotkaVolterra::default()
        }
    );
    assert_eq!(q.true_plant, q.plant);
    assert!(q.plant_mismatch.is_none());
    let m = p.plant_mismatch.as_ref().unwrap();
    assert_eq!(m.table, "faults.plant.lotka_volterra");
    assert_eq!(m.changes.len(), 1);
    assert_eq!(m.describe(), "alpha 1.0 -> 1.05 (+5.000%)");

    let with = p.run(ControllerKind::Ccmpc, None, None).unwrap().run;
    let without = q.run(ControllerKind::Ccmpc, None, None).unwrap().run;
    assert!(with.completed() && without.completed());
    // The states are the true plant's, stepped by hand, and not the model's.
    let truth = replay_error(&with, &p.true_plant);
    assert!(truth < 1e-12, "true plant replay: {truth:e}");
    let as_model = replay_error(&with, &p.plant);
    assert!(
        as_model > 1e-4,
        "the model replays the mismatch run: {as_model:e}"
    );
    assert!(replay_error(&without, &q.plant) < 1e-12);
    // The mismatch changes the run.
    let gap = with
        .steps
        .iter()
        .zip(&without.steps)
        .map(|(a, b)| (a.state - b.state).norm())
        .fold(0.0, f64::max);
    assert!(gap > 1e-3, "states differ by at most {gap:e}");
    // The controller keeps the model: at k = 0 (same x_0, same forecast, same reference)
    // it applies the same input; the reference is the model's.
    assert_eq!(with.steps[0].state, without.steps[0].state);
    let (u0, v0) = (with.steps[0].input[0], without.steps[0].input[0]);
    assert!((u0 - v0).abs() < 1e-12, "{u0} vs {v0}");
    assert!(with.steps[1].input != without.steps[1].input);
    for (a, b) in with.steps.iter().zip(&without.steps) {
        assert_eq!(a.reference, b.reference);
    }
}

/// The key and reason of an `Invalid` error.
fn invalid(r: Result<Scenario, SimError>) -> (String, String) {
    match r {
        Err(SimError::Invalid { key, reason }) => (key, reason),
        other => panic!("{other:?}"),
    }
}

#[test]
fn overlays_that_change_the_boxes_are_refused() {
    for (param, value) in [
        ("x_hi", "2.5"),
        ("x_lo", "0.2"),
        ("u_max", "0.9"),
        ("nu_max", "0.4"),
    ] {
        let (key, reason) = invalid(parse(&offset_with(&format!(
            "[faults.plant.lotka_volterra]\nalpha = 1.05\n{param} = {value}"
        ))));
        assert_eq!(key, format!("faults.plant.lotka_volterra.{param}"));
        assert!(
            reason.contains("changes the plant's boxes")
                && reason.contains("only model parameters may differ"),
            "{reason}"
        );
    }
    // A box value equal to the model's is no change.
    let s = parse(&offset_with(
        "[faults.plant.lotka_volterra]\nalpha = 1.05\nx_hi = 2.0",
    ))
    .unwrap();
    let p = Prepared::new(s.clone(), s.lotka_volterra().unwrap(), None).unwrap();
    assert_eq!(p.plant_mismatch.unwrap().changes.len(), 1);
}

#[test]
fn unknown_keys_wrong_types_and_invalid_true_plants_name_the_dotted_key() {
    let (key, reason) = invalid(parse(&offset_with(
        "[faults.plant.lotka_volterra]\ngamma = 1.0",
    )));
    assert_eq!(key, "faults.plant.lotka_volterra.gamma");
    assert!(
        reason.contains("alpha") && reason.contains("growth_beta"),
        "{reason}"
    );

    let (key, reason) = invalid(parse(&offset_with(
        "[faults.plant.lotka_volterra]\nalpha = \"fast\"",
    )));
    assert_eq!(key, "faults.plant.lotka_volterra.alpha");
    assert!(reason.contains("expected a number"), "{reason}");

    let (key, reason) = invalid(parse(&offset_with(
        "[faults.plant.lotka_volterra]\nalpha = -1.0",
    )));
    assert_eq!(key, "faults.plant.lotka_volterra.alpha");
    assert!(reason.contains("invalid true plant"), "{reason}");

    // Unknown keys of [faults] and [faults.plant] are refused by the reader, with the line.
    for (overlay, needle) in [
        ("[faults]\nplants = 1", "plants"),
        ("[faults.plant]\ncstrr = { q = 1.0 }", "cstrr"),
    ] {
        match parse(&offset_with(overlay)) {
            Err(SimError::Parse { message, .. }) => {
                assert!(message.contains(needle), "{message}")
            }
            other => panic!("{overlay}: {other:?}"),
        }
    }
}

#[test]
fn a_table_for_another_plant_kind_is_refused() {
    let (key, reason) = invalid(parse(&offset_with("[faults.plant.cstr]\nua = 4.8e4")));
    assert_eq!(key, "faults.plant.cstr");
    assert!(
        reason.contains("plant.kind = \"lotka_volterra\""),
        "{reason}"
    );
}

#[test]
fn every_plant_kind_takes_an_overlay() {
    // The CSTR with a 4% smaller heat transfer, the quadruple tank with another valve split.
    let s = parse(&format!(
        "{}\n[faults.plant.cstr]\nua = 4.8e4\n",
        text("cstr.toml")
    ))
    .unwrap();
    let p = Prepared::new(s.clone(), s.cstr().unwrap(), None).unwrap();
    assert_eq!(
        p.true_plant,
        Cstr {
            ua: 4.8e4,
            ..s.cstr().unwrap()
        }
    );
    assert!(p
        .plant_mismatch
        .unwrap()
        .describe()
        .starts_with("ua 50000.0 -> 48000.0 (-4.000%)"));

    let s = parse(&format!(
        "{}\n[faults.plant.quadruple_tank]\ngamma = [0.68, 0.7]\n",
        text("quadruple_tank.toml")
    ))
    .unwrap();
    let model = s.quadruple_tank().unwrap();
    let p = Prepared::new(s.clone(), model, None).unwrap();
    assert_eq!(
        p.true_plant,
        QuadrupleTank {
            gamma: [0.68, 0.7],
            ..model
        }
    );
    assert_eq!(p.plant_mismatch.unwrap().changes[0].name, "gamma");
    // An element out of range is named with its index.
    let (key, _) = invalid(parse(&format!(
        "{}\n[faults.plant.quadruple_tank]\ngamma = [0.7, 1.5]\n",
        text("quadruple_tank.toml")
    )));
    assert_eq!(key, "faults.plant.quadruple_tank.gamma[1]");
}

#[test]
fn the_report_and_summary_say_that_the_plant_differs_from_the_model() {
    let dir = std::env::temp_dir().join(format!("ctmpc-faults-plant-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    let opts = CommonOptions {
        steps: Some(5),
        metric: Some(lv_metric_file()),
        out: Some(dir.clone()),
        quiet: true,
        command: "test".into(),
        ..CommonOptions::default()
    };
    let mut s =
        ctmpc_sim::app::load_scenario(&scenarios_dir().join("faults/plant_mismatch.toml"), &opts)
            .unwrap();
    s.output.svg = false;
    s.output.png = false;
    let (report, results) = simulate_command(&s, None, 1, &opts).unwrap();
    assert!(
        report.contains("PLANT-MODEL MISMATCH (faults.plant.lotka_volterra)")
            && report.contains("alpha 1.0 -> 1.05"),
        "{report}"
    );
    let m = results.scenarios[0].plant_mismatch.as_ref().unwrap();
    assert_eq!(m.changes[0].truth, serde_json::json!(1.05));
    let summary = std::fs::read_to_string(dir.join("summary.json")).unwrap();
    let read: ctmpc_sim::ResultsFile = serde_json::from_str(&summary).unwrap();
    // Compared as JSON: the theory check's ratios are NaN (null) here, every step being a
    // mismatch fault, and NaN != NaN.
    assert_eq!(
        serde_json::to_value(&read).unwrap(),
        serde_json::to_value(&results).unwrap()
    );
    let theory = read.scenarios[0].rows[0].theory.unwrap();
    assert_eq!(
        theory.checked_steps, 0,
        "a mismatched plant is outside the theory"
    );
    assert_eq!(
        theory.skipped_steps,
        read.scenarios[0].rows[0].values[0].summary.steps
    );
    assert!(read.markdown(1).contains("Plant-model mismatch"));
    // Without the mismatch, no such line.
    let mut clean = s.clone();
    clean.faults.plant = PlantFaults::default();
    let (report, results) = simulate_command(&clean, None, 1, &opts).unwrap();
    assert!(!report.contains("MISMATCH"), "{report}");
    assert!(results.scenarios[0].plant_mismatch.is_none());
    let summary = std::fs::read_to_string(dir.join("summary.json")).unwrap();
    assert!(!summary.contains("\"plant_mismatch\":"), "{summary}");
    let _ = std::fs::remove_dir_all(&dir);
}
