//! The pseudospectral geodesic solver: workspace, warm starts, projected Newton iterations
//! (eqs. Riemannian distance and energy, geodesic).

use ctmpc_metric::RiemannianMetric;
use ctmpc_model::BoxSet;
use nalgebra::{DMatrix, SMatrix, SVector};
use serde::{Deserialize, Serialize};

use crate::linalg::{block_cholesky, block_cholesky_solve};
use crate::nodes::{barycentric_weights, lagrange_matrices, legendre_lobatto};
use crate::{Endpoint, GeodesicError, GeodesicSettings};

/// How to initialise the path of a solve.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub enum WarmStart {
    /// The straight line `c(s) = x* + s (x - x*)`.
    Cold,
    /// The last path of this solver with its endpoints shifted affinely onto the new
    /// endpoints (node `j` moves by `(1 - s_j) dx* + s_j dx`) and projected onto the
    /// domain. Falls back to [`WarmStart::Cold`] when there is no previous path or the
    /// shifted path leaves the region where `W` is positive definite.
    Previous,
}

/// How a solve ended. Not converging is a status, not an error: the report then holds the
/// best (lowest-energy) path found.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[non_exhaustive]
pub enum GeodesicStatus {
    /// The projected gradient met the tolerance.
    Converged,
    /// The iteration cap was reached; the path is the best found.
    MaxIterations,
    /// The line search could not decrease the energy further (round-off level or a
    /// degenerate metric); the path is the best found.
    Stalled,
}

/// The outcome of one geodesic solve. `Copy`, no heap data.
///
/// The path itself stays in the solver: [`GeodesicSolver::path`] and
/// [`GeodesicSolver::path_derivative`].
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct GeodesicReport<const N: usize> {
    /// How the solve ended.
    pub status: GeodesicStatus,
    /// The Riemannian distance `d(x, x*) = sqrt(E)` (eq. Riemannian distance and energy;
    /// on a geodesic, parametrised at constant speed, length and `sqrt(E)` coincide).
    pub distance: f64,
    /// The (discrete) energy `E = sum_k w_k c_s(s_k)^T M(c(s_k)) c_s(s_k)`.
    pub energy: f64,
    /// Newton iterations (gradient evaluations) used; a straight line that is already a
    /// geodesic counts 1.
    pub iterations: usize,
    /// Hessian assemblies and factorisations of this solve; fewer than `iterations - 1`
    /// when simplified-Newton steps reused a factor (0 when every step did, e.g. a warm
    /// start close to the previous solve's endpoints).
    pub factorizations: usize,
    /// Infinity norm of the projected gradient of `E` over the free node values at the
    /// returned path.
    pub gradient_norm: f64,
    /// First variation `dE/dx`: the exact derivative of the discrete minimal energy with
    /// respect to the endpoint `gamma(1) = x` (envelope theorem), the discrete form of
    /// `2 M(x) gamma_s(1)`.
    pub de_dx: SVector<f64, N>,
    /// First variation `dE/dx*`, the discrete form of `-2 M(x*) gamma_s(0)`.
    pub de_dx_star: SVector<f64, N>,
    /// The start actually used (a requested warm start may fall back to cold).
    pub start: WarmStart,
    /// How many free node components ended on the boundary of the metric's domain.
    pub active_bounds: usize,
    /// How far the path at the quadrature nodes leaves the domain (infinity norm). Zero
    /// with the default `K = D + 1`, where the quadrature nodes are the interpolation
    /// nodes that the solver keeps in the domain; with `K > D + 1` the polynomial can
    /// overshoot between them when a bound is active (`W` is still checked positive
    /// definite at every quadrature node).
    pub domain_excursion: f64,
}

impl<const N: usize> GeodesicReport<N> {
    /// `d d / d x = (dE/dx) / (2 d)`; zero when `d = 0` (where `d` is not differentiable).
    pub fn dd_dx(&self) -> SVector<f64, N> {
        if self.distance > 0.0 {
            self.de_dx / (2.0 * self.distance)
        } else {
            SVector::zeros()
        }
    }

    /// `d d / d x* = (dE/dx*) / (2 d)`; zero when `d = 0`.
    pub fn dd_dx_star(&self) -> SVector<f64, N> {
        if self.distance > 0.0 {
            self.de_dx_star / (2.0 * self.distance)
        } else {
            SVector::zeros()
        }
    }
}

/// Pseudospectral geodesic solver for an `N`-dimensional state (eq. geodesic).
///
/// Each coordinate of the path `c(s)`, `s in [0, 1]`, is a polynomial of degree `D`,
/// represented by its values `p_0, ..., p_D` at the `D + 1` Legendre-Gauss-Lobatto
/// points; `p_0 = x*` and `p_D = x` are fixed, the `(D - 1) N` interior values are the
/// unknowns. The energy is integrated by the Legendre-Gauss-Lobatto quadrature on
/// `K` nodes (default `K = D + 1`: the same nodes) and minimised by projected Newton
/// (exact Hessian from `W`, `dW`, `d^2W`), the interior values kept inside the metric's
/// domain. See the crate documentation for why this discretisation.
///
/// # Workspace
/// Allocated once in [`GeodesicSolver::new`], reused by every solve (a solve does not touch
/// the heap except to build an error):
/// - interpolation nodes (`D + 1`), quadrature nodes and weights (`K`);
/// - the `K x (D + 1)` interpolation and differentiation matrices;
/// - node values of the current and trial paths, the path and its `s`-derivative at the
///   quadrature nodes, `M` and the per-node Hessian blocks (`K` small fixed-size matrices);
/// - the gradient and step (one `N`-vector per interior node), the `(D - 1) N` active-set
///   flags, and the dense Hessian and its Cholesky factor as `(D - 1) x (D - 1)` arrays of
///   `N x N` blocks, factored by block Cholesky (fixed-size block products);
/// - the last path, for [`WarmStart::Previous`].
#[derive(Debug, Clone)]
pub struct GeodesicSolver<const N: usize> {
    /// The settings the workspace was built for.
    settings: GeodesicSettings,
    /// The degree `D` of the path polynomial.
    degree: usize,
    /// The interpolation nodes `s_j` in `[0, 1]` (`D + 1`).
    interp_s: Vec<f64>,
    /// The barycentric weights of the interpolation nodes.
    lambda: Vec<f64>,
    /// The quadrature nodes `s_q` in `[0, 1]` (`K`).
    quad_s: Vec<f64>,
    /// The quadrature weights `w_q` (`K`, summing to 1).
    weights: Vec<f64>,
    /// The interpolation matrix `Phi[q][j] = L_j(s_q)` (`K x (D + 1)`).
    phi: DMatrix<f64>,
    /// The differentiation matrix `Psi[q][j] = L_j'(s_q)` (`K x (D + 1)`).
    psi: DMatrix<f64>,
    /// `Psi^T`, whose columns are the rows of `Psi` (contiguous).
    psi_t: DMatrix<f64>,
    /// The interior columns `1..D` of `psi`, row-major (`K x (D - 1)`), for the Hessian.
    psi_int: Vec<f64>,
    /// Whether the quadrature nodes are the interpolation nodes (`K = D + 1`, `Phi = I`).
    identity: bool,
    /// `gamma(0) = x*` of the current solve: the origin of the node offsets.
    origin: SVector<f64, N>,
    /// The domain's lower corner (absolute).
    lo_abs: SVector<f64, N>,
    /// The domain's upper corner (absolute).
    hi_abs: SVector<f64, N>,
    /// The domain's lower corner as an offset bound `lo - x*`.
    lo_off: SVector<f64, N>,
    /// The domain's upper corner as an offset bound `hi - x*`.
    hi_off: SVector<f64, N>,
    /// Node offsets `p_j - x*` of the current path (the unknowns; `D + 1`).
    node_offsets: Vec<SVector<f64, N>>,
    /// Node offsets `p_j - x*` of the trial path of the line search (`D + 1`).
    trial_offsets: Vec<SVector<f64, N>>,
    /// Absolute node values `p_j` of the last solve (for the accessors).
    abs_nodes: Vec<SVector<f64, N>>,
    /// The current path `c(s_q)` at the quadrature nodes (absolute).
    quad_path: Vec<SVector<f64, N>>,
    /// The current path's derivative `c_s(s_q)` at the quadrature nodes.
    quad_velocity: Vec<SVector<f64, N>>,
    /// The metric `M = W^{-1}` at the current path's quadrature nodes.
    quad_metric: Vec<SMatrix<f64, N, N>>,
    /// The trial path `c(s_q)` at the quadrature nodes (absolute).
    trial_path: Vec<SVector<f64, N>>,
    /// The trial path's derivative `c_s(s_q)` at the quadrature nodes.
    trial_velocity: Vec<SVector<f64, N>>,
    /// The metric `M = W^{-1}` at the trial path's quadrature nodes.
    trial_metric: Vec<SMatrix<f64, N, N>>,
    /// `dE/dv = 2 w M v` at each quadrature node (the partials in the path derivative).
    velocity_grad: Vec<SVector<f64, N>>,
    /// `dE/dc` at each quadrature node (the partials in the path's value).
    path_grad: Vec<SVector<f64, N>>,
    /// `Q = [dW_1 y, ..., dW_N y]` (`y = M v`) at each quadrature node, kept for the Hessian.
    dw_applied: Vec<SMatrix<f64, N, N>>,
    /// The Hessian block `E_vv = 2 w M` at each quadrature node.
    velocity_hessian: Vec<SMatrix<f64, N, N>>,
    /// The Hessian block `E_vc = -2 w M Q` at each quadrature node.
    mixed_hessian: Vec<SMatrix<f64, N, N>>,
    /// The Hessian block `E_cc` at each quadrature node.
    path_hessian: Vec<SMatrix<f64, N, N>>,
    /// The gradient of `E` over the interior node offsets (one `N`-vector per node).
    grad: Vec<SVector<f64, N>>,
    /// The Newton step over the interior node offsets.
    step: Vec<SVector<f64, N>>,
    /// Whether each free component (`(D - 1) N`) is in the active set.
    active: Vec<bool>,
    /// The lower block triangle of the Hessian over the interior nodes (`(D - 1)^2` blocks).
    hess: Vec<SMatrix<f64, N, N>>,
    /// The block Cholesky factor of the (reduced, shifted) Hessian.
    chol: Vec<SMatrix<f64, N, N>>,
    /// The inverses of the factor's diagonal blocks.
    chol_dinv: Vec<SMatrix<f64, N, N>>,
    /// `chol` holds the unshifted factor of the full Hessian (no active bound) at an
    /// earlier iterate of the current solve (or of the previous one, for a warm start),
    /// usable for a simplified-Newton step.
    chol_reusable: bool,
    /// The diagonal shift of the last factorisation.
    last_shift: f64,
    /// Whether `node_offsets` holds the path of a previous solve.
    has_previous: bool,
}

/// Why a path could not be evaluated: a node outside the domain or `W` not PD there.
#[derive(Debug, Clone, Copy)]
struct NodeFailure {
    node: usize,
}

impl<const N: usize> GeodesicSolver<N> {
    /// Build the workspace for the given settings.
    ///
    /// # Errors
    /// [`GeodesicError::InvalidSettings`] from [`GeodesicSettings::validate`], or when
    /// `N == 0`.
    pub fn new(settings: GeodesicSettings) -> Result<Self, GeodesicError> {
        settings.validate()?;
        if N == 0 {
            return Err(GeodesicError::InvalidSettings {
                field: "N",
                value: 0.0,
                reason: "the state dimension must be at least 1",
            });
        }
        let degree = settings.degree;
        let k = settings.nodes;
        let (interp_s, _) = legendre_lobatto(degree);
        let (quad_s, weights) = legendre_lobatto(k - 1);
        let lambda = barycentric_weights(&interp_s);
        let (phi, psi) = lagrange_matrices(&interp_s, &lambda, &quad_s);
        let identity = k == degree + 1;
        let nv = (degree - 1) * N;
        let nd = degree - 1;
        let mut psi_int = Vec::with_capacity(k * nd);
        for q in 0..k {
            for j in 1..degree {
                psi_int.push(psi[(q, j)]);
            }
        }
        Ok(Self {
            settings,
            degree,
            interp_s,
            lambda,
            quad_s,
            weights,
            phi,
            psi_t: psi.transpose(),
            psi,
            psi_int,
            identity,
            origin: SVector::zeros(),
            lo_abs: SVector::zeros(),
            hi_abs: SVector::zeros(),
            lo_off: SVector::zeros(),
            hi_off: SVector::zeros(),
            node_offsets: vec![SVector::zeros(); degree + 1],
            trial_offsets: vec![SVector::zeros(); degree + 1],
            abs_nodes: vec![SVector::zeros(); degree + 1],
            quad_path: vec![SVector::zeros(); k],
            quad_velocity: vec![SVector::zeros(); k],
            quad_metric: vec![SMatrix::zeros(); k],
            trial_path: vec![SVector::zeros(); k],
            trial_velocity: vec![SVector::zeros(); k],
            trial_metric: vec![SMatrix::zeros(); k],
            velocity_grad: vec![SVector::zeros(); k],
            path_grad: vec![SVector::zeros(); k],
            dw_applied: vec![SMatrix::zeros(); k],
            velocity_hessian: vec![SMatrix::zeros(); k],
            mixed_hessian: vec![SMatrix::zeros(); k],
            path_hessian: vec![SMatrix::zeros(); k],
            grad: vec![SVector::zeros(); nd],
            step: vec![SVector::zeros(); nd],
            active: vec![false; nv],
            hess: vec![SMatrix::zeros(); nd * nd],
            chol: vec![SMatrix::zeros(); nd * nd],
            chol_dinv: vec![SMatrix::zeros(); nd],
            chol_reusable: false,
            last_shift: 0.0,
            has_previous: false,
        })
    }

    /// The settings the workspace was built for.
    pub fn settings(&self) -> &GeodesicSettings {
        &self.settings
    }

    /// Forget the last path: the next [`WarmStart::Previous`] solve starts cold.
    pub fn reset(&mut self) {
        self.has_previous = false;
        self.chol_reusable = false;
    }

    /// Whether a previous path is available for [`WarmStart::Previous`].
    pub fn has_previous(&self) -> bool {
        self.has_previous
    }

    /// The quadrature nodes `s_k` in `[0, 1]` (increasing; `s_0 = 0`, `s_{K-1} = 1`).
    pub fn quadrature_nodes(&self) -> &[f64] {
        &self.quad_s
    }

    /// The Legendre-Gauss-Lobatto weights `w_k` on `[0, 1]` (they sum to 1).
    pub fn quadrature_weights(&self) -> &[f64] {
        &self.weights
    }

    /// The interpolation nodes (Legendre-Gauss-Lobatto points of `[0, 1]`, `D + 1`).
    pub fn interpolation_nodes(&self) -> &[f64] {
        &self.interp_s
    }

    /// The path's values at the interpolation nodes (`p_0 = x*`, `p_D = x`) after the
    /// last solve.
    pub fn node_values(&self) -> &[SVector<f64, N>] {
        &self.abs_nodes
    }

    /// The path `gamma(s_k)` at the quadrature nodes after the last solve.
    pub fn path(&self) -> &[SVector<f64, N>] {
        &self.quad_path
    }

    /// The derivative `gamma_s(s_k)` at the quadrature nodes after the last solve.
    pub fn path_derivative(&self) -> &[SVector<f64, N>] {
        &self.quad_velocity
    }

    /// The path at an arbitrary `s in [0, 1]` (barycentric interpolation of the node
    /// values of the last solve); `s` is clamped to `[0, 1]`.
    pub fn path_at(&self, s: f64) -> SVector<f64, N> {
        let s = if s.is_nan() { 0.0 } else { s.clamp(0.0, 1.0) };
        let mut num = SVector::<f64, N>::zeros();
        let mut den = 0.0;
        for (j, &sj) in self.interp_s.iter().enumerate() {
            let diff = s - sj;
            if diff.abs() <= 1e-15 {
                return self.abs_nodes[j];
            }
            let r = self.lambda[j] / diff;
            num += self.abs_nodes[j] * r;
            den += r;
        }
        num / den
    }

    /// Compute the geodesic from `gamma(0) = x_star` to `gamma(1) = x` under `metric`
    /// (eq. geodesic) and the Riemannian distance and energy (eq. Riemannian distance and
    /// energy), keeping the path in `metric.domain()`.
    ///
    /// Algorithm (projected Newton, Bertsekas 1982):
    /// ```text
    /// p <- straight line or shifted previous path       (unknowns: offsets p_j - x*)
    /// repeat
    ///     g, H <- gradient and exact Hessian of E(p) (dM = -M dW M, d2M likewise)
    ///     stop if |p - P(p - g)|_inf <= min(tol max(1, E), rel_tol sqrt(E))
    ///                                                        (P: projection on the box)
    ///     (simplified Newton: while the last step has cut |g| by 100x and no bound is
    ///      active, the step reuses the last Hessian factor, also the previous solve's
    ///      for a warm start with |g| <= 1e-3 sqrt(E); if it fails, an exact step follows)
    ///     A <- free values at a bound with g pointing outward
    ///     solve (H_FF + tau I) d_F = g_F (tau = 0 unless H_FF is not PD), d_A = g_A / H_AA
    ///     backtrack alpha = 1, 1/2, ... until E(P(p - alpha d)) satisfies Armijo and
    ///     every quadrature node lies in the domain with W positive definite
    /// ```
    ///
    /// # Errors
    /// [`GeodesicError::NonFinite`] for a NaN or infinite endpoint,
    /// [`GeodesicError::OutsideDomain`] for an endpoint outside `metric.domain()`,
    /// [`GeodesicError::NotPositiveDefinite`] when `W` is not positive definite at a node
    /// of the straight line (inside the domain, so the metric is invalid there).
    ///
    /// # Accuracy at small distances
    /// The unknowns are the offsets `p_j - x*` of the nodes, so the path derivative
    /// `c_s = sum_j psi_j (p_j - x*)` carries round-off relative to `d`, not to `|x*|`, and
    /// the stopping test tightens with `sqrt(E)`, the scale of the first variation
    /// `dE/dx` ([`GeodesicSettings::relative_tolerance`]): distance and first variation
    /// keep their relative accuracy down to
    /// distances near the round-off of the endpoints themselves (`x - x*` is formed once,
    /// in absolute coordinates). `x = x*` gives the straight (constant) path, `E = 0`, in
    /// one iteration.
    pub fn solve<Mt: RiemannianMetric<N> + ?Sized>(
        &mut self,
        metric: &Mt,
        x_star: &SVector<f64, N>,
        x: &SVector<f64, N>,
        start: WarmStart,
    ) -> Result<GeodesicReport<N>, GeodesicError> {
        check_finite("x_star", x_star)?;
        check_finite("x", x)?;
        let domain = metric.domain();
        check_domain(&domain, Endpoint::Reference, x_star)?;
        check_domain(&domain, Endpoint::State, x)?;
        let d = self.degree;
        self.origin = *x_star;
        self.lo_abs = *domain.lo();
        self.hi_abs = *domain.hi();
        self.lo_off = domain.lo() - x_star;
        self.hi_off = domain.hi() - x_star;
        let e_new = x - x_star;

        // Initial path, in offsets from x*.
        let mut used = WarmStart::Cold;
        let mut energy = f64::NAN;
        let zero_length = e_new.iter().all(|&v| v == 0.0);
        if start == WarmStart::Previous && self.has_previous && !zero_length {
            // p'_j = p_j + (1 - s_j) dx* + s_j dx, i.e. offsets move by s_j (e_new - e_old).
            let de = e_new - self.node_offsets[d];
            for j in 0..=d {
                let s = self.interp_s[j];
                let p = self.node_offsets[j] + de * s;
                self.trial_offsets[j] = clamp(&p, &self.lo_off, &self.hi_off);
            }
            self.trial_offsets[0] = SVector::zeros();
            self.trial_offsets[d] = e_new;
            if let Ok(e) = self.evaluate_trial(metric) {
                self.accept_trial();
                energy = e;
                used = WarmStart::Previous;
            }
        }
        self.has_previous = false;
        if used == WarmStart::Cold {
            for j in 0..=d {
                self.trial_offsets[j] = e_new * self.interp_s[j];
            }
            self.trial_offsets[0] = SVector::zeros();
            self.trial_offsets[d] = e_new;
            match self.evaluate_trial(metric) {
                Ok(e) => {
                    self.accept_trial();
                    energy = e;
                }
                Err(f) => {
                    let node = f.node;
                    return Err(GeodesicError::NotPositiveDefinite {
                        node,
                        s: self.quad_s.get(node).copied().unwrap_or(f64::NAN),
                        point: self
                            .trial_path
                            .get(node)
                            .map(|p| p.iter().copied().collect())
                            .unwrap_or_default(),
                    });
                }
            }
        }

        let tol = self.settings.tolerance;
        let rel_tol = self.settings.relative_tolerance;
        let mut iterations = 0;
        let mut factorizations = 0;
        let status;
        let mut pg_norm;
        // Projected gradient norm at the previous step. A warm start may begin with the
        // previous solve's factor (a simplified-Newton step across solves: the endpoints
        // moved a little, so the Hessian did too); a cold start never does.
        let mut pg_at_step = f64::INFINITY;
        if used != WarmStart::Previous {
            self.chol_reusable = false;
        }
        loop {
            iterations += 1;
            self.gradient(metric);
            pg_norm = self.projected_gradient_norm();
            if pg_norm <= (tol * energy.max(1.0)).min(rel_tol * energy.max(0.0).sqrt()) {
                status = GeodesicStatus::Converged;
                break;
            }
            if iterations >= self.settings.max_iterations {
                status = GeodesicStatus::MaxIterations;
                break;
            }
            // In the quadratic regime (the last step cut the gradient 100x), the Hessian
            // has barely moved: a simplified-Newton step with the kept factor saves the
            // assembly and the factorisation, and is repeated while each such step still
            // cuts the gradient 100x. The stopping test is unchanged.
            let reuse = if iterations == 1 {
                // Across solves: only for a warm start that is already close.
                pg_norm <= REUSE_FIRST * energy.max(0.0).sqrt()
            } else {
                pg_norm <= 1e-2 * pg_at_step
            };
            pg_at_step = pg_norm;
            if self.chol_reusable && reuse {
                if let Some(e) = self.newton_step(metric, energy, pg_norm, true) {
                    energy = e;
                    continue;
                }
            }
            self.hessian(metric);
            factorizations += 1;
            match self.newton_step(metric, energy, pg_norm, false) {
                Some(e) => energy = e,
                None => {
                    status = GeodesicStatus::Stalled;
                    break;
                }
            }
        }

        let (de_dx_star, de_dx) = self.endpoint_gradients();
        let active_bounds = self.count_active();
        for j in 0..=d {
            self.abs_nodes[j] = clamp(
                &(self.origin + self.node_offsets[j]),
                &self.lo_abs,
                &self.hi_abs,
            );
        }
        self.abs_nodes[0] = *x_star;
        self.abs_nodes[d] = *x;
        let mut domain_excursion: f64 = 0.0;
        for c in &self.quad_path {
            for a in 0..N {
                let out = (domain.lo()[a] - c[a]).max(c[a] - domain.hi()[a]);
                domain_excursion = domain_excursion.max(out);
            }
        }
        self.has_previous = true;
        let energy = energy.max(0.0);
        Ok(GeodesicReport {
            status,
            distance: energy.sqrt(),
            energy,
            iterations,
            factorizations,
            gradient_norm: pg_norm,
            de_dx,
            de_dx_star,
            start: used,
            active_bounds,
            domain_excursion,
        })
    }

    /// Evaluate the trial node offsets: path at the quadrature nodes (absolute), its
    /// derivative (from the offsets), `M` there, energy.
    fn evaluate_trial<Mt: RiemannianMetric<N> + ?Sized>(
        &mut self,
        metric: &Mt,
    ) -> Result<f64, NodeFailure> {
        let k = self.quad_s.len();
        let dp1 = self.degree + 1;
        for q in 0..k {
            let mut path_q = SVector::<f64, N>::zeros();
            let mut velocity_q = SVector::<f64, N>::zeros();
            // Row q of psi is column q of its transpose: contiguous.
            for (p, &ps) in self.trial_offsets.iter().zip(column(&self.psi_t, q)) {
                velocity_q += p * ps;
            }
            if self.identity {
                // The interpolation node itself, kept in the domain (the offset bounds
                // hold it there up to one rounding of the sum).
                path_q = clamp(
                    &(self.origin + self.trial_offsets[q]),
                    &self.lo_abs,
                    &self.hi_abs,
                );
            } else {
                for j in 0..dp1 {
                    path_q += self.trial_offsets[j] * self.phi[(q, j)];
                }
                path_q += self.origin;
            }
            self.trial_path[q] = path_q;
            self.trial_velocity[q] = velocity_q;
        }
        // With K = D + 1 the quadrature nodes are the interpolation nodes, which the
        // projection keeps in the domain. With K > D + 1 the nodes between them may
        // overshoot it by the interpolation error; W must be positive definite there.
        let mut e = 0.0;
        for q in 0..k {
            let path_q = self.trial_path[q];
            let w = metric.w(&path_q);
            let Some(ch) = w.cholesky() else {
                return Err(NodeFailure { node: q });
            };
            let metric_q = ch.inverse();
            let velocity_q = self.trial_velocity[q];
            let energy_q = velocity_q.dot(&(metric_q * velocity_q));
            if !energy_q.is_finite() {
                return Err(NodeFailure { node: q });
            }
            self.trial_metric[q] = metric_q;
            e += self.weights[q] * energy_q;
        }
        Ok(e)
    }

    /// Make the trial path the current one (swaps buffers, no allocation).
    fn accept_trial(&mut self) {
        std::mem::swap(&mut self.node_offsets, &mut self.trial_offsets);
        std::mem::swap(&mut self.quad_path, &mut self.trial_path);
        std::mem::swap(&mut self.quad_velocity, &mut self.trial_velocity);
        std::mem::swap(&mut self.quad_metric, &mut self.trial_metric);
    }

    /// Gradient of the discrete energy at the current path (all quadrature-node partials,
    /// assembled over the interior nodes), keeping `q_i = dW_i y` for the Hessian.
    ///
    /// Per node, with `y = M v`, `q_i = dW_i y`: `dE/dv = 2 w y`,
    /// `dE/dc_i = -w y^T q_i`, and the Hessian blocks `E_vv = 2 w M`,
    /// `E_vc = -2 w M Q`, `E_cc[i][l] = w (2 q_i^T M q_l - y^T d2W_il y)`.
    fn gradient<Mt: RiemannianMetric<N> + ?Sized>(&mut self, metric: &Mt) {
        let k = self.quad_s.len();
        for q in 0..k {
            let path_q = self.quad_path[q];
            let metric_q = self.quad_metric[q];
            let y = metric_q * self.quad_velocity[q];
            let dw_y = metric.dw_apply(&path_q, &y);
            let mut g = SVector::<f64, N>::zeros();
            for i in 0..N {
                g[i] = -y.dot(&dw_y.column(i));
            }
            let w = self.weights[q];
            self.velocity_grad[q] = y * (2.0 * w);
            self.path_grad[q] = g * w;
            self.dw_applied[q] = dw_y;
        }
        let d = self.degree;
        // Gradient over interior nodes j = 1..D-1.
        for j in 1..d {
            let mut gj = SVector::<f64, N>::zeros();
            for (g, &p) in self.velocity_grad.iter().zip(column(&self.psi, j)) {
                gj += g * p;
            }
            if !self.identity {
                for (g, &p) in self.path_grad.iter().zip(column(&self.phi, j)) {
                    gj += g * p;
                }
            }
            if self.identity {
                gj += self.path_grad[j];
            }
            self.grad[j - 1] = gj;
        }
    }

    /// The exact Hessian over the interior nodes at the current path (after
    /// [`Self::gradient`], whose `q_i = dW_i y` it reuses).
    fn hessian<Mt: RiemannianMetric<N> + ?Sized>(&mut self, metric: &Mt) {
        let k = self.quad_s.len();
        for q in 0..k {
            let metric_q = self.quad_metric[q];
            let dw_y = self.dw_applied[q];
            let metric_dw_y = metric_q * dw_y;
            let mut path_block = dw_y.transpose() * metric_dw_y * 2.0;
            // With K = D + 1 the end nodes are fixed: their E_cc block is never used.
            if !(self.identity && (q == 0 || q == k - 1)) {
                let y = metric_q * self.quad_velocity[q];
                path_block -= metric.d2w_quadratic(&self.quad_path[q], &y);
            }
            let w = self.weights[q];
            self.velocity_hessian[q] = metric_q * (2.0 * w);
            self.mixed_hessian[q] = metric_dw_y * (-2.0 * w);
            self.path_hessian[q] = path_block * w;
        }
        let d = self.degree;
        let nd = d - 1;
        // Lower block triangle (j >= l) of the Hessian over the interior nodes:
        // H_jl = sum_q [psi_qj psi_ql A_q + psi_qj phi_ql B_q + phi_qj psi_ql B_q^T
        //               + phi_qj phi_ql C_q].
        if self.identity {
            // The E_vv part as K rank-one block updates over contiguous rows of psi, into
            // the lower block triangle (the only part the factorisation reads).
            for j in 0..nd {
                for h in &mut self.hess[j * nd..j * nd + j + 1] {
                    *h = SMatrix::zeros();
                }
            }
            for q in 0..k {
                let row = &self.psi_int[q * nd..(q + 1) * nd];
                let a = self.velocity_hessian[q];
                for (j, &pj) in row.iter().enumerate() {
                    let u = a * pj;
                    let hrow = &mut self.hess[j * nd..j * nd + j + 1];
                    for (h, &pl) in hrow.iter_mut().zip(row) {
                        *h += u * pl;
                    }
                }
            }
            // Phi = I: q = l in the E_vc term, q = j in the E_cv term, E_cc on the diagonal.
            for j in 1..d {
                for l in 1..=j {
                    let h = &mut self.hess[(j - 1) * nd + (l - 1)];
                    *h += self.mixed_hessian[l] * self.psi[(l, j)];
                    *h += self.mixed_hessian[j].transpose() * self.psi[(j, l)];
                    if j == l {
                        *h += self.path_hessian[j];
                    }
                }
            }
        } else {
            for j in 1..d {
                for l in 1..=j {
                    let mut h = SMatrix::<f64, N, N>::zeros();
                    for q in 0..k {
                        let (pj, pl) = (self.psi[(q, j)], self.psi[(q, l)]);
                        let (fj, fl) = (self.phi[(q, j)], self.phi[(q, l)]);
                        h += self.velocity_hessian[q] * (pj * pl);
                        h += self.mixed_hessian[q] * (pj * fl);
                        h += self.mixed_hessian[q].transpose() * (fj * pl);
                        h += self.path_hessian[q] * (fj * fl);
                    }
                    self.hess[(j - 1) * nd + (l - 1)] = h;
                }
            }
        }
    }

    /// `dE/dp_0` and `dE/dp_D` at the current path (needs [`Self::gradient`]).
    fn endpoint_gradients(&self) -> (SVector<f64, N>, SVector<f64, N>) {
        let k = self.quad_s.len();
        let d = self.degree;
        let mut g0 = SVector::<f64, N>::zeros();
        let mut gd = SVector::<f64, N>::zeros();
        for q in 0..k {
            g0 += self.velocity_grad[q] * self.psi[(q, 0)] + self.path_grad[q] * self.phi[(q, 0)];
            gd += self.velocity_grad[q] * self.psi[(q, d)] + self.path_grad[q] * self.phi[(q, d)];
        }
        (g0, gd)
    }

    fn projected_gradient_norm(&self) -> f64 {
        let mut norm: f64 = 0.0;
        for j in 1..self.degree {
            for a in 0..N {
                let z = self.node_offsets[j][a];
                let g = self.grad[j - 1][a];
                let p = (z - g).clamp(self.lo_off[a], self.hi_off[a]);
                norm = norm.max((z - p).abs());
            }
        }
        norm
    }

    fn count_active(&self) -> usize {
        let mut n = 0;
        for j in 1..self.degree {
            for a in 0..N {
                let z = self.node_offsets[j][a];
                if z <= self.lo_off[a] || z >= self.hi_off[a] {
                    n += 1;
                }
            }
        }
        n
    }

    /// One projected Newton step with backtracking. Returns the new energy, or `None`
    /// when no step decreases the energy. With `reuse`, the step solves with the factor
    /// kept in `chol` (a simplified-Newton step) and is refused (`None`) when a bound is
    /// active; otherwise the current `hess` is factored, and `chol_reusable` records
    /// whether that factor is of the full, unshifted Hessian.
    fn newton_step<Mt: RiemannianMetric<N> + ?Sized>(
        &mut self,
        metric: &Mt,
        energy: f64,
        pg_norm: f64,
        reuse: bool,
    ) -> Option<f64> {
        let d = self.degree;
        // Active set (Bertsekas' epsilon-active bounds).
        for j in 1..d {
            for a in 0..N {
                let i = (j - 1) * N + a;
                let (lo, hi) = (self.lo_off[a], self.hi_off[a]);
                let eps = pg_norm.min(1e-3 * (hi - lo));
                let z = self.node_offsets[j][a];
                let g = self.grad[j - 1][a];
                self.active[i] = (z <= lo + eps && g > 0.0) || (z >= hi - eps && g < 0.0);
            }
        }
        let any_active = self.active.iter().any(|&a| a);
        if reuse && any_active {
            return None;
        }
        if !reuse {
            let factored = self.factor();
            self.chol_reusable = factored && !any_active && self.last_shift == 0.0;
            if !factored {
                return None;
            }
        }
        self.line_search(metric, energy)
    }

    /// Factor the reduced Hessian (active variables decoupled) into `chol`, with the
    /// smallest diagonal shift that makes it positive definite (kept in `last_shift`).
    fn factor(&mut self) -> bool {
        let nd = self.degree - 1;
        let mut max_diag: f64 = 0.0;
        for j in 0..nd {
            let h = &self.hess[j * nd + j];
            for a in 0..N {
                max_diag = max_diag.max(h[(a, a)].abs());
            }
        }
        if !(max_diag > 0.0 && max_diag.is_finite()) {
            max_diag = 1.0;
        }
        // Reduced Hessian: decouple active variables (zero their row and column in the
        // lower block triangle, keep a positive diagonal).
        for j in 0..nd {
            for a in 0..N {
                if !self.active[j * N + a] {
                    continue;
                }
                let hii = self.hess[j * nd + j][(a, a)];
                for l in 0..=j {
                    self.hess[j * nd + l].row_mut(a).fill(0.0);
                }
                for r in j..nd {
                    self.hess[r * nd + j].column_mut(a).fill(0.0);
                }
                self.hess[j * nd + j][(a, a)] = if hii > 0.0 { hii } else { max_diag };
            }
        }
        let mut shift = 0.0;
        let mut factored = false;
        for _ in 0..40 {
            if block_cholesky(&self.hess, nd, shift, &mut self.chol, &mut self.chol_dinv) {
                factored = true;
                break;
            }
            shift = if shift == 0.0 {
                1e-10 * max_diag
            } else {
                shift * 10.0
            };
        }
        self.last_shift = shift;
        factored
    }

    /// Solve for the step with `chol` and backtrack (Armijo on the projected path).
    fn line_search<Mt: RiemannianMetric<N> + ?Sized>(
        &mut self,
        metric: &Mt,
        energy: f64,
    ) -> Option<f64> {
        let d = self.degree;
        self.step.copy_from_slice(&self.grad);
        block_cholesky_solve(&self.chol, &self.chol_dinv, &mut self.step);
        let mut slope = 0.0;
        for (j, (g, st)) in self.grad.iter().zip(&self.step).enumerate() {
            for a in 0..N {
                if !self.active[j * N + a] {
                    slope += g[a] * st[a];
                }
            }
        }
        let sigma = self.settings.armijo;
        let mut alpha = 1.0;
        for _ in 0..=self.settings.max_line_search {
            self.trial_offsets[0] = self.node_offsets[0];
            self.trial_offsets[d] = self.node_offsets[d];
            let mut active_decrease = 0.0;
            for j in 1..d {
                let mut p = self.node_offsets[j];
                for a in 0..N {
                    let i = (j - 1) * N + a;
                    let z = p[a];
                    let zn =
                        (z - alpha * self.step[j - 1][a]).clamp(self.lo_off[a], self.hi_off[a]);
                    if self.active[i] {
                        active_decrease += self.grad[j - 1][a] * (z - zn);
                    }
                    p[a] = zn;
                }
                self.trial_offsets[j] = p;
            }
            let predicted = alpha * slope + active_decrease;
            if let Ok(e) = self.evaluate_trial(metric) {
                let roundoff = 1e-13 * energy.abs().max(1e-300);
                if e <= energy - sigma * predicted
                    || (predicted <= roundoff && e <= energy + roundoff)
                {
                    self.accept_trial();
                    return Some(e);
                }
            }
            alpha *= 0.5;
        }
        None
    }
}

pub(crate) fn check_finite<const N: usize>(
    what: &'static str,
    z: &SVector<f64, N>,
) -> Result<(), GeodesicError> {
    match z.iter().position(|v| !v.is_finite()) {
        None => Ok(()),
        Some(index) => Err(GeodesicError::NonFinite {
            what,
            index,
            value: z[index],
        }),
    }
}

/// Column `j` of a column-major matrix as a contiguous slice (empty when out of range);
/// plain slices iterate faster than nalgebra's strided column views in these inner loops.
#[inline]
fn column(a: &DMatrix<f64>, j: usize) -> &[f64] {
    let r = a.nrows();
    a.as_slice().get(j * r..(j + 1) * r).unwrap_or(&[])
}

/// A warm solve starts with the previous solve's Hessian factor (a simplified-Newton step
/// across solves) when its first projected gradient is below `REUSE_FIRST sqrt(E)`: the
/// endpoints then moved so little that the stale factor is accurate. Measured
/// (instruction counts, callgrind): -14 % for the MPC's geodesic solves on the paper's
/// example (60 closed-loop steps, 45 solves per step), +1 % for the tracking bench, whose
/// larger endpoint moves fail the test; at `1e-2` the tracking bench costs +18 %.
const REUSE_FIRST: f64 = 1e-3;

/// Componentwise clamp of `z` to `[lo, hi]`.
#[inline]
fn clamp<const N: usize>(
    z: &SVector<f64, N>,
    lo: &SVector<f64, N>,
    hi: &SVector<f64, N>,
) -> SVector<f64, N> {
    SVector::from_fn(|i, _| z[i].clamp(lo[i], hi[i]))
}

fn check_domain<const N: usize>(
    domain: &BoxSet<N>,
    endpoint: Endpoint,
    z: &SVector<f64, N>,
) -> Result<(), GeodesicError> {
    for i in 0..N {
        let (lo, hi) = (domain.lo()[i], domain.hi()[i]);
        if !(z[i] >= lo && z[i] <= hi) {
            return Err(GeodesicError::OutsideDomain {
                endpoint,
                index: i,
                value: z[i],
                lo,
                hi,
            });
        }
    }
    Ok(())
}
