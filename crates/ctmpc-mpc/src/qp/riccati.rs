//! The SQP subproblem in lifted, stage-structured form: the Newton system of the one
//! interior-point iteration ([`super::ipm`]) solved by a Riccati recursion
//! ([`QpFormulation::Riccati`](super::QpFormulation)).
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
//! [`super::dense::Dense`] in `p = du`: Hessian `H = S^T Q S + ... + R`, rows `S_{i+1}^T g_i` and
//! `S_{i+1}^T e_r`. The interior point is the *same* code on that condensed QP (same row scaling
//! to unit norm in `p`, same starting point, residuals, stopping tests, predictor,
//! corrector and step: [`super::ipm::InteriorPoint::solve`]); this system answers its
//! linear algebra:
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
//! Two deliberate differences, both scales that would need the condensed matrices: the
//! scale of the relative dual tolerance takes the largest entry of `A^T (y_hi - y_lo)`
//! where the dense system takes the largest single term `|a_rj (y_hi - y_lo)_r|`, and the
//! retry shift after a failed factor is scaled by the largest `|R_i + D_b|` diagonal entry
//! instead of the largest diagonal entry of `K`; on the test instances the two stop at the
//! same iteration.
//!
//! `O(N_h (N + M)^3)` per iteration instead of `O((N_h M)^3)`, on fixed-size matrices with
//! no allocation after `RiccatiQp::new`. `K` is positive definite exactly when every pivot `R~` is (block elimination of the condensed matrix from the last stage), so a
//! failed Cholesky of a pivot is the same "not positive definite" as a failed Cholesky of
//! `K`; [`Riccati::factor_hessian`] runs the recursion without barrier terms, the test
//! behind the SQP's convexifying shift.

use nalgebra::{SMatrix, SVector};

use super::ipm::{BoundTerms, InteriorPoint, KktSystem, Pair};
use super::QpStatus;
use crate::linalg::norm_inf;

/// The lifted QP: the interior point on the Riccati system.
pub(crate) type RiccatiQp<const N: usize, const M: usize> = InteriorPoint<Riccati<N, M>>;

/// Problem data and scratch of the lifted QP's Newton system for horizon `N_h`, `N`
/// states and `M` inputs per stage, allocated once by `RiccatiQp::new`. Variables are
/// ordered as in [`super::dense::Dense`] (`p[i M + c]` is input `c` of stage `i`), rows as
/// the SQP's (`0..N_h` the general rows, `N_h + i N + r` the box row `r` of stage `i`); the
/// data fields are not modified by a solve.
#[derive(Debug, Clone)]
pub(crate) struct Riccati<const N: usize, const M: usize> {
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
    /// The general row `g_i` of stage `i` (acting on `dx_{i+1}`), `N_h` of them; ignored
    /// (may be non-finite) when both its sides are infinite.
    pub row: Vec<SVector<f64, N>>,
    // Scaled general rows and the scale of every row.
    gs: Vec<SVector<f64, N>>,
    row_scale: Vec<f64>,
    // Condensed vectors (length N_h M): gradient, H p, A^T w.
    g_cond: Vec<f64>,
    hp: Vec<f64>,
    atw: Vec<f64>,
    // Lifted vectors: rollout of p and dp, the quadratic part of the lifted gradient, the
    // row part, and the linear terms of the Newton system.
    dx: Vec<SVector<f64, N>>,
    ddx: Vec<SVector<f64, N>>,
    lx: Vec<SVector<f64, N>>,
    lu: Vec<SVector<f64, M>>,
    wx: Vec<SVector<f64, N>>,
    qh: Vec<SVector<f64, N>>,
    rh: Vec<SVector<f64, M>>,
    // The factor: Cholesky factors of the pivots R~_i, the gains K_i, the
    // regularisation of the last factor.
    chol: Vec<SMatrix<f64, M, M>>,
    gain: Vec<SMatrix<f64, M, N>>,
    reg: f64,
}

impl<const N: usize, const M: usize> RiccatiQp<N, M> {
    /// A workspace for horizon `h` (the only allocation); data zero, bounds and rows
    /// unbounded.
    pub(crate) fn new(h: usize) -> Self {
        let m = h * (1 + N);
        let xs = |len: usize| vec![SVector::<f64, N>::zeros(); len];
        let us = |len: usize| vec![SVector::<f64, M>::zeros(); len];
        let sys = Riccati {
            horizon: h,
            a: vec![SMatrix::zeros(); h],
            b: vec![SMatrix::zeros(); h],
            q_xx: vec![SMatrix::zeros(); h + 1],
            s_xu: vec![SMatrix::zeros(); h],
            r_uu: vec![SMatrix::zeros(); h],
            q_x: xs(h + 1),
            r_u: us(h),
            row: xs(h),
            gs: xs(h),
            row_scale: vec![1.0; m],
            g_cond: vec![0.0; h * M],
            hp: vec![0.0; h * M],
            atw: vec![0.0; h * M],
            dx: xs(h + 1),
            ddx: xs(h + 1),
            lx: xs(h + 1),
            lu: us(h),
            wx: xs(h + 1),
            qh: xs(h + 1),
            rh: us(h),
            chol: vec![SMatrix::identity(); h],
            gain: vec![SMatrix::zeros(); h],
            reg: 0.0,
        };
        InteriorPoint::with_system(sys, h * M, m)
    }
}

/// The barrier weights of the bounds (`db`, per input) and of the rows (`dr`, per row).
type Barrier<'a> = Option<(&'a [f64], &'a [f64])>;

impl<const N: usize, const M: usize> Riccati<N, M> {
    /// Index of the state-box row `r` of stage `i`.
    pub(crate) fn box_row(&self, i: usize, r: usize) -> usize {
        self.horizon + i * N + r
    }

    /// Whether the Riccati recursion of the bare Hessian (no barrier terms) with `shift`
    /// added to the diagonal of every `R_i` has positive definite pivots, i.e. whether the
    /// condensed Hessian plus `shift I` is positive definite (the convexifying test of the
    /// SQP, equivalent to a Cholesky factor of the condensed Hessian).
    pub(crate) fn factor_hessian(&mut self, shift: f64) -> bool {
        self.factor_with(None, shift)
    }

    /// The largest diagonal entry (in absolute value) of the condensed Hessian
    /// `H = S^T blkdiag(Q, S, R) S`: block `i` is `R_i + B_i^T L_{i+1} B_i` with the
    /// Lyapunov sum `L_N = Q_N`, `L_k = Q_k + A_k^T L_{k+1} A_k` (the cross terms `S_k`
    /// do not reach the diagonal blocks). Scales the convexifying shift as the condensed
    /// solver does.
    pub(crate) fn hessian_diag_max(&self) -> f64 {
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

    /// `Q^_i` for `i >= 1`: `Q_i` plus the barrier terms of the rows on `dx_i` (with the
    /// row weights `dr`).
    fn q_hat(&self, i: usize, dr: Option<&[f64]>) -> SMatrix<f64, N, N> {
        let mut q = self.q_xx[i];
        if let Some(dr) = dr {
            let s = i - 1;
            let d = dr[s];
            if d != 0.0 {
                q += self.gs[s] * self.gs[s].transpose() * d;
            }
            for r in 0..N {
                let k = self.box_row(s, r);
                let sc = self.row_scale[k];
                q[(r, r)] += dr[k] * sc * sc;
            }
        }
        q
    }

    /// The Riccati factorisation of the Newton matrix (with the `barrier` weights, if
    /// any, and `shift` on the diagonal of every pivot) into `chol`, `gain`. Returns
    /// `false` at a pivot that is not positive definite.
    fn factor_with(&mut self, barrier: Barrier<'_>, shift: f64) -> bool {
        let h = self.horizon;
        if h == 0 {
            return true;
        }
        let dr = barrier.map(|(_, dr)| dr);
        let mut pm = self.q_hat(h, dr);
        for i in (0..h).rev() {
            let btp = self.b[i].tr_mul(&pm);
            let mut rt = self.r_uu[i] + btp * self.b[i];
            for c in 0..M {
                rt[(c, c)] += shift + barrier.map_or(0.0, |(db, _)| db[i * M + c]);
            }
            let st = self.s_xu[i].transpose() + btp * self.a[i];
            let Some(l) = cholesky(&rt) else {
                return false;
            };
            let gain = -cholesky_solve(&l, &st);
            self.chol[i] = l;
            self.gain[i] = gain;
            if i > 0 {
                let next = self.q_hat(i, dr) + self.a[i].tr_mul(&pm) * self.a[i] + st.tr_mul(&gain);
                pm = (next + next.transpose()) * 0.5;
            }
        }
        true
    }

    /// Solve the Newton system with the factor for the linear terms `qh`, `rh`: `dp` (and
    /// its rollout `ddx`).
    fn newton_solve(&mut self, dp: &mut [f64]) {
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
            dp[i * M..(i + 1) * M].copy_from_slice(du.as_slice());
            self.ddx[i + 1] = self.a[i] * self.ddx[i] + self.b[i] * du;
        }
    }

    /// The rollout `dx_{i+1} = A_i dx_i + B_i p_i` from `dx_0 = 0` into `self.dx`.
    fn rollout_p(&mut self, p: &[f64]) {
        self.dx[0] = SVector::zeros();
        for i in 0..self.horizon {
            let u = SVector::<f64, M>::from_column_slice(&p[i * M..(i + 1) * M]);
            self.dx[i + 1] = self.a[i] * self.dx[i] + self.b[i] * u;
        }
    }

    /// The lifted gradient of the Lagrangian at `(dx, p)`: quadratic part
    /// `lx_i = Q_i dx_i + S_i p_i`, `lu_i = S_i^T dx_i + R_i p_i`, and the rows' part
    /// `wx_i = sum_rows a (y_hi - y_lo)` on `dx_i` (scaled rows and multipliers).
    fn lifted_gradient(&mut self, p: &[f64], y: Pair<'_>) {
        let h = self.horizon;
        for i in 0..=h {
            let mut gx = self.q_xx[i] * self.dx[i];
            if i < h {
                let u = SVector::<f64, M>::from_column_slice(&p[i * M..(i + 1) * M]);
                gx += self.s_xu[i] * u;
                self.lu[i] = self.s_xu[i].tr_mul(&self.dx[i]) + self.r_uu[i] * u;
            }
            self.lx[i] = gx;
            if i > 0 {
                let s = i - 1;
                let mut w = self.gs[s] * (y.hi[s] - y.lo[s]);
                for r in 0..N {
                    let k = self.box_row(s, r);
                    w[r] += self.row_scale[k] * (y.hi[k] - y.lo[k]);
                }
                self.wx[i] = w;
            } else {
                self.wx[i] = SVector::zeros();
            }
        }
    }
}

impl<const N: usize, const M: usize> KktSystem for Riccati<N, M> {
    /// Scale the rows to unit norm in `p` (`|S_{i+1}^T v|` from the Gram matrices of the
    /// sensitivities `G_{i+1} = A_i G_i A_i^T + B_i B_i^T`); the condensed gradient by an
    /// adjoint sweep.
    fn prepare(
        &mut self,
        rl: &[f64],
        ru: &[f64],
        rls: &mut [f64],
        rus: &mut [f64],
    ) -> Result<f64, QpStatus> {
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
                let (lo, hi) = (rl[k], ru[k]);
                self.row_scale[k] = 1.0;
                rls[k] = lo;
                rus[k] = hi;
                if r == N {
                    // A general row without a finite side is absent, whatever its data
                    // (the SQP's contraction rows are NaN when the contraction is off on
                    // the reference, `0 / 0`): zero, so that its `y = 0` terms (`g y`,
                    // `g b`, row values) stay finite, as the dense system skips it.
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
                    rls[k] = f64::NEG_INFINITY;
                    rus[k] = f64::INFINITY;
                    continue;
                }
                let sc = 1.0 / nrm;
                self.row_scale[k] = sc;
                rls[k] = lo * sc;
                rus[k] = hi * sc;
                if r == N {
                    self.gs[i] = self.row[i] * sc;
                }
            }
        }
        adjoint(
            &self.a,
            &self.b,
            &self.q_x,
            Some(&self.r_u),
            &mut self.g_cond,
        );
        Ok(1.0 + norm_inf(&self.g_cond))
    }

    fn row_scale(&self) -> &[f64] {
        &self.row_scale
    }

    /// Every row (cheap on the rollout): the rollout `dx` of `p`, then `g_i^T dx_{i+1}`
    /// and `dx_{i+1, r}`.
    fn row_values(&mut self, p: &[f64], _active: &[usize], out: &mut [f64]) {
        self.rollout_p(p);
        row_values(&self.gs, &self.row_scale, &self.dx, out);
    }

    /// The lifted gradient's quadratic part and row part, condensed by adjoint sweeps.
    fn dual_residual(
        &mut self,
        p: &[f64],
        z: Pair<'_>,
        y: Pair<'_>,
        _active: &[usize],
        rd: &mut [f64],
    ) -> f64 {
        self.lifted_gradient(p, y);
        adjoint(&self.a, &self.b, &self.lx, Some(&self.lu), &mut self.hp);
        adjoint(&self.a, &self.b, &self.wx, None, &mut self.atw);
        let mut term_max: f64 = 0.0;
        for j in 0..rd.len() {
            let zj = z.hi[j] - z.lo[j];
            rd[j] = self.g_cond[j] + zj + self.hp[j] + self.atw[j];
            term_max = term_max
                .max(self.hp[j].abs())
                .max(zj.abs())
                .max(self.atw[j].abs());
        }
        term_max
    }

    /// The barrier weights of the bounds on the diagonal of `R_i`, those of the box rows
    /// on the diagonal of `Q_{i+1}`, the general row's rank-one term on `Q_{i+1}`; then
    /// the recursion.
    fn factor(&mut self, db: &[f64], dr: &[f64], _active: &[usize], reg: f64) -> bool {
        self.reg = reg;
        self.factor_with(Some((db, dr)), reg)
    }

    fn diag_max(&self, db: &[f64]) -> f64 {
        let mut diag_max: f64 = 0.0;
        for i in 0..self.horizon {
            for c in 0..M {
                diag_max = diag_max.max((self.r_uu[i][(c, c)] + db[i * M + c]).abs());
            }
        }
        diag_max
    }

    fn refactor(&mut self, db: &[f64], dr: &[f64], _active: &[usize], shift: f64) -> bool {
        self.factor_with(Some((db, dr)), self.reg + shift)
    }

    /// The linear terms of the condensed system (`r_d + b_bounds + A^T b_rows`) in lifted
    /// form (`r_d` rebuilt from the lifted gradient of the last dual residual), then the
    /// Riccati solve.
    fn solve(
        &mut self,
        _rd: &[f64],
        bounds: BoundTerms<'_>,
        br: &[f64],
        _active: &[usize],
        dp: &mut [f64],
        adv: &mut [f64],
    ) {
        let h = self.horizon;
        for i in 0..=h {
            let mut q = self.lx[i] + self.q_x[i] + self.wx[i];
            if i > 0 {
                let s = i - 1;
                q += self.gs[s] * br[s];
                for r in 0..N {
                    let k = self.box_row(s, r);
                    q[r] += self.row_scale[k] * br[k];
                }
            }
            self.qh[i] = q;
        }
        for i in 0..h {
            let mut r_hat = self.lu[i] + self.r_u[i];
            for c in 0..M {
                let j = i * M + c;
                r_hat[c] += bounds.rhs(j, bounds.multiplier(j));
            }
            self.rh[i] = r_hat;
        }
        self.newton_solve(dp);
        row_values(&self.gs, &self.row_scale, &self.ddx, adv);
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
mod tests;
