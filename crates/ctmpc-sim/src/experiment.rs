//! From a scenario to runs: the metric, the controllers, the closed loop, the checks.

use std::path::PathBuf;

use ctmpc_geodesic::GeodesicSettings;
use ctmpc_metric::{synthesize, Metric, RiemannianMetric};
use ctmpc_model::{ForecastModel, Plant, Realisation, RealisationStream, Trajectory};
use nalgebra::SVector;
use serde::{Deserialize, Serialize};

use ctmpc_model::BoxSet;
use ctmpc_mpc::{
    feedforward, CcMpc, Controller, EconomicCost, FeedbackController, FeedbackOptions,
    GeodesicOracle, KeepControl, MpcSettings, OpenLoop, Stage, StageCost,
};

use crate::faults::PlantMismatch;
use crate::inject::Injection;
use crate::runner::{run_loop, unended, LoopSpec, RunInputs, Sliding};
use crate::scenario::ControllerKind;
use crate::scenario::ReferenceGen;
use crate::stream::StreamSink;
use crate::summary::{SummaryBuilder, TheoryBuilder};
use crate::{
    Collect, DistanceMeasure, GeodesicDistance, RecordSink, Run, RunEnd, RunHeader, Scenario,
    SimError, StepRecord, Summary, TheoryCheck,
};

/// The metric diameter of a box: the largest geodesic distance between opposite corners
/// (`2^(N-1)` diagonals), with the default geodesic settings.
///
/// # Errors
/// [`SimError::Invalid`] when a geodesic cannot be computed.
pub fn metric_diameter<const N: usize, const M: usize>(
    metric: &Metric<N, M>,
    x_box: &BoxSet<N>,
) -> Result<f64, SimError> {
    let mut distance = GeodesicDistance::new(metric.clone(), GeodesicSettings::default())
        .map_err(|e| SimError::invalid("geodesic settings", e.to_string()))?;
    let (lo, hi) = (x_box.lo(), x_box.hi());
    let mut best: f64 = 0.0;
    for pattern in 0..(1usize << N.saturating_sub(1)) {
        let mut a = *lo;
        let mut b = *hi;
        for j in 1..N {
            if pattern & (1 << (j - 1)) != 0 {
                a[j] = hi[j];
                b[j] = lo[j];
            }
        }
        let d = distance.distance(&a, &b).map_err(|e| {
            SimError::invalid(
                "controller.band_fraction",
                format!("the metric diameter of the state box: {e}"),
            )
        })?;
        best = best.max(d);
    }
    Ok(best)
}

/// Where a metric came from.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(tag = "source", rename_all = "snake_case")]
pub enum MetricOrigin {
    /// Read from a file.
    File {
        /// The file.
        path: PathBuf,
    },
    /// Synthesised for this run (seconds of wall time).
    Synthesised {
        /// Wall time of the synthesis in seconds.
        seconds: f64,
    },
}

/// Read the scenario's metric file, or synthesise the metric with the scenario's settings.
///
/// # Errors
/// [`SimError::Io`] / [`SimError::Metric`] for an unreadable or invalid metric file (a
/// file whose `beta` differs from `metric.beta` is [`SimError::Invalid`]), and the
/// synthesis errors of the metric layer (infeasible, not certified, ...), which say what
/// to relax.
pub fn obtain_metric<Pl, const N: usize, const M: usize, const P: usize>(
    scenario: &Scenario,
    plant: &Pl,
) -> Result<(Metric<N, M>, MetricOrigin), SimError>
where
    Pl: Plant<N, M, P>,
{
    if let Some(file) = &scenario.metric.file {
        let path = if file.is_absolute() {
            file.clone()
        } else {
            scenario.base_dir.join(file)
        };
        let text = std::fs::read_to_string(&path).map_err(|e| SimError::io("read", &path, e))?;
        let metric = if scenario.metric.allow_unproven {
            let m = Metric::<N, M>::from_json_unproven(&text)?;
            if let Err(e) = m.check_proof_record() {
                log::warn!("using the unproven metric `{}`: {e}", path.display());
            }
            check_covers(&m, plant, &path, false)?;
            m
        } else {
            let m = Metric::<N, M>::from_json(&text)?;
            check_covers(&m, plant, &path, true)?;
            m
        };
        if (metric.beta - scenario.metric.beta).abs() > 1e-12 {
            return Err(SimError::invalid(
                "metric.file",
                format!(
                    "`{}` was synthesised with beta = {} but metric.beta = {}; re-synthesise or change metric.beta",
                    path.display(),
                    metric.beta,
                    scenario.metric.beta
                ),
            ));
        }
        return Ok((metric, MetricOrigin::File { path }));
    }
    let settings = scenario.metric.settings(scenario.plant.kind);
    if !settings.prove && !scenario.metric.allow_unproven {
        return Err(SimError::invalid(
            "metric.synthesis.prove",
            "= false synthesises a metric that is only sampled; set metric.allow_unproven = true to run with it anyway, or remove the key".to_string(),
        ));
    }
    let t0 = std::time::Instant::now();
    let metric = synthesize(plant, &settings)?;
    Ok((
        metric,
        MetricOrigin::Synthesised {
            seconds: t0.elapsed().as_secs_f64(),
        },
    ))
}

/// A metric file is usable for a plant only if its domain covers the plant's state box and
/// (with `check_proof`) its proof is for that plant and covers its state, input and
/// exogenous boxes.
fn check_covers<Pl, const N: usize, const M: usize, const P: usize>(
    metric: &Metric<N, M>,
    plant: &Pl,
    path: &std::path::Path,
    check_proof: bool,
) -> Result<(), SimError>
where
    Pl: Plant<N, M, P>,
{
    let (x, u, v) = (plant.state_box(), plant.input_box(), plant.exogenous_box());
    let dom = metric.domain;
    if !dom.covers(&x) {
        return Err(SimError::invalid(
            "metric.file",
            format!(
                "`{}` has the domain {:?} .. {:?}, which does not cover the plant's state box {:?} .. {:?}; re-synthesise for this plant",
                path.display(),
                dom.lo().as_slice(),
                dom.hi().as_slice(),
                x.lo().as_slice(),
                x.hi().as_slice()
            ),
        ));
    }
    let Some(proof) = metric.proof.as_ref().filter(|_| check_proof) else {
        return Ok(());
    };
    let covers = |(lo, hi): &(Vec<f64>, Vec<f64>), blo: &[f64], bhi: &[f64]| {
        lo.len() == blo.len()
            && hi.len() == bhi.len()
            && lo.iter().zip(blo).all(|(a, b)| a <= b)
            && hi.iter().zip(bhi).all(|(a, b)| a >= b)
    };
    let fingerprint = ctmpc_metric::plant_fingerprint(plant);
    let ok = proof.plant == plant.name()
        && proof.plant_fingerprint == fingerprint
        && covers(&proof.state_box, x.lo().as_slice(), x.hi().as_slice())
        && covers(&proof.input_box, u.lo().as_slice(), u.hi().as_slice())
        && covers(&proof.exogenous_box, v.lo().as_slice(), v.hi().as_slice());
    if ok {
        Ok(())
    } else {
        Err(SimError::invalid(
            "metric.file",
            format!(
                "`{}` is proven for plant `{}` on X = {:?}, U = {:?}, V = {:?}, which does not cover this scenario's plant `{}` (or that plant's parameters differ: plant fingerprint {} in the proof, {} here); re-synthesise for this plant",
                path.display(),
                proof.plant,
                proof.state_box,
                proof.input_box,
                proof.exogenous_box,
                plant.name(),
                proof.plant_fingerprint,
                fingerprint
            ),
        ))
    }
}

/// A scenario made ready to run: plant, initial state, reference and metric, for a plant
/// `Pl` with `N` states, `M` inputs and `P` exogenous inputs.
#[derive(Debug, Clone)]
pub struct Prepared<Pl, const N: usize, const M: usize, const P: usize> {
    /// The scenario.
    pub scenario: Scenario,
    /// Its plant as the controllers model it: the controllers, their feedforward, the
    /// reference, the metric and the realised cost use it.
    pub plant: Pl,
    /// The simulated (true) plant of the closed loop ([`crate::RunSetup::plant`]): `plant`
    /// unless `[faults.plant]` gives a plant-model mismatch.
    pub true_plant: Pl,
    /// How `true_plant` differs from `plant` (`None`: they are the same).
    pub plant_mismatch: Option<PlantMismatch>,
    /// `x_0`.
    pub x0: SVector<f64, N>,
    /// The metric (absent when only metric-free controllers are run).
    pub metric: Option<Metric<N, M>>,
    /// The MPC controllers' stage cost (`[cost]`).
    pub cost: EconomicCost<N, M>,
}

impl<Pl, const N: usize, const M: usize, const P: usize> Prepared<Pl, N, M, P>
where
    Pl: Plant<N, M, P> + Clone + Send + Sync + 'static,
{
    /// Prepare a scenario for its plant (the controllers' model): the initial state (in
    /// the plant's state box), the reference over `T + N` steps (in the plant's boxes),
    /// the simulated plant (`plant` with the overlay of `[faults.plant]`,
    /// [`crate::faults::true_plant`]), and take the given metric. Cheap: commands call it
    /// before they synthesise a metric.
    ///
    /// # Errors
    /// The errors of [`Scenario::initial_state`]; [`SimError::Invalid`] for an initial
    /// state outside the box (`initial.state`) or a reference that leaves it (`reference`,
    /// naming the step); the other errors of [`Scenario::reference`] and those of
    /// [`crate::faults::true_plant`].
    pub fn new(
        scenario: Scenario,
        plant: Pl,
        metric: Option<Metric<N, M>>,
    ) -> Result<Self, SimError> {
        let x0: SVector<f64, N> = scenario.initial_state()?;
        plant.state_box().check("initial state", &x0).map_err(|e| {
            SimError::invalid(
                "initial.state",
                format!("{e}; start inside the plant's state box"),
            )
        })?;
        let len = scenario.data_steps();
        // The reference over the whole run, checked without keeping it (each run
        // generates it again step by step: the memory of a run does not grow with T).
        let in_boxes = |e: SimError| {
            match e {
            SimError::Model(m @ ctmpc_model::ModelError::OutOfBox { .. }) => SimError::invalid(
                "reference",
                format!(
                    "{m}: the reference must stay in the plant's boxes for T + N = {len} steps; shorten `steps`, start elsewhere (`reference.start`) or change the reference signals"
                ),
            ),
            other => other,
        }
        };
        let mut reference = scenario
            .reference_gen::<Pl, N, M, P>(&plant, len, true)
            .map_err(in_boxes)?;
        for _ in 0..len {
            reference
                .next_step()
                .map_err(|e| in_boxes(SimError::from(e)))?;
        }
        let cost = scenario.cost::<N, M>()?;
        let (true_plant, plant_mismatch) = crate::faults::true_plant(&scenario, &plant)?;
        let prepared = Self {
            scenario,
            plant,
            true_plant,
            plant_mismatch,
            x0,
            metric,
            cost,
        };
        prepared.injection(None)?;
        if !prepared.scenario.faults.disturbance_beyond_v {
            prepared.check_disturbance_in_v()?;
        }
        Ok(prepared)
    }

    /// The deterministic part of the disturbance must stay in the exogenous box `V` (the
    /// metric is proven there) over the `T + N` steps a run reads; its noise cannot be
    /// bounded and is left to the keep-control policy.
    fn check_disturbance_in_v(&self) -> Result<(), SimError> {
        let v = self.plant.exogenous_box();
        let len = self.scenario.data_steps();
        let disturbance = self.scenario.checked_disturbance(len, None)?;
        let mut stream = disturbance.stream::<P>()?;
        for k in 0..len {
            let (_, nu) = stream.next_values()?;
            match v.check("disturbance", &nu) {
                Ok(()) => {}
                Err(ctmpc_model::ModelError::OutOfBox {
                    index,
                    value,
                    lo,
                    hi,
                    ..
                }) => {
                    return Err(SimError::invalid(
                        format!("disturbance.channels[{index}]"),
                        format!(
                            "the deterministic part is {value} at k = {k}, outside V = [{lo}, {hi}] where the metric is proven; keep the signal inside V, widen the plant's exogenous box and re-synthesise, or set faults.disturbance_beyond_v = true to run it as a fault"
                        ),
                    ))
                }
                Err(e) => {
                    return Err(SimError::invalid(
                        "disturbance.channels",
                        format!("the deterministic part at k = {k}: {e}"),
                    ))
                }
            }
        }
        Ok(())
    }

    /// The economic band `rho` (`controller.band`, or `controller.band_fraction` times the
    /// state box's metric diameter: the largest geodesic distance between opposite
    /// corners of the box, one solve per diagonal).
    ///
    /// # Errors
    /// [`SimError::Unavailable`] for a fraction without a metric; [`SimError::Invalid`]
    /// when a diagonal's geodesic cannot be computed.
    pub fn band(&self) -> Result<f64, SimError> {
        let c = &self.scenario.controller;
        let Some(fraction) = c.band_fraction else {
            return Ok(c.band);
        };
        let metric = self.metric.as_ref().ok_or_else(|| SimError::Unavailable {
            what: "controller.band_fraction".into(),
            reason: "it is a fraction of the metric diameter; give [metric] settings or a metric file, or give `band`".into(),
        })?;
        Ok(fraction * metric_diameter(metric, &self.plant.state_box())?)
    }

    /// The band a kind's run is checked against: the scenario's band for `ccmpc_band` and
    /// for the controllers without a guarantee of their own (`empc`, `open_loop`: a
    /// violation shows what the band's guarantee is worth), 0 (the paper's bounds, which
    /// they guarantee) for the others.
    ///
    /// # Errors
    /// As [`Prepared::band`].
    pub fn checked_band(&self, kind: ControllerKind) -> Result<f64, SimError> {
        match kind {
            ControllerKind::CcmpcBand | ControllerKind::Empc | ControllerKind::OpenLoop
                if self.scenario.controller.has_band() =>
            {
                self.band()
            }
            _ => Ok(0.0),
        }
    }

    /// The scenario's realised cost of a run (see [`Summary::cost`]): for an economic cost
    /// `sum_k price_k (c^T u_k + d^T x_k + e)` at the actual prices, otherwise
    /// `sum_k l(x_k, u_k)` with the reference `x*_k` and the feedforward `u*_k` under the
    /// actual `nu_k` (what the controller's `u*_0` is at that step). The record is
    /// replayed through a [`CostTally`].
    pub fn realised_cost(&self, run: &Run<N, M, P>) -> f64 {
        let mut tally = self.cost_tally();
        run.steps.iter().for_each(|r| tally.push(r));
        tally.finish(&run.final_reference)
    }

    /// [`Prepared::realised_cost`] step by step.
    pub fn cost_tally(&self) -> CostTally<'_, Pl, N, M, P> {
        CostTally {
            prepared: self,
            pending: None,
            total: 0.0,
        }
    }

    /// The metric, or an error naming the controller that needs it.
    ///
    /// # Errors
    /// [`SimError::Unavailable`].
    pub fn metric(&self, who: ControllerKind) -> Result<&Metric<N, M>, SimError> {
        self.metric.as_ref().ok_or_else(|| SimError::Unavailable {
            what: format!("controller `{}`", who.as_str()),
            reason: "it needs a contraction metric; give [metric] settings or a metric file".into(),
        })
    }

    /// The forecast model a controller kind runs with: the scenario's, except that
    /// `ccmpc_hold` holds the measurement.
    pub fn forecast_model(&self, kind: ControllerKind) -> ForecastModel {
        match kind {
            ControllerKind::CcmpcHold => ForecastModel::HoldLast,
            _ => self.scenario.forecast.model,
        }
    }

    /// Build a controller of the given kind with the scenario's settings (wiring only:
    /// every controller is the MPC layer's), wrapped in the keep-control policy
    /// ([`KeepControl`], with the saturated contracting feedback as its fallback) unless
    /// `controller.strict` is set or the kind is `open_loop`.
    ///
    /// # Errors
    /// [`SimError::Unavailable`] when the kind needs a metric and there is none, or a
    /// lower layer rejects the settings.
    pub fn controller(
        &self,
        kind: ControllerKind,
    ) -> Result<Box<dyn Controller<N, M, P> + Send>, SimError> {
        let bare = self.bare_controller(kind)?;
        if self.scenario.controller.strict || kind == ControllerKind::OpenLoop {
            return Ok(bare);
        }
        // Keep control (docs/design.md): the contracting feedback with feedforward,
        // saturated, where the controller cannot act.
        let metric = self.metric(kind)?;
        let fallback = self.feedback(kind, true)?;
        Ok(Box::new(KeepControl::new(
            bare,
            fallback,
            metric.domain,
            self.plant.input_box(),
            self.plant.exogenous_box(),
        )))
    }

    /// The contracting feedback with feedforward on the scenario's model, geodesic
    /// settings and `verify`: the `feedback_ff` controller (`saturate` from the scenario)
    /// and the keep-control fallback of every kind (`saturate = true`).
    fn feedback(
        &self,
        kind: ControllerKind,
        saturate: bool,
    ) -> Result<FeedbackController<Pl, Metric<N, M>, GeodesicOracle<N, M>, N, M, P>, SimError> {
        let c = &self.scenario.controller;
        Ok(FeedbackController::new(
            self.plant.clone(),
            self.metric(kind)?.clone(),
            GeodesicOracle::<N, M>::new(c.geodesic)?,
            FeedbackOptions {
                compensate: true,
                saturate,
                verify: c.verify,
            },
        )?)
    }

    /// The controller of a kind without the keep-control policy (`controller.strict`).
    fn bare_controller(
        &self,
        kind: ControllerKind,
    ) -> Result<Box<dyn Controller<N, M, P> + Send>, SimError> {
        let c = &self.scenario.controller;
        Ok(match kind {
            ControllerKind::OpenLoop => Box::new(OpenLoop),
            ControllerKind::FeedbackFf => Box::new(self.feedback(kind, c.saturate)?),
            ControllerKind::Ccmpc
            | ControllerKind::CcmpcBand
            | ControllerKind::CcmpcHold
            | ControllerKind::Empc => {
                let metric = self.metric(kind)?.clone();
                let settings = MpcSettings {
                    band: if kind == ControllerKind::CcmpcBand {
                        self.band()?
                    } else {
                        0.0
                    },
                    ..c.mpc_settings(kind)
                };
                let mut mpc =
                    CcMpc::with_geodesics(self.plant.clone(), metric, self.cost, settings)?;
                mpc.set_name(kind.as_str());
                Box::new(mpc)
            }
        })
    }

    /// The faults `[faults]` injects into a run whose disturbance seed is `seed`
    /// (default the scenario's): the fault draws are seeded from it.
    ///
    /// # Errors
    /// As [`Injection::resolve`].
    pub fn injection(&self, seed: Option<u64>) -> Result<Injection<N, P>, SimError> {
        let f = &self.scenario.faults;
        Ok(Injection {
            model_mismatch: self.plant_mismatch.is_some(),
            ..Injection::resolve(
                f.measurement.as_ref(),
                f.forecast.as_ref(),
                seed.unwrap_or(self.scenario.disturbance.seed),
            )?
        })
    }

    /// The reference over `T + N` steps (`T + N + 1` states), in memory: runs generate it
    /// step by step ([`Scenario::reference_gen`]); this is for reading it whole.
    ///
    /// # Errors
    /// As [`Scenario::reference`] (it was checked by [`Prepared::new`]).
    pub fn reference(&self) -> Result<Trajectory<N, M, P>, SimError> {
        self.scenario
            .reference(&self.plant, self.scenario.data_steps())
    }

    /// Realise the disturbance for `T + N` steps with an optional seed override.
    ///
    /// # Errors
    /// As [`Scenario::realise`].
    pub fn realise(&self, seed: Option<u64>) -> Result<Realisation<P>, SimError> {
        self.scenario.realise(self.scenario.data_steps(), seed)
    }

    /// Realise the price of an economic cost for `T + N + 1` steps (the last forecast
    /// reaches `theta_{T-1+N}`), its noise seeded by `seed` (default the scenario's).
    ///
    /// # Errors
    /// As [`Scenario::prices`].
    pub fn prices(&self, seed: Option<u64>) -> Result<Option<Realisation<1>>, SimError> {
        self.scenario.prices(self.scenario.data_steps() + 1, seed)
    }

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
    /// run ([`StreamSink`], prefix [`Scenario::run_prefix`]): the result's `run` holds the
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
    /// keeps nothing ([`crate::Discard`]) or streams to disk ([`crate::stream::StreamSink`])
    /// runs in memory that does not grow with `T`.
    ///
    /// # Errors
    /// The errors of [`Prepared::controller`], [`Prepared::realise`] and
    /// [`crate::simulate_into`] (the sink's included).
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
                &mut crate::Euclidean,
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

    /// The plant's name.
    pub fn plant_name(&self) -> &str {
        self.plant.name()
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
    /// ([`crate::stream::StreamSink`]) and `run.measured`, `run.forecasts` are empty.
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
struct TallySink<'a, 's, Pl, const N: usize, const M: usize, const P: usize> {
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

/// The realised cost of a run built step by step ([`Prepared::cost_tally`]); a tracking
/// stage needs the next step's reference for its feedforward, so each step is added when
/// the next one (or the end) arrives.
#[derive(Debug)]
pub struct CostTally<'a, Pl, const N: usize, const M: usize, const P: usize> {
    prepared: &'a Prepared<Pl, N, M, P>,
    /// `(x_k, u_k, x*_k, u*_k, nu_k)` of the step waiting for `x*_{k+1}`.
    pending: Option<PendingStage<N, M, P>>,
    total: f64,
}

type PendingStage<const N: usize, const M: usize, const P: usize> = (
    SVector<f64, N>,
    SVector<f64, M>,
    SVector<f64, N>,
    SVector<f64, M>,
    SVector<f64, P>,
);

impl<Pl, const N: usize, const M: usize, const P: usize> CostTally<'_, Pl, N, M, P>
where
    Pl: Plant<N, M, P> + Clone + Send + Sync + 'static,
{
    /// Add a step.
    pub fn push(&mut self, r: &StepRecord<N, M, P>) {
        let cost = &self.prepared.cost;
        if cost.priced() {
            self.total += r.price * cost.priced_amount(&r.state, &r.input);
            return;
        }
        self.settle(&r.reference);
        self.pending = Some((
            r.state,
            r.input,
            r.reference,
            r.reference_input,
            r.disturbance,
        ));
    }

    /// Add the pending step, whose next reference state is `next`.
    fn settle(&mut self, next: &SVector<f64, N>) {
        let Some((x, u, xr, ur, nu)) = self.pending.take() else {
            return;
        };
        let ff = feedforward(&self.prepared.plant, &xr, next, &nu).unwrap_or(ur);
        let stage = Stage {
            index: 0,
            terminal: false,
            reference: &xr,
            reference_input: &ff,
            parameters: &[],
        };
        self.total += self.prepared.cost.eval(&x, &u, &stage);
    }

    /// The cost, once the run has ended (`final_reference`: [`RunEnd::final_reference`]).
    pub fn finish(mut self, final_reference: &SVector<f64, N>) -> f64 {
        self.settle(final_reference);
        self.total + 0.0
    }
}

/// The data of a run generated step by step ([`Prepared::run_into`]): the reference, the
/// disturbance and the price, each in a window of the look-ahead `H`, so that a run's
/// memory does not grow with `T`; the values are those of [`Prepared::reference`],
/// [`Prepared::realise`] and [`Prepared::prices`].
struct Generated<'a, Pl, const N: usize, const M: usize, const P: usize> {
    reference: ReferenceGen<'a, Pl, N, M, P>,
    states: Sliding<SVector<f64, N>>,
    inputs: Sliding<SVector<f64, M>>,
    disturbance: RealisationStream<'a, P>,
    actual: Sliding<SVector<f64, P>>,
    deterministic: Sliding<SVector<f64, P>>,
    prices: Option<(RealisationStream<'a, 1>, Sliding<(f64, f64)>)>,
}

impl<Pl, const N: usize, const M: usize, const P: usize> RunInputs<N, M, P>
    for Generated<'_, Pl, N, M, P>
where
    Pl: Plant<N, M, P>,
{
    fn reach(&mut self, k: usize, h: usize) -> Result<(), SimError> {
        let last = k + h;
        while self.states.end() <= last {
            let (u, _, x) = self.reference.next_step()?;
            self.inputs.push(u);
            self.states.push(x);
        }
        while self.actual.end() <= last {
            let (a, d) = self.disturbance.next_values()?;
            self.actual.push(a);
            self.deterministic.push(d);
        }
        if let Some((stream, window)) = &mut self.prices {
            while window.end() <= last {
                let (a, d) = stream.next_values()?;
                window.push((a[0], d[0]));
            }
            window.forget_before(k);
        }
        self.states.forget_before(k);
        self.inputs.forget_before(k);
        self.actual.forget_before(k);
        self.deterministic.forget_before(k);
        Ok(())
    }

    fn reference_states(&self, k: usize, len: usize) -> &[SVector<f64, N>] {
        self.states.slice(k, len)
    }

    fn reference_inputs(&self, k: usize, len: usize) -> &[SVector<f64, M>] {
        self.inputs.slice(k, len)
    }

    fn actual(&self, k: usize) -> Option<SVector<f64, P>> {
        self.actual.get(k)
    }

    fn deterministic(&self, k: usize) -> Option<SVector<f64, P>> {
        self.deterministic.get(k)
    }

    fn price(&self, k: usize) -> Option<(f64, f64)> {
        self.prices.as_ref()?.1.get(k)
    }
}
