//! Machine-readable results: what `ctmpc simulate` and `ctmpc compare` write as
//! `summary.json`, and from which the printed tables and `docs/results.md` are rendered.

use std::fmt::Write as _;

use ctmpc_metric::{Metric, RiemannianMetric};
use ctmpc_model::Plant;
use serde::{Deserialize, Serialize};

use super::tables::{checks_table, findings, markdown_table, robustness_table, text_table};
use crate::prepare::MetricOrigin;
use crate::scenario::PlantMismatch;
use crate::study::Row;

/// The whole `summary.json`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ResultsFile {
    /// The command line that produced it.
    pub command: String,
    /// Noise realisations per controller and scenario.
    pub seeds: usize,
    /// Worker threads of the Monte Carlo (step times depend on it).
    pub threads: usize,
    /// One entry per scenario.
    pub scenarios: Vec<ScenarioResults>,
    /// `"interrupted"` when an interrupt stopped a run (absent when every run ended by
    /// itself); such a file is written as `summary.interrupted.json`.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub outcome: Option<String>,
    /// The step at which the first interrupted run stopped.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub interrupted_at: Option<usize>,
}

/// The results of one scenario: its plant, its metric and one row per controller.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ScenarioResults {
    /// The scenario's name.
    pub scenario: String,
    /// The plant and its dimensions.
    pub plant: PlantInfo,
    /// How the simulated plant differs from the controllers' model (`[faults.plant]`;
    /// absent: they are the same, as the theory assumes).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub plant_mismatch: Option<PlantMismatch>,
    /// The metric (absent when only metric-free controllers ran).
    pub metric: Option<MetricInfo>,
    /// One row per controller: means and standard deviations over the seeds, every run's
    /// values, the theory checks of the scenario's own seed.
    pub rows: Vec<Row>,
}

/// A plant's name and dimensions.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
pub struct PlantInfo {
    /// The plant's name.
    pub name: String,
    /// `N`, the number of states.
    pub states: usize,
    /// `M`, the number of inputs.
    pub inputs: usize,
    /// `P`, the number of exogenous inputs.
    pub exogenous: usize,
}

impl PlantInfo {
    /// The name and dimensions of `plant`.
    pub fn of<Pl: Plant<N, M, P>, const N: usize, const M: usize, const P: usize>(
        plant: &Pl,
    ) -> Self {
        Self {
            name: plant.name().to_string(),
            states: N,
            inputs: M,
            exogenous: P,
        }
    }
}

/// A metric's figures and proof status.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct MetricInfo {
    /// The contraction rate `beta`.
    pub beta: f64,
    /// Whether the metric carries a proof (eq. tractable_con on the whole box).
    pub proven: bool,
    /// The proven lower bound of `lambda_min` of eq. tractable_con, if proven.
    pub proven_margin: Option<f64>,
    /// Cells of the proof, if proven.
    pub proof_cells: Option<usize>,
    /// `m_lo`, the lower bound of `M`.
    pub m_lo: f64,
    /// `m_hi`, the upper bound of `M`.
    pub m_hi: f64,
    /// The L2 gain `alpha` (eq. LMI_dd), if any.
    pub alpha: Option<f64>,
    /// Where it came from.
    pub origin: MetricOrigin,
    /// The one-line description the results page lists.
    pub summary: String,
    /// The search that chose `beta` (`[metric] beta = "max"`, `w_degree = "auto"`, ...):
    /// the chosen `beta`, the bracket `[proven, refuted]`, the usable `beta` and every
    /// attempt. Absent for a single synthesis at a fixed `beta` (and in older files).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub search: Option<ctmpc_metric::SearchReport>,
}

impl MetricInfo {
    /// The figures of `metric`; `report` is its text report ([`crate::report::metric_report`]).
    /// The search is recorded when one ran (more than one attempt, or a bracket or usable
    /// `beta` found), not for a single synthesis at a fixed `beta`.
    pub fn of<const N: usize, const M: usize>(
        metric: &Metric<N, M>,
        origin: &MetricOrigin,
        report: &str,
    ) -> Self {
        let b = metric.bounds();
        Self {
            beta: metric.beta,
            proven: metric.proof.is_some(),
            proven_margin: metric.proof.as_ref().map(|p| p.proven_margin),
            proof_cells: metric.proof.as_ref().map(|p| p.cells),
            m_lo: b.m_lo,
            m_hi: b.m_hi,
            alpha: metric.alpha,
            origin: origin.clone(),
            summary: report
                .lines()
                .enumerate()
                .filter(|(i, l)| {
                    let l = l.trim_start();
                    *i < 2 || l.starts_with("proven on") || l.starts_with("NOT PROVEN")
                })
                .map(|(_, l)| l.trim().trim_start_matches("metric: "))
                .collect::<Vec<_>>()
                .join("; "),
            search: metric
                .report
                .as_ref()
                .and_then(|r| r.search.as_ref())
                .filter(|s| searched(s))
                .cloned(),
        }
    }
}

/// Whether a search record tells more than one synthesis at a fixed `beta`: more than one
/// attempt, or a bracket or a usable `beta` found.
pub(crate) fn searched(s: &ctmpc_metric::SearchReport) -> bool {
    s.attempts.len() > 1 || s.refuted_beta.is_some() || s.usable_beta.is_some()
}

impl ResultsFile {
    /// The step at which the first interrupted run stopped, if an interrupt stopped one.
    pub fn first_interrupt(&self) -> Option<usize> {
        self.scenarios
            .iter()
            .flat_map(|s| s.rows.iter())
            .flat_map(|r| r.values.iter())
            .find_map(|v| match v.outcome {
                crate::run::Outcome::Interrupted { step } => Some(step),
                _ => None,
            })
    }

    /// Mark the file interrupted when a run was ([`ResultsFile::first_interrupt`]).
    pub fn mark_interrupts(&mut self) {
        self.interrupted_at = self.first_interrupt();
        self.outcome = self.interrupted_at.map(|_| "interrupted".to_string());
    }

    /// All rows, scenario after scenario.
    pub fn rows(&self) -> Vec<Row> {
        self.scenarios
            .iter()
            .flat_map(|s| s.rows.iter().cloned())
            .collect()
    }

    /// The comparison table as text (the printed table).
    pub fn text_table(&self) -> String {
        text_table(&self.rows())
    }

    /// The results page (`docs/results.md`), rendered from this data.
    pub fn markdown(&self, first_seed: u64) -> String {
        let rows = self.rows();
        let mut md = String::new();
        md.push_str(
            "# Results: the paper's Lotka-Volterra example, its baselines and further plants\n\n",
        );
        md.push_str("Generated by a command, never edited by hand. To regenerate:\n\n");
        let _ = writeln!(md, "```sh\n{}\n```\n", self.command);
        let n = self.seeds.max(1);
        if n > 1 {
            let _ = writeln!(
                md,
                "Mean ± standard deviation over {n} noise realisations (seeds {}..{}); step times are wall-clock per controller call on this machine ({} worker thread(s)).\n",
                first_seed,
                first_seed + n as u64 - 1,
                self.threads
            );
        } else {
            md.push_str("One noise realisation (the scenario's seed); step times are wall-clock per controller call.\n\n");
        }
        md.push_str(&markdown_table(&rows));
        md.push_str(
            "\nSums run over the steps that ran: a run whose plant diverged (the open loop) \
             stopped early, and its sums cover only the steps before (diverged runs, whose \
             sums are infinite, are left out of the means). Every metric-based controller \
             keeps control through faults (docs/design.md, \"Keeping control\"): a state \
             outside the metric's domain gets the contracting feedback at its projection \
             and the run goes on; such runs are counted below.\n",
        );
        md.push_str(
            "\nWhat every run survived (all seeds; a panic is caught and counted, never hidden; \
             non-finite values are recorded inputs and states; degraded steps are steps with a \
             fault, by kind, summed over the runs, see docs/design.md):\n\n",
        );
        md.push_str(&robustness_table(&rows));
        md.push_str("\nReading the table (generated from the numbers above):\n\n");
        md.push_str(&findings(&rows));
        md.push_str(
            "\nChecks of the theory on the scenario's own seed (Cor. cccontroller: \
             `|x_k - x*_k| <= (1-beta)^(k/2) sqrt(m_hi/m_lo) |x_0 - x*_0|`; eq. shrinking_Rdist: \
             `d_k <= (1-beta)^(k/2) d_0`; Prop. dd_cc: the L2 ratio against `alpha`). Ratios are \
             maxima over `k >= 1` of the value over its bound (`<= 1` when the bound holds); \
             deviations below an absolute 1e-6 are not counted (geodesic accuracy; once \
             `d_0^2 <= e0_floor` the MPC's plan is the contracting feedback at the feedforward). \
             `n/a`: the bound is 0 (exact start) or the \
             forecasts were exact.\n\n",
        );
        md.push_str(&checks_table(&rows));
        let mismatched: Vec<_> = self
            .scenarios
            .iter()
            .filter_map(|s| s.plant_mismatch.as_ref().map(|m| (&s.scenario, m)))
            .collect();
        if !mismatched.is_empty() {
            md.push_str(
                "\nPlant-model mismatch: in these scenarios the simulated plant differs from \
                 the controllers' model, so the theory's bounds, which assume the model is the \
                 plant, are not guaranteed:\n\n",
            );
            for (name, m) in mismatched {
                let _ = writeln!(md, "- `{name}` (`{}`): {}", m.table, m.describe());
            }
        }
        md.push_str("\nMetrics:\n\n");
        for s in &self.scenarios {
            if let Some(m) = &s.metric {
                let _ = writeln!(md, "- `{}`: {}", s.scenario, m.summary);
            }
        }
        md
    }
}
