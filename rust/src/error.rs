//! The crate's single error type. It knows nothing of Python: the PyO3 layer maps each variant to
//! a Python exception class.

use thiserror::Error;

/// Everything that can go wrong in the walker core.
#[derive(Debug, Clone, Error, PartialEq)]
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
    /// The limit-cycle Newton solver did not converge.
    #[error("limit cycle not found: {0}")]
    NoFixedPoint(String),
    /// The step-to-step map could not be evaluated (the walker fell or the section is unreachable).
    #[error("step-to-step map failed: {0}")]
    StepMap(String),
    /// Reading or writing a JSON file failed.
    #[error("serialization error: {0}")]
    Serde(String),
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

    /// Shorthand for [`HeadstabError::InvalidArgument`].
    pub fn arg(name: &str, reason: impl Into<String>) -> Self {
        HeadstabError::InvalidArgument {
            name: name.to_string(),
            reason: reason.into(),
        }
    }
}
