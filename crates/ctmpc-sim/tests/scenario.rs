//! Scenario parsing: the shipped files load, and every error path names what is wrong.
#![allow(clippy::unwrap_used, clippy::expect_used)] // tests may unwrap

use std::path::{Path, PathBuf};

use ctmpc_model::{ForecastModel, Signal};
use ctmpc_sim::{ControllerKind, Scenario, SimError};

fn scenarios_dir() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../../examples/scenarios")
}

fn paper_text() -> String {
    std::fs::read_to_string(scenarios_dir().join("lotka_volterra.toml")).unwrap()
}

fn parse(text: &str) -> Result<Scenario, SimError> {
    Scenario::parse(text, "test.toml", Path::new("."))
}

/// The 1-based line of the first line of `text` containing `needle`.
fn line_of(text: &str, needle: &str) -> usize {
    text.lines().position(|l| l.contains(needle)).unwrap() + 1
}

#[test]
fn shipped_scenarios_are_the_papers_case() {
    for (file, x0) in [
        ("lotka_volterra.toml", [0.99, 0.99]),
        ("lotka_volterra_offset.toml", [1.4, 0.6]),
    ] {
        let s = Scenario::load(&scenarios_dir().join(file)).unwrap();
        assert_eq!(s.steps, 300);
        assert_eq!(s.metric.beta, 0.1);
        assert_eq!(s.controller.kind, ControllerKind::Ccmpc);
        assert_eq!(s.controller.horizon, 5);
        assert_eq!(s.reference.start, vec![0.99, 0.99]);
        assert_eq!(s.initial.state, x0.to_vec());
        assert_eq!(s.forecast.model, ForecastModel::Deterministic);
        let ch = &s.disturbance.channels[0];
        assert_eq!(ch.noise_std, 0.1);
        assert_eq!(
            ch.signal,
            Some(Signal::Sine {
                amplitude: 0.1,
                frequency: 0.1,
                phase: 0.0,
                offset: 0.0
            })
        );
        // The realisation is the paper's: deterministic part 0.1 sin(0.1 k).
        let r = s.realise::<1>(305, None).unwrap();
        for k in [0, 7, 123, 304] {
            let det = 0.1 * (0.1 * k as f64).sin();
            assert!((r.deterministic[k][0] - det).abs() < 1e-15);
        }
        // And the reference is the paper's orbit (u* = nu* = 0) from (0.99, 0.99).
        let reference = s.reference(&s.lotka_volterra().unwrap(), 305).unwrap();
        assert_eq!(reference.states.len(), 306);
        assert!(reference.inputs.iter().all(|u| u[0] == 0.0));
    }
}

#[test]
fn unknown_key_names_key_and_line() {
    let text = paper_text().replace("horizon = 5", "horizon = 5\nhorizn = 6");
    let err = parse(&text).unwrap_err();
    let msg = err.to_string();
    match &err {
        SimError::Parse { line, message, .. } => {
            assert_eq!(*line, line_of(&text, "horizn"), "{msg}");
            assert!(message.contains("horizn"), "{msg}");
        }
        other => panic!("unexpected {other:?}"),
    }
    assert!(msg.starts_with("test.toml:"), "{msg}");
}

#[test]
fn unknown_key_in_a_tagged_table_names_its_own_line() {
    // `signal` is an internally tagged enum: the reader only knows the table's span;
    // the key's own line is recovered.
    let text = paper_text().replace(
        "signal = { kind = \"sine\", amplitude = 0.1, frequency = 0.1 }",
        "[disturbance.channels.signal]\nkind = \"sine\"\namplitude = 0.1\nfrequency = 0.1\namplitud = 3.0",
    );
    let err = parse(&text).unwrap_err();
    match &err {
        SimError::Parse { line, message, .. } => {
            assert_eq!(*line, line_of(&text, "amplitud ="), "{err}");
            assert!(message.contains("amplitud"), "{err}");
        }
        other => panic!("unexpected {other:?}"),
    }
}

#[test]
fn unknown_plant_parameter_names_key_and_line() {
    let text = paper_text().replace("tau = 0.1", "tau = 0.1\ntaw = 0.2");
    let err = parse(&text).unwrap_err();
    match &err {
        SimError::Parse { line, message, .. } => {
            assert_eq!(*line, line_of(&text, "taw"), "{err}");
            assert!(message.contains("taw"), "{err}");
        }
        other => panic!("unexpected {other:?}"),
    }
}

#[test]
fn wrong_type_names_line() {
    let text = paper_text().replace("steps = 300", "steps = \"many\"");
    let err = parse(&text).unwrap_err();
    match &err {
        SimError::Parse {
            line,
            column,
            message,
            ..
        } => {
            assert_eq!(*line, line_of(&text, "steps ="), "{err}");
            assert_eq!(*column, 9, "{err}");
            assert!(message.contains("expected a positive integer"), "{err}");
        }
        other => panic!("unexpected {other:?}"),
    }
    let text = paper_text().replace("u_max = 1.0", "u_max = true");
    let err = parse(&text).unwrap_err();
    assert!(
        matches!(&err, SimError::Parse { line, .. } if *line == line_of(&text, "u_max")),
        "{err}"
    );
}

#[test]
fn unknown_variant_names_line() {
    let text = paper_text().replace("kind = \"ccmpc\"", "kind = \"lqr\"");
    let err = parse(&text).unwrap_err();
    match &err {
        SimError::Parse { line, message, .. } => {
            assert_eq!(*line, line_of(&text, "\"lqr\""), "{err}");
            assert!(
                message.contains("lqr") && message.contains("ccmpc_hold"),
                "{err}"
            );
        }
        other => panic!("unexpected {other:?}"),
    }
}

#[test]
fn missing_key_is_named() {
    let text = paper_text().replace("steps = 300\n", "");
    let err = parse(&text).unwrap_err();
    assert!(err.to_string().contains("missing field `steps`"), "{err}");
}

#[test]
fn malformed_toml_names_line() {
    let text = paper_text().replace("horizon = 5", "horizon = = 5");
    let err = parse(&text).unwrap_err();
    assert!(
        matches!(&err, SimError::Parse { line, .. } if *line == line_of(&text, "horizon = =")),
        "{err}"
    );
}

#[test]
fn missing_file() {
    let err = Scenario::load(Path::new("/nonexistent/scenario.toml")).unwrap_err();
    assert!(matches!(err, SimError::Io { action: "read", .. }), "{err}");
    assert!(err.to_string().contains("/nonexistent/scenario.toml"));
}

#[test]
fn bad_dimensions() {
    let text = paper_text().replace("state = [0.99, 0.99]", "state = [0.99, 0.99, 1.0]");
    let err = parse(&text).unwrap_err();
    assert!(
        matches!(&err, SimError::Dimension { key, expected: 2, got: 3 } if key == "initial.state"),
        "{err}"
    );
    let text = paper_text().replace("start = [0.99, 0.99]", "start = [0.99]");
    let err = parse(&text).unwrap_err();
    assert!(
        matches!(&err, SimError::Dimension { key, expected: 2, got: 1 } if key == "reference.start"),
        "{err}"
    );
    let text = paper_text().replace(
        "input = [{ kind = \"zero\" }]",
        "input = [{ kind = \"zero\" }, { kind = \"zero\" }]",
    );
    let err = parse(&text).unwrap_err();
    assert!(
        matches!(&err, SimError::Dimension { key, .. } if key == "reference.input"),
        "{err}"
    );
    let text = format!(
        "{}\n[[disturbance.channels]]\nsignal = {{ kind = \"zero\" }}\n",
        paper_text().replace("[forecast]\nmodel = \"deterministic\"\n", "")
    );
    let err = parse(&text).unwrap_err();
    assert!(
        matches!(&err, SimError::Dimension { key, expected: 1, got: 2 } if key == "disturbance.channels"),
        "{err}"
    );
}

#[test]
fn invalid_values_name_the_key() {
    let cases = [
        ("steps = 300", "steps = 0", "steps"),
        ("steps = 300", "steps = 4294967296", "steps"),
        (
            "tolerance = 1e-6",
            "tolerance = 1e308",
            "controller.tolerance",
        ),
        (
            "[metric]\nbeta = 0.1",
            "[metric]\nbeta = 1e-300",
            "metric.beta",
        ),
        (
            "horizon = 5",
            "horizon = 4611686018427387904",
            "controller.horizon",
        ),
        ("horizon = 5", "horizon = 0", "controller.horizon"),
        (
            "tolerance = 1e-6",
            "tolerance = -1.0",
            "controller.tolerance",
        ),
        (
            "[metric]\nbeta = 0.1",
            "[metric]\nbeta = 1.5",
            "metric.beta",
        ),
        (
            "noise_std = 0.1",
            "noise_std = -0.1",
            "disturbance.channels[0].noise_std",
        ),
        (
            "name = \"lotka_volterra\"",
            "name = \"bad name/..\"",
            "name",
        ),
    ];
    for (from, to, key) in cases {
        let text = paper_text().replace(from, to);
        assert_ne!(text, paper_text(), "{from}");
        let err = parse(&text).unwrap_err();
        assert!(
            matches!(&err, SimError::Invalid { key: k, .. } if k == key),
            "{to}: {err}"
        );
    }
    // Invalid plant parameters come from the model layer.
    let text = paper_text().replace("tau = 0.1", "tau = -0.1");
    assert!(matches!(parse(&text).unwrap_err(), SimError::Model(_)));
    // Parameters for the other plant kind.
    let text = paper_text().replace("[plant.lotka_volterra]", "[plant.cstr]");
    assert!(parse(&text).is_err());
    let text = format!("{}\n[plant.cstr]\n", paper_text());
    let err = parse(&text).unwrap_err();
    assert!(
        matches!(&err, SimError::Invalid { key, .. } if key == "plant.cstr"),
        "{err}"
    );
}

#[test]
fn channel_needs_exactly_one_source() {
    let text = paper_text().replace(
        "signal = { kind = \"sine\", amplitude = 0.1, frequency = 0.1 }",
        "",
    );
    let err = parse(&text).unwrap_err();
    assert!(err.to_string().contains("neither"), "{err}");
    let text = paper_text().replace(
        "signal = { kind = \"sine\", amplitude = 0.1, frequency = 0.1 }",
        "signal = { kind = \"zero\" }\ncsv = { path = \"nu.csv\" }",
    );
    let err = parse(&text).unwrap_err();
    assert!(err.to_string().contains("both"), "{err}");
}

fn csv_scenario(dir: &Path, csv: &str, steps: usize) -> Result<Scenario, SimError> {
    std::fs::write(dir.join("nu.csv"), csv).unwrap();
    let text = paper_text()
        .replace("steps = 300", &format!("steps = {steps}"))
        .replace(
            "signal = { kind = \"sine\", amplitude = 0.1, frequency = 0.1 }",
            "csv = { path = \"nu.csv\", name = \"nu\" }",
        )
        .replace("noise_std = 0.1", "noise_std = 0.0");
    Scenario::parse(&text, "csv.toml", dir)
}

fn temp_dir(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("ctmpc-sim-test-{name}-{}", std::process::id()));
    std::fs::create_dir_all(&d).unwrap();
    d
}

#[test]
fn recorded_series_from_csv() {
    let dir = temp_dir("csv-ok");
    let mut csv = String::from("k,nu\n");
    for k in 0..20 {
        csv.push_str(&format!("{k},{}\n", 0.01 * k as f64));
    }
    let s = csv_scenario(&dir, &csv, 10).unwrap();
    let r = s.realise::<1>(15, None).unwrap();
    assert_eq!(r.actual[12][0], 0.12);
    assert_eq!(r.actual[3], r.deterministic[3]);
}

#[test]
fn malformed_csv_line_is_named() {
    let dir = temp_dir("csv-bad");
    let s = csv_scenario(&dir, "k,nu\n0,0.1\n1,zero\n2,0.3\n", 1).unwrap();
    let err = s.realise::<1>(2, None).unwrap_err();
    match &err {
        SimError::Csv { line, reason, path } => {
            assert_eq!(*line, 3, "{err}");
            assert!(reason.contains("zero"), "{err}");
            assert!(path.ends_with("nu.csv"));
        }
        other => panic!("unexpected {other:?}"),
    }
}

#[test]
fn missing_csv_file() {
    let dir = temp_dir("csv-missing");
    let s = csv_scenario(&dir, "nu\n0.1\n", 1).unwrap();
    std::fs::remove_file(dir.join("nu.csv")).unwrap();
    let err = s.realise::<1>(1, None).unwrap_err();
    assert!(matches!(err, SimError::Io { .. }), "{err}");
}

#[test]
fn series_too_short_for_the_forecast() {
    let dir = temp_dir("csv-short");
    // T = 10 and N = 5 need T + N = 15 values; give 12.
    let csv: String = std::iter::once("nu\n".to_string())
        .chain((0..12).map(|k| format!("{}\n", 0.01 * k as f64)))
        .collect();
    let s = csv_scenario(&dir, &csv, 10).unwrap();
    let err = s.realise::<1>(15, None).unwrap_err();
    match &err {
        SimError::TooShort { needed, got, .. } => assert_eq!((*needed, *got), (15, 12)),
        other => panic!("unexpected {other:?}"),
    }
    assert!(err.to_string().contains("controller.horizon"), "{err}");
}

#[test]
fn reference_leaving_the_box_is_an_error() {
    let text = paper_text().replace("start = [0.99, 0.99]", "start = [1.99, 0.11]");
    let s = parse(&text).unwrap();
    let lv = s.lotka_volterra().unwrap();
    assert!(matches!(
        s.reference(&lv, 300).unwrap_err(),
        SimError::Model(_)
    ));
}

#[test]
fn shipped_cstr_scenario_loads() {
    let s = Scenario::load(&scenarios_dir().join("cstr.toml")).unwrap();
    assert_eq!(s.plant.kind, ctmpc_sim::scenario::PlantKind::Cstr);
    let r = s.reference(&s.cstr().unwrap(), 10).unwrap();
    assert_eq!(r.inputs[3][0], 300.0);
    assert_eq!(s.metric.settings(s.plant.kind).beta, 0.05);
}

#[test]
fn shipped_perfect_forecast_scenario_differs_only_in_the_forecast() {
    let a = Scenario::load(&scenarios_dir().join("lotka_volterra_offset.toml")).unwrap();
    let b = Scenario::load(&scenarios_dir().join("lotka_volterra_offset_perfect.toml")).unwrap();
    assert_eq!(b.forecast.model, ForecastModel::Perfect);
    assert_eq!(
        (
            a.initial,
            a.reference,
            a.controller,
            a.disturbance,
            a.metric,
            a.steps
        ),
        (
            b.initial,
            b.reference,
            b.controller,
            b.disturbance,
            b.metric,
            b.steps
        )
    );
}

#[test]
fn shipped_l2_gain_scenario_selects_the_l2_objective() {
    let s = Scenario::load(&scenarios_dir().join("lotka_volterra_offset_l2.toml")).unwrap();
    assert!(s.metric.l2_gain);
    let settings = s.metric.settings(s.plant.kind);
    assert!(matches!(
        settings.objective,
        ctmpc_metric::Objective::L2Gain { .. }
    ));
    assert_eq!(settings.beta, 0.1);
    assert_eq!(s.initial.state, vec![1.4, 0.6]);
}

/// A metric file without a proof (the sampled-only LV metric of an earlier release, which
/// violates eq. tractable_con at x = (0.1, 1.336)) is refused; with `allow_unproven` it
/// loads and the report says it is not proven. A proven file for another plant's boxes is
/// refused too.
#[test]
fn unproven_metric_files_are_refused_unless_allowed() {
    let dir = temp_dir("unproven");
    let fixture = Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("../ctmpc-metric/tests/data/lv_metric_sampled_violating.json");
    std::fs::copy(&fixture, dir.join("m.json")).unwrap();
    let with_file = paper_text().replace("[metric]\n", "[metric]\nfile = \"m.json\"\n");
    let s = Scenario::parse(&with_file, "f.toml", &dir).unwrap();
    let err = ctmpc_sim::obtain_metric(&s, &s.lotka_volterra().unwrap()).unwrap_err();
    assert!(
        err.to_string().contains("not proven") && err.to_string().contains("allow"),
        "{err}"
    );
    let allowed = with_file.replace("[metric]\n", "[metric]\nallow_unproven = true\n");
    let s = Scenario::parse(&allowed, "f.toml", &dir).unwrap();
    let (metric, origin) = ctmpc_sim::obtain_metric(&s, &s.lotka_volterra().unwrap()).unwrap();
    assert!(metric.proof.is_none());
    let report = ctmpc_sim::app::metric_report(&metric, &origin);
    assert!(report.contains("NOT PROVEN"), "{report}");

    // A proven LV metric used for a plant with a larger state box.
    let proven = ctmpc_metric::synthesize_lotka_volterra().unwrap();
    std::fs::write(dir.join("p.json"), proven.to_json().unwrap()).unwrap();
    let other = paper_text()
        .replace("[metric]\n", "[metric]\nfile = \"p.json\"\n")
        .replace("u_max = 1.0", "u_max = 1.5");
    let s = Scenario::parse(&other, "p.toml", &dir).unwrap();
    let err = ctmpc_sim::obtain_metric(&s, &s.lotka_volterra().unwrap()).unwrap_err();
    assert!(err.to_string().contains("does not cover"), "{err}");
    // Same name and boxes, another sampling time: the plant fingerprint differs.
    let retuned = paper_text()
        .replace("[metric]\n", "[metric]\nfile = \"p.json\"\n")
        .replace("tau = 0.1", "tau = 0.11");
    let s = Scenario::parse(&retuned, "p.toml", &dir).unwrap();
    let err = ctmpc_sim::obtain_metric(&s, &s.lotka_volterra().unwrap()).unwrap_err();
    assert!(err.to_string().contains("plant fingerprint"), "{err}");
    let same = paper_text().replace("[metric]\n", "[metric]\nfile = \"p.json\"\n");
    let s = Scenario::parse(&same, "p.toml", &dir).unwrap();
    let (m, _) = ctmpc_sim::obtain_metric(&s, &s.lotka_volterra().unwrap()).unwrap();
    assert_eq!(m, proven);
}

/// `[controller.geodesic]` reaches the controllers' geodesic solver; bad values name the key.
#[test]
fn controller_geodesic_settings_are_validated() {
    let text = paper_text().replace(
        "tolerance = 1e-6\n",
        "tolerance = 1e-6\n\n[controller.geodesic]\ndegree = 8\n",
    );
    let s = parse(&text).unwrap();
    assert_eq!(s.controller.geodesic.degree, 8);
    assert_eq!(
        parse(&paper_text()).unwrap().controller.geodesic,
        Default::default()
    );
    let bad = paper_text().replace(
        "tolerance = 1e-6\n",
        "tolerance = 1e-6\n\n[controller.geodesic]\ndegree = 1\n",
    );
    let err = parse(&bad).unwrap_err().to_string();
    assert!(
        err.contains("controller.geodesic") && err.contains("degree"),
        "{err}"
    );
    let unknown = paper_text().replace(
        "tolerance = 1e-6\n",
        "tolerance = 1e-6\n\n[controller.geodesic]\ndegre = 8\n",
    );
    assert!(parse(&unknown).unwrap_err().to_string().contains("degre"));
}

/// `[controller]` maps onto the MPC layer's settings: defaults are `MpcSettings::default()`
/// (with contraction and forecast use from the kind), nested tables reach the SQP and QP,
/// and the MPC layer's validation names the dotted key.
#[test]
fn controller_table_maps_onto_mpc_settings() {
    use ctmpc_mpc::{ForecastUse, MpcSettings};
    let s = parse(&paper_text()).unwrap();
    let ccmpc = s.controller.mpc_settings(ControllerKind::Ccmpc);
    assert_eq!(ccmpc, MpcSettings::default());
    let empc = s.controller.mpc_settings(ControllerKind::Empc);
    assert!(!empc.contraction);
    let hold = s.controller.mpc_settings(ControllerKind::CcmpcHold);
    assert_eq!(hold.forecast_use, ForecastUse::HoldMeasurement);

    let tuned = paper_text().replace(
        "tolerance = 1e-6\n",
        "tolerance = 1e-7\ne0_floor = 1e-9\n\n[controller.sqp]\narmijo = 0.2\nstall_count = 5\n\n[controller.qp]\ntolerance = 1e-9\nformulation = \"condensed\"\n",
    );
    let s = parse(&tuned).unwrap();
    let m = s.controller.mpc_settings(ControllerKind::Ccmpc);
    assert_eq!(m.kkt_tolerance, 1e-7);
    assert_eq!(m.e0_floor, 1e-9);
    assert_eq!(m.sqp.armijo, 0.2);
    assert_eq!(m.sqp.stall_count, 5);
    assert_eq!(m.qp.tolerance, 1e-9);
    assert_eq!(m.qp.max_iterations, 60);
    assert_eq!(m.qp.formulation, ctmpc_mpc::QpFormulation::Condensed);

    for (table, key) in [
        ("[controller.sqp]\narmijo = 0.7\n", "controller.sqp.armijo"),
        (
            "[controller.qp]\nstep_to_boundary = 1.0\n",
            "controller.qp.step_to_boundary",
        ),
    ] {
        let text = paper_text().replace(
            "tolerance = 1e-6\n",
            &format!("tolerance = 1e-6\n\n{table}"),
        );
        let err = parse(&text).unwrap_err();
        assert!(
            matches!(&err, SimError::Invalid { key: k, .. } if k == key),
            "{table}: {err}"
        );
    }
    // Keys that the kind decides, and misspelled nested keys, are refused with the line.
    for (extra, needle) in [
        ("contraction = false\n", "contraction = false"),
        ("\n[controller.sqp]\narmjio = 0.2\n", "armjio"),
    ] {
        let text =
            paper_text().replace("tolerance = 1e-6\n", &format!("tolerance = 1e-6\n{extra}"));
        let err = parse(&text).unwrap_err();
        assert!(
            matches!(&err, SimError::Parse { line, .. } if *line == line_of(&text, needle)),
            "{extra}: {err}"
        );
    }
}

/// The plant dispatch gives each shipped scenario its plant's dimensions.
#[test]
fn dispatch_gives_the_plant_dimensions() {
    for file in ["lotka_volterra.toml", "cstr.toml"] {
        let s = Scenario::load(&scenarios_dir().join(file)).unwrap();
        assert_eq!(
            s.dispatch(ctmpc_sim::scenario::Dimensions).unwrap(),
            (2, 1, 1)
        );
    }
    let s = parse(&paper_text()).unwrap();
    assert!(s.cstr().is_err(), "an LV scenario has no CSTR");
}

/// Cheap checks come before the synthesis: an initial state outside the box and a
/// reference that leaves it within T + N steps are refused by `simulate` at once, naming
/// the key (and the step), without synthesising the metric.
#[test]
fn bad_starts_are_refused_before_the_synthesis() {
    use ctmpc_sim::app::{simulate_command, CommonOptions};
    let opts = CommonOptions {
        quiet: true,
        out: Some(temp_dir("early")),
        ..CommonOptions::default()
    };
    // A metric file that does not exist: were the metric obtained first, that would be the
    // error.
    let missing_metric = paper_text().replace("[metric]\n", "[metric]\nfile = \"missing.json\"\n");
    let outside = missing_metric.replace("state = [0.99, 0.99]", "state = [2.5, 0.99]");
    let s = parse(&outside).unwrap();
    let err = simulate_command(&s, None, 1, &opts).unwrap_err();
    assert!(
        matches!(&err, SimError::Invalid { key, .. } if key == "initial.state"),
        "{err}"
    );
    let leaving = missing_metric.replace("start = [0.99, 0.99]", "start = [1.99, 0.11]");
    let s = parse(&leaving).unwrap();
    let err = simulate_command(&s, None, 1, &opts).unwrap_err();
    let text = err.to_string();
    assert!(
        matches!(&err, SimError::Invalid { key, .. } if key == "reference")
            && text.contains("step")
            && text.contains("shorten"),
        "{err}"
    );
    // With a valid start the missing file is the error.
    let err = simulate_command(&parse(&missing_metric).unwrap(), None, 1, &opts).unwrap_err();
    assert!(matches!(err, SimError::Io { .. }), "{err}");
}

/// A non-UTF-8 file and an output folder that cannot be written say so (not "check that
/// the path exists"), and the folder is checked before the metric is obtained.
#[test]
fn unreadable_text_and_unwritable_folders_say_what_is_wrong() {
    let dir = temp_dir("io");
    let binary = dir.join("binary.toml");
    std::fs::write(&binary, [0xff, 0xfe, 0x00, 0x41]).unwrap();
    let err = Scenario::load(&binary).unwrap_err();
    assert!(err.to_string().contains("not UTF-8"), "{err}");

    use ctmpc_sim::app::{simulate_command, CommonOptions};
    let blocker = dir.join("a_file");
    std::fs::write(&blocker, "not a folder").unwrap();
    let opts = CommonOptions {
        quiet: true,
        out: Some(blocker.join("out")),
        ..CommonOptions::default()
    };
    // A missing metric file: were the metric obtained first, that would be the error.
    let text = paper_text().replace("[metric]\n", "[metric]\nfile = \"missing.json\"\n");
    let mut s = parse(&text).unwrap();
    s.output.dir = blocker.join("out");
    let err = simulate_command(&s, None, 1, &opts).unwrap_err();
    assert!(
        matches!(
            &err,
            SimError::Io {
                action: "create directory",
                ..
            }
        ),
        "{err}"
    );
}

/// Type errors name the dotted key and what was expected, with the file's line (issue 14).
#[test]
fn type_errors_name_the_dotted_key_and_what_was_expected() {
    for (from, to, needle, want) in [
        (
            "horizon = 5",
            "horizon = \"five\"",
            "horizon =",
            "`controller.horizon`: expected a positive integer, got \"five\"",
        ),
        (
            "horizon = 5",
            "horizon = -3",
            "horizon =",
            "`controller.horizon`: expected a positive integer, got -3",
        ),
        (
            "horizon = 5",
            "horizon = 2.5",
            "horizon =",
            "`controller.horizon`: expected a positive integer, got 2.5",
        ),
        (
            "steps = 300",
            "steps = \"many\"",
            "steps =",
            "`steps`: expected a positive integer, got \"many\"",
        ),
        (
            "u_max = 1.0",
            "u_max = true",
            "u_max",
            "`plant.lotka_volterra.u_max`: expected a number, got true",
        ),
        (
            "seed = 1",
            "seed = \"one\"",
            "seed =",
            "`disturbance.seed`: expected a non-negative integer, got \"one\"",
        ),
        (
            "noise_std = 0.1",
            "noise_std = [0.1]",
            "noise_std",
            "`disturbance.channels[0].noise_std`: expected a number, got an array",
        ),
        (
            "state = [0.99, 0.99]",
            "state = [0.99, \"x\"]",
            "state =",
            "`initial.state[1]`: expected a number, got \"x\"",
        ),
    ] {
        let text = paper_text().replace(from, to);
        assert_ne!(text, paper_text(), "{from}");
        let err = parse(&text).unwrap_err();
        match &err {
            SimError::Parse { line, message, .. } => {
                assert_eq!(message, want, "{err}");
                assert_eq!(*line, line_of(&text, needle), "{err}");
            }
            other => panic!("unexpected {other:?}"),
        }
        assert!(err.to_string().starts_with("test.toml:"), "{err}");
    }
    // Errors that are not type errors keep their words and gain their table.
    let text = paper_text().replace("horizon = 5", "horizon = 5\nhorizn = 6");
    let msg = parse(&text).unwrap_err().to_string();
    assert!(
        msg.contains("`controller`: unknown field `horizn`"),
        "{msg}"
    );
}

/// Found by the fuzzer (tests/fuzz.rs): a control character in a comment gave the reader's
/// empty message, `fuzz.toml:5:24: ` and nothing else.
#[test]
fn a_control_character_is_named() {
    let text = paper_text().replacen("# ", "# \u{1a} ", 1);
    let err = parse(&text).unwrap_err();
    match &err {
        SimError::Parse { message, line, .. } => {
            assert!(message.contains("control character (U+001A)"), "{err}");
            assert_eq!(*line, line_of(&text, "\u{1a}"), "{err}");
        }
        other => panic!("unexpected {other:?}"),
    }
}

/// Integers beyond the reader's range name their key too (the reader's error has no serde
/// path: the key is read from the text).
#[test]
fn out_of_range_integers_name_the_key() {
    for (from, to, key) in [
        ("steps = 300", "steps = 18446744073709551615", "`steps`"),
        (
            "horizon = 5",
            "horizon = 99999999999999999999",
            "`controller.horizon`",
        ),
        (
            "seed = 1",
            "seed = 18446744073709551616",
            "`disturbance.seed`",
        ),
        (
            "amplitude = 0.1",
            "amplitude = 0.1, phase = 99999999999999999999",
            "`disturbance.channels[0].signal.phase`",
        ),
    ] {
        let text = paper_text().replacen(from, to, 1);
        assert_ne!(text, paper_text(), "{from}");
        let err = parse(&text).unwrap_err();
        match &err {
            SimError::Parse { message, line, .. } => {
                assert!(message.starts_with(key), "{err}");
                assert_eq!(*line, line_of(&text, to), "{err}");
            }
            other => panic!("unexpected {other:?}"),
        }
    }
}

/// Found by the fuzzer: a reader error on a line with multi-byte characters before its key
/// panicked in the search for the key (a byte index inside a character).
#[test]
fn a_reader_error_after_wide_characters_names_its_line() {
    let text = paper_text().replacen(
        "input = [{ kind = \"zero\" }]",
        "'\u{fffd}\u{fffd}\u{fffd}uinput = [\n",
        1,
    );
    let err = parse(&text).unwrap_err();
    assert!(matches!(err, SimError::Parse { .. }), "{err}");
    let text = paper_text().replacen(
        "horizon = 5",
        "h\u{e9}\u{fffd}horizon = 99999999999999999999",
        1,
    );
    let err = parse(&text).unwrap_err();
    assert!(matches!(err, SimError::Parse { .. }), "{err}");
}
