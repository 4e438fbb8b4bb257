//! `ctmpc compare`.

use std::fmt::Write as _;
use std::path::Path;

use super::options::{lock_outputs, CommonOptions};
use super::scenario_run::{write_summary, Preflight, ScenarioRun};
use crate::report::ResultsFile;
use crate::run::files::{check_file_writable, write_text};
use crate::scenario::{ControllerKind, Scenario};
use crate::SimError;

/// `ctmpc compare`: the baseline set on each scenario; returns the text report and the
/// data, writes one overview plot per scenario and controller and `summary.json` (into
/// the first scenario's output folder). With `results`, also writes the Markdown page
/// there, headed by `opts.command` (the command that regenerates it).
///
/// # Errors
/// As [`simulate_command`](crate::cli::simulate_command).
pub fn compare_command(
    scenarios: &[Scenario],
    kinds: &[ControllerKind],
    seeds: usize,
    opts: &CommonOptions,
    results: Option<&Path>,
) -> Result<(String, ResultsFile), SimError> {
    let mut report = String::new();
    let n = seeds.max(1);
    // Everything checked before any work: the results page's path, then every scenario's
    // inputs (series, signals, reference, output folder), not only the first's.
    if let Some(path) = results {
        check_file_writable(path)?;
    }
    let _locks = lock_outputs(scenarios, opts)?;
    if scenarios.len() > 1 {
        for scenario in scenarios {
            scenario.dispatch(Preflight)?;
        }
    }
    let mut data = ResultsFile {
        command: opts.command.clone(),
        seeds: n,
        threads: rayon::current_num_threads(),
        scenarios: Vec::new(),
        outcome: None,
        interrupted_at: None,
    };
    for scenario in scenarios {
        let out = scenario.dispatch(ScenarioRun {
            kinds,
            seeds: n,
            opts,
            metric_optional: false,
        })?;
        report.push_str(&out.report);
        data.scenarios.push(out.results);
    }
    data.mark_interrupts();
    report.push('\n');
    report.push_str(&data.text_table());
    if let Some(first) = scenarios.first() {
        write_summary(&first.output.dir, &data)?;
    }
    if let Some(path) = results.filter(|_| data.outcome.is_none()) {
        let first_seed = scenarios.first().map_or(0, |s| s.disturbance.seed);
        write_text(path, &data.markdown(first_seed))?;
        let _ = writeln!(report, "wrote {}", path.display());
    }
    Ok((report, data))
}
