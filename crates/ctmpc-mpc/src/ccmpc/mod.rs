//! The contraction-constrained economic MPC (eqs. EMPCini, cc_predH, EMPCu): single
//! shooting in `u`, SQP with nested geodesic solves, interior-point QPs (lifted with a
//! Riccati recursion, or condensed and dense).
//!
//! One file per stage of the algorithm: [`workspace`](self) (the storage allocated once),
//! `warm_start` (initial guesses), `derivatives` (energies, sensitivities, gradients,
//! Hessian), `sqp` (iterations, QP, line search), `verify` (independent check of eq.
//! cc_predH); this file holds the controller, its step and the step's one exit.

mod derivatives;
mod sqp;
mod verify;
mod warm_start;
mod workspace;

use std::time::Instant;

use ctmpc_metric::ContractionMetric;
use ctmpc_model::{BoxSet, Plant};
use nalgebra::SVector;

use crate::error::{check_finite, in_domain};
use crate::{
    feedforward, Applied, Controller, ForecastUse, GeodesicOracle, MpcError, MpcSettings,
    PathOracle, StageCost, Status, StepInput, StepReport, TerminalCost,
};
use workspace::Workspace;

/// The contraction-constrained MPC of the paper (eqs. EMPCini, cc_predH, EMPCu).
///
/// At each step, given `x_k`, the forecast `(nu_k, nu_hat_{k+1}, ...)` whose element 0 is
/// the measured disturbance, and the reference window `x*_k, ..., x*_{k+N}`, it solves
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
/// rollout sensitivities `dx_i/du` (`(N+1) n_x x N n_u`), the Jacobians, the condensed
/// Hessian (condensed QP only) and the QP data and scratch (stage matrices for the
/// Riccati QP). [`CcMpc::step`] does not touch the heap (unless a step falls
/// back because of an error, whose cause is kept: [`Controller::fallback_cause`]).
pub struct CcMpc<Pl, Me, C, O, const N: usize, const M: usize, const P: usize> {
    plant: Pl,
    metric: Me,
    cost: C,
    settings: MpcSettings,
    beta: f64,
    /// The weight `w_f` of the terminal energy cost (0: none).
    terminal_weight: f64,
    name: String,
    x_box: BoxSet<N>,
    u_box: BoxSet<M>,
    /// One path oracle per stage `i` (energy of `x_{i+1}`).
    stage: Vec<O>,
    /// The oracle of `E_0 = E(x*_k, x_k)`.
    origin: O,
    /// The oracle of the contracting feedback (rollouts and fallback).
    feedback: O,
    /// The oracle of the cold verification.
    verifier: O,
    /// Why the last step fell back, when an error was the cause.
    cause: Option<MpcError>,
    ws: Workspace<N, M, P>,
}

/// How a step ends: the plan to keep for the next warm start and the stages to verify.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Exit {
    /// A plan of the whole horizon (solved, or the closed-form plan on the reference);
    /// `keep_multipliers` keeps the SQP's multipliers for the warm start.
    Plan { keep_multipliers: bool },
    /// The fallback feedback: no warm start next time, only stage 0 is verified.
    Fallback,
}

impl<Pl, Me, C, const N: usize, const M: usize, const P: usize>
    CcMpc<Pl, Me, C, GeodesicOracle<N, M>, N, M, P>
where
    Pl: Plant<N, M, P>,
    Me: ContractionMetric<N, M>,
    C: StageCost<N, M>,
{
    /// The controller with geodesic path oracles built from `settings.geodesic` (the
    /// usual CCMPC, [`crate::Ccmpc`]).
    ///
    /// # Errors
    /// As [`CcMpc::new`], and [`MpcError::Geodesic`] for invalid geodesic settings.
    pub fn with_geodesics(
        plant: Pl,
        metric: Me,
        cost: C,
        settings: MpcSettings,
    ) -> Result<Self, MpcError> {
        let oracle = GeodesicOracle::new(settings.geodesic)?;
        Self::new(plant, metric, cost, oracle, settings)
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
    /// path oracle, duplicated once per stage (it carries its own settings;
    /// `settings.geodesic` is used by [`CcMpc::with_geodesics`]).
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
        let terminal_weight = terminal_weight(&settings, &metric, &cost, &x_box, beta)?;
        if terminal_weight > 0.0 {
            log::info!(
                "{}: terminal energy cost w_f = {terminal_weight:.6e}",
                plant.name()
            );
        }
        for (channel, residual) in unmatched_channels(&plant, &x_box) {
            log::warn!(
                "{}: disturbance channel nu{} is not in the range of B_u (relative residual {residual:.2e} at the state box's centre): \
                 a deviation of nu{} from the reference's cannot be cancelled, and the exponential bounds of Cor. cccontroller \
                 hold only when the reference is generated with the disturbance that acts (exact forecasts); otherwise only the L2-gain bound applies",
                plant.name(),
                channel + 1,
                channel + 1
            );
        }
        let ws = Workspace::new(h, cost.parameters(), settings.qp.formulation);
        Ok(Self {
            terminal_weight,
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
            cause: None,
            ws,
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

    /// The weight `w_f` of the terminal energy cost `w_f E(x*_{k+N}, x_N)` in use (0
    /// without one; [`crate::TerminalCost`]).
    pub fn terminal_weight(&self) -> f64 {
        self.terminal_weight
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
    /// `d(x_hat_{i+1}, x*_{i+1}) - max((1-beta)^{(i+1)/2} d_0, rho)` (`rho` the economic
    /// band, 0 by default) from cold geodesic solves
    /// (eq. cc_predH); NaN where not verified (verification off, or a fallback step,
    /// where only stage 0 is checked).
    pub fn verified_constraints(&self) -> &[f64] {
        &self.ws.verified
    }

    /// Why the last step fell back, when an error inside the solver was the cause (a
    /// geodesic solve that failed at an iterate, the last rejected trial point of a line
    /// search that failed); `None` after a step that did not fall back.
    pub fn fallback_cause(&self) -> Option<&MpcError> {
        self.cause.as_ref()
    }

    /// Forget the warm start (the next step starts from the feedback rollout).
    pub fn reset(&mut self) {
        self.ws.have_prev = false;
    }

    /// One control step (eq. EMPCu): solve the horizon problem at `x_k` and return the
    /// input to apply with its report. Element 0 of the forecast is the measured
    /// disturbance `nu_k`; the forecast must hold at least `N` values (one under
    /// [`ForecastUse::HoldMeasurement`]) and the reference window at least `N + 1`
    /// states `x*_k..x*_{k+N}`. Not converging is not an error: the status says so and the
    /// contracting feedback is applied.
    ///
    /// # Errors
    /// [`MpcError::TooShort`], [`MpcError::NonFinite`], [`MpcError::OutsideMetricDomain`]
    /// for bad input; [`MpcError::Geodesic`] / [`MpcError::Metric`] when the geodesic at
    /// `(x*_k, x_k)` or the fallback feedback cannot be computed.
    pub fn step(
        &mut self,
        input: &StepInput<'_, N, M, P>,
    ) -> Result<(SVector<f64, M>, StepReport), MpcError> {
        let t0 = Instant::now();
        self.cause = None;
        self.ws.qp_failure = None;
        self.prepare(input)?;
        let x_k = input.x;
        let h = self.ws.horizon;
        let e0 = self
            .origin
            .energy(&self.metric, &self.ws.x_ref[0], x_k, true)?
            .energy
            .max(0.0);
        let d0 = e0.sqrt();
        let mut report = StepReport {
            d0,
            ..StepReport::new(input.k, Status::Solved, Applied::Optimal)
        };
        self.ws.verified.iter_mut().for_each(|v| *v = f64::NAN);

        // On the reference (and without a band): the feasible set is (a neighbourhood of round-off size of) the
        // reference itself. The plan is the contracting feedback at the feedforward at
        // every stage, u_i = u*_i + int K gamma_s (eq. pre ctl int): it equals the
        // least-squares feedforward at d_0 = 0, and for a d_0 below the floor but not
        // exactly zero its predictions contract (Theorem pre ctr con), where pure
        // feedforward would let them drift away on an open-loop unstable plant.
        let band_energy = self.settings.band * self.settings.band;
        if self.settings.contraction && e0 <= self.settings.e0_floor && band_energy == 0.0 {
            self.feedback_rollout()?;
            report.status = Status::OnReference;
            report.applied = Applied::ClosedForm;
            report.cost = horizon_cost(&self.cost, &self.ws, &self.ws.u, &self.ws.x, 0.0);
            return self.finish(
                report,
                t0,
                Exit::Plan {
                    keep_multipliers: false,
                },
            );
        }
        for i in 0..h {
            // eq. cc_predH squared; with the economic band max(., rho^2).
            self.ws.energy_bound[i] = ((1.0 - self.beta).powi(i as i32 + 1) * e0).max(band_energy);
        }

        // Initial guess: shifted previous solution, else the feedback rollout.
        report.warm_started = self.ws.have_prev && self.shift_warm_start().is_ok();
        if !report.warm_started {
            self.feedback_rollout()?;
        }
        for i in 0..h {
            self.ws.u[i] = self.u_box.project(&self.ws.u[i]);
        }
        rollout(&self.plant, &self.ws.u, &self.ws.nu, &mut self.ws.x);
        report.status = match self.energies(false) {
            Ok(()) => self.sqp(t0, &mut report),
            Err(e) => {
                self.cause = Some(e);
                Status::OracleFailed
            }
        };
        if report.status == Status::Solved {
            report.applied = Applied::Optimal;
            self.cause = None;
            return self.finish(
                report,
                t0,
                Exit::Plan {
                    keep_multipliers: true,
                },
            );
        }
        // Fallback: the contracting feedback with feedforward (Cor. cccontroller).
        if self.cause.is_none() {
            self.cause = Some(self.not_solved(report.status, &report));
        }
        report.applied = Applied::Fallback;
        self.ws.u[0] = self
            .feedback
            .feedback(
                &self.metric,
                &self.ws.x_ref[0],
                x_k,
                &self.ws.u_ff[0],
                Some(&self.u_box),
            )?
            .0;
        rollout(&self.plant, &self.ws.u, &self.ws.nu, &mut self.ws.x);
        self.finish(report, t0, Exit::Fallback)
    }

    /// The one exit of a step: keep (or drop) the plan for the next warm start, verify
    /// the applied plan (the whole horizon for a plan, stage 0 for the fallback), time it.
    fn finish(
        &mut self,
        mut report: StepReport,
        t0: Instant,
        exit: Exit,
    ) -> Result<(SVector<f64, M>, StepReport), MpcError> {
        let stages = match exit {
            Exit::Plan { keep_multipliers } => {
                let ws = &mut self.ws;
                ws.u_prev.copy_from_slice(&ws.u);
                ws.u_ff_prev.copy_from_slice(&ws.u_ff);
                if keep_multipliers {
                    ws.lambda_prev.copy_from_slice(&ws.lambda);
                } else {
                    ws.lambda_prev.iter_mut().for_each(|l| *l = 0.0);
                }
                ws.have_prev = true;
                ws.horizon
            }
            Exit::Fallback => {
                self.ws.have_prev = false;
                1
            }
        };
        if self.settings.verify {
            report.max_contraction_residual = self.verify(report.d0, stages)?;
        }
        report.solve_time = t0.elapsed().as_secs_f64();
        Ok((self.ws.u[0], report))
    }

    /// Validate and copy the step's data into the workspace; compute the least-squares
    /// feedforward `u*_i` (Cor. tracking offset). Stage `i` takes `x*_{k+i}` and the
    /// forecast's element `i` (element 0 the measurement), the same absolute time.
    fn prepare(&mut self, input: &StepInput<'_, N, M, P>) -> Result<(), MpcError> {
        let h = self.ws.horizon;
        let x_k = input.x;
        check_finite("measured state", 0, x_k)?;
        let nu_k = input.measurement()?;
        if input.reference.len() < h + 1 {
            return Err(MpcError::TooShort {
                what: "reference window",
                horizon: h,
                needed: h + 1,
                got: input.reference.len(),
            });
        }
        let use_forecast = self.settings.forecast_use == ForecastUse::Forecast;
        let values = input.forecast.as_slice();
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
        for (i, xr) in input.reference.iter().take(h + 1).enumerate() {
            check_finite("reference state", i, xr)?;
            in_domain(&domain, "reference state", i, xr)?;
            self.ws.x_ref[i] = *xr;
        }
        for i in 0..h {
            self.ws.nu[i] = if i == 0 || !use_forecast {
                nu_k
            } else {
                values[i]
            };
            check_finite("forecast value", i, &self.ws.nu[i])?;
        }
        let width = self.ws.theta_width;
        if width > 0 {
            let params = input.parameters;
            if params.width != width || params.values.len() < (h + 1) * width {
                return Err(MpcError::TooShort {
                    what:
                        "cost parameter forecast (theta_k..theta_{k+N}, width parameters per stage)",
                    horizon: h,
                    needed: (h + 1) * width,
                    got: if params.width == width {
                        params.values.len()
                    } else {
                        0
                    },
                });
            }
            for (i, (dst, src)) in self
                .ws
                .theta
                .iter_mut()
                .zip(&params.values[..(h + 1) * width])
                .enumerate()
            {
                if !src.is_finite() {
                    return Err(MpcError::NonFinite {
                        what: "cost parameter forecast",
                        index: i / width,
                        component: i % width,
                        value: *src,
                    });
                }
                *dst = *src;
            }
        }
        for i in 0..h {
            self.ws.u_ff[i] = feedforward(
                &self.plant,
                &self.ws.x_ref[i],
                &self.ws.x_ref[i + 1],
                &self.ws.nu[i],
            )?;
        }
        Ok(())
    }
}

impl<Pl, Me, C, O, const N: usize, const M: usize, const P: usize> Controller<N, M, P>
    for CcMpc<Pl, Me, C, O, N, M, P>
where
    Pl: Plant<N, M, P>,
    Me: ContractionMetric<N, M>,
    C: StageCost<N, M>,
    O: PathOracle<N, M>,
{
    fn name(&self) -> &str {
        CcMpc::name(self)
    }

    fn horizon(&self) -> usize {
        self.settings.horizon
    }

    fn reset(&mut self) {
        CcMpc::reset(self);
    }

    fn step(
        &mut self,
        input: &StepInput<'_, N, M, P>,
    ) -> Result<(SVector<f64, M>, StepReport), MpcError> {
        CcMpc::step(self, input)
    }

    fn fallback_cause(&self) -> Option<&MpcError> {
        CcMpc::fallback_cause(self)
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

/// `sum_{i<N} l(x_i, u_i, theta_i) + l_N(x_N, theta_N) + V_f` of the inputs `u` and states
/// `x` (stage data from `ws`; `terminal` the terminal energy cost
/// `V_f = w_f E(x*_{k+N}, x_N)`, [`crate::TerminalCost`]).
fn horizon_cost<C: StageCost<N, M>, const N: usize, const M: usize, const P: usize>(
    cost: &C,
    ws: &Workspace<N, M, P>,
    u: &[SVector<f64, M>],
    x: &[SVector<f64, N>],
    terminal: f64,
) -> f64 {
    let mut f = 0.0;
    for i in 0..u.len() {
        f += cost.eval(&x[i], &u[i], &ws.stage(i));
    }
    f + cost.terminal(&x[u.len()], &ws.stage(u.len())) + terminal
}

/// The disturbance channels `j` whose column of `B_nu` is not in the range of `B_u` at
/// the centre of the state box, with the relative residual
/// `|B_nu e_j - B_u B_u^+ B_nu e_j| / |B_nu e_j|` (above `1e-6`): an unforecast value of
/// such a channel cannot be cancelled by the input, and the exponential bounds of
/// Cor. cccontroller need the disturbance the reference was generated with. Allocates
/// (build time only).
pub fn unmatched_channels<Pl, const N: usize, const M: usize, const P: usize>(
    plant: &Pl,
    x_box: &BoxSet<N>,
) -> Vec<(usize, f64)>
where
    Pl: Plant<N, M, P>,
{
    let x = (x_box.lo() + x_box.hi()) * 0.5;
    let bu = plant.input_matrix(&x);
    let bnu = plant.exogenous_matrix(&x);
    // Least squares by the (regularised) normal equations: B_u^T B_u c = B_u^T b.
    let gram = bu.transpose() * bu;
    let reg = 1e-12 * (1.0 + gram.trace());
    let gram = gram + nalgebra::SMatrix::<f64, M, M>::identity() * reg;
    let chol = gram.cholesky();
    let mut out = Vec::new();
    for j in 0..P {
        let col: SVector<f64, N> = bnu.column(j).into_owned();
        let norm = col.norm();
        if !(norm > 0.0 && norm.is_finite()) {
            continue;
        }
        let Some(chol) = &chol else {
            out.push((j, 1.0));
            continue;
        };
        let coef = chol.solve(&(bu.transpose() * col));
        let residual = (col - bu * coef).norm() / norm;
        if residual > 1e-6 {
            out.push((j, residual));
        }
    }
    out
}

/// The weight `w_f` of the terminal energy cost (docs/theory.md, "A terminal cost from
/// the contraction rate"): 0 for [`TerminalCost::None`], the given weight, or for
/// [`TerminalCost::Auto`] `w_f = (c_x + c_u kbar^2) / (m_lo beta)`, the bound of the
/// contracting feedback's cost-to-go `sum_{j >= 0} l(x_j, u_j) <= w_f E(x*_0, x_0)`:
/// with `E_j <= (1 - beta)^j E_0` (Theorem pre ctr con), `|x - x*|^2 <= E / m_lo` and
/// `|u - u*| = |int K gamma_s ds| <= kbar sqrt(E / m_lo)`,
/// `l_j <= (c_x + c_u kbar^2) E_j / m_lo` and `sum_j (1 - beta)^j = 1 / beta`.
/// `kbar` is the largest Frobenius norm of `K(x)` over the vertices and the centre of
/// the state box (all `2^N` vertices for `N <= 12`, else the centre and the two
/// opposite corners): the maximum over the box when `K` is affine in `x` (a constant
/// `W` with an affine `L`), an estimate otherwise.
fn terminal_weight<Me, C, const N: usize, const M: usize>(
    settings: &MpcSettings,
    metric: &Me,
    cost: &C,
    x_box: &BoxSet<N>,
    beta: f64,
) -> Result<f64, MpcError>
where
    Me: ContractionMetric<N, M>,
    C: StageCost<N, M>,
{
    match settings.terminal {
        TerminalCost::None => Ok(0.0),
        TerminalCost::Weight(w) => Ok(w),
        TerminalCost::Auto => {
            let Some((c_x, c_u)) = cost.tail_weights() else {
                return Err(MpcError::InvalidSettings {
                    name: "terminal",
                    value: f64::NAN,
                    reason: "terminal = auto needs a stage cost bounded by c_x |x - x*|^2 + c_u |u - u*|^2 (a tracking cost without input energy or price); give a weight instead",
                });
            };
            let m_lo = metric.bounds().m_lo;
            let mut kbar = 0.0f64;
            let (lo, hi) = (x_box.lo(), x_box.hi());
            let mut visit = |x: SVector<f64, N>| -> Result<(), MpcError> {
                kbar = kbar.max(metric.gain(&x)?.norm());
                Ok(())
            };
            visit((lo + hi) * 0.5)?;
            if N <= 12 {
                for corner in 0..(1usize << N) {
                    visit(SVector::from_fn(|r, _| {
                        if corner >> r & 1 == 1 {
                            hi[r]
                        } else {
                            lo[r]
                        }
                    }))?;
                }
            } else {
                visit(*lo)?;
                visit(*hi)?;
            }
            let w = (c_x + c_u * kbar * kbar) / (m_lo * beta);
            if !(w.is_finite() && m_lo > 0.0) {
                return Err(MpcError::InvalidSettings {
                    name: "terminal",
                    value: w,
                    reason: "the automatic terminal weight is not finite (metric lower bound m_lo = 0?); give a weight instead",
                });
            }
            Ok(w)
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::{GeodesicOracle, InputEnergy};
    use ctmpc_geodesic::GeodesicSettings;
    use ctmpc_metric::synthesize_lotka_volterra;
    use ctmpc_model::Forecast;
    use ctmpc_model::LotkaVolterra;
    use nalgebra::vector;

    /// The constraint gradients `S_{i+1}^T dE/dx / r_i` (rollout sensitivities chained with
    /// the geodesic first variation) and the cost gradient (with a terminal energy cost
    /// `w_f E_N`) against central finite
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
        // A terminal energy cost, so that its gradient is checked too.
        mpc.terminal_weight = 2.5;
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
        let x = vector![1.3, 0.8];
        mpc.step(&StepInput::new(0, &x, &forecast, &reference))
            .unwrap();
        // A point that is not the optimum, inside U.
        let (h, n) = (mpc.ws.horizon, mpc.ws.n_vars);
        for i in 0..h {
            mpc.ws.u[i] = vector![0.1 * (i as f64) - 0.12];
        }
        rollout(&mpc.plant, &mpc.ws.u, &mpc.ws.nu, &mut mpc.ws.x);
        mpc.energies(false).unwrap();
        mpc.ws.lambda.iter_mut().for_each(|l| *l = 0.0);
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
                    c[i] = mpc.ws.energy_trial[i] / mpc.ws.energy_bound[i] - 1.0;
                }
                let terminal = mpc.terminal_weight * mpc.ws.energy_trial[h - 1];
                *f = horizon_cost(
                    &mpc.cost,
                    &mpc.ws,
                    &mpc.ws.u_trial,
                    &mpc.ws.x_trial,
                    terminal,
                );
            }
            for i in 0..h {
                let fd = (cp[i] - cm[i]) / (2.0 * eps);
                let an = mpc.ws.constraint_grad[i * n + j];
                assert!(
                    (fd - an).abs() <= 1e-5 * (1.0 + an.abs()),
                    "dc_{i}/du_{j}: fd {fd}, analytic {an}"
                );
            }
            let fd = (fp - fm) / (2.0 * eps);
            let g = mpc.ws.cost_grad[j];
            assert!(
                (fd - g).abs() < 1e-6 * (1.0 + g.abs()),
                "df/du_{j}: fd {fd}, analytic {g}"
            );
        }
    }
}
