//! N walkers stepped together: the engine of the Gymnasium environments (single and vector).
//!
//! One [`EnvSlot`] is one environment: a walker, its state, its terrain stream and its episode
//! bookkeeping. [`BatchEnv::step`] advances every slot by one control period with a held action,
//! in parallel with rayon. The single env is a batch of one, so a vector env and N single envs
//! run the same code and agree step for step.
//!
//! Seeding: slot `i` seeded with `seed` draws its slopes from the stream `(seed,
//! episode)` (the draws of `RoughTerrain::new(sigma, seed, episode)`, one ahead for the
//! observation), where `episode` counts the resets since that seeding (0 for the seeded reset). Its
//! initial-state noise comes from an independent ChaCha8 stream of the same `(seed, episode)`.
//! Nothing depends on the thread count or on the other slots.

use std::collections::{HashMap, VecDeque};
use std::sync::{Mutex, OnceLock};

use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, StandardNormal};
use rayon::prelude::*;

use crate::control::NeckControl;
use crate::error::{HeadstabError, Result};
use crate::events::FallReason;
use crate::limit_cycle::{paper_limit_cycle, LimitCycle};
use crate::mfpt::process::LookaheadSlopes;
use crate::model::{Model, NQ};
use crate::params::WalkerParams;
use crate::terrain::SlopeSource;
use crate::walker::{free_components, Walker, WalkerState, NXI, XI_ETA};

/// Stream offset of the initial-state noise (the terrain uses stream `episode`).
const NOISE_STREAM: u64 = 1 << 62;
/// Footholds kept per slot for rendering.
const FOOTHOLDS: usize = 32;

/// Who sets the neck and head torques in the environment.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum NeckMode {
    /// Model B; the action (scaled by the torque limits) replaces the PD torques.
    Torque,
    /// Model B; the scaled action is added to the paper's PD torques.
    Residual,
    /// Model B with the paper's PD; the action is ignored.
    Pd,
    /// Model A (rigid neck); the action is ignored.
    Rigid,
}

impl NeckMode {
    /// Parse "torque" | "residual" | "pd" | "rigid".
    pub fn parse(s: &str) -> Result<Self> {
        Ok(match s {
            "torque" => NeckMode::Torque,
            "residual" => NeckMode::Residual,
            "pd" => NeckMode::Pd,
            "rigid" => NeckMode::Rigid,
            _ => {
                return Err(HeadstabError::arg(
                    "neck_control",
                    format!("expected 'torque', 'residual', 'pd' or 'rigid', got {s:?}"),
                ))
            }
        })
    }

    /// The walker model this mode simulates.
    pub fn model(self) -> Model {
        match self {
            NeckMode::Rigid => Model::A,
            _ => Model::B,
        }
    }
}

/// What happens to a slot whose episode ended.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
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
#[derive(Debug, Clone, PartialEq)]
pub struct EnvConfig {
    /// Neck-control mode (selects the model).
    pub neck_mode: NeckMode,
    /// Walker parameters.
    pub params: WalkerParams,
    /// Control period (s): one env step integrates this long with the action held.
    pub control_dt: f64,
    /// Texture of the rough terrain (rad).
    pub terrain_sigma: f64,
    /// Truncate once this many walking steps are completed.
    pub max_walking_steps: Option<u64>,
    /// Truncate after this many env steps (the TimeLimit of the vector env).
    pub max_episode_steps: Option<u64>,
    /// Append the slope of the next stance to the observation.
    pub observe_next_slope: bool,
    /// Torques (N m) of action +1 on the neck and head joints.
    pub torque_limits: [f64; 2],
    /// Reward per completed walking step.
    pub step_reward: f64,
    /// Weight of the torque cost `control_dt * sum((tau / limit)^2)` per env step.
    pub ctrl_cost_weight: f64,
    /// Standard deviation of the Gaussian noise added to the free limit-cycle entries at reset.
    pub reset_noise_scale: f64,
    /// Autoreset behaviour.
    pub autoreset: AutoReset,
}

impl EnvConfig {
    /// Defaults of `HeadStabWalker-v0` except the given mode.
    pub fn new(neck_mode: NeckMode) -> Self {
        EnvConfig {
            neck_mode,
            params: WalkerParams::default(),
            control_dt: 0.01,
            terrain_sigma: 0.03,
            max_walking_steps: None,
            max_episode_steps: None,
            observe_next_slope: false,
            torque_limits: [50.0, 50.0],
            step_reward: 1.0,
            ctrl_cost_weight: 0.1,
            reset_noise_scale: 0.0,
            autoreset: AutoReset::Disabled,
        }
    }

    /// Length of one observation.
    pub fn obs_dim(&self) -> usize {
        2 * NQ + 2 + usize::from(self.observe_next_slope)
    }

    /// Check every field; errors name the argument.
    pub fn validate(&self) -> Result<()> {
        self.params.validate()?;
        let pos = |name: &str, v: f64| -> Result<()> {
            if v.is_finite() && v > 0.0 {
                Ok(())
            } else {
                Err(HeadstabError::arg(
                    name,
                    format!("must be finite and > 0, got {v}"),
                ))
            }
        };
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
        pos("control_dt", self.control_dt)?;
        nonneg("terrain_sigma", self.terrain_sigma)?;
        pos("torque_limits", self.torque_limits[0])?;
        pos("torque_limits", self.torque_limits[1])?;
        nonneg("reset_noise_scale", self.reset_noise_scale)?;
        if !self.step_reward.is_finite() {
            return Err(HeadstabError::arg("step_reward", "must be finite"));
        }
        nonneg("ctrl_cost_weight", self.ctrl_cost_weight)?;
        if self.max_walking_steps == Some(0) {
            return Err(HeadstabError::arg("max_walking_steps", "must be >= 1"));
        }
        if self.max_episode_steps == Some(0) {
            return Err(HeadstabError::arg("max_episode_steps", "must be >= 1"));
        }
        Ok(())
    }
}

/// The limit cycle of `(model, params)` with the paper's PD, computed once per process.
pub fn cached_limit_cycle(model: Model, params: &WalkerParams) -> Result<LimitCycle> {
    static CACHE: OnceLock<Mutex<HashMap<(Model, String), LimitCycle>>> = OnceLock::new();
    let key = (model, params.to_json());
    let cache = CACHE.get_or_init(|| Mutex::new(HashMap::new()));
    if let Some(c) = cache.lock().map_err(|_| poisoned())?.get(&key) {
        return Ok(c.clone());
    }
    let walker = Walker::new(model, params.clone(), NeckControl::PaperPd)?;
    let cycle = paper_limit_cycle(&walker)?;
    cache
        .lock()
        .map_err(|_| poisoned())?
        .insert(key, cycle.clone());
    Ok(cycle)
}

fn poisoned() -> HeadstabError {
    HeadstabError::StepMap("limit-cycle cache poisoned by an earlier panic".into())
}

/// One environment.
#[derive(Debug, Clone)]
pub struct EnvSlot {
    walker: Walker,
    /// Current state.
    pub state: WalkerState,
    terrain: LookaheadSlopes,
    /// Seed of the last seeded reset.
    pub seed: u64,
    /// Resets since the last seeded one.
    pub episode: u64,
    /// Env steps in the current episode.
    pub elapsed: u64,
    /// The episode ended and the slot waits for its NEXT_STEP reset.
    pub needs_reset: bool,
    /// The neck and head torques (N m) applied at the start of the last env step.
    pub last_torques: [f64; 2],
    /// Recent stance toes (world, m) with the slope of the ground starting there (rad).
    pub footholds: VecDeque<([f64; 2], f64)>,
}

/// What one env step of one slot produced.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct StepOut {
    /// Reward of the step.
    pub reward: f64,
    /// The walker fell.
    pub terminated: bool,
    /// The episode was cut (walking-step or env-step limit).
    pub truncated: bool,
    /// Why it fell.
    pub fall: Option<FallReason>,
    /// Walking steps completed during this env step.
    pub new_steps: u32,
    /// Walking steps of the episode after this env step (before any same-step reset).
    pub walking_steps: u64,
    /// Slope under the stance after this env step (before any same-step reset).
    pub slope: f64,
    /// Neck and head torques (N m) applied at the start of the step.
    pub neck_torques: [f64; 2],
    /// This step was a NEXT_STEP reset (action ignored, reward 0).
    pub was_reset: bool,
}

/// N environments with one configuration.
#[derive(Debug, Clone)]
pub struct BatchEnv {
    cfg: EnvConfig,
    cycle_xi: [f64; NXI],
    /// The environments.
    pub slots: Vec<EnvSlot>,
}

impl BatchEnv {
    /// `n` environments, all reset with seeds `0..n` (call [`BatchEnv::reset`] to reseed).
    pub fn new(cfg: EnvConfig, n: usize) -> Result<Self> {
        cfg.validate()?;
        if n == 0 {
            return Err(HeadstabError::arg("num_envs", "must be >= 1"));
        }
        let model = cfg.neck_mode.model();
        let cycle = cached_limit_cycle(model, &cfg.params)?;
        let neck = match cfg.neck_mode {
            NeckMode::Torque => NeckControl::External([0.0, 0.0]),
            NeckMode::Residual => NeckControl::Residual([0.0, 0.0]),
            NeckMode::Pd | NeckMode::Rigid => NeckControl::PaperPd,
        };
        let walker = Walker::new(model, cfg.params.clone(), neck)?;
        let state = walker.start_after_heel_strike(&cycle.xi, 0.0)?;
        let slot = EnvSlot {
            walker,
            state,
            terrain: LookaheadSlopes::episode(cfg.terrain_sigma, 0, 0),
            seed: 0,
            episode: 0,
            elapsed: 0,
            needs_reset: false,
            last_torques: [0.0, 0.0],
            footholds: VecDeque::new(),
        };
        let mut b = BatchEnv {
            cycle_xi: cycle.xi,
            cfg,
            slots: vec![slot; n],
        };
        for i in 0..n {
            b.reset(i, Some(i as u64))?;
        }
        Ok(b)
    }

    /// The configuration.
    pub fn config(&self) -> &EnvConfig {
        &self.cfg
    }

    /// Number of environments.
    pub fn len(&self) -> usize {
        self.slots.len()
    }

    /// Always false (a batch has at least one environment).
    pub fn is_empty(&self) -> bool {
        self.slots.is_empty()
    }

    /// The pre-impact limit-cycle state the episodes start from.
    pub fn cycle_xi(&self) -> [f64; NXI] {
        self.cycle_xi
    }

    /// Reset slot `i`: with a seed, episode 0 of that seed; without, the next episode.
    pub fn reset(&mut self, i: usize, seed: Option<u64>) -> Result<()> {
        let n = self.slots.len();
        let slot = self
            .slots
            .get_mut(i)
            .ok_or_else(|| HeadstabError::arg("index", format!("{i} out of range for {n} envs")))?;
        reset_slot(&self.cfg, &self.cycle_xi, slot, seed)
    }

    /// Observation of slot `i` into `out` (length [`EnvConfig::obs_dim`]).
    pub fn observe(&self, i: usize, out: &mut [f32]) {
        observe(&self.cfg, &self.slots[i], out);
    }

    /// All observations, row-major `n x obs_dim`.
    pub fn observe_all(&self, out: &mut [f32]) {
        let d = self.cfg.obs_dim();
        for (slot, row) in self.slots.iter().zip(out.chunks_mut(d)) {
            observe(&self.cfg, slot, row);
        }
    }

    /// One env step of every slot with `actions[i]` (in [-1, 1], clipped). Writes the new
    /// observations to `obs` (`n x obs_dim`) and, for `AutoReset::SameStep`, the final
    /// observation of every slot whose episode ended to `final_obs`.
    pub fn step(
        &mut self,
        actions: &[[f64; 2]],
        obs: &mut [f32],
        final_obs: &mut [f32],
    ) -> Result<Vec<StepOut>> {
        let n = self.slots.len();
        let d = self.cfg.obs_dim();
        if actions.len() != n || obs.len() != n * d || final_obs.len() != n * d {
            return Err(HeadstabError::arg(
                "actions",
                format!("expected {n} actions and {n} x {d} observation buffers"),
            ));
        }
        if actions.iter().flatten().any(|a| !a.is_finite()) {
            return Err(HeadstabError::arg(
                "action",
                "must be finite (got NaN or inf)",
            ));
        }
        let cfg = &self.cfg;
        let xi = &self.cycle_xi;
        #[allow(clippy::type_complexity)]
        let work = |((slot, a), (o, fo)): ((&mut EnvSlot, &[f64; 2]), (&mut [f32], &mut [f32]))| {
            step_slot(cfg, xi, slot, *a, o, fo)
        };
        let results: Vec<Result<StepOut>> = if n == 1 {
            self.slots
                .iter_mut()
                .zip(actions.iter())
                .zip(obs.chunks_mut(d).zip(final_obs.chunks_mut(d)))
                .map(work)
                .collect()
        } else {
            self.slots
                .par_iter_mut()
                .zip(actions.par_iter())
                .zip(obs.par_chunks_mut(d).zip(final_obs.par_chunks_mut(d)))
                .map(work)
                .collect()
        };
        results.into_iter().collect()
    }
}

fn reset_slot(
    cfg: &EnvConfig,
    cycle_xi: &[f64; NXI],
    slot: &mut EnvSlot,
    seed: Option<u64>,
) -> Result<()> {
    match seed {
        Some(s) => {
            slot.seed = s;
            slot.episode = 0;
        }
        None => slot.episode += 1,
    }
    slot.terrain = LookaheadSlopes::episode(cfg.terrain_sigma, slot.seed, slot.episode);
    let mut xi = *cycle_xi;
    if cfg.reset_noise_scale > 0.0 {
        let mut rng = ChaCha8Rng::seed_from_u64(slot.seed);
        rng.set_stream(NOISE_STREAM + slot.episode);
        for &k in free_components(cfg.neck_mode.model()) {
            let z: f64 = StandardNormal.sample(&mut rng);
            xi[k] += cfg.reset_noise_scale * z;
        }
        xi[XI_ETA] = 0.0;
    }
    let first = slot.terrain.next_slope();
    slot.state = slot.walker.start_after_heel_strike(&xi, first)?;
    slot.elapsed = 0;
    slot.needs_reset = false;
    slot.last_torques = [0.0, 0.0];
    slot.footholds.clear();
    slot.footholds
        .push_back((slot.state.stance_toe, slot.state.slope));
    Ok(())
}

fn observe(cfg: &EnvConfig, slot: &EnvSlot, out: &mut [f32]) {
    let st = &slot.state;
    for k in 0..NQ {
        out[k] = st.q[k] as f32;
        out[NQ + k] = st.qd[k] as f32;
    }
    out[2 * NQ] = st.step_time as f32;
    out[2 * NQ + 1] = st.slope as f32;
    if cfg.observe_next_slope {
        out[2 * NQ + 2] = slot.terrain.next as f32;
    }
}

fn step_slot(
    cfg: &EnvConfig,
    cycle_xi: &[f64; NXI],
    slot: &mut EnvSlot,
    action: [f64; 2],
    obs: &mut [f32],
    final_obs: &mut [f32],
) -> Result<StepOut> {
    if slot.needs_reset {
        reset_slot(cfg, cycle_xi, slot, None)?;
        observe(cfg, slot, obs);
        return Ok(StepOut {
            walking_steps: 0,
            slope: slot.state.slope,
            was_reset: true,
            ..Default::default()
        });
    }
    let a = [action[0].clamp(-1.0, 1.0), action[1].clamp(-1.0, 1.0)];
    let tau = [a[0] * cfg.torque_limits[0], a[1] * cfg.torque_limits[1]];
    match cfg.neck_mode {
        NeckMode::Torque => slot.walker.set_neck(NeckControl::External(tau)),
        NeckMode::Residual => slot.walker.set_neck(NeckControl::Residual(tau)),
        NeckMode::Pd | NeckMode::Rigid => {}
    }
    let t = slot.walker.dynamics.torques(&slot.state.q, &slot.state.qd);
    let applied = [t.tau_n, t.tau_h];
    slot.last_torques = applied;
    let out = slot
        .walker
        .run(&mut slot.state, &mut slot.terrain, cfg.control_dt, None)?;
    for s in &out.steps {
        let prev = slot.footholds.back().map_or([0.0, 0.0], |f| f.0);
        let d = s.impact.toe_displacement;
        slot.footholds
            .push_back(([prev[0] + d[0], prev[1] + d[1]], s.next_slope));
        while slot.footholds.len() > FOOTHOLDS {
            slot.footholds.pop_front();
        }
    }
    slot.elapsed += 1;
    let cost = cfg.control_dt
        * ((applied[0] / cfg.torque_limits[0]).powi(2)
            + (applied[1] / cfg.torque_limits[1]).powi(2));
    let new_steps = out.steps.len() as u32;
    let terminated = out.fall.is_some();
    let truncated = !terminated
        && (cfg.max_walking_steps.is_some_and(|m| slot.state.steps >= m)
            || cfg.max_episode_steps.is_some_and(|m| slot.elapsed >= m));
    let res = StepOut {
        reward: cfg.step_reward * f64::from(new_steps) - cfg.ctrl_cost_weight * cost,
        terminated,
        truncated,
        fall: out.fall.map(|f| f.reason),
        new_steps,
        walking_steps: slot.state.steps,
        slope: slot.state.slope,
        neck_torques: applied,
        was_reset: false,
    };
    observe(cfg, slot, obs);
    if terminated || truncated {
        match cfg.autoreset {
            AutoReset::Disabled => {}
            AutoReset::NextStep => slot.needs_reset = true,
            AutoReset::SameStep => {
                final_obs.copy_from_slice(obs);
                reset_slot(cfg, cycle_xi, slot, None)?;
                observe(cfg, slot, obs);
            }
        }
    }
    Ok(res)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn run(b: &mut BatchEnv, k: usize, a: [f64; 2]) -> Vec<Vec<StepOut>> {
        let n = b.len();
        let d = b.config().obs_dim();
        let mut obs = vec![0.0; n * d];
        let mut fo = vec![0.0; n * d];
        (0..k)
            .map(|_| b.step(&vec![a; n], &mut obs, &mut fo).unwrap())
            .collect()
    }

    #[test]
    fn batch_equals_single_slots() {
        let mut cfg = EnvConfig::new(NeckMode::Pd);
        cfg.autoreset = AutoReset::NextStep;
        let mut batch = BatchEnv::new(cfg.clone(), 3).unwrap();
        let all = run(&mut batch, 120, [0.0, 0.0]);
        for i in 0..3 {
            let mut single = BatchEnv::new(cfg.clone(), 1).unwrap();
            single.reset(0, Some(i as u64)).unwrap();
            let one = run(&mut single, 120, [0.0, 0.0]);
            for (t, row) in all.iter().enumerate() {
                assert_eq!(row[i], one[t][0], "env {i} step {t}");
            }
            assert_eq!(single.slots[0].state, batch.slots[i].state);
        }
    }

    #[test]
    fn walks_and_counts_steps() {
        let cfg = EnvConfig::new(NeckMode::Rigid);
        let mut b = BatchEnv::new(cfg, 1).unwrap();
        let out = run(&mut b, 200, [0.0, 0.0]);
        let steps: u32 = out.iter().map(|r| r[0].new_steps).sum();
        assert!(steps >= 2, "{steps}");
    }
}
