//! The least-squares feedforward of the reference (Cor. tracking offset), in one place for
//! every controller.

use ctmpc_model::Plant;
use nalgebra::{SMatrix, SVector};

use crate::error::check_finite;
use crate::MpcError;

/// The feedforward input `u*` that keeps the reference on its next state under the
/// exogenous input `nu` (Cor. tracking offset):
///
/// ```text
/// u* = argmin_u | x*_+ - f(x*) - B_u(x*) u - B_nu(x*) nu |
/// ```
///
/// For the paper's plant (`B_u = B_nu = e_1`, unforced reference) it is `u* = -nu`.
///
/// **Rank-deficient `B_u`** (the policy, the same for every controller): when
/// `B_u^T B_u` has no Cholesky factor, the inputs are taken in the order of a pivoted
/// Cholesky factorisation of `B_u^T B_u` (largest remaining diagonal first) and an input
/// whose remaining diagonal is below `1e-12` times the largest diagonal adds no direction
/// of its own: it is held at zero, and the others solve the least squares. With
/// `B_u(x*) = 0` (no input acts) `u* = 0`. The result is a least-squares solution in every
/// case, never an error.
///
/// # Errors
/// [`MpcError::NonFinite`] when the plant's step or input matrix at `x*` is not finite.
pub fn feedforward<Pl, const N: usize, const M: usize, const P: usize>(
    plant: &Pl,
    x_star: &SVector<f64, N>,
    x_star_next: &SVector<f64, N>,
    nu: &SVector<f64, P>,
) -> Result<SVector<f64, M>, MpcError>
where
    Pl: Plant<N, M, P> + ?Sized,
{
    let free = plant.step_unchecked(x_star, &SVector::zeros(), nu);
    let residual = x_star_next - free;
    check_finite("feedforward residual x*_+ - f(x*) - B_nu nu", 0, &residual)?;
    let bu = plant.input_matrix(x_star);
    if let Some(i) = bu.iter().position(|v| !v.is_finite()) {
        return Err(MpcError::NonFinite {
            what: "input matrix B_u(x*) in the feedforward",
            index: 0,
            component: i,
            value: bu[i],
        });
    }
    let gram = bu.transpose() * bu;
    let rhs = bu.transpose() * residual;
    let u = match gram.cholesky() {
        Some(ch) => ch.solve(&rhs),
        None => pivoted_solve(gram, rhs),
    };
    check_finite("feedforward input", 0, &u)?;
    Ok(u)
}

/// Solve `G u = r` for a symmetric positive semidefinite `G` by a pivoted Cholesky
/// factorisation; the components whose pivot falls below `1e-12 max diag(G)` are zero.
fn pivoted_solve<const M: usize>(
    mut g: SMatrix<f64, M, M>,
    rhs: SVector<f64, M>,
) -> SVector<f64, M> {
    let scale = (0..M).fold(0.0f64, |m, i| m.max(g[(i, i)]));
    let mut u = SVector::<f64, M>::zeros();
    if scale.is_nan() || scale <= 0.0 {
        return u;
    }
    let tol = 1e-12 * scale;
    let mut order = [0usize; M];
    let mut rank = 0;
    let mut used = [false; M];
    // Factor G (restricted to the chosen pivots) as L L^T in place, choosing pivots greedily.
    let mut l = SMatrix::<f64, M, M>::zeros();
    while rank < M {
        let mut best = None;
        for j in 0..M {
            if !used[j] && best.is_none_or(|b: usize| g[(j, j)] > g[(b, b)]) {
                best = Some(j);
            }
        }
        let Some(p) = best else { break };
        if g[(p, p)] <= tol {
            break;
        }
        used[p] = true;
        order[rank] = p;
        let d = g[(p, p)].sqrt();
        for r in 0..M {
            l[(r, rank)] = if r == p { d } else { g[(r, p)] / d };
        }
        for r in 0..M {
            for c in 0..M {
                g[(r, c)] -= l[(r, rank)] * l[(c, rank)];
            }
        }
        rank += 1;
    }
    // Forward substitution on the chosen rows: y = L_pp^{-1} r_p, then back substitution.
    let mut y = [0.0f64; M];
    for a in 0..rank {
        let mut s = rhs[order[a]];
        for b in 0..a {
            s -= l[(order[a], b)] * y[b];
        }
        y[a] = s / l[(order[a], a)];
    }
    for a in (0..rank).rev() {
        let mut s = y[a];
        for b in a + 1..rank {
            s -= l[(order[b], a)] * u[order[b]];
        }
        u[order[a]] = s / l[(order[a], a)];
    }
    u
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::matrix;

    #[test]
    fn pivoted_solve_matches_cholesky_on_full_rank_and_drops_dependent_inputs() {
        let g = matrix![4.0, 1.0; 1.0, 3.0];
        let r = nalgebra::vector![1.0, 2.0];
        let exact = g.cholesky().unwrap().solve(&r);
        assert!((pivoted_solve(g, r) - exact).norm() < 1e-14);
        // Two inputs acting through the same column: B = [b b]; a least-squares solution
        // with the second input held at zero (the first pivot wins the tie).
        let b = nalgebra::vector![1.0, 2.0];
        let bu = nalgebra::SMatrix::<f64, 2, 2>::from_columns(&[b, b]);
        let target = nalgebra::vector![0.5, 1.0];
        let u = pivoted_solve(bu.transpose() * bu, bu.transpose() * target);
        assert!((bu * u - target).norm() < 1e-12, "{u}");
        assert_eq!(u[1], 0.0);
        // No input acts: zero.
        let z = pivoted_solve(SMatrix::<f64, 2, 2>::zeros(), nalgebra::vector![1.0, 1.0]);
        assert_eq!(z, SVector::<f64, 2>::zeros());
    }
}
