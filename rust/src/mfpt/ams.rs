//! Rare-event MFPT by adaptive multilevel splitting (AMS) of the per-excursion fall probability,
//! on top of renewal: [`mfpt_ams`] (Python: `which = "ams"`; its results say
//! `method = "rare_ams"`).
//!
//! Excursions are those of [`super::renewal`](mod@super::renewal) (from xi_l to a return into the kernel or a fall).
//! The score of a state is its kernel distance (squared Mahalanobis distance from xi_l in the
//! linearised stationary covariance), a fall scores +infinity, and an excursion's level is the
//! maximum score along it. One AMS run (Cerou-Guyader, last-particle variant with ties):
//! `N` excursions; repeat: `z` = the smallest level; kill every particle whose level is `<= z`
//! (`K` of them); the factor `1 - K/N` multiplies the estimate; each killed particle is replaced
//! by a copy of a uniformly chosen survivor up to its first state scoring `> z`, re-seeded there
//! and continued to its end; stop when every particle fell (or at `max_iter`, or on extinction).
//! `p_hat = prod(1 - K_j / N) * (fallen / N)` is an unbiased estimate of `p_f` whatever the
//! score. `R` independent runs (in parallel) give the mean and its standard error.
//!
//! `MFPT = r n_l + n_f` with `r = (1 - p_f) / p_f`, `n_l` the mean length of the returning
//! excursions among the `R N` initial (plain Monte Carlo) excursions, and `n_f` the mean length
//! of the fallen particles of the final populations. The 95 % interval is log-normal with the
//! delta-method relative error (p_f from the spread of the runs, Student t with R - 1 d.o.f.).
//! The cost per run grows like `N log(1 / p_f)` branch simulations, not like the MFPT. The
//! particles start from the kernel's entrance distribution ([`super::entrance`]), not from
//! `xi_l`: restarting at the limit cycle is a bias (the paper's renewal approximation).

use std::collections::BTreeMap;

use rand::Rng;
use rayon::prelude::*;
use serde::{Deserialize, Serialize};

use super::entrance::{entrance_note, EntranceOptions, EntrancePool};
use super::renewal::{continue_excursion, falls_of, Excursion, ExcursionEnd};
use super::{pool_runs, EstimatorRun, Kernel, MfptResult, StepProcess, Stream};
use crate::error::Result;
use crate::section::NXI;

const TAG_INIT: u64 = 0x616D_7369;
const TAG_BRANCH: u64 = 0x616D_7362;
const TAG_SELECT: u64 = 0x616D_7373;

/// Options of [`mfpt_ams`].
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct AmsOptions {
    /// Particles per AMS run (>= 2).
    pub particles: u64,
    /// Independent AMS runs (>= 2, for the interval).
    pub runs: u64,
    /// Iteration cap per run (>= 1).
    pub max_iter: u64,
    /// Step cap per excursion (>= 1).
    pub max_excursion_steps: u64,
    /// Run seed.
    pub seed: u64,
    /// A return needs a previous exit from the kernel (see [`super::renewal`](mod@super::renewal)).
    pub require_exit: bool,
    /// Start states of the particles: the kernel's entrance distribution
    /// ([`super::entrance`]; particle `j` of run `r` from pool entry `r particles + j`).
    pub entrance: EntranceOptions,
}

impl Default for AmsOptions {
    fn default() -> Self {
        AmsOptions {
            particles: 100,
            runs: 8,
            max_iter: 1_000_000,
            max_excursion_steps: 100_000,
            seed: 0,
            require_exit: true,
            entrance: EntranceOptions::default(),
        }
    }
}

#[derive(Clone)]
struct Particle<P> {
    /// Running-maximum records: (score, process just after that heel strike).
    records: Vec<(f64, P)>,
    ex: Excursion,
}

/// Result of one AMS run.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct AmsRun {
    /// Estimate of p_f.
    pub p_f: f64,
    /// Iterations (levels).
    pub iterations: u64,
    /// Walking steps simulated.
    pub steps: u64,
    /// Initial excursions that returned, and their total length.
    pub init_returns: u64,
    /// Total steps of the returning initial excursions.
    pub init_return_steps: u64,
    /// Steps of each fallen particle of the final population.
    pub fallen_steps: Vec<u64>,
    /// Fall reasons of the final population.
    pub reasons: BTreeMap<String, u64>,
    /// Censored excursions met (initial and branches).
    pub censored: u64,
    /// Whether the run stopped at max_iter.
    pub hit_max_iter: bool,
    /// Whether every particle was killed at a tied level (p_f estimate 0).
    pub extinct: bool,
}

fn simulate<P: StepProcess>(
    mut p: P,
    mut records: Vec<(f64, P)>,
    kernel: &Kernel,
    opts: &AmsOptions,
) -> Result<(Particle<P>, u64)> {
    let start = p.steps();
    let (rmax, _) = records
        .last()
        .map_or((f64::NEG_INFINITY, ()), |r| (r.0, ()));
    let left = rmax >= kernel.d0;
    let ex = continue_excursion(
        &mut p,
        kernel,
        left,
        rmax,
        opts.require_exit,
        opts.max_excursion_steps,
        |d, q| records.push((d, q.clone())),
    )?;
    let sim = ex.steps - start;
    Ok((Particle { records, ex }, sim))
}

/// One AMS run `run` (a pure function of `(seed, run)`).
pub fn ams_run<P: StepProcess>(
    proto: &P,
    pool: &EntrancePool,
    kernel: &Kernel,
    opts: &AmsOptions,
    run: u64,
) -> Result<AmsRun> {
    let n = opts.particles as usize;
    let mut steps = 0u64;
    let mut censored = 0u64;
    let init: Vec<(Particle<P>, u64)> = (0..opts.particles)
        .into_par_iter()
        .map(|j| {
            let start = pool.start(run * opts.particles + j);
            let mut p = proto.clone();
            p.reset(start, Stream::derive(opts.seed, &[TAG_INIT, run, j]))?;
            let d = kernel.distance(start);
            simulate(p.clone(), vec![(d, p)], kernel, opts)
        })
        .collect::<Result<_>>()?;
    let mut parts = Vec::with_capacity(n);
    let (mut init_returns, mut init_return_steps) = (0, 0);
    for (pt, s) in init {
        steps += s;
        match pt.ex.end {
            ExcursionEnd::Return => {
                init_returns += 1;
                init_return_steps += pt.ex.steps;
            }
            ExcursionEnd::Censored => censored += 1,
            ExcursionEnd::Fall(_) => {}
        }
        parts.push(pt);
    }
    let mut sel = Stream::derive(opts.seed, &[TAG_SELECT, run]).rng();
    let mut log_prod = 0.0f64;
    let mut iter = 0u64;
    let mut extinct = false;
    let mut hit_max_iter = false;
    loop {
        let z = parts
            .iter()
            .map(|p| p.ex.max_distance)
            .fold(f64::INFINITY, f64::min);
        if z == f64::INFINITY {
            break;
        }
        if iter >= opts.max_iter {
            hit_max_iter = true;
            break;
        }
        let killed: Vec<usize> = (0..n).filter(|&i| parts[i].ex.max_distance <= z).collect();
        let survivors: Vec<usize> = (0..n).filter(|&i| parts[i].ex.max_distance > z).collect();
        if survivors.is_empty() {
            extinct = true;
            break;
        }
        log_prod += (1.0 - killed.len() as f64 / n as f64).ln();
        for (k, &j) in killed.iter().enumerate() {
            let s = survivors[sel.random_range(0..survivors.len())];
            let src = &parts[s].records;
            let pt = match src.iter().position(|r| r.0 > z) {
                Some(idx) => {
                    let records: Vec<(f64, P)> = src[..=idx].to_vec();
                    let mut p = records[idx].1.clone();
                    p.reseed(Stream::derive(
                        opts.seed,
                        &[TAG_BRANCH, run, iter, k as u64],
                    ));
                    let (pt, sim) = simulate(p, records, kernel, opts)?;
                    steps += sim;
                    if pt.ex.end == ExcursionEnd::Censored {
                        censored += 1;
                    }
                    pt
                }
                // The survivor first exceeds z by falling: its copy has reached the target.
                None => parts[s].clone(),
            };
            parts[j] = pt;
        }
        iter += 1;
    }
    let (fallen_steps, reasons) = falls_of(parts.iter().map(|p| &p.ex));
    let p_f = if extinct {
        0.0
    } else {
        log_prod.exp() * fallen_steps.len() as f64 / n as f64
    };
    Ok(AmsRun {
        p_f,
        iterations: iter,
        steps,
        init_returns,
        init_return_steps,
        fallen_steps,
        reasons,
        censored,
        hit_max_iter,
        extinct,
    })
}

/// AMS MFPT estimate (module docs) of `proto` from `xi_l` with kernel `kernel`.
pub fn mfpt_ams<P: StepProcess>(
    proto: &P,
    xi_l: &[f64; NXI],
    kernel: &Kernel,
    opts: &AmsOptions,
) -> Result<MfptResult> {
    let run = EstimatorRun::start(
        proto,
        xi_l,
        opts.seed,
        &[
            ("particles", opts.particles, 2),
            ("runs", opts.runs, 2),
            ("max_iter", opts.max_iter, 1),
            ("max_excursion_steps", opts.max_excursion_steps, 1),
        ],
    )?;
    let pool = EntrancePool::build(
        proto,
        xi_l,
        kernel,
        &opts.entrance.at_most(opts.particles * opts.runs),
        opts.seed,
        opts.require_exit,
        opts.max_excursion_steps,
    )?;
    let runs: Vec<AmsRun> = (0..opts.runs)
        .into_par_iter()
        .map(|r| ams_run(proto, &pool, kernel, opts, r))
        .collect::<Result<_>>()?;
    Ok(combine(&runs, kernel, &pool, opts, run))
}

fn combine(
    runs: &[AmsRun],
    kernel: &Kernel,
    pool: &EntrancePool,
    opts: &AmsOptions,
    run: EstimatorRun,
) -> MfptResult {
    let nr = runs.len() as f64;
    let pooled = pool_runs(runs.iter().map(|r| {
        let f = &r.fallen_steps[..];
        (r.p_f, r.init_returns, r.init_return_steps, f, &r.reasons)
    }));
    let mut diag = pooled.diagnostics(kernel, pool);
    diag.insert("particles".into(), opts.particles as f64);
    diag.insert("runs".into(), nr);
    diag.insert(
        "levels_mean".into(),
        runs.iter().map(|r| r.iterations as f64).sum::<f64>() / nr,
    );
    diag.insert(
        "runs_hit_max_iter".into(),
        runs.iter().filter(|r| r.hit_max_iter).count() as f64,
    );
    let extinct = runs.iter().filter(|r| r.extinct).count();
    diag.insert("runs_extinct".into(), extinct as f64);
    run.finish(
        "rare_ams",
        (pooled.estimate, pooled.ci),
        pooled.tally(
            opts.particles * opts.runs,
            runs.iter().map(|r| r.censored).sum(),
            pool,
            runs.iter().map(|r| r.steps).sum(),
        ),
        diag,
        vec![
            format!("kernel: {}", kernel.source),
            entrance_note(pool),
            "score: kernel distance; AMS last-particle with ties; p_f from R independent runs"
                .into(),
            "MFPT = r n_l + n_f; 95% CI log-normal, delta method".into(),
            format!(
                "{extinct} of {} runs went extinct on tied levels (score does not anticipate \
                 falls); an estimate of infinity means no information",
                runs.len()
            ),
        ],
    )
}
