//! No crash on any input (issue 14, item 6): a seeded mutation fuzzer over the shipped
//! scenario files and a metric file, through the whole load, validation and (for inputs
//! that validate) a short closed-loop run with its files.
//!
//! Each case runs in its own thread under a deadline: a panic (caught), a hang (the
//! deadline passes) or a rejection without a message is a defect, and the test fails with
//! the case (its seed, the mutations and the mutated text, also written to
//! `$CARGO_TARGET_TMPDIR/fuzz-failures/`). Mutations: delete, duplicate or swap lines,
//! lines from the other shipped files, numbers replaced by huge / negative / NaN / inf /
//! 0 / strings, strings replaced, arrays made shorter or longer, truncation, random bytes.
//!
//! - `fuzz_shipped_files`: a fixed number of cases from fixed seeds (the normal tests;
//!   a few seconds).
//! - `fuzz_for_a_while` (`#[ignore]`): as long as `CTMPC_FUZZ_SECONDS` says (default 600),
//!   from the seed `CTMPC_FUZZ_SEED` (default 1):
//!   `CTMPC_FUZZ_SECONDS=600 cargo test --release -p ctmpc-sim --test fuzz -- --ignored --nocapture`.
//! - `regression_*`: the crash cases listed in issue 14 and the ones the fuzzer found.
//!
//! A case that validates runs for at most `MAX_RUN_STEPS` steps with a horizon of at most
//! `MAX_RUN_HORIZON` (the validation and the reference saw the file's own values first),
//! with the metric read from a proven fixture of its plant (never synthesised).
#![allow(clippy::unwrap_used, clippy::expect_used)] // tests may unwrap

use std::panic::AssertUnwindSafe;
use std::path::{Path, PathBuf};
use std::sync::mpsc;
use std::time::{Duration, Instant};

use ctmpc_metric::Metric;
use ctmpc_model::Plant;
use ctmpc_sim::app::{simulate_command, CommonOptions};
use ctmpc_sim::scenario::PlantKind;
use ctmpc_sim::{PlantRunner, Prepared, Scenario, SimError};

/// The longest run of a case that validates.
const MAX_RUN_STEPS: usize = 4;
/// The longest horizon of a case that validates.
const MAX_RUN_HORIZON: usize = 3;
/// The deadline of one case: far above what any case needs (well under a second), so that
/// only a hang reaches it, even on a loaded machine.
const CASE_LIMIT: Duration = Duration::from_secs(60);

fn repo() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../..")
}

fn scenarios_dir() -> PathBuf {
    repo().join("examples/scenarios")
}

/// The shipped scenario files, also those in subfolders (`faults/`), by path relative to
/// the scenarios folder.
fn shipped() -> Vec<(String, String)> {
    let mut files = Vec::new();
    let mut folders = vec![scenarios_dir()];
    while let Some(dir) = folders.pop() {
        for entry in std::fs::read_dir(&dir).unwrap() {
            let p = entry.unwrap().path();
            if p.is_dir() {
                folders.push(p);
            } else if p.extension().is_some_and(|e| e == "toml") {
                files.push(p);
            }
        }
    }
    files.sort();
    files
        .into_iter()
        .map(|p| {
            (
                p.strip_prefix(scenarios_dir())
                    .unwrap()
                    .to_string_lossy()
                    .into_owned(),
                std::fs::read_to_string(&p).unwrap(),
            )
        })
        .collect()
}

/// The proven metric fixture of a plant kind.
fn fixture(kind: PlantKind) -> PathBuf {
    let crates = repo().join("crates");
    match kind {
        PlantKind::LotkaVolterra => crates.join("ctmpc-metric/tests/data/lv_metric_proven.json"),
        PlantKind::Cstr => crates.join("ctmpc-metric/tests/data/cstr_metric_proven.json"),
        PlantKind::QuadrupleTank => crates.join("ctmpc-mpc/tests/data/quadruple_tank_metric.json"),
        // No fixture: an equation plant's metric names its equations (the fuzzed files
        // are the built-in kinds'); a run would be refused, which the fuzz accepts.
        PlantKind::Equations => crates.join("ctmpc-metric/tests/data/lv_metric_proven.json"),
    }
}

/// SplitMix64: small, seeded, good enough to pick mutations.
struct Rng(u64);

impl Rng {
    fn next(&mut self) -> u64 {
        self.0 = self.0.wrapping_add(0x9e37_79b9_7f4a_7c15);
        let mut z = self.0;
        z = (z ^ (z >> 30)).wrapping_mul(0xbf58_476d_1ce4_e5b9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94d0_49bb_1331_11eb);
        z ^ (z >> 31)
    }
    fn below(&mut self, n: usize) -> usize {
        if n == 0 {
            0
        } else {
            (self.next() % n as u64) as usize
        }
    }
    fn pick<'a, T>(&mut self, v: &'a [T]) -> &'a T {
        &v[self.below(v.len())]
    }
}

/// What a number may become.
const NUMBERS: &[&str] = &[
    "1e308",
    "-1e308",
    "1.7976931348623157e308",
    "1e-308",
    "5e-324",
    "-5e-324",
    "nan",
    "-nan",
    "inf",
    "-inf",
    "0",
    "0.0",
    "-0.0",
    "-1",
    "-0.5",
    "1",
    "2",
    "1.5",
    "1e6",
    "1000000",
    "1000001",
    "10000",
    "18446744073709551615",
    "18446744073709551616",
    "9223372036854775807",
    "-9223372036854775808",
    "4294967296",
    "4611686018427387904",
    "\"five\"",
    "\"\"",
    "true",
    "[]",
    "[1.0, 2.0]",
    "{}",
    "null",
];

/// What a string may become.
const STRINGS: &[&str] = &[
    "\"\"",
    "\"zzz\"",
    "\"ccmpc\"",
    "\"ccmpc_hold\"",
    "\"empc\"",
    "\"feedback_ff\"",
    "\"open_loop\"",
    "\"perfect\"",
    "\"hold_last\"",
    "\"deterministic\"",
    "\"zero\"",
    "\"sine\"",
    "\"step\"",
    "\"constant\"",
    "\"lotka_volterra\"",
    "\"cstr\"",
    "\"quadruple_tank\"",
    "\"condition_number\"",
    "\"l2_gain\"",
    "\"../../../etc\"",
    "\"/dev/null\"",
    "\"nope.json\"",
    "1.0",
    "[\"a\"]",
];

/// Keys of the settings tables that the shipped files leave at their defaults, with the
/// table they belong to: appended as `[table]` + `key = value` (a value from [`NUMBERS`] or
/// the key's own kind).
const SETTINGS: &[(&str, &str)] = &[
    ("controller.sqp", "armijo"),
    ("controller.sqp", "max_backtracks"),
    ("controller.sqp", "backtrack_factor"),
    ("controller.sqp", "second_order_correction"),
    ("controller.sqp", "penalty_factor"),
    ("controller.sqp", "penalty_floor"),
    ("controller.sqp", "merit_slack"),
    ("controller.sqp", "stall_step"),
    ("controller.sqp", "stall_count"),
    ("controller.sqp", "hessian_shift"),
    ("controller.sqp", "hessian_shift_growth"),
    ("controller.sqp", "max_hessian_shifts"),
    ("controller.sqp", "state_screen"),
    ("controller.qp", "tolerance"),
    ("controller.qp", "max_iterations"),
    ("controller.qp", "dual_tolerance_factor"),
    ("controller.qp", "centring_floor"),
    ("controller.qp", "step_to_boundary"),
    ("controller.qp", "acceptable_factor"),
    ("controller.qp", "regularisation"),
    ("controller.geodesic", "degree"),
    ("controller.geodesic", "nodes"),
    ("controller.geodesic", "tolerance"),
    ("controller.geodesic", "relative_tolerance"),
    ("controller.geodesic", "max_iterations"),
    ("controller.geodesic", "max_line_search"),
    ("controller.geodesic", "armijo"),
    ("metric.synthesis", "w_degree"),
    ("metric.synthesis", "grid_per_dim"),
    ("metric.synthesis", "margin"),
    ("metric.synthesis", "max_rounds"),
];

/// Keys of `[controller]` the shipped files leave out, inserted after its header.
const CONTROLLER_KEYS: &[&str] = &[
    "time_budget",
    "e0_floor",
    "beta",
    "max_iterations",
    "kkt_tolerance",
    "verify",
    "state_constraints",
    "saturate",
];

/// Signals a disturbance channel or a reference signal may become.
const SIGNALS: &[&str] = &[
    "{ kind = \"zero\" }",
    "{ kind = \"constant\", value = 1.5 }",
    "{ kind = \"step\", at = 2, before = 0.0, after = 1e6 }",
    "{ kind = \"ramp\", start = 1, initial = 0.0, slope = 1e300 }",
    "{ kind = \"series\", values = [] }",
    "{ kind = \"series\", values = [0.1, nan] }",
    "{ kind = \"sine\", amplitude = inf, frequency = 0.1 }",
    "{ kind = \"sine\", amplitude = 0.1, frequency = 0.1, phase = 1e308, offset = -1e308 }",
    "{ kind = \"sum\", parts = [] }",
    "{ kind = \"sum\", parts = [ { kind = \"sine\", amplitude = 0.1, frequency = 0.1 }, { kind = \"step\", at = 2, before = 0.0, after = 0.2 } ] }",
    "{ kind = \"sum\", parts = [ { kind = \"zero\" }, { kind = \"series\", values = [0.1, 0.2] } ] }",
    "{ kind = \"sum\", parts = [ { kind = \"sum\", parts = [ { kind = \"sum\", parts = [ { kind = \"sum\", parts = [ { kind = \"sum\", parts = [ { kind = \"zero\" } ] } ] } ] } ] } ] }",
    "{ kind = \"sum\", parts = [ { kind = \"sum\", parts = [ { kind = \"constant\", value = 1e308 }, { kind = \"constant\", value = 1e308 } ] } ] }",
];

/// The spans of number-like tokens in a line (outside comments and strings).
fn number_spans(line: &str) -> Vec<(usize, usize)> {
    let b = line.as_bytes();
    let mut out = Vec::new();
    let mut i = 0;
    let mut in_str = false;
    while i < b.len() {
        let c = b[i];
        if c == b'"' {
            in_str = !in_str;
        }
        if c == b'#' && !in_str {
            break;
        }
        let starts = !in_str
            && (c.is_ascii_digit() || (c == b'-' && b.get(i + 1).is_some_and(u8::is_ascii_digit)))
            && (i == 0 || !(b[i - 1].is_ascii_alphanumeric() || b[i - 1] == b'_'));
        if starts {
            let mut j = i + 1;
            while j < b.len()
                && (b[j].is_ascii_digit()
                    || matches!(b[j], b'.' | b'e' | b'E' | b'+' | b'-' | b'_'))
            {
                j += 1;
            }
            out.push((i, j));
            i = j;
            continue;
        }
        i += 1;
    }
    out
}

/// The spans of quoted strings in a line.
fn string_spans(line: &str) -> Vec<(usize, usize)> {
    let mut out = Vec::new();
    let mut start = None;
    for (i, c) in line.char_indices() {
        if c == '#' && start.is_none() {
            break;
        }
        if c == '"' {
            match start.take() {
                Some(s) => out.push((s, i + 1)),
                None => start = Some(i),
            }
        }
    }
    out
}

/// The mutations that keep the file well-formed (values, not syntax): half of the cases use
/// only these, so that many reach validation and the closed loop.
const SEMANTIC: &[usize] = &[4, 5, 6, 7, 8, 10, 11, 12];

/// One mutation of `text` (of kind `kind`, `0..13`); returns the new bytes and what was
/// done.
fn mutate_once(rng: &mut Rng, text: &[u8], pool: &[String], kind: usize) -> (Vec<u8>, String) {
    let s = String::from_utf8_lossy(text).into_owned();
    let mut lines: Vec<String> = s.lines().map(str::to_string).collect();
    if lines.is_empty() {
        lines.push(String::new());
    }
    let n = lines.len();
    let join = |lines: &[String]| {
        let mut t = lines.join("\n");
        t.push('\n');
        t.into_bytes()
    };
    match kind {
        10 => {
            let (table, key) = *rng.pick(SETTINGS);
            let value = *rng.pick(NUMBERS);
            lines.push(format!("[{table}]"));
            lines.push(format!("{key} = {value}"));
            (join(&lines), format!("append [{table}] {key} = {value}"))
        }
        11 => {
            let Some(i) = lines.iter().position(|l| l.trim() == "[controller]") else {
                return (text.to_vec(), "no [controller]".into());
            };
            let key = *rng.pick(CONTROLLER_KEYS);
            let value = if rng.below(3) == 0 {
                *rng.pick(&["true", "false"])
            } else {
                *rng.pick(NUMBERS)
            };
            lines.insert(i + 1, format!("{key} = {value}"));
            (join(&lines), format!("[controller] {key} = {value}"))
        }
        12 => {
            let candidates: Vec<usize> =
                (0..n).filter(|&i| lines[i].contains("{ kind = ")).collect();
            if candidates.is_empty() {
                return (text.to_vec(), "no signal".into());
            }
            let i = *rng.pick(&candidates);
            let (Some(a), Some(b)) = (lines[i].find('{'), lines[i].rfind('}')) else {
                return (text.to_vec(), "no signal".into());
            };
            let new = *rng.pick(SIGNALS);
            lines[i].replace_range(a..=b, new);
            (
                join(&lines),
                format!("line {}: signal -> {}", i + 1, lines[i]),
            )
        }
        0 => {
            let i = rng.below(n);
            let l = lines.remove(i);
            (join(&lines), format!("delete line {}: {l}", i + 1))
        }
        1 => {
            let i = rng.below(n);
            let l = lines[i].clone();
            lines.insert(i, l.clone());
            (join(&lines), format!("duplicate line {}: {l}", i + 1))
        }
        2 => {
            let (i, j) = (rng.below(n), rng.below(n));
            lines.swap(i, j);
            (join(&lines), format!("swap lines {} and {}", i + 1, j + 1))
        }
        3 => {
            let l = rng.pick(pool).clone();
            let i = rng.below(n + 1);
            lines.insert(i, l.clone());
            (join(&lines), format!("insert at line {}: {l}", i + 1))
        }
        4..=6 => {
            // A number replaced (the most common mutation: most values are numbers).
            let candidates: Vec<(usize, (usize, usize))> = lines
                .iter()
                .enumerate()
                .flat_map(|(i, l)| number_spans(l).into_iter().map(move |sp| (i, sp)))
                .collect();
            if candidates.is_empty() {
                return (text.to_vec(), "no number to replace".into());
            }
            let (i, (a, b)) = *rng.pick(&candidates);
            let new = *rng.pick(NUMBERS);
            let old = lines[i][a..b].to_string();
            lines[i].replace_range(a..b, new);
            (
                join(&lines),
                format!("line {}: number {old} -> {new}", i + 1),
            )
        }
        7 => {
            let candidates: Vec<(usize, (usize, usize))> = lines
                .iter()
                .enumerate()
                .flat_map(|(i, l)| string_spans(l).into_iter().map(move |sp| (i, sp)))
                .collect();
            if candidates.is_empty() {
                return (text.to_vec(), "no string to replace".into());
            }
            let (i, (a, b)) = *rng.pick(&candidates);
            let new = *rng.pick(STRINGS);
            let old = lines[i][a..b].to_string();
            lines[i].replace_range(a..b, new);
            (
                join(&lines),
                format!("line {}: string {old} -> {new}", i + 1),
            )
        }
        8 => {
            // An array made shorter or longer (one-line arrays of numbers).
            let candidates: Vec<usize> = (0..n)
                .filter(|&i| {
                    let l = &lines[i];
                    l.contains('=')
                        && l.contains('[')
                        && l.contains(']')
                        && !number_spans(l).is_empty()
                })
                .collect();
            if candidates.is_empty() {
                return (text.to_vec(), "no array to change".into());
            }
            let i = *rng.pick(&candidates);
            let l = lines[i].clone();
            let (Some(open), Some(close)) = (l.find('['), l.rfind(']')) else {
                return (text.to_vec(), "no array to change".into());
            };
            if close <= open {
                return (text.to_vec(), "no array to change".into());
            }
            let inner = &l[open + 1..close];
            let mut items: Vec<String> = inner.split(',').map(|x| x.trim().to_string()).collect();
            let what = if rng.below(2) == 0 && !items.is_empty() {
                items.pop();
                "shorter"
            } else {
                let extra = items.first().cloned().unwrap_or_else(|| "1.0".into());
                for _ in 0..=rng.below(3) {
                    items.push(extra.clone());
                }
                "longer"
            };
            lines[i] = format!(
                "{}[{}]{}",
                &l[..=open].trim_end_matches('['),
                items.join(", "),
                &l[close + 1..]
            );
            (
                join(&lines),
                format!("line {}: array {what}: {}", i + 1, lines[i]),
            )
        }
        _ => {
            if rng.below(2) == 0 {
                let cut = rng.below(text.len() + 1);
                (text[..cut].to_vec(), format!("truncate at byte {cut}"))
            } else {
                let at = rng.below(text.len() + 1);
                let k = 1 + rng.below(8);
                let bytes: Vec<u8> = (0..k).map(|_| rng.next() as u8).collect();
                let mut t = text.to_vec();
                t.splice(at..at, bytes.iter().copied());
                (t, format!("insert bytes {bytes:?} at byte {at}"))
            }
        }
    }
}

/// One to three mutations, of any kind or (half of the time) only of [`SEMANTIC`] ones.
fn mutate(rng: &mut Rng, text: &str, pool: &[String]) -> (Vec<u8>, Vec<String>) {
    let mut bytes = text.as_bytes().to_vec();
    let mut ops = Vec::new();
    let semantic = rng.below(2) == 0;
    for _ in 0..1 + rng.below(3) {
        let kind = if semantic {
            *rng.pick(SEMANTIC)
        } else {
            rng.below(13)
        };
        let (b, op) = mutate_once(rng, &bytes, pool, kind);
        bytes = b;
        ops.push(op);
    }
    (bytes, ops)
}

/// How a case ended, when it did not end in a defect.
#[derive(Debug, Clone, PartialEq)]
enum Verdict {
    /// Refused with this message.
    Rejected(String),
    /// Validated and ran.
    Ran,
}

/// A refusal must say something: a non-empty message, and one that is more than a place
/// (`fuzz.toml:3:5: ` with nothing after it).
fn rejected(e: &dyn std::fmt::Display) -> Result<Verdict, String> {
    let msg = e.to_string();
    let after_place = msg.rsplit_once(": ").map_or(msg.as_str(), |(_, m)| m);
    if msg.trim().is_empty() || after_place.trim().is_empty() || msg.trim_end().ends_with(':') {
        Err(format!("a rejection without a message: {msg:?}"))
    } else {
        Ok(Verdict::Rejected(msg))
    }
}

/// A scratch folder per case.
fn scratch(tag: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("ctmpc-fuzz-{}-{tag}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).unwrap();
    d
}

/// The reference over the file's own `T + N` (before a run is shortened).
struct PrepareOnly;

impl PlantRunner for PrepareOnly {
    type Output = ();
    fn run<Pl, const N: usize, const M: usize, const P: usize>(
        self,
        scenario: &Scenario,
        plants: ctmpc_sim::scenario::PlantPair<Pl>,
    ) -> Result<(), SimError>
    where
        Pl: Plant<N, M, P> + Clone + Send + Sync + 'static,
    {
        Prepared::with_plants(scenario.clone(), plants, None).map(|_| ())
    }
}

/// A validated scenario: the full preparation, then a short run with the plant's proven
/// metric fixture (or `metric`), writing its files into `dir` (plots when `plots`).
fn run_validated(
    mut s: Scenario,
    metric: Option<PathBuf>,
    dir: &Path,
    plots: bool,
) -> Result<Verdict, String> {
    if let Err(e) = s.dispatch(PrepareOnly) {
        return rejected(&e);
    }
    s.steps = s.steps.min(MAX_RUN_STEPS);
    s.controller.horizon = s.controller.horizon.min(MAX_RUN_HORIZON);
    s.metric.file = Some(metric.unwrap_or_else(|| fixture(s.plant.kind)));
    s.output.dir = dir.join("out");
    s.output.svg &= plots;
    s.output.png &= plots;
    if let Err(e) = s.validate() {
        return rejected(&e);
    }
    let opts = CommonOptions {
        quiet: true,
        command: "fuzz".into(),
        ..CommonOptions::default()
    };
    match simulate_command(&s, None, 1, &opts) {
        Ok((report, _)) if report.trim().is_empty() => Err("an empty report".into()),
        // A run that ends well has figures: no NaN in its summary or its report.
        Ok((report, results)) => {
            let json = serde_json::to_string(&results).unwrap_or_default();
            if report.contains("NaN") || results.text_table().contains("NaN") {
                Err(format!(
                    "NaN in the report of a run that exited 0:\n{report}"
                ))
            } else if json.contains("NaN") {
                Err(format!("NaN in the summary of a run that exited 0: {json}"))
            } else {
                Ok(Verdict::Ran)
            }
        }
        Err(e) => rejected(&e),
    }
}

/// A scenario file's bytes through the whole path.
fn scenario_case(bytes: &[u8], dir: &Path, plots: bool) -> Result<Verdict, String> {
    let parsed = match std::str::from_utf8(bytes) {
        Ok(text) => Scenario::parse(text, "fuzz.toml", &scenarios_dir()),
        Err(_) => {
            let path = dir.join("fuzz.toml");
            std::fs::write(&path, bytes).unwrap();
            Scenario::load(&path)
        }
    };
    match parsed {
        Err(e) => rejected(&e),
        Ok(s) => run_validated(s, None, dir, plots),
    }
}

/// A line of a recorded series file: a number, an extreme one, text, several columns, a
/// comment or nothing.
fn series_line(r: &mut Rng) -> String {
    match r.below(10) {
        0 => r.pick(NUMBERS).to_string(),
        1 => "# a comment".into(),
        2 => String::new(),
        3 => format!("{}, {}", r.below(100), r.pick(NUMBERS)),
        4 => "abc".into(),
        _ => format!("{:.3}", (r.below(2001) as f64 - 1000.0) / 1000.0),
    }
}

/// A signal for a disturbance channel, a price or a reference input: a recorded series in
/// a CSV file written into `dir` (of a random length around the run's `T + N`, with
/// random lines), a signal with extreme parameters, or a sum of both.
fn series_signal(r: &mut Rng, dir: &Path, tag: usize) -> String {
    let csv = |r: &mut Rng| {
        let len = match r.below(4) {
            0 => r.below(5),
            1 => 200 + r.below(20),
            _ => r.below(400),
        };
        let mut text: String = (0..len).map(|_| series_line(r) + "\n").collect();
        if r.below(4) == 0 {
            text = format!("k,nu\n{text}");
        }
        let path = dir.join(format!("series{tag}.csv"));
        std::fs::write(&path, text).unwrap();
        let column = if r.below(3) == 0 { ", column = 1" } else { "" };
        let header = if r.below(3) == 0 {
            ", header = true"
        } else {
            ""
        };
        format!(
            "csv = {{ path = {:?}{column}{header} }}",
            path.display().to_string()
        )
    };
    let number = |r: &mut Rng| -> String {
        if r.below(2) == 0 {
            r.pick(NUMBERS).to_string()
        } else {
            format!("{}", r.below(10))
        }
    };
    match r.below(3) {
        0 => csv(r),
        1 => format!(
            "signal = {{ kind = \"sine\", amplitude = {}, frequency = {}, offset = {} }}",
            number(r),
            number(r),
            number(r)
        ),
        _ => format!(
            "signal = {{ kind = \"ramp\", start = {}, initial = {}, slope = {} }}",
            r.below(300),
            number(r),
            number(r)
        ),
    }
}

/// A shipped scenario whose disturbance channels, price or reference signals are replaced
/// by recorded series and extreme signals ([`series_signal`]), through the whole path.
fn series_case(r: &mut Rng, text: &str, dir: &Path) -> Result<Verdict, String> {
    let mut out = String::new();
    for (i, line) in text.lines().enumerate() {
        let t = line.trim_start();
        let replaced = if t.starts_with("signal =") || t.starts_with("csv =") {
            (r.below(2) == 0).then(|| series_signal(r, dir, i))
        } else if t.starts_with("input = [") || t.starts_with("exogenous = [") {
            (r.below(3) == 0).then(|| {
                let key = if t.starts_with("input") {
                    "input"
                } else {
                    "exogenous"
                };
                // A reference signal is an inline table: the same signal without `signal =`.
                let sig = series_signal(r, dir, i);
                match sig.strip_prefix("signal = ") {
                    Some(table) => format!("{key} = [{table}]"),
                    None => format!(
                        "{key} = [{{ kind = \"series\", values = [{}] }}]",
                        "0.0, ".repeat(r.below(300)) + "0.0"
                    ),
                }
            })
        } else {
            None
        };
        out.push_str(replaced.as_deref().unwrap_or(line));
        out.push('\n');
    }
    scenario_case(out.as_bytes(), dir, false)
}

/// A metric file's bytes: loaded directly (for its own plant and another's), then by a
/// scenario of its plant, proven or with `allow_unproven`.
fn metric_case(bytes: &[u8], dir: &Path, allow_unproven: bool) -> Result<Verdict, String> {
    if let Ok(text) = std::str::from_utf8(bytes) {
        // Every outcome is fine here, as long as it is one (no panic, no hang).
        let _ = Metric::<2, 1>::from_json(text);
        let _ = Metric::<2, 1>::from_json_unproven(text);
        let _ = Metric::<4, 2>::from_json_unproven(text);
    }
    let path = dir.join("metric.json");
    std::fs::write(&path, bytes).unwrap();
    let text = std::fs::read_to_string(scenarios_dir().join("lotka_volterra_offset.toml")).unwrap();
    let mut s = Scenario::parse(&text, "lotka_volterra_offset.toml", &scenarios_dir()).unwrap();
    s.metric.allow_unproven = allow_unproven;
    run_validated(s, Some(path), dir, false)
}

/// Run `case` in its own thread under [`CASE_LIMIT`]; a panic or a hang is a defect.
fn guarded(
    limit: Duration,
    case: impl FnOnce() -> Result<Verdict, String> + Send + 'static,
) -> Result<Verdict, String> {
    let (tx, rx) = mpsc::channel();
    std::thread::Builder::new()
        .stack_size(8 << 20)
        .spawn(move || {
            let out = std::panic::catch_unwind(AssertUnwindSafe(case));
            let _ = tx.send(out);
        })
        .unwrap();
    match rx.recv_timeout(limit) {
        Ok(Ok(v)) => v,
        Ok(Err(payload)) => {
            let msg = payload
                .downcast_ref::<String>()
                .cloned()
                .or_else(|| payload.downcast_ref::<&str>().map(|s| (*s).to_string()))
                .unwrap_or_default();
            Err(format!("panic: {msg}"))
        }
        Err(_) => Err(format!("hang: no answer within {limit:?}")),
    }
}

/// What a fuzzing session did.
#[derive(Debug, Default)]
struct Stats {
    cases: usize,
    rejected: usize,
    ran: usize,
    /// Cases of [`series_case`] among them.
    series: usize,
    defects: Vec<String>,
    /// Rejections by the start of their message (digits dropped): what the cases reach.
    kinds: std::collections::BTreeMap<String, usize>,
}

/// Fuzz from `seed` until `cases` cases or `until` (whichever first).
fn fuzz(seed: u64, cases: usize, until: Option<Instant>) -> Stats {
    let files = shipped();
    let metric_text = std::fs::read_to_string(fixture(PlantKind::LotkaVolterra)).unwrap();
    let pool: Vec<String> = files
        .iter()
        .flat_map(|(_, t)| t.lines().map(str::to_string))
        .filter(|l| !l.trim().is_empty() && !l.trim_start().starts_with('#'))
        .collect();
    let metric_pool: Vec<String> = metric_text.lines().map(str::to_string).collect();
    let failures = PathBuf::from(env!("CARGO_TARGET_TMPDIR")).join("fuzz-failures");
    let mut stats = Stats::default();
    let mut rng = Rng(seed);
    while stats.cases < cases && until.is_none_or(|t| Instant::now() < t) {
        let k = stats.cases;
        stats.cases += 1;
        let case_seed = rng.next();
        let mut r = Rng(case_seed);
        // One in eight cases gives a shipped scenario recorded series and extreme
        // signals; of the others, three in four mutate a scenario file, one in four the
        // metric file.
        if r.below(8) == 0 {
            let (name, text) = r.pick(&files);
            let (name, text) = (name.clone(), text.clone());
            let dir = scratch(&format!("{seed}-{k}"));
            let d = dir.clone();
            let out = guarded(CASE_LIMIT, move || series_case(&mut r, &text, &d));
            let _ = std::fs::remove_dir_all(&dir);
            match out {
                Ok(Verdict::Rejected(_)) => stats.rejected += 1,
                Ok(Verdict::Ran) => stats.ran += 1,
                Err(defect) => stats.defects.push(format!(
                    "series case {k} (seed {case_seed:#x}) from {name}: {defect}"
                )),
            }
            stats.series += 1;
            continue;
        }
        let (origin, bytes, ops, is_metric) = if r.below(4) != 0 {
            let (name, text) = r.pick(&files);
            let (bytes, ops) = mutate(&mut r, text, &pool);
            (name.clone(), bytes, ops, false)
        } else {
            let (bytes, ops) = mutate(&mut r, &metric_text, &metric_pool);
            ("lv_metric_proven.json".to_string(), bytes, ops, true)
        };
        let plots = r.below(16) == 0;
        let allow = r.below(2) == 0;
        let dir = scratch(&format!("{seed}-{k}"));
        let (b, d) = (bytes.clone(), dir.clone());
        let out = guarded(CASE_LIMIT, move || {
            if is_metric {
                metric_case(&b, &d, allow)
            } else {
                scenario_case(&b, &d, plots)
            }
        });
        let _ = std::fs::remove_dir_all(&dir);
        match out {
            Ok(Verdict::Rejected(msg)) => {
                stats.rejected += 1;
                let kind: String = msg
                    .replace("fuzz.toml:", "")
                    .chars()
                    .filter(|c| !c.is_ascii_digit())
                    .take(48)
                    .collect();
                *stats.kinds.entry(kind).or_default() += 1;
            }
            Ok(Verdict::Ran) => stats.ran += 1,
            Err(defect) => {
                let _ = std::fs::create_dir_all(&failures);
                let ext = if is_metric { "json" } else { "toml" };
                let file = failures.join(format!("case-{case_seed:016x}.{ext}"));
                let _ = std::fs::write(&file, &bytes);
                stats.defects.push(format!(
                    "case {k} (seed {case_seed:#x}) from {origin}, allow_unproven = {allow}, plots = {plots}: {defect}\n  mutations: {ops:?}\n  input: {}",
                    file.display()
                ));
            }
        }
    }
    stats
}

fn report(stats: &Stats, t0: Instant) {
    let mut kinds: Vec<(&String, &usize)> = stats.kinds.iter().collect();
    kinds.sort_by(|a, b| b.1.cmp(a.1));
    for (kind, n) in kinds.iter().take(25) {
        println!("{n:>7}  {kind}");
    }
    println!(
        "fuzz: {} cases ({} with recorded series and extreme signals) in {:.1} s: {} rejected with a message, {} ran, {} defects",
        stats.cases,
        stats.series,
        t0.elapsed().as_secs_f64(),
        stats.rejected,
        stats.ran,
        stats.defects.len()
    );
    assert!(
        stats.defects.is_empty(),
        "{} defects:\n{}",
        stats.defects.len(),
        stats.defects.join("\n")
    );
}

/// The normal tests' share: a fixed number of cases from a fixed seed.
#[test]
fn fuzz_shipped_files() {
    let t0 = Instant::now();
    let stats = fuzz(14, 1500, None);
    report(&stats, t0);
    // The fuzzer reaches both ends: refusals and runs, also with recorded series.
    assert!(stats.rejected > 50 && stats.ran > 20, "{stats:?}");
    assert!(stats.series > 100, "{stats:?}");
}

/// Ten minutes (or `CTMPC_FUZZ_SECONDS`) from `CTMPC_FUZZ_SEED`.
#[test]
#[ignore = "long: CTMPC_FUZZ_SECONDS (default 600) of fuzzing"]
fn fuzz_for_a_while() {
    let seconds: f64 = std::env::var("CTMPC_FUZZ_SECONDS")
        .ok()
        .and_then(|s| s.parse().ok())
        .unwrap_or(600.0);
    let seed: u64 = std::env::var("CTMPC_FUZZ_SEED")
        .ok()
        .and_then(|s| s.parse().ok())
        .unwrap_or(1);
    let t0 = Instant::now();
    let stats = fuzz(
        seed,
        usize::MAX,
        Some(t0 + Duration::from_secs_f64(seconds)),
    );
    report(&stats, t0);
}

/// The harness itself: a panic, a hang and a rejection without a message are each reported
/// as a defect (a fuzzer that cannot fail finds nothing).
#[test]
fn the_harness_reports_panics_hangs_and_silent_rejections() {
    let panic = guarded(CASE_LIMIT, || panic!("boom"));
    assert_eq!(panic, Err("panic: boom".to_string()));
    let hang = guarded(Duration::from_millis(50), || {
        std::thread::sleep(Duration::from_secs(5));
        Ok(Verdict::Ran)
    });
    assert!(hang.unwrap_err().starts_with("hang"));
    assert!(rejected(&"  ").is_err());
    assert_eq!(rejected(&"no"), Ok(Verdict::Rejected("no".into())));
}

/// The shipped file `name` with `from` replaced by `to` (which must change it).
fn edited(name: &str, from: &str, to: &str) -> Vec<u8> {
    let text = std::fs::read_to_string(scenarios_dir().join(name)).unwrap();
    let out = text.replacen(from, to, 1);
    assert_ne!(out, text, "{from}");
    out.into_bytes()
}

/// A case of the harness that must be refused with a message naming `key`.
fn assert_refused(bytes: Vec<u8>, key: &str) {
    let dir = scratch(&format!("regression-{key}"));
    let d = dir.clone();
    let out = guarded(CASE_LIMIT, move || scenario_case(&bytes, &d, true));
    let _ = std::fs::remove_dir_all(&dir);
    match out {
        Ok(Verdict::Rejected(msg)) => assert!(msg.contains(key), "{key}: {msg}"),
        other => panic!("{key}: {other:?}"),
    }
}

/// Issue 14's crash cases: counts that overflowed (`steps + horizon`), allocated without
/// limit (`Trajectory::generate` with 2^32 steps aborted the process) or panicked
/// (`capacity overflow`) are refused at load, naming the key.
#[test]
fn regression_issue_14_counts_are_refused_before_any_allocation() {
    let t0 = Instant::now();
    for (from, to, key) in [
        (
            "horizon = 5",
            "horizon = 4611686018427387904",
            "controller.horizon",
        ),
        ("horizon = 5", "horizon = 4294967296", "controller.horizon"),
        ("steps = 300", "steps = 4294967296", "steps"),
        ("steps = 300", "steps = 18446744073709551615", "steps"),
    ] {
        assert_refused(edited("lotka_volterra.toml", from, to), key);
    }
    // The command line's --steps goes through the same validation.
    for steps in [usize::MAX, 4_294_967_296] {
        let opts = CommonOptions {
            steps: Some(steps),
            ..CommonOptions::default()
        };
        let err =
            ctmpc_sim::app::load_scenario(&scenarios_dir().join("lotka_volterra.toml"), &opts)
                .unwrap_err();
        assert!(
            matches!(&err, SimError::Invalid { key, .. } if key == "steps"),
            "{steps}: {err}"
        );
    }
    assert!(t0.elapsed() < Duration::from_secs(10), "{:?}", t0.elapsed());
}

/// Issue 14: `u_max = 1e308` in the offset scenario hung in the plots' tick search after 4
/// of 12 files. With plots on, the run ends (the metric file is accepted unproven: the
/// proof is for `u_max = 1`).
#[test]
fn regression_issue_14_an_unbounded_input_box_is_plotted() {
    let bytes = String::from_utf8(edited(
        "lotka_volterra_offset.toml",
        "u_max = 1.0",
        "u_max = 1e308",
    ))
    .unwrap()
    .replacen("[metric]\n", "[metric]\nallow_unproven = true\n", 1)
    .into_bytes();
    let dir = scratch("u-max");
    let d = dir.clone();
    let out = guarded(CASE_LIMIT, move || scenario_case(&bytes, &d, true));
    let files = std::fs::read_dir(dir.join("out")).map_or(0, |r| r.count());
    let _ = std::fs::remove_dir_all(&dir);
    assert_eq!(out, Ok(Verdict::Ran));
    assert!(files >= 12, "{files} files");
}

/// Found by the 10-minute run: disturbance noise of std 1e308 drives the plant to states
/// near f64::MAX before it overflows; keeping control, the run reaches the plots, whose
/// axis span overflowed to infinity (a hang in the tick search). Both cases of that run.
#[test]
fn regression_fuzzer_huge_noise_is_plotted() {
    for file in [
        "lotka_volterra_offset_l2.toml",
        "faults/disturbance_step.toml",
    ] {
        let text = std::fs::read_to_string(scenarios_dir().join(file)).unwrap();
        let bytes = text
            .replacen("noise_std = 0.1", "noise_std = 1e308", 1)
            .replacen("[metric]\n", "[metric]\nallow_unproven = true\n", 1)
            .into_bytes();
        let dir = scratch("huge-noise");
        let d = dir.clone();
        let out = guarded(CASE_LIMIT, move || scenario_case(&bytes, &d, true));
        let _ = std::fs::remove_dir_all(&dir);
        assert!(matches!(out, Ok(Verdict::Ran)), "{file}: {out:?}");
    }
}

/// Counts of `[metric.synthesis]` that size allocations are refused at load (found by
/// reading what the fuzzer cannot reach, the synthesis: `verify_random_points =
/// 4294967296` would have allocated 64 GB of random points before the first SDP).
#[test]
fn regression_synthesis_counts_are_refused_at_load() {
    for (key, value) in [
        ("verify_random_points", "4294967296"),
        ("verify_local_points", "18446744073709551615"),
        ("verify_local_per_dim", "1000000"),
        ("grid_per_dim", "4294967296"),
        ("verify_refinement", "4611686018427387904"),
        ("max_rounds", "1000000000"),
        ("max_cuts_per_round", "18446744073709551615"),
    ] {
        let bytes = edited(
            "lotka_volterra.toml",
            "[metric]\nbeta = 0.1\n",
            &format!("[metric]\nbeta = 0.1\n[metric.synthesis]\n{key} = {value}\n"),
        );
        assert_refused(bytes.clone(), "metric.synthesis");
        assert_refused(bytes, key);
    }
}

/// The LV fixture with `edit` applied to its JSON.
fn metric_edited(edit: impl FnOnce(&mut serde_json::Value)) -> Vec<u8> {
    let text = std::fs::read_to_string(fixture(PlantKind::LotkaVolterra)).unwrap();
    let mut v: serde_json::Value = serde_json::from_str(&text).unwrap();
    edit(&mut v);
    serde_json::to_string_pretty(&v).unwrap().into_bytes()
}

/// Issue 14, "metric files are trusted": each mutated file is refused through the whole
/// scenario path (proven or `allow_unproven`), with a message naming what is wrong.
#[test]
fn regression_issue_14_metric_files_are_not_trusted() {
    use serde_json::json;
    let qt = std::fs::read(fixture(PlantKind::QuadrupleTank)).unwrap();
    let cases: Vec<(&str, Vec<u8>, &str)> = vec![
        (
            "w_lo = 5e-324 (vacuous checks)",
            metric_edited(|v| {
                v["w_lo"] = json!(5e-324);
                v["proof"]["w_lo"] = json!(5e-324);
            }),
            "`w_lo` = 5e-324 is true but vacuous",
        ),
        (
            "w_lo = 100 (a false claim)",
            metric_edited(|v| {
                v["w_lo"] = json!(100.0);
                v["proof"]["w_lo"] = json!(100.0);
            }),
            "`w_lo` = 1e2 is false",
        ),
        (
            "swapped domain bounds",
            metric_edited(|v| {
                v["domain"]["lo"][0] = json!(2.0);
                v["domain"]["hi"][0] = json!(0.1);
            }),
            "`domain.lo[0]` = 2 exceeds",
        ),
        (
            "negative alpha",
            metric_edited(|v| v["alpha"] = json!(-1.0)),
            "`alpha` = -1",
        ),
        (
            "negated W",
            metric_edited(|v| {
                for c in v["w"]["coeffs"].as_array_mut().unwrap() {
                    for e in c.as_array_mut().unwrap() {
                        *e = json!(-e.as_f64().unwrap());
                    }
                }
            }),
            "not positive definite",
        ),
        (
            "slightly asymmetric W",
            metric_edited(|v| {
                let e = v["w"]["coeffs"][0][1].as_f64().unwrap();
                v["w"]["coeffs"][0][1] = json!(e + 1e-9);
            }),
            "not symmetric",
        ),
        (
            "unknown key",
            metric_edited(|v| v["w_mid"] = json!(1.0)),
            "unknown field `w_mid`",
        ),
        ("another plant's file", qt, "`w.basis.n_states` = 4"),
    ];
    for (what, bytes, needle) in cases {
        for allow in [false, true] {
            let dir = scratch("metric-regression");
            let (b, d) = (bytes.clone(), dir.clone());
            let out = guarded(CASE_LIMIT, move || metric_case(&b, &d, allow));
            let _ = std::fs::remove_dir_all(&dir);
            match out {
                Ok(Verdict::Rejected(msg)) => {
                    assert!(
                        msg.contains(needle),
                        "{what} (allow_unproven = {allow}): {msg}"
                    )
                }
                other => panic!("{what} (allow_unproven = {allow}): {other:?}"),
            }
        }
    }
}

/// The fuzzer's finds, kept as files (`tests/data/fuzz/*.toml`, named for the defect): each
/// goes through the harness and must be refused with a message.
/// - `control_character_in_a_comment.toml`: the reader's message was empty
///   (`fuzz.toml:4:55: ` and nothing else).
/// - `key_at_inside_a_utf8_char.toml`: `'\u{fffd}\u{fffd}\u{fffd}uinput = [` panicked
///   (`start byte index 8 is not a char boundary`) in the search for the key of a reader
///   error, which stepped one byte past a three-byte character.
#[test]
fn regression_fuzzer_finds() {
    let dir = Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/data/fuzz");
    let mut files: Vec<PathBuf> = std::fs::read_dir(&dir)
        .unwrap()
        .map(|e| e.unwrap().path())
        .collect();
    files.sort();
    assert!(files.len() >= 2, "{files:?}");
    for file in files {
        let bytes = std::fs::read(&file).unwrap();
        let scratch_dir = scratch("finds");
        let d = scratch_dir.clone();
        let out = guarded(CASE_LIMIT, move || scenario_case(&bytes, &d, false));
        let _ = std::fs::remove_dir_all(&scratch_dir);
        assert!(
            matches!(out, Ok(Verdict::Rejected(_))),
            "{}: {out:?}",
            file.display()
        );
    }
}
