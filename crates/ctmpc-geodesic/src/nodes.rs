//! Nodes: Chebyshev-Gauss-Lobatto points of `[0, 1]`, Clenshaw-Curtis weights, and the
//! Lagrange interpolation and differentiation matrices from the `D + 1` interpolation
//! nodes to the `K` quadrature nodes (barycentric formulas, Berrut and Trefethen 2004).

use nalgebra::DMatrix;

/// The `n + 1` Chebyshev-Gauss-Lobatto points of `[0, 1]`, increasing:
/// `s_j = (1 - cos(pi j / n)) / 2`, so `s_0 = 0`, `s_n = 1`.
pub(crate) fn lobatto_points(n: usize) -> Vec<f64> {
    (0..=n)
        .map(|j| {
            // sin form is symmetric and exact at the ends.
            let t = std::f64::consts::FRAC_PI_2 * j as f64 / n as f64;
            let s = t.sin();
            s * s
        })
        .collect()
}

/// Clenshaw-Curtis weights for the `n + 1` points of [`lobatto_points`] on `[0, 1]`
/// (they sum to 1; explicit formula, e.g. Trefethen, *Spectral Methods in MATLAB*,
/// `clencurt`, mapped from `[-1, 1]`).
pub(crate) fn clenshaw_curtis_weights(n: usize) -> Vec<f64> {
    let pi = std::f64::consts::PI;
    let mut w = vec![0.0; n + 1];
    for (j, wj) in w.iter_mut().enumerate() {
        let theta = pi * j as f64 / n as f64;
        let mut sum = 0.0;
        for k in 1..=(n / 2) {
            let b = if 2 * k == n { 1.0 } else { 2.0 };
            sum += b / (4.0 * (k * k) as f64 - 1.0) * (2.0 * k as f64 * theta).cos();
        }
        let c = if j == 0 || j == n { 1.0 } else { 2.0 };
        // On [-1, 1]: c/n (1 - sum); on [0, 1] half of that.
        *wj = 0.5 * c / n as f64 * (1.0 - sum);
    }
    w
}

/// Interpolation matrix `Phi[k][j] = L_j(t_k)` and differentiation matrix
/// `Psi[k][j] = L_j'(t_k)` (derivative in `s`) of the Lagrange basis on the
/// Chebyshev-Gauss-Lobatto points `s` (degree `D = s.len() - 1`) at the points `t`.
pub(crate) fn lagrange_matrices(s: &[f64], t: &[f64]) -> (DMatrix<f64>, DMatrix<f64>) {
    let n = s.len() - 1;
    // Barycentric weights of CGL points: (-1)^j, halved at the ends (any common scale).
    let lambda: Vec<f64> = (0..=n)
        .map(|j| {
            let sign = if j % 2 == 0 { 1.0 } else { -1.0 };
            if j == 0 || j == n {
                0.5 * sign
            } else {
                sign
            }
        })
        .collect();
    let k = t.len();
    let mut phi = DMatrix::zeros(k, n + 1);
    let mut psi = DMatrix::zeros(k, n + 1);
    for (row, &tk) in t.iter().enumerate() {
        let hit = s.iter().position(|&sj| (tk - sj).abs() <= 1e-14);
        match hit {
            Some(m) => {
                phi[(row, m)] = 1.0;
                let mut diag = 0.0;
                for j in 0..=n {
                    if j != m {
                        let d = lambda[j] / lambda[m] / (s[m] - s[j]);
                        psi[(row, j)] = d;
                        diag -= d;
                    }
                }
                psi[(row, m)] = diag;
            }
            None => {
                let mut denom = 0.0;
                let mut inv_sum = 0.0;
                for j in 0..=n {
                    let r = 1.0 / (tk - s[j]);
                    denom += lambda[j] * r;
                    inv_sum += r;
                }
                for j in 0..=n {
                    let r = 1.0 / (tk - s[j]);
                    let l = lambda[j] * r / denom;
                    phi[(row, j)] = l;
                    psi[(row, j)] = l * (inv_sum - r);
                }
            }
        }
    }
    (phi, psi)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn clenshaw_curtis_integrates_polynomials_exactly() {
        for n in 2..12 {
            let s = lobatto_points(n);
            let w = clenshaw_curtis_weights(n);
            for p in 0..=n {
                let q: f64 = s.iter().zip(&w).map(|(x, w)| w * x.powi(p as i32)).sum();
                assert!((q - 1.0 / (p as f64 + 1.0)).abs() < 1e-14, "n {n} p {p}");
            }
        }
    }

    #[test]
    fn lagrange_matrices_reproduce_polynomials_and_derivatives() {
        let d = 7;
        let s = lobatto_points(d);
        let t = lobatto_points(12);
        let t: Vec<f64> = t.into_iter().chain([0.123, 0.77]).collect();
        let (phi, psi) = lagrange_matrices(&s, &t);
        for p in 0..=d as i32 {
            for (k, &tk) in t.iter().enumerate() {
                let v: f64 = (0..=d).map(|j| phi[(k, j)] * s[j].powi(p)).sum();
                let dv: f64 = (0..=d).map(|j| psi[(k, j)] * s[j].powi(p)).sum();
                let exact_d = if p == 0 {
                    0.0
                } else {
                    p as f64 * tk.powi(p - 1)
                };
                assert!((v - tk.powi(p)).abs() < 1e-12);
                assert!(
                    (dv - exact_d).abs() < 1e-10,
                    "p {p} t {tk}: {dv} vs {exact_d}"
                );
            }
        }
    }
}
