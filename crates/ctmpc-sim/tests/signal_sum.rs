//! `sum` signals in scenario files (issue 14, item 4): a disturbance channel made of
//! several parts, the length check of recorded series inside sums, and the refusals of
//! sums that are empty, too deep or too large, named by their dotted key.
#![allow(clippy::unwrap_used, clippy::expect_used)] // tests may unwrap

use std::path::{Path, PathBuf};

use ctmpc_sim::{Scenario, SimError};

fn scenarios_dir() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../../examples/scenarios")
}

/// The paper's scenario with its disturbance signal replaced by `signal`.
fn with_signal(signal: &str) -> String {
    let text = std::fs::read_to_string(scenarios_dir().join("lotka_volterra.toml")).unwrap();
    let from = "signal = { kind = \"sine\", amplitude = 0.1, frequency = 0.1 }";
    assert!(text.contains(from));
    text.replacen(from, &format!("signal = {signal}"), 1)
}

fn parse(text: &str) -> Result<Scenario, SimError> {
    Scenario::parse(text, "test.toml", Path::new("."))
}

/// `{ kind = "sum", parts = [ ... ] }` nested `depth` sums deep around a constant.
fn nested(depth: usize) -> String {
    let mut s = "{ kind = \"constant\", value = 0.1 }".to_string();
    for _ in 0..depth {
        s = format!("{{ kind = \"sum\", parts = [{s}] }}");
    }
    s
}

#[test]
fn a_channel_of_sine_plus_step_realises_their_sum_with_the_papers_noise() {
    let s = parse(&with_signal(
        "{ kind = \"sum\", parts = [ { kind = \"sine\", amplitude = 0.1, frequency = 0.1 }, { kind = \"step\", at = 150, before = 0.0, after = 0.2 } ] }",
    ))
    .unwrap();
    let paper = Scenario::load(&scenarios_dir().join("lotka_volterra.toml")).unwrap();
    let (r, p) = (
        s.realise::<1>(305, None).unwrap(),
        paper.realise::<1>(305, None).unwrap(),
    );
    for k in [0usize, 1, 149, 150, 151, 304] {
        let jump = if k >= 150 { 0.2 } else { 0.0 };
        let det = 0.1 * (0.1 * k as f64).sin() + jump;
        assert!((r.deterministic[k][0] - det).abs() < 1e-15, "k = {k}");
        // Same seed, same noise: the actual disturbance is the paper's plus the step.
        assert!(
            (r.actual[k][0] - p.actual[k][0] - jump).abs() < 1e-15,
            "k = {k}"
        );
    }
}

#[test]
fn a_recorded_series_inside_a_sum_must_cover_the_run() {
    // 12 values for T + N = 305 steps: refused before the run, naming the channel.
    let values = ["0.0"; 12].join(", ");
    let text = with_signal(&format!(
        "{{ kind = \"sum\", parts = [ {{ kind = \"zero\" }}, {{ kind = \"sum\", parts = [ {{ kind = \"series\", values = [{values}] }} ] }} ] }}"
    ));
    let s = parse(&text).unwrap();
    match s.realise::<1>(305, None) {
        Err(SimError::TooShort {
            what, needed, got, ..
        }) => {
            assert!(what.contains("disturbance.channels[0]"), "{what}");
            assert_eq!((needed, got), (305, 12));
        }
        other => panic!("{other:?}"),
    }
    assert!(s.realise::<1>(12, None).is_ok());
    // The same in a reference signal.
    let text = std::fs::read_to_string(scenarios_dir().join("lotka_volterra.toml"))
        .unwrap()
        .replacen(
            "exogenous = [{ kind = \"zero\" }]",
            &format!("exogenous = [{{ kind = \"sum\", parts = [ {{ kind = \"series\", values = [{values}] }} ] }}]"),
            1,
        );
    let s = parse(&text).unwrap();
    let plant = s.lotka_volterra().unwrap();
    match s.reference(&plant, 305) {
        Err(SimError::TooShort { what, got: 12, .. }) => {
            assert!(what.contains("reference.exogenous"), "{what}")
        }
        other => panic!("{other:?}"),
    }
}

/// The key and the reason of an `Invalid` error.
fn invalid(text: &str) -> (String, String) {
    match parse(text) {
        Err(SimError::Invalid { key, reason }) => (key, reason),
        other => panic!("{other:?}"),
    }
}

#[test]
fn empty_too_deep_too_large_and_invalid_sums_are_refused_by_their_key() {
    let (key, reason) = invalid(&with_signal("{ kind = \"sum\", parts = [] }"));
    assert_eq!(key, "disturbance.channels[0].signal");
    assert!(reason.contains("at least one"), "{reason}");

    let (key, reason) = invalid(&with_signal(
        "{ kind = \"sum\", parts = [ { kind = \"zero\" }, { kind = \"sine\", amplitude = nan, frequency = 0.1 } ] }",
    ));
    assert_eq!(key, "disturbance.channels[0].signal.parts[1]");
    assert!(reason.contains("amplitude"), "{reason}");

    parse(&with_signal(&nested(4))).unwrap();
    let (key, reason) = invalid(&with_signal(&nested(5)));
    assert_eq!(
        key,
        format!("disturbance.channels[0].signal{}", ".parts[0]".repeat(4))
    );
    assert!(reason.contains("nested more than 4 deep"), "{reason}");

    let parts = ["{ kind = \"zero\" }"; 65].join(", ");
    let (key, reason) = invalid(&with_signal(&format!(
        "{{ kind = \"sum\", parts = [{parts}] }}"
    )));
    assert_eq!(key, "disturbance.channels[0].signal");
    assert!(reason.contains("more than 64 parts"), "{reason}");

    // Reference signals are checked the same way, under their own key.
    let text = std::fs::read_to_string(scenarios_dir().join("lotka_volterra.toml"))
        .unwrap()
        .replacen(
            "input = [{ kind = \"zero\" }]",
            "input = [{ kind = \"sum\", parts = [] }]",
            1,
        );
    assert_eq!(invalid(&text).0, "reference.input[0]");
}

/// A nest as deep as a file can write is refused with a message (by the reader's own
/// depth limit or by the sum's) and does not overflow the stack of a test thread (2 MiB).
#[test]
fn a_sum_nested_as_deep_as_the_reader_allows_is_refused_without_overflow() {
    for depth in [6, 20, 39, 40, 41, 60, 200, 5000] {
        let text = with_signal(&nested(depth));
        let err = std::thread::Builder::new()
            .stack_size(2 << 20)
            .spawn(move || parse(&text).map(|_| ()).map_err(|e| e.to_string()))
            .unwrap()
            .join()
            .unwrap()
            .unwrap_err();
        assert!(
            err.contains("nested more than 4 deep") || err.contains("recursion"),
            "{depth}: {err}"
        );
    }
}
