//! Changes of measure of the standardised slope noise, for importance sampling: a [`Tilt`] (a
//! defensive Gaussian mixture) and the [`TiltedNormal`] source that draws under it and
//! accumulates the likelihood ratio.

use std::sync::Arc;

use rand::Rng;
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, StandardNormal};

use super::path_template::PathTemplate;
use super::process::Stream;
use super::stats::{ln_normal_sf, normal_quantile};
use super::tail_bins::SharedTailBins;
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

    /// A draw of the mixture from a standard normal `z` and a uniform `u` in [0, 1) that picks
    /// the component (`u < base`: the nominal one).
    #[inline]
    pub fn draw_from(&self, z: f64, u: f64) -> f64 {
        if u < self.base {
            z
        } else if u < self.base + self.kicks[0].weight {
            self.kicks[0].mean + self.kicks[0].scale * z
        } else {
            self.kicks[1].mean + self.kicks[1].scale * z
        }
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

/// A change of measure of one draw that depends on the state it is drawn in (set by the process
/// before each draw, see [`super::threshold`]): with probability `up.0` the nominal `N(0, 1)`
/// truncated to `e > up.1`, with probability `down.0` truncated to `e < down.1`, else the
/// nominal itself. The likelihood ratio of a draw is `1 / (base + up.0 [e > up.1] / Q(up.1) +
/// down.0 [e < down.1] / Q(-down.1))`, `base = 1 - up.0 - down.0`, so it never exceeds
/// `1 / base`: a defensive proposal with bounded weights, whatever the thresholds.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TailKick {
    /// (weight, threshold in standardised units) of the upper tail, or none.
    pub up: Option<(f64, f64)>,
    /// (weight, threshold in standardised units) of the lower tail, or none.
    pub down: Option<(f64, f64)>,
}

/// `ln(exp(a) + exp(b))`.
pub(crate) fn log_add(a: f64, b: f64) -> f64 {
    let m = a.max(b);
    if m == f64::NEG_INFINITY {
        return m;
    }
    m + ((a - m).exp() + (b - m).exp()).ln()
}

/// A draw from `N(0, 1)` truncated to `e > t`, from the uniform `u` in (0, 1): the inverse of the
/// upper tail at `u Q(t)`, refined by Newton steps on `ln Q` (accurate far into the tail).
pub(crate) fn upper_tail_draw(t: f64, u: f64) -> f64 {
    let ln_p = u.ln() + ln_normal_sf(t);
    let mut x = if ln_p > -700.0 {
        -normal_quantile(ln_p.exp().min(1.0 - 1e-16))
    } else {
        t
    };
    for _ in 0..3 {
        let lq = ln_normal_sf(x);
        let ln_phi = -0.5 * x * x - 0.918_938_533_204_672_8;
        let hazard = (ln_phi - lq).exp();
        if !(hazard.is_finite() && hazard > 0.0) {
            break;
        }
        x += (lq - ln_p) / hazard;
    }
    x.max(t)
}

impl TailKick {
    fn base(&self) -> f64 {
        1.0 - self.up.map_or(0.0, |k| k.0) - self.down.map_or(0.0, |k| k.0)
    }

    /// Weights in [0, 1) with a positive base, finite thresholds.
    pub fn check(&self) -> Result<()> {
        let ok = [self.up, self.down]
            .iter()
            .flatten()
            .all(|&(w, t)| (0.0..1.0).contains(&w) && t.is_finite())
            && self.base() > 0.0;
        if !ok {
            return Err(HeadstabError::arg(
                "tail kick",
                "weights in [0, 1) leaving a positive nominal share, finite thresholds",
            ));
        }
        Ok(())
    }

    /// `log N(e; 0, 1) - log q(e)` (the log likelihood ratio of one draw).
    pub fn log_ratio(&self, e: f64) -> f64 {
        let mut lq = self.base().ln();
        if let Some((w, t)) = self.up {
            if e > t && w > 0.0 {
                lq = log_add(lq, w.ln() - ln_normal_sf(t));
            }
        }
        if let Some((w, t)) = self.down {
            if e < t && w > 0.0 {
                lq = log_add(lq, w.ln() - ln_normal_sf(-t));
            }
        }
        -lq
    }

    fn draw(&self, z: f64, u: f64, v: f64) -> f64 {
        let wu = self.up.map_or(0.0, |k| k.0);
        let wd = self.down.map_or(0.0, |k| k.0);
        match (self.up, self.down) {
            (Some((_, t)), _) if u < wu => upper_tail_draw(t, v),
            (_, Some((_, t))) if u < wu + wd => -upper_tail_draw(-t, v),
            _ => z,
        }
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
    /// The log likelihood ratio of each recorded draw (they sum to `log_w`).
    pub log_ratios: Vec<f64>,
    /// A state-dependent measure of the next draws, overriding `tilt` (set by the process).
    pub(crate) kick: Option<TailKick>,
    /// A state-independent log-tail histogram measure, overriding `tilt` (not `kick`).
    pub(crate) bins: Option<SharedTailBins>,
    /// Draws given in advance ([`super::subset`]): the first draws are these, in order, with
    /// log likelihood ratio 0; the ones after them come from the stream as usual.
    pub(crate) script: Arc<Vec<f64>>,
    /// A fall-path template over the measure above ([`super::path_template`]), and the law of
    /// its hidden phase at the next draw.
    pub(crate) template: Option<(Arc<PathTemplate>, Vec<f64>)>,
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
            log_ratios: Vec::new(),
            kick: None,
            bins: None,
            script: Arc::new(Vec::new()),
            template: None,
        }
    }

    /// Draw under `template` over the current measure from the next draw on (its phase law
    /// starts as at an excursion's first draw); `None` removes it.
    pub(crate) fn set_template(&mut self, template: Option<Arc<PathTemplate>>) {
        self.template = template.map(|t| {
            let pi = t.initial();
            (t, pi)
        });
    }

    /// `log N(e; 0, 1) - log b(e)` of the measure under the template (kick, bins or tilt).
    fn base_log_ratio(&self, e: f64) -> f64 {
        if let Some(k) = self.kick {
            k.log_ratio(e)
        } else if let Some(b) = &self.bins {
            b.log_ratio(e)
        } else if self.tilt == Tilt::IDENTITY {
            0.0
        } else {
            self.tilt.log_ratio(e)
        }
    }

    /// One standardised draw.
    pub fn draw(&mut self) -> f64 {
        let z: f64 = StandardNormal.sample(&mut self.rng);
        let t = self.tilt;
        let scripted = self.script.get(self.draws.len()).copied();
        // under a template, the draw first picks its component (the base measure or an entry)
        let entry = match (&self.template, scripted) {
            (Some((tpl, pi)), None) => {
                let u: f64 = self.rng.random();
                tpl.pick(pi, u)
            }
            _ => None,
        };
        let (e, lr) = if let Some(e) = scripted {
            (e, 0.0)
        } else if let (Some(p), Some((tpl, _))) = (entry, &self.template) {
            let v: f64 = self.rng.random();
            let e = tpl.entry_draw(p, &self.draws, z, v);
            (e, self.base_log_ratio(e))
        } else if let Some(k) = self.kick {
            let (u, v): (f64, f64) = (self.rng.random(), self.rng.random());
            // v in (0, 1]: the truncated draw needs ln v finite
            let e = k.draw(z, u, 1.0 - v);
            (e, k.log_ratio(e))
        } else if let Some(b) = &self.bins {
            let (u, v): (f64, f64) = (self.rng.random(), self.rng.random());
            let e = b.draw(z, u, 1.0 - v);
            (e, b.log_ratio(e))
        } else if t == Tilt::IDENTITY {
            (z, 0.0)
        } else {
            let u: f64 = self.rng.random();
            let e = t.draw_from(z, u);
            (e, t.log_ratio(e))
        };
        // the template's predictive mixture: `lr` so far is the base measure's
        let lr = match (&mut self.template, scripted) {
            (Some((tpl, pi)), None) => tpl.observe(pi, &self.draws, -lr, e),
            _ => lr,
        };
        self.log_w += lr;
        if self.record {
            self.draws.push(e);
            self.log_ratios.push(lr);
        }
        e
    }

    /// Replace the stream, keeping the tilt, weight and recorded draws.
    pub fn reseed(&mut self, stream: Stream) {
        self.rng = stream.rng();
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Importance sampling under a tail kick reproduces normal tail probabilities (tabulated:
    /// Q(5) = 2.866516e-7, Q(-4) = Q(4) = 3.167124e-5) and the nominal mean of a smooth function
    /// (E e^2 = 1), and its truncated draws lie beyond their thresholds.
    #[test]
    fn tail_kick_weights_reproduce_nominal_expectations() {
        let kick = TailKick {
            up: Some((0.1, 4.6)),
            down: Some((0.05, -3.5)),
        };
        kick.check().unwrap();
        let mut src = TiltedNormal::new(Stream::derive(3, &[1]), Tilt::IDENTITY);
        src.kick = Some(kick);
        let n = 400_000;
        let (mut up, mut down, mut sq, mut w_max) = (0.0, 0.0, 0.0, 0.0f64);
        for _ in 0..n {
            let before = src.log_w;
            let e = src.draw();
            let w = (src.log_w - before).exp();
            w_max = w_max.max(w);
            up += w * (e > 5.0) as u8 as f64;
            down += w * (e < -4.0) as u8 as f64;
            sq += w * e * e;
        }
        let (up, down, sq) = (up / n as f64, down / n as f64, sq / n as f64);
        assert!((up / 2.866_516e-7 - 1.0).abs() < 0.03, "Q(5) ~ {up}");
        assert!((down / 3.167_124e-5 - 1.0).abs() < 0.05, "Q(4) ~ {down}");
        assert!((sq - 1.0).abs() < 0.01, "E e^2 ~ {sq}");
        // defensive: no weight above 1 / base
        assert!(w_max <= 1.0 / 0.85 * (1.0 + 1e-9), "{w_max}");
        for (t, u) in [(4.6, 0.3), (12.0, 1e-12), (25.0, 0.999)] {
            let e = upper_tail_draw(t, u);
            assert!(e >= t && e < t + 50.0 / t, "{t} {u} {e}");
            // the inverse is right: Q(e) = u Q(t)
            let rel = ln_normal_sf(e) - (u.ln() + ln_normal_sf(t));
            assert!(rel.abs() < 1e-6, "{t} {u}: {rel}");
        }
    }
}
