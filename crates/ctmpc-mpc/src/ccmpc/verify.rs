//! Independent verification of eq. cc_predH at the applied input sequence by fresh,
//! cold-started geodesic solves.

use ctmpc_metric::ContractionMetric;
use ctmpc_model::Plant;

use super::CcMpc;
use crate::{MpcError, PathOracle, StageCost};

impl<Pl, Me, C, O, const N: usize, const M: usize, const P: usize> CcMpc<Pl, Me, C, O, N, M, P>
where
    Pl: Plant<N, M, P>,
    Me: ContractionMetric<N, M>,
    C: StageCost<N, M>,
    O: PathOracle<N, M>,
{
    /// Cold-started geodesic solves at the current predicted states (stages `0..stages`):
    /// the verified residuals of eq. cc_predH in distance form,
    /// `d - max((1 - beta)^{(i+1)/2} d_0, rho)` with the economic band `rho`; returns their
    /// maximum.
    pub(super) fn verify(&mut self, d0: f64, stages: usize) -> Result<f64, MpcError> {
        let mut worst = f64::NEG_INFINITY;
        let domain = self.metric.domain();
        for i in 0..stages.min(self.ws.horizon) {
            // A prediction outside the metric's domain has no distance: infinitely violated.
            let r = if domain.contains(&self.ws.x[i + 1]) {
                let v = self.verifier.energy(
                    &self.metric,
                    &self.ws.x_ref[i + 1],
                    &self.ws.x[i + 1],
                    false,
                )?;
                let bound =
                    ((1.0 - self.beta).powf((i as f64 + 1.0) / 2.0) * d0).max(self.settings.band);
                v.energy.max(0.0).sqrt() - bound
            } else {
                f64::INFINITY
            };
            self.ws.verified[i] = r;
            worst = worst.max(r);
        }
        Ok(worst)
    }
}
