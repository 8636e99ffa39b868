//! The panic boundary (rustls-ffi style): every exported function runs its body
//! inside [`catch`], which turns a panic into the return type's typed fallback
//! ([`PanicFallback`]) and records the panic message as the context's last
//! error. Unwinding never crosses `extern "C"` (that would abort the game), which
//! is why the release profile keeps `panic = "unwind"`.

use super::api::check_out;
use super::context::VrpContext;
use super::status::{FfiError, VrpStatus};
use std::any::Any;
use std::ffi::c_char;
use std::panic::{catch_unwind, AssertUnwindSafe};

/// What an exported function returns when its body panicked.
pub(crate) trait PanicFallback {
    fn panic_fallback() -> Self;
}

impl PanicFallback for VrpStatus {
    fn panic_fallback() -> Self {
        VrpStatus::Panic
    }
}

impl PanicFallback for () {
    fn panic_fallback() -> Self {}
}

impl PanicFallback for u32 {
    fn panic_fallback() -> Self {
        0
    }
}

impl PanicFallback for i64 {
    fn panic_fallback() -> Self {
        0
    }
}

impl PanicFallback for *const c_char {
    fn panic_fallback() -> Self {
        std::ptr::null()
    }
}

pub(crate) fn panic_message(payload: &(dyn Any + Send)) -> &str {
    if let Some(s) = payload.downcast_ref::<&'static str>() {
        s
    } else if let Some(s) = payload.downcast_ref::<String>() {
        s
    } else {
        "(non-string panic payload)"
    }
}

/// Runs `body`; on a panic returns `T::panic_fallback()` and, when `ctx` is not
/// NULL, stores "`function` panicked: message" as its last error.
///
/// # Safety
/// `ctx` must be NULL or a live context from `vrp_context_create`.
pub(crate) unsafe fn catch<T: PanicFallback>(
    ctx: *const VrpContext,
    function: &'static str,
    body: impl FnOnce() -> T,
) -> T {
    match catch_unwind(AssertUnwindSafe(body)) {
        Ok(v) => v,
        Err(payload) => {
            // Nothing below may panic again: set_error recovers from poisoning.
            if let Some(c) = unsafe { ctx.as_ref() } {
                c.set_error(&format!(
                    "{function} panicked: {}",
                    panic_message(payload.as_ref())
                ));
            }
            T::panic_fallback()
        }
    }
}

/// The usual shape of an exported function taking a context: panic boundary,
/// NULL check of the context, then `body(&ctx)`; an `Err` is stored as the last
/// error and its code returned.
///
/// # Safety
/// `ctx` must be NULL or a live context from `vrp_context_create`.
pub(crate) unsafe fn with_context(
    ctx: *const VrpContext,
    function: &'static str,
    body: impl FnOnce(&VrpContext) -> Result<(), FfiError>,
) -> VrpStatus {
    unsafe {
        catch(ctx, function, || {
            let Some(c) = ctx.as_ref() else {
                return VrpStatus::NullPointer;
            };
            match body(c) {
                Ok(()) => VrpStatus::Ok,
                Err(e) => {
                    c.set_error(&format!("{function}: {}", e.message));
                    e.status
                }
            }
        })
    }
}

/// [`with_context`] for a function whose result is one struct written to
/// `out`: `out` is checked (NULL or misaligned: NULL_POINTER) before `body`
/// runs, and written only when `body` returns `Ok`, so a failed call leaves
/// it untouched.
///
/// # Safety
/// `ctx` must be NULL or a live context from `vrp_context_create`; `out` NULL
/// or valid for a write of `T`.
pub(crate) unsafe fn with_context_out<T>(
    ctx: *const VrpContext,
    function: &'static str,
    out: *mut T,
    body: impl FnOnce(&VrpContext) -> Result<T, FfiError>,
) -> VrpStatus {
    unsafe {
        with_context(ctx, function, |c| {
            check_out(out, "out")?;
            let value = body(c)?;
            // Checked above; writable by the caller's contract.
            out.write(value);
            Ok(())
        })
    }
}

/// `ffi_boundary!(ctx, "vrp_name", |c| body)`: [`with_context`] for one exported function.
macro_rules! ffi_boundary {
    ($ctx:expr, $name:literal, |$c:ident| $body:expr) => {{
        let body = |$c: &$crate::ffi::VrpContext| $body;
        unsafe { $crate::ffi::boundary::with_context($ctx, $name, body) }
    }};
}

/// `ffi_boundary_out!(ctx, "vrp_name", out, |c| body)`: [`with_context_out`]
/// for one exported function; `body` gives the value for `out`.
macro_rules! ffi_boundary_out {
    ($ctx:expr, $name:literal, $out:expr, |$c:ident| $body:expr) => {{
        let body = |$c: &$crate::ffi::VrpContext| $body;
        unsafe { $crate::ffi::boundary::with_context_out($ctx, $name, $out, body) }
    }};
}

/// `ffi_boundary_no_context!("vrp_name", body)`: the panic boundary for functions
/// without a context (their typed fallback is all a panic can report).
macro_rules! ffi_boundary_no_context {
    ($name:literal, $body:expr) => {{
        let body = || $body;
        unsafe { $crate::ffi::boundary::catch(std::ptr::null(), $name, body) }
    }};
}

#[cfg(test)]
mod tests {
    use super::*;

    fn quiet_panics<R>(f: impl FnOnce() -> R) -> R {
        // Keep the test output readable: the boundary is what is being tested.
        let hook = std::panic::take_hook();
        std::panic::set_hook(Box::new(|_| {}));
        let r = f();
        std::panic::set_hook(hook);
        r
    }

    #[test]
    fn panicking_closures_give_the_typed_fallback() {
        quiet_panics(|| unsafe {
            let s: VrpStatus = catch(std::ptr::null(), "t", || panic!("boom"));
            assert_eq!(s, VrpStatus::Panic);
            let p: *const c_char = catch(std::ptr::null(), "t", || panic!("boom"));
            assert!(p.is_null());
            let n: u32 = catch(std::ptr::null(), "t", || panic!("{}", 42));
            assert_eq!(n, 0);
            let ok: u32 = catch(std::ptr::null(), "t", || 7);
            assert_eq!(ok, 7);
        });
    }

    #[test]
    fn panic_message_becomes_the_last_error() {
        let ctx = VrpContext::new_boxed();
        let raw: *const VrpContext = &*ctx;
        let s = quiet_panics(|| unsafe {
            with_context(raw, "vrp_test", |_| -> Result<(), FfiError> {
                panic!("deliberate test panic {}", 7)
            })
        });
        assert_eq!(s, VrpStatus::Panic);
        assert_eq!(
            ctx.last_error(),
            "vrp_test panicked: deliberate test panic 7"
        );
        let s = unsafe { with_context(std::ptr::null(), "vrp_test", |_| Ok(())) };
        assert_eq!(s, VrpStatus::NullPointer);
        let s = unsafe {
            with_context(raw, "vrp_test", |_| {
                Err(FfiError::new(VrpStatus::InvalidArgument, "bad x"))
            })
        };
        assert_eq!(s, VrpStatus::InvalidArgument);
        assert_eq!(ctx.last_error(), "vrp_test: bad x");
    }

    #[test]
    fn the_out_struct_is_checked_first_and_written_only_on_success() {
        let ctx = VrpContext::new_boxed();
        let raw: *const VrpContext = &*ctx;
        let mut ran = false;
        let s = unsafe {
            with_context_out(raw, "vrp_test", std::ptr::null_mut::<u64>(), |_| {
                ran = true;
                Ok(1)
            })
        };
        assert_eq!((s, ran), (VrpStatus::NullPointer, false));
        assert_eq!(ctx.last_error(), "vrp_test: out is NULL or misaligned");
        let mut out = 7u64;
        let s = unsafe {
            with_context_out(raw, "vrp_test", &mut out, |_| {
                Err(FfiError::new(VrpStatus::NoResult, "none yet"))
            })
        };
        assert_eq!((s, out), (VrpStatus::NoResult, 7));
        let s = unsafe { with_context_out(raw, "vrp_test", &mut out, |_| Ok(42)) };
        assert_eq!((s, out), (VrpStatus::Ok, 42));
        let s = unsafe { with_context_out(std::ptr::null(), "vrp_test", &mut out, |_| Ok(1)) };
        assert_eq!((s, out), (VrpStatus::NullPointer, 42));
    }
}
