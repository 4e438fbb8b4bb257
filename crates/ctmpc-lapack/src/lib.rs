//! Pure-Rust providers of the Fortran BLAS/LAPACK symbols that clarabel's PSD cone links.
//!
//! # Why this crate exists
//!
//! clarabel's semidefinite cone (feature `sdp`) calls dense BLAS/LAPACK through the `blas` and
//! `lapack` crates, which only *declare* Fortran symbols such as `dsyevr_`. Enabling the
//! `blas-src`/`lapack-src` dependencies without a provider feature (as the workspace does)
//! leaves those symbols undefined, and a fresh machine has no system BLAS to resolve them. This
//! crate defines them, as `#[no_mangle] extern "C"` functions, on top of
//! [`faer`] 0.21 — the same faer clarabel's `faer-sparse` feature already uses, so the tree
//! keeps a single faer (`cargo tree -i faer` shows only 0.21.x).
//!
//! # Using it
//!
//! An unused dependency is not linked, so every crate (library, binary, test or example) that
//! solves SDPs with clarabel must name this crate once:
//!
//! ```ignore
//! use ctmpc_lapack as _; // provides dsyevr_, dgesdd_, ... for clarabel's PSD cone
//! ```
//!
//! # Symbols
//!
//! For `f64` and their `f32` twins (clarabel instantiates its dense engines for both):
//!
//! | BLAS | LAPACK |
//! | --- | --- |
//! | [`dgemm_`] [`sgemm_`] | [`dpotrf_`] [`spotrf_`] |
//! | [`dsyrk_`] [`ssyrk_`] | [`dpotrs_`] [`spotrs_`] |
//! | [`dsyr2k_`] [`ssyr2k_`] | [`dsyevr_`] [`ssyevr_`] |
//! | [`dgemv_`] [`sgemv_`] | [`dgesdd_`] [`sgesdd_`] |
//! | [`dsymv_`] [`ssymv_`] | [`dgesvd_`] [`sgesvd_`] |
//! | | [`dgesv_`] [`sgesv_`] |
//!
//! This is exactly the set in clarabel 0.11's `algebra/dense/blas/traits.rs`.
//!
//! # ABI conventions (as reference BLAS/LAPACK)
//!
//! * Every argument is passed by pointer (`*const c_int`, `*const f64`, `*const c_char`, ...),
//!   with the prototypes of `blas-sys` 0.7 / `lapack-sys` 0.14. These declare no hidden
//!   Fortran string-length arguments for the routines above, so none are declared here (a
//!   gfortran-style caller that appends them is harmless: trailing C arguments are ignored).
//! * Matrices are column-major with a leading dimension `ld >= max(1, rows)`; padding rows
//!   between `rows` and `ld` are never read nor written.
//! * Flags (`trans`, `uplo`, `jobz`, `range`, `jobu`, `jobvt`) accept upper or lower case;
//!   `'C'` means transpose (real data).
//! * `info`: `-i` when argument `i` is invalid (checked in reference order, before any output
//!   is written), positive for numerical failure (`potrf`: order of the failing minor; `gesv`:
//!   index of the exactly-zero pivot), 0 on success.
//! * Workspace queries: `lwork = -1` (and for `syevr` also `liwork = -1`) only writes the
//!   required size to `work[0]` (`iwork[0]`); otherwise a `lwork` below the reference minimum
//!   is argument error, as in LAPACK.
//! * `beta = 0` in `gemm`/`syrk`/`syr2k`/`gemv`/`symv` overwrites the output without reading
//!   it (NaN there does not propagate); `alpha = 0` does not read `A`/`B`/`x`.
//! * `syrk`/`syr2k` write only the `uplo` triangle of `C`; `potrf`/`potrs`/`symv` read only the
//!   `uplo` triangle of `A`, and `potrf` writes only that triangle.
//!
//! # Deviations from reference LAPACK
//!
//! * Bad arguments do not call `XERBLA` (which prints and stops the program): BLAS routines
//!   return with outputs untouched, LAPACK routines set `info`; both record the error for
//!   [`take_last_error`].
//! * Panics (a failed assertion inside faer or this crate, a capacity overflow) are caught at
//!   the boundary: BLAS routines record [`FfiError::Internal`], LAPACK routines return
//!   [`INFO_INTERNAL_ERROR`]. With `panic = "abort"` they cannot be caught, and running out
//!   of memory aborts (Rust's allocation-failure handler) in either case.
//! * `syevr` with `range = 'V'`/`'I'` computes the full decomposition and then selects, so
//!   it costs as much as `range = 'A'` (LAPACK uses bisection and inverse iteration).
//! * `work`/`iwork` are used only for the workspace-query protocol: the routines allocate
//!   their own scratch (faer `MemBuffer`s and small matrices), never relying on the caller's
//!   arrays being larger than the documented minimum. Reported sizes are the reference
//!   minima (`syevr`: `26n`, `10n`; `gesdd`: the LAPACK 3.7+ `minwrk` per `jobz`; `gesvd`:
//!   `max(3 min(m,n) + max(m,n), 5 min(m,n))`), rounded up when stored as `f32`. `gesdd`'s
//!   `iwork` is never accessed; `gesvd` does not return unconverged superdiagonals in
//!   `work[1..]`.
//! * `syevr`: `abstol` is ignored (faer's tridiagonal QR / divide and conquer is used at full
//!   accuracy); `A` is left unchanged (LAPACK destroys its triangle); `isuppz` holds the
//!   actual first/last non-zero row of each eigenvector and is written only when all `n`
//!   eigenpairs are returned (LAPACK fills it only for that case too).
//! * `gesdd`/`gesvd`: `A` is left unchanged unless a job is `'O'` (LAPACK destroys it).
//! * Non-convergence inside faer's eigen/SVD solvers returns `info = 1` (LAPACK returns a
//!   count of unconverged elements there).
//! * `potrf` with `info > 0` leaves `A` unchanged (LAPACK leaves the partial factor).
//! * `gesv` on an exactly singular matrix: the entries of `L` below a zero pivot may be
//!   infinite/NaN (LAPACK skips that column's scaling); `info`, `ipiv` and `U` are as LAPACK.
//! * Everything runs sequentially (`Par::Seq`); results are not bit-identical to reference
//!   LAPACK (different algorithms), only equal to rounding.
//!
//! # Feature `system-openblas`
//!
//! Off by default. When on, this crate exports **nothing** and instead links the system
//! OpenBLAS through `openblas-src` (features `system`), which then provides all the symbols
//! above. It needs `libopenblas` (with LAPACK) installed where the final binary is linked,
//! e.g. Debian's `libopenblas-dev`; `pkg-config` is consulted when present, otherwise
//! `-lopenblas` is passed to the linker. `openblas-src` is pulled in with its `rustls` feature
//! only because its build helper (`openblas-build` 0.10.16) refuses to compile without a TLS
//! backend; with `system` nothing is downloaded or compiled from source. The feature is not
//! exercised by CI (`cargo check --features system-openblas` passes; linking needs the
//! library). Without features, building this crate needs no system library.

#![cfg_attr(feature = "system-openblas", allow(unused_extern_crates))]

#[cfg(feature = "system-openblas")]
extern crate openblas_src;

#[cfg(not(feature = "system-openblas"))]
mod blas;
#[cfg(not(feature = "system-openblas"))]
mod common;
#[cfg(not(feature = "system-openblas"))]
mod exports;
#[cfg(not(feature = "system-openblas"))]
mod lapack;

#[cfg(not(feature = "system-openblas"))]
pub use common::{take_last_error, FfiError, INFO_INTERNAL_ERROR};
#[cfg(not(feature = "system-openblas"))]
pub use exports::*;
