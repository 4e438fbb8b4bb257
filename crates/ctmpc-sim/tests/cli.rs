//! The `ctmpc` binary: exit codes, messages, files.
#![allow(clippy::unwrap_used, clippy::expect_used)] // tests may unwrap

use std::path::{Path, PathBuf};
use std::process::Command;

fn ctmpc() -> Command {
    Command::new(env!("CARGO_BIN_EXE_ctmpc"))
}

fn scenarios() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../../examples/scenarios")
}

fn temp_dir(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("ctmpc-cli-{name}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).unwrap();
    d
}

#[test]
fn a_bad_scenario_fails_with_file_line_and_key() {
    let dir = temp_dir("bad");
    let text = std::fs::read_to_string(scenarios().join("lotka_volterra.toml"))
        .unwrap()
        .replace("horizon = 5", "horizon = 5\nhorizn = 6");
    let path = dir.join("bad.toml");
    std::fs::write(&path, &text).unwrap();
    let out = ctmpc()
        .args(["simulate", "-q"])
        .arg(&path)
        .output()
        .unwrap();
    assert!(!out.status.success());
    let err = String::from_utf8_lossy(&out.stderr);
    let line = text.lines().position(|l| l.starts_with("horizn")).unwrap() + 1;
    assert!(err.contains(&format!("bad.toml:{line}:")), "{err}");
    assert!(err.contains("horizn"), "{err}");
}

#[test]
fn synthesize_then_simulate_with_the_metric_file() {
    let dir = temp_dir("run");
    let out = ctmpc()
        .args(["synthesize", "-q", "--out"])
        .arg(&dir)
        .arg(scenarios().join("lotka_volterra.toml"))
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let metric = dir.join("lotka_volterra_metric.json");
    assert!(std::fs::metadata(&metric).unwrap().len() > 1000);
    let report = String::from_utf8_lossy(&out.stdout);
    assert!(report.contains("sqrt(m_hi/m_lo)"), "{report}");

    let out = ctmpc()
        .args([
            "simulate",
            "-q",
            "--steps",
            "25",
            "--controller",
            "feedback_ff",
            "--out",
        ])
        .arg(&dir)
        .arg("--metric")
        .arg(&metric)
        .arg(scenarios().join("lotka_volterra_offset.toml"))
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let report = String::from_utf8_lossy(&out.stdout);
    assert!(report.contains("read from"), "{report}");
    assert!(report.contains("exponential bound"), "{report}");
    assert!(report.contains("L2 ratio"), "{report}");
    for f in [
        "feedback_ff.csv",
        "feedback_ff.json",
        "feedback_ff_states.png",
        "feedback_ff_distance.svg",
    ] {
        let p = dir.join(format!("lotka_volterra_offset_{f}"));
        assert!(std::fs::metadata(&p).unwrap().len() > 0, "{}", p.display());
    }
    // A metric file synthesised with another beta is refused with a message.
    let text = std::fs::read_to_string(scenarios().join("lotka_volterra.toml"))
        .unwrap()
        .replace("[metric]\nbeta = 0.1", "[metric]\nbeta = 0.2");
    let other = dir.join("beta.toml");
    std::fs::write(&other, text).unwrap();
    let out = ctmpc()
        .args(["simulate", "-q", "--steps", "5", "--metric"])
        .arg(&metric)
        .arg(&other)
        .output()
        .unwrap();
    assert!(!out.status.success());
    assert!(String::from_utf8_lossy(&out.stderr).contains("beta = 0.1"));
}

/// Keeping control is the default: a disturbance beyond `V` that drives the state out of
/// the metric's domain ends with exit code 0 and a report of the degraded steps; with
/// `--strict` the same run stops at its first fault with exit code 1.
#[test]
fn faults_exit_zero_unless_strict() {
    let dir = temp_dir("strict");
    let metric = Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("../../crates/ctmpc-metric/tests/data/lv_metric_proven.json");
    let run = |strict: bool| {
        let mut c = ctmpc();
        c.args(["simulate", "-q", "--steps", "160", "--out"])
            .arg(&dir)
            .arg("--metric")
            .arg(&metric);
        if strict {
            c.arg("--strict");
        }
        c.arg(scenarios().join("faults/disturbance_beyond_v.toml"))
            .output()
            .unwrap()
    };
    let kept = run(false);
    let report = String::from_utf8_lossy(&kept.stdout);
    assert!(
        kept.status.success(),
        "{report}{}",
        String::from_utf8_lossy(&kept.stderr)
    );
    assert!(report.contains("160 steps\n"), "{report}");
    assert!(report.contains("degraded steps (control kept"), "{report}");
    assert!(report.contains("domain"), "{report}");
    let strict = run(true);
    assert_eq!(strict.status.code(), Some(1));
    let err = String::from_utf8_lossy(&strict.stderr);
    assert!(err.contains("stopped at step"), "{err}");
}
