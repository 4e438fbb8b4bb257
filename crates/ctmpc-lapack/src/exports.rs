//! The exported Fortran symbols, generated once per precision (`s*` for `f32`, `d*` for `f64`).
//!
//! Every symbol is a thin `extern "C"` shim: it runs the generic kernel from [`crate::blas`] or
//! [`crate::lapack`] under a panic guard, records bad arguments (BLAS) or writes `info`
//! (LAPACK). Hidden Fortran string-length arguments are not declared: the `blas-sys` and
//! `lapack-sys` prototypes clarabel calls through do not pass them for these routines, and on
//! the C ABIs of all supported targets extra trailing arguments from a gfortran-style caller
//! are simply ignored by the callee.

use core::ffi::{c_char, c_int};

use crate::common::{blas_guard, lapack_guard};
use crate::{blas, lapack};

/// The `# Safety` text shared by every exported routine.
macro_rules! safety {
    () => {
        "Every pointer must be valid as the reference BLAS/LAPACK documentation of this routine \
         requires: scalars readable, arrays of the documented extent (column-major with the given \
         leading dimensions) readable or, for outputs, writable, output arrays not aliasing the \
         inputs. Arrays whose extent is zero (a zero dimension, an unused job) are not touched and \
         may be null. Invalid scalar values are reported (never undefined behaviour); invalid \
         pointers or too-short arrays are undefined behaviour, exactly as with reference LAPACK."
    };
}

macro_rules! export {
    (
        $T:ty, $p:literal,
        $gemm:ident, $syrk:ident, $syr2k:ident, $gemv:ident, $symv:ident,
        $potrf:ident, $potrs:ident, $gesv:ident, $syevr:ident, $gesdd:ident, $gesvd:ident
    ) => {
        #[doc = concat!("BLAS `", stringify!($gemm), "`: `C := alpha op(A) op(B) + beta C` (", $p, ").")]
        ///
        /// `op(X)` is `X` for `'N'` and `X^T` for `'T'`/`'C'` (any case); `beta = 0` overwrites
        /// `C` without reading it; `alpha = 0` or `k = 0` do not read `A`/`B`. Bad arguments are
        /// recorded for [`take_last_error`](crate::take_last_error) and leave `C` untouched.
        ///
        /// # Safety
        #[doc = safety!()]
        #[no_mangle]
        pub unsafe extern "C" fn $gemm(
            transa: *const c_char,
            transb: *const c_char,
            m: *const c_int,
            n: *const c_int,
            k: *const c_int,
            alpha: *const $T,
            a: *const $T,
            lda: *const c_int,
            b: *const $T,
            ldb: *const c_int,
            beta: *const $T,
            c: *mut $T,
            ldc: *const c_int,
        ) {
            blas_guard(stringify!($gemm), || unsafe {
                blas::gemm(transa, transb, m, n, k, alpha, a, lda, b, ldb, beta, c, ldc)
            })
        }

        #[doc = concat!("BLAS `", stringify!($syrk), "`: `C := alpha op(A) op(A)^T + beta C` on the `uplo` triangle (", $p, ").")]
        ///
        /// `op(A)` is `A` (`n x k`) for `'N'` and `A^T` (`A` is `k x n`) for `'T'`/`'C'`. The
        /// other triangle of `C` is neither read nor written; `beta = 0` does not read `C`.
        ///
        /// # Safety
        #[doc = safety!()]
        #[no_mangle]
        pub unsafe extern "C" fn $syrk(
            uplo: *const c_char,
            trans: *const c_char,
            n: *const c_int,
            k: *const c_int,
            alpha: *const $T,
            a: *const $T,
            lda: *const c_int,
            beta: *const $T,
            c: *mut $T,
            ldc: *const c_int,
        ) {
            blas_guard(stringify!($syrk), || unsafe {
                blas::syrk(uplo, trans, n, k, alpha, a, lda, beta, c, ldc)
            })
        }

        #[doc = concat!("BLAS `", stringify!($syr2k), "`: `C := alpha (op(A) op(B)^T + op(B) op(A)^T) + beta C` on the `uplo` triangle (", $p, ").")]
        ///
        /// Conventions as for the `syrk` routine of the same precision.
        ///
        /// # Safety
        #[doc = safety!()]
        #[no_mangle]
        pub unsafe extern "C" fn $syr2k(
            uplo: *const c_char,
            trans: *const c_char,
            n: *const c_int,
            k: *const c_int,
            alpha: *const $T,
            a: *const $T,
            lda: *const c_int,
            b: *const $T,
            ldb: *const c_int,
            beta: *const $T,
            c: *mut $T,
            ldc: *const c_int,
        ) {
            blas_guard(stringify!($syr2k), || unsafe {
                blas::syr2k(uplo, trans, n, k, alpha, a, lda, b, ldb, beta, c, ldc)
            })
        }

        #[doc = concat!("BLAS `", stringify!($gemv), "`: `y := alpha op(A) x + beta y` (", $p, ").")]
        ///
        /// Increments may be negative (the vector is walked backwards, as in reference BLAS);
        /// zero increments are bad arguments.
        ///
        /// # Safety
        #[doc = safety!()]
        #[no_mangle]
        pub unsafe extern "C" fn $gemv(
            trans: *const c_char,
            m: *const c_int,
            n: *const c_int,
            alpha: *const $T,
            a: *const $T,
            lda: *const c_int,
            x: *const $T,
            incx: *const c_int,
            beta: *const $T,
            y: *mut $T,
            incy: *const c_int,
        ) {
            blas_guard(stringify!($gemv), || unsafe {
                blas::gemv(trans, m, n, alpha, a, lda, x, incx, beta, y, incy)
            })
        }

        #[doc = concat!("BLAS `", stringify!($symv), "`: `y := alpha A x + beta y`, `A` symmetric in its `uplo` triangle (", $p, ").")]
        ///
        /// The other triangle of `A` is not read.
        ///
        /// # Safety
        #[doc = safety!()]
        #[no_mangle]
        pub unsafe extern "C" fn $symv(
            uplo: *const c_char,
            n: *const c_int,
            alpha: *const $T,
            a: *const $T,
            lda: *const c_int,
            x: *const $T,
            incx: *const c_int,
            beta: *const $T,
            y: *mut $T,
            incy: *const c_int,
        ) {
            blas_guard(stringify!($symv), || unsafe {
                blas::symv(uplo, n, alpha, a, lda, x, incx, beta, y, incy)
            })
        }

        #[doc = concat!("LAPACK `", stringify!($potrf), "`: Cholesky `A = L L^T` (`'L'`) or `A = U^T U` (`'U'`) in place (", $p, ").")]
        ///
        /// `info = k > 0`: the leading minor of order `k` is not positive definite (a NaN
        /// pivot counts as such); `A` is then left unchanged. The other triangle is never
        /// touched.
        ///
        /// # Safety
        #[doc = safety!()]
        #[no_mangle]
        pub unsafe extern "C" fn $potrf(
            uplo: *const c_char,
            n: *const c_int,
            a: *mut $T,
            lda: *const c_int,
            info: *mut c_int,
        ) {
            unsafe { lapack_guard(stringify!($potrf), info, || lapack::potrf(uplo, n, a, lda)) }
        }

        #[doc = concat!("LAPACK `", stringify!($potrs), "`: solves `A X = B` with the factor computed by `potrf` (", $p, ").")]
        ///
        /// # Safety
        #[doc = safety!()]
        #[no_mangle]
        pub unsafe extern "C" fn $potrs(
            uplo: *const c_char,
            n: *const c_int,
            nrhs: *const c_int,
            a: *const $T,
            lda: *const c_int,
            b: *mut $T,
            ldb: *const c_int,
            info: *mut c_int,
        ) {
            unsafe {
                lapack_guard(stringify!($potrs), info, || lapack::potrs(uplo, n, nrhs, a, lda, b, ldb))
            }
        }

        #[doc = concat!("LAPACK `", stringify!($gesv), "`: LU with partial pivoting `A = P L U` and solve `A X = B` (", $p, ").")]
        ///
        /// On exit `A` holds `L` (unit diagonal implied) and `U`, `ipiv` the 1-based row
        /// interchanges. `info = i > 0`: `U(i,i)` is exactly zero and `B` is not touched.
        ///
        /// # Safety
        #[doc = safety!()]
        #[no_mangle]
        pub unsafe extern "C" fn $gesv(
            n: *const c_int,
            nrhs: *const c_int,
            a: *mut $T,
            lda: *const c_int,
            ipiv: *mut c_int,
            b: *mut $T,
            ldb: *const c_int,
            info: *mut c_int,
        ) {
            unsafe {
                lapack_guard(stringify!($gesv), info, || lapack::gesv(n, nrhs, a, lda, ipiv, b, ldb))
            }
        }

        #[doc = concat!("LAPACK `", stringify!($syevr), "`: eigenvalues (ascending) and optionally orthonormal eigenvectors of a symmetric matrix (", $p, ").")]
        ///
        /// `range` `'A'` (all), `'V'` (eigenvalues in `(vl, vu]`) and `'I'` (the `il`-th to
        /// `iu`-th smallest) are supported. `abstol` is ignored. `lwork = -1` or `liwork = -1`
        /// is a workspace query answered in `work[0]`/`iwork[0]` (`max(1, 26n)`,
        /// `max(1, 10n)`, the reference minima). `A` is not modified.
        ///
        /// # Safety
        #[doc = safety!()]
        #[no_mangle]
        pub unsafe extern "C" fn $syevr(
            jobz: *const c_char,
            range: *const c_char,
            uplo: *const c_char,
            n: *const c_int,
            a: *mut $T,
            lda: *const c_int,
            vl: *const $T,
            vu: *const $T,
            il: *const c_int,
            iu: *const c_int,
            abstol: *const $T,
            m: *mut c_int,
            w: *mut $T,
            z: *mut $T,
            ldz: *const c_int,
            isuppz: *mut c_int,
            work: *mut $T,
            lwork: *const c_int,
            iwork: *mut c_int,
            liwork: *const c_int,
            info: *mut c_int,
        ) {
            let _ = abstol;
            unsafe {
                lapack_guard(stringify!($syevr), info, || {
                    lapack::syevr(
                        jobz, range, uplo, n, a, lda, vl, vu, il, iu, m, w, z, ldz, isuppz, work, lwork, iwork,
                        liwork,
                    )
                })
            }
        }

        #[doc = concat!("LAPACK `", stringify!($gesdd), "`: singular value decomposition `A = U diag(s) V^T`, `s` descending (", $p, ").")]
        ///
        /// `jobz` `'A'`, `'S'`, `'O'`, `'N'` as in LAPACK. `lwork = -1` is a workspace query
        /// answered in `work[0]` with the reference minimum; `iwork` is never accessed. `A` is
        /// left unchanged unless `jobz = 'O'`.
        ///
        /// # Safety
        #[doc = safety!()]
        #[no_mangle]
        pub unsafe extern "C" fn $gesdd(
            jobz: *const c_char,
            m: *const c_int,
            n: *const c_int,
            a: *mut $T,
            lda: *const c_int,
            s: *mut $T,
            u: *mut $T,
            ldu: *const c_int,
            vt: *mut $T,
            ldvt: *const c_int,
            work: *mut $T,
            lwork: *const c_int,
            iwork: *mut c_int,
            info: *mut c_int,
        ) {
            let _ = iwork;
            unsafe {
                lapack_guard(stringify!($gesdd), info, || {
                    lapack::gesdd(jobz, m, n, a, lda, s, u, ldu, vt, ldvt, work, lwork)
                })
            }
        }

        #[doc = concat!("LAPACK `", stringify!($gesvd), "`: singular value decomposition `A = U diag(s) V^T`, `s` descending (", $p, ").")]
        ///
        /// `jobu`/`jobvt` `'A'`, `'S'`, `'O'`, `'N'` (not both `'O'`) as in LAPACK.
        /// `lwork = -1` is a workspace query answered in `work[0]` with the reference minimum.
        /// `A` is left unchanged unless a job is `'O'`; `work[1..]` is not filled.
        ///
        /// # Safety
        #[doc = safety!()]
        #[no_mangle]
        pub unsafe extern "C" fn $gesvd(
            jobu: *const c_char,
            jobvt: *const c_char,
            m: *const c_int,
            n: *const c_int,
            a: *mut $T,
            lda: *const c_int,
            s: *mut $T,
            u: *mut $T,
            ldu: *const c_int,
            vt: *mut $T,
            ldvt: *const c_int,
            work: *mut $T,
            lwork: *const c_int,
            info: *mut c_int,
        ) {
            unsafe {
                lapack_guard(stringify!($gesvd), info, || {
                    lapack::gesvd(jobu, jobvt, m, n, a, lda, s, u, ldu, vt, ldvt, work, lwork)
                })
            }
        }
    };
}

export!(
    f64,
    "double precision",
    dgemm_,
    dsyrk_,
    dsyr2k_,
    dgemv_,
    dsymv_,
    dpotrf_,
    dpotrs_,
    dgesv_,
    dsyevr_,
    dgesdd_,
    dgesvd_
);
export!(
    f32,
    "single precision",
    sgemm_,
    ssyrk_,
    ssyr2k_,
    sgemv_,
    ssymv_,
    spotrf_,
    spotrs_,
    sgesv_,
    ssyevr_,
    sgesdd_,
    sgesvd_
);
