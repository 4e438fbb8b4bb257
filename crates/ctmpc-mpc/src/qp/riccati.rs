//! The SQP subproblem in lifted, stage-structured form, solved by the same Mehrotra
//! interior point as [`super::DenseQp`] with a Riccati recursion for the Newton systems.
//!
//! The problem (stage `i = 0..N_h`, `dx_i` in `R^N`, `du_i` in `R^M`):
//!
//! ```text
//! min  sum_{i<N_h} 1/2 [dx_i; du_i]^T [Q_i S_i; S_i^T R_i] [dx_i; du_i] + q_i^T dx_i + r_i^T du_i
//!      + 1/2 dx_N^T Q_N dx_N + q_N^T dx_N
//! s.t. dx_0 = 0,  dx_{i+1} = A_i dx_i + B_i du_i
//!      lo_i <= du_i <= hi_i                                  (input bounds)
//!      rl_i <= g_i^T dx_{i+1} <= ru_i                        (one general row per stage)
//!      l_{i,r} <= e_r^T dx_{i+1} <= u_{i,r},  r = 0..N       (state-box rows)
//! ```
//!
//! Eliminating `dx = S du` (the rollout sensitivities) gives exactly the condensed QP of
//! [`super::DenseQp`] in `p = du`: Hessian `H = S^T Q S + ... + R`, rows `S_{i+1}^T g_i` and
//! `S_{i+1}^T e_r`. The solver runs the *same* iteration on that condensed QP (same row
//! scaling to unit norm in `p`, same starting point, residuals, stopping tests, predictor,
//! corrector and step), only the linear algebra differs:
//!
//! ```text
//! row norms |S_{i+1}^T v| from the Gram recursion G_{i+1} = A_i G_i A_i^T + B_i B_i^T
//! residual  r_d = H p + g + z + A^T y  by adjoint (costate) sweeps, O(N_h (N^2 + N M))
//! Newton    K = H + diag(z/s) + A^T diag(y/t) A: the barrier weights of the bounds go on
//!           the diagonal of R_i, those of the box rows on the diagonal of Q_{i+1}, the
//!           general row adds the rank-one term (y/t) g_i g_i^T to Q_{i+1}; then
//!   P_N = Q^_N;  for i = N_h-1..0:
//!     R~ = R^_i + B_i^T P B_i,  S~ = S_i^T + B_i^T P A_i,  L_i L_i^T = R~ (Cholesky),
//!     K_i = -R~^{-1} S~,        P <- Q^_i + A_i^T P A_i + S~^T K_i
//!   solve (twice per iteration, predictor and corrector): backward p_v, k_i, forward
//!     du_i = K_i dx_i + k_i, dx_{i+1} = A_i dx_i + B_i du_i
//! ```
//!
//! One deliberate difference: the scale of the relative dual tolerance takes the largest
//! entry of `A^T (y_hi - y_lo)` where the dense solver takes the largest single term
//! `|a_rj (y_hi - y_lo)_r|` (that would need the condensed rows); on the test instances the
//! two stop at the same iteration.
//!
//! `O(N_h (N + M)^3)` per iteration instead of `O((N_h M)^3)`, on fixed-size matrices with
//! no allocation after [`RiccatiQp::new`]. `K` is positive definite exactly when every
//! pivot `R~` is (block elimination of the condensed matrix from the last stage), so a
//! failed Cholesky of a pivot is the same "not positive definite" as a failed Cholesky of
//! `K`; [`RiccatiQp::factor_hessian`] runs the recursion without barrier terms, the test
//! behind the SQP's convexifying shift.

use nalgebra::{SMatrix, SVector};

use super::{corrector, init_side, side_residual, QpSettings, QpStatus};
use crate::linalg::norm_inf;

/// Problem data, solution and scratch of the lifted QP for horizon `N_h`, `N` states and
/// `M` inputs per stage, allocated once by [`RiccatiQp::new`]. Variables are ordered as
/// in [`super::DenseQp`] (`p[i M + c]` is input `c` of stage `i`), rows as the SQP's
/// (`0..N_h` the general rows, `N_h + i N + r` the box row `r` of stage `i`); the data
/// fields are not modified by [`RiccatiQp::solve`].
#[derive(Debug, Clone)]
pub(crate) struct RiccatiQp<const N: usize, const M: usize> {
    /// The horizon `N_h`.
    pub horizon: usize,
    /// `A_i = d x_{i+1} / d x_i`, `N_h` of them.
    pub a: Vec<SMatrix<f64, N, N>>,
    /// `B_i = d x_{i+1} / d u_i`, `N_h` of them.
    pub b: Vec<SMatrix<f64, N, M>>,
    /// `Q_i`, `N_h + 1` of them (`Q_0` is irrelevant: `dx_0 = 0`).
    pub q_xx: Vec<SMatrix<f64, N, N>>,
    /// `S_i` (cross term `dx_i^T S_i du_i`), `N_h` of them.
    pub s_xu: Vec<SMatrix<f64, N, M>>,
    /// `R_i`, `N_h` of them.
    pub r_uu: Vec<SMatrix<f64, M, M>>,
    /// `q_i`, `N_h + 1` of them.
    pub q_x: Vec<SVector<f64, N>>,
    /// `r_i`, `N_h` of them.
    pub r_u: Vec<SVector<f64, M>>,
    /// Bounds on `du`, `N_h M` each (infinite sides are ignored).
    pub lo: Vec<f64>,
    /// See `lo`.
    pub hi: Vec<f64>,
    /// The general row `g_i` of stage `i` (acting on `dx_{i+1}`), `N_h` of them; ignored
    /// (may be non-finite) when both its sides are infinite.
    pub row: Vec<SVector<f64, N>>,
    /// Row bounds, `N_h (1 + N)` each, in the row order above (infinite sides ignored).
    pub rl: Vec<f64>,
    /// See `rl`.
    pub ru: Vec<f64>,
    /// Primal solution `du`.
    pub p: Vec<f64>,
    /// Multipliers of the lower / upper bounds (nonnegative).
    pub z_lo: Vec<f64>,
    /// See `z_lo`.
    pub z_hi: Vec<f64>,
    /// Multipliers of the lower / upper row bounds (nonnegative, the caller's scaling).
    pub y_lo: Vec<f64>,
    /// See `y_lo`.
    pub y_hi: Vec<f64>,
    // Scaled rows: general rows, the scale of every row and the scaled bounds.
    gs: Vec<SVector<f64, N>>,
    row_scale: Vec<f64>,
    rls: Vec<f64>,
    rus: Vec<f64>,
    // The rows with a finite side after scaling (the others never move: t = 1, y = 0).
    active: Vec<usize>,
    // Condensed vectors (length N_h M): gradient, H p, A^T w, dual residual.
    g_cond: Vec<f64>,
    hp: Vec<f64>,
    atw: Vec<f64>,
    rd: Vec<f64>,
    // Lifted vectors: rollout of p and dp, the quadratic part of the lifted gradient, the
    // row part, and the linear terms of the Newton system.
    dx: Vec<SVector<f64, N>>,
    ddx: Vec<SVector<f64, N>>,
    lx: Vec<SVector<f64, N>>,
    lu: Vec<SVector<f64, M>>,
    wx: Vec<SVector<f64, N>>,
    qh: Vec<SVector<f64, N>>,
    rh: Vec<SVector<f64, M>>,
    // Slacks, residuals, complementarity right-hand sides, directions (as DenseQp).
    s_lo: Vec<f64>,
    s_hi: Vec<f64>,
    t_lo: Vec<f64>,
    t_hi: Vec<f64>,
    rb_lo: Vec<f64>,
    rb_hi: Vec<f64>,
    rr_lo: Vec<f64>,
    rr_hi: Vec<f64>,
    rc_blo: Vec<f64>,
    rc_bhi: Vec<f64>,
    rc_rlo: Vec<f64>,
    rc_rhi: Vec<f64>,
    dp: Vec<f64>,
    ds_lo: Vec<f64>,
    ds_hi: Vec<f64>,
    dz_lo: Vec<f64>,
    dz_hi: Vec<f64>,
    dt_lo: Vec<f64>,
    dt_hi: Vec<f64>,
    dy_lo: Vec<f64>,
    dy_hi: Vec<f64>,
    av: Vec<f64>,
    adv: Vec<f64>,
    // Barrier weights of the bounds and rows, row right-hand sides.
    db: Vec<f64>,
    dr: Vec<f64>,
    br: Vec<f64>,
    // The factor: Cholesky factors of the pivots R~_i and the gains K_i.
    chol: Vec<SMatrix<f64, M, M>>,
    gain: Vec<SMatrix<f64, M, N>>,
}

impl<const N: usize, const M: usize> RiccatiQp<N, M> {
    /// A workspace for horizon `h` (the only allocation); data zero, bounds and rows
    /// unbounded.
    pub fn new(h: usize) -> Self {
        let n = h * M;
        let m = h * (1 + N);
        let vn = || vec![0.0; n];
        let vm = || vec![0.0; m];
        let xs = |len: usize| vec![SVector::<f64, N>::zeros(); len];
        let us = |len: usize| vec![SVector::<f64, M>::zeros(); len];
        Self {
            horizon: h,
            a: vec![SMatrix::zeros(); h],
            b: vec![SMatrix::zeros(); h],
            q_xx: vec![SMatrix::zeros(); h + 1],
            s_xu: vec![SMatrix::zeros(); h],
            r_uu: vec![SMatrix::zeros(); h],
            q_x: xs(h + 1),
            r_u: us(h),
            lo: vec![f64::NEG_INFINITY; n],
            hi: vec![f64::INFINITY; n],
            row: xs(h),
            rl: vec![f64::NEG_INFINITY; m],
            ru: vec![f64::INFINITY; m],
            p: vn(),
            z_lo: vn(),
            z_hi: vn(),
            y_lo: vm(),
            y_hi: vm(),
            gs: xs(h),
            row_scale: vec![1.0; m],
            rls: vm(),
            rus: vm(),
            active: Vec::with_capacity(m),
            g_cond: vn(),
            hp: vn(),
            atw: vn(),
            rd: vn(),
            dx: xs(h + 1),
            ddx: xs(h + 1),
            lx: xs(h + 1),
            lu: us(h),
            wx: xs(h + 1),
            qh: xs(h + 1),
            rh: us(h),
            s_lo: vn(),
            s_hi: vn(),
            t_lo: vm(),
            t_hi: vm(),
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
            db: vn(),
            dr: vm(),
            br: vm(),
            chol: vec![SMatrix::identity(); h],
            gain: vec![SMatrix::zeros(); h],
        }
    }

    /// Index of the state-box row `r` of stage `i`.
    fn box_row(&self, i: usize, r: usize) -> usize {
        self.horizon + i * N + r
    }

    /// Whether the Riccati recursion of the bare Hessian (no barrier terms) with `shift`
    /// added to the diagonal of every `R_i` has positive definite pivots, i.e. whether the
    /// condensed Hessian plus `shift I` is positive definite (the convexifying test of the
    /// SQP, equivalent to a Cholesky factor of the condensed Hessian).
    pub fn factor_hessian(&mut self, shift: f64) -> bool {
        self.factor(false, shift)
    }

    /// The largest diagonal entry (in absolute value) of the condensed Hessian
    /// `H = S^T blkdiag(Q, S, R) S`: block `i` is `R_i + B_i^T L_{i+1} B_i` with the
    /// Lyapunov sum `L_N = Q_N`, `L_k = Q_k + A_k^T L_{k+1} A_k` (the cross terms `S_k`
    /// do not reach the diagonal blocks). Scales the convexifying shift as the condensed
    /// solver does.
    pub fn hessian_diag_max(&self) -> f64 {
        let h = self.horizon;
        let mut lyap = self.q_xx[h];
        let mut out: f64 = 0.0;
        for i in (0..h).rev() {
            let blk = self.r_uu[i] + self.b[i].tr_mul(&(lyap * self.b[i]));
            for c in 0..M {
                out = out.max(blk[(c, c)].abs());
            }
            if i > 0 {
                lyap = self.q_xx[i] + self.a[i].tr_mul(&(lyap * self.a[i]));
            }
        }
        out
    }

    /// `Q^_i` for `i >= 1`: `Q_i` plus the barrier terms of the rows on `dx_i` (when
    /// `barrier`).
    fn q_hat(&self, i: usize, barrier: bool) -> SMatrix<f64, N, N> {
        let mut q = self.q_xx[i];
        if barrier {
            let s = i - 1;
            let d = self.dr[s];
            if d != 0.0 {
                q += self.gs[s] * self.gs[s].transpose() * d;
            }
            for r in 0..N {
                let k = self.box_row(s, r);
                let sc = self.row_scale[k];
                q[(r, r)] += self.dr[k] * sc * sc;
            }
        }
        q
    }

    /// The Riccati factorisation of the Newton matrix (`barrier`: with the weights `db`,
    /// `dr` and the regularisation folded into `shift`) into `chol`, `gain`. Returns
    /// `false` at a pivot that is not positive definite.
    fn factor(&mut self, barrier: bool, shift: f64) -> bool {
        let h = self.horizon;
        if h == 0 {
            return true;
        }
        let mut pm = self.q_hat(h, barrier);
        for i in (0..h).rev() {
            let btp = self.b[i].tr_mul(&pm);
            let mut rt = self.r_uu[i] + btp * self.b[i];
            for c in 0..M {
                rt[(c, c)] += shift + if barrier { self.db[i * M + c] } else { 0.0 };
            }
            let st = self.s_xu[i].transpose() + btp * self.a[i];
            let Some(l) = cholesky(&rt) else {
                return false;
            };
            let gain = -cholesky_solve(&l, &st);
            self.chol[i] = l;
            self.gain[i] = gain;
            if i > 0 {
                let next =
                    self.q_hat(i, barrier) + self.a[i].tr_mul(&pm) * self.a[i] + st.tr_mul(&gain);
                pm = (next + next.transpose()) * 0.5;
            }
        }
        true
    }

    /// Solve the Newton system with the factor for the linear terms `qh`, `rh`: `dp` (and
    /// its rollout `ddx`).
    fn newton_solve(&mut self) {
        let h = self.horizon;
        if h == 0 {
            return;
        }
        let mut pv = self.qh[h];
        for i in (0..h).rev() {
            let rt = self.rh[i] + self.b[i].tr_mul(&pv);
            // k_i is kept in rh (no longer needed as a right-hand side).
            self.rh[i] = -cholesky_solve(&self.chol[i], &rt);
            if i > 0 {
                pv = self.qh[i] + self.a[i].tr_mul(&pv) + self.gain[i].tr_mul(&rt);
            }
        }
        self.ddx[0] = SVector::zeros();
        for i in 0..h {
            let du = self.gain[i] * self.ddx[i] + self.rh[i];
            self.dp[i * M..(i + 1) * M].copy_from_slice(du.as_slice());
            self.ddx[i + 1] = self.a[i] * self.ddx[i] + self.b[i] * du;
        }
    }

    /// The rollout `dx_{i+1} = A_i dx_i + B_i p_i` from `dx_0 = 0` into `self.dx`.
    fn rollout_p(&mut self) {
        self.dx[0] = SVector::zeros();
        for i in 0..self.horizon {
            let u = SVector::<f64, M>::from_column_slice(&self.p[i * M..(i + 1) * M]);
            self.dx[i + 1] = self.a[i] * self.dx[i] + self.b[i] * u;
        }
    }

    /// Scale the rows to unit norm in `p` (as [`super::DenseQp`]: `|S_{i+1}^T v|` from the
    /// Gram matrices of the sensitivities) into `gs`, `row_scale`, `rls`, `rus`. `Err` with
    /// the status to return for a non-finite row or an infeasible zero row.
    fn scale_rows(&mut self) -> Result<(), QpStatus> {
        let h = self.horizon;
        let mut gram = SMatrix::<f64, N, N>::zeros();
        for i in 0..h {
            gram = self.a[i] * gram * self.a[i].transpose() + self.b[i] * self.b[i].transpose();
            for r in 0..=N {
                let (k, sq) = if r == N {
                    (i, (self.row[i].transpose() * gram * self.row[i])[(0, 0)])
                } else {
                    (self.box_row(i, r), gram[(r, r)])
                };
                let (lo, hi) = (self.rl[k], self.ru[k]);
                self.row_scale[k] = 1.0;
                self.rls[k] = lo;
                self.rus[k] = hi;
                if r == N {
                    // A general row without a finite side is absent, whatever its data
                    // (the SQP's contraction rows are NaN when the contraction is off on
                    // the reference, `0 / 0`): zero, so that its `y = 0` terms (`g y`,
                    // `g b`, row values) stay finite, as the dense solver drops it.
                    self.gs[i] = if lo.is_finite() || hi.is_finite() {
                        self.row[i]
                    } else {
                        SVector::zeros()
                    };
                }
                if !(lo.is_finite() || hi.is_finite()) {
                    continue;
                }
                if !sq.is_finite() {
                    return Err(QpStatus::NumericalFailure);
                }
                let nrm = sq.max(0.0).sqrt();
                if nrm < 1e-300 {
                    if lo > 0.0 || hi < 0.0 {
                        return Err(QpStatus::MaxIterations);
                    }
                    self.rls[k] = f64::NEG_INFINITY;
                    self.rus[k] = f64::INFINITY;
                    continue;
                }
                let sc = 1.0 / nrm;
                self.row_scale[k] = sc;
                self.rls[k] = lo * sc;
                self.rus[k] = hi * sc;
                if r == N {
                    self.gs[i] = self.row[i] * sc;
                }
            }
        }
        Ok(())
    }

    /// Solve the QP held in the data fields; returns the status and the iteration count
    /// (the same iteration as [`super::DenseQp::solve`] on the condensed QP). The solution
    /// is in `p`, the multipliers in `z_lo, z_hi, y_lo, y_hi`.
    pub fn solve(&mut self, settings: &QpSettings) -> (QpStatus, usize) {
        let h = self.horizon;
        let n = h * M;
        let m = self.rl.len();
        if let Err(status) = self.scale_rows() {
            return (status, 0);
        }
        adjoint(
            &self.a,
            &self.b,
            &self.q_x,
            Some(&self.r_u),
            &mut self.g_cond,
        );
        let g_scale = 1.0 + norm_inf(&self.g_cond);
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
        // Rows: every one starts inactive (t = 1, y = 0, no direction); those with a
        // finite side are listed in `active` and initialised from the row values.
        self.active.clear();
        for r in 0..m {
            if self.rls[r].is_finite() || self.rus[r].is_finite() {
                self.active.push(r);
            }
            self.t_lo[r] = 1.0;
            self.t_hi[r] = 1.0;
            self.y_lo[r] = 0.0;
            self.y_hi[r] = 0.0;
            self.rr_lo[r] = 0.0;
            self.rr_hi[r] = 0.0;
            self.dt_lo[r] = 0.0;
            self.dt_hi[r] = 0.0;
            self.dy_lo[r] = 0.0;
            self.dy_hi[r] = 0.0;
            self.dr[r] = 0.0;
            self.br[r] = 0.0;
        }
        self.rollout_p();
        row_values(&self.gs, &self.row_scale, &self.dx, &mut self.av);
        for &r in &self.active {
            let v = self.av[r];
            init_side(
                self.rls[r].is_finite(),
                v - self.rls[r],
                &mut self.t_lo[r],
                &mut self.y_lo[r],
                &mut sides,
            );
            init_side(
                self.rus[r].is_finite(),
                self.rus[r] - v,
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
            // Residuals: the lifted gradient's quadratic part and row part, condensed by
            // adjoint sweeps; the dual tolerance is relative to the largest term.
            self.rollout_p();
            row_values(&self.gs, &self.row_scale, &self.dx, &mut self.av);
            self.lifted_gradient();
            adjoint(&self.a, &self.b, &self.lx, Some(&self.lu), &mut self.hp);
            adjoint(&self.a, &self.b, &self.wx, None, &mut self.atw);
            let mut term_max: f64 = 0.0;
            for j in 0..n {
                let zj = self.z_hi[j] - self.z_lo[j];
                self.rd[j] = self.g_cond[j] + zj + self.hp[j] + self.atw[j];
                term_max = term_max
                    .max(self.hp[j].abs())
                    .max(zj.abs())
                    .max(self.atw[j].abs());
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
            for &r in &self.active {
                let v = self.av[r];
                self.rr_lo[r] =
                    side_residual(self.rls[r].is_finite(), v - self.rls[r] - self.t_lo[r]);
                self.rr_hi[r] =
                    side_residual(self.rus[r].is_finite(), self.rus[r] - v - self.t_hi[r]);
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
            // Barrier weights, then the Riccati factor of K = H + diag(Db) + A^T Dr A +
            // reg I; on a numerically indefinite pivot retry with a growing shift.
            let mut diag_max: f64 = 0.0;
            for j in 0..n {
                self.db[j] = self.z_lo[j] / self.s_lo[j] + self.z_hi[j] / self.s_hi[j];
            }
            for i in 0..h {
                for c in 0..M {
                    diag_max = diag_max.max((self.r_uu[i][(c, c)] + self.db[i * M + c]).abs());
                }
            }
            for &r in &self.active {
                self.dr[r] = self.y_lo[r] / self.t_lo[r] + self.y_hi[r] / self.t_hi[r];
            }
            let mut factored = self.factor(true, settings.regularisation);
            let mut shift = settings.regularisation * (1.0 + diag_max);
            for _ in 0..4 {
                if factored {
                    break;
                }
                factored = self.factor(true, settings.regularisation + shift);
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
            for &r in &self.active {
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
            for &r in &self.active {
                comp_aff += (self.t_lo[r] + alpha_aff * self.dt_lo[r])
                    * (self.y_lo[r] + alpha_aff * self.dy_lo[r]);
                comp_aff += (self.t_hi[r] + alpha_aff * self.dt_hi[r])
                    * (self.y_hi[r] + alpha_aff * self.dy_hi[r]);
            }
            let mu_aff = (comp_aff / sides_f).max(0.0);
            let sigma = (mu_aff / mu).powi(3).clamp(0.0, 1.0);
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
            for &r in &self.active {
                self.rc_rlo[r] = corrector(
                    self.rls[r].is_finite(),
                    self.t_lo[r] * self.y_lo[r] + self.dt_lo[r] * self.dy_lo[r] - target,
                );
                self.rc_rhi[r] = corrector(
                    self.rus[r].is_finite(),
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
            for &r in &self.active {
                if self.rls[r].is_finite() {
                    self.t_lo[r] += alpha * self.dt_lo[r];
                    self.y_lo[r] += alpha * self.dy_lo[r];
                }
                if self.rus[r].is_finite() {
                    self.t_hi[r] += alpha * self.dt_hi[r];
                    self.y_hi[r] += alpha * self.dy_hi[r];
                }
            }
        }
        if status != QpStatus::Solved {
            let loose = settings.acceptable_factor * settings.tolerance;
            if last.0 <= loose && last.1 <= loose && last.2 <= loose {
                status = QpStatus::Solved;
            }
        }
        // Multipliers back to the caller's row scaling.
        for r in 0..m {
            self.y_lo[r] *= self.row_scale[r];
            self.y_hi[r] *= self.row_scale[r];
        }
        (status, iter)
    }

    /// The lifted gradient of the Lagrangian at `(dx, p)`: quadratic part
    /// `lx_i = Q_i dx_i + S_i p_i`, `lu_i = S_i^T dx_i + R_i p_i`, and the rows' part
    /// `wx_i = sum_rows a (y_hi - y_lo)` on `dx_i` (scaled rows and multipliers).
    fn lifted_gradient(&mut self) {
        let h = self.horizon;
        for i in 0..=h {
            let mut gx = self.q_xx[i] * self.dx[i];
            if i < h {
                let u = SVector::<f64, M>::from_column_slice(&self.p[i * M..(i + 1) * M]);
                gx += self.s_xu[i] * u;
                self.lu[i] = self.s_xu[i].tr_mul(&self.dx[i]) + self.r_uu[i] * u;
            }
            self.lx[i] = gx;
            if i > 0 {
                let s = i - 1;
                let mut w = self.gs[s] * (self.y_hi[s] - self.y_lo[s]);
                for r in 0..N {
                    let k = self.box_row(s, r);
                    w[r] += self.row_scale[k] * (self.y_hi[k] - self.y_lo[k]);
                }
                self.wx[i] = w;
            } else {
                self.wx[i] = SVector::zeros();
            }
        }
    }

    /// The Newton direction for the current complementarity right-hand sides (`rc_*`),
    /// with the factor in `chol`, `gain`: the linear terms of the condensed system
    /// (`r_d + b_bounds + A^T b_rows`) in lifted form, then [`Self::newton_solve`].
    fn direction(&mut self) {
        let h = self.horizon;
        let n = h * M;
        for &r in &self.active {
            let mut b = 0.0;
            if self.rls[r].is_finite() {
                b += (self.rc_rlo[r] + self.y_lo[r] * self.rr_lo[r]) / self.t_lo[r];
            }
            if self.rus[r].is_finite() {
                b -= (self.rc_rhi[r] + self.y_hi[r] * self.rr_hi[r]) / self.t_hi[r];
            }
            self.br[r] = b;
        }
        for i in 0..=h {
            let mut q = self.lx[i] + self.q_x[i] + self.wx[i];
            if i > 0 {
                let s = i - 1;
                q += self.gs[s] * self.br[s];
                for r in 0..N {
                    let k = self.box_row(s, r);
                    q[r] += self.row_scale[k] * self.br[k];
                }
            }
            self.qh[i] = q;
        }
        for i in 0..h {
            let mut r_hat = self.lu[i] + self.r_u[i];
            for c in 0..M {
                let j = i * M + c;
                let mut b = self.z_hi[j] - self.z_lo[j];
                if self.lo[j].is_finite() {
                    b += (self.rc_blo[j] + self.z_lo[j] * self.rb_lo[j]) / self.s_lo[j];
                }
                if self.hi[j].is_finite() {
                    b -= (self.rc_bhi[j] + self.z_hi[j] * self.rb_hi[j]) / self.s_hi[j];
                }
                r_hat[c] += b;
            }
            self.rh[i] = r_hat;
        }
        self.newton_solve();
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
        row_values(&self.gs, &self.row_scale, &self.ddx, &mut self.adv);
        for &r in &self.active {
            if self.rls[r].is_finite() {
                self.dt_lo[r] = self.adv[r] + self.rr_lo[r];
                self.dy_lo[r] = -(self.rc_rlo[r] + self.y_lo[r] * self.dt_lo[r]) / self.t_lo[r];
            } else {
                self.dt_lo[r] = 0.0;
                self.dy_lo[r] = 0.0;
            }
            if self.rus[r].is_finite() {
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
        for j in 0..self.p.len() {
            limit(self.s_lo[j], self.ds_lo[j]);
            limit(self.z_lo[j], self.dz_lo[j]);
            limit(self.s_hi[j], self.ds_hi[j]);
            limit(self.z_hi[j], self.dz_hi[j]);
        }
        for &r in &self.active {
            limit(self.t_lo[r], self.dt_lo[r]);
            limit(self.y_lo[r], self.dy_lo[r]);
            limit(self.t_hi[r], self.dt_hi[r]);
            limit(self.y_hi[r], self.dy_hi[r]);
        }
        alpha.max(0.0)
    }
}

/// Row values `A x` of the scaled rows (general rows `gs`, box rows `row_scale e_r`) at the
/// rollout `x` into `out` (rows ordered as in [`RiccatiQp`]).
fn row_values<const N: usize>(
    gs: &[SVector<f64, N>],
    row_scale: &[f64],
    x: &[SVector<f64, N>],
    out: &mut [f64],
) {
    let h = gs.len();
    for i in 0..h {
        out[i] = gs[i].dot(&x[i + 1]);
        for r in 0..N {
            let k = h + i * N + r;
            out[k] = row_scale[k] * x[i + 1][r];
        }
    }
}

/// The condensed gradient `out = sum_i S_i^T gx_i + E_i^T gu_i` of lifted gradients
/// (`gx_0..gx_{N_h}`, `gu_0..gu_{N_h-1}`) by the adjoint sweep `lambda_N = gx_N`,
/// `out_i = gu_i + B_i^T lambda_{i+1}`, `lambda_i = gx_i + A_i^T lambda_{i+1}`.
fn adjoint<const N: usize, const M: usize>(
    a: &[SMatrix<f64, N, N>],
    b: &[SMatrix<f64, N, M>],
    gx: &[SVector<f64, N>],
    gu: Option<&[SVector<f64, M>]>,
    out: &mut [f64],
) {
    let h = a.len();
    if h == 0 {
        return;
    }
    let mut lambda = gx[h];
    for i in (0..h).rev() {
        let mut v = b[i].tr_mul(&lambda);
        if let Some(gu) = gu {
            v += gu[i];
        }
        out[i * M..(i + 1) * M].copy_from_slice(v.as_slice());
        if i > 0 {
            lambda = gx[i] + a[i].tr_mul(&lambda);
        }
    }
}

/// Cholesky factor `L` (lower, `L L^T = a`) of a small symmetric matrix; `None` when a
/// pivot is not positive and finite (as [`crate::linalg::cholesky_in_place`]).
fn cholesky<const K: usize>(a: &SMatrix<f64, K, K>) -> Option<SMatrix<f64, K, K>> {
    let mut l = SMatrix::<f64, K, K>::zeros();
    for j in 0..K {
        let mut d = a[(j, j)];
        for k in 0..j {
            d -= l[(j, k)] * l[(j, k)];
        }
        if !(d > 0.0 && d.is_finite()) {
            return None;
        }
        let d = d.sqrt();
        l[(j, j)] = d;
        for i in (j + 1)..K {
            let mut s = a[(i, j)];
            for k in 0..j {
                s -= l[(i, k)] * l[(j, k)];
            }
            l[(i, j)] = s / d;
        }
    }
    Some(l)
}

/// `X = (L L^T)^{-1} B` by forward and back substitution, column by column.
fn cholesky_solve<const K: usize, const C: usize>(
    l: &SMatrix<f64, K, K>,
    b: &SMatrix<f64, K, C>,
) -> SMatrix<f64, K, C> {
    let mut x = *b;
    for c in 0..C {
        for i in 0..K {
            let mut s = x[(i, c)];
            for k in 0..i {
                s -= l[(i, k)] * x[(k, c)];
            }
            x[(i, c)] = s / l[(i, i)];
        }
        for i in (0..K).rev() {
            let mut s = x[(i, c)];
            for k in (i + 1)..K {
                s -= l[(k, i)] * x[(k, c)];
            }
            x[(i, c)] = s / l[(i, i)];
        }
    }
    x
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::linalg::cholesky_in_place;
    use crate::qp::DenseQp;

    const NX: usize = 3;
    const NU: usize = 2;

    struct Rng(u64);
    impl Rng {
        /// Uniform in [-1, 1).
        fn next(&mut self) -> f64 {
            self.0 = self
                .0
                .wrapping_mul(6364136223846793005)
                .wrapping_add(1442695040888963407);
            ((self.0 >> 11) as f64) / ((1u64 << 53) as f64) * 2.0 - 1.0
        }
    }

    /// How an instance is made degenerate.
    #[derive(Clone, Copy, Debug, PartialEq)]
    enum Kind {
        /// Bounds and rows with slack, some sides infinite.
        Plain,
        /// A gradient that pushes most inputs onto their bounds.
        ActiveBounds,
        /// Only one side of each bound and row finite, many rows absent.
        InfiniteSides,
        /// Every general row just satisfiable within the input box (an almost empty
        /// feasible set, large multipliers).
        TightRows,
        /// Bounds and rows placed exactly at the unconstrained minimiser (active with a
        /// zero multiplier: no strict complementarity; the active gradients independent).
        WeaklyActive,
    }

    fn dm<const R: usize, const C: usize>(m: &SMatrix<f64, R, C>) -> nalgebra::DMatrix<f64> {
        nalgebra::DMatrix::from_column_slice(R, C, m.as_slice())
    }

    /// The rollout sensitivities `S_i = dx_i / du` (`N x N_h M` each) of the lifted data.
    fn sensitivities(qp: &RiccatiQp<NX, NU>) -> Vec<nalgebra::DMatrix<f64>> {
        let h = qp.horizon;
        let n = h * NU;
        let mut s = vec![nalgebra::DMatrix::<f64>::zeros(NX, n)];
        for i in 0..h {
            let mut next = dm(&qp.a[i]) * &s[i];
            for r in 0..NX {
                for c in 0..NU {
                    next[(r, i * NU + c)] += qp.b[i][(r, c)];
                }
            }
            s.push(next);
        }
        s
    }

    /// The condensed QP of the lifted data (the reference formulation).
    fn condense(qp: &RiccatiQp<NX, NU>) -> DenseQp {
        let h = qp.horizon;
        let n = h * NU;
        let m = qp.rl.len();
        let s = sensitivities(qp);
        let mut hess = nalgebra::DMatrix::<f64>::zeros(n, n);
        let mut g = nalgebra::DVector::<f64>::zeros(n);
        for i in 0..=h {
            let q = nalgebra::DMatrix::from_column_slice(NX, NX, qp.q_xx[i].as_slice());
            hess += s[i].transpose() * &q * &s[i];
            g += s[i].transpose() * nalgebra::DVector::from_column_slice(qp.q_x[i].as_slice());
            if i < h {
                let mut e = nalgebra::DMatrix::<f64>::zeros(NU, n);
                for c in 0..NU {
                    e[(c, i * NU + c)] = 1.0;
                }
                let sxu = nalgebra::DMatrix::from_column_slice(NX, NU, qp.s_xu[i].as_slice());
                let cross = s[i].transpose() * &sxu * &e;
                hess += &cross + cross.transpose();
                let r = nalgebra::DMatrix::from_column_slice(NU, NU, qp.r_uu[i].as_slice());
                hess += e.transpose() * &r * &e;
                g += e.transpose() * nalgebra::DVector::from_column_slice(qp.r_u[i].as_slice());
            }
        }
        let mut d = DenseQp::new(n, m);
        for a in 0..n {
            for b in 0..n {
                d.h[a * n + b] = hess[(a, b)];
            }
            d.g[a] = g[a];
        }
        d.lo.copy_from_slice(&qp.lo);
        d.hi.copy_from_slice(&qp.hi);
        d.rl.copy_from_slice(&qp.rl);
        d.ru.copy_from_slice(&qp.ru);
        for i in 0..h {
            let row =
                s[i + 1].transpose() * nalgebra::DVector::from_column_slice(qp.row[i].as_slice());
            for c in 0..n {
                d.a[i * n + c] = row[c];
            }
            for r in 0..NX {
                let k = h + i * NX + r;
                for c in 0..n {
                    d.a[k * n + c] = s[i + 1][(r, c)];
                }
            }
        }
        d
    }

    /// A random convex instance of horizon `h`: stable-ish dynamics, positive
    /// semidefinite stage blocks with positive definite `R_i`, bounds and rows per `kind`.
    fn instance(rng: &mut Rng, h: usize, kind: Kind) -> RiccatiQp<NX, NU> {
        let mut qp = RiccatiQp::<NX, NU>::new(h);
        for i in 0..=h {
            let l = SMatrix::<f64, 5, 5>::from_fn(|_, _| rng.next());
            let mut blk = l * l.transpose() * 0.5;
            for c in NX..5 {
                blk[(c, c)] += 0.2;
            }
            if i % 3 == 1 {
                // Some stages without state cost.
                blk.fixed_view_mut::<NX, 5>(0, 0).fill(0.0);
                blk.fixed_view_mut::<5, NX>(0, 0).fill(0.0);
            }
            let scale = if kind == Kind::ActiveBounds { 6.0 } else { 1.0 };
            qp.q_xx[i] = blk.fixed_view::<NX, NX>(0, 0).into();
            qp.q_x[i] = SVector::from_fn(|_, _| scale * rng.next());
            if i < h {
                qp.a[i] = SMatrix::from_fn(|_, _| 0.6 * rng.next());
                qp.b[i] = SMatrix::from_fn(|_, _| rng.next());
                qp.s_xu[i] = blk.fixed_view::<NX, NU>(0, NX).into();
                qp.r_uu[i] = blk.fixed_view::<NU, NU>(NX, NX).into();
                qp.r_u[i] = SVector::from_fn(|_, _| scale * rng.next());
                qp.row[i] = SVector::from_fn(|_, _| rng.next());
            }
        }
        let n = h * NU;
        for j in 0..n {
            qp.lo[j] = -0.2 - 0.8 * rng.next().abs();
            qp.hi[j] = 0.2 + 0.8 * rng.next().abs();
        }
        for i in 0..h {
            // p = 0 is strictly feasible.
            qp.ru[i] = 0.05 + 0.5 * rng.next().abs();
            for r in 0..NX {
                let k = h + i * NX + r;
                qp.rl[k] = -0.4 - rng.next().abs();
                qp.ru[k] = 0.4 + rng.next().abs();
            }
        }
        match kind {
            Kind::Plain | Kind::ActiveBounds => {
                // A few infinite sides.
                qp.hi[1] = f64::INFINITY;
                qp.lo[n - 1] = f64::NEG_INFINITY;
                qp.rl[h] = f64::NEG_INFINITY;
            }
            Kind::InfiniteSides => {
                for j in 0..n {
                    if j % 2 == 0 {
                        qp.lo[j] = f64::NEG_INFINITY;
                    } else {
                        qp.hi[j] = f64::INFINITY;
                    }
                }
                for k in h..qp.rl.len() {
                    match k % 3 {
                        0 => qp.rl[k] = f64::NEG_INFINITY,
                        1 => qp.ru[k] = f64::INFINITY,
                        _ => {
                            qp.rl[k] = f64::NEG_INFINITY;
                            qp.ru[k] = f64::INFINITY;
                        }
                    }
                }
                qp.ru[0] = f64::INFINITY;
            }
            Kind::TightRows => {
                // Every general row passes within 1e-6 of a point p0 near a vertex of
                // the input box: a tiny feasible set, large multipliers.
                let s = sensitivities(&qp);
                let p0: Vec<f64> = (0..n)
                    .map(|c| 0.95 * if rng.next() < 0.0 { qp.lo[c] } else { qp.hi[c] })
                    .collect();
                for i in 0..h {
                    let x = &s[i + 1] * nalgebra::DVector::from_column_slice(&p0);
                    let v = qp.row[i].dot(&SVector::from_column_slice(x.as_slice()));
                    qp.ru[i] = v + 1e-6 * (1.0 + v.abs());
                }
                for k in h..qp.rl.len() {
                    qp.rl[k] = f64::NEG_INFINITY;
                    qp.ru[k] = f64::INFINITY;
                }
            }
            Kind::WeaklyActive => {
                // The unconstrained minimiser p* = -H^{-1} g; put sides exactly there.
                let d = condense(&qp);
                let mut l = d.h.clone();
                assert!(cholesky_in_place(&mut l, n));
                let mut p: Vec<f64> = d.g.iter().map(|v| -v).collect();
                crate::linalg::cholesky_solve_in_place(&l, n, &mut p);
                for j in 0..n {
                    if j % 3 == 0 {
                        qp.hi[j] = p[j];
                        qp.lo[j] = p[j] - 1.0;
                    } else {
                        qp.lo[j] = p[j] - 0.5;
                        qp.hi[j] = p[j] + 0.5;
                    }
                }
                let s = sensitivities(&qp);
                // At most N_h M active sides (linearly independent gradients: unique
                // multipliers, all zero): the general row at odd stages, the first box
                // row at even ones.
                for i in 0..h {
                    let x = &s[i + 1] * nalgebra::DVector::from_column_slice(&p);
                    qp.ru[i] = if i % 2 == 1 {
                        qp.row[i].dot(&SVector::from_column_slice(x.as_slice()))
                    } else {
                        f64::INFINITY
                    };
                    for r in 0..NX {
                        let k = h + i * NX + r;
                        qp.rl[k] = if r == 0 && i % 2 == 0 {
                            x[r]
                        } else {
                            x[r] - 1.0
                        };
                        qp.ru[k] = x[r] + 1.0;
                    }
                }
            }
        }
        qp
    }

    fn max_diff(a: &[f64], b: &[f64]) -> f64 {
        a.iter().zip(b).fold(0.0, |m, (x, y)| m.max((x - y).abs()))
    }

    /// The Riccati interior point and the dense one agree on random instances of every
    /// kind: status, step and every multiplier to 1e-8 (relative to their size), and the
    /// same iteration count (the same iteration on the same QP).
    #[test]
    fn agrees_with_the_condensed_solver() {
        let settings = QpSettings::default();
        let mut rng = Rng(20261215);
        let kinds = [
            Kind::Plain,
            Kind::ActiveBounds,
            Kind::InfiniteSides,
            Kind::TightRows,
            Kind::WeaklyActive,
        ];
        let mut active_bounds = 0;
        let mut active_rows = 0;
        for kind in kinds {
            for trial in 0..8 {
                let h = [1, 2, 5, 9][trial % 4];
                let mut qp = instance(&mut rng, h, kind);
                let mut dense = condense(&qp);
                let (ds, dit) = dense.solve(&settings);
                let (rs, rit) = qp.solve(&settings);
                let what = format!("{kind:?} trial {trial} (h = {h})");
                assert_eq!(ds, QpStatus::Solved, "{what}: dense");
                assert_eq!(rs, QpStatus::Solved, "{what}: riccati");
                assert_eq!(dit, rit, "{what}: iterations");
                let scale = 1.0 + norm_inf(&dense.p);
                let dp = max_diff(&qp.p, &dense.p);
                assert!(dp <= 1e-8 * scale, "{what}: p differs by {dp:e}");
                let ymax = [&dense.z_lo, &dense.z_hi, &dense.y_lo, &dense.y_hi]
                    .iter()
                    .fold(1.0f64, |m, v| m.max(norm_inf(v)));
                for (name, a, b) in [
                    ("z_lo", &qp.z_lo, &dense.z_lo),
                    ("z_hi", &qp.z_hi, &dense.z_hi),
                    ("y_lo", &qp.y_lo, &dense.y_lo),
                    ("y_hi", &qp.y_hi, &dense.y_hi),
                ] {
                    let d = max_diff(a, b);
                    assert!(d <= 1e-8 * ymax, "{what}: {name} differs by {d:e}");
                }
                active_bounds += dense
                    .z_lo
                    .iter()
                    .chain(&dense.z_hi)
                    .filter(|z| **z > 1e-6)
                    .count();
                active_rows += dense
                    .y_lo
                    .iter()
                    .chain(&dense.y_hi)
                    .filter(|y| **y > 1e-6)
                    .count();
            }
        }
        // The instances exercise active bounds and rows.
        assert!(
            active_bounds > 40 && active_rows > 20,
            "{active_bounds} {active_rows}"
        );
    }

    /// A row that is zero in `p` (a state that the first input does not reach) is dropped
    /// when `0` satisfies it and makes the QP infeasible otherwise, as in the dense solver.
    #[test]
    fn zero_rows_as_the_condensed_solver() {
        let mut rng = Rng(7);
        for (lo, hi, expect) in [
            (-1.0, 1.0, QpStatus::Solved),
            (0.5, 1.0, QpStatus::MaxIterations),
        ] {
            let mut qp = instance(&mut rng, 3, Kind::Plain);
            qp.b[0].row_mut(2).fill(0.0);
            let k = qp.box_row(0, 2);
            qp.rl[k] = lo;
            qp.ru[k] = hi;
            let mut dense = condense(&qp);
            let (ds, _) = dense.solve(&QpSettings::default());
            let (rs, _) = qp.solve(&QpSettings::default());
            assert_eq!(ds, expect);
            assert_eq!(rs, expect);
            if expect == QpStatus::Solved {
                assert!(max_diff(&qp.p, &dense.p) < 1e-8);
            }
        }
    }

    /// Regression (the `empc` baseline on the paper's LV scenario started on the
    /// reference): with the contraction off the SQP leaves its general rows unbounded but
    /// with data `dE/dx / r_i = 0 / 0 = NaN`. The dense solver drops such rows; the Riccati
    /// one multiplied them by their zero multipliers (`NaN * 0`), its first Newton step
    /// was NaN and it returned `NumericalFailure` after one iteration. The instance is the
    /// QP of step 0 of that closed loop (`N = 2`, `M = 1`, input energy, `N_h = 5`).
    #[test]
    fn unbounded_nan_rows_are_ignored() {
        let mut qp = RiccatiQp::<2, 1>::new(5);
        let a = [
            [1.0011, 0.099, -0.099, 0.9991],
            [
                1.0011891000000002,
                0.09891090000000001,
                -0.0991089,
                0.9992089,
            ],
            [
                1.0012673484129901,
                0.09883265158701,
                -0.09922675039299003,
                0.99932675039299,
            ],
            [
                1.0013338874568307,
                0.0987661125431693,
                -0.09935250525762676,
                0.9994525052576267,
            ],
            [
                1.0013879613841727,
                0.09871203861582728,
                -0.09948503031819461,
                0.9995850303181946,
            ],
        ];
        let r_u = [
            0.046969411711184295,
            -0.019966683329365464,
            -0.039733866159012234,
            -0.0591040413322682,
            -0.07788366846173063,
        ];
        let lo = [
            -1.023484705855592,
            -0.9900166583353173,
            -0.9801330669204938,
            -0.970447979333866,
            -0.9610581657691347,
        ];
        let hi = [
            0.9765152941444079,
            1.0099833416646828,
            1.019866933079506,
            1.0295520206661342,
            1.0389418342308654,
        ];
        for i in 0..5 {
            qp.a[i] = SMatrix::from_column_slice(&a[i]);
            qp.b[i] = SMatrix::from_column_slice(&[1.0, 0.0]);
            qp.r_uu[i][(0, 0)] = 2.0;
            qp.r_u[i][0] = r_u[i];
            qp.row[i] = SVector::repeat(f64::NAN);
        }
        qp.lo.copy_from_slice(&lo);
        qp.hi.copy_from_slice(&hi);
        // The reference: the dense solver on the same QP (rows A = 0, all unbounded).
        let mut dense = DenseQp::new(5, qp.rl.len());
        for i in 0..5 {
            dense.h[i * 5 + i] = 2.0;
            dense.g[i] = r_u[i];
        }
        dense.a.iter_mut().for_each(|v| *v = f64::NAN);
        dense.lo.copy_from_slice(&lo);
        dense.hi.copy_from_slice(&hi);
        let settings = QpSettings::default();
        let (ds, dit) = dense.solve(&settings);
        let (rs, rit) = qp.solve(&settings);
        assert_eq!(ds, QpStatus::Solved);
        assert_eq!(rs, QpStatus::Solved);
        assert_eq!(dit, rit);
        assert!(
            max_diff(&qp.p, &dense.p) <= 1e-10,
            "{:?} {:?}",
            qp.p,
            dense.p
        );
        // Unconstrained minimiser inside the box: p = -r_u / 2.
        for i in 0..5 {
            assert!((qp.p[i] + r_u[i] / 2.0).abs() <= 1e-8, "{:?}", qp.p);
        }
        assert!(qp.y_lo.iter().chain(&qp.y_hi).all(|y| *y == 0.0));
    }

    /// The Riccati test of positive definiteness of the condensed Hessian (the SQP's
    /// convexifying shift) decides as a Cholesky factor of the condensed Hessian does, and
    /// the Hessian's largest diagonal entry matches.
    #[test]
    fn hessian_test_matches_condensed_cholesky() {
        let mut rng = Rng(99);
        let mut indefinite = 0;
        for trial in 0..40 {
            let h = 1 + trial % 6;
            let mut qp = instance(&mut rng, h, Kind::Plain);
            // Make some stage indefinite.
            let i = trial % h;
            qp.r_uu[i][(0, 0)] -= 0.5 + rng.next().abs() * 3.0;
            if trial % 2 == 0 {
                qp.q_xx[h][(1, 1)] -= 2.0 * rng.next().abs();
            }
            let d = condense(&qp);
            let n = h * NU;
            let dmax = (0..n).fold(0.0f64, |m, j| m.max(d.h[j * n + j].abs()));
            assert!((qp.hessian_diag_max() - dmax).abs() <= 1e-12 * (1.0 + dmax));
            for shift in [0.0, 0.5, 2.0, 10.0] {
                let mut l = d.h.clone();
                for j in 0..n {
                    l[j * n + j] += shift;
                }
                let dense_pd = cholesky_in_place(&mut l, n);
                assert_eq!(
                    qp.factor_hessian(shift),
                    dense_pd,
                    "trial {trial} shift {shift}"
                );
                indefinite += usize::from(!dense_pd);
            }
        }
        assert!(indefinite > 10, "{indefinite}");
    }
}
