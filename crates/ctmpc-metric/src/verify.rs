//! Verification of a solved metric at points not used in the synthesis: the smallest
//! eigenvalue of eq. tractable_con (and eq. LMI_dd), the eigenvalues of `W` at the state and
//! the next state, and the L2 gain `alpha` of Cor. dd_synth for a fixed `(W, L)`.
//!
//! Everything here is built densely from the polynomial matrices `W(x), L(x)` and the
//! plant's Jacobians, independently of the sparse assembly in `sdp.rs`.

use ctmpc_model::Plant;
use nalgebra::{DMatrix, SMatrix, SVector};

use crate::grid::{random_points, tensor_grid, Sample};
use crate::{Metric, MetricError, PolyMatrix};

/// The smallest eigenvalue of eq. tractable_con found by [`sample_margin`].
#[derive(Debug, Clone, PartialEq)]
pub struct SampledMargin {
    /// The smallest eigenvalue over the points (NaN counts as `-inf`).
    pub margin: f64,
    /// Where.
    pub point: Vec<f64>,
    /// How many state points were checked.
    pub points: usize,
}

/// The smallest eigenvalue of eq. tractable_con of `metric` for `plant` on a tensor grid
/// of `per_dim` points per axis of the plant's state box plus `random` seeded random
/// points, at the nominal input (the point of `U` nearest 0) and exogenous input: the
/// **sampled** verification the synthesis did before proofs existed. A sample, not a
/// proof: [`crate::prove`] is the check that sampling cannot fool.
///
/// # Errors
/// [`MetricError::InvalidSettings`] for a grid that is too large, and
/// [`MetricError::NonFinitePlant`] where the plant is not finite.
pub fn sample_margin<Pl: Plant<N, M, P>, const N: usize, const M: usize, const P: usize>(
    plant: &Pl,
    metric: &Metric<N, M>,
    per_dim: usize,
    random: usize,
    seed: u64,
) -> Result<SampledMargin, MetricError> {
    let x_box = plant.state_box();
    let mut points = tensor_grid(&x_box, per_dim)?;
    points.extend(random_points(&x_box, random, seed));
    let u = plant.input_box().project(&SVector::zeros());
    let nu = plant.nominal_exogenous();
    let mut out = SampledMargin {
        margin: f64::INFINITY,
        point: Vec::new(),
        points: points.len(),
    };
    for x in points {
        let s = Sample::new(plant, x, u, nu)?;
        let e = min_eig(contraction_matrix(&metric.w, &metric.l, metric.beta, &s));
        let e = nan_as_neg_inf(e);
        if e < out.margin {
            out.margin = e;
            out.point = x.iter().copied().collect();
        }
    }
    Ok(out)
}

/// The dense matrix of eq. tractable_con,
/// `[[W_+, A W + B_u L], [(A W + B_u L)^T, (1 - beta) W]]`, at one sample.
pub(crate) fn contraction_matrix<const N: usize, const M: usize, const P: usize>(
    w: &PolyMatrix<N, N>,
    l: &PolyMatrix<M, N>,
    beta: f64,
    s: &Sample<N, M, P>,
) -> DMatrix<f64> {
    let wx = w.eval(s.x.as_slice());
    let wn = w.eval(s.x_next.as_slice());
    let x = s.jac.a * wx + s.jac.b_u * l.eval(s.x.as_slice());
    let mut g = DMatrix::zeros(2 * N, 2 * N);
    g.view_mut((0, 0), (N, N)).copy_from(&wn);
    g.view_mut((0, N), (N, N)).copy_from(&x);
    g.view_mut((N, 0), (N, N)).copy_from(&x.transpose());
    g.view_mut((N, N), (N, N)).copy_from(&(wx * (1.0 - beta)));
    g
}

#[cfg(feature = "synthesis")]
/// The dense matrix of eq. LMI_dd,
/// `[[W_+, A W + B_u L, B_nu, 0], [., (1 - beta) W, 0, W], [., 0, gamma I, 0], [0, W, 0, I]]`.
pub(crate) fn l2_matrix<const N: usize, const M: usize, const P: usize>(
    w: &PolyMatrix<N, N>,
    l: &PolyMatrix<M, N>,
    beta: f64,
    gamma: f64,
    s: &Sample<N, M, P>,
) -> DMatrix<f64> {
    let d = 3 * N + P;
    let mut g = DMatrix::zeros(d, d);
    g.view_mut((0, 0), (2 * N, 2 * N))
        .copy_from(&contraction_matrix(w, l, beta, s));
    let wx = w.eval(s.x.as_slice());
    g.view_mut((0, 2 * N), (N, P)).copy_from(&s.jac.b_nu);
    g.view_mut((2 * N, 0), (P, N))
        .copy_from(&s.jac.b_nu.transpose());
    for q in 0..P {
        g[(2 * N + q, 2 * N + q)] = gamma;
    }
    let id0 = 2 * N + P;
    g.view_mut((N, id0), (N, N)).copy_from(&wx);
    g.view_mut((id0, N), (N, N)).copy_from(&wx);
    for i in 0..N {
        g[(id0 + i, id0 + i)] = 1.0;
    }
    g
}

/// `v`, or `-inf` for NaN: a checked value that could not be evaluated counts as the
/// worst one when taking a minimum.
pub(crate) fn nan_as_neg_inf(v: f64) -> f64 {
    if v.is_nan() {
        f64::NEG_INFINITY
    } else {
        v
    }
}

/// Smallest eigenvalue of a symmetric matrix (NaN-safe: NaN entries give NaN).
pub(crate) fn min_eig(m: DMatrix<f64>) -> f64 {
    if m.iter().any(|v| !v.is_finite()) {
        return f64::NAN;
    }
    m.symmetric_eigenvalues().min()
}

/// Smallest and largest eigenvalue of a small symmetric matrix.
pub(crate) fn eig_range<const N: usize>(w: &SMatrix<f64, N, N>) -> (f64, f64) {
    if w.iter().any(|v| !v.is_finite()) {
        return (f64::NAN, f64::NAN);
    }
    let e = DMatrix::from_column_slice(N, N, w.as_slice()).symmetric_eigenvalues();
    (e.min(), e.max())
}

#[cfg(feature = "synthesis")]
/// The check of one sample.
#[derive(Debug, Clone, Copy, PartialEq)]
pub(crate) struct SampleCheck {
    /// Smallest eigenvalue of eq. tractable_con.
    pub(crate) contraction: f64,
    /// Smallest eigenvalue of eq. LMI_dd at the SDP's `gamma` (L2 objective only).
    pub(crate) l2: Option<f64>,
    /// Smallest eigenvalue of `W` at `x` and `x_+`.
    pub(crate) w_min: f64,
    /// Largest eigenvalue of `W` at `x` and `x_+`.
    pub(crate) w_max: f64,
}

#[cfg(feature = "synthesis")]
/// Check one sample.
pub(crate) fn check_sample<const N: usize, const M: usize, const P: usize>(
    w: &PolyMatrix<N, N>,
    l: &PolyMatrix<M, N>,
    beta: f64,
    gamma: Option<f64>,
    s: &Sample<N, M, P>,
) -> SampleCheck {
    let contraction = min_eig(contraction_matrix(w, l, beta, s));
    let l2 = gamma.map(|g| min_eig(l2_matrix(w, l, beta, g, s)));
    let (lo_x, hi_x) = eig_range(&w.eval(s.x.as_slice()));
    let (lo_n, hi_n) = eig_range(&w.eval(s.x_next.as_slice()));
    SampleCheck {
        contraction,
        l2,
        w_min: lo_x.min(lo_n),
        w_max: hi_x.max(hi_n),
    }
}

#[cfg(feature = "synthesis")]
/// The parts of eq. LMI_dd at one sample that do not depend on the scale `t`:
/// `W(x)`, `W(x_+)`, `X = A W + B_u L` and `B_nu`.
#[derive(Debug, Clone, Copy)]
pub(crate) struct L2Parts<const N: usize, const P: usize> {
    wx: SMatrix<f64, N, N>,
    wn: SMatrix<f64, N, N>,
    x: SMatrix<f64, N, N>,
    b_nu: SMatrix<f64, N, P>,
}

#[cfg(feature = "synthesis")]
impl<const N: usize, const P: usize> L2Parts<N, P> {
    pub(crate) fn new<const M: usize>(
        w: &PolyMatrix<N, N>,
        l: &PolyMatrix<M, N>,
        s: &Sample<N, M, P>,
    ) -> Self {
        let wx = w.eval(s.x.as_slice());
        Self {
            wx,
            wn: w.eval(s.x_next.as_slice()),
            x: s.jac.a * wx + s.jac.b_u * l.eval(s.x.as_slice()),
            b_nu: s.jac.b_nu,
        }
    }

    /// The smallest `gamma = alpha^2` for which eq. LMI_dd holds (`>= 0`) with `W, L`
    /// scaled by `t > 0`; `+inf` when no `gamma` works at that scale.
    ///
    /// By Schur complements on the identity and `gamma I` blocks, eq. LMI_dd with
    /// `(t W, t L)` holds iff `Q = (1 - beta) W - t W^2 > 0`, `Z = W_+ - X Q^{-1} X^T > 0`
    /// (`X = A W + B_u L`) and `gamma I >= B_nu^T Z^{-1} B_nu / t`.
    pub(crate) fn gamma(&self, beta: f64, t: f64) -> f64 {
        if t.is_nan() || t <= 0.0 {
            return f64::INFINITY;
        }
        let q = self.wx * (1.0 - beta) - self.wx * self.wx * t;
        let Some(qc) = q.cholesky() else {
            return f64::INFINITY;
        };
        let z = self.wn - self.x * qc.solve(&self.x.transpose());
        let z = (z + z.transpose()) * 0.5;
        let Some(zc) = z.cholesky() else {
            return f64::INFINITY;
        };
        if P == 0 {
            return 0.0;
        }
        let g = self.b_nu.transpose() * zc.solve(&self.b_nu) / t;
        if P == 1 {
            return g[(0, 0)];
        }
        let g = DMatrix::from_column_slice(P, P, g.as_slice());
        let g = (&g + g.transpose()) * 0.5;
        g.symmetric_eigenvalues().max()
    }
}

/// [`L2Parts::gamma`] at one sample.
#[cfg(all(test, feature = "synthesis"))]
pub(crate) fn l2_gamma<const N: usize, const M: usize, const P: usize>(
    w: &PolyMatrix<N, N>,
    l: &PolyMatrix<M, N>,
    beta: f64,
    t: f64,
    s: &Sample<N, M, P>,
) -> f64 {
    L2Parts::new(w, l, s).gamma(beta, t)
}

#[cfg(feature = "synthesis")]
/// `max_i gamma_i(t)` over the samples.
fn worst_gamma<const N: usize, const P: usize>(parts: &[L2Parts<N, P>], beta: f64, t: f64) -> f64 {
    let mut worst: f64 = 0.0;
    for p in parts {
        let g = p.gamma(beta, t);
        if !g.is_finite() {
            return f64::INFINITY;
        }
        worst = worst.max(g);
    }
    worst
}

#[cfg(feature = "synthesis")]
/// The L2 gain `alpha` of Cor. dd_synth that a fixed `(W, L)` certifies on `samples`, over
/// all scalings `t W, t L` (the gain `K = L W^{-1}` does not change with `t`):
/// `min_t max_i gamma_i(t)` by bisection for the largest feasible `t` and golden-section
/// search below it (each `gamma_i(t)` is convex in `t`, being the partial minimum of an LMI
/// in `(t, gamma)`). Returns `(alpha, t)`, or `None` when no scaling works.
pub(crate) fn best_alpha<const N: usize, const M: usize, const P: usize>(
    w: &PolyMatrix<N, N>,
    l: &PolyMatrix<M, N>,
    beta: f64,
    samples: &[Sample<N, M, P>],
) -> Option<(f64, f64)> {
    let parts: Vec<L2Parts<N, P>> = samples.iter().map(|s| L2Parts::new(w, l, s)).collect();
    // Largest scale with Q > 0 everywhere: t < (1 - beta) / lambda_max(W).
    let mut t_hi = f64::INFINITY;
    for p in &parts {
        let (_, hi) = eig_range(&p.wx);
        if hi.is_nan() || hi <= 0.0 {
            return None;
        }
        t_hi = t_hi.min((1.0 - beta) / hi);
    }
    if !(t_hi.is_finite() && t_hi > 0.0) {
        return None;
    }
    // Feasibility is an interval (0, t_max): bisect in log scale.
    let f = |t: f64| worst_gamma(&parts, beta, t);
    let mut lo = t_hi * 1e-12;
    if !f(lo).is_finite() {
        return None;
    }
    let mut hi = t_hi;
    for _ in 0..50 {
        let mid = (lo * hi).sqrt();
        if f(mid).is_finite() {
            lo = mid;
        } else {
            hi = mid;
        }
    }
    let t_max = lo;
    // Golden section on (0, t_max] for the convex max_i gamma_i(t).
    let phi = 0.5 * (5f64.sqrt() - 1.0);
    let (mut a, mut b) = (0.0, t_max);
    let mut c = b - phi * (b - a);
    let mut d = a + phi * (b - a);
    let (mut fc, mut fd) = (f(c), f(d));
    for _ in 0..64 {
        if fc <= fd {
            b = d;
            d = c;
            fd = fc;
            c = b - phi * (b - a);
            fc = f(c);
        } else {
            a = c;
            c = d;
            fc = fd;
            d = a + phi * (b - a);
            fd = f(d);
        }
    }
    let (t, g) = if fc <= fd { (c, fc) } else { (d, fd) };
    let g_end = f(t_max);
    let (t, g) = if g_end < g { (t_max, g_end) } else { (t, g) };
    (g.is_finite() && g >= 0.0).then(|| (g.sqrt(), t))
}
