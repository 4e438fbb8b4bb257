//! In-place dense Cholesky factorisation and solve on preallocated storage (no allocation).
//!
//! The factor `L` is stored *row-major* in the flat storage of an `n x n` `DMatrix`
//! (`l[i * n + k] = L_ik`), so the inner products of the factorisation run over contiguous
//! memory. The input `A` is symmetric, so its column-major storage reads the same row-major.

use nalgebra::{DMatrix, DVector};

/// Factor `a + shift I = L L^T` into `l` (same size as `a`, overwritten). Returns `false`
/// when a pivot is not positive or not finite.
pub(crate) fn cholesky_into(a: &DMatrix<f64>, shift: f64, l: &mut DMatrix<f64>) -> bool {
    let n = a.nrows();
    let a = a.as_slice();
    let l = l.as_mut_slice();
    if a.len() != n * n || l.len() != n * n {
        return false;
    }
    for j in 0..n {
        let (head, tail) = l.split_at_mut(j * n);
        let row_j = &mut tail[..n];
        // Off-diagonal entries L_jk, k < j, from rows k already done.
        for k in 0..j {
            let row_k = &head[k * n..k * n + k];
            let mut v = a[j * n + k];
            for (x, y) in row_j[..k].iter().zip(row_k) {
                v -= x * y;
            }
            row_j[k] = v / head[k * n + k];
        }
        let mut d = a[j * n + j] + shift;
        for x in &row_j[..j] {
            d -= x * x;
        }
        if !(d > 0.0 && d.is_finite()) {
            return false;
        }
        row_j[j] = d.sqrt();
    }
    true
}

/// Solve `L L^T x = b` in place (`x` holds `b` on entry), `L` as stored by
/// [`cholesky_into`].
pub(crate) fn cholesky_solve(l: &DMatrix<f64>, x: &mut DVector<f64>) {
    let n = l.nrows();
    let l = l.as_slice();
    let x = x.as_mut_slice();
    if l.len() != n * n || x.len() != n {
        return;
    }
    for i in 0..n {
        let row = &l[i * n..i * n + i];
        let mut v = x[i];
        for (a, b) in row.iter().zip(&x[..i]) {
            v -= a * b;
        }
        x[i] = v / l[i * n + i];
    }
    for i in (0..n).rev() {
        let mut v = x[i];
        for k in (i + 1)..n {
            v -= l[k * n + i] * x[k];
        }
        x[i] = v / l[i * n + i];
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn solves_against_nalgebra() {
        for n in [1, 2, 6, 19] {
            let b = DMatrix::from_fn(n, n, |i, j| ((i * 7 + j * 3) % 5) as f64 - 2.0);
            let a = &b * b.transpose() + DMatrix::identity(n, n);
            let mut l = DMatrix::zeros(n, n);
            assert!(cholesky_into(&a, 0.0, &mut l));
            let rhs = DVector::from_fn(n, |i, _| i as f64 + 1.0);
            let mut x = rhs.clone();
            cholesky_solve(&l, &mut x);
            let reference = a.clone().cholesky().unwrap().solve(&rhs);
            assert!((&x - reference).norm() < 1e-10 * (1.0 + x.norm()));
            assert!((&a * &x - rhs).norm() < 1e-9);
        }
        let indefinite = DMatrix::from_row_slice(2, 2, &[1.0, 2.0, 2.0, 1.0]);
        let mut l2 = DMatrix::zeros(2, 2);
        assert!(!cholesky_into(&indefinite, 0.0, &mut l2));
        assert!(cholesky_into(&indefinite, 1.5, &mut l2));
    }
}
