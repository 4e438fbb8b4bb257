//! Running a prepared scenario with its figures tallied on the way.

use std::path::PathBuf;

use ctmpc_geodesic::GeodesicSettings;
use ctmpc_metric::RiemannianMetric;
use ctmpc_model::Plant;
use nalgebra::SVector;

use super::cost::CostTally;
use super::summary::{Summary, SummaryBuilder};
use super::theory::{TheoryBuilder, TheoryCheck};
use crate::prepare::Prepared;
use crate::run::stream::StreamSink;
use crate::run::{
    run_loop, unended, Collect, Euclidean, Generated, GeodesicDistance, LoopSpec, RecordSink, Run,
    RunEnd, RunHeader, Sliding, StepRecord,
};
use crate::scenario::ControllerKind;
use crate::SimError;

impl<Pl, const N: usize, const M: usize, const P: usize> Prepared<Pl, N, M, P>
where
    Pl: Plant<N, M, P> + Clone + Send + Sync + 'static,
{
    /// Run one controller kind on one noise realisation: the controller (built on the
    /// model `plant`) in closed loop with the simulated `true_plant`, the whole record in
    /// memory ([`Prepared::run_into`] with [`Collect`]).
    ///
    /// # Errors
    /// As [`Prepared::run_into`].
    pub fn run(
        &self,
        kind: ControllerKind,
        seed: Option<u64>,
        progress: Option<&indicatif::ProgressBar>,
    ) -> Result<RunResult<N, M, P>, SimError> {
        let mut collect = Collect::default();
        let tallied = self.run_into(kind, seed, progress, &mut collect)?;
        let run = collect.into_run().ok_or_else(unended)?;
        Ok(self.result(kind, run, tallied, None))
    }

    /// [`Prepared::run`] with the record streamed to the files of `[output]` during the
    /// run ([`StreamSink`], prefix [`Scenario::run_prefix`](crate::scenario::Scenario::run_prefix)): the result's `run` holds the
    /// steps kept for the plots and [`RunResult::written`] names the files.
    ///
    /// # Errors
    /// As [`Prepared::run_into`] (a file that cannot be written included).
    pub fn run_streamed(
        &self,
        kind: ControllerKind,
        seed: Option<u64>,
        progress: Option<&indicatif::ProgressBar>,
    ) -> Result<RunResult<N, M, P>, SimError> {
        let o = &self.scenario.output;
        let mut sink = StreamSink::new(&o.dir, &self.scenario.run_prefix(kind), o.csv, o.json);
        let tallied = self.run_into(kind, seed, progress, &mut sink)?;
        let (run, files) = sink.into_parts().ok_or_else(unended)?;
        Ok(self.result(kind, run, tallied, Some(files)))
    }

    /// The result of a run of `kind` from its record and its tallied figures.
    fn result(
        &self,
        kind: ControllerKind,
        run: Run<N, M, P>,
        tallied: Tallied<N>,
        written: Option<Vec<PathBuf>>,
    ) -> RunResult<N, M, P> {
        RunResult {
            cost_label: self.scenario.cost.label(),
            kind,
            run,
            summary: tallied.summary,
            theory: tallied.theory,
            written,
        }
    }

    /// Run one controller kind on one noise realisation with its record going to `sink`,
    /// and return its figures: the [`Summary`] (with the realised cost) and the
    /// [`TheoryCheck`] (with a metric) are tallied step by step on the way, so a sink that
    /// keeps nothing ([`crate::Discard`]) or streams to disk ([`crate::run::stream::StreamSink`])
    /// runs in memory that does not grow with `T`.
    ///
    /// # Errors
    /// The errors of [`Prepared::controller`], [`Prepared::realise`] and
    /// [`crate::run::simulate_into`] (the sink's included).
    pub fn run_into(
        &self,
        kind: ControllerKind,
        seed: Option<u64>,
        progress: Option<&indicatif::ProgressBar>,
        sink: &mut dyn RecordSink<N, M, P>,
    ) -> Result<Tallied<N>, SimError> {
        let len = self.scenario.data_steps();
        let disturbance = self.scenario.checked_disturbance(len, seed)?;
        let prices = self.scenario.checked_prices(len + 1, seed)?;
        let mut controller = self.controller(kind)?;
        let spec = LoopSpec {
            scenario: &self.scenario.name,
            plant: &self.true_plant,
            x0: self.x0,
            steps: self.scenario.steps,
            forecast_model: self.forecast_model(kind),
            price_model: prices.as_ref().map(|_| self.scenario.cost.price_forecast),
            injection: self.injection(seed)?,
        };
        let h = controller.horizon();
        let mut inputs = Generated {
            reference: self.scenario.reference_gen(&self.plant, len, false)?,
            states: Sliding::new(h + 1),
            inputs: Sliding::new(h + 1),
            disturbance: disturbance.stream()?,
            actual: Sliding::new(h + 1),
            deterministic: Sliding::new(h + 1),
            prices: match &prices {
                Some(d) => Some((d.stream()?, Sliding::new(h + 1))),
                None => None,
            },
        };
        inputs.states.push(inputs.reference.state());
        // The band of the bounds needs the metric (a band fraction is of its diameter).
        let band = match self.metric {
            Some(_) => self.checked_band(kind)?,
            None => 0.0,
        };
        let mut tally = TallySink {
            summary: SummaryBuilder::with_capacity(self.scenario.steps),
            theory: self.metric.as_ref().map(|m| {
                TheoryBuilder::new(
                    m.beta,
                    m.bounds(),
                    m.alpha,
                    TheoryCheck::DEFAULT_ABS_TOL,
                    band,
                )
                .with_unmatched(
                    ctmpc_mpc::unmatched_channels(&self.plant, &self.plant.state_box())
                        .first()
                        .map(|(j, _)| j + 1),
                )
            }),
            cost: self.cost_tally(),
            inner: sink,
        };
        let end = match &self.metric {
            Some(metric) => {
                let mut distance =
                    GeodesicDistance::new(metric.clone(), GeodesicSettings::default())
                        .map_err(|e| SimError::invalid("geodesic settings", e.to_string()))?;
                run_loop(
                    &spec,
                    &mut inputs,
                    &mut controller,
                    &mut distance,
                    &mut tally,
                    progress,
                )?
            }
            None => run_loop(
                &spec,
                &mut inputs,
                &mut controller,
                &mut Euclidean,
                &mut tally,
                progress,
            )?,
        };
        let TallySink {
            summary,
            theory,
            cost,
            ..
        } = tally;
        Ok(Tallied {
            summary: Summary {
                cost: cost.finish(&end.final_reference),
                ..summary.finish(&end)
            },
            theory: theory.map(|t| t.finish(&end)),
            end,
        })
    }
}

/// One run with its summary and checks.
#[derive(Debug, Clone)]
pub struct RunResult<const N: usize, const M: usize, const P: usize> {
    /// The controller kind.
    pub kind: ControllerKind,
    /// The record.
    pub run: Run<N, M, P>,
    /// The table columns.
    pub summary: Summary,
    /// The checks of the theory (with a metric).
    pub theory: Option<TheoryCheck>,
    /// What [`Summary::cost`] is (the unit of an economic cost, else its formula).
    pub cost_label: String,
    /// The files the record was streamed to during the run (`None`: the record is all
    /// in `run`). When `Some`, `run.steps` holds only the selection kept for the plots
    /// ([`crate::run::stream::StreamSink`]) and `run.measured`, `run.forecasts` are empty.
    pub written: Option<Vec<PathBuf>>,
}

/// What a run amounts to without its record ([`Prepared::run_into`]).
#[derive(Debug, Clone)]
pub struct Tallied<const N: usize> {
    /// How the run ended.
    pub end: RunEnd<N>,
    /// Its columns, the realised cost included.
    pub summary: Summary,
    /// The checks of the theory (with a metric).
    pub theory: Option<TheoryCheck>,
}

/// The sink of [`Prepared::run_into`]: tallies the figures, then hands each step on.
pub(crate) struct TallySink<'a, 's, Pl, const N: usize, const M: usize, const P: usize> {
    summary: SummaryBuilder,
    theory: Option<TheoryBuilder>,
    cost: CostTally<'a, Pl, N, M, P>,
    inner: &'s mut dyn RecordSink<N, M, P>,
}

impl<Pl, const N: usize, const M: usize, const P: usize> RecordSink<N, M, P>
    for TallySink<'_, '_, Pl, N, M, P>
where
    Pl: Plant<N, M, P> + Clone + Send + Sync + 'static,
{
    fn begin(&mut self, header: &RunHeader<N, M>) -> Result<(), SimError> {
        self.inner.begin(header)
    }

    fn step(
        &mut self,
        record: StepRecord<N, M, P>,
        measured: Option<&SVector<f64, N>>,
        forecast: &[SVector<f64, P>],
    ) -> Result<(), SimError> {
        self.summary.push(&record);
        if let Some(t) = &mut self.theory {
            t.push(&record);
        }
        self.cost.push(&record);
        self.inner.step(record, measured, forecast)
    }

    fn end(&mut self, end: &RunEnd<N>) -> Result<(), SimError> {
        self.inner.end(end)
    }
}
