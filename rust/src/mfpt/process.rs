//! Step processes: what the estimators simulate, one walking step at a time.
//!
//! A [`StepProcess`] is a Markov chain on "the state just after a heel strike": it advances by one
//! walking step (to the next pre-impact section state, applying the heel strike and drawing the
//! next slope), or falls. Its randomness comes from a [`Stream`], a pure function of the run seed
//! and indices, so an estimator's result never depends on the thread count. Splitting clones a
//! process and [`StepProcess::reseed`]s the clone, so the branch shares the past and draws a fresh
//! future.

use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, StandardNormal};

use crate::error::{HeadstabError, Result};
use crate::events::{Fall, FallReason};
use crate::walker::{Walker, WalkerState, NXI};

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

/// One Gaussian component of a [`Tilt`] (standardised units).
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct Kick {
    /// Mixture weight.
    pub weight: f64,
    /// Mean.
    pub mean: f64,
    /// Std (> 0).
    pub scale: f64,
}

/// Change of measure of the standardised noise: each draw `e` (the slope is `sigma e`) comes from
/// the mixture `base N(0, 1) + sum_c kicks[c].weight N(kicks[c].mean, kicks[c].scale^2)` instead
/// of `N(0, 1)`. With `base > 0` the likelihood ratio of a draw is at most `1 / base` (a
/// defensive mixture). The identity is `base = 1`.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct Tilt {
    /// Weight of the nominal N(0, 1).
    pub base: f64,
    /// The other components.
    pub kicks: [Kick; 2],
}

const NO_KICK: Kick = Kick {
    weight: 0.0,
    mean: 0.0,
    scale: 1.0,
};

impl Tilt {
    /// No change of measure.
    pub const IDENTITY: Tilt = Tilt {
        base: 1.0,
        kicks: [NO_KICK, NO_KICK],
    };

    /// Every draw from `N(mean, scale^2)`.
    pub fn gaussian(mean: f64, scale: f64) -> Tilt {
        Tilt {
            base: 0.0,
            kicks: [
                Kick {
                    weight: 1.0,
                    mean,
                    scale,
                },
                NO_KICK,
            ],
        }
    }

    /// Weights >= 0 summing to 1, finite means, positive scales.
    pub fn check(&self) -> Result<()> {
        let w = self.base + self.kicks.iter().map(|k| k.weight).sum::<f64>();
        let ok = self.base >= 0.0
            && (w - 1.0).abs() < 1e-9
            && self.kicks.iter().all(|k| {
                k.weight >= 0.0 && k.mean.is_finite() && k.scale.is_finite() && k.scale > 0.0
            });
        if !ok {
            return Err(HeadstabError::arg(
                "tilt",
                "weights >= 0 summing to 1, finite means, scales > 0 required",
            ));
        }
        Ok(())
    }

    /// `log N(e; 0, 1) - log q(e)` (the log likelihood ratio of one draw).
    pub fn log_ratio(&self, e: f64) -> f64 {
        let l0 = -0.5 * e * e;
        let mut terms = [f64::NEG_INFINITY; 3];
        if self.base > 0.0 {
            terms[0] = self.base.ln() + l0;
        }
        for (c, k) in self.kicks.iter().enumerate() {
            if k.weight > 0.0 {
                let u = (e - k.mean) / k.scale;
                terms[c + 1] = k.weight.ln() - 0.5 * u * u - k.scale.ln();
            }
        }
        let m = terms.iter().cloned().fold(f64::NEG_INFINITY, f64::max);
        let lq = m + terms.iter().map(|t| (t - m).exp()).sum::<f64>().ln();
        l0 - lq
    }
}

/// Sufficient statistics of the standardised draws since `reset` (for cross-entropy updates).
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct NoiseStats {
    /// Draws.
    pub n: u64,
    /// Sum of the draws.
    pub sum: f64,
    /// Sum of their squares.
    pub sum2: f64,
}

/// A tilted standard-normal source: draws `e` under `tilt`, accumulating the log likelihood
/// ratio `log N(e; 0, 1) - log N(e; mean, scale^2)` and the [`NoiseStats`]. Untilted it draws
/// exactly what [`crate::RoughTerrain`] draws on the same stream.
#[derive(Debug, Clone)]
pub struct TiltedNormal {
    rng: ChaCha8Rng,
    tilt: Tilt,
    /// Accumulated log likelihood ratio.
    pub log_w: f64,
    /// Draw statistics.
    pub stats: NoiseStats,
    /// Whether the draws are recorded (set by `set_tilt`).
    pub record: bool,
    /// The draws since the start (when recorded).
    pub draws: Vec<f64>,
}

impl TiltedNormal {
    /// A source on `stream` under `tilt`.
    pub fn new(stream: Stream, tilt: Tilt) -> Self {
        TiltedNormal {
            rng: stream.rng(),
            tilt,
            log_w: 0.0,
            stats: NoiseStats::default(),
            record: tilt != Tilt::IDENTITY,
            draws: Vec::new(),
        }
    }

    /// One standardised draw.
    pub fn draw(&mut self) -> f64 {
        let z: f64 = StandardNormal.sample(&mut self.rng);
        let t = self.tilt;
        let e = if t == Tilt::IDENTITY {
            z
        } else {
            let u: f64 = self.rng.random();
            let e = if u < t.base {
                z
            } else if u < t.base + t.kicks[0].weight {
                t.kicks[0].mean + t.kicks[0].scale * z
            } else {
                t.kicks[1].mean + t.kicks[1].scale * z
            };
            self.log_w += t.log_ratio(e);
            e
        };
        self.stats.n += 1;
        self.stats.sum += e;
        self.stats.sum2 += e * e;
        if self.record {
            self.draws.push(e);
        }
        e
    }

    /// Replace the stream, keeping the tilt, weight and statistics.
    pub fn reseed(&mut self, stream: Stream) {
        self.rng = stream.rng();
    }
}

/// The slopes of one episode (`sigma` times a [`TiltedNormal`]), one draw ahead: the env may show
/// the next slope in the observation before the heel strike that uses it. Untilted the sequence is
/// exactly [`crate::RoughTerrain`]'s on the same stream; the draw order (k-th draw at the k-th heel
/// strike) does not depend on whether anybody looks ahead.
#[derive(Debug, Clone)]
pub struct LookaheadSlopes {
    /// The standardised draws.
    pub noise: TiltedNormal,
    /// Slope texture (rad).
    pub sigma: f64,
    /// The slope the next heel strike will use (rad).
    pub next: f64,
}

impl LookaheadSlopes {
    /// Slopes of texture `sigma` on `stream` under `tilt`; `record` keeps the draws.
    pub fn new(sigma: f64, stream: Stream, tilt: Tilt, record: bool) -> Self {
        let mut noise = TiltedNormal::new(stream, tilt);
        noise.record = record;
        let next = sigma * noise.draw();
        LookaheadSlopes { noise, sigma, next }
    }

    /// Untilted slopes of episode `episode` of a run seeded `seed` (the env's terrain).
    pub fn episode(sigma: f64, seed: u64, episode: u64) -> Self {
        LookaheadSlopes::new(sigma, Stream::episode(seed, episode), Tilt::IDENTITY, false)
    }

    /// New stream for the future draws; the pending slope is redrawn (it was not used yet).
    pub fn reseed(&mut self, stream: Stream) {
        self.noise.reseed(stream);
        self.next = self.sigma * self.noise.draw();
    }
}

impl crate::terrain::SlopeSource for LookaheadSlopes {
    fn next_slope(&mut self) -> f64 {
        let s = self.next;
        self.next = self.sigma * self.noise.draw();
        s
    }
}

struct Slopes<'a> {
    src: &'a mut TiltedNormal,
    sigma: f64,
}

impl crate::terrain::SlopeSource for Slopes<'_> {
    fn next_slope(&mut self) -> f64 {
        self.sigma * self.src.draw()
    }
}

/// A walking process the MFPT estimators can simulate, branch and re-seed.
///
/// Contract: after [`reset`](StepProcess::reset) the process is just after a heel strike from the
/// pre-impact state `xi` (the first slope drawn from the stream), with `steps() == 0` and
/// `section() == xi`; each [`step`](StepProcess::step) that returns `Step(xi)` counts one heel
/// strike and leaves `section() == xi`. A learned controller (with internal state such as a
/// control phase) implements this trait by carrying that state in `Self`.
pub trait StepProcess: Clone + Send + Sync {
    /// Start an episode from the pre-impact state `xi` on the random stream `stream`.
    fn reset(&mut self, xi: &[f64; NXI], stream: Stream) -> Result<()>;
    /// Advance one walking step (to the next heel strike, whose slope is drawn), or fall.
    fn step(&mut self) -> Result<StepOutcome>;
    /// The last pre-impact section state (the start state right after `reset`).
    fn section(&self) -> [f64; NXI];
    /// Replace the random stream of future draws (splitting branches).
    fn reseed(&mut self, stream: Stream);
    /// Heel strikes since `reset`.
    fn steps(&self) -> u64;
    /// Slope texture (rad) of the terrain.
    fn sigma(&self) -> f64;
    /// Draw the noise under `tilt` from now on (importance sampling); kept across `reset`.
    fn set_tilt(&mut self, _tilt: Tilt) -> Result<()> {
        Err(HeadstabError::arg(
            "tilt",
            "this process does not support importance sampling",
        ))
    }
    /// Log likelihood ratio (nominal / tilted) of the draws since `reset`.
    fn log_weight(&self) -> f64 {
        0.0
    }
    /// Statistics of the standardised draws since `reset`.
    fn noise_stats(&self) -> NoiseStats {
        NoiseStats::default()
    }
    /// The standardised draws since `reset` (recorded once a tilt was set).
    fn noise_draws(&self) -> &[f64] {
        &[]
    }
}

fn check_sigma(sigma: f64) -> Result<()> {
    if !sigma.is_finite() || sigma < 0.0 {
        return Err(HeadstabError::arg(
            "sigma",
            format!("slope std must be finite and >= 0, got {sigma}"),
        ));
    }
    Ok(())
}

/// The exact walker (any model, parameters and built-in [`crate::NeckControl`]) on
/// rough terrain of texture `sigma` (slopes drawn exactly as [`crate::RoughTerrain`] draws them
/// on the same stream, optionally tilted for importance sampling).
#[derive(Debug, Clone)]
pub struct WalkerProcess<'w> {
    walker: &'w Walker,
    sigma: f64,
    noise: TiltedNormal,
    tilt: Tilt,
    state: Option<WalkerState>,
    xi: [f64; NXI],
}

impl<'w> WalkerProcess<'w> {
    /// A process for `walker` on terrain of texture `sigma` (validated: finite, >= 0).
    pub fn new(walker: &'w Walker, sigma: f64) -> Result<Self> {
        check_sigma(sigma)?;
        Ok(WalkerProcess {
            walker,
            sigma,
            noise: TiltedNormal::new(Stream::episode(0, 0), Tilt::IDENTITY),
            tilt: Tilt::IDENTITY,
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
}

impl StepProcess for WalkerProcess<'_> {
    fn reset(&mut self, xi: &[f64; NXI], stream: Stream) -> Result<()> {
        let record = self.noise.record;
        self.noise = TiltedNormal::new(stream, self.tilt);
        self.noise.record = record;
        let first = self.sigma * self.noise.draw();
        self.state = Some(self.walker.start_after_heel_strike(xi, first)?);
        self.xi = *xi;
        Ok(())
    }

    fn step(&mut self) -> Result<StepOutcome> {
        let st = self
            .state
            .as_mut()
            .ok_or_else(|| HeadstabError::arg("process", "step() before reset()"))?;
        let mut slopes = Slopes {
            src: &mut self.noise,
            sigma: self.sigma,
        };
        match self.walker.walk_step(st, &mut slopes, None)? {
            Ok(rec) => {
                self.xi = rec.xi;
                Ok(StepOutcome::Step(rec.xi))
            }
            Err(f) => Ok(StepOutcome::Fall(f)),
        }
    }

    fn section(&self) -> [f64; NXI] {
        self.xi
    }

    fn reseed(&mut self, stream: Stream) {
        self.noise.reseed(stream);
    }

    fn steps(&self) -> u64 {
        self.state.as_ref().map_or(0, |s| s.steps)
    }

    fn sigma(&self) -> f64 {
        self.sigma
    }

    fn set_tilt(&mut self, tilt: Tilt) -> Result<()> {
        tilt.check()?;
        self.tilt = tilt;
        self.noise.tilt = tilt;
        self.noise.record = true;
        Ok(())
    }

    fn log_weight(&self) -> f64 {
        self.noise.log_w
    }

    fn noise_stats(&self) -> NoiseStats {
        self.noise.stats
    }
    fn noise_draws(&self) -> &[f64] {
        &self.noise.draws
    }
}

/// Synthetic chain with a constant fall probability `p` per step: MFPT = (1 - p) / p exactly
/// (heel strikes before the fall; a fall before the first one scores 0). For tests.
#[derive(Debug, Clone)]
pub struct GeometricProcess {
    p: f64,
    rng: ChaCha8Rng,
    steps: u64,
}

impl GeometricProcess {
    /// Fall probability `p` in (0, 1].
    pub fn new(p: f64) -> Result<Self> {
        if !(p > 0.0 && p <= 1.0) {
            return Err(HeadstabError::arg(
                "p",
                format!("must be in (0, 1], got {p}"),
            ));
        }
        Ok(GeometricProcess {
            p,
            rng: Stream::episode(0, 0).rng(),
            steps: 0,
        })
    }

    /// The exact MFPT, (1 - p) / p.
    pub fn exact_mfpt(&self) -> f64 {
        (1.0 - self.p) / self.p
    }
}

impl StepProcess for GeometricProcess {
    fn reset(&mut self, _xi: &[f64; NXI], stream: Stream) -> Result<()> {
        self.rng = stream.rng();
        self.steps = 0;
        Ok(())
    }
    fn step(&mut self) -> Result<StepOutcome> {
        if self.rng.random::<f64>() < self.p {
            Ok(StepOutcome::Fall(Fall {
                reason: FallReason::Toppled,
                forward: false,
                step_time: 0.0,
            }))
        } else {
            self.steps += 1;
            Ok(StepOutcome::Step([0.0; NXI]))
        }
    }
    fn section(&self) -> [f64; NXI] {
        [0.0; NXI]
    }
    fn reseed(&mut self, stream: Stream) {
        self.rng = stream.rng();
    }
    fn steps(&self) -> u64 {
        self.steps
    }
    fn sigma(&self) -> f64 {
        0.0
    }
}

/// Synthetic metastable chain `x' = a x + sigma z` (z standard normal), falling when
/// `|x'| > limit`; the section is `[x, 0, ...]`. Its MFPT grows like exp(limit^2 / (2 var)), so
/// it exercises the rare-event estimator cheaply. Stationary variance sigma^2 / (1 - a^2).
#[derive(Debug, Clone)]
pub struct Ar1Process {
    a: f64,
    sigma: f64,
    limit: f64,
    x: f64,
    noise: TiltedNormal,
    tilt: Tilt,
    steps: u64,
}

impl Ar1Process {
    /// `|a| < 1`, `sigma >= 0`, `limit > 0`.
    pub fn new(a: f64, sigma: f64, limit: f64) -> Result<Self> {
        check_sigma(sigma)?;
        if !(a.is_finite() && a.abs() < 1.0) {
            return Err(HeadstabError::arg("a", "need |a| < 1"));
        }
        if !(limit.is_finite() && limit > 0.0) {
            return Err(HeadstabError::arg("limit", "need a finite limit > 0"));
        }
        Ok(Ar1Process {
            a,
            sigma,
            limit,
            x: 0.0,
            noise: TiltedNormal::new(Stream::episode(0, 0), Tilt::IDENTITY),
            tilt: Tilt::IDENTITY,
            steps: 0,
        })
    }

    /// Stationary variance of the unkilled chain.
    pub fn stationary_variance(&self) -> f64 {
        self.sigma * self.sigma / (1.0 - self.a * self.a)
    }
}

impl StepProcess for Ar1Process {
    fn reset(&mut self, xi: &[f64; NXI], stream: Stream) -> Result<()> {
        let record = self.noise.record;
        self.noise = TiltedNormal::new(stream, self.tilt);
        self.noise.record = record;
        self.x = xi[0];
        self.steps = 0;
        Ok(())
    }
    fn step(&mut self) -> Result<StepOutcome> {
        let z = self.noise.draw();
        let x = self.a * self.x + self.sigma * z;
        if x.abs() > self.limit {
            return Ok(StepOutcome::Fall(Fall {
                reason: if x > 0.0 {
                    FallReason::Toppled
                } else {
                    FallReason::BodyContact
                },
                forward: x > 0.0,
                step_time: 0.0,
            }));
        }
        self.x = x;
        self.steps += 1;
        Ok(StepOutcome::Step(self.section()))
    }
    fn section(&self) -> [f64; NXI] {
        let mut s = [0.0; NXI];
        s[0] = self.x;
        s
    }
    fn reseed(&mut self, stream: Stream) {
        self.noise.reseed(stream);
    }
    fn steps(&self) -> u64 {
        self.steps
    }
    fn sigma(&self) -> f64 {
        self.sigma
    }
    fn set_tilt(&mut self, tilt: Tilt) -> Result<()> {
        tilt.check()?;
        self.tilt = tilt;
        self.noise.tilt = tilt;
        self.noise.record = true;
        Ok(())
    }
    fn log_weight(&self) -> f64 {
        self.noise.log_w
    }
    fn noise_stats(&self) -> NoiseStats {
        self.noise.stats
    }
    fn noise_draws(&self) -> &[f64] {
        &self.noise.draws
    }
}
