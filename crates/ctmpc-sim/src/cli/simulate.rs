//! `ctmpc simulate`.

use std::fmt::Write as _;

use super::options::{lock_outputs, CommonOptions};
use super::scenario_run::{write_summary, ScenarioRun};
use crate::report::ResultsFile;
use crate::scenario::{ControllerKind, Scenario};
use crate::SimError;

/// `ctmpc simulate`: run the scenario's controller (or `kind`), write CSV + JSON + plots
/// and `summary.json`, and return the report and the data. With `seeds > 1`, also a
/// Monte Carlo of that controller over `seeds` realisations (mean and std); files are
/// written for the scenario's own seed.
///
/// # Errors
/// As [`obtain_metric`](crate::prepare::obtain_metric), [`Prepared::run`](crate::prepare::Prepared::run), [`write_result`](crate::cli::write_result).
pub fn simulate_command(
    scenario: &Scenario,
    kind: Option<ControllerKind>,
    seeds: usize,
    opts: &CommonOptions,
) -> Result<(String, ResultsFile), SimError> {
    let kind = kind.unwrap_or(scenario.controller.kind);
    let n = seeds.max(1);
    let _locks = lock_outputs([scenario], opts)?;
    let out = scenario.dispatch(ScenarioRun {
        kinds: &[kind],
        seeds: n,
        opts,
        metric_optional: true,
    })?;
    let mut report = out.report;
    let mut results = ResultsFile {
        command: opts.command.clone(),
        seeds: n,
        threads: rayon::current_num_threads(),
        scenarios: vec![out.results],
        outcome: None,
        interrupted_at: None,
    };
    results.mark_interrupts();
    if n > 1 {
        let _ = writeln!(
            report,
            "Monte Carlo over {n} noise realisations (mean ± std):"
        );
        report.push_str(&results.text_table());
    }
    let summaries = write_summary(&scenario.output.dir, &results)?;
    let _ = writeln!(
        report,
        "wrote {} files to {}",
        out.files + summaries.len(),
        scenario.output.dir.display()
    );
    Ok((report, results))
}
