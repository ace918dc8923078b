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

use crate::env_spec::{ActAt, ControlSpec, HeldAction, NeckMode, MAX_ACTION_DIM};
use crate::error::{HeadstabError, Result};
use crate::fastmath::tanh_f32;
use crate::mfpt::{NoiseStats, StepOutcome, StepProcess, Stream, Tilt};
use crate::model::{Model, NQ};
use crate::params::WalkerParams;
use crate::terrain::{LookaheadSlopes, SlopeSource};
use crate::walker::{Advance, Walker, WalkerState, GRID_TOL, NXI};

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
pub struct ZeroPolicy;

impl NeckPolicy for ZeroPolicy {
    fn act(&self, _obs: &[f32], out: &mut [f64]) {
        out.fill(0.0);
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
    /// Apply to every entry of `v` (single precision, as the trained network computes).
    #[inline(always)]
    fn apply_all(self, v: &mut [f32]) {
        match self {
            Activation::Identity => {}
            Activation::Tanh => v.iter_mut().for_each(|x| *x = tanh_f32(*x)),
            Activation::Relu => v.iter_mut().for_each(|x| *x = x.max(0.0)),
            Activation::Elu => v.iter_mut().for_each(|x| {
                if *x <= 0.0 {
                    *x = x.exp_m1()
                }
            }),
            Activation::Sigmoid => v.iter_mut().for_each(|x| *x = 1.0 / (1.0 + (-*x).exp())),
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
    /// Check shapes and values; `obs_dim` is the env's observation length and `action_dim` the
    /// action's.
    pub fn validate(&self, obs_dim: usize, action_dim: usize) -> Result<()> {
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
            if l.bias.len() > MAX_WIDTH {
                return Err(HeadstabError::arg(
                    "layers",
                    format!("layer {i} is {} wide; at most {MAX_WIDTH}", l.bias.len()),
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
                .any(|v| !(v.is_finite() && v.abs() <= MAX_WEIGHT))
            {
                return Err(HeadstabError::arg(
                    "layers",
                    format!(
                        "layer {i} has non-finite values or values beyond {MAX_WEIGHT:e} in \
                         magnitude (the network runs in single precision)"
                    ),
                ));
            }
            width = l.bias.len();
        }
        if width != action_dim {
            return Err(HeadstabError::arg(
                "layers",
                format!("the last layer must output {action_dim} actions, got {width}"),
            ));
        }
        if let Some(n) = &self.obs_norm {
            if n.mean.len() != obs_dim || n.var.len() != obs_dim {
                return Err(HeadstabError::arg(
                    "obs_norm",
                    format!("mean/var must have {obs_dim} entries"),
                ));
            }
            let finite = n.mean.iter().chain(&n.var).all(|v| v.is_finite());
            if !finite || n.var.iter().any(|v| *v < 0.0) {
                return Err(HeadstabError::arg(
                    "obs_norm",
                    "non-finite or negative statistics",
                ));
            }
            if !(n.clip.is_finite() && n.clip > 0.0) {
                return Err(HeadstabError::arg(
                    "obs_norm",
                    "clip must be finite and > 0",
                ));
            }
            if !(n.epsilon.is_finite() && n.epsilon >= 0.0) {
                return Err(HeadstabError::arg(
                    "obs_norm",
                    "epsilon must be finite and >= 0",
                ));
            }
            if let Some(i) = n.var.iter().position(|v| v + n.epsilon <= 0.0) {
                return Err(HeadstabError::arg(
                    "obs_norm",
                    format!("var[{i}] + epsilon must be > 0 (the normalization divides by it)"),
                ));
            }
        }
        Ok(())
    }

    /// The network compiled for evaluation (single-precision column-major weights, no
    /// allocation per call).
    pub fn compile(&self) -> MlpNet {
        let (shift, scale, clip) = match &self.obs_norm {
            Some(n) => (
                n.mean.clone(),
                n.var.iter().map(|v| 1.0 / (v + n.epsilon).sqrt()).collect(),
                n.clip,
            ),
            None => (Vec::new(), Vec::new(), f64::INFINITY),
        };
        let layers = self
            .layers
            .iter()
            .map(|l| {
                let (rows, cols) = (l.bias.len(), l.weight[0].len());
                let mut w = vec![0.0f32; rows * cols];
                for (i, row) in l.weight.iter().enumerate() {
                    for (j, v) in row.iter().enumerate() {
                        w[j * rows + i] = *v as f32;
                    }
                }
                DenseF32 {
                    w,
                    b: l.bias.iter().map(|v| *v as f32).collect(),
                    rows,
                    cols,
                }
            })
            .collect();
        MlpNet {
            layers,
            activation: self.activation,
            output_activation: self.output_activation,
            shift,
            scale,
            clip,
        }
    }

    /// Network output for one observation.
    pub fn forward(&self, obs: &[f32]) -> Vec<f64> {
        let net = self.compile();
        let mut out = vec![0.0; self.layers.last().map_or(0, |l| l.bias.len())];
        net.act(obs, &mut out);
        out
    }
}

/// Largest magnitude of a weight, bias or normalization clip: far beyond any trained network,
/// and small enough that single-precision layers cannot overflow on clipped inputs.
pub const MAX_WEIGHT: f64 = 1e6;

/// Widest layer an exported MLP may have.
pub const MAX_WIDTH: usize = 1024;

#[derive(Debug, Clone, PartialEq)]
struct DenseF32 {
    /// Column-major `rows x cols` weights: column `j` is `w[j * rows..(j + 1) * rows]`.
    w: Vec<f32>,
    b: Vec<f32>,
    rows: usize,
    cols: usize,
}

/// An [`Mlp`] laid out for fast evaluation in single precision, as the trained network runs
/// (float32 weights and activations; `tanh` by [`tanh_f32`]): each layer is
/// `y = b + sum_j W[:, j] x_j`, accumulated column by column so that the loop over outputs
/// vectorizes. The observation normalization (VecNormalize) is computed in double precision,
/// then rounded to f32, as VecNormalize and SB3 do.
#[derive(Debug, Clone, PartialEq)]
pub struct MlpNet {
    layers: Vec<DenseF32>,
    activation: Activation,
    output_activation: Activation,
    shift: Vec<f64>,
    scale: Vec<f64>,
    clip: f64,
}

thread_local! {
    /// Two layer buffers per thread (no allocation per evaluation).
    static SCRATCH: std::cell::RefCell<(Vec<f32>, Vec<f32>)> =
        std::cell::RefCell::new((vec![0.0; MAX_WIDTH], vec![0.0; MAX_WIDTH]));
}

/// One layer `y = act(b + W x)`; the same arithmetic in every instruction set (no fused
/// multiply-add), so results do not depend on the CPU, only the speed does.
#[inline]
fn layer(l: &DenseF32, x: &[f32], y: &mut [f32], act: Activation) {
    #[cfg(target_arch = "x86_64")]
    {
        if std::is_x86_feature_detected!("avx2") {
            // SAFETY: the CPU supports AVX2 (checked just above)
            unsafe { layer_avx2(l, x, y, act) };
            return;
        }
    }
    layer_generic(l, x, y, act);
}

#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2")]
unsafe fn layer_avx2(l: &DenseF32, x: &[f32], y: &mut [f32], act: Activation) {
    layer_generic(l, x, y, act);
}

#[inline(always)]
fn layer_generic(l: &DenseF32, x: &[f32], y: &mut [f32], act: Activation) {
    y.copy_from_slice(&l.b);
    for (col, xj) in l.w.chunks_exact(l.rows).zip(x) {
        for (yi, wi) in y.iter_mut().zip(col) {
            *yi += wi * xj;
        }
    }
    act.apply_all(y);
}

impl NeckPolicy for MlpNet {
    fn act(&self, obs: &[f32], out: &mut [f64]) {
        SCRATCH.with(|s| {
            let (a, b) = &mut *s.borrow_mut();
            self.forward_into(obs, a, b, out);
        });
    }
}

impl MlpNet {
    fn forward_into(&self, obs: &[f32], a: &mut [f32], b: &mut [f32], out: &mut [f64]) {
        for (i, v) in obs.iter().enumerate() {
            a[i] = if self.shift.is_empty() {
                *v
            } else {
                ((*v as f64 - self.shift[i]) * self.scale[i]).clamp(-self.clip, self.clip) as f32
            };
        }
        let last = self.layers.len() - 1;
        let (mut src, mut dst) = (a, b);
        let mut width = obs.len();
        for (k, l) in self.layers.iter().enumerate() {
            debug_assert_eq!(l.cols, width);
            let act = if k == last {
                self.output_activation
            } else {
                self.activation
            };
            layer(l, &src[..l.cols], &mut dst[..l.rows], act);
            width = l.rows;
            std::mem::swap(&mut src, &mut dst);
        }
        for (o, v) in out.iter_mut().zip(&src[..width]) {
            *o = *v as f64;
        }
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
            serde_json::from_str(text).map_err(|e| HeadstabError::Serde(e.to_string()))?;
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
        serde_json::to_string(self).map_err(|e| HeadstabError::Serde(e.to_string()))
    }
}

/// Model B driven by a [`NeckPolicy`] as the env drives it, as a [`StepProcess`] for the MFPT
/// estimators.
#[derive(Debug, Clone)]
pub struct PolicyProcess {
    walker: Walker,
    policy: Arc<dyn NeckPolicy>,
    control: ControlSpec,
    sigma: f64,
    terrain: LookaheadSlopes,
    tilt: Tilt,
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
        crate::mfpt::check_sigma(sigma)?;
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
            sigma,
            terrain: LookaheadSlopes::new(sigma, Stream::episode(0, 0), Tilt::IDENTITY, false),
            tilt: Tilt::IDENTITY,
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
        self.held.set(&a, k);
        let neck = self
            .control
            .neck_control(self.walker.params(), &self.held.action[..k]);
        self.walker.set_neck(neck);
        self.held.period_left = self.control.control_dt;
        Ok(())
    }

    fn finish_step(&mut self) -> StepOutcome {
        let st = self.state.as_mut().expect("checked");
        let xi = self.walker.section(st);
        let next = self.terrain.next_slope();
        self.walker.heel_strike(st, next);
        self.xi = xi;
        StepOutcome::Step(xi)
    }
}

impl StepProcess for PolicyProcess {
    fn reset(&mut self, xi: &[f64; NXI], stream: Stream) -> Result<()> {
        let record = self.terrain.noise.record;
        self.terrain = LookaheadSlopes::new(self.sigma, stream, self.tilt, record);
        let first = self.terrain.next_slope();
        self.state = Some(self.walker.start_after_heel_strike(xi, first)?);
        self.xi = *xi;
        self.held = HeldAction::default();
        Ok(())
    }

    fn step(&mut self) -> Result<StepOutcome> {
        if self.state.is_none() {
            return Err(HeadstabError::arg("process", "step() before reset()"));
        }
        if self.control.act_at == ActAt::HeelStrike {
            self.decide()?;
            let st = self.state.as_mut().expect("checked");
            return match self.walker.integrate(st, f64::INFINITY, None)? {
                Advance::PreImpact => Ok(self.finish_step()),
                Advance::Fall(f) => Ok(StepOutcome::Fall(f)),
                Advance::TimeUp => unreachable!("infinite duration"),
            };
        }
        loop {
            if self.held.period_left <= GRID_TOL {
                self.decide()?;
            }
            let st = self.state.as_mut().expect("checked");
            let t0 = st.time;
            let adv = self.walker.integrate(st, self.held.period_left, None)?;
            self.held.period_left -= st.time - t0;
            match adv {
                Advance::TimeUp => self.held.period_left = 0.0,
                Advance::Fall(f) => return Ok(StepOutcome::Fall(f)),
                Advance::PreImpact => return Ok(self.finish_step()),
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
    use crate::batch::{BatchEnv, EnvConfig};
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
        cases.push((torque, Arc::new(PdPolicy::paper(&params, DEFAULT_LIMITS))));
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
        mlp.validate(14, 2).unwrap();
        assert!(mlp.validate(15, 2).is_err());
        assert!(mlp.validate(14, 4).is_err());
        // single precision: a few f32 ulps from the double-precision hand computation
        let obs = [1.0f32; 14];
        let h = [1.4f64.tanh(), (-2.8f64 + 0.1).tanh(), (0.7f64 - 0.1).tanh()];
        let y = mlp.forward(&obs);
        assert!((y[0] - (h[0] + 0.5 * h[1] - h[2] + 0.3)).abs() < 2e-6);
        assert!((y[1] - (2.0 * h[1] + h[2] - 0.3)).abs() < 2e-6);
        // observation normalization: (x - mean) / sqrt(var + eps), clipped
        let mut normed = mlp.clone();
        normed.obs_norm = Some(ObsNorm {
            mean: vec![0.5; 14],
            var: vec![3.0; 14],
            clip: 0.25,
            epsilon: 1.0,
        });
        let z = 0.25f64; // (1 - 0.5) / 2 = 0.25, at the clip
        let h = [
            (14.0 * 0.1 * z).tanh(),
            (-14.0 * 0.2 * z + 0.1).tanh(),
            (14.0 * 0.05 * z - 0.1).tanh(),
        ];
        let y = normed.forward(&obs);
        assert!((y[0] - (h[0] + 0.5 * h[1] - h[2] + 0.3)).abs() < 2e-6);
        let bad = PolicyFile::from_json(r#"{"format": "x"}"#);
        assert!(bad.is_err());
    }
}
