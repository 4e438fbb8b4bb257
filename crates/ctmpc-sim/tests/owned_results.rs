//! Results you can trust after the fact (issue 25): the same record under any load, two
//! runs into one folder, interrupts and kills, inputs checked before any work.
#![allow(clippy::unwrap_used, clippy::expect_used)] // tests may unwrap

use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Arc;
use std::time::{Duration, Instant};

fn ctmpc() -> Command {
    Command::new(env!("CARGO_BIN_EXE_ctmpc"))
}

fn scenarios() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../../examples/scenarios")
}

fn temp_dir(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("ctmpc-owned-{name}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).unwrap();
    d
}

/// The LV metric, synthesised once per test that needs it (about 2 s).
fn lv_metric(dir: &Path) -> PathBuf {
    let out = ctmpc()
        .args(["synthesize", "-q", "--out"])
        .arg(dir)
        .arg(scenarios().join("lotka_volterra.toml"))
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    dir.join("lotka_volterra_metric.json")
}

/// The LV offset scenario with its output folder set to `out` and `extra` appended; the
/// reference starts at the equilibrium's neighbour (0.999, 1.001), whose orbit stays in
/// the box for any number of steps (the paper's (0.99, 0.99) leaves it after 849).
fn lv_offset_in(dir: &Path, out: &Path, extra: &str) -> PathBuf {
    let text = std::fs::read_to_string(scenarios().join("lotka_volterra_offset.toml"))
        .unwrap()
        .replace("start = [0.99, 0.99]", "start = [0.999, 1.001]")
        .replace(
            "dir = \"out\"",
            &format!("dir = {:?}", out.display().to_string()),
        );
    let path = dir.join("lv.toml");
    std::fs::write(&path, format!("{text}\n{extra}")).unwrap();
    path
}

/// Names in `dir` (not recursive), sorted.
fn names(dir: &Path) -> Vec<String> {
    let mut v: Vec<String> = std::fs::read_dir(dir)
        .map(|r| {
            r.flatten()
                .map(|e| e.file_name().to_string_lossy().into_owned())
                .collect()
        })
        .unwrap_or_default();
    v.sort();
    v
}

/// No temporary file (`.ctmpc-{pid}.part.*`) and no lock left in `out`.
fn assert_nothing_left(out: &Path) {
    let left = names(out);
    assert!(
        !left
            .iter()
            .any(|n| n.contains(".part.") || n == ".ctmpc.lock"),
        "{left:?}"
    );
}

/// A CSV without its `step_time_s` column (the one column that may differ between runs).
fn without_step_time(csv: &str) -> Vec<Vec<String>> {
    let mut lines = csv.lines();
    let header: Vec<&str> = lines.next().unwrap().split(',').collect();
    let col = header.iter().position(|h| *h == "step_time_s").unwrap();
    std::iter::once(csv.lines().next().unwrap())
        .chain(lines)
        .map(|l| {
            l.split(',')
                .enumerate()
                .filter(|(i, _)| *i != col)
                .map(|(_, v)| v.to_string())
                .collect()
        })
        .collect()
}

/// Busy threads for at most `limit`, stopped when the returned flag is set.
fn cpu_hogs(n: usize, limit: Duration) -> (Arc<AtomicBool>, Vec<std::thread::JoinHandle<()>>) {
    let stop = Arc::new(AtomicBool::new(false));
    let handles = (0..n)
        .map(|_| {
            let stop = Arc::clone(&stop);
            std::thread::spawn(move || {
                let t0 = Instant::now();
                let mut x = 1.0f64;
                while !stop.load(Ordering::Relaxed) && t0.elapsed() < limit {
                    for _ in 0..10_000 {
                        x = (x * 1.000_000_1).sin() + 1.0;
                    }
                }
                std::hint::black_box(x);
            })
        })
        .collect();
    (stop, handles)
}

#[test]
fn the_record_does_not_depend_on_machine_load() {
    let dir = temp_dir("load");
    let metric = lv_metric(&dir);
    let run = |out: &Path, threads: &str| {
        let scenario = lv_offset_in(&dir, out, "");
        let o = ctmpc()
            .args([
                "compare",
                "-q",
                "--seeds",
                "2",
                "--controllers",
                "ccmpc",
                "--threads",
            ])
            .arg(threads)
            .arg("--metric")
            .arg(&metric)
            .arg(&scenario)
            .output()
            .unwrap();
        assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
        let csv = names(out)
            .into_iter()
            .find(|n| n.ends_with("_ccmpc.csv"))
            .unwrap_or_else(|| panic!("no CSV in {:?}", names(out)));
        std::fs::read_to_string(out.join(csv)).unwrap()
    };
    let idle = run(&dir.join("idle"), "1");
    let (stop, hogs) = cpu_hogs(4, Duration::from_secs(120));
    let loaded = run(&dir.join("loaded"), "2");
    stop.store(true, Ordering::Relaxed);
    for h in hogs {
        h.join().unwrap();
    }
    let (a, b) = (without_step_time(&idle), without_step_time(&loaded));
    assert_eq!(a.len(), b.len());
    for (i, (ra, rb)) in a.iter().zip(&b).enumerate() {
        assert_eq!(ra, rb, "line {i} differs under load");
    }
}

#[test]
fn a_second_run_into_a_busy_folder_is_refused_or_waits_and_both_results_are_whole() {
    let dir = temp_dir("two");
    let metric = lv_metric(&dir);
    let out = dir.join("out");
    let scenario = lv_offset_in(&dir, &out, "");
    let start = |wait: bool| {
        let mut c = ctmpc();
        c.args(["simulate", "-q", "--steps", "3000", "--metric"])
            .arg(&metric)
            .arg(&scenario)
            .stdout(Stdio::piped())
            .stderr(Stdio::piped());
        if wait {
            c.arg("--wait");
        }
        c.spawn().unwrap()
    };
    let first = start(false);
    // The second starts once the first holds the folder.
    let t0 = Instant::now();
    while !out.join(".ctmpc.lock").exists() && t0.elapsed() < Duration::from_secs(30) {
        std::thread::sleep(Duration::from_millis(5));
    }
    let second = start(false).wait_with_output().unwrap();
    let first = first.wait_with_output().unwrap();
    assert!(
        first.status.success(),
        "{}",
        String::from_utf8_lossy(&first.stderr)
    );
    let err = String::from_utf8_lossy(&second.stderr);
    if !second.status.success() {
        assert!(err.contains("in use by process"), "{err}");
    }
    // Then one that waits: it completes after the other.
    let a = start(false);
    while !out.join(".ctmpc.lock").exists() && t0.elapsed() < Duration::from_secs(60) {
        std::thread::sleep(Duration::from_millis(5));
    }
    let b = start(true).wait_with_output().unwrap();
    let a = a.wait_with_output().unwrap();
    assert!(a.status.success(), "{}", String::from_utf8_lossy(&a.stderr));
    assert!(b.status.success(), "{}", String::from_utf8_lossy(&b.stderr));
    // Whole files: every CSV line as wide as the header, the JSON parses.
    let csv = std::fs::read_to_string(out.join("lotka_volterra_offset_ccmpc.csv")).unwrap();
    let width = csv.lines().next().unwrap().split(',').count();
    assert!(csv.lines().all(|l| l.split(',').count() == width));
    assert_eq!(csv.lines().count(), 3001);
    let json = std::fs::read_to_string(out.join("lotka_volterra_offset_ccmpc.json")).unwrap();
    serde_json::from_str::<serde_json::Value>(&json).unwrap();
    let summary = std::fs::read_to_string(out.join("summary.json")).unwrap();
    serde_json::from_str::<serde_json::Value>(&summary).unwrap();
    assert_nothing_left(&out);
}

/// A complete 50-step run of `scenario` (its previous results for the tests that follow).
fn short_run(metric: &Path, scenario: &Path) -> std::process::Output {
    let o = ctmpc()
        .args(["simulate", "-q", "--steps", "50", "--metric"])
        .arg(metric)
        .arg(scenario)
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    o
}

/// Send `signal` (`-INT`, `-KILL`) to a process through the system's `kill`.
fn kill(pid: u32, signal: &str) {
    let ok = Command::new("kill")
        .arg(signal)
        .arg(pid.to_string())
        .status()
        .unwrap();
    assert!(ok.success());
}

/// Start a long streamed run into `out` and wait until it has written a part file.
fn start_long_run(metric: &Path, scenario: &Path, out: &Path) -> std::process::Child {
    let child = ctmpc()
        .args(["simulate", "-q", "--steps", "400000", "--metric"])
        .arg(metric)
        .arg(scenario)
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    let t0 = Instant::now();
    loop {
        let grown = names(out).iter().any(|n| {
            n.contains(".part.") && std::fs::metadata(out.join(n)).map_or(0, |m| m.len()) > 100_000
        });
        if grown || t0.elapsed() > Duration::from_secs(60) {
            break;
        }
        std::thread::sleep(Duration::from_millis(20));
    }
    child
}

#[test]
fn an_interrupt_writes_the_steps_run_so_far_marked_and_keeps_the_previous_results() {
    let dir = temp_dir("sigint");
    let metric = lv_metric(&dir);
    let out = dir.join("out");
    let scenario = lv_offset_in(&dir, &out, "");
    short_run(&metric, &scenario);
    let before_csv = std::fs::read(out.join("lotka_volterra_offset_ccmpc.csv")).unwrap();
    let before_summary = std::fs::read(out.join("summary.json")).unwrap();

    let child = start_long_run(&metric, &scenario, &out);
    kill(child.id(), "-INT");
    let t0 = Instant::now();
    let o = child.wait_with_output().unwrap();
    assert!(
        t0.elapsed() < Duration::from_secs(30),
        "the stop took {:?}",
        t0.elapsed()
    );
    assert_eq!(
        o.status.code(),
        Some(130),
        "{}",
        String::from_utf8_lossy(&o.stderr)
    );
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(err.contains("interrupted at step"), "{err}");
    // The previous complete results are untouched.
    assert_eq!(
        std::fs::read(out.join("lotka_volterra_offset_ccmpc.csv")).unwrap(),
        before_csv
    );
    assert_eq!(
        std::fs::read(out.join("summary.json")).unwrap(),
        before_summary
    );
    // The interrupted run's files are whole and say so.
    let csv =
        std::fs::read_to_string(out.join("lotka_volterra_offset_ccmpc.interrupted.csv")).unwrap();
    let width = csv.lines().next().unwrap().split(',').count();
    let rows = csv.lines().filter(|l| !l.starts_with('#')).count() - 1;
    assert!(rows > 100 && rows < 400_000, "{rows}");
    assert!(
        csv.lines()
            .filter(|l| !l.starts_with('#'))
            .all(|l| l.split(',').count() == width),
        "a cut line"
    );
    assert!(
        csv.lines().any(|l| l.starts_with("# interrupted at step")),
        "no mark"
    );
    let json: serde_json::Value = serde_json::from_str(
        &std::fs::read_to_string(out.join("lotka_volterra_offset_ccmpc.interrupted.json")).unwrap(),
    )
    .unwrap();
    assert_eq!(
        json["outcome"]["outcome"], "interrupted",
        "{}",
        json["outcome"]
    );
    assert_eq!(json["outcome"]["step"].as_u64(), Some(rows as u64));
    let summary: serde_json::Value = serde_json::from_str(
        &std::fs::read_to_string(out.join("summary.interrupted.json")).unwrap(),
    )
    .unwrap();
    assert_eq!(summary["outcome"], "interrupted", "{summary}");
    assert_nothing_left(&out);
}

#[test]
fn a_kill_keeps_the_previous_results_and_the_next_run_cleans_up() {
    let dir = temp_dir("sigkill");
    let metric = lv_metric(&dir);
    let out = dir.join("out");
    let scenario = lv_offset_in(&dir, &out, "");
    short_run(&metric, &scenario);
    let before = std::fs::read(out.join("lotka_volterra_offset_ccmpc.csv")).unwrap();
    let mut child = start_long_run(&metric, &scenario, &out);
    kill(child.id(), "-KILL");
    let _ = child.wait();
    assert_eq!(
        std::fs::read(out.join("lotka_volterra_offset_ccmpc.csv")).unwrap(),
        before
    );
    assert!(
        out.join(".ctmpc.lock").exists(),
        "the killed run's lock stays behind"
    );
    let again = short_run(&metric, &scenario);
    let err = String::from_utf8_lossy(&again.stderr);
    assert!(err.contains("no longer running"), "{err}");
    assert_nothing_left(&out);
}

/// `cstr_economic.toml` (a priced scenario whose metric takes seconds to synthesise) with
/// the name `name`, its output in `out`, and each `(from, to)` edit applied (each must
/// apply), written into `dir`.
fn cstr_economic_in(dir: &Path, name: &str, edits: &[(&str, &str)]) -> PathBuf {
    let mut text = std::fs::read_to_string(scenarios().join("cstr_economic.toml"))
        .unwrap()
        .replace("name = \"cstr_economic\"", &format!("name = \"{name}\""));
    for (from, to) in edits {
        assert!(text.contains(from), "{from}");
        text = text.replace(from, to);
    }
    let path = dir.join(format!("{}.toml", &name[..name.len().min(40)]));
    std::fs::write(&path, text).unwrap();
    path
}

/// `ctmpc simulate` of `scenario` into `out` (plus `extra` arguments) that must fail
/// before any work: at once (the metric's synthesis alone takes seconds, more under
/// load; 5 s is far above a refusal's few milliseconds), with `expect` in its message,
/// no file in `out`.
fn assert_refused_before_any_work(args: &[&str], scenario: &Path, out: &Path, expect: &[&str]) {
    let t0 = Instant::now();
    let o = ctmpc()
        .args(args)
        .arg("--out")
        .arg(out)
        .arg(scenario)
        .output()
        .unwrap();
    let took = t0.elapsed();
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(!o.status.success(), "{err}");
    for e in expect {
        assert!(err.contains(e), "`{e}` not in: {err}");
    }
    assert!(
        took < Duration::from_secs(5),
        "refused after {took:?}: {err}"
    );
    let left: Vec<String> = names(out)
        .into_iter()
        .filter(|n| n != ".ctmpc.lock")
        .collect();
    assert!(left.is_empty(), "files written: {left:?}");
    assert_nothing_left(out);
}

#[test]
fn price_and_series_files_names_and_paths_are_checked_before_any_work() {
    let dir = temp_dir("late-checks");
    let out = dir.join("out");
    let price_sine =
        "signal = { kind = \"sine\", amplitude = 0.15, frequency = 0.0628319, offset = 0.30 }";
    let simulate = ["simulate", "-q"];
    // A missing price file.
    let s = cstr_economic_in(
        &dir,
        "missing",
        &[(price_sine, "csv = { path = \"nope.csv\" }")],
    );
    assert_refused_before_any_work(&simulate, &s, &out, &["nope.csv"]);
    // A short one: 100 values where T + N + 1 = 200 + 10 + 1 = 211 are read.
    std::fs::write(dir.join("short.csv"), "0.3\n".repeat(100)).unwrap();
    let s = cstr_economic_in(
        &dir,
        "short",
        &[(price_sine, "csv = { path = \"short.csv\" }")],
    );
    assert_refused_before_any_work(
        &simulate,
        &s,
        &out,
        &["holds 100 values", "needs 211 (T + N + 1 = 200 + 10 + 1"],
    );
    // One with a value that is not a number.
    std::fs::write(
        dir.join("nan.csv"),
        "0.3\n".repeat(150) + "NaN\n" + &"0.3\n".repeat(100),
    )
    .unwrap();
    let s = cstr_economic_in(&dir, "nan", &[(price_sine, "csv = { path = \"nan.csv\" }")]);
    assert_refused_before_any_work(&simulate, &s, &out, &["nan.csv:151", "not a finite number"]);
    // A disturbance series too short for the run: T + N = 200 + 10.
    std::fs::write(dir.join("nu.csv"), "0.0\n".repeat(50)).unwrap();
    let s = cstr_economic_in(
        &dir,
        "short_nu",
        &[(
            "signal = { kind = \"sine\", amplitude = 2.0, frequency = 0.05 }",
            "csv = { path = \"nu.csv\" }",
        )],
    );
    assert_refused_before_any_work(
        &simulate,
        &s,
        &out,
        &["disturbance.channels[0]", "needs 210 (T + N = 200 + 10"],
    );
    // Finite parameters whose value is not finite over the run: sin(-1e308 k) from k = 2.
    let s = cstr_economic_in(
        &dir,
        "frequency",
        &[("frequency = 0.0628319", "frequency = -1e308")],
    );
    assert_refused_before_any_work(&simulate, &s, &out, &["cost.price", "NaN at step 2"]);
    // A name too long for a file name.
    let long = "a".repeat(300);
    let s = cstr_economic_in(&dir, &long, &[]);
    assert_refused_before_any_work(&simulate, &s, &out, &["`name`", "300 characters"]);
    // A results page under a regular file.
    let file = dir.join("regular_file");
    std::fs::write(&file, "x").unwrap();
    let s = cstr_economic_in(&dir, "results", &[]);
    let results = file.join("results.md");
    assert_refused_before_any_work(
        &["compare", "-q", "--results", results.to_str().unwrap()],
        &s,
        &out,
        &["regular_file"],
    );
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn two_scenarios_into_one_folder_keep_both_summaries() {
    let dir = temp_dir("two-scenarios");
    let out = dir.join("out");
    let metric = lv_metric(&dir);
    let a = lv_offset_in(&dir, &out, "");
    let b_text = std::fs::read_to_string(&a)
        .unwrap()
        .replace("name = \"lotka_volterra_offset\"", "name = \"second\"");
    let b = dir.join("second.toml");
    std::fs::write(&b, b_text).unwrap();
    short_run(&metric, &a);
    short_run(&metric, &b);
    let read = |name: &str| -> serde_json::Value {
        serde_json::from_str(&std::fs::read_to_string(out.join(name)).unwrap()).unwrap()
    };
    let scenario_of = |v: &serde_json::Value| v["scenarios"][0]["scenario"].clone();
    assert_eq!(scenario_of(&read("summary.json")), "second");
    assert_eq!(
        scenario_of(&read("lotka_volterra_offset.summary.json")),
        "lotka_volterra_offset"
    );
    assert_eq!(scenario_of(&read("second.summary.json")), "second");
    // The last command's summary and its scenario's own file hold the same figures.
    assert_eq!(read("summary.json"), read("second.summary.json"));
    assert_nothing_left(&out);
    let _ = std::fs::remove_dir_all(&dir);
}
