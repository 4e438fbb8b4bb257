//! Initial guesses of the horizon problem: the contracting-feedback rollout and the
//! shifted previous solution.

use ctmpc_metric::ContractionMetric;
use ctmpc_model::Plant;

use super::CcMpc;
use crate::error::check_finite;
use crate::{MpcError, PathOracle, StageCost};

impl<Pl, Me, C, O, const N: usize, const M: usize, const P: usize> CcMpc<Pl, Me, C, O, N, M, P>
where
    Pl: Plant<N, M, P>,
    Me: ContractionMetric<N, M>,
    C: StageCost<N, M>,
    O: PathOracle<N, M>,
{
    /// The contracting-feedback rollout over the horizon (Cor. cccontroller), the initial
    /// guess without a warm start and the on-reference plan:
    /// `u_i = sat(u*_i + int K gamma_s)`, `x_{i+1} = step` (the predicted states are
    /// written to the workspace as they are computed).
    pub(super) fn feedback_rollout(&mut self) -> Result<(), MpcError> {
        let ws = &mut self.ws;
        let mut x = ws.x[0];
        for i in 0..ws.horizon {
            let u = self
                .feedback
                .feedback(
                    &self.metric,
                    &ws.x_ref[i],
                    &x,
                    &ws.u_ff[i],
                    Some(&self.u_box),
                )?
                .0;
            ws.u[i] = u;
            ws.lambda[i] = 0.0;
            x = self.plant.step_unchecked(&x, &u, &ws.nu[i]);
            ws.x[i + 1] = x;
        }
        Ok(())
    }

    /// The shifted previous solution, corrected by the change of the least-squares
    /// feedforward (new measurement and forecast); the new last input from the feedback
    /// at the predicted `x_{N-1}`. Rotates the stage oracles with the shift.
    pub(super) fn shift_warm_start(&mut self) -> Result<(), MpcError> {
        let ws = &mut self.ws;
        let h = ws.horizon;
        for i in 0..h - 1 {
            // Shift, corrected by the change of the feedforward: for a matched disturbance
            // this cancels the forecast error of the previous plan, so the new predicted
            // states are the previous plan's.
            ws.u[i] = ws.u_prev[i + 1] + ws.u_ff[i] - ws.u_ff_prev[i + 1];
            ws.lambda[i] = ws.lambda_prev[i + 1];
        }
        ws.lambda[h - 1] = ws.lambda_prev[h - 1];
        self.stage.rotate_left(1);
        let mut x = ws.x[0];
        for i in 0..h - 1 {
            x = self.plant.step_unchecked(&x, &ws.u[i], &ws.nu[i]);
        }
        check_finite("warm-start prediction", h - 1, &x)?;
        ws.u[h - 1] = self
            .feedback
            .feedback(
                &self.metric,
                &ws.x_ref[h - 1],
                &x,
                &ws.u_ff[h - 1],
                Some(&self.u_box),
            )?
            .0;
        Ok(())
    }
}
