//! Neck controllers evaluated natively at the env's control period: the paper's PD law computed
//! from the observation, zero torque, and learned MLPs exported from Stable-Baselines3 (weights,
//! activations, VecNormalize observation statistics, action clipping and scaling).
//!
//! [`PolicyProcess`] runs a policy exactly as `HeadStabWalker-v0` does, through the same
//! [`ControlSpec`] (observation layout, action modes and clipping, the action held for
//! `control_dt` through heel strikes with control instants counted from the episode start, or one
//! decision per walking step), as a [`StepProcess`] so that every MFPT estimator evaluates learned
//! controllers at core speed.

use std::fmt;
use std::sync::Arc;

use serde::{Deserialize, Serialize};

mod mlp;
pub use mlp::{Activation, Dense, Mlp, MlpNet, ObsNorm, MAX_WEIGHT, MAX_WIDTH};

use crate::control_loop::HeldAction;
use crate::env_spec::{ControlSpec, NeckMode, MAX_ACTION_DIM};
use crate::error::{HeadstabError, Result};
use crate::mfpt::{StepOutcome, StepProcess, Stream, Tilt};
use crate::model::{Model, NQ};
use crate::params::WalkerParams;
use crate::section::NXI;
use crate::terrain::{LookaheadSlopes, SlopeSource, TerrainNoise};
use crate::walker::{Advance, Walker, WalkerState};

/// Format tag of the policy files written by this version.
pub const POLICY_FORMAT: &str = "headstab-policy-v2";
/// Older format still read (torque and residual modes at a control period; its missing fields
/// take [`ControlSpec`]'s defaults, which reproduce its semantics).
pub const POLICY_FORMAT_V1: &str = "headstab-policy-v1";

/// A neck controller: one observation in, an action out (clipped to [-1, 1] by the caller).
pub trait NeckPolicy: Send + Sync + fmt::Debug {
    /// Write the action for observation `obs` (env layout) into `out` (the action's length).
    fn act(&self, obs: &[f32], out: &mut [f64]);
}

/// The paper's head stabilization computed from the observation and expressed as an action:
/// `tau_n = -K_n,p gamma - K_n,d gamma'`, `tau_h = -K_h,p beta - K_h,d beta'`, divided by the
/// torque limits.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PdHeadStabilization {
    /// Gains (K_n,p, K_n,d, K_h,p, K_h,d).
    pub gains: [f64; 4],
    /// Torques of action +1 (N m).
    pub torque_limits: [f64; 2],
}

impl PdHeadStabilization {
    /// The paper's gains from `params`.
    pub fn paper(params: &WalkerParams, torque_limits: [f64; 2]) -> Self {
        PdHeadStabilization {
            gains: [params.k_n_p, params.k_n_d, params.k_h_p, params.k_h_d],
            torque_limits,
        }
    }
}

impl NeckPolicy for PdHeadStabilization {
    fn act(&self, obs: &[f32], out: &mut [f64]) {
        let (g, gd) = (obs[4] as f64, obs[NQ + 4] as f64);
        let (b, bd) = (obs[5] as f64, obs[NQ + 5] as f64);
        let [kp, kd, hp, hd] = self.gains;
        out[0] = (-kp * g - kd * gd) / self.torque_limits[0];
        out[1] = (-hp * b - hd * bd) / self.torque_limits[1];
    }
}

/// Always zero torque.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct ZeroTorque;

impl NeckPolicy for ZeroTorque {
    fn act(&self, _obs: &[f32], out: &mut [f64]) {
        out.fill(0.0);
    }
}

/// An exported controller: `{"format": "headstab-policy-v2", "control": {...}, "params":
/// {...}?, "mlp": {...}?}` as written by `headstab_gym.export`. Without an `mlp` the file is a
/// fixed neck law (`control.mode == "pd"`, the law in `control.neck_law`), as the tuned PD ships.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct PolicyFile {
    /// "headstab-policy-v2" (or "headstab-policy-v1", read only).
    pub format: String,
    /// Env settings used in training.
    pub control: ControlSpec,
    /// Walker parameters used in training (defaults when absent).
    #[serde(default)]
    pub params: Option<WalkerParams>,
    /// The network (absent for a fixed neck law).
    #[serde(default)]
    pub mlp: Option<Mlp>,
    /// Free-form provenance (training command, seeds, scores); not used by the core.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub meta: Option<serde_json::Value>,
}

impl PolicyFile {
    /// Parse and validate.
    pub fn from_json(text: &str) -> Result<Self> {
        let mut f: PolicyFile =
            serde_json::from_str(text).map_err(|e| HeadstabError::json("policy file", e))?;
        match f.format.as_str() {
            POLICY_FORMAT => {}
            POLICY_FORMAT_V1 => {
                // v1 had no set-point mode and a 2-entry action in every mode
                if !matches!(f.control.mode, NeckMode::Torque | NeckMode::Residual) {
                    return Err(HeadstabError::arg(
                        "control.mode",
                        "a headstab-policy-v1 file has mode 'torque' or 'residual'",
                    ));
                }
                f.format = POLICY_FORMAT.into();
            }
            other => {
                return Err(HeadstabError::arg(
                    "format",
                    format!(
                        "expected \"{POLICY_FORMAT}\" or \"{POLICY_FORMAT_V1}\", got {other:?}"
                    ),
                ))
            }
        }
        f.control.validate()?;
        if let Some(p) = &f.params {
            p.validate()?;
        }
        match (&f.mlp, f.control.mode) {
            (Some(m), mode) if mode.is_actuated() => {
                m.validate(f.control.obs_dim(), f.control.action_dim())?
            }
            (None, NeckMode::Pd) => {}
            (Some(_), mode) => {
                return Err(HeadstabError::arg(
                    "control.mode",
                    format!(
                        "a network needs mode 'torque', 'residual' or 'setpoint', got {:?}",
                        mode.name()
                    ),
                ))
            }
            (None, mode) => {
                return Err(HeadstabError::arg(
                    "mlp",
                    format!(
                        "mode {:?} needs a network (only 'pd' files may omit it)",
                        mode.name()
                    ),
                ))
            }
        }
        Ok(f)
    }

    /// Walker parameters of the file (the defaults when absent).
    pub fn walker_params(&self) -> WalkerParams {
        self.params.clone().unwrap_or_default()
    }

    /// The JSON text.
    pub fn to_json(&self) -> Result<String> {
        serde_json::to_string(self).map_err(|e| HeadstabError::json("policy file", e))
    }
}

/// Model B driven by a [`NeckPolicy`] as the env drives it, as a [`StepProcess`] for the MFPT
/// estimators.
#[derive(Debug, Clone)]
pub struct PolicyProcess {
    walker: Walker,
    policy: Arc<dyn NeckPolicy>,
    control: ControlSpec,
    terrain: LookaheadSlopes,
    state: Option<WalkerState>,
    xi: [f64; NXI],
    held: HeldAction,
    obs: Vec<f32>,
}

impl PolicyProcess {
    /// A process for Model B with `params`, driven by `policy` under `control` (an actuated
    /// mode), on terrain of texture `sigma`.
    pub fn new(
        params: WalkerParams,
        policy: Arc<dyn NeckPolicy>,
        control: ControlSpec,
        sigma: f64,
    ) -> Result<Self> {
        let noise = TerrainNoise::new(sigma)?;
        control.validate()?;
        if !control.mode.is_actuated() {
            return Err(HeadstabError::arg(
                "control.mode",
                "a policy process needs mode 'torque', 'residual' or 'setpoint'",
            ));
        }
        let neck = control.resting_control(&params);
        let walker = Walker::new(Model::B, params, neck)?;
        let obs = vec![0.0; control.obs_dim()];
        Ok(PolicyProcess {
            walker,
            policy,
            control,
            terrain: LookaheadSlopes::over(noise),
            state: None,
            xi: [0.0; NXI],
            held: HeldAction::default(),
            obs,
        })
    }

    /// The walker (Model B with the policy's parameters).
    pub fn walker(&self) -> &Walker {
        &self.walker
    }

    /// Observe, evaluate the policy and hold its action (the env's decision).
    fn decide(&mut self) -> Result<()> {
        let st = self.state.as_ref().expect("reset before decide");
        self.control
            .observe(st, self.terrain.next, &self.held.action, &mut self.obs);
        let k = self.control.action_dim();
        let mut a = [0.0; MAX_ACTION_DIM];
        self.policy.act(&self.obs, &mut a[..k]);
        if a.iter().any(|v| !v.is_finite()) {
            return Err(HeadstabError::arg(
                "policy",
                format!("non-finite action {:?}", &a[..k]),
            ));
        }
        self.held.decide(&self.control, &mut self.walker, &a[..k]);
        Ok(())
    }
}

impl StepProcess for PolicyProcess {
    fn reset(&mut self, xi: &[f64; NXI], stream: Stream) -> Result<()> {
        self.terrain.restart(stream);
        let first = self.terrain.next_slope();
        self.state = Some(self.walker.start_after_heel_strike(xi, first)?);
        self.xi = *xi;
        self.held.reset(&self.control, &mut self.walker);
        Ok(())
    }

    fn step(&mut self) -> Result<StepOutcome> {
        if self.state.is_none() {
            return Err(HeadstabError::arg("process", "step() before reset()"));
        }
        loop {
            if self.held.decision_due() {
                self.decide()?;
            }
            let st = self.state.as_mut().expect("checked");
            match self.held.advance(&self.walker, st)? {
                Advance::TimeUp => {}
                Advance::Fall(f) => return Ok(StepOutcome::Fall(f)),
                Advance::PreImpact => {
                    let rec = self.walker.complete_step(st, &mut self.terrain);
                    self.held.after_heel_strike(&self.control);
                    self.xi = rec.xi;
                    return Ok(StepOutcome::Step(rec.xi));
                }
            }
        }
    }

    fn section(&self) -> [f64; NXI] {
        self.xi
    }

    fn steps(&self) -> u64 {
        self.state.as_ref().map_or(0, |s| s.steps)
    }

    fn noise(&self) -> Option<&TerrainNoise> {
        Some(&self.terrain.noise)
    }

    fn noise_mut(&mut self) -> Option<&mut TerrainNoise> {
        Some(&mut self.terrain.noise)
    }

    fn reseed(&mut self, stream: Stream) {
        // the pending slope was not observed yet (splitting happens at heel strikes)
        self.terrain.reseed(stream);
    }

    /// The tilt applies from the next [`reset`](StepProcess::reset) on (the importance sampler
    /// tilts its prototype, then resets a clone per excursion).
    fn set_tilt(&mut self, tilt: Tilt) -> Result<()> {
        self.terrain.noise.set_tilt_at_reset(tilt)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::batch::{BatchEnv, EnvConfig};
    use crate::env_spec::ActAt;
    use crate::limit_cycle::paper_limit_cycle;
    use rand::{Rng, SeedableRng};

    /// A small tanh network with seeded random weights (an arbitrary deterministic policy).
    fn random_mlp(obs_dim: usize, action_dim: usize, seed: u64) -> Mlp {
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(seed);
        let mut layer = |o: usize, i: usize, s: f64| Dense {
            weight: (0..o)
                .map(|_| (0..i).map(|_| s * (rng.random::<f64>() - 0.5)).collect())
                .collect(),
            bias: (0..o).map(|_| 0.2 * (rng.random::<f64>() - 0.5)).collect(),
        };
        Mlp {
            layers: vec![layer(8, obs_dim, 1.0), layer(action_dim, 8, 0.3)],
            activation: Activation::Tanh,
            output_activation: Activation::Identity,
            obs_norm: None,
        }
    }

    /// Walking steps (and the end state) of the env engine driven by `policy` for one episode.
    fn env_episode(cfg: &EnvConfig, policy: &dyn NeckPolicy, seed: u64, cap: u64) -> (u64, bool) {
        let mut env = BatchEnv::new(cfg.clone(), 1).unwrap();
        env.reset(0, Some(seed)).unwrap();
        let d = cfg.obs_dim();
        let k = cfg.action_dim();
        let mut obs = vec![0.0f32; d];
        let mut fin = vec![0.0f32; d];
        let mut a = vec![0.0; k];
        env.observe(0, &mut obs);
        loop {
            policy.act(&obs, &mut a);
            let out = env.step(&a, &mut obs, &mut fin).unwrap();
            if out[0].terminated || out[0].walking_steps >= cap {
                return (out[0].walking_steps, out[0].terminated);
            }
        }
    }

    fn process_episode(
        cfg: &EnvConfig,
        policy: Arc<dyn NeckPolicy>,
        seed: u64,
        cap: u64,
    ) -> (u64, bool) {
        let xi = paper_limit_cycle(&Walker::paper(Model::B)).unwrap().xi;
        let mut proc = PolicyProcess::new(
            cfg.params.clone(),
            policy,
            cfg.control.clone(),
            cfg.terrain_sigma,
        )
        .unwrap();
        proc.reset(&xi, Stream::episode(seed, 0)).unwrap();
        loop {
            match proc.step().unwrap() {
                StepOutcome::Step(_) if proc.steps() >= cap => return (proc.steps(), false),
                StepOutcome::Step(_) => {}
                StepOutcome::Fall(_) => return (proc.steps(), true),
            }
        }
    }

    /// The native process and the env engine agree on every episode, in every actuated mode, at
    /// a control period and once per walking step, with the optional observations.
    #[test]
    fn policy_process_matches_the_env_engine() {
        let params = WalkerParams::default();
        let mut cases: Vec<(EnvConfig, Arc<dyn NeckPolicy>)> = Vec::new();
        let mut torque = EnvConfig::new(NeckMode::Torque);
        torque.control.control_dt = 0.001;
        cases.push((
            torque,
            Arc::new(PdHeadStabilization::paper(&params, DEFAULT_LIMITS)),
        ));
        for (mode, act_at, gains, extra) in [
            (NeckMode::Setpoint, ActAt::Period, false, false),
            (NeckMode::Setpoint, ActAt::Period, true, true),
            (NeckMode::Residual, ActAt::Period, false, true),
            (NeckMode::Setpoint, ActAt::HeelStrike, true, true),
        ] {
            let mut cfg = EnvConfig::new(mode);
            cfg.control.act_at = act_at;
            cfg.control.gain_scales = gains;
            cfg.control.observe_next_slope = extra;
            cfg.control.observe_previous_action = extra;
            cfg.control.control_dt = 0.013;
            let mlp = random_mlp(cfg.obs_dim(), cfg.action_dim(), 7);
            cases.push((cfg, Arc::new(mlp.compile())));
        }
        for (cfg, policy) in &cases {
            for seed in [1u64, 2] {
                let a = env_episode(cfg, policy.as_ref(), seed, 60);
                let b = process_episode(cfg, policy.clone(), seed, 60);
                assert_eq!(a, b, "{:?} seed {seed}", cfg.control);
                assert!(
                    a.0 > 0,
                    "{:?} seed {seed}: the episode should walk",
                    cfg.control
                );
            }
        }
    }

    const DEFAULT_LIMITS: [f64; 2] = crate::env_spec::DEFAULT_TORQUE_LIMITS;
}
