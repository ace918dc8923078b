//! # headstab
//!
//! Exact hybrid dynamics of the planar anthropometric walkers of "On the mechanical contribution
//! of head stabilization to passive dynamics of anthropometric walkers": Model A (rigid neck,
//! 4 DoF) and Model B (PD head stabilization, 6 DoF), on flat or rough terrain.
//!
//! The contract is `MODEL.md`: reduced-coordinate Lagrangian dynamics of point masses on massless
//! links ([`dynamics`]), a unilateral toe spring-damper, PD joint torques ([`control`]), heel
//! strikes located by re-integration and the closed-form heel-strike map ([`events`]), seeded
//! per-episode slopes ([`terrain`]), RK4 (the paper's scheme), adaptive Dormand-Prince or the
//! linearly implicit Rosenbrock-W scheme, each model's fastest picked by the default
//! [`Integrator::Auto`] ([`integrate`], [`scheme`], its W matrix in [`wmatrix`]), the
//! step-to-step map ([`walker`]) and its fixed point with Floquet multipliers ([`limit_cycle`]).
//!
//! ```
//! use headstab::{limit_cycle::paper_limit_cycle, Model, Walker};
//! let cycle = paper_limit_cycle(&Walker::paper(Model::A)).unwrap();
//! assert!(cycle.floquet_moduli[0] < 1.0);
//! ```

// Small dense linear algebra reads best with explicit indices (M[i][j], J[i][k][c]).
#![allow(clippy::needless_range_loop)]

pub mod arrowhead;
pub mod batch;
pub mod cancel;
pub mod control;
pub mod control_loop;
pub mod dynamics;
pub mod env_spec;
pub mod error;
pub mod events;
pub mod fastmath;
pub mod flight;
pub mod integrate;
pub mod limit_cycle;
pub mod mfpt;
pub mod model;
pub mod params;
pub mod policy;
pub mod scheme;
pub mod section;
pub mod sweep;
pub mod terrain;
pub mod trajectory;
pub mod upper_body;
pub mod variants;
pub mod walker;
pub mod wmatrix;

#[cfg(feature = "python")]
mod python;

pub use control::{NeckDrive, NeckLaw};
pub use env_spec::{ActAt, ControlSpec, NeckMode};
pub use error::{HeadstabError, Result};
pub use events::{Fall, FallReason};
pub use model::Model;
pub use params::{Integrator, WalkerParams};
pub use terrain::{RoughTerrain, SlopeSource};
pub use trajectory::Trajectory;
pub use walker::{StepRecord, Walker, WalkerState};
