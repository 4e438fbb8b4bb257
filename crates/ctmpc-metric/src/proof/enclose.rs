//! The matrices the proof bounds, written once over any scalar of the plant layer.
//!
//! Evaluated over [`Interval`]s they are enclosures; over dual numbers of intervals
//! (`DualSVec<Interval, D>`, `Dual2SVec<Interval, D>`) they are enclosures of the value, the
//! gradient and the Hessian in the `D` varying coordinates of a cell. The Jacobian `A` of
//! eq. dsys_dist_nom inside the LMI is itself a derivative of the plant, taken with one more
//! level of dual numbers (`DualSVec<S, N>` over the scalar `S`), so the Hessian of the LMI
//! matrix needs third derivatives of the plant: all of them come from the plant's one
//! generic implementation.

use ctmpc_model::{Interval, Plant, Real};
use nalgebra::{Const, SMatrix, SVector, U1};
use num_dual::{Dual2SVec, DualSVec};

use crate::PolyMatrix;

/// Which matrix function a proof bounds from below.
#[derive(Debug, Clone, Copy, PartialEq)]
pub(crate) enum Form {
    /// eq. tractable_con: `[[W_+, A W + B_u L], [., (1 - beta) W]]`, `2N x 2N`.
    Contraction,
    /// eq. LMI_dd for `(t W, t L)` and `gamma = alpha^2`, `(3N + P) x (3N + P)`.
    L2 {
        /// The scale `t` of `W` and `L`.
        scale: f64,
        /// `gamma = alpha^2`.
        gamma: f64,
    },
    /// `W(x)` (`N x N`): the lower bound of `lambda_min(W)`.
    WLower,
    /// `shift I - W(x)` (`N x N`): a lower bound `b` of its smallest eigenvalue gives
    /// `lambda_max(W) <= shift - b`.
    WUpper {
        /// The shift.
        shift: f64,
    },
    /// `W(x) - shift I` (`N x N`): a positive lower bound of its smallest eigenvalue proves
    /// `lambda_min(W) > shift` (the check of a metric file's claimed `w_lo`).
    WAbove {
        /// The shift.
        shift: f64,
    },
}

impl Form {
    /// The matrix size for a plant with `n` states and `p` exogenous inputs.
    pub(crate) fn size(self, n: usize, p: usize) -> usize {
        match self {
            Form::Contraction => 2 * n,
            Form::L2 { .. } => 3 * n + p,
            Form::WLower | Form::WUpper { .. } | Form::WAbove { .. } => n,
        }
    }
}

/// Where a coordinate of the plant's `(x, u, nu)` comes from in a cell.
#[derive(Debug, Clone, Copy, PartialEq)]
pub(crate) enum Coord {
    /// The cell's coordinate with this index.
    Varying(usize),
    /// A fixed value: the matrix does not depend on this coordinate (proven from a
    /// derivative enclosure that is exactly zero over the whole box).
    Fixed(f64),
}

/// The LMI of a metric and a plant, ready to be evaluated over any scalar.
pub(crate) struct LmiFunction<'a, Pl, const N: usize, const M: usize, const P: usize> {
    pub(crate) plant: &'a Pl,
    pub(crate) w: &'a PolyMatrix<N, N>,
    pub(crate) l: &'a PolyMatrix<M, N>,
    pub(crate) beta: f64,
    pub(crate) form: Form,
    /// `N + M + P` entries: the source of `x_1..x_N, u_1..u_M, nu_1..nu_P`.
    pub(crate) coords: Vec<Coord>,
}

impl<Pl: Plant<N, M, P>, const N: usize, const M: usize, const P: usize>
    LmiFunction<'_, Pl, N, M, P>
{
    /// The matrix size.
    pub(crate) fn size(&self) -> usize {
        self.form.size(N, P)
    }

    /// The matrix (row-major, `size x size`, symmetric) at `(x, u, nu)` over the scalar `S`.
    pub(crate) fn matrix<S: Real>(
        &self,
        x: &SVector<S, N>,
        u: &SVector<S, M>,
        nu: &SVector<S, P>,
    ) -> Vec<S> {
        let k = self.size();
        let zero = S::from(0.0);
        let mut g = vec![zero; k * k];
        let mut set = |i: usize, j: usize, v: S| {
            g[i * k + j] = v;
            g[j * k + i] = v;
        };
        let wx = self.w.eval_generic(x.as_slice());
        match self.form {
            Form::WLower => {
                for i in 0..N {
                    for j in i..N {
                        set(i, j, wx[(i, j)]);
                    }
                }
            }
            Form::WUpper { shift } => {
                for i in 0..N {
                    for j in i..N {
                        let v = -wx[(i, j)];
                        set(i, j, if i == j { v + shift } else { v });
                    }
                }
            }
            Form::WAbove { shift } => {
                for i in 0..N {
                    for j in i..N {
                        let v = wx[(i, j)];
                        set(i, j, if i == j { v + (-shift) } else { v });
                    }
                }
            }
            Form::Contraction | Form::L2 { .. } => {
                // x_+ and A = d x_+ / d x by one more level of dual numbers.
                let xd: SVector<DualSVec<S, N>, N> =
                    SVector::from_fn(|i, _| DualSVec::from_re(x[i]).derivative(i));
                let ud: SVector<DualSVec<S, N>, M> =
                    SVector::from_fn(|j, _| DualSVec::from_re(u[j]));
                let nud: SVector<DualSVec<S, N>, P> =
                    SVector::from_fn(|j, _| DualSVec::from_re(nu[j]));
                let next = self.plant.step_over(&xd, &ud, &nud);
                let x_next: SVector<S, N> = SVector::from_fn(|i, _| next[i].re);
                let mut a = SMatrix::<S, N, N>::from_element(zero);
                for i in 0..N {
                    let row = next[i].eps.unwrap_generic(Const::<N>, U1);
                    for j in 0..N {
                        a[(i, j)] = row[j];
                    }
                }
                let bu = self.plant.input_matrix(x);
                let bnu = self.plant.exogenous_matrix(x);
                let wn = self.w.eval_generic(x_next.as_slice());
                let lx = self.l.eval_generic(x.as_slice());
                // X = A W + B_u L.
                let mut xm = SMatrix::<S, N, N>::from_element(zero);
                for i in 0..N {
                    for j in 0..N {
                        let mut s = zero;
                        for m in 0..N {
                            s += a[(i, m)] * wx[(m, j)];
                        }
                        for m in 0..M {
                            s += bu[(i, m)] * lx[(m, j)];
                        }
                        xm[(i, j)] = s;
                    }
                }
                let t = match self.form {
                    Form::L2 { scale, .. } => scale,
                    _ => 1.0,
                };
                for i in 0..N {
                    for j in i..N {
                        set(i, j, wn[(i, j)] * t);
                        // (1 - beta) in the scalar's arithmetic: for intervals it is
                        // enclosed, not rounded to nearest.
                        let one_minus_beta = S::from(1.0) - S::from(self.beta);
                        set(N + i, N + j, wx[(i, j)] * one_minus_beta * t);
                    }
                    for j in 0..N {
                        set(i, N + j, xm[(i, j)] * t);
                    }
                }
                if let Form::L2 { gamma, .. } = self.form {
                    let q0 = 2 * N;
                    let i0 = 2 * N + P;
                    for i in 0..N {
                        for j in 0..P {
                            set(i, q0 + j, bnu[(i, j)]);
                        }
                        for j in 0..N {
                            set(N + i, i0 + j, wx[(i, j)] * t);
                        }
                    }
                    for j in 0..P {
                        set(q0 + j, q0 + j, S::from(gamma));
                    }
                    for i in 0..N {
                        set(i0 + i, i0 + i, S::from(1.0));
                    }
                }
            }
        }
        g
    }

    /// The plant's `(x, u, nu)` from the cell coordinates `z`.
    #[allow(clippy::type_complexity)]
    fn split<S: Real>(&self, z: &[S]) -> (SVector<S, N>, SVector<S, M>, SVector<S, P>) {
        let get = |idx: usize| match self.coords.get(idx) {
            Some(Coord::Varying(c)) => z.get(*c).copied().unwrap_or(S::from(f64::NAN)),
            Some(Coord::Fixed(v)) => S::from(*v),
            None => S::from(f64::NAN),
        };
        (
            SVector::from_fn(|i, _| get(i)),
            SVector::from_fn(|j, _| get(N + j)),
            SVector::from_fn(|j, _| get(N + M + j)),
        )
    }

    /// Enclosures of the matrix and its gradient at the point `c` (the cell's centre):
    /// `value[k]`, `grad[i * kk + k]` for coordinate `i` and entry `k` (`kk = size^2`).
    pub(crate) fn centre<const D: usize>(
        &self,
        c: &[f64],
        value: &mut Vec<Interval>,
        grad: &mut Vec<Interval>,
    ) {
        let z: Vec<DualSVec<Interval, D>> = (0..D)
            .map(|i| {
                DualSVec::from_re(Interval::point(c.get(i).copied().unwrap_or(f64::NAN)))
                    .derivative(i)
            })
            .collect();
        let (x, u, nu) = self.split(&z);
        let g = self.matrix(&x, &u, &nu);
        let kk = g.len();
        value.clear();
        grad.clear();
        grad.resize(D * kk, Interval::ZERO);
        for (k, e) in g.iter().enumerate() {
            value.push(e.re);
            let d = e.eps.unwrap_generic(Const::<D>, U1);
            for i in 0..D {
                grad[i * kk + k] = d[i];
            }
        }
    }

    /// Enclosures of the Hessian of every entry over the cell `[lo, hi]`:
    /// `hess[(i * D + j) * kk + k]`.
    pub(crate) fn hessian<const D: usize>(&self, lo: &[f64], hi: &[f64], hess: &mut Vec<Interval>) {
        let z: Vec<Dual2SVec<Interval, D>> = (0..D)
            .map(|i| {
                let iv = Interval::new(
                    lo.get(i).copied().unwrap_or(f64::NAN),
                    hi.get(i).copied().unwrap_or(f64::NAN),
                );
                Dual2SVec::from_re(iv).derivative(i)
            })
            .collect();
        let (x, u, nu) = self.split(&z);
        let g = self.matrix(&x, &u, &nu);
        let kk = g.len();
        hess.clear();
        hess.resize(D * D * kk, Interval::ZERO);
        for (k, e) in g.iter().enumerate() {
            let h = e.v2.unwrap_generic(Const::<D>, Const::<D>);
            for i in 0..D {
                for j in 0..D {
                    hess[(i * D + j) * kk + k] = h[(i, j)];
                }
            }
        }
    }

    /// Whether the matrix provably does not depend on coordinate `idx` of `(x, u, nu)`
    /// over the whole box `[lo, hi]` (`N + M + P` entries each): the enclosure of its
    /// partial derivative is exactly zero for every entry.
    pub(crate) fn independent_of(&self, idx: usize, lo: &[f64], hi: &[f64]) -> bool {
        let full = |i: usize| {
            Interval::new(
                lo.get(i).copied().unwrap_or(f64::NAN),
                hi.get(i).copied().unwrap_or(f64::NAN),
            )
        };
        let z = |i: usize| {
            let d = DualSVec::<Interval, 1>::from_re(full(i));
            if i == idx {
                d.derivative(0)
            } else {
                d
            }
        };
        let x: SVector<DualSVec<Interval, 1>, N> = SVector::from_fn(|i, _| z(i));
        let u: SVector<DualSVec<Interval, 1>, M> = SVector::from_fn(|j, _| z(N + j));
        let nu: SVector<DualSVec<Interval, 1>, P> = SVector::from_fn(|j, _| z(N + M + j));
        let g = self.matrix(&x, &u, &nu);
        g.iter().all(|e| {
            let d = e.eps.unwrap_generic(Const::<1>, U1)[0];
            d.lo() == 0.0 && d.hi() == 0.0
        })
    }
}
