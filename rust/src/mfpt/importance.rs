//! Rare-event MFPT by importance sampling of the slopes: renewal + cross-entropy tilted
//! excursions.
//!
//! The per-excursion fall probability `p_f` (excursions of [`super::renewal`](mod@super::renewal)) is estimated under
//! a Gaussian change of measure of the standardised slope draws, `e ~ N(m, t^2)` instead of
//! `N(0, 1)` at every draw of the excursion (the first slope included), each excursion weighted
//! by its likelihood ratio `W`. The tilt `(m, t)` is chosen on pilot excursions (iteration `k`
//! on streams `(seed, TAG_CE, k, i)`), starting untilted: while fewer than `max(10, rho pilot)`
//! pilot excursions fall, the scale is inflated by 1.3 (sigma continuation); then
//! `ce_updates` cross-entropy updates set `(m, t)` to the likelihood-weighted mean and std of
//! the draws of the falling pilot excursions (the projection of the zero-variance density).
//! The final excursions (streams `(seed, TAG_IS, i)`) use that tilt: `p_hat = mean(W F)` is
//! unbiased whatever the tilt, with its standard error clustered on the start states. Every
//! excursion, pilot and final, starts from the kernel's entrance distribution
//! ([`super::entrance`]; excursion `i` from pool entry `i mod states`), not from `xi_l`. `n_l` comes from the untilted
//! first pilot iteration, `n_f = sum(W F L) / sum(W F)`. `MFPT = r n_l + n_f`; 95 % interval
//! log-normal, delta method. Falls from the limit cycle are sudden (a few steps, driven by a few
//! large slopes), which is the regime where a per-step tilt works; the relative error grows
//! slowly with `1 / p_f` instead of like it. [`IsProposal::TailBins`] fits the log-tail
//! histogram of [`super::tail_bins`] instead of the mixture, started with equal bin masses
//! after the untilted first pilot iteration (no inflation phase). [`IsProposal::StateTilt`]
//! runs the mixture's pilot, then `ce_updates` more iterations fitting the state tilt of
//! [`super::state_tilt`] (kick means linear in the pre-impact state) from the fitted mixture,
//! and draws the final excursions under it; with [`IsOptions::ladder`] it is fitted down a
//! ladder of textures first ([`SigmaLadder`]). With [`IsOptions::grow`] the final sample grows in
//! place until the interval is precise and [`reliable`] at two sizes a factor 2 apart: it
//! doubles on the next stream indices (in slices, within `max_wall_s`), the mixture or state
//! tilt refitted before each doubling on the falls drawn so far, and
//! `n_l`'s untilted sample doubles with it; `p_hat` pools every final excursion (adaptive
//! importance sampling: each term is unbiased given those before it). A grown run is
//! [`IsGrowth::replicates`] independent replicates (each its own pilot, refits and final
//! sample, on its own seed, all from the run's entrance pool), doubling together: `p_hat` pools them, and the run stops
//! only when they also agree (Cochran's heterogeneity test). The diagnostics report the
//! effective number of falls, the Pareto tail index of their weights
//! ([`super::stats::pareto_k`]) and the largest weight's share.

use std::collections::BTreeMap;
use std::sync::Arc;
use std::time::{Duration, Instant};

use rayon::prelude::*;
use serde::{Deserialize, Serialize};

use super::entrance::{entrance_note, EntranceOptions, EntrancePool};
use super::fall_paths::FallRecorder;
use super::path_template::PathTemplate;
use super::renewal::{excursion_from, Excursion, ExcursionEnd};
use super::state_tilt::{FitSample, StateTilt};
use super::stats::{chi2_quantile, clustered_se, mean_var, pareto_k};
use super::tail_bins::{SharedTailBins, TailBins};
use super::threshold::ThresholdProposal;
use super::{
    check_count, empty_reasons, relative_half_width, renewal_mfpt, EstimatorRun, Kernel, Kick,
    MfptResult, StepProcess, Stream, Tally, Tilt,
};
use crate::error::{HeadstabError, Result};
use crate::section::NXI;

const TAG_CE: u64 = 0x6365_6365;
const TAG_IS: u64 = 0x6973_6973;
const TAG_STATE: u64 = 0x7374_6174;
const TAG_REPLICATE: u64 = 0x7265_706C;
const TAG_LADDER: u64 = 0x6c61_6464;
const TAG_TEMPLATE: u64 = 0x7470_6c74;
/// Scale factor of the inflation phase.
const INFLATE: f64 = 1.3;
/// Smallest weight of the nominal component in the fitted mixture (likelihood ratio of a
/// nominal draw <= 1 / MIN_BASE).
pub(crate) const MIN_BASE: f64 = 0.9;
/// Most falls [`IsOptions::record_falls`] keeps (each holds its draws).
pub const MAX_RECORD_FALLS: u64 = 100_000;
/// Nominal weight of the equal-mass start of the tail-bin proposal.
const BINS_START_BASE: f64 = 0.95;
/// Fewest falls a cross-entropy fit (of the proposal or the fall-path template) is made on;
/// with fewer, the proposal (or the template) is kept as it was.
const MIN_FIT_FALLS: usize = 10;

/// Options of [`rare_is`].
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct IsOptions {
    /// Pilot excursions per cross-entropy iteration (>= 10).
    pub pilot: u64,
    /// Maximum cross-entropy iterations (>= 1).
    pub ce_iters: u64,
    /// Elite fraction rho in (0, 1): the inflation phase ends when `max(10, rho pilot)` falls.
    pub elite: f64,
    /// Cross-entropy updates on falls before the final run (>= 1).
    pub ce_updates: u64,
    /// Final (estimation) excursions (>= 2).
    pub excursions: u64,
    /// Step cap per excursion (>= 1).
    pub max_excursion_steps: u64,
    /// Run seed.
    pub seed: u64,
    /// A return needs a previous exit from the kernel (see [`super::renewal`](mod@super::renewal)).
    pub require_exit: bool,
    /// Start states of the excursions (pilot and final): the kernel's entrance distribution
    /// ([`super::entrance`]).
    pub entrance: EntranceOptions,
    /// The family the cross-entropy pilot fits (module docs).
    #[serde(default)]
    pub proposal: IsProposal,
    /// Grow the final sample in place until the estimate is precise and reliable ([`IsGrowth`]);
    /// `None`: exactly `excursions` final excursions.
    #[serde(default)]
    pub grow: Option<IsGrowth>,
    /// Fit the state tilt down a ladder of textures ([`SigmaLadder`]; needs
    /// [`IsProposal::StateTilt`]); `None`: at the run's texture only.
    #[serde(default)]
    pub ladder: Option<SigmaLadder>,
    /// Keep this many of the final sample's heaviest falls, draw by draw, in
    /// [`MfptResult::fall_paths`] ([`super::fall_paths`]; 0: none). Recording changes no
    /// result.
    #[serde(default)]
    pub record_falls: u64,
    /// Add a fall-path template over the fitted proposal ([`super::path_template`]): fitted
    /// by `ce_updates` more cross-entropy iterations after the pilot, refitted with it.
    #[serde(default)]
    pub path_template: bool,
}

/// A ladder of textures for the state tilt's cross-entropy pilot: the mixture and the state
/// tilt are fitted at `top`, where falls are common enough for cross-entropy to find their
/// paths, then carried down rung by rung ([`StateTilt::transported`]: the same slopes in
/// radians from the same states), `ce_updates` iterations refitting at each rung and at the
/// run's texture. Consecutive rungs are at most `ratio` apart, evenly spaced in `ln sigma`.
/// Each rung runs on the run's process at its texture ([`StepProcess::at_sigma`]), its kernel
/// the run's rescaled ([`Kernel::rescaled`]) and its own entrance pool. Only the fit moves:
/// `n_l`, the final sample and every refit are at the run's texture, so the estimate is
/// unbiased whatever the rungs give.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct SigmaLadder {
    /// Texture of the top rung (rad; above the run's).
    pub top: f64,
    /// Largest ratio of consecutive rungs (> 1).
    pub ratio: f64,
}

impl SigmaLadder {
    /// The rungs' textures above `sigma`, from `top` down (the run's own excluded).
    pub fn rungs(&self, sigma: f64) -> Result<Vec<f64>> {
        if !(self.ratio.is_finite() && self.ratio > 1.0) {
            return Err(HeadstabError::arg(
                "ladder_ratio",
                format!("must be finite and > 1, got {}", self.ratio),
            ));
        }
        if !(self.top.is_finite() && self.top > sigma && sigma > 0.0) {
            return Err(HeadstabError::arg(
                "ladder_top",
                format!(
                    "must be finite and above the texture {sigma}, got {}",
                    self.top
                ),
            ));
        }
        let span = (self.top / sigma).ln();
        let n = (span / self.ratio.ln() - 1e-9).ceil().max(1.0) as usize;
        Ok((0..n)
            .map(|j| sigma * (span * (n - j) as f64 / n as f64).exp())
            .collect())
    }
}

/// The largest ratio of a [`SigmaLadder`]'s consecutive rungs when none is named.
pub const DEFAULT_LADDER_RATIO: f64 = 1.25;

/// One rung of a [`SigmaLadder`]: the run's process at the rung's texture (untilted), its
/// kernel and its entrance pool (shared by the replicates).
struct Rung<P> {
    proc_: P,
    kernel: Kernel,
    pool: EntrancePool,
}

/// Growth of the final sample in place: after the first `excursions` final excursions, until the
/// estimate's relative half-width is within `rel_ci` and its weights' diagnostics are
/// [`reliable`] (pooled, and in every replicate) both at its size and at half of it, the final
/// sample doubles (new excursions on the next stream indices `(seed, TAG_IS, i)`, so a grown run equals
/// a fixed run of the same size up to the proposal); before each doubling the proposal (mixture
/// or state tilt) is refitted by cross-entropy on the falls drawn so far (pilot and final, the
/// latest [`MAX_FIT_FALLS`]). `p_hat` pools every final excursion, each weighted by the
/// likelihood ratio of the proposal it was drawn under: each term is unbiased given the
/// excursions before it (adaptive importance sampling), so the pool is too.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct IsGrowth {
    /// Target relative half-width of the 95 % interval (> 0).
    pub rel_ci: f64,
    /// Wall-clock budget of the whole estimate (s, > 0), counted from its start: the
    /// cross-entropy pilots stop at [`PILOT_BUDGET_SHARE`] of it, and a doubling is drawn in
    /// [`GROWTH_SLICES`] slices, none started that would end past it (the cut doubling's
    /// excursions are kept). The entrance pool, the first pilot iteration and the first
    /// `excursions` final excursions are always drawn whole; beyond those a run overruns only
    /// where a slice costs more than the one before it.
    pub max_wall_s: f64,
    /// Most doublings.
    pub max_doublings: u64,
    /// Independent replicates (>= 1; [`DEFAULT_REPLICATES`] from Python): each runs its own
    /// pilot, refits and final sample on its own seed (replicate 0 on the run's seed), all from
    /// the run's entrance pool, doubling together; `p_f` pools them, and the run stops only when
    /// they agree (Cochran's heterogeneity of their `ln p_f` below its 95 % chi-square critical
    /// value) and every one's weights look light at two sizes. A proposal whose fit settled
    /// where it seldom samples a fall path reads high, with light-looking weights: no weight
    /// diagnostic sees it, but a replicate fitted apart can.
    #[serde(default = "default_replicates")]
    pub replicates: u64,
}

/// The replicates of a grown importance-sampling run ([`IsGrowth::replicates`]) when none are
/// named.
pub const DEFAULT_REPLICATES: u64 = 2;

/// Options serialized before replicates existed ran one.
fn default_replicates() -> u64 {
    1
}

/// Importance-sampling estimates with fewer effective falls than this are not [`reliable`].
/// Measured on Model B: the calibrated runs (sigma 0.02 and 0.0175, 40 seeds, 38 of their
/// intervals covering direct Monte Carlo) had 161 to 847 effective falls; at sigma 0.01 two
/// unbiased proposals read 6.6e8 and 2.9e9 with 51 and 39 (earlier runs 1.1e8 to 3.0e8 with 6
/// to 77): there the weights are heavy-tailed and the intervals narrower than the spread.
pub const MIN_ESS: f64 = 100.0;
/// Importance-sampling estimates whose fall weights have a Pareto tail index
/// (`diagnostics["pareto_k"]`, Vehtari et al.'s PSIS diagnostic, [`super::stats::pareto_k`]) at
/// or above this are not [`reliable`]: above 0.5 the weights have no finite variance and the
/// interval's standard error understates the spread; 0.7 is PSIS's threshold of practical
/// convergence. Measured on Model B (`benchmarks/rare_seeds.py`, five seeds each): sigma 0.02
/// read 0.37-0.56 (all five intervals overlapping, and 38 of 40 calibration intervals covering
/// direct Monte Carlo); sigma 0.0125 read 0.51-0.75; sigma 0.01 read 0.61-0.94, where two seeds'
/// intervals were disjoint although both had ESS above [`MIN_ESS`]: both read k >= 0.8.
pub const MAX_PARETO_K: f64 = 0.7;
/// Share of a grown run's [`IsGrowth::max_wall_s`] its cross-entropy pilots may take, all
/// replicates together (replicate `r` of `R` ends its pilot by `(r + 1) / R` of it, counted from
/// the start of the run): a pilot iteration expected to end past that is not started, and the
/// replicate draws its final sample under the proposal fitted so far (diagnostic
/// `pilots_cut`). The rest of the budget is the final sample's. Where falls are rarest (Model B
/// at sigma 0.005, two replicates) the pilots took 29 s of a 120 s budget; the final sample's
/// doublings took the rest, and more.
pub const PILOT_BUDGET_SHARE: f64 = 0.5;
/// Slices of a doubling of [`IsGrowth`]'s final sample: none starts when, at the last slice's
/// cost per excursion, it would end past the run's budget (`max_wall_s`), and the doubling's
/// first is budgeted with the refit before it; a cut doubling's excursions are kept.
pub const GROWTH_SLICES: u64 = 8;
/// Falls kept for the refits of [`IsGrowth`] (the latest; about 70 MB of draws and states).
pub const MAX_FIT_FALLS: usize = 20_000;

/// Whether an importance-sampling estimate's weight diagnostics (`ess_falls`, `pareto_k`) let
/// its interval be trusted: at least [`MIN_ESS`] effective falls and a Pareto tail index below
/// [`MAX_PARETO_K`] (NaN, too few falls to fit, is not).
pub fn reliable(ess_falls: f64, pareto_k: f64) -> bool {
    ess_falls >= MIN_ESS && pareto_k < MAX_PARETO_K
}

impl IsGrowth {
    fn check(&self) -> Result<()> {
        if self.rel_ci.is_nan() || self.rel_ci <= 0.0 {
            return Err(HeadstabError::arg(
                "rel_ci",
                format!("must be > 0, got {}", self.rel_ci),
            ));
        }
        if self.max_wall_s.is_nan() || self.max_wall_s <= 0.0 {
            return Err(HeadstabError::arg(
                "max_wall_s",
                format!("must be > 0, got {}", self.max_wall_s),
            ));
        }
        check_count("replicates", self.replicates, 1)
    }
}

/// The change of measure importance sampling fits on its pilot excursions.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum IsProposal {
    /// The defensive Gaussian mixture ([`Tilt`]), started by scale inflation.
    #[default]
    Mixture,
    /// The log-tail histogram ([`super::tail_bins`]), started with equal bin masses (measured:
    /// not better than the mixture below sigma 0.015, so not the default).
    TailBins,
    /// The mixture, then the state tilt ([`super::state_tilt`]: kick means linear in the
    /// pre-impact state, near and far regimes) fitted by `ce_updates` more cross-entropy
    /// iterations from it. Needs a process that shows the proposal its states
    /// ([`StepProcess::set_state_tilt`]).
    StateTilt,
}

impl IsProposal {
    /// The proposal called `name` (`"mixture"` or `"tail_bins"`).
    pub fn parse(name: &str) -> Result<IsProposal> {
        match name {
            "tail_bins" => Ok(IsProposal::TailBins),
            "mixture" => Ok(IsProposal::Mixture),
            "state_tilt" => Ok(IsProposal::StateTilt),
            other => Err(HeadstabError::arg(
                "proposal",
                format!("'mixture', 'tail_bins' or 'state_tilt' expected, got {other:?}"),
            )),
        }
    }
}

impl Default for IsOptions {
    fn default() -> Self {
        IsOptions {
            pilot: 1000,
            ce_iters: 20,
            elite: 0.05,
            ce_updates: 2,
            excursions: 10_000,
            max_excursion_steps: 100_000,
            seed: 0,
            require_exit: true,
            entrance: EntranceOptions::default(),
            proposal: IsProposal::default(),
            grow: None,
            ladder: None,
            record_falls: 0,
            path_template: false,
        }
    }
}

#[derive(Debug, Clone)]
struct WeightedExcursion {
    ex: Excursion,
    log_w: f64,
    draws: Vec<f64>,
    /// Their log likelihood ratios (kept with the draws).
    log_ratios: Vec<f64>,
    /// The pre-impact states of the draws (under a state tilt; else empty).
    states: Vec<[f64; NXI]>,
}

fn weighted_excursion<P: StepProcess>(
    proto: &P,
    start: &[f64; NXI],
    kernel: &Kernel,
    stream: Stream,
    opts: &IsOptions,
    keep_draws: bool,
) -> Result<WeightedExcursion> {
    let mut p = proto.clone();
    let ex = excursion_from(
        &mut p,
        start,
        kernel,
        stream,
        opts.require_exit,
        opts.max_excursion_steps,
    )?;
    // the falls' draws feed the fits (the pilots', and the final ones' when growing); every
    // other excursion needs only its weight and length
    let keep_draws = keep_draws && matches!(ex.end, ExcursionEnd::Fall(_));
    Ok(WeightedExcursion {
        ex,
        log_w: p.log_weight(),
        draws: if keep_draws {
            p.noise_draws().to_vec()
        } else {
            Vec::new()
        },
        log_ratios: if keep_draws {
            p.noise_log_ratios().to_vec()
        } else {
            Vec::new()
        },
        states: if keep_draws {
            p.draw_states().to_vec()
        } else {
            Vec::new()
        },
    })
}

fn batch<P: StepProcess>(
    proto: &P,
    pool: &EntrancePool,
    kernel: &Kernel,
    opts: &IsOptions,
    n: u64,
    keep_draws: bool,
    path: impl Fn(u64) -> Vec<u64> + Sync,
) -> Result<Vec<WeightedExcursion>> {
    batch_range(proto, pool, kernel, opts, 0, n, keep_draws, path)
}

/// Excursions `from..from + n` (excursion `i` on stream `path(i)`, from pool entry `i`).
#[allow(clippy::too_many_arguments)]
fn batch_range<P: StepProcess>(
    proto: &P,
    pool: &EntrancePool,
    kernel: &Kernel,
    opts: &IsOptions,
    from: u64,
    n: u64,
    keep_draws: bool,
    path: impl Fn(u64) -> Vec<u64> + Sync,
) -> Result<Vec<WeightedExcursion>> {
    (from..from + n)
        .into_par_iter()
        .map(|i| {
            weighted_excursion(
                proto,
                pool.start(i),
                kernel,
                Stream::derive(opts.seed, &path(i)),
                opts,
                keep_draws,
            )
        })
        .collect()
}

/// The falling excursions (with their draws and states) kept for refits: the latest
/// [`MAX_FIT_FALLS`].
#[derive(Default)]
struct FitPool {
    falls: Vec<WeightedExcursion>,
}

impl FitPool {
    fn keep(&mut self, batch: Vec<WeightedExcursion>) {
        self.falls.extend(batch.into_iter().filter(is_fall));
        let extra = self.falls.len().saturating_sub(MAX_FIT_FALLS);
        self.falls.drain(..extra);
    }
}

/// The untilted excursions `n_l` is measured on: their number and the lengths of the returns.
#[derive(Default)]
struct Returns {
    n: u64,
    lengths: Vec<f64>,
}

impl Returns {
    fn add(&mut self, batch: &[WeightedExcursion]) {
        self.n += batch.len() as u64;
        self.lengths.extend(
            batch
                .iter()
                .filter(|w| w.ex.end == ExcursionEnd::Return)
                .map(|w| w.ex.steps as f64),
        );
    }
}

/// The final excursions' tally: every excursion's weighted fall indicator `W F`.
#[derive(Default)]
struct FinalSample {
    wf: Vec<f64>,
    /// `sum W F` and `sum W F L`.
    swf: f64,
    swfl: f64,
    falls: u64,
    reasons: BTreeMap<String, u64>,
}

impl FinalSample {
    fn new() -> Self {
        FinalSample {
            reasons: empty_reasons(),
            ..FinalSample::default()
        }
    }

    fn n(&self) -> u64 {
        self.wf.len() as u64
    }

    fn add(&mut self, batch: &[WeightedExcursion], total_steps: &mut u64, censored: &mut u64) {
        count(batch, total_steps, censored);
        for w in batch {
            let f = if let ExcursionEnd::Fall(fl) = w.ex.end {
                self.falls += 1;
                *self
                    .reasons
                    .entry(fl.reason.name().to_string())
                    .or_default() += 1;
                w.log_w.exp()
            } else {
                0.0
            };
            self.swf += f;
            self.swfl += f * w.ex.steps as f64;
            self.wf.push(f);
        }
    }

    /// `(p_f, its clustered standard error, n_f, effective falls, Pareto k)`.
    fn stats(&self, pool: &EntrancePool) -> (f64, f64, f64, f64, f64) {
        let (p, _) = mean_var(&self.wf);
        let se_p = clustered_se(&self.wf, pool.clusters(self.wf.len()));
        let (n_f, ess) = if self.swf > 0.0 {
            let s2 = self.wf.iter().map(|x| x * x).sum::<f64>();
            (self.swfl / self.swf, self.swf * self.swf / s2)
        } else {
            (0.0, 0.0)
        };
        (p, se_p, n_f, ess, pareto_k(&self.wf))
    }
}

/// The falls' `(weight, states, draws)` for [`StateTilt::fit`].
fn state_samples<'a>(falls: &[&'a WeightedExcursion], wts: &[f64]) -> Vec<FitSample<'a>> {
    wts.iter()
        .zip(falls)
        .map(|(&w, ex)| (w, ex.states.as_slice(), ex.draws.as_slice()))
        .collect()
}

/// Cross-entropy fit (weighted EM) of a defensive mixture `base N(0,1) + kick+ + kick-` to the
/// draws of the falling excursions, weighted by their likelihood ratios.
fn fit_mixture(elite: &[&WeightedExcursion], wts: &[f64], start: Option<Tilt>) -> Tilt {
    let mean_n = elite.iter().map(|w| w.draws.len() as f64).sum::<f64>() / elite.len() as f64;
    let mut t = start.unwrap_or_else(|| {
        let a = (1.0 / mean_n.max(1.0)).min(0.5);
        Tilt {
            base: 1.0 - a,
            kicks: [
                Kick {
                    weight: a / 2.0,
                    mean: 3.0,
                    scale: 1.0,
                },
                Kick {
                    weight: a / 2.0,
                    mean: -3.0,
                    scale: 1.0,
                },
            ],
        }
    });
    for _ in 0..50 {
        let mut acc = [[0.0f64; 3]; 3]; // per component: sum r, sum r e, sum r e^2
        let mut total = 0.0;
        for (w, ex) in wts.iter().zip(elite) {
            for &e in &ex.draws {
                let mut l = [f64::NEG_INFINITY; 3];
                if t.base > 0.0 {
                    l[0] = t.base.ln() - 0.5 * e * e;
                }
                for c in 0..2 {
                    let k = t.kicks[c];
                    if k.weight > 0.0 {
                        let u = (e - k.mean) / k.scale;
                        l[c + 1] = k.weight.ln() - 0.5 * u * u - k.scale.ln();
                    }
                }
                let m = l.iter().cloned().fold(f64::NEG_INFINITY, f64::max);
                let z: f64 = l.iter().map(|x| (x - m).exp()).sum();
                for c in 0..3 {
                    let r = w * (l[c] - m).exp() / z;
                    acc[c][0] += r;
                    acc[c][1] += r * e;
                    acc[c][2] += r * e * e;
                }
                total += w;
            }
        }
        if total <= 0.0 {
            break;
        }
        let mut next = t;
        next.base = (acc[0][0] / total).clamp(MIN_BASE, 0.999);
        let rest = 1.0 - next.base;
        let kick_mass = acc[1][0] + acc[2][0];
        for c in 0..2 {
            let r = acc[c + 1][0];
            if r > 1e-300 {
                let m = acc[c + 1][1] / r;
                next.kicks[c] = Kick {
                    weight: rest * r / kick_mass,
                    mean: m,
                    scale: (acc[c + 1][2] / r - m * m).max(0.09).sqrt(),
                };
            } else {
                next.kicks[c].weight = 0.0;
            }
        }
        let wsum = next.base + next.kicks[0].weight + next.kicks[1].weight;
        next.kicks[0].weight += 1.0 - wsum;
        next.kicks[0].weight = next.kicks[0].weight.max(0.0);
        t = next;
    }
    t
}

fn is_fall(w: &WeightedExcursion) -> bool {
    matches!(w.ex.end, ExcursionEnd::Fall(_))
}

/// The falling excursions of a pilot and their likelihood ratios relative to the largest (the
/// cross-entropy elite and weights).
fn elite(pilot: &[WeightedExcursion]) -> (Vec<&WeightedExcursion>, Vec<f64>) {
    let falls: Vec<&WeightedExcursion> = pilot.iter().filter(|w| is_fall(w)).collect();
    let lw_max = falls
        .iter()
        .map(|w| w.log_w)
        .fold(f64::NEG_INFINITY, f64::max);
    let wts = falls.iter().map(|w| (w.log_w - lw_max).exp()).collect();
    (falls, wts)
}

/// The fall-path template fitted by cross-entropy on the falls among `excursions`
/// ([`PathTemplate::fit`]; `None` with fewer than [`MIN_FIT_FALLS`] falls or none with a kick).
fn fit_template(excursions: &[WeightedExcursion]) -> Option<PathTemplate> {
    let (falls, wts) = elite(excursions);
    if falls.len() < MIN_FIT_FALLS {
        return None;
    }
    let samples: Vec<(f64, &[f64])> = wts
        .iter()
        .zip(&falls)
        .map(|(&w, ex)| (w, ex.draws.as_slice()))
        .collect();
    PathTemplate::fit(&samples)
}

/// Add a batch's steps and censored excursions to the run's tally.
fn count(batch: &[WeightedExcursion], total_steps: &mut u64, censored: &mut u64) {
    for w in batch {
        *total_steps += w.ex.steps;
        *censored += (w.ex.end == ExcursionEnd::Censored) as u64;
    }
}

/// Rare-event MFPT estimate by cross-entropy importance sampling (module docs). `proto` must
/// support [`StepProcess::set_tilt`] (every process with a [`StepProcess::noise`] does).
pub fn rare_is<P: StepProcess>(
    proto: &P,
    xi_l: &[f64; NXI],
    kernel: &Kernel,
    opts: &IsOptions,
) -> Result<MfptResult> {
    is_estimate(proto, xi_l, kernel, opts, None)
}

/// Rare-event MFPT estimate by importance sampling under the state-dependent threshold proposal
/// ([`super::threshold`]) instead of the cross-entropy mixture: the first pilot iteration
/// (untilted, for `n_l`) runs as in [`rare_is`], then the final excursions draw every slope
/// under `proposal`. `proto` must support [`StepProcess::set_threshold_proposal`].
pub fn rare_is_threshold<P: StepProcess>(
    proto: &P,
    xi_l: &[f64; NXI],
    kernel: &Kernel,
    opts: &IsOptions,
    proposal: Arc<ThresholdProposal>,
) -> Result<MfptResult> {
    is_estimate(proto, xi_l, kernel, opts, Some(proposal))
}

/// One independent replicate of the estimate (seed `opts.seed`) on the run's entrance pool:
/// its cross-entropy pilot and fitted proposal, its final sample and the untilted sample of
/// `n_l`.
struct Replicate<P: StepProcess> {
    opts: IsOptions,
    pool: EntrancePool,
    proc_: P,
    tilt: Tilt,
    state_tilt: Option<Arc<StateTilt>>,
    bins: Option<SharedTailBins>,
    /// The fall-path template over the proposal ([`IsOptions::path_template`]).
    template: Option<Arc<PathTemplate>>,
    /// The falls the growth's refits fit on (the cross-entropy pilots', then the final ones).
    fit_pool: FitPool,
    /// The untilted first pilot iteration's returns (`n_l`), grown with the final sample.
    returns: Returns,
    fin: FinalSample,
    /// The pilot's iterations, steps and budget, and the final sample's steps.
    tally: PilotTally,
    refit_failures: u64,
    /// The final sample's heaviest falls ([`IsOptions::record_falls`]).
    recorder: FallRecorder,
}

/// What a replicate's pilot iterations ran: their number, steps and censored excursions (the
/// final sample's steps and censored excursions join them), the last one's wall time and fall
/// fraction, and whether the pilot stopped at its budget.
#[derive(Debug, Clone, Copy, Default)]
struct PilotTally {
    ce_done: u64,
    total_steps: u64,
    censored: u64,
    last_iteration: Duration,
    last_fall_frac: f64,
    pilot_cut: bool,
}

impl PilotTally {
    /// Run one pilot iteration (`run`) and count it.
    fn iteration(
        &mut self,
        run: impl FnOnce() -> Result<Vec<WeightedExcursion>>,
    ) -> Result<Vec<WeightedExcursion>> {
        let t = Instant::now();
        let pilot = run()?;
        self.last_iteration = t.elapsed();
        self.ce_done += 1;
        count(&pilot, &mut self.total_steps, &mut self.censored);
        let falls = pilot.iter().filter(|w| is_fall(w)).count();
        self.last_fall_frac = falls as f64 / pilot.len().max(1) as f64;
        Ok(pilot)
    }

    /// Add the iterations of another pilot (a ladder's rung) run after these.
    fn absorb(&mut self, other: &PilotTally) {
        self.ce_done += other.ce_done;
        self.total_steps += other.total_steps;
        self.censored += other.censored;
        self.last_iteration = other.last_iteration;
        self.last_fall_frac = other.last_fall_frac;
        self.pilot_cut |= other.pilot_cut;
    }
}

/// `ce_updates` cross-entropy iterations of the state tilt from `st` on `proc_` (its state
/// tilt set to each fit), none started that would end past `deadline` (`pilot_cut`); the
/// iterations' falls join `fit_pool`. An iteration with fewer than [`MIN_FIT_FALLS`] falls keeps
/// the proposal.
#[allow(clippy::too_many_arguments)]
fn state_tilt_updates<P: StepProcess>(
    proc_: &mut P,
    pool: &EntrancePool,
    kernel: &Kernel,
    opts: &IsOptions,
    mut st: Arc<StateTilt>,
    deadline: Option<Instant>,
    tally: &mut PilotTally,
    fit_pool: &mut FitPool,
) -> Result<Arc<StateTilt>> {
    proc_.set_state_tilt(Some(st.clone()))?;
    for u in 0..opts.ce_updates {
        if would_end_past(deadline, tally.last_iteration) {
            tally.pilot_cut = true;
            break;
        }
        let pilot = tally.iteration(|| {
            batch(proc_, pool, kernel, opts, opts.pilot, true, |i| {
                vec![TAG_STATE, u, i]
            })
        })?;
        let (falls, wts) = elite(&pilot);
        if falls.len() >= MIN_FIT_FALLS {
            st = Arc::new(st.fit(&state_samples(&falls, &wts))?);
            proc_.set_state_tilt(Some(st.clone()))?;
        } // else too few falls to fit: another pilot under the same proposal
        fit_pool.keep(pilot);
    }
    Ok(st)
}

/// The seed of a ladder rung's pilots (rung `j` from the top) in a replicate seeded `seed`.
fn rung_seed(seed: u64, j: usize) -> u64 {
    Stream::derive(seed, &[TAG_LADDER, j as u64]).seed
}

impl<P: StepProcess> Replicate<P> {
    /// The cross-entropy pilot of the replicate seeded `opts.seed`, its excursions started
    /// from `pool`.
    ///
    /// With a `deadline` (a grown run's share of its budget, [`PILOT_BUDGET_SHARE`]), no
    /// iteration after the first starts when it would end past it (it is expected to cost what
    /// the one before did): the pilot stops with the proposal it has (`pilot_cut`).
    fn pilot(
        proto: &P,
        pool: EntrancePool,
        kernel: &Kernel,
        opts: IsOptions,
        proposal: Option<&Arc<ThresholdProposal>>,
        deadline: Option<Instant>,
        ladder: &[Rung<P>],
    ) -> Result<Self> {
        if !ladder.is_empty() && proposal.is_none() && opts.proposal == IsProposal::StateTilt {
            return Self::ladder_pilot(proto, pool, kernel, opts, deadline, ladder);
        }
        let opts = &opts;
        let mut tally = PilotTally::default();
        let mut tilt = Tilt::IDENTITY;
        let mut proc_ = proto.clone();
        proc_.set_tilt(tilt)?;
        let mut returns = Returns::default();
        let mut ce_phase = 0u64;
        let mut inflation = 1.0f64;
        let mut bins: Option<SharedTailBins> = None;
        let mut fit_pool = FitPool::default();
        for k in 0..opts.ce_iters {
            if k > 0 && would_end_past(deadline, tally.last_iteration) {
                tally.pilot_cut = true;
                break;
            }
            let pilot = tally.iteration(|| {
                batch(&proc_, &pool, kernel, opts, opts.pilot, true, |i| {
                    vec![TAG_CE, k, i]
                })
            })?;
            if k == 0 {
                returns.add(&pilot);
            }
            let falls = pilot.iter().filter(|w| is_fall(w)).count();
            if proposal.is_some() {
                break;
            }
            if opts.proposal == IsProposal::TailBins {
                if k == 0 {
                    // the untilted first iteration gave n_l; start with equal bin masses
                    let b = Arc::new(TailBins::uniform_for_sigma(proto.sigma(), BINS_START_BASE)?);
                    proc_.set_tail_bins(Some(b.clone()))?;
                    bins = Some(b);
                    continue;
                }
                if falls < MIN_FIT_FALLS {
                    continue; // too few falls to fit: another pilot under the same proposal
                }
                let (falls, wts) = elite(&pilot);
                let samples: Vec<(f64, &[f64])> = wts
                    .iter()
                    .zip(&falls)
                    .map(|(&w, ex)| (w, ex.draws.as_slice()))
                    .collect();
                let b = Arc::new(
                    bins.as_deref()
                        .expect("set at k = 0")
                        .fit(&samples, MIN_BASE),
                );
                proc_.set_tail_bins(Some(b.clone()))?;
                bins = Some(b);
                ce_phase += 1;
                if ce_phase >= opts.ce_updates {
                    break;
                }
                continue;
            }
            let min_falls = ((opts.elite * opts.pilot as f64) as usize).max(10);
            if falls < min_falls {
                // Inflation phase: widen the slope draws (sigma continuation) until falls are
                // common.
                inflation *= INFLATE;
                tilt = Tilt::gaussian(0.0, inflation);
                proc_.set_tilt(tilt)?;
                continue;
            }
            // Cross-entropy phase: the elite are the falls; fit the defensive mixture by EM.
            let (falls, wts) = elite(&pilot);
            tilt = fit_mixture(&falls, &wts, if ce_phase == 0 { None } else { Some(tilt) });
            proc_.set_tilt(tilt)?;
            fit_pool.keep(pilot);
            ce_phase += 1;
            if ce_phase >= opts.ce_updates {
                break;
            }
        }
        let mut state_tilt: Option<Arc<StateTilt>> = None;
        if proposal.is_none() && opts.proposal == IsProposal::StateTilt {
            // from the fitted mixture, `ce_updates` cross-entropy updates of the state tilt
            let st = Arc::new(StateTilt::from_tilt(&tilt, kernel)?);
            fit_pool = FitPool::default(); // the mixture's draws carry no states
            state_tilt = Some(state_tilt_updates(
                &mut proc_,
                &pool,
                kernel,
                opts,
                st,
                deadline,
                &mut tally,
                &mut fit_pool,
            )?);
        }
        if let Some(p) = proposal {
            proc_ = proto.clone();
            proc_.set_threshold_proposal(Some(p.clone()))?;
        }
        Replicate {
            opts: *opts,
            pool,
            proc_,
            tilt,
            state_tilt,
            bins,
            template: None,
            fit_pool,
            returns,
            fin: FinalSample::new(),
            tally,
            refit_failures: 0,
            recorder: FallRecorder::default(),
        }
        .with_template(kernel, deadline)
    }

    /// The pilot down a [`SigmaLadder`] (`ladder`, its rungs from the top down): `n_l`'s
    /// untilted first iteration at the run's texture, the mixture's and the state tilt's pilot
    /// at the top rung (on the rung's own seed), then at each lower rung and at the run's
    /// texture the state tilt carried down ([`StateTilt::transported`]) and refitted by
    /// `ce_updates` iterations. Only the falls drawn at the run's texture stay for the
    /// growth's refits.
    fn ladder_pilot(
        proto: &P,
        pool: EntrancePool,
        kernel: &Kernel,
        opts: IsOptions,
        deadline: Option<Instant>,
        ladder: &[Rung<P>],
    ) -> Result<Self> {
        let mut tally = PilotTally::default();
        let mut proc_ = proto.clone();
        proc_.set_tilt(Tilt::IDENTITY)?;
        let first = tally.iteration(|| {
            batch(&proc_, &pool, kernel, &opts, opts.pilot, false, |i| {
                vec![TAG_CE, 0, i]
            })
        })?;
        let mut returns = Returns::default();
        returns.add(&first);
        let rung_opts = |j: usize| IsOptions {
            seed: rung_seed(opts.seed, j),
            ladder: None,
            path_template: false,
            ..opts
        };
        let top = &ladder[0];
        let fitted = Self::pilot(
            &top.proc_,
            top.pool.clone(),
            &top.kernel,
            rung_opts(0),
            None,
            deadline,
            &[],
        )?;
        tally.absorb(&fitted.tally);
        let mut st = fitted.state_tilt.clone().ok_or_else(|| {
            HeadstabError::arg("ladder", "the top rung's pilot fitted no state tilt")
        })?;
        let mut from = top.proc_.sigma();
        for (j, rung) in ladder.iter().enumerate().skip(1) {
            let mut p = rung.proc_.clone();
            st = Arc::new(st.transported(from / rung.proc_.sigma())?);
            st = state_tilt_updates(
                &mut p,
                &rung.pool,
                &rung.kernel,
                &rung_opts(j),
                st,
                deadline,
                &mut tally,
                &mut FitPool::default(),
            )?;
            from = rung.proc_.sigma();
        }
        let sigma = proto.sigma();
        st = Arc::new(st.transported(from / sigma)?);
        let mut fit_pool = FitPool::default();
        let st = state_tilt_updates(
            &mut proc_,
            &pool,
            kernel,
            &opts,
            st,
            deadline,
            &mut tally,
            &mut fit_pool,
        )?;
        Replicate {
            opts,
            pool,
            proc_,
            // the mixture is neither drawn under nor refitted once a state tilt is fitted
            tilt: fitted.tilt,
            state_tilt: Some(st),
            bins: None,
            template: None,
            fit_pool,
            returns,
            fin: FinalSample::new(),
            tally,
            refit_failures: 0,
            recorder: FallRecorder::default(),
        }
        .with_template(kernel, deadline)
    }

    /// With [`IsOptions::path_template`]: the template fitted on the pilot's falls, then
    /// `ce_updates` cross-entropy iterations of it over the fitted proposal (none started that
    /// would end past `deadline`); their falls join the fit pool. Without a fall to fit on, no
    /// template.
    fn with_template(mut self, kernel: &Kernel, deadline: Option<Instant>) -> Result<Self> {
        if !self.opts.path_template {
            return Ok(self);
        }
        let Some(first) = fit_template(&self.fit_pool.falls) else {
            return Ok(self);
        };
        let mut tpl = Arc::new(first);
        self.proc_.set_path_template(Some(tpl.clone()))?;
        for u in 0..self.opts.ce_updates {
            if would_end_past(deadline, self.tally.last_iteration) {
                self.tally.pilot_cut = true;
                break;
            }
            let (proc_, pool, opts) = (&self.proc_, &self.pool, &self.opts);
            let pilot = self.tally.iteration(|| {
                batch(proc_, pool, kernel, opts, opts.pilot, true, |i| {
                    vec![TAG_TEMPLATE, u, i]
                })
            })?;
            if let Some(next) = fit_template(&pilot) {
                tpl = Arc::new(next);
                self.proc_.set_path_template(Some(tpl.clone()))?;
            }
            self.fit_pool.keep(pilot);
        }
        self.template = Some(tpl);
        Ok(self)
    }

    /// `chunk` more final excursions, on the next stream indices `(seed, TAG_IS, i)`; with
    /// `refit`, their falls join the fit pool.
    fn draw(&mut self, kernel: &Kernel, chunk: u64, refit: bool) -> Result<()> {
        let b = batch_range(
            &self.proc_,
            &self.pool,
            kernel,
            &self.opts,
            self.fin.n(),
            chunk,
            refit || self.recorder.active(),
            |i| vec![TAG_IS, i],
        )?;
        self.fin
            .add(&b, &mut self.tally.total_steps, &mut self.tally.censored);
        for w in &b {
            if let ExcursionEnd::Fall(f) = w.ex.end {
                self.recorder.offer(
                    w.log_w,
                    w.ex.steps,
                    f.reason.name(),
                    &w.draws,
                    &w.log_ratios,
                    &w.states,
                    kernel,
                );
            }
        }
        if refit {
            self.fit_pool.keep(b);
        }
        Ok(())
    }

    /// Refit the proposal (state tilt or mixture) by cross-entropy on the falls so far.
    fn refit(&mut self) -> Result<()> {
        if self.fit_pool.falls.len() < MIN_FIT_FALLS {
            return Ok(());
        }
        let (falls, wts) = elite(&self.fit_pool.falls);
        if let Some(st) = &self.state_tilt {
            match st.fit(&state_samples(&falls, &wts)) {
                Ok(next) => {
                    let next = Arc::new(next);
                    self.proc_.set_state_tilt(Some(next.clone()))?;
                    self.state_tilt = Some(next);
                }
                Err(_) => self.refit_failures += 1,
            }
        } else {
            self.tilt = fit_mixture(&falls, &wts, Some(self.tilt));
            self.proc_.set_tilt(self.tilt)?;
        }
        // a template requested but not fitted yet (its pilot cut, or without enough falls with a
        // kick) is fitted here, once the final sample's falls allow it
        if self.opts.path_template {
            if let Some(next) = fit_template(&self.fit_pool.falls) {
                let next = Arc::new(next);
                self.proc_.set_path_template(Some(next.clone()))?;
                self.template = Some(next);
            }
        }
        Ok(())
    }

    /// Double `n_l`'s untilted sample (`untilted`, continuing the first pilot iteration's
    /// streams): its standard error would otherwise bound the interval's width.
    fn grow_returns(&mut self, untilted: &P, kernel: &Kernel) -> Result<()> {
        let more = batch_range(
            untilted,
            &self.pool,
            kernel,
            &self.opts,
            self.returns.n,
            self.returns.n,
            false,
            |i| vec![TAG_CE, 0, i],
        )?;
        count(&more, &mut self.tally.total_steps, &mut self.tally.censored);
        self.returns.add(&more);
        Ok(())
    }

    /// Excursions run (pilots, `n_l`'s growth and the final sample).
    fn episodes(&self) -> u64 {
        self.opts.pilot * self.tally.ce_done + (self.returns.n - self.opts.pilot) + self.fin.n()
    }
}

/// The seed of replicate `r` of a run seeded `seed` (replicate 0 is the run itself).
fn replicate_seed(seed: u64, r: u64) -> u64 {
    if r == 0 {
        seed
    } else {
        Stream::derive(seed, &[TAG_REPLICATE, r]).seed
    }
}

/// The replicates' pooled estimate.
struct Pooled {
    /// `p_f`, its standard error, `n_f`, the effective number of falls, the weights' Pareto k.
    p: f64,
    se_p: f64,
    n_f: f64,
    ess: f64,
    k: f64,
    /// `n_l` and its standard error.
    n_l: f64,
    se_nl: f64,
    /// Cochran's heterogeneity statistic of the replicates' `ln p_f` (0 for one replicate;
    /// infinite when one has no fall) and its 95 % critical value (chi-square, `R - 1` degrees
    /// of freedom).
    q: f64,
    q_critical: f64,
    /// Each replicate's own `(p_f, its standard error, effective falls, Pareto k)`.
    each: Vec<(f64, f64, f64, f64)>,
}

impl Pooled {
    /// Pool the replicates: `p_f` is the excursion-weighted mean of theirs (each unbiased, so
    /// the pool is), with the standard error of independent terms; `n_f`, the effective falls
    /// and the Pareto k come from all final excursions together, `n_l` from all untilted ones.
    fn of<P: StepProcess>(reps: &[Replicate<P>]) -> Pooled {
        let n: f64 = reps.iter().map(|r| r.fin.n() as f64).sum();
        let mut p = 0.0;
        let mut var = 0.0;
        let (mut swf, mut swfl, mut s2) = (0.0, 0.0, 0.0);
        let mut wf = Vec::new();
        let mut lengths = Vec::new();
        let mut ln_p = Vec::with_capacity(reps.len());
        let mut each = Vec::with_capacity(reps.len());
        for r in reps {
            let (p_r, se_r, _, ess_r, k_r) = r.fin.stats(&r.pool);
            each.push((p_r, se_r, ess_r, k_r));
            let share = r.fin.n() as f64 / n;
            p += share * p_r;
            var += (share * se_r).powi(2);
            swf += r.fin.swf;
            swfl += r.fin.swfl;
            s2 += r.fin.wf.iter().map(|x| x * x).sum::<f64>();
            wf.extend_from_slice(&r.fin.wf);
            lengths.extend_from_slice(&r.returns.lengths);
            ln_p.push((p_r.ln(), (se_r / p_r).powi(2)));
        }
        let (n_f, ess) = if swf > 0.0 {
            (swfl / swf, swf * swf / s2)
        } else {
            (0.0, 0.0)
        };
        let (m, v) = mean_var(&lengths);
        let q = if reps.len() < 2 {
            0.0
        } else if ln_p.iter().all(|(z, v)| z.is_finite() && *v > 0.0) {
            let w: f64 = ln_p.iter().map(|(_, v)| 1.0 / v).sum();
            let mean = ln_p.iter().map(|(z, v)| z / v).sum::<f64>() / w;
            ln_p.iter().map(|(z, v)| (z - mean).powi(2) / v).sum()
        } else {
            f64::INFINITY
        };
        Pooled {
            p,
            se_p: var.sqrt(),
            n_f,
            ess,
            k: pareto_k(&wf),
            n_l: m,
            se_nl: (v / lengths.len().max(1) as f64).sqrt(),
            q,
            q_critical: q_critical(reps.len()),
            each,
        }
    }

    /// Whether the weights' diagnostics are [`reliable`], pooled and in every replicate
    /// (pooling can hide one replicate's heavy tail: measured, a replicate at `pareto_k` 0.79
    /// pooled to 0.69).
    fn tail_ok(&self) -> bool {
        reliable(self.ess, self.k) && self.each.iter().all(|&(_, _, e, k)| reliable(e, k))
    }

    /// Whether the replicates agree: their heterogeneity is below its 95 % critical value.
    fn agree(&self) -> bool {
        self.q <= self.q_critical
    }
}

/// The 95 % critical value of Cochran's Q for `replicates` estimates (chi-square with
/// `replicates - 1` degrees of freedom).
fn q_critical(replicates: usize) -> f64 {
    if replicates < 2 {
        0.0
    } else {
        chi2_quantile((replicates - 1) as f64, 0.95)
    }
}

/// `seconds` (> 0) after `t`; `None` (no deadline) where that is beyond what an [`Instant`]
/// holds (an infinite budget).
fn deadline_after(t: Instant, seconds: f64) -> Option<Instant> {
    t.checked_add(Duration::try_from_secs_f64(seconds).ok()?)
}

/// Whether work costing `cost`, started now, would end past `deadline` (never without one).
fn would_end_past(deadline: Option<Instant>, cost: Duration) -> bool {
    deadline.is_some_and(|d| Instant::now() + cost > d)
}

/// Whether the weight diagnostics of a grown sample (`(excursions a replicate, reliable)` at
/// each size so far) were reliable at its last size and at the latest size at most half of it:
/// the size before it, unless the last doubling was cut by the budget, whose size is within a
/// factor 2 of the one before and would test the same weights twice.
fn two_sizes_reliable(tails: &[(u64, bool)]) -> bool {
    let Some(&(n, last)) = tails.last() else {
        return false;
    };
    last && tails
        .iter()
        .rev()
        .find(|&&(m, _)| 2 * m <= n)
        .is_some_and(|&(_, t)| t)
}

fn is_estimate<P: StepProcess>(
    proto: &P,
    xi_l: &[f64; NXI],
    kernel: &Kernel,
    opts: &IsOptions,
    proposal: Option<Arc<ThresholdProposal>>,
) -> Result<MfptResult> {
    let run = EstimatorRun::start(
        proto,
        xi_l,
        opts.seed,
        &[
            ("pilot", opts.pilot, 10),
            ("ce_iters", opts.ce_iters, 1),
            ("ce_updates", opts.ce_updates, 1),
            ("excursions", opts.excursions, 2),
            ("max_excursion_steps", opts.max_excursion_steps, 1),
        ],
    )?;
    let t_start = Instant::now();
    if let Some(g) = &opts.grow {
        g.check()?;
    }
    if opts.record_falls > MAX_RECORD_FALLS {
        return Err(HeadstabError::arg(
            "record_falls",
            format!(
                "at most {MAX_RECORD_FALLS} falls are recorded, got {}",
                opts.record_falls
            ),
        ));
    }
    if !(opts.elite > 0.0 && opts.elite < 1.0) {
        return Err(HeadstabError::arg(
            "elite",
            format!("must be in (0, 1), got {}", opts.elite),
        ));
    }
    if opts.path_template && (proposal.is_some() || opts.proposal == IsProposal::TailBins) {
        return Err(HeadstabError::arg(
            "path_template",
            "the fall-path template goes over the cross-entropy mixture or the state tilt \
             (proposal 'mixture' or 'state_tilt')",
        ));
    }
    if proposal.is_none() && opts.proposal == IsProposal::StateTilt {
        // refuse a process that cannot show its states before any excursion is run
        proto.clone().set_state_tilt(None)?;
    }
    let pool = EntrancePool::build(
        proto,
        xi_l,
        kernel,
        &opts.entrance.at_most(opts.excursions),
        opts.seed,
        opts.require_exit,
        opts.max_excursion_steps,
    )?;
    let mut pool_steps = pool.steps;
    // the sigma ladder's rungs (top down), each with its own entrance pool
    let ladder = match (opts.ladder, &proposal) {
        (None, _) => Vec::new(),
        (Some(l), None) if opts.proposal == IsProposal::StateTilt => {
            let sigma = proto.sigma();
            l.rungs(sigma)?
                .into_iter()
                .enumerate()
                .map(|(j, s)| {
                    let proc_ = proto.at_sigma(s)?;
                    let kernel = kernel.rescaled(s / sigma)?;
                    let pool = EntrancePool::build(
                        &proc_,
                        xi_l,
                        &kernel,
                        &opts.entrance.at_most(opts.excursions),
                        rung_seed(opts.seed, j),
                        opts.require_exit,
                        opts.max_excursion_steps,
                    )?;
                    pool_steps += pool.steps;
                    Ok(Rung {
                        proc_,
                        kernel,
                        pool,
                    })
                })
                .collect::<Result<Vec<_>>>()?
        }
        (Some(_), _) => {
            return Err(HeadstabError::arg(
                "ladder",
                "the sigma ladder fits the state tilt: it needs proposal='state_tilt'",
            ))
        }
    };
    let entrance_wall_s = t_start.elapsed().as_secs_f64();
    // the replicates share the entrance pool (its randomness is in each one's clustered
    // standard error): they differ in their pilots, fits and samples, what their agreement tests
    let replicates = opts.grow.map_or(1, |g| g.replicates);
    let mut reps = (0..replicates)
        .map(|r| {
            let ropts = IsOptions {
                seed: replicate_seed(opts.seed, r),
                ..*opts
            };
            // replicate r's pilot ends by its cumulative share of the pilots' budget
            let deadline = opts.grow.and_then(|g| {
                let share = PILOT_BUDGET_SHARE * (r + 1) as f64 / replicates as f64;
                deadline_after(t_start, g.max_wall_s * share)
            });
            let mut rep = Replicate::pilot(
                proto,
                pool.clone(),
                kernel,
                ropts,
                proposal.as_ref(),
                deadline,
                &ladder,
            )?;
            rep.recorder = FallRecorder::new(opts.record_falls, r);
            Ok(rep)
        })
        .collect::<Result<Vec<_>>>()?;
    let pilot_wall_s = t_start.elapsed().as_secs_f64() - entrance_wall_s;
    let pilots_cut = reps.iter().filter(|r| r.tally.pilot_cut).count();
    // Final excursions: `excursions` per replicate, then (growth) doublings, each after a refit
    // on the falls.
    let refit = opts.grow.is_some() && reps[0].bins.is_none() && proposal.is_none();
    let mut chunk = opts.excursions;
    let mut doublings = 0u64;
    let mut untilted = proto.clone(); // the process of n_l's excursions
    untilted.set_tilt(Tilt::IDENTITY)?;
    // whether the weights' diagnostics were reliable at each size so far
    let mut tails: Vec<(u64, bool)> = Vec::new();
    let deadline = opts
        .grow
        .and_then(|g| deadline_after(t_start, g.max_wall_s));
    // the cost of an excursion (all replicates) in the last slice, and of the last refit and
    // n_l's growth: what the next ones are expected to cost
    let (mut per_excursion, mut last_overhead) = (0.0f64, Duration::ZERO);
    let mut overhead_s = 0.0f64;
    let growth_note = loop {
        // the first size is drawn whole; a doubling in slices (the replicates in turn, so
        // their sizes stay equal), none started that would end past the deadline at the last
        // slice's cost: a refitted proposal's excursions can cost more than the ones before,
        // so no doubling's cost is known in advance
        let target = reps[0].fin.n() + chunk;
        let slice = if doublings == 0 {
            chunk
        } else {
            chunk.div_ceil(GROWTH_SLICES)
        };
        let mut cut = false;
        while reps[0].fin.n() < target {
            let n = slice.min(target - reps[0].fin.n());
            // a doubling's first slice was budgeted before its refit: each size is a new one
            let started = reps[0].fin.n() > target - chunk;
            let cost = Duration::from_secs_f64(per_excursion * n as f64);
            if started && would_end_past(deadline, cost) {
                cut = true;
                break;
            }
            let t_slice = Instant::now();
            for rep in reps.iter_mut() {
                rep.draw(kernel, n, refit)?;
            }
            per_excursion = t_slice.elapsed().as_secs_f64() / n as f64;
        }
        let Some(g) = &opts.grow else { break None };
        let pooled = Pooled::of(&reps);
        let (est, ci, _) = renewal_mfpt(
            (pooled.p, pooled.se_p, 1.0),
            (pooled.n_l, pooled.se_nl),
            (pooled.n_f, 0.0),
        );
        let rel = relative_half_width(est, ci);
        // the weights' tail must look light at this size and at one at most half of it: a
        // heavy tail's large weights are rare, and stopping at the first size whose
        // diagnostics pass favours the samples that have not drawn them yet (read high); the
        // replicates, fitted apart, must agree
        tails.push((reps[0].fin.n(), pooled.tail_ok()));
        let partial = format!(
            "during doubling {doublings}, at {} of its {chunk} excursions a replicate",
            chunk - (target - reps[0].fin.n())
        );
        if rel <= g.rel_ci && two_sizes_reliable(&tails) && pooled.agree() {
            break Some(if cut {
                format!("reached at max_wall_s {partial}")
            } else {
                "reached".to_string()
            });
        }
        if cut {
            break Some(format!("stopped at max_wall_s {partial}"));
        }
        if doublings >= g.max_doublings {
            break Some("stopped at max_doublings".to_string());
        }
        // the next doubling's first slice must end within the budget (after the refit)
        chunk = reps[0].fin.n();
        let first_slice = chunk.div_ceil(GROWTH_SLICES) as f64;
        let cost = last_overhead + Duration::from_secs_f64(per_excursion * first_slice);
        if would_end_past(deadline, cost) {
            break Some("stopped: the next doubling would start past max_wall_s".to_string());
        }
        let t_overhead = Instant::now();
        for rep in reps.iter_mut() {
            if refit {
                rep.refit()?;
            }
            rep.grow_returns(&untilted, kernel)?;
        }
        last_overhead = t_overhead.elapsed();
        overhead_s += last_overhead.as_secs_f64();
        doublings += 1;
    };
    let pooled = Pooled::of(&reps);
    let (p, se_p, n_f, ess, k) = (pooled.p, pooled.se_p, pooled.n_f, pooled.ess, pooled.k);
    let (n_l, se_nl) = (pooled.n_l, pooled.se_nl);
    let mut reasons = empty_reasons();
    let (mut falls, mut censored, mut total_steps, mut episodes) = (0u64, 0u64, pool_steps, 0u64);
    for rep in &reps {
        for (why, c) in &rep.fin.reasons {
            *reasons.entry(why.clone()).or_default() += c;
        }
        falls += rep.fin.falls;
        censored += rep.tally.censored;
        total_steps += rep.tally.total_steps;
        episodes += rep.episodes();
    }
    let final_n: u64 = reps.iter().map(|r| r.fin.n()).sum();
    let returns_n: u64 = reps.iter().map(|r| r.returns.n).sum();
    let refit_failures: u64 = reps.iter().map(|r| r.refit_failures).sum();
    // replicates that asked for a fall-path template and drew without one to the end
    let templates_missing = if opts.path_template {
        reps.iter().filter(|r| r.template.is_none()).count() as u64
    } else {
        0
    };
    let max_weight_share = reps
        .iter()
        .map(|r| r.fin.wf.iter().cloned().fold(0.0, f64::max))
        .fold(0.0, f64::max)
        / reps.iter().map(|r| r.fin.swf).sum::<f64>();
    let (estimate, ci, r) = renewal_mfpt((p, se_p, 1.0), (n_l, se_nl), (n_f, 0.0));
    // the proposal's parameters are replicate 0's
    let rep0 = &reps[0];
    let mut diag = BTreeMap::new();
    diag.insert("p_f".into(), p);
    diag.insert("p_f_se".into(), se_p);
    diag.insert("p_f_rel_se".into(), se_p / p);
    diag.insert("r".into(), r);
    diag.insert("n_l".into(), n_l);
    diag.insert("n_f".into(), n_f);
    if let Some(p) = &proposal {
        diag.insert("threshold_kick_weight".into(), p.weight);
        diag.insert("threshold_margin".into(), p.margin);
        diag.insert(
            "threshold_up_at_cycle".into(),
            p.at_cycle.up.unwrap_or(f64::NAN),
        );
        diag.insert(
            "threshold_down_at_cycle".into(),
            p.at_cycle.down.unwrap_or(f64::NAN),
        );
        diag.insert("threshold_hazard_at_cycle".into(), p.hazard_at_cycle());
    } else if let Some(st) = &rep0.state_tilt {
        let coef = st.largest_slope_coefficients();
        for (g, name) in ["near", "far"].iter().enumerate() {
            let r = &st.regimes[g];
            diag.insert(format!("state_{name}_base"), r.base);
            for (c, k) in r.kicks.iter().enumerate() {
                diag.insert(format!("state_{name}_kick{c}_weight"), k.weight);
                diag.insert(format!("state_{name}_kick{c}_intercept"), k.coef[0]);
                diag.insert(format!("state_{name}_kick{c}_scale"), k.scale);
            }
            diag.insert(format!("state_{name}_largest_coefficient"), coef[g]);
        }
        diag.insert("state_far_distance".into(), st.far_distance);
    } else if let Some(b) = &rep0.bins {
        let (up, down) = b.kick_masses();
        diag.insert("bins_base".into(), b.base);
        diag.insert("bins_kick_up".into(), up);
        diag.insert("bins_kick_down".into(), down);
        diag.insert("bins_heaviest_std".into(), b.heaviest_bin());
        diag.insert("bins_count".into(), b.up.len() as f64);
    } else {
        let tilt = rep0.tilt;
        diag.insert("tilt_base".into(), tilt.base);
        for (c, k) in tilt.kicks.iter().enumerate() {
            diag.insert(format!("tilt_kick{c}_weight"), k.weight);
            diag.insert(format!("tilt_kick{c}_mean"), k.mean);
            diag.insert(format!("tilt_kick{c}_scale"), k.scale);
        }
    }
    if opts.path_template {
        diag.insert(
            "template_replicates".into(),
            (replicates - templates_missing) as f64,
        );
    }
    if let Some(tpl) = &rep0.template {
        diag.insert("template_start".into(), tpl.start);
        for (r, (m, s)) in tpl.means.iter().zip(&tpl.scales).enumerate() {
            let at = r as i64 - tpl.kick as i64;
            diag.insert(format!("template_entry{at:+}_mean"), *m);
            diag.insert(format!("template_entry{at:+}_scale"), *s);
        }
    }
    diag.insert("ce_iterations".into(), rep0.tally.ce_done as f64);
    diag.insert("ladder_rungs".into(), ladder.len() as f64);
    // where the wall time went (s): the entrance pool, the pilots (all replicates), the refits
    // with n_l's growth, the rest (the final sample)
    diag.insert("entrance_wall_s".into(), entrance_wall_s);
    diag.insert("pilot_wall_s".into(), pilot_wall_s);
    diag.insert("refit_wall_s".into(), overhead_s);
    diag.insert(
        "final_wall_s".into(),
        t_start.elapsed().as_secs_f64() - entrance_wall_s - pilot_wall_s - overhead_s,
    );
    diag.insert("pilot_fall_fraction_last".into(), rep0.tally.last_fall_frac);
    diag.insert("fall_fraction_tilted".into(), falls as f64 / final_n as f64);
    diag.insert("ess_falls".into(), ess);
    // the tail of the falls' weights (stats::pareto_k): above 0.5 their variance is infinite
    // and the interval's standard error understates the spread
    diag.insert("pareto_k".into(), k);
    diag.insert("max_weight_share".into(), max_weight_share);
    diag.insert("final_excursions".into(), final_n as f64);
    diag.insert("n_l_excursions".into(), returns_n as f64);
    if opts.grow.is_some() {
        diag.insert("doublings".into(), doublings as f64);
        // replicates whose pilot stopped at its share of the budget (PILOT_BUDGET_SHARE)
        diag.insert("pilots_cut".into(), pilots_cut as f64);
        diag.insert("refit_failures".into(), refit_failures as f64);
        diag.insert("replicates".into(), replicates as f64);
        diag.insert("replicate_q".into(), pooled.q);
        diag.insert("replicate_q_critical".into(), pooled.q_critical);
        diag.insert("replicates_agree".into(), pooled.agree() as u8 as f64);
        // the stopping rule's verdict on the weights (pooled and per replicate, at the last
        // two sizes): what `reliable` means for a grown run
        diag.insert(
            "tail_reliable".into(),
            two_sizes_reliable(&tails) as u8 as f64,
        );
        for (i, &(p_r, se_r, ess_r, k_r)) in pooled.each.iter().enumerate() {
            diag.insert(format!("replicate{i}_p_f"), p_r);
            diag.insert(format!("replicate{i}_p_f_rel_se"), se_r / p_r);
            diag.insert(format!("replicate{i}_ess_falls"), ess_r);
            diag.insert(format!("replicate{i}_pareto_k"), k_r);
        }
    }
    diag.insert("d0".into(), kernel.d0);
    diag.insert("entrance_states".into(), rep0.pool.len() as f64);
    diag.insert("entrance_generations".into(), rep0.pool.generations as f64);
    diag.insert(
        "entrance_mean_distance".into(),
        rep0.pool.mean_distance(kernel),
    );
    diag.insert("entrance_falls".into(), pool.falls as f64);
    let recorders: Vec<&FallRecorder> = reps.iter().map(|r| &r.recorder).collect();
    let fall_paths = FallRecorder::merged(&recorders, reps.iter().map(|r| r.fin.swf).sum());
    let mut res = run.finish(
        if proposal.is_some() {
            "rare_is_threshold"
        } else {
            "rare_is"
        },
        (estimate, ci),
        Tally {
            episodes,
            falls,
            censored,
            total_steps,
            fall_reasons: reasons,
        },
        diag,
        vec![
            format!("kernel: {}", kernel.source),
            entrance_note(&rep0.pool),
            if proposal.is_some() {
                "p_f by importance sampling of the standardised slopes under the state-dependent \
                 fall-threshold proposal; falls counted under it"
                    .into()
            } else if rep0.state_tilt.is_some() {
                "p_f by importance sampling of the standardised slopes under the state tilt \
                 (kick means linear in the pre-impact state) fitted by cross-entropy"
                    .into()
            } else if rep0.bins.is_some() {
                "p_f by importance sampling of the standardised slopes under the log-tail \
                 histogram fitted by cross-entropy; falls counted under it"
                    .into()
            } else {
                "p_f by importance sampling of the standardised slopes, tilt by cross-entropy; \
                 falls counted under the tilted measure"
                    .into()
            },
            "MFPT = r n_l + n_f; 95% CI log-normal, delta method".into(),
        ]
        .into_iter()
        .chain((!ladder.is_empty()).then(|| {
            let rungs: Vec<String> = ladder
                .iter()
                .map(|r| format!("{:.4}", r.proc_.sigma()))
                .collect();
            format!(
                "the state tilt fitted down a sigma ladder (rungs {} rad, then {:.4}), carried \
                 down in radians and refitted at each; n_l, the final sample and its refits at \
                 {:.4}",
                rungs.join(", "),
                proto.sigma(),
                proto.sigma()
            )
        }))
        .chain(rep0.template.as_ref().map(|tpl| {
            format!(
                "a fall-path template over it (hidden Markov, start {:.3} a draw, kick {:.2} \
                 +- {:.2} std), fitted by cross-entropy on the falls aligned at their largest \
                 draw",
                tpl.start, tpl.means[tpl.kick], tpl.scales[tpl.kick]
            )
        }))
        .chain((templates_missing > 0).then(|| {
            format!(
                "path_template: {templates_missing} of {replicates} replicate(s) drew without a \
                 fall-path template (fewer than {MIN_FIT_FALLS} falls, or none with a draw of at \
                 least {:.0} std, to fit it on{})",
                super::path_template::KICK_MIN_STD,
                if pilots_cut > 0 {
                    "; a pilot stopped at its share of max_wall_s"
                } else {
                    ""
                }
            )
        }))
        .chain((pilots_cut > 0).then(|| {
            format!(
                "the cross-entropy pilot of {pilots_cut} of {replicates} replicate(s) stopped at \
                 its share of max_wall_s ({:.0} %), its proposal fitted on fewer iterations",
                100.0 * PILOT_BUDGET_SHARE
            )
        }))
        .chain(growth_note.map(|why| {
            format!(
                "final sample grown in place: {} excursions{} after {doublings} doubling(s){}; \
                 {why}",
                final_n,
                if replicates > 1 {
                    format!(
                        " in {replicates} independent replicates (heterogeneity Q {:.2}, 95 % \
                         critical {:.2}: {})",
                        pooled.q,
                        pooled.q_critical,
                        if pooled.agree() {
                            "they agree"
                        } else {
                            "they disagree"
                        }
                    )
                } else {
                    String::new()
                },
                if refit {
                    ", the proposal refitted on the falls so far before each"
                } else {
                    ""
                }
            )
        }))
        .collect(),
    );
    res.fall_paths = fall_paths;
    Ok(res)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn ladder_rungs_descend_evenly_in_log_sigma_within_the_ratio() {
        let l = SigmaLadder {
            top: 0.0125,
            ratio: 1.25,
        };
        // ln(2.5) / ln(1.25) = 4.1: five steps of 2.5^(1/5) = 1.201 each
        let r = l.rungs(0.005).unwrap();
        assert_eq!(r.len(), 5);
        assert!((r[0] - 0.0125).abs() < 1e-15);
        let mut below = r[1..].to_vec();
        below.push(0.005);
        for (a, b) in r.iter().zip(&below) {
            assert!((a / b - 2.5f64.powf(0.2)).abs() < 1e-12, "{a} / {b}");
        }
        // a top within one ratio: one rung, the top itself
        let one = SigmaLadder {
            top: 0.011,
            ratio: 1.25,
        };
        assert_eq!(one.rungs(0.01).unwrap(), vec![0.011]);
        // exactly two ratios: two rungs (no third from rounding)
        let two = SigmaLadder {
            top: 0.01 * 1.25 * 1.25,
            ratio: 1.25,
        };
        assert_eq!(two.rungs(0.01).unwrap().len(), 2);
        for bad in [
            SigmaLadder {
                top: 0.01,
                ratio: 1.25,
            },
            SigmaLadder {
                top: 0.02,
                ratio: 1.0,
            },
            SigmaLadder {
                top: f64::NAN,
                ratio: 1.25,
            },
        ] {
            assert!(bad.rungs(0.01).is_err(), "{bad:?}");
        }
    }

    #[test]
    fn two_sizes_means_a_size_and_one_at_most_half_of_it() {
        // whole doublings: the size before
        assert!(two_sizes_reliable(&[(10, true), (20, true)]));
        assert!(!two_sizes_reliable(&[(10, false), (20, true)]));
        assert!(!two_sizes_reliable(&[(10, true), (20, false)]));
        assert!(!two_sizes_reliable(&[(10, true)]));
        assert!(!two_sizes_reliable(&[]));
        // a doubling cut at 45 of 80 (after 80): 80 is more than half of 125, so 40 decides
        assert!(!two_sizes_reliable(&[(40, false), (80, true), (125, true)]));
        assert!(two_sizes_reliable(&[(40, true), (80, false), (125, true)]));
        // cut so early that no size is at most half of it: nothing to compare with
        assert!(!two_sizes_reliable(&[(80, true), (85, true)]));
    }
}
