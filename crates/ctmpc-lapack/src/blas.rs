//! Level-2/3 BLAS kernels (`gemm`, `syrk`, `syr2k`, `gemv`, `symv`) on faer's matmul.
//!
//! Each returns `Err(i)` for an invalid argument `i` (1-based, reference BLAS order of checks)
//! before touching any output.

use core::ffi::{c_char, c_int};

use faer::linalg::matmul::matmul;
use faer::linalg::matmul::triangular::{self, BlockStructure};
use faer::reborrow::ReborrowMut;
use faer::{Accum, MatRef, Par};

use crate::common::{
    dim, lead, scale, trans, uplo, val, vec_view, vec_view_mut, view, view_mut, Real, Uplo,
};

/// `op(A)` as an `rows x cols` view of an array stored untransposed as `rows x cols` (or, when
/// `t`, as `cols x rows`).
///
/// # Safety
/// As for [`view`].
unsafe fn op<'a, T>(a: *const T, t: bool, rows: usize, cols: usize, ld: usize) -> MatRef<'a, T> {
    if t {
        unsafe { view(a, cols, rows, ld) }.transpose()
    } else {
        unsafe { view(a, rows, cols, ld) }
    }
}

fn tri_structure(u: Uplo) -> BlockStructure {
    match u {
        Uplo::Upper => BlockStructure::TriangularUpper,
        Uplo::Lower => BlockStructure::TriangularLower,
    }
}

/// `C := alpha op(A) op(B) + beta C`.
///
/// # Safety
/// Reference `?gemm` contract.
pub(crate) unsafe fn gemm<T: Real>(
    transa: *const c_char, transb: *const c_char, m: *const c_int, n: *const c_int,
    k: *const c_int, alpha: *const T, a: *const T, lda: *const c_int, b: *const T,
    ldb: *const c_int, beta: *const T, c: *mut T, ldc: *const c_int,
) -> Result<(), i32> {
    let ta = unsafe { trans(transa, 1) }?;
    let tb = unsafe { trans(transb, 2) }?;
    let m = unsafe { dim(m, 3) }?;
    let n = unsafe { dim(n, 4) }?;
    let k = unsafe { dim(k, 5) }?;
    let alpha = unsafe { val(alpha, 6) }?;
    let lda = unsafe { lead(lda, if ta { k } else { m }, 8) }?;
    let ldb = unsafe { lead(ldb, if tb { n } else { k }, 10) }?;
    let beta = unsafe { val(beta, 11) }?;
    let ldc = unsafe { lead(ldc, m, 13) }?;

    if m == 0 || n == 0 || ((alpha == T::ZERO || k == 0) && beta == T::ONE) {
        return Ok(());
    }
    let mut cm = unsafe { view_mut(c, m, n, ldc) };
    if alpha == T::ZERO || k == 0 {
        scale(cm, None, beta);
        return Ok(());
    }
    let am = unsafe { op(a, ta, m, k, lda) };
    let bm = unsafe { op(b, tb, k, n, ldb) };
    let acc = if beta == T::ZERO {
        Accum::Replace
    } else {
        scale(cm.rb_mut(), None, beta);
        Accum::Add
    };
    matmul(cm, acc, am, bm, alpha, Par::Seq);
    Ok(())
}

/// `C := alpha op(A) op(A)^T + beta C` on one triangle of `C`.
///
/// # Safety
/// Reference `?syrk` contract.
pub(crate) unsafe fn syrk<T: Real>(
    uplo_: *const c_char, trans_: *const c_char, n: *const c_int, k: *const c_int, alpha: *const T,
    a: *const T, lda: *const c_int, beta: *const T, c: *mut T, ldc: *const c_int,
) -> Result<(), i32> {
    let up = unsafe { uplo(uplo_, 1) }?;
    let t = unsafe { trans(trans_, 2) }?;
    let n = unsafe { dim(n, 3) }?;
    let k = unsafe { dim(k, 4) }?;
    let alpha = unsafe { val(alpha, 5) }?;
    let lda = unsafe { lead(lda, if t { k } else { n }, 7) }?;
    let beta = unsafe { val(beta, 8) }?;
    let ldc = unsafe { lead(ldc, n, 10) }?;

    if n == 0 || ((alpha == T::ZERO || k == 0) && beta == T::ONE) {
        return Ok(());
    }
    let mut cm = unsafe { view_mut(c, n, n, ldc) };
    if alpha == T::ZERO || k == 0 {
        scale(cm, Some(up), beta);
        return Ok(());
    }
    let am = unsafe { op(a, t, n, k, lda) };
    let acc = if beta == T::ZERO {
        Accum::Replace
    } else {
        scale(cm.rb_mut(), Some(up), beta);
        Accum::Add
    };
    let r = BlockStructure::Rectangular;
    triangular::matmul(
        cm,
        tri_structure(up),
        acc,
        am,
        r,
        am.transpose(),
        r,
        alpha,
        Par::Seq,
    );
    Ok(())
}

/// `C := alpha op(A) op(B)^T + alpha op(B) op(A)^T + beta C` on one triangle of `C`.
///
/// # Safety
/// Reference `?syr2k` contract.
pub(crate) unsafe fn syr2k<T: Real>(
    uplo_: *const c_char, trans_: *const c_char, n: *const c_int, k: *const c_int, alpha: *const T,
    a: *const T, lda: *const c_int, b: *const T, ldb: *const c_int, beta: *const T, c: *mut T,
    ldc: *const c_int,
) -> Result<(), i32> {
    let up = unsafe { uplo(uplo_, 1) }?;
    let t = unsafe { trans(trans_, 2) }?;
    let n = unsafe { dim(n, 3) }?;
    let k = unsafe { dim(k, 4) }?;
    let alpha = unsafe { val(alpha, 5) }?;
    let nrows = if t { k } else { n };
    let lda = unsafe { lead(lda, nrows, 7) }?;
    let ldb = unsafe { lead(ldb, nrows, 9) }?;
    let beta = unsafe { val(beta, 10) }?;
    let ldc = unsafe { lead(ldc, n, 12) }?;

    if n == 0 || ((alpha == T::ZERO || k == 0) && beta == T::ONE) {
        return Ok(());
    }
    let mut cm = unsafe { view_mut(c, n, n, ldc) };
    if alpha == T::ZERO || k == 0 {
        scale(cm, Some(up), beta);
        return Ok(());
    }
    let am = unsafe { op(a, t, n, k, lda) };
    let bm = unsafe { op(b, t, n, k, ldb) };
    let acc = if beta == T::ZERO {
        Accum::Replace
    } else {
        scale(cm.rb_mut(), Some(up), beta);
        Accum::Add
    };
    let (s, r) = (tri_structure(up), BlockStructure::Rectangular);
    triangular::matmul(
        cm.rb_mut(),
        s,
        acc,
        am,
        r,
        bm.transpose(),
        r,
        alpha,
        Par::Seq,
    );
    triangular::matmul(cm, s, Accum::Add, bm, r, am.transpose(), r, alpha, Par::Seq);
    Ok(())
}

/// `y := alpha op(A) x + beta y`.
///
/// # Safety
/// Reference `?gemv` contract.
pub(crate) unsafe fn gemv<T: Real>(
    trans_: *const c_char, m: *const c_int, n: *const c_int, alpha: *const T, a: *const T,
    lda: *const c_int, x: *const T, incx: *const c_int, beta: *const T, y: *mut T,
    incy: *const c_int,
) -> Result<(), i32> {
    let t = unsafe { trans(trans_, 1) }?;
    let m = unsafe { dim(m, 2) }?;
    let n = unsafe { dim(n, 3) }?;
    let alpha = unsafe { val(alpha, 4) }?;
    let lda = unsafe { lead(lda, m, 6) }?;
    let incx = unsafe { val(incx, 8) }?;
    if incx == 0 {
        return Err(8);
    }
    let beta = unsafe { val(beta, 9) }?;
    let incy = unsafe { val(incy, 11) }?;
    if incy == 0 {
        return Err(11);
    }

    if m == 0 || n == 0 || (alpha == T::ZERO && beta == T::ONE) {
        return Ok(());
    }
    let (lenx, leny) = if t { (m, n) } else { (n, m) };
    let mut ym = unsafe { vec_view_mut(y, leny, incy) };
    if alpha == T::ZERO {
        scale(ym, None, beta);
        return Ok(());
    }
    let am = unsafe { view(a, m, n, lda) };
    let am = if t { am.transpose() } else { am };
    let xm = unsafe { vec_view(x, lenx, incx) };
    let acc = if beta == T::ZERO {
        Accum::Replace
    } else {
        scale(ym.rb_mut(), None, beta);
        Accum::Add
    };
    matmul(ym, acc, am, xm, alpha, Par::Seq);
    Ok(())
}

/// `y := alpha A x + beta y` with `A` symmetric, stored in one triangle.
///
/// # Safety
/// Reference `?symv` contract.
pub(crate) unsafe fn symv<T: Real>(
    uplo_: *const c_char, n: *const c_int, alpha: *const T, a: *const T, lda: *const c_int,
    x: *const T, incx: *const c_int, beta: *const T, y: *mut T, incy: *const c_int,
) -> Result<(), i32> {
    let up = unsafe { uplo(uplo_, 1) }?;
    let n = unsafe { dim(n, 2) }?;
    let alpha = unsafe { val(alpha, 3) }?;
    let lda = unsafe { lead(lda, n, 5) }?;
    let incx = unsafe { val(incx, 7) }?;
    if incx == 0 {
        return Err(7);
    }
    let beta = unsafe { val(beta, 8) }?;
    let incy = unsafe { val(incy, 10) }?;
    if incy == 0 {
        return Err(10);
    }

    if n == 0 || (alpha == T::ZERO && beta == T::ONE) {
        return Ok(());
    }
    let mut ym = unsafe { vec_view_mut(y, n, incy) };
    if alpha == T::ZERO {
        scale(ym, None, beta);
        return Ok(());
    }
    let am = unsafe { view(a, n, n, lda) };
    let xm = unsafe { vec_view(x, n, incx) };
    let acc = if beta == T::ZERO {
        Accum::Replace
    } else {
        scale(ym.rb_mut(), None, beta);
        Accum::Add
    };
    // A = T + S^T where T is the stored triangle (with diagonal) and S its strict part.
    let (full, strict_t) = match up {
        Uplo::Lower => (
            BlockStructure::TriangularLower,
            BlockStructure::StrictTriangularUpper,
        ),
        Uplo::Upper => (
            BlockStructure::TriangularUpper,
            BlockStructure::StrictTriangularLower,
        ),
    };
    let r = BlockStructure::Rectangular;
    triangular::matmul(ym.rb_mut(), r, acc, am, full, xm, r, alpha, Par::Seq);
    triangular::matmul(
        ym,
        r,
        Accum::Add,
        am.transpose(),
        strict_t,
        xm,
        r,
        alpha,
        Par::Seq,
    );
    Ok(())
}
