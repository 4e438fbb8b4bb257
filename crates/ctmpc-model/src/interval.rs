//! Rigorous interval arithmetic with outward rounding: [`Interval`], a plant scalar for
//! guaranteed enclosures.
//!
//! A plant written once over [`Real`](crate::Real) can be evaluated over [`Interval`] (an
//! enclosure of `f`, `B_u`, `B_nu` on a box) and over dual numbers of intervals such as
//! `num_dual::DualSVec<Interval, N>` or `num_dual::Dual2SVec<Interval, N>` (enclosures of
//! the Jacobians and second derivatives on a box). See [`Interval`] for the rounding model,
//! the assumptions on the platform's mathematical library and the crude enclosures.

use std::cmp::Ordering;
use std::f64::consts::{FRAC_PI_2, LN_10, LN_2, PI, TAU};
use std::fmt;
use std::iter::{Product, Sum};
use std::ops::{
    Add, AddAssign, Div, DivAssign, Mul, MulAssign, Neg, Rem, RemAssign, Sub, SubAssign,
};

use num_dual::{DualNum, DualStruct, Mappable};
// `rand_distr` re-exports the `num-traits` crate that `num-dual` is built on (one
// `num-traits 0.2` in the dependency tree), so no extra dependency is needed.
use rand_distr::num_traits::{
    FloatErrorKind, FromPrimitive, Inv, Num, One, ParseFloatError, Signed, Zero,
};

/// Outward widening, in ulps, of the results of `exp`, `exp2`, `exp_m1`, `ln`, `ln_1p`,
/// `sin` and `cos` of the platform's mathematical library (an assumption: error < 2 ulp).
const LIBM_ULPS: u32 = 2;
/// Outward widening, in ulps, of the results of `tan`, `asin`, `acos`, `atan`, `sinh`,
/// `cosh`, `tanh`, `asinh`, `acosh` and `atanh` (an assumption: error < 4 ulp).
const LIBM_ULPS_OTHER: u32 = 4;

/// An interval `[lo, hi]` of real numbers with outward-rounded arithmetic: the result of
/// every operation contains the exact real result of the operation applied to any points
/// of the operands (the *inclusion property*), in IEEE 754 binary64 arithmetic.
///
/// # Values
/// An interval is either a closed interval `lo <= hi` with `lo < +inf` and `hi > -inf`
/// (infinite ends are allowed: `[1, inf]` is `{x >= 1}`, [`Interval::ENTIRE`] is the real
/// line), or NaI ("not an interval", both ends NaN, [`Interval::nai`]): the result of an
/// operation outside its domain (`sqrt` or `ln` of an interval reaching below 0 or to 0,
/// `asin` beyond `[-1, 1]`, ...). A box partly outside a function's domain gives NaI, it is
/// not clipped, so a verifier cannot miss a domain violation. NaI propagates through every
/// operation. [`Interval::new`] with a NaN end, `lo > hi`, `lo = +inf` or `hi = -inf`
/// gives NaI (so does [`Interval::point`] of an infinity: it is not a real number).
///
/// # Rounding
/// - `+ - * /` and `sqrt` are correctly rounded in IEEE 754; each end of the result is
///   moved one ulp outward with `f64::next_down` / `f64::next_up`, except where the result
///   is obviously exact: adding `0`, multiplying by `0` or `±1`, `x + (-x)`, `0 / y`. So
///   `x * [0, 0] = [0, 0]` (the set rule `0 * inf = 0`) and `[0, 0] + x = x`.
/// - Multiplication takes the hull of the four end products with `0 * inf = 0`.
/// - Division by an interval containing 0 gives [`Interval::ENTIRE`] (not NaN); division
///   by the point `[0, 0]` is undefined and gives NaI, so that a chain rule through `1/x`
///   at `x = 0` (the derivative of `sqrt` at 0, say) cannot come out finite through
///   `0 * ENTIRE = 0`. [`recip`](DualNum::recip) likewise. `%` (Rust's truncated remainder) gives `ENTIRE`
///   for a divisor containing 0, the dividend itself when `|x| < |y|` for sure, and
///   otherwise the a priori bound `|r| <= min(|x|, |y|)` with the sign of the dividend.
/// - `powi` is sharp: even powers give `[mig^n, mag^n]`, odd powers are monotone (each
///   end by repeated multiplication rounded outward), negative powers are the
///   reciprocal of the positive power, `x^0 = [1, 1]`.
/// - `cbrt` is verified: each end is the libm value moved until its cube, computed with
///   directed rounding, certifies it, so it does not rely on the accuracy of libm.
/// - `log`, `log2` and `log10` are `ln(x) / ln(b)` in interval arithmetic with `ln(b)`
///   enclosed, so they rely only on the accuracy of `ln`.
///
/// # Assumption on the mathematical library
/// `exp`, `exp2`, `exp_m1`, `ln`, `ln_1p`, `sin` and `cos` use the platform's libm on the
/// ends of the interval (monotonicity, or the extrema for `sin` and `cos`) and widen the
/// result by 2 ulps outward on each side; `tan`, `asin`, `acos`, `atan`, `sinh`, `cosh`,
/// `tanh`, `asinh`, `acosh` and `atanh` widen by 4 ulps. The enclosures are therefore
/// rigorous *under the documented assumption* that libm's error is below 2 ulps (4 ulps
/// for the second group) and is monotone where the function is. This is not checked at
/// run time: glibc's manual ("Errors in Math Functions") lists at most 1 ulp on x86_64 for
/// `exp` and `log` and small errors for the others; on another libm (musl, macOS,
/// Windows) check its accuracy tables. Results are clamped to the known range of each
/// function (`exp >= 0`, `|tanh| <= 1`, ...). The ulp counts are the private constants
/// `LIBM_ULPS` and `LIBM_ULPS_OTHER` of this module.
///
/// # Crude enclosures
/// - `sin`, `cos`: `[-1, 1]`-bounded; sharp (up to the widening) when the interval is
///   narrower than `2 pi` and its position relative to the extrema `pi/2 + k pi` can be
///   decided in interval arithmetic; otherwise the side whose extremum may lie inside is
///   `-1` or `1` (in particular `[-1, 1]` for wide intervals or huge arguments).
/// - `tan`: monotone between poles; [`Interval::ENTIRE`] when the interval may contain a
///   pole `pi/2 + k pi`.
/// - `atan2(y, x)`: sharp-ish (`atan(y/x)`, `pi/2 - atan(x/y)` or `-pi/2 - atan(x/y)`)
///   when `x > 0`, `y > 0` or `y < 0`; otherwise `[-pi, pi]` (enclosed).
/// - `sph_j0`, `sph_j1`, `sph_j2`: `[-1, 1]` (the bound `|j_n(x)| <= 1`, DLMF 10.14.1) for an
///   interval containing 0; otherwise the closed-form expression in `sin` and `cos`
///   evaluated in interval arithmetic, intersected with `[-1, 1]`.
/// - `powf(n)`: integer `n` uses `powi`; otherwise `exp(n ln x)` for `lo > 0` and NaI
///   for `lo <= 0` (also when the exact result would be defined at `x = 0`).
///
/// # Domains (NaI outside)
/// `sqrt`: `lo >= 0`; `ln`, `log`, `log2`, `log10`: `lo > 0`; `ln_1p`: `lo > -1`;
/// `asin`, `acos`: `[-1, 1]`; `acosh`: `lo >= 1`; `atanh`: `(-1, 1)`; `log(base)`: base
/// finite, positive and not 1.
///
/// # Comparisons
/// `==` ([`PartialEq`], derived) is equality of the two ends (so NaI is not equal to
/// itself). The order ([`PartialOrd`], also against `f64`) is *certain*: `a < b` is
/// `Less` iff `a.hi < b.lo`, `Greater` iff `a.lo > b.hi`, `Equal` iff both are the same
/// point, otherwise `None` (overlapping intervals are unordered). So `a < b`, `a <= b`,
/// ... are true only when they hold for all points; note that `[1, 2] == [1, 2]` although
/// their `partial_cmp` is `None`.
///
/// # As a `num_dual` scalar
/// `Interval` implements [`num_dual::DualNum`] with `Primitive = f64` (so it is a
/// [`Real`](crate::Real)), [`DualStruct`] (`re()` is the **midpoint** [`Interval::mid`])
/// and [`Mappable`]. A plant evaluated over intervals or duals of intervals gives rigorous
/// enclosures only if it does not branch on comparisons or on `re()` (those see the
/// midpoint or the certain order, not the whole interval). `num_dual`'s own
/// `abs`, `signum` and `abs_sub` of *dual numbers* branch on the real part
/// (`is_positive` is `lo > 0` here), so they are not rigorous for dual numbers over an
/// interval containing 0; `sph_j0/1/2` of dual numbers branch on `|re()| < eps`.
/// `Interval`'s own `abs` is sharp (`[mig, mag]`). Sharpness is per operation: over
/// dual numbers `num_dual` computes `x.powi(2)` as `x * x`, which over an interval
/// containing 0 is not `[0, mag^2]` (the dependency problem). Constants a plant computes
/// in `f64` (e.g. `1.0 + tau * alpha`) are rounded before they enter the interval
/// arithmetic: the enclosure is of the plant as its code defines it, the same model its
/// `f64` evaluation computes.
///
/// # Example
/// ```
/// use ctmpc_model::{Interval, LotkaVolterra, Plant};
/// use nalgebra::SVector;
/// let lv = LotkaVolterra::default();
/// let cell = SVector::<Interval, 2>::new(Interval::new(1.0, 1.1), Interval::new(0.9, 1.0));
/// let f = lv.drift(&cell);
/// let at = lv.drift(&SVector::<f64, 2>::new(1.05, 0.95));
/// assert!(f[0].contains(at[0]) && f[1].contains(at[1]));
/// ```
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Interval {
    lo: f64,
    hi: f64,
}

/// The "not an interval" value.
const NAI: Interval = Interval {
    lo: f64::NAN,
    hi: f64::NAN,
};

/// An enclosure of a real constant given by its correctly rounded `f64` value.
const fn enclose(x: f64) -> Interval {
    Interval {
        lo: x.next_down(),
        hi: x.next_up(),
    }
}

const PI_I: Interval = enclose(PI);
const TWO_PI_I: Interval = enclose(TAU);
const HALF_PI_I: Interval = enclose(FRAC_PI_2);
const LN_2_I: Interval = enclose(LN_2);
const LN_10_I: Interval = enclose(LN_10);
/// `[-1, 1]`.
const UNIT: Interval = Interval { lo: -1.0, hi: 1.0 };

/// `2^e` for `-1022 <= e <= 1023`.
const fn pow2(e: i32) -> f64 {
    f64::from_bits(((e + 1023) as u64) << 52)
}

fn down_n(x: f64, n: u32) -> f64 {
    let mut y = x;
    for _ in 0..n {
        y = y.next_down();
    }
    y
}

fn up_n(x: f64, n: u32) -> f64 {
    let mut y = x;
    for _ in 0..n {
        y = y.next_up();
    }
    y
}

fn div_down(a: f64, b: f64) -> f64 {
    if a == 0.0 && b != 0.0 && !b.is_nan() {
        0.0
    } else {
        (a / b).next_down()
    }
}

fn div_up(a: f64, b: f64) -> f64 {
    if a == 0.0 && b != 0.0 && !b.is_nan() {
        0.0
    } else {
        (a / b).next_up()
    }
}

/// `x^m` for `x >= 0`, `m >= 1`, by right-to-left binary powering (the algorithm of
/// `f64::powi`), every product rounded up (`up`) or down; lower bounds are clamped at 0.
fn pow_dir(x: f64, m: u32, up: bool) -> f64 {
    let mul = |a: f64, b: f64| {
        if up {
            Interval::mul_up(a, b)
        } else {
            Interval::mul_down(a, b).max(0.0)
        }
    };
    let mut base = x;
    let mut e = m;
    let mut acc: Option<f64> = None;
    loop {
        if e & 1 == 1 {
            acc = Some(match acc {
                None => base,
                Some(r) => mul(r, base),
            });
        }
        e >>= 1;
        if e == 0 {
            break;
        }
        base = mul(base, base);
    }
    acc.unwrap_or(1.0)
}

/// A bound on `x^m` for odd `m` and any sign of `x`: upper (`up`) or lower.
fn odd_pow_dir(x: f64, m: u32, up: bool) -> f64 {
    if x >= 0.0 {
        pow_dir(x, m, up)
    } else {
        -pow_dir(-x, m, !up)
    }
}

/// A verified bound on `cbrt(a)`: upper (`up`) or lower. Does not rely on the accuracy of
/// `f64::cbrt`, only uses it as a starting guess.
fn cbrt_dir(a: f64, up: bool) -> f64 {
    if a == 0.0 || !a.is_finite() {
        return a.cbrt();
    }
    if a < 0.0 {
        return -cbrt_dir(-a, !up);
    }
    // Scale by 2^(3k) (exact) so the cubes below neither underflow nor overflow.
    let (s, back) = if a < pow2(-900) {
        (a * pow2(999), pow2(-333))
    } else if a > pow2(900) {
        (a * pow2(-999), pow2(333))
    } else {
        (a, 1.0)
    };
    let mut c = s.cbrt();
    for _ in 0..16 {
        if up {
            let cube = Interval::mul_down(Interval::mul_down(c, c).max(0.0), c);
            if cube >= s {
                return c * back;
            }
            c = c.next_up();
        } else {
            let cube = Interval::mul_up(Interval::mul_up(c, c), c);
            if cube <= s {
                return c * back;
            }
            c = c.next_down();
        }
    }
    // A priori bounds: min(a, 1) <= cbrt(a) <= max(a, 1) for a > 0.
    if up {
        a.max(1.0)
    } else {
        a.min(1.0)
    }
}

/// Whether the enclosure `t` may contain an integer (true for unbounded `t` and NaI).
fn may_contain_integer(t: Interval) -> bool {
    !t.is_finite() || t.lo.ceil() <= t.hi.floor()
}

fn add_iv(a: Interval, b: Interval) -> Interval {
    if a.is_nai() || b.is_nai() {
        return NAI;
    }
    Interval::new(Interval::add_down(a.lo, b.lo), Interval::add_up(a.hi, b.hi))
}

fn sub_iv(a: Interval, b: Interval) -> Interval {
    if a.is_nai() || b.is_nai() {
        return NAI;
    }
    Interval::new(
        Interval::add_down(a.lo, -b.hi),
        Interval::add_up(a.hi, -b.lo),
    )
}

/// `a * b`: for finite ends by the signs of `a` and `b` (two directed products, four
/// when both contain 0 in their interior), else the hull of the four directed corner
/// products. Both give the same ends: each end is the directed rounding of the exact
/// extreme corner product, and the directed roundings are monotone (up to the exact
/// cases of [`Interval::mul_down`] / [`Interval::mul_up`], where the sign cases are never
/// wider).
fn mul_iv(a: Interval, b: Interval) -> Interval {
    if a.is_nai() || b.is_nai() {
        return NAI;
    }
    if a.lo.is_finite() && a.hi.is_finite() && b.lo.is_finite() && b.hi.is_finite() {
        return mul_finite(a, b);
    }
    mul_corners(a, b)
}

/// [`mul_iv`] for finite ends: the case table by sign (`lo >= 0`: non-negative,
/// `hi <= 0`: non-positive, else 0 inside).
#[inline]
fn mul_finite(a: Interval, b: Interval) -> Interval {
    let down = Interval::mul_down;
    let up = Interval::mul_up;
    let (lo, hi) = if a.lo >= 0.0 {
        if b.lo >= 0.0 {
            (down(a.lo, b.lo), up(a.hi, b.hi))
        } else if b.hi <= 0.0 {
            (down(a.hi, b.lo), up(a.lo, b.hi))
        } else {
            (down(a.hi, b.lo), up(a.hi, b.hi))
        }
    } else if a.hi <= 0.0 {
        if b.lo >= 0.0 {
            (down(a.lo, b.hi), up(a.hi, b.lo))
        } else if b.hi <= 0.0 {
            (down(a.hi, b.hi), up(a.lo, b.lo))
        } else {
            (down(a.lo, b.hi), up(a.lo, b.lo))
        }
    } else if b.lo >= 0.0 {
        (down(a.lo, b.hi), up(a.hi, b.hi))
    } else if b.hi <= 0.0 {
        (down(a.hi, b.lo), up(a.lo, b.lo))
    } else {
        (
            down(a.lo, b.hi).min(down(a.hi, b.lo)),
            up(a.lo, b.lo).max(up(a.hi, b.hi)),
        )
    };
    Interval { lo, hi }
}

/// [`mul_iv`] for any ends: the hull of the four directed corner products (`0 * inf = 0`,
/// the set rule of [`Interval::mul_down`]).
fn mul_corners(a: Interval, b: Interval) -> Interval {
    let lo = Interval::mul_down(a.lo, b.lo)
        .min(Interval::mul_down(a.lo, b.hi))
        .min(Interval::mul_down(a.hi, b.lo))
        .min(Interval::mul_down(a.hi, b.hi));
    let hi = Interval::mul_up(a.lo, b.lo)
        .max(Interval::mul_up(a.lo, b.hi))
        .max(Interval::mul_up(a.hi, b.lo))
        .max(Interval::mul_up(a.hi, b.hi));
    Interval::new(lo, hi)
}

fn div_iv(a: Interval, b: Interval) -> Interval {
    if a.is_nai() || b.is_nai() {
        return NAI;
    }
    if b.lo == 0.0 && b.hi == 0.0 {
        // x / 0 is undefined: NaI, so that a chain rule through 1/x at x = 0 (e.g. the
        // derivative of sqrt at 0) cannot come out as a finite, false value via 0 * ENTIRE.
        return NAI;
    }
    if b.lo <= 0.0 && b.hi >= 0.0 {
        return Interval::ENTIRE;
    }
    // Case table by the signs of a and b; no end division is inf / inf or x / 0.
    let (lo, hi) = if b.lo > 0.0 {
        if a.lo >= 0.0 {
            (div_down(a.lo, b.hi), div_up(a.hi, b.lo))
        } else if a.hi <= 0.0 {
            (div_down(a.lo, b.lo), div_up(a.hi, b.hi))
        } else {
            (div_down(a.lo, b.lo), div_up(a.hi, b.lo))
        }
    } else if a.lo >= 0.0 {
        (div_down(a.hi, b.hi), div_up(a.lo, b.lo))
    } else if a.hi <= 0.0 {
        (div_down(a.hi, b.lo), div_up(a.lo, b.hi))
    } else {
        (div_down(a.hi, b.hi), div_up(a.lo, b.hi))
    };
    Interval::new(lo, hi)
}

fn rem_iv(a: Interval, b: Interval) -> Interval {
    if a.is_nai() || b.is_nai() {
        return NAI;
    }
    if b.lo <= 0.0 && b.hi >= 0.0 {
        return Interval::ENTIRE;
    }
    let am = a.mag();
    if am < b.mig() {
        return a;
    }
    // |x % y| < |y|, |x % y| <= |x|, and x % y has the sign of x (or is 0).
    let m = am.min(b.mag());
    if a.lo >= 0.0 {
        Interval::new(0.0, m)
    } else if a.hi <= 0.0 {
        Interval::new(-m, 0.0)
    } else {
        Interval::new(-m, m)
    }
}

impl Interval {
    /// The real line `[-inf, inf]`.
    pub const ENTIRE: Interval = Interval {
        lo: f64::NEG_INFINITY,
        hi: f64::INFINITY,
    };
    /// `[0, 0]`.
    pub const ZERO: Interval = Interval { lo: 0.0, hi: 0.0 };
    /// `[1, 1]`.
    pub const ONE: Interval = Interval { lo: 1.0, hi: 1.0 };

    /// The interval `[lo, hi]`. A NaN end, `lo > hi`, `lo = +inf` or `hi = -inf` gives NaI
    /// ([`Interval::nai`]); never panics.
    pub fn new(lo: f64, hi: f64) -> Self {
        if lo.is_nan() || hi.is_nan() || lo > hi || lo == f64::INFINITY || hi == f64::NEG_INFINITY {
            NAI
        } else {
            Self { lo, hi }
        }
    }

    /// The point interval `[x, x]`; NaN or an infinite `x` gives NaI.
    pub fn point(x: f64) -> Self {
        Self::new(x, x)
    }

    /// "Not an interval" (both ends NaN): the result of an operation outside its domain.
    /// It propagates through every operation.
    pub fn nai() -> Self {
        NAI
    }

    /// The outward-rounded `[mid - rad, mid + rad]`. A non-finite `mid` or a negative or
    /// NaN `rad` gives NaI; `rad = inf` gives [`Interval::ENTIRE`].
    pub fn from_mid_rad(mid: f64, rad: f64) -> Self {
        if !mid.is_finite() || rad.is_nan() || rad < 0.0 {
            return NAI;
        }
        Self::new(Self::add_down(mid, -rad), Self::add_up(mid, rad))
    }

    /// `[-r, r]`; a negative or NaN `r` gives NaI.
    pub fn symmetric(r: f64) -> Self {
        if r.is_nan() || r < 0.0 {
            NAI
        } else {
            Self::new(-r, r)
        }
    }

    /// The smallest interval containing both; NaI if either is NaI.
    pub fn hull(self, other: Self) -> Self {
        if self.is_nai() || other.is_nai() {
            return NAI;
        }
        Self::new(self.lo.min(other.lo), self.hi.max(other.hi))
    }

    /// The lower end (NaN for NaI).
    pub fn lo(self) -> f64 {
        self.lo
    }

    /// The upper end (NaN for NaI).
    pub fn hi(self) -> f64 {
        self.hi
    }

    /// A float in `[lo, hi]` near the midpoint: finite for finite intervals, `0` for
    /// [`Interval::ENTIRE`], `-f64::MAX` / `f64::MAX` for a half-line, NaN for NaI.
    pub fn mid(self) -> f64 {
        if self.is_nai() {
            return f64::NAN;
        }
        let (lo, hi) = (self.lo, self.hi);
        if lo == hi {
            return lo;
        }
        match (lo.is_finite(), hi.is_finite()) {
            (true, true) => (0.5 * lo + 0.5 * hi).max(lo).min(hi),
            (false, false) => 0.0,
            (false, true) => -f64::MAX,
            (true, false) => f64::MAX,
        }
    }

    /// An upward-rounded radius about [`Interval::mid`]: the exact
    /// `[mid - rad, mid + rad]` contains `[lo, hi]`. `inf` for unbounded intervals, NaN
    /// for NaI.
    pub fn rad(self) -> f64 {
        if self.is_nai() {
            return f64::NAN;
        }
        let m = self.mid();
        Self::add_up(self.hi, -m).max(Self::add_up(m, -self.lo))
    }

    /// The magnitude `max(|lo|, |hi|)`; NaN for NaI.
    pub fn mag(self) -> f64 {
        if self.is_nai() {
            return f64::NAN;
        }
        self.lo.abs().max(self.hi.abs())
    }

    /// The mignitude `min |x|` over the interval (0 if it contains 0); NaN for NaI.
    pub fn mig(self) -> f64 {
        if self.is_nai() {
            f64::NAN
        } else if self.lo > 0.0 {
            self.lo
        } else if self.hi < 0.0 {
            -self.hi
        } else {
            0.0
        }
    }

    /// The width `hi - lo` rounded up (0 for a point, `inf` if unbounded, NaN for NaI).
    pub fn width(self) -> f64 {
        if self.is_nai() {
            return f64::NAN;
        }
        Self::add_up(self.hi, -self.lo)
    }

    /// Whether this is NaI.
    pub fn is_nai(self) -> bool {
        self.lo.is_nan() || self.hi.is_nan()
    }

    /// Whether both ends are finite (false for NaI).
    pub fn is_finite(self) -> bool {
        self.lo.is_finite() && self.hi.is_finite()
    }

    /// Whether `lo <= x <= hi` (false for NaN `x` and for NaI).
    pub fn contains(self, x: f64) -> bool {
        self.lo <= x && x <= self.hi
    }

    /// Whether `other` is a subset of `self` (false if either is NaI).
    pub fn contains_interval(self, other: Self) -> bool {
        !other.is_nai() && self.lo <= other.lo && other.hi <= self.hi
    }

    /// `a + b` rounded upward: the result is `>=` the exact sum. It is the rounded sum
    /// moved up one ulp, except for the exact cases `0 + b`, `a + 0` and `a + (-a)`
    /// (finite `a`); infinities and NaN propagate (`inf + (-inf)` is NaN).
    pub fn add_up(a: f64, b: f64) -> f64 {
        if a == 0.0 {
            b
        } else if b == 0.0 {
            a
        } else if a == -b && a.is_finite() {
            0.0
        } else {
            (a + b).next_up()
        }
    }

    /// `a + b` rounded downward: the result is `<=` the exact sum (see
    /// [`Interval::add_up`]).
    pub fn add_down(a: f64, b: f64) -> f64 {
        if a == 0.0 {
            b
        } else if b == 0.0 {
            a
        } else if a == -b && a.is_finite() {
            0.0
        } else {
            (a + b).next_down()
        }
    }

    /// `a * b` rounded upward: the result is `>=` the exact product. It is the rounded
    /// product moved up one ulp, except for the exact cases of a factor `0` (the set rule
    /// `0 * inf = 0`) or `±1`; NaN propagates.
    pub fn mul_up(a: f64, b: f64) -> f64 {
        if a.is_nan() || b.is_nan() {
            f64::NAN
        } else if a == 0.0 || b == 0.0 {
            0.0
        } else if a == 1.0 {
            b
        } else if b == 1.0 {
            a
        } else if a == -1.0 {
            -b
        } else if b == -1.0 {
            -a
        } else {
            (a * b).next_up()
        }
    }

    /// `a * b` rounded downward: the result is `<=` the exact product (see
    /// [`Interval::mul_up`]).
    pub fn mul_down(a: f64, b: f64) -> f64 {
        if a.is_nan() || b.is_nan() {
            f64::NAN
        } else if a == 0.0 || b == 0.0 {
            0.0
        } else if a == 1.0 {
            b
        } else if b == 1.0 {
            a
        } else if a == -1.0 {
            -b
        } else if b == -1.0 {
            -a
        } else {
            (a * b).next_down()
        }
    }

    /// `[lo, hi]` of a monotone increasing function from its libm values at the ends,
    /// widened by `ulps` on each side.
    fn increasing(self, f: fn(f64) -> f64, ulps: u32) -> Self {
        if self.is_nai() {
            return NAI;
        }
        Self::new(down_n(f(self.lo), ulps), up_n(f(self.hi), ulps))
    }

    /// The interval with its ends clamped into `[lo, hi]` (a known range of a function).
    fn clamp_to(self, lo: f64, hi: f64) -> Self {
        if self.is_nai() {
            return NAI;
        }
        Self::new(self.lo.max(lo), self.hi.min(hi))
    }

    /// The intersection of two enclosures of the same quantity; `fallback` (itself an
    /// enclosure) if it is empty, which exact arithmetic excludes.
    fn intersect_or(self, fallback: Self) -> Self {
        if self.is_nai() || fallback.is_nai() {
            return NAI;
        }
        let (lo, hi) = (self.lo.max(fallback.lo), self.hi.min(fallback.hi));
        if lo <= hi {
            Self::new(lo, hi)
        } else {
            fallback
        }
    }

    /// `sin` or `cos` from the ends and the possible interior extrema. `phase` shifts
    /// `cos` onto `sin` for locating the extrema: the maxima of `f` are at
    /// `phase_max + 2 k pi`, the minima at `phase_max + pi + 2 k pi`.
    fn trig(self, f: fn(f64) -> f64, phase_max: Interval) -> Self {
        if self.is_nai() {
            return NAI;
        }
        if !self.is_finite() || self.width() >= 6.0 {
            return UNIT;
        }
        let has_max = may_contain_integer((self - phase_max) / TWO_PI_I);
        let has_min = may_contain_integer((self - phase_max - PI_I) / TWO_PI_I);
        let (a, b) = (f(self.lo), f(self.hi));
        let lo = if has_min {
            -1.0
        } else {
            down_n(a.min(b), LIBM_ULPS).max(-1.0)
        };
        let hi = if has_max {
            1.0
        } else {
            up_n(a.max(b), LIBM_ULPS).min(1.0)
        };
        Self::new(lo, hi)
    }
}

/// `Interval op Interval`, `Interval op &Interval`, `&Interval op ...`, `Interval op f64`,
/// `f64 op Interval` and the assignment forms.
macro_rules! impl_binop {
    ($Trait:ident, $method:ident, $AssignTrait:ident, $assign:ident, $func:ident) => {
        impl $Trait for Interval {
            type Output = Interval;
            #[inline]
            fn $method(self, rhs: Interval) -> Interval {
                $func(self, rhs)
            }
        }
        impl $Trait<&Interval> for Interval {
            type Output = Interval;
            #[inline]
            fn $method(self, rhs: &Interval) -> Interval {
                $func(self, *rhs)
            }
        }
        impl $Trait<Interval> for &Interval {
            type Output = Interval;
            #[inline]
            fn $method(self, rhs: Interval) -> Interval {
                $func(*self, rhs)
            }
        }
        impl $Trait<&Interval> for &Interval {
            type Output = Interval;
            #[inline]
            fn $method(self, rhs: &Interval) -> Interval {
                $func(*self, *rhs)
            }
        }
        impl $Trait<f64> for Interval {
            type Output = Interval;
            #[inline]
            fn $method(self, rhs: f64) -> Interval {
                $func(self, Interval::point(rhs))
            }
        }
        impl $Trait<Interval> for f64 {
            type Output = Interval;
            #[inline]
            fn $method(self, rhs: Interval) -> Interval {
                $func(Interval::point(self), rhs)
            }
        }
        impl $Trait<&Interval> for f64 {
            type Output = Interval;
            #[inline]
            fn $method(self, rhs: &Interval) -> Interval {
                $func(Interval::point(self), *rhs)
            }
        }
        impl $AssignTrait for Interval {
            #[inline]
            fn $assign(&mut self, rhs: Interval) {
                *self = $func(*self, rhs);
            }
        }
        impl $AssignTrait<&Interval> for Interval {
            #[inline]
            fn $assign(&mut self, rhs: &Interval) {
                *self = $func(*self, *rhs);
            }
        }
        impl $AssignTrait<f64> for Interval {
            #[inline]
            fn $assign(&mut self, rhs: f64) {
                *self = $func(*self, Interval::point(rhs));
            }
        }
    };
}

impl_binop!(Add, add, AddAssign, add_assign, add_iv);
impl_binop!(Sub, sub, SubAssign, sub_assign, sub_iv);
impl_binop!(Mul, mul, MulAssign, mul_assign, mul_iv);
impl_binop!(Div, div, DivAssign, div_assign, div_iv);
impl_binop!(Rem, rem, RemAssign, rem_assign, rem_iv);

impl Neg for Interval {
    type Output = Interval;
    #[inline]
    fn neg(self) -> Interval {
        if self.is_nai() {
            return NAI;
        }
        Interval::new(-self.hi, -self.lo)
    }
}

impl Neg for &Interval {
    type Output = Interval;
    #[inline]
    fn neg(self) -> Interval {
        -*self
    }
}

impl Zero for Interval {
    fn zero() -> Self {
        Self::ZERO
    }
    fn is_zero(&self) -> bool {
        self.lo == 0.0 && self.hi == 0.0
    }
}

impl One for Interval {
    fn one() -> Self {
        Self::ONE
    }
    fn is_one(&self) -> bool {
        self.lo == 1.0 && self.hi == 1.0
    }
}

/// A rigorous enclosure of `[+-]digits[.digits]` in `radix`, or `None` for any other form.
fn parse_digits(s: &str, radix: u32) -> Option<Interval> {
    let (negative, body) = match s.as_bytes().first() {
        Some(b'-') => (true, &s[1..]),
        Some(b'+') => (false, &s[1..]),
        _ => (false, s),
    };
    let r = f64::from(radix);
    let mut value = Interval::ZERO;
    let mut fraction_digits: i32 = 0;
    let mut seen_point = false;
    let mut seen_digit = false;
    for c in body.chars() {
        if c == '.' && !seen_point {
            seen_point = true;
            continue;
        }
        let d = c.to_digit(radix)?;
        seen_digit = true;
        value = value * r + f64::from(d);
        if seen_point {
            fraction_digits = fraction_digits.saturating_add(1);
        }
    }
    if !seen_digit {
        return None;
    }
    if fraction_digits > 0 {
        value /= Interval::point(r).powi(fraction_digits);
    }
    Some(if negative { -value } else { value })
}

impl Num for Interval {
    type FromStrRadixErr = ParseFloatError;

    /// Parses as `f64` (`num_traits`), then encloses the exact value: in radix 10 the
    /// correctly rounded result widened by 1 ulp each way; in other radices
    /// `[+-]digits[.digits]` is re-evaluated in interval arithmetic ([`Interval::ENTIRE`]
    /// for other accepted forms). `inf` and `nan` give NaI; a radix outside `2..=36` is an
    /// error.
    fn from_str_radix(s: &str, radix: u32) -> Result<Self, ParseFloatError> {
        if !(2..=36).contains(&radix) {
            return Err(ParseFloatError {
                kind: FloatErrorKind::Invalid,
            });
        }
        let v = <f64 as Num>::from_str_radix(s, radix)?;
        if v.is_nan() {
            return Ok(NAI);
        }
        if radix == 10 {
            if v.is_infinite() && !s.bytes().any(|b| b.is_ascii_digit()) {
                return Ok(NAI);
            }
            return Ok(Interval::new(v.next_down(), v.next_up()));
        }
        match parse_digits(s, radix) {
            Some(iv) => Ok(iv),
            None if v.is_infinite() => Ok(NAI),
            None => Ok(Interval::ENTIRE),
        }
    }
}

impl Signed for Interval {
    /// Sharp: `[mig, mag]`.
    fn abs(&self) -> Self {
        if self.is_nai() {
            return NAI;
        }
        Interval::new(self.mig(), self.mag())
    }

    /// `max(self - other, 0)`.
    fn abs_sub(&self, other: &Self) -> Self {
        let d = *self - *other;
        if d.is_nai() {
            return NAI;
        }
        Interval::new(d.lo.max(0.0), d.hi.max(0.0))
    }

    /// The hull of the signs (`sign(0) = 0`) of the points.
    fn signum(&self) -> Self {
        if self.is_nai() {
            return NAI;
        }
        let sign = |x: f64| {
            if x > 0.0 {
                1.0
            } else if x < 0.0 {
                -1.0
            } else {
                0.0
            }
        };
        Interval::new(sign(self.lo), sign(self.hi))
    }

    /// `lo > 0` (certainly positive).
    fn is_positive(&self) -> bool {
        self.lo > 0.0
    }

    /// `hi < 0` (certainly negative).
    fn is_negative(&self) -> bool {
        self.hi < 0.0
    }
}

/// The point `v` if `exact`, else `v` (a rounded conversion) widened by 1 ulp each way.
fn from_converted(v: f64, exact: bool) -> Interval {
    if exact {
        Interval::point(v)
    } else {
        Interval::new(v.next_down(), v.next_up())
    }
}

const EXACT_INT: u64 = 1 << 53;

impl FromPrimitive for Interval {
    fn from_i64(n: i64) -> Option<Self> {
        Some(from_converted(n as f64, n.unsigned_abs() <= EXACT_INT))
    }
    fn from_u64(n: u64) -> Option<Self> {
        Some(from_converted(n as f64, n <= EXACT_INT))
    }
    fn from_i128(n: i128) -> Option<Self> {
        Some(from_converted(
            n as f64,
            n.unsigned_abs() <= u128::from(EXACT_INT),
        ))
    }
    fn from_u128(n: u128) -> Option<Self> {
        Some(from_converted(n as f64, n <= u128::from(EXACT_INT)))
    }
    fn from_f32(n: f32) -> Option<Self> {
        Some(Interval::point(f64::from(n)))
    }
    fn from_f64(n: f64) -> Option<Self> {
        Some(Interval::point(n))
    }
}

impl Inv for Interval {
    type Output = Interval;
    fn inv(self) -> Interval {
        self.recip()
    }
}

impl Sum for Interval {
    fn sum<I: Iterator<Item = Interval>>(iter: I) -> Self {
        iter.fold(Interval::ZERO, |a, b| a + b)
    }
}

impl<'a> Sum<&'a Interval> for Interval {
    fn sum<I: Iterator<Item = &'a Interval>>(iter: I) -> Self {
        iter.fold(Interval::ZERO, |a, b| a + b)
    }
}

impl Product for Interval {
    fn product<I: Iterator<Item = Interval>>(iter: I) -> Self {
        iter.fold(Interval::ONE, |a, b| a * b)
    }
}

impl<'a> Product<&'a Interval> for Interval {
    fn product<I: Iterator<Item = &'a Interval>>(iter: I) -> Self {
        iter.fold(Interval::ONE, |a, b| a * b)
    }
}

/// `[lo, hi]`, each end formatted as an `f64` with the formatter's options (the shortest
/// round-trip form without a precision, so the printed interval is exact).
impl fmt::Display for Interval {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str("[")?;
        fmt::Display::fmt(&self.lo, f)?;
        f.write_str(", ")?;
        fmt::Display::fmt(&self.hi, f)?;
        f.write_str("]")
    }
}

impl From<f64> for Interval {
    /// The point interval ([`Interval::point`]).
    fn from(x: f64) -> Self {
        Interval::point(x)
    }
}

impl PartialOrd for Interval {
    /// Certain order: `Less` iff `self.hi < other.lo`, `Greater` iff `self.lo > other.hi`,
    /// `Equal` iff both are the same point, otherwise (overlap, NaI) `None`.
    fn partial_cmp(&self, other: &Self) -> Option<Ordering> {
        if self.is_nai() || other.is_nai() {
            None
        } else if self.hi < other.lo {
            Some(Ordering::Less)
        } else if self.lo > other.hi {
            Some(Ordering::Greater)
        } else if self.lo == self.hi && other.lo == other.hi && self.lo == other.lo {
            Some(Ordering::Equal)
        } else {
            None
        }
    }
}

impl PartialEq<f64> for Interval {
    /// Whether this is the point interval `[x, x]`.
    fn eq(&self, other: &f64) -> bool {
        self.lo == *other && self.hi == *other
    }
}

impl PartialOrd<f64> for Interval {
    /// The certain order against the point `[x, x]` (a NaN `x` gives `None`).
    fn partial_cmp(&self, other: &f64) -> Option<Ordering> {
        if other.is_nan() {
            return None;
        }
        // An infinite `x` is not a point interval; compare with the plain order of the
        // ends, which is still certain.
        let x = Interval {
            lo: *other,
            hi: *other,
        };
        self.partial_cmp(&x)
    }
}

impl DualStruct for Interval {
    type Real = f64;
    type Inner = Interval;

    /// The **midpoint** [`Interval::mid`]. Code that branches on it is not rigorous.
    fn re(&self) -> f64 {
        self.mid()
    }

    fn from_inner(inner: &Interval) -> Self {
        *inner
    }
}

impl Mappable<Interval> for Interval {
    type Output<O> = O;
    fn map_dual<M: Fn(Interval) -> O, O>(self, f: M) -> O {
        f(self)
    }
}

impl DualNum for Interval {
    type Primitive = f64;
    const NDERIV: usize = 0;
    type InnerDual = Interval;

    fn from_re(re: Interval) -> Self {
        re
    }

    fn scale(self, factor: &Interval) -> Self {
        self * *factor
    }

    fn mul_add(&self, a: Self, b: Self) -> Self {
        *self * a + b
    }

    fn recip(&self) -> Self {
        Interval::ONE / *self
    }

    fn powi(&self, n: i32) -> Self {
        if self.is_nai() {
            return NAI;
        }
        if n == 0 {
            return Interval::ONE;
        }
        let m = n.unsigned_abs();
        let p = if m.is_multiple_of(2) {
            Interval::new(pow_dir(self.mig(), m, false), pow_dir(self.mag(), m, true))
        } else {
            Interval::new(
                odd_pow_dir(self.lo, m, false),
                odd_pow_dir(self.hi, m, true),
            )
        };
        if n < 0 {
            p.recip()
        } else {
            p
        }
    }

    fn powf(&self, n: f64) -> Self {
        if self.is_nai() || n.is_nan() {
            return NAI;
        }
        if n == n.trunc() && n.abs() <= f64::from(i32::MAX) {
            // `n` is an integer in the range of i32: the conversion is exact.
            return self.powi(n as i32);
        }
        if self.lo > 0.0 {
            (self.ln() * n).exp()
        } else {
            NAI
        }
    }

    fn sqrt(&self) -> Self {
        if self.is_nai() || self.lo < 0.0 {
            return NAI;
        }
        let lo = if self.lo == 0.0 {
            0.0
        } else {
            self.lo.sqrt().next_down().max(0.0)
        };
        let hi = if self.hi == 0.0 {
            0.0
        } else {
            self.hi.sqrt().next_up()
        };
        Interval::new(lo, hi)
    }

    fn cbrt(&self) -> Self {
        if self.is_nai() {
            return NAI;
        }
        Interval::new(cbrt_dir(self.lo, false), cbrt_dir(self.hi, true))
    }

    fn exp(&self) -> Self {
        self.increasing(f64::exp, LIBM_ULPS)
            .clamp_to(0.0, f64::INFINITY)
    }

    fn exp2(&self) -> Self {
        self.increasing(f64::exp2, LIBM_ULPS)
            .clamp_to(0.0, f64::INFINITY)
    }

    fn exp_m1(&self) -> Self {
        self.increasing(f64::exp_m1, LIBM_ULPS)
            .clamp_to(-1.0, f64::INFINITY)
    }

    fn ln(&self) -> Self {
        if self.is_nai() || self.lo <= 0.0 {
            return NAI;
        }
        self.increasing(f64::ln, LIBM_ULPS)
    }

    fn log(&self, base: f64) -> Self {
        if !base.is_finite() || base <= 0.0 || base == 1.0 {
            return NAI;
        }
        self.ln() / Interval::point(base).ln()
    }

    fn log2(&self) -> Self {
        self.ln() / LN_2_I
    }

    fn log10(&self) -> Self {
        self.ln() / LN_10_I
    }

    fn ln_1p(&self) -> Self {
        if self.is_nai() || self.lo <= -1.0 {
            return NAI;
        }
        self.increasing(f64::ln_1p, LIBM_ULPS)
    }

    fn sin(&self) -> Self {
        self.trig(f64::sin, HALF_PI_I)
    }

    fn cos(&self) -> Self {
        self.trig(f64::cos, Interval::ZERO)
    }

    fn tan(&self) -> Self {
        if self.is_nai() {
            return NAI;
        }
        if !self.is_finite() || may_contain_integer((*self - HALF_PI_I) / PI_I) {
            return Interval::ENTIRE;
        }
        self.increasing(f64::tan, LIBM_ULPS_OTHER)
    }

    fn sin_cos(&self) -> (Self, Self) {
        (self.sin(), self.cos())
    }

    fn asin(&self) -> Self {
        if self.is_nai() || self.lo < -1.0 || self.hi > 1.0 {
            return NAI;
        }
        self.increasing(f64::asin, LIBM_ULPS_OTHER)
            .clamp_to(-HALF_PI_I.hi, HALF_PI_I.hi)
    }

    fn acos(&self) -> Self {
        if self.is_nai() || self.lo < -1.0 || self.hi > 1.0 {
            return NAI;
        }
        Interval::new(
            down_n(self.hi.acos(), LIBM_ULPS_OTHER).max(0.0),
            up_n(self.lo.acos(), LIBM_ULPS_OTHER).min(PI_I.hi),
        )
    }

    fn atan(&self) -> Self {
        self.increasing(f64::atan, LIBM_ULPS_OTHER)
            .clamp_to(-HALF_PI_I.hi, HALF_PI_I.hi)
    }

    fn atan2(&self, other: Self) -> Self {
        let (y, x) = (*self, other);
        if y.is_nai() || x.is_nai() {
            return NAI;
        }
        let range = Interval::new(-PI_I.hi, PI_I.hi);
        let r = if x.lo > 0.0 {
            (y / x).atan()
        } else if y.lo > 0.0 {
            HALF_PI_I - (x / y).atan()
        } else if y.hi < 0.0 {
            -HALF_PI_I - (x / y).atan()
        } else {
            return range;
        };
        r.intersect_or(range)
    }

    fn sinh(&self) -> Self {
        self.increasing(f64::sinh, LIBM_ULPS_OTHER)
    }

    fn cosh(&self) -> Self {
        if self.is_nai() {
            return NAI;
        }
        Interval::new(
            down_n(self.mig().cosh(), LIBM_ULPS_OTHER).max(1.0),
            up_n(self.mag().cosh(), LIBM_ULPS_OTHER),
        )
    }

    fn tanh(&self) -> Self {
        self.increasing(f64::tanh, LIBM_ULPS_OTHER)
            .clamp_to(-1.0, 1.0)
    }

    fn asinh(&self) -> Self {
        self.increasing(f64::asinh, LIBM_ULPS_OTHER)
    }

    fn acosh(&self) -> Self {
        if self.is_nai() || self.lo < 1.0 {
            return NAI;
        }
        self.increasing(f64::acosh, LIBM_ULPS_OTHER)
            .clamp_to(0.0, f64::INFINITY)
    }

    fn atanh(&self) -> Self {
        if self.is_nai() || self.lo <= -1.0 || self.hi >= 1.0 {
            return NAI;
        }
        self.increasing(f64::atanh, LIBM_ULPS_OTHER)
    }

    fn sph_j0(&self) -> Self {
        if self.is_nai() {
            return NAI;
        }
        if self.contains(0.0) {
            return UNIT;
        }
        (self.sin() / *self).intersect_or(UNIT)
    }

    fn sph_j1(&self) -> Self {
        if self.is_nai() {
            return NAI;
        }
        if self.contains(0.0) {
            return UNIT;
        }
        let x = *self;
        ((x.sin() / x - x.cos()) / x).intersect_or(UNIT)
    }

    fn sph_j2(&self) -> Self {
        if self.is_nai() {
            return NAI;
        }
        if self.contains(0.0) {
            return UNIT;
        }
        let x = *self;
        let num = (3.0 - x.powi(2)) * x.sin() - 3.0 * x * x.cos();
        (num / x.powi(3)).intersect_or(UNIT)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    /// Ends that exercise the exact cases of the directed products (0, +-1), signs, and
    /// ordinary magnitudes.
    fn end() -> impl Strategy<Value = f64> {
        prop_oneof![
            Just(0.0),
            Just(-0.0),
            Just(1.0),
            Just(-1.0),
            Just(0.5),
            -4.0f64..4.0,
            -1e6f64..1e6,
            -1e-6f64..1e-6,
        ]
    }

    fn interval() -> impl Strategy<Value = Interval> {
        (end(), end(), any::<bool>()).prop_map(|(a, b, point)| {
            if point {
                Interval::point(a)
            } else {
                Interval::new(a.min(b), a.max(b))
            }
        })
    }

    proptest! {
        #![proptest_config(ProptestConfig::with_cases(4096))]

        /// The sign-case product has the same ends as the hull of the four corner products.
        #[test]
        fn sign_cases_equal_the_corner_hull(a in interval(), b in interval()) {
            let fast = mul_iv(a, b);
            let corners = mul_corners(a, b);
            prop_assert_eq!(fast.lo.to_bits(), corners.lo.to_bits(), "{} * {}", a, b);
            prop_assert_eq!(fast.hi.to_bits(), corners.hi.to_bits(), "{} * {}", a, b);
        }
    }
}
