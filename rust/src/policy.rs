//! Neck controllers evaluated natively at the env's control period: the paper's PD law computed
//! from the observation, zero torque, and learned MLPs exported from Stable-Baselines3 (weights,
//! activations, VecNormalize observation statistics, action clipping and torque scaling).
//!
//! [`PolicyProcess`] runs a policy exactly as `HeadStabWalker-v0` does (observation layout,
//! action clipping to [-1, 1], scaling by the torque limits, the action held for `control_dt`
//! through heel strikes, control instants counted from the episode start), as a
//! [`StepProcess`] so that every MFPT estimator evaluates learned controllers at core speed.
//!
//! Observation layout (float32, as the env): `q (6), q' (6), step_time, slope[, next_slope]`.

use std::fmt;
use std::sync::Arc;

use serde::{Deserialize, Serialize};

use crate::control::NeckControl;
use crate::error::{HeadstabError, Result};
use crate::mfpt::process::{LookaheadSlopes, NoiseStats, StepOutcome, StepProcess, Stream, Tilt};
use crate::model::{Model, NQ};
use crate::params::WalkerParams;
use crate::terrain::SlopeSource;
use crate::walker::{Advance, Walker, WalkerState, NXI};

/// A neck controller: one observation in, an action in [-1, 1]^2 out (clipped by the caller).
pub trait NeckPolicy: Send + Sync + fmt::Debug {
    /// The action for observation `obs` (env layout).
    fn act(&self, obs: &[f32]) -> [f64; 2];
}

/// The paper's head stabilization computed from the observation and expressed as an action:
/// `tau_n = -K_n,p gamma - K_n,d gamma'`, `tau_h = -K_h,p beta - K_h,d beta'`, divided by the
/// torque limits.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PdPolicy {
    /// Gains (K_n,p, K_n,d, K_h,p, K_h,d).
    pub gains: [f64; 4],
    /// Torques of action +1 (N m).
    pub torque_limits: [f64; 2],
}

impl PdPolicy {
    /// The paper's gains from `params`.
    pub fn paper(params: &WalkerParams, torque_limits: [f64; 2]) -> Self {
        PdPolicy {
            gains: [params.k_n_p, params.k_n_d, params.k_h_p, params.k_h_d],
            torque_limits,
        }
    }
}

impl NeckPolicy for PdPolicy {
    fn act(&self, obs: &[f32]) -> [f64; 2] {
        let (g, gd) = (obs[4] as f64, obs[NQ + 4] as f64);
        let (b, bd) = (obs[5] as f64, obs[NQ + 5] as f64);
        let [kp, kd, hp, hd] = self.gains;
        [
            (-kp * g - kd * gd) / self.torque_limits[0],
            (-hp * b - hd * bd) / self.torque_limits[1],
        ]
    }
}

/// Always zero torque.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct ZeroPolicy;

impl NeckPolicy for ZeroPolicy {
    fn act(&self, _obs: &[f32]) -> [f64; 2] {
        [0.0, 0.0]
    }
}

/// Activation functions of an exported MLP.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Activation {
    /// Identity.
    Identity,
    /// tanh.
    Tanh,
    /// max(0, x).
    Relu,
    /// x for x > 0, exp(x) - 1 otherwise.
    Elu,
    /// 1 / (1 + exp(-x)).
    Sigmoid,
}

impl Activation {
    #[inline]
    fn apply(self, x: f64) -> f64 {
        match self {
            Activation::Identity => x,
            Activation::Tanh => x.tanh(),
            Activation::Relu => x.max(0.0),
            Activation::Elu => {
                if x > 0.0 {
                    x
                } else {
                    x.exp_m1()
                }
            }
            Activation::Sigmoid => 1.0 / (1.0 + (-x).exp()),
        }
    }
}

/// A dense layer `y = W x + b`, `W` row-major `out x in`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Dense {
    /// Weights, `out` rows of `in` entries.
    pub weight: Vec<Vec<f64>>,
    /// Biases, `out` entries.
    pub bias: Vec<f64>,
}

/// VecNormalize observation statistics: `clip((obs - mean) / sqrt(var + epsilon), -clip, clip)`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ObsNorm {
    /// Running mean.
    pub mean: Vec<f64>,
    /// Running variance.
    pub var: Vec<f64>,
    /// Clip of the normalized observation.
    pub clip: f64,
    /// Added to the variance.
    pub epsilon: f64,
}

/// A multilayer perceptron policy: hidden layers with `activation`, a last layer with
/// `output_activation` (identity for PPO/A2C means, tanh for SAC/TD3 squashed actions).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Mlp {
    /// Layers in order; the last one outputs the 2 actions.
    pub layers: Vec<Dense>,
    /// Activation after every layer but the last.
    pub activation: Activation,
    /// Activation after the last layer.
    pub output_activation: Activation,
    /// Optional observation normalization.
    pub obs_norm: Option<ObsNorm>,
}

impl Mlp {
    /// Check shapes and values; `obs_dim` is the env's observation length.
    pub fn validate(&self, obs_dim: usize) -> Result<()> {
        if self.layers.is_empty() {
            return Err(HeadstabError::arg("layers", "at least one layer is needed"));
        }
        let mut width = obs_dim;
        for (i, l) in self.layers.iter().enumerate() {
            if l.weight.len() != l.bias.len() || l.weight.is_empty() {
                return Err(HeadstabError::arg(
                    "layers",
                    format!(
                        "layer {i}: {} weight rows for {} biases",
                        l.weight.len(),
                        l.bias.len()
                    ),
                ));
            }
            if let Some(r) = l.weight.iter().position(|row| row.len() != width) {
                return Err(HeadstabError::arg(
                    "layers",
                    format!(
                        "layer {i} row {r}: {} inputs, expected {width}",
                        l.weight[r].len()
                    ),
                ));
            }
            if l.weight
                .iter()
                .flatten()
                .chain(&l.bias)
                .any(|v| !v.is_finite())
            {
                return Err(HeadstabError::arg(
                    "layers",
                    format!("layer {i} has non-finite values"),
                ));
            }
            width = l.bias.len();
        }
        if width != 2 {
            return Err(HeadstabError::arg(
                "layers",
                format!("the last layer must output 2 actions, got {width}"),
            ));
        }
        if let Some(n) = &self.obs_norm {
            if n.mean.len() != obs_dim || n.var.len() != obs_dim {
                return Err(HeadstabError::arg(
                    "obs_norm",
                    format!("mean/var must have {obs_dim} entries"),
                ));
            }
            if n.var.iter().any(|v| !(v.is_finite() && *v >= 0.0))
                || n.mean.iter().any(|v| !v.is_finite())
                || n.clip.is_nan()
                || n.clip <= 0.0
                || n.epsilon.is_nan()
                || n.epsilon < 0.0
            {
                return Err(HeadstabError::arg(
                    "obs_norm",
                    "non-finite or negative statistics",
                ));
            }
        }
        Ok(())
    }

    /// Network output for one observation (computed in f64).
    pub fn forward(&self, obs: &[f32]) -> Vec<f64> {
        let mut x: Vec<f64> = obs.iter().map(|&v| v as f64).collect();
        if let Some(n) = &self.obs_norm {
            for (i, v) in x.iter_mut().enumerate() {
                *v = ((*v - n.mean[i]) / (n.var[i] + n.epsilon).sqrt()).clamp(-n.clip, n.clip);
            }
        }
        let last = self.layers.len() - 1;
        for (k, l) in self.layers.iter().enumerate() {
            let act = if k == last {
                self.output_activation
            } else {
                self.activation
            };
            x = l
                .weight
                .iter()
                .zip(&l.bias)
                .map(|(row, b)| act.apply(row.iter().zip(&x).map(|(w, v)| w * v).sum::<f64>() + b))
                .collect();
        }
        x
    }
}

impl NeckPolicy for Mlp {
    fn act(&self, obs: &[f32]) -> [f64; 2] {
        let y = self.forward(obs);
        [y[0], y[1]]
    }
}

/// How a policy's action drives the neck (the env's `neck_control` for learned controllers).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum ActionMode {
    /// The scaled action replaces the PD torques.
    Torque,
    /// The scaled action is added to the paper's PD torques.
    Residual,
}

/// The env settings a policy was trained with.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ControlConfig {
    /// Torque or residual.
    pub mode: ActionMode,
    /// Control period (s).
    pub control_dt: f64,
    /// Torques (N m) of action +1.
    pub torque_limits: [f64; 2],
    /// The observation ends with the next slope.
    pub observe_next_slope: bool,
}

impl ControlConfig {
    /// Observation length.
    pub fn obs_dim(&self) -> usize {
        2 * NQ + 2 + usize::from(self.observe_next_slope)
    }

    /// Check the values; errors name the field.
    pub fn validate(&self) -> Result<()> {
        if !(self.control_dt.is_finite() && self.control_dt > 0.0) {
            return Err(HeadstabError::arg("control_dt", "must be finite and > 0"));
        }
        if self
            .torque_limits
            .iter()
            .any(|v| !(v.is_finite() && *v > 0.0))
        {
            return Err(HeadstabError::arg(
                "torque_limits",
                "must be finite and > 0",
            ));
        }
        Ok(())
    }
}

/// An exported learned controller: `{"format": "headstab-policy-v1", "control": {...},
/// "params": {...}?, "mlp": {...}}` as written by `headstab_gym.policies.export_sb3`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct PolicyFile {
    /// Always "headstab-policy-v1".
    pub format: String,
    /// Env settings used in training.
    pub control: ControlConfig,
    /// Walker parameters used in training (defaults when absent).
    #[serde(default)]
    pub params: Option<WalkerParams>,
    /// The network.
    pub mlp: Mlp,
}

impl PolicyFile {
    /// Parse and validate.
    pub fn from_json(text: &str) -> Result<Self> {
        let f: PolicyFile =
            serde_json::from_str(text).map_err(|e| HeadstabError::Serde(e.to_string()))?;
        if f.format != "headstab-policy-v1" {
            return Err(HeadstabError::arg(
                "format",
                format!("expected \"headstab-policy-v1\", got {:?}", f.format),
            ));
        }
        f.control.validate()?;
        if let Some(p) = &f.params {
            p.validate()?;
        }
        f.mlp.validate(f.control.obs_dim())?;
        Ok(f)
    }
}

/// Model B driven by a [`NeckPolicy`] at the control period, as the env does, as a
/// [`StepProcess`] for the MFPT estimators.
#[derive(Debug, Clone)]
pub struct PolicyProcess {
    walker: Walker,
    policy: Arc<dyn NeckPolicy>,
    control: ControlConfig,
    sigma: f64,
    terrain: LookaheadSlopes,
    tilt: Tilt,
    state: Option<WalkerState>,
    xi: [f64; NXI],
    /// Time left in the current control period (s); 0 = decide at the next instant.
    period_left: f64,
    obs: Vec<f32>,
}

impl PolicyProcess {
    /// A process for Model B with `params`, driven by `policy` under `control`, on terrain of
    /// texture `sigma`.
    pub fn new(
        params: WalkerParams,
        policy: Arc<dyn NeckPolicy>,
        control: ControlConfig,
        sigma: f64,
    ) -> Result<Self> {
        if !sigma.is_finite() || sigma < 0.0 {
            return Err(HeadstabError::arg(
                "sigma",
                format!("slope std must be finite and >= 0, got {sigma}"),
            ));
        }
        control.validate()?;
        let walker = Walker::new(Model::B, params, NeckControl::External([0.0, 0.0]))?;
        let obs = vec![0.0; control.obs_dim()];
        Ok(PolicyProcess {
            walker,
            policy,
            control,
            sigma,
            terrain: LookaheadSlopes::new(sigma, Stream::episode(0, 0), Tilt::IDENTITY, false),
            tilt: Tilt::IDENTITY,
            state: None,
            xi: [0.0; NXI],
            period_left: 0.0,
            obs,
        })
    }

    /// The walker (Model B with the policy's parameters).
    pub fn walker(&self) -> &Walker {
        &self.walker
    }

    fn observe(&mut self) {
        let st = self.state.as_ref().expect("reset before observe");
        for k in 0..NQ {
            self.obs[k] = st.q[k] as f32;
            self.obs[NQ + k] = st.qd[k] as f32;
        }
        self.obs[2 * NQ] = st.step_time as f32;
        self.obs[2 * NQ + 1] = st.slope as f32;
        if self.control.observe_next_slope {
            self.obs[2 * NQ + 2] = self.terrain.next as f32;
        }
    }

    fn decide(&mut self) -> Result<()> {
        self.observe();
        let a = self.policy.act(&self.obs);
        if !(a[0].is_finite() && a[1].is_finite()) {
            return Err(HeadstabError::arg(
                "policy",
                format!("non-finite action {a:?}"),
            ));
        }
        let a = [a[0].clamp(-1.0, 1.0), a[1].clamp(-1.0, 1.0)];
        let tau = [
            a[0] * self.control.torque_limits[0],
            a[1] * self.control.torque_limits[1],
        ];
        self.walker.set_neck(match self.control.mode {
            ActionMode::Torque => NeckControl::External(tau),
            ActionMode::Residual => NeckControl::Residual(tau),
        });
        self.period_left = self.control.control_dt;
        Ok(())
    }
}

impl StepProcess for PolicyProcess {
    fn reset(&mut self, xi: &[f64; NXI], stream: Stream) -> Result<()> {
        let record = self.terrain.noise.record;
        self.terrain = LookaheadSlopes::new(self.sigma, stream, self.tilt, record);
        let first = self.terrain.next_slope();
        self.state = Some(self.walker.start_after_heel_strike(xi, first)?);
        self.xi = *xi;
        self.period_left = 0.0;
        Ok(())
    }

    fn step(&mut self) -> Result<StepOutcome> {
        if self.state.is_none() {
            return Err(HeadstabError::arg("process", "step() before reset()"));
        }
        loop {
            if self.period_left <= 1e-15 {
                self.decide()?;
            }
            let st = self.state.as_mut().expect("checked");
            let t0 = st.time;
            let adv = self.walker.integrate(st, self.period_left, None)?;
            self.period_left -= st.time - t0;
            match adv {
                Advance::TimeUp => self.period_left = 0.0,
                Advance::Fall(f) => return Ok(StepOutcome::Fall(f)),
                Advance::PreImpact => {
                    let xi = self.walker.section(st);
                    let next = self.terrain.next_slope();
                    self.walker.heel_strike(st, next);
                    self.xi = xi;
                    return Ok(StepOutcome::Step(xi));
                }
            }
        }
    }

    fn section(&self) -> [f64; NXI] {
        self.xi
    }

    fn reseed(&mut self, stream: Stream) {
        // the pending slope was not observed yet (splitting happens at heel strikes)
        self.terrain.reseed(stream);
    }

    fn steps(&self) -> u64 {
        self.state.as_ref().map_or(0, |s| s.steps)
    }

    fn sigma(&self) -> f64 {
        self.sigma
    }

    /// The tilt applies from the next [`reset`](StepProcess::reset) on (the importance sampler
    /// tilts its prototype, then resets a clone per excursion).
    fn set_tilt(&mut self, tilt: Tilt) -> Result<()> {
        tilt.check()?;
        self.tilt = tilt;
        self.terrain.noise.record = true;
        Ok(())
    }

    fn log_weight(&self) -> f64 {
        self.terrain.noise.log_w
    }

    fn noise_stats(&self) -> NoiseStats {
        self.terrain.noise.stats
    }

    fn noise_draws(&self) -> &[f64] {
        &self.terrain.noise.draws
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::batch::{BatchEnv, EnvConfig, NeckMode};
    use crate::limit_cycle::paper_limit_cycle;

    fn control() -> ControlConfig {
        ControlConfig {
            mode: ActionMode::Torque,
            control_dt: 0.01,
            torque_limits: [50.0, 50.0],
            observe_next_slope: false,
        }
    }

    /// The native process and the env engine agree step for step with the same policy and seed.
    #[test]
    fn policy_process_matches_the_env_engine() {
        let params = WalkerParams::default();
        let pd = PdPolicy::paper(&params, [50.0, 50.0]);
        let xi = paper_limit_cycle(&Walker::paper(Model::B)).unwrap().xi;
        for seed in [1u64, 2, 3] {
            let mut proc =
                PolicyProcess::new(params.clone(), Arc::new(pd), control(), 0.03).unwrap();
            proc.reset(&xi, Stream::episode(seed, 0)).unwrap();
            let mut native = 0;
            while let StepOutcome::Step(_) = proc.step().unwrap() {
                native += 1;
                if native > 400 {
                    break;
                }
            }
            let mut cfg = EnvConfig::new(NeckMode::Torque);
            cfg.control_dt = 0.01;
            cfg.terrain_sigma = 0.03;
            let mut env = BatchEnv::new(cfg.clone(), 1).unwrap();
            env.reset(0, Some(seed)).unwrap();
            let d = cfg.obs_dim();
            let mut obs = vec![0.0f32; d];
            let mut fin = vec![0.0f32; d];
            env.observe(0, &mut obs);
            let mut steps = 0;
            for _ in 0..100_000 {
                let a = pd.act(&obs);
                let out = env.step(&[a], &mut obs, &mut fin).unwrap();
                steps = out[0].walking_steps;
                if out[0].terminated || steps > 400 {
                    break;
                }
            }
            assert_eq!(native, steps, "seed {seed}");
            assert!(native > 0, "seed {seed}: the episode should walk");
        }
    }

    #[test]
    fn mlp_validates_shapes_and_computes() {
        let mlp = Mlp {
            layers: vec![
                Dense {
                    weight: vec![vec![0.1; 14], vec![-0.2; 14], vec![0.05; 14]],
                    bias: vec![0.0, 0.1, -0.1],
                },
                Dense {
                    weight: vec![vec![1.0, 0.5, -1.0], vec![0.0, 2.0, 1.0]],
                    bias: vec![0.3, -0.3],
                },
            ],
            activation: Activation::Tanh,
            output_activation: Activation::Identity,
            obs_norm: None,
        };
        mlp.validate(14).unwrap();
        assert!(mlp.validate(15).is_err());
        let obs = [1.0f32; 14];
        let h = [1.4f64.tanh(), (-2.8f64 + 0.1).tanh(), (0.7f64 - 0.1).tanh()];
        let y = mlp.forward(&obs);
        assert!((y[0] - (h[0] + 0.5 * h[1] - h[2] + 0.3)).abs() < 1e-12);
        assert!((y[1] - (2.0 * h[1] + h[2] - 0.3)).abs() < 1e-12);
        let bad = PolicyFile::from_json(r#"{"format": "x"}"#);
        assert!(bad.is_err());
    }
}
