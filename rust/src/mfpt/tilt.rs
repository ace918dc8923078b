//! Changes of measure of the standardised slope noise, for importance sampling: a [`Tilt`] (a
//! defensive Gaussian mixture) and the [`TiltedNormal`] source that draws under it and
//! accumulates the likelihood ratio.

use rand::Rng;
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, StandardNormal};

use super::process::Stream;
use crate::error::{HeadstabError, Result};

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

/// A tilted standard-normal source: draws `e` under `tilt`, accumulating the log likelihood
/// ratio `log N(e; 0, 1) - log q(e)`. Untilted it draws exactly what [`crate::RoughTerrain`]
/// draws on the same stream.
#[derive(Debug, Clone)]
pub struct TiltedNormal {
    rng: ChaCha8Rng,
    /// The measure of the draws from now on.
    pub(crate) tilt: Tilt,
    /// Accumulated log likelihood ratio.
    pub log_w: f64,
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
        if self.record {
            self.draws.push(e);
        }
        e
    }

    /// Replace the stream, keeping the tilt, weight and recorded draws.
    pub fn reseed(&mut self, stream: Stream) {
        self.rng = stream.rng();
    }
}
