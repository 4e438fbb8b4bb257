//! Plants written as equations in scenario files (issue 22, items 1, 5, 7): the twins of
//! the built-in scenarios reproduce them (metric and `summary.json` to 1e-9), the shapes
//! dispatch, a bad `[plant.equations]` table is refused before any work with a message
//! that says what to change, `[faults.plant.equations]` overlays parameters, and the
//! bioreactor proves its metric and tracks its setpoint change.
#![allow(clippy::unwrap_used, clippy::expect_used)] // tests may unwrap

use std::path::{Path, PathBuf};
use std::process::Command;

use ctmpc_model::{Plant, QuadrupleTank};
use ctmpc_sim::scenario::{Dimensions, PlantPair, EQUATION_SHAPES};
use ctmpc_sim::{PlantRunner, Scenario, SimError};
use nalgebra::SVector;
use serde_json::Value;

fn ctmpc() -> Command {
    Command::new(env!("CARGO_BIN_EXE_ctmpc"))
}

fn scenarios() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../../examples/scenarios")
}

fn temp_dir(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("ctmpc-eq-{name}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).unwrap();
    d
}

fn read(path: &Path) -> String {
    std::fs::read_to_string(path).unwrap()
}

fn parse(text: &str) -> Result<Scenario, SimError> {
    Scenario::parse(text, "test.toml", &scenarios())
}

/// Run `ctmpc args...`; its stdout, or a panic with its stderr.
fn run_ok(args: &[&str], files: &[&Path]) -> String {
    let out = ctmpc().args(args).args(files).output().unwrap();
    assert!(
        out.status.success(),
        "ctmpc {args:?} {files:?}: {}",
        String::from_utf8_lossy(&out.stderr)
    );
    String::from_utf8_lossy(&out.stdout).into_owned()
}

/// Keys whose values differ between a built-in scenario and its twin by construction (the
/// names, the command line, the plant fingerprint that hashes the equations) or by the
/// clock (step times).
fn ignored(key: &str) -> bool {
    matches!(
        key,
        "command"
            | "scenario"
            | "fingerprint"
            | "plant_fingerprint"
            | "threads"
            | "identity"
            | "path"
    ) || key.contains("time")
        || key.ends_with("_us")
        || key.ends_with("_ms")
        || key.ends_with("_s")
}

/// Every number of `a` equals that of `b` to 1e-9 relative (1e-12 absolute near 0);
/// strings, booleans and the structure are equal; `ignored` keys are skipped. Returns the
/// count of numbers compared.
fn assert_close(a: &Value, b: &Value, at: &str) -> usize {
    match (a, b) {
        (Value::Object(x), Value::Object(y)) => {
            let mut keys: Vec<&String> = x.keys().chain(y.keys()).collect();
            keys.sort();
            keys.dedup();
            let mut n = 0;
            for k in keys {
                // The metric's one-line text ends with its synthesis time.
                let text = |v: Option<&Value>| v.is_some_and(Value::is_string);
                if ignored(k) || (k == "summary" && text(x.get(k)) && text(y.get(k))) {
                    continue;
                }
                let (Some(u), Some(v)) = (x.get(k), y.get(k)) else {
                    panic!("{at}.{k}: present in one file only");
                };
                n += assert_close(u, v, &format!("{at}.{k}"));
            }
            n
        }
        (Value::Array(x), Value::Array(y)) => {
            assert_eq!(x.len(), y.len(), "{at}: lengths");
            x.iter()
                .zip(y)
                .enumerate()
                .map(|(i, (u, v))| assert_close(u, v, &format!("{at}[{i}]")))
                .sum()
        }
        (Value::Number(x), Value::Number(y)) => {
            let (x, y) = (x.as_f64().unwrap(), y.as_f64().unwrap());
            let tol = 1e-9 * x.abs().max(y.abs()) + 1e-12;
            assert!((x - y).abs() <= tol, "{at}: {x} vs {y}");
            1
        }
        (x, y) => {
            assert_eq!(x, y, "{at}");
            0
        }
    }
}

/// Settings that make the synthesis take a second (no proof, a coarse grid, one round):
/// CI checks that the twin gives the built-in's metric and closed loop, not the proof.
const CHEAP_SYNTHESIS: &str =
    "[metric.synthesis]\nw_degree = 2\nl_degree = 1\ngrid_per_dim = 3\nprove = false\nmax_rounds = 1\nverify_random_points = 20\n";

/// `text` with the cheap synthesis settings instead of its own (both files of a pair get
/// the same), and an unproven metric accepted.
fn cheap(text: &str, settings: &str) -> String {
    if settings == "own" {
        return text.to_string();
    }
    let mut out = String::new();
    let mut skipping = false;
    for line in text.lines() {
        if line.starts_with('[') {
            skipping = line.trim() == "[metric.synthesis]";
        }
        if !skipping {
            out.push_str(line);
            out.push('\n');
        }
    }
    let out = out.replacen("[metric]\n", "[metric]\nallow_unproven = true\n", 1);
    assert!(out.contains("allow_unproven"), "no [metric] table");
    let table = if settings.is_empty() {
        CHEAP_SYNTHESIS.to_string()
    } else {
        format!("[metric.synthesis]\n{settings}prove = false\n")
    };
    format!("{out}\n{table}")
}

/// The built-in scenario `name` and its twin, each synthesised (with [`cheap`] settings)
/// and simulated for `steps` steps into its own folder; the metric files and the
/// `summary.json` files must agree to 1e-9.
fn twin_reproduces(name: &str, steps: &str, settings: &str) {
    let dir = temp_dir(name);
    let mut summaries = Vec::new();
    let mut metrics = Vec::new();
    for (tag, file) in [
        ("builtin", scenarios().join(format!("{name}.toml"))),
        ("twin", scenarios().join(format!("equations/{name}.toml"))),
    ] {
        let out = dir.join(tag);
        std::fs::create_dir_all(&out).unwrap();
        let path = dir.join(format!("{tag}.toml"));
        std::fs::write(&path, cheap(&read(&file), settings)).unwrap();
        let out_s = out.display().to_string();
        run_ok(&["synthesize", "-q", "--out", &out_s], &[&path]);
        let metric = std::fs::read_dir(&out)
            .unwrap()
            .flatten()
            .map(|e| e.path())
            .find(|p| p.to_string_lossy().ends_with("_metric.json"))
            .unwrap();
        let metric_s = metric.display().to_string();
        run_ok(
            &[
                "simulate", "-q", "--steps", steps, "--out", &out_s, "--metric", &metric_s,
            ],
            &[&path],
        );
        metrics.push(serde_json::from_str::<Value>(&read(&metric)).unwrap());
        summaries.push(serde_json::from_str::<Value>(&read(&out.join("summary.json"))).unwrap());
    }
    let n = assert_close(&metrics[0], &metrics[1], "metric");
    assert!(n > 20, "only {n} numbers in the metric files");
    let n = assert_close(&summaries[0], &summaries[1], "summary");
    assert!(n > 20, "only {n} numbers in summary.json");
    let plant = &summaries[1]["scenarios"][0]["plant"];
    assert_eq!(plant["name"], name, "{plant}");
}

/// With the scenario's own settings and the proof (about 40 s per synthesis: not in CI;
/// the LV metric needs its proof's bounds, so the cheap settings do not apply); run with
/// `--ignored`.
#[test]
#[ignore = "two proven LV syntheses, about 80 s"]
fn the_lotka_volterra_twin_reproduces_the_builtin_scenario() {
    twin_reproduces("lotka_volterra", "60", "own");
}

#[test]
fn the_cstr_twin_reproduces_the_builtin_scenario() {
    twin_reproduces("cstr", "60", "grid_per_dim = 10\n");
}

/// The tank's own synthesis takes about a minute: here the twin's plant is checked
/// against the built-in's (steps, Jacobians, boxes at random points of the box), and a
/// short closed loop with a cheap unproven metric ([`cheap`]) reproduces the built-in's
/// metric and summary to 1e-9.
#[test]
fn the_quadruple_tank_twin_is_the_builtin_plant() {
    let s = Scenario::load(&scenarios().join("equations/quadruple_tank.toml")).unwrap();
    assert_eq!(s.dispatch(Dimensions).unwrap(), (4, 2, 1));
    let model = s.equation_model().unwrap();
    let twin: ctmpc_model::EquationPlant<4, 2, 1> = model.into_plant().unwrap();
    let qt = QuadrupleTank::minimum_phase();
    assert_eq!(twin.state_box(), qt.state_box());
    assert_eq!(twin.input_box(), qt.input_box());
    assert_eq!(twin.exogenous_box(), qt.exogenous_box());
    let mut seed = 7_u64;
    let mut unit = || {
        seed = seed
            .wrapping_mul(6364136223846793005)
            .wrapping_add(1442695040888963407);
        (seed >> 11) as f64 / (1u64 << 53) as f64
    };
    for _ in 0..200 {
        let x = SVector::<f64, 4>::from_fn(|_, _| 1.0 + 19.0 * unit());
        let u = SVector::<f64, 2>::from_fn(|_, _| 6.0 * unit());
        let nu = SVector::<f64, 1>::from_fn(|_, _| 1.5 * unit());
        assert_eq!(
            twin.step(&x, &u, &nu).unwrap(),
            qt.step(&x, &u, &nu).unwrap()
        );
        let (a, b) = (twin.jacobians(&x, &u, &nu), qt.jacobians(&x, &u, &nu));
        assert!(
            (a.a - b.a).amax() <= 1e-12 * b.a.amax(),
            "{} vs {}",
            a.a,
            b.a
        );
        assert_eq!(a.b_u, b.b_u);
        assert_eq!(a.b_nu, b.b_nu);
    }
    twin_reproduces("quadruple_tank", "40", "");
}

/// Each supported shape dispatches to its dimensions; the list of the error message is
/// the list of arms.
#[test]
fn every_supported_shape_dispatches_and_others_are_refused_with_the_list() {
    for &(n, m, p) in &EQUATION_SHAPES {
        let s = parse(&shaped(n, m, p)).unwrap_or_else(|e| panic!("({n}, {m}, {p}): {e}"));
        assert_eq!(s.dispatch(Dimensions).unwrap(), (n, m, p));
    }
    let e = parse(&shaped(2, 2, 1)).unwrap_err().to_string();
    assert!(e.contains("plant.equations"), "{e}");
    assert!(e.contains("(2, 2, 1)"), "{e}");
    assert!(
        e.contains("(2, 1, 1), (3, 1, 1), (3, 2, 1), (4, 2, 1), (4, 2, 2), (5, 2, 1), (6, 3, 2)"),
        "{e}"
    );
}

/// A scenario of a stable linear equation plant with `n` states, `m` inputs, `p`
/// exogenous inputs (every vector of the right length).
fn shaped(n: usize, m: usize, p: usize) -> String {
    let names = |c: &str, k: usize| (0..k).map(|i| format!("\"{c}{i}\"")).collect::<Vec<_>>();
    let next: Vec<String> = (0..n)
        .map(|i| format!("\"0.9*x{i} + 0.1*u{} + 0.1*w{}\"", i % m, i % p))
        .collect();
    let boxes: String = (0..n)
        .map(|i| format!("x{i} = [-1.0, 1.0]\n"))
        .chain((0..m).map(|i| format!("u{i} = [-1.0, 1.0]\n")))
        .chain((0..p).map(|i| format!("w{i} = [-0.1, 0.1]\n")))
        .collect();
    let zeros = |k: usize| vec!["0.0"; k].join(", ");
    let signals = |k: usize| vec!["{ kind = \"zero\" }"; k].join(", ");
    let channels: String = (0..p)
        .map(|_| "[[disturbance.channels]]\nsignal = { kind = \"zero\" }\n".to_string())
        .collect();
    format!(
        r#"name = "shape"
steps = 5
[plant]
kind = "equations"
[plant.equations]
name = "linear"
time = "discrete"
states = [{}]
inputs = [{}]
exogenous = [{}]
next = [{}]
[plant.equations.box]
{boxes}
[initial]
state = [{}]
[reference]
start = [{}]
input = [{}]
exogenous = [{}]
[controller]
kind = "feedback_ff"
horizon = 3
[disturbance]
seed = 1
{channels}"#,
        names("x", n).join(", "),
        names("u", m).join(", "),
        names("w", p).join(", "),
        next.join(", "),
        zeros(n),
        zeros(n),
        signals(m),
        signals(p),
    )
}

/// The bioreactor scenario with `[plant.equations]` keys replaced.
fn bioreactor_with(from: &str, to: &str) -> String {
    let text = read(&scenarios().join("equations/bioreactor.toml"));
    assert!(text.contains(from), "{from}");
    text.replacen(from, to, 1)
}

/// Each check of a bad equations table is an error at `plant.equations` before any work,
/// with the equation, the column and what to change.
#[test]
fn a_bad_equations_table_is_refused_with_what_to_change() {
    let cases: [(&str, &str, &[&str]); 6] = [
        // A term that is not affine in the input and the exogenous input.
        (
            "\"(S_f - S)*D - mu*X/Y + D0*dSf\"",
            "\"(S_f - S)*D - mu*X/Y + D*dSf\"",
            &["rhs[1]", "not affine in (D, dSf)", "D*dSf"],
        ),
        // A missing box.
        ("dSf = [-0.3, 0.3]\n", "", &["dSf", "box"]),
        // A parse error, with a caret.
        (
            "\"(mu - D)*X\"",
            "\"(mu - D)*X +\"",
            &["rhs[0]", "column", "^"],
        ),
        // An unknown name, with the nearest known name.
        (
            "\"(mu - D)*X\"",
            "\"(muu - D)*X\"",
            &["unknown name `muu`", "mu"],
        ),
        // The number of equations.
        ("    \"(mu - D)*X\",\n", "", &["rhs", "2 states"]),
        // A branching function.
        ("\"(mu - D)*X\"", "\"(mu - D)*abs(X)\"", &["abs", "branch"]),
    ];
    for (from, to, words) in cases {
        let e = parse(&bioreactor_with(from, to)).unwrap_err().to_string();
        assert!(e.contains("plant.equations"), "{e}");
        for w in words {
            assert!(e.contains(w), "missing {w:?} in: {e}");
        }
    }
    // The kind without its table, and a table of another kind.
    let e = parse(&bioreactor_with("[plant.equations]\n", "[plant.nothing]\n"))
        .unwrap_err()
        .to_string();
    assert!(e.contains("nothing"), "{e}");
    let text = read(&scenarios().join("lotka_volterra.toml"))
        .replace("kind = \"lotka_volterra\"", "kind = \"equations\"");
    let e = parse(&text).unwrap_err().to_string();
    assert!(e.contains("plant.lotka_volterra"), "{e}");
    let text = read(&scenarios().join("equations/lotka_volterra.toml"))
        .replace("[plant.equations]", "[plant.x]")
        .replace("[plant.x.box]", "[plant.equations.box]");
    assert!(parse(&text).is_err());
    // A vector of the wrong length for the equations' states.
    let e = parse(&bioreactor_with(
        "state = [1.50, 0.20]",
        "state = [1.5302, 0.1746, 1.0]",
    ))
    .unwrap_err()
    .to_string();
    assert!(e.contains("initial.state"), "{e}");
}

/// The model and true plant of a `[faults.plant.equations]` overlay.
struct Pair;

impl PlantRunner for Pair {
    type Output = (String, Option<String>, f64);

    fn run<Pl, const N: usize, const M: usize, const P: usize>(
        self,
        _scenario: &Scenario,
        plants: PlantPair<Pl>,
    ) -> Result<Self::Output, SimError>
    where
        Pl: Plant<N, M, P> + Clone + Send + Sync + 'static,
    {
        let x = plants.model.state_box().centre();
        let (u, nu) = (plants.model.input_box().centre(), SVector::zeros());
        let moved = (plants.model.step(&x, &u, &nu)? - plants.truth.step(&x, &u, &nu)?).norm();
        Ok((
            plants.model.name().to_string(),
            plants.mismatch.map(|m| m.report()),
            moved,
        ))
    }
}

#[test]
fn an_equation_plant_overlays_its_parameters_as_a_fault() {
    let base = read(&scenarios().join("equations/bioreactor.toml"));
    let s = parse(&format!("{base}\n[faults.plant.equations]\nmu_max = 0.5\n")).unwrap();
    let (name, report, moved) = s.dispatch(Pair).unwrap();
    assert_eq!(name, "bioreactor");
    let report = report.unwrap();
    assert!(report.contains("faults.plant.equations"), "{report}");
    assert!(report.contains("mu_max 0.53 -> 0.5"), "{report}");
    assert!(moved > 1e-6, "{moved}");
    // The same value is no mismatch.
    let s = parse(&format!(
        "{base}\n[faults.plant.equations]\nmu_max = 0.53\n"
    ))
    .unwrap();
    assert_eq!(s.dispatch(Pair).unwrap().1, None);
    for (table, words) in [
        ("mu = 1.0", &["faults.plant.equations.mu", "mu_max"][..]),
        (
            "mu_max = \"x\"",
            &["faults.plant.equations.mu_max", "number"][..],
        ),
        // A constant that moves a denominator's enclosure through 0.
        (
            "K_m = -0.2",
            &["faults.plant.equations", "invalid true plant"][..],
        ),
        (
            "K_m = 0.1\n[faults.plant.cstr]\nq = 1.0",
            &["faults.plant.cstr"][..],
        ),
    ] {
        let e = parse(&format!("{base}\n[faults.plant.equations]\n{table}\n"))
            .unwrap_err()
            .to_string();
        for w in words {
            assert!(e.contains(w), "missing {w:?} in: {e}");
        }
    }
}

/// `ctmpc simulate examples/scenarios/equations/bioreactor.toml` proves its metric and
/// tracks its setpoint change with 0 violations of the printed bounds (the synthesis and
/// the proof take some seconds).
#[test]
fn the_bioreactor_proves_its_metric_and_tracks_the_setpoint_change() {
    let dir = temp_dir("bioreactor");
    let out = dir.display().to_string();
    let report = run_ok(
        &["simulate", "-q", "--out", &out],
        &[&scenarios().join("equations/bioreactor.toml")],
    );
    assert!(report.contains("proven"), "{report}");
    let summary: Value = serde_json::from_str(&read(&dir.join("summary.json"))).unwrap();
    let sc = &summary["scenarios"][0];
    assert_eq!(sc["metric"]["proven"], true, "{sc}");
    let row = &sc["rows"][0];
    assert_eq!(row["fallback_share"]["mean"], 0.0, "{row}");
    assert_eq!(row["inputs_in_box"], true, "{row}");
    let theory = &row["theory"];
    assert_eq!(theory["checked_steps"], 120, "{theory}");
    assert_eq!(theory["euclidean_violations"], 0, "{theory}");
    assert_eq!(theory["distance_violations"], 0, "{theory}");
    // It tracks: the error at the end is far below the initial offset.
    let (e0, end) = (
        theory["e0"].as_f64().unwrap(),
        row["final_error"]["mean"].as_f64().unwrap(),
    );
    assert!(end < 1e-3 * e0, "final error {end} vs e0 {e0}");
}
