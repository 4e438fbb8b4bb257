//! Options shared by the commands.

use std::path::{Path, PathBuf};

use crate::run::own::FolderLock;
use crate::scenario::{BetaChoice, Scenario};
use crate::SimError;

/// Options shared by the commands.
#[derive(Debug, Clone, Default)]
pub struct CommonOptions {
    /// Output folder (overrides the scenario's `output.dir`).
    pub out: Option<PathBuf>,
    /// Override the number of steps `T`.
    pub steps: Option<usize>,
    /// Use this metric file instead of the scenario's metric settings.
    pub metric: Option<PathBuf>,
    /// Accept a metric file without a valid proof (`--allow-unproven-metric`).
    pub allow_unproven_metric: bool,
    /// Hide progress bars.
    pub quiet: bool,
    /// Stop each run at its first fault instead of keeping control (`--strict`: sets
    /// `controller.strict`).
    pub strict: bool,
    /// The command line, recorded in `summary.json` and the results page.
    pub command: String,
    /// Wait for another run that writes into the same output folder (`--wait`) instead of
    /// refusing to start.
    pub wait: bool,
    /// Override `[metric] beta` (`--beta 0.05`, `--beta max`).
    pub beta: Option<BetaChoice>,
    /// The metric cache folder (`--cache DIR`; default `{output.dir}/.cache/metrics`).
    pub cache: Option<PathBuf>,
    /// Never read or write the metric cache (`--no-cache`).
    pub no_cache: bool,
    /// A fixed `beta` that does not prove is diagnosed without the quick search for one
    /// that does (`--no-search`: a faster, less helpful error).
    pub no_search: bool,
}

impl CommonOptions {
    /// The metric cache folder for `scenario`: `--cache DIR`, else
    /// `{output.dir}/.cache/metrics` (`out/.cache/metrics` by default); `None` with
    /// `--no-cache`.
    pub fn cache_dir(&self, scenario: &Scenario) -> Option<PathBuf> {
        if self.no_cache {
            return None;
        }
        Some(
            self.cache
                .clone()
                .unwrap_or_else(|| scenario.output.dir.join(".cache").join("metrics")),
        )
    }
}

/// Take the lock of every distinct output folder of `scenarios` (before any work): a
/// second run into a folder that a live run writes into is refused (or waits, with
/// `opts.wait`); see [`FolderLock`].
///
/// # Errors
/// [`SimError::Locked`], [`SimError::Io`].
pub fn lock_outputs<'a>(
    scenarios: impl IntoIterator<Item = &'a Scenario>,
    opts: &CommonOptions,
) -> Result<Vec<FolderLock>, SimError> {
    let mut dirs: Vec<PathBuf> = Vec::new();
    for s in scenarios {
        if !dirs.contains(&s.output.dir) {
            dirs.push(s.output.dir.clone());
        }
    }
    dirs.iter()
        .map(|d| FolderLock::acquire(d, opts.wait))
        .collect()
}

/// Load a scenario and apply the command-line overrides.
///
/// # Errors
/// As [`Scenario::load`], and [`SimError::Invalid`] for `--steps 0`.
pub fn load_scenario(path: &Path, opts: &CommonOptions) -> Result<Scenario, SimError> {
    let mut s = Scenario::load(path)?;
    if let Some(t) = opts.steps {
        s.steps = t;
    }
    if let Some(m) = &opts.metric {
        s.metric.file = Some(
            std::env::current_dir()
                .map(|d| d.join(m))
                .unwrap_or(m.clone()),
        );
    }
    if opts.allow_unproven_metric {
        s.metric.allow_unproven = true;
    }
    if opts.strict {
        s.controller.strict = true;
    }
    if let Some(b) = opts.beta {
        s.metric.beta = b;
        // The command line's beta replaces the scenario's in its synthesis settings too.
        if let (Some(syn), Some(v)) = (s.metric.synthesis.as_mut(), b.value()) {
            syn.beta = v;
        }
    }
    if let Some(out) = &opts.out {
        s.output.dir = out.clone();
    }
    s.validate()?;
    Ok(s)
}
