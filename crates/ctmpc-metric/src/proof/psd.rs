//! Rigorous eigenvalue bounds for small symmetric interval matrices.
//!
//! [`lambda_min_lower`] returns a number `b` with `lambda_min(X) >= b` for **every**
//! symmetric real matrix `X` whose entries lie in the given intervals, accounting for every
//! floating-point rounding:
//!
//! ```text
//! s      <- lambda_min(mid) - delta           (a floating-point estimate, shifted down)
//! C      <- floating-point Cholesky factor of mid - s I   (fails: retry with a larger delta)
//! E      <- (X_int - s I) - C C^T             (interval arithmetic, outward rounding)
//! X - sI  = C C^T + E_X,  E_X in E            (for every X in X_int, exactly)
//! lambda_min(X) >= s + lambda_min(C C^T) - ||E_X||_2 >= s - rho(|E|)
//! ```
//!
//! `C C^T` is positive semidefinite whatever rounding produced `C` (it is the exact product
//! of a real matrix with its transpose), and `||E_X||_2 <= rho(|E_X|) <= rho(mag E)` for a
//! symmetric `E_X` (Perron-Frobenius). The spectral radius of the non-negative matrix
//! `mag E` is bounded from above by the Collatz-Wielandt bound
//! `rho(R) <= max_i (R v)_i / v_i` for any positive `v` (an induced norm of
//! `diag(v)^-1 R diag(v)`), with `v` from a few power iterations and every operation
//! rounded upwards. This is the residual form of Rump's verified Cholesky test (Rump,
//! BIT 46, 2006): one floating-point factorisation, one interval residual.

use ctmpc_model::Interval;
use nalgebra::DMatrix;

use crate::verify::nan_as_neg_inf;

/// A rigorous lower bound and a floating-point estimate of the smallest eigenvalue.
#[derive(Debug, Clone, Copy, PartialEq)]
pub(crate) struct EigLower {
    /// `lambda_min(X) >= bound` for every `X` in the interval matrix (`-inf` when nothing
    /// could be proven, e.g. a non-finite entry).
    pub(crate) bound: f64,
    /// `lambda_min(mid)` in floating point (NaN for non-finite entries).
    pub(crate) estimate: f64,
}

/// An upper bound (rounded upwards) on the spectral radius of the non-negative `k x k`
/// matrix `r` (row-major): the Collatz-Wielandt bound with a power-iteration vector.
/// `+inf` for non-finite or negative entries.
pub(crate) fn spectral_radius_upper(r: &[f64], k: usize) -> f64 {
    if r.len() != k * k || r.iter().any(|v| !(v.is_finite() && *v >= 0.0)) {
        return f64::INFINITY;
    }
    if k == 0 {
        return 0.0;
    }
    let mut v = vec![1.0; k];
    let mut w = vec![0.0; k];
    for _ in 0..24 {
        let mut top: f64 = 0.0;
        for i in 0..k {
            w[i] = (0..k).map(|j| r[i * k + j] * v[j]).sum();
            top = top.max(w[i]);
        }
        if !top.is_finite() {
            // Overflow: no useful bound.
            return f64::INFINITY;
        }
        if top <= 0.0 {
            // R v = 0 for the current positive v; the final bound below still decides.
            break;
        }
        for i in 0..k {
            // Keep v strictly positive (the bound needs v > 0).
            v[i] = (w[i] / top).max(1e-6);
        }
    }
    // Collatz-Wielandt with upward rounding: rho(R) <= max_i (R v)_i / v_i.
    let mut bound: f64 = 0.0;
    for i in 0..k {
        let mut s = 0.0;
        for j in 0..k {
            s = Interval::add_up(s, Interval::mul_up(r[i * k + j], v[j]));
        }
        // 0 / v is exact; any other quotient is rounded, so move it up.
        let q = s / v[i];
        let q = if q == 0.0 { 0.0 } else { q.next_up() };
        if !q.is_finite() {
            return f64::INFINITY;
        }
        bound = bound.max(q);
    }
    bound
}

/// Floating-point Cholesky `b = C C^T` of a `k x k` row-major matrix (lower triangle
/// read); `None` when a pivot is not positive.
fn cholesky(b: &[f64], k: usize) -> Option<Vec<f64>> {
    let mut c = vec![0.0; k * k];
    for j in 0..k {
        let mut d = b[j * k + j];
        for m in 0..j {
            d -= c[j * k + m] * c[j * k + m];
        }
        if !(d > 0.0 && d.is_finite()) {
            return None;
        }
        let djj = d.sqrt();
        c[j * k + j] = djj;
        for i in (j + 1)..k {
            let mut s = b[i * k + j];
            for m in 0..j {
                s -= c[i * k + m] * c[j * k + m];
            }
            c[i * k + j] = s / djj;
        }
    }
    Some(c)
}

/// The midpoint matrix of a `k x k` interval matrix (row-major, upper triangle read and
/// mirrored), its largest entry magnitude, or `None` for a non-finite entry.
fn midpoint(a: &[Interval], k: usize) -> Option<(Vec<f64>, f64)> {
    if a.len() != k * k || k == 0 {
        return None;
    }
    let mut mid = vec![0.0; k * k];
    let mut scale: f64 = 0.0;
    for i in 0..k {
        for j in 0..k {
            let e = if i <= j { a[i * k + j] } else { a[j * k + i] };
            if !e.is_finite() {
                return None;
            }
            mid[i * k + j] = e.mid();
            scale = scale.max(e.mag());
        }
    }
    Some((mid, scale))
}

/// The floating-point smallest eigenvalue of the midpoint of a `k x k` interval matrix
/// (NaN for a non-finite entry): an estimate, not a bound.
pub(crate) fn lambda_min_estimate(a: &[Interval], k: usize) -> f64 {
    midpoint(a, k).map_or(f64::NAN, |(mid, _)| {
        DMatrix::from_row_slice(k, k, &mid)
            .symmetric_eigenvalues()
            .min()
    })
}

/// A rigorous lower bound on `lambda_min(X)` over every symmetric `X` in the `k x k`
/// interval matrix `a` (row-major; only the upper triangle is read, the lower one is taken
/// as its mirror). See the module documentation for the method.
pub(crate) fn lambda_min_lower(a: &[Interval], k: usize) -> EigLower {
    let fail = EigLower {
        bound: f64::NEG_INFINITY,
        estimate: f64::NAN,
    };
    let Some((mid, scale)) = midpoint(a, k) else {
        return fail;
    };
    let entry = |i: usize, j: usize| if i <= j { a[i * k + j] } else { a[j * k + i] };
    let estimate = DMatrix::from_row_slice(k, k, &mid)
        .symmetric_eigenvalues()
        .min();
    if !estimate.is_finite() {
        return fail;
    }
    // The shift below the estimate that keeps the Cholesky of mid - s I stable.
    let mut delta = (32.0 * k as f64 * f64::EPSILON * scale).max(f64::MIN_POSITIVE);
    for _ in 0..4 {
        let s = estimate - delta;
        let mut b = mid.clone();
        for i in 0..k {
            b[i * k + i] -= s;
        }
        if let Some(c) = cholesky(&b, k) {
            let mut r = vec![0.0; k * k];
            for i in 0..k {
                for j in i..k {
                    let mut e = entry(i, j);
                    if i == j {
                        e -= Interval::point(s);
                    }
                    for m in 0..=i.min(j) {
                        e -= Interval::point(c[i * k + m]) * Interval::point(c[j * k + m]);
                    }
                    let g = e.mag();
                    r[i * k + j] = g;
                    r[j * k + i] = g;
                }
            }
            let rho = spectral_radius_upper(&r, k);
            let bound = Interval::add_down(s, -rho);
            return EigLower {
                bound: nan_as_neg_inf(bound),
                estimate,
            };
        }
        delta *= 1e2;
    }
    EigLower {
        bound: f64::NEG_INFINITY,
        estimate,
    }
}

#[cfg(test)]
#[allow(clippy::unwrap_used, clippy::expect_used)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    fn points(m: &DMatrix<f64>) -> Vec<Interval> {
        m.transpose().iter().map(|&v| Interval::point(v)).collect()
    }

    #[test]
    fn diagonal_bounds_are_tight() {
        let m = DMatrix::from_diagonal(&nalgebra::dvector![3.0, 1.0, 2.0]);
        let b = lambda_min_lower(&points(&m), 3);
        assert!(b.bound <= 1.0 && b.bound > 1.0 - 1e-11, "{b:?}");
    }

    #[test]
    fn radius_lowers_the_bound() {
        // [[2, 0], [0, 2]] +- 0.5 everywhere: the worst matrix [[1.5, 0.5], [0.5, 1.5]]
        // (or with -0.5) has lambda_min = 1.
        let a = [Interval::new(1.5, 2.5), Interval::new(-0.5, 0.5)];
        let a = vec![a[0], a[1], a[1], a[0]];
        let b = lambda_min_lower(&a, 2);
        assert!(b.bound <= 1.0 && b.bound > 0.99, "{b:?}");
    }

    /// Entries near the largest float: the residual's row sums overflow, and the matrix
    /// (off-diagonals down to -1.7e308) is indefinite, so nothing may be proven.
    #[test]
    fn overflowing_matrices_prove_nothing() {
        let d = Interval::point(1e308);
        let o = Interval::new(-1.7e308, 1.7e308);
        let a = [d, o, o, o, d, o, o, o, d];
        assert!(lambda_min_lower(&a, 3).bound <= 0.0);
    }

    #[test]
    fn non_finite_entries_prove_nothing() {
        let a = vec![
            Interval::point(1.0),
            Interval::ENTIRE,
            Interval::ENTIRE,
            Interval::point(1.0),
        ];
        assert_eq!(lambda_min_lower(&a, 2).bound, f64::NEG_INFINITY);
        let a = vec![Interval::nai(); 4];
        assert_eq!(lambda_min_lower(&a, 2).bound, f64::NEG_INFINITY);
    }

    #[test]
    fn spectral_radius_of_known_matrices() {
        // [[1, 1], [1, 1]] has rho = 2; a zero matrix 0; a reducible one its largest block.
        let r = spectral_radius_upper(&[1.0, 1.0, 1.0, 1.0], 2);
        assert!((2.0..2.0 + 1e-12).contains(&r), "{r}");
        assert_eq!(spectral_radius_upper(&[0.0; 9], 3), 0.0);
        let r = spectral_radius_upper(&[3.0, 0.0, 0.0, 1.0], 2);
        assert!((3.0..3.0 + 1e-9).contains(&r), "{r}");
        assert_eq!(
            spectral_radius_upper(&[f64::NAN, 0.0, 0.0, 1.0], 2),
            f64::INFINITY
        );
    }

    /// A random symmetric matrix with prescribed eigenvalues (up to the rounding of the
    /// similarity transform) from a product of Householder reflections.
    fn with_eigenvalues(eigs: &[f64], dirs: &[f64]) -> DMatrix<f64> {
        let k = eigs.len();
        let mut q = DMatrix::<f64>::identity(k, k);
        for r in 0..2 {
            let v = DMatrix::from_fn(k, 1, |i, _| dirs[(r * k + i) % dirs.len()] + 0.1);
            let n2 = (v.transpose() * &v)[(0, 0)];
            let h = DMatrix::<f64>::identity(k, k) - &v * v.transpose() * (2.0 / n2);
            q = h * q;
        }
        let a = &q
            * DMatrix::from_diagonal(&nalgebra::DVector::from_column_slice(eigs))
            * q.transpose();
        (&a + a.transpose()) * 0.5
    }

    proptest! {
        #![proptest_config(ProptestConfig::with_cases(512))]

        /// The bound never exceeds the smallest eigenvalue of the midpoint computed densely
        /// (up to that computation's own rounding), so a matrix with a negative eigenvalue
        /// is never accepted; nearly singular matrices included.
        #[test]
        fn never_above_the_dense_eigenvalue(
            k in 1usize..8,
            eigs in proptest::collection::vec(-3.0f64..3.0, 8),
            dirs in proptest::collection::vec(-1.0f64..1.0, 16),
            tiny in prop_oneof![Just(0.0), Just(1e-14), Just(-1e-14), Just(1e-10), Just(-1e-10), -1e-6f64..1e-6],
            rad in prop_oneof![Just(0.0), 0.0f64..1e-3],
        ) {
            let mut e: Vec<f64> = eigs[..k].to_vec();
            e[0] = tiny;
            let m = with_eigenvalues(&e, &dirs);
            let a: Vec<Interval> = m.transpose().iter().map(|&v| Interval::from_mid_rad(v, rad)).collect();
            let b = lambda_min_lower(&a, k);
            let dense = m.clone().symmetric_eigenvalues().min();
            let norm = m.iter().fold(0.0f64, |s, v| s.max(v.abs())) * k as f64;
            prop_assert!(b.bound <= dense + 64.0 * f64::EPSILON * norm,
                "bound {} above dense lambda_min {} (k = {k})", b.bound, dense);
            if dense < -64.0 * f64::EPSILON * norm {
                prop_assert!(b.bound < 0.0, "indefinite matrix accepted: bound {}", b.bound);
            }
        }

        /// Positive definite matrices with a clear margin are proven, with a bound close to
        /// the eigenvalue.
        #[test]
        fn clear_margins_are_proven(
            k in 1usize..8,
            eigs in proptest::collection::vec(0.5f64..3.0, 8),
            dirs in proptest::collection::vec(-1.0f64..1.0, 16),
        ) {
            let m = with_eigenvalues(&eigs[..k], &dirs);
            let b = lambda_min_lower(&points(&m), k);
            let dense = m.clone().symmetric_eigenvalues().min();
            prop_assert!(b.bound > 0.0);
            prop_assert!(b.bound > dense - 1e-9, "bound {} far below {}", b.bound, dense);
        }
    }
}
