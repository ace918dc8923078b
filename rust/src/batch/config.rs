//! The configuration shared by all slots of a batch: action mode and observation layout, walker
//! parameters, terrain, episode limits, reward and autoreset, with their defaults and checks.

use serde::{Deserialize, Serialize};

use crate::env_spec::{ControlSpec, NeckMode};
use crate::error::{HeadstabError, Result};
use crate::params::WalkerParams;

/// What happens to a slot whose episode ended.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum AutoReset {
    /// Nothing: the caller resets (single env).
    Disabled,
    /// Gymnasium's `NEXT_STEP`: the next `step` resets the slot, ignores its action and returns
    /// the first observation with zero reward.
    NextStep,
    /// Stable-Baselines3 style: the slot is reset within the same step; the final observation is
    /// returned separately.
    SameStep,
}

/// Configuration shared by all slots of a batch.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct EnvConfig {
    /// Action mode, decision timing, neck law and observation layout.
    pub control: ControlSpec,
    /// Walker parameters.
    pub params: WalkerParams,
    /// Texture of the rough terrain (rad).
    pub terrain_sigma: f64,
    /// Truncate once this many walking steps are completed.
    pub max_walking_steps: Option<u64>,
    /// Truncate after this many env steps (the TimeLimit of the vector env).
    pub max_episode_steps: Option<u64>,
    /// Reward per completed walking step.
    pub step_reward: f64,
    /// Weight of the action cost `duration * sum(a_i^2)` per env step (`a` the clipped action,
    /// `duration` the simulated seconds of the step): the cost of leaving the neck law.
    pub ctrl_cost_weight: f64,
    /// Subtracted from the reward of the env step in which the walker falls.
    pub fall_penalty: f64,
    /// Standard deviation of the Gaussian noise added to the free limit-cycle entries at reset.
    pub reset_noise_scale: f64,
    /// Autoreset behaviour.
    pub autoreset: AutoReset,
}

/// Default reward per walking step.
pub const DEFAULT_STEP_REWARD: f64 = 1.0;
/// Default weight of the action cost (per second of a unit action).
pub const DEFAULT_CTRL_COST_WEIGHT: f64 = 0.1;
/// Default fall penalty.
pub const DEFAULT_FALL_PENALTY: f64 = 0.0;
/// Default terrain texture (rad): the paper's robustness texture (MODEL.md section 11).
pub const DEFAULT_TERRAIN_SIGMA: f64 = 0.03;
/// Largest admissible start-state noise (standard deviation, SI units of each entry).
pub const MAX_RESET_NOISE: f64 = 0.2;
/// Largest admissible terrain texture (rad): a slope standard deviation of 0.5 rad (29 degrees)
/// already makes every first step a fall.
pub const MAX_TERRAIN_SIGMA: f64 = 0.5;

impl EnvConfig {
    /// Defaults of `HeadStabWalker-v0` except the given mode.
    pub fn new(mode: NeckMode) -> Self {
        EnvConfig {
            control: ControlSpec::new(mode),
            params: WalkerParams::default(),
            terrain_sigma: DEFAULT_TERRAIN_SIGMA,
            max_walking_steps: None,
            max_episode_steps: None,
            step_reward: DEFAULT_STEP_REWARD,
            ctrl_cost_weight: DEFAULT_CTRL_COST_WEIGHT,
            fall_penalty: DEFAULT_FALL_PENALTY,
            reset_noise_scale: 0.0,
            autoreset: AutoReset::Disabled,
        }
    }

    /// Length of one observation.
    pub fn obs_dim(&self) -> usize {
        self.control.obs_dim()
    }

    /// Length of one action.
    pub fn action_dim(&self) -> usize {
        self.control.action_dim()
    }

    /// Check every field; errors name the argument.
    pub fn validate(&self) -> Result<()> {
        self.params.validate()?;
        self.control.validate()?;
        let s = self.terrain_sigma;
        if !(s.is_finite() && (0.0..=MAX_TERRAIN_SIGMA).contains(&s)) {
            return Err(HeadstabError::arg(
                "terrain_sigma",
                format!("must lie in [0, {MAX_TERRAIN_SIGMA}] rad, got {s}"),
            ));
        }
        let nonneg = |name: &str, v: f64| -> Result<()> {
            if v.is_finite() && v >= 0.0 {
                Ok(())
            } else {
                Err(HeadstabError::arg(
                    name,
                    format!("must be finite and >= 0, got {v}"),
                ))
            }
        };
        nonneg("reset_noise_scale", self.reset_noise_scale)?;
        if self.reset_noise_scale > MAX_RESET_NOISE {
            return Err(HeadstabError::arg(
                "reset_noise_scale",
                format!(
                    "must be <= {MAX_RESET_NOISE} (rad, rad/s, m: a perturbation of the limit \
                     cycle, not a random state), got {}",
                    self.reset_noise_scale
                ),
            ));
        }
        nonneg("ctrl_cost_weight", self.ctrl_cost_weight)?;
        nonneg("fall_penalty", self.fall_penalty)?;
        if !self.step_reward.is_finite() {
            return Err(HeadstabError::arg("step_reward", "must be finite"));
        }
        if self.max_walking_steps == Some(0) {
            return Err(HeadstabError::arg("max_walking_steps", "must be >= 1"));
        }
        if self.max_episode_steps == Some(0) {
            return Err(HeadstabError::arg("max_episode_steps", "must be >= 1"));
        }
        Ok(())
    }
}
