//! In-place dense Cholesky factorisation and solve on preallocated storage (no allocation).

use nalgebra::{DMatrix, DVector};

/// Factor `a + shift I = L L^T` into the lower triangle of `l` (`a` is read from its lower
/// triangle, `l` has the same size). Returns `false` when a pivot is not positive or not
/// finite.
pub(crate) fn cholesky_into(a: &DMatrix<f64>, shift: f64, l: &mut DMatrix<f64>) -> bool {
    let n = a.nrows();
    for j in 0..n {
        let mut d = a[(j, j)] + shift;
        for k in 0..j {
            d -= l[(j, k)] * l[(j, k)];
        }
        if !(d > 0.0 && d.is_finite()) {
            return false;
        }
        let d = d.sqrt();
        l[(j, j)] = d;
        for i in (j + 1)..n {
            let mut v = a[(i, j)];
            for k in 0..j {
                v -= l[(i, k)] * l[(j, k)];
            }
            l[(i, j)] = v / d;
        }
    }
    true
}

/// Solve `L L^T x = b` in place (`x` holds `b` on entry).
pub(crate) fn cholesky_solve(l: &DMatrix<f64>, x: &mut DVector<f64>) {
    let n = l.nrows();
    for i in 0..n {
        let mut v = x[i];
        for k in 0..i {
            v -= l[(i, k)] * x[k];
        }
        x[i] = v / l[(i, i)];
    }
    for i in (0..n).rev() {
        let mut v = x[i];
        for k in (i + 1)..n {
            v -= l[(k, i)] * x[k];
        }
        x[i] = v / l[(i, i)];
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn solves_against_nalgebra() {
        let n = 6;
        let b = DMatrix::from_fn(n, n, |i, j| ((i * 7 + j * 3) % 5) as f64 - 2.0);
        let a = &b * b.transpose() + DMatrix::identity(n, n);
        let mut l = DMatrix::zeros(n, n);
        assert!(cholesky_into(&a, 0.0, &mut l));
        let rhs = DVector::from_fn(n, |i, _| i as f64 + 1.0);
        let mut x = rhs.clone();
        cholesky_solve(&l, &mut x);
        assert!((&a * &x - rhs).norm() < 1e-10);
        let indefinite = DMatrix::from_row_slice(2, 2, &[1.0, 2.0, 2.0, 1.0]);
        let mut l2 = DMatrix::zeros(2, 2);
        assert!(!cholesky_into(&indefinite, 0.0, &mut l2));
        assert!(cholesky_into(&indefinite, 1.5, &mut l2));
    }
}
