//! Unit tests of the internals: the sparse assembly against the dense LMIs, clarabel's
//! vectorisation, the second-order-cone form of 2 x 2 blocks, and the L2-gain formula.

use ctmpc_model::{LotkaVolterra, Plant};
use nalgebra::{DMatrix, SVector};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

use crate::grid::{tensor_grid, Sample};
use crate::sdp::{assemble, smat, svec_index, AssemblyData, BlockKind, Layout};
use crate::verify::{contraction_matrix, l2_gamma, l2_matrix, min_eig};
use crate::Monomials;

fn lv_samples() -> Vec<Sample<2, 1, 1>> {
    let lv = LotkaVolterra::default();
    let mut out = Vec::new();
    for x in tensor_grid(&lv.state_box(), 3).unwrap() {
        out.push(Sample::new(&lv, x, SVector::zeros(), SVector::zeros()).unwrap());
    }
    // One sample with nonzero inputs, so that x_+ differs from the drift.
    out.push(
        Sample::new(
            &lv,
            SVector::<f64, 2>::new(0.7, 1.3),
            SVector::<f64, 1>::new(0.4),
            SVector::<f64, 1>::new(-0.2),
        )
        .unwrap(),
    );
    out
}

/// The assembled `b - A z` of every block equals the dense LMI built from the decoded
/// polynomials, for random `z`: eq. tractable_con, eq. LMI_dd and the bounds.
#[test]
fn assembly_matches_dense_lmis() {
    let samples = lv_samples();
    let mut rng = ChaCha8Rng::seed_from_u64(7);
    for l2 in [false, true] {
        let layout = Layout::new(
            2,
            1,
            1,
            Monomials::new(2, &[1], 3).unwrap(),
            Monomials::new(2, &[0, 1], 2).unwrap(),
            l2,
        );
        let data = AssemblyData {
            beta: 0.15,
            eps: 1e-3,
            w_lo: 0.7,
            w_hi_cost: 1.0,
        };
        let prob = assemble(&layout, &samples, &data);
        let z: Vec<f64> = (0..layout.n_vars)
            .map(|_| rng.random_range(-1.0..1.0))
            .collect();
        let s = prob.slack(&z);
        let (w, l) = layout.decode::<2, 1>(&z).unwrap();
        let w_hi = z[layout.w_hi];
        let mut seen = [0usize; 4];
        for blk in &prob.blocks {
            let got = smat(
                &s[blk.row0..blk.row0 + blk.dim * (blk.dim + 1) / 2],
                blk.dim,
            );
            let want: DMatrix<f64> = match blk.kind {
                BlockKind::Contraction(i) => {
                    seen[0] += 1;
                    contraction_matrix(&w, &l, data.beta, &samples[i])
                        - DMatrix::identity(4, 4) * data.eps
                }
                BlockKind::L2Gain(i) => {
                    seen[1] += 1;
                    let g = z[layout.gamma.unwrap()];
                    l2_matrix(&w, &l, data.beta, g, &samples[i])
                        - DMatrix::identity(7, 7) * data.eps
                }
                BlockKind::Lower { sample, next } => {
                    seen[2] += 1;
                    let s = &samples[sample];
                    let y = if next { s.x_next } else { s.x };
                    let wy = w.eval(y.as_slice());
                    DMatrix::from_column_slice(2, 2, wy.as_slice())
                        - DMatrix::identity(2, 2) * data.w_lo
                }
                BlockKind::Upper { sample, next } => {
                    seen[3] += 1;
                    let s = &samples[sample];
                    let y = if next { s.x_next } else { s.x };
                    let wy = w.eval(y.as_slice());
                    DMatrix::identity(2, 2) * w_hi - DMatrix::from_column_slice(2, 2, wy.as_slice())
                }
            };
            let err = (&got - &want).amax();
            assert!(err < 1e-12, "{:?}: error {err}\n{got}\n{want}", blk.kind);
        }
        if l2 {
            assert_eq!(seen[1], samples.len());
        } else {
            assert_eq!(seen[0], samples.len());
        }
        // Bounds at x are deduplicated on x_2 (W depends on x_2 only): 3 grid values of x_2
        // plus the extra sample, and every distinct next state.
        assert!(seen[2] >= 4 && seen[2] == seen[3]);
    }
}

/// The dense eq. tractable_con against a hand-written Lotka-Volterra Jacobian (independent
/// of automatic differentiation).
#[test]
fn contraction_matrix_uses_the_lv_jacobian() {
    let lv = LotkaVolterra::default();
    let x = SVector::<f64, 2>::new(0.6, 1.4);
    let s = Sample::new(&lv, x, SVector::zeros(), SVector::zeros()).unwrap();
    let ta = lv.tau * lv.alpha;
    let tb = lv.tau * lv.growth_beta;
    let a = nalgebra::Matrix2::new(
        1.0 + ta + tb - ta * x[1],
        -ta * x[0],
        ta * x[1],
        1.0 - ta + tb + ta * x[0],
    );
    assert!((s.jac.a - a).amax() < 1e-14);
    let w =
        crate::PolyMatrix::<2, 2>::constant(2, nalgebra::Matrix2::new(2.0, 0.3, 0.3, 1.0)).unwrap();
    let l = crate::PolyMatrix::<1, 2>::constant(2, nalgebra::RowVector2::new(-1.0, 0.2)).unwrap();
    let g = contraction_matrix(&w, &l, 0.1, &s);
    let wm = nalgebra::Matrix2::new(2.0, 0.3, 0.3, 1.0);
    let off = a * wm + nalgebra::Vector2::new(1.0, 0.0) * nalgebra::RowVector2::new(-1.0, 0.2);
    for r in 0..2 {
        for c in 0..2 {
            assert!((g[(r, c)] - wm[(r, c)]).abs() < 1e-14);
            assert!((g[(r, 2 + c)] - off[(r, c)]).abs() < 1e-14);
            assert!((g[(2 + c, r)] - off[(r, c)]).abs() < 1e-14);
            assert!((g[(2 + r, 2 + c)] - 0.9 * wm[(r, c)]).abs() < 1e-14);
        }
    }
}

/// clarabel's svec: upper triangle by column, off-diagonals times sqrt(2), so that the
/// inner product of svecs is the trace inner product.
#[test]
fn svec_is_clarabels_convention() {
    let mut rng = ChaCha8Rng::seed_from_u64(3);
    let d = 5;
    let sym = |rng: &mut ChaCha8Rng| {
        let m = DMatrix::<f64>::from_fn(d, d, |_, _| rng.random_range(-1.0..1.0));
        &m + m.transpose()
    };
    let (x, y) = (sym(&mut rng), sym(&mut rng));
    let svec = |m: &DMatrix<f64>| {
        let mut v = vec![0.0; d * (d + 1) / 2];
        for k in 0..d {
            for i in 0..=k {
                v[svec_index(i, k)] = if i == k {
                    m[(i, i)]
                } else {
                    m[(i, k)] * std::f64::consts::SQRT_2
                };
            }
        }
        v
    };
    let (vx, vy) = (svec(&x), svec(&y));
    let inner: f64 = vx.iter().zip(&vy).map(|(a, b)| a * b).sum();
    assert!((inner - (&x * &y).trace()).abs() < 1e-12);
    assert!((smat(&vx, d) - &x).amax() < 1e-15);
    assert_eq!(svec_index(0, 1), 1);
    assert_eq!(svec_index(1, 1), 2);
    assert_eq!(svec_index(0, 2), 3);
}

/// The pointwise L2-gain formula (Schur complements) against bisection on the smallest
/// eigenvalue of the dense eq. LMI_dd.
#[test]
fn l2_gamma_is_the_smallest_feasible_gamma() {
    let samples = lv_samples();
    let w = crate::PolyMatrix::<2, 2>::constant(2, nalgebra::Matrix2::new(0.05, 0.01, 0.01, 0.2))
        .unwrap();
    // A deadbeat-ish gain for the first state keeps the LMI feasible.
    let l = crate::PolyMatrix::<1, 2>::constant(2, nalgebra::RowVector2::new(-0.05, 0.0)).unwrap();
    let mut finite = 0;
    let mut infinite = 0;
    for s in &samples {
        for t in [0.3, 1.0, 2.0] {
            let g = l2_gamma(&w, &l, 0.1, t, s);
            let wt = crate::PolyMatrix::<2, 2>::constant(2, w.coeffs()[0] * t).unwrap();
            let lt = crate::PolyMatrix::<1, 2>::constant(2, l.coeffs()[0] * t).unwrap();
            let feasible = |gamma: f64| min_eig(l2_matrix(&wt, &lt, 0.1, gamma, s)) >= -1e-12;
            if g.is_finite() {
                finite += 1;
                assert!(
                    feasible(g * (1.0 + 1e-6) + 1e-9),
                    "t = {t}: gamma {g} not feasible"
                );
                assert!(
                    !feasible(g * (1.0 - 1e-4)),
                    "t = {t}: gamma {g} not minimal"
                );
            } else {
                infinite += 1;
                assert!(
                    !feasible(1e12),
                    "t = {t}: infeasible by formula but not by eigenvalues"
                );
            }
        }
    }
    assert!(
        finite > 0 && infinite > 0,
        "finite {finite}, infinite {infinite}"
    );
}

/// The second-order-cone form of 2 x 2 blocks accepts exactly the PSD matrices.
#[test]
fn two_by_two_blocks_as_second_order_cones() {
    let samples = lv_samples();
    let layout = Layout::new(
        2,
        1,
        1,
        Monomials::new(2, &[1], 2).unwrap(),
        Monomials::new(2, &[0, 1], 1).unwrap(),
        false,
    );
    let data = AssemblyData {
        beta: 0.1,
        eps: 0.0,
        w_lo: 1.0,
        w_hi_cost: 1.0,
    };
    let prob = assemble(&layout, &samples, &data);
    let conic = crate::sdp::conic_data(&prob);
    let mut rng = ChaCha8Rng::seed_from_u64(11);
    for _ in 0..50 {
        let z: Vec<f64> = (0..layout.n_vars)
            .map(|_| rng.random_range(-2.0..2.0))
            .collect();
        let s_psd = prob.slack(&z);
        let mut s_soc = conic.b_vector.clone();
        let triplets = conic.a_rows.iter().zip(&conic.a_cols).zip(&conic.a_values);
        for ((&r, &c), &v) in triplets {
            s_soc[r] -= v * z[c];
        }
        for blk in prob.blocks.iter().filter(|b| b.dim == 2) {
            let m = smat(&s_psd[blk.row0..blk.row0 + 3], 2);
            let psd = m.symmetric_eigenvalues().min();
            let t = s_soc[blk.row0];
            let y = (s_soc[blk.row0 + 1].powi(2) + s_soc[blk.row0 + 2].powi(2)).sqrt();
            // t - |y| = 2 lambda_min for a 2 x 2 matrix.
            assert!((t - y - 2.0 * psd).abs() < 1e-10, "{t} {y} {psd}");
        }
    }
}
