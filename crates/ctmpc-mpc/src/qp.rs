//! Primal-dual interior-point solvers (Mehrotra predictor-corrector) for the convex QP
//! subproblems of the SQP method, in the condensed form
//!
//! ```text
//! min_p  1/2 p^T H p + g^T p
//! s.t.   lo <= p <= hi            (bounds; a side may be infinite)
//!        rl <= A p <= ru          (rows;   a side may be infinite)
//! ```
//!
//! Two formulations of the same QP ([`QpFormulation`], `QpSettings::formulation`), run
//! by the same iteration (below) with the same row scaling, starting point and stopping
//! tests, so that their iterates agree up to round-off:
//!
//! - [`DenseQp`], condensed: `p = du` in `R^{N_h M}`, `H` and the rows `A` formed through
//!   the rollout sensitivities `S_{i+1} = dx_{i+1}/du`, the Newton matrix factorised by a
//!   dense Cholesky, `O((N_h M)^3)` per iteration.
//! - [`riccati::RiccatiQp`], lifted: the stage data `Q_i, S_i, R_i, A_i, B_i` as they are
//!   (the condensed `H`, `A` are never formed); the barrier terms are folded into the
//!   stage matrices and the Newton system is solved by a Riccati recursion, `O(N_h (N +
//!   M)^3)` per iteration on fixed-size matrices. The default.
//!
//! Why hand-written solvers and not clarabel: the subproblems have `N_h M` variables (5
//! for the paper's example) and a few dozen rows. A clarabel solve builds sparse CSC data,
//! a KKT symbolic factorisation and its own workspace on every call (allocation), while
//! these interior points work on workspaces allocated once: microseconds per QP and no
//! heap traffic. Interior point (rather than active set) because it is robust to the
//! degenerate and nearly parallel constraint rows the linearised state box and
//! contraction constraints produce.
//!
//! Why the dense solver first, and why the Riccati one now: at the paper's size the dense
//! factor of a `5 x 5` matrix is as cheap as anything, but the condensed cost grows like
//! `(N_h M)^3`: on the quadruple tank (`N = 4`, `M = 2`) at `N_h = 40` the condensed QP,
//! its Cholesky factors and the forming of `H` were 54% of a 18.6 ms step, and the step
//! time grew 22-fold from `N_h = 10` to 40. With the Riccati QP the step grows about
//! linearly (3-4x from `N_h = 10` to 40, the geodesic solves and the `O(N_h^2)`
//! sensitivities of the SQP's gradients included) and is as fast as the condensed one at
//! `N_h M = 5` (`docs/design.md`, "The hot path", has the figures).
//!
//! Pseudocode (one iteration):
//! ```text
//! r_d = H p + g + (z_hi - z_lo) + A^T (y_hi - y_lo)      dual residual
//! r_p = slack equations, mu = s^T z / #sides
//! K   = H + diag(z/s) + A^T diag(y/t) A ;  factor K (dense Cholesky, or the Riccati
//!       recursion of the lifted form: a pivot that is not positive definite is a K
//!       that is not, and is retried with a growing diagonal shift as the Cholesky is)
//! predictor: (dp, ds, dz) with complementarity target 0;   sigma = (mu_aff / mu)^3
//! corrector: complementarity target sigma mu - ds_aff dz_aff (same factor)
//! step alpha = min(1, 0.99 * step to the boundary), common for primal and dual
//! ```
//! Rows are scaled to unit Euclidean norm before the solve; multipliers are returned in
//! the caller's scaling.

use crate::linalg::{cholesky_in_place, cholesky_solve_in_place, norm_inf};
use serde::{Deserialize, Serialize};

use crate::MpcError;

pub(crate) mod riccati;

/// The outcome of one QP solve.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(crate) enum QpStatus {
    /// Converged to the tolerance.
    Solved,
    /// Ran out of iterations (often a sign of an infeasible QP).
    MaxIterations,
    /// The Newton matrix could not be factorised or a number became non-finite.
    NumericalFailure,
}

/// Problem data, solution and scratch of the dense QP, allocated once for `n`
/// variables and `m` rows.
#[derive(Debug, Clone)]
pub(crate) struct DenseQp {
    pub n: usize,
    pub m: usize,
    /// Hessian, `n x n` row-major (must be positive semidefinite; positive definite on
    /// the null space of the active constraints).
    pub h: Vec<f64>,
    /// Linear term, `n`.
    pub g: Vec<f64>,
    /// Bounds on `p`, `n` each (infinite sides are ignored).
    pub lo: Vec<f64>,
    /// See `lo`.
    pub hi: Vec<f64>,
    /// Rows, `m x n` row-major (compacted and scaled in place by [`DenseQp::solve`]:
    /// refill before the next solve).
    pub a: Vec<f64>,
    /// Row bounds, `m` each (infinite sides are ignored; scaled in place).
    pub rl: Vec<f64>,
    /// See `rl`.
    pub ru: Vec<f64>,
    /// Row `r` is zero beyond its first `row_len[r]` entries (the rollout structure:
    /// a stage-`i` row depends on the first `i M` inputs only); `n` by default.
    pub row_len: Vec<usize>,
    // Rows with a finite side, compacted to the front: count and original indices.
    m_active: usize,
    perm: Vec<usize>,
    /// Primal solution.
    pub p: Vec<f64>,
    /// Multipliers of the lower / upper bounds (nonnegative).
    pub z_lo: Vec<f64>,
    /// See `z_lo`.
    pub z_hi: Vec<f64>,
    /// Multipliers of the lower / upper row bounds (nonnegative, caller's scaling).
    pub y_lo: Vec<f64>,
    /// See `y_lo`.
    pub y_hi: Vec<f64>,
    // Slacks.
    s_lo: Vec<f64>,
    s_hi: Vec<f64>,
    t_lo: Vec<f64>,
    t_hi: Vec<f64>,
    // Residuals.
    rd: Vec<f64>,
    rb_lo: Vec<f64>,
    rb_hi: Vec<f64>,
    rr_lo: Vec<f64>,
    rr_hi: Vec<f64>,
    // Complementarity right-hand sides.
    rc_blo: Vec<f64>,
    rc_bhi: Vec<f64>,
    rc_rlo: Vec<f64>,
    rc_rhi: Vec<f64>,
    // Directions.
    dp: Vec<f64>,
    ds_lo: Vec<f64>,
    ds_hi: Vec<f64>,
    dz_lo: Vec<f64>,
    dz_hi: Vec<f64>,
    dt_lo: Vec<f64>,
    dt_hi: Vec<f64>,
    dy_lo: Vec<f64>,
    dy_hi: Vec<f64>,
    // Row scratch: A p, A dp, row scale, row weights and right-hand sides.
    av: Vec<f64>,
    adv: Vec<f64>,
    row_scale: Vec<f64>,
    dr: Vec<f64>,
    br: Vec<f64>,
    // Newton matrix (factored in place) and its unfactored copy.
    k: Vec<f64>,
    k0: Vec<f64>,
}

/// Settings of the interior-point QP solvers of the SQP subproblems: plain data,
/// `Default` = the values the controller has always used, checked by
/// [`QpSettings::validate`] (through [`crate::MpcSettings::validate`]).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct QpSettings {
    /// Tolerance on the primal residual and the complementarity `mu`; the dual residual
    /// is tested against `dual_tolerance_factor * tolerance` relative to the gradient's
    /// scale. Default `1e-10`.
    pub tolerance: f64,
    /// Interior-point iteration cap. Default 60.
    pub max_iterations: usize,
    /// Factor on `tolerance` for the (relative) dual residual. Default 10.
    pub dual_tolerance_factor: f64,
    /// Floor on the centring target `sigma mu`, as a fraction of `tolerance`: driving `mu`
    /// far below the tolerance only makes the Newton matrix ill-conditioned. Default 0.01.
    pub centring_floor: f64,
    /// Fraction of the step to the boundary of the positive orthant taken. Default 0.99.
    pub step_to_boundary: f64,
    /// A solve that stalls is accepted when every residual meets
    /// `acceptable_factor * tolerance`. Default 100.
    pub acceptable_factor: f64,
    /// Diagonal regularisation of the Newton matrix (for a merely semidefinite Hessian),
    /// and the first shift (relative to its largest diagonal) when it is numerically
    /// indefinite. Default `1e-12`.
    pub regularisation: f64,
    /// How the subproblem is formulated and factorised: condensed (dense in `N_h M`
    /// inputs) or lifted with a Riccati recursion (linear in the horizon); both solve the
    /// same QP by the same iteration. Default [`QpFormulation::Riccati`].
    pub formulation: QpFormulation,
}

/// The formulation of the SQP's QP subproblem: the same QP and the same interior-point
/// iteration either way (iterates equal up to round-off), only the linear algebra
/// differs (the crate documentation, "Algorithm", says why two).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum QpFormulation {
    /// Condensed in the `N_h M` inputs: the Hessian `H = S^T Q S + ...` is formed through
    /// the rollout sensitivities `S` (`O(N_h^3)` per SQP iteration) and the Newton matrix
    /// is factorised densely, `O((N_h M)^3)` per interior-point iteration.
    Condensed,
    /// Lifted in `(dx_i, du_i)` with the linearised dynamics as equality constraints; each
    /// interior-point iteration factorises the Newton system by a Riccati recursion,
    /// `O(N_h (N + M)^3)`, on fixed-size stage matrices. The default: as fast as the
    /// condensed QP at the paper's `N_h M = 5` and faster beyond (a step of the CCMPC on
    /// the quadruple tank 1.6-1.7x faster at `N_h = 10`, 8x at `N_h = 40`).
    #[default]
    Riccati,
}

impl Default for QpSettings {
    fn default() -> Self {
        Self {
            tolerance: 1e-10,
            max_iterations: 60,
            dual_tolerance_factor: 10.0,
            centring_floor: 0.01,
            step_to_boundary: 0.99,
            acceptable_factor: 100.0,
            regularisation: 1e-12,
            formulation: QpFormulation::Riccati,
        }
    }
}

impl QpSettings {
    /// Check the settings.
    ///
    /// # Errors
    /// [`MpcError::InvalidSettings`] naming the first bad field (`qp.` prefix).
    pub fn validate(&self) -> Result<(), MpcError> {
        let positive = [
            ("qp.tolerance", self.tolerance),
            ("qp.dual_tolerance_factor", self.dual_tolerance_factor),
            ("qp.acceptable_factor", self.acceptable_factor),
        ];
        for (name, value) in positive {
            if !(value > 0.0 && value.is_finite()) {
                return Err(MpcError::InvalidSettings {
                    name,
                    value,
                    reason: "must be finite and positive",
                });
            }
        }
        if self.max_iterations == 0 {
            return Err(MpcError::InvalidSettings {
                name: "qp.max_iterations",
                value: 0.0,
                reason: "must be at least 1",
            });
        }
        if !(self.centring_floor >= 0.0 && self.centring_floor <= 1.0) {
            return Err(MpcError::InvalidSettings {
                name: "qp.centring_floor",
                value: self.centring_floor,
                reason: "must lie in [0, 1]",
            });
        }
        if !(self.step_to_boundary > 0.0 && self.step_to_boundary < 1.0) {
            return Err(MpcError::InvalidSettings {
                name: "qp.step_to_boundary",
                value: self.step_to_boundary,
                reason: "must lie in (0, 1)",
            });
        }
        if !(self.regularisation >= 0.0 && self.regularisation < 1e-3) {
            return Err(MpcError::InvalidSettings {
                name: "qp.regularisation",
                value: self.regularisation,
                reason: "must lie in [0, 1e-3)",
            });
        }
        Ok(())
    }
}

impl DenseQp {
    /// A workspace for `n` variables and `m` rows (the only allocation).
    pub fn new(n: usize, m: usize) -> Self {
        let vn = || vec![0.0; n];
        let vm = || vec![0.0; m];
        Self {
            n,
            m,
            h: vec![0.0; n * n],
            g: vn(),
            lo: vec![f64::NEG_INFINITY; n],
            hi: vec![f64::INFINITY; n],
            a: vec![0.0; m * n],
            rl: vec![f64::NEG_INFINITY; m],
            ru: vec![f64::INFINITY; m],
            row_len: vec![n; m],
            m_active: m,
            perm: (0..m).collect(),
            p: vn(),
            z_lo: vn(),
            z_hi: vn(),
            y_lo: vm(),
            y_hi: vm(),
            s_lo: vn(),
            s_hi: vn(),
            t_lo: vm(),
            t_hi: vm(),
            rd: vn(),
            rb_lo: vn(),
            rb_hi: vn(),
            rr_lo: vm(),
            rr_hi: vm(),
            rc_blo: vn(),
            rc_bhi: vn(),
            rc_rlo: vm(),
            rc_rhi: vm(),
            dp: vn(),
            ds_lo: vn(),
            ds_hi: vn(),
            dz_lo: vn(),
            dz_hi: vn(),
            dt_lo: vm(),
            dt_hi: vm(),
            dy_lo: vm(),
            dy_hi: vm(),
            av: vm(),
            adv: vm(),
            row_scale: vm(),
            dr: vm(),
            br: vm(),
            k: vec![0.0; n * n],
            k0: vec![0.0; n * n],
        }
    }

    /// Solve the QP held in the data fields; returns the status and the iteration count.
    /// The solution is in `p`, the multipliers in `z_lo, z_hi, y_lo, y_hi`.
    pub fn solve(&mut self, settings: &QpSettings) -> (QpStatus, usize) {
        let n = self.n;
        // Compact the rows with a finite side to the front (screened rows cost nothing).
        let mut m = 0;
        for r in 0..self.m {
            if self.rl[r].is_finite() || self.ru[r].is_finite() {
                if m != r {
                    self.a.copy_within(r * n..(r + 1) * n, m * n);
                    self.rl[m] = self.rl[r];
                    self.ru[m] = self.ru[r];
                    self.row_len[m] = self.row_len[r];
                }
                self.perm[m] = r;
                m += 1;
            }
        }
        self.m_active = m;
        // Row scaling to unit norm; zero rows are dropped (or flag infeasibility).
        for r in 0..m {
            let row = &mut self.a[r * n..(r + 1) * n];
            let nrm = row.iter().map(|v| v * v).sum::<f64>().sqrt();
            if !nrm.is_finite() {
                return (QpStatus::NumericalFailure, 0);
            }
            if nrm < 1e-300 {
                if self.rl[r] > 0.0 || self.ru[r] < 0.0 {
                    return (QpStatus::MaxIterations, 0);
                }
                self.rl[r] = f64::NEG_INFINITY;
                self.ru[r] = f64::INFINITY;
                self.row_scale[r] = 1.0;
                continue;
            }
            let sc = 1.0 / nrm;
            row.iter_mut().for_each(|v| *v *= sc);
            self.rl[r] *= sc;
            self.ru[r] *= sc;
            self.row_scale[r] = sc;
        }
        let g_scale = 1.0 + norm_inf(&self.g);
        // Initial point: p inside the bounds, slacks at least one, multipliers one.
        let mut sides = 0usize;
        for j in 0..n {
            let (lo, hi) = (self.lo[j], self.hi[j]);
            self.p[j] = if lo.is_finite() && hi.is_finite() {
                0.0f64.clamp(lo.min(hi), hi.max(lo))
            } else {
                0.0
            };
            init_side(
                lo.is_finite(),
                self.p[j] - lo,
                &mut self.s_lo[j],
                &mut self.z_lo[j],
                &mut sides,
            );
            init_side(
                hi.is_finite(),
                hi - self.p[j],
                &mut self.s_hi[j],
                &mut self.z_hi[j],
                &mut sides,
            );
        }
        matvec(&self.a, n, m, &self.row_len, &self.p, &mut self.av);
        for r in 0..m {
            let v = self.av[r];
            init_side(
                self.rl[r].is_finite(),
                v - self.rl[r],
                &mut self.t_lo[r],
                &mut self.y_lo[r],
                &mut sides,
            );
            init_side(
                self.ru[r].is_finite(),
                self.ru[r] - v,
                &mut self.t_hi[r],
                &mut self.y_hi[r],
                &mut sides,
            );
        }
        let sides_f = sides.max(1) as f64;
        let mut status = QpStatus::MaxIterations;
        let mut iter = 0;
        let mut last = (f64::INFINITY, f64::INFINITY, f64::INFINITY);
        while iter < settings.max_iterations {
            // Residuals; the dual tolerance is relative to the largest term of the
            // stationarity sum (round-off in H p and A^T y bounds what is attainable).
            matvec(&self.a, n, m, &self.row_len, &self.p, &mut self.av);
            let mut term_max: f64 = 0.0;
            for i in 0..n {
                let zi = self.z_hi[i] - self.z_lo[i];
                let mut hp = 0.0;
                for j in 0..n {
                    hp += self.h[i * n + j] * self.p[j];
                }
                self.rd[i] = self.g[i] + zi + hp;
                term_max = term_max.max(hp.abs()).max(zi.abs());
            }
            for r in 0..m {
                let w = self.y_hi[r] - self.y_lo[r];
                if w != 0.0 {
                    for i in 0..self.row_len[r].min(n) {
                        let t = self.a[r * n + i] * w;
                        self.rd[i] += t;
                        term_max = term_max.max(t.abs());
                    }
                }
            }
            let mut prim: f64 = 0.0;
            let mut comp = 0.0;
            for j in 0..n {
                self.rb_lo[j] = side_residual(
                    self.lo[j].is_finite(),
                    self.p[j] - self.lo[j] - self.s_lo[j],
                );
                self.rb_hi[j] = side_residual(
                    self.hi[j].is_finite(),
                    self.hi[j] - self.p[j] - self.s_hi[j],
                );
                prim = prim.max(self.rb_lo[j].abs()).max(self.rb_hi[j].abs());
                comp += self.s_lo[j] * self.z_lo[j] + self.s_hi[j] * self.z_hi[j];
            }
            for r in 0..m {
                let v = self.av[r];
                self.rr_lo[r] =
                    side_residual(self.rl[r].is_finite(), v - self.rl[r] - self.t_lo[r]);
                self.rr_hi[r] =
                    side_residual(self.ru[r].is_finite(), self.ru[r] - v - self.t_hi[r]);
                prim = prim.max(self.rr_lo[r].abs()).max(self.rr_hi[r].abs());
                comp += self.t_lo[r] * self.y_lo[r] + self.t_hi[r] * self.y_hi[r];
            }
            let mu = comp / sides_f;
            let dual = norm_inf(&self.rd);
            if !(mu.is_finite() && dual.is_finite() && prim.is_finite()) {
                status = QpStatus::NumericalFailure;
                break;
            }
            let d_scale = g_scale.max(1.0 + term_max);
            if dual <= settings.dual_tolerance_factor * settings.tolerance * d_scale
                && prim <= settings.tolerance
                && mu <= settings.tolerance
            {
                status = QpStatus::Solved;
                break;
            }
            last = (dual / d_scale, prim, mu);
            iter += 1;
            // Newton matrix K = H + diag(Db) + A^T diag(Dr) A.
            self.k.copy_from_slice(&self.h);
            for j in 0..n {
                self.k[j * n + j] += self.z_lo[j] / self.s_lo[j] + self.z_hi[j] / self.s_hi[j];
            }
            for r in 0..m {
                self.dr[r] = self.y_lo[r] / self.t_lo[r] + self.y_hi[r] / self.t_hi[r];
                let d = self.dr[r];
                if d != 0.0 {
                    let row = &self.a[r * n..(r + 1) * n];
                    for i in 0..self.row_len[r].min(n) {
                        let ai = row[i] * d;
                        if ai != 0.0 {
                            for j in 0..=i {
                                self.k[i * n + j] += ai * row[j];
                            }
                        }
                    }
                }
            }
            for i in 0..n {
                for j in 0..i {
                    self.k[j * n + i] = self.k[i * n + j];
                }
                // Tiny regularisation for a merely semidefinite H.
                self.k[i * n + i] += settings.regularisation;
            }
            // Factor; on a numerically indefinite K (huge barrier weights late in the
            // solve) retry with a growing diagonal shift.
            self.k0.copy_from_slice(&self.k);
            let mut factored = cholesky_in_place(&mut self.k, n);
            let diag_max = (0..n).fold(0.0f64, |m, j| m.max(self.k0[j * n + j].abs()));
            let mut shift = settings.regularisation * (1.0 + diag_max);
            for _ in 0..4 {
                if factored {
                    break;
                }
                self.k.copy_from_slice(&self.k0);
                for j in 0..n {
                    self.k[j * n + j] += shift;
                }
                factored = cholesky_in_place(&mut self.k, n);
                shift *= 100.0;
            }
            if !factored {
                status = QpStatus::NumericalFailure;
                break;
            }
            // Predictor.
            for j in 0..n {
                self.rc_blo[j] = self.s_lo[j] * self.z_lo[j];
                self.rc_bhi[j] = self.s_hi[j] * self.z_hi[j];
            }
            for r in 0..m {
                self.rc_rlo[r] = self.t_lo[r] * self.y_lo[r];
                self.rc_rhi[r] = self.t_hi[r] * self.y_hi[r];
            }
            self.direction();
            let alpha_aff = self.max_step();
            let mut comp_aff = 0.0;
            for j in 0..n {
                comp_aff += (self.s_lo[j] + alpha_aff * self.ds_lo[j])
                    * (self.z_lo[j] + alpha_aff * self.dz_lo[j]);
                comp_aff += (self.s_hi[j] + alpha_aff * self.ds_hi[j])
                    * (self.z_hi[j] + alpha_aff * self.dz_hi[j]);
            }
            for r in 0..m {
                comp_aff += (self.t_lo[r] + alpha_aff * self.dt_lo[r])
                    * (self.y_lo[r] + alpha_aff * self.dy_lo[r]);
                comp_aff += (self.t_hi[r] + alpha_aff * self.dt_hi[r])
                    * (self.y_hi[r] + alpha_aff * self.dy_hi[r]);
            }
            let mu_aff = (comp_aff / sides_f).max(0.0);
            let sigma = (mu_aff / mu).powi(3).clamp(0.0, 1.0);
            // Floor on the centring target: driving mu far below the tolerance only makes
            // K ill-conditioned (barrier weights ~ 1/mu) and stalls the dual residual.
            let target = (sigma * mu).max(settings.centring_floor * settings.tolerance);
            // Corrector: rc = s z + ds_aff dz_aff - sigma mu (on active sides only).
            for j in 0..n {
                self.rc_blo[j] = corrector(
                    self.lo[j].is_finite(),
                    self.s_lo[j] * self.z_lo[j] + self.ds_lo[j] * self.dz_lo[j] - target,
                );
                self.rc_bhi[j] = corrector(
                    self.hi[j].is_finite(),
                    self.s_hi[j] * self.z_hi[j] + self.ds_hi[j] * self.dz_hi[j] - target,
                );
            }
            for r in 0..m {
                self.rc_rlo[r] = corrector(
                    self.rl[r].is_finite(),
                    self.t_lo[r] * self.y_lo[r] + self.dt_lo[r] * self.dy_lo[r] - target,
                );
                self.rc_rhi[r] = corrector(
                    self.ru[r].is_finite(),
                    self.t_hi[r] * self.y_hi[r] + self.dt_hi[r] * self.dy_hi[r] - target,
                );
            }
            self.direction();
            let alpha = (settings.step_to_boundary * self.max_step()).min(1.0);
            for j in 0..n {
                self.p[j] += alpha * self.dp[j];
                if self.lo[j].is_finite() {
                    self.s_lo[j] += alpha * self.ds_lo[j];
                    self.z_lo[j] += alpha * self.dz_lo[j];
                }
                if self.hi[j].is_finite() {
                    self.s_hi[j] += alpha * self.ds_hi[j];
                    self.z_hi[j] += alpha * self.dz_hi[j];
                }
            }
            for r in 0..m {
                if self.rl[r].is_finite() {
                    self.t_lo[r] += alpha * self.dt_lo[r];
                    self.y_lo[r] += alpha * self.dy_lo[r];
                }
                if self.ru[r].is_finite() {
                    self.t_hi[r] += alpha * self.dt_hi[r];
                    self.y_hi[r] += alpha * self.dy_hi[r];
                }
            }
        }
        // Stalled at round-off level (ill-conditioned K near the solution): accept an
        // iterate that meets a 100x looser tolerance.
        if status != QpStatus::Solved {
            let loose = settings.acceptable_factor * settings.tolerance;
            if last.0 <= loose && last.1 <= loose && last.2 <= loose {
                status = QpStatus::Solved;
            }
        }
        // Multipliers back to the caller's row scaling and row order.
        for r in 0..m {
            self.dr[r] = self.y_lo[r] * self.row_scale[r];
            self.br[r] = self.y_hi[r] * self.row_scale[r];
        }
        self.y_lo.iter_mut().for_each(|v| *v = 0.0);
        self.y_hi.iter_mut().for_each(|v| *v = 0.0);
        for i in 0..m {
            let r = self.perm[i];
            self.y_lo[r] = self.dr[i];
            self.y_hi[r] = self.br[i];
        }
        (status, iter)
    }

    /// The Newton direction for the current complementarity right-hand sides
    /// (`rc_*`), with the factor of `K` in `self.k`.
    fn direction(&mut self) {
        let (n, m) = (self.n, self.m_active);
        // rhs = -r_d - b_bounds - A^T b_rows.
        for j in 0..n {
            let mut b = 0.0;
            if self.lo[j].is_finite() {
                b += (self.rc_blo[j] + self.z_lo[j] * self.rb_lo[j]) / self.s_lo[j];
            }
            if self.hi[j].is_finite() {
                b -= (self.rc_bhi[j] + self.z_hi[j] * self.rb_hi[j]) / self.s_hi[j];
            }
            self.dp[j] = -self.rd[j] - b;
        }
        for r in 0..m {
            let mut b = 0.0;
            if self.rl[r].is_finite() {
                b += (self.rc_rlo[r] + self.y_lo[r] * self.rr_lo[r]) / self.t_lo[r];
            }
            if self.ru[r].is_finite() {
                b -= (self.rc_rhi[r] + self.y_hi[r] * self.rr_hi[r]) / self.t_hi[r];
            }
            self.br[r] = b;
            if b != 0.0 {
                for i in 0..self.row_len[r].min(n) {
                    self.dp[i] -= self.a[r * n + i] * b;
                }
            }
        }
        cholesky_solve_in_place(&self.k, n, &mut self.dp);
        for j in 0..n {
            if self.lo[j].is_finite() {
                self.ds_lo[j] = self.dp[j] + self.rb_lo[j];
                self.dz_lo[j] = -(self.rc_blo[j] + self.z_lo[j] * self.ds_lo[j]) / self.s_lo[j];
            } else {
                self.ds_lo[j] = 0.0;
                self.dz_lo[j] = 0.0;
            }
            if self.hi[j].is_finite() {
                self.ds_hi[j] = self.rb_hi[j] - self.dp[j];
                self.dz_hi[j] = -(self.rc_bhi[j] + self.z_hi[j] * self.ds_hi[j]) / self.s_hi[j];
            } else {
                self.ds_hi[j] = 0.0;
                self.dz_hi[j] = 0.0;
            }
        }
        matvec(&self.a, n, m, &self.row_len, &self.dp, &mut self.adv);
        for r in 0..m {
            if self.rl[r].is_finite() {
                self.dt_lo[r] = self.adv[r] + self.rr_lo[r];
                self.dy_lo[r] = -(self.rc_rlo[r] + self.y_lo[r] * self.dt_lo[r]) / self.t_lo[r];
            } else {
                self.dt_lo[r] = 0.0;
                self.dy_lo[r] = 0.0;
            }
            if self.ru[r].is_finite() {
                self.dt_hi[r] = self.rr_hi[r] - self.adv[r];
                self.dy_hi[r] = -(self.rc_rhi[r] + self.y_hi[r] * self.dt_hi[r]) / self.t_hi[r];
            } else {
                self.dt_hi[r] = 0.0;
                self.dy_hi[r] = 0.0;
            }
        }
    }

    /// The largest `alpha <= 1` keeping every slack and multiplier nonnegative.
    fn max_step(&self) -> f64 {
        let mut alpha: f64 = 1.0;
        let mut limit = |v: f64, dv: f64| {
            if dv < 0.0 {
                alpha = alpha.min(-v / dv);
            }
        };
        for j in 0..self.n {
            limit(self.s_lo[j], self.ds_lo[j]);
            limit(self.z_lo[j], self.dz_lo[j]);
            limit(self.s_hi[j], self.ds_hi[j]);
            limit(self.z_hi[j], self.dz_hi[j]);
        }
        for r in 0..self.m_active {
            limit(self.t_lo[r], self.dt_lo[r]);
            limit(self.y_lo[r], self.dy_lo[r]);
            limit(self.t_hi[r], self.dt_hi[r]);
            limit(self.y_hi[r], self.dy_hi[r]);
        }
        alpha.max(0.0)
    }
}

/// Initial slack/multiplier of one side: active sides get `s = max(slack, 1)`, `z = 1`;
/// inactive sides `s = 1`, `z = 0` (and never move).
fn init_side(active: bool, slack: f64, s: &mut f64, z: &mut f64, sides: &mut usize) {
    if active {
        *s = slack.max(1.0);
        *z = 1.0;
        *sides += 1;
    } else {
        *s = 1.0;
        *z = 0.0;
    }
}

fn side_residual(active: bool, r: f64) -> f64 {
    if active {
        r
    } else {
        0.0
    }
}

fn corrector(active: bool, rc: f64) -> f64 {
    if active {
        rc
    } else {
        0.0
    }
}

/// `out = A v` for the `m x n` row-major `A`.
fn matvec(a: &[f64], n: usize, m: usize, len: &[usize], v: &[f64], out: &mut [f64]) {
    for r in 0..m {
        let l = len[r].min(n);
        out[r] = crate::linalg::dot(&a[r * n..r * n + l], &v[..l]);
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// min (p0 + 1)^2 + (p1 - 2)^2 s.t. p0 + p1 <= 1, p >= 0: solution (0, 1) with
    /// multipliers y = 2 (row), z0 = 4 (bound), strictly complementary.
    #[test]
    fn small_qp_against_closed_form() {
        let mut qp = DenseQp::new(2, 1);
        qp.h.copy_from_slice(&[2.0, 0.0, 0.0, 2.0]);
        qp.g.copy_from_slice(&[2.0, -4.0]);
        qp.lo.copy_from_slice(&[0.0, 0.0]);
        qp.a.copy_from_slice(&[1.0, 1.0]);
        qp.ru[0] = 1.0;
        let (status, _) = qp.solve(&QpSettings::default());
        assert_eq!(status, QpStatus::Solved);
        assert!(qp.p[0].abs() < 1e-8, "{:?}", qp.p);
        assert!((qp.p[1] - 1.0).abs() < 1e-8);
        assert!((qp.y_hi[0] - 2.0).abs() < 1e-7, "{}", qp.y_hi[0]);
        assert!((qp.z_lo[0] - 4.0).abs() < 1e-7);
        assert!(qp.z_lo[1].abs() < 1e-7);
    }

    /// A degenerate QP (active bound with zero multiplier) still converges.
    #[test]
    fn degenerate_qp_converges() {
        let mut qp = DenseQp::new(2, 1);
        qp.h.copy_from_slice(&[2.0, 0.0, 0.0, 2.0]);
        qp.g.copy_from_slice(&[-2.0, -4.0]);
        qp.lo.copy_from_slice(&[0.0, 0.0]);
        qp.a.copy_from_slice(&[1.0, 1.0]);
        qp.ru[0] = 1.0;
        let (status, _) = qp.solve(&QpSettings::default());
        assert_eq!(status, QpStatus::Solved);
        assert!(
            qp.p[0].abs() < 1e-4 && (qp.p[1] - 1.0).abs() < 1e-4,
            "{:?}",
            qp.p
        );
        assert!((qp.y_hi[0] - 2.0).abs() < 1e-4);
    }

    /// Regression: an ill-conditioned SQP subproblem from a closed loop on the linear test
    /// plant (huge barrier weights on the active contraction rows). With an absolute dual
    /// tolerance the interior point stalled at round-off and diverged; the relative
    /// tolerance solves it. Checked against the KKT conditions.
    #[test]
    fn ill_conditioned_regression() {
        for txt in [
            include_str!("testdata/qp_ill_conditioned.txt"),
            include_str!("testdata/qp_ill_conditioned_2.txt"),
        ] {
            ill_conditioned_case(txt);
        }
    }

    fn ill_conditioned_case(txt: &str) {
        let v: Vec<Vec<f64>> = txt
            .lines()
            .map(|l| {
                l.trim_matches(|c| c == '[' || c == ']')
                    .split(", ")
                    .map(|t| t.parse::<f64>().unwrap())
                    .collect()
            })
            .collect();
        let (n, m) = (v[1].len(), v[5].len());
        let mut qp = DenseQp::new(n, m);
        qp.h.copy_from_slice(&v[0]);
        qp.g.copy_from_slice(&v[1]);
        qp.lo.copy_from_slice(&v[2]);
        qp.hi.copy_from_slice(&v[3]);
        qp.a.copy_from_slice(&v[4]);
        qp.rl.copy_from_slice(&v[5]);
        qp.ru.copy_from_slice(&v[6]);
        let (status, _) = qp.solve(&QpSettings::default());
        assert_eq!(status, QpStatus::Solved);
        // Primal feasibility and stationarity on the original data.
        for r in 0..m {
            let ar: f64 = (0..n).map(|i| v[4][r * n + i] * qp.p[i]).sum();
            assert!(ar <= v[6][r] + 1e-9 && ar >= v[5][r] - 1e-9);
        }
        for i in 0..n {
            let mut s = v[1][i] + qp.z_hi[i] - qp.z_lo[i];
            for j in 0..n {
                s += v[0][i * n + j] * qp.p[j];
            }
            for r in 0..m {
                s += v[4][r * n + i] * (qp.y_hi[r] - qp.y_lo[r]);
            }
            assert!(s.abs() < 1e-6, "stationarity {s}");
        }
    }

    /// Random strictly convex box QPs against a projected-gradient reference.
    #[test]
    fn box_qp_against_projected_gradient() {
        let mut seed = 12345u64;
        let mut rnd = || {
            seed = seed
                .wrapping_mul(6364136223846793005)
                .wrapping_add(1442695040888963407);
            ((seed >> 11) as f64) / ((1u64 << 53) as f64) * 2.0 - 1.0
        };
        for _ in 0..20 {
            let n = 4;
            let b = nalgebra::Matrix4::from_fn(|_, _| rnd());
            let h = b * b.transpose() + nalgebra::Matrix4::identity() * 0.5;
            let g = nalgebra::Vector4::from_fn(|_, _| 3.0 * rnd());
            let mut qp = DenseQp::new(n, 0);
            for i in 0..n {
                for j in 0..n {
                    qp.h[i * n + j] = h[(i, j)];
                }
                qp.g[i] = g[i];
                qp.lo[i] = -0.5;
                qp.hi[i] = 0.5;
            }
            let (status, _) = qp.solve(&QpSettings::default());
            assert_eq!(status, QpStatus::Solved);
            // Reference: projected gradient with step 1/L.
            let l = h.symmetric_eigenvalues().max();
            let mut x = nalgebra::Vector4::zeros();
            for _ in 0..20000 {
                x = (x - (h * x + g) / l).map(|v| v.clamp(-0.5, 0.5));
            }
            for i in 0..n {
                assert!((qp.p[i] - x[i]).abs() < 1e-6, "{:?} vs {x}", qp.p);
            }
        }
    }
}
