//! `ctmpc synthesize`.

use std::fmt::Write as _;
use std::path::PathBuf;

use ctmpc_model::Plant;

use super::metric::{metric_text, scenario_metric};
use super::options::CommonOptions;
use crate::run::files::{check_writable, write_text};
use crate::scenario::{PlantPair, PlantRunner, Scenario};
use crate::SimError;

/// `ctmpc synthesize`: synthesise (or read, or load from the cache) the scenario's metric,
/// with the search the scenario or `--beta max` asks for, and write it as
/// `{out}/{name}_metric.json`. Returns the report text and the file. A synthesis that does
/// not prove writes no file: its error says what to change
/// ([`ctmpc_metric::MetricError::Diagnosed`]).
///
/// # Errors
/// As [`obtain_metric_with`](crate::prepare::obtain_metric_with), plus [`SimError::Io`]
/// for the output.
pub fn synthesize_command(
    scenario: &Scenario,
    opts: &CommonOptions,
) -> Result<(String, PathBuf), SimError> {
    let _locks = super::options::lock_outputs([scenario], opts)?;
    scenario.dispatch(SynthesizeCommand { opts })
}

pub(crate) struct SynthesizeCommand<'a> {
    opts: &'a CommonOptions,
}

impl PlantRunner for SynthesizeCommand<'_> {
    type Output = (String, PathBuf);

    fn run<Pl, const N: usize, const M: usize, const P: usize>(
        self,
        scenario: &Scenario,
        plants: PlantPair<Pl>,
    ) -> Result<(String, PathBuf), SimError>
    where
        Pl: Plant<N, M, P> + Clone + Send + Sync + 'static,
    {
        check_writable(&scenario.output.dir)?;
        let got = scenario_metric(scenario, &plants.model, self.opts)?;
        let path = scenario
            .output
            .dir
            .join(format!("{}_metric.json", scenario.name));
        let json = got.metric.to_json()?;
        write_text(&path, &json)?;
        let mut report = metric_text(&got);
        let _ = writeln!(report, "  wrote {}", path.display());
        Ok((report, path))
    }
}
