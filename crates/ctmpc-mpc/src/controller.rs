//! The contraction-constrained economic MPC (eqs. EMPCini, cc_predH, EMPCu): single
//! shooting in `u`, SQP with nested geodesic solves, dense interior-point QPs.

use std::time::Instant;

use ctmpc_metric::ContractionMetric;
use ctmpc_model::{BoxSet, Forecast, Plant};
use nalgebra::{SMatrix, SVector};

use crate::error::check_finite;
use crate::linalg::{cholesky_in_place, dot, norm_inf};
use crate::qp::{DenseQp, QpSettings, QpStatus};
use crate::{
    Applied, ForecastUse, MpcError, MpcSettings, PathOracle, StageCost, Status, StepReport,
};

/// Fraction of the state box's width within which a state bound enters the QP.
const STATE_SCREEN: f64 = 0.25;

/// The contraction-constrained MPC of the paper (eqs. EMPCini, cc_predH, EMPCu).
///
/// At each step, given `x_k`, `nu_k`, the forecast and the reference window
/// `x*_k, ..., x*_{k+N}`, it solves
///
/// ```text
/// min_u  sum_{i=0}^{N-1} l(x_i, u_i) + l_N(x_N)
/// s.t.   x_0 = x_k,  x_{i+1} = f(x_i) + B_u(x_i) u_i + B_nu(x_i) nu_hat_i   (nu_hat_0 = nu_k)
///        u_i in U,   x_{i+1} in X (linearised, intersected with the metric's domain)
///        E(x*_{i+1}, x_{i+1}) <= (1 - beta)^{i+1} E_0,   E_0 = E(x*_k, x_k)    (eq. cc_predH squared)
/// ```
///
/// with `E = d^2` the Riemannian energy of the geodesic (from the [`PathOracle`], in
/// production [`crate::GeodesicOracle`]), and applies `u_0` (eq. EMPCu). See the crate
/// documentation for the algorithm and the reasons for its design.
///
/// **Workspace.** Everything is allocated in [`CcMpc::new`]: one path oracle per stage
/// (each warm-starts from its own previous geodesic; they are rotated with the shift of
/// the warm start), one for `E_0`, one for the contracting feedback and one for the cold
/// verification; the predicted states, inputs, energies and their gradients, the
/// rollout sensitivities `dx_i/du` (`(N+1) n_x x N n_u`), the Jacobians, the Hessian and
/// the QP data and scratch. [`CcMpc::step`] does not touch the heap.
pub struct CcMpc<Pl, Me, C, O, const N: usize, const M: usize, const P: usize> {
    plant: Pl,
    metric: Me,
    cost: C,
    settings: MpcSettings,
    beta: f64,
    name: String,
    x_box: BoxSet<N>,
    u_box: BoxSet<M>,
    stage: Vec<O>,
    origin: O,
    feedback: O,
    verifier: O,
    ws: Workspace<N, M, P>,
}

/// Per-step data and scratch of the horizon solver (see [`CcMpc`]).
struct Workspace<const N: usize, const M: usize, const P: usize> {
    h: usize,
    n: usize,
    u: Vec<SVector<f64, M>>,
    u_trial: Vec<SVector<f64, M>>,
    u_prev: Vec<SVector<f64, M>>,
    u_ff_prev: Vec<SVector<f64, M>>,
    have_prev: bool,
    lam: Vec<f64>,
    lam_prev: Vec<f64>,
    mx_lo: Vec<f64>,
    mx_hi: Vec<f64>,
    mu_lo: Vec<f64>,
    mu_hi: Vec<f64>,
    x: Vec<SVector<f64, N>>,
    x_trial: Vec<SVector<f64, N>>,
    nu: Vec<SVector<f64, P>>,
    xref: Vec<SVector<f64, N>>,
    u_ff: Vec<SVector<f64, M>>,
    e: Vec<f64>,
    e_trial: Vec<f64>,
    q: Vec<SVector<f64, N>>,
    q_trial: Vec<SVector<f64, N>>,
    bound: Vec<f64>,
    c: Vec<f64>,
    a: Vec<SMatrix<f64, N, N>>,
    b: Vec<SMatrix<f64, N, M>>,
    sens: Vec<f64>,
    grad: Vec<f64>,
    step: Vec<f64>,
    soc: Vec<f64>,
    cgrad: Vec<f64>,
    hess: Vec<f64>,
    chol: Vec<f64>,
    stat: Vec<f64>,
    verified: Vec<f64>,
    qp: DenseQp,
}

impl<const N: usize, const M: usize, const P: usize> Workspace<N, M, P> {
    fn new(h: usize) -> Self {
        let n = h * M;
        let rows = h + h * N;
        Self {
            h,
            n,
            u: vec![SVector::zeros(); h],
            u_trial: vec![SVector::zeros(); h],
            u_prev: vec![SVector::zeros(); h],
            u_ff_prev: vec![SVector::zeros(); h],
            have_prev: false,
            lam: vec![0.0; h],
            lam_prev: vec![0.0; h],
            mx_lo: vec![0.0; h * N],
            mx_hi: vec![0.0; h * N],
            mu_lo: vec![0.0; n],
            mu_hi: vec![0.0; n],
            x: vec![SVector::zeros(); h + 1],
            x_trial: vec![SVector::zeros(); h + 1],
            nu: vec![SVector::zeros(); h],
            xref: vec![SVector::zeros(); h + 1],
            u_ff: vec![SVector::zeros(); h],
            e: vec![0.0; h],
            e_trial: vec![0.0; h],
            q: vec![SVector::zeros(); h],
            q_trial: vec![SVector::zeros(); h],
            bound: vec![0.0; h],
            c: vec![0.0; h],
            a: vec![SMatrix::zeros(); h],
            b: vec![SMatrix::zeros(); h],
            sens: vec![0.0; (h + 1) * N * n],
            grad: vec![0.0; n],
            step: vec![0.0; n],
            soc: vec![0.0; n],
            cgrad: vec![0.0; h * n],
            hess: vec![0.0; n * n],
            chol: vec![0.0; n * n],
            stat: vec![0.0; n],
            verified: vec![f64::NAN; h],
            qp: DenseQp::new(n, rows),
        }
    }
}

/// The KKT residual split into its parts.
#[derive(Debug, Clone, Copy)]
struct Kkt {
    stationarity: f64,
    feasibility: f64,
    complementarity: f64,
}

impl Kkt {
    fn residual(&self) -> f64 {
        self.stationarity
            .max(self.feasibility)
            .max(self.complementarity)
    }
}

impl<Pl, Me, C, O, const N: usize, const M: usize, const P: usize> CcMpc<Pl, Me, C, O, N, M, P>
where
    Pl: Plant<N, M, P>,
    Me: ContractionMetric<N, M>,
    C: StageCost<N, M>,
    O: PathOracle<N, M>,
{
    /// Build the controller and allocate its whole workspace. `oracle` is the prototype
    /// path oracle, duplicated once per stage.
    ///
    /// # Errors
    /// [`MpcError::InvalidSettings`] from [`MpcSettings::validate`], or when the plant's
    /// state box and the metric's domain do not intersect; errors of
    /// [`PathOracle::duplicate`].
    pub fn new(
        plant: Pl,
        metric: Me,
        cost: C,
        oracle: O,
        settings: MpcSettings,
    ) -> Result<Self, MpcError> {
        settings.validate()?;
        let beta = settings.beta.unwrap_or_else(|| metric.beta());
        if !(beta > 0.0 && beta <= 1.0) {
            return Err(MpcError::InvalidSettings {
                name: "beta",
                value: beta,
                reason: "the metric's contraction rate must lie in (0, 1]",
            });
        }
        let (pb, dom) = (plant.state_box(), metric.domain());
        let lo = pb.lo().sup(dom.lo());
        let hi = pb.hi().inf(dom.hi());
        let x_box = BoxSet::new("state box and metric domain", lo, hi).map_err(|_| {
            MpcError::InvalidSettings {
                name: "state box",
                value: f64::NAN,
                reason: "the plant's state box and the metric's domain do not intersect",
            }
        })?;
        let h = settings.horizon;
        let mut stage = Vec::with_capacity(h);
        for _ in 0..h {
            stage.push(oracle.duplicate()?);
        }
        let name = match (settings.contraction, settings.forecast_use) {
            (false, _) => format!("empc_n{h}"),
            (true, ForecastUse::Forecast) => format!("ccmpc_n{h}"),
            (true, ForecastUse::HoldMeasurement) => format!("ccmpc_hold_n{h}"),
        };
        Ok(Self {
            u_box: plant.input_box(),
            plant,
            metric,
            cost,
            beta,
            name,
            x_box,
            origin: oracle.duplicate()?,
            feedback: oracle.duplicate()?,
            verifier: oracle,
            stage,
            ws: Workspace::new(h),
            settings,
        })
    }

    /// The settings.
    pub fn settings(&self) -> &MpcSettings {
        &self.settings
    }

    /// The contraction rate `beta` in use.
    pub fn beta(&self) -> f64 {
        self.beta
    }

    /// The plant.
    pub fn plant(&self) -> &Pl {
        &self.plant
    }

    /// The metric.
    pub fn metric(&self) -> &Me {
        &self.metric
    }

    /// A short name: `ccmpc_n5`, `ccmpc_hold_n5` or `empc_n5`.
    pub fn name(&self) -> &str {
        &self.name
    }

    /// Rename (for reports).
    pub fn set_name(&mut self, name: impl Into<String>) {
        self.name = name.into();
    }

    /// The predicted inputs `u_hat_0..u_hat_{N-1}` of the last step (the solution when
    /// it was solved).
    pub fn predicted_inputs(&self) -> &[SVector<f64, M>] {
        &self.ws.u
    }

    /// The predicted states `x_hat_0..x_hat_N` of the last step.
    pub fn predicted_states(&self) -> &[SVector<f64, N>] {
        &self.ws.x
    }

    /// The verified contraction residuals of the last step,
    /// `d(x_hat_{i+1}, x*_{i+1}) - (1-beta)^{(i+1)/2} d_0` from cold geodesic solves
    /// (eq. cc_predH); NaN where not verified (verification off, or a fallback step,
    /// where only stage 0 is checked).
    pub fn verified_constraints(&self) -> &[f64] {
        &self.ws.verified
    }

    /// Forget the warm start (the next step starts from the feedback rollout).
    pub fn reset(&mut self) {
        self.ws.have_prev = false;
    }

    /// One control step (eq. EMPCu): solve the horizon problem at `x_k` and return the
    /// input to apply with its report. `nu_k` is the measured disturbance (it replaces
    /// element 0 of the forecast); the forecast must hold at least `N` values (ignored
    /// under [`ForecastUse::HoldMeasurement`]) and the reference window at least `N + 1`
    /// states `x*_k..x*_{k+N}`. Not converging is not an error: the status says so and the
    /// contracting feedback is applied.
    ///
    /// # Errors
    /// [`MpcError::TooShort`], [`MpcError::NonFinite`], [`MpcError::OutsideMetricDomain`]
    /// for bad input; [`MpcError::Geodesic`] / [`MpcError::Metric`] when the geodesic at
    /// `(x_k, x*_k)` or the fallback feedback cannot be computed; [`MpcError::Singular`]
    /// when the feedforward least-squares problem is degenerate.
    pub fn step(
        &mut self,
        k: usize,
        x_k: &SVector<f64, N>,
        nu_k: &SVector<f64, P>,
        forecast: &Forecast<P>,
        reference_window: &[SVector<f64, N>],
    ) -> Result<(SVector<f64, M>, StepReport), MpcError> {
        let t0 = Instant::now();
        self.prepare(x_k, nu_k, forecast, reference_window)?;
        let h = self.ws.h;
        let e0 = self
            .origin
            .energy(&self.metric, &self.ws.xref[0], x_k, true)?
            .energy
            .max(0.0);
        let d0 = e0.sqrt();
        let mut report = StepReport {
            k,
            status: Status::Solved,
            applied: Applied::Optimal,
            iterations: 0,
            qp_iterations: 0,
            kkt_residual: f64::NAN,
            cost: f64::NAN,
            d0,
            max_contraction_residual: f64::NAN,
            warm_started: false,
            solve_time: 0.0,
        };
        self.ws.verified.iter_mut().for_each(|v| *v = f64::NAN);

        // On the reference: the feasible set is (a neighbourhood of round-off size of) the
        // reference itself. The plan is the contracting feedback at the feedforward at
        // every stage, u_i = u*_i + int K gamma_s (eq. pre ctl int): it equals the
        // least-squares feedforward at d_0 = 0, and for a d_0 below the floor but not
        // exactly zero its predictions contract (Theorem pre ctr con), where pure
        // feedforward would let them drift away on an open-loop unstable plant.
        if self.settings.contraction && e0 <= self.settings.e0_floor {
            self.feedback_rollout()?;
            report.status = Status::OnReference;
            report.applied = Applied::ClosedForm;
            report.cost = horizon_cost(&self.cost, &self.ws.u, &self.ws.x);
            self.ws.u_prev.copy_from_slice(&self.ws.u);
            self.ws.u_ff_prev.copy_from_slice(&self.ws.u_ff);
            self.ws.lam_prev.iter_mut().for_each(|l| *l = 0.0);
            self.ws.have_prev = true;
            if self.settings.verify {
                report.max_contraction_residual = self.verify(d0, h)?;
            }
            report.solve_time = t0.elapsed().as_secs_f64();
            return Ok((self.ws.u[0], report));
        }
        for i in 0..h {
            self.ws.bound[i] = (1.0 - self.beta).powi(i as i32 + 1) * e0;
        }

        // Initial guess: shifted previous solution, else the feedback rollout.
        report.warm_started = self.ws.have_prev;
        let mut ok = if self.ws.have_prev {
            self.shift_warm_start().is_ok()
        } else {
            false
        };
        if !ok {
            report.warm_started = false;
            self.feedback_rollout()?;
            ok = true;
        }
        debug_assert!(ok);
        for i in 0..h {
            self.ws.u[i] = self.u_box.project(&self.ws.u[i]);
        }
        rollout(&self.plant, &self.ws.u, &self.ws.nu, &mut self.ws.x);
        let mut status = match self.energies(false) {
            Ok(()) => Status::MaxIterations,
            Err(_) => Status::OracleFailed,
        };
        if status != Status::OracleFailed {
            status = self.sqp(t0, &mut report);
        }
        report.status = status;
        if status == Status::Solved {
            report.applied = Applied::Optimal;
            self.ws.u_prev.copy_from_slice(&self.ws.u);
            self.ws.u_ff_prev.copy_from_slice(&self.ws.u_ff);
            self.ws.lam_prev.copy_from_slice(&self.ws.lam);
            self.ws.have_prev = true;
            if self.settings.verify {
                report.max_contraction_residual = self.verify(d0, h)?;
            }
            report.solve_time = t0.elapsed().as_secs_f64();
            return Ok((self.ws.u[0], report));
        }
        // Fallback: the contracting feedback with feedforward (Cor. cccontroller).
        report.applied = Applied::Fallback;
        self.ws.have_prev = false;
        let u0 = self
            .feedback
            .feedback(
                &self.metric,
                x_k,
                &self.ws.xref[0],
                &self.ws.u_ff[0],
                Some(&self.u_box),
            )?
            .0;
        self.ws.u[0] = u0;
        rollout(&self.plant, &self.ws.u, &self.ws.nu, &mut self.ws.x);
        if self.settings.verify {
            report.max_contraction_residual = self.verify(d0, 1)?;
        }
        report.solve_time = t0.elapsed().as_secs_f64();
        Ok((u0, report))
    }

    /// Validate and copy the step's data into the workspace; compute the least-squares
    /// feedforward `u*_i` (Cor. tracking offset).
    fn prepare(
        &mut self,
        x_k: &SVector<f64, N>,
        nu_k: &SVector<f64, P>,
        forecast: &Forecast<P>,
        reference_window: &[SVector<f64, N>],
    ) -> Result<(), MpcError> {
        let h = self.ws.h;
        check_finite("measured state", 0, x_k)?;
        check_finite("measured disturbance", 0, nu_k)?;
        if reference_window.len() < h + 1 {
            return Err(MpcError::TooShort {
                what: "reference window",
                horizon: h,
                needed: h + 1,
                got: reference_window.len(),
            });
        }
        let use_forecast = self.settings.forecast_use == ForecastUse::Forecast;
        let values = forecast.as_slice();
        if use_forecast && values.len() < h {
            return Err(MpcError::TooShort {
                what: "forecast",
                horizon: h,
                needed: h,
                got: values.len(),
            });
        }
        let domain = self.metric.domain();
        in_domain(&domain, "measured state", 0, x_k)?;
        self.ws.x[0] = *x_k;
        self.ws.x_trial[0] = *x_k;
        for (i, xr) in reference_window.iter().take(h + 1).enumerate() {
            check_finite("reference state", i, xr)?;
            in_domain(&domain, "reference state", i, xr)?;
            self.ws.xref[i] = *xr;
        }
        for i in 0..h {
            self.ws.nu[i] = if i == 0 || !use_forecast {
                *nu_k
            } else {
                values[i]
            };
            check_finite("forecast value", i, &self.ws.nu[i])?;
        }
        for i in 0..h {
            self.ws.u_ff[i] = feedforward(
                &self.plant,
                &self.ws.xref[i],
                &self.ws.xref[i + 1],
                &self.ws.nu[i],
            )?;
        }
        Ok(())
    }

    /// The contracting-feedback rollout over the horizon (Cor. cccontroller), the initial
    /// guess without a warm start and the on-reference plan:
    /// `u_i = sat(u*_i + int K gamma_s)`, `x_{i+1} = step` (the predicted states are
    /// written to the workspace as they are computed).
    fn feedback_rollout(&mut self) -> Result<(), MpcError> {
        let ws = &mut self.ws;
        let mut x = ws.x[0];
        for i in 0..ws.h {
            let u = self
                .feedback
                .feedback(
                    &self.metric,
                    &x,
                    &ws.xref[i],
                    &ws.u_ff[i],
                    Some(&self.u_box),
                )?
                .0;
            ws.u[i] = u;
            ws.lam[i] = 0.0;
            x = self.plant.step_unchecked(&x, &u, &ws.nu[i]);
            ws.x[i + 1] = x;
        }
        Ok(())
    }

    /// The shifted previous solution, corrected by the change of the least-squares
    /// feedforward (new measurement and forecast); the new last input from the feedback
    /// at the predicted `x_{N-1}`. Rotates the stage oracles with the shift.
    fn shift_warm_start(&mut self) -> Result<(), MpcError> {
        let ws = &mut self.ws;
        let h = ws.h;
        for i in 0..h - 1 {
            // Shift, corrected by the change of the feedforward: for a matched disturbance
            // this cancels the forecast error of the previous plan, so the new predicted
            // states are the previous plan's.
            ws.u[i] = ws.u_prev[i + 1] + ws.u_ff[i] - ws.u_ff_prev[i + 1];
            ws.lam[i] = ws.lam_prev[i + 1];
        }
        ws.lam[h - 1] = ws.lam_prev[h - 1];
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
                &x,
                &ws.xref[h - 1],
                &ws.u_ff[h - 1],
                Some(&self.u_box),
            )?
            .0;
        Ok(())
    }

    /// Energies `E(x*_{i+1}, x_{i+1})` and their gradients at the predicted states (of the
    /// trial point when `trial`).
    fn energies(&mut self, trial: bool) -> Result<(), MpcError> {
        let ws = &mut self.ws;
        let (x, e, q) = if trial {
            (&ws.x_trial, &mut ws.e_trial, &mut ws.q_trial)
        } else {
            (&ws.x, &mut ws.e, &mut ws.q)
        };
        if !self.settings.contraction {
            // The economic MPC baseline needs no geodesics.
            e.iter_mut().for_each(|v| *v = 0.0);
            q.iter_mut().for_each(|v| *v = SVector::zeros());
            return Ok(());
        }
        for i in 0..ws.h {
            in_domain(&self.metric.domain(), "predicted state", i + 1, &x[i + 1])?;
            let v = self.stage[i].energy(&self.metric, &ws.xref[i + 1], &x[i + 1], true)?;
            e[i] = v.energy;
            q[i] = v.de_dx;
        }
        Ok(())
    }

    /// Scaled constraint values `c_i = E_{i+1} / r_i - 1` and the l1 violation of the
    /// contraction and state-box constraints.
    fn violation(&self, x: &[SVector<f64, N>], e: &[f64]) -> f64 {
        let mut v = 0.0;
        if self.settings.contraction {
            for i in 0..self.ws.h {
                v += (e[i] / self.ws.bound[i] - 1.0).max(0.0);
            }
        }
        if self.settings.state_constraints {
            for xi in x.iter().skip(1) {
                for r in 0..N {
                    v += (xi[r] - self.x_box.hi()[r]).max(0.0)
                        + (self.x_box.lo()[r] - xi[r]).max(0.0);
                }
            }
        }
        v
    }

    /// Sensitivities, gradients and the Gauss-Newton Hessian at the current iterate.
    fn derivatives(&mut self) -> Result<f64, MpcError> {
        let ws = &mut self.ws;
        let (h, n) = (ws.h, ws.n);
        // Jacobians and sensitivities S_{i+1} = A_i S_i + B_i E_i.
        ws.sens[..N * n].iter_mut().for_each(|v| *v = 0.0);
        for i in 0..h {
            let jac = self.plant.jacobians(&ws.x[i], &ws.u[i], &ws.nu[i]);
            ws.a[i] = jac.a;
            ws.b[i] = jac.b_u;
            let (prev, next) = ws.sens.split_at_mut((i + 1) * N * n);
            let prev = &prev[i * N * n..];
            let next = &mut next[..N * n];
            let filled = i * M;
            for r in 0..N {
                let row = &mut next[r * n..(r + 1) * n];
                row.iter_mut().for_each(|v| *v = 0.0);
                for j in 0..N {
                    let a = jac.a[(r, j)];
                    if a != 0.0 {
                        let src = &prev[j * n..j * n + filled];
                        for c in 0..filled {
                            row[c] += a * src[c];
                        }
                    }
                }
                for c in 0..M {
                    row[filled + c] = jac.b_u[(r, c)];
                }
            }
        }
        // Cost: gradient and Gauss-Newton Hessian.
        ws.grad.iter_mut().for_each(|v| *v = 0.0);
        ws.hess.iter_mut().for_each(|v| *v = 0.0);
        let mut f = 0.0;
        for i in 0..=h {
            let (value, gx, gu, hxx, hxu, huu) = if i < h {
                let d = self.cost.derivatives(&ws.x[i], &ws.u[i]);
                (d.value, d.gx, Some(d.gu), d.hxx, Some(d.hxu), Some(d.huu))
            } else {
                let (v, gx, hxx) = self.cost.terminal_derivatives(&ws.x[i]);
                (v, gx, None, hxx, None, None)
            };
            f += value;
            let off = i * N * n;
            if gx.iter().any(|v| *v != 0.0) {
                for r in 0..N {
                    for c in 0..n {
                        ws.grad[c] += ws.sens[off + r * n + c] * gx[r];
                    }
                }
            }
            if hxx.iter().any(|v| *v != 0.0) {
                for r in 0..N {
                    for s in 0..N {
                        let w = hxx[(r, s)];
                        if w != 0.0 {
                            for a in 0..n {
                                let sa = ws.sens[off + r * n + a] * w;
                                if sa != 0.0 {
                                    for b in 0..n {
                                        ws.hess[a * n + b] += sa * ws.sens[off + s * n + b];
                                    }
                                }
                            }
                        }
                    }
                }
            }
            if let (Some(gu), Some(hxu), Some(huu)) = (gu, hxu, huu) {
                let base = i * M;
                for j in 0..M {
                    ws.grad[base + j] += gu[j];
                    for l in 0..M {
                        ws.hess[(base + j) * n + base + l] += huu[(j, l)];
                    }
                }
                if hxu.iter().any(|v| *v != 0.0) {
                    for a in 0..n {
                        for j in 0..M {
                            let mut s = 0.0;
                            for r in 0..N {
                                s += ws.sens[off + r * n + a] * hxu[(r, j)];
                            }
                            ws.hess[a * n + base + j] += s;
                            ws.hess[(base + j) * n + a] += s;
                        }
                    }
                }
            }
        }
        // Contraction constraints: c_i = E_{i+1}/r_i - 1, grad = S_{i+1}^T q_i / r_i, and
        // the Gauss-Newton curvature lam_i S^T 2 M(x_{i+1}) S / r_i.
        for i in 0..h {
            let r_i = ws.bound[i];
            ws.c[i] = if self.settings.contraction {
                ws.e[i] / r_i - 1.0
            } else {
                -1.0
            };
            let off = (i + 1) * N * n;
            let row = &mut ws.cgrad[i * n..(i + 1) * n];
            row.iter_mut().for_each(|v| *v = 0.0);
            for r in 0..N {
                let w = ws.q[i][r] / r_i;
                for c in 0..n {
                    row[c] += ws.sens[off + r * n + c] * w;
                }
            }
            let lam = ws.lam[i];
            if self.settings.contraction && lam > 0.0 {
                let m = self.metric.m(&ws.x[i + 1])?;
                let scale = 2.0 * lam / r_i;
                for r in 0..N {
                    for s in 0..N {
                        let w = m[(r, s)] * scale;
                        for a in 0..n {
                            let sa = ws.sens[off + r * n + a] * w;
                            if sa != 0.0 {
                                for b in 0..n {
                                    ws.hess[a * n + b] += sa * ws.sens[off + s * n + b];
                                }
                            }
                        }
                    }
                }
            }
        }
        // Positive definiteness (nonconvex economic costs): shift until Cholesky succeeds.
        let diag_max = (0..n).fold(0.0f64, |m, j| m.max(ws.hess[j * n + j].abs()));
        let mut shift = 0.0;
        for _ in 0..30 {
            ws.chol.copy_from_slice(&ws.hess);
            for j in 0..n {
                ws.chol[j * n + j] += shift;
            }
            if cholesky_in_place(&mut ws.chol, n) {
                break;
            }
            shift = if shift == 0.0 {
                1e-8 * (1.0 + diag_max)
            } else {
                shift * 10.0
            };
        }
        if shift > 0.0 {
            for j in 0..n {
                ws.hess[j * n + j] += shift;
            }
        }
        Ok(f)
    }

    /// The KKT residual at the current iterate with the current multipliers.
    fn kkt(&mut self) -> Kkt {
        let ws = &mut self.ws;
        let (h, n) = (ws.h, ws.n);
        ws.stat.copy_from_slice(&ws.grad);
        let mut feas: f64 = 0.0;
        let mut comp: f64 = 0.0;
        if self.settings.contraction {
            for i in 0..h {
                let lam = ws.lam[i];
                if lam != 0.0 {
                    for c in 0..n {
                        ws.stat[c] += lam * ws.cgrad[i * n + c];
                    }
                }
                feas = feas.max(ws.c[i]);
                comp = comp.max((lam * ws.c[i]).abs());
            }
        }
        if self.settings.state_constraints {
            for i in 0..h {
                for r in 0..N {
                    let idx = i * N + r;
                    let w = ws.mx_hi[idx] - ws.mx_lo[idx];
                    if w != 0.0 {
                        let off = ((i + 1) * N + r) * n;
                        for c in 0..n {
                            ws.stat[c] += w * ws.sens[off + c];
                        }
                    }
                    let xv = ws.x[i + 1][r];
                    let (lo, hi) = (self.x_box.lo()[r], self.x_box.hi()[r]);
                    feas = feas.max(xv - hi).max(lo - xv);
                    comp = comp
                        .max((ws.mx_hi[idx] * (hi - xv)).abs())
                        .max((ws.mx_lo[idx] * (xv - lo)).abs());
                }
            }
        }
        for i in 0..h {
            for j in 0..M {
                let c = i * M + j;
                ws.stat[c] += ws.mu_hi[c] - ws.mu_lo[c];
                let (lo, hi) = (self.u_box.lo()[j], self.u_box.hi()[j]);
                let uv = ws.u[i][j];
                feas = feas.max(uv - hi).max(lo - uv);
                comp = comp
                    .max((ws.mu_hi[c] * (hi - uv)).abs())
                    .max((ws.mu_lo[c] * (uv - lo)).abs());
            }
        }
        Kkt {
            stationarity: norm_inf(&ws.stat),
            feasibility: feas.max(0.0),
            complementarity: comp,
        }
    }

    /// Fill the QP subproblem at the current iterate.
    fn build_qp(&mut self) {
        let ws = &mut self.ws;
        let (h, n) = (ws.h, ws.n);
        let qp = &mut ws.qp;
        qp.h.copy_from_slice(&ws.hess);
        qp.g.copy_from_slice(&ws.grad);
        for i in 0..h {
            for j in 0..M {
                let c = i * M + j;
                qp.lo[c] = self.u_box.lo()[j] - ws.u[i][j];
                qp.hi[c] = self.u_box.hi()[j] - ws.u[i][j];
            }
        }
        for i in 0..h {
            qp.a[i * n..(i + 1) * n].copy_from_slice(&ws.cgrad[i * n..(i + 1) * n]);
            qp.row_len[i] = (i + 1) * M;
            qp.rl[i] = f64::NEG_INFINITY;
            qp.ru[i] = if self.settings.contraction {
                -ws.c[i]
            } else {
                f64::INFINITY
            };
        }
        for i in 0..h {
            for r in 0..N {
                let row = h + i * N + r;
                let off = ((i + 1) * N + r) * n;
                qp.a[row * n..(row + 1) * n].copy_from_slice(&ws.sens[off..off + n]);
                qp.row_len[row] = (i + 1) * M;
                let (lo, hi) = (self.x_box.lo()[r], self.x_box.hi()[r]);
                let xv = ws.x[i + 1][r];
                // Screening: a side of the state box enters the QP only when the
                // prediction is within a quarter of the box width of it (the KKT test and
                // the merit function still see every bound, so a screened bound that is
                // approached enters at the next iteration).
                let margin = STATE_SCREEN * (hi - lo);
                let use_lo = self.settings.state_constraints && xv - lo <= margin;
                let use_hi = self.settings.state_constraints && hi - xv <= margin;
                qp.rl[row] = if use_lo { lo - xv } else { f64::NEG_INFINITY };
                qp.ru[row] = if use_hi { hi - xv } else { f64::INFINITY };
            }
        }
    }

    /// The SQP iterations from the current iterate (whose energies are evaluated).
    fn sqp(&mut self, t0: Instant, report: &mut StepReport) -> Status {
        let h = self.ws.h;
        let qp_settings = QpSettings::default();
        self.ws.mx_lo.iter_mut().for_each(|v| *v = 0.0);
        self.ws.mx_hi.iter_mut().for_each(|v| *v = 0.0);
        self.ws.mu_lo.iter_mut().for_each(|v| *v = 0.0);
        self.ws.mu_hi.iter_mut().for_each(|v| *v = 0.0);
        if !self.settings.contraction {
            self.ws.lam.iter_mut().for_each(|v| *v = 0.0);
        }
        let mut f = match self.derivatives() {
            Ok(f) => f,
            Err(_) => return Status::OracleFailed,
        };
        let mut rho = 0.0f64;
        let mut small_steps = 0usize;
        let mut status = Status::MaxIterations;
        let mut iter = 0;
        loop {
            let kkt = self.kkt();
            report.kkt_residual = kkt.residual();
            report.cost = f;
            if kkt.residual() <= self.settings.kkt_tolerance {
                status = Status::Solved;
                break;
            }
            if iter >= self.settings.max_iterations {
                break;
            }
            if let Some(budget) = self.settings.time_budget {
                if t0.elapsed().as_secs_f64() > budget {
                    status = Status::TimeBudget;
                    break;
                }
            }
            iter += 1;
            self.build_qp();
            let (qs, qit) = self.ws.qp.solve(&qp_settings);
            report.qp_iterations += qit;
            if qs != QpStatus::Solved {
                status = Status::QpFailed;
                break;
            }
            // New multiplier estimates from the QP.
            let ws = &mut self.ws;
            let mut lam_max: f64 = 0.0;
            for i in 0..h {
                ws.lam[i] = if self.settings.contraction {
                    ws.qp.y_hi[i]
                } else {
                    0.0
                };
                lam_max = lam_max.max(ws.lam[i]);
            }
            for idx in 0..h * N {
                ws.mx_lo[idx] = ws.qp.y_lo[h + idx];
                ws.mx_hi[idx] = ws.qp.y_hi[h + idx];
                lam_max = lam_max.max(ws.mx_lo[idx]).max(ws.mx_hi[idx]);
            }
            ws.mu_lo.copy_from_slice(&ws.qp.z_lo);
            ws.mu_hi.copy_from_slice(&ws.qp.z_hi);
            rho = rho.max(1.5 * lam_max + 1e-8);
            // Line search on the l1 merit phi = f + rho * violation, with one
            // second-order correction when the full step is rejected (Maratos effect).
            self.ws.step.copy_from_slice(&self.ws.qp.p);
            let viol0 = self.violation(&self.ws.x, &self.ws.e);
            let phi0 = f + rho * viol0;
            let dphi = (dot(&self.ws.grad, &self.ws.step) - rho * viol0).min(0.0);
            let slack = 1e-12 * (1.0 + phi0.abs());
            let armijo = self.settings.armijo;
            let mut alpha = 1.0;
            let mut accepted = false;
            for attempt in 0..=self.settings.max_backtracks {
                let full_ok = self.trial(false, alpha, rho);
                if let Some(phit) = full_ok {
                    if phit <= phi0 + armijo * alpha * dphi + slack {
                        accepted = true;
                        break;
                    }
                }
                if attempt == 0
                    && full_ok.is_some()
                    && (self.settings.contraction || self.settings.state_constraints)
                {
                    if let Some((phit, qit)) = self.second_order_correction(rho) {
                        report.qp_iterations += qit;
                        if phit <= phi0 + armijo * dphi + slack {
                            accepted = true;
                            break;
                        }
                    }
                }
                alpha *= 0.5;
            }
            if !accepted {
                status = Status::LineSearchFailed;
                break;
            }
            // Stall detection: three consecutive steps below 1% of the QP step mean the
            // merit function is flat at round-off level (d_0 just above the floor, where
            // the energies are ~1e-12) or the problem is infeasible; stop early.
            small_steps = if alpha < 0.01 { small_steps + 1 } else { 0 };
            if small_steps >= 3 {
                status = Status::LineSearchFailed;
                break;
            }
            {
                let ws = &mut self.ws;
                std::mem::swap(&mut ws.u, &mut ws.u_trial);
                std::mem::swap(&mut ws.x, &mut ws.x_trial);
                std::mem::swap(&mut ws.e, &mut ws.e_trial);
                std::mem::swap(&mut ws.q, &mut ws.q_trial);
            }
            f = match self.derivatives() {
                Ok(f) => f,
                Err(_) => {
                    status = Status::OracleFailed;
                    break;
                }
            };
        }
        report.iterations = iter;
        status
    }

    /// Evaluate the trial point `u + alpha * step` (or `u + soc` when `soc`): rollout,
    /// energies, merit `f + rho * violation`. `None` when a geodesic solve failed.
    fn trial(&mut self, soc: bool, alpha: f64, rho: f64) -> Option<f64> {
        {
            let ws = &mut self.ws;
            let dir = if soc { &ws.soc } else { &ws.step };
            for i in 0..ws.h {
                for j in 0..M {
                    ws.u_trial[i][j] = (ws.u[i][j] + alpha * dir[i * M + j])
                        .clamp(self.u_box.lo()[j], self.u_box.hi()[j]);
                }
            }
            rollout(&self.plant, &ws.u_trial, &ws.nu, &mut ws.x_trial);
        }
        self.energies(true).ok()?;
        let ft = horizon_cost(&self.cost, &self.ws.u_trial, &self.ws.x_trial);
        let phit = ft + rho * self.violation(&self.ws.x_trial, &self.ws.e_trial);
        phit.is_finite().then_some(phit)
    }

    /// Second-order correction: re-solve the QP at `u` with the constraints shifted to
    /// their values at the rejected full step, `c(u + p) + grad c^T (p' - p) <= 0`
    /// (Nocedal and Wright, Sec. 18.3), and evaluate `u + p'`. Needs the trial data of
    /// the full step in the workspace. Returns the merit and the QP iterations.
    fn second_order_correction(&mut self, rho: f64) -> Option<(f64, usize)> {
        self.build_qp();
        {
            let ws = &mut self.ws;
            let (h, n) = (ws.h, ws.n);
            if self.settings.contraction {
                for i in 0..h {
                    let ct = ws.e_trial[i] / ws.bound[i] - 1.0;
                    ws.qp.ru[i] = -ct + dot(&ws.cgrad[i * n..(i + 1) * n], &ws.step);
                }
            }
            if self.settings.state_constraints {
                for i in 0..h {
                    for r in 0..N {
                        let row = h + i * N + r;
                        let off = ((i + 1) * N + r) * n;
                        let sp = dot(&ws.sens[off..off + n], &ws.step);
                        if ws.qp.rl[row].is_finite() {
                            ws.qp.rl[row] = self.x_box.lo()[r] - ws.x_trial[i + 1][r] + sp;
                        }
                        if ws.qp.ru[row].is_finite() {
                            ws.qp.ru[row] = self.x_box.hi()[r] - ws.x_trial[i + 1][r] + sp;
                        }
                    }
                }
            }
        }
        let (qs, qit) = self.ws.qp.solve(&QpSettings::default());
        if qs != QpStatus::Solved {
            return None;
        }
        let ws = &mut self.ws;
        ws.soc.copy_from_slice(&ws.qp.p);
        self.trial(true, 1.0, rho).map(|phi| (phi, qit))
    }

    /// Cold-started geodesic solves at the current predicted states (stages `0..stages`):
    /// the verified residuals of eq. cc_predH in distance form; returns their maximum.
    fn verify(&mut self, d0: f64, stages: usize) -> Result<f64, MpcError> {
        let mut worst = f64::NEG_INFINITY;
        let domain = self.metric.domain();
        for i in 0..stages.min(self.ws.h) {
            // A prediction outside the metric's domain has no distance: infinitely violated.
            let r = if domain.contains(&self.ws.x[i + 1]) {
                let v = self.verifier.energy(
                    &self.metric,
                    &self.ws.xref[i + 1],
                    &self.ws.x[i + 1],
                    false,
                )?;
                v.energy.max(0.0).sqrt() - (1.0 - self.beta).powf((i as f64 + 1.0) / 2.0) * d0
            } else {
                f64::INFINITY
            };
            self.ws.verified[i] = r;
            worst = worst.max(r);
        }
        Ok(worst)
    }
}

/// `x_{i+1} = f(x_i) + B_u u_i + B_nu nu_i` from `x[0]` (eq. sys_dist_nom).
fn rollout<Pl: Plant<N, M, P>, const N: usize, const M: usize, const P: usize>(
    plant: &Pl,
    u: &[SVector<f64, M>],
    nu: &[SVector<f64, P>],
    x: &mut [SVector<f64, N>],
) {
    for i in 0..u.len() {
        x[i + 1] = plant.step_unchecked(&x[i], &u[i], &nu[i]);
    }
}

/// `sum_{i<N} l(x_i, u_i) + l_N(x_N)`.
fn horizon_cost<C: StageCost<N, M>, const N: usize, const M: usize>(
    cost: &C,
    u: &[SVector<f64, M>],
    x: &[SVector<f64, N>],
) -> f64 {
    let mut f = 0.0;
    for i in 0..u.len() {
        f += cost.eval(&x[i], &u[i]);
    }
    f + cost.terminal(&x[u.len()])
}

/// The least-squares feedforward `u*` with `x*_{+} = f(x*) + B_u(x*) u* + B_nu(x*) nu`
/// (Cor. tracking offset); `u* = -nu` when `B_u = B_nu` and the reference is unforced.
///
/// # Errors
/// [`MpcError::Singular`] when `B_u(x*)` has no pseudo-inverse.
pub fn feedforward<Pl: Plant<N, M, P>, const N: usize, const M: usize, const P: usize>(
    plant: &Pl,
    x_star: &SVector<f64, N>,
    x_star_next: &SVector<f64, N>,
    nu: &SVector<f64, P>,
) -> Result<SVector<f64, M>, MpcError> {
    let zero = SVector::<f64, M>::zeros();
    let free = plant.step_unchecked(x_star, &zero, nu);
    let r = x_star_next - free;
    let bu = plant.input_matrix(x_star);
    let singular = MpcError::Singular {
        what: "B_u(x*)^T B_u(x*) in the feedforward least squares",
    };
    let u = match (bu.transpose() * bu).cholesky() {
        Some(ch) => ch.solve(&(bu.transpose() * r)),
        None => return Err(singular),
    };
    if u.iter().all(|v| v.is_finite()) {
        Ok(u)
    } else {
        Err(singular)
    }
}

fn in_domain<const N: usize>(
    domain: &BoxSet<N>,
    what: &'static str,
    index: usize,
    x: &SVector<f64, N>,
) -> Result<(), MpcError> {
    for r in 0..N {
        if x[r] < domain.lo()[r] || x[r] > domain.hi()[r] {
            return Err(MpcError::OutsideMetricDomain {
                what,
                index,
                component: r,
                value: x[r],
                lo: domain.lo()[r],
                hi: domain.hi()[r],
            });
        }
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::{GeodesicOracle, InputEnergy};
    use ctmpc_geodesic::GeodesicSettings;
    use ctmpc_metric::synthesize_lotka_volterra;
    use ctmpc_model::LotkaVolterra;
    use nalgebra::vector;

    /// The constraint gradients `S_{i+1}^T dE/dx / r_i` (rollout sensitivities chained with
    /// the geodesic first variation) and the cost gradient against central finite
    /// differences of independently re-evaluated energies, on the Lotka-Volterra DCCM
    /// (state-dependent metric, nonlinear plant).
    #[test]
    fn constraint_gradients_match_finite_differences() {
        let metric = synthesize_lotka_volterra().unwrap();
        let lv = LotkaVolterra::default();
        let oracle = GeodesicOracle::new(GeodesicSettings::default()).unwrap();
        let settings = MpcSettings {
            horizon: 4,
            time_budget: None,
            ..MpcSettings::default()
        };
        let mut mpc = CcMpc::new(lv, metric, InputEnergy, oracle, settings).unwrap();
        let reference: Vec<_> = (0..6)
            .map(|k| vector![0.99 + 0.01 * k as f64, 0.99])
            .collect();
        let forecast = Forecast::new(vec![
            vector![0.05],
            vector![0.02],
            vector![-0.03],
            vector![0.0],
        ])
        .unwrap();
        mpc.step(0, &vector![1.3, 0.8], &vector![0.05], &forecast, &reference)
            .unwrap();
        // A point that is not the optimum, inside U.
        let (h, n) = (mpc.ws.h, mpc.ws.n);
        for i in 0..h {
            mpc.ws.u[i] = vector![0.1 * (i as f64) - 0.12];
        }
        rollout(&mpc.plant, &mpc.ws.u, &mpc.ws.nu, &mut mpc.ws.x);
        mpc.energies(false).unwrap();
        mpc.ws.lam.iter_mut().for_each(|l| *l = 0.0);
        mpc.derivatives().unwrap();
        let base = mpc.ws.u.clone();
        let eps = 1e-6;
        for j in 0..n {
            let mut cp = vec![0.0; h];
            let mut cm = vec![0.0; h];
            let mut fp = 0.0;
            let mut fm = 0.0;
            for (sign, c, f) in [(1.0, &mut cp, &mut fp), (-1.0, &mut cm, &mut fm)] {
                mpc.ws.u_trial.copy_from_slice(&base);
                mpc.ws.u_trial[j][0] += sign * eps; // M = 1
                rollout(&mpc.plant, &mpc.ws.u_trial, &mpc.ws.nu, &mut mpc.ws.x_trial);
                mpc.energies(true).unwrap();
                for i in 0..h {
                    c[i] = mpc.ws.e_trial[i] / mpc.ws.bound[i] - 1.0;
                }
                *f = horizon_cost(&mpc.cost, &mpc.ws.u_trial, &mpc.ws.x_trial);
            }
            for i in 0..h {
                let fd = (cp[i] - cm[i]) / (2.0 * eps);
                let an = mpc.ws.cgrad[i * n + j];
                assert!(
                    (fd - an).abs() <= 1e-5 * (1.0 + an.abs()),
                    "dc_{i}/du_{j}: fd {fd}, analytic {an}"
                );
            }
            let fd = (fp - fm) / (2.0 * eps);
            assert!((fd - mpc.ws.grad[j]).abs() < 1e-7);
        }
    }
}
