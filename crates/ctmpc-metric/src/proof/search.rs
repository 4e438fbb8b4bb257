//! Branch and bound over cells: a second-order bound per cell, bisection of the cells it
//! cannot decide.
//!
//! On a cell `C = c + [-h, h]^d` (the `d` coordinates the matrix `G` depends on):
//!
//! ```text
//! G(z) = G(c) + sum_i dG_i(c) (z_i - c_i) + R(z),
//! |R_kl(z)| <= r_kl = 1/2 sum_ij mag([d2G_kl / dz_i dz_j](C)) h_i h_j     (Taylor, Lagrange form)
//! G(z) = sum_v theta_v (G(c) + sum_i dG_i(c) s_vi h_i + R(z))            (z - c in the box hull)
//! lambda_min(G(z)) >= min_v lambda_min over [G(c) + sum_i dG_i(c) s_vi h_i +- r]
//! ```
//!
//! The last line holds because `lambda_min` is concave on symmetric matrices and every
//! `G(c) + sum_i dG_i(c) s_vi h_i + R(z)` lies in the interval matrix of its vertex `v`.
//! `G(c)` and `dG_i(c)` are enclosed by an interval evaluation at the point `c`, the second
//! derivatives by an interval evaluation over `C`; each vertex bound is
//! [`super::psd::lambda_min_lower`]. The uncertainty is second order in `h`, so a cell near
//! the tightest point need only be as small as `sqrt(margin / ||d2G||)`.
//!
//! # Work per cell
//! A batch of cells is evaluated in two parallel passes: first the centre enclosures and
//! the centre's floating-point eigenvalue of every cell, then (knowing each cell's exact
//! acceptance threshold, which depends on the smallest centre eigenvalue so far) the
//! Hessian enclosure and the vertex bounds. The vertices are taken lowest first-order
//! estimate first and stop at the first one that rejects the cell: a cell that is split
//! usually costs one eigenvalue bound instead of `2^d`, and an accepted cell still gets the
//! minimum over all of its vertices, so the cells, bounds and verdicts are those of the
//! exhaustive test. Neither pass depends on the number of threads.

use std::cmp::Ordering;
use std::collections::BinaryHeap;
use std::time::Instant;

use ctmpc_model::{Interval, Plant};
use nalgebra::DMatrix;
use rayon::prelude::*;

use super::enclose::LmiFunction;
use super::psd::{lambda_min_estimate, lambda_min_lower};
use crate::{Progress, ProgressEvent};

/// Value, gradient and Hessian enclosures of a matrix function on cells, for a fixed number
/// of varying coordinates.
pub(crate) trait CellOracle: Sync {
    /// The number of varying coordinates `d`.
    fn dims(&self) -> usize;
    /// The matrix size.
    fn size(&self) -> usize;
    /// Enclosures at the point `c`: value (`size^2`) and gradient (`d * size^2`).
    fn centre(&self, c: &[f64], value: &mut Vec<Interval>, grad: &mut Vec<Interval>);
    /// Enclosure of the Hessian over `[lo, hi]` (`d * d * size^2`).
    fn hessian(&self, lo: &[f64], hi: &[f64], hess: &mut Vec<Interval>);
    /// A congruence scaling `diag(s)` applied to the matrix before its eigenvalue is
    /// bounded (positive definiteness is invariant under congruence); `None` = identity.
    fn scaling(&self) -> Option<&[f64]> {
        None
    }
}

/// [`LmiFunction`] with `D` varying coordinates.
pub(crate) struct Fixed<'a, 'b, Pl, const N: usize, const M: usize, const P: usize, const D: usize>
{
    pub(crate) f: &'a LmiFunction<'b, Pl, N, M, P>,
    pub(crate) scale: Option<Vec<f64>>,
}

impl<Pl: Plant<N, M, P>, const N: usize, const M: usize, const P: usize, const D: usize> CellOracle
    for Fixed<'_, '_, Pl, N, M, P, D>
{
    fn dims(&self) -> usize {
        D
    }
    fn size(&self) -> usize {
        self.f.size()
    }
    fn centre(&self, c: &[f64], value: &mut Vec<Interval>, grad: &mut Vec<Interval>) {
        self.f.centre::<D>(c, value, grad);
    }
    fn hessian(&self, lo: &[f64], hi: &[f64], hess: &mut Vec<Interval>) {
        self.f.hessian::<D>(lo, hi, hess);
    }
    fn scaling(&self) -> Option<&[f64]> {
        self.scale.as_deref()
    }
}

/// The largest number of varying coordinates a proof supports.
pub(crate) const MAX_DIMS: usize = 6;

/// The oracle of `f` for its number of varying coordinates `d` (`1..=MAX_DIMS`).
pub(crate) fn oracle<'a, 'b, Pl: Plant<N, M, P>, const N: usize, const M: usize, const P: usize>(
    f: &'a LmiFunction<'b, Pl, N, M, P>,
    d: usize,
    scale: Option<Vec<f64>>,
) -> Option<Box<dyn CellOracle + 'a>> {
    Some(match d {
        1 => Box::new(Fixed::<Pl, N, M, P, 1> { f, scale }),
        2 => Box::new(Fixed::<Pl, N, M, P, 2> { f, scale }),
        3 => Box::new(Fixed::<Pl, N, M, P, 3> { f, scale }),
        4 => Box::new(Fixed::<Pl, N, M, P, 4> { f, scale }),
        5 => Box::new(Fixed::<Pl, N, M, P, 5> { f, scale }),
        6 => Box::new(Fixed::<Pl, N, M, P, 6> { f, scale }),
        _ => return None,
    })
}

/// What one cell evaluation found.
#[derive(Debug, Clone, Copy, PartialEq)]
pub(crate) struct CellBound {
    /// Rigorous lower bound of `lambda_min` over the cell (`-inf` if undecided).
    pub(crate) bound: f64,
    /// Floating-point `lambda_min` at the centre.
    pub(crate) centre_estimate: f64,
    /// The coordinate to bisect first.
    pub(crate) split: usize,
}

/// Entry `k` (row-major, `size x size`) of the congruence `diag(s) G diag(s)`.
fn scaled(value: Interval, k: usize, size: usize, s: Option<&[f64]>) -> Interval {
    match s {
        None => value,
        Some(s) => {
            let (i, j) = (k / size, k % size);
            value
                * Interval::point(s.get(i).copied().unwrap_or(f64::NAN))
                * Interval::point(s.get(j).copied().unwrap_or(f64::NAN))
        }
    }
}

/// The first half of a cell's bound: the enclosures of the matrix and its gradient at
/// the centre `c` (scaled by the oracle's congruence), the half-widths `h` and the
/// floating-point `lambda_min` at the centre. Its buffers are reused from cell to cell.
#[derive(Debug, Clone, Default)]
pub(crate) struct CentreEval {
    c: Vec<f64>,
    h: Vec<f64>,
    value: Vec<Interval>,
    grad: Vec<Interval>,
    /// Floating-point `lambda_min` at the centre.
    estimate: f64,
}

/// Buffers of the second half of a cell's bound (one per worker thread).
#[derive(Debug, Clone, Default)]
pub(crate) struct Scratch {
    hess: Vec<Interval>,
    r: Vec<f64>,
    score: Vec<f64>,
    vertex: Vec<Interval>,
    order: Vec<(f64, usize)>,
}

/// The `2^d` vertices of a cell (bit `i` of the index set: `+h_i`, else `-h_i`) with their
/// first-order estimate of `lambda_min`, lowest first (a heuristic order: see
/// [`bound_from_centre`]). Without a usable eigenvector at the centre, the natural order.
fn vertex_order(
    value: &[Interval],
    grad: &[Interval],
    h: &[f64],
    size: usize,
    d: usize,
    order: &mut Vec<(f64, usize)>,
) {
    let kk = size * size;
    order.clear();
    let mid = DMatrix::from_fn(size, size, |i, j| {
        let k = if i <= j { i * size + j } else { j * size + i };
        value.get(k).map_or(f64::NAN, |v| v.mid())
    });
    let mut slope = [0.0f64; MAX_DIMS];
    if mid.iter().all(|v| v.is_finite()) {
        let eig = mid.symmetric_eigen();
        let imin = eig.eigenvalues.imin();
        let v = eig.eigenvectors.column(imin);
        for (i, g) in slope.iter_mut().enumerate().take(d) {
            let mut q = 0.0;
            for a in 0..size {
                for b in 0..size {
                    q += v[a] * grad.get(i * kk + a * size + b).map_or(0.0, |e| e.mid()) * v[b];
                }
            }
            *g = if q.is_finite() { q * h[i] } else { 0.0 };
        }
    }
    for corner in 0..(1usize << d) {
        let est: f64 = (0..d)
            .map(|i| {
                if corner >> i & 1 == 1 {
                    slope[i]
                } else {
                    -slope[i]
                }
            })
            .sum();
        order.push((est, corner));
    }
    order.sort_by(|a, b| a.0.total_cmp(&b.0));
}

/// The first half of the second-order bound of one cell (see the module documentation):
/// fills `out`.
pub(crate) fn centre_eval(oracle: &dyn CellOracle, lo: &[f64], hi: &[f64], out: &mut CentreEval) {
    let d = oracle.dims();
    let size = oracle.size();
    let kk = size * size;
    let scale = oracle.scaling();
    out.c.clear();
    out.c.extend(lo.iter().zip(hi).map(|(a, b)| 0.5 * (a + b)));
    out.h.clear();
    for i in 0..d {
        let (c, l, u) = (out.c[i], lo[i], hi[i]);
        out.h
            .push(Interval::add_up(u, -c).max(Interval::add_up(c, -l)));
    }
    oracle.centre(&out.c, &mut out.value, &mut out.grad);
    if scale.is_some() {
        for (k, v) in out.value.iter_mut().enumerate() {
            *v = scaled(*v, k, size, scale);
        }
        for (q, g) in out.grad.iter_mut().enumerate() {
            *g = scaled(*g, q % kk, size, scale);
        }
    }
    // Only the floating-point eigenvalue at the centre is needed (to refute or to order
    // the cells); the rigorous bounds are taken at the vertices.
    out.estimate = lambda_min_estimate(&out.value, size);
}

/// The second half of the second-order bound of one cell (see the module documentation),
/// from the centre's enclosures `ce`. `inv_width` holds `1 / width` of the whole box per
/// coordinate (`0` for a degenerate one): cells whose enclosures are not finite split
/// their widest coordinate relative to the box. The vertices stop
/// as soon as the bound falls to `0` or below `stop_at`: the search rejects such a cell
/// whatever the remaining vertices give (its bound is then an upper bound of the full
/// one, and only its sign and its relation to `stop_at` are meaningful).
pub(crate) fn bound_from_centre(
    oracle: &dyn CellOracle,
    lo: &[f64],
    hi: &[f64],
    inv_width: &[f64],
    ce: &CentreEval,
    stop_at: f64,
    s: &mut Scratch,
) -> CellBound {
    let d = oracle.dims();
    let size = oracle.size();
    let kk = size * size;
    let scale = oracle.scaling();
    let (h, value, grad) = (&ce.h, &ce.value, &ce.grad);
    let centre_estimate = ce.estimate;
    let undecided = |split: usize| CellBound {
        bound: f64::NEG_INFINITY,
        centre_estimate,
        split,
    };
    // The widest coordinate relative to the box, for cells without finite enclosures.
    let rel = |i: usize| h[i] * inv_width.get(i).copied().unwrap_or(1.0);
    let widest = (0..d)
        .max_by(|&a, &b| rel(a).total_cmp(&rel(b)))
        .unwrap_or(0);
    if centre_estimate.is_nan() || centre_estimate < 0.0 {
        return undecided(widest);
    }
    oracle.hessian(lo, hi, &mut s.hess);
    // Remainder bound per entry and the split score per coordinate.
    s.r.clear();
    s.r.resize(kk, 0.0);
    s.score.clear();
    s.score.resize(d, 0.0);
    let (r, score) = (&mut s.r, &mut s.score);
    for i in 0..d {
        let gi = (0..kk).fold(0.0f64, |m, k| m.max(grad[i * kk + k].mag()));
        score[i] = gi * h[i];
    }
    for i in 0..d {
        for j in 0..d {
            let hij = Interval::mul_up(h[i], h[j]);
            let mut worst: f64 = 0.0;
            for k in 0..kk {
                let e = scaled(s.hess[(i * d + j) * kk + k], k, size, scale).mag();
                worst = worst.max(e);
                r[k] = Interval::add_up(r[k], Interval::mul_up(e, hij));
            }
            score[i] += worst * hij;
        }
    }
    for v in r.iter_mut() {
        *v = Interval::mul_up(*v, 0.5);
    }
    let split = if score.iter().all(|v| v.is_finite()) {
        (0..d)
            .filter(|&i| h[i] > 0.0)
            .max_by(|&a, &b| score[a].total_cmp(&score[b]))
            .unwrap_or(widest)
    } else {
        widest
    };
    if r.iter().any(|v| !v.is_finite()) {
        return undecided(split);
    }
    // The vertices in the order of their first-order estimate
    // lambda_min(c) + sum_i s_i h_i v^T dG_i v (v: the centre's eigenvector), lowest
    // first, so that a cell that is split stops at its first vertex in most cases. The
    // order does not change the bound of a cell that is accepted (a minimum over all of
    // its vertices).
    vertex_order(value, grad, h, size, d, &mut s.order);
    let mut bound = f64::INFINITY;
    s.vertex.clear();
    s.vertex.resize(kk, Interval::ZERO);
    for &(_, corner) in &s.order {
        // The eigenvalue bound reads the upper triangle only.
        for a in 0..size {
            for b in a..size {
                let k = a * size + b;
                let mut e = value[k] + Interval::symmetric(r[k]);
                for i in 0..d {
                    let step = if corner >> i & 1 == 1 { h[i] } else { -h[i] };
                    e += grad[i * kk + k] * step;
                }
                s.vertex[k] = e;
            }
        }
        bound = bound.min(lambda_min_lower(&s.vertex, size).bound);
        if !(bound > 0.0 && bound >= stop_at) {
            break;
        }
    }
    CellBound {
        bound,
        centre_estimate,
        split,
    }
}

/// The most witnesses (undecided cells) a search keeps.
pub(crate) const MAX_WITNESSES: usize = 256;

/// Limits of a search.
#[derive(Debug, Clone, Copy, PartialEq)]
pub(crate) struct Limits {
    /// A cell is accepted once its bound reaches `target_fraction` times the smallest
    /// centre estimate seen so far (and at the maximum depth with any positive bound).
    pub(crate) target_fraction: f64,
    /// Maximum bisections of a cell below the initial partition.
    pub(crate) max_depth: u32,
    /// Maximum number of cells evaluated.
    pub(crate) max_cells: usize,
    /// Wall-clock deadline.
    pub(crate) deadline: Option<Instant>,
    /// Cells per axis of the initial partition.
    pub(crate) initial_per_dim: usize,
    /// Stop after this many cells whose centre violates the inequality.
    pub(crate) max_counterexamples: usize,
    /// Give up at once (no cell evaluated, stopped by `max_cells`) when the initial
    /// partition has more cells than this (`None`: never).
    pub(crate) max_initial_cells: Option<usize>,
}

/// A cell of the search: its box and depth.
#[derive(Debug, Clone, PartialEq)]
pub(crate) struct Cell {
    pub(crate) lo: Vec<f64>,
    pub(crate) hi: Vec<f64>,
    pub(crate) depth: u32,
    key: f64,
}

impl Eq for Cell {}
impl PartialOrd for Cell {
    fn partial_cmp(&self, other: &Self) -> Option<Ordering> {
        Some(self.cmp(other))
    }
}
impl Ord for Cell {
    /// The heap pops the cell whose parent had the smallest centre estimate first.
    fn cmp(&self, other: &Self) -> Ordering {
        other.key.total_cmp(&self.key)
    }
}

/// A point of the box where the inequality fails (or nearly): a cutting-plane candidate.
#[derive(Debug, Clone, PartialEq)]
pub(crate) struct Witness {
    /// The cell's centre.
    pub(crate) point: Vec<f64>,
    /// Floating-point `lambda_min` there.
    pub(crate) estimate: f64,
    /// The cell.
    pub(crate) lo: Vec<f64>,
    /// The cell.
    pub(crate) hi: Vec<f64>,
}

impl Witness {
    /// The witness of a cell whose centre has the floating-point eigenvalue `estimate`.
    fn of(cell: &Cell, estimate: f64) -> Self {
        Self {
            point: cell
                .lo
                .iter()
                .zip(&cell.hi)
                .map(|(a, b)| 0.5 * (a + b))
                .collect(),
            estimate,
            lo: cell.lo.clone(),
            hi: cell.hi.clone(),
        }
    }
}

/// What a search found.
#[derive(Debug, Clone, PartialEq)]
pub(crate) struct Outcome {
    /// Whether every cell was proven.
    pub(crate) proven: bool,
    /// The smallest bound over the proven cells (`+inf` when none).
    pub(crate) min_bound: f64,
    /// The cell where `min_bound` is attained.
    pub(crate) worst: Option<(Vec<f64>, Vec<f64>)>,
    /// Cells evaluated.
    pub(crate) cells: usize,
    /// Deepest bisection used.
    pub(crate) depth: u32,
    /// Share of the box's volume (normalised coordinates) proven.
    pub(crate) proven_share: f64,
    /// Cells whose centre violates the inequality.
    pub(crate) counterexamples: Vec<Witness>,
    /// Cells left undecided at the maximum depth (or when a limit stopped the search): the
    /// worst [`MAX_WITNESSES`] of them.
    pub(crate) undecided: Vec<Witness>,
    /// How many cells were left undecided in all.
    pub(crate) undecided_count: usize,
    /// The limit that stopped the search early, if any.
    pub(crate) stopped_by: Option<&'static str>,
}

/// Branch and bound of `lambda_min(G) > 0` over the box `[lo, hi]` (the oracle's
/// coordinates).
///
/// After every batch of cells, `progress` hears of the cells so far and the share proven
/// ([`ProgressEvent::ProofCells`] for the inequality `what`).
pub(crate) fn search(
    oracle: &dyn CellOracle,
    lo: &[f64],
    hi: &[f64],
    limits: &Limits,
    progress: &dyn Progress,
    what: &'static str,
) -> Outcome {
    let d = oracle.dims();
    let width: Vec<f64> = (0..d).map(|i| hi[i] - lo[i]).collect();
    let inv_width: Vec<f64> = width
        .iter()
        .map(|&w| if w > 0.0 { 1.0 / w } else { 0.0 })
        .collect();
    let volume = |c: &Cell| -> f64 {
        (0..d)
            .map(|i| {
                if width[i] > 0.0 {
                    (c.hi[i] - c.lo[i]) / width[i]
                } else {
                    1.0
                }
            })
            .product()
    };
    let mut heap = BinaryHeap::new();
    let per = limits.initial_per_dim.max(1);
    let total = per.saturating_pow(d as u32);
    if limits.max_initial_cells.is_some_and(|m| total > m) {
        return Outcome {
            proven: false,
            min_bound: f64::INFINITY,
            worst: None,
            cells: 0,
            depth: 0,
            proven_share: 0.0,
            counterexamples: Vec::new(),
            undecided: Vec::new(),
            undecided_count: total,
            stopped_by: Some("max_cells"),
        };
    }
    for flat in 0..total {
        let mut rest = flat;
        let mut clo = vec![0.0; d];
        let mut chi = vec![0.0; d];
        for i in 0..d {
            let k = rest % per;
            rest /= per;
            let at = |k: usize| {
                if k == per {
                    hi[i]
                } else {
                    lo[i] + width[i] * (k as f64 / per as f64)
                }
            };
            clo[i] = at(k);
            chi[i] = at(k + 1);
        }
        heap.push(Cell {
            lo: clo,
            hi: chi,
            depth: 0,
            key: 0.0,
        });
    }
    let mut out = Outcome {
        proven: false,
        min_bound: f64::INFINITY,
        worst: None,
        cells: 0,
        depth: 0,
        proven_share: 0.0,
        counterexamples: Vec::new(),
        undecided: Vec::new(),
        undecided_count: 0,
        stopped_by: None,
    };
    let mut lowest_estimate = f64::INFINITY;
    // A fixed batch (not one per thread count), so that the cells examined, the witnesses
    // collected and hence the synthesis' cuts do not depend on the number of threads.
    let batch = 64;
    let mut cells: Vec<Cell> = Vec::with_capacity(batch);
    let mut centres = vec![CentreEval::default(); batch];
    let mut stops = vec![0.0; batch];
    let mut bounds: Vec<CellBound> = Vec::with_capacity(batch);
    while !heap.is_empty() {
        if out.cells >= limits.max_cells {
            out.stopped_by = Some("max_cells");
            break;
        }
        if limits.deadline.is_some_and(|t| Instant::now() > t) {
            out.stopped_by = Some("time_limit_s");
            break;
        }
        while cells.len() < batch {
            match heap.pop() {
                Some(c) => cells.push(c),
                None => break,
            }
        }
        let n = cells.len();
        centres[..n]
            .par_iter_mut()
            .zip(&cells)
            .for_each(|(ce, c)| centre_eval(oracle, &c.lo, &c.hi, ce));
        // The acceptance threshold of each cell exactly as the pass below computes it (the
        // smallest centre estimate so far, this batch's earlier cells and the cell itself
        // included), so that the vertices of a cell that will be split can stop early.
        let mut low = lowest_estimate;
        for (i, cell) in cells.iter().enumerate() {
            let e = centres[i].estimate;
            if e.is_finite() {
                low = low.min(e);
            }
            let point = cell.lo.iter().zip(&cell.hi).all(|(a, b)| a >= b);
            stops[i] = if cell.depth >= limits.max_depth || point {
                0.0
            } else {
                (limits.target_fraction * low).max(0.0)
            };
        }
        bounds.clear();
        cells
            .par_iter()
            .zip(&centres[..n])
            .zip(&stops[..n])
            .map_init(Scratch::default, |s, ((c, ce), &stop)| {
                bound_from_centre(oracle, &c.lo, &c.hi, &inv_width, ce, stop, s)
            })
            .collect_into_vec(&mut bounds);
        out.cells += n;
        for (cell, &b) in cells.drain(..).zip(&bounds) {
            out.depth = out.depth.max(cell.depth);
            if b.centre_estimate.is_finite() {
                lowest_estimate = lowest_estimate.min(b.centre_estimate);
            }
            if b.centre_estimate.is_nan() || b.centre_estimate < 0.0 {
                out.counterexamples
                    .push(Witness::of(&cell, b.centre_estimate));
                continue;
            }
            // A point cell (every coordinate of zero width, e.g. a constant matrix) cannot be
            // split further: any positive bound is its bound.
            let point = cell.lo.iter().zip(&cell.hi).all(|(a, b)| a >= b);
            let target = (limits.target_fraction * lowest_estimate).max(0.0);
            let accept =
                b.bound > 0.0 && (b.bound >= target || cell.depth >= limits.max_depth || point);
            if accept {
                out.proven_share += volume(&cell);
                if b.bound < out.min_bound {
                    out.min_bound = b.bound;
                    out.worst = Some((cell.lo.clone(), cell.hi.clone()));
                }
                continue;
            }
            if cell.depth >= limits.max_depth || point {
                out.undecided_count += 1;
                out.undecided.push(Witness::of(&cell, b.centre_estimate));
                if out.undecided.len() > 4 * MAX_WITNESSES {
                    out.undecided
                        .sort_by(|a, b| a.estimate.total_cmp(&b.estimate));
                    out.undecided.truncate(MAX_WITNESSES);
                }
                continue;
            }
            let i = b.split.min(d.saturating_sub(1));
            let m = 0.5 * (cell.lo[i] + cell.hi[i]);
            let mut left = cell.clone();
            left.hi[i] = m;
            left.depth += 1;
            left.key = b.centre_estimate;
            let mut right = cell;
            right.lo[i] = m;
            right.depth += 1;
            right.key = b.centre_estimate;
            heap.push(left);
            heap.push(right);
        }
        progress.event(&ProgressEvent::ProofCells {
            what,
            cells: out.cells,
            proven_share: out.proven_share,
        });
        if out.counterexamples.len() >= limits.max_counterexamples.max(1) {
            out.stopped_by = Some("counterexample");
            break;
        }
    }
    out.undecided
        .sort_by(|a, b| a.estimate.total_cmp(&b.estimate));
    out.undecided.truncate(MAX_WITNESSES);
    // Cells never examined count as undecided.
    out.undecided_count += heap.len();
    for c in heap.into_iter().take(MAX_WITNESSES) {
        out.undecided.push(Witness::of(&c, f64::NAN));
    }
    out.proven = out.counterexamples.is_empty()
        && out.undecided_count == 0
        && out.stopped_by.is_none()
        && out.min_bound > 0.0
        && out.min_bound.is_finite();
    out
}
