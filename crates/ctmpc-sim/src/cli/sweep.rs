//! `ctmpc sweep`.

use std::fmt::Write as _;

use rayon::prelude::*;

use ctmpc_model::Plant;

use super::metric::{metric_text, scenario_metric};
use super::options::CommonOptions;
use crate::plot::{write_sweep, PlotOptions};
use crate::prepare::Prepared;
use crate::run::files::{check_writable, write_text};
use crate::scenario::{ControllerKind, PlantPair, PlantRunner, Scenario};
use crate::study::sweep::DistanceTally;
use crate::study::{seeds, Stat, Sweep, SweepPoint};
use crate::tally::Tallied;
use crate::SimError;

/// `ctmpc sweep`: run the banded CCMPC of `scenario` for each band in `bands` over
/// `seeds` realisations (in parallel), write `{name}_band_sweep.{csv,json,svg,png}` and
/// return the report with the sweep.
///
/// # Errors
/// [`SimError::Invalid`] for an empty band list or a negative or non-finite band; the
/// errors of [`obtain_metric_with`](crate::prepare::obtain_metric_with) and [`Prepared::run`].
pub fn sweep_command(
    scenario: &Scenario,
    bands: &[f64],
    seeds: usize,
    opts: &CommonOptions,
) -> Result<(String, Sweep), SimError> {
    if bands.is_empty() {
        return Err(SimError::invalid(
            "--band",
            "give at least one band, e.g. --band 0,0.05,0.1",
        ));
    }
    if let Some(b) = bands.iter().find(|b| !(b.is_finite() && **b >= 0.0)) {
        return Err(SimError::invalid(
            "--band",
            format!("= {b} is not a Riemannian radius; bands must be finite and nonnegative"),
        ));
    }
    let _locks = super::options::lock_outputs([scenario], opts)?;
    scenario.dispatch(SweepRun {
        bands,
        seeds: seeds.max(1),
        opts,
    })
}

pub(crate) struct SweepRun<'a> {
    bands: &'a [f64],
    seeds: usize,
    opts: &'a CommonOptions,
}

impl PlantRunner for SweepRun<'_> {
    type Output = (String, Sweep);

    fn run<Pl, const N: usize, const M: usize, const P: usize>(
        self,
        scenario: &Scenario,
        plants: PlantPair<Pl>,
    ) -> Result<(String, Sweep), SimError>
    where
        Pl: Plant<N, M, P> + Clone + Send + Sync + 'static,
    {
        let mut base = scenario.clone();
        base.controller.band_fraction = None;
        let plant = plants.model.clone();
        let mut prepared = Prepared::with_plants(base, plants, None)?;
        check_writable(&scenario.output.dir)?;
        let got = scenario_metric(scenario, &plant, self.opts)?;
        let mut report = metric_text(&got);
        let metric = got.metric;
        if let Some(m) = &prepared.plant_mismatch {
            report.push_str(&m.report());
        }
        prepared.metric = Some(metric);
        let seed_list = seeds(scenario.disturbance.seed, self.seeds);
        let mut points = Vec::with_capacity(self.bands.len());
        for &band in self.bands {
            prepared.scenario.controller.band = band;
            let kind = if band > 0.0 {
                ControllerKind::CcmpcBand
            } else {
                ControllerKind::Ccmpc
            };
            // The runs keep no record: their figures and distances are tallied as they go.
            let results: Vec<_> = seed_list
                .par_iter()
                .map(|&seed| {
                    let mut d = DistanceTally::default();
                    prepared
                        .run_into(kind, Some(seed), None, &mut d)
                        .map(|t| (t, d))
                })
                .collect::<Result<_, _>>()?;
            let col = |f: &dyn Fn(&(Tallied<N>, DistanceTally)) -> f64| {
                Stat::of(&results.iter().map(f).collect::<Vec<_>>())
            };
            // Each run was checked against this band by `Prepared::run_into` (its
            // `checked_band` is the band for `ccmpc_band` and 0 for `ccmpc` at band 0).
            let band_violations = results
                .iter()
                .map(|(r, _)| r.theory.map_or(0, |t| t.distance_violations))
                .sum();
            let point = SweepPoint {
                band,
                cost: col(&|(r, _)| r.summary.cost),
                max_distance: col(&|(_, d)| d.max),
                mean_distance: col(&|(_, d)| d.sum / d.count.max(1) as f64),
                tracking: col(&|(r, _)| r.summary.tracking),
                band_violations,
                fallback_share: results
                    .iter()
                    .map(|(r, _)| r.summary.fallback_share)
                    .sum::<f64>()
                    / results.len().max(1) as f64,
            };
            let _ = writeln!(
                report,
                "band {band:.4}: cost {:.5} ± {:.5} {}, max d {:.4}, {} band violation(s)",
                point.cost.mean,
                point.cost.std,
                scenario.cost.label(),
                point.max_distance.mean,
                point.band_violations
            );
            points.push(point);
        }
        let sweep = Sweep {
            scenario: scenario.name.clone(),
            cost_label: scenario.cost.label(),
            runs: seed_list.len(),
            points,
        };
        let o = &scenario.output;
        let stem = format!("{}_band_sweep", scenario.name);
        let mut csv = String::from("band,cost_mean,cost_std,max_distance_mean,max_distance_std,mean_distance_mean,mean_distance_std,tracking_mean,tracking_std,band_violations,fallback_share\n");
        for p in &sweep.points {
            let _ = writeln!(
                csv,
                "{},{},{},{},{},{},{},{},{},{},{}",
                p.band,
                p.cost.mean,
                p.cost.std,
                p.max_distance.mean,
                p.max_distance.std,
                p.mean_distance.mean,
                p.mean_distance.std,
                p.tracking.mean,
                p.tracking.std,
                p.band_violations,
                p.fallback_share
            );
        }
        write_text(&o.dir.join(format!("{stem}.csv")), &csv)?;
        let json = serde_json::to_string_pretty(&sweep)
            .map_err(|e| SimError::invalid("sweep", e.to_string()))?;
        write_text(&o.dir.join(format!("{stem}.json")), &json)?;
        let plots = write_sweep(
            &sweep,
            &PlotOptions {
                dir: o.dir.clone(),
                prefix: scenario.name.clone(),
                svg: o.svg,
                png: o.png,
                beta: None,
                size: (700, 460),
            },
        )?;
        report.push('\n');
        report.push_str(&sweep.markdown());
        let _ = writeln!(
            report,
            "wrote {} files to {} ({})",
            plots.len() + 2,
            o.dir.display(),
            self.opts.command
        );
        Ok((report, sweep))
    }
}
