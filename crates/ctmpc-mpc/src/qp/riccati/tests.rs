//! Tests of the Riccati system against the dense one on condensed random instances.

use super::*;
use crate::linalg::cholesky_in_place;
use crate::qp::ipm::{InteriorPoint, KktSystem};
use crate::qp::{DenseQp, QpSettings, QpStatus};

const NX: usize = 3;
const NU: usize = 2;

struct Rng(u64);
impl Rng {
    /// Uniform in [-1, 1).
    fn next(&mut self) -> f64 {
        self.0 = self
            .0
            .wrapping_mul(6364136223846793005)
            .wrapping_add(1442695040888963407);
        ((self.0 >> 11) as f64) / ((1u64 << 53) as f64) * 2.0 - 1.0
    }
}

/// How an instance is made degenerate.
#[derive(Clone, Copy, Debug, PartialEq)]
enum Kind {
    /// Bounds and rows with slack, some sides infinite.
    Plain,
    /// A gradient that pushes most inputs onto their bounds.
    ActiveBounds,
    /// Only one side of each bound and row finite, many rows absent.
    InfiniteSides,
    /// Every general row just satisfiable within the input box (an almost empty
    /// feasible set, large multipliers).
    TightRows,
    /// Bounds and rows placed exactly at the unconstrained minimiser (active with a
    /// zero multiplier: no strict complementarity; the active gradients independent).
    WeaklyActive,
}

fn dm<const R: usize, const C: usize>(m: &SMatrix<f64, R, C>) -> nalgebra::DMatrix<f64> {
    nalgebra::DMatrix::from_column_slice(R, C, m.as_slice())
}

/// The rollout sensitivities `S_i = dx_i / du` (`N x N_h M` each) of the lifted data.
fn sensitivities(qp: &RiccatiQp<NX, NU>) -> Vec<nalgebra::DMatrix<f64>> {
    let h = qp.sys.horizon;
    let n = h * NU;
    let mut s = vec![nalgebra::DMatrix::<f64>::zeros(NX, n)];
    for i in 0..h {
        let mut next = dm(&qp.sys.a[i]) * &s[i];
        for r in 0..NX {
            for c in 0..NU {
                next[(r, i * NU + c)] += qp.sys.b[i][(r, c)];
            }
        }
        s.push(next);
    }
    s
}

/// The condensed QP of the lifted data (the reference formulation).
fn condense(qp: &RiccatiQp<NX, NU>) -> DenseQp {
    let h = qp.sys.horizon;
    let n = h * NU;
    let m = qp.rl.len();
    let s = sensitivities(qp);
    let mut hess = nalgebra::DMatrix::<f64>::zeros(n, n);
    let mut g = nalgebra::DVector::<f64>::zeros(n);
    for i in 0..=h {
        let q = nalgebra::DMatrix::from_column_slice(NX, NX, qp.sys.q_xx[i].as_slice());
        hess += s[i].transpose() * &q * &s[i];
        g += s[i].transpose() * nalgebra::DVector::from_column_slice(qp.sys.q_x[i].as_slice());
        if i < h {
            let mut e = nalgebra::DMatrix::<f64>::zeros(NU, n);
            for c in 0..NU {
                e[(c, i * NU + c)] = 1.0;
            }
            let sxu = nalgebra::DMatrix::from_column_slice(NX, NU, qp.sys.s_xu[i].as_slice());
            let cross = s[i].transpose() * &sxu * &e;
            hess += &cross + cross.transpose();
            let r = nalgebra::DMatrix::from_column_slice(NU, NU, qp.sys.r_uu[i].as_slice());
            hess += e.transpose() * &r * &e;
            g += e.transpose() * nalgebra::DVector::from_column_slice(qp.sys.r_u[i].as_slice());
        }
    }
    let mut d = DenseQp::new(n, m);
    for a in 0..n {
        for b in 0..n {
            d.sys.h[a * n + b] = hess[(a, b)];
        }
        d.sys.g[a] = g[a];
    }
    d.lo.copy_from_slice(&qp.lo);
    d.hi.copy_from_slice(&qp.hi);
    d.rl.copy_from_slice(&qp.rl);
    d.ru.copy_from_slice(&qp.ru);
    for i in 0..h {
        let row =
            s[i + 1].transpose() * nalgebra::DVector::from_column_slice(qp.sys.row[i].as_slice());
        for c in 0..n {
            d.sys.a[i * n + c] = row[c];
        }
        for r in 0..NX {
            let k = h + i * NX + r;
            for c in 0..n {
                d.sys.a[k * n + c] = s[i + 1][(r, c)];
            }
        }
    }
    d
}

/// A random convex instance of horizon `h`: stable-ish dynamics, positive
/// semidefinite stage blocks with positive definite `R_i`, bounds and rows per `kind`.
fn instance(rng: &mut Rng, h: usize, kind: Kind) -> RiccatiQp<NX, NU> {
    let mut qp = RiccatiQp::<NX, NU>::new(h);
    for i in 0..=h {
        let l = SMatrix::<f64, 5, 5>::from_fn(|_, _| rng.next());
        let mut blk = l * l.transpose() * 0.5;
        for c in NX..5 {
            blk[(c, c)] += 0.2;
        }
        if i % 3 == 1 {
            // Some stages without state cost.
            blk.fixed_view_mut::<NX, 5>(0, 0).fill(0.0);
            blk.fixed_view_mut::<5, NX>(0, 0).fill(0.0);
        }
        let scale = if kind == Kind::ActiveBounds { 6.0 } else { 1.0 };
        qp.sys.q_xx[i] = blk.fixed_view::<NX, NX>(0, 0).into();
        qp.sys.q_x[i] = SVector::from_fn(|_, _| scale * rng.next());
        if i < h {
            qp.sys.a[i] = SMatrix::from_fn(|_, _| 0.6 * rng.next());
            qp.sys.b[i] = SMatrix::from_fn(|_, _| rng.next());
            qp.sys.s_xu[i] = blk.fixed_view::<NX, NU>(0, NX).into();
            qp.sys.r_uu[i] = blk.fixed_view::<NU, NU>(NX, NX).into();
            qp.sys.r_u[i] = SVector::from_fn(|_, _| scale * rng.next());
            qp.sys.row[i] = SVector::from_fn(|_, _| rng.next());
        }
    }
    let n = h * NU;
    for j in 0..n {
        qp.lo[j] = -0.2 - 0.8 * rng.next().abs();
        qp.hi[j] = 0.2 + 0.8 * rng.next().abs();
    }
    for i in 0..h {
        // p = 0 is strictly feasible.
        qp.ru[i] = 0.05 + 0.5 * rng.next().abs();
        for r in 0..NX {
            let k = h + i * NX + r;
            qp.rl[k] = -0.4 - rng.next().abs();
            qp.ru[k] = 0.4 + rng.next().abs();
        }
    }
    match kind {
        Kind::Plain | Kind::ActiveBounds => {
            // A few infinite sides.
            qp.hi[1] = f64::INFINITY;
            qp.lo[n - 1] = f64::NEG_INFINITY;
            qp.rl[h] = f64::NEG_INFINITY;
        }
        Kind::InfiniteSides => {
            for j in 0..n {
                if j % 2 == 0 {
                    qp.lo[j] = f64::NEG_INFINITY;
                } else {
                    qp.hi[j] = f64::INFINITY;
                }
            }
            for k in h..qp.rl.len() {
                match k % 3 {
                    0 => qp.rl[k] = f64::NEG_INFINITY,
                    1 => qp.ru[k] = f64::INFINITY,
                    _ => {
                        qp.rl[k] = f64::NEG_INFINITY;
                        qp.ru[k] = f64::INFINITY;
                    }
                }
            }
            qp.ru[0] = f64::INFINITY;
        }
        Kind::TightRows => {
            // Every general row passes within 1e-6 of a point p0 near a vertex of
            // the input box: a tiny feasible set, large multipliers.
            let s = sensitivities(&qp);
            let p0: Vec<f64> = (0..n)
                .map(|c| 0.95 * if rng.next() < 0.0 { qp.lo[c] } else { qp.hi[c] })
                .collect();
            for i in 0..h {
                let x = &s[i + 1] * nalgebra::DVector::from_column_slice(&p0);
                let v = qp.sys.row[i].dot(&SVector::from_column_slice(x.as_slice()));
                qp.ru[i] = v + 1e-6 * (1.0 + v.abs());
            }
            for k in h..qp.rl.len() {
                qp.rl[k] = f64::NEG_INFINITY;
                qp.ru[k] = f64::INFINITY;
            }
        }
        Kind::WeaklyActive => {
            // The unconstrained minimiser p* = -H^{-1} g; put sides exactly there.
            let d = condense(&qp);
            let mut l = d.sys.h.clone();
            assert!(cholesky_in_place(&mut l, n));
            let mut p: Vec<f64> = d.sys.g.iter().map(|v| -v).collect();
            crate::linalg::cholesky_solve_in_place(&l, n, &mut p);
            for j in 0..n {
                if j % 3 == 0 {
                    qp.hi[j] = p[j];
                    qp.lo[j] = p[j] - 1.0;
                } else {
                    qp.lo[j] = p[j] - 0.5;
                    qp.hi[j] = p[j] + 0.5;
                }
            }
            let s = sensitivities(&qp);
            // At most N_h M active sides (linearly independent gradients: unique
            // multipliers, all zero): the general row at odd stages, the first box
            // row at even ones.
            for i in 0..h {
                let x = &s[i + 1] * nalgebra::DVector::from_column_slice(&p);
                qp.ru[i] = if i % 2 == 1 {
                    qp.sys.row[i].dot(&SVector::from_column_slice(x.as_slice()))
                } else {
                    f64::INFINITY
                };
                for r in 0..NX {
                    let k = h + i * NX + r;
                    qp.rl[k] = if r == 0 && i % 2 == 0 {
                        x[r]
                    } else {
                        x[r] - 1.0
                    };
                    qp.ru[k] = x[r] + 1.0;
                }
            }
        }
    }
    qp
}

/// The multipliers `z_lo, z_hi, y_lo, y_hi` of a solved QP.
fn multipliers<K: KktSystem>(qp: &InteriorPoint<K>) -> [&[f64]; 4] {
    let (z, y) = (qp.bound_multipliers(), qp.row_multipliers());
    [z.0, z.1, y.0, y.1]
}

fn max_diff(a: &[f64], b: &[f64]) -> f64 {
    a.iter().zip(b).fold(0.0, |m, (x, y)| m.max((x - y).abs()))
}

/// The Riccati interior point and the dense one agree on random instances of every
/// kind: status, step and every multiplier to 1e-8 (relative to their size), and the
/// same iteration count (the same iteration on the same QP).
#[test]
fn agrees_with_the_condensed_solver() {
    let settings = QpSettings::default();
    let mut rng = Rng(20261215);
    let kinds = [
        Kind::Plain,
        Kind::ActiveBounds,
        Kind::InfiniteSides,
        Kind::TightRows,
        Kind::WeaklyActive,
    ];
    let mut active_bounds = 0;
    let mut active_rows = 0;
    for kind in kinds {
        for trial in 0..8 {
            let h = [1, 2, 5, 9][trial % 4];
            let mut qp = instance(&mut rng, h, kind);
            let mut dense = condense(&qp);
            let (ds, dit) = dense.solve(&settings);
            let (rs, rit) = qp.solve(&settings);
            let what = format!("{kind:?} trial {trial} (h = {h})");
            assert_eq!(ds, QpStatus::Solved, "{what}: dense");
            assert_eq!(rs, QpStatus::Solved, "{what}: riccati");
            assert_eq!(dit, rit, "{what}: iterations");
            let scale = 1.0 + norm_inf(&dense.p);
            let dp = max_diff(&qp.p, &dense.p);
            assert!(dp <= 1e-8 * scale, "{what}: p differs by {dp:e}");
            let (qm, dm) = (multipliers(&qp), multipliers(&dense));
            let ymax = dm.iter().fold(1.0f64, |m, v| m.max(norm_inf(v)));
            for (name, a, b) in ["z_lo", "z_hi", "y_lo", "y_hi"]
                .into_iter()
                .zip(qm)
                .zip(dm)
                .map(|((n, a), b)| (n, a, b))
            {
                let d = max_diff(a, b);
                assert!(d <= 1e-8 * ymax, "{what}: {name} differs by {d:e}");
            }
            active_bounds += dm[0].iter().chain(dm[1]).filter(|z| **z > 1e-6).count();
            active_rows += dm[2].iter().chain(dm[3]).filter(|y| **y > 1e-6).count();
        }
    }
    // The instances exercise active bounds and rows.
    assert!(
        active_bounds > 40 && active_rows > 20,
        "{active_bounds} {active_rows}"
    );
}

/// A row that is zero in `p` (a state that the first input does not reach) is dropped
/// when `0` satisfies it and makes the QP infeasible otherwise, as in the dense solver.
#[test]
fn zero_rows_as_the_condensed_solver() {
    let mut rng = Rng(7);
    for (lo, hi, expect) in [
        (-1.0, 1.0, QpStatus::Solved),
        (0.5, 1.0, QpStatus::MaxIterations),
    ] {
        let mut qp = instance(&mut rng, 3, Kind::Plain);
        qp.sys.b[0].row_mut(2).fill(0.0);
        let k = qp.sys.box_row(0, 2);
        qp.rl[k] = lo;
        qp.ru[k] = hi;
        let mut dense = condense(&qp);
        let (ds, _) = dense.solve(&QpSettings::default());
        let (rs, _) = qp.solve(&QpSettings::default());
        assert_eq!(ds, expect);
        assert_eq!(rs, expect);
        if expect == QpStatus::Solved {
            assert!(max_diff(&qp.p, &dense.p) < 1e-8);
        }
    }
}

/// Regression (the `empc` baseline on the paper's LV scenario started on the
/// reference): with the contraction off the SQP leaves its general rows unbounded but
/// with data `dE/dx / r_i = 0 / 0 = NaN`. The dense solver drops such rows; the Riccati
/// one multiplied them by their zero multipliers (`NaN * 0`), its first Newton step
/// was NaN and it returned `NumericalFailure` after one iteration. The instance is the
/// QP of step 0 of that closed loop (`N = 2`, `M = 1`, input energy, `N_h = 5`).
#[test]
fn unbounded_nan_rows_are_ignored() {
    let mut qp = RiccatiQp::<2, 1>::new(5);
    let a = [
        [1.0011, 0.099, -0.099, 0.9991],
        [
            1.0011891000000002,
            0.09891090000000001,
            -0.0991089,
            0.9992089,
        ],
        [
            1.0012673484129901,
            0.09883265158701,
            -0.09922675039299003,
            0.99932675039299,
        ],
        [
            1.0013338874568307,
            0.0987661125431693,
            -0.09935250525762676,
            0.9994525052576267,
        ],
        [
            1.0013879613841727,
            0.09871203861582728,
            -0.09948503031819461,
            0.9995850303181946,
        ],
    ];
    let r_u = [
        0.046969411711184295,
        -0.019966683329365464,
        -0.039733866159012234,
        -0.0591040413322682,
        -0.07788366846173063,
    ];
    let lo = [
        -1.023484705855592,
        -0.9900166583353173,
        -0.9801330669204938,
        -0.970447979333866,
        -0.9610581657691347,
    ];
    let hi = [
        0.9765152941444079,
        1.0099833416646828,
        1.019866933079506,
        1.0295520206661342,
        1.0389418342308654,
    ];
    for i in 0..5 {
        qp.sys.a[i] = SMatrix::from_column_slice(&a[i]);
        qp.sys.b[i] = SMatrix::from_column_slice(&[1.0, 0.0]);
        qp.sys.r_uu[i][(0, 0)] = 2.0;
        qp.sys.r_u[i][0] = r_u[i];
        qp.sys.row[i] = SVector::repeat(f64::NAN);
    }
    qp.lo.copy_from_slice(&lo);
    qp.hi.copy_from_slice(&hi);
    // The reference: the dense solver on the same QP (rows A = 0, all unbounded).
    let mut dense = DenseQp::new(5, qp.rl.len());
    for i in 0..5 {
        dense.sys.h[i * 5 + i] = 2.0;
        dense.sys.g[i] = r_u[i];
    }
    dense.sys.a.iter_mut().for_each(|v| *v = f64::NAN);
    dense.lo.copy_from_slice(&lo);
    dense.hi.copy_from_slice(&hi);
    let settings = QpSettings::default();
    let (ds, dit) = dense.solve(&settings);
    let (rs, rit) = qp.solve(&settings);
    assert_eq!(ds, QpStatus::Solved);
    assert_eq!(rs, QpStatus::Solved);
    assert_eq!(dit, rit);
    assert!(
        max_diff(&qp.p, &dense.p) <= 1e-10,
        "{:?} {:?}",
        qp.p,
        dense.p
    );
    // Unconstrained minimiser inside the box: p = -r_u / 2.
    for i in 0..5 {
        assert!((qp.p[i] + r_u[i] / 2.0).abs() <= 1e-8, "{:?}", qp.p);
    }
    let y = qp.row_multipliers();
    assert!(y.0.iter().chain(y.1).all(|y| *y == 0.0));
}

/// The Riccati test of positive definiteness of the condensed Hessian (the SQP's
/// convexifying shift) decides as a Cholesky factor of the condensed Hessian does, and
/// the Hessian's largest diagonal entry matches.
#[test]
fn hessian_test_matches_condensed_cholesky() {
    let mut rng = Rng(99);
    let mut indefinite = 0;
    for trial in 0..40 {
        let h = 1 + trial % 6;
        let mut qp = instance(&mut rng, h, Kind::Plain);
        // Make some stage indefinite.
        let i = trial % h;
        qp.sys.r_uu[i][(0, 0)] -= 0.5 + rng.next().abs() * 3.0;
        if trial % 2 == 0 {
            qp.sys.q_xx[h][(1, 1)] -= 2.0 * rng.next().abs();
        }
        let d = condense(&qp);
        let n = h * NU;
        let dmax = (0..n).fold(0.0f64, |m, j| m.max(d.sys.h[j * n + j].abs()));
        assert!((qp.sys.hessian_diag_max() - dmax).abs() <= 1e-12 * (1.0 + dmax));
        for shift in [0.0, 0.5, 2.0, 10.0] {
            let mut l = d.sys.h.clone();
            for j in 0..n {
                l[j * n + j] += shift;
            }
            let dense_pd = cholesky_in_place(&mut l, n);
            assert_eq!(
                qp.sys.factor_hessian(shift),
                dense_pd,
                "trial {trial} shift {shift}"
            );
            indefinite += usize::from(!dense_pd);
        }
    }
    assert!(indefinite > 10, "{indefinite}");
}
