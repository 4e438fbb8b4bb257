//! In-place dense block Cholesky factorisation and solve on preallocated storage (no
//! allocation), for the Newton systems of the geodesic solver.
//!
//! The Hessian over the interior node values of an `N`-dimensional path is an `n x n` array
//! of `N x N` blocks (one block row per interior node). Blocks are fixed-size
//! [`SMatrix`]es, stored row-major in a flat slice (`a[j * n + l]` is block `(j, l)`); only
//! the lower triangle `l <= j` is read. Working on `N x N` blocks keeps every inner
//! operation a small fixed-size product the compiler unrolls, instead of a scalar loop of
//! variable length: for the Lotka-Volterra solve (`N = 2`, `n = 9`) the factorisation takes
//! about half the time of the scalar column-oriented one it replaced.

use nalgebra::{SMatrix, SVector};

/// Factor `a + shift I = L L^T` by blocks. `l` receives the lower block triangle of `L`
/// (`l[j * n + k]`, `k <= j`; the diagonal blocks lower triangular), `dinv` the inverses of
/// the diagonal blocks `L_jj^{-1}`. Returns `false` when a pivot is not positive or not
/// finite (the matrix plus shift is not positive definite), or on a size mismatch.
///
/// Block recurrence (the scalar Cholesky recurrence with blocks for scalars):
/// `L_jk = (A_jk - sum_{m<k} L_jm L_km^T) L_kk^{-T}`,
/// `L_jj = chol(A_jj + shift I - sum_{m<j} L_jm L_jm^T)`.
pub(crate) fn block_cholesky<const N: usize>(
    a: &[SMatrix<f64, N, N>],
    n: usize,
    shift: f64,
    l: &mut [SMatrix<f64, N, N>],
    dinv: &mut [SMatrix<f64, N, N>],
) -> bool {
    if a.len() != n * n || l.len() != n * n || dinv.len() != n {
        return false;
    }
    for j in 0..n {
        for k in 0..j {
            let mut s = a[j * n + k];
            for m in 0..k {
                s -= l[j * n + m] * l[k * n + m].transpose();
            }
            l[j * n + k] = s * dinv[k].transpose();
        }
        let mut s = a[j * n + j];
        for m in 0..j {
            let ljm = l[j * n + m];
            s -= ljm * ljm.transpose();
        }
        for i in 0..N {
            s[(i, i)] += shift;
        }
        let Some((ljj, inv)) = small_cholesky(&s) else {
            return false;
        };
        l[j * n + j] = ljj;
        dinv[j] = inv;
    }
    true
}

/// Solve `L L^T x = b` in place (`x` holds `b` on entry, one `N`-block per block row), with
/// `L` and the diagonal-block inverses from [`block_cholesky`].
pub(crate) fn block_cholesky_solve<const N: usize>(
    l: &[SMatrix<f64, N, N>],
    dinv: &[SMatrix<f64, N, N>],
    x: &mut [SVector<f64, N>],
) {
    let n = x.len();
    if l.len() != n * n || dinv.len() != n {
        return;
    }
    for j in 0..n {
        let mut v = x[j];
        for k in 0..j {
            v -= l[j * n + k] * x[k];
        }
        x[j] = dinv[j] * v;
    }
    for j in (0..n).rev() {
        let mut v = x[j];
        for k in (j + 1)..n {
            v -= l[k * n + j].tr_mul(&x[k]);
        }
        x[j] = dinv[j].tr_mul(&v);
    }
}

/// The Cholesky factor `L` (lower triangular, `s = L L^T`) of a small symmetric block and
/// `L^{-1}`; `None` when a pivot is not positive and finite. Reads the lower triangle.
fn small_cholesky<const N: usize>(
    s: &SMatrix<f64, N, N>,
) -> Option<(SMatrix<f64, N, N>, SMatrix<f64, N, N>)> {
    let mut l = SMatrix::<f64, N, N>::zeros();
    for j in 0..N {
        let mut d = s[(j, j)];
        for k in 0..j {
            d -= l[(j, k)] * l[(j, k)];
        }
        if !(d > 0.0 && d.is_finite()) {
            return None;
        }
        let ljj = d.sqrt();
        l[(j, j)] = ljj;
        for i in (j + 1)..N {
            let mut v = s[(i, j)];
            for k in 0..j {
                v -= l[(i, k)] * l[(j, k)];
            }
            l[(i, j)] = v / ljj;
        }
    }
    // Inverse of the lower-triangular factor by forward substitution, column by column.
    let mut inv = SMatrix::<f64, N, N>::zeros();
    for c in 0..N {
        for i in c..N {
            let mut v = if i == c { 1.0 } else { 0.0 };
            for k in c..i {
                v -= l[(i, k)] * inv[(k, c)];
            }
            inv[(i, c)] = v / l[(i, i)];
        }
    }
    Some((l, inv))
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::{DMatrix, DVector};

    /// Split an `(n N) x (n N)` matrix into row-major `N x N` blocks.
    fn blocks<const N: usize>(a: &DMatrix<f64>, n: usize) -> Vec<SMatrix<f64, N, N>> {
        let mut out = vec![SMatrix::<f64, N, N>::zeros(); n * n];
        for j in 0..n {
            for l in 0..n {
                out[j * n + l] = a.fixed_view::<N, N>(j * N, l * N).into_owned();
            }
        }
        out
    }

    fn check<const N: usize>(n: usize) {
        let dim = n * N;
        let b = DMatrix::from_fn(dim, dim, |i, j| ((i * 7 + j * 3) % 5) as f64 - 2.0);
        let a = &b * b.transpose() + DMatrix::identity(dim, dim);
        let ab = blocks::<N>(&a, n);
        let mut l = vec![SMatrix::<f64, N, N>::zeros(); n * n];
        let mut dinv = vec![SMatrix::<f64, N, N>::zeros(); n];
        assert!(block_cholesky(&ab, n, 0.0, &mut l, &mut dinv));
        // The factor is nalgebra's (the Cholesky factor is unique).
        let reference = a.clone().cholesky().unwrap();
        let lref = reference.l();
        for j in 0..n {
            for k in 0..=j {
                let expect = lref.fixed_view::<N, N>(j * N, k * N).into_owned();
                assert!((l[j * n + k] - expect).norm() < 1e-10 * (1.0 + expect.norm()));
            }
            assert!((l[j * n + j] * dinv[j] - SMatrix::<f64, N, N>::identity()).norm() < 1e-12);
        }
        let rhs = DVector::from_fn(dim, |i, _| i as f64 + 1.0);
        let mut x: Vec<SVector<f64, N>> = (0..n)
            .map(|j| rhs.fixed_rows::<N>(j * N).into_owned())
            .collect();
        block_cholesky_solve(&l, &dinv, &mut x);
        let flat = DVector::from_iterator(dim, x.iter().flat_map(|v| v.iter().copied()));
        assert!((&a * &flat - &rhs).norm() < 1e-9 * rhs.norm());
        assert!((&flat - reference.solve(&rhs)).norm() < 1e-10 * (1.0 + flat.norm()));
    }

    #[test]
    fn block_factor_and_solve_match_nalgebra() {
        check::<1>(1);
        check::<1>(19);
        check::<2>(1);
        check::<2>(9);
        check::<3>(5);
        check::<6>(7);
    }

    #[test]
    fn indefinite_is_refused_and_a_shift_repairs_it() {
        let a = DMatrix::from_row_slice(
            4,
            4,
            &[
                1.0, 2.0, 0.0, 0.0, //
                2.0, 1.0, 0.0, 0.0, //
                0.0, 0.0, 1.0, 0.0, //
                0.0, 0.0, 0.0, 1.0,
            ],
        );
        let ab = blocks::<2>(&a, 2);
        let mut l = vec![SMatrix::<f64, 2, 2>::zeros(); 4];
        let mut dinv = vec![SMatrix::<f64, 2, 2>::zeros(); 2];
        assert!(!block_cholesky(&ab, 2, 0.0, &mut l, &mut dinv));
        assert!(block_cholesky(&ab, 2, 1.5, &mut l, &mut dinv));
        // A non-finite entry is refused, not propagated.
        let mut bad = ab.clone();
        bad[3][(1, 1)] = f64::NAN;
        assert!(!block_cholesky(&bad, 2, 0.0, &mut l, &mut dinv));
        // Size mismatches are refused.
        assert!(!block_cholesky(&ab, 3, 0.0, &mut l, &mut dinv));
    }
}
