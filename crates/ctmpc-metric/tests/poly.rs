//! Monomial bases and polynomial matrices: counts, and first and second partial
//! derivatives against central finite differences.

#![allow(clippy::unwrap_used, clippy::expect_used)]

use ctmpc_metric::{Monomials, PolyMatrix};
use nalgebra::{SMatrix, SVector};
use proptest::prelude::*;

/// The number of monomials of total degree `<= d` in `k` variables is `C(k + d, d)`.
#[test]
fn basis_sizes_are_binomial() {
    fn binom(n: u64, k: u64) -> u64 {
        (1..=k).fold(1, |acc, i| acc * (n + 1 - i) / i)
    }
    for k in 0..4usize {
        for d in 0..6u32 {
            let vars: Vec<usize> = (0..k).collect();
            let b = Monomials::new(4, &vars, d).unwrap();
            assert_eq!(
                b.len() as u64,
                binom(k as u64 + d as u64, d as u64),
                "k {k} d {d}"
            );
            assert_eq!(b.value(0, &[0.3, 0.4, 0.5, 0.6]), 1.0);
        }
    }
    assert!(Monomials::new(2, &[2], 1).is_err());
    assert!(Monomials::new(2, &[0, 0], 1).is_err());
}

fn poly(seed: u64) -> PolyMatrix<3, 3> {
    let basis = Monomials::new(3, &[0, 2], 4).unwrap();
    let mut s = seed;
    let mut next = move || {
        // xorshift: deterministic coefficients in [-1, 1].
        s ^= s << 13;
        s ^= s >> 7;
        s ^= s << 17;
        (s % 2001) as f64 / 1000.0 - 1.0
    };
    let coeffs = (0..basis.len())
        .map(|_| {
            let m = SMatrix::<f64, 3, 3>::from_fn(|_, _| next());
            m + m.transpose()
        })
        .collect();
    PolyMatrix::new(basis, coeffs).unwrap()
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(64))]

    #[test]
    fn partials_match_finite_differences(
        seed in 1u64..1000,
        x0 in -1.5f64..1.5, x1 in -1.5f64..1.5, x2 in -1.5f64..1.5,
    ) {
        let p = poly(seed);
        let x = [x0, x1, x2];
        let h = 1e-5;
        for i in 0..3 {
            let mut xp = x;
            let mut xm = x;
            xp[i] += h;
            xm[i] -= h;
            let fd = (p.eval(&xp) - p.eval(&xm)) / (2.0 * h);
            let an = p.partial(i, &x);
            prop_assert!((fd - an).amax() < 1e-6 * (1.0 + an.amax()), "d/dx{i}: {fd} vs {an}");
            for l in 0..3 {
                let fd2 = (p.partial(l, &xp) - p.partial(l, &xm)) / (2.0 * h);
                let an2 = p.second_partial(i, l, &x);
                prop_assert!(
                    (fd2 - an2).amax() < 1e-6 * (1.0 + an2.amax()),
                    "d2/dx{i}dx{l}: {fd2} vs {an2}"
                );
            }
        }
        // State 1 is not in the basis.
        prop_assert_eq!(p.partial(1, &x), SMatrix::<f64, 3, 3>::zeros());
    }

    /// The batched forms equal the per-partial ones (which the test above checks against
    /// finite differences), including the zero partials of a state outside the basis.
    #[test]
    fn batched_partials_match_single_ones(
        seed in 1u64..1000,
        x0 in -1.5f64..1.5, x1 in -1.5f64..1.5, x2 in -1.5f64..1.5,
        y in proptest::array::uniform3(-2.0f64..2.0),
        z in proptest::array::uniform3(-2.0f64..2.0),
    ) {
        let p = poly(seed);
        let x = [x0, x1, x2];
        let (y, z) = (SVector::<f64, 3>::from(y), SVector::<f64, 3>::from(z));
        let mut cols = [SVector::<f64, 3>::zeros(); 3];
        p.partials_apply(&x, &y, &mut cols);
        let mut form = [0.0; 9];
        p.second_partials_form(&x, &z, &y, 3, &mut form);
        for i in 0..3 {
            let single = p.partial(i, &x) * y;
            prop_assert!((cols[i] - single).amax() <= 1e-12 * (1.0 + single.amax()), "{i}");
            for l in 0..3 {
                let single = z.dot(&(p.second_partial(i, l, &x) * y));
                prop_assert!(
                    (form[i + 3 * l] - single).abs() <= 1e-12 * (1.0 + single.abs()),
                    "({i}, {l}): {} vs {single}", form[i + 3 * l]
                );
            }
        }
        prop_assert_eq!(cols[1], SVector::<f64, 3>::zeros());
        // A short output only receives the states it has room for.
        let mut short = [SVector::<f64, 3>::repeat(9.0); 1];
        p.partials_apply(&x, &y, &mut short);
        prop_assert_eq!(short[0], cols[0]);
    }
}
