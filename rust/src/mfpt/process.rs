//! Step processes: what the estimators simulate, one walking step at a time.
//!
//! A [`StepProcess`] is a Markov chain on "the state just after a heel strike": it advances by one
//! walking step (to the next pre-impact section state, applying the heel strike and drawing the
//! next slope), or falls. Its randomness comes from a [`Stream`], a pure function of the run seed
//! and indices, so an estimator's result never depends on the thread count. Splitting clones a
//! process and [`StepProcess::reseed`]s the clone, so the branch shares the past and draws a fresh
//! future.

use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;

use std::sync::Arc;

use super::path_template::PathTemplate;
use super::state_tilt::StateTilt;
use super::tail_bins::SharedTailBins;
use super::threshold::ThresholdProposal;
use super::tilt::Tilt;
use crate::error::{HeadstabError, Result};
use crate::events::Fall;
use crate::section::NXI;
use crate::terrain::TerrainNoise;
use crate::walker::{Advance, Walker, WalkerState};

/// A random stream: ChaCha8 key `seed`, stream number `index` (as [`crate::RoughTerrain::new`]).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub struct Stream {
    /// ChaCha8 key (seeded with `seed_from_u64`).
    pub seed: u64,
    /// ChaCha8 stream number.
    pub index: u64,
}

fn splitmix(mut z: u64) -> u64 {
    z = z.wrapping_add(0x9E37_79B9_7F4A_7C15);
    z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
    z ^ (z >> 31)
}

impl Stream {
    /// Episode `index` of a run seeded `seed`: the terrain of `RoughTerrain::new(sigma, seed,
    /// index)` and of the env's episode `index` after seeding with `seed`.
    pub fn episode(seed: u64, index: u64) -> Self {
        Stream { seed, index }
    }

    /// A stream derived from `seed` and a path of indices (method tag, repetition, iteration,
    /// branch, ...) by SplitMix64 hashing: distinct paths give independent streams.
    pub fn derive(seed: u64, path: &[u64]) -> Self {
        let mut h = splitmix(seed ^ 0x6D66_7074_6865_6164); // "mfpthead"
        for &p in path {
            h = splitmix(h ^ splitmix(p.wrapping_add(0x5851_F42D_4C95_7F2D)));
        }
        Stream {
            seed: h,
            index: splitmix(h ^ 0xA076_1D64_78BD_642F) >> 1,
        }
    }

    /// A ChaCha8 generator on this stream.
    pub fn rng(&self) -> ChaCha8Rng {
        let mut r = ChaCha8Rng::seed_from_u64(self.seed);
        r.set_stream(self.index);
        r
    }
}

/// Result of one walking step.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum StepOutcome {
    /// A heel strike was reached: the pre-impact section state (paper order).
    Step([f64; NXI]),
    /// The walker fell during the step.
    Fall(Fall),
}

/// A walking process the MFPT estimators can simulate, branch and re-seed.
///
/// Contract: after [`reset`](StepProcess::reset) the process is just after a heel strike from the
/// pre-impact state `xi` (the first slope drawn from the stream), with `steps() == 0` and
/// `section() == xi`; each [`step`](StepProcess::step) that returns `Step(xi)` counts one heel
/// strike and leaves `section() == xi`. A learned controller (with internal state such as a
/// control phase) implements this trait by carrying that state in `Self`.
///
/// Shape: `reset`, `step`, `section` and `steps` are what differs between processes and must be
/// written. A process whose randomness is a [`TerrainNoise`] returns it from
/// [`noise`](StepProcess::noise) / [`noise_mut`](StepProcess::noise_mut) and gets the rest
/// (`reseed`, `sigma`, `set_tilt`, `log_weight`, `noise_draws`) from the default methods; the
/// defaults without a noise (`None`) describe a process with no random draws at all (sigma 0,
/// `reseed` does nothing, no importance sampling), so a random process that keeps its randomness
/// elsewhere must override `reseed` and `sigma` itself.
///
/// `set_tilt` timing: the default (through [`TerrainNoise::set_tilt`]) applies the tilt from the
/// next draw on, inside the current episode too ([`WalkerProcess`] and the synthetic chains);
/// [`crate::variants::LiftoffFallProcess`] and [`crate::policy::PolicyProcess`] apply it from the
/// next `reset` on. The estimators only tilt a prototype before resetting its clones, where the
/// two agree.
pub trait StepProcess: Clone + Send + Sync {
    /// Start an episode from the pre-impact state `xi` on the random stream `stream`.
    fn reset(&mut self, xi: &[f64; NXI], stream: Stream) -> Result<()>;
    /// Advance one walking step (to the next heel strike, whose slope is drawn), or fall.
    fn step(&mut self) -> Result<StepOutcome>;
    /// The last pre-impact section state (the start state right after `reset`).
    fn section(&self) -> [f64; NXI];
    /// Heel strikes since `reset`.
    fn steps(&self) -> u64;
    /// The slope noise the process draws from (`None`: no random draws; see the trait docs).
    fn noise(&self) -> Option<&TerrainNoise> {
        None
    }
    /// The slope noise, mutably (the same one as [`noise`](StepProcess::noise)).
    fn noise_mut(&mut self) -> Option<&mut TerrainNoise> {
        None
    }
    /// Replace the random stream of future draws (splitting branches).
    fn reseed(&mut self, stream: Stream) {
        if let Some(n) = self.noise_mut() {
            n.reseed(stream);
        }
    }
    /// Slope texture (rad) of the terrain.
    fn sigma(&self) -> f64 {
        self.noise().map_or(0.0, TerrainNoise::sigma)
    }
    /// Draw the noise under `tilt` (importance sampling); kept across `reset`. When it starts
    /// applying: see the trait docs.
    fn set_tilt(&mut self, tilt: Tilt) -> Result<()> {
        match self.noise_mut() {
            Some(n) => n.set_tilt(tilt),
            None => Err(HeadstabError::arg(
                "tilt",
                "this process does not support importance sampling",
            )),
        }
    }
    /// Draw the noise under the log-tail histogram `bins` ([`super::tail_bins`]; `None`: back
    /// to the tilt); kept across `reset`, applied as `set_tilt` is.
    fn set_tail_bins(&mut self, bins: Option<SharedTailBins>) -> Result<()> {
        match self.noise_mut() {
            Some(n) => n.set_tail_bins(bins),
            None => Err(HeadstabError::arg(
                "proposal",
                "this process does not support importance sampling",
            )),
        }
    }
    /// Draw the noise under the fall-path template ([`super::path_template`]) over the other
    /// measures (`None`: without it); kept across `reset`, applied as `set_tilt` is.
    fn set_path_template(&mut self, template: Option<Arc<PathTemplate>>) -> Result<()> {
        match self.noise_mut() {
            Some(n) => n.set_path_template(template),
            None => Err(HeadstabError::arg(
                "path_template",
                "this process does not support importance sampling",
            )),
        }
    }
    /// The first standardised draws of the episodes reset from now on (the rest from the
    /// stream), recording them: the excursion as a function of its draws, for subset
    /// simulation ([`super::subset`]).
    fn set_script(&mut self, draws: Arc<Vec<f64>>) -> Result<()> {
        match self.noise_mut() {
            Some(n) => {
                n.set_script(draws);
                Ok(())
            }
            None => Err(HeadstabError::arg(
                "rare_method",
                "this process has no slope noise to script",
            )),
        }
    }
    /// Log likelihood ratio (nominal / tilted) of the draws since `reset`.
    fn log_weight(&self) -> f64 {
        self.noise().map_or(0.0, TerrainNoise::log_weight)
    }
    /// The standardised draws since `reset` (recorded once a tilt was set).
    fn noise_draws(&self) -> &[f64] {
        self.noise().map_or(&[], TerrainNoise::draws)
    }
    /// The log likelihood ratio of each of [`StepProcess::noise_draws`].
    fn noise_log_ratios(&self) -> &[f64] {
        self.noise().map_or(&[], TerrainNoise::log_ratios)
    }
    /// Draw every slope under the state-dependent proposal (`None`: back to the tilt), from the
    /// next `reset` on. Only a process that can show the proposal the state each slope is drawn
    /// in supports it ([`WalkerProcess`]).
    fn set_threshold_proposal(&mut self, proposal: Option<Arc<ThresholdProposal>>) -> Result<()> {
        let _ = proposal;
        Err(HeadstabError::arg(
            "proposal",
            "this process does not support the state-dependent (threshold) proposal",
        ))
    }
    /// Draw every slope under the state tilt ([`super::state_tilt`]; `None`: back to the
    /// tilt), from the next `reset` on, recording the pre-impact state of every draw
    /// ([`draw_states`](StepProcess::draw_states)). Only a process that can show the proposal
    /// the state each slope is drawn in supports it ([`WalkerProcess`]).
    fn set_state_tilt(&mut self, proposal: Option<Arc<StateTilt>>) -> Result<()> {
        let _ = proposal;
        Err(HeadstabError::arg(
            "proposal",
            "this process does not support the state-dependent (state_tilt) proposal",
        ))
    }
    /// A copy of this process on terrain of texture `sigma` (rad; finite, >= 0), its measure
    /// kept (the rungs of [`super::importance::SigmaLadder`]). Every process whose slopes come
    /// from its [`noise`](StepProcess::noise) supports it.
    fn at_sigma(&self, sigma: f64) -> Result<Self>
    where
        Self: Sized,
    {
        let mut p = self.clone();
        match p.noise_mut() {
            Some(n) => n.set_sigma(sigma)?,
            None => {
                return Err(HeadstabError::arg(
                    "ladder",
                    "this process has no slope noise to change the texture of",
                ))
            }
        }
        Ok(p)
    }
    /// The pre-impact states the draws since `reset` were made in (under a state tilt; else
    /// empty).
    fn draw_states(&self) -> &[[f64; NXI]] {
        &[]
    }
}

/// The exact walker (any model, parameters and built-in [`crate::NeckDrive`]) on
/// rough terrain of texture `sigma` (slopes drawn exactly as [`crate::RoughTerrain`] draws them
/// on the same stream, optionally tilted for importance sampling).
#[derive(Debug, Clone)]
pub struct WalkerProcess<'w> {
    walker: &'w Walker,
    noise: TerrainNoise,
    proposal: Option<Arc<ThresholdProposal>>,
    state_tilt: Option<Arc<StateTilt>>,
    draw_states: Vec<[f64; NXI]>,
    state: Option<WalkerState>,
    xi: [f64; NXI],
}

impl<'w> WalkerProcess<'w> {
    /// A process for `walker` on terrain of texture `sigma` (validated: finite, >= 0).
    pub fn new(walker: &'w Walker, sigma: f64) -> Result<Self> {
        Ok(WalkerProcess {
            walker,
            noise: TerrainNoise::new(sigma)?,
            proposal: None,
            state_tilt: None,
            draw_states: Vec::new(),
            state: None,
            xi: [0.0; NXI],
        })
    }

    /// The walker.
    pub fn walker(&self) -> &'w Walker {
        self.walker
    }

    /// The full state (after `reset`).
    pub fn state(&self) -> Option<&WalkerState> {
        self.state.as_ref()
    }

    /// Before a draw in the pre-impact state `xi`: the state-dependent measures take it.
    fn before_draw(&mut self, xi: &[f64; NXI]) -> Result<()> {
        if let Some(p) = &self.proposal {
            self.noise.set_tail_kick(Some(p.kick(xi)))?;
        }
        if let Some(t) = &self.state_tilt {
            self.noise.set_draw_tilt(t.tilt_at(xi))?;
            self.draw_states.push(*xi);
        }
        Ok(())
    }
}

impl StepProcess for WalkerProcess<'_> {
    fn reset(&mut self, xi: &[f64; NXI], stream: Stream) -> Result<()> {
        self.noise.restart(stream);
        self.draw_states.clear();
        self.before_draw(xi)?;
        let first = self.noise.slope();
        self.state = Some(self.walker.start_after_heel_strike(xi, first)?);
        self.xi = *xi;
        Ok(())
    }

    fn step(&mut self) -> Result<StepOutcome> {
        let st = self
            .state
            .as_mut()
            .ok_or_else(|| HeadstabError::arg("process", "step() before reset()"))?;
        // `Walker::walk_step` in its two halves, so that a threshold proposal sees the
        // pre-impact state the next slope is drawn in.
        match self.walker.integrate(st, f64::INFINITY, None)? {
            Advance::PreImpact => {
                if self.proposal.is_some() || self.state_tilt.is_some() {
                    let xi = self.walker.section(st);
                    self.before_draw(&xi)?;
                }
                let st = self.state.as_mut().expect("stepped above");
                let rec = self.walker.complete_step(st, &mut self.noise);
                self.xi = rec.xi;
                Ok(StepOutcome::Step(rec.xi))
            }
            Advance::Fall(f) => Ok(StepOutcome::Fall(f)),
            Advance::TimeUp => unreachable!("infinite duration"),
        }
    }

    fn section(&self) -> [f64; NXI] {
        self.xi
    }

    fn steps(&self) -> u64 {
        self.state.as_ref().map_or(0, |s| s.steps)
    }

    fn noise(&self) -> Option<&TerrainNoise> {
        Some(&self.noise)
    }

    fn noise_mut(&mut self) -> Option<&mut TerrainNoise> {
        Some(&mut self.noise)
    }

    fn set_threshold_proposal(&mut self, proposal: Option<Arc<ThresholdProposal>>) -> Result<()> {
        self.proposal = proposal;
        Ok(())
    }

    fn set_state_tilt(&mut self, proposal: Option<Arc<StateTilt>>) -> Result<()> {
        self.state_tilt = proposal;
        Ok(())
    }

    fn draw_states(&self) -> &[[f64; NXI]] {
        &self.draw_states
    }
}
