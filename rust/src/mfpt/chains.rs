//! Synthetic step processes with known answers, for testing the estimators: a constant-hazard
//! chain ([`GeometricProcess`], MFPT in closed form) and a metastable AR(1) chain
//! ([`Ar1Process`], MFPT from a first-passage integral equation, see `tests/mfpt_coverage.rs`).
//! Both draw their randomness from a [`TerrainNoise`], so both support importance sampling.

use std::sync::Arc;

use super::process::{StepOutcome, StepProcess, Stream};
use super::state_tilt::StateTilt;
use super::stats::normal_quantile;
use crate::error::{HeadstabError, Result};
use crate::events::{Fall, FallReason};
use crate::section::NXI;
use crate::terrain::TerrainNoise;

/// Synthetic chain with a constant fall probability `p` per step: MFPT = (1 - p) / p exactly
/// (heel strikes before the fall; a fall before the first one scores 0).
///
/// Each step draws one standardised normal `e` and falls when `e > -Phi^-1(p)` (Acklam's
/// quantile, relative error < 1.2e-9, so the fall probability is `p` to about 1e-9 relative).
/// The section is always zero and `sigma()` is 0 (there is no terrain); the draw can be tilted.
#[derive(Debug, Clone)]
pub struct GeometricProcess {
    p: f64,
    threshold: f64,
    noise: TerrainNoise,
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
            threshold: -normal_quantile(p),
            noise: TerrainNoise::new(0.0)?,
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
        self.noise.restart(stream);
        self.steps = 0;
        Ok(())
    }
    fn step(&mut self) -> Result<StepOutcome> {
        if self.noise.draw() > self.threshold {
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
    fn steps(&self) -> u64 {
        self.steps
    }
    fn noise(&self) -> Option<&TerrainNoise> {
        Some(&self.noise)
    }
    fn noise_mut(&mut self) -> Option<&mut TerrainNoise> {
        Some(&mut self.noise)
    }
}

/// Synthetic metastable chain `x' = a x + sigma z` (z standard normal), falling when
/// `|x'| > limit`; the section is `[x, 0, ...]`. Its MFPT grows like exp(limit^2 / (2 var)), so
/// it exercises the rare-event estimators cheaply. Stationary variance sigma^2 / (1 - a^2).
#[derive(Debug, Clone)]
pub struct Ar1Process {
    a: f64,
    limit: f64,
    x: f64,
    noise: TerrainNoise,
    steps: u64,
    state_tilt: Option<Arc<StateTilt>>,
    draw_states: Vec<[f64; NXI]>,
}

impl Ar1Process {
    /// `|a| < 1`, `sigma >= 0`, `limit > 0`.
    pub fn new(a: f64, sigma: f64, limit: f64) -> Result<Self> {
        let noise = TerrainNoise::new(sigma)?;
        if !(a.is_finite() && a.abs() < 1.0) {
            return Err(HeadstabError::arg("a", "need |a| < 1"));
        }
        if !(limit.is_finite() && limit > 0.0) {
            return Err(HeadstabError::arg("limit", "need a finite limit > 0"));
        }
        Ok(Ar1Process {
            a,
            limit,
            x: 0.0,
            noise,
            steps: 0,
            state_tilt: None,
            draw_states: Vec::new(),
        })
    }

    /// Stationary variance of the unkilled chain.
    pub fn stationary_variance(&self) -> f64 {
        let s = self.noise.sigma();
        s * s / (1.0 - self.a * self.a)
    }
}

impl StepProcess for Ar1Process {
    fn reset(&mut self, xi: &[f64; NXI], stream: Stream) -> Result<()> {
        self.noise.restart(stream);
        self.x = xi[0];
        self.steps = 0;
        self.draw_states.clear();
        Ok(())
    }
    fn step(&mut self) -> Result<StepOutcome> {
        if let Some(t) = &self.state_tilt {
            let here = self.section();
            self.noise.set_draw_tilt(t.tilt_at(&here))?;
            self.draw_states.push(here);
        }
        let x = self.a * self.x + self.noise.slope();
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
    fn steps(&self) -> u64 {
        self.steps
    }
    fn noise(&self) -> Option<&TerrainNoise> {
        Some(&self.noise)
    }
    fn noise_mut(&mut self) -> Option<&mut TerrainNoise> {
        Some(&mut self.noise)
    }
    fn set_state_tilt(&mut self, proposal: Option<Arc<StateTilt>>) -> Result<()> {
        self.state_tilt = proposal;
        Ok(())
    }
    fn draw_states(&self) -> &[[f64; NXI]] {
        &self.draw_states
    }
}
