//! `ctmpc synthesize`.

use std::fmt::Write as _;
use std::path::PathBuf;

use ctmpc_model::Plant;

use super::options::CommonOptions;
use super::progress::spinner;
use crate::prepare::obtain_metric;
use crate::report::metric_report;
use crate::run::files::{check_writable, write_text};
use crate::scenario::{PlantPair, PlantRunner, Scenario};
use crate::SimError;

/// `ctmpc synthesize`: synthesise (or read) the scenario's metric and write it as
/// `{out}/{name}_metric.json`. Returns the report text and the file.
///
/// # Errors
/// As [`obtain_metric`], plus [`SimError::Io`] for the output.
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
        let bar = spinner("synthesising the metric", self.opts.quiet);
        let (metric, origin) = obtain_metric(scenario, &plants.model)?;
        bar.finish_and_clear();
        let path = scenario
            .output
            .dir
            .join(format!("{}_metric.json", scenario.name));
        let json = metric.to_json()?;
        write_text(&path, &json)?;
        let mut report = metric_report(&metric, &origin);
        let _ = writeln!(report, "  wrote {}", path.display());
        Ok((report, path))
    }
}
