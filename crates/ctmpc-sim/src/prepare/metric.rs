//! The contraction metric of a scenario: read from a file, loaded from the cache or
//! synthesised (with the search the scenario asks for), and checked to cover the plant's
//! boxes.

use std::path::{Path, PathBuf};

use ctmpc_geodesic::{GeodesicSettings, GeodesicSolver, WarmStart};
use ctmpc_metric::{synthesize_search, BetaTarget, Metric, NoProgress, Progress, UsableRegion};
use ctmpc_model::{BoxSet, Plant};
use serde::{Deserialize, Serialize};

use super::cache::MetricCache;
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
    /// Loaded from the metric cache (`{output.dir}/.cache/metrics`) through the same checks as a
    /// metric file (proof record, `W` bounds, plant fingerprint and boxes).
    Cached {
        /// The entry's key (the hash of the plant and every synthesis setting).
        key: String,
        /// The entry's file.
        path: PathBuf,
        /// Wall time of loading and checking it in seconds.
        seconds: f64,
    },
}

/// How a command obtains a scenario's metric, beyond what the scenario says
/// ([`obtain_metric_with`]).
pub struct MetricOptions<'a> {
    /// The metric cache folder (`None`: no cache; the commands use
    /// `{output.dir}/.cache/metrics` unless `--cache DIR` or `--no-cache`).
    pub cache: Option<PathBuf>,
    /// Who hears of the synthesis' rounds, proof cells and search attempts.
    pub progress: &'a dyn Progress,
    /// When a fixed `beta` does not prove: search for one that does to name it in the
    /// error (`--no-search` turns it off).
    pub diagnose_search: bool,
}

impl Default for MetricOptions<'_> {
    fn default() -> Self {
        Self {
            cache: None,
            progress: &NoProgress,
            diagnose_search: true,
        }
    }
}

impl std::fmt::Debug for MetricOptions<'_> {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("MetricOptions")
            .field("cache", &self.cache)
            .field("diagnose_search", &self.diagnose_search)
            .finish_non_exhaustive()
    }
}

/// A scenario's metric, where it came from and what the cache and the usability check
/// said ([`obtain_metric_with`]).
#[derive(Debug, Clone)]
pub struct ObtainedMetric<const N: usize, const M: usize> {
    /// The metric.
    pub metric: Metric<N, M>,
    /// Where it came from.
    pub origin: MetricOrigin,
    /// Lines for the report: the cache entry written or refused, the input demand of a
    /// fixed `beta`'s feedback on the reference region.
    pub notes: Vec<String>,
}

/// Read the scenario's metric file, or synthesise the metric with the scenario's settings
/// (no cache, no progress: [`obtain_metric_with`] with the default options).
///
/// # Errors
/// [`SimError::Io`] / [`SimError::Metric`] for an unreadable or invalid metric file (a
/// file whose `beta` differs from `metric.beta` is [`SimError::Invalid`]), and the
/// synthesis errors of the metric layer (a fixed `beta` that does not prove is
/// [`ctmpc_metric::MetricError::Diagnosed`], saying what to change).
pub fn obtain_metric<Pl, const N: usize, const M: usize, const P: usize>(
    scenario: &Scenario,
    plant: &Pl,
) -> Result<(Metric<N, M>, MetricOrigin), SimError>
where
    Pl: Plant<N, M, P>,
{
    let got = obtain_metric_with(scenario, plant, &MetricOptions::default())?;
    Ok((got.metric, got.origin))
}

/// Read the scenario's metric file, or load it from the cache, or synthesise it with the
/// scenario's settings and search (`[metric] beta = "max"`, `w_degree = "auto"`, ...:
/// [`ctmpc_metric::synthesize_search`], with the reference region of [`usable_region`]
/// for `beta = "max"`) and store it in the cache.
///
/// A cache entry is used only when its key (the plant's name, identity and fingerprint,
/// every synthesis and search setting, the reference region of a `beta = "max"` search,
/// the format versions) matches, and only after the checks of a metric file
/// ([`Metric::from_json`]: the proof record matches `W`, `L`, `beta` and the domain, and
/// the bounds of `W` are proven again by interval branch and bound; then the proof's
/// plant fingerprint and boxes against this plant). An entry that fails them is refused
/// with a warning and the metric is synthesised again.
///
/// # Errors
/// As [`obtain_metric`]; a cache that cannot be written is a warning, not an error.
pub fn obtain_metric_with<Pl, const N: usize, const M: usize, const P: usize>(
    scenario: &Scenario,
    plant: &Pl,
    opts: &MetricOptions<'_>,
) -> Result<ObtainedMetric<N, M>, SimError>
where
    Pl: Plant<N, M, P>,
{
    if let Some(file) = &scenario.metric.file {
        let (metric, origin) = read_metric_file(scenario, plant, file)?;
        return Ok(ObtainedMetric {
            metric,
            origin,
            notes: Vec::new(),
        });
    }
    let settings = scenario.metric.settings(scenario.plant.kind);
    if !settings.prove && !scenario.metric.allow_unproven {
        return Err(SimError::invalid(
            "metric.synthesis.prove",
            "= false synthesises a metric that is only sampled; set metric.allow_unproven = true to run with it anyway, or remove the key".to_string(),
        ));
    }
    let mut search = scenario.metric.search();
    search.diagnose_search = opts.diagnose_search;
    let region = usable_region(scenario, plant);
    // The region decides the chosen beta of a `beta = "max"` search only; a fixed beta's
    // input demand is computed after the fact (so that a new reference does not miss).
    let search_region = region.as_ref().filter(|_| search.beta == BetaTarget::Max);
    let mut notes = Vec::new();
    let cache = opts
        .cache
        .as_ref()
        .filter(|_| settings.prove)
        .map(|dir| MetricCache::new(dir, plant, &settings, &search, search_region));
    let mut obtained = None;
    if let Some(c) = &cache {
        let t0 = std::time::Instant::now();
        match c.load::<Pl, N, M, P>(plant, settings.beta, search.beta) {
            Ok(Some(metric)) => {
                obtained = Some((
                    metric,
                    MetricOrigin::Cached {
                        key: c.key().to_string(),
                        path: c.path().to_path_buf(),
                        seconds: t0.elapsed().as_secs_f64(),
                    },
                ));
            }
            Ok(None) => {}
            Err(reason) => {
                log::warn!(
                    "the metric cache entry `{}` is not used: {reason}; synthesising the metric again",
                    c.path().display()
                );
                notes.push(format!(
                    "cache: entry {} refused ({reason}); re-synthesised",
                    c.key()
                ));
            }
        }
    }
    let (metric, origin) = match obtained {
        Some(got) => got,
        None => {
            let t0 = std::time::Instant::now();
            let metric =
                synthesize_search(plant, &settings, &search, search_region, opts.progress)?;
            let seconds = t0.elapsed().as_secs_f64();
            if let Some(c) = &cache {
                match c.store(&metric) {
                    Ok(()) => notes.push(format!(
                        "cache: stored as {} in {}",
                        c.key(),
                        c.dir().display()
                    )),
                    Err(e) => log::warn!("the metric is not cached: {e}"),
                }
            }
            (metric, MetricOrigin::Synthesised { seconds })
        }
    };
    if search.beta == BetaTarget::Fixed {
        if let Some(r) = &region {
            match ctmpc_metric::input_demand(plant, &metric, r) {
                Ok(d) => notes.push(format!(
                    "usable: the feedback's input demand on the reference region is {d:.3} of the input box ({})",
                    if d <= 1.0 { "inside U" } else { "outside U: the feedback saturates there; a smaller beta (beta = \"max\" finds the largest usable one) or a wider input box" }
                )),
                Err(e) => log::debug!("no usability check: {e}"),
            }
        }
    }
    Ok(ObtainedMetric {
        metric,
        origin,
        notes,
    })
}

/// The reference region on which a `beta` must be *usable* (its contracting feedback
/// keeps the inputs in `U`, [`ctmpc_metric::input_demand`]): the reference states and
/// inputs over the run (at most 64 of them, evenly spaced; those outside the plant's
/// boxes left out) with the neighbourhood `|x_0 - x*_0|` per state (the initial offset
/// the feedback must remove). `None` when the reference cannot be generated or the input
/// box is flat.
pub fn usable_region<Pl, const N: usize, const M: usize, const P: usize>(
    scenario: &Scenario,
    plant: &Pl,
) -> Option<UsableRegion>
where
    Pl: Plant<N, M, P>,
{
    const MOST: usize = 64;
    let u_box = plant.input_box();
    if (0..M)
        .any(|i| u_box.hi()[i].partial_cmp(&u_box.lo()[i]) != Some(std::cmp::Ordering::Greater))
    {
        return None;
    }
    let reference = scenario.reference(plant, scenario.data_steps()).ok()?;
    let x0 = scenario.initial_state::<N>().ok()?;
    let len = reference.inputs.len().min(reference.states.len());
    if len == 0 {
        return None;
    }
    let every = len.div_ceil(MOST).max(1);
    let x_box = plant.state_box();
    let (mut states, mut inputs) = (Vec::new(), Vec::new());
    for k in (0..len).step_by(every) {
        let (x, u) = (&reference.states[k], &reference.inputs[k]);
        if x_box.contains(x) && u_box.contains(u) {
            states.push(x.as_slice().to_vec());
            inputs.push(u.as_slice().to_vec());
        }
    }
    if states.is_empty() {
        return None;
    }
    let radius = (x0 - reference.states[0]).abs().as_slice().to_vec();
    Some(UsableRegion {
        states,
        inputs,
        radius,
    })
}

/// A metric file named by the scenario: read, proof-checked (unless `allow_unproven`),
/// covering the plant, with the scenario's `beta` (any `beta` with `beta = "max"`).
fn read_metric_file<Pl, const N: usize, const M: usize, const P: usize>(
    scenario: &Scenario,
    plant: &Pl,
    file: &Path,
) -> Result<(Metric<N, M>, MetricOrigin), SimError>
where
    Pl: Plant<N, M, P>,
{
    let path = if file.is_absolute() {
        file.to_path_buf()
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
    if let Some(beta) = scenario.metric.beta.value() {
        if (metric.beta - beta).abs() > 1e-12 {
            return Err(SimError::invalid(
                "metric.file",
                format!(
                    "`{}` was synthesised with beta = {} but metric.beta = {beta}; re-synthesise or change metric.beta",
                    path.display(),
                    metric.beta,
                ),
            ));
        }
    }
    Ok((metric, MetricOrigin::File { path }))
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
