//! The scenario's metric search and cache: `[metric] beta = "max"` and the `"auto"` keys,
//! the cache (a hit says "from cache", a changed parameter misses, a corrupted entry is
//! refused and re-synthesised, concurrent writers leave a loadable entry) and the
//! diagnosis of a `beta` that does not prove (one error naming a proven smaller beta and a
//! binding point, no metric file).
#![allow(clippy::unwrap_used, clippy::expect_used)] // tests may unwrap

use std::path::{Path, PathBuf};
use std::process::Command;

use ctmpc_metric::{BetaTarget, NoProgress};
use ctmpc_sim::scenario::{Auto, BetaChoice};
use ctmpc_sim::{obtain_metric_with, MetricOptions, MetricOrigin, Scenario, SimError};

fn scenarios_dir() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../../examples/scenarios")
}

fn paper_text() -> String {
    std::fs::read_to_string(scenarios_dir().join("lotka_volterra.toml")).unwrap()
}

fn parse(text: &str) -> Result<Scenario, SimError> {
    Scenario::parse(text, "test.toml", Path::new("."))
}

/// Lotka-Volterra on the small box [0.8, 1.2]^2 with a constant `W` at `beta = 0.5`: each
/// synthesis and proof takes a fraction of a second; `beta` up to about 0.95 proves, 0.99
/// does not.
fn small_lv_text() -> String {
    paper_text()
        .replace("x_lo = 0.1", "x_lo = 0.8")
        .replace("x_hi = 2.0", "x_hi = 1.2")
        .replace(
            "\nbeta = 0.1\n",
            "\nbeta = 0.5\n\n[metric.synthesis]\nw_degree = 0\nl_degree = 1\ngrid_per_dim = 4\n",
        )
}

/// A fresh, empty folder for one test.
fn temp_dir(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("ctmpc-search-{name}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).unwrap();
    d
}

fn cached(cache: &Path) -> MetricOptions<'static> {
    MetricOptions {
        cache: Some(cache.to_path_buf()),
        progress: &NoProgress,
        diagnose_search: true,
    }
}

/// The cache entries in `dir` (no temporary files left behind).
fn entries(dir: &Path) -> Vec<PathBuf> {
    let mut v: Vec<PathBuf> = std::fs::read_dir(dir)
        .map(|r| r.flatten().map(|e| e.path()).collect())
        .unwrap_or_default();
    v.sort();
    v
}

#[test]
fn metric_keys_beta_max_and_auto_parse_and_bad_values_name_the_key() {
    let s = parse(&paper_text().replace(
        "\nbeta = 0.1\n",
        "\nbeta = \"max\"\nbeta_tolerance = 0.1\nbeta_min = 0.001\nw_degree = \"auto\"\nw_states = \"auto\"\n",
    ))
    .unwrap();
    assert_eq!(s.metric.beta, BetaChoice::Max);
    assert_eq!(s.metric.w_degree, Some(Auto::Auto));
    let search = s.metric.search();
    assert_eq!(search.beta, BetaTarget::Max);
    assert_eq!((search.beta_tolerance, search.beta_min), (0.1, 0.001));
    assert!(search.w_degree_auto && search.w_states_auto && s.metric.searches());
    // The search starts at the preset's beta.
    assert_eq!(s.metric.settings(s.plant.kind).beta, 0.1);

    // A number still works, and sets the settings' values.
    let s = parse(&paper_text().replace(
        "\nbeta = 0.1\n",
        "\nbeta = 0.2\nw_degree = 2\nw_states = [1]\n",
    ))
    .unwrap();
    assert_eq!(s.metric.beta, 0.2);
    let settings = s.metric.settings(s.plant.kind);
    assert_eq!(
        (settings.beta, settings.w_degree, settings.w_states),
        (0.2, 2, Some(vec![1]))
    );
    assert!(!s.metric.searches());
    assert_eq!(s.metric.search().beta, BetaTarget::Fixed);

    for (text, key) in [
        ("beta = \"fast\"", "metric.beta"),
        (
            "beta = \"max\"\nbeta_tolerance = 0.0",
            "metric.beta_tolerance",
        ),
        ("beta = \"max\"\nbeta_min = 2.0", "metric.beta_min"),
        ("w_degree = \"sometimes\"", "metric.w_degree"),
    ] {
        let err =
            parse(&paper_text().replace("\nbeta = 0.1\n", &format!("\n{text}\n"))).unwrap_err();
        let msg = err.to_string();
        assert!(msg.contains(key), "{text}: {msg}");
    }
    assert_eq!(BetaChoice::parse("max"), Ok(BetaChoice::Max));
    assert_eq!(BetaChoice::parse("0.05"), Ok(BetaChoice::Value(0.05)));
    assert!(BetaChoice::parse("often").is_err());
}

#[test]
fn a_cache_hit_says_from_cache_and_a_changed_parameter_misses() {
    let cache = temp_dir("hit");
    let s = parse(&small_lv_text()).unwrap();
    let plant = s.lotka_volterra().unwrap();
    let first = obtain_metric_with(&s, &plant, &cached(&cache)).unwrap();
    assert!(matches!(first.origin, MetricOrigin::Synthesised { .. }));
    assert!(
        first
            .notes
            .iter()
            .any(|n| n.starts_with("cache: stored as")),
        "{:?}",
        first.notes
    );
    let files = entries(&cache);
    assert_eq!(files.len(), 1, "one entry, no temporary file: {files:?}");

    let second = obtain_metric_with(&s, &plant, &cached(&cache)).unwrap();
    let MetricOrigin::Cached { key, path, .. } = &second.origin else {
        panic!("expected a cache hit, got {:?}", second.origin);
    };
    assert_eq!(path, &files[0]);
    assert!(path.to_string_lossy().contains(key.as_str()));
    // The same metric, bit for bit, checked like a metric file.
    assert_eq!(second.metric, first.metric);
    let text = ctmpc_sim::app::metric_report(&second.metric, &second.origin);
    assert!(
        text.contains("from cache") && text.contains(key.as_str()),
        "{text}"
    );

    // One plant parameter changed: another key, so a miss.
    let changed = parse(&small_lv_text().replace("nu_max = 0.5", "nu_max = 0.45")).unwrap();
    let third = obtain_metric_with(
        &changed,
        &changed.lotka_volterra().unwrap(),
        &cached(&cache),
    )
    .unwrap();
    assert!(
        matches!(third.origin, MetricOrigin::Synthesised { .. }),
        "{:?}",
        third.origin
    );
    assert_eq!(entries(&cache).len(), 2);
    let _ = std::fs::remove_dir_all(&cache);
}

#[test]
fn a_corrupted_cache_entry_is_refused_and_synthesised_again() {
    let cache = temp_dir("corrupt");
    let text = small_lv_text();
    let s = parse(&text).unwrap();
    let plant = s.lotka_volterra().unwrap();
    let first = obtain_metric_with(&s, &plant, &cached(&cache)).unwrap();
    let path = entries(&cache).pop().unwrap();
    // Edit one coefficient of the stored metric: its proof record no longer matches.
    let entry = std::fs::read_to_string(&path).unwrap();
    let mut json: serde_json::Value = serde_json::from_str(&entry).unwrap();
    let metric = json["metric"].as_str().unwrap().to_string();
    let mut m: serde_json::Value = serde_json::from_str(&metric).unwrap();
    let c = &mut m["l"]["coeffs"][0][0];
    *c = serde_json::json!(c.as_f64().unwrap() * 1.5 + 0.1);
    json["metric"] = serde_json::Value::String(m.to_string());
    std::fs::write(&path, json.to_string()).unwrap();
    let again = obtain_metric_with(&s, &plant, &cached(&cache)).unwrap();
    assert!(
        matches!(again.origin, MetricOrigin::Synthesised { .. }),
        "an edited entry must not be trusted: {:?}",
        again.origin
    );
    assert!(
        again.notes.iter().any(|n| n.contains("refused")),
        "{:?}",
        again.notes
    );
    assert_eq!(
        (&again.metric.w, &again.metric.l),
        (&first.metric.w, &first.metric.l)
    );
    // Truncated (a torn write): refused too; the synthesis rewrote the entry, which now hits.
    std::fs::write(&path, &entry[..entry.len() / 2]).unwrap();
    let torn = obtain_metric_with(&s, &plant, &cached(&cache)).unwrap();
    assert!(matches!(torn.origin, MetricOrigin::Synthesised { .. }));
    let hit = obtain_metric_with(&s, &plant, &cached(&cache)).unwrap();
    assert!(matches!(hit.origin, MetricOrigin::Cached { .. }));
    let _ = std::fs::remove_dir_all(&cache);
}

#[test]
fn concurrent_writers_leave_one_loadable_entry() {
    let cache = temp_dir("concurrent");
    let text = small_lv_text();
    let s = parse(&text).unwrap();
    let plant = s.lotka_volterra().unwrap();
    let (sr, pr, cr) = (&s, &plant, &cache);
    std::thread::scope(|scope| {
        let runs: Vec<_> = (0..3)
            .map(|_| scope.spawn(move || obtain_metric_with(sr, pr, &cached(cr))))
            .collect();
        for r in runs {
            r.join().unwrap().unwrap();
        }
    });
    let files = entries(&cache);
    assert_eq!(files.len(), 1, "one entry, no temporary file: {files:?}");
    let hit = obtain_metric_with(&s, &plant, &cached(&cache)).unwrap();
    assert!(matches!(hit.origin, MetricOrigin::Cached { .. }));
    let _ = std::fs::remove_dir_all(&cache);
}

fn ctmpc() -> Command {
    Command::new(env!("CARGO_BIN_EXE_ctmpc"))
}

/// Write [`small_lv_text`] into `dir`.
fn small_lv(dir: &Path) -> PathBuf {
    let path = dir.join("small_lv.toml");
    std::fs::write(&path, small_lv_text()).unwrap();
    path
}

#[test]
fn an_infeasible_beta_is_diagnosed_in_one_error_and_writes_no_file() {
    let dir = temp_dir("diagnose");
    let scenario = small_lv(&dir);
    let out = dir.join("out");
    let run = |extra: &[&str]| {
        ctmpc()
            .args(["synthesize", "-q", "--beta", "0.99", "--out"])
            .arg(&out)
            .args(extra)
            .arg(&scenario)
            .output()
            .unwrap()
    };
    let o = run(&[]);
    assert!(!o.status.success());
    let err = String::from_utf8_lossy(&o.stderr);
    assert_eq!(err.lines().count(), 1, "one error: {err}");
    assert!(err.contains("no proven metric at beta = 0.99"), "{err}");
    // A proven smaller beta, named and really smaller.
    let named = err
        .split("the largest beta that proved with these settings is ")
        .nth(1)
        .and_then(|r| r.split_whitespace().next())
        .and_then(|b| b.parse::<f64>().ok())
        .unwrap_or_else(|| panic!("no proven beta named: {err}"));
    assert!(named > 0.1 && named < 0.99, "{err}");
    // A binding point (x, u, nu) and the advice in order, starting with that beta.
    assert!(err.contains("the LMI binds at x = ["), "{err}");
    assert!(err.contains(", u = [") && err.contains(", nu = ["), "{err}");
    assert!(err.contains("(1) lower beta to"), "{err}");
    assert!(
        !out.join("lotka_volterra_metric.json").exists(),
        "a synthesis that does not prove writes no metric file"
    );
    assert!(
        !out.join(".cache").join("metrics").exists()
            || entries(&out.join(".cache").join("metrics")).is_empty(),
        "nor a cache entry"
    );
    // --no-search: the error says the search was skipped and names no beta.
    let o = run(&["--no-search"]);
    assert!(!o.status.success());
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(
        err.contains("the search for a smaller beta was skipped"),
        "{err}"
    );
    assert!(!err.contains("the largest beta that proved"), "{err}");
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn beta_max_reports_its_bracket_attempts_and_progress() {
    let dir = temp_dir("max");
    let scenario = small_lv(&dir);
    let out = dir.join("out");
    // Not quiet, standard error not a terminal: the progress comes as lines.
    let o = ctmpc()
        .args(["synthesize", "--beta", "max", "--out"])
        .arg(&out)
        .arg(&scenario)
        .output()
        .unwrap();
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(o.status.success(), "{err}");
    let report = String::from_utf8_lossy(&o.stdout);
    assert!(report.contains("search: chose beta"), "{report}");
    assert!(report.contains("bracket [proven"), "{report}");
    // Every attempt printed as it ends, with the elapsed time, and the SDP rounds.
    assert!(err.contains(" s] metric search: beta = "), "{err}");
    assert!(err.contains(" s] SDP round 0:"), "{err}");
    let attempts = err.matches("metric search: beta = ").count();
    // The metric file's report holds the search: the bracket to the tolerance.
    let text = std::fs::read_to_string(out.join("lotka_volterra_metric.json")).unwrap();
    let m: serde_json::Value = serde_json::from_str(&text).unwrap();
    let search = &m["report"]["search"];
    let (proven, refuted, tol) = (
        search["proven_beta"].as_f64().unwrap(),
        search["refuted_beta"].as_f64().unwrap(),
        search["beta_tolerance"].as_f64().unwrap(),
    );
    assert_eq!(
        m["beta"].as_f64().unwrap(),
        search["chosen_beta"].as_f64().unwrap()
    );
    assert!(proven > 0.5 && refuted > proven && refuted <= proven * (1.0 + tol) * (1.0 + 1e-12));
    assert_eq!(search["attempts"].as_array().unwrap().len(), attempts);
    // The usable beta (inputs in U on the reference region) is reported beside it.
    assert!(search["usable_beta"].as_f64().is_some(), "{search}");

    // The same again: from the cache, and its report still carries the search.
    let o = ctmpc()
        .args(["synthesize", "-q", "--beta", "max", "--out"])
        .arg(&out)
        .arg(&scenario)
        .output()
        .unwrap();
    let report = String::from_utf8_lossy(&o.stdout);
    assert!(
        o.status.success() && report.contains("from cache: key "),
        "{report}"
    );
    assert!(report.contains("search: chose beta"), "{report}");
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn summary_json_records_a_search_and_not_a_single_synthesis() {
    let dir = temp_dir("summary");
    let text = std::fs::read_to_string(small_lv(&dir)).unwrap();
    let fixed = parse(&text).unwrap();
    let plant = fixed.lotka_volterra().unwrap();
    let none = MetricOptions::default();
    let got = obtain_metric_with(&fixed, &plant, &none).unwrap();
    let info = ctmpc_sim::results::MetricInfo::of(&got.metric, &got.origin, "");
    assert!(info.search.is_none(), "a fixed beta records no search");
    let json = serde_json::to_value(&info).unwrap();
    assert!(json.get("search").is_none(), "and writes no key: {json}");

    let max = parse(&text.replace("\nbeta = 0.5\n", "\nbeta = \"max\"\n")).unwrap();
    let got = obtain_metric_with(&max, &plant, &none).unwrap();
    let info = ctmpc_sim::results::MetricInfo::of(&got.metric, &got.origin, "");
    let search = info.search.as_ref().expect("beta = max records its search");
    assert_eq!(search.chosen_beta, got.metric.beta);
    assert!(search.refuted_beta.is_some() && search.attempts.len() > 2);
    // An older summary without the key still loads.
    let mut json = serde_json::to_value(&info).unwrap();
    json.as_object_mut().unwrap().remove("search");
    let old: ctmpc_sim::results::MetricInfo = serde_json::from_value(json).unwrap();
    assert!(old.search.is_none());
    let _ = std::fs::remove_dir_all(&dir);
}
