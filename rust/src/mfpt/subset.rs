//! Rare-event MFPT by subset simulation in the space of an excursion's slope draws, on top of
//! renewal: [`mfpt_subset`] (Python: `rare_method="subset"`; its results say
//! `method = "rare_subset"`).
//!
//! **The excursion as a function of its draws.** An excursion of [`super::renewal`](mod@super::renewal) (from a
//! start state to a return into the kernel or a fall) is a deterministic function of its start
//! (an entry `j` of the kernel's entrance pool, [`super::entrance`], uniform) and of its
//! standardised slope draws `e_1, e_2, ..` (i.i.d. N(0, 1)), of which it reads a random, finite
//! number. Its score is the largest kernel distance it reaches, `+inf` for a fall (the score of
//! [`super::ams`]). `p_f = P(score = inf)`. Three other scores were tried in its place and
//! dropped (docs/MODEL.md section 9): the smallest stance-leg rate `-min phi'` and the largest
//! `|phi|` (the toppling criterion's own quantity) spread the runs as much or more, and a
//! committor fitted by logistic regression on pilot walks at a texture where falls are common
//! pruned the rare precursor paths harder still (its runs read high, one of them reliable and
//! four times off).
//!
//! **Why in draw space.** At small texture a fall is one large slope (7 std at sigma 0.0075 on
//! Model B) met in a state whose threshold it reaches, then a short cascade. Splitting in state
//! space (AMS) must clone a process at a state from which the next draw falls with probability
//! 1e-12: it cannot split inside one draw, and goes extinct. Here every level is a set of draw
//! vectors, and the Markov chain that samples it moves the draws themselves, so the kick grows
//! continuously from level to level, together with the precursor slopes and the start state that
//! lower the threshold it must reach, with no proposal to fit. **Measured** (docs/MODEL.md
//! section 9): on Model B it covers direct Monte Carlo at sigma 0.02 and 0.0175 and is
//! consistent with importance sampling at 0.0125 and 0.01; but the levels rank the direct
//! kicks in ordinary states above the rarer precursor paths that carry most of `p_f`, so below
//! sigma 0.015 the runs' estimates spread over orders of magnitude (at 0.0075 the mean is ten
//! times importance sampling's), and [`MIN_RUNS_ESS_SHARE`] flags it.
//!
//! **One run** (Au and Beck's subset simulation, level probability `p0`): `N` independent
//! excursions; then repeatedly: if at least `p0 N` of the current `N` fell, stop with
//! `p_hat = prod_k (n_k / N) * (falls / N)`; else the level `b` is the `p0 N`-th largest score,
//! the `n_k` excursions scoring at least `b` are the seeds, and each seed grows a chain of
//! `N / n_k` (rounded so that the chains hold `N` in all) by a Metropolis kernel that leaves the
//! nominal law conditioned on `score >= b` invariant: with probability [`START_MOVE_SHARE`] a new
//! uniform start with the same draws; with [`COORDINATE_MOVE_SHARE`] one of the `L` draws read
//! moved by a random walk, accepted by Metropolis-Hastings against N(0, 1) with the proposal
//! ratio `L / L'` of the index (`L'` the draws the candidate reads, which must include it);
//! else the preconditioned Crank-Nicolson move
//! `e' = rho e + sqrt(1 - rho^2) xi` on the draws read so far (the draws not read yet are fresh
//! nominal ones: independent of the score, their pCN move is a nominal draw), accepted if the new
//! excursion still scores at least `b`. `rho` adapts between levels to an acceptance near
//! [`TARGET_ACCEPTANCE`] (Papaioannou et al. 2015); within a level it is fixed, so each chain
//! samples the conditional law exactly from its (exactly distributed) seed.
//!
//! **Estimate and interval.** `R` independent runs (in parallel, each a pure function of
//! `(seed, run)`: deterministic whatever the thread count) give `p_f` as their mean, its standard
//! error from their spread (Student t with `R - 1` d.o.f.), so correlation inside the chains
//! widens the interval instead of being assumed away. The adaptive levels bias a run's estimate
//! by `O(1 / N)` (Au and Beck 2001; Cerou et al. 2012), small against its `O(1 / sqrt N)` spread.
//! `n_l` is the mean length of the returning excursions among the `R N` plain ones of the first
//! level, `n_f` that of the falls of the last levels, and `MFPT = r n_l + n_f` as in renewal.

use std::collections::BTreeMap;
use std::sync::Arc;

use rand::Rng;
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, StandardNormal};
use rayon::prelude::*;
use serde::{Deserialize, Serialize};

use super::entrance::{entrance_note, EntranceOptions, EntrancePool};
use super::renewal::{excursion_from, falls_of, Excursion, ExcursionEnd};
use super::stats::mean_var;
use super::{pool_runs, EstimatorRun, Kernel, MfptResult, StepProcess, Stream};
use crate::error::{HeadstabError, Result};
use crate::section::NXI;

const TAG_LEVEL0: u64 = 0x7373_6930;
const TAG_CHAIN: u64 = 0x7373_6363;

/// Share of the chain moves that propose a new start state (the rest move the draws).
pub const START_MOVE_SHARE: f64 = 0.2;
/// Share of the chain moves that move one draw by a random walk.
pub const COORDINATE_MOVE_SHARE: f64 = 0.4;
/// Steps (std) of the one-draw random walk, one picked at random per move (a kick deep in the
/// tail has a conditional spread of about 1 / its size, the other draws about 1).
const COORDINATE_STEPS: [f64; 3] = [0.1, 0.3, 1.0];
/// Acceptance rate the pCN correlation adapts to between levels.
pub const TARGET_ACCEPTANCE: f64 = 0.3;
/// A run set is reliable when the Kish effective number of its runs' `p_f` estimates,
/// `(sum p)^2 / sum p^2`, is at least this share of the runs (module docs).
pub const MIN_RUNS_ESS_SHARE: f64 = 0.5;
/// Largest pCN correlation `rho` the adaptation may reach.
const MAX_RHO: f64 = 0.995;

/// Options of [`mfpt_subset`].
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct SubsetOptions {
    /// Excursions per level of one run, `N` (>= 10).
    pub samples: u64,
    /// Independent runs, `R` (>= 2, for the interval).
    pub runs: u64,
    /// Level probability `p0` (in (0, 0.5]).
    pub level_p: f64,
    /// Correlation of the first level's pCN move (in [0, 1); it then adapts).
    pub rho: f64,
    /// Level cap per run (>= 1): a run stopped by it is flagged.
    pub max_levels: u64,
    /// Step cap per excursion (>= 1).
    pub max_excursion_steps: u64,
    /// Run seed.
    pub seed: u64,
    /// A return needs a previous exit from the kernel (see [`super::renewal`](mod@super::renewal)).
    pub require_exit: bool,
    /// Start states: the kernel's entrance distribution ([`super::entrance`]).
    pub entrance: EntranceOptions,
}

impl Default for SubsetOptions {
    fn default() -> Self {
        SubsetOptions {
            samples: 1000,
            runs: 16,
            level_p: 0.1,
            rho: 0.8,
            max_levels: 60,
            max_excursion_steps: 100_000,
            seed: 0,
            require_exit: true,
            entrance: EntranceOptions::default(),
        }
    }
}

impl SubsetOptions {
    fn check(&self) -> Result<()> {
        if !(self.level_p > 0.0 && self.level_p <= 0.5) {
            return Err(HeadstabError::arg(
                "level_p",
                format!("must be in (0, 0.5], got {}", self.level_p),
            ));
        }
        if !(self.rho >= 0.0 && self.rho < 1.0) {
            return Err(HeadstabError::arg(
                "rho",
                format!("must be in [0, 1), got {}", self.rho),
            ));
        }
        if (self.samples as f64 * self.level_p) < 1.0 {
            return Err(HeadstabError::arg(
                "samples",
                format!(
                    "samples * level_p must be >= 1, got {} * {}",
                    self.samples, self.level_p
                ),
            ));
        }
        Ok(())
    }
}

/// One excursion as a point of the sampled space.
#[derive(Debug, Clone)]
struct Sample {
    /// Entrance pool entry.
    start: usize,
    /// The standardised draws it read, in order.
    draws: Arc<Vec<f64>>,
    ex: Excursion,
}

impl Sample {
    /// The largest kernel distance reached (`+inf` for a fall).
    fn score(&self) -> f64 {
        self.ex.max_distance
    }
    fn fell(&self) -> bool {
        matches!(self.ex.end, ExcursionEnd::Fall(_))
    }
}

/// The excursion from pool entry `start` whose first draws are `draws` (the rest from `stream`).
fn evaluate<P: StepProcess>(
    proto: &P,
    pool: &EntrancePool,
    kernel: &Kernel,
    opts: &SubsetOptions,
    start: usize,
    draws: Arc<Vec<f64>>,
    stream: Stream,
) -> Result<Sample> {
    let mut p = proto.clone();
    p.set_script(draws)?;
    let ex = excursion_from(
        &mut p,
        &pool.states[start],
        kernel,
        stream,
        opts.require_exit,
        opts.max_excursion_steps,
    )?;
    Ok(Sample {
        start,
        draws: Arc::new(p.noise_draws().to_vec()),
        ex,
    })
}

/// Result of one run.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct SubsetRun {
    /// Estimate of p_f.
    pub p_f: f64,
    /// Levels passed (0: the plain sample already held `p0 N` falls).
    pub levels: u64,
    /// Walking steps simulated.
    pub steps: u64,
    /// Plain (first-level) excursions that returned.
    pub init_returns: u64,
    /// Their total steps.
    pub init_return_steps: u64,
    /// Steps of each fall of the last level's sample.
    pub fallen_steps: Vec<u64>,
    /// Fall reasons of the last level's sample.
    pub reasons: BTreeMap<String, u64>,
    /// Censored excursions met.
    pub censored: u64,
    /// Acceptance rate of the chain moves at each level.
    pub acceptance: Vec<f64>,
    /// Whether the run stopped at `max_levels`.
    pub hit_max_levels: bool,
}

/// One subset-simulation run `run` (module docs; a pure function of `(seed, run)`).
pub fn subset_run<P: StepProcess>(
    proto: &P,
    pool: &EntrancePool,
    kernel: &Kernel,
    opts: &SubsetOptions,
    run: u64,
) -> Result<SubsetRun> {
    let n = opts.samples as usize;
    let n_seeds = ((opts.samples as f64 * opts.level_p).round() as usize).max(1);
    let empty = Arc::new(Vec::new());
    let mut samples = Vec::with_capacity(n);
    let mut steps = 0u64;
    let mut censored = 0u64;
    let (mut init_returns, mut init_return_steps) = (0u64, 0u64);
    let mut pick = Stream::derive(opts.seed, &[TAG_LEVEL0, run]).rng();
    for i in 0..n {
        let start = pick.random_range(0..pool.len());
        let stream = Stream::derive(opts.seed, &[TAG_LEVEL0, run, i as u64]);
        let s = evaluate(proto, pool, kernel, opts, start, empty.clone(), stream)?;
        steps += s.ex.steps;
        match s.ex.end {
            ExcursionEnd::Return => {
                init_returns += 1;
                init_return_steps += s.ex.steps;
            }
            ExcursionEnd::Censored => censored += 1,
            ExcursionEnd::Fall(_) => {}
        }
        samples.push(s);
    }
    let mut log_p = 0.0f64;
    let mut rho = opts.rho;
    let mut acceptance = Vec::new();
    let mut levels = 0u64;
    let mut hit_max_levels = false;
    loop {
        let falls = samples.iter().filter(|s| s.fell()).count();
        if falls >= n_seeds {
            break;
        }
        if levels >= opts.max_levels {
            hit_max_levels = true;
            break;
        }
        let mut scores: Vec<f64> = samples.iter().map(Sample::score).collect();
        scores.sort_by(|a, b| b.total_cmp(a));
        let level = scores[n_seeds - 1];
        let seeds: Vec<Sample> = samples
            .iter()
            .filter(|s| s.score() >= level)
            .cloned()
            .collect();
        log_p += (seeds.len() as f64 / n as f64).ln();
        // chain lengths: N in all, as even as the seeds allow
        let (base, extra) = (n / seeds.len(), n % seeds.len());
        let mut next = Vec::with_capacity(n);
        let (mut proposed, mut accepted) = (0u64, 0u64);
        let sd = (1.0 - rho * rho).sqrt();
        for (c, seed) in seeds.into_iter().enumerate() {
            let len = base + (c < extra) as usize;
            let mut rng: ChaCha8Rng =
                Stream::derive(opts.seed, &[TAG_CHAIN, run, levels, c as u64]).rng();
            let mut cur = seed;
            for k in 0..len {
                if k > 0 {
                    let u: f64 = rng.random();
                    let mut pcn = false;
                    // the one-draw move: (index moved, log acceptance before the length factor)
                    let mut one_draw: Option<(usize, f64)> = None;
                    let (start, draws) = if u < START_MOVE_SHARE {
                        (rng.random_range(0..pool.len()), Some(cur.draws.clone()))
                    } else if u < START_MOVE_SHARE + COORDINATE_MOVE_SHARE {
                        // one of the L draws read, by a symmetric random walk: Metropolis-
                        // Hastings against N(0, 1) with the index's proposal ratio L / L'
                        // (L' the draws the candidate reads; it must read draw i to move back)
                        let mut d = (*cur.draws).clone();
                        let i = rng.random_range(0..d.len().max(1));
                        let s = COORDINATE_STEPS[rng.random_range(0..COORDINATE_STEPS.len())];
                        let xi: f64 = StandardNormal.sample(&mut rng);
                        let log_u = rng.random::<f64>().ln();
                        match d.get(i).copied() {
                            Some(e0) => {
                                let e = e0 + s * xi;
                                let log_a = 0.5 * (e0 * e0 - e * e) + (d.len() as f64).ln();
                                // L' >= i + 1: reject early where even that cannot pass
                                if log_u < log_a - ((i + 1) as f64).ln() {
                                    d[i] = e;
                                    one_draw = Some((i, log_a - log_u));
                                    (cur.start, Some(Arc::new(d)))
                                } else {
                                    (cur.start, None)
                                }
                            }
                            None => (cur.start, None),
                        }
                    } else {
                        pcn = true;
                        let moved: Vec<f64> = cur
                            .draws
                            .iter()
                            .map(|&e| {
                                let xi: f64 = StandardNormal.sample(&mut rng);
                                rho * e + sd * xi
                            })
                            .collect();
                        (cur.start, Some(Arc::new(moved)))
                    };
                    let stream = Stream::derive(rng.random::<u64>(), &[TAG_CHAIN]);
                    if let Some(draws) = draws {
                        let cand = evaluate(proto, pool, kernel, opts, start, draws, stream)?;
                        steps += cand.ex.steps;
                        if cand.ex.end == ExcursionEnd::Censored {
                            censored += 1;
                        }
                        let ok = cand.score() >= level
                            && match one_draw {
                                Some((i, margin)) => {
                                    let l = cand.draws.len();
                                    i < l && (l as f64).ln() < margin
                                }
                                None => true,
                            };
                        if pcn {
                            proposed += 1;
                            accepted += ok as u64;
                        }
                        if ok {
                            cur = cand;
                        }
                    }
                }
                next.push(cur.clone());
            }
        }
        let acc = if proposed > 0 {
            accepted as f64 / proposed as f64
        } else {
            1.0
        };
        acceptance.push(acc);
        // adapt the move's size: a larger step (smaller rho) when it is accepted often
        let step = (sd * (acc - TARGET_ACCEPTANCE).exp()).clamp(1e-3, 1.0);
        rho = (1.0 - step * step).sqrt().min(MAX_RHO);
        samples = next;
        levels += 1;
    }
    let (fallen_steps, reasons) = falls_of(samples.iter().map(|s| &s.ex));
    let p_f = log_p.exp() * fallen_steps.len() as f64 / n as f64;
    Ok(SubsetRun {
        p_f,
        levels,
        steps,
        init_returns,
        init_return_steps,
        fallen_steps,
        reasons,
        censored,
        acceptance,
        hit_max_levels,
    })
}

/// Subset-simulation MFPT estimate (module docs) of `proto` from `xi_l` with kernel `kernel`.
pub fn mfpt_subset<P: StepProcess>(
    proto: &P,
    xi_l: &[f64; NXI],
    kernel: &Kernel,
    opts: &SubsetOptions,
) -> Result<MfptResult> {
    opts.check()?;
    let run = EstimatorRun::start(
        proto,
        xi_l,
        opts.seed,
        &[
            ("samples", opts.samples, 10),
            ("runs", opts.runs, 2),
            ("max_levels", opts.max_levels, 1),
            ("max_excursion_steps", opts.max_excursion_steps, 1),
        ],
    )?;
    let pool = EntrancePool::build(
        proto,
        xi_l,
        kernel,
        &opts.entrance,
        opts.seed,
        opts.require_exit,
        opts.max_excursion_steps,
    )?;
    let runs: Vec<SubsetRun> = (0..opts.runs)
        .into_par_iter()
        .map(|r| subset_run(proto, &pool, kernel, opts, r))
        .collect::<Result<_>>()?;
    Ok(combine(&runs, kernel, &pool, opts, run))
}

/// Kish's effective number of the runs' estimates `ps` (`(sum p)^2 / sum p^2`; 0 if all are 0).
fn runs_ess(ps: &[f64]) -> f64 {
    let (s, s2) = ps.iter().fold((0.0, 0.0), |(a, b), p| (a + p, b + p * p));
    if s2 > 0.0 {
        s * s / s2
    } else {
        0.0
    }
}

fn combine(
    runs: &[SubsetRun],
    kernel: &Kernel,
    pool: &EntrancePool,
    opts: &SubsetOptions,
    run: EstimatorRun,
) -> MfptResult {
    let ps: Vec<f64> = runs.iter().map(|r| r.p_f).collect();
    let nr = runs.len() as f64;
    let pooled = pool_runs(runs.iter().map(|r| {
        let f = &r.fallen_steps[..];
        (r.p_f, r.init_returns, r.init_return_steps, f, &r.reasons)
    }));
    let hit = runs.iter().filter(|r| r.hit_max_levels).count();
    let acc_min = runs
        .iter()
        .flat_map(|r| r.acceptance.iter().cloned())
        .fold(f64::INFINITY, f64::min);
    let mut diag = pooled.diagnostics(kernel, pool);
    // the spread of ln p_f over the runs (the runs' own scale of error)
    let lps: Vec<f64> = ps.iter().filter(|&&x| x > 0.0).map(|x| x.ln()).collect();
    diag.insert("ln_p_f_sd".into(), mean_var(&lps).1.sqrt());
    let mut sorted = ps.clone();
    sorted.sort_by(f64::total_cmp);
    diag.insert("p_f_run_min".into(), sorted[0]);
    diag.insert("p_f_run_median".into(), sorted[sorted.len() / 2]);
    diag.insert("p_f_run_max".into(), sorted[sorted.len() - 1]);
    diag.insert("samples".into(), opts.samples as f64);
    diag.insert("runs".into(), nr);
    diag.insert("level_p".into(), opts.level_p);
    diag.insert(
        "levels_mean".into(),
        runs.iter().map(|r| r.levels as f64).sum::<f64>() / nr,
    );
    diag.insert("acceptance_min".into(), acc_min);
    diag.insert(
        "acceptance_mean".into(),
        runs.iter()
            .flat_map(|r| r.acceptance.iter().cloned())
            .sum::<f64>()
            / runs
                .iter()
                .map(|r| r.acceptance.len())
                .sum::<usize>()
                .max(1) as f64,
    );
    diag.insert("runs_hit_max_levels".into(), hit as f64);
    let ess = runs_ess(&ps);
    diag.insert("runs_ess".into(), ess);
    diag.insert(
        "runs_reliable".into(),
        (hit == 0 && ess >= MIN_RUNS_ESS_SHARE * nr) as u8 as f64,
    );
    run.finish(
        "rare_subset",
        (pooled.estimate, pooled.ci),
        pooled.tally(
            opts.samples * opts.runs,
            runs.iter().map(|r| r.censored).sum(),
            pool,
            runs.iter().map(|r| r.steps).sum(),
        ),
        diag,
        vec![
            format!("kernel: {}", kernel.source),
            entrance_note(pool),
            format!(
                "subset simulation in draw space: score kernel distance, level probability {}, \
                 {} excursions a level, pCN, one-draw and start moves; p_f and its s.e. from {} \
                 independent runs (Kish effective runs {ess:.1})",
                opts.level_p, opts.samples, opts.runs
            ),
            "MFPT = r n_l + n_f; 95% CI log-normal, delta method".into(),
            format!("{hit} of {} runs stopped at the level cap", runs.len()),
        ],
    )
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Kish's effective number: n for equal estimates, 1 for one non-zero among many, and the
    /// hand value for (1, 3): 16 / 10.
    #[test]
    fn runs_ess_counts_equal_runs_fully_and_a_lone_run_once() {
        assert_eq!(runs_ess(&[2.0; 8]), 8.0);
        assert_eq!(runs_ess(&[0.0, 0.0, 5.0, 0.0]), 1.0);
        assert!((runs_ess(&[1.0, 3.0]) - 1.6).abs() < 1e-12);
        assert_eq!(runs_ess(&[0.0, 0.0]), 0.0);
    }

    #[test]
    fn bad_options_are_named() {
        let ok = SubsetOptions::default();
        assert!(ok.check().is_ok());
        for (bad, name) in [
            (SubsetOptions { level_p: 0.0, ..ok }, "level_p"),
            (SubsetOptions { level_p: 0.7, ..ok }, "level_p"),
            (SubsetOptions { rho: 1.0, ..ok }, "rho"),
            (
                SubsetOptions {
                    rho: f64::NAN,
                    ..ok
                },
                "rho",
            ),
            (
                SubsetOptions {
                    samples: 5,
                    level_p: 0.1,
                    ..ok
                },
                "samples",
            ),
        ] {
            let e = bad.check().unwrap_err().to_string();
            assert!(e.contains(name), "{e}");
        }
    }
}
