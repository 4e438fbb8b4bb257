//! The controllers of a prepared scenario (wiring only: every controller is the MPC
//! layer's).

use ctmpc_metric::Metric;
use ctmpc_model::Plant;
use ctmpc_mpc::{
    CcMpc, Controller, FeedbackController, FeedbackOptions, GeodesicOracle, KeepControl,
    MpcSettings, OpenLoop, TerminalCost,
};

use super::Prepared;
use crate::scenario::ControllerKind;
use crate::SimError;

impl<Pl, const N: usize, const M: usize, const P: usize> Prepared<Pl, N, M, P>
where
    Pl: Plant<N, M, P> + Clone + Send + Sync + 'static,
{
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
                    terminal: if kind == ControllerKind::Empc {
                        TerminalCost::None
                    } else {
                        self.scenario.cost.terminal()?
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
}
