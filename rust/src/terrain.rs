//! Rough terrain (MODEL.md section 4): the ground under each step is a line through the stance toe
//! whose slope (rad, uphill > 0) is drawn at every heel strike from N(0, sigma^2).
//!
//! Each episode owns one random stream, derived from `(seed, episode)` as a ChaCha8 key and stream
//! number, so an episode's slopes never depend on which thread ran it or on the other episodes.
//!
//! Sources: [`RoughTerrain`] (plain seeded slopes), [`TerrainNoise`] (the same slopes, optionally
//! tilted for importance sampling, as the MFPT step processes draw them) and [`LookaheadSlopes`]
//! (the same, one draw ahead, as the env and the policy process show the next slope).

use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, StandardNormal};

use crate::error::{HeadstabError, Result};
use crate::mfpt::{PathTemplate, SharedTailBins, Stream, TailKick, Tilt, TiltedNormal};
use std::sync::Arc;

/// Where the slopes of successive steps come from.
pub trait SlopeSource {
    /// Slope (rad) of the ground starting at the next stance toe.
    fn next_slope(&mut self) -> f64;
}

/// Seeded Gaussian slopes of texture `sigma` (rad), one stream per `(seed, episode)`.
#[derive(Debug, Clone)]
pub struct RoughTerrain {
    sigma: f64,
    rng: ChaCha8Rng,
}

impl RoughTerrain {
    /// Terrain of standard deviation `sigma` (rad) for episode `episode` of a run seeded `seed`.
    pub fn new(sigma: f64, seed: u64, episode: u64) -> Self {
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        rng.set_stream(episode);
        RoughTerrain { sigma, rng }
    }

    /// Flat ground (every slope zero).
    pub fn flat() -> Self {
        RoughTerrain::new(0.0, 0, 0)
    }

    /// Texture (rad).
    pub fn sigma(&self) -> f64 {
        self.sigma
    }
}

impl SlopeSource for RoughTerrain {
    fn next_slope(&mut self) -> f64 {
        let z: f64 = StandardNormal.sample(&mut self.rng);
        self.sigma * z
    }
}

/// The one check of a slope texture `sigma` (rad): finite and >= 0. The process constructors
/// (through [`TerrainNoise::new`]), the estimators, the kernel, the sweeps and the bindings use it.
pub fn check_sigma(sigma: f64) -> Result<()> {
    if !sigma.is_finite() || sigma < 0.0 {
        return Err(HeadstabError::arg(
            "sigma",
            format!("slope std must be finite and >= 0, got {sigma}"),
        ));
    }
    Ok(())
}

/// [`check_sigma`], and rough (`sigma > 0`): what `needs` it (the limit kernel, a rare-event
/// estimator) has nothing to work with on flat ground.
pub fn check_rough_sigma(sigma: f64, needs: &str) -> Result<()> {
    check_sigma(sigma)?;
    if sigma == 0.0 {
        return Err(HeadstabError::arg(
            "sigma",
            format!("{needs} needs sigma > 0 (rough terrain), got 0"),
        ));
    }
    Ok(())
}

/// The slope noise of a [`crate::mfpt::StepProcess`] without look-ahead: texture `sigma` times
/// the standardised draws of one [`TiltedNormal`] per episode, the tilt of the episodes to come,
/// and whether the draws are recorded. Untilted, the slopes of the episode started on `stream`
/// are exactly [`RoughTerrain`]'s on that stream. A process that holds one and returns it from
/// [`crate::mfpt::StepProcess::noise`] gets `reseed`, `sigma`, `set_tilt`, `log_weight` and
/// `noise_draws` from the trait's default methods.
#[derive(Debug, Clone)]
pub struct TerrainNoise {
    sigma: f64,
    tilt: Tilt,
    bins: Option<SharedTailBins>,
    template: Option<Arc<PathTemplate>>,
    source: TiltedNormal,
}

impl TerrainNoise {
    /// Noise of texture `sigma` (rad; finite, >= 0), untilted; [`TerrainNoise::restart`] starts
    /// an episode.
    pub fn new(sigma: f64) -> Result<Self> {
        check_sigma(sigma)?;
        Ok(TerrainNoise {
            sigma,
            tilt: Tilt::IDENTITY,
            bins: None,
            template: None,
            source: TiltedNormal::new(Stream::episode(0, 0), Tilt::IDENTITY),
        })
    }

    /// Start an episode on `stream`: fresh draws under the current tilt, log weight 0, no draws
    /// recorded yet (recording stays on once a tilt was set).
    pub fn restart(&mut self, stream: Stream) {
        let record = self.source.record;
        let script = self.source.script.clone();
        self.source = TiltedNormal::new(stream, self.tilt);
        self.source.bins = self.bins.clone();
        self.source.set_template(self.template.clone());
        self.source.record = record;
        self.source.script = script;
    }

    /// The first draws of the episodes started from now on ([`crate::mfpt::subset`]): these,
    /// in order, then the stream's; recording on (a script is read against the draws recorded
    /// so far, so it needs them).
    pub fn set_script(&mut self, draws: std::sync::Arc<Vec<f64>>) {
        self.source.script = draws;
        self.source.record = true;
    }

    /// Slope texture (rad).
    pub fn sigma(&self) -> f64 {
        self.sigma
    }

    /// Change the texture to `sigma` (rad; finite, >= 0), keeping the measure the draws are made
    /// under: the standardised draws stay the same, the slopes scale.
    pub fn set_sigma(&mut self, sigma: f64) -> Result<()> {
        check_sigma(sigma)?;
        self.sigma = sigma;
        Ok(())
    }

    /// The tilt of the episodes started from now on.
    pub fn tilt(&self) -> Tilt {
        self.tilt
    }

    /// The next slope (rad): `sigma` times [`TerrainNoise::draw`].
    pub fn slope(&mut self) -> f64 {
        self.sigma * self.source.draw()
    }

    /// The next standardised draw.
    pub fn draw(&mut self) -> f64 {
        self.source.draw()
    }

    /// New stream for the future draws of this episode (splitting branches).
    pub fn reseed(&mut self, stream: Stream) {
        self.source.reseed(stream);
    }

    /// Draw under `tilt` from the next draw on, in this episode and the next ones; recording on.
    pub fn set_tilt(&mut self, tilt: Tilt) -> Result<()> {
        self.set_tilt_at_reset(tilt)?;
        self.source.tilt = tilt;
        Ok(())
    }

    /// Draw under `tilt` from the next [`TerrainNoise::restart`] on (the current episode keeps
    /// its measure); recording on from now.
    pub fn set_tilt_at_reset(&mut self, tilt: Tilt) -> Result<()> {
        tilt.check()?;
        self.tilt = tilt;
        self.source.record = true;
        Ok(())
    }

    /// Draw the next slopes of this episode under `tilt` (a state-dependent measure set by the
    /// process before each draw, [`crate::mfpt::state_tilt`]; the next restart goes back to the
    /// tilt of [`TerrainNoise::set_tilt`]); recording on.
    pub fn set_draw_tilt(&mut self, tilt: Tilt) -> Result<()> {
        tilt.check()?;
        self.source.tilt = tilt;
        self.source.record = true;
        Ok(())
    }

    /// Draw the next slopes under the state-dependent `kick` (importance sampling with
    /// [`crate::mfpt::threshold`]; it overrides the tilt until cleared with `None` or the next
    /// restart); recording on.
    pub fn set_tail_kick(&mut self, kick: Option<TailKick>) -> Result<()> {
        if let Some(k) = &kick {
            k.check()?;
        }
        self.source.kick = kick;
        self.source.record = true;
        Ok(())
    }

    /// Draw under the log-tail histogram `bins` ([`crate::mfpt::tail_bins`]; it overrides the
    /// tilt, `None` goes back to it) from the next draw on, in this episode and the next ones;
    /// recording on.
    pub fn set_tail_bins(&mut self, bins: Option<SharedTailBins>) -> Result<()> {
        if let Some(b) = &bins {
            b.check()?;
        }
        self.source.bins = bins.clone();
        self.bins = bins;
        self.source.record = true;
        Ok(())
    }

    /// Draw under the fall-path template `template` over the other measures
    /// ([`crate::mfpt::path_template`]; `None` removes it) from the next draw on, its phase
    /// starting afresh, in this episode and the next ones; recording on.
    pub fn set_path_template(&mut self, template: Option<Arc<PathTemplate>>) -> Result<()> {
        if let Some(t) = &template {
            t.check()?;
        }
        self.source.set_template(template.clone());
        self.template = template;
        self.source.record = true;
        Ok(())
    }

    /// Log likelihood ratio (nominal / tilted) of the draws of this episode.
    pub fn log_weight(&self) -> f64 {
        self.source.log_w
    }

    /// The standardised draws of this episode (recorded once a tilt was set).
    pub fn draws(&self) -> &[f64] {
        &self.source.draws
    }

    /// The log likelihood ratio of each of [`TerrainNoise::draws`] (they sum to
    /// [`TerrainNoise::log_weight`]).
    pub fn log_ratios(&self) -> &[f64] {
        &self.source.log_ratios
    }
}

impl SlopeSource for TerrainNoise {
    fn next_slope(&mut self) -> f64 {
        self.slope()
    }
}

/// The slopes of one episode (`sigma` times a [`TiltedNormal`]), one draw ahead: the env may show
/// the next slope in the observation before the heel strike that uses it. Untilted the sequence is
/// exactly [`RoughTerrain`]'s on the same stream; the draw order (k-th draw at the k-th heel
/// strike) does not depend on whether anybody looks ahead.
#[derive(Debug, Clone)]
pub struct LookaheadSlopes {
    /// The slope noise (texture, tilt, draws of the episode).
    pub noise: TerrainNoise,
    /// The slope the next heel strike will use (rad).
    pub next: f64,
}

impl LookaheadSlopes {
    /// Untilted slopes of episode `episode` of a run seeded `seed` (the env's terrain); `sigma`
    /// as validated by the env's configuration.
    pub fn episode(sigma: f64, seed: u64, episode: u64) -> Self {
        let noise = TerrainNoise {
            sigma,
            tilt: Tilt::IDENTITY,
            bins: None,
            template: None,
            source: TiltedNormal::new(Stream::episode(seed, episode), Tilt::IDENTITY),
        };
        LookaheadSlopes::over(noise)
    }

    /// The look-ahead over `noise` as it stands (its next draw becomes the pending slope).
    pub fn over(mut noise: TerrainNoise) -> Self {
        let next = noise.slope();
        LookaheadSlopes { noise, next }
    }

    /// Start an episode on `stream` ([`TerrainNoise::restart`]) and draw its pending slope.
    pub fn restart(&mut self, stream: Stream) {
        self.noise.restart(stream);
        self.next = self.noise.slope();
    }

    /// New stream for the future draws; the pending slope is redrawn (it was not used yet).
    pub fn reseed(&mut self, stream: Stream) {
        self.noise.reseed(stream);
        self.next = self.noise.slope();
    }
}

impl SlopeSource for LookaheadSlopes {
    fn next_slope(&mut self) -> f64 {
        let s = self.next;
        self.next = self.noise.slope();
        s
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A texture changed with `set_sigma` scales the slopes of the same stream and keeps the
    /// measure (the standardised draws and their log weight); a bad texture is refused.
    #[test]
    fn set_sigma_scales_the_slopes_of_the_same_draws() {
        let tilt = Tilt::gaussian(1.0, 1.5);
        let mut a = TerrainNoise::new(0.01).unwrap();
        a.set_tilt(tilt).unwrap();
        let mut b = a.clone();
        b.set_sigma(0.025).unwrap();
        assert_eq!((b.sigma(), b.tilt()), (0.025, tilt));
        let stream = Stream::derive(3, &[1, 2]);
        a.restart(stream);
        b.restart(stream);
        for _ in 0..20 {
            let (sa, sb) = (a.slope(), b.slope());
            assert!((sb - 2.5 * sa).abs() < 1e-15, "{sa} {sb}");
        }
        assert_eq!(a.log_weight(), b.log_weight());
        assert!(b.set_sigma(-0.01).is_err() && b.set_sigma(f64::NAN).is_err());
    }

    #[test]
    fn streams_are_reproducible_and_distinct() {
        let mut a = RoughTerrain::new(0.02, 7, 3);
        let mut b = RoughTerrain::new(0.02, 7, 3);
        let mut c = RoughTerrain::new(0.02, 7, 4);
        let xa: Vec<f64> = (0..50).map(|_| a.next_slope()).collect();
        let xb: Vec<f64> = (0..50).map(|_| b.next_slope()).collect();
        let xc: Vec<f64> = (0..50).map(|_| c.next_slope()).collect();
        assert_eq!(xa, xb);
        assert_ne!(xa, xc);
    }

    #[test]
    fn untilted_noise_and_lookahead_draw_rough_terrain_slopes() {
        let mut r = RoughTerrain::new(0.02, 7, 3);
        let mut n = TerrainNoise::new(0.02).unwrap();
        n.restart(Stream::episode(7, 3));
        let mut l = LookaheadSlopes::episode(0.02, 7, 3);
        for _ in 0..50 {
            let s = r.next_slope();
            assert_eq!(l.next, s);
            assert_eq!(n.next_slope(), s);
            assert_eq!(l.next_slope(), s);
        }
        assert_eq!(n.log_weight(), 0.0);
        assert!(n.draws().is_empty());
        assert!(TerrainNoise::new(-1.0).is_err() && TerrainNoise::new(f64::NAN).is_err());
    }

    #[test]
    fn texture_has_the_requested_std() {
        let mut t = RoughTerrain::new(0.03, 1, 0);
        let n = 100_000;
        let xs: Vec<f64> = (0..n).map(|_| t.next_slope()).collect();
        let mean = xs.iter().sum::<f64>() / n as f64;
        let var = xs.iter().map(|x| (x - mean).powi(2)).sum::<f64>() / n as f64;
        assert!(mean.abs() < 3e-4);
        assert!((var.sqrt() - 0.03).abs() < 3e-4);
        assert_eq!(RoughTerrain::flat().next_slope(), 0.0);
    }
}
