//! Points at which the LMIs are imposed or checked: tensor grids over boxes, seeded random
//! points, and *samples* `(x, u, nu, x_+, A, B_u, B_nu)`.

use ctmpc_model::{BoxSet, Jacobians, Plant};
use nalgebra::SVector;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

use crate::MetricError;

/// Largest number of grid points a tensor grid may have.
pub(crate) const MAX_GRID_POINTS: usize = 2_000_000;

/// The tensor grid with `per_dim` equispaced points per axis of `b` (the corners included;
/// a degenerate axis gives repeated points, which are harmless).
///
/// # Errors
/// [`MetricError::InvalidSettings`] when the grid would exceed 2,000,000 points.
pub fn tensor_grid<const D: usize>(
    b: &BoxSet<D>,
    per_dim: usize,
) -> Result<Vec<SVector<f64, D>>, MetricError> {
    let per_dim = per_dim.max(1);
    let mut total: usize = 1;
    for _ in 0..D {
        total = total
            .checked_mul(per_dim)
            .filter(|&t| t <= MAX_GRID_POINTS)
            .ok_or_else(|| {
                MetricError::InvalidSettings(format!(
                    "a grid of {per_dim} points per axis in {D} dimensions exceeds {MAX_GRID_POINTS} points; use fewer points per axis"
                ))
            })?;
    }
    let coord = |i: usize, k: usize| {
        if per_dim == 1 {
            0.5 * (b.lo()[i] + b.hi()[i])
        } else {
            let t = k as f64 / (per_dim - 1) as f64;
            b.lo()[i] + t * (b.hi()[i] - b.lo()[i])
        }
    };
    let mut out = Vec::with_capacity(total);
    for flat in 0..total {
        let mut rest = flat;
        let p = SVector::<f64, D>::from_fn(|i, _| {
            let k = rest % per_dim;
            rest /= per_dim;
            coord(i, k)
        });
        out.push(p);
    }
    Ok(out)
}

/// `count` uniformly distributed points in `b` from a ChaCha8 stream seeded with `seed`.
pub fn random_points<const D: usize>(
    b: &BoxSet<D>,
    count: usize,
    seed: u64,
) -> Vec<SVector<f64, D>> {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    (0..count)
        .map(|_| {
            SVector::<f64, D>::from_fn(|i, _| {
                let (lo, hi) = (b.lo()[i], b.hi()[i]);
                if hi > lo {
                    rng.random_range(lo..=hi)
                } else {
                    lo
                }
            })
        })
        .collect()
}

/// One point of the LMI: the state `x`, the input `u` and exogenous input `nu` used for the
/// step, the next state `x_+ = f(x) + B_u u + B_nu nu` (eq. sys_dist_nom) and the
/// Jacobians of eq. dsys_dist_nom at `(x, u, nu)`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Sample<const N: usize, const M: usize, const P: usize> {
    /// The state.
    pub x: SVector<f64, N>,
    /// The input.
    pub u: SVector<f64, M>,
    /// The exogenous input.
    pub nu: SVector<f64, P>,
    /// The next state.
    pub x_next: SVector<f64, N>,
    /// `A, B_u, B_nu` at `(x, u, nu)`.
    pub jac: Jacobians<N, M, P>,
}

impl<const N: usize, const M: usize, const P: usize> Sample<N, M, P> {
    /// Evaluate the plant at `(x, u, nu)`.
    ///
    /// # Errors
    /// [`MetricError::NonFinitePlant`] naming the point when the next state or a Jacobian
    /// is not finite.
    pub fn new<Pl: Plant<N, M, P>>(
        plant: &Pl,
        x: SVector<f64, N>,
        u: SVector<f64, M>,
        nu: SVector<f64, P>,
    ) -> Result<Self, MetricError> {
        let fail = |what: &'static str| MetricError::NonFinitePlant {
            what,
            point: x.iter().copied().collect(),
            input: u.iter().copied().collect(),
            exogenous: nu.iter().copied().collect(),
        };
        let x_next = plant.step_unchecked(&x, &u, &nu);
        if x_next.iter().any(|v| !v.is_finite()) {
            return Err(fail("next state"));
        }
        let jac = plant.jacobians(&x, &u, &nu);
        if jac.a.iter().any(|v| !v.is_finite()) {
            return Err(fail("A"));
        }
        if jac.b_u.iter().any(|v| !v.is_finite()) {
            return Err(fail("B_u"));
        }
        if jac.b_nu.iter().any(|v| !v.is_finite()) {
            return Err(fail("B_nu"));
        }
        Ok(Self {
            x,
            u,
            nu,
            x_next,
            jac,
        })
    }
}

#[cfg(feature = "synthesis")]
/// The inputs and exogenous inputs combined with every state point.
#[derive(Debug, Clone, PartialEq)]
pub(crate) struct InputSet<const M: usize, const P: usize> {
    pub(crate) inputs: Vec<SVector<f64, M>>,
    pub(crate) exogenous: Vec<SVector<f64, P>>,
}

#[cfg(feature = "synthesis")]
impl<const M: usize, const P: usize> InputSet<M, P> {
    /// All samples at the state `x`.
    pub(crate) fn samples<const N: usize, Pl: Plant<N, M, P>>(
        &self,
        plant: &Pl,
        x: SVector<f64, N>,
        out: &mut Vec<Sample<N, M, P>>,
    ) -> Result<(), MetricError> {
        for u in &self.inputs {
            for nu in &self.exogenous {
                out.push(Sample::new(plant, x, *u, *nu)?);
            }
        }
        Ok(())
    }
}
