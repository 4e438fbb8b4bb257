//! Shared plumbing: the scalar trait, argument reading, raw-pointer views, error reporting and
//! the panic guard that keeps unwinding from crossing the FFI boundary.

use core::ffi::{c_char, c_int};
use core::ptr::NonNull;
use std::cell::Cell;
use std::panic::{catch_unwind, AssertUnwindSafe};

use faer::{MatMut, MatRef};

/// `info` value returned by a LAPACK routine when an internal panic was caught (a failed
/// assertion inside faer or this crate, a capacity overflow). No reference LAPACK routine has a
/// 1000th argument, so the value cannot be confused with a bad-argument report.
pub const INFO_INTERNAL_ERROR: c_int = -1000;

/// What went wrong in the last routine that failed on the calling thread.
///
/// Reference BLAS reports a bad argument through `XERBLA`, which prints a message and stops the
/// program. Stopping a Rust program from inside a solver is not acceptable, so the routines of
/// this crate return without touching their outputs and record the error here instead; read it
/// with [`take_last_error`]. LAPACK routines additionally report through `info` as usual.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum FfiError {
    /// Argument number `index` (1-based, as `XERBLA` numbers them) of `routine` was invalid.
    BadArgument {
        /// Fortran symbol name of the routine, e.g. `"dgemm_"`.
        routine: &'static str,
        /// 1-based position of the offending argument.
        index: i32,
    },
    /// An internal panic was caught at the FFI boundary; outputs may be partially written.
    Internal {
        /// Fortran symbol name of the routine, e.g. `"dsyevr_"`.
        routine: &'static str,
    },
}

thread_local! {
    static LAST_ERROR: Cell<Option<FfiError>> = const { Cell::new(None) };
}

/// Returns and clears the last error recorded on the calling thread (see [`FfiError`]).
///
/// Successful calls do not clear it, so a `None` after a sequence of calls means that none of
/// them failed.
pub fn take_last_error() -> Option<FfiError> {
    LAST_ERROR.with(|c| c.take())
}

fn record(err: FfiError) {
    LAST_ERROR.with(|c| c.set(Some(err)));
}

/// Runs a BLAS body (no `info` argument): bad arguments and panics are recorded, never
/// propagated.
pub(crate) fn blas_guard(routine: &'static str, body: impl FnOnce() -> Result<(), i32>) {
    match catch_unwind(AssertUnwindSafe(body)) {
        Ok(Ok(())) => {}
        Ok(Err(index)) => record(FfiError::BadArgument { routine, index }),
        Err(_) => record(FfiError::Internal { routine }),
    }
}

/// Runs a LAPACK body and writes its `info`: `Ok(v)` gives `info = v` (0 or a positive numerical
/// failure code), `Err(i)` gives `info = -i`, a panic gives [`INFO_INTERNAL_ERROR`].
///
/// # Safety
/// `info` must be null or valid for a write of one `c_int`.
pub(crate) unsafe fn lapack_guard(
    routine: &'static str, info: *mut c_int, body: impl FnOnce() -> Result<c_int, i32>,
) {
    let code = match catch_unwind(AssertUnwindSafe(body)) {
        Ok(Ok(v)) => v,
        Ok(Err(index)) => {
            record(FfiError::BadArgument { routine, index });
            -index
        }
        Err(_) => {
            record(FfiError::Internal { routine });
            INFO_INTERNAL_ERROR
        }
    };
    if !info.is_null() {
        // SAFETY: non-null and valid for writes by the caller's contract.
        unsafe { info.write(code) };
    }
}

/// The floating-point types the routines are generic over (`f32` for `s*`, `f64` for `d*`).
pub(crate) trait Real:
    faer_traits::RealField
    + Copy
    + PartialOrd
    + core::ops::Mul<Output = Self>
    + core::ops::Add<Output = Self>
    + core::ops::Sub<Output = Self>
    + core::ops::Neg<Output = Self>
{
    const ZERO: Self;
    const ONE: Self;
    /// A workspace size as a float, rounded up so that reading it back never under-allocates.
    fn from_count(n: usize) -> Self;
    /// `true` for finite values (not NaN, not infinite).
    fn finite(self) -> bool;
}

impl Real for f64 {
    const ZERO: Self = 0.0;
    const ONE: Self = 1.0;
    fn from_count(n: usize) -> Self {
        n as f64
    }
    fn finite(self) -> bool {
        self.is_finite()
    }
}

impl Real for f32 {
    const ZERO: Self = 0.0;
    const ONE: Self = 1.0;
    fn from_count(n: usize) -> Self {
        let x = n as f32;
        if (x as f64) < n as f64 {
            f32::from_bits(x.to_bits() + 1)
        } else {
            x
        }
    }
    fn finite(self) -> bool {
        self.is_finite()
    }
}

/// Reads a flag character, upper-cased (Fortran flags are case-insensitive).
///
/// # Safety
/// `p` must be null or valid for a read.
pub(crate) unsafe fn flag(p: *const c_char, index: i32) -> Result<u8, i32> {
    if p.is_null() {
        return Err(index);
    }
    // SAFETY: non-null, valid by contract.
    Ok((unsafe { p.read() } as u8).to_ascii_uppercase())
}

/// Reads a scalar argument passed by reference; a null pointer is a bad argument.
///
/// # Safety
/// `p` must be null or valid for a read.
pub(crate) unsafe fn val<T: Copy>(p: *const T, index: i32) -> Result<T, i32> {
    if p.is_null() {
        Err(index)
    } else {
        // SAFETY: non-null, valid by contract.
        Ok(unsafe { p.read() })
    }
}

/// Reads a dimension: negative is a bad argument.
///
/// # Safety
/// `p` must be null or valid for a read.
pub(crate) unsafe fn dim(p: *const c_int, index: i32) -> Result<usize, i32> {
    let v = unsafe { val(p, index) }?;
    usize::try_from(v).map_err(|_| index)
}

/// Reads a leading dimension and checks `ld >= max(1, rows)`.
///
/// # Safety
/// `p` must be null or valid for a read.
pub(crate) unsafe fn lead(p: *const c_int, rows: usize, index: i32) -> Result<usize, i32> {
    let v = unsafe { val(p, index) }?;
    match usize::try_from(v) {
        Ok(ld) if ld >= rows.max(1) => Ok(ld),
        _ => Err(index),
    }
}

/// A column-major `nrows x ncols` view with column stride `ld`. Empty views never dereference
/// `ptr`, which may then be null or dangling.
///
/// # Safety
/// For a non-empty view, `ptr` must be valid for reads of the `ld`-strided matrix for `'a`.
pub(crate) unsafe fn view<'a, T>(
    ptr: *const T, nrows: usize, ncols: usize, ld: usize,
) -> MatRef<'a, T> {
    let ptr = if nrows == 0 || ncols == 0 || ptr.is_null() {
        NonNull::<T>::dangling().as_ptr() as *const T
    } else {
        ptr
    };
    // SAFETY: by contract; `ld` fits in isize because it came from a c_int.
    unsafe { MatRef::from_raw_parts(ptr, nrows, ncols, 1, ld as isize) }
}

/// Mutable counterpart of [`view`].
///
/// # Safety
/// For a non-empty view, `ptr` must be valid for reads and writes of the `ld`-strided matrix
/// for `'a`, and nothing else may access those elements meanwhile.
pub(crate) unsafe fn view_mut<'a, T>(
    ptr: *mut T, nrows: usize, ncols: usize, ld: usize,
) -> MatMut<'a, T> {
    let ptr = if nrows == 0 || ncols == 0 || ptr.is_null() {
        NonNull::<T>::dangling().as_ptr()
    } else {
        ptr
    };
    // SAFETY: by contract.
    unsafe { MatMut::from_raw_parts_mut(ptr, nrows, ncols, 1, ld as isize) }
}

/// Base pointer and stride of a BLAS strided vector of `len` elements with increment `inc`
/// (negative increments walk the array backwards, as in reference BLAS).
pub(crate) fn strided<T>(ptr: *const T, len: usize, inc: c_int) -> (*const T, isize) {
    let inc = inc as isize;
    if inc < 0 && len > 0 {
        let back = (len as isize - 1) * -inc;
        (ptr.wrapping_offset(back), inc)
    } else {
        (ptr, inc)
    }
}

/// A strided vector as an `len x 1` view.
///
/// # Safety
/// As for [`view`], for the strided elements.
pub(crate) unsafe fn vec_view<'a, T>(ptr: *const T, len: usize, inc: c_int) -> MatRef<'a, T> {
    let (base, stride) = strided(ptr, len, inc);
    let base = if len == 0 || base.is_null() {
        NonNull::<T>::dangling().as_ptr() as *const T
    } else {
        base
    };
    // SAFETY: by contract.
    unsafe { MatRef::from_raw_parts(base, len, 1, stride, 1) }
}

/// Mutable counterpart of [`vec_view`].
///
/// # Safety
/// As for [`view_mut`], for the strided elements.
pub(crate) unsafe fn vec_view_mut<'a, T>(ptr: *mut T, len: usize, inc: c_int) -> MatMut<'a, T> {
    let (base, stride) = strided(ptr as *const T, len, inc);
    let base = if len == 0 || base.is_null() {
        NonNull::<T>::dangling().as_ptr()
    } else {
        base as *mut T
    };
    // SAFETY: by contract.
    unsafe { MatMut::from_raw_parts_mut(base, len, 1, stride, 1) }
}

/// Which triangle of a square matrix a routine references.
#[derive(Clone, Copy, PartialEq, Eq)]
pub(crate) enum Uplo {
    Upper,
    Lower,
}

/// Parses `uplo` (`'U'`/`'L'`, any case).
///
/// # Safety
/// `p` must be null or valid for a read.
pub(crate) unsafe fn uplo(p: *const c_char, index: i32) -> Result<Uplo, i32> {
    match unsafe { flag(p, index) }? {
        b'U' => Ok(Uplo::Upper),
        b'L' => Ok(Uplo::Lower),
        _ => Err(index),
    }
}

/// Parses `trans` (`'N'` gives `false`; `'T'` and `'C'` give `true`: real data, so the
/// conjugate transpose is the transpose).
///
/// # Safety
/// `p` must be null or valid for a read.
pub(crate) unsafe fn trans(p: *const c_char, index: i32) -> Result<bool, i32> {
    match unsafe { flag(p, index) }? {
        b'N' => Ok(false),
        b'T' | b'C' => Ok(true),
        _ => Err(index),
    }
}

/// `C := beta * C` on the whole matrix or one triangle; `beta = 0` writes zeros without reading
/// `C` (so NaN in `C` does not propagate), `beta = 1` leaves `C` untouched.
pub(crate) fn scale<T: Real>(mut c: MatMut<'_, T>, tri: Option<Uplo>, beta: T) {
    if beta == T::ONE {
        return;
    }
    let (m, n) = (c.nrows(), c.ncols());
    for j in 0..n {
        let (lo, hi) = match tri {
            None => (0, m),
            Some(Uplo::Upper) => (0, (j + 1).min(m)),
            Some(Uplo::Lower) => (j.min(m), m),
        };
        for i in lo..hi {
            let x = &mut c[(i, j)];
            *x = if beta == T::ZERO { T::ZERO } else { beta * *x };
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn panics_are_caught_and_reported() {
        let _ = take_last_error();
        blas_guard("xtest_", || panic!("deliberate"));
        assert_eq!(
            take_last_error(),
            Some(FfiError::Internal { routine: "xtest_" })
        );
        let mut info = 0;
        // SAFETY: `info` is a valid local.
        unsafe { lapack_guard("ytest_", &mut info, || panic!("deliberate")) };
        assert_eq!(info, INFO_INTERNAL_ERROR);
        unsafe { lapack_guard("ytest_", &mut info, || Err(3)) };
        assert_eq!(info, -3);
        assert_eq!(
            take_last_error(),
            Some(FfiError::BadArgument {
                routine: "ytest_",
                index: 3
            })
        );
        unsafe { lapack_guard("ytest_", &mut info, || Ok(2)) };
        assert_eq!(info, 2);
        assert_eq!(take_last_error(), None);
    }

    #[test]
    fn f32_workspace_sizes_round_up() {
        let n = (1usize << 24) + 1; // not representable in f32
        assert!(f32::from_count(n) as f64 >= n as f64);
        assert_eq!(f64::from_count(n), n as f64);
    }
}
