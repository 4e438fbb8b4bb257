//! Axis-aligned boxes: the state set `X`, the input set `U` and the exogenous range `V`.

use nalgebra::SVector;
use serde::{Deserialize, Serialize};

use crate::ModelError;

/// An axis-aligned box `{ z : lo <= z <= hi }` in `R^D`.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct BoxSet<const D: usize> {
    lo: SVector<f64, D>,
    hi: SVector<f64, D>,
}

impl<const D: usize> BoxSet<D> {
    /// A box from its corners.
    ///
    /// # Errors
    /// [`ModelError::InvalidBox`] when a bound is not finite or `lo > hi` in a component.
    pub fn new(
        what: &'static str,
        lo: SVector<f64, D>,
        hi: SVector<f64, D>,
    ) -> Result<Self, ModelError> {
        for i in 0..D {
            if !(lo[i].is_finite() && hi[i].is_finite() && lo[i] <= hi[i]) {
                return Err(ModelError::InvalidBox {
                    what,
                    index: i,
                    lo: lo[i],
                    hi: hi[i],
                });
            }
        }
        Ok(Self { lo, hi })
    }

    /// The box `[lo, hi]^D` with the same bounds in every component.
    ///
    /// # Errors
    /// As [`BoxSet::new`].
    pub fn cube(what: &'static str, lo: f64, hi: f64) -> Result<Self, ModelError> {
        Self::new(what, SVector::repeat(lo), SVector::repeat(hi))
    }

    /// The box `[lo, hi]^D`, infallibly: for the constant boxes of a [`crate::Plant`]
    /// implementation, whose methods cannot return errors. Invalid bounds (not finite, or
    /// `lo > hi`) give the empty box, which every [`BoxSet::check`] refuses with a typed
    /// error and which metric synthesis and proof refuse as not finite and non-empty, so a
    /// wrong constant surfaces as an error at the first use, never as a panic.
    pub fn cube_or_empty(what: &'static str, lo: f64, hi: f64) -> Self {
        Self::cube(what, lo, hi).unwrap_or_else(|_| Self::empty())
    }

    /// The box with corners `lo`, `hi`, infallibly (see [`BoxSet::cube_or_empty`]).
    pub fn new_or_empty(what: &'static str, lo: SVector<f64, D>, hi: SVector<f64, D>) -> Self {
        Self::new(what, lo, hi).unwrap_or_else(|_| Self::empty())
    }

    /// The empty box (`lo = +inf`, `hi = -inf`): contains nothing, every check fails.
    pub(crate) fn empty() -> Self {
        Self {
            lo: SVector::repeat(f64::INFINITY),
            hi: SVector::repeat(f64::NEG_INFINITY),
        }
    }

    /// Lower corner.
    pub fn lo(&self) -> &SVector<f64, D> {
        &self.lo
    }

    /// Upper corner.
    pub fn hi(&self) -> &SVector<f64, D> {
        &self.hi
    }

    /// The centre `(lo + hi) / 2`.
    pub fn centre(&self) -> SVector<f64, D> {
        (self.lo + self.hi) * 0.5
    }

    /// Whether `z` lies in the box (a NaN component is never inside).
    pub fn contains(&self, z: &SVector<f64, D>) -> bool {
        (0..D).all(|i| z[i] >= self.lo[i] && z[i] <= self.hi[i])
    }

    /// Whether `other` lies inside this box (every component of its range within this
    /// one's). The empty box covers nothing and is covered by nothing.
    pub fn covers(&self, other: &BoxSet<D>) -> bool {
        (0..D).all(|i| {
            self.lo[i] <= other.lo[i] && other.hi[i] <= self.hi[i] && other.lo[i] <= other.hi[i]
        })
    }

    /// The nearest point of the box to `z` (componentwise clamp). NaN components stay NaN.
    pub fn project(&self, z: &SVector<f64, D>) -> SVector<f64, D> {
        SVector::from_fn(|i, _| z[i].clamp(self.lo[i], self.hi[i]))
    }

    /// `Ok(())` when `z` is finite and inside the box.
    ///
    /// # Errors
    /// [`ModelError::NonFinite`] or [`ModelError::OutOfBox`] naming the first offending
    /// component; `what` names the quantity in the message.
    pub fn check(&self, what: &str, z: &SVector<f64, D>) -> Result<(), ModelError> {
        check_finite("value", z)?;
        for i in 0..D {
            if z[i] < self.lo[i] || z[i] > self.hi[i] {
                return Err(ModelError::OutOfBox {
                    what: what.to_string(),
                    index: i,
                    value: z[i],
                    lo: self.lo[i],
                    hi: self.hi[i],
                });
            }
        }
        Ok(())
    }

    /// The `2^D` corners of the box (for `D <= 16`; larger boxes return the two extreme
    /// corners only, which is documented behaviour for callers that enumerate corners).
    pub fn corners(&self) -> Vec<SVector<f64, D>> {
        if D > 16 {
            return vec![self.lo, self.hi];
        }
        (0..(1usize << D))
            .map(|mask| {
                SVector::from_fn(|i, _| {
                    if mask & (1 << i) == 0 {
                        self.lo[i]
                    } else {
                        self.hi[i]
                    }
                })
            })
            .collect()
    }
}

/// `Ok(())` when every component of `z` is finite.
///
/// # Errors
/// [`ModelError::NonFinite`] naming the first non-finite component.
pub fn check_finite<const D: usize>(
    what: &'static str,
    z: &SVector<f64, D>,
) -> Result<(), ModelError> {
    match z.iter().position(|v| !v.is_finite()) {
        None => Ok(()),
        Some(index) => Err(ModelError::NonFinite {
            what,
            index,
            value: z[index],
        }),
    }
}

/// Read a fixed-size vector from a slice, checking its length and that it is finite.
///
/// # Errors
/// [`ModelError::DimensionMismatch`] or [`ModelError::NonFinite`].
pub fn vector_from_slice<const D: usize>(
    what: &'static str,
    values: &[f64],
) -> Result<SVector<f64, D>, ModelError> {
    if values.len() != D {
        return Err(ModelError::DimensionMismatch {
            what,
            expected: D,
            got: values.len(),
        });
    }
    let z = SVector::from_column_slice(values);
    check_finite(what, &z)?;
    Ok(z)
}

/// A box from parameters that the plants' `validate` checks have passed. For
/// parameters that were not validated the box may be empty (`lo > hi`); every
/// [`BoxSet::check`] against it then fails with a typed error instead of panicking.
/// Every `(name, value)` finite and positive (a plant's physical constants).
///
/// # Errors
/// [`ModelError::InvalidParameter`] naming the first that is not.
pub(crate) fn require_positive(params: &[(&'static str, f64)]) -> Result<(), ModelError> {
    match params
        .iter()
        .find(|(_, value)| !(value.is_finite() && *value > 0.0))
    {
        None => Ok(()),
        Some(&(name, value)) => Err(ModelError::InvalidParameter {
            name,
            value,
            reason: "must be finite and positive",
        }),
    }
}

pub(crate) fn box_or_degenerate<const D: usize>(b: Result<BoxSet<D>, ModelError>) -> BoxSet<D> {
    b.unwrap_or_else(|_| BoxSet::empty())
}
