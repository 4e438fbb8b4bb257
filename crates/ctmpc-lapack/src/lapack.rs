//! LAPACK drivers (`potrf`, `potrs`, `gesv`, `syevr`, `gesdd`, `gesvd`) on faer's
//! factorisations.
//!
//! Each returns `Ok(info)` with `info >= 0` (0 success, positive numerical failure as in
//! LAPACK) or `Err(i)` for an invalid argument `i`, checked in reference LAPACK order.

use core::ffi::{c_char, c_int};

use faer::diag::Diag;
use faer::dyn_stack::{MemBuffer, MemStack};
use faer::linalg::cholesky::llt::factor::{cholesky_in_place, cholesky_in_place_scratch, LltError};
use faer::linalg::evd::{self_adjoint_evd, self_adjoint_evd_scratch, ComputeEigenvectors};
use faer::linalg::lu::partial_pivoting::factor::{lu_in_place, lu_in_place_scratch};
use faer::linalg::svd::{svd, svd_scratch, ComputeSvdVectors};
use faer::linalg::triangular_solve::{
    solve_lower_triangular_in_place, solve_unit_lower_triangular_in_place,
    solve_upper_triangular_in_place,
};
use faer::reborrow::{Reborrow, ReborrowMut};
use faer::{Mat, MatMut, MatRef, Par};

use crate::common::{dim, flag, lead, uplo, val, view, view_mut, Real, Uplo};

/// `Ok(n)` as an `info`/`m` value (dimensions came from `c_int`, so this cannot saturate in
/// practice).
fn as_int(n: usize) -> c_int {
    c_int::try_from(n).unwrap_or(c_int::MAX)
}

/// Writes a workspace size into `work[0]`.
///
/// # Safety
/// `work` must be valid for one write.
unsafe fn put_size<T: Real>(work: *mut T, size: usize) {
    unsafe { work.write(T::from_count(size)) };
}

/// Copies the stored triangle of a square view into the lower triangle of a fresh matrix: for
/// `Upper` the transpose is taken, so in both cases only the referenced triangle is read.
fn lower_copy<T: Real>(a: MatRef<'_, T>, up: Uplo) -> Mat<T> {
    let a = if up == Uplo::Upper { a.transpose() } else { a };
    let n = a.nrows();
    let mut l = Mat::<T>::zeros(n, n);
    for j in 0..n {
        for i in j..n {
            l[(i, j)] = a[(i, j)];
        }
    }
    l
}

/// Cholesky factorisation of one triangle; the other triangle is never read nor written.
///
/// # Safety
/// Reference `?potrf` contract.
pub(crate) unsafe fn potrf<T: Real>(
    uplo_: *const c_char, n: *const c_int, a: *mut T, lda: *const c_int,
) -> Result<c_int, i32> {
    let up = unsafe { uplo(uplo_, 1) }?;
    let n = unsafe { dim(n, 2) }?;
    let lda = unsafe { lead(lda, n, 4) }?;
    if n == 0 {
        return Ok(0);
    }
    let am = unsafe { view_mut(a, n, n, lda) };
    let mut l = lower_copy(am.rb(), up);
    let mut buf = MemBuffer::new(cholesky_in_place_scratch::<T>(
        n,
        Par::Seq,
        Default::default(),
    ));
    let res = cholesky_in_place(
        l.as_mut(),
        Default::default(),
        Par::Seq,
        MemStack::new(&mut buf),
        Default::default(),
    );
    let limit = match res {
        Ok(_) => n,
        Err(LltError::NonPositivePivot { index }) => index.min(n),
    };
    // LAPACK fails on the first pivot that is not > 0, NaN included.
    let bad = (0..limit).find(|&j| !(l[(j, j)] > T::ZERO && l[(j, j)].finite()));
    match (bad, limit < n) {
        (Some(j), _) => return Ok(as_int(j + 1)),
        (None, true) => return Ok(as_int(limit + 1)),
        (None, false) => {}
    }
    let mut am = if up == Uplo::Upper {
        am.transpose_mut()
    } else {
        am
    };
    for j in 0..n {
        for i in j..n {
            am[(i, j)] = l[(i, j)];
        }
    }
    Ok(0)
}

/// Solves `A X = B` with the factor from `potrf`; only the factor's triangle is read.
///
/// # Safety
/// Reference `?potrs` contract.
pub(crate) unsafe fn potrs<T: Real>(
    uplo_: *const c_char, n: *const c_int, nrhs: *const c_int, a: *const T, lda: *const c_int,
    b: *mut T, ldb: *const c_int,
) -> Result<c_int, i32> {
    let up = unsafe { uplo(uplo_, 1) }?;
    let n = unsafe { dim(n, 2) }?;
    let nrhs = unsafe { dim(nrhs, 3) }?;
    let lda = unsafe { lead(lda, n, 5) }?;
    let ldb = unsafe { lead(ldb, n, 7) }?;
    if n == 0 || nrhs == 0 {
        return Ok(0);
    }
    let am = unsafe { view(a, n, n, lda) };
    let mut bm = unsafe { view_mut(b, n, nrhs, ldb) };
    // Lower: A = L L^T; Upper: A = U^T U with U^T = am^T lower triangular.
    let lower = if up == Uplo::Lower {
        am
    } else {
        am.transpose()
    };
    solve_lower_triangular_in_place(lower, bm.rb_mut(), Par::Seq);
    solve_upper_triangular_in_place(lower.transpose(), bm, Par::Seq);
    Ok(0)
}

/// LU with partial pivoting and solve, `A := P L U`, `B := A^{-1} B`.
///
/// # Safety
/// Reference `?gesv` contract.
pub(crate) unsafe fn gesv<T: Real>(
    n: *const c_int, nrhs: *const c_int, a: *mut T, lda: *const c_int, ipiv: *mut c_int, b: *mut T,
    ldb: *const c_int,
) -> Result<c_int, i32> {
    let n = unsafe { dim(n, 1) }?;
    let nrhs = unsafe { dim(nrhs, 2) }?;
    let lda = unsafe { lead(lda, n, 4) }?;
    let ldb = unsafe { lead(ldb, n, 7) }?;
    if n == 0 {
        return Ok(0);
    }
    if ipiv.is_null() {
        return Err(5);
    }
    let mut am = unsafe { view_mut(a, n, n, lda) };
    let mut perm = vec![0usize; n];
    let mut perm_inv = vec![0usize; n];
    let mut buf = MemBuffer::new(lu_in_place_scratch::<usize, T>(
        n,
        n,
        Par::Seq,
        Default::default(),
    ));
    lu_in_place(
        am.rb_mut(),
        &mut perm,
        &mut perm_inv,
        Par::Seq,
        MemStack::new(&mut buf),
        Default::default(),
    );

    // faer returns the permutation (row i of P^T A is row perm[i] of A); LAPACK wants the
    // sequence of interchanges "swap rows i and ipiv[i]" applied for i = 1..n. The sequence
    // with ipiv[i] >= i that produces a given permutation is unique.
    let mut cur: Vec<usize> = (0..n).collect(); // cur[p] = original row now at position p
    let mut pos: Vec<usize> = (0..n).collect(); // pos[r] = position of original row r
    for i in 0..n {
        let j = pos[perm[i]];
        // SAFETY: ipiv has n elements by contract.
        unsafe { ipiv.add(i).write(as_int(j + 1)) };
        cur.swap(i, j);
        pos[cur[i]] = i;
        pos[cur[j]] = j;
    }
    if let Some(i) = (0..n).find(|&i| am[(i, i)] == T::ZERO) {
        return Ok(as_int(i + 1));
    }
    if nrhs == 0 {
        return Ok(0);
    }
    let mut bm = unsafe { view_mut(b, n, nrhs, ldb) };
    for i in 0..n {
        // SAFETY: written above.
        let j = unsafe { ipiv.add(i).read() } as usize - 1;
        if j != i {
            for c in 0..nrhs {
                let t = bm[(i, c)];
                bm[(i, c)] = bm[(j, c)];
                bm[(j, c)] = t;
            }
        }
    }
    solve_unit_lower_triangular_in_place(am.rb(), bm.rb_mut(), Par::Seq);
    solve_upper_triangular_in_place(am.rb(), bm, Par::Seq);
    Ok(0)
}

/// Which eigenvalues `syevr` returns.
enum Range<T> {
    All,
    Values(T, T),
    Indices(usize, usize),
}

/// Symmetric eigendecomposition (all, by value interval, or by index range).
///
/// # Safety
/// Reference `?syevr` contract.
pub(crate) unsafe fn syevr<T: Real>(
    jobz: *const c_char, range: *const c_char, uplo_: *const c_char, n: *const c_int, a: *mut T,
    lda: *const c_int, vl: *const T, vu: *const T, il: *const c_int, iu: *const c_int,
    m: *mut c_int, w: *mut T, z: *mut T, ldz: *const c_int, isuppz: *mut c_int, work: *mut T,
    lwork: *const c_int, iwork: *mut c_int, liwork: *const c_int,
) -> Result<c_int, i32> {
    let wantz = match unsafe { flag(jobz, 1) }? {
        b'V' => true,
        b'N' => false,
        _ => return Err(1),
    };
    let range = unsafe { flag(range, 2) }?;
    if !matches!(range, b'A' | b'V' | b'I') {
        return Err(2);
    }
    let up = unsafe { uplo(uplo_, 3) }?;
    let n = unsafe { dim(n, 4) }?;
    let lda = unsafe { lead(lda, n, 6) }?;
    let sel = match range {
        b'V' => {
            let (lo, hi) = (unsafe { val(vl, 7) }?, unsafe { val(vu, 8) }?);
            if n > 0 && hi <= lo {
                return Err(8);
            }
            Range::Values(lo, hi)
        }
        b'I' => {
            let lo = unsafe { val(il, 9) }?;
            if lo < 1 || lo as usize > n.max(1) {
                return Err(9);
            }
            let hi = unsafe { val(iu, 10) }?;
            if hi < (n as c_int).min(lo) || hi as usize > n {
                return Err(10);
            }
            Range::Indices(lo as usize, hi as usize)
        }
        _ => Range::All,
    };
    let ldz = unsafe { val(ldz, 15) }?;
    if ldz < 1 || (wantz && (ldz as usize) < n) {
        return Err(15);
    }
    let ldz = ldz as usize;
    let lwork = unsafe { val(lwork, 18) }?;
    let liwork = unsafe { val(liwork, 20) }?;
    let query = lwork == -1 || liwork == -1;
    let (lwmin, liwmin) = ((26 * n).max(1), (10 * n).max(1));
    if !query && (lwork as i64) < lwmin as i64 {
        return Err(18);
    }
    if !query && (liwork as i64) < liwmin as i64 {
        return Err(20);
    }
    if work.is_null() {
        return Err(17);
    }
    if iwork.is_null() {
        return Err(19);
    }
    unsafe {
        put_size(work, lwmin);
        iwork.write(as_int(liwmin));
    }
    if query {
        return Ok(0);
    }
    if m.is_null() {
        return Err(12);
    }
    unsafe { m.write(0) };
    if n == 0 {
        return Ok(0);
    }

    let am = unsafe { view(a as *const T, n, n, lda) };
    let lower = if up == Uplo::Lower {
        am
    } else {
        am.transpose()
    };
    let compute = if wantz {
        ComputeEigenvectors::Yes
    } else {
        ComputeEigenvectors::No
    };
    let mut s = Diag::<T>::zeros(n);
    let mut u = if wantz {
        Mat::<T>::zeros(n, n)
    } else {
        Mat::<T>::zeros(0, 0)
    };
    let mut buf = MemBuffer::new(self_adjoint_evd_scratch::<T>(
        n,
        compute,
        Par::Seq,
        Default::default(),
    ));
    let stack = MemStack::new(&mut buf);
    let uo = if wantz { Some(u.as_mut()) } else { None };
    if self_adjoint_evd(lower, s.as_mut(), uo, Par::Seq, stack, Default::default()).is_err() {
        return Ok(1);
    }
    let s = s.column_vector();
    let chosen: Vec<usize> = match sel {
        Range::All => (0..n).collect(),
        Range::Values(lo, hi) => (0..n).filter(|&i| s[i] > lo && s[i] <= hi).collect(),
        Range::Indices(lo, hi) => (lo - 1..hi).collect(),
    };
    let mm = chosen.len();
    if w.is_null() {
        return Err(13);
    }
    if wantz && z.is_null() && mm > 0 {
        return Err(14);
    }
    for (c, &i) in chosen.iter().enumerate() {
        unsafe { w.add(c).write(s[i]) };
    }
    if wantz && mm > 0 {
        let mut zm = unsafe { view_mut(z, n, mm, ldz) };
        for (c, &i) in chosen.iter().enumerate() {
            for r in 0..n {
                zm[(r, c)] = u[(r, i)];
            }
        }
        let full = mm == n;
        if full && !isuppz.is_null() {
            for (c, &i) in chosen.iter().enumerate() {
                let nz: Vec<usize> = (0..n).filter(|&r| u[(r, i)] != T::ZERO).collect();
                let (first, last) = (
                    nz.first().copied().unwrap_or(0),
                    nz.last().copied().unwrap_or(n - 1),
                );
                unsafe {
                    isuppz.add(2 * c).write(as_int(first + 1));
                    isuppz.add(2 * c + 1).write(as_int(last + 1));
                }
            }
        }
    }
    unsafe { m.write(as_int(mm)) };
    Ok(0)
}

/// Which singular vectors to produce, per LAPACK job letter.
#[derive(Clone, Copy, PartialEq, Eq)]
enum Job {
    All,
    Small,
    Overwrite,
    None,
}

/// # Safety
/// `p` must be null or valid for a read.
unsafe fn job(p: *const c_char, index: i32) -> Result<Job, i32> {
    match unsafe { flag(p, index) }? {
        b'A' => Ok(Job::All),
        b'S' => Ok(Job::Small),
        b'O' => Ok(Job::Overwrite),
        b'N' => Ok(Job::None),
        _ => Err(index),
    }
}

/// The shared SVD computation of `gesdd`/`gesvd` once the arguments are validated: `ju`/`jv`
/// say what to do with the left/right vectors (at most one of them is `Overwrite`).
///
/// # Safety
/// Reference `?gesvd` contract for the array arguments.
unsafe fn svd_core<T: Real>(
    ju: Job, jv: Job, (m, n): (usize, usize), a: *mut T, lda: usize, sv: *mut T, u: *mut T,
    ldu: usize, vt: *mut T, ldvt: usize,
) -> Result<c_int, i32> {
    let mn = m.min(n);
    if mn == 0 {
        return Ok(0);
    }
    let cv = |j: Job| match j {
        Job::All => ComputeSvdVectors::Full,
        Job::None => ComputeSvdVectors::No,
        _ => ComputeSvdVectors::Thin,
    };
    let (cu, cvv) = (cv(ju), cv(jv));
    let ucols = if ju == Job::All { m } else { mn };
    let vcols = if jv == Job::All { n } else { mn };
    let mut uu = Mat::<T>::zeros(
        m,
        if cu == ComputeSvdVectors::No {
            0
        } else {
            ucols
        },
    );
    let mut vv = Mat::<T>::zeros(
        n,
        if cvv == ComputeSvdVectors::No {
            0
        } else {
            vcols
        },
    );
    let mut s = Diag::<T>::zeros(mn);
    let ok = {
        let am = unsafe { view(a as *const T, m, n, lda) };
        let mut buf = MemBuffer::new(svd_scratch::<T>(
            m,
            n,
            cu,
            cvv,
            Par::Seq,
            Default::default(),
        ));
        let uo = (cu != ComputeSvdVectors::No).then(|| uu.as_mut());
        let vo = (cvv != ComputeSvdVectors::No).then(|| vv.as_mut());
        svd(
            am,
            s.as_mut(),
            uo,
            vo,
            Par::Seq,
            MemStack::new(&mut buf),
            Default::default(),
        )
        .is_ok()
    };
    if !ok {
        return Ok(1);
    }
    if sv.is_null() {
        return Err(7);
    }
    let s = s.column_vector();
    for i in 0..mn {
        unsafe { sv.add(i).write(s[i]) };
    }
    let write_u = |dst: MatMut<'_, T>| {
        let mut dst = dst;
        for j in 0..dst.ncols() {
            for i in 0..m {
                dst[(i, j)] = uu[(i, j)];
            }
        }
    };
    let write_vt = |dst: MatMut<'_, T>| {
        let mut dst = dst;
        for j in 0..n {
            for i in 0..dst.nrows() {
                dst[(i, j)] = vv[(j, i)];
            }
        }
    };
    match ju {
        Job::All | Job::Small => write_u(unsafe { view_mut(u, m, ucols, ldu) }),
        Job::Overwrite => write_u(unsafe { view_mut(a, m, mn, lda) }),
        Job::None => {}
    }
    match jv {
        Job::All | Job::Small => write_vt(unsafe { view_mut(vt, vcols, n, ldvt) }),
        Job::Overwrite => write_vt(unsafe { view_mut(a, mn, n, lda) }),
        Job::None => {}
    }
    Ok(0)
}

/// Size arithmetic for the workspace bounds, saturating instead of overflowing.
fn sat(x: u128) -> usize {
    usize::try_from(x)
        .unwrap_or(usize::MAX)
        .min(c_int::MAX as usize)
}

/// SVD, divide-and-conquer driver interface (`jobz` in `A`, `S`, `O`, `N`).
///
/// # Safety
/// Reference `?gesdd` contract.
pub(crate) unsafe fn gesdd<T: Real>(
    jobz: *const c_char, m: *const c_int, n: *const c_int, a: *mut T, lda: *const c_int, s: *mut T,
    u: *mut T, ldu: *const c_int, vt: *mut T, ldvt: *const c_int, work: *mut T,
    lwork: *const c_int,
) -> Result<c_int, i32> {
    let jz = unsafe { job(jobz, 1) }?;
    let m = unsafe { dim(m, 2) }?;
    let n = unsafe { dim(n, 3) }?;
    let lda = unsafe { lead(lda, m, 5) }?;
    let (mn, mx) = (m.min(n), m.max(n));
    let as_ = matches!(jz, Job::All | Job::Small);
    let ldu_v = unsafe { val(ldu, 8) }?;
    let ldu_need = if as_ || (jz == Job::Overwrite && m < n) {
        m
    } else {
        1
    };
    if ldu_v < 1 || (ldu_v as usize) < ldu_need {
        return Err(8);
    }
    let ldvt_v = unsafe { val(ldvt, 10) }?;
    let ldvt_need = match jz {
        Job::All => n,
        Job::Small => mn,
        Job::Overwrite if m >= n => n,
        _ => 1,
    };
    if ldvt_v < 1 || (ldvt_v as usize) < ldvt_need {
        return Err(10);
    }
    let lwork = unsafe { val(lwork, 12) }?;
    let query = lwork == -1;
    let (mn2, mx2) = (mn as u128, mx as u128);
    let minwrk = if mn == 0 {
        1
    } else {
        sat(match jz {
            Job::None => 3 * mn2 + mx2.max(7 * mn2),
            Job::Overwrite => 3 * mn2 + mx2.max(5 * mn2 * mn2 + 4 * mn2),
            _ => 4 * mn2 * mn2 + 6 * mn2 + mx2,
        })
    };
    if !query && (lwork as i64) < minwrk as i64 {
        return Err(12);
    }
    if work.is_null() {
        return Err(11);
    }
    unsafe { put_size(work, minwrk) };
    if query {
        return Ok(0);
    }
    // jobz = 'O': U overwrites A when m >= n, V^T overwrites A otherwise.
    let (ju, jv) = match jz {
        Job::Overwrite if m >= n => (Job::Overwrite, Job::Small),
        Job::Overwrite => (Job::Small, Job::Overwrite),
        j => (j, j),
    };
    unsafe {
        svd_core(
            ju,
            jv,
            (m, n),
            a,
            lda,
            s,
            u,
            ldu_v as usize,
            vt,
            ldvt_v as usize,
        )
    }
}

/// SVD, QR-iteration driver interface (`jobu`, `jobvt` in `A`, `S`, `O`, `N`, not both `O`).
///
/// # Safety
/// Reference `?gesvd` contract.
pub(crate) unsafe fn gesvd<T: Real>(
    jobu: *const c_char, jobvt: *const c_char, m: *const c_int, n: *const c_int, a: *mut T,
    lda: *const c_int, s: *mut T, u: *mut T, ldu: *const c_int, vt: *mut T, ldvt: *const c_int,
    work: *mut T, lwork: *const c_int,
) -> Result<c_int, i32> {
    let ju = unsafe { job(jobu, 1) }?;
    let jv = unsafe { job(jobvt, 2) }?;
    if ju == Job::Overwrite && jv == Job::Overwrite {
        return Err(2);
    }
    let m = unsafe { dim(m, 3) }?;
    let n = unsafe { dim(n, 4) }?;
    let lda = unsafe { lead(lda, m, 6) }?;
    let (mn, mx) = (m.min(n), m.max(n));
    let ldu_v = unsafe { val(ldu, 9) }?;
    let ldu_need = if matches!(ju, Job::All | Job::Small) {
        m
    } else {
        1
    };
    if ldu_v < 1 || (ldu_v as usize) < ldu_need {
        return Err(9);
    }
    let ldvt_v = unsafe { val(ldvt, 11) }?;
    let ldvt_need = match jv {
        Job::All => n,
        Job::Small => mn,
        _ => 1,
    };
    if ldvt_v < 1 || (ldvt_v as usize) < ldvt_need {
        return Err(11);
    }
    let lwork = unsafe { val(lwork, 13) }?;
    let query = lwork == -1;
    let minwrk = if mn == 0 {
        1
    } else {
        sat((3 * mn as u128 + mx as u128).max(5 * mn as u128))
    };
    if !query && (lwork as i64) < minwrk as i64 {
        return Err(13);
    }
    if work.is_null() {
        return Err(12);
    }
    unsafe { put_size(work, minwrk) };
    if query {
        return Ok(0);
    }
    unsafe {
        svd_core(
            ju,
            jv,
            (m, n),
            a,
            lda,
            s,
            u,
            ldu_v as usize,
            vt,
            ldvt_v as usize,
        )
    }
}
