//! The one small trait every closed-loop controller implements, and the simple ones.

use ctmpc_model::{Forecast, Plant};
use nalgebra::{SMatrix, SVector};

/// What a controller is given at step `k` (Section III.A): the measured state `x_k`, the
/// forecast `(nu*_k, nu_hat_{k+1}, ..., nu_hat_{k+H-1})` whose element 0 is the exact
/// measurement of the disturbance acting now, and the reference window.
#[derive(Debug, Clone, Copy)]
pub struct StepContext<'a, const N: usize, const M: usize, const P: usize> {
    /// The step index `k`.
    pub k: usize,
    /// The measured state `x_k`.
    pub state: &'a SVector<f64, N>,
    /// The forecast; `forecast.as_slice()[0]` is the measured `nu_k`. It holds the
    /// controller's [`Controller::horizon`] values.
    pub forecast: &'a Forecast<P>,
    /// `x*_k, ..., x*_{k+H}` (`H + 1` states).
    pub reference_states: &'a [SVector<f64, N>],
    /// `u*_k, ..., u*_{k+H-1}`.
    pub reference_inputs: &'a [SVector<f64, M>],
    /// `nu*_k, ..., nu*_{k+H-1}` (the reference's own exogenous input).
    pub reference_exogenous: &'a [SVector<f64, P>],
}

impl<const N: usize, const M: usize, const P: usize> StepContext<'_, N, M, P> {
    /// The measured disturbance `nu_k` (element 0 of the forecast; zero if the forecast is
    /// empty, which the runner never passes).
    pub fn measured(&self) -> SVector<f64, P> {
        self.forecast
            .measurement()
            .copied()
            .unwrap_or_else(SVector::zeros)
    }

    /// The current reference state `x*_k` (the state itself if the window is empty, which
    /// the runner never passes).
    pub fn reference(&self) -> SVector<f64, N> {
        self.reference_states
            .first()
            .copied()
            .unwrap_or(*self.state)
    }
}

/// What a controller decided at one step.
#[derive(Debug, Clone, PartialEq)]
pub struct Decision<const M: usize> {
    /// The input `u_k` to apply.
    pub u: SVector<f64, M>,
    /// A short status (`solved`, `max_iterations`, `feedback`, ...).
    pub status: &'static str,
    /// Whether `u_k` is the controller's fallback rather than its own solution (e.g. the
    /// contracting feedback when the MPC did not converge).
    pub fallback: bool,
    /// Solver iterations (0 for closed-form controllers).
    pub iterations: usize,
    /// The solver's final KKT residual (`NaN` when there is no optimisation problem).
    pub kkt_residual: f64,
    /// The largest contraction-constraint residual of eq. cc_predH over the horizon,
    /// `max_i d(x_hat_{i+1}, x*_{i+1}) - (1-beta)^{(i+1)/2} d_0`, as verified by the
    /// controller (`<= 0`: every constraint holds; `NaN` when not verified).
    pub contraction_residual: f64,
    /// A note for the record (why the fallback was taken, ...); `None` on the normal path
    /// so that the loop does not allocate.
    pub note: Option<String>,
}

impl<const M: usize> Decision<M> {
    /// A decision on the normal path: `u`, `status`, no fallback, no note.
    pub fn new(u: SVector<f64, M>, status: &'static str, iterations: usize) -> Self {
        Self {
            u,
            status,
            fallback: false,
            iterations,
            kkt_residual: f64::NAN,
            contraction_residual: f64::NAN,
            note: None,
        }
    }
}

/// A controller that could not produce an input at a step. With a `fallback` input the
/// run continues on it (and records the step as a fallback step); without one the run
/// stops there with a clear message.
#[derive(Debug, Clone, PartialEq)]
pub struct ControllerFailure<const M: usize> {
    /// What went wrong.
    pub message: String,
    /// An input to apply instead, if the controller has one.
    pub fallback: Option<SVector<f64, M>>,
}

/// A closed-loop controller for a plant with `N` states, `M` inputs and `P` exogenous
/// inputs: the CCMPC, the baselines, or a user's own.
///
/// Implementations should not allocate in [`Controller::step`] on the normal path (the
/// runner does not).
pub trait Controller<const N: usize, const M: usize, const P: usize>: Send {
    /// A short name for records, files and tables.
    fn name(&self) -> &str;

    /// How many forecast values (and reference steps) the controller wants, `H >= 1`
    /// (the MPC's horizon `N`; 1 for a one-step feedback).
    fn horizon(&self) -> usize {
        1
    }

    /// Forget warm starts (called before each run).
    fn reset(&mut self) {}

    /// The input for step `k`.
    ///
    /// # Errors
    /// A [`ControllerFailure`], with a fallback input when the controller has one.
    fn step(&mut self, ctx: &StepContext<'_, N, M, P>)
        -> Result<Decision<M>, ControllerFailure<M>>;
}

impl<const N: usize, const M: usize, const P: usize, C: Controller<N, M, P> + ?Sized>
    Controller<N, M, P> for Box<C>
{
    fn name(&self) -> &str {
        (**self).name()
    }
    fn horizon(&self) -> usize {
        (**self).horizon()
    }
    fn reset(&mut self) {
        (**self).reset()
    }
    fn step(
        &mut self,
        ctx: &StepContext<'_, N, M, P>,
    ) -> Result<Decision<M>, ControllerFailure<M>> {
        (**self).step(ctx)
    }
}

/// Open loop: `u_k = 0` at every step (the first row of the comparison table).
#[derive(Debug, Clone, Copy, Default)]
pub struct OpenLoop;

impl<const N: usize, const M: usize, const P: usize> Controller<N, M, P> for OpenLoop {
    fn name(&self) -> &str {
        "open_loop"
    }
    fn step(
        &mut self,
        _ctx: &StepContext<'_, N, M, P>,
    ) -> Result<Decision<M>, ControllerFailure<M>> {
        Ok(Decision::new(SVector::zeros(), "open_loop", 0))
    }
}

/// The feedforward-compensated reference input (Section IV.C, "feedforward compensation"):
/// the least-squares `u` with `x*_{k+1} = f(x*_k) + B_u(x*_k) u + B_nu(x*_k) nu_k`, i.e.
/// `u = B_u^+ (x*_{k+1} - f(x*_k) - B_nu nu_k)`. For the paper's plant (`B_u = B_nu = e_1`,
/// `u* = 0`) this is `u* - nu_k = -nu_k`.
///
/// Returns `u*` unchanged when `B_u^T B_u` is singular (no input acts).
pub fn feedforward_input<Pl, const N: usize, const M: usize, const P: usize>(
    plant: &Pl,
    x_ref: &SVector<f64, N>,
    x_ref_next: &SVector<f64, N>,
    u_ref: &SVector<f64, M>,
    nu: &SVector<f64, P>,
) -> SVector<f64, M>
where
    Pl: Plant<N, M, P> + ?Sized,
{
    let bu: SMatrix<f64, N, M> = plant.input_matrix(x_ref);
    let residual = x_ref_next - plant.step_unchecked(x_ref, &SVector::zeros(), nu);
    let gram = bu.transpose() * bu;
    match gram.cholesky() {
        Some(ch) => ch.solve(&(bu.transpose() * residual)),
        None => *u_ref,
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use ctmpc_model::LotkaVolterra;
    use nalgebra::vector;

    #[test]
    fn feedforward_is_minus_nu_for_the_paper_plant() {
        let lv = LotkaVolterra::default();
        let xr = vector![0.99, 0.99];
        let next = lv.step(&xr, &SVector::zeros(), &SVector::zeros()).unwrap();
        let nu = vector![0.137];
        let u = feedforward_input(&lv, &xr, &next, &SVector::zeros(), &nu);
        assert!((u[0] + 0.137).abs() < 1e-14, "{u}");
        // And it does put the reference on its next state under nu.
        let reached = lv.step(&xr, &u, &nu).unwrap();
        assert!((reached - next).norm() < 1e-14);
    }
}
