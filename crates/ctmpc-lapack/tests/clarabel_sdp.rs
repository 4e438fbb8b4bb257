//! End to end: clarabel's PSD cone solving SDPs with this crate providing BLAS/LAPACK. That the
//! binary links at all shows the symbols resolve to ours (no other provider is in the tree);
//! the optima are checked against answers computed independently in plain loops.
//!
//! clarabel's PSD vectorisation (`PSDTriangleConeT(n)`, see `svec_to_mat` in clarabel 0.11's
//! `algebra/dense/matrix_math.rs`): the upper triangle of the symmetric matrix S is stacked
//! column by column, `(0,0), (0,1), (1,1), (0,2), (1,2), (2,2), ...`, i.e. entry `(r, c)` with
//! `r <= c` goes to index `c (c + 1) / 2 + r`, and off-diagonal entries are scaled by `sqrt(2)`
//! (so that the Euclidean inner product of the vectors equals the trace inner product). The
//! constraint form is `A x + s = b`, `s` in the cone, i.e. `s = b - A x` must be `svec` of a PSD
//! matrix.

use std::time::Instant;

use clarabel::algebra::CscMatrix;
use clarabel::solver::{
    DefaultSettings, DefaultSolver, IPSolver, SolverStatus,
    SupportedConeT::{self, PSDTriangleConeT},
};
use ctmpc_lapack as _; // provides the Fortran BLAS/LAPACK symbols clarabel's PSD cone calls

const SQRT2: f64 = std::f64::consts::SQRT_2;

/// svec position of entry `(r, c)`, `r <= c`.
fn svec_index(r: usize, c: usize) -> usize {
    c * (c + 1) / 2 + r
}

/// svec of a symmetric matrix (clarabel's convention above).
fn svec(s: &[Vec<f64>]) -> Vec<f64> {
    let n = s.len();
    let mut v = vec![0.0; n * (n + 1) / 2];
    for c in 0..n {
        for r in 0..=c {
            v[svec_index(r, c)] = if r == c { s[r][c] } else { SQRT2 * s[r][c] };
        }
    }
    v
}

fn settings() -> DefaultSettings<f64> {
    DefaultSettings {
        verbose: false,
        tol_gap_abs: 1e-10,
        tol_gap_rel: 1e-10,
        tol_feas: 1e-10,
        ..DefaultSettings::default()
    }
}

/// Solves `M y = r` by Gaussian elimination with partial pivoting (plain loops).
fn solve_dense(mut m: Vec<Vec<f64>>, mut r: Vec<f64>) -> Vec<f64> {
    let n = r.len();
    for k in 0..n {
        let p = (k..n)
            .max_by(|&i, &j| m[i][k].abs().total_cmp(&m[j][k].abs()))
            .unwrap_or(k);
        m.swap(k, p);
        r.swap(k, p);
        for i in k + 1..n {
            let f = m[i][k] / m[k][k];
            for j in k..n {
                m[i][j] -= f * m[k][j];
            }
            r[i] -= f * r[k];
        }
    }
    let mut y = vec![0.0; n];
    for i in (0..n).rev() {
        y[i] = (r[i] - (i + 1..n).map(|j| m[i][j] * y[j]).sum::<f64>()) / m[i][i];
    }
    y
}

/// `P - A^T P A` for 2x2 matrices.
fn lyap_map(a: &[[f64; 2]; 2], p: &[Vec<f64>]) -> Vec<Vec<f64>> {
    let mut out = vec![vec![0.0; 2]; 2];
    for i in 0..2 {
        for j in 0..2 {
            let mut atpa = 0.0;
            for k in 0..2 {
                for l in 0..2 {
                    atpa += a[k][i] * p[k][l] * a[l][j];
                }
            }
            out[i][j] = p[i][j] - atpa;
        }
    }
    out
}

#[test]
fn lyapunov_lmi_matches_the_lyapunov_equation() {
    // Stable A (eigenvalues 0.6 +- 0.1i... spectral radius < 1).
    let a = [[0.5, 0.2], [-0.1, 0.7]];

    // Independent answer: vectorise P - A^T P A = I (column-major vec, basis E_rc) and solve.
    let mut m = vec![vec![0.0; 4]; 4];
    for c in 0..2 {
        for r in 0..2 {
            let mut e = vec![vec![0.0; 2]; 2];
            e[r][c] = 1.0;
            let le = lyap_map(&a, &e);
            for cc in 0..2 {
                for rr in 0..2 {
                    m[rr + 2 * cc][r + 2 * c] = le[rr][cc];
                }
            }
        }
    }
    let vp = solve_dense(m, vec![1.0, 0.0, 0.0, 1.0]);
    let p_star = [[vp[0], vp[2]], [vp[1], vp[3]]];
    assert!(
        (p_star[0][1] - p_star[1][0]).abs() < 1e-13,
        "Lyapunov solution is symmetric"
    );
    let trace_star = p_star[0][0] + p_star[1][1];

    // SDP: x = (p11, p12, p22); min p11 + p22 s.t. P - A^T P A - I >= 0 (PSD 2x2).
    // s = svec(L(P) - I) = sum_k x_k svec(L(E_k)) - svec(I) = b - A_c x with
    // b = -svec(I), column k of A_c = -svec(L(E_k)).
    let basis = [
        vec![vec![1.0, 0.0], vec![0.0, 0.0]],
        vec![vec![0.0, 1.0], vec![1.0, 0.0]],
        vec![vec![0.0, 0.0], vec![0.0, 1.0]],
    ];
    let (mut ii, mut jj, mut vv) = (vec![], vec![], vec![]);
    for (k, e) in basis.iter().enumerate() {
        for (i, v) in svec(&lyap_map(&a, e)).into_iter().enumerate() {
            if v != 0.0 {
                ii.push(i);
                jj.push(k);
                vv.push(-v);
            }
        }
    }
    let ac = CscMatrix::new_from_triplets(3, 3, ii, jj, vv);
    let b = vec![-1.0, 0.0, -1.0];
    let q = vec![1.0, 0.0, 1.0];
    let p = CscMatrix::zeros((3, 3));
    let cones: Vec<SupportedConeT<f64>> = vec![PSDTriangleConeT(2)];
    let mut solver =
        DefaultSolver::new(&p, &q, &ac, &b, &cones, settings()).expect("valid problem");
    let t0 = Instant::now();
    solver.solve();
    let dt = t0.elapsed();
    let sol = &solver.solution;
    println!(
        "lyapunov: status {:?}, obj {:.12} vs trace P* {:.12}, P* = {:?}, x = {:?}, {} iterations, {:?}",
        sol.status, sol.obj_val, trace_star, p_star, sol.x, sol.iterations, dt
    );
    assert_eq!(sol.status, SolverStatus::Solved);
    assert!(
        (sol.obj_val - trace_star).abs() < 1e-6,
        "{} vs {}",
        sol.obj_val,
        trace_star
    );
    assert!((sol.x[0] - p_star[0][0]).abs() < 1e-6);
    assert!((sol.x[1] - p_star[0][1]).abs() < 1e-6);
    assert!((sol.x[2] - p_star[1][1]).abs() < 1e-6);
}

/// Eigenvalues (ascending) by cyclic Jacobi rotations: independent of faer and LAPACK.
fn jacobi_eigenvalues(a: &[Vec<f64>]) -> Vec<f64> {
    let n = a.len();
    let mut a = a.to_vec();
    for _ in 0..100 {
        let off: f64 = (0..n)
            .map(|i| {
                (0..n)
                    .filter(|&j| j != i)
                    .map(|j| a[i][j] * a[i][j])
                    .sum::<f64>()
            })
            .sum();
        if off < 1e-30 {
            break;
        }
        for p in 0..n {
            for q in p + 1..n {
                if a[p][q] == 0.0 {
                    continue;
                }
                let theta = (a[q][q] - a[p][p]) / (2.0 * a[p][q]);
                let t = if theta == 0.0 {
                    1.0
                } else {
                    theta.signum() / (theta.abs() + (theta * theta + 1.0).sqrt())
                };
                let c = 1.0 / (t * t + 1.0).sqrt();
                let s = t * c;
                for k in 0..n {
                    let (x, y) = (a[k][p], a[k][q]);
                    a[k][p] = c * x - s * y;
                    a[k][q] = s * x + c * y;
                }
                for k in 0..n {
                    let (x, y) = (a[p][k], a[q][k]);
                    a[p][k] = c * x - s * y;
                    a[q][k] = s * x + c * y;
                }
            }
        }
    }
    let mut w: Vec<f64> = (0..n).map(|i| a[i][i]).collect();
    w.sort_by(|x, y| x.total_cmp(y));
    w
}

#[test]
fn fifty_psd_blocks_eigenvalue_bounds() {
    // 50 random symmetric 4x4 C_j. Blocks 0..25: maximise t_j s.t. C_j - t_j I >= 0, so
    // t_j* = lambda_min(C_j). Blocks 25..50 share one tau: minimise tau s.t. tau I - C_j >= 0
    // for all j, so tau* = max_j lambda_max(C_j). Objective: min -sum t_j + tau.
    let (nb, half, n) = (50usize, 25usize, 4usize);
    let mut state = 0x1234_5678_9abc_def1u64;
    let mut uniform = move || {
        state ^= state << 13;
        state ^= state >> 7;
        state ^= state << 17;
        (state >> 11) as f64 / (1u64 << 53) as f64 * 2.0 - 1.0
    };
    let cs: Vec<Vec<Vec<f64>>> = (0..nb)
        .map(|_| {
            let mut c = vec![vec![0.0; n]; n];
            for j in 0..n {
                for i in 0..=j {
                    let v = uniform();
                    c[i][j] = v;
                    c[j][i] = v;
                }
            }
            c
        })
        .collect();
    let eig: Vec<Vec<f64>> = cs.iter().map(|c| jacobi_eigenvalues(c)).collect();
    let expected_t: Vec<f64> = eig[..half].iter().map(|w| w[0]).collect();
    let expected_tau = eig[half..]
        .iter()
        .map(|w| w[n - 1])
        .fold(f64::NEG_INFINITY, f64::max);
    let expected_obj = -expected_t.iter().sum::<f64>() + expected_tau;

    let nv = n * (n + 1) / 2;
    let nx = half + 1; // t_0..t_24, tau
    let (mut ii, mut jj, mut vv) = (vec![], vec![], vec![]);
    let mut b = Vec::with_capacity(nb * nv);
    for (j, c) in cs.iter().enumerate() {
        let row0 = j * nv;
        let sc = svec(c);
        let (sign, var) = if j < half { (1.0, j) } else { (-1.0, half) };
        // j < half: s = svec(C_j) - t_j svec(I); else s = -svec(C_j) + tau svec(I).
        b.extend(sc.iter().map(|v| sign * v));
        for d in 0..n {
            ii.push(row0 + svec_index(d, d));
            jj.push(var);
            vv.push(sign);
        }
    }
    let ac = CscMatrix::new_from_triplets(nb * nv, nx, ii, jj, vv);
    let mut q = vec![-1.0; half];
    q.push(1.0);
    let p = CscMatrix::zeros((nx, nx));
    let cones: Vec<SupportedConeT<f64>> = (0..nb).map(|_| PSDTriangleConeT(n)).collect();
    let mut solver =
        DefaultSolver::new(&p, &q, &ac, &b, &cones, settings()).expect("valid problem");
    let t0 = Instant::now();
    solver.solve();
    let dt = t0.elapsed();
    let sol = &solver.solution;
    println!(
        "50 blocks: status {:?}, obj {:.12} vs independent {:.12}, {} iterations, {:?}",
        sol.status, sol.obj_val, expected_obj, sol.iterations, dt
    );
    assert_eq!(sol.status, SolverStatus::Solved);
    assert!(
        (sol.obj_val - expected_obj).abs() < 1e-6,
        "{} vs {}",
        sol.obj_val,
        expected_obj
    );
    for j in 0..half {
        assert!(
            (sol.x[j] - expected_t[j]).abs() < 1e-6,
            "t_{j}: {} vs {}",
            sol.x[j],
            expected_t[j]
        );
    }
    assert!((sol.x[half] - expected_tau).abs() < 1e-6);
}
