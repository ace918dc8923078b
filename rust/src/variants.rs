//! Modelling-choice variants that need a different step process than
//! [`crate::mfpt::WalkerProcess`], for the sensitivity of the MFPT to the choices the paper
//! leaves open (MODEL.md section 5).
//!
//! - [`LiftoffFallProcess`]: the stance toe's spring clamping to zero force (the leg telescoping
//!   beyond rest length, MODEL.md's `liftoff`) ends the episode as a fall, at the end of the step
//!   in which it happened (that step's heel strike is not counted). MODEL.md's contract treats
//!   it as a diagnostic, never a fall; this variant measures how much that choice matters.
//!
//! The process draws its slopes exactly as [`crate::mfpt::WalkerProcess`] does (one
//! [`TerrainNoise`] episode per [`Stream`], the first slope drawn at the reset), so on an episode
//! without lift-off both processes walk the same steps bit for bit. One difference: its
//! [`StepProcess::set_tilt`] applies from the next reset on (the walker process's from the next
//! draw on); the estimators tilt a prototype before resetting its clones, where both agree.

use crate::error::{HeadstabError, Result};
use crate::events::{Fall, FallReason};
use crate::mfpt::{StepOutcome, StepProcess, Stream, Tilt};
use crate::section::NXI;
use crate::terrain::TerrainNoise;
use crate::walker::{Walker, WalkerState};

/// The fall reason reported for a lift-off fall in result tables (the core's [`FallReason`] has
/// no such entry: it is not a fall of MODEL.md).
pub const LIFTOFF_FALL: &str = "liftoff";

/// The walker with lift-off counted as a fall. A lift-off fall is reported to the estimators as
/// [`FallReason::Toppled`] with `step_time = -1` as a marker ([`LiftoffFallProcess::is_liftoff`]
/// tells it apart).
#[derive(Debug, Clone)]
pub struct LiftoffFallProcess<'w> {
    walker: &'w Walker,
    noise: TerrainNoise,
    state: Option<WalkerState>,
    xi: [f64; NXI],
    /// The last fall was a lift-off.
    pub last_was_liftoff: bool,
}

impl<'w> LiftoffFallProcess<'w> {
    /// The process of `walker` on terrain of texture `sigma` (finite, >= 0).
    pub fn new(walker: &'w Walker, sigma: f64) -> Result<Self> {
        Ok(LiftoffFallProcess {
            walker,
            noise: TerrainNoise::new(sigma)?,
            state: None,
            xi: [0.0; NXI],
            last_was_liftoff: false,
        })
    }

    /// Whether `f` is a lift-off fall of this process.
    pub fn is_liftoff(f: &Fall) -> bool {
        f.reason == FallReason::Toppled && f.step_time == -1.0
    }
}

impl StepProcess for LiftoffFallProcess<'_> {
    fn reset(&mut self, xi: &[f64; NXI], stream: Stream) -> Result<()> {
        self.noise.restart(stream);
        let first = self.noise.slope();
        self.state = Some(self.walker.start_after_heel_strike(xi, first)?);
        self.xi = *xi;
        self.last_was_liftoff = false;
        Ok(())
    }

    fn step(&mut self) -> Result<StepOutcome> {
        let st = self
            .state
            .as_mut()
            .ok_or_else(|| HeadstabError::arg("process", "step() before reset()"))?;
        let before = st.steps;
        match self.walker.walk_step(st, &mut self.noise, None)? {
            Ok(rec) if rec.liftoff => {
                // the step is not counted: the walker left the ground before its heel strike
                st.steps = before;
                self.last_was_liftoff = true;
                Ok(StepOutcome::Fall(Fall {
                    reason: FallReason::Toppled,
                    forward: true,
                    step_time: -1.0,
                }))
            }
            Ok(rec) => {
                self.xi = rec.xi;
                Ok(StepOutcome::Step(rec.xi))
            }
            Err(f) => {
                self.last_was_liftoff = false;
                Ok(StepOutcome::Fall(f))
            }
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

    /// The tilt applies from the next [`StepProcess::reset`] on (the estimators set it before
    /// resetting each excursion), unlike the default's next draw.
    fn set_tilt(&mut self, tilt: Tilt) -> Result<()> {
        self.noise.set_tilt_at_reset(tilt)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::limit_cycle::paper_limit_cycle;
    use crate::mfpt::direct::run_one;
    use crate::mfpt::WalkerProcess;
    use crate::model::Model;

    #[test]
    fn without_liftoff_it_is_the_walker_process() {
        // episodes of the two processes agree step for step until the first lift-off
        let w = Walker::paper(Model::A);
        let xi = paper_limit_cycle(&w).unwrap().xi;
        let sigma = 0.02;
        let mut same = 0;
        for e in 0..20 {
            let stream = Stream::episode(5, e);
            let mut a = WalkerProcess::new(&w, sigma).unwrap();
            let mut b = LiftoffFallProcess::new(&w, sigma).unwrap();
            a.reset(&xi, stream).unwrap();
            b.reset(&xi, stream).unwrap();
            loop {
                let oa = a.step().unwrap();
                let ob = b.step().unwrap();
                match (oa, ob) {
                    (StepOutcome::Step(x), StepOutcome::Step(y)) => assert_eq!(x, y),
                    (StepOutcome::Fall(fa), StepOutcome::Fall(fb)) => {
                        assert_eq!(fa, fb);
                        assert_eq!(a.steps(), b.steps());
                        same += 1;
                        break;
                    }
                    (_, StepOutcome::Fall(fb)) => {
                        assert!(LiftoffFallProcess::is_liftoff(&fb));
                        // the lift-off step is not counted
                        assert_eq!(b.steps() + 1, a.steps());
                        break;
                    }
                    (StepOutcome::Fall(_), StepOutcome::Step(_)) => {
                        panic!("the variant walked on after a real fall")
                    }
                }
            }
        }
        assert!(same > 0);
    }

    #[test]
    fn liftoff_shortens_model_b_episodes() {
        // MODEL.md: lift-off is frequent on rough terrain right after heel strike
        let w = Walker::paper(Model::B);
        let xi = paper_limit_cycle(&w).unwrap().xi;
        let p = LiftoffFallProcess::new(&w, 0.03).unwrap();
        let q = WalkerProcess::new(&w, 0.03).unwrap();
        let (mut lv, mut lw) = (0, 0);
        for e in 0..16 {
            lv += run_one(&p, &xi, Stream::episode(1, e), 300).unwrap().steps;
            lw += run_one(&q, &xi, Stream::episode(1, e), 300).unwrap().steps;
        }
        assert!(lv < lw, "{lv} vs {lw}");
    }
}
