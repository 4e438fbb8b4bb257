//! BLAS routines against naive triple-loop references, on random shapes (0 and 1 included),
//! padded leading dimensions (padding must stay untouched and is never read), every flag in
//! both cases, and alpha/beta values including beta = 0 with a NaN-filled output.
// These call the pure-Rust symbols directly; with `system-openblas` the crate exports none.
#![cfg(not(feature = "system-openblas"))]

mod common;

use common::{ch, close, Padded, Rng, SENTINEL, SENTINEL32};
use ctmpc_lapack::{
    dgemm_, dgemv_, dsymv_, dsyr2k_, dsyrk_, sgemm_, sgemv_, ssymv_, ssyr2k_, ssyrk_,
    take_last_error, FfiError,
};
use proptest::prelude::*;

const ALPHAS: [f64; 4] = [0.0, 1.0, -0.7, 2.5];
const BETAS: [f64; 4] = [0.0, 1.0, -1.3, 0.5];
const TRANS: [u8; 3] = [b'N', b'T', b'C'];

/// `op(X)(i, j)` for `X` stored untransposed (`t = false`) or transposed.
fn op(x: &Padded, t: bool, i: usize, j: usize) -> f64 {
    if t {
        x.at(j, i)
    } else {
        x.at(i, j)
    }
}

/// Matrix `C` for an update with `beta`: NaN where it must not be read (`beta = 0`).
fn output(rng: &mut Rng, rows: usize, cols: usize, pad: usize, beta: f64) -> Padded {
    if beta == 0.0 {
        Padded::filled(rows, cols, pad, f64::NAN)
    } else {
        Padded::random(rng, rows, cols, pad)
    }
}

fn in_tri(upper: bool, i: usize, j: usize) -> bool {
    if upper {
        i <= j
    } else {
        i >= j
    }
}

/// Strided vector: logical element `i` lives at `idx(len, inc, i)`; gaps hold the sentinel.
fn idx(len: usize, inc: i32, i: usize) -> usize {
    if inc > 0 {
        i * inc as usize
    } else {
        (len - 1 - i) * inc.unsigned_abs() as usize
    }
}

fn strided(rng: &mut Rng, len: usize, inc: i32, nan: bool) -> Vec<f64> {
    let mut v = vec![
        SENTINEL;
        if len == 0 {
            1
        } else {
            1 + (len - 1) * inc.unsigned_abs() as usize
        }
    ];
    for i in 0..len {
        v[idx(len, inc, i)] = if nan { f64::NAN } else { rng.uniform() };
    }
    v
}

fn gaps_intact(v: &[f64], len: usize, inc: i32) -> bool {
    let used: Vec<usize> = (0..len).map(|i| idx(len, inc, i)).collect();
    v.iter()
        .enumerate()
        .all(|(p, x)| used.contains(&p) || x.to_bits() == SENTINEL.to_bits())
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(300))]

    #[test]
    fn gemm_matches_reference(
        seed: u64, m in 0usize..7, n in 0usize..7, k in 0usize..7,
        ta in 0usize..3, tb in 0usize..3, lower: bool,
        pa in 0usize..3, pb in 0usize..3, pc in 0usize..3, ai in 0usize..4, bi in 0usize..4,
    ) {
        let mut rng = Rng::new(seed);
        let (alpha, beta) = (ALPHAS[ai], BETAS[bi]);
        let (tra, trb) = (ta != 0, tb != 0);
        let (ar, ac) = if tra { (k, m) } else { (m, k) };
        let (br, bc) = if trb { (n, k) } else { (k, n) };
        let mut a = Padded::random(&mut rng, ar, ac, pa);
        if alpha == 0.0 {
            a = Padded::filled(ar, ac, pa, f64::NAN); // alpha = 0: A must not be read
        }
        let b = Padded::random(&mut rng, br, bc, pb);
        let mut c = output(&mut rng, m, n, pc, beta);
        let c0 = c.clone();
        let (mi, ni, ki) = (m as i32, n as i32, k as i32);
        unsafe {
            dgemm_(&ch(TRANS[ta], lower), &ch(TRANS[tb], !lower), &mi, &ni, &ki, &alpha, a.data.as_ptr(),
                &a.ld_i32(), b.data.as_ptr(), &b.ld_i32(), &beta, c.data.as_mut_ptr(), &c.ld_i32());
        }
        prop_assert_eq!(take_last_error(), None);
        prop_assert!(c.padding_intact());
        for i in 0..m {
            for j in 0..n {
                let (mut e, mut s) = (0.0, 0.0);
                if alpha != 0.0 {
                    for l in 0..k {
                        e += op(&a, tra, i, l) * op(&b, trb, l, j);
                        s += (op(&a, tra, i, l) * op(&b, trb, l, j)).abs();
                    }
                }
                let (e, s) = if beta == 0.0 {
                    (alpha * e, alpha.abs() * s)
                } else {
                    (alpha * e + beta * c0.at(i, j), alpha.abs() * s + (beta * c0.at(i, j)).abs())
                };
                prop_assert!(close(c.at(i, j), e, 1e-14, s), "C({},{}) = {} vs {}", i, j, c.at(i, j), e);
            }
        }
    }

    #[test]
    fn syrk_and_syr2k_match_reference(
        seed: u64, n in 0usize..7, k in 0usize..7, t in 0usize..3, upper: bool, lower_case: bool,
        pa in 0usize..3, pc in 0usize..3, ai in 0usize..4, bi in 0usize..4, two: bool,
    ) {
        let mut rng = Rng::new(seed);
        let (alpha, beta) = (ALPHAS[ai], BETAS[bi]);
        let tr = t != 0;
        let (ar, ac) = if tr { (k, n) } else { (n, k) };
        let a = Padded::random(&mut rng, ar, ac, pa);
        let b = Padded::random(&mut rng, ar, ac, pa + 1);
        // Referenced triangle: random (or NaN when beta = 0); other triangle: sentinel.
        let mut c = output(&mut rng, n, n, pc, beta);
        for j in 0..n {
            for i in 0..n {
                if !in_tri(upper, i, j) {
                    c.set(i, j, SENTINEL);
                }
            }
        }
        let c0 = c.clone();
        let (ni, ki) = (n as i32, k as i32);
        let u = ch(if upper { b'U' } else { b'L' }, lower_case);
        let tc = ch(TRANS[t], lower_case);
        unsafe {
            if two {
                dsyr2k_(&u, &tc, &ni, &ki, &alpha, a.data.as_ptr(), &a.ld_i32(), b.data.as_ptr(), &b.ld_i32(),
                    &beta, c.data.as_mut_ptr(), &c.ld_i32());
            } else {
                dsyrk_(&u, &tc, &ni, &ki, &alpha, a.data.as_ptr(), &a.ld_i32(), &beta, c.data.as_mut_ptr(),
                    &c.ld_i32());
            }
        }
        prop_assert_eq!(take_last_error(), None);
        prop_assert!(c.padding_intact());
        // op(A) is n x k: A for 'N', A^T for 'T'/'C'.
        let opa = |x: &Padded, i: usize, l: usize| if tr { x.at(l, i) } else { x.at(i, l) };
        for j in 0..n {
            for i in 0..n {
                if !in_tri(upper, i, j) {
                    prop_assert_eq!(c.at(i, j).to_bits(), SENTINEL.to_bits(), "other triangle touched");
                    continue;
                }
                let (mut e, mut s) = (0.0, 0.0);
                for l in 0..k {
                    // The error scale sums the magnitudes of the individual products: the two
                    // products of syr2k can cancel each other (a seed failed with the scale
                    // taken from their sum).
                    let (p, mag) = if two {
                        let (p1, p2) = (opa(&a, i, l) * opa(&b, j, l), opa(&b, i, l) * opa(&a, j, l));
                        (p1 + p2, p1.abs() + p2.abs())
                    } else {
                        let p = opa(&a, i, l) * opa(&a, j, l);
                        (p, p.abs())
                    };
                    e += p;
                    s += mag;
                }
                let (mut e, mut s) = (alpha * e, alpha.abs() * s);
                if beta != 0.0 {
                    e += beta * c0.at(i, j);
                    s += (beta * c0.at(i, j)).abs();
                }
                prop_assert!(close(c.at(i, j), e, 1e-14, s), "C({},{}) = {} vs {}", i, j, c.at(i, j), e);
            }
        }
    }

    #[test]
    fn gemv_and_symv_match_reference(
        seed: u64, m in 0usize..7, n in 0usize..7, t in 0usize..3, sym: bool, upper: bool,
        lower_case: bool, pa in 0usize..3, incx in prop::sample::select(vec![-3, -1, 1, 2]),
        incy in prop::sample::select(vec![-2, -1, 1, 3]), ai in 0usize..4, bi in 0usize..4,
    ) {
        let mut rng = Rng::new(seed);
        let (alpha, beta) = (ALPHAS[ai], BETAS[bi]);
        let m = if sym { n } else { m };
        let mut a = Padded::random(&mut rng, m, n, pa);
        if sym {
            // Only the `uplo` triangle is meaningful; the other one holds NaN sentinels.
            for j in 0..n {
                for i in 0..n {
                    if !in_tri(upper, i, j) {
                        a.set(i, j, SENTINEL);
                    }
                }
            }
        }
        let tr = !sym && t != 0;
        let (lx, ly) = if tr { (m, n) } else { (n, m) };
        let x = strided(&mut rng, lx, incx, false);
        let mut y = strided(&mut rng, ly, incy, beta == 0.0);
        let y0 = y.clone();
        let (mi, ni) = (m as i32, n as i32);
        unsafe {
            if sym {
                let u = ch(if upper { b'U' } else { b'L' }, lower_case);
                dsymv_(&u, &ni, &alpha, a.data.as_ptr(), &a.ld_i32(), x.as_ptr(), &incx, &beta, y.as_mut_ptr(), &incy);
            } else {
                dgemv_(&ch(TRANS[t], lower_case), &mi, &ni, &alpha, a.data.as_ptr(), &a.ld_i32(), x.as_ptr(), &incx,
                    &beta, y.as_mut_ptr(), &incy);
            }
        }
        prop_assert_eq!(take_last_error(), None);
        prop_assert!(gaps_intact(&y, ly, incy));
        let aij = |i: usize, j: usize| {
            if sym {
                if in_tri(upper, i, j) { a.at(i, j) } else { a.at(j, i) }
            } else if tr {
                a.at(j, i)
            } else {
                a.at(i, j)
            }
        };
        if m == 0 || n == 0 {
            prop_assert_eq!(y.iter().map(|v| v.to_bits()).collect::<Vec<_>>(), y0.iter().map(|v| v.to_bits()).collect::<Vec<_>>());
        }
        for i in 0..ly {
            if m == 0 || n == 0 {
                break;
            }
            let (mut e, mut s) = (0.0, 0.0);
            for l in 0..lx {
                let p = aij(i, l) * x[idx(lx, incx, l)];
                e += p;
                s += p.abs();
            }
            let (mut e, mut s) = (alpha * e, alpha.abs() * s);
            if beta != 0.0 {
                e += beta * y0[idx(ly, incy, i)];
                s += (beta * y0[idx(ly, incy, i)]).abs();
            }
            let got = y[idx(ly, incy, i)];
            prop_assert!(close(got, e, 1e-14, s), "y[{}] = {} vs {}", i, got, e);
        }
    }

    #[test]
    fn single_precision_twins_match(seed: u64, n in 0usize..6, k in 0usize..6, ai in 1usize..4, bi in 0usize..4) {
        // f32 twins on the same data as f64 references, dense storage (ld = rows).
        let mut rng = Rng::new(seed);
        let (alpha, beta) = (ALPHAS[ai] as f32, BETAS[bi] as f32);
        let a: Vec<f32> = (0..(n * k).max(1)).map(|_| rng.uniform() as f32).collect(); // n x k
        let b: Vec<f32> = (0..(n * k).max(1)).map(|_| rng.uniform() as f32).collect(); // n x k, or k x n
        let fill = |rng: &mut Rng, len: usize| -> Vec<f32> {
            (0..len.max(1)).map(|_| if beta == 0.0 { f32::NAN } else { rng.uniform() as f32 }).collect()
        };
        let c0 = fill(&mut rng, n * n);
        let y0 = fill(&mut rng, n);
        let xk: Vec<f32> = (0..k.max(1)).map(|_| rng.uniform() as f32).collect();
        let xn: Vec<f32> = (0..n.max(1)).map(|_| rng.uniform() as f32).collect();
        let (ni, ki, ld, ldk, one) = (n as i32, k as i32, n.max(1) as i32, k.max(1) as i32, 1);
        let (mut c1, mut c2, mut c3) = (c0.clone(), c0.clone(), c0.clone());
        let (mut y1, mut y2) = (y0.clone(), y0.clone());
        // A symmetric matrix in its lower triangle (upper: sentinel) for ssymv.
        let s: Vec<f32> = (0..(n * n).max(1)).map(|p| if n > 0 && p % n >= p / n { rng.uniform() as f32 } else { SENTINEL32 }).collect();
        let (nn, tt, ll, uu) = (ch(b'N', false), ch(b't', true), ch(b'l', true), ch(b'U', false));
        unsafe {
            sgemm_(&nn, &tt, &ni, &ni, &ki, &alpha, a.as_ptr(), &ld, b.as_ptr(), &ld, &beta, c1.as_mut_ptr(), &ld);
            ssyrk_(&ll, &nn, &ni, &ki, &alpha, a.as_ptr(), &ld, &beta, c2.as_mut_ptr(), &ld);
            ssyr2k_(&uu, &nn, &ni, &ki, &alpha, a.as_ptr(), &ld, b.as_ptr(), &ld, &beta, c3.as_mut_ptr(), &ld);
            ssymv_(&ll, &ni, &alpha, s.as_ptr(), &ld, xn.as_ptr(), &one, &beta, y1.as_mut_ptr(), &one);
            sgemv_(&tt, &ki, &ni, &alpha, b.as_ptr(), &ldk, xk.as_ptr(), &one, &beta, y2.as_mut_ptr(), &one);
        }
        prop_assert_eq!(take_last_error(), None);
        let upd = |e: f64, c: f32| if beta == 0.0 { alpha as f64 * e } else { alpha as f64 * e + beta as f64 * c as f64 };
        let ok = |got: f32, e: f64| (got as f64 - e).abs() < 1e-4 * (1.0 + e.abs());
        for i in 0..n {
            for j in 0..n {
                let p = i + j * n;
                let ab: f64 = (0..k).map(|l| a[i + l * n] as f64 * b[j + l * n] as f64).sum();
                let ba: f64 = (0..k).map(|l| b[i + l * n] as f64 * a[j + l * n] as f64).sum();
                let aa: f64 = (0..k).map(|l| a[i + l * n] as f64 * a[j + l * n] as f64).sum();
                prop_assert!(ok(c1[p], upd(ab, c0[p])), "sgemm C({},{})", i, j);
                if i >= j {
                    prop_assert!(ok(c2[p], upd(aa, c0[p])), "ssyrk C({},{})", i, j);
                } else {
                    prop_assert_eq!(c2[p].to_bits(), c0[p].to_bits());
                }
                if i <= j {
                    prop_assert!(ok(c3[p], upd(ab + ba, c0[p])), "ssyr2k C({},{})", i, j);
                } else {
                    prop_assert_eq!(c3[p].to_bits(), c0[p].to_bits());
                }
            }
            let sx: f64 = (0..n).map(|l| (if i >= l { s[i + l * n] } else { s[l + i * n] }) as f64 * xn[l] as f64).sum();
            prop_assert!(ok(y1[i], upd(sx, y0[i])), "ssymv y[{}]", i);
            let btx: f64 = (0..k).map(|l| b[l + i * k] as f64 * xk[l] as f64).sum();
            if k == 0 {
                // Reference quick return: m = 0 leaves y untouched (no beta scaling).
                prop_assert_eq!(y2[i].to_bits(), y0[i].to_bits());
            } else {
                prop_assert!(ok(y2[i], upd(btx, y0[i])), "sgemv y[{}]", i);
            }
        }
    }
}

#[test]
fn bad_arguments_are_reported_and_leave_outputs_untouched() {
    let _ = take_last_error();
    let a = [1.0f64; 16];
    let mut c = [7.0f64; 16];
    let (four, two, one) = (4, 2, 1);
    let (al, be) = (1.0f64, 0.0f64);
    let n = ch(b'N', false);
    let bad = b'X' as std::ffi::c_char;
    unsafe {
        dgemm_(
            &bad,
            &n,
            &four,
            &four,
            &four,
            &al,
            a.as_ptr(),
            &four,
            a.as_ptr(),
            &four,
            &be,
            c.as_mut_ptr(),
            &four,
        );
        assert_eq!(
            take_last_error(),
            Some(FfiError::BadArgument {
                routine: "dgemm_",
                index: 1
            })
        );
        dgemm_(
            &n,
            &bad,
            &four,
            &four,
            &four,
            &al,
            a.as_ptr(),
            &four,
            a.as_ptr(),
            &four,
            &be,
            c.as_mut_ptr(),
            &four,
        );
        assert_eq!(
            take_last_error(),
            Some(FfiError::BadArgument {
                routine: "dgemm_",
                index: 2
            })
        );
        let neg = -1;
        dgemm_(
            &n,
            &n,
            &four,
            &neg,
            &four,
            &al,
            a.as_ptr(),
            &four,
            a.as_ptr(),
            &four,
            &be,
            c.as_mut_ptr(),
            &four,
        );
        assert_eq!(
            take_last_error(),
            Some(FfiError::BadArgument {
                routine: "dgemm_",
                index: 4
            })
        );
        dgemm_(
            &n,
            &n,
            &four,
            &four,
            &four,
            &al,
            a.as_ptr(),
            &two,
            a.as_ptr(),
            &four,
            &be,
            c.as_mut_ptr(),
            &four,
        );
        assert_eq!(
            take_last_error(),
            Some(FfiError::BadArgument {
                routine: "dgemm_",
                index: 8
            })
        );
        dgemm_(
            &n,
            &n,
            &four,
            &four,
            &four,
            &al,
            a.as_ptr(),
            &four,
            a.as_ptr(),
            &four,
            &be,
            c.as_mut_ptr(),
            &two,
        );
        assert_eq!(
            take_last_error(),
            Some(FfiError::BadArgument {
                routine: "dgemm_",
                index: 13
            })
        );
        // ld = 0 is invalid even for zero rows (ld >= max(1, rows)).
        let zero = 0;
        dgemm_(
            &n,
            &n,
            &zero,
            &four,
            &four,
            &al,
            a.as_ptr(),
            &zero,
            a.as_ptr(),
            &four,
            &be,
            c.as_mut_ptr(),
            &one,
        );
        assert_eq!(
            take_last_error(),
            Some(FfiError::BadArgument {
                routine: "dgemm_",
                index: 8
            })
        );
        dsyrk_(
            &n,
            &n,
            &four,
            &four,
            &al,
            a.as_ptr(),
            &four,
            &be,
            c.as_mut_ptr(),
            &four,
        );
        assert_eq!(
            take_last_error(),
            Some(FfiError::BadArgument {
                routine: "dsyrk_",
                index: 1
            })
        );
        let l = ch(b'L', true);
        dsyr2k_(
            &l,
            &n,
            &four,
            &four,
            &al,
            a.as_ptr(),
            &four,
            a.as_ptr(),
            &two,
            &be,
            c.as_mut_ptr(),
            &four,
        );
        assert_eq!(
            take_last_error(),
            Some(FfiError::BadArgument {
                routine: "dsyr2k_",
                index: 9
            })
        );
        dgemv_(
            &n,
            &four,
            &four,
            &al,
            a.as_ptr(),
            &four,
            a.as_ptr(),
            &zero,
            &be,
            c.as_mut_ptr(),
            &one,
        );
        assert_eq!(
            take_last_error(),
            Some(FfiError::BadArgument {
                routine: "dgemv_",
                index: 8
            })
        );
        dsymv_(
            &l,
            &four,
            &al,
            a.as_ptr(),
            &four,
            a.as_ptr(),
            &one,
            &be,
            c.as_mut_ptr(),
            &zero,
        );
        assert_eq!(
            take_last_error(),
            Some(FfiError::BadArgument {
                routine: "dsymv_",
                index: 10
            })
        );
    }
    assert!(
        c.iter().all(|&v| v == 7.0),
        "outputs must be untouched on bad arguments"
    );
}

#[test]
fn quick_returns_do_not_touch_output() {
    // alpha = 0 and beta = 1: C must stay bit-identical even when it holds NaN.
    let a = [f64::NAN; 9];
    let mut c = [f64::NAN, 1.0, 2.0, 3.0, 4.0, 5.0, 6.0, 7.0, 8.0];
    let c0 = c;
    let (three, al, be) = (3, 0.0f64, 1.0f64);
    let n = ch(b'N', false);
    unsafe {
        dgemm_(
            &n,
            &n,
            &three,
            &three,
            &three,
            &al,
            a.as_ptr(),
            &three,
            a.as_ptr(),
            &three,
            &be,
            c.as_mut_ptr(),
            &three,
        );
    }
    assert!(c
        .iter()
        .zip(c0.iter())
        .all(|(x, y)| x.to_bits() == y.to_bits()));
    // k = 0 with beta = 0: C := 0 without reading A, B or C.
    let (zero, al) = (0, 2.0f64);
    let be = 0.0f64;
    unsafe {
        dgemm_(
            &n,
            &n,
            &three,
            &three,
            &zero,
            &al,
            std::ptr::null(),
            &three,
            std::ptr::null(),
            &three,
            &be,
            c.as_mut_ptr(),
            &three,
        );
    }
    assert!(c.iter().all(|&v| v == 0.0));
    assert_eq!(take_last_error(), None);
}

#[test]
fn larger_gemm_uses_blocked_kernels_correctly() {
    // Sizes past faer's small-matrix paths, with padding.
    let mut rng = Rng::new(42);
    let (m, n, k) = (67, 45, 90);
    let a = Padded::random(&mut rng, k, m, 3);
    let b = Padded::random(&mut rng, n, k, 1);
    let mut c = Padded::filled(m, n, 2, f64::NAN);
    let (mi, ni, ki, al, be) = (m as i32, n as i32, k as i32, 1.5f64, 0.0f64);
    unsafe {
        dgemm_(
            &ch(b'T', false),
            &ch(b'C', true),
            &mi,
            &ni,
            &ki,
            &al,
            a.data.as_ptr(),
            &a.ld_i32(),
            b.data.as_ptr(),
            &b.ld_i32(),
            &be,
            c.data.as_mut_ptr(),
            &c.ld_i32(),
        );
    }
    assert!(c.padding_intact());
    for i in 0..m {
        for j in 0..n {
            let e: f64 = (0..k).map(|l| a.at(l, i) * b.at(j, l)).sum::<f64>() * al;
            assert!((c.at(i, j) - e).abs() < 1e-12 * k as f64, "C({i},{j})");
        }
    }
}

#[test]
fn larger_syrk_syr2k_keep_the_other_triangle() {
    let mut rng = Rng::new(5);
    let (n, k) = (97, 70);
    for upper in [false, true] {
        let a = Padded::random(&mut rng, k, n, 1); // 'T': A is k x n
        let b = Padded::random(&mut rng, k, n, 2);
        let mut c1 = Padded::from_fn(n, n, 3, |i, j| {
            if in_tri(upper, i, j) {
                f64::NAN
            } else {
                SENTINEL
            }
        });
        let mut c2 = Padded::from_fn(
            n,
            n,
            1,
            |i, j| if in_tri(upper, i, j) { 0.25 } else { SENTINEL },
        );
        let (ni, ki, al, b0, b1) = (n as i32, k as i32, -0.5f64, 0.0f64, 2.0f64);
        let u = ch(if upper { b'U' } else { b'L' }, false);
        let t = ch(b'T', false);
        unsafe {
            dsyrk_(
                &u,
                &t,
                &ni,
                &ki,
                &al,
                a.data.as_ptr(),
                &a.ld_i32(),
                &b0,
                c1.data.as_mut_ptr(),
                &c1.ld_i32(),
            );
            dsyr2k_(
                &u,
                &t,
                &ni,
                &ki,
                &al,
                a.data.as_ptr(),
                &a.ld_i32(),
                b.data.as_ptr(),
                &b.ld_i32(),
                &b1,
                c2.data.as_mut_ptr(),
                &c2.ld_i32(),
            );
        }
        assert!(c1.padding_intact() && c2.padding_intact());
        for j in 0..n {
            for i in 0..n {
                if !in_tri(upper, i, j) {
                    assert_eq!(c1.at(i, j).to_bits(), SENTINEL.to_bits());
                    assert_eq!(c2.at(i, j).to_bits(), SENTINEL.to_bits());
                    continue;
                }
                let aa: f64 = (0..k).map(|l| a.at(l, i) * a.at(l, j)).sum();
                let ab: f64 = (0..k)
                    .map(|l| a.at(l, i) * b.at(l, j) + b.at(l, i) * a.at(l, j))
                    .sum();
                assert!((c1.at(i, j) - al * aa).abs() < 1e-12 * k as f64);
                assert!((c2.at(i, j) - (al * ab + 0.5)).abs() < 1e-12 * k as f64);
            }
        }
    }
}
