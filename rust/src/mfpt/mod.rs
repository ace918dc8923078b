//! Mean first passage time (MFPT): the mean number of walking steps before a fall, starting on
//! the limit cycle, on rough terrain of texture sigma (MODEL.md section 9).
//!
//! Four estimators, generic over a [`StepProcess`] (the exact [`WalkerProcess`], synthetic
//! chains, later learned controllers), parallel with rayon and deterministic by seed whatever
//! the thread count (every random number comes from a [`Stream`] derived from the seed and
//! indices; results are reduced in index order):
//!
//! - [`direct()`]: episodes until a fall or a cap. Without censoring: the sample mean with a
//!   normal 95 % interval. With censored episodes: the geometric (constant hazard) MLE
//!   `MFPT = S / f` (`S` total observed steps, `f` falls) with the chi-square interval
//!   `[2S / chi2(2f+2, .975), 2S / chi2(2f, .025)]`; censored episodes are never dropped.
//! - [`renewal()`]: the paper's limit-kernel estimator with its typos fixed (MODEL.md section 9):
//!   excursions from xi_l end at a fall or a return into the kernel; `MFPT = r n_l + n_f`, which
//!   equals the ratio `mean(L) / mean(F)` of excursion lengths to falls, whose 95 % interval is
//!   the delta method. The kernel ([`Kernel`]) is an ellipsoid whose covariance comes from a
//!   documented source: the stationary covariance of the linearised step-to-step map under slope
//!   noise ([`Kernel::lyapunov`], whitened and rank-truncated) or the sample covariance of
//!   given states ([`Kernel::from_samples`]).
//! - [`importance`] (`rare_is`, the recommended rare-event estimator): renewal + importance
//!   sampling of the slopes for the per-excursion fall probability `p_f`, under a defensive
//!   Gaussian mixture ("most draws nominal, an occasional large kick") fitted by cross-entropy
//!   on falls. Falls of the walkers from the limit cycle are sudden (one large slope, then a
//!   two-to-three-step cascade), which this family captures; its cost does not grow with the
//!   MFPT. Its excursions start from the kernel's entrance distribution ([`entrance`]), which
//!   makes its intervals cover direct Monte Carlo on Model B at sigma 0.02 and 0.0175 (19 of 20
//!   seeds each). At sigma <= 0.0125 its weights become heavy-tailed (under 100 effective
//!   falls) and runs disagree beyond their intervals; the state-dependent [`threshold`]
//!   proposal does not fix that, and the [`mesh`] method gives orders of magnitude only. The
//!   [`state_tilt`] proposal (kick means linear in the state, fitted by cross-entropy) made
//!   five seeds agree at sigma 0.01 (1.4e8-1.6e8), not all of them reliable yet.
//! - [`ams`] ([`mfpt_ams()`], `which = "ams"` in Python; its results say `method = "rare_ams"`):
//!   renewal + adaptive multilevel splitting (AMS) of `p_f` with the
//!   kernel's Mahalanobis distance as the score. Unbiased for any score, cost ~ `N log(1/p_f)`,
//!   and accurate on chains whose state carries the danger (AR(1) test chain, Model B at
//!   sigma >= 0.02); on the walkers at small sigma the distance does not anticipate a fall (the
//!   map contracts fast and the fall is driven by the next slopes), the population degenerates
//!   onto tied levels and the runs go extinct (estimate 0 => MFPT infinite): do not use it there.
//! - [`subset`] ([`mfpt_subset()`], `rare_method = "subset"` in Python; `method =
//!   "rare_subset"`): renewal + subset simulation of `p_f` in the space of an excursion's slope
//!   draws and start state (Markov-chain moves on the draws themselves, so a kick can grow inside
//!   one step, which splitting in state space cannot do), scored by the kernel distance; its
//!   interval from independent runs. Unbiased up to `O(1 / N)`, and its intervals cover the
//!   exact MFPT of a rare AR(1) chain and direct Monte Carlo on Model B at sigma 0.02 and
//!   0.0175; below sigma 0.015 its runs' estimates spread widely and it is flagged
//!   (docs/MODEL.md section 9).
//! - [`kick_cmc`] ([`mfpt_kick()`], `rare_method = "kick"` in Python; `method = "rare_kick"`):
//!   renewal + conditional Monte Carlo over the first large slope of an excursion (the kick),
//!   drawn from the nominal law restricted to the kicks that fell the walker, found by a scan
//!   whose edge search follows the fall slivers of the scuff rule (MODEL.md section 5) however
//!   narrow; the slopes around it importance sampled. Model B with the paper PD only (its
//!   proposals start on that walker's fall path). Where importance sampling's weights turn
//!   heavy-tailed (sigma 0.01, 0.0075 and 0.005, the last thanks to its `clearance_lipschitz`
//!   rule), most of its runs stay light-tailed; at 0.0125 importance sampling is the better
//!   method (docs/MODEL.md section 9).
//!
//! - [`mesh`] ([`mfpt_mesh()`], `method = "mesh"`): Byl and Tedrake's mesh method, no sampling:
//!   the step-to-step chain discretised on a grid of the leading principal directions of the
//!   linearised stationary covariance, with far-tail fall masses, solved for its quasi-stationary
//!   leak; an independent, deterministic cross-check whose cost does not grow with the MFPT (its
//!   interval is a mesh-refinement error indicator, not a statistical one).
//!
//! Naming: in Rust "AMS" is [`ams`] and "importance sampling" is [`importance`] (`rare_is`); the
//! Python layer's `method="rare"` means importance sampling (`rare_is`), and its `"ams"` is
//! [`mfpt_ams()`].
//!
//! Layout: [`process`] (the [`StepProcess`] trait, [`Stream`], [`WalkerProcess`]), [`tilt`]
//! (the changes of measure), [`chains`] (synthetic test chains), [`entrance`] (the start
//! states of the excursions), [`fall_paths`] (the recorder of the heaviest falls),
//! [`threshold`] (the fall-threshold proposal), [`tail_bins`] and [`state_tilt`] (two more
//! importance-sampling proposals), [`path_template`] (a fall-path template over them), the
//! estimators ([`direct`](mod@direct),
//! [`renewal`](mod@renewal), [`ams`], [`subset`], [`importance`]) sharing this module's prologue (`EstimatorRun::start`: the sigma, start-state and count checks) and
//! epilogue (`EstimatorRun::finish`: the [`MfptResult`]); the terrain noise the processes draw
//! from is [`crate::terrain::TerrainNoise`].

pub mod ams;
pub mod chains;
pub mod direct;
pub mod entrance;
pub mod fall_paths;
pub mod importance;
pub mod kernel;
pub mod kick_cmc;
pub mod mesh;
pub mod path_template;
pub mod process;
pub mod renewal;
pub mod state_tilt;
pub mod stats;
pub mod subset;
pub mod tail_bins;
pub mod threshold;
pub mod tilt;

use std::collections::BTreeMap;
use std::time::Instant;

use serde::{Deserialize, Serialize};

use crate::error::{HeadstabError, Result};
use crate::events::FallReason;
use crate::section::NXI;

pub use ams::{mfpt_ams, AmsOptions};
pub use chains::{Ar1Process, GeometricProcess};
pub use direct::{direct, DirectOptions};
pub use entrance::{EntranceOptions, EntrancePool};
pub use fall_paths::FallPath;
pub use importance::{rare_is, rare_is_threshold, IsGrowth, IsOptions, IsProposal};
pub use kernel::{walker_kernel, Kernel};
pub use kick_cmc::{mfpt_kick, KickCmcOptions};
pub use mesh::{mfpt_mesh, MeshOptions};
pub use path_template::PathTemplate;
pub use process::{StepOutcome, StepProcess, Stream, WalkerProcess};
pub use renewal::{renewal, RenewalOptions};
pub use subset::{mfpt_subset, SubsetOptions};
pub use tail_bins::{SharedTailBins, TailBins};
pub use threshold::{fall_thresholds, FallThresholds, ThresholdProposal};
pub use tilt::{Kick, TailKick, Tilt, TiltedNormal};

/// One MFPT estimate (serializable; the same shape for every method).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct MfptResult {
    /// "direct", "renewal", "rare_ams" (AMS), "rare_is" (importance sampling) or "mesh".
    pub method: String,
    /// Estimated MFPT (walking steps); infinite when nothing fell.
    pub estimate: f64,
    /// 95 % confidence interval (lo, hi).
    pub ci95: (f64, f64),
    /// Episodes (direct), excursions (renewal, IS: pilot and final) or initial particles over all
    /// repetitions (AMS).
    pub episodes: u64,
    /// Falls observed (AMS: fallen particles in the final populations).
    pub falls: u64,
    /// Episodes or excursions stopped by the step cap.
    pub censored: u64,
    /// Walking steps actually simulated (all branches included).
    pub total_steps: u64,
    /// Wall-clock time (s).
    pub wall_time_s: f64,
    /// Run seed.
    pub seed: u64,
    /// Slope texture (rad).
    pub sigma: f64,
    /// Falls by [`FallReason::name`] (every reason listed, zeros included).
    pub fall_reasons: BTreeMap<String, u64>,
    /// Method-specific numbers (p_f, n_l, n_f, levels, ...), by name.
    pub diagnostics: BTreeMap<String, f64>,
    /// Where the kernel's covariance came from (renewal, AMS, IS), and other notes.
    pub notes: Vec<String>,
    /// Importance sampling with [`IsOptions::record_falls`]: the heaviest falls of the final
    /// sample, heaviest first ([`fall_paths`]); else empty.
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub fall_paths: Vec<FallPath>,
}

/// Relative half-width `(hi - lo) / (2 estimate)` of an interval `ci95` around `estimate`.
pub(crate) fn relative_half_width(estimate: f64, ci95: (f64, f64)) -> f64 {
    (ci95.1 - ci95.0) / (2.0 * estimate)
}

impl MfptResult {
    /// Relative half-width of the interval, (hi - lo) / (2 estimate).
    pub fn relative_ci(&self) -> f64 {
        relative_half_width(self.estimate, self.ci95)
    }

    /// Equal in everything but the wall times (`wall_time_s` and the diagnostics named
    /// `*_wall_s`): the determinism check.
    pub fn same_as(&self, other: &MfptResult) -> bool {
        let untimed = |r: &MfptResult| {
            let mut r = r.clone();
            r.wall_time_s = 0.0;
            r.diagnostics.retain(|k, _| !k.ends_with("_wall_s"));
            r
        };
        untimed(self) == untimed(other)
    }

    /// Whether `value` lies in the 95 % interval.
    pub fn covers(&self, value: f64) -> bool {
        self.ci95.0 <= value && value <= self.ci95.1
    }
}

/// Fall-reason table with every reason at zero.
pub(crate) fn empty_reasons() -> BTreeMap<String, u64> {
    FallReason::ALL
        .iter()
        .map(|r| (r.name().to_string(), 0))
        .collect()
}

pub(crate) fn check_count(name: &str, n: u64, min: u64) -> Result<()> {
    if n < min {
        return Err(HeadstabError::arg(
            name,
            format!("must be >= {min}, got {n}"),
        ));
    }
    Ok(())
}

pub(crate) fn check_xi(xi: &[f64]) -> Result<()> {
    if xi.iter().any(|v| !v.is_finite()) {
        return Err(HeadstabError::arg("xi_start", "start state must be finite"));
    }
    Ok(())
}

/// What an estimator simulated, for its [`MfptResult`].
#[derive(Debug, Clone)]
pub(crate) struct Tally {
    /// See [`MfptResult::episodes`].
    pub episodes: u64,
    /// See [`MfptResult::falls`].
    pub falls: u64,
    /// See [`MfptResult::censored`].
    pub censored: u64,
    /// See [`MfptResult::total_steps`].
    pub total_steps: u64,
    /// See [`MfptResult::fall_reasons`].
    pub fall_reasons: BTreeMap<String, u64>,
}

/// The shared prologue and epilogue of the estimators: [`EstimatorRun::start`] checks the
/// arguments every estimator takes and starts the clock, [`EstimatorRun::finish`] assembles the
/// result.
#[derive(Debug, Clone, Copy)]
pub(crate) struct EstimatorRun {
    t0: Option<Instant>,
    seed: u64,
    sigma: f64,
}

impl EstimatorRun {
    /// Check the process's texture, the start state `xi` and each `(name, value, minimum)`
    /// count, in that order; start the wall clock.
    pub(crate) fn start<P: StepProcess>(
        proto: &P,
        xi: &[f64; NXI],
        seed: u64,
        counts: &[(&str, u64, u64)],
    ) -> Result<Self> {
        crate::terrain::check_sigma(proto.sigma())?;
        check_xi(xi)?;
        for &(name, n, min) in counts {
            check_count(name, n, min)?;
        }
        Ok(EstimatorRun {
            t0: Some(Instant::now()),
            seed,
            sigma: proto.sigma(),
        })
    }

    /// A result assembled outside an estimator run (wall time 0).
    pub(crate) fn untimed(seed: u64, sigma: f64) -> Self {
        EstimatorRun {
            t0: None,
            seed,
            sigma,
        }
    }

    /// The result: `method`, the estimate and its 95 % interval, the tally, the diagnostics and
    /// notes; seed, sigma and wall time from the run.
    pub(crate) fn finish(
        self,
        method: &str,
        (estimate, ci95): (f64, (f64, f64)),
        tally: Tally,
        diagnostics: BTreeMap<String, f64>,
        notes: Vec<String>,
    ) -> MfptResult {
        MfptResult {
            method: method.into(),
            estimate,
            ci95,
            episodes: tally.episodes,
            falls: tally.falls,
            censored: tally.censored,
            total_steps: tally.total_steps,
            wall_time_s: self.t0.map_or(0.0, |t| t.elapsed().as_secs_f64()),
            seed: self.seed,
            sigma: self.sigma,
            fall_reasons: tally.fall_reasons,
            diagnostics,
            notes,
            fall_paths: Vec::new(),
        }
    }
}

/// The renewal-type MFPT `r n_l + n_f`, `r = (1 - p) / p`, from a per-excursion fall probability
/// `p` (standard error `se_p`, inflated by `t_factor` for a Student interval), the mean returning
/// excursion length `n_l` (s.e. `se_nl`) and the mean falling one `n_f` (s.e. `se_f`), with the
/// log-normal 95 % interval of the delta-method relative error (shared by AMS and importance
/// sampling). Returns `(estimate, ci95, r)`.
pub(crate) fn renewal_mfpt(
    (p, se_p, t_factor): (f64, f64, f64),
    (n_l, se_nl): (f64, f64),
    (n_f, se_f): (f64, f64),
) -> (f64, (f64, f64), f64) {
    let r = (1.0 - p) / p;
    let estimate = r * n_l + n_f;
    let rel_p = r * n_l * se_p / (p * (1.0 - p)) / estimate * t_factor;
    let rel_rest = ((r * se_nl).powi(2) + se_f * se_f).sqrt() / estimate;
    let rel = (rel_p * rel_p + rel_rest * rel_rest).sqrt();
    (estimate, stats::lognormal_ci95(estimate, rel, p > 0.0), r)
}

/// What independent rare-event runs (AMS, subset simulation) pool into one renewal estimate.
pub(crate) struct RunsPooled {
    /// Mean of the runs' `p_f` estimates and its standard error (their spread).
    pub p: f64,
    pub se_p: f64,
    /// Mean returning length of the runs' plain first excursions, and the mean fall length.
    pub n_l: f64,
    pub n_f: f64,
    /// `(1 - p) / p`.
    pub r: f64,
    pub estimate: f64,
    pub ci: (f64, f64),
    /// The falls counted in `n_f`, by reason.
    pub falls: u64,
    pub reasons: BTreeMap<String, u64>,
}

impl RunsPooled {
    /// The pooled numbers as diagnostics (`p_f`, its s.e. and relative s.e., `r`, `n_l`, `n_f`),
    /// with the kernel's threshold and the entrance pool's size, depth and mean distance.
    pub(crate) fn diagnostics(
        &self,
        kernel: &Kernel,
        pool: &EntrancePool,
    ) -> BTreeMap<String, f64> {
        BTreeMap::from([
            ("p_f".into(), self.p),
            ("p_f_se".into(), self.se_p),
            ("p_f_rel_se".into(), self.se_p / self.p),
            ("r".into(), self.r),
            ("n_l".into(), self.n_l),
            ("n_f".into(), self.n_f),
            ("d0".into(), kernel.d0),
            ("entrance_states".into(), pool.len() as f64),
            ("entrance_generations".into(), pool.generations as f64),
            ("entrance_mean_distance".into(), pool.mean_distance(kernel)),
        ])
    }

    /// The tally of `episodes` excursions a level (`censored` of them capped) and `steps`
    /// walking steps after the pool's.
    pub(crate) fn tally(
        self,
        episodes: u64,
        censored: u64,
        pool: &EntrancePool,
        steps: u64,
    ) -> Tally {
        Tally {
            episodes,
            falls: self.falls,
            censored,
            total_steps: pool.steps + steps,
            fall_reasons: self.reasons,
        }
    }
}

/// One run for [`pool_runs`]: its `p_f` estimate, its plain excursions that returned and their
/// steps, the steps of each fall of its last population, and those falls' reasons.
pub(crate) type RunPart<'a> = (f64, u64, u64, &'a [u64], &'a BTreeMap<String, u64>);

/// Pool independent runs (Student t with `runs - 1` d.o.f. for the interval of `p_f`). The
/// returning lengths' s.e. approximates their sd by their mean (a geometric length's).
pub(crate) fn pool_runs<'a>(runs: impl Iterator<Item = RunPart<'a>>) -> RunsPooled {
    let (mut ps, mut fallen) = (Vec::new(), Vec::new());
    let (mut returns, mut return_steps) = (0u64, 0u64);
    let mut all = empty_reasons();
    for (p, ret, ret_steps, falls, reasons) in runs {
        ps.push(p);
        returns += ret;
        return_steps += ret_steps;
        fallen.extend(falls.iter().map(|&s| s as f64));
        for (k, v) in reasons {
            *all.entry(k.clone()).or_default() += v;
        }
    }
    let (p, var_p) = stats::mean_var(&ps);
    let se_p = (var_p / ps.len() as f64).sqrt();
    let n_l = return_steps as f64 / returns.max(1) as f64;
    let (n_f, var_f) = stats::mean_var(&fallen);
    let n_f = if fallen.is_empty() { 0.0 } else { n_f };
    let se_f = if fallen.len() > 1 {
        (var_f / fallen.len() as f64).sqrt()
    } else {
        0.0
    };
    let se_nl = n_l / (returns.max(1) as f64).sqrt();
    let tq = stats::t975(ps.len() - 1);
    let (estimate, ci, r) = renewal_mfpt((p, se_p, tq / stats::Z975), (n_l, se_nl), (n_f, se_f));
    RunsPooled {
        p,
        se_p,
        n_l,
        n_f,
        r,
        estimate,
        ci,
        falls: fallen.len() as u64,
        reasons: all,
    }
}
