//! The contraction metric of a scenario: read from a file or synthesised, and checked to
//! cover the plant's boxes.

use std::path::PathBuf;

use ctmpc_geodesic::{GeodesicSettings, GeodesicSolver, WarmStart};
use ctmpc_metric::{synthesize, Metric};
use ctmpc_model::{BoxSet, Plant};
use serde::{Deserialize, Serialize};

use crate::scenario::Scenario;
use crate::SimError;

/// The metric diameter of a box: the largest geodesic distance between opposite corners
/// (`2^(N-1)` diagonals), with the default geodesic settings.
///
/// # Errors
/// [`SimError::Invalid`] when a geodesic cannot be computed.
pub fn metric_diameter<const N: usize, const M: usize>(
    metric: &Metric<N, M>,
    x_box: &BoxSet<N>,
) -> Result<f64, SimError> {
    // The cold-started solve of `crate::run::GeodesicDistance` (the same distance).
    let mut solver = GeodesicSolver::<N>::new(GeodesicSettings::default())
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
        let d = solver
            .solve(metric, &a, &b, WarmStart::Cold)
            .map(|r| r.distance)
            .map_err(|e| {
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
pub(crate) fn check_covers<Pl, const N: usize, const M: usize, const P: usize>(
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
