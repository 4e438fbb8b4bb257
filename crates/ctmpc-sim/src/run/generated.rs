//! The data of a run generated step by step.

use ctmpc_model::{Plant, RealisationStream};
use nalgebra::SVector;

use super::closed_loop::{RunInputs, Sliding};
use crate::scenario::ReferenceGen;
use crate::SimError;

/// The data of a run generated step by step ([`Prepared::run_into`]): the reference, the
/// disturbance and the price, each in a window of the look-ahead `H`, so that a run's
/// memory does not grow with `T`; the values are those of [`Prepared::reference`],
/// [`Prepared::realise`] and [`Prepared::prices`].
pub(crate) struct Generated<'a, Pl, const N: usize, const M: usize, const P: usize> {
    pub(crate) reference: ReferenceGen<'a, Pl, N, M, P>,
    pub(crate) states: Sliding<SVector<f64, N>>,
    pub(crate) inputs: Sliding<SVector<f64, M>>,
    pub(crate) disturbance: RealisationStream<'a, P>,
    pub(crate) actual: Sliding<SVector<f64, P>>,
    pub(crate) deterministic: Sliding<SVector<f64, P>>,
    pub(crate) prices: Option<(RealisationStream<'a, 1>, Sliding<(f64, f64)>)>,
}

impl<Pl, const N: usize, const M: usize, const P: usize> RunInputs<N, M, P>
    for Generated<'_, Pl, N, M, P>
where
    Pl: Plant<N, M, P>,
{
    fn reach(&mut self, k: usize, h: usize) -> Result<(), SimError> {
        let last = k + h;
        while self.states.end() <= last {
            let (u, _, x) = self.reference.next_step()?;
            self.inputs.push(u);
            self.states.push(x);
        }
        while self.actual.end() <= last {
            let (a, d) = self.disturbance.next_values()?;
            self.actual.push(a);
            self.deterministic.push(d);
        }
        if let Some((stream, window)) = &mut self.prices {
            while window.end() <= last {
                let (a, d) = stream.next_values()?;
                window.push((a[0], d[0]));
            }
            window.forget_before(k);
        }
        self.states.forget_before(k);
        self.inputs.forget_before(k);
        self.actual.forget_before(k);
        self.deterministic.forget_before(k);
        Ok(())
    }

    fn reference_states(&self, k: usize, len: usize) -> &[SVector<f64, N>] {
        self.states.slice(k, len)
    }

    fn reference_inputs(&self, k: usize, len: usize) -> &[SVector<f64, M>] {
        self.inputs.slice(k, len)
    }

    fn actual(&self, k: usize) -> Option<SVector<f64, P>> {
        self.actual.get(k)
    }

    fn deterministic(&self, k: usize) -> Option<SVector<f64, P>> {
        self.deterministic.get(k)
    }

    fn price(&self, k: usize) -> Option<(f64, f64)> {
        self.prices.as_ref()?.1.get(k)
    }
}
