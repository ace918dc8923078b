//! A state-dependent importance-sampling proposal from the walker's fall thresholds.
//!
//! At small texture a fall starts with one large slope from a particular state, then a two-to-
//! three-step cascade. Whether a slope is large enough depends on the state it meets: from the
//! pre-impact state `xi`, the next slope `s` (rad) dooms the walker when `s > s_up(xi)` (or
//! `s < s_down(xi)`), where the **fall threshold** `s_up(xi)` is the smallest uphill slope after
//! which the walker falls within `horizon` further steps on flat ground (bisection on
//! [`Walker::step_map`]; [`fall_thresholds`]). A per-draw Gaussian tilt that ignores the state
//! (the cross-entropy mixture of [`super::importance`]) puts its kick where the average fall
//! draw lies; falls from states whose threshold is lower get weights many times larger, and at
//! sigma 0.01 the weights become heavy-tailed (effective sample sizes of 6 to 77 out of
//! thousands of falls).
//!
//! [`ThresholdProposal`] linearises the thresholds around the limit cycle,
//! `s_up(xi) ~ s_up(xi_l) + g_up . (xi - xi_l)` (central differences along each free component
//! and eta, steps of half a stationary standard deviation at the texture), and before every
//! draw of an excursion the
//! process sets a [`TailKick`]: with probability `weight` the nominal slope truncated to beyond
//! the predicted threshold less `margin` standard deviations, else the nominal slope. A draw
//! beyond the threshold then weighs `Q(t) / weight` (`Q` the normal tail), the probability it
//! has under the nominal law, so the weights of the falls vary little; every weight is at most
//! `1 / (1 - weight)` per draw (a defensive proposal), and the estimate is unbiased whatever the
//! thresholds' accuracy: they shape the variance only.
//!
//! **Measured, and why it is not the default.** Model B, 10 000 final excursions from the
//! entrance pool (seeds 1000 and 1): at sigma 0.02 the relative half-width is 0.39 with 25
//! effective falls, against 0.09 and about 600 for the cross-entropy mixture; at sigma 0.01 it
//! reads 2.9e9 (32 % half-width, 39 effective falls) where the mixture reads 6.6e8 (51). The
//! linearisation is poor: the up-slope threshold at the cycle is 0.066 rad, and one earlier
//! slope of 0.01 rad either way moves the threshold two steps later to between 0.061 and
//! 0.072 rad, not monotonically. The most likely fall path uses several precursor slopes before
//! the large one, which a one-draw tail cannot propose: the falls through precursor states the
//! proposal never favours carry the large weights.

use std::sync::Arc;

use super::tilt::TailKick;
use crate::error::{HeadstabError, Result};
use crate::limit_cycle::LimitCycle;
use crate::section::{free_components, NXI, XI_ETA};
use crate::walker::Walker;

/// Default probability of a tail draw at each slope draw.
pub const DEFAULT_WEIGHT: f64 = 0.1;
/// Default margin (standardised units) below the predicted threshold where the tail starts.
pub const DEFAULT_MARGIN: f64 = 0.5;
/// Default flat-ground steps after the slope within which a fall counts.
pub const DEFAULT_HORIZON: u64 = 4;
/// Largest slope magnitude (rad) searched for a threshold.
pub const MAX_THRESHOLD_SLOPE: f64 = 0.25;
/// Thresholds are capped at this many standard deviations (a tail beyond it is never drawn
/// usefully, and its probability stays representable).
const MAX_STD: f64 = 30.0;

/// Fall thresholds (rad) of the next slope from one pre-impact state; `None` where no slope up
/// to [`MAX_THRESHOLD_SLOPE`] in that direction makes the walker fall.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct FallThresholds {
    /// Smallest positive slope that makes the walker fall.
    pub up: Option<f64>,
    /// The negative slope of smallest magnitude that makes the walker fall.
    pub down: Option<f64>,
}

/// Whether the walker falls after stepping from `xi` onto slope `s`, within `horizon` further
/// steps on flat ground.
fn falls(walker: &Walker, xi: &[f64; NXI], s: f64, horizon: u64) -> Result<bool> {
    let (res, mut x) = walker.step_map(xi, s)?;
    if res.fall.is_some() {
        return Ok(true);
    }
    for _ in 0..horizon {
        let (res, next) = walker.step_map(&x, 0.0)?;
        if res.fall.is_some() {
            return Ok(true);
        }
        x = next;
    }
    Ok(false)
}

/// The fall thresholds of the next slope from `xi` (module docs): bisection to 1e-7 rad on
/// `[0, MAX_THRESHOLD_SLOPE]` on each side, assuming the fall set on a side is an interval
/// reaching out to that bound (checked at the bound only).
pub fn fall_thresholds(walker: &Walker, xi: &[f64; NXI], horizon: u64) -> Result<FallThresholds> {
    let side = |sign: f64| -> Result<Option<f64>> {
        if falls(walker, xi, 0.0, horizon)? {
            return Ok(Some(0.0));
        }
        if !falls(walker, xi, sign * MAX_THRESHOLD_SLOPE, horizon)? {
            return Ok(None);
        }
        let (mut lo, mut hi) = (0.0, MAX_THRESHOLD_SLOPE);
        while hi - lo > 1e-7 {
            let mid = 0.5 * (lo + hi);
            if falls(walker, xi, sign * mid, horizon)? {
                hi = mid;
            } else {
                lo = mid;
            }
        }
        Ok(Some(sign * hi))
    };
    Ok(FallThresholds {
        up: side(1.0)?,
        down: side(-1.0)?,
    })
}

/// One side of the linearised threshold model: `s(xi) = s0 + grad . (xi - xi_l)` (rad).
#[derive(Debug, Clone, PartialEq)]
struct Side {
    s0: f64,
    grad: [f64; NXI],
}

/// The state-dependent proposal (module docs), shared by the clones of a process.
#[derive(Debug, Clone, PartialEq)]
pub struct ThresholdProposal {
    xi_l: [f64; NXI],
    sigma: f64,
    up: Option<Side>,
    down: Option<Side>,
    /// Probability of a tail draw per slope draw (split evenly when both sides exist).
    pub weight: f64,
    /// Margin (standardised units) below the predicted threshold.
    pub margin: f64,
    /// Thresholds at the limit cycle (rad), for the diagnostics.
    pub at_cycle: FallThresholds,
}

impl ThresholdProposal {
    /// Linearise the fall thresholds of `walker` around its limit cycle at texture `sigma`
    /// (finite-difference steps of half the stationary std of each component, from
    /// `stationary_cov`, the unit-noise covariance of `(xi_free, eta)` of
    /// [`super::kernel::linearized_covariance`]).
    pub fn new(
        walker: &Walker,
        cycle: &LimitCycle,
        stationary_cov: &[Vec<f64>],
        sigma: f64,
        weight: f64,
        margin: f64,
        horizon: u64,
    ) -> Result<Arc<Self>> {
        crate::terrain::check_rough_sigma(sigma, "the threshold proposal")?;
        if !(weight > 0.0 && weight < 1.0) {
            return Err(HeadstabError::arg(
                "kick_weight",
                format!("must be in (0, 1), got {weight}"),
            ));
        }
        if !(margin.is_finite() && margin >= 0.0) {
            return Err(HeadstabError::arg(
                "kick_margin",
                format!("must be finite and >= 0, got {margin}"),
            ));
        }
        let mut comps: Vec<usize> = free_components(walker.model()).to_vec();
        comps.push(XI_ETA);
        if stationary_cov.len() != comps.len() {
            return Err(HeadstabError::arg(
                "stationary_cov",
                "shape does not match the model's free components and eta",
            ));
        }
        let xl = cycle.xi;
        let at_cycle = fall_thresholds(walker, &xl, horizon)?;
        let fit = |pick: fn(&FallThresholds) -> Option<f64>| -> Result<Option<Side>> {
            let Some(s0) = pick(&at_cycle) else {
                return Ok(None);
            };
            let mut grad = [0.0; NXI];
            for (r, &i) in comps.iter().enumerate() {
                let h = 0.5 * sigma * stationary_cov[r][r].max(0.0).sqrt();
                if h <= 0.0 {
                    continue;
                }
                let (mut xp, mut xm) = (xl, xl);
                xp[i] += h;
                xm[i] -= h;
                let (tp, tm) = (
                    pick(&fall_thresholds(walker, &xp, horizon)?),
                    pick(&fall_thresholds(walker, &xm, horizon)?),
                );
                if let (Some(tp), Some(tm)) = (tp, tm) {
                    grad[i] = (tp - tm) / (2.0 * h);
                }
            }
            Ok(Some(Side { s0, grad }))
        };
        Ok(Arc::new(ThresholdProposal {
            xi_l: xl,
            sigma,
            up: fit(|t| t.up)?,
            down: fit(|t| t.down)?,
            weight,
            margin,
            at_cycle,
        }))
    }

    /// The predicted thresholds (rad) at `xi`.
    pub fn predict(&self, xi: &[f64; NXI]) -> FallThresholds {
        let eval = |s: &Side| {
            s.s0 + s
                .grad
                .iter()
                .zip(xi.iter().zip(&self.xi_l))
                .map(|(g, (x, l))| g * (x - l))
                .sum::<f64>()
        };
        FallThresholds {
            up: self.up.as_ref().map(eval),
            down: self.down.as_ref().map(eval),
        }
    }

    /// The measure of the slope drawn at the pre-impact state `xi`.
    pub fn kick(&self, xi: &[f64; NXI]) -> TailKick {
        let t = self.predict(xi);
        let sides = t.up.is_some() as u8 + t.down.is_some() as u8;
        let w = if sides == 0 {
            0.0
        } else {
            self.weight / sides as f64
        };
        let std = |s: f64| (s / self.sigma).clamp(-MAX_STD, MAX_STD);
        TailKick {
            up: t.up.map(|s| (w, (std(s) - self.margin).max(0.0))),
            down: t.down.map(|s| (w, (std(s) + self.margin).min(0.0))),
        }
    }

    /// The nominal probability (per draw, at the limit cycle) of a slope beyond the thresholds.
    pub fn hazard_at_cycle(&self) -> f64 {
        let up = self
            .at_cycle
            .up
            .map_or(0.0, |s| super::stats::normal_sf(s / self.sigma));
        let down = self
            .at_cycle
            .down
            .map_or(0.0, |s| super::stats::normal_sf(-s / self.sigma));
        up + down
    }
}
