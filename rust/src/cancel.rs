//! Cooperative interruption of long computations (Ctrl-C from Python, or any caller).
//!
//! One process-wide flag: [`request`] sets it, long loops call [`check`] at natural points (the
//! integrator between steps, the estimators between walking steps) and unwind with
//! [`HeadstabError::Interrupted`]. The Python layer sets the flag when a `KeyboardInterrupt` is
//! pending while a long native call runs, and clears it before and after each such call, so a
//! stale request never reaches an unrelated call.

use std::sync::atomic::{AtomicBool, Ordering};

use crate::error::{HeadstabError, Result};

static REQUESTED: AtomicBool = AtomicBool::new(false);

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

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn request_then_clear() {
        clear();
        assert!(check().is_ok());
        request();
        assert_eq!(check(), Err(HeadstabError::Interrupted));
        clear();
        assert!(check().is_ok());
    }
}
