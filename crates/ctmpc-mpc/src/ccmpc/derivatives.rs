//! Energies of the predicted states and the derivatives of the horizon problem.

use ctmpc_metric::ContractionMetric;
use ctmpc_model::Plant;
use nalgebra::SVector;

use super::workspace::stage_of;
use super::CcMpc;
use crate::error::in_domain;
use crate::linalg::cholesky_in_place;
use crate::{MpcError, PathOracle, SqpSettings, StageCost};

impl<Pl, Me, C, O, const N: usize, const M: usize, const P: usize> CcMpc<Pl, Me, C, O, N, M, P>
where
    Pl: Plant<N, M, P>,
    Me: ContractionMetric<N, M>,
    C: StageCost<N, M>,
    O: PathOracle<N, M>,
{
    /// Energies `E(x*_{i+1}, x_{i+1})` and their gradients at the predicted states (of the
    /// trial point when `trial`).
    pub(super) fn energies(&mut self, trial: bool) -> Result<(), MpcError> {
        let ws = &mut self.ws;
        let (x, e, q) = if trial {
            (&ws.x_trial, &mut ws.energy_trial, &mut ws.energy_grad_trial)
        } else {
            (&ws.x, &mut ws.energy, &mut ws.energy_grad)
        };
        if !self.settings.contraction {
            // The economic MPC baseline needs no geodesics.
            e.iter_mut().for_each(|v| *v = 0.0);
            q.iter_mut().for_each(|v| *v = SVector::zeros());
            return Ok(());
        }
        for i in 0..ws.horizon {
            in_domain(&self.metric.domain(), "predicted state", i + 1, &x[i + 1])?;
            let v = self.stage[i].energy(&self.metric, &ws.x_ref[i + 1], &x[i + 1], true)?;
            e[i] = v.energy;
            q[i] = v.de_dx;
        }
        Ok(())
    }

    /// Sensitivities, gradients and the Gauss-Newton Hessian at the current iterate;
    /// returns the horizon cost. Four stages: the rollout sensitivities, the cost's
    /// derivatives, the contraction constraints' values, gradients and curvature, and a
    /// shift that makes the Hessian positive definite.
    pub(super) fn derivatives(&mut self) -> Result<f64, MpcError> {
        self.sensitivities();
        let f = self.cost_derivatives() + self.terminal_derivatives()?;
        self.constraint_derivatives()?;
        self.convexify();
        Ok(f)
    }

    /// The Jacobians `A_i, B_i` along the prediction and the rollout sensitivities
    /// `S_{i+1} = dx_{i+1}/du = A_i S_i + B_i E_i` (row-major, `N x N M` per stage; a
    /// stage-`i` row has support on the first `(i + 1) M` inputs).
    fn sensitivities(&mut self) {
        let ws = &mut self.ws;
        let (h, n) = (ws.horizon, ws.n_vars);
        // Jacobians and sensitivities S_{i+1} = A_i S_i + B_i E_i.
        ws.sensitivity[..N * n].iter_mut().for_each(|v| *v = 0.0);
        for i in 0..h {
            let jac = self.plant.jacobians(&ws.x[i], &ws.u[i], &ws.nu[i]);
            ws.jac_a[i] = jac.a;
            ws.jac_bu[i] = jac.b_u;
            let (prev, next) = ws.sensitivity.split_at_mut((i + 1) * N * n);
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
    }

    /// The horizon cost, its gradient `sum_i S_i^T l_x + E_i^T l_u` and its Gauss-Newton
    /// Hessian (the cost's own second derivatives chained through `S_i`), written to the
    /// workspace's `cost_grad` and `hessian`.
    fn cost_derivatives(&mut self) -> f64 {
        let ws = &mut self.ws;
        let (h, n) = (ws.horizon, ws.n_vars);
        // Cost: gradient and Gauss-Newton Hessian.
        ws.cost_grad.iter_mut().for_each(|v| *v = 0.0);
        ws.hessian.iter_mut().for_each(|v| *v = 0.0);
        let mut lifted = ws.qp.lifted();
        let mut f = 0.0;
        for i in 0..=h {
            let stage = stage_of(&ws.x_ref, &ws.u_ff, &ws.theta, ws.theta_width, i);
            let (value, gx, gu, hxx, hxu, huu) = if i < h {
                let d = self.cost.derivatives(&ws.x[i], &ws.u[i], &stage);
                (d.value, d.gx, Some(d.gu), d.hxx, Some(d.hxu), Some(d.huu))
            } else {
                let (v, gx, hxx) = self.cost.terminal_derivatives(&ws.x[i], &stage);
                (v, gx, None, hxx, None, None)
            };
            f += value;
            let off = i * N * n;
            if gx.iter().any(|v| *v != 0.0) {
                for r in 0..N {
                    for c in 0..n {
                        ws.cost_grad[c] += ws.sensitivity[off + r * n + c] * gx[r];
                    }
                }
            }
            if let Some(qp) = lifted.as_deref_mut() {
                // Riccati formulation: the stage matrices as they are (no condensing).
                qp.q_xx[i] = hxx;
                qp.q_x[i] = gx;
                if let (Some(gu), Some(hxu), Some(huu)) = (gu, hxu, huu) {
                    for j in 0..M {
                        ws.cost_grad[i * M + j] += gu[j];
                    }
                    qp.a[i] = ws.jac_a[i];
                    qp.b[i] = ws.jac_bu[i];
                    qp.r_u[i] = gu;
                    qp.s_xu[i] = hxu;
                    qp.r_uu[i] = huu;
                }
                continue;
            }
            if hxx.iter().any(|v| *v != 0.0) {
                for r in 0..N {
                    for s in 0..N {
                        let w = hxx[(r, s)];
                        if w != 0.0 {
                            for a in 0..n {
                                let sa = ws.sensitivity[off + r * n + a] * w;
                                if sa != 0.0 {
                                    for b in 0..n {
                                        ws.hessian[a * n + b] +=
                                            sa * ws.sensitivity[off + s * n + b];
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
                    ws.cost_grad[base + j] += gu[j];
                    for l in 0..M {
                        ws.hessian[(base + j) * n + base + l] += huu[(j, l)];
                    }
                }
                if hxu.iter().any(|v| *v != 0.0) {
                    for a in 0..n {
                        for j in 0..M {
                            let mut s = 0.0;
                            for r in 0..N {
                                s += ws.sensitivity[off + r * n + a] * hxu[(r, j)];
                            }
                            ws.hessian[a * n + base + j] += s;
                            ws.hessian[(base + j) * n + a] += s;
                        }
                    }
                }
            }
        }
        f
    }

    /// The terminal energy cost `V_f = w_f E(x*_{k+N}, x_N)` ([`crate::TerminalCost`]):
    /// its value (returned), its gradient `w_f S_N^T dE/dx` added to `cost_grad`, and its
    /// Gauss-Newton curvature `2 w_f S_N^T M(x_N) S_N` added to the Hessian (on `x_N`
    /// directly in the Riccati formulation). Nothing without a terminal weight.
    fn terminal_derivatives(&mut self) -> Result<f64, MpcError> {
        let w = self.terminal_weight;
        if w == 0.0 {
            return Ok(0.0);
        }
        let ws = &mut self.ws;
        let (h, n) = (ws.horizon, ws.n_vars);
        let g = ws.energy_grad[h - 1] * w;
        let off = h * N * n;
        for r in 0..N {
            for c in 0..n {
                ws.cost_grad[c] += ws.sensitivity[off + r * n + c] * g[r];
            }
        }
        let m = self.metric.m(&ws.x[h])? * (2.0 * w);
        if let Some(qp) = ws.qp.lifted() {
            qp.q_x[h] += g;
            qp.q_xx[h] += m;
        } else {
            for r in 0..N {
                for s in 0..N {
                    let mw = m[(r, s)];
                    for a in 0..n {
                        let sa = ws.sensitivity[off + r * n + a] * mw;
                        if sa != 0.0 {
                            for b in 0..n {
                                ws.hessian[a * n + b] += sa * ws.sensitivity[off + s * n + b];
                            }
                        }
                    }
                }
            }
        }
        Ok(w * ws.energy[h - 1])
    }

    /// The scaled contraction constraints `c_i = E_{i+1}/r_i - 1`, their gradients
    /// `S_{i+1}^T dE/dx / r_i`, and the Gauss-Newton curvature
    /// `lambda_i S^T 2 M(x_{i+1}) S / r_i` added to the Hessian.
    fn constraint_derivatives(&mut self) -> Result<(), MpcError> {
        let ws = &mut self.ws;
        let (h, n) = (ws.horizon, ws.n_vars);
        // Contraction constraints: c_i = E_{i+1}/r_i - 1, grad = S_{i+1}^T q_i / r_i, and
        // the Gauss-Newton curvature lam_i S^T 2 M(x_{i+1}) S / r_i.
        for i in 0..h {
            let r_i = ws.energy_bound[i];
            ws.constraint[i] = if self.settings.contraction {
                ws.energy[i] / r_i - 1.0
            } else {
                -1.0
            };
            let off = (i + 1) * N * n;
            let row = &mut ws.constraint_grad[i * n..(i + 1) * n];
            row.iter_mut().for_each(|v| *v = 0.0);
            for r in 0..N {
                let w = ws.energy_grad[i][r] / r_i;
                for c in 0..n {
                    row[c] += ws.sensitivity[off + r * n + c] * w;
                }
            }
            let lam = ws.lambda[i];
            if self.settings.contraction && lam > 0.0 {
                let m = self.metric.m(&ws.x[i + 1])?;
                let scale = 2.0 * lam / r_i;
                if let Some(qp) = ws.qp.lifted() {
                    // Riccati formulation: the curvature sits on x_{i+1} directly.
                    qp.q_xx[i + 1] += m * scale;
                    continue;
                }
                for r in 0..N {
                    for s in 0..N {
                        let w = m[(r, s)] * scale;
                        for a in 0..n {
                            let sa = ws.sensitivity[off + r * n + a] * w;
                            if sa != 0.0 {
                                for b in 0..n {
                                    ws.hessian[a * n + b] += sa * ws.sensitivity[off + s * n + b];
                                }
                            }
                        }
                    }
                }
            }
        }
        Ok(())
    }

    /// Positive definiteness (nonconvex economic costs): shift the diagonal until a
    /// Cholesky factor exists (`sqp.hessian_shift`, growing by `sqp.hessian_shift_growth`).
    fn convexify(&mut self) {
        let ws = &mut self.ws;
        let n = ws.n_vars;
        if let Some(qp) = ws.qp.lifted() {
            // Riccati formulation: the same policy, with the positive definiteness of the
            // condensed Hessian decided by the pivots of its Riccati recursion.
            let diag_max = qp.hessian_diag_max();
            let shift = shift_until(&self.settings.sqp, diag_max, |shift| {
                qp.factor_hessian(shift)
            });
            if shift > 0.0 {
                for r in qp.r_uu.iter_mut() {
                    for j in 0..M {
                        r[(j, j)] += shift;
                    }
                }
            }
            return;
        }
        let diag_max = (0..n).fold(0.0f64, |m, j| m.max(ws.hessian[j * n + j].abs()));
        let (hessian, factor) = (&ws.hessian, &mut ws.hessian_factor);
        let shift = shift_until(&self.settings.sqp, diag_max, |shift| {
            factor.copy_from_slice(hessian);
            for j in 0..n {
                factor[j * n + j] += shift;
            }
            cholesky_in_place(factor, n)
        });
        if shift > 0.0 {
            for j in 0..n {
                ws.hessian[j * n + j] += shift;
            }
        }
    }
}

/// The convexifying shift of the SQP's Hessian: 0 if `factors(0)` succeeds, else
/// `sqp.hessian_shift (1 + diag_max)` growing by `sqp.hessian_shift_growth` until
/// `factors(shift)` succeeds or `sqp.max_hessian_shifts` are tried (the last one tried is
/// returned). One policy for both QP formulations; `factors` says whether the Hessian plus
/// `shift I` is positive definite.
fn shift_until(sqp: &SqpSettings, diag_max: f64, mut factors: impl FnMut(f64) -> bool) -> f64 {
    let mut shift = 0.0;
    for _ in 0..sqp.max_hessian_shifts {
        if factors(shift) {
            break;
        }
        shift = if shift == 0.0 {
            sqp.hessian_shift * (1.0 + diag_max)
        } else {
            shift * sqp.hessian_shift_growth
        };
    }
    shift
}
