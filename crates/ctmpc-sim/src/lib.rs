//! # ctmpc-sim: closed-loop experiments, scenarios, baselines, plots and the `ctmpc` command
//!
//! The top layer of ctmpc. It makes the paper's Section V reproducible: the discrete
//! Lotka-Volterra model (eq. sim:sys) with the disturbance
//! `nu_k = 0.1 sin(0.1 k) + 0.1 w_k` acting on the plant and measured exactly, a forecast
//! that models it with `w = 0`, a reference orbit from `x*_0 = (0.99, 0.99)` under
//! `u* = nu* = 0`, and the contraction-constrained MPC (eqs. EMPCini, cc_predH, EMPCu) with
//! `N = 5`, `l = |u|^2`, `beta = 0.1`, compared with baselines.
//!
//! The closed loop ([`simulate`]) runs, for `k = 0..T`,
//!
//! ```text
//! u_k     = controller(x_k, (nu_k, nu_hat_{k+1}, ..., nu_hat_{k+N-1}), (x*_k, ..., x*_{k+N}))
//! x_{k+1} = f(x_k) + B_u u_k + B_nu nu_k                        (eq. sys_dist_nom)
//! ```
//!
//! and records every step ([`Run`]): state, reference, input, disturbance, forecast, the
//! Riemannian distance `d(x_k, x*_k)` (eq. Riemannian distance and energy), the
//! controller's status, whether a fallback was used, and the step time. On each run it
//! checks the theory ([`TheoryCheck`]): the exponential bound of Cor. cccontroller,
//! `|x_k - x*_k| <= (1-beta)^{k/2} sqrt(m_hi/m_lo) |x_0 - x*_0|`, the Riemannian bound
//! `d_k <= (1-beta)^{k/2} d_0` (eq. shrinking_Rdist), and the empirical L2 ratio
//! `sum |x - x*| / sum |nu - nu_hat|` against `alpha` (Prop. dd_cc, eq. bounded dist
//! response).
//!
//! Scenarios are TOML files ([`Scenario`]); [`Scenario::dispatch`] maps the plant a
//! scenario names to its type, so every command runs generically over `N, M, P`. The
//! controllers are the MPC layer's ([`Controller`], re-exported: this crate has no
//! controller code of its own, only wiring); plots are drawn with plotters ([`plot`]); the
//! commands of the `ctmpc` binary are library functions in [`app`]; the comparison table
//! and its Monte Carlo are in [`compare`], and the data behind every table
//! (`summary.json`) in [`results`].
//!
//! # Example
//! ```
//! use ctmpc_model::{Disturbance, ForecastModel, LotkaVolterra, Trajectory};
//! use ctmpc_sim::{simulate, Euclidean, OpenLoop, RunSetup, Summary};
//! use nalgebra::{vector, SVector};
//!
//! let plant = LotkaVolterra::default();
//! let (steps, horizon) = (50, 5);
//! let reference = Trajectory::generate(
//!     &plant, &vector![0.99, 0.99], steps + horizon,
//!     |_| SVector::zeros(), |_| SVector::zeros(), true,
//! )?;
//! let realisation = Disturbance::paper(1).realise::<1>(steps + horizon)?;
//! let setup = RunSetup {
//!     scenario: "doc", plant: &plant, x0: vector![1.2, 0.9], steps,
//!     reference: &reference, realisation: &realisation,
//!     forecast_model: ForecastModel::Deterministic,
//!     prices: None, injection: Default::default(),
//! };
//! let run = simulate(&setup, &mut OpenLoop, &mut Euclidean, None)?;
//! assert_eq!(run.steps.len(), 50);
//! assert_eq!(run.forecast_at(0).map(|f| f[0]), Some(realisation.actual[0]));
//! println!("open loop: sum |x - x*| = {:.3}", Summary::of(&run).tracking);
//! # Ok::<(), Box<dyn std::error::Error>>(())
//! ```
#![deny(missing_docs)]

// The folders follow the data's way, each importing only the ones before it
// (`.ci/layering.py` checks it): scenario -> prepare -> run -> tally -> study -> report ->
// plot -> cli (and the binary).
pub mod cli;
mod error;
pub mod plot;
pub mod prepare;
pub mod report;
pub mod run;
pub mod scenario;
pub mod study;
pub mod tally;

/// Serde for `f64` fields that may be `NaN` or infinite (a failed distance, a residual
/// that was not computed, a diverged state): JSON has no such numbers, so they are
/// written as `null` and read back as `NaN`.
pub(crate) mod nan_null {
    use serde::{Deserialize, Deserializer, Serializer};

    pub(crate) fn serialize<S: Serializer>(v: &f64, s: S) -> Result<S::Ok, S::Error> {
        if v.is_finite() {
            s.serialize_f64(*v)
        } else {
            s.serialize_none()
        }
    }

    pub(crate) fn deserialize<'de, D: Deserializer<'de>>(d: D) -> Result<f64, D::Error> {
        Ok(Option::<f64>::deserialize(d)?.unwrap_or(f64::NAN))
    }

    /// The same for a list of vectors: non-finite components as `null` (a lost
    /// measurement).
    pub(crate) mod vectors {
        use nalgebra::SVector;
        use serde::{Deserialize, Deserializer, Serializer};

        pub(crate) fn serialize<S: Serializer, const D: usize>(
            v: &[SVector<f64, D>],
            s: S,
        ) -> Result<S::Ok, S::Error> {
            s.collect_seq(v.iter().map(|x| {
                x.iter()
                    .map(|c| c.is_finite().then_some(*c))
                    .collect::<Vec<_>>()
            }))
        }

        pub(crate) fn deserialize<'de, De: Deserializer<'de>, const D: usize>(
            d: De,
        ) -> Result<Vec<SVector<f64, D>>, De::Error> {
            Vec::<Vec<Option<f64>>>::deserialize(d)?
                .into_iter()
                .map(|v| {
                    if v.len() == D {
                        Ok(SVector::from_fn(|i, _| v[i].unwrap_or(f64::NAN)))
                    } else {
                        Err(serde::de::Error::invalid_length(
                            v.len(),
                            &"one value per state",
                        ))
                    }
                })
                .collect()
        }
    }
}

pub use ctmpc_mpc::{Controller, OpenLoop, StepInput};
pub use error::SimError;
pub use prepare::{
    metric_diameter, obtain_metric, obtain_metric_with, Injection, MetricOptions, MetricOrigin,
    ObtainedMetric, Prepared,
};
pub use report::{ResultsFile, ScenarioResults};
pub use run::{
    simulate, simulate_into, Collect, Discard, DistanceMeasure, Euclidean, GeodesicDistance,
    Outcome, PriceSeries, RecordSink, Run, RunEnd, RunHeader, RunSetup, StepRecord,
    StraightLineLength,
};
pub use scenario::{ControllerKind, ForecastFaults, MeasurementFaults, PlantRunner, Scenario};
pub use study::{Tracked, Tracking};
pub use tally::{
    quantile, CostTally, FaultCounts, RunResult, StepTimes, Summary, SummaryBuilder, Tallied,
    TheoryBuilder, TheoryCheck,
};

// The paths of the flat layout before the folders, kept for the code that uses them.
pub use run::{files as output, stream};
pub use scenario::series;

/// The commands of the `ctmpc` binary (now in [`cli`], the text reports in [`report`]).
pub mod app {
    pub use crate::cli::{
        compare_command, load_scenario, simulate_command, synthesize_command, write_result,
        CommonOptions,
    };
    pub use crate::report::{metric_report, run_report};
}

/// The comparison and its tables (now in [`study`] and [`report`]).
pub mod compare {
    pub use crate::cli::progress_bar;
    pub use crate::report::{
        checks_table, cost_legend, findings, markdown_table, robustness_table, text_table,
    };
    pub use crate::study::{compare, seeds, Row, RunValues, Stat};
}

/// From a scenario to runs (now in [`prepare`] and [`tally`]).
pub mod experiment {
    pub use crate::prepare::{metric_diameter, obtain_metric, MetricOrigin, Prepared};
    pub use crate::tally::{CostTally, RunResult, Tallied};
}

/// The true plant of a scenario (now in [`scenario`]).
pub mod faults {
    pub use crate::scenario::{true_plant, ParameterChange, PlantFaults, PlantMismatch};
}

/// The data behind every table (now in [`report::results`]).
pub mod results {
    pub use crate::report::results::*;
}

/// The band sweep (now in [`study::sweep`] and [`cli`]).
pub mod sweep {
    pub use crate::cli::sweep_command;
    pub use crate::study::{Sweep, SweepPoint};
}
