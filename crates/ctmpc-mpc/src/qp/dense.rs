//! The condensed Newton system: `H` and the rows `A` dense in the `N_h M` inputs, the
//! Newton matrix formed and factorised by a dense Cholesky, `O((N_h M)^3)` per
//! interior-point iteration ([`QpFormulation::Condensed`](super::QpFormulation)).

use super::ipm::{BoundTerms, InteriorPoint, KktSystem, Pair};
use super::QpStatus;
use crate::linalg::{cholesky_in_place, cholesky_solve_in_place, dot, norm_inf};

/// The condensed QP: the interior point on the dense system.
pub(crate) type DenseQp = InteriorPoint<Dense>;

/// The data of the condensed QP (`H`, `g`, `A`) and its Newton matrix, for `n` variables
/// and `m` rows.
#[derive(Debug, Clone)]
pub(crate) struct Dense {
    n: usize,
    /// Hessian, `n x n` row-major (must be positive semidefinite; positive definite on
    /// the null space of the active constraints).
    pub h: Vec<f64>,
    /// Linear term, `n`.
    pub g: Vec<f64>,
    /// Rows, `m x n` row-major (scaled in place by the solve: refill before the next
    /// solve).
    pub a: Vec<f64>,
    /// Row `r` is zero beyond its first `row_len[r]` entries (the rollout structure:
    /// a stage-`i` row depends on the first `i M` inputs only); `n` by default.
    pub row_len: Vec<usize>,
    row_scale: Vec<f64>,
    // Newton matrix (factored in place) and its unfactored copy.
    k: Vec<f64>,
    k0: Vec<f64>,
}

impl DenseQp {
    /// A workspace for `n` variables and `m` rows (the only allocation).
    pub(crate) fn new(n: usize, m: usize) -> Self {
        let sys = Dense {
            n,
            h: vec![0.0; n * n],
            g: vec![0.0; n],
            a: vec![0.0; m * n],
            row_len: vec![n; m],
            row_scale: vec![1.0; m],
            k: vec![0.0; n * n],
            k0: vec![0.0; n * n],
        };
        InteriorPoint::with_system(sys, n, m)
    }
}

impl KktSystem for Dense {
    fn prepare(
        &mut self,
        rl: &[f64],
        ru: &[f64],
        rls: &mut [f64],
        rus: &mut [f64],
    ) -> Result<f64, QpStatus> {
        let n = self.n;
        // Row scaling to unit norm; zero rows are dropped (or flag infeasibility).
        for r in 0..rl.len() {
            rls[r] = rl[r];
            rus[r] = ru[r];
            self.row_scale[r] = 1.0;
            if !(rl[r].is_finite() || ru[r].is_finite()) {
                continue;
            }
            let row = &mut self.a[r * n..(r + 1) * n];
            let nrm = row.iter().map(|v| v * v).sum::<f64>().sqrt();
            if !nrm.is_finite() {
                return Err(QpStatus::NumericalFailure);
            }
            if nrm < 1e-300 {
                if rl[r] > 0.0 || ru[r] < 0.0 {
                    return Err(QpStatus::MaxIterations);
                }
                rls[r] = f64::NEG_INFINITY;
                rus[r] = f64::INFINITY;
                continue;
            }
            let sc = 1.0 / nrm;
            row.iter_mut().for_each(|v| *v *= sc);
            rls[r] = rl[r] * sc;
            rus[r] = ru[r] * sc;
            self.row_scale[r] = sc;
        }
        Ok(1.0 + norm_inf(&self.g))
    }

    fn row_scale(&self) -> &[f64] {
        &self.row_scale
    }

    fn row_values(&mut self, p: &[f64], active: &[usize], out: &mut [f64]) {
        let n = self.n;
        for &r in active {
            let l = self.row_len[r].min(n);
            out[r] = dot(&self.a[r * n..r * n + l], &p[..l]);
        }
    }

    fn dual_residual(
        &mut self,
        p: &[f64],
        z: Pair<'_>,
        y: Pair<'_>,
        active: &[usize],
        rd: &mut [f64],
    ) -> f64 {
        let n = self.n;
        let mut term_max: f64 = 0.0;
        for i in 0..n {
            let zi = z.hi[i] - z.lo[i];
            let mut hp = 0.0;
            for j in 0..n {
                hp += self.h[i * n + j] * p[j];
            }
            rd[i] = self.g[i] + zi + hp;
            term_max = term_max.max(hp.abs()).max(zi.abs());
        }
        for &r in active {
            let w = y.hi[r] - y.lo[r];
            if w != 0.0 {
                for i in 0..self.row_len[r].min(n) {
                    let t = self.a[r * n + i] * w;
                    rd[i] += t;
                    term_max = term_max.max(t.abs());
                }
            }
        }
        term_max
    }

    fn factor(&mut self, db: &[f64], dr: &[f64], active: &[usize], reg: f64) -> bool {
        let n = self.n;
        // K = H + diag(Db) + A^T diag(Dr) A (lower triangle, then mirrored).
        self.k.copy_from_slice(&self.h);
        for j in 0..n {
            self.k[j * n + j] += db[j];
        }
        for &r in active {
            let d = dr[r];
            if d != 0.0 {
                let row = &self.a[r * n..(r + 1) * n];
                for i in 0..self.row_len[r].min(n) {
                    let ai = row[i] * d;
                    if ai != 0.0 {
                        for j in 0..=i {
                            self.k[i * n + j] += ai * row[j];
                        }
                    }
                }
            }
        }
        for i in 0..n {
            for j in 0..i {
                self.k[j * n + i] = self.k[i * n + j];
            }
            // Tiny regularisation for a merely semidefinite H.
            self.k[i * n + i] += reg;
        }
        self.k0.copy_from_slice(&self.k);
        cholesky_in_place(&mut self.k, n)
    }

    fn diag_max(&self, _db: &[f64]) -> f64 {
        let n = self.n;
        (0..n).fold(0.0f64, |m, j| m.max(self.k0[j * n + j].abs()))
    }

    fn refactor(&mut self, _db: &[f64], _dr: &[f64], _active: &[usize], shift: f64) -> bool {
        let n = self.n;
        self.k.copy_from_slice(&self.k0);
        for j in 0..n {
            self.k[j * n + j] += shift;
        }
        cholesky_in_place(&mut self.k, n)
    }

    fn solve(
        &mut self,
        rd: &[f64],
        bounds: BoundTerms<'_>,
        br: &[f64],
        active: &[usize],
        dp: &mut [f64],
        adv: &mut [f64],
    ) {
        let n = self.n;
        // rhs = -r_d - b_bounds - A^T b_rows.
        for j in 0..n {
            dp[j] = -rd[j] - bounds.rhs(j, 0.0);
        }
        for &r in active {
            let b = br[r];
            if b != 0.0 {
                for i in 0..self.row_len[r].min(n) {
                    dp[i] -= self.a[r * n + i] * b;
                }
            }
        }
        cholesky_solve_in_place(&self.k, n, dp);
        self.row_values(dp, active, adv);
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::qp::QpSettings;

    /// min (p0 + 1)^2 + (p1 - 2)^2 s.t. p0 + p1 <= 1, p >= 0: solution (0, 1) with
    /// multipliers y = 2 (row), z0 = 4 (bound), strictly complementary.
    #[test]
    fn small_qp_against_closed_form() {
        let mut qp = DenseQp::new(2, 1);
        qp.sys.h.copy_from_slice(&[2.0, 0.0, 0.0, 2.0]);
        qp.sys.g.copy_from_slice(&[2.0, -4.0]);
        qp.lo.copy_from_slice(&[0.0, 0.0]);
        qp.sys.a.copy_from_slice(&[1.0, 1.0]);
        qp.ru[0] = 1.0;
        let (status, _) = qp.solve(&QpSettings::default());
        assert_eq!(status, QpStatus::Solved);
        assert!(qp.p[0].abs() < 1e-8, "{:?}", qp.p);
        assert!((qp.p[1] - 1.0).abs() < 1e-8);
        assert!(
            (qp.row_multipliers().1[0] - 2.0).abs() < 1e-7,
            "{}",
            qp.row_multipliers().1[0]
        );
        assert!((qp.bound_multipliers().0[0] - 4.0).abs() < 1e-7);
        assert!(qp.bound_multipliers().0[1].abs() < 1e-7);
    }

    /// A degenerate QP (active bound with zero multiplier) still converges.
    #[test]
    fn degenerate_qp_converges() {
        let mut qp = DenseQp::new(2, 1);
        qp.sys.h.copy_from_slice(&[2.0, 0.0, 0.0, 2.0]);
        qp.sys.g.copy_from_slice(&[-2.0, -4.0]);
        qp.lo.copy_from_slice(&[0.0, 0.0]);
        qp.sys.a.copy_from_slice(&[1.0, 1.0]);
        qp.ru[0] = 1.0;
        let (status, _) = qp.solve(&QpSettings::default());
        assert_eq!(status, QpStatus::Solved);
        assert!(
            qp.p[0].abs() < 1e-4 && (qp.p[1] - 1.0).abs() < 1e-4,
            "{:?}",
            qp.p
        );
        assert!((qp.row_multipliers().1[0] - 2.0).abs() < 1e-4);
    }

    /// Regression: an ill-conditioned SQP subproblem from a closed loop on the linear test
    /// plant (huge barrier weights on the active contraction rows). With an absolute dual
    /// tolerance the interior point stalled at round-off and diverged; the relative
    /// tolerance solves it. Checked against the KKT conditions.
    #[test]
    fn ill_conditioned_regression() {
        for txt in [
            include_str!("../testdata/qp_ill_conditioned.txt"),
            include_str!("../testdata/qp_ill_conditioned_2.txt"),
        ] {
            ill_conditioned_case(txt);
        }
    }

    fn ill_conditioned_case(txt: &str) {
        let v: Vec<Vec<f64>> = txt
            .lines()
            .map(|l| {
                l.trim_matches(|c| c == '[' || c == ']')
                    .split(", ")
                    .map(|t| t.parse::<f64>().unwrap())
                    .collect()
            })
            .collect();
        let (n, m) = (v[1].len(), v[5].len());
        let mut qp = DenseQp::new(n, m);
        qp.sys.h.copy_from_slice(&v[0]);
        qp.sys.g.copy_from_slice(&v[1]);
        qp.lo.copy_from_slice(&v[2]);
        qp.hi.copy_from_slice(&v[3]);
        qp.sys.a.copy_from_slice(&v[4]);
        qp.rl.copy_from_slice(&v[5]);
        qp.ru.copy_from_slice(&v[6]);
        let (status, _) = qp.solve(&QpSettings::default());
        assert_eq!(status, QpStatus::Solved);
        // Primal feasibility and stationarity on the original data.
        for r in 0..m {
            let ar: f64 = (0..n).map(|i| v[4][r * n + i] * qp.p[i]).sum();
            assert!(ar <= v[6][r] + 1e-9 && ar >= v[5][r] - 1e-9);
        }
        for i in 0..n {
            let mut s = v[1][i] + qp.bound_multipliers().1[i] - qp.bound_multipliers().0[i];
            for j in 0..n {
                s += v[0][i * n + j] * qp.p[j];
            }
            for r in 0..m {
                s += v[4][r * n + i] * (qp.row_multipliers().1[r] - qp.row_multipliers().0[r]);
            }
            assert!(s.abs() < 1e-6, "stationarity {s}");
        }
    }

    /// Random strictly convex box QPs against a projected-gradient reference.
    #[test]
    fn box_qp_against_projected_gradient() {
        let mut seed = 12345u64;
        let mut rnd = || {
            seed = seed
                .wrapping_mul(6364136223846793005)
                .wrapping_add(1442695040888963407);
            ((seed >> 11) as f64) / ((1u64 << 53) as f64) * 2.0 - 1.0
        };
        for _ in 0..20 {
            let n = 4;
            let b = nalgebra::Matrix4::from_fn(|_, _| rnd());
            let h = b * b.transpose() + nalgebra::Matrix4::identity() * 0.5;
            let g = nalgebra::Vector4::from_fn(|_, _| 3.0 * rnd());
            let mut qp = DenseQp::new(n, 0);
            for i in 0..n {
                for j in 0..n {
                    qp.sys.h[i * n + j] = h[(i, j)];
                }
                qp.sys.g[i] = g[i];
                qp.lo[i] = -0.5;
                qp.hi[i] = 0.5;
            }
            let (status, _) = qp.solve(&QpSettings::default());
            assert_eq!(status, QpStatus::Solved);
            // Reference: projected gradient with step 1/L.
            let l = h.symmetric_eigenvalues().max();
            let mut x = nalgebra::Vector4::zeros();
            for _ in 0..20000 {
                x = (x - (h * x + g) / l).map(|v| v.clamp(-0.5, 0.5));
            }
            for i in 0..n {
                assert!((qp.p[i] - x[i]).abs() < 1e-6, "{:?} vs {x}", qp.p);
            }
        }
    }
}
