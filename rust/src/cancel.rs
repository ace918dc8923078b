//! Cooperative interruption of long computations (Ctrl-C from Python, or any caller).
//!
//! One process-wide flag: [`request`] sets it, long loops call [`check`] at natural points (the
//! integrator between steps, the estimators between walking steps) and unwind with
//! [`HeadstabError::Interrupted`]. The Python layer sets the flag when a `KeyboardInterrupt` is
//! pending while a long native call runs, and clears it before and after each such call, so a
//! stale request never reaches an unrelated call.

//!
//! Beside the flag, a process-wide progress counter: long loops add finished units of work
//! ([`tick`]: one MFPT excursion), and the Python guard of a long call reports the count
//! ([`ticks`]) to a progress bar. It only serves display: nothing reads it to decide anything.

use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};

use crate::error::{HeadstabError, Result};

static REQUESTED: AtomicBool = AtomicBool::new(false);
static TICKS: AtomicU64 = AtomicU64::new(0);

/// Count one finished unit of work.
#[inline]
pub fn tick() {
    TICKS.fetch_add(1, Ordering::Relaxed);
}

/// Units of work counted since the last [`reset_ticks`].
pub fn ticks() -> u64 {
    TICKS.load(Ordering::Relaxed)
}

/// Restart the count (at the start of a long call that reports it).
pub fn reset_ticks() {
    TICKS.store(0, Ordering::Relaxed);
}

/// Ask every running computation to stop at its next check.
pub fn request() {
    REQUESTED.store(true, Ordering::Relaxed);
}

/// Withdraw the request.
pub fn clear() {
    REQUESTED.store(false, Ordering::Relaxed);
}

/// Whether a stop was requested.
#[inline]
pub fn requested() -> bool {
    REQUESTED.load(Ordering::Relaxed)
}

/// `Err(Interrupted)` when a stop was requested.
#[inline]
pub fn check() -> Result<()> {
    if requested() {
        Err(HeadstabError::Interrupted)
    } else {
        Ok(())
    }
}

// The flag is process-wide, so its test lives in `rust/tests/cancel.rs`, a process of its own:
// setting it here would interrupt whichever unit tests run beside it.
