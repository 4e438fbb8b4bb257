//! Monomial bases `phi_j(x)` over a subset of the states, of bounded total degree.

use serde::{Deserialize, Serialize};

use ctmpc_model::Real;

use crate::MetricError;

/// The monomials of total degree `<= degree` in the states `vars` (indices into `x`),
/// ordered by degree, then lexicographically. `phi_0 = 1` always.
///
/// Evaluation of values, gradients and Hessians works on the fly from the exponents and
/// does not allocate.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Monomials {
    n_states: usize,
    vars: Vec<usize>,
    degree: u32,
    /// Exponents, one row of `vars.len()` per monomial.
    exponents: Vec<Vec<u32>>,
}

impl Monomials {
    /// The basis of all monomials of total degree `<= degree` in the states `vars` of an
    /// `n_states`-dimensional state.
    ///
    /// # Errors
    /// [`MetricError::InvalidSettings`] when a variable index is `>= n_states` or repeated.
    pub fn new(n_states: usize, vars: &[usize], degree: u32) -> Result<Self, MetricError> {
        let mut sorted = vars.to_vec();
        sorted.sort_unstable();
        sorted.dedup();
        if sorted.len() != vars.len() || sorted.iter().any(|&v| v >= n_states) {
            return Err(MetricError::InvalidSettings(format!(
                "basis variables {vars:?} must be distinct state indices below {n_states}"
            )));
        }
        if basis_len(sorted.len(), degree).is_none() {
            return Err(MetricError::InvalidSettings(format!(
                "a basis of degree {degree} in {} variables has more than {MAX_BASIS_LEN} functions; lower the degree",
                sorted.len()
            )));
        }
        let mut exponents = Vec::new();
        // Without variables only the constant exists, whatever the degree.
        let top = if sorted.is_empty() { 0 } else { degree };
        for total in 0..=top {
            let mut current = vec![0u32; sorted.len()];
            push_compositions(total, 0, &mut current, &mut exponents);
        }
        Ok(Self {
            n_states,
            vars: sorted,
            degree,
            exponents,
        })
    }

    /// Number of basis functions.
    pub fn len(&self) -> usize {
        self.exponents.len()
    }

    /// Whether the basis is empty (never: it always holds the constant).
    pub fn is_empty(&self) -> bool {
        self.exponents.is_empty()
    }

    /// The state dimension the basis is defined on.
    pub fn n_states(&self) -> usize {
        self.n_states
    }

    /// The states the basis depends on.
    pub fn vars(&self) -> &[usize] {
        &self.vars
    }

    /// The total degree.
    pub fn degree(&self) -> u32 {
        self.degree
    }

    /// The exponent rows (one per monomial, one entry per variable in [`Monomials::vars`]).
    pub fn exponents(&self) -> &[Vec<u32>] {
        &self.exponents
    }

    /// Whether the basis depends on state `i`.
    pub fn depends_on(&self, i: usize) -> bool {
        self.vars.contains(&i)
    }

    /// `phi_j(x)`. `x` should have `n_states` entries; a missing entry (or `j >= len`)
    /// gives NaN rather than a panic.
    pub fn value(&self, j: usize, x: &[f64]) -> f64 {
        let Some(e) = self.exponents.get(j) else {
            return f64::NAN;
        };
        let mut v = 1.0;
        for (&var, &p) in self.vars.iter().zip(e) {
            v *= powu(entry(x, var), p);
        }
        v
    }

    /// `phi_j(x)` over any scalar of the plant layer (interval and dual numbers: the
    /// proof of [`crate::prove`] evaluates the basis over intervals). A missing entry or
    /// `j >= len` gives NaN, as [`Monomials::value`].
    pub fn value_generic<T: Real>(&self, j: usize, x: &[T]) -> T {
        let Some(e) = self.exponents.get(j) else {
            return T::from(f64::NAN);
        };
        let mut v = T::from(1.0);
        for (&var, &p) in self.vars.iter().zip(e) {
            if p == 0 {
                continue;
            }
            let Some(xv) = x.get(var) else {
                return T::from(f64::NAN);
            };
            v *= xv.powi(p as i32);
        }
        v
    }

    /// `d phi_j / d x_i` at `x` (NaN for a short `x` or `j >= len`, as
    /// [`Monomials::value`]).
    pub fn partial(&self, j: usize, i: usize, x: &[f64]) -> f64 {
        let Some(e) = self.exponents.get(j) else {
            return f64::NAN;
        };
        let Some(ai) = self.vars.iter().position(|&v| v == i) else {
            return 0.0;
        };
        let ei = e.get(ai).copied().unwrap_or(0);
        if ei == 0 {
            return 0.0;
        }
        let mut v = ei as f64;
        for (a, (&var, &p)) in self.vars.iter().zip(e).enumerate() {
            let p = if a == ai { p - 1 } else { p };
            v *= powu(entry(x, var), p);
        }
        v
    }

    /// `d^2 phi_j / (d x_i d x_l)` at `x`.
    pub fn second_partial(&self, j: usize, i: usize, l: usize, x: &[f64]) -> f64 {
        let (Some(ai), Some(al)) = (
            self.vars.iter().position(|&v| v == i),
            self.vars.iter().position(|&v| v == l),
        ) else {
            return 0.0;
        };
        let Some(e) = self.exponents.get(j) else {
            return f64::NAN;
        };
        if e.len() != self.vars.len() {
            return f64::NAN;
        }
        let mut reduced: [u32; 2] = [0, 0];
        let mut coef = 1.0;
        if ai == al {
            if e[ai] < 2 {
                return 0.0;
            }
            coef *= (e[ai] * (e[ai] - 1)) as f64;
            reduced[0] = 2;
        } else {
            if e[ai] == 0 || e[al] == 0 {
                return 0.0;
            }
            coef *= (e[ai] * e[al]) as f64;
            reduced = [1, 1];
        }
        let mut v = coef;
        for (a, &var) in self.vars.iter().enumerate() {
            let p = if ai == al {
                if a == ai {
                    e[a] - reduced[0]
                } else {
                    e[a]
                }
            } else if a == ai || a == al {
                e[a] - 1
            } else {
                e[a]
            };
            v *= powu(entry(x, var), p);
        }
        v
    }

    /// Calls `f(i, d phi_j / d x_i (x))` for every state `i` with a nonzero partial of
    /// monomial `j` (the variables it contains); nothing for `j >= len`. One pass, no
    /// position lookups: the batched form of [`Monomials::partial`].
    pub fn for_each_partial(&self, j: usize, x: &[f64], mut f: impl FnMut(usize, f64)) {
        let Some(e) = self.exponents.get(j) else {
            return;
        };
        for (a, (&var, &ea)) in self.vars.iter().zip(e).enumerate() {
            if ea == 0 {
                continue;
            }
            let mut v = ea as f64;
            for (b, (&vb, &eb)) in self.vars.iter().zip(e).enumerate() {
                v *= powu(entry(x, vb), if b == a { eb - 1 } else { eb });
            }
            f(var, v);
        }
    }

    /// Calls `f(i, l, d^2 phi_j / (d x_i d x_l) (x))` for every pair of states `i <= l`
    /// (in the order of [`Monomials::vars`]) with a nonzero second partial of monomial `j`;
    /// the batched form of [`Monomials::second_partial`] (the caller mirrors `i != l`).
    pub fn for_each_second_partial(
        &self,
        j: usize,
        x: &[f64],
        mut f: impl FnMut(usize, usize, f64),
    ) {
        let Some(e) = self.exponents.get(j) else {
            return;
        };
        for (a, (&va, &ea)) in self.vars.iter().zip(e).enumerate() {
            for (b, (&vb, &eb)) in self.vars.iter().zip(e).enumerate().skip(a) {
                let coef = if a == b {
                    ea * ea.saturating_sub(1)
                } else {
                    ea * eb
                };
                if coef == 0 {
                    continue;
                }
                let mut v = coef as f64;
                for (c, (&vc, &ec)) in self.vars.iter().zip(e).enumerate() {
                    let p = if c == a && c == b {
                        ec - 2
                    } else if c == a || c == b {
                        ec - 1
                    } else {
                        ec
                    };
                    v *= powu(entry(x, vc), p);
                }
                f(va, vb, v);
            }
        }
    }

    /// Whether the exponent table is the one [`Monomials::new`] builds for these
    /// variables and degree (a check for deserialised bases).
    pub fn is_consistent(&self) -> bool {
        Monomials::new(self.n_states, &self.vars, self.degree).is_ok_and(|b| b == *self)
    }
}

/// The most functions a basis may have (far beyond what an SDP can handle; the bound keeps
/// a hand-edited degree from allocating without limit).
pub const MAX_BASIS_LEN: usize = 10_000;

/// `binomial(vars + degree, vars)`, the number of monomials of total degree `<= degree` in
/// `vars` variables, or `None` beyond [`MAX_BASIS_LEN`].
fn basis_len(vars: usize, degree: u32) -> Option<usize> {
    let d = degree as usize;
    let mut len: usize = 1;
    for i in 1..=vars {
        // len * (d + i) / i stays an integer: it is binomial(d + i, i).
        len = len.checked_mul(d.checked_add(i)?)? / i;
        if len > MAX_BASIS_LEN {
            return None;
        }
    }
    (len <= MAX_BASIS_LEN).then_some(len)
}

/// `x[i]`, or NaN when `x` is too short.
#[inline]
fn entry(x: &[f64], i: usize) -> f64 {
    x.get(i).copied().unwrap_or(f64::NAN)
}

fn push_compositions(remaining: u32, pos: usize, current: &mut Vec<u32>, out: &mut Vec<Vec<u32>>) {
    if current.is_empty() {
        if remaining == 0 {
            out.push(Vec::new());
        }
        return;
    }
    if pos == current.len() - 1 {
        current[pos] = remaining;
        out.push(current.clone());
        return;
    }
    for e in (0..=remaining).rev() {
        current[pos] = e;
        push_compositions(remaining - e, pos + 1, current, out);
    }
    current[pos] = 0;
}

/// `x^p` for a small non-negative integer power, by binary exponentiation inline (the
/// algorithm of `f64::powi`, without its library call: this runs in the geodesic solver's
/// innermost loop).
#[inline]
fn powu(x: f64, p: u32) -> f64 {
    let (mut base, mut e, mut r) = (x, p, 1.0);
    while e > 0 {
        if e & 1 == 1 {
            r *= base;
        }
        e >>= 1;
        if e > 0 {
            base *= base;
        }
    }
    r
}

#[cfg(test)]
mod tests {
    use super::powu;

    #[test]
    fn powu_matches_powi() {
        for &x in &[0.0, -0.0, 1.0, -1.3, 0.37, 2.5, 1e-3, -7.0] {
            for p in 0..12u32 {
                let (a, b) = (powu(x, p), f64::powi(x, p as i32));
                assert!(
                    (a - b).abs() <= 1e-15 * b.abs(),
                    "x = {x}, p = {p}: {a} vs {b}"
                );
            }
        }
    }
}
