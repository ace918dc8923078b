//! The crate's single error type. It knows nothing of Python: the PyO3 layer maps each variant to
//! a Python exception class.

use std::sync::Arc;

use thiserror::Error;

use crate::events::FallReason;

/// Everything that can go wrong in the walker core.
#[derive(Debug, Clone, Error)]
pub enum HeadstabError {
    /// A parameter is out of its admissible range; `field` names it as in [`crate::WalkerParams`].
    #[error("invalid parameter `{field}`: {reason}")]
    InvalidParameter {
        /// Name of the offending field.
        field: String,
        /// Why it was rejected.
        reason: String,
    },
    /// An argument other than a parameter (a state vector, a count, an option) is unusable.
    #[error("invalid argument `{name}`: {reason}")]
    InvalidArgument {
        /// Name of the argument.
        name: String,
        /// Why it was rejected.
        reason: String,
    },
    /// The state became non-finite (NaN or infinite) during integration: a numerical failure, never
    /// silently reported as a fall.
    #[error("simulation diverged (non-finite state) at t = {t:.6} s after {steps} walking steps")]
    Diverged {
        /// Time since the start of the simulation (s).
        t: f64,
        /// Walking steps completed before the failure.
        steps: u64,
    },
    /// The limit-cycle Newton solver found no fixed point; `cause` is the last failure of a trial
    /// state when there was one (typically an [`HeadstabError::UnexpectedFall`]).
    #[error("limit cycle not found: {reason}")]
    NoFixedPoint {
        /// What went wrong (no convergence, a singular Newton matrix, a failed line search).
        reason: String,
        /// The error that ended the last trial, if any.
        #[source]
        cause: Option<Box<HeadstabError>>,
    },
    /// The linearised step map is not contracting: the slope noise has no stationary covariance,
    /// so the limit kernel (and every estimator built on it) is undefined.
    #[error("limit kernel undefined: the linearised step map is not contracting ({0})")]
    NotContracting(String),
    /// The walker fell where a completed step is required: a Newton trial state, a
    /// finite-difference probe of the step map, a replayed step, a recorded limit cycle.
    #[error("the walker fell ({}) {during}", reason.name())]
    UnexpectedFall {
        /// What was being computed.
        during: String,
        /// How it fell.
        reason: FallReason,
    },
    /// A process-wide cache was poisoned by a panic in an earlier call (restart the process).
    #[error("the {0} cache was poisoned by a panic in an earlier call; restart the process")]
    CachePoisoned(&'static str),
    /// Reading or writing JSON failed; `source` is serde's error (line, column, what was expected).
    #[error("{what}: {source}")]
    Json {
        /// What was read or written ("policy file", "walker parameters").
        what: &'static str,
        /// The parser's error.
        #[source]
        source: Arc<serde_json::Error>,
    },
    /// The computation stopped because an interruption was requested ([`crate::cancel`]).
    #[error("interrupted")]
    Interrupted,
}

/// Result alias of the crate.
pub type Result<T> = std::result::Result<T, HeadstabError>;

impl HeadstabError {
    /// Shorthand for [`HeadstabError::InvalidParameter`].
    pub fn param(field: &str, reason: impl Into<String>) -> Self {
        HeadstabError::InvalidParameter {
            field: field.to_string(),
            reason: reason.into(),
        }
    }

    /// Shorthand for [`HeadstabError::NoFixedPoint`] without a cause.
    pub fn no_fixed_point(reason: impl Into<String>) -> Self {
        HeadstabError::NoFixedPoint {
            reason: reason.into(),
            cause: None,
        }
    }

    /// Shorthand for [`HeadstabError::Json`].
    pub fn json(what: &'static str, source: serde_json::Error) -> Self {
        HeadstabError::Json {
            what,
            source: Arc::new(source),
        }
    }

    /// Shorthand for [`HeadstabError::InvalidArgument`].
    pub fn arg(name: &str, reason: impl Into<String>) -> Self {
        HeadstabError::InvalidArgument {
            name: name.to_string(),
            reason: reason.into(),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::error::Error as _;

    /// A JSON error keeps serde's error as its source (with the position of the fault), and a
    /// failed Newton search keeps the fall that ended its last trial.
    #[test]
    fn causes_are_kept_as_sources() {
        let bad = serde_json::from_str::<serde_json::Value>("{\"a\": }").unwrap_err();
        let e = HeadstabError::json("policy file", bad);
        let src = e.source().expect("the parser's error is the source");
        assert!(src.to_string().contains("line 1"), "{src}");
        assert!(e.to_string().starts_with("policy file: "));

        let fall = HeadstabError::UnexpectedFall {
            during: "from a Newton trial state".into(),
            reason: FallReason::Toppled,
        };
        let e = HeadstabError::NoFixedPoint {
            reason: "line search failed".into(),
            cause: Some(Box::new(fall)),
        };
        let src = e.source().expect("the last trial's failure is the source");
        assert_eq!(
            src.to_string(),
            "the walker fell (toppled) from a Newton trial state"
        );
        assert!(HeadstabError::no_fixed_point("x").source().is_none());
    }
}
