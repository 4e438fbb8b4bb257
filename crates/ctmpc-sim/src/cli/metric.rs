//! The scenario's metric for the commands: the cache, the progress and the report lines.

use ctmpc_model::Plant;

use super::options::CommonOptions;
use super::progress::SynthesisProgress;
use crate::prepare::{obtain_metric_with, MetricOptions, ObtainedMetric};
use crate::report::metric_report;
use crate::scenario::Scenario;
use crate::SimError;

/// Obtain the scenario's metric with the command's options: the cache folder
/// ([`CommonOptions::cache_dir`]), the diagnosis' quick search (`--no-search`) and the
/// synthesis' progress on standard error ([`SynthesisProgress`]).
///
/// # Errors
/// As [`obtain_metric_with`].
pub(crate) fn scenario_metric<Pl, const N: usize, const M: usize, const P: usize>(
    scenario: &Scenario,
    plant: &Pl,
    opts: &CommonOptions,
) -> Result<ObtainedMetric<N, M>, SimError>
where
    Pl: Plant<N, M, P>,
{
    let progress = SynthesisProgress::new("synthesising the metric", opts.quiet);
    let got = obtain_metric_with(
        scenario,
        plant,
        &MetricOptions {
            cache: opts.cache_dir(scenario),
            progress: &progress,
            diagnose_search: !opts.no_search,
        },
    );
    progress.finish();
    got
}

/// The metric's report ([`metric_report`]) with the notes of the cache and the usability
/// check.
pub(crate) fn metric_text<const N: usize, const M: usize>(got: &ObtainedMetric<N, M>) -> String {
    let mut text = metric_report(&got.metric, &got.origin);
    for note in &got.notes {
        text.push_str("  ");
        text.push_str(note);
        text.push('\n');
    }
    text
}
