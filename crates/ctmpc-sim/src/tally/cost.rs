//! The realised cost of a run, step by step.

use ctmpc_model::Plant;
use ctmpc_mpc::{feedforward, Stage, StageCost};
use nalgebra::SVector;

use crate::prepare::Prepared;
use crate::run::{Run, StepRecord};

impl<Pl, const N: usize, const M: usize, const P: usize> Prepared<Pl, N, M, P>
where
    Pl: Plant<N, M, P> + Clone + Send + Sync + 'static,
{
    /// The scenario's realised cost of a run (see [`Summary::cost`](crate::tally::Summary::cost)): for an economic cost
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

pub(crate) type PendingStage<const N: usize, const M: usize, const P: usize> = (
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

    /// The cost, once the run has ended (`final_reference`: [`RunEnd::final_reference`](crate::run::RunEnd::final_reference)).
    pub fn finish(mut self, final_reference: &SVector<f64, N>) -> f64 {
        self.settle(final_reference);
        self.total + 0.0
    }
}
