//! The economic band's trade-off curve (`ctmpc sweep SCENARIO --band 0,0.01,...`): for each
//! band `rho` the banded CCMPC (`rho = 0`: the paper's CCMPC) over a set of noise
//! realisations, with its realised cost and the largest distance to the reference.

use std::fmt::Write as _;

use nalgebra::SVector;
use serde::{Deserialize, Serialize};

use super::Stat;
use crate::run::{RecordSink, RunEnd, RunHeader, StepRecord};
use crate::SimError;

/// One band of a sweep.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct SweepPoint {
    /// The band `rho` (a Riemannian radius).
    pub band: f64,
    /// The realised cost over the runs (mean, std).
    pub cost: Stat,
    /// `max_k d(x_k, x*_k)` over each run (mean, std).
    pub max_distance: Stat,
    /// `mean_k d(x_k, x*_k)` over each run (mean, std).
    pub mean_distance: Stat,
    /// `sum_k |x_k - x*_k|` (mean, std).
    pub tracking: Stat,
    /// Violations of `d_k <= max((1-beta)^{k/2} d_0, rho)` summed over the runs.
    pub band_violations: usize,
    /// Share of fallback steps (mean over the runs).
    pub fallback_share: f64,
}

/// A band sweep of one scenario.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Sweep {
    /// The scenario.
    pub scenario: String,
    /// What the cost is (unit or formula).
    pub cost_label: String,
    /// Noise realisations per band.
    pub runs: usize,
    /// One point per band, in the order given.
    pub points: Vec<SweepPoint>,
}

impl Sweep {
    /// The sweep as a Markdown table.
    pub fn markdown(&self) -> String {
        let mut s = format!(
            "| band rho | cost [{}] | max_k d(x_k, x*_k) | mean_k d(x_k, x*_k) | sum_k \\|x_k - x*_k\\| | band violations | fallback |\n|---:|---:|---:|---:|---:|---:|---:|\n",
            self.cost_label
        );
        for p in &self.points {
            let _ = writeln!(
                s,
                "| {:.4} | {:.5} ± {:.5} | {:.4} ± {:.4} | {:.4} ± {:.4} | {:.3} ± {:.3} | {} | {:.1}% |",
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
                100.0 * p.fallback_share
            );
        }
        s
    }
}

/// The distances `d_0, ..., d_T` of a run ([`crate::Run::distances`]: `d_T` only for a
/// completed run), tallied: the largest (NaN left out) and the sum.
#[derive(Debug, Clone, Copy, Default)]
pub(crate) struct DistanceTally {
    pub(crate) max: f64,
    pub(crate) sum: f64,
    pub(crate) count: usize,
}

impl DistanceTally {
    fn add(&mut self, d: f64) {
        self.max = self.max.max(d);
        self.sum += d;
        self.count += 1;
    }
}

impl<const N: usize, const M: usize, const P: usize> RecordSink<N, M, P> for DistanceTally {
    fn begin(&mut self, _: &RunHeader<N, M>) -> Result<(), SimError> {
        Ok(())
    }

    fn step(
        &mut self,
        record: StepRecord<N, M, P>,
        _: Option<&SVector<f64, N>>,
        _: &[SVector<f64, P>],
    ) -> Result<(), SimError> {
        self.add(record.distance);
        Ok(())
    }

    fn end(&mut self, end: &RunEnd<N>) -> Result<(), SimError> {
        if end.completed() {
            self.add(end.final_distance);
        }
        Ok(())
    }
}
