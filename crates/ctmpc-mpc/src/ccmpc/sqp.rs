//! The SQP iterations: KKT test, QP subproblem, multipliers, l1-merit line search with a
//! second-order correction.

use std::time::Instant;

use ctmpc_metric::ContractionMetric;
use ctmpc_model::Plant;
use nalgebra::SVector;

use super::workspace::{Kkt, Subproblem};
use super::{horizon_cost, rollout, CcMpc};
use crate::linalg::{dot, norm_inf};
use crate::qp::QpStatus;
use crate::{MpcError, PathOracle, StageCost, Status, StepReport};

impl<Pl, Me, C, O, const N: usize, const M: usize, const P: usize> CcMpc<Pl, Me, C, O, N, M, P>
where
    Pl: Plant<N, M, P>,
    Me: ContractionMetric<N, M>,
    C: StageCost<N, M>,
    O: PathOracle<N, M>,
{
    /// The SQP iterations from the current iterate (whose energies are evaluated):
    ///
    /// ```text
    /// loop: KKT <= tol -> Solved;  iteration cap, time budget -> MaxIterations, TimeBudget
    ///       QP at the iterate -> step p and multipliers (QpFailed if it fails)
    ///       rho = max(rho, penalty_factor max multiplier + penalty_floor)
    ///       backtracking line search on phi = f + rho violation (LineSearchFailed)
    ///       stall_count steps below stall_step of p in a row -> LineSearchFailed
    ///       accept; derivatives at the new iterate (OracleFailed if a geodesic fails)
    /// ```
    pub(super) fn sqp(&mut self, t0: Instant, report: &mut StepReport) -> Status {
        self.ws.state_mult_lo.iter_mut().for_each(|v| *v = 0.0);
        self.ws.state_mult_hi.iter_mut().for_each(|v| *v = 0.0);
        self.ws.input_mult_lo.iter_mut().for_each(|v| *v = 0.0);
        self.ws.input_mult_hi.iter_mut().for_each(|v| *v = 0.0);
        if !self.settings.contraction {
            self.ws.lambda.iter_mut().for_each(|v| *v = 0.0);
        }
        let mut f = match self.derivatives() {
            Ok(f) => f,
            Err(e) => {
                self.cause = Some(e);
                return Status::OracleFailed;
            }
        };
        let sqp = self.settings.sqp;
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
            if self.out_of_time(t0) {
                status = Status::TimeBudget;
                break;
            }
            iter += 1;
            self.build_qp();
            let (qs, qit) = self.ws.qp.solve(&self.settings.qp);
            report.qp_iterations += qit;
            if qs != QpStatus::Solved {
                self.ws.qp_failure = Some((qs, qit));
                status = Status::QpFailed;
                break;
            }
            let multiplier_max = self.take_multipliers();
            rho = rho
                .max(sqp.penalty_factor * multiplier_max + sqp.penalty_floor)
                .max(self.descent_penalty());
            let alpha = match self.line_search(f, rho, t0, report) {
                Search::Accepted(alpha) => alpha,
                Search::Failed => {
                    status = Status::LineSearchFailed;
                    break;
                }
                Search::OutOfTime => {
                    status = Status::TimeBudget;
                    break;
                }
            };
            small_steps = if alpha < sqp.stall_step {
                small_steps + 1
            } else {
                0
            };
            if small_steps >= sqp.stall_count {
                status = Status::LineSearchFailed;
                break;
            }
            self.accept_trial();
            f = match self.derivatives() {
                Ok(f) => f,
                Err(e) => {
                    self.cause = Some(e);
                    status = Status::OracleFailed;
                    break;
                }
            };
        }
        report.iterations = iter;
        status
    }

    /// Why the SQP ended in `status` without a solution (the fallback's cause, allocated
    /// only then): the failed QP's status, and the most violated row at the last iterate
    /// (contraction stage `i`, `E_{i+1} / r_i - 1`; state or input bound, by how much).
    pub(super) fn not_solved(&self, status: Status, report: &StepReport) -> MpcError {
        let ws = &self.ws;
        let mut worst = (0.0f64, String::from("no row violated"));
        let mut consider = |v: f64, what: &dyn Fn() -> String| {
            if v > worst.0 {
                worst = (v, what());
            }
        };
        if self.settings.contraction {
            for i in 0..ws.horizon {
                let c = ws.energy[i] / ws.energy_bound[i] - 1.0;
                consider(c, &|| {
                    format!("contraction row at stage {} (E/r - 1 = {c:.3e})", i + 1)
                });
            }
        }
        if self.settings.state_constraints {
            for (i, xi) in ws.x.iter().enumerate().skip(1) {
                for r in 0..N {
                    let v = (xi[r] - self.x_box.hi()[r]).max(self.x_box.lo()[r] - xi[r]);
                    consider(v, &|| {
                        format!("state bound x{} at stage {i} (outside by {v:.3e})", r + 1)
                    });
                }
            }
        }
        let qp = match ws.qp_failure {
            Some((qs, it)) if status == Status::QpFailed => {
                format!("QP {qs:?} after {it} interior-point iterations; ")
            }
            _ => String::new(),
        };
        MpcError::NotSolved {
            status: status.as_str(),
            iterations: report.iterations,
            detail: format!("{qp}most violated: {}", worst.1),
            kkt: report.kkt_residual,
        }
    }

    /// The QP's multipliers become the SQP's estimates; returns the largest (for the
    /// penalty parameter).
    fn take_multipliers(&mut self) -> f64 {
        let ws = &mut self.ws;
        let h = ws.horizon;
        let mut multiplier_max: f64 = 0.0;
        for i in 0..h {
            ws.lambda[i] = if self.settings.contraction {
                ws.qp.row_multipliers().1[i]
            } else {
                0.0
            };
            multiplier_max = multiplier_max.max(ws.lambda[i]);
        }
        let (y_lo, y_hi) = ws.qp.row_multipliers();
        for idx in 0..h * N {
            ws.state_mult_lo[idx] = y_lo[h + idx];
            ws.state_mult_hi[idx] = y_hi[h + idx];
            multiplier_max = multiplier_max
                .max(ws.state_mult_lo[idx])
                .max(ws.state_mult_hi[idx]);
        }
        let (z_lo, z_hi) = ws.qp.bound_multipliers();
        ws.input_mult_lo.copy_from_slice(z_lo);
        ws.input_mult_hi.copy_from_slice(z_hi);
        multiplier_max
    }

    /// The least penalty that makes the QP step a descent direction of the l1 merit
    /// (Nocedal and Wright, eq. 18.36 without the curvature term): when the step raises
    /// the cost (`grad f^T p > 0`) at an infeasible iterate, `rho >= penalty_factor
    /// grad f^T p / violation`, so that the merit's directional derivative is at most
    /// `-(penalty_factor - 1) grad f^T p < 0`; 0 otherwise. The multipliers alone
    /// (`rho = penalty_factor max multiplier`) price feasibility correctly only at an exact
    /// QP solution: on the LV episode at `N = 40` the interior point's residual duality
    /// gap (with the QP tolerance then, `mu <= 1e-10` over about 130 sides; now `1e-11`,
    /// [`crate::QpSettings::tolerance`]) let the step raise the cost by `6.7e-9` to
    /// remove a violation of `1.1e-8` that the multipliers (`2.3e-4`) priced at `3e-12`;
    /// the merit rose along the step, the line search failed and 4 of 60 steps fell back
    /// (issue 28).
    fn descent_penalty(&self) -> f64 {
        let ws = &self.ws;
        let viol = self.violation(&ws.x, &ws.energy);
        let slope = dot(&ws.cost_grad, ws.qp.p());
        if viol > 0.0 && slope > 0.0 {
            self.settings.sqp.penalty_factor * slope / viol
        } else {
            0.0
        }
    }

    /// Backtracking line search on the l1 merit `phi = f + rho * violation` along the QP
    /// step, with one second-order correction when the full step is rejected (Maratos
    /// effect). Returns the accepted step length (the trial point is in the workspace's
    /// trial storage), [`Search::Failed`] when no step decreases the merit enough, and
    /// [`Search::OutOfTime`] when the time budget runs out between two trial points (so a
    /// step overruns its budget by at most one QP solve and one trial point).
    fn line_search(&mut self, f: f64, rho: f64, t0: Instant, report: &mut StepReport) -> Search {
        let sqp = self.settings.sqp;
        self.ws.qp_step.copy_from_slice(self.ws.qp.p());
        let viol0 = self.violation(&self.ws.x, &self.ws.energy);
        let phi0 = f + rho * viol0;
        let dphi = (dot(&self.ws.cost_grad, &self.ws.qp_step) - rho * viol0).min(0.0);
        let slack = sqp.merit_slack * (1.0 + phi0.abs());
        let armijo = sqp.armijo;
        let mut alpha = 1.0;
        for attempt in 0..=sqp.max_backtracks {
            if self.out_of_time(t0) {
                return Search::OutOfTime;
            }
            let full_ok = self.trial(false, alpha, rho);
            if let Some(phit) = full_ok {
                if phit <= phi0 + armijo * alpha * dphi + slack {
                    return Search::Accepted(alpha);
                }
            }
            if attempt == 0
                && sqp.second_order_correction
                && full_ok.is_some()
                && (self.settings.contraction || self.settings.state_constraints)
            {
                if let Some((phit, qit)) = self.second_order_correction(rho) {
                    report.qp_iterations += qit;
                    if phit <= phi0 + armijo * dphi + slack {
                        return Search::Accepted(alpha);
                    }
                }
            }
            alpha *= sqp.backtrack_factor;
        }
        Search::Failed
    }

    /// Whether the step's time budget (if any) is spent.
    fn out_of_time(&self, t0: Instant) -> bool {
        self.settings
            .time_budget
            .is_some_and(|budget| t0.elapsed().as_secs_f64() > budget)
    }

    /// Make the accepted trial point the iterate.
    fn accept_trial(&mut self) {
        let ws = &mut self.ws;
        std::mem::swap(&mut ws.u, &mut ws.u_trial);
        std::mem::swap(&mut ws.x, &mut ws.x_trial);
        std::mem::swap(&mut ws.energy, &mut ws.energy_trial);
        std::mem::swap(&mut ws.energy_grad, &mut ws.energy_grad_trial);
    }

    /// Scaled constraint values `c_i = E_{i+1} / r_i - 1` and the l1 violation of the
    /// contraction and state-box constraints.
    fn violation(&self, x: &[SVector<f64, N>], e: &[f64]) -> f64 {
        let mut v = 0.0;
        if self.settings.contraction {
            for i in 0..self.ws.horizon {
                v += (e[i] / self.ws.energy_bound[i] - 1.0).max(0.0);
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

    /// The KKT residual at the current iterate with the current multipliers.
    fn kkt(&mut self) -> Kkt {
        let ws = &mut self.ws;
        let (h, n) = (ws.horizon, ws.n_vars);
        ws.stationarity.copy_from_slice(&ws.cost_grad);
        let mut feas: f64 = 0.0;
        let mut comp: f64 = 0.0;
        if self.settings.contraction {
            for i in 0..h {
                let lam = ws.lambda[i];
                if lam != 0.0 {
                    for c in 0..n {
                        ws.stationarity[c] += lam * ws.constraint_grad[i * n + c];
                    }
                }
                feas = feas.max(ws.constraint[i]);
                comp = comp.max((lam * ws.constraint[i]).abs());
            }
        }
        if self.settings.state_constraints {
            for i in 0..h {
                for r in 0..N {
                    let idx = i * N + r;
                    let w = ws.state_mult_hi[idx] - ws.state_mult_lo[idx];
                    if w != 0.0 {
                        let off = ((i + 1) * N + r) * n;
                        for c in 0..n {
                            ws.stationarity[c] += w * ws.sensitivity[off + c];
                        }
                    }
                    let xv = ws.x[i + 1][r];
                    let (lo, hi) = (self.x_box.lo()[r], self.x_box.hi()[r]);
                    feas = feas.max(xv - hi).max(lo - xv);
                    comp = comp
                        .max((ws.state_mult_hi[idx] * (hi - xv)).abs())
                        .max((ws.state_mult_lo[idx] * (xv - lo)).abs());
                }
            }
        }
        for i in 0..h {
            for j in 0..M {
                let c = i * M + j;
                ws.stationarity[c] += ws.input_mult_hi[c] - ws.input_mult_lo[c];
                let (lo, hi) = (self.u_box.lo()[j], self.u_box.hi()[j]);
                let uv = ws.u[i][j];
                feas = feas.max(uv - hi).max(lo - uv);
                comp = comp
                    .max((ws.input_mult_hi[c] * (hi - uv)).abs())
                    .max((ws.input_mult_lo[c] * (uv - lo)).abs());
            }
        }
        Kkt {
            stationarity: norm_inf(&ws.stationarity),
            feasibility: feas.max(0.0),
            complementarity: comp,
        }
    }

    /// Fill the QP subproblem at the current iterate (condensed: Hessian, gradient and
    /// rows in `u`; Riccati: the contraction rows `dE/dx / r_i` on `dx_{i+1}`, the stage
    /// matrices having been set by the derivatives), then the bounds common to both.
    fn build_qp(&mut self) {
        let ws = &mut self.ws;
        let (h, n) = (ws.horizon, ws.n_vars);
        match &mut ws.qp {
            Subproblem::Condensed(qp) => {
                qp.sys.h.copy_from_slice(&ws.hessian);
                qp.sys.g.copy_from_slice(&ws.cost_grad);
                for i in 0..h {
                    qp.sys.a[i * n..(i + 1) * n]
                        .copy_from_slice(&ws.constraint_grad[i * n..(i + 1) * n]);
                    qp.sys.row_len[i] = (i + 1) * M;
                }
                for i in 0..h {
                    for r in 0..N {
                        let row = h + i * N + r;
                        let off = ((i + 1) * N + r) * n;
                        qp.sys.a[row * n..(row + 1) * n]
                            .copy_from_slice(&ws.sensitivity[off..off + n]);
                        qp.sys.row_len[row] = (i + 1) * M;
                    }
                }
            }
            Subproblem::Riccati(qp) => {
                for i in 0..h {
                    qp.sys.row[i] = ws.energy_grad[i] / ws.energy_bound[i];
                }
            }
        }
        let (lo, hi) = ws.qp.bounds_mut();
        for i in 0..h {
            for j in 0..M {
                let c = i * M + j;
                lo[c] = self.u_box.lo()[j] - ws.u[i][j];
                hi[c] = self.u_box.hi()[j] - ws.u[i][j];
            }
        }
        let (rl, ru) = ws.qp.row_bounds_mut();
        for i in 0..h {
            rl[i] = f64::NEG_INFINITY;
            ru[i] = if self.settings.contraction {
                -ws.constraint[i]
            } else {
                f64::INFINITY
            };
        }
        for i in 0..h {
            for r in 0..N {
                let row = h + i * N + r;
                let (lo, hi) = (self.x_box.lo()[r], self.x_box.hi()[r]);
                let xv = ws.x[i + 1][r];
                // Screening: a side of the state box enters the QP only when the
                // prediction is within a quarter of the box width of it (the KKT test and
                // the merit function still see every bound, so a screened bound that is
                // approached enters at the next iteration).
                let margin = self.settings.sqp.state_screen * (hi - lo);
                let use_lo = self.settings.state_constraints && xv - lo <= margin;
                let use_hi = self.settings.state_constraints && hi - xv <= margin;
                rl[row] = if use_lo { lo - xv } else { f64::NEG_INFINITY };
                ru[row] = if use_hi { hi - xv } else { f64::INFINITY };
            }
        }
    }

    /// Evaluate the trial point `u + alpha * step` (or `u + soc` when `soc`): rollout,
    /// energies, merit `f + rho * violation`. `None` when a geodesic solve failed.
    fn trial(&mut self, soc: bool, alpha: f64, rho: f64) -> Option<f64> {
        {
            let ws = &mut self.ws;
            let dir = if soc {
                &ws.correction_step
            } else {
                &ws.qp_step
            };
            for i in 0..ws.horizon {
                for j in 0..M {
                    ws.u_trial[i][j] = (ws.u[i][j] + alpha * dir[i * M + j])
                        .clamp(self.u_box.lo()[j], self.u_box.hi()[j]);
                }
            }
            rollout(&self.plant, &ws.u_trial, &ws.nu, &mut ws.x_trial);
        }
        if let Err(e) = self.energies(true) {
            // A trial point whose prediction left the metric's domain: rejected by the
            // line search; kept as the cause should the solve end in a fallback.
            self.cause = Some(e);
            return None;
        }
        let terminal = self.terminal_weight * self.ws.energy_trial[self.ws.horizon - 1];
        let ft = horizon_cost(
            &self.cost,
            &self.ws,
            &self.ws.u_trial,
            &self.ws.x_trial,
            terminal,
        );
        let phit = ft + rho * self.violation(&self.ws.x_trial, &self.ws.energy_trial);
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
            let (h, n) = (ws.horizon, ws.n_vars);
            let (rl, ru) = ws.qp.row_bounds_mut();
            if self.settings.contraction {
                for i in 0..h {
                    let ct = ws.energy_trial[i] / ws.energy_bound[i] - 1.0;
                    ru[i] = -ct + dot(&ws.constraint_grad[i * n..(i + 1) * n], &ws.qp_step);
                }
            }
            if self.settings.state_constraints {
                for i in 0..h {
                    for r in 0..N {
                        let row = h + i * N + r;
                        let off = ((i + 1) * N + r) * n;
                        let sp = dot(&ws.sensitivity[off..off + n], &ws.qp_step);
                        if rl[row].is_finite() {
                            rl[row] = self.x_box.lo()[r] - ws.x_trial[i + 1][r] + sp;
                        }
                        if ru[row].is_finite() {
                            ru[row] = self.x_box.hi()[r] - ws.x_trial[i + 1][r] + sp;
                        }
                    }
                }
            }
        }
        let (qs, qit) = self.ws.qp.solve(&self.settings.qp);
        if qs != QpStatus::Solved {
            return None;
        }
        let ws = &mut self.ws;
        ws.correction_step.copy_from_slice(ws.qp.p());
        self.trial(true, 1.0, rho).map(|phi| (phi, qit))
    }
}

/// How a line search ended.
#[derive(Debug, Clone, Copy, PartialEq)]
enum Search {
    /// A step of this length was accepted.
    Accepted(f64),
    /// No step decreased the merit enough.
    Failed,
    /// The time budget ran out between two trial points.
    OutOfTime,
}
