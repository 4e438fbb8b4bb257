//! The SDP of the synthesis, assembled directly in clarabel's conic form
//!
//! ```text
//! minimise c^T z   subject to   s = b - A z in K = PSD(d_1) x ... x PSD(d_k),
//! ```
//!
//! one PSD triangle cone per LMI block (per sample point for eq. tractable_con or eq. LMI_dd,
//! per distinct point for each of the bounds `W - w_lo I >= 0`, `w_hi I - W >= 0`).
//! A symmetric block `F(z) = F_0 + sum_v z_v F_v` enters as `svec(F(z))`, clarabel's
//! vectorisation: the upper triangle, column by column (`(0,0), (0,1), (1,1), (0,2), ...`),
//! with the off-diagonal entries scaled by `sqrt(2)` so that `<svec X, svec Y> = tr(X Y)`.
//! Hence `b = svec(F_0)` and column `v` of `A` is `-svec(F_v)`.
//!
//! The decision vector `z` holds the upper triangles of the coefficients `W_j` (symmetric),
//! the entries of the coefficients `L_j`, `w_hi` and, for the L2-gain objective,
//! `gamma = alpha^2`.

use std::collections::HashSet;
use std::f64::consts::SQRT_2;
use std::time::Instant;

use clarabel::algebra::CscMatrix;
use clarabel::solver::{DefaultSettings, DefaultSolver, IPSolver, SolverStatus, SupportedConeT};
use nalgebra::SMatrix;

use crate::grid::Sample;
use crate::{MetricError, Monomials, PolyMatrix, SolveStatus, SolverSettings};

/// The number of entries of the upper triangle of a `d x d` matrix.
pub(crate) const fn tri(d: usize) -> usize {
    d * (d + 1) / 2
}

/// The position of entry `(i, k)`, `i <= k`, in clarabel's svec (upper triangle, by column).
pub(crate) const fn svec_index(i: usize, k: usize) -> usize {
    k * (k + 1) / 2 + i
}

/// The symmetric matrix of an svec (the inverse of clarabel's vectorisation).
#[cfg(test)]
pub(crate) fn smat(v: &[f64], d: usize) -> nalgebra::DMatrix<f64> {
    let mut m = nalgebra::DMatrix::zeros(d, d);
    for k in 0..d {
        for i in 0..=k {
            let idx = svec_index(i, k);
            let val = v.get(idx).copied().unwrap_or(f64::NAN);
            if i == k {
                m[(i, i)] = val;
            } else {
                m[(i, k)] = val / SQRT_2;
                m[(k, i)] = val / SQRT_2;
            }
        }
    }
    m
}

/// Where each decision variable lives in `z`.
#[derive(Debug, Clone, PartialEq)]
pub(crate) struct Layout {
    pub(crate) n: usize,
    pub(crate) m: usize,
    pub(crate) p: usize,
    pub(crate) w_basis: Monomials,
    pub(crate) l_basis: Monomials,
    /// Number of `W` variables (`len(phi) * n (n + 1) / 2`).
    pub(crate) n_w: usize,
    /// Number of `L` variables (`len(psi) * m * n`).
    pub(crate) n_l: usize,
    /// Index of `w_hi`.
    pub(crate) w_hi: usize,
    /// Index of `gamma = alpha^2` (L2-gain objective only).
    pub(crate) gamma: Option<usize>,
    /// Total number of variables.
    pub(crate) n_vars: usize,
}

impl Layout {
    pub(crate) fn new(
        n: usize,
        m: usize,
        p: usize,
        w_basis: Monomials,
        l_basis: Monomials,
        l2: bool,
    ) -> Self {
        let n_w = w_basis.len() * tri(n);
        let n_l = l_basis.len() * m * n;
        let w_hi = n_w + n_l;
        let gamma = l2.then_some(w_hi + 1);
        let n_vars = w_hi + 1 + usize::from(l2);
        Self {
            n,
            m,
            p,
            w_basis,
            l_basis,
            n_w,
            n_l,
            w_hi,
            gamma,
            n_vars,
        }
    }

    /// Index of the variable `(W_j)_{ab} = (W_j)_{ba}`, `a <= b`.
    pub(crate) fn w_var(&self, j: usize, a: usize, b: usize) -> usize {
        j * tri(self.n) + svec_index(a, b)
    }

    /// Index of the variable `(L_j)_{rc}`.
    pub(crate) fn l_var(&self, j: usize, r: usize, c: usize) -> usize {
        self.n_w + j * self.m * self.n + c * self.m + r
    }

    /// The polynomial matrices `W(x), L(x)` of a decision vector.
    ///
    /// # Errors
    /// [`MetricError::DimensionMismatch`] for a vector of the wrong length,
    /// [`MetricError::InvalidSettings`] for non-finite entries.
    pub(crate) fn decode<const N: usize, const M: usize>(
        &self,
        z: &[f64],
    ) -> Result<(PolyMatrix<N, N>, PolyMatrix<M, N>), MetricError> {
        if z.len() != self.n_vars || self.n != N || self.m != M {
            return Err(MetricError::DimensionMismatch {
                what: "SDP solution vector",
                expected: self.n_vars,
                got: z.len(),
            });
        }
        let w: Vec<SMatrix<f64, N, N>> = (0..self.w_basis.len())
            .map(|j| {
                SMatrix::from_fn(|a, b| {
                    let (a, b) = if a <= b { (a, b) } else { (b, a) };
                    z[self.w_var(j, a, b)]
                })
            })
            .collect();
        let l: Vec<SMatrix<f64, M, N>> = (0..self.l_basis.len())
            .map(|j| SMatrix::from_fn(|r, c| z[self.l_var(j, r, c)]))
            .collect();
        Ok((
            PolyMatrix::new(self.w_basis.clone(), w)?,
            PolyMatrix::new(self.l_basis.clone(), l)?,
        ))
    }
}

/// What an LMI block of the assembled problem stands for.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(crate) enum BlockKind {
    /// eq. tractable_con at sample `i` (`2n x 2n`).
    Contraction(usize),
    /// eq. LMI_dd at sample `i` (`(3n + p) x (3n + p)`).
    L2Gain(usize),
    /// `W(y) - w_lo I >= 0` at the state (`next == false`) or next state of sample `i`.
    Lower { sample: usize, next: bool },
    /// `w_hi I - W(y) >= 0`, as `Lower`.
    Upper { sample: usize, next: bool },
}

/// One PSD block: its kind, first row in `A, b` and matrix dimension.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(crate) struct Block {
    pub(crate) kind: BlockKind,
    pub(crate) row0: usize,
    pub(crate) dim: usize,
}

/// The assembled conic problem.
#[derive(Debug, Clone)]
pub(crate) struct Problem {
    pub(crate) n_vars: usize,
    pub(crate) rows: Vec<usize>,
    pub(crate) cols: Vec<usize>,
    pub(crate) vals: Vec<f64>,
    pub(crate) b: Vec<f64>,
    pub(crate) c: Vec<f64>,
    pub(crate) blocks: Vec<Block>,
}

impl Problem {
    /// `s = b - A z` (for tests and diagnostics).
    #[cfg(test)]
    pub(crate) fn slack(&self, z: &[f64]) -> Vec<f64> {
        let mut s = self.b.clone();
        for ((&r, &c), &v) in self.rows.iter().zip(&self.cols).zip(&self.vals) {
            s[r] -= v * z[c];
        }
        s
    }
}

/// Writes the entries of one symmetric block into the triplets and `b`.
struct Sink<'a> {
    p: &'a mut Problem,
    row0: usize,
}

impl Sink<'_> {
    /// Coefficient `val` of variable `v` at entry `(i, k)` (either order: the block is
    /// symmetric, so call this once per unordered pair).
    fn var(&mut self, v: usize, i: usize, k: usize, val: f64) {
        if val == 0.0 {
            return;
        }
        let (i, k) = if i <= k { (i, k) } else { (k, i) };
        let scale = if i == k { 1.0 } else { SQRT_2 };
        self.p.rows.push(self.row0 + svec_index(i, k));
        self.p.cols.push(v);
        self.p.vals.push(-scale * val);
    }

    /// Constant `val` at entry `(i, k)` (once per unordered pair).
    fn constant(&mut self, i: usize, k: usize, val: f64) {
        let (i, k) = if i <= k { (i, k) } else { (k, i) };
        let scale = if i == k { 1.0 } else { SQRT_2 };
        if let Some(e) = self.p.b.get_mut(self.row0 + svec_index(i, k)) {
            *e += scale * val;
        }
    }
}

/// The data the assembly needs besides the samples.
#[derive(Debug, Clone, Copy)]
pub(crate) struct AssemblyData {
    pub(crate) beta: f64,
    /// Absolute LMI margin `eps` (`>= eps I`).
    pub(crate) eps: f64,
    pub(crate) w_lo: f64,
    /// Objective weight of `w_hi` (the objective's coefficient of `gamma` is 1 when present).
    pub(crate) w_hi_cost: f64,
}

impl Problem {
    fn new(n_vars: usize) -> Self {
        Self {
            n_vars,
            rows: Vec::new(),
            cols: Vec::new(),
            vals: Vec::new(),
            b: Vec::new(),
            c: vec![0.0; n_vars],
            blocks: Vec::new(),
        }
    }

    fn open_block(&mut self, kind: BlockKind, dim: usize) -> Sink<'_> {
        let row0 = self.b.len();
        self.b.resize(row0 + tri(dim), 0.0);
        self.blocks.push(Block { kind, row0, dim });
        Sink { p: self, row0 }
    }
}

/// Assemble eq. tractable_con (or eq. LMI_dd when the layout has `gamma`) at every sample,
/// and the bounds `w_lo I <= W <= w_hi I` at every sample's state and next state
/// (deduplicated on the coordinates `W` depends on).
pub(crate) fn assemble<const N: usize, const M: usize, const P: usize>(
    layout: &Layout,
    samples: &[Sample<N, M, P>],
    data: &AssemblyData,
) -> Problem {
    let mut prob = Problem::new(layout.n_vars);
    if let Some(c) = prob.c.get_mut(layout.w_hi) {
        *c = data.w_hi_cost;
    }
    if let Some(g) = layout.gamma {
        if let Some(c) = prob.c.get_mut(g) {
            *c = 1.0;
        }
    }
    let nw = layout.w_basis.len();
    let nl = layout.l_basis.len();
    let mut phi_x = vec![0.0; nw];
    let mut phi_next = vec![0.0; nw];
    let mut psi_x = vec![0.0; nl];
    let mut seen: HashSet<Vec<u64>> = HashSet::new();
    let key = |y: &[f64]| -> Vec<u64> {
        layout
            .w_basis
            .vars()
            .iter()
            .map(|&i| y.get(i).map_or(0, |v| v.to_bits()))
            .collect()
    };
    for (si, s) in samples.iter().enumerate() {
        let x = s.x.as_slice();
        let xn = s.x_next.as_slice();
        for j in 0..nw {
            phi_x[j] = layout.w_basis.value(j, x);
            phi_next[j] = layout.w_basis.value(j, xn);
        }
        for j in 0..nl {
            psi_x[j] = layout.l_basis.value(j, x);
        }
        lmi_block(layout, s, data, si, &phi_x, &phi_next, &psi_x, &mut prob);
        for (next, y, phi) in [(false, x, &phi_x), (true, xn, &phi_next)] {
            if !seen.insert(key(y)) {
                continue;
            }
            bound_blocks(layout, data, si, next, phi, &mut prob);
        }
    }
    prob
}

/// The block of eq. tractable_con,
/// `[[W_+, A W + B_u L], [(A W + B_u L)^T, (1 - beta) W]] - eps I`, or of eq. LMI_dd,
/// `[[W_+, A W + B_u L, B_nu, 0], [., (1 - beta) W, 0, W], [., ., gamma I, 0],
/// [., ., ., I]] - eps I`, at one sample.
fn lmi_block<const N: usize, const M: usize, const P: usize>(
    layout: &Layout,
    s: &Sample<N, M, P>,
    data: &AssemblyData,
    si: usize,
    phi_x: &[f64],
    phi_next: &[f64],
    psi_x: &[f64],
    prob: &mut Problem,
) {
    let n = N;
    let p = P;
    let l2 = layout.gamma;
    let (kind, dim) = match l2 {
        Some(_) => (BlockKind::L2Gain(si), 3 * n + p),
        None => (BlockKind::Contraction(si), 2 * n),
    };
    let a = &s.jac.a;
    let bu = &s.jac.b_u;
    let bnu = &s.jac.b_nu;
    let beta = data.beta;
    let mut sink = prob.open_block(kind, dim);
    let id0 = 2 * n + p; // first row of the identity block of eq. LMI_dd
    for (j, (&fx, &fn_)) in phi_x.iter().zip(phi_next).enumerate() {
        for b in 0..n {
            for a_ in 0..=b {
                let v = layout.w_var(j, a_, b);
                // W_+ block: phi_j(x_+) E_ab.
                sink.var(v, a_, b, fn_);
                // (1 - beta) W block.
                sink.var(v, n + a_, n + b, (1.0 - beta) * fx);
                // A W block: phi_j(x) A E_ab, A E_ab = A[:, a] e_b^T + A[:, b] e_a^T.
                for r in 0..n {
                    sink.var(v, r, n + b, fx * a[(r, a_)]);
                    if a_ != b {
                        sink.var(v, r, n + a_, fx * a[(r, b)]);
                    }
                }
                if l2.is_some() {
                    // The W block coupling (1 - beta) W and I in eq. LMI_dd.
                    sink.var(v, n + a_, id0 + b, fx);
                    if a_ != b {
                        sink.var(v, n + b, id0 + a_, fx);
                    }
                }
            }
        }
    }
    // B_u L block: psi_j(x) B_u e_r e_c^T.
    for (j, &gx) in psi_x.iter().enumerate() {
        for c in 0..n {
            for r in 0..layout.m {
                let v = layout.l_var(j, r, c);
                for row in 0..n {
                    sink.var(v, row, n + c, gx * bu[(row, r)]);
                }
            }
        }
    }
    if let Some(g) = l2 {
        for q in 0..p {
            sink.var(g, 2 * n + q, 2 * n + q, 1.0);
            for row in 0..n {
                sink.constant(row, 2 * n + q, bnu[(row, q)]);
            }
        }
        for i in 0..n {
            sink.constant(id0 + i, id0 + i, 1.0);
        }
    }
    for i in 0..dim {
        sink.constant(i, i, -data.eps);
    }
}

/// `W(y) - w_lo I >= 0` and `w_hi I - W(y) >= 0` at one point `y` with basis values `phi`.
fn bound_blocks(
    layout: &Layout,
    data: &AssemblyData,
    sample: usize,
    next: bool,
    phi: &[f64],
    prob: &mut Problem,
) {
    let n = layout.n;
    for upper in [false, true] {
        let kind = if upper {
            BlockKind::Upper { sample, next }
        } else {
            BlockKind::Lower { sample, next }
        };
        let sign = if upper { -1.0 } else { 1.0 };
        let mut sink = prob.open_block(kind, n);
        for (j, &f) in phi.iter().enumerate() {
            for b in 0..n {
                for a in 0..=b {
                    sink.var(layout.w_var(j, a, b), a, b, sign * f);
                }
            }
        }
        for i in 0..n {
            if upper {
                sink.var(layout.w_hi, i, i, 1.0);
            } else {
                sink.constant(i, i, -data.w_lo);
            }
        }
    }
}

/// The mapped status of one clarabel solve.
fn status_from_clarabel(s: SolverStatus) -> SolveStatus {
    match s {
        SolverStatus::Solved => SolveStatus::Solved,
        SolverStatus::AlmostSolved => SolveStatus::AlmostSolved,
        SolverStatus::PrimalInfeasible | SolverStatus::AlmostPrimalInfeasible => {
            SolveStatus::Infeasible
        }
        SolverStatus::MaxIterations | SolverStatus::MaxTime => SolveStatus::IterationLimit,
        _ => SolveStatus::NumericalTrouble,
    }
}

/// What one clarabel solve returned.
#[derive(Debug, Clone)]
pub(crate) struct SolveOutcome {
    pub(crate) status: SolveStatus,
    pub(crate) clarabel_status: String,
    pub(crate) z: Vec<f64>,
    pub(crate) objective: f64,
    pub(crate) iterations: u32,
    /// clarabel's own solve time (s).
    pub(crate) solve_time_s: f64,
    /// Setup + solve wall time (s).
    pub(crate) wall_time_s: f64,
}

/// The assembled problem in the form clarabel solves, `A z + s = b` with `s` in a product
/// of cones, `A` as triplets.
#[derive(Debug, Clone, PartialEq)]
pub(crate) struct ConicData {
    /// The row of each nonzero entry of `A`.
    pub(crate) a_rows: Vec<usize>,
    /// The column (decision variable) of each nonzero entry of `A`.
    pub(crate) a_cols: Vec<usize>,
    /// The value of each nonzero entry of `A`.
    pub(crate) a_values: Vec<f64>,
    /// The vector `b`.
    pub(crate) b_vector: Vec<f64>,
    /// The cone of each block, in the order of the blocks' rows.
    pub(crate) cones: Vec<SupportedConeT<f64>>,
}

/// The cones of the blocks and the rows of `A` and `b` in clarabel's order. Blocks of
/// dimension 2 become second-order cones, which are much cheaper for clarabel than
/// 2 x 2 PSD cones: `[[a, b], [b, c]] >= 0` iff `(a + c, a - c, 2 b)` lies in the cone
/// `{(t, y) : t >= |y|}`; with the svec `(a, sqrt(2) b, c)` that is the map
/// `(s_0 + s_2, s_0 - s_2, sqrt(2) s_1)`. Blocks of dimension 1 are nonnegative cones.
pub(crate) fn conic_data(prob: &Problem) -> ConicData {
    let mut cones = Vec::with_capacity(prob.blocks.len());
    // For every svec row inside a 2 x 2 block: the block's first row.
    let mut soc_start: Vec<Option<usize>> = vec![None; prob.b.len()];
    let mut b = prob.b.clone();
    for blk in &prob.blocks {
        match blk.dim {
            1 => cones.push(SupportedConeT::NonnegativeConeT(1)),
            2 => {
                cones.push(SupportedConeT::SecondOrderConeT(3));
                let r0 = blk.row0;
                if let (Some(&s0), Some(&s1), Some(&s2)) =
                    (prob.b.get(r0), prob.b.get(r0 + 1), prob.b.get(r0 + 2))
                {
                    b[r0] = s0 + s2;
                    b[r0 + 1] = s0 - s2;
                    b[r0 + 2] = SQRT_2 * s1;
                }
                for e in soc_start.iter_mut().skip(r0).take(3) {
                    *e = Some(r0);
                }
            }
            d => cones.push(SupportedConeT::PSDTriangleConeT(d)),
        }
    }
    let mut rows = Vec::with_capacity(prob.rows.len() * 2);
    let mut cols = Vec::with_capacity(prob.rows.len() * 2);
    let mut vals = Vec::with_capacity(prob.rows.len() * 2);
    for ((&r, &c), &v) in prob.rows.iter().zip(&prob.cols).zip(&prob.vals) {
        let mut push = |row: usize, val: f64| {
            rows.push(row);
            cols.push(c);
            vals.push(val);
        };
        match soc_start.get(r).copied().flatten() {
            None => push(r, v),
            Some(r0) => match r - r0 {
                0 => {
                    push(r0, v);
                    push(r0 + 1, v);
                }
                1 => push(r0 + 2, SQRT_2 * v),
                _ => {
                    push(r0, v);
                    push(r0 + 1, -v);
                }
            },
        }
    }
    ConicData {
        a_rows: rows,
        a_cols: cols,
        a_values: vals,
        b_vector: b,
        cones,
    }
}

/// Solve the assembled problem with clarabel.
///
/// # Errors
/// [`MetricError::Solver`] when clarabel rejects the data or the settings.
pub(crate) fn solve(
    prob: &Problem,
    settings: &SolverSettings,
) -> Result<SolveOutcome, MetricError> {
    let start = Instant::now();
    let conic = conic_data(prob);
    let a = CscMatrix::new_from_triplets(
        conic.b_vector.len(),
        prob.n_vars,
        conic.a_rows,
        conic.a_cols,
        conic.a_values,
    );
    let n = prob.n_vars;
    let p = CscMatrix::zeros((n, n));
    let cs = DefaultSettings::<f64> {
        max_iter: settings.max_iter,
        time_limit: if settings.time_limit_s > 0.0 {
            settings.time_limit_s
        } else {
            f64::INFINITY
        },
        verbose: settings.verbose,
        tol_gap_abs: settings.tol_gap,
        tol_gap_rel: settings.tol_gap,
        tol_feas: settings.tol_feas,
        ..DefaultSettings::default()
    };
    let mut solver = DefaultSolver::new(&p, &prob.c, &a, &conic.b_vector, &conic.cones, cs)
        .map_err(|e| MetricError::Solver(e.to_string()))?;
    solver.solve();
    let sol = &solver.solution;
    Ok(SolveOutcome {
        status: status_from_clarabel(sol.status),
        clarabel_status: format!("{:?}", sol.status),
        z: sol.x.clone(),
        objective: sol.obj_val,
        iterations: sol.iterations,
        solve_time_s: sol.solve_time,
        wall_time_s: start.elapsed().as_secs_f64(),
    })
}
