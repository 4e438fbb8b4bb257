//! Tests of the rigorous interval scalar [`Interval`]: the basic operations contain the
//! *exact* real result of the point operation (checked with error-free transformations),
//! the elementary functions contain the `f64` evaluations, sharpness and domain cases,
//! the certain order, dual numbers over intervals, and plants evaluated over intervals.

#![allow(clippy::unwrap_used, clippy::expect_used)]
// The reference forms of the operators and the negated comparisons are what is tested.
#![allow(
    clippy::op_ref,
    clippy::nonminimal_bool,
    clippy::neg_cmp_op_on_partial_ord
)]
use ctmpc_model::{Cstr, Interval, LotkaVolterra, Plant, Real};
use nalgebra::{Const, SMatrix, SVector, U1};
use num_dual::{Dual2SVec, DualNum, DualSVec, DualStruct};
use proptest::prelude::*;
use rand_distr::num_traits::{FromPrimitive, Num, One, Signed, Zero};

const INF: f64 = f64::INFINITY;

// ---------------------------------------------------------------------------------------
// Exact containment checks.
// ---------------------------------------------------------------------------------------

/// Whether the exact value `s + delta` lies in `[lo, hi]`, where `s` is the round-to-nearest
/// value of the exact result and `sign` is the sign of `delta` (`-1`, `0`, `1`); `delta` is
/// at most half the gap between `s` and its neighbour on that side.
fn contains_rounded(lo: f64, hi: f64, s: f64, sign: i32) -> bool {
    if s.is_infinite() {
        // The exact finite result overflowed: it exceeds f64::MAX in magnitude.
        return if s > 0.0 { hi == INF } else { lo == -INF };
    }
    let lo_ok = lo < s || (lo == s && sign >= 0);
    let hi_ok = hi > s || (hi == s && sign <= 0);
    lo_ok && hi_ok
}

fn sign_of(x: f64) -> i32 {
    if x > 0.0 {
        1
    } else if x < 0.0 {
        -1
    } else {
        0
    }
}

/// Knuth's two-sum: `a + b = s + e` exactly (no overflow for our magnitudes).
fn two_sum(a: f64, b: f64) -> (f64, f64) {
    let s = a + b;
    let bp = s - a;
    let ap = s - bp;
    (s, (a - ap) + (b - bp))
}

/// Whether `iv` contains the exact `a + b`.
/// The quotient by a divisor containing 0: NaI for the point 0 (undefined), the whole line
/// otherwise.
/// Equal, with NaI equal to NaI.
fn same(a: Interval, b: Interval) -> bool {
    (a.is_nai() && b.is_nai()) || a == b
}

fn divided_by_zero(q: Interval, divisor: Interval) -> bool {
    if divisor.lo() == 0.0 && divisor.hi() == 0.0 {
        q.is_nai()
    } else {
        q == Interval::ENTIRE
    }
}

fn contains_exact_sum(iv: Interval, a: f64, b: f64) -> bool {
    let (s, e) = two_sum(a, b);
    contains_rounded(iv.lo(), iv.hi(), s, sign_of(e))
}

const SCALE: f64 = 4.149_515_568_880_993e180; // 2^600

/// Whether `iv` contains the exact `a * b`. The product error `fma(a, b, -p)` is exact when
/// the product does not underflow, so tiny products are first scaled by powers of two
/// (exactly, together with the ends of `iv`).
fn contains_exact_product(iv: Interval, a: f64, b: f64) -> bool {
    let (mut a, b) = if a.abs() <= b.abs() { (a, b) } else { (b, a) };
    let (mut lo, mut hi) = (iv.lo(), iv.hi());
    for _ in 0..3 {
        if a == 0.0 || (a * b).abs() >= 2f64.powi(-900) {
            break;
        }
        a *= SCALE;
        lo *= SCALE;
        hi *= SCALE;
    }
    let p = a * b;
    let e = a.mul_add(b, -p);
    contains_rounded(lo, hi, p, sign_of(e))
}

/// Whether `iv` contains the exact `a / b` (`b != 0`): with `q = fl(a / b)` the remainder
/// `r = a - q b` is exact by `fma`, and `a / b - q = r / b`.
fn contains_exact_quotient(iv: Interval, a: f64, b: f64) -> bool {
    assert!(b != 0.0);
    let (mut a, mut lo, mut hi) = (a, iv.lo(), iv.hi());
    for _ in 0..3 {
        let q = a / b;
        if a == 0.0 || (a.abs() >= 2f64.powi(-900) && q.abs() >= 2f64.powi(-900)) {
            break;
        }
        a *= SCALE;
        lo *= SCALE;
        hi *= SCALE;
    }
    let q = a / b;
    let r = (-q).mul_add(b, a);
    let sign = if r == 0.0 {
        0
    } else if (r > 0.0) == (b > 0.0) {
        1
    } else {
        -1
    };
    contains_rounded(lo, hi, q, sign)
}

/// Whether `iv` contains the exact `sqrt(a)` (`a >= 0`): with `q = fl(sqrt(a))` the residual
/// `a - q^2` is exact by `fma` (after scaling tiny `a` by an even power of two).
fn contains_exact_sqrt(iv: Interval, a: f64) -> bool {
    let (mut a, mut lo, mut hi) = (a, iv.lo(), iv.hi());
    if a != 0.0 && a < 2f64.powi(-900) {
        a *= 2f64.powi(1000);
        lo *= 2f64.powi(500);
        hi *= 2f64.powi(500);
    }
    let q = a.sqrt();
    let r = (-q).mul_add(q, a);
    contains_rounded(lo, hi, q, sign_of(r))
}

// ---------------------------------------------------------------------------------------
// Generators.
// ---------------------------------------------------------------------------------------

fn signed(v: f64, negative: bool) -> f64 {
    if negative {
        -v
    } else {
        v
    }
}

/// Interval ends: moderate, huge (up to 1e150), tiny, subnormal and zero.
fn end() -> impl Strategy<Value = f64> {
    prop_oneof![
        4 => -10.0f64..10.0,
        2 => (-150.0f64..150.0, any::<bool>()).prop_map(|(e, n)| signed(10f64.powf(e), n)),
        1 => (1u64..(1u64 << 52), any::<bool>()).prop_map(|(b, n)| signed(f64::from_bits(b), n)),
        1 => -1e-300f64..1e-300,
        1 => Just(0.0),
        1 => prop_oneof![Just(1.0), Just(-1.0), Just(2.0), Just(0.5)],
    ]
}

/// Intervals: general, point, and very narrow ones.
fn interval() -> impl Strategy<Value = Interval> {
    prop_oneof![
        4 => (end(), end()).prop_map(|(a, b)| Interval::new(a.min(b), a.max(b))),
        1 => end().prop_map(Interval::point),
        1 => (end(), 0.0f64..1e-12).prop_map(|(m, r)| Interval::from_mid_rad(m, r * m.abs())),
    ]
}

/// A point of `iv` (finite ends): an end with some probability, else an interior point.
fn point_in(iv: Interval, t: f64) -> f64 {
    let (lo, hi) = (iv.lo(), iv.hi());
    if t < 0.1 {
        lo
    } else if t > 0.9 {
        hi
    } else {
        (lo + (t - 0.1) / 0.8 * (hi - lo)).clamp(lo, hi)
    }
}

/// A sub-interval of `[lo, hi]` from two fractions (sometimes a point).
fn sub_interval(lo: f64, hi: f64, s: f64, t: f64) -> Interval {
    let a = lo + s * (hi - lo);
    let b = if t < 0.1 { a } else { lo + t * (hi - lo) };
    Interval::new(a.min(b).clamp(lo, hi), a.max(b).clamp(lo, hi))
}

// ---------------------------------------------------------------------------------------
// 1. The basic operations contain the exact point results.
// ---------------------------------------------------------------------------------------

proptest! {
    #![proptest_config(ProptestConfig::with_cases(512))]

    #[test]
    fn arithmetic_contains_exact_results(
        x in interval(), y in interval(), s in 0.0f64..1.0, t in 0.0f64..1.0,
    ) {
        let (a, b) = (point_in(x, s), point_in(y, t));
        prop_assert!(x.contains(a) && y.contains(b));
        let sum = x + y;
        prop_assert!(contains_exact_sum(sum, a, b), "{x} + {y} = {sum} misses {a} + {b}");
        let diff = x - y;
        prop_assert!(contains_exact_sum(diff, a, -b), "{x} - {y} = {diff} misses {a} - {b}");
        let prod = x * y;
        prop_assert!(contains_exact_product(prod, a, b), "{x} * {y} = {prod} misses {a} * {b}");
        let quot = x / y;
        if y.contains(0.0) {
            prop_assert!(divided_by_zero(quot, y), "{x} / {y} = {quot}");
        } else {
            prop_assert!(contains_exact_quotient(quot, a, b), "{x} / {y} = {quot} misses {a} / {b}");
        }
        // The reference forms and the assignment forms agree with the value forms.
        prop_assert_eq!(x + &y, sum);
        prop_assert_eq!(&x * &y, prod);
        let mut z = x;
        z -= y;
        prop_assert_eq!(z, diff);
        z = x;
        z /= y;
        prop_assert!(same(z, quot));
        // Remainder: encloses Rust's truncated remainder.
        if b != 0.0 && !y.contains(0.0) {
            let r = x % y;
            prop_assert!(r.contains(a % b), "{x} % {y} = {r} misses {a} % {b} = {}", a % b);
        }
    }

    #[test]
    fn operations_with_f64_operands_contain_exact_results(
        x in interval(), b in end(), s in 0.0f64..1.0,
    ) {
        let a = point_in(x, s);
        prop_assert!(contains_exact_sum(x + b, a, b));
        prop_assert!(contains_exact_sum(b + x, b, a));
        prop_assert!(contains_exact_sum(x - b, a, -b));
        prop_assert!(contains_exact_sum(b - x, b, -a));
        prop_assert!(contains_exact_product(x * b, a, b));
        prop_assert!(contains_exact_product(b * x, b, a));
        if b != 0.0 {
            prop_assert!(contains_exact_quotient(x / b, a, b));
        } else {
            prop_assert!((x / b).is_nai(), "{x} / 0 = {}", x / b);
        }
        if x.contains(0.0) {
            prop_assert!(divided_by_zero(b / x, x), "{b} / {x} = {}", b / x);
        } else {
            prop_assert!(contains_exact_quotient(b / x, b, a));
        }
        let mut z = x;
        z *= b;
        prop_assert_eq!(z, x * b);
        z = x;
        z += b;
        prop_assert_eq!(z, x + b);
    }

    #[test]
    fn unary_functions_contain_point_values(
        x in interval(), s in 0.0f64..1.0, n in -4i32..=7,
    ) {
        let a = point_in(x, s);
        // recip: the exact 1 / a.
        let r = x.recip();
        if x.contains(0.0) {
            prop_assert!(divided_by_zero(r, x), "1 / {x} = {r}");
        } else {
            prop_assert!(contains_exact_quotient(r, 1.0, a), "1 / {x} = {r} misses 1 / {a}");
        }
        // powi contains f64::powi (the same binary powering, rounded to nearest).
        let p = x.powi(n);
        if !(a == 0.0 && n < 0) {
            prop_assert!(p.contains(a.powi(n)), "{x}^{n} = {p} misses {}", a.powi(n));
        }
        if n % 2 == 0 && n > 0 {
            prop_assert!(p.lo() >= 0.0);
        }
        // sqrt, exp, ln.
        let q = x.sqrt();
        if x.lo() < 0.0 {
            prop_assert!(q.is_nai());
        } else {
            prop_assert!(contains_exact_sqrt(q, a), "sqrt {x} = {q} misses sqrt {a}");
            prop_assert!(q.lo() >= 0.0);
        }
        let e = x.exp();
        prop_assert!(e.contains(a.exp()), "exp {x} = {e} misses {}", a.exp());
        prop_assert!(e.lo() >= 0.0);
        let l = x.ln();
        if x.lo() <= 0.0 {
            prop_assert!(l.is_nai());
        } else {
            prop_assert!(l.contains(a.ln()), "ln {x} = {l} misses {}", a.ln());
        }
        // abs is sharp and contains |a|.
        let m = x.abs();
        prop_assert!(m.contains(a.abs()));
        prop_assert_eq!(m, Interval::new(x.mig(), x.mag()));
        // Negation is exact.
        prop_assert_eq!(-x, Interval::new(-x.hi(), -x.lo()));
        // mid and rad.
        prop_assert!(x.contains(x.mid()));
        let (mid, rad) = (x.mid(), x.rad());
        prop_assert!(Interval::from_mid_rad(mid, rad).contains_interval(x));
        prop_assert!(x.width() >= x.hi() - x.lo());
    }

    #[test]
    fn elementary_functions_contain_point_values(
        lo in prop_oneof![-30.0f64..30.0, -1.2f64..1.2, -4.0f64..4.0],
        w in prop_oneof![Just(0.0), 0.0f64..1e-6, 0.0f64..0.5, 0.0f64..10.0],
        s in 0.0f64..1.0,
        yl in -5.0f64..5.0, yw in 0.0f64..3.0, sy in 0.0f64..1.0,
    ) {
        let x = Interval::new(lo, lo + w);
        let a = point_in(x, s);
        let within = |iv: Interval, v: f64, name: &str| -> Result<(), TestCaseError> {
            prop_assert!(iv.contains(v), "{name} {x} = {iv} misses {v} at {a}");
            Ok(())
        };
        within(x.sin(), a.sin(), "sin")?;
        within(x.cos(), a.cos(), "cos")?;
        within(x.sin_cos().0, a.sin(), "sin_cos.0")?;
        within(x.sin_cos().1, a.cos(), "sin_cos.1")?;
        within(x.tan(), a.tan(), "tan")?;
        within(x.atan(), a.atan(), "atan")?;
        within(x.sinh(), a.sinh(), "sinh")?;
        within(x.cosh(), a.cosh(), "cosh")?;
        within(x.tanh(), a.tanh(), "tanh")?;
        within(x.asinh(), a.asinh(), "asinh")?;
        within(x.cbrt(), a.cbrt(), "cbrt")?;
        // cbrt is certified: the cube of its lower end is at most x.lo, that of its upper
        // end at least x.hi (cubes enclosed with powi, tested above).
        let c = x.cbrt();
        prop_assert!(Interval::point(c.lo()).powi(3).hi() <= x.lo(), "cbrt {x} = {c}");
        prop_assert!(Interval::point(c.hi()).powi(3).lo() >= x.hi(), "cbrt {x} = {c}");
        prop_assert!(c.width() <= 1e-14 * (1.0 + c.mag()) + 2.0 * w.cbrt(), "cbrt {x} = {c}");
        within(x.exp2(), a.exp2(), "exp2")?;
        within(x.exp_m1(), a.exp_m1(), "exp_m1")?;
        within(x.mul_add(x, x), a * a + a, "mul_add")?;
        if x.lo() > 0.0 {
            within(x.log2(), a.log2(), "log2")?;
            within(x.log10(), a.log10(), "log10")?;
            within(x.log(3.0), a.ln() / 3f64.ln(), "log3")?;
            within(x.powf(0.7), a.powf(0.7), "powf")?;
        } else {
            prop_assert!(x.log2().is_nai() && x.log10().is_nai() && x.powf(0.7).is_nai());
        }
        within(x.powf(3.0), a.powi(3), "powf(3)")?;
        if x.lo() > -1.0 {
            within(x.ln_1p(), a.ln_1p(), "ln_1p")?;
        } else {
            prop_assert!(x.ln_1p().is_nai());
        }
        if x.lo() >= -1.0 && x.hi() <= 1.0 {
            within(x.asin(), a.asin(), "asin")?;
            within(x.acos(), a.acos(), "acos")?;
        } else {
            prop_assert!(x.asin().is_nai() && x.acos().is_nai());
        }
        if x.lo() > -1.0 && x.hi() < 1.0 {
            within(x.atanh(), a.atanh(), "atanh")?;
        } else {
            prop_assert!(x.atanh().is_nai());
        }
        if x.lo() >= 1.0 {
            within(x.acosh(), a.acosh(), "acosh")?;
        } else {
            prop_assert!(x.acosh().is_nai());
        }
        // Spherical Bessel functions: the bound |j_n| <= 1 always; away from 0 the
        // enclosure contains the f64 evaluation of the same closed form.
        for j in [x.sph_j0(), x.sph_j1(), x.sph_j2()] {
            prop_assert!(Interval::new(-1.0, 1.0).contains_interval(j));
        }
        if a.abs() >= 0.5 {
            within(x.sph_j0(), a.sin() / a, "sph_j0")?;
            within(x.sph_j1(), (a.sin() / a - a.cos()) / a, "sph_j1")?;
            let j2 = ((3.0 - a * a) * a.sin() - 3.0 * a * a.cos()) / (a * a * a);
            within(x.sph_j2(), j2, "sph_j2")?;
        }
        // atan2(y, x) against libm's atan2 at the points.
        let y = Interval::new(yl, yl + yw);
        let b = point_in(y, sy);
        let t = y.atan2(x);
        prop_assert!(t.contains(b.atan2(a)), "atan2({y}, {x}) = {t} misses {} at ({b}, {a})", b.atan2(a));
        // Sharpness of sin and cos on narrow intervals (the crude [-1, 1] would fail).
        if w <= 1e-6 {
            prop_assert!(x.sin().width() < 1e-5 && x.cos().width() < 1e-5, "{x}: {} {}", x.sin(), x.cos());
        }
    }
}

// ---------------------------------------------------------------------------------------
// 2. Sharpness, special values, domains, NaI.
// ---------------------------------------------------------------------------------------

fn ulps_away(a: f64, b: f64) -> u64 {
    let key = |x: f64| {
        let bits = x.to_bits() as i64;
        if bits < 0 {
            i64::MIN - bits
        } else {
            bits
        }
    };
    key(a).abs_diff(key(b))
}

#[test]
fn libm_results_are_widened_as_documented() {
    let two_ulps = |v: f64| Interval::new(v.next_down().next_down(), v.next_up().next_up());
    let four_ulps = |v: f64| Interval::new(down4(v), up4(v));
    fn down4(v: f64) -> f64 {
        v.next_down().next_down().next_down().next_down()
    }
    fn up4(v: f64) -> f64 {
        v.next_up().next_up().next_up().next_up()
    }
    let x = Interval::point(0.7);
    assert!(x.exp().contains_interval(two_ulps(0.7f64.exp())));
    assert!(x.ln().contains_interval(two_ulps(0.7f64.ln())));
    assert!(x.exp_m1().contains_interval(two_ulps(0.7f64.exp_m1())));
    assert!(x.ln_1p().contains_interval(two_ulps(0.7f64.ln_1p())));
    assert!(x.sin().contains_interval(two_ulps(0.7f64.sin())));
    assert!(x.cos().contains_interval(two_ulps(0.7f64.cos())));
    assert!(x.tanh().contains_interval(four_ulps(0.7f64.tanh())));
    assert!(x.atan().contains_interval(four_ulps(0.7f64.atan())));
    assert!(x.asinh().contains_interval(four_ulps(0.7f64.asinh())));
    assert!(x.exp().width() < 1e-14 && x.tanh().width() < 1e-14);
    // Ranges are respected.
    assert!(Interval::new(-800.0, 0.0).exp().lo() == 0.0);
    assert!(Interval::new(30.0, 40.0).tanh().hi() == 1.0);
    assert_eq!(Interval::new(-1.0, 7.0).sin(), Interval::new(-1.0, 1.0));
    assert!(Interval::new(0.1, 0.2)
        .sin()
        .contains_interval(Interval::new(0.1f64.sin(), 0.2f64.sin())));
    assert!(
        Interval::new(0.1, 0.2).sin().width() < 0.1f64.sin().mul_add(-1.0, 0.2f64.sin()) + 1e-15
    );
    assert_eq!(Interval::new(1.0, 2.0).tan(), Interval::ENTIRE);
    assert_eq!(Interval::new(-1.0, 1.0).sph_j1(), Interval::new(-1.0, 1.0));
}

#[test]
fn powi_is_sharp() {
    let p = Interval::new(-1.0, 2.0).powi(2);
    assert_eq!(p.lo(), 0.0);
    assert!(p.hi() >= 4.0 && ulps_away(p.hi(), 4.0) <= 4, "{p}");
    let c = Interval::new(-2.0, 1.0).powi(3);
    assert!(c.lo() <= -8.0 && ulps_away(c.lo(), -8.0) <= 4, "{c}");
    assert!(c.hi() >= 1.0 && ulps_away(c.hi(), 1.0) <= 4, "{c}");
    assert_eq!(Interval::new(-3.0, 5.0).powi(0), Interval::ONE);
    let n = Interval::new(2.0, 4.0).powi(-2);
    assert!(n.contains(1.0 / 16.0) && n.contains(0.25) && n.width() < 0.1875 + 1e-15);
    assert_eq!(Interval::new(-1.0, 1.0).powi(-2), Interval::ENTIRE);
    // Naive x * x would give [-2, 4].
    assert!((Interval::new(-1.0, 2.0) * Interval::new(-1.0, 2.0)).lo() < -1.9);
}

#[test]
fn zero_times_entire_and_division_by_zero() {
    assert_eq!(Interval::ZERO * Interval::ENTIRE, Interval::ZERO);
    assert_eq!(Interval::ENTIRE * Interval::ZERO, Interval::ZERO);
    assert_eq!(
        Interval::ZERO + Interval::new(1.0, 2.0),
        Interval::new(1.0, 2.0)
    );
    assert_eq!(Interval::new(1.0, 2.0) * 0.0, Interval::ZERO);
    assert_eq!(
        Interval::new(1.0, 2.0) / Interval::new(-1.0, 1.0),
        Interval::ENTIRE
    );
    assert_eq!(
        Interval::new(1.0, 2.0) / Interval::new(0.0, 1.0),
        Interval::ENTIRE
    );
    // x / 0 is undefined (NaI), so a chain rule through 1/x at 0 cannot give 0 * ENTIRE = 0.
    assert!((Interval::new(1.0, 2.0) / Interval::ZERO).is_nai());
    assert!((Interval::new(1.0, 2.0) / 0.0).is_nai());
    assert!(Interval::ZERO.recip().is_nai());
    assert_eq!(Interval::new(1.0, 2.0) % Interval::ZERO, Interval::ENTIRE);
    assert_eq!(
        Interval::new(0.5, 1.5) % Interval::new(2.0, 3.0),
        Interval::new(0.5, 1.5)
    );
    // Unbounded intervals.
    let half_line = Interval::new(1.0, INF);
    assert_eq!((half_line * Interval::new(2.0, 3.0)).hi(), INF);
    assert!((half_line * Interval::new(2.0, 3.0)).lo() <= 2.0);
    assert_eq!(half_line * Interval::new(-1.0, 1.0), Interval::ENTIRE);
    let q = Interval::new(1.0, 2.0) / half_line;
    assert!(q.lo() <= 0.0 && q.hi() >= 2.0 && q.hi() < 2.0 + 1e-15);
    assert_eq!((half_line - half_line), Interval::ENTIRE);
    assert!((half_line + half_line).contains(2.0) && (half_line + half_line).hi() == INF);
    // Overflow rounds to the largest finite bound, not to +inf as a lower end.
    let big = Interval::point(f64::MAX) * 2.0;
    assert_eq!(big.hi(), INF);
    assert!(big.lo().is_finite() && big.lo() > 1e308);
}

#[test]
fn domains_give_nai() {
    let reach_below = Interval::new(-1e-300, 4.0);
    assert!(reach_below.sqrt().is_nai());
    assert!(reach_below.ln().is_nai());
    assert!(Interval::new(0.0, 4.0).ln().is_nai());
    assert_eq!(Interval::new(0.0, 4.0).sqrt().lo(), 0.0);
    assert!(Interval::new(0.0, 4.0).sqrt().contains(2.0));
    assert!(Interval::new(-1.5, 0.0).asin().is_nai());
    assert!(Interval::new(0.5, 1.0).atanh().is_nai());
    assert!(Interval::new(0.5, 2.0).acosh().is_nai());
    assert!(Interval::new(-1.0, 2.0).ln_1p().is_nai());
    assert!(Interval::new(1.0, 2.0).log(1.0).is_nai());
    assert!(Interval::new(1.0, 2.0).log(-2.0).is_nai());
    assert!(Interval::new(-1.0, 2.0).powf(0.5).is_nai());
    assert!(Interval::new(-1.0, 2.0).powf(2.0).contains(4.0));
}

#[test]
fn nai_propagates() {
    let nai = Interval::nai();
    assert!(nai.is_nai() && !nai.is_finite());
    assert!(Interval::new(2.0, 1.0).is_nai());
    assert!(Interval::new(f64::NAN, 1.0).is_nai());
    assert!(Interval::point(f64::NAN).is_nai());
    assert!(Interval::point(INF).is_nai());
    assert!(Interval::new(INF, INF).is_nai());
    assert!(Interval::from_mid_rad(1.0, -1.0).is_nai());
    assert!(Interval::symmetric(-1.0).is_nai());
    let x = Interval::new(1.0, 2.0);
    let results = [
        nai + x,
        x - nai,
        nai * x,
        Interval::ZERO * nai,
        x / nai,
        nai % x,
        -nai,
        nai + 1.0,
        2.0 * nai,
        nai.recip(),
        nai.powi(0),
        nai.powi(3),
        nai.powf(0.5),
        nai.sqrt(),
        nai.cbrt(),
        nai.exp(),
        nai.ln(),
        nai.log(2.0),
        nai.sin(),
        nai.cos(),
        nai.tan(),
        nai.atan(),
        nai.atan2(x),
        x.atan2(nai),
        nai.sinh(),
        nai.cosh(),
        nai.tanh(),
        nai.asinh(),
        nai.sph_j0(),
        nai.abs(),
        nai.signum(),
        nai.hull(x),
        x.hull(nai),
        nai.mul_add(x, x),
        [x, nai].into_iter().sum(),
        [x, nai].into_iter().product(),
    ];
    for (i, r) in results.iter().enumerate() {
        assert!(r.is_nai(), "result {i} = {r}");
    }
    assert!(nai.mag().is_nan() && nai.mig().is_nan() && nai.width().is_nan());
    assert!(nai.mid().is_nan() && nai.rad().is_nan());
    assert!(!nai.contains(0.0) && !x.contains_interval(nai) && !nai.contains_interval(x));
    assert_ne!(nai, nai);
}

#[test]
fn constructors_and_accessors() {
    let x = Interval::new(-1.0, 3.0);
    assert_eq!((x.lo(), x.hi()), (-1.0, 3.0));
    assert_eq!(x.mid(), 1.0);
    assert!(x.rad() >= 2.0);
    assert_eq!(x.mag(), 3.0);
    assert_eq!(x.mig(), 0.0);
    assert_eq!(Interval::new(-3.0, -2.0).mig(), 2.0);
    assert!(x.width() >= 4.0 && x.width() <= 4f64.next_up());
    assert_eq!(Interval::point(0.1).width(), 0.0);
    assert_eq!(Interval::symmetric(2.0), Interval::new(-2.0, 2.0));
    assert_eq!(Interval::ENTIRE.mid(), 0.0);
    assert_eq!(Interval::ENTIRE.rad(), INF);
    assert_eq!(Interval::new(1.0, INF).mid(), f64::MAX);
    let m = Interval::from_mid_rad(0.1, 0.01);
    assert!(m.lo() <= 0.1 - 0.01 && m.hi() >= 0.1 + 0.01 && m.width() < 0.0201);
    assert_eq!(Interval::from_mid_rad(0.1, 0.0), Interval::point(0.1));
    assert_eq!(
        Interval::new(0.0, 1.0).hull(Interval::new(2.0, 3.0)),
        Interval::new(0.0, 3.0)
    );
    assert!(x.contains_interval(Interval::new(0.0, 1.0)));
    assert!(!x.contains_interval(Interval::new(0.0, 4.0)));
    assert!(Interval::ENTIRE.contains(1e300) && !Interval::ENTIRE.is_finite());
    // Subnormal ends keep the midpoint inside.
    let tiny = f64::from_bits(1);
    assert!(Interval::new(tiny, tiny * 3.0).contains(Interval::new(tiny, tiny * 3.0).mid()));
    assert!(Interval::point(tiny).mid() == tiny);
    // Rounding helpers bracket the exact results.
    assert!(Interval::add_up(0.1, 0.2) > 0.1 + 0.2 && Interval::add_down(0.1, 0.2) < 0.1 + 0.2);
    assert!(contains_exact_sum(
        Interval::new(Interval::add_down(0.1, 0.2), Interval::add_up(0.1, 0.2)),
        0.1,
        0.2
    ));
    assert!(contains_exact_product(
        Interval::new(Interval::mul_down(0.1, 0.3), Interval::mul_up(0.1, 0.3)),
        0.1,
        0.3
    ));
    assert_eq!(Interval::mul_up(0.0, INF), 0.0);
    assert!(Interval::mul_up(f64::NAN, 1.0).is_nan() && Interval::add_down(f64::NAN, 0.0).is_nan());
    assert!(Interval::add_up(INF, -INF).is_nan());
    assert_eq!(Interval::add_up(INF, 1.0), INF);
    assert_eq!(Interval::mul_down(-INF, 2.0), -INF);
}

#[test]
fn num_traits_and_conversions() {
    assert!(Interval::zero().is_zero() && Interval::one().is_one());
    assert!(!Interval::new(0.0, 1.0).is_zero());
    let x = Interval::from_str_radix("0.1", 10).unwrap();
    assert!(x.lo() < 0.1 && x.hi() > 0.1 && ulps_away(x.lo(), x.hi()) == 2);
    let third = Interval::from_str_radix("0.1", 3).unwrap();
    assert!(
        third.contains(1.0 / 3.0) && third.width() < 1e-15,
        "{third}"
    );
    assert!(third.lo() < 1.0 / 3.0 || third.hi() > 1.0 / 3.0);
    assert!(Interval::from_str_radix("-10.1", 2).unwrap().contains(-2.5));
    assert!(Interval::from_str_radix("inf", 10).unwrap().is_nai());
    assert_eq!(Interval::from_str_radix("1e400", 10).unwrap().hi(), INF);
    assert!(Interval::from_str_radix("abc", 10).is_err());
    assert!(Interval::from_str_radix("1", 40).is_err());
    assert!(Interval::from_str_radix("1", 1).is_err());
    assert_eq!(Interval::from_i64(3).unwrap(), Interval::point(3.0));
    let big = Interval::from_i64(i64::MAX).unwrap();
    // Exact value 2^63 - 1, not a float.
    assert!(big.lo() < 2f64.powi(63) && big.hi() >= 2f64.powi(63));
    let big = Interval::from_u64((1 << 53) + 1).unwrap();
    assert!(big.lo() <= 9_007_199_254_740_992.0 && big.hi() >= 9_007_199_254_740_994.0);
    assert_eq!(Interval::from_f64(0.25).unwrap(), Interval::point(0.25));
    assert_eq!(Interval::from_u8(7).unwrap(), Interval::point(7.0));
    assert_eq!(Interval::from(1.5), Interval::point(1.5));
    assert_eq!(format!("{}", Interval::new(1.0, 2.5)), "[1, 2.5]");
    assert_eq!(format!("{:.2}", Interval::new(1.0, 2.5)), "[1.00, 2.50]");
    // Signed.
    assert_eq!(Interval::new(-3.0, 2.0).abs(), Interval::new(0.0, 3.0));
    assert_eq!(Interval::new(-3.0, -2.0).abs(), Interval::new(2.0, 3.0));
    assert_eq!(Interval::new(-3.0, 2.0).signum(), Interval::new(-1.0, 1.0));
    assert_eq!(Interval::new(0.0, 2.0).signum(), Interval::new(0.0, 1.0));
    assert_eq!(Interval::new(2.0, 3.0).signum(), Interval::ONE);
    assert!(Interval::new(1.0, 2.0).is_positive() && !Interval::new(0.0, 2.0).is_positive());
    assert!(Interval::new(-2.0, -1.0).is_negative() && !Interval::new(-2.0, 0.0).is_negative());
    let d = Interval::new(1.0, 3.0).abs_sub(&Interval::new(2.0, 2.0));
    assert!(d.lo() == 0.0 && d.contains(1.0));
    // Sum, Product, Inv.
    let v = [
        Interval::point(1.0),
        Interval::point(2.0),
        Interval::point(3.0),
    ];
    assert!(v.iter().sum::<Interval>().contains(6.0));
    assert!(v.into_iter().product::<Interval>().contains(6.0));
    assert!(rand_distr::num_traits::Inv::inv(Interval::point(4.0)).contains(0.25));
    // DualStruct and Mappable.
    let x = Interval::new(1.0, 3.0);
    assert_eq!(x.re(), 2.0);
    assert_eq!(<Interval as DualStruct>::from_inner(&x), x);
    assert_eq!(num_dual::Mappable::map_dual(x, |y: Interval| y.hi()), 3.0);
    assert_eq!(<Interval as DualNum>::from_re(x), x);
    let scaled = x.scale(&Interval::point(2.0));
    assert!(scaled.contains_interval(Interval::new(2.0, 6.0)) && scaled.width() < 4.0 + 1e-14);
    assert_eq!(<Interval as DualNum>::NDERIV, 0);
}

// ---------------------------------------------------------------------------------------
// 3. Certain order.
// ---------------------------------------------------------------------------------------

#[test]
fn partial_order_is_certain() {
    use std::cmp::Ordering;
    let a = Interval::new(1.0, 2.0);
    let b = Interval::new(3.0, 4.0);
    let c = Interval::new(1.5, 3.5);
    assert_eq!(a.partial_cmp(&b), Some(Ordering::Less));
    assert_eq!(b.partial_cmp(&a), Some(Ordering::Greater));
    assert_eq!(a.partial_cmp(&c), None);
    assert_eq!(c.partial_cmp(&b), None);
    assert_eq!(a.partial_cmp(&Interval::new(2.0, 3.0)), None); // touching
    assert_eq!(a.partial_cmp(&a), None); // not a point
    assert_eq!(
        Interval::point(2.0).partial_cmp(&Interval::point(2.0)),
        Some(Ordering::Equal)
    );
    assert!(a < b && b > a && !(a < c) && !(a > c) && !(a <= c) && !(c >= a));
    assert_eq!(a.partial_cmp(&Interval::nai()), None);
    assert_eq!(a.partial_cmp(&2.5), Some(Ordering::Less));
    assert_eq!(a.partial_cmp(&0.5), Some(Ordering::Greater));
    assert_eq!(a.partial_cmp(&1.5), None);
    assert_eq!(a.partial_cmp(&f64::NAN), None);
    assert!(a < 2.5 && a > 0.5 && !(a < 1.5) && !(a > 1.5));
    assert!(Interval::point(2.0) == 2.0 && a != 1.0);
}

// ---------------------------------------------------------------------------------------
// 4. Dual numbers over intervals.
// ---------------------------------------------------------------------------------------

/// `x^3 exp(-1/x) + sqrt(x)`.
fn f<T: Real>(x: T) -> T {
    x.powi(3) * (-x.recip()).exp() + x.sqrt()
}

/// A separable use of `f` and a coupled 2-variable function.
fn f_sep<T: Real>(v: &SVector<T, 2>) -> T {
    f(v[0]) + f(v[1])
}

fn g<T: Real>(v: &SVector<T, 2>) -> T {
    // Over duals `y * y` is not sharp (dependency), so the arguments of `ln` and `/` keep a
    // margin from their singularities on every sub-box.
    f(v[0]) * v[1] + (v[1].exp() + 1.0).ln() * v[0].sin() - v[0] / (v[1] * v[1] + 5.0)
}

fn box2() -> impl Strategy<Value = ([f64; 4], [f64; 2])> {
    (
        prop::array::uniform4(0.0f64..1.0),
        prop::array::uniform2(0.0f64..1.0),
    )
}

/// Value, gradient and Hessian over a cell must enclose those at a point of it.
fn check_enclosure_2(
    cell: &SVector<Interval, 2>,
    point: &SVector<f64, 2>,
    iv: (Interval, SVector<Interval, 2>, SMatrix<Interval, 2, 2>),
    pt: (f64, SVector<f64, 2>, SMatrix<f64, 2, 2>),
) -> Result<(), TestCaseError> {
    prop_assert!(
        iv.0.contains(pt.0),
        "value {} misses {} on {cell:?} at {point:?}",
        iv.0,
        pt.0
    );
    for i in 0..2 {
        prop_assert!(
            iv.1[i].contains(pt.1[i]),
            "gradient[{i}] {} misses {}",
            iv.1[i],
            pt.1[i]
        );
        for j in 0..2 {
            prop_assert!(
                iv.2[(i, j)].contains(pt.2[(i, j)]),
                "hessian[{i},{j}] {} misses {} on {cell:?} at {point:?}",
                iv.2[(i, j)],
                pt.2[(i, j)]
            );
        }
    }
    Ok(())
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(256))]

    #[test]
    fn duals_over_intervals_enclose_derivatives((fr, t) in box2()) {
        // f needs x > 0; g has y in [-2, 2].
        let cell = SVector::<Interval, 2>::new(
            sub_interval(0.05, 4.0, fr[0], fr[1]),
            sub_interval(0.05, 4.0, fr[2], fr[3]),
        );
        let point = SVector::<f64, 2>::new(point_in(cell[0], t[0]), point_in(cell[1], t[1]));
        // First order with DualSVec<Interval, 2> (num_dual::gradient) ...
        let (v, gr) = num_dual::gradient(|x| f_sep(&x), &cell);
        let (vp, grp) = num_dual::gradient(|x| f_sep(&x), &point);
        prop_assert!(v.contains(vp) && gr[0].contains(grp[0]) && gr[1].contains(grp[1]),
            "{v} {gr:?} vs {vp} {grp:?}");
        // ... and second order with Dual2SVec<Interval, 2> (num_dual::hessian).
        let iv = num_dual::hessian(|x| f_sep(&x), &cell);
        let pt = num_dual::hessian(|x| f_sep(&x), &point);
        check_enclosure_2(&cell, &point, iv, pt)?;
        // The exact derivative of f: 3x^2 e^{-1/x} + x e^{-1/x} + 1/(2 sqrt x).
        let x0 = point[0];
        let exact = 3.0 * x0 * x0 * (-1.0 / x0).exp() + x0 * (-1.0 / x0).exp() + 0.5 / x0.sqrt();
        prop_assert!((grp[0] - exact).abs() <= 1e-12 * exact.abs().max(1.0));

        let cell_g = SVector::<Interval, 2>::new(
            sub_interval(0.05, 4.0, fr[0], fr[1]),
            sub_interval(-2.0, 2.0, fr[2], fr[3]),
        );
        let point_g = SVector::<f64, 2>::new(point_in(cell_g[0], t[0]), point_in(cell_g[1], t[1]));
        let iv = num_dual::hessian(|x| g(&x), &cell_g);
        let pt = num_dual::hessian(|x| g(&x), &point_g);
        check_enclosure_2(&cell_g, &point_g, iv, pt)?;
        let (v, gr) = num_dual::gradient(|x| g(&x), &cell_g);
        let (vp, grp) = num_dual::gradient(|x| g(&x), &point_g);
        prop_assert!(v.contains(vp) && gr[0].contains(grp[0]) && gr[1].contains(grp[1]));
        // On a point cell the enclosures are tight.
        let tight = num_dual::hessian(|x| g(&x), &point_g.map(Interval::point));
        prop_assert!(tight.0.width() <= 1e-12 * (1.0 + tight.0.mag()), "{}", tight.0);
        for k in 0..4 {
            prop_assert!(tight.2[k].width() <= 1e-10 * (1.0 + tight.2[k].mag()), "{}", tight.2[k]);
        }
    }

    #[test]
    fn nested_duals_enclose_third_derivatives((fr, t) in box2()) {
        let cell = SVector::<Interval, 2>::new(
            sub_interval(-2.0, 2.0, fr[0], fr[1]),
            sub_interval(-2.0, 2.0, fr[2], fr[3]),
        );
        let point = SVector::<f64, 2>::new(point_in(cell[0], t[0]), point_in(cell[1], t[1]));
        let third_iv = third_derivatives(&cell);
        let third_pt = third_derivatives(&point);
        let (x, y) = (point[0], point[1]);
        // d^3 p / dx_i dx_j dx_k for p = x^3 y^2 + 2 x y^3 - 3 x^2 + y.
        let exact = |i: usize, j: usize, k: usize| match i + j + k {
            0 => 6.0 * y * y,
            1 => 12.0 * x * y,
            2 => 6.0 * x * x + 12.0 * y,
            _ => 12.0 * x,
        };
        for i in 0..2 {
            for j in 0..2 {
                for k in 0..2 {
                    let (e, p, iv) = (exact(i, j, k), third_pt[i][(j, k)], third_iv[i][(j, k)]);
                    prop_assert!((p - e).abs() <= 1e-12 * (1.0 + e.abs()), "{p} vs {e}");
                    prop_assert!(iv.contains(p), "[{i}{j}{k}] {iv} misses {p} on {cell:?}");
                }
            }
        }
    }
}

fn poly<T: Real>(x: T, y: T) -> T {
    x.powi(3) * y.powi(2) + x * y.powi(3) * 2.0 - x * x * 3.0 + y
}

/// All third derivatives of `poly` with `DualSVec<Dual2SVec<T, 2>, 2>`: entry `[i][(j, k)]`.
fn third_derivatives<T: Real>(v: &SVector<T, 2>) -> [SMatrix<T, 2, 2>; 2] {
    type Inner<T> = Dual2SVec<T, 2>;
    type Outer<T> = DualSVec<Inner<T>, 2>;
    let var = |i: usize| {
        let inner = Inner::<T>::from_re(v[i]).derivative(i);
        Outer::<T>::from_re(inner).derivative(i)
    };
    let out = poly(var(0), var(1));
    let eps = out.eps.unwrap_generic(Const::<2>, U1);
    [
        eps[0].v2.unwrap_generic(Const::<2>, Const::<2>),
        eps[1].v2.unwrap_generic(Const::<2>, Const::<2>),
    ]
}

#[test]
fn dual_types_over_intervals_compile_and_work() {
    // SVector<Interval, 2> arithmetic.
    let v = SVector::<Interval, 2>::new(Interval::new(1.0, 2.0), Interval::new(-1.0, 1.0));
    let w = v + v * Interval::point(2.0);
    assert!(w[0].contains(4.5) && v.dot(&v).contains(3.0));
    // DualSVec<Interval, 3>: derivative(i), arithmetic, exp, sqrt, powi.
    type D3 = DualSVec<Interval, 3>;
    let cell = [
        Interval::new(1.0, 1.5),
        Interval::new(0.5, 0.75),
        Interval::new(2.0, 2.25),
    ];
    let point = [1.25, 0.6, 2.1];
    let h = |x: D3, y: D3, z: D3| (x * y).exp() + x.sqrt() * z.powi(3) - y / z;
    let hp =
        |x: num_dual::DualSVec64<3>, y: num_dual::DualSVec64<3>, z: num_dual::DualSVec64<3>| {
            (x * y).exp() + x.sqrt() * z.powi(3) - y / z
        };
    let r = h(
        D3::from_re(cell[0]).derivative(0),
        D3::from_re(cell[1]).derivative(1),
        D3::from_re(cell[2]).derivative(2),
    );
    let rp = hp(
        num_dual::DualSVec64::<3>::from_re(point[0]).derivative(0),
        num_dual::DualSVec64::<3>::from_re(point[1]).derivative(1),
        num_dual::DualSVec64::<3>::from_re(point[2]).derivative(2),
    );
    assert!(r.re.contains(rp.re));
    let (e, ep) = (
        r.eps.unwrap_generic(Const::<3>, U1),
        rp.eps.unwrap_generic(Const::<3>, U1),
    );
    for i in 0..3 {
        assert!(e[i].contains(ep[i]), "{} misses {}", e[i], ep[i]);
    }
    // Dual2SVec<Interval, 2> directly.
    type H2 = Dual2SVec<Interval, 2>;
    let x = H2::from_re(Interval::new(0.5, 1.0)).derivative(0);
    let y = H2::from_re(Interval::new(0.5, 1.0)).derivative(1);
    let z = (x * y).sin() + x.powi(2) * y;
    let hess = z.v2.unwrap_generic(Const::<2>, Const::<2>);
    // d2/dx2 = -y^2 sin(xy) + 2y, at (0.75, 0.75).
    let (a, b) = (0.75f64, 0.75f64);
    assert!(hess[(0, 0)].contains(-b * b * (a * b).sin() + 2.0 * b));
    // Nested type compiles and gives a degree-3 derivative.
    let third = third_derivatives(&SVector::<Interval, 2>::new(
        Interval::point(1.0),
        Interval::point(1.0),
    ));
    assert!(third[0][(0, 1)].contains(12.0));
}

// ---------------------------------------------------------------------------------------
// 5. Plants over intervals.
// ---------------------------------------------------------------------------------------

/// The Jacobian of one step in `x` over a cell, with `DualSVec<Interval, 2>`.
fn interval_jacobian<Pl: Plant<2, 1, 1>>(
    plant: &Pl,
    cell: &SVector<Interval, 2>,
    u: &SVector<f64, 1>,
    nu: &SVector<f64, 1>,
) -> SMatrix<Interval, 2, 2> {
    let xd: SVector<DualSVec<Interval, 2>, 2> =
        SVector::from_fn(|i, _| DualSVec::<Interval, 2>::from_re(cell[i]).derivative(i));
    let out = plant.step_generic(&xd, u, nu);
    let mut jac = SMatrix::<Interval, 2, 2>::zeros();
    for r in 0..2 {
        let row = out[r].eps.unwrap_generic(Const::<2>, U1);
        for c in 0..2 {
            jac[(r, c)] = row[c];
        }
    }
    jac
}

fn check_plant<Pl: Plant<2, 1, 1>>(
    plant: &Pl,
    fr: [f64; 4],
    t: [f64; 4],
) -> Result<(), TestCaseError> {
    let (sb, ub, vb) = (plant.state_box(), plant.input_box(), plant.exogenous_box());
    let cell = SVector::<Interval, 2>::new(
        sub_interval(sb.lo()[0], sb.hi()[0], fr[0], fr[1]),
        sub_interval(sb.lo()[1], sb.hi()[1], fr[2], fr[3]),
    );
    let x = SVector::<f64, 2>::new(point_in(cell[0], t[0]), point_in(cell[1], t[1]));
    let u = SVector::<f64, 1>::new(ub.lo()[0] + t[2] * (ub.hi()[0] - ub.lo()[0]));
    let nu = SVector::<f64, 1>::new(vb.lo()[0] + t[3] * (vb.hi()[0] - vb.lo()[0]));
    let (fi, fp) = (plant.drift(&cell), plant.drift(&x));
    let (bi, bp) = (plant.input_matrix(&cell), plant.input_matrix(&x));
    let (ei, ep) = (plant.exogenous_matrix(&cell), plant.exogenous_matrix(&x));
    let (si, sp) = (
        plant.step_generic(&cell, &u, &nu),
        plant.step_unchecked(&x, &u, &nu),
    );
    let ai = interval_jacobian(plant, &cell, &u, &nu);
    let ap = plant.jacobians(&x, &u, &nu).a;
    for i in 0..2 {
        prop_assert!(
            fi[i].contains(fp[i]),
            "{} drift[{i}] {} misses {}",
            plant.name(),
            fi[i],
            fp[i]
        );
        prop_assert!(bi[i].contains(bp[i]), "B_u[{i}] {} misses {}", bi[i], bp[i]);
        prop_assert!(
            ei[i].contains(ep[i]),
            "B_nu[{i}] {} misses {}",
            ei[i],
            ep[i]
        );
        prop_assert!(
            si[i].contains(sp[i]),
            "step[{i}] {} misses {}",
            si[i],
            sp[i]
        );
        for j in 0..2 {
            prop_assert!(
                ai[(i, j)].contains(ap[(i, j)]),
                "{} A[{i},{j}] {} misses {} on {cell:?} at {x:?}",
                plant.name(),
                ai[(i, j)],
                ap[(i, j)]
            );
        }
    }
    // On a point cell the enclosures are tight (a crude result such as ENTIRE would fail).
    let pc = x.map(Interval::point);
    let (fpc, apc) = (plant.drift(&pc), interval_jacobian(plant, &pc, &u, &nu));
    for i in 0..2 {
        prop_assert!(fpc[i].width() <= 1e-12 * (1.0 + fpc[i].mag()), "{}", fpc[i]);
        for j in 0..2 {
            prop_assert!(
                apc[(i, j)].width() <= 1e-12 * (1.0 + apc[(i, j)].mag()),
                "{}",
                apc[(i, j)]
            );
        }
    }
    Ok(())
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(256))]

    #[test]
    fn lotka_volterra_over_intervals(
        fr in prop::array::uniform4(0.0f64..1.0), t in prop::array::uniform4(0.0f64..1.0),
    ) {
        check_plant(&LotkaVolterra::default(), fr, t)?;
    }

    #[test]
    fn cstr_over_intervals(
        fr in prop::array::uniform4(0.0f64..1.0), t in prop::array::uniform4(0.0f64..1.0),
    ) {
        check_plant(&Cstr::default(), fr, t)?;
    }
}

#[test]
fn plant_enclosure_on_the_whole_box_is_finite() {
    let lv = LotkaVolterra::default();
    let sb = lv.state_box();
    let cell = SVector::<Interval, 2>::new(
        Interval::new(sb.lo()[0], sb.hi()[0]),
        Interval::new(sb.lo()[1], sb.hi()[1]),
    );
    let a = interval_jacobian(&lv, &cell, &SVector::zeros(), &SVector::zeros());
    // A = [[1 + ta + tb - ta x2, -ta x1], [ta x2, 1 - ta + tb + ta x1]], ta = 0.1.
    assert!(
        a.iter().all(|e| e.is_finite() && e.width() <= 0.2 + 1e-12),
        "{a}"
    );
    assert!(a[(0, 1)].contains(-0.2) && a[(0, 1)].contains(-0.01));
    let cstr = Cstr::default();
    let sb = cstr.state_box();
    let cell = SVector::<Interval, 2>::new(
        Interval::new(sb.lo()[0], sb.hi()[0]),
        Interval::new(sb.lo()[1], sb.hi()[1]),
    );
    let f = cstr.drift(&cell);
    assert!(f.iter().all(|e| e.is_finite()), "{f}");
}
