//! Direct Monte Carlo: independent episodes from the start state until a fall or a step cap.

use rayon::prelude::*;
use serde::{Deserialize, Serialize};

use super::stats::{chi2_quantile, mean_var, Z975};
use super::{empty_reasons, EstimatorRun, MfptResult, StepOutcome, StepProcess, Stream, Tally};
use crate::error::Result;
use crate::events::Fall;
use crate::section::NXI;

/// Options of [`direct()`].
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct DirectOptions {
    /// Episodes (>= 1).
    pub episodes: u64,
    /// Step cap per episode (>= 1); capped episodes are censored observations.
    pub max_steps: u64,
    /// Run seed: episode `i` uses [`Stream::episode`]`(seed, i)`.
    pub seed: u64,
}

impl Default for DirectOptions {
    fn default() -> Self {
        DirectOptions {
            episodes: 1000,
            max_steps: 1_000_000,
            seed: 0,
        }
    }
}

/// One direct episode: steps before the fall (or the cap), and the fall.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Episode {
    /// Heel strikes before the fall or the cap.
    pub steps: u64,
    /// `None` when censored by the cap.
    pub fall: Option<Fall>,
}

/// Run one episode of `proto` from `xi_start` on `stream`.
pub fn run_one<P: StepProcess>(
    proto: &P,
    xi_start: &[f64; NXI],
    stream: Stream,
    max_steps: u64,
) -> Result<Episode> {
    let mut p = proto.clone();
    p.reset(xi_start, stream)?;
    while p.steps() < max_steps {
        if let StepOutcome::Fall(f) = p.step()? {
            return Ok(Episode {
                steps: p.steps(),
                fall: Some(f),
            });
        }
    }
    Ok(Episode {
        steps: p.steps(),
        fall: None,
    })
}

/// Direct MFPT estimate of `proto` started at `xi_start` (for a walker: the limit cycle's xi).
///
/// Estimate: the sample mean of the episode scores when no episode was censored (95 % interval
/// mean +- 1.96 sd / sqrt(n)); otherwise the geometric MLE `S / f` with the chi-square interval
/// (MODEL.md section 9), both reported in the diagnostics.
pub fn direct<P: StepProcess>(
    proto: &P,
    xi_start: &[f64; NXI],
    opts: &DirectOptions,
) -> Result<MfptResult> {
    let run = EstimatorRun::start(
        proto,
        xi_start,
        opts.seed,
        &[
            ("episodes", opts.episodes, 1),
            ("max_steps", opts.max_steps, 1),
        ],
    )?;
    let eps: Vec<Episode> = (0..opts.episodes)
        .into_par_iter()
        .map(|i| {
            run_one(
                proto,
                xi_start,
                Stream::episode(opts.seed, i),
                opts.max_steps,
            )
        })
        .collect::<Result<_>>()?;
    Ok(summarize_run(&eps, run))
}

/// The direct estimate from episodes (public for reuse on externally simulated episodes; wall
/// time 0).
pub fn summarize(eps: &[Episode], seed: u64, sigma: f64) -> MfptResult {
    summarize_run(eps, EstimatorRun::untimed(seed, sigma))
}

fn summarize_run(eps: &[Episode], run: EstimatorRun) -> MfptResult {
    let n = eps.len() as u64;
    let mut reasons = empty_reasons();
    let mut falls = 0u64;
    let mut total = 0u64;
    for e in eps {
        total += e.steps;
        if let Some(f) = e.fall {
            falls += 1;
            *reasons.entry(f.reason.name().to_string()).or_default() += 1;
        }
    }
    let censored = n - falls;
    let xs: Vec<f64> = eps.iter().map(|e| e.steps as f64).collect();
    let (mean, var) = mean_var(&xs);
    let se = if n > 1 {
        (var / n as f64).sqrt()
    } else {
        f64::INFINITY
    };
    // Geometric / exponential MLE with censoring: exposure S, f events.
    let s = total as f64;
    let f = falls as f64;
    let mle = if falls > 0 { s / f } else { f64::INFINITY };
    let mle_lo = 2.0 * s / chi2_quantile(2.0 * f + 2.0, 0.975);
    let mle_hi = if falls > 0 {
        2.0 * s / chi2_quantile(2.0 * f, 0.025)
    } else {
        f64::INFINITY
    };
    let mut diag = std::collections::BTreeMap::new();
    diag.insert("sample_mean".into(), mean);
    diag.insert("sample_se".into(), se);
    diag.insert("geometric_mle".into(), mle);
    diag.insert("geometric_ci_lo".into(), mle_lo);
    diag.insert("geometric_ci_hi".into(), mle_hi);
    diag.insert(
        "max_steps_seen".into(),
        eps.iter().map(|e| e.steps).max().unwrap_or(0) as f64,
    );
    let (estimate, ci, note) = if censored == 0 {
        (
            mean,
            ((mean - Z975 * se).max(0.0), mean + Z975 * se),
            "no censoring: sample mean, normal 95% interval",
        )
    } else {
        (
            mle,
            (mle_lo, mle_hi),
            "censored episodes: geometric (constant hazard) MLE S/f, chi-square 95% interval",
        )
    };
    run.finish(
        "direct",
        (estimate, ci),
        Tally {
            episodes: n,
            falls,
            censored,
            total_steps: total,
            fall_reasons: reasons,
        },
        diag,
        vec![note.into()],
    )
}
