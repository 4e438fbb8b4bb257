//! The one Mehrotra predictor-corrector iteration of the QP subproblems, generic over the
//! Newton system ([`KktSystem`]) as Clarabel's `IPSolver::solve` is generic over its
//! `KKTSystem`:
//!
//! ```text
//! min_p  1/2 p^T H p + g^T p   s.t.  lo <= p <= hi,  rl <= A p <= ru   (sides may be infinite)
//! ```
//!
//! [`InteriorPoint`] owns what does not depend on how `H` and `A` are held: the bounds
//! and row sides, the slacks and multipliers ([`Sides`], one for the bounds on `p`, one
//! for the rows), the residuals, the starting point, the stopping tests, the predictor,
//! the corrector and the step. The [`KktSystem`] holds `H`, `g` and `A` in its own form
//! and answers four questions: the row values `A v`, the dual residual
//! `H p + g + (z_hi - z_lo) + A^T (y_hi - y_lo)`, a factor of the Newton matrix
//! `K = H + diag(D_b) + A^T diag(D_r) A` (plus a regularising shift), and the solve with
//! that factor. The two systems: [`super::dense::Dense`] (condensed, dense Cholesky) and
//! [`super::riccati::Riccati`] (lifted, Riccati recursion).
//!
//! One iteration (`mu = s^T z / #sides` over the finite sides):
//! ```text
//! r_d = H p + g + (z_hi - z_lo) + A^T (y_hi - y_lo),  r_p = slack equations
//! stop when |r_d| <= dual_tolerance_factor tol scale, |r_p| <= tol, mu <= tol
//! factor K (on failure retry with the shift reg (1 + diag_max) growing 100-fold, 4 tries)
//! predictor: complementarity target 0;  sigma = (mu_aff / mu)^3
//! corrector: target max(sigma mu, centring_floor tol) - ds_aff dz_aff (same factor)
//! alpha = min(1, step_to_boundary * step to the boundary), common for primal and dual
//! ```
//! Rows are scaled to unit Euclidean norm in `p` by the system before the solve;
//! multipliers are returned in the caller's scaling.

use super::{QpSettings, QpStatus};
use crate::linalg::norm_inf;

/// The Newton system of the interior point: the QP's `H`, `g` and rows `A` in the form
/// the implementation keeps them, and the linear algebra on them. Rows are indexed as the
/// caller's; `active` lists the rows with a finite side after [`KktSystem::prepare`] (the
/// others have `y = 0` and never move).
pub(crate) trait KktSystem {
    /// Scale every row with a finite side to unit Euclidean norm in `p` and write its
    /// scaled sides into `rls`, `rus` (infinite where the row is absent, or is zero in `p`
    /// and satisfied by every `p`); the row scales are [`KktSystem::row_scale`]. Returns
    /// the gradient's scale `1 + |g|_inf` of the relative dual tolerance; `Err` with the
    /// status to return for a non-finite row (`NumericalFailure`) or a zero row that no
    /// `p` satisfies (`MaxIterations`).
    fn prepare(
        &mut self,
        rl: &[f64],
        ru: &[f64],
        rls: &mut [f64],
        rus: &mut [f64],
    ) -> Result<f64, QpStatus>;

    /// The scale applied to each row by [`KktSystem::prepare`] (1 for absent rows).
    fn row_scale(&self) -> &[f64];

    /// `out[r] = (A p)_r` of the scaled rows, for the `active` rows at least.
    fn row_values(&mut self, p: &[f64], active: &[usize], out: &mut [f64]);

    /// The dual residual `rd = H p + g + (z_hi - z_lo) + A^T (y_hi - y_lo)` (scaled rows)
    /// at the `p` of the last [`KktSystem::row_values`]; returns the largest term of the
    /// sum (the scale of the relative dual tolerance).
    fn dual_residual(
        &mut self,
        p: &[f64],
        z: Pair<'_>,
        y: Pair<'_>,
        active: &[usize],
        rd: &mut [f64],
    ) -> f64;

    /// Factor `K + reg I`, `K = H + diag(db) + A^T diag(dr) A`; `false` when it is not
    /// (numerically) positive definite.
    fn factor(&mut self, db: &[f64], dr: &[f64], active: &[usize], reg: f64) -> bool;

    /// The largest diagonal entry that scales the retry shift after a failed
    /// [`KktSystem::factor`].
    fn diag_max(&self, db: &[f64]) -> f64;

    /// Factor again with `shift` added to the diagonal of the last factored matrix.
    fn refactor(&mut self, db: &[f64], dr: &[f64], active: &[usize], shift: f64) -> bool;

    /// With the factor: `dp = -K^{-1} (rd + b + A^T br)` where `b_j` is
    /// [`BoundTerms::rhs`] of the bounds, and `adv = A dp` for the `active` rows.
    fn solve(
        &mut self,
        rd: &[f64],
        bounds: BoundTerms<'_>,
        br: &[f64],
        active: &[usize],
        dp: &mut [f64],
        adv: &mut [f64],
    );
}

/// Lower and upper multipliers of one kind of side.
#[derive(Clone, Copy)]
pub(crate) struct Pair<'a> {
    /// Multipliers of the lower sides.
    pub lo: &'a [f64],
    /// Multipliers of the upper sides.
    pub hi: &'a [f64],
}

/// The bounds' part of the Newton right-hand side, for [`KktSystem::solve`].
#[derive(Clone, Copy)]
pub(crate) struct BoundTerms<'a> {
    sides: &'a Sides,
    lo: &'a [f64],
    hi: &'a [f64],
}

impl BoundTerms<'_> {
    /// `init + (rc_lo + z_lo r_lo) / s_lo - (rc_hi + z_hi r_hi) / s_hi` over the finite
    /// sides of bound `j`: the elimination of the slack and multiplier directions.
    pub(crate) fn rhs(&self, j: usize, init: f64) -> f64 {
        self.sides.rhs(j, self.lo, self.hi, init)
    }

    /// The bound multipliers `z_hi - z_lo` of variable `j`.
    pub(crate) fn multiplier(&self, j: usize) -> f64 {
        self.sides.z_hi[j] - self.sides.z_lo[j]
    }
}

/// Slacks, multipliers, residuals, complementarity right-hand sides and directions of
/// one kind of side (the bounds on `p`, or the rows), lower and upper. A side that is not
/// finite has slack 1 and multiplier 0 and never moves.
#[derive(Debug, Clone)]
pub(crate) struct Sides {
    pub(super) s_lo: Vec<f64>,
    pub(super) s_hi: Vec<f64>,
    /// Multipliers of the lower sides (nonnegative).
    pub(super) z_lo: Vec<f64>,
    /// Multipliers of the upper sides (nonnegative).
    pub(super) z_hi: Vec<f64>,
    r_lo: Vec<f64>,
    r_hi: Vec<f64>,
    rc_lo: Vec<f64>,
    rc_hi: Vec<f64>,
    ds_lo: Vec<f64>,
    ds_hi: Vec<f64>,
    dz_lo: Vec<f64>,
    dz_hi: Vec<f64>,
}

impl Sides {
    fn new(len: usize) -> Self {
        let v = || vec![0.0; len];
        Self {
            s_lo: v(),
            s_hi: v(),
            z_lo: v(),
            z_hi: v(),
            r_lo: v(),
            r_hi: v(),
            rc_lo: v(),
            rc_hi: v(),
            ds_lo: v(),
            ds_hi: v(),
            dz_lo: v(),
            dz_hi: v(),
        }
    }

    /// Every side inactive: `s = 1`, `z = 0`, no residual, no direction.
    fn reset(&mut self) {
        self.s_lo.fill(1.0);
        self.s_hi.fill(1.0);
        for v in [
            &mut self.z_lo,
            &mut self.z_hi,
            &mut self.r_lo,
            &mut self.r_hi,
            &mut self.ds_lo,
            &mut self.ds_hi,
            &mut self.dz_lo,
            &mut self.dz_hi,
        ] {
            v.fill(0.0);
        }
    }

    /// The starting slacks and multipliers at the values `v`: finite sides get
    /// `s = max(slack, 1)`, `z = 1` (counted in `count`), the others `s = 1`, `z = 0`.
    fn start(
        &mut self,
        lo: &[f64],
        hi: &[f64],
        v: &[f64],
        idx: impl Iterator<Item = usize>,
        count: &mut usize,
    ) {
        for j in idx {
            init_side(
                lo[j].is_finite(),
                v[j] - lo[j],
                &mut self.s_lo[j],
                &mut self.z_lo[j],
                count,
            );
            init_side(
                hi[j].is_finite(),
                hi[j] - v[j],
                &mut self.s_hi[j],
                &mut self.z_hi[j],
                count,
            );
        }
    }

    /// Primal residuals `v - lo - s`, `hi - v - s` at the values `v`; the largest in
    /// `prim`, the complementarity sum `s^T z` added to `comp`.
    fn residuals(
        &mut self,
        lo: &[f64],
        hi: &[f64],
        v: &[f64],
        idx: impl Iterator<Item = usize>,
        prim: &mut f64,
        comp: &mut f64,
    ) {
        for j in idx {
            self.r_lo[j] = side_residual(lo[j].is_finite(), v[j] - lo[j] - self.s_lo[j]);
            self.r_hi[j] = side_residual(hi[j].is_finite(), hi[j] - v[j] - self.s_hi[j]);
            *prim = prim.max(self.r_lo[j].abs()).max(self.r_hi[j].abs());
            *comp += self.s_lo[j] * self.z_lo[j] + self.s_hi[j] * self.z_hi[j];
        }
    }

    /// Barrier weights `z_lo / s_lo + z_hi / s_hi` into `out`.
    fn weights(&self, idx: impl Iterator<Item = usize>, out: &mut [f64]) {
        for j in idx {
            out[j] = self.z_lo[j] / self.s_lo[j] + self.z_hi[j] / self.s_hi[j];
        }
    }

    /// The predictor's complementarity right-hand sides `s z` (target 0).
    fn predictor(&mut self, idx: impl Iterator<Item = usize>) {
        for j in idx {
            self.rc_lo[j] = self.s_lo[j] * self.z_lo[j];
            self.rc_hi[j] = self.s_hi[j] * self.z_hi[j];
        }
    }

    /// Adds the complementarity `s^T z` after a step `alpha` along the direction to `acc`.
    fn complementarity_after(&self, alpha: f64, idx: impl Iterator<Item = usize>, acc: &mut f64) {
        for j in idx {
            *acc += (self.s_lo[j] + alpha * self.ds_lo[j]) * (self.z_lo[j] + alpha * self.dz_lo[j]);
            *acc += (self.s_hi[j] + alpha * self.ds_hi[j]) * (self.z_hi[j] + alpha * self.dz_hi[j]);
        }
    }

    /// The corrector's right-hand sides `s z + ds_aff dz_aff - target` (finite sides).
    fn corrector(&mut self, lo: &[f64], hi: &[f64], target: f64, idx: impl Iterator<Item = usize>) {
        for j in idx {
            self.rc_lo[j] = corrector(
                lo[j].is_finite(),
                self.s_lo[j] * self.z_lo[j] + self.ds_lo[j] * self.dz_lo[j] - target,
            );
            self.rc_hi[j] = corrector(
                hi[j].is_finite(),
                self.s_hi[j] * self.z_hi[j] + self.ds_hi[j] * self.dz_hi[j] - target,
            );
        }
    }

    /// See [`BoundTerms::rhs`].
    fn rhs(&self, j: usize, lo: &[f64], hi: &[f64], init: f64) -> f64 {
        let mut b = init;
        if lo[j].is_finite() {
            b += (self.rc_lo[j] + self.z_lo[j] * self.r_lo[j]) / self.s_lo[j];
        }
        if hi[j].is_finite() {
            b -= (self.rc_hi[j] + self.z_hi[j] * self.r_hi[j]) / self.s_hi[j];
        }
        b
    }

    /// The slack and multiplier directions from the direction `dv` of the values.
    fn directions(&mut self, lo: &[f64], hi: &[f64], dv: &[f64], idx: impl Iterator<Item = usize>) {
        for j in idx {
            if lo[j].is_finite() {
                self.ds_lo[j] = dv[j] + self.r_lo[j];
                self.dz_lo[j] = -(self.rc_lo[j] + self.z_lo[j] * self.ds_lo[j]) / self.s_lo[j];
            } else {
                self.ds_lo[j] = 0.0;
                self.dz_lo[j] = 0.0;
            }
            if hi[j].is_finite() {
                self.ds_hi[j] = self.r_hi[j] - dv[j];
                self.dz_hi[j] = -(self.rc_hi[j] + self.z_hi[j] * self.ds_hi[j]) / self.s_hi[j];
            } else {
                self.ds_hi[j] = 0.0;
                self.dz_hi[j] = 0.0;
            }
        }
    }

    /// The largest step `<= alpha` that keeps every slack and multiplier nonnegative.
    fn limit(&self, idx: impl Iterator<Item = usize>, mut alpha: f64) -> f64 {
        let mut limit = |v: f64, dv: f64| {
            if dv < 0.0 {
                alpha = alpha.min(-v / dv);
            }
        };
        for j in idx {
            limit(self.s_lo[j], self.ds_lo[j]);
            limit(self.z_lo[j], self.dz_lo[j]);
            limit(self.s_hi[j], self.ds_hi[j]);
            limit(self.z_hi[j], self.dz_hi[j]);
        }
        alpha
    }

    /// Step `alpha` along the directions (finite sides).
    fn step(&mut self, lo: &[f64], hi: &[f64], alpha: f64, idx: impl Iterator<Item = usize>) {
        for j in idx {
            if lo[j].is_finite() {
                self.s_lo[j] += alpha * self.ds_lo[j];
                self.z_lo[j] += alpha * self.dz_lo[j];
            }
            if hi[j].is_finite() {
                self.s_hi[j] += alpha * self.ds_hi[j];
                self.z_hi[j] += alpha * self.dz_hi[j];
            }
        }
    }
}

/// A QP in the form of its Newton system `K` (see the module documentation), with the
/// bounds, row sides, solution and scratch of the interior point, allocated once.
#[derive(Debug, Clone)]
pub(crate) struct InteriorPoint<K> {
    /// The Newton system holding `H`, `g` and the rows `A`.
    pub sys: K,
    /// Bounds on `p` (infinite sides are ignored).
    pub lo: Vec<f64>,
    /// See `lo`.
    pub hi: Vec<f64>,
    /// Row sides in the caller's scaling (infinite sides are ignored; not modified).
    pub rl: Vec<f64>,
    /// See `rl`.
    pub ru: Vec<f64>,
    /// Primal solution.
    pub p: Vec<f64>,
    // Bounds on p and rows: slacks, multipliers (bounds z, rows y), directions.
    bounds: Sides,
    rows: Sides,
    // Scaled row sides and the rows with a finite one.
    rls: Vec<f64>,
    rus: Vec<f64>,
    active: Vec<usize>,
    // Dual residual, direction of p, A p, A dp, barrier weights, row right-hand sides.
    rd: Vec<f64>,
    dp: Vec<f64>,
    av: Vec<f64>,
    adv: Vec<f64>,
    db: Vec<f64>,
    dr: Vec<f64>,
    br: Vec<f64>,
}

impl<K: KktSystem> InteriorPoint<K> {
    /// The interior point of `sys` for `n` variables and `m` rows (bounds and sides
    /// infinite).
    pub(crate) fn with_system(sys: K, n: usize, m: usize) -> Self {
        Self {
            sys,
            lo: vec![f64::NEG_INFINITY; n],
            hi: vec![f64::INFINITY; n],
            rl: vec![f64::NEG_INFINITY; m],
            ru: vec![f64::INFINITY; m],
            p: vec![0.0; n],
            bounds: Sides::new(n),
            rows: Sides::new(m),
            rls: vec![0.0; m],
            rus: vec![0.0; m],
            active: Vec::with_capacity(m),
            rd: vec![0.0; n],
            dp: vec![0.0; n],
            av: vec![0.0; m],
            adv: vec![0.0; m],
            db: vec![0.0; n],
            dr: vec![0.0; m],
            br: vec![0.0; m],
        }
    }

    /// Multipliers of the lower and upper bounds on `p` (nonnegative).
    pub(crate) fn bound_multipliers(&self) -> (&[f64], &[f64]) {
        (&self.bounds.z_lo, &self.bounds.z_hi)
    }

    /// Multipliers of the lower and upper row sides (nonnegative, the caller's scaling).
    pub(crate) fn row_multipliers(&self) -> (&[f64], &[f64]) {
        (&self.rows.z_lo, &self.rows.z_hi)
    }

    /// Solve the QP; returns the status and the iteration count. The solution is in `p`,
    /// the multipliers in [`Self::bound_multipliers`] and [`Self::row_multipliers`].
    pub(crate) fn solve(&mut self, settings: &QpSettings) -> (QpStatus, usize) {
        let (n, m) = (self.p.len(), self.rl.len());
        let g_scale = match self
            .sys
            .prepare(&self.rl, &self.ru, &mut self.rls, &mut self.rus)
        {
            Ok(scale) => scale,
            Err(status) => return (status, 0),
        };
        // Initial point: p inside the bounds, slacks at least one, multipliers one.
        for j in 0..n {
            let (lo, hi) = (self.lo[j], self.hi[j]);
            self.p[j] = if lo.is_finite() && hi.is_finite() {
                0.0f64.clamp(lo.min(hi), hi.max(lo))
            } else {
                0.0
            };
        }
        let mut sides = 0usize;
        self.bounds
            .start(&self.lo, &self.hi, &self.p, 0..n, &mut sides);
        // Rows: every one starts inactive; those with a finite side are listed in
        // `active` and started from the row values.
        self.rows.reset();
        self.dr.fill(0.0);
        self.br.fill(0.0);
        self.active.clear();
        for r in 0..m {
            if self.rls[r].is_finite() || self.rus[r].is_finite() {
                self.active.push(r);
            }
        }
        self.sys.row_values(&self.p, &self.active, &mut self.av);
        self.rows.start(
            &self.rls,
            &self.rus,
            &self.av,
            self.active.iter().copied(),
            &mut sides,
        );
        let sides_f = sides.max(1) as f64;
        let mut status = QpStatus::MaxIterations;
        let mut iter = 0;
        let mut last = (f64::INFINITY, f64::INFINITY, f64::INFINITY);
        while iter < settings.max_iterations {
            // Residuals; the dual tolerance is relative to the largest term of the
            // stationarity sum (round-off in H p and A^T y bounds what is attainable).
            self.sys.row_values(&self.p, &self.active, &mut self.av);
            let z = Pair {
                lo: &self.bounds.z_lo,
                hi: &self.bounds.z_hi,
            };
            let y = Pair {
                lo: &self.rows.z_lo,
                hi: &self.rows.z_hi,
            };
            let term_max = self
                .sys
                .dual_residual(&self.p, z, y, &self.active, &mut self.rd);
            let (mut prim, mut comp) = (0.0f64, 0.0);
            self.bounds
                .residuals(&self.lo, &self.hi, &self.p, 0..n, &mut prim, &mut comp);
            self.rows.residuals(
                &self.rls,
                &self.rus,
                &self.av,
                self.active.iter().copied(),
                &mut prim,
                &mut comp,
            );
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
            // Factor K = H + diag(Db) + A^T diag(Dr) A + reg I; on a numerically
            // indefinite K (huge barrier weights late in the solve) retry with a growing
            // diagonal shift.
            self.bounds.weights(0..n, &mut self.db);
            self.rows.weights(self.active.iter().copied(), &mut self.dr);
            let reg = settings.regularisation;
            let mut factored = self.sys.factor(&self.db, &self.dr, &self.active, reg);
            if !factored {
                let mut shift = reg * (1.0 + self.sys.diag_max(&self.db));
                for _ in 0..4 {
                    factored = self.sys.refactor(&self.db, &self.dr, &self.active, shift);
                    if factored {
                        break;
                    }
                    shift *= 100.0;
                }
            }
            if !factored {
                status = QpStatus::NumericalFailure;
                break;
            }
            // Predictor.
            self.bounds.predictor(0..n);
            self.rows.predictor(self.active.iter().copied());
            self.direction();
            let alpha_aff = self.max_step();
            let mut comp_aff = 0.0;
            self.bounds
                .complementarity_after(alpha_aff, 0..n, &mut comp_aff);
            self.rows
                .complementarity_after(alpha_aff, self.active.iter().copied(), &mut comp_aff);
            let mu_aff = (comp_aff / sides_f).max(0.0);
            let sigma = (mu_aff / mu).powi(3).clamp(0.0, 1.0);
            // Floor on the centring target: driving mu far below the tolerance only makes
            // K ill-conditioned (barrier weights ~ 1/mu) and stalls the dual residual.
            let target = (sigma * mu).max(settings.centring_floor * settings.tolerance);
            // Corrector: rc = s z + ds_aff dz_aff - sigma mu (on finite sides only).
            self.bounds.corrector(&self.lo, &self.hi, target, 0..n);
            self.rows
                .corrector(&self.rls, &self.rus, target, self.active.iter().copied());
            self.direction();
            let alpha = (settings.step_to_boundary * self.max_step()).min(1.0);
            for j in 0..n {
                self.p[j] += alpha * self.dp[j];
            }
            self.bounds.step(&self.lo, &self.hi, alpha, 0..n);
            self.rows
                .step(&self.rls, &self.rus, alpha, self.active.iter().copied());
        }
        // Stalled at round-off level (ill-conditioned K near the solution): accept an
        // iterate that meets a looser tolerance.
        if status != QpStatus::Solved {
            let loose = settings.acceptable_factor * settings.tolerance;
            if last.0 <= loose && last.1 <= loose && last.2 <= loose {
                status = QpStatus::Solved;
            }
        }
        // Multipliers back to the caller's row scaling.
        let scale = self.sys.row_scale();
        for r in 0..m {
            self.rows.z_lo[r] *= scale[r];
            self.rows.z_hi[r] *= scale[r];
        }
        (status, iter)
    }

    /// The Newton direction for the current complementarity right-hand sides, with the
    /// factor of `K` held by the system.
    fn direction(&mut self) {
        for &r in &self.active {
            self.br[r] = self.rows.rhs(r, &self.rls, &self.rus, 0.0);
        }
        let bounds = BoundTerms {
            sides: &self.bounds,
            lo: &self.lo,
            hi: &self.hi,
        };
        self.sys.solve(
            &self.rd,
            bounds,
            &self.br,
            &self.active,
            &mut self.dp,
            &mut self.adv,
        );
        let n = self.p.len();
        self.bounds.directions(&self.lo, &self.hi, &self.dp, 0..n);
        self.rows
            .directions(&self.rls, &self.rus, &self.adv, self.active.iter().copied());
    }

    /// The largest `alpha <= 1` keeping every slack and multiplier nonnegative.
    fn max_step(&self) -> f64 {
        let alpha = self.bounds.limit(0..self.p.len(), 1.0);
        self.rows.limit(self.active.iter().copied(), alpha).max(0.0)
    }
}

/// Initial slack/multiplier of one side: finite sides get `s = max(slack, 1)`, `z = 1`;
/// the others `s = 1`, `z = 0` (and never move).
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
