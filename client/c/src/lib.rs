//! The subscriber as a C library: `libavi_ht.so` / `libavi_ht.a` with `client/include/avi_ht.h`.
//! A thin wrapper over `avi_ht_client` (the same service settings and private IPC domain, so a
//! C or C++ engine needs neither iceoryx2's bindings nor a copy of the settings).
//!
//! Rules every function keeps (the header says them too): no panic crosses into C (each call
//! runs under `catch_unwind`); a null pointer is an error, never a crash; an error returns -1
//! (or NULL) and leaves its message for `avi_ht_last_error()` on the calling thread.

use std::cell::RefCell;
use std::ffi::{CStr, CString, c_char, c_int};
use std::panic::{AssertUnwindSafe, catch_unwind};
use std::time::Duration;

use avi_ht_client::openxr::{self, HandJointLocation, HandJointVelocity};
use avi_ht_client::predict::{DEFAULT_HORIZON_NS, OneEuro, Predictor};
use avi_ht_client::{DEFAULT_PREFIX, Hand, HandPose, LAYOUT_VERSION, NUM_XR_JOINTS, PoseSubscriber, ServiceError};

/// `AVI_HT_HAND_LEFT` / `AVI_HT_HAND_RIGHT` (the payload's `hand_side` values).
pub const AVI_HT_HAND_LEFT: u8 = 0;
pub const AVI_HT_HAND_RIGHT: u8 = 1;

/// An open subscriber (opaque to C).
pub struct AviHtSubscriber {
    inner: PoseSubscriber,
}

/// Why a call failed; its text is what `avi_ht_last_error()` returns.
#[derive(Debug, thiserror::Error)]
enum CallError {
    #[error("{call}: {what} is NULL")]
    Null { call: &'static str, what: &'static str },
    #[error("{call}: {why}")]
    Argument { call: &'static str, why: String },
    #[error(transparent)]
    Service(#[from] ServiceError),
}

fn null(call: &'static str, what: &'static str) -> CallError {
    CallError::Null { call, what }
}

thread_local! {
    static LAST_ERROR: RefCell<CString> = RefCell::new(CString::default());
}

fn set_error(message: impl Into<String>) {
    // A message with a NUL inside is cut there rather than lost.
    let mut bytes = message.into().into_bytes();
    if let Some(nul) = bytes.iter().position(|&b| b == 0) {
        bytes.truncate(nul);
    }
    let text = CString::new(bytes).unwrap_or_default();
    LAST_ERROR.with(|e| *e.borrow_mut() = text);
}

/// Runs `f`; a panic becomes an error with its message instead of unwinding into C.
fn guarded<T>(on_error: T, f: impl FnOnce() -> Result<T, CallError>) -> T {
    match catch_unwind(AssertUnwindSafe(f)) {
        Ok(Ok(v)) => v,
        Ok(Err(e)) => {
            set_error(e.to_string());
            on_error
        }
        Err(panic) => {
            let why = panic
                .downcast_ref::<&str>()
                .map(|s| s.to_string())
                .or_else(|| panic.downcast_ref::<String>().cloned())
                .unwrap_or_else(|| "unknown".into());
            set_error(format!("internal error (a bug: please report it): {why}"));
            on_error
        }
    }
}

/// The message of the last failed call on this thread ("" if none failed); valid until the
/// next call into this library on the same thread.
#[unsafe(no_mangle)]
pub extern "C" fn avi_ht_last_error() -> *const c_char {
    LAST_ERROR.with(|e| e.borrow().as_ptr())
}

/// The payload layout version this library reads (`AVI_HT_LAYOUT_VERSION` of its header).
#[unsafe(no_mangle)]
pub extern "C" fn avi_ht_layout_version() -> u32 {
    LAYOUT_VERSION
}

/// Host CLOCK_MONOTONIC now, ns: the clock of every time in a pose, so `avi_ht_monotonic_ns() -
/// pose.capture_time_ns` is its age (for engines without their own call to it, e.g. C#).
#[unsafe(no_mangle)]
pub extern "C" fn avi_ht_monotonic_ns() -> u64 {
    avi_ht_client::monotonic_ns()
}

/// The library's version, e.g. "0.1.0".
#[unsafe(no_mangle)]
pub extern "C" fn avi_ht_version() -> *const c_char {
    concat!(env!("CARGO_PKG_VERSION"), "\0").as_ptr().cast()
}

/// Opens a subscriber for `hand` (`AVI_HT_HAND_LEFT` or `_RIGHT`) of the daemon whose service
/// prefix is `prefix` (NULL: "headset"). Works before the daemon runs. NULL on error.
///
/// # Safety
/// `prefix` is NULL or a NUL-terminated string.
#[unsafe(no_mangle)]
pub unsafe extern "C" fn avi_ht_subscriber_open(prefix: *const c_char, hand: u8) -> *mut AviHtSubscriber {
    guarded(std::ptr::null_mut(), || {
        let prefix = if prefix.is_null() {
            DEFAULT_PREFIX.to_string()
        } else {
            // SAFETY: the caller passes a NUL-terminated string (the function's contract).
            let text = unsafe { CStr::from_ptr(prefix) };
            let call = "avi_ht_subscriber_open";
            text.to_str().map_err(|_| CallError::Argument { call, why: "the prefix is not UTF-8".into() })?.to_string()
        };
        let hand = match hand {
            AVI_HT_HAND_LEFT => Hand::Left,
            AVI_HT_HAND_RIGHT => Hand::Right,
            other => {
                let why = format!("hand {other} is neither AVI_HT_HAND_LEFT (0) nor AVI_HT_HAND_RIGHT (1)");
                return Err(CallError::Argument { call: "avi_ht_subscriber_open", why });
            }
        };
        let inner = PoseSubscriber::open(&prefix, hand)?;
        Ok(Box::into_raw(Box::new(AviHtSubscriber { inner })))
    })
}

/// Closes a subscriber from `avi_ht_subscriber_open` (NULL is ignored).
///
/// # Safety
/// `subscriber` is NULL or from `avi_ht_subscriber_open`, and not used after.
#[unsafe(no_mangle)]
pub unsafe extern "C" fn avi_ht_subscriber_close(subscriber: *mut AviHtSubscriber) {
    if !subscriber.is_null() {
        // SAFETY: it came from Box::into_raw in avi_ht_subscriber_open and is closed once.
        let boxed = unsafe { Box::from_raw(subscriber) };
        let _ = catch_unwind(AssertUnwindSafe(move || drop(boxed)));
    }
}

fn subscriber_ref<'a>(subscriber: *mut AviHtSubscriber, call: &'static str) -> Result<&'a AviHtSubscriber, CallError> {
    // SAFETY: non-null pointers come from avi_ht_subscriber_open (the functions' contract).
    unsafe { subscriber.as_ref() }.ok_or(null(call, "the subscriber"))
}

/// The caller's pose to write, checked before anything is received so that a NULL loses no pose.
fn pose_out<'a>(out: *mut HandPose, call: &'static str) -> Result<&'a mut HandPose, CallError> {
    // SAFETY: `out` is NULL or points to writable memory for one AviHtHandPose (the contract).
    unsafe { out.as_mut() }.ok_or(null(call, "the output pose"))
}

/// The newest unread pose into `*out` and how many older unread ones it dropped into `*skipped`
/// (may be NULL). 1: a pose was written; 0: none was unread; -1: error. A render loop calls this
/// once per display frame.
///
/// # Safety
/// `subscriber` from `avi_ht_subscriber_open`; `out` points to an `AviHtHandPose`; `skipped` is
/// NULL or points to a `uint64_t`.
#[unsafe(no_mangle)]
pub unsafe extern "C" fn avi_ht_subscriber_latest(
    subscriber: *mut AviHtSubscriber,
    out: *mut HandPose,
    skipped: *mut u64,
) -> c_int {
    guarded(-1, || {
        let call = "avi_ht_subscriber_latest";
        let s = subscriber_ref(subscriber, call)?;
        let out = pose_out(out, call)?;
        match s.inner.latest()? {
            None => Ok(0),
            Some(latest) => {
                *out = latest.pose;
                // SAFETY: NULL or a writable uint64_t (the contract).
                if let Some(skipped) = unsafe { skipped.as_mut() } {
                    *skipped = latest.skipped;
                }
                Ok(1)
            }
        }
    })
}

/// The oldest unread pose into `*out`: every pose in order. 1 written, 0 none, -1 error.
///
/// # Safety
/// As `avi_ht_subscriber_latest`.
#[unsafe(no_mangle)]
pub unsafe extern "C" fn avi_ht_subscriber_try_receive(subscriber: *mut AviHtSubscriber, out: *mut HandPose) -> c_int {
    guarded(-1, || {
        let call = "avi_ht_subscriber_try_receive";
        let s = subscriber_ref(subscriber, call)?;
        let out = pose_out(out, call)?;
        Ok(s.inner.try_receive()?.map_or(0, |pose| {
            *out = pose;
            1
        }))
    })
}

/// Sleeps until the daemon publishes or `timeout_ms` passes, then as `try_receive`. A signal
/// that interrupts the sleep ends it early (0 if nothing came). 1 written, 0 none, -1 error.
///
/// # Safety
/// As `avi_ht_subscriber_latest`.
#[unsafe(no_mangle)]
pub unsafe extern "C" fn avi_ht_subscriber_wait(
    subscriber: *mut AviHtSubscriber,
    timeout_ms: u32,
    out: *mut HandPose,
) -> c_int {
    guarded(-1, || {
        let call = "avi_ht_subscriber_wait";
        let s = subscriber_ref(subscriber, call)?;
        let out = pose_out(out, call)?;
        Ok(s.inner.wait(Duration::from_millis(timeout_ms.into()))?.map_or(0, |pose| {
            *out = pose;
            1
        }))
    })
}

/// OpenXR's 26 joint locations of `pose` (metres, flags, radii; `docs/openxr.md`) into
/// `out[0..26]`, laid out as `XrHandJointLocationEXT`. Returns 1 if the hand is active
/// (`isActive`), 0 if not (every flag 0), -1 on error.
///
/// # Safety
/// `pose` points to an `AviHtHandPose`; `out` to 26 `AviHtXrJointLocation`s.
#[unsafe(no_mangle)]
pub unsafe extern "C" fn avi_ht_joint_locations(pose: *const HandPose, out: *mut HandJointLocation) -> c_int {
    guarded(-1, || {
        // SAFETY: NULL or a readable pose (the contract).
        let call = "avi_ht_joint_locations";
        let pose = unsafe { pose.as_ref() }.ok_or(null(call, "the pose"))?;
        if out.is_null() {
            return Err(null(call, "the output array"));
        }
        let locations = openxr::joint_locations(pose);
        // SAFETY: `out` points to NUM_XR_JOINTS writable locations (the contract).
        let out = unsafe { std::slice::from_raw_parts_mut(out, NUM_XR_JOINTS) };
        out.copy_from_slice(&locations.joints);
        Ok(c_int::from(locations.is_active))
    })
}

/// Each joint's velocity between two poses of one hand (`earlier` captured first) into
/// `out[0..26]`, laid out as `XrHandJointVelocityEXT` (flags 0 where there is none:
/// `docs/openxr.md`). 0 on success, -1 on error.
///
/// # Safety
/// `earlier` and `later` point to `AviHtHandPose`s; `out` to 26 `AviHtXrJointVelocity`s.
#[unsafe(no_mangle)]
pub unsafe extern "C" fn avi_ht_joint_velocities(
    earlier: *const HandPose,
    later: *const HandPose,
    out: *mut HandJointVelocity,
) -> c_int {
    guarded(-1, || {
        // SAFETY: NULL or readable poses (the contract).
        let call = "avi_ht_joint_velocities";
        let (Some(earlier), Some(later)) = (unsafe { earlier.as_ref() }, unsafe { later.as_ref() }) else {
            return Err(null(call, "a pose"));
        };
        if out.is_null() {
            return Err(null(call, "the output array"));
        }
        // SAFETY: `out` points to NUM_XR_JOINTS writable velocities (the contract).
        let out = unsafe { std::slice::from_raw_parts_mut(out, NUM_XR_JOINTS) };
        out.copy_from_slice(&openxr::joint_velocities(earlier, later));
        Ok(0)
    })
}

/// A predictor (opaque to C): the joints at a requested instant (`docs/openxr.md`, "Prediction").
pub struct AviHtPredictor {
    inner: Predictor,
}

/// A predictor that extrapolates at most `horizon_ns` past the newest pose (0: the default, 50 ms).
#[unsafe(no_mangle)]
pub extern "C" fn avi_ht_predictor_new(horizon_ns: u64) -> *mut AviHtPredictor {
    let horizon = if horizon_ns == 0 { DEFAULT_HORIZON_NS } else { horizon_ns };
    Box::into_raw(Box::new(AviHtPredictor { inner: Predictor::new(horizon) }))
}

/// Smooths the joints with a One Euro filter: cutoff at rest (Hz), its rise with speed (per m/s),
/// the speed's own cutoff (Hz); all > 0 except `beta` >= 0. 0 ok, -1 error.
///
/// # Safety
/// `predictor` from `avi_ht_predictor_new`.
#[unsafe(no_mangle)]
pub unsafe extern "C" fn avi_ht_predictor_set_one_euro(
    predictor: *mut AviHtPredictor,
    min_cutoff_hz: f64,
    beta: f64,
    derivative_cutoff_hz: f64,
) -> c_int {
    guarded(-1, || {
        let call = "avi_ht_predictor_set_one_euro";
        // SAFETY: NULL or from avi_ht_predictor_new (the contract).
        let p = unsafe { predictor.as_mut() }.ok_or(null(call, "the predictor"))?;
        if !(min_cutoff_hz > 0.0 && derivative_cutoff_hz > 0.0 && beta >= 0.0 && beta.is_finite()) {
            let why =
                format!("cutoffs must be > 0 and beta >= 0 (got {min_cutoff_hz}, {beta}, {derivative_cutoff_hz})");
            return Err(CallError::Argument { call, why });
        }
        let filter = OneEuro { min_cutoff_hz, beta, derivative_cutoff_hz };
        p.inner = std::mem::replace(&mut p.inner, Predictor::new(DEFAULT_HORIZON_NS)).with_one_euro(filter);
        Ok(0)
    })
}

/// Feeds the next pose read of this hand. 0 ok, -1 error.
///
/// # Safety
/// `predictor` from `avi_ht_predictor_new`; `pose` points to an `AviHtHandPose`.
#[unsafe(no_mangle)]
pub unsafe extern "C" fn avi_ht_predictor_push(predictor: *mut AviHtPredictor, pose: *const HandPose) -> c_int {
    guarded(-1, || {
        let call = "avi_ht_predictor_push";
        // SAFETY: NULL or valid pointers (the contract).
        let p = unsafe { predictor.as_mut() }.ok_or(null(call, "the predictor"))?;
        let pose = unsafe { pose.as_ref() }.ok_or(null(call, "the pose"))?;
        p.inner.push(pose);
        Ok(0)
    })
}

/// The joints at `at_ns` (host CLOCK_MONOTONIC) into `joints[0..26]` and their velocities into
/// `velocities[0..26]` (may be NULL). 1: active, within the horizon; 2: active, beyond it (the
/// joints stop at the horizon, none is tracked); 0: no hand, or no pose pushed yet; -1: error.
///
/// # Safety
/// `predictor` from `avi_ht_predictor_new`; `joints` to 26 `AviHtXrJointLocation`s;
/// `velocities` NULL or to 26 `AviHtXrJointVelocity`s.
#[unsafe(no_mangle)]
pub unsafe extern "C" fn avi_ht_predictor_predict(
    predictor: *const AviHtPredictor,
    at_ns: u64,
    joints: *mut HandJointLocation,
    velocities: *mut HandJointVelocity,
) -> c_int {
    guarded(-1, || {
        let call = "avi_ht_predictor_predict";
        // SAFETY: NULL or valid pointers (the contract).
        let p = unsafe { predictor.as_ref() }.ok_or(null(call, "the predictor"))?;
        if joints.is_null() {
            return Err(null(call, "the output array"));
        }
        let Some(prediction) = p.inner.predict(at_ns) else { return Ok(0) };
        // SAFETY: `joints` points to NUM_XR_JOINTS writable locations (the contract).
        unsafe { std::slice::from_raw_parts_mut(joints, NUM_XR_JOINTS) }.copy_from_slice(&prediction.joints);
        if !velocities.is_null() {
            // SAFETY: as above for the velocities.
            unsafe { std::slice::from_raw_parts_mut(velocities, NUM_XR_JOINTS) }
                .copy_from_slice(&prediction.velocities);
        }
        Ok(match (prediction.is_active, prediction.beyond_horizon) {
            (false, _) => 0,
            (true, false) => 1,
            (true, true) => 2,
        })
    })
}

/// Frees a predictor (NULL is ignored).
///
/// # Safety
/// `predictor` NULL or from `avi_ht_predictor_new`, not used after.
#[unsafe(no_mangle)]
pub unsafe extern "C" fn avi_ht_predictor_free(predictor: *mut AviHtPredictor) {
    if !predictor.is_null() {
        // SAFETY: from Box::into_raw in avi_ht_predictor_new, freed once.
        drop(unsafe { Box::from_raw(predictor) });
    }
}
