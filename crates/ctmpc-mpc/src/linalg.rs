//! Small dense linear algebra on caller-owned row-major buffers (no allocation): the
//! Cholesky factorisation and solves used by the QP solver, whose size (`N * M`
//! decision variables) is only known at run time.

/// Factor the symmetric `n x n` row-major matrix `a` in place as `L L^T` (the lower
/// triangle of `a` becomes `L`; the strict upper triangle is left untouched). Returns
/// `false` when a pivot is not positive (the matrix is not positive definite).
pub(crate) fn cholesky_in_place(a: &mut [f64], n: usize) -> bool {
    if a.len() < n * n {
        return false;
    }
    for j in 0..n {
        let mut d = a[j * n + j];
        for k in 0..j {
            d -= a[j * n + k] * a[j * n + k];
        }
        if !(d > 0.0 && d.is_finite()) {
            return false;
        }
        let d = d.sqrt();
        a[j * n + j] = d;
        for i in (j + 1)..n {
            let mut s = a[i * n + j];
            for k in 0..j {
                s -= a[i * n + k] * a[j * n + k];
            }
            a[i * n + j] = s / d;
        }
    }
    true
}

/// Solve `L L^T x = b` in place (`b` becomes `x`) with the factor from
/// [`cholesky_in_place`].
pub(crate) fn cholesky_solve_in_place(l: &[f64], n: usize, b: &mut [f64]) {
    // Forward: L y = b.
    for i in 0..n {
        let mut s = b[i];
        for k in 0..i {
            s -= l[i * n + k] * b[k];
        }
        b[i] = s / l[i * n + i];
    }
    // Backward: L^T x = y.
    for i in (0..n).rev() {
        let mut s = b[i];
        for k in (i + 1)..n {
            s -= l[k * n + i] * b[k];
        }
        b[i] = s / l[i * n + i];
    }
}

/// `max_i |v_i|` (0 for an empty slice).
pub(crate) fn norm_inf(v: &[f64]) -> f64 {
    v.iter().fold(0.0, |m, x| m.max(x.abs()))
}

/// `sum_i a_i b_i`.
pub(crate) fn dot(a: &[f64], b: &[f64]) -> f64 {
    a.iter().zip(b).map(|(x, y)| x * y).sum()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn cholesky_solves_against_nalgebra() {
        let m = nalgebra::Matrix3::new(4.0, 1.0, 0.5, 1.0, 3.0, 0.2, 0.5, 0.2, 2.0);
        let b = nalgebra::Vector3::new(1.0, -2.0, 0.5);
        let reference = m.lu().solve(&b).unwrap();
        let mut a: Vec<f64> = (0..9).map(|k| m[(k / 3, k % 3)]).collect();
        assert!(cholesky_in_place(&mut a, 3));
        let mut x = b.as_slice().to_vec();
        cholesky_solve_in_place(&a, 3, &mut x);
        for i in 0..3 {
            assert!((x[i] - reference[i]).abs() < 1e-12);
        }
    }

    #[test]
    fn cholesky_rejects_indefinite() {
        let mut a = vec![1.0, 2.0, 2.0, 1.0];
        assert!(!cholesky_in_place(&mut a, 2));
    }
}
