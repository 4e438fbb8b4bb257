//! LAPACK routines checked through their defining identities (L L^T = A, A Z = Z diag(w),
//! Z^T Z = I, U diag(s) V^T = A, ...), untouched triangles/padding, info codes and the
//! workspace-query protocol clarabel relies on.
// These call the pure-Rust symbols directly; with `system-openblas` the crate exports none.
#![cfg(not(feature = "system-openblas"))]

mod common;

use std::ffi::c_char;

use common::{ch, random_symmetric, Padded, Rng, SENTINEL};
use ctmpc_lapack::{
    dgesdd_, dgesv_, dgesvd_, dpotrf_, dpotrs_, dsyevr_, sgesdd_, sgesv_, sgesvd_, spotrf_,
    spotrs_, ssyevr_, take_last_error, FfiError,
};
use proptest::prelude::*;

fn flag(c: u8, lower: bool) -> c_char {
    ch(c, lower)
}

/// Symmetric positive definite `M M^T + n I` (dense, both triangles).
fn spd(rng: &mut Rng, n: usize) -> Vec<Vec<f64>> {
    let m: Vec<Vec<f64>> = (0..n)
        .map(|_| (0..n).map(|_| rng.uniform()).collect())
        .collect();
    let mut a = vec![vec![0.0; n]; n];
    for i in 0..n {
        for j in 0..n {
            a[i][j] = (0..n).map(|l| m[i][l] * m[j][l]).sum::<f64>()
                + if i == j { n as f64 * 0.5 + 0.1 } else { 0.0 };
        }
    }
    a
}

/// Stores the `upper`/lower triangle of a dense symmetric matrix; the other triangle holds the
/// NaN sentinel (so reading it would poison results and writing it is visible).
fn store_tri(a: &[Vec<f64>], upper: bool, pad: usize) -> Padded {
    let n = a.len();
    Padded::from_fn(n, n, pad, |i, j| {
        if (upper && i <= j) || (!upper && i >= j) {
            a[i][j]
        } else {
            SENTINEL
        }
    })
}

fn other_triangle_intact(p: &Padded, upper: bool) -> bool {
    (0..p.cols).all(|j| {
        (0..p.rows).all(|i| {
            let stored = (upper && i <= j) || (!upper && i >= j);
            stored || p.at(i, j).to_bits() == SENTINEL.to_bits()
        })
    })
}

fn max_abs(a: &[Vec<f64>]) -> f64 {
    a.iter()
        .flatten()
        .fold(0.0f64, |m, v| m.max(v.abs()))
        .max(1.0)
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(200))]

    #[test]
    fn potrf_potrs_factor_and_solve(seed: u64, n in 0usize..9, nrhs in 0usize..4, upper: bool, lc: bool, pad in 0usize..3) {
        let mut rng = Rng::new(seed);
        let a = spd(&mut rng, n);
        let mut f = store_tri(&a, upper, pad);
        let (ni, mut info) = (n as i32, 99);
        let u = flag(if upper { b'U' } else { b'L' }, lc);
        unsafe { dpotrf_(&u, &ni, f.data.as_mut_ptr(), &f.ld_i32(), &mut info) };
        prop_assert_eq!(info, 0);
        prop_assert!(f.padding_intact());
        prop_assert!(other_triangle_intact(&f, upper), "potrf touched the other triangle");
        // L(i, j) for i >= j: the factor, read from the stored triangle.
        let l = |i: usize, j: usize| if i < j { 0.0 } else if upper { f.at(j, i) } else { f.at(i, j) };
        let scale = max_abs(&a);
        for i in 0..n {
            prop_assert!(l(i, i) > 0.0);
            for j in 0..=i {
                let llt: f64 = (0..=j).map(|p| l(i, p) * l(j, p)).sum();
                prop_assert!((llt - a[i][j]).abs() < 1e-12 * scale * n as f64, "LL^T({},{})", i, j);
            }
        }
        // potrs: A X = B.
        let b = Padded::random(&mut rng, n, nrhs, pad + 1);
        let mut x = b.clone();
        let nr = nrhs as i32;
        unsafe { dpotrs_(&u, &ni, &nr, f.data.as_ptr(), &f.ld_i32(), x.data.as_mut_ptr(), &x.ld_i32(), &mut info) };
        prop_assert_eq!(info, 0);
        prop_assert!(x.padding_intact());
        for c in 0..nrhs {
            for i in 0..n {
                let ax: f64 = (0..n).map(|j| a[i][j] * x.at(j, c)).sum();
                prop_assert!((ax - b.at(i, c)).abs() < 1e-10, "residual {} {}", i, c);
            }
        }
    }

    #[test]
    fn potrf_reports_first_failing_minor(seed: u64, n in 1usize..9, kk in 0usize..8, upper: bool, nan: bool) {
        let mut rng = Rng::new(seed);
        let k = kk % n + 1; // 1-based order of the first minor that is not positive definite
        let mut a = spd(&mut rng, n);
        a[k - 1][k - 1] = if nan { f64::NAN } else { -1e3 };
        let mut f = store_tri(&a, upper, 1);
        let before = f.clone();
        let (ni, mut info) = (n as i32, 0);
        unsafe { dpotrf_(&flag(if upper { b'U' } else { b'L' }, false), &ni, f.data.as_mut_ptr(), &f.ld_i32(), &mut info) };
        prop_assert_eq!(info, k as i32);
        // Documented deviation: A is left unchanged on failure.
        prop_assert_eq!(f.data.iter().map(|v| v.to_bits()).collect::<Vec<_>>(), before.data.iter().map(|v| v.to_bits()).collect::<Vec<_>>());
    }

    #[test]
    fn gesv_solves_and_reports_pivots(seed: u64, n in 0usize..9, nrhs in 0usize..4, pad in 0usize..3) {
        let mut rng = Rng::new(seed);
        let a0 = Padded::random(&mut rng, n, n, pad);
        let b0 = Padded::random(&mut rng, n, nrhs, pad);
        let (mut a, mut b) = (a0.clone(), b0.clone());
        let mut ipiv = vec![-7i32; n.max(1)];
        let (ni, nr, mut info) = (n as i32, nrhs as i32, 99);
        unsafe { dgesv_(&ni, &nr, a.data.as_mut_ptr(), &a.ld_i32(), ipiv.as_mut_ptr(), b.data.as_mut_ptr(), &b.ld_i32(), &mut info) };
        prop_assert_eq!(info, 0);
        prop_assert!(a.padding_intact() && b.padding_intact());
        // P L U reproduces A: apply the interchanges to A0 in order, compare with L U.
        let mut pa: Vec<Vec<f64>> = (0..n).map(|i| (0..n).map(|j| a0.at(i, j)).collect()).collect();
        for i in 0..n {
            let p = ipiv[i] as usize;
            prop_assert!(p > i && p <= n, "ipiv[{}] = {}", i, p);
            pa.swap(i, p - 1);
        }
        for i in 0..n {
            for j in 0..n {
                let lu: f64 = (0..=i.min(j)).map(|p| (if p == i { 1.0 } else { a.at(i, p) }) * a.at(p, j)).sum();
                prop_assert!((lu - pa[i][j]).abs() < 1e-12 * n as f64, "PA = LU at ({},{})", i, j);
            }
        }
        // Partial pivoting: |L| <= 1.
        for j in 0..n {
            for i in j + 1..n {
                prop_assert!(a.at(i, j).abs() <= 1.0 + 1e-15);
            }
        }
        for c in 0..nrhs {
            for i in 0..n {
                let ax: f64 = (0..n).map(|j| a0.at(i, j) * b.at(j, c)).sum();
                let s: f64 = (0..n).map(|j| (a0.at(i, j) * b.at(j, c)).abs()).sum::<f64>() + 1.0;
                prop_assert!((ax - b0.at(i, c)).abs() < 1e-11 * s, "residual");
            }
        }
    }

    #[test]
    fn syevr_eigenpairs(
        seed: u64, n in 0usize..9, upper: bool, lc: bool, pad in 0usize..3, wantz: bool,
        range in 0usize..3, r1 in 0usize..9, r2 in 0usize..9,
    ) {
        let mut rng = Rng::new(seed);
        let a = random_symmetric(&mut rng, n);
        let mut f = store_tri(&a, upper, pad);
        let before = f.clone();
        let (ni, lda) = (n as i32, f.ld_i32());
        let (il, iu) = if n == 0 { (1, 0) } else { let (x, y) = (r1 % n, r2 % n); (x.min(y) as i32 + 1, x.max(y) as i32 + 1) };
        let vl = -1.5 + 0.3 * r1 as f64;
        let vu = vl + 0.05 + 0.4 * r2 as f64;
        let rc = [b'A', b'V', b'I'][range];
        let (jobz, rg, u) = (flag(if wantz { b'V' } else { b'N' }, lc), flag(rc, lc), flag(if upper { b'U' } else { b'L' }, lc));
        let mut z = Padded::filled(n, n, pad, 0.0);
        let mut w = vec![f64::NAN; n.max(1)];
        let mut isuppz = vec![0i32; 2 * n.max(1)];
        let (mut m, mut info, abstol) = (-1, 99, -1.0);
        // Workspace query, exactly as clarabel does it: one-element arrays, lwork = liwork = -1.
        let (mut work, mut iwork) = (vec![0.0f64; 1], vec![0i32; 1]);
        unsafe {
            dsyevr_(&jobz, &rg, &u, &ni, f.data.as_mut_ptr(), &lda, &vl, &vu, &il, &iu, &abstol, &mut m, w.as_mut_ptr(),
                z.data.as_mut_ptr(), &z.ld_i32(), isuppz.as_mut_ptr(), work.as_mut_ptr(), &-1, iwork.as_mut_ptr(), &-1, &mut info);
        }
        prop_assert_eq!(info, 0);
        prop_assert!(work[0] >= (26 * n).max(1) as f64 && iwork[0] >= (10 * n).max(1) as i32);
        prop_assert_eq!(m, -1, "a query must not compute");
        let (lwork, liwork) = (work[0] as i32, iwork[0]);
        work.resize(lwork as usize, 0.0);
        iwork.resize(liwork as usize, 0);
        unsafe {
            dsyevr_(&jobz, &rg, &u, &ni, f.data.as_mut_ptr(), &lda, &vl, &vu, &il, &iu, &abstol, &mut m, w.as_mut_ptr(),
                z.data.as_mut_ptr(), &z.ld_i32(), isuppz.as_mut_ptr(), work.as_mut_ptr(), &lwork, iwork.as_mut_ptr(), &liwork, &mut info);
        }
        prop_assert_eq!(info, 0);
        prop_assert!(z.padding_intact());
        prop_assert_eq!(f.data.iter().map(|v| v.to_bits()).collect::<Vec<_>>(), before.data.iter().map(|v| v.to_bits()).collect::<Vec<_>>());
        let m = m as usize;
        // Independent eigenvalues (cyclic Jacobi in plain loops) to check the selection.
        let all = jacobi_eigenvalues(&a);
        let expect: Vec<f64> = match rc {
            b'A' => all.clone(),
            b'V' => all.iter().copied().filter(|&x| x > vl && x <= vu).collect(),
            _ => all[(il - 1) as usize..iu as usize].to_vec(),
        };
        if rc == b'V' {
            // Eigenvalues within 1e-9 of an interval end could legitimately fall either way.
            prop_assume!(all.iter().all(|x| (x - vl).abs() > 1e-9 && (x - vu).abs() > 1e-9));
        }
        prop_assert_eq!(m, expect.len());
        for i in 0..m {
            prop_assert!((w[i] - expect[i]).abs() < 1e-12 * max_abs(&a) * 10.0, "w[{}] = {} vs {}", i, w[i], expect[i]);
            if i > 0 {
                prop_assert!(w[i] >= w[i - 1], "not ascending");
            }
        }
        if wantz {
            for c in 0..m {
                for r in 0..n {
                    let az: f64 = (0..n).map(|j| a[r][j] * z.at(j, c)).sum();
                    prop_assert!((az - w[c] * z.at(r, c)).abs() < 1e-12 * n as f64 * max_abs(&a), "A z = w z");
                }
                for d in 0..m {
                    let g: f64 = (0..n).map(|r| z.at(r, c) * z.at(r, d)).sum();
                    prop_assert!((g - if c == d { 1.0 } else { 0.0 }).abs() < 1e-12 * n as f64, "Z^T Z = I");
                }
            }
            if m == n {
                for c in 0..m {
                    let (lo, hi) = (isuppz[2 * c] as usize, isuppz[2 * c + 1] as usize);
                    prop_assert!(1 <= lo && lo <= hi && hi <= n);
                    prop_assert!(z.at(lo - 1, c) != 0.0 && z.at(hi - 1, c) != 0.0);
                    prop_assert!((0..lo - 1).chain(hi..n).all(|r| z.at(r, c) == 0.0));
                }
            }
        }
    }

    #[test]
    fn svd_identities(
        seed: u64, m in 0usize..8, n in 0usize..8, job in 0usize..4, jobv in 0usize..4, dd: bool, lc: bool, pad in 0usize..3,
    ) {
        let jobs = [b'A', b'S', b'O', b'N'];
        // gesdd has a single jobz; gesvd has jobu/jobvt (not both 'O').
        let (ju, jv) = if dd { (jobs[job], jobs[job]) } else { (jobs[job], jobs[jobv]) };
        prop_assume!(dd || !(ju == b'O' && jv == b'O'));
        let mut rng = Rng::new(seed);
        let a0 = Padded::random(&mut rng, m, n, pad);
        let mut a = a0.clone();
        let mn = m.min(n);
        let mut s = vec![f64::NAN; mn.max(1)];
        let mut u = Padded::filled(m, m, pad, 0.0);
        let mut vt = Padded::filled(n, n, pad, 0.0);
        let (mi, ni, mut info) = (m as i32, n as i32, 99);
        let mut work = vec![0.0f64; 1];
        let mut iwork = vec![0i32; 8 * mn.max(1)];
        let call = |a: &mut Padded, s: &mut [f64], u: &mut Padded, vt: &mut Padded, work: &mut [f64], lwork: i32, iwork: &mut [i32], info: &mut i32| unsafe {
            if dd {
                dgesdd_(&flag(ju, lc), &mi, &ni, a.data.as_mut_ptr(), &a.ld_i32(), s.as_mut_ptr(), u.data.as_mut_ptr(), &u.ld_i32(),
                    vt.data.as_mut_ptr(), &vt.ld_i32(), work.as_mut_ptr(), &lwork, iwork.as_mut_ptr(), info);
            } else {
                dgesvd_(&flag(ju, lc), &flag(jv, lc), &mi, &ni, a.data.as_mut_ptr(), &a.ld_i32(), s.as_mut_ptr(), u.data.as_mut_ptr(),
                    &u.ld_i32(), vt.data.as_mut_ptr(), &vt.ld_i32(), work.as_mut_ptr(), &lwork, info);
            }
        };
        call(&mut a, &mut s, &mut u, &mut vt, &mut work, -1, &mut iwork, &mut info);
        prop_assert_eq!(info, 0);
        let lwork = work[0] as i32;
        prop_assert!(lwork >= 1);
        prop_assert!(s[0].is_nan(), "a query must not compute");
        if lwork > 1 {
            // One less than the reported minimum is an argument error (-12 gesdd, -13 gesvd).
            call(&mut a, &mut s, &mut u, &mut vt, &mut work, lwork - 1, &mut iwork, &mut info);
            prop_assert_eq!(info, if dd { -12 } else { -13 });
        }
        work.resize(lwork as usize, 0.0);
        call(&mut a, &mut s, &mut u, &mut vt, &mut work, lwork, &mut iwork, &mut info);
        prop_assert_eq!(info, 0);
        prop_assert!(a.padding_intact() && u.padding_intact() && vt.padding_intact());
        for i in 0..mn {
            prop_assert!(s[i] >= 0.0 && (i == 0 || s[i] <= s[i - 1]), "singular values descending");
        }
        // Where each factor ended up: 'A'/'S' in u/vt, 'O' in a.
        let ucols = match ju { b'A' => m, b'S' | b'O' => mn, _ => 0 };
        let vrows = match jv { b'A' => n, b'S' | b'O' => mn, _ => 0 };
        let (u_in_a, v_in_a) = if dd && ju == b'O' { (m >= n, m < n) } else { (ju == b'O', jv == b'O') };
        let uu = |i: usize, j: usize| if u_in_a { a.at(i, j) } else { u.at(i, j) };
        let vv = |i: usize, j: usize| if v_in_a { a.at(i, j) } else { vt.at(i, j) };
        // With m = 0 or n = 0 LAPACK returns at once without touching U/V^T (even for 'A').
        let (has_u, has_v) = (mn > 0 && ucols > 0, mn > 0 && vrows > 0);
        // Orthonormal columns of U and rows of V^T.
        if has_u {
            for c in 0..ucols {
                for d in 0..ucols {
                    let g: f64 = (0..m).map(|r| uu(r, c) * uu(r, d)).sum();
                    prop_assert!((g - if c == d { 1.0 } else { 0.0 }).abs() < 1e-12 * 10.0, "U^T U = I");
                }
            }
        }
        if has_v {
            for c in 0..vrows {
                for d in 0..vrows {
                    let g: f64 = (0..n).map(|r| vv(c, r) * vv(d, r)).sum();
                    prop_assert!((g - if c == d { 1.0 } else { 0.0 }).abs() < 1e-12 * 10.0, "V V^T = I");
                }
            }
        }
        if has_u && has_v {
            for i in 0..m {
                for j in 0..n {
                    let usv: f64 = (0..mn).map(|p| uu(i, p) * s[p] * vv(p, j)).sum();
                    prop_assert!((usv - a0.at(i, j)).abs() < 1e-12 * 10.0 * (m + n) as f64, "U S V^T = A at ({},{})", i, j);
                }
            }
        }
        // Singular values against eigenvalues of A^T A (independent Jacobi).
        let ata: Vec<Vec<f64>> = (0..n).map(|i| (0..n).map(|j| (0..m).map(|r| a0.at(r, i) * a0.at(r, j)).sum()).collect()).collect();
        let mut ev = jacobi_eigenvalues(&ata);
        ev.reverse();
        for i in 0..mn {
            prop_assert!((s[i] * s[i] - ev[i]).abs() < 1e-10, "s[{}]^2 = {} vs {}", i, s[i] * s[i], ev[i]);
        }
    }
}

/// Eigenvalues (ascending) by cyclic Jacobi rotations: an independent reference.
fn jacobi_eigenvalues(a: &[Vec<f64>]) -> Vec<f64> {
    let n = a.len();
    let mut a = a.to_vec();
    for _sweep in 0..100 {
        let off: f64 = (0..n)
            .flat_map(|i| (0..n).map(move |j| (i, j)))
            .filter(|(i, j)| i != j)
            .map(|(i, j)| a[i][j] * a[i][j])
            .sum();
        if off < 1e-30 {
            break;
        }
        for p in 0..n {
            for q in p + 1..n {
                if a[p][q].abs() < 1e-300 {
                    continue;
                }
                let theta = (a[q][q] - a[p][p]) / (2.0 * a[p][q]);
                let t = theta.signum() / (theta.abs() + (theta * theta + 1.0).sqrt());
                let t = if theta == 0.0 { 1.0 } else { t };
                let c = 1.0 / (t * t + 1.0).sqrt();
                let s = t * c;
                for k in 0..n {
                    let (akp, akq) = (a[k][p], a[k][q]);
                    a[k][p] = c * akp - s * akq;
                    a[k][q] = s * akp + c * akq;
                }
                for k in 0..n {
                    let (apk, aqk) = (a[p][k], a[q][k]);
                    a[p][k] = c * apk - s * aqk;
                    a[q][k] = s * apk + c * aqk;
                }
            }
        }
    }
    let mut w: Vec<f64> = (0..n).map(|i| a[i][i]).collect();
    w.sort_by(|x, y| x.total_cmp(y));
    w
}

#[test]
fn jacobi_reference_is_sane() {
    // [[2,1],[1,2]] has eigenvalues 1 and 3.
    let w = jacobi_eigenvalues(&[vec![2.0, 1.0], vec![1.0, 2.0]]);
    assert!((w[0] - 1.0).abs() < 1e-14 && (w[1] - 3.0).abs() < 1e-14);
}

#[test]
fn gesv_singular_matrix_reports_zero_pivot() {
    // Column 2 (1-based 3) is zero: elimination meets an exactly zero U(3,3).
    let n = 4;
    let a0 = [
        [2.0, 1.0, 0.0, 1.0],
        [1.0, 3.0, 0.0, 2.0],
        [4.0, 1.0, 0.0, 5.0],
        [1.0, 1.0, 0.0, 1.0],
    ];
    let mut a: Vec<f64> = (0..n * n).map(|p| a0[p % n][p / n]).collect();
    let mut b = vec![1.0; n];
    let b0 = b.clone();
    let mut ipiv = vec![0i32; n];
    let (ni, one, mut info) = (n as i32, 1, 0);
    unsafe {
        dgesv_(
            &ni,
            &one,
            a.as_mut_ptr(),
            &ni,
            ipiv.as_mut_ptr(),
            b.as_mut_ptr(),
            &ni,
            &mut info,
        )
    };
    assert_eq!(info, 3);
    assert_eq!(b, b0, "B must not be touched when the matrix is singular");
}

#[test]
fn bad_arguments_give_negative_info() {
    let _ = take_last_error();
    let mut a = [1.0f64, 0.0, 0.0, 1.0];
    let (two, one, neg, mut info) = (2, 1, -1, 0);
    unsafe {
        dpotrf_(&flag(b'X', false), &two, a.as_mut_ptr(), &two, &mut info);
        assert_eq!(info, -1);
        assert_eq!(
            take_last_error(),
            Some(FfiError::BadArgument {
                routine: "dpotrf_",
                index: 1
            })
        );
        dpotrf_(&flag(b'L', false), &neg, a.as_mut_ptr(), &two, &mut info);
        assert_eq!(info, -2);
        dpotrf_(&flag(b'U', false), &two, a.as_mut_ptr(), &one, &mut info);
        assert_eq!(info, -4);
        let mut b = [1.0f64; 2];
        dpotrs_(
            &flag(b'L', false),
            &two,
            &neg,
            a.as_ptr(),
            &two,
            b.as_mut_ptr(),
            &two,
            &mut info,
        );
        assert_eq!(info, -3);
        dpotrs_(
            &flag(b'L', false),
            &two,
            &one,
            a.as_ptr(),
            &two,
            b.as_mut_ptr(),
            &one,
            &mut info,
        );
        assert_eq!(info, -7);

        let (mut w, mut z, mut isuppz) = ([0.0f64; 2], [0.0f64; 4], [0i32; 4]);
        let (mut work, mut iwork, mut m) = ([0.0f64; 52], [0i32; 20], 0);
        let (v, a_, l) = (flag(b'V', false), flag(b'A', false), flag(b'L', false));
        let (lw, liw, small) = (52, 20, 51);
        let (vl, vu, il, iu, tol) = (0.0f64, 0.0f64, 0, 0, 0.0f64);
        let mut syevr = |jobz: c_char,
                         range: c_char,
                         n: i32,
                         ldz: i32,
                         lwork: i32,
                         liwork: i32,
                         vl: f64,
                         vu: f64,
                         il: i32,
                         iu: i32| {
            let mut info = 0;
            dsyevr_(
                &jobz,
                &range,
                &l,
                &n,
                a.as_mut_ptr(),
                &two,
                &vl,
                &vu,
                &il,
                &iu,
                &tol,
                &mut m,
                w.as_mut_ptr(),
                z.as_mut_ptr(),
                &ldz,
                isuppz.as_mut_ptr(),
                work.as_mut_ptr(),
                &lwork,
                iwork.as_mut_ptr(),
                &liwork,
                &mut info,
            );
            info
        };
        assert_eq!(
            syevr(flag(b'Q', false), a_, 2, 2, lw, liw, vl, vu, il, iu),
            -1
        );
        assert_eq!(
            syevr(v, flag(b'Q', false), 2, 2, lw, liw, vl, vu, il, iu),
            -2
        );
        assert_eq!(
            syevr(v, flag(b'v', true), 2, 2, lw, liw, 1.0, 1.0, il, iu),
            -8
        );
        assert_eq!(syevr(v, flag(b'I', false), 2, 2, lw, liw, vl, vu, 0, 1), -9);
        assert_eq!(
            syevr(v, flag(b'I', false), 2, 2, lw, liw, vl, vu, 2, 1),
            -10
        );
        assert_eq!(syevr(v, a_, 2, 1, lw, liw, vl, vu, il, iu), -15);
        // jobz = 'N' does not need ldz >= n (clarabel passes a one-element Z then).
        assert_eq!(
            syevr(flag(b'N', false), a_, 2, 1, lw, liw, vl, vu, il, iu),
            0
        );
        assert_eq!(syevr(v, a_, 2, 2, small, liw, vl, vu, il, iu), -18);
        assert_eq!(syevr(v, a_, 2, 2, lw, 19, vl, vu, il, iu), -20);
        assert_eq!(syevr(v, a_, 2, 2, lw, liw, vl, vu, il, iu), 0);
        assert_eq!(w, [1.0, 1.0]);

        let (mut s, mut u, mut vt) = ([0.0f64; 2], [0.0f64; 4], [0.0f64; 4]);
        let mut work = [0.0f64; 100];
        let mut iw = [0i32; 16];
        let s_ = flag(b'S', false);
        dgesdd_(
            &flag(b'Z', false),
            &two,
            &two,
            a.as_mut_ptr(),
            &two,
            s.as_mut_ptr(),
            u.as_mut_ptr(),
            &two,
            vt.as_mut_ptr(),
            &two,
            work.as_mut_ptr(),
            &100,
            iw.as_mut_ptr(),
            &mut info,
        );
        assert_eq!(info, -1);
        dgesdd_(
            &s_,
            &two,
            &two,
            a.as_mut_ptr(),
            &one,
            s.as_mut_ptr(),
            u.as_mut_ptr(),
            &two,
            vt.as_mut_ptr(),
            &two,
            work.as_mut_ptr(),
            &100,
            iw.as_mut_ptr(),
            &mut info,
        );
        assert_eq!(info, -5);
        dgesdd_(
            &s_,
            &two,
            &two,
            a.as_mut_ptr(),
            &two,
            s.as_mut_ptr(),
            u.as_mut_ptr(),
            &one,
            vt.as_mut_ptr(),
            &two,
            work.as_mut_ptr(),
            &100,
            iw.as_mut_ptr(),
            &mut info,
        );
        assert_eq!(info, -8);
        dgesdd_(
            &s_,
            &two,
            &two,
            a.as_mut_ptr(),
            &two,
            s.as_mut_ptr(),
            u.as_mut_ptr(),
            &two,
            vt.as_mut_ptr(),
            &one,
            work.as_mut_ptr(),
            &100,
            iw.as_mut_ptr(),
            &mut info,
        );
        assert_eq!(info, -10);
        let o = flag(b'O', false);
        dgesvd_(
            &o,
            &o,
            &two,
            &two,
            a.as_mut_ptr(),
            &two,
            s.as_mut_ptr(),
            u.as_mut_ptr(),
            &two,
            vt.as_mut_ptr(),
            &two,
            work.as_mut_ptr(),
            &100,
            &mut info,
        );
        assert_eq!(info, -2);
        dgesvd_(
            &s_,
            &s_,
            &two,
            &two,
            a.as_mut_ptr(),
            &two,
            s.as_mut_ptr(),
            u.as_mut_ptr(),
            &two,
            vt.as_mut_ptr(),
            &one,
            work.as_mut_ptr(),
            &100,
            &mut info,
        );
        assert_eq!(info, -11);
        let mut ipiv = [0i32; 2];
        dgesv_(
            &two,
            &one,
            a.as_mut_ptr(),
            &two,
            ipiv.as_mut_ptr(),
            b.as_mut_ptr(),
            &one,
            &mut info,
        );
        assert_eq!(info, -7);
    }
}

#[test]
fn large_syevr_and_svd_take_the_divide_and_conquer_paths() {
    // n above faer's recursion thresholds (128) for the eigen and SVD solvers.
    let n = 140;
    let mut rng = Rng::new(7);
    let a = random_symmetric(&mut rng, n);
    let mut f = store_tri(&a, true, 0);
    let (ni, mut m, mut info) = (n as i32, 0, 0);
    let mut w = vec![0.0; n];
    let mut z = vec![0.0; n * n];
    let mut isuppz = vec![0; 2 * n];
    let (mut work, mut iwork) = (vec![0.0; 26 * n], vec![0; 10 * n]);
    let (lw, liw) = (26 * ni, 10 * ni);
    unsafe {
        dsyevr_(
            &flag(b'V', false),
            &flag(b'A', false),
            &flag(b'U', false),
            &ni,
            f.data.as_mut_ptr(),
            &ni,
            &0.0,
            &0.0,
            &0,
            &0,
            &-1.0,
            &mut m,
            w.as_mut_ptr(),
            z.as_mut_ptr(),
            &ni,
            isuppz.as_mut_ptr(),
            work.as_mut_ptr(),
            &lw,
            iwork.as_mut_ptr(),
            &liw,
            &mut info,
        );
    }
    assert_eq!((info, m), (0, ni));
    let mut worst: f64 = 0.0;
    for c in 0..n {
        for r in 0..n {
            let az: f64 = (0..n).map(|j| a[r][j] * z[j + c * n]).sum();
            worst = worst.max((az - w[c] * z[r + c * n]).abs());
        }
    }
    assert!(worst < 1e-11, "residual {worst}");
    let g: f64 = (0..n).map(|r| z[r] * z[r + n]).sum();
    assert!(g.abs() < 1e-12);

    let (mm, nn) = (150, 135);
    let a0 = Padded::random(&mut rng, mm, nn, 1);
    let mut a1 = a0.clone();
    let mut s = vec![0.0; nn];
    let mut u = vec![0.0; mm * nn];
    let mut vt = vec![0.0; nn * nn];
    let (mi, ni2) = (mm as i32, nn as i32);
    let mut work = vec![0.0; 1];
    let mut iw = vec![0; 8 * nn];
    for pass in 0..2 {
        let lwork = if pass == 0 { -1 } else { work[0] as i32 };
        if pass == 1 {
            work.resize(lwork as usize, 0.0);
        }
        unsafe {
            dgesdd_(
                &flag(b'S', false),
                &mi,
                &ni2,
                a1.data.as_mut_ptr(),
                &a1.ld_i32(),
                s.as_mut_ptr(),
                u.as_mut_ptr(),
                &mi,
                vt.as_mut_ptr(),
                &ni2,
                work.as_mut_ptr(),
                &lwork,
                iw.as_mut_ptr(),
                &mut info,
            );
        }
        assert_eq!(info, 0);
    }
    let mut worst: f64 = 0.0;
    for i in 0..mm {
        for j in 0..nn {
            let usv: f64 = (0..nn).map(|p| u[i + p * mm] * s[p] * vt[p + j * nn]).sum();
            worst = worst.max((usv - a0.at(i, j)).abs());
        }
    }
    assert!(worst < 1e-11, "svd residual {worst}");
}

#[test]
fn single_precision_lapack_twins() {
    // 4x4 SPD matrix: spotrf/spotrs, ssyevr (with the query), sgesdd/sgesvd, sgesv.
    let a64 = [
        [4.0, 1.0, 0.5, 0.0],
        [1.0, 3.0, 0.2, 0.1],
        [0.5, 0.2, 2.0, 0.3],
        [0.0, 0.1, 0.3, 1.0],
    ];
    let n = 4usize;
    let col: Vec<f32> = (0..16).map(|p| a64[p % 4][p / 4] as f32).collect();
    let (ni, one, mut info) = (4, 1, 0);
    let l = flag(b'L', false);
    let mut f = col.clone();
    let mut b = vec![1.0f32; 4];
    unsafe {
        spotrf_(&l, &ni, f.as_mut_ptr(), &ni, &mut info);
        assert_eq!(info, 0);
        spotrs_(
            &l,
            &ni,
            &one,
            f.as_ptr(),
            &ni,
            b.as_mut_ptr(),
            &ni,
            &mut info,
        );
        assert_eq!(info, 0);
    }
    for i in 0..n {
        let ax: f32 = (0..n).map(|j| col[i + 4 * j] * b[j]).sum();
        assert!((ax - 1.0).abs() < 1e-5);
    }
    let mut g = col.clone();
    let mut ipiv = [0i32; 4];
    let mut b2 = vec![1.0f32; 4];
    unsafe {
        sgesv_(
            &ni,
            &one,
            g.as_mut_ptr(),
            &ni,
            ipiv.as_mut_ptr(),
            b2.as_mut_ptr(),
            &ni,
            &mut info,
        )
    };
    assert_eq!(info, 0);
    assert!(b.iter().zip(&b2).all(|(x, y)| (x - y).abs() < 1e-5));

    let mut e = col.clone();
    let (mut w, mut z, mut isuppz, mut m) = ([0.0f32; 4], [0.0f32; 16], [0i32; 8], 0);
    let (mut work, mut iwork) = (vec![0.0f32; 1], vec![0i32; 1]);
    for pass in 0..2 {
        let (lw, liw) = if pass == 0 {
            (-1, -1)
        } else {
            (work[0] as i32, iwork[0])
        };
        if pass == 1 {
            work.resize(lw as usize, 0.0);
            iwork.resize(liw as usize, 0);
        }
        unsafe {
            ssyevr_(
                &flag(b'V', false),
                &flag(b'A', false),
                &l,
                &ni,
                e.as_mut_ptr(),
                &ni,
                &0.0,
                &0.0,
                &0,
                &0,
                &-1.0,
                &mut m,
                w.as_mut_ptr(),
                z.as_mut_ptr(),
                &ni,
                isuppz.as_mut_ptr(),
                work.as_mut_ptr(),
                &lw,
                iwork.as_mut_ptr(),
                &liw,
                &mut info,
            );
        }
        assert_eq!(info, 0);
    }
    let exact = jacobi_eigenvalues(&a64.iter().map(|r| r.to_vec()).collect::<Vec<_>>());
    for i in 0..n {
        assert!(
            (w[i] as f64 - exact[i]).abs() < 1e-5,
            "{} vs {}",
            w[i],
            exact[i]
        );
    }
    for dd in [true, false] {
        let mut a = col.clone();
        let (mut s, mut u, mut vt) = ([0.0f32; 4], [0.0f32; 16], [0.0f32; 16]);
        let mut work = vec![0.0f32; 1];
        let mut iw = [0i32; 32];
        for pass in 0..2 {
            let lw = if pass == 0 { -1 } else { work[0] as i32 };
            if pass == 1 {
                work.resize(lw as usize, 0.0);
            }
            let sj = flag(b'S', false);
            unsafe {
                if dd {
                    sgesdd_(
                        &sj,
                        &ni,
                        &ni,
                        a.as_mut_ptr(),
                        &ni,
                        s.as_mut_ptr(),
                        u.as_mut_ptr(),
                        &ni,
                        vt.as_mut_ptr(),
                        &ni,
                        work.as_mut_ptr(),
                        &lw,
                        iw.as_mut_ptr(),
                        &mut info,
                    );
                } else {
                    sgesvd_(
                        &sj,
                        &sj,
                        &ni,
                        &ni,
                        a.as_mut_ptr(),
                        &ni,
                        s.as_mut_ptr(),
                        u.as_mut_ptr(),
                        &ni,
                        vt.as_mut_ptr(),
                        &ni,
                        work.as_mut_ptr(),
                        &lw,
                        &mut info,
                    );
                }
            }
            assert_eq!(info, 0);
        }
        // SPD: singular values are the eigenvalues, descending.
        for i in 0..n {
            assert!((s[i] as f64 - exact[n - 1 - i]).abs() < 1e-5);
        }
    }
}

#[test]
fn large_potrf_blocked_path_factor_and_failing_minor() {
    // n above faer's Cholesky recursion threshold (64) and block size (128): the blocked
    // recursion must still leave the other triangle alone and report the global minor order.
    let n = 150;
    let mut rng = Rng::new(11);
    let a = spd(&mut rng, n);
    for upper in [false, true] {
        let mut f = store_tri(&a, upper, 2);
        let (ni, mut info) = (n as i32, 99);
        unsafe {
            dpotrf_(
                &flag(if upper { b'U' } else { b'L' }, upper),
                &ni,
                f.data.as_mut_ptr(),
                &f.ld_i32(),
                &mut info,
            )
        };
        assert_eq!(info, 0);
        assert!(f.padding_intact() && other_triangle_intact(&f, upper));
        let l = |i: usize, j: usize| {
            if i < j {
                0.0
            } else if upper {
                f.at(j, i)
            } else {
                f.at(i, j)
            }
        };
        let mut worst: f64 = 0.0;
        for i in 0..n {
            for j in 0..=i {
                let llt: f64 = (0..=j).map(|p| l(i, p) * l(j, p)).sum();
                worst = worst.max((llt - a[i][j]).abs());
            }
        }
        assert!(worst < 1e-10 * max_abs(&a), "LL^T residual {worst}");
        for k in [1usize, 64, 65, 129, 150] {
            let mut b = a.clone();
            b[k - 1][k - 1] = -1e6;
            let mut f = store_tri(&b, upper, 1);
            unsafe {
                dpotrf_(
                    &flag(if upper { b'U' } else { b'L' }, false),
                    &ni,
                    f.data.as_mut_ptr(),
                    &f.ld_i32(),
                    &mut info,
                )
            };
            assert_eq!(info, k as i32, "failing minor {k}, upper = {upper}");
        }
    }
}
