//! Nodes: Legendre-Gauss-Lobatto points and weights on `[0, 1]`, and the
//! Lagrange interpolation and differentiation matrices from the `D + 1` interpolation
//! nodes to the `K` quadrature nodes (barycentric formulas, Berrut and Trefethen 2004).

use nalgebra::DMatrix;

/// The `n + 1` Legendre-Gauss-Lobatto (LGL) points of `[0, 1]` (increasing, `s_0 = 0`,
/// `s_n = 1`: the ends and the roots of `P_n'`) and their quadrature weights (summing to
/// 1; the rule is exact for polynomials of degree `2n - 1`). Newton iteration from the
/// Chebyshev-Gauss-Lobatto points, using `(1 - x^2) P_n'' = 2 x P_n' - n (n + 1) P_n`.
pub(crate) fn legendre_lobatto(n: usize) -> (Vec<f64>, Vec<f64>) {
    let nf = n as f64;
    let legendre = |x: f64| {
        // (P_n(x), P_n'(x)) by the three-term recurrence.
        let (mut p0, mut p1) = (1.0, x);
        for k in 2..=n {
            let p2 = ((2 * k - 1) as f64 * x * p1 - (k - 1) as f64 * p0) / k as f64;
            p0 = p1;
            p1 = p2;
        }
        let dp = if n == 0 {
            0.0
        } else {
            nf * (p0 - x * p1) / (1.0 - x * x)
        };
        (p1, dp, p0)
    };
    let mut x = vec![0.0; n + 1];
    let mut w = vec![0.0; n + 1];
    for j in 0..=n {
        // Nodes on [-1, 1] in decreasing order: x_j ~ cos(pi j / n).
        let mut z = (std::f64::consts::PI * j as f64 / nf).cos();
        if j == 0 {
            z = 1.0;
        } else if j == n {
            z = -1.0;
        } else {
            for _ in 0..100 {
                let (p, dp, _) = legendre(z);
                let d2p = (2.0 * z * dp - nf * (nf + 1.0) * p) / (1.0 - z * z);
                let dz = dp / d2p;
                z -= dz;
                if dz.abs() <= 1e-16 {
                    break;
                }
            }
        }
        let pn = if j == 0 {
            1.0
        } else if j == n {
            if n.is_multiple_of(2) {
                1.0
            } else {
                -1.0
            }
        } else {
            legendre(z).0
        };
        x[j] = 0.5 * (1.0 - z);
        w[j] = 1.0 / (nf * (nf + 1.0) * pn * pn);
    }
    (x, w)
}

/// Barycentric weights `lambda_j = 1 / prod_{i != j} (s_j - s_i)`, scaled to max 1.
pub(crate) fn barycentric_weights(s: &[f64]) -> Vec<f64> {
    let mut lambda: Vec<f64> = (0..s.len())
        .map(|j| {
            let mut p = 1.0;
            for (i, &si) in s.iter().enumerate() {
                if i != j {
                    // Scale each factor by 4 (the inverse of the mean spacing on [0, 1]
                    // times a constant) to keep the product in range for large n.
                    p *= 4.0 * (s[j] - si);
                }
            }
            1.0 / p
        })
        .collect();
    let max = lambda.iter().fold(0.0f64, |m, l| m.max(l.abs()));
    if max > 0.0 {
        for l in &mut lambda {
            *l /= max;
        }
    }
    lambda
}

/// Interpolation matrix `Phi[k][j] = L_j(t_k)` and differentiation matrix
/// `Psi[k][j] = L_j'(t_k)` (derivative in `s`) of the Lagrange basis on the points `s`
/// (degree `D = s.len() - 1`, barycentric weights `lambda`) at the points `t`.
pub(crate) fn lagrange_matrices(
    s: &[f64],
    lambda: &[f64],
    t: &[f64],
) -> (DMatrix<f64>, DMatrix<f64>) {
    let n = s.len() - 1;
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
    fn legendre_lobatto_is_exact_to_degree_2n_minus_1() {
        for n in 1..=64 {
            let (s, w) = legendre_lobatto(n);
            assert_eq!(s[0], 0.0);
            assert_eq!(s[n], 1.0);
            assert!(s.windows(2).all(|p| p[0] < p[1]), "n {n}");
            for p in 0..(2 * n) {
                let q: f64 = s.iter().zip(&w).map(|(x, w)| w * x.powi(p as i32)).sum();
                assert!(
                    (q - 1.0 / (p as f64 + 1.0)).abs() < 1e-13,
                    "n {n} p {p}: {q}"
                );
            }
        }
    }

    #[test]
    fn lagrange_matrices_reproduce_polynomials_and_derivatives() {
        let d = 7;
        let (s, _) = legendre_lobatto(d);
        let (t, _) = legendre_lobatto(12);
        let t: Vec<f64> = t
            .into_iter()
            .chain([0.123, 0.77])
            .chain(s.clone())
            .collect();
        let lambda = barycentric_weights(&s);
        let (phi, psi) = lagrange_matrices(&s, &lambda, &t);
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
