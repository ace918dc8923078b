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
use serde::{Deserialize, Serialize};

use crate::control::NeckDrive;
use crate::control_loop::HeldAction;
use crate::env_spec::MAX_ACTION_DIM;
use crate::error::{HeadstabError, Result};
use crate::events::FallReason;
use crate::limit_cycle::{paper_limit_cycle, LimitCycle};
mod config;
use crate::model::Model;
use crate::params::WalkerParams;
use crate::section::{free_components, NXI, XI_ETA};
use crate::terrain::{LookaheadSlopes, SlopeSource};
use crate::walker::{Advance, Walker, WalkerState};
pub use config::{
    AutoReset, EnvConfig, DEFAULT_CTRL_COST_WEIGHT, DEFAULT_FALL_PENALTY, DEFAULT_STEP_REWARD,
    DEFAULT_TERRAIN_SIGMA, MAX_RESET_NOISE, MAX_TERRAIN_SIGMA,
};

/// Stream offset of the initial-state noise (the terrain uses stream `episode`).
const NOISE_STREAM: u64 = 1 << 62;
/// Footholds kept per slot for rendering.
const FOOTHOLDS: usize = 32;

/// The limit cycle of `(model, params)` with the paper's PD, computed once per process.
pub fn cached_limit_cycle(model: Model, params: &WalkerParams) -> Result<LimitCycle> {
    static CACHE: OnceLock<Mutex<HashMap<(Model, String), LimitCycle>>> = OnceLock::new();
    let key = (model, params.to_json());
    let cache = CACHE.get_or_init(|| Mutex::new(HashMap::new()));
    if let Some(c) = cache.lock().map_err(|_| poisoned())?.get(&key) {
        return Ok(c.clone());
    }
    let walker = Walker::new(model, params.clone(), NeckDrive::PaperPd)?;
    let cycle = paper_limit_cycle(&walker)?;
    cache
        .lock()
        .map_err(|_| poisoned())?
        .insert(key, cycle.clone());
    Ok(cycle)
}

fn poisoned() -> HeadstabError {
    HeadstabError::CachePoisoned("limit-cycle")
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
    /// The action held since the last decision (zero after a reset).
    pub held: HeldAction,
    /// Recent stance toes (world, m) with the slope of the ground starting there (rad).
    pub footholds: VecDeque<([f64; 2], f64)>,
}

impl EnvSlot {
    /// The slope (rad) the next heel strike will use (the env's one-step terrain preview).
    pub fn next_slope(&self) -> f64 {
        self.terrain.next
    }
}

/// Everything of a slot that is not a function of the configuration: enough to continue exactly
/// where it stopped (the terrain stream is replayed from `(seed, episode)` and the walking steps
/// of the episode, since each heel strike draws one slope).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SlotSnapshot {
    /// The walker's state.
    pub state: WalkerState,
    /// Seed of the last seeded reset.
    pub seed: u64,
    /// Resets since then.
    pub episode: u64,
    /// Env steps in the episode.
    pub elapsed: u64,
    /// Waiting for a NEXT_STEP reset.
    pub needs_reset: bool,
    /// Torques applied at the start of the last env step (N m).
    pub last_torques: [f64; 2],
    /// The held action.
    pub action: [f64; MAX_ACTION_DIM],
    /// Recent stance toes and slopes.
    pub footholds: Vec<([f64; 2], f64)>,
}

/// A whole batch: configuration and slots (`BatchEnv::snapshot` / `BatchEnv::restore`).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct BatchSnapshot {
    /// The configuration.
    pub config: EnvConfig,
    /// One entry per slot.
    pub slots: Vec<SlotSnapshot>,
}

/// What one env step of one slot produced.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct StepOut {
    /// Reward of the step.
    pub reward: f64,
    /// The walker fell.
    pub terminated: bool,
    /// A limit was reached (walking steps or env steps), also on the step of a fall, as
    /// Gymnasium's TimeLimit reports it.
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
        let model = cfg.control.mode.model();
        let cycle = cached_limit_cycle(model, &cfg.params)?;
        let neck = cfg.control.resting_control(&cfg.params);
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
            held: HeldAction::default(),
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

    /// The batch's state: its configuration and every slot's walker, counters and held action.
    pub fn snapshot(&self) -> BatchSnapshot {
        BatchSnapshot {
            config: self.cfg.clone(),
            slots: self
                .slots
                .iter()
                .map(|s| SlotSnapshot {
                    state: s.state.clone(),
                    seed: s.seed,
                    episode: s.episode,
                    elapsed: s.elapsed,
                    needs_reset: s.needs_reset,
                    last_torques: s.last_torques,
                    action: s.held.action,
                    footholds: s.footholds.iter().copied().collect(),
                })
                .collect(),
        }
    }

    /// A batch that continues exactly where `snap` was taken: the same observations, and the
    /// same future of every slot (its terrain replayed to the same draw).
    pub fn restore(snap: &BatchSnapshot) -> Result<Self> {
        let mut b = BatchEnv::new(snap.config.clone(), snap.slots.len())?;
        let spec = b.cfg.control.clone();
        let k = spec.action_dim();
        for (slot, s) in b.slots.iter_mut().zip(&snap.slots) {
            if s.state.q.iter().chain(&s.state.qd).any(|v| !v.is_finite()) {
                return Err(HeadstabError::arg("snapshot", "non-finite walker state"));
            }
            slot.seed = s.seed;
            slot.episode = s.episode;
            slot.terrain = LookaheadSlopes::episode(b.cfg.terrain_sigma, s.seed, s.episode);
            // one draw at the reset (the first stance) and one per heel strike since
            for _ in 0..=s.state.steps {
                slot.terrain.next_slope();
            }
            slot.state = s.state.clone();
            slot.elapsed = s.elapsed;
            slot.needs_reset = s.needs_reset;
            slot.last_torques = s.last_torques;
            slot.held.decide(&spec, &mut slot.walker, &s.action[..k]);
            // the next env step decides anew; only the observed previous action matters
            slot.held.period_left = 0.0;
            slot.footholds = s.footholds.iter().copied().collect();
        }
        Ok(b)
    }

    /// Change the terrain texture (rad) from each slot's next reset on (a training curriculum);
    /// validated like the configuration.
    pub fn set_terrain_sigma(&mut self, sigma: f64) -> Result<()> {
        let mut cfg = self.cfg.clone();
        cfg.terrain_sigma = sigma;
        cfg.validate()?;
        self.cfg = cfg;
        Ok(())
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

    /// Reset slot `i` to episode `episode` of the run seeded `seed` (terrain stream `(seed,
    /// episode)`, as episode `episode` of the direct MFPT estimator); later resets without a
    /// seed continue with `episode + 1`.
    pub fn reset_episode(&mut self, i: usize, seed: u64, episode: u64) -> Result<()> {
        let n = self.slots.len();
        let slot = self
            .slots
            .get_mut(i)
            .ok_or_else(|| HeadstabError::arg("index", format!("{i} out of range for {n} envs")))?;
        slot.seed = seed;
        slot.episode = episode.wrapping_sub(1);
        reset_slot(&self.cfg, &self.cycle_xi, slot, None)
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

    /// One env step of every slot with the action row `actions[i * action_dim..]` (entries in
    /// [-1, 1], clipped). Writes the new observations to `obs` (`n x obs_dim`) and, for
    /// `AutoReset::SameStep`, the final observation of every slot whose episode ended to
    /// `final_obs`.
    pub fn step(
        &mut self,
        actions: &[f64],
        obs: &mut [f32],
        final_obs: &mut [f32],
    ) -> Result<Vec<StepOut>> {
        let n = self.slots.len();
        let d = self.cfg.obs_dim();
        let k = self.cfg.action_dim();
        if actions.len() != n * k || obs.len() != n * d || final_obs.len() != n * d {
            return Err(HeadstabError::arg(
                "actions",
                format!("expected {n} x {k} actions and {n} x {d} observation buffers"),
            ));
        }
        if actions.iter().any(|a| !a.is_finite()) {
            return Err(HeadstabError::arg(
                "action",
                "must be finite (got NaN or inf)",
            ));
        }
        let cfg = &self.cfg;
        let xi = &self.cycle_xi;
        #[allow(clippy::type_complexity)]
        let work = |((slot, a), (o, fo)): ((&mut EnvSlot, &[f64]), (&mut [f32], &mut [f32]))| {
            step_slot(cfg, xi, slot, a, o, fo)
        };
        let results: Vec<Result<StepOut>> = if n == 1 {
            self.slots
                .iter_mut()
                .zip(actions.chunks(k))
                .zip(obs.chunks_mut(d).zip(final_obs.chunks_mut(d)))
                .map(work)
                .collect()
        } else {
            self.slots
                .par_iter_mut()
                .zip(actions.par_chunks(k))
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
        None => slot.episode = slot.episode.wrapping_add(1),
    }
    slot.terrain = LookaheadSlopes::episode(cfg.terrain_sigma, slot.seed, slot.episode);
    let mut xi = *cycle_xi;
    if cfg.reset_noise_scale > 0.0 {
        let mut rng = ChaCha8Rng::seed_from_u64(slot.seed);
        rng.set_stream(NOISE_STREAM + slot.episode);
        for &k in free_components(cfg.control.mode.model()) {
            let z: f64 = StandardNormal.sample(&mut rng);
            xi[k] += cfg.reset_noise_scale * z;
        }
        xi[XI_ETA] = 0.0;
    }
    let first = slot.terrain.next_slope();
    slot.state = slot
        .walker
        .start_after_heel_strike(&xi, first)
        .map_err(|e| {
            if cfg.reset_noise_scale > 0.0 {
                HeadstabError::arg(
                    "reset_noise_scale",
                    format!(
                        "the perturbed start of episode {} of seed {} is not a walking state \
                         ({e}); use a smaller noise",
                        slot.episode, slot.seed
                    ),
                )
            } else {
                e
            }
        })?;
    slot.elapsed = 0;
    slot.needs_reset = false;
    slot.last_torques = [0.0, 0.0];
    slot.held.reset(&cfg.control, &mut slot.walker);
    slot.footholds.clear();
    slot.footholds
        .push_back((slot.state.stance_toe, slot.state.slope));
    Ok(())
}

fn observe(cfg: &EnvConfig, slot: &EnvSlot, out: &mut [f32]) {
    cfg.control
        .observe(&slot.state, slot.terrain.next, &slot.held.action, out);
}

fn step_slot(
    cfg: &EnvConfig,
    cycle_xi: &[f64; NXI],
    slot: &mut EnvSlot,
    action: &[f64],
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
    let spec = &cfg.control;
    slot.held.decide(spec, &mut slot.walker, action);
    let t = slot.walker.dynamics.torques(&slot.state.q, &slot.state.qd);
    let applied = [t.tau_n, t.tau_h];
    slot.last_torques = applied;
    let t0 = slot.state.time;
    let mut steps = Vec::new();
    let mut fall = None;
    loop {
        match slot.held.advance(&slot.walker, &mut slot.state)? {
            Advance::TimeUp => break,
            Advance::Fall(f) => {
                fall = Some(f);
                break;
            }
            Advance::PreImpact => {
                steps.push(
                    slot.walker
                        .complete_step(&mut slot.state, &mut slot.terrain),
                );
                slot.held.after_heel_strike(spec);
                if slot.held.decision_due() {
                    break;
                }
            }
        }
    }
    let duration = slot.state.time - t0;
    for s in &steps {
        let prev = slot.footholds.back().map_or([0.0, 0.0], |f| f.0);
        let d = s.impact.toe_displacement;
        slot.footholds
            .push_back(([prev[0] + d[0], prev[1] + d[1]], s.next_slope));
        while slot.footholds.len() > FOOTHOLDS {
            slot.footholds.pop_front();
        }
    }
    slot.elapsed += 1;
    let cost = duration * slot.held.action.iter().map(|a| a * a).sum::<f64>();
    let new_steps = steps.len() as u32;
    let terminated = fall.is_some();
    // as Gymnasium's TimeLimit: a limit reached on the step of a fall truncates too
    let truncated = cfg.max_walking_steps.is_some_and(|m| slot.state.steps >= m)
        || cfg.max_episode_steps.is_some_and(|m| slot.elapsed >= m);
    let penalty = if terminated { cfg.fall_penalty } else { 0.0 };
    let res = StepOut {
        reward: cfg.step_reward * f64::from(new_steps) - cfg.ctrl_cost_weight * cost - penalty,
        terminated,
        truncated,
        fall: fall.map(|f| f.reason),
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
    use crate::env_spec::{ActAt, NeckMode};
    use crate::params::Integrator;
    use crate::terrain::SlopeSource;

    fn run(b: &mut BatchEnv, k: usize, a: [f64; 2]) -> Vec<Vec<StepOut>> {
        let n = b.len();
        let d = b.config().obs_dim();
        let mut obs = vec![0.0; n * d];
        let mut fo = vec![0.0; n * d];
        let acts: Vec<f64> = (0..n).flat_map(|_| a).collect();
        (0..k)
            .map(|_| b.step(&acts, &mut obs, &mut fo).unwrap())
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

    /// The zero action of the set-point and residual modes is the paper's Model B bit for bit,
    /// at any control period under RK4 (whose steps a period never cuts) and with per-step
    /// decisions under every scheme: the integration grid does not depend on such a control
    /// loop. Checked at the fall, where both stop on the same grid point.
    #[test]
    fn zero_action_reproduces_the_free_walker() {
        let cases = [
            (Integrator::Rk4, NeckMode::Setpoint, 0.01, ActAt::Period),
            (Integrator::Rk4, NeckMode::Setpoint, 0.0137, ActAt::Period),
            (Integrator::Rk4, NeckMode::Residual, 0.003, ActAt::Period),
            (Integrator::Rk4, NeckMode::Setpoint, 0.01, ActAt::HeelStrike),
            (
                Integrator::Auto,
                NeckMode::Setpoint,
                0.01,
                ActAt::HeelStrike,
            ),
            (
                Integrator::Auto,
                NeckMode::Residual,
                0.01,
                ActAt::HeelStrike,
            ),
        ];
        for (integrator, mode, dt, act_at) in cases {
            let params = WalkerParams {
                integrator,
                ..WalkerParams::default()
            };
            let walker = Walker::new(Model::B, params.clone(), NeckDrive::PaperPd).unwrap();
            let xi = cached_limit_cycle(Model::B, walker.params()).unwrap().xi;
            for seed in [0u64, 1] {
                let mut terrain = LookaheadSlopes::episode(0.03, seed, 0);
                let first = terrain.next_slope();
                let mut free = walker.start_after_heel_strike(&xi, first).unwrap();
                let out = walker.walk(&mut free, &mut terrain, 10_000, None).unwrap();
                assert!(out.fall.is_some());
                let mut cfg = EnvConfig::new(mode);
                cfg.params = params.clone();
                cfg.control.control_dt = dt;
                cfg.control.act_at = act_at;
                cfg.control.gain_scales = act_at == ActAt::HeelStrike;
                let k = cfg.action_dim();
                let mut env = BatchEnv::new(cfg, 1).unwrap();
                env.reset(0, Some(seed)).unwrap();
                let d = env.config().obs_dim();
                let (mut obs, mut fo) = (vec![0.0; d], vec![0.0; d]);
                let zero = vec![0.0; k];
                let fall = loop {
                    let o = env.step(&zero, &mut obs, &mut fo).unwrap();
                    if o[0].terminated {
                        break o[0].fall;
                    }
                };
                let case = format!("{integrator:?} {mode:?} {dt} {act_at:?}");
                assert_eq!(fall, out.fall.map(|f| f.reason), "{case}");
                let st = &env.slots[0].state;
                assert_eq!(
                    (st.time, st.q, st.qd, st.steps),
                    (free.time, free.q, free.qd, free.steps),
                    "{case}"
                );
            }
        }
    }

    /// A control period of the env ends at most one RK4 step `dt` after its nominal end,
    /// whatever the scheme's step (5 ms for Model B's Rosenbrock-W under the default): the time
    /// between decisions of a zero-action episode, over periods shorter than, equal to and
    /// between the long steps, heel strikes inside periods included.
    #[test]
    fn control_periods_end_at_most_dt_late() {
        {
            for integrator in [Integrator::Auto, Integrator::Rk4] {
                for period in [0.002, 0.005, 0.0137] {
                    let mut cfg = EnvConfig::new(NeckMode::Setpoint);
                    cfg.params.integrator = integrator;
                    cfg.control.control_dt = period;
                    cfg.terrain_sigma = 0.01;
                    cfg.max_walking_steps = Some(6);
                    let late_max = cfg.params.dt;
                    let mut env = BatchEnv::new(cfg, 1).unwrap();
                    env.reset(0, Some(3)).unwrap();
                    let d = env.config().obs_dim();
                    let (mut obs, mut fo) = (vec![0.0; d], vec![0.0; d]);
                    let zero = vec![0.0; env.config().action_dim()];
                    let (mut periods, mut strikes) = (0, 0);
                    loop {
                        let (t0, s0) = (env.slots[0].state.time, env.slots[0].state.steps);
                        let o = env.step(&zero, &mut obs, &mut fo).unwrap()[0];
                        if o.terminated || o.truncated {
                            break;
                        }
                        let st = &env.slots[0].state;
                        let late = st.time - t0 - period;
                        let case = format!("{integrator:?} {period}");
                        assert!(late > -1e-9 && late <= late_max + 1e-12, "{case}: {late}");
                        periods += 1;
                        strikes += (st.steps > s0) as usize;
                    }
                    assert!(periods > 100 && strikes >= 5, "{periods} {strikes}");
                }
            }
        }
    }

    /// Extreme torques end the episode as the fall `Diverged` with a finite last state.
    #[test]
    fn blow_ups_are_falls_with_finite_states() {
        let mut cfg = EnvConfig::new(NeckMode::Torque);
        cfg.control.torque_limits = [5000.0, 5000.0];
        let mut env = BatchEnv::new(cfg, 1).unwrap();
        let d = env.config().obs_dim();
        let (mut obs, mut fo) = (vec![0.0; d], vec![0.0; d]);
        let mut fall = None;
        for _ in 0..1000 {
            let out = env.step(&[1.0, -1.0], &mut obs, &mut fo).unwrap();
            if out[0].terminated {
                fall = out[0].fall;
                break;
            }
        }
        assert_eq!(fall, Some(FallReason::Diverged));
        assert!(obs.iter().all(|v| v.is_finite()));
        let st = &env.slots[0].state;
        assert!(st.qd.iter().all(|v| v.abs() <= crate::events::MAX_RATE));
    }

    /// A restored snapshot steps exactly as the original (terrain, held action, counters).
    #[test]
    fn snapshot_restores_the_future() {
        let mut cfg = EnvConfig::new(NeckMode::Setpoint);
        cfg.control.observe_next_slope = true;
        cfg.control.observe_previous_action = true;
        cfg.autoreset = AutoReset::NextStep;
        let mut a = BatchEnv::new(cfg, 3).unwrap();
        let d = a.config().obs_dim();
        let (mut oa, mut fa) = (vec![0.0; 3 * d], vec![0.0; 3 * d]);
        let act = [0.3, -0.2, 0.1, 0.4, -0.5, 0.0];
        for _ in 0..250 {
            a.step(&act, &mut oa, &mut fa).unwrap();
        }
        let text = serde_json::to_string(&a.snapshot()).unwrap();
        let mut b = BatchEnv::restore(&serde_json::from_str(&text).unwrap()).unwrap();
        let (mut ob, mut fb) = (vec![0.0; 3 * d], vec![0.0; 3 * d]);
        b.observe_all(&mut ob);
        a.observe_all(&mut oa);
        assert_eq!(oa, ob);
        for t in 0..400 {
            let ra = a.step(&act, &mut oa, &mut fa).unwrap();
            let rb = b.step(&act, &mut ob, &mut fb).unwrap();
            assert_eq!(ra, rb, "step {t}");
            assert_eq!(oa, ob, "step {t}");
        }
    }
}
