//! The paper's renewal (limit-kernel) estimator, index typos fixed (MODEL.md section 9).
//!
//! Each excursion starts at xi_l on its own stream and ends at a fall, at a return into the
//! kernel, or at a step cap (censored, counted as exposure without a fall). A return is the
//! first heel strike inside the kernel after the excursion has been outside it at least once
//! (`require_exit`, the default; with the paper's tiny kernel the first step always leaves), or
//! simply the first heel strike inside (`require_exit = false`, the paper's literal test).
//!
//! `p_f = falls / excursions`, `r = (1 - p_f) / p_f`, `n_l` = mean steps of returning
//! excursions, `n_f` = mean steps of falling ones, `MFPT = r n_l + n_f`. That equals the ratio
//! `mean(L) / mean(F)` of excursion lengths `L` to fall indicators `F`; its interval is the
//! delta method on the log of the ratio. The renewal approximation (each return restarts exactly
//! at xi_l) is itself a bias, which shrinks with the kernel; measure it against [`super::direct`](mod@super::direct).
//! With [`RenewalOptions::entrance`] set to sample the kernel's entrance distribution
//! ([`super::entrance`]), excursions start from it instead and the bias goes (the paper's
//! restart stays the default here).

use std::collections::BTreeMap;

use rayon::prelude::*;
use serde::{Deserialize, Serialize};

use super::entrance::{entrance_note, EntranceOptions, EntrancePool};
use super::stats::{chi2_quantile, clustered_se, lognormal_ci95};
use super::{
    empty_reasons, EstimatorRun, Kernel, MfptResult, StepOutcome, StepProcess, Stream, Tally,
};
use crate::error::Result;
use crate::events::Fall;
use crate::section::NXI;

pub(crate) const TAG_RENEWAL: u64 = 0x7265_6E65;

/// Options of [`renewal()`].
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct RenewalOptions {
    /// Excursions (>= 1).
    pub excursions: u64,
    /// Step cap per excursion (>= 1).
    pub max_excursion_steps: u64,
    /// Run seed: excursion `i` uses `Stream::derive(seed, [TAG_RENEWAL, i])`.
    pub seed: u64,
    /// A return needs a previous exit from the kernel (module docs).
    pub require_exit: bool,
    /// Start states of the excursions: [`EntranceOptions::AT_CYCLE`] (the default, the paper's
    /// estimator: every excursion from `xi_l`) or the kernel's entrance distribution
    /// ([`super::entrance`]).
    pub entrance: EntranceOptions,
}

impl Default for RenewalOptions {
    fn default() -> Self {
        RenewalOptions {
            excursions: 2000,
            max_excursion_steps: 100_000,
            seed: 0,
            require_exit: true,
            entrance: EntranceOptions::AT_CYCLE,
        }
    }
}

/// How an excursion ended.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum ExcursionEnd {
    /// Back inside the kernel.
    Return,
    /// Fell.
    Fall(Fall),
    /// Hit the step cap.
    Censored,
}

/// One excursion: heel strikes (the return one included; before the fall for a fall).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Excursion {
    /// Heel strikes.
    pub steps: u64,
    /// How it ended.
    pub end: ExcursionEnd,
    /// Largest kernel distance reached (infinite for a fall).
    pub max_distance: f64,
}

/// Continue an excursion of `p` (already reset or branched) until return, fall or cap.
/// `on_record(distance, process)` sees every new running maximum of the distance. Each finished
/// excursion counts one unit of progress ([`crate::cancel::tick`]).
pub(crate) fn continue_excursion<P: StepProcess>(
    p: &mut P,
    kernel: &Kernel,
    left: bool,
    running_max: f64,
    require_exit: bool,
    max_steps: u64,
    on_record: impl FnMut(f64, &P),
) -> Result<Excursion> {
    let out = excursion_loop(
        p,
        kernel,
        left,
        running_max,
        require_exit,
        max_steps,
        on_record,
    );
    crate::cancel::tick();
    out
}

fn excursion_loop<P: StepProcess>(
    p: &mut P,
    kernel: &Kernel,
    mut left: bool,
    mut running_max: f64,
    require_exit: bool,
    max_steps: u64,
    mut on_record: impl FnMut(f64, &P),
) -> Result<Excursion> {
    loop {
        if p.steps() >= max_steps {
            return Ok(Excursion {
                steps: p.steps(),
                end: ExcursionEnd::Censored,
                max_distance: running_max,
            });
        }
        match p.step()? {
            StepOutcome::Fall(f) => {
                return Ok(Excursion {
                    steps: p.steps(),
                    end: ExcursionEnd::Fall(f),
                    max_distance: f64::INFINITY,
                })
            }
            StepOutcome::Step(xi) => {
                let d = kernel.distance(&xi);
                if d < kernel.d0 && (left || !require_exit) {
                    return Ok(Excursion {
                        steps: p.steps(),
                        end: ExcursionEnd::Return,
                        max_distance: running_max,
                    });
                }
                if d >= kernel.d0 {
                    left = true;
                }
                if d > running_max {
                    running_max = d;
                    on_record(d, p);
                }
            }
        }
    }
}

/// One excursion of `proto` from `xi_l` on `stream`.
pub fn run_excursion<P: StepProcess>(
    proto: &P,
    xi_l: &[f64; NXI],
    kernel: &Kernel,
    stream: Stream,
    require_exit: bool,
    max_steps: u64,
) -> Result<Excursion> {
    let mut p = proto.clone();
    excursion_from(&mut p, xi_l, kernel, stream, require_exit, max_steps)
}

/// Reset `p` at `start` on `stream` and run its excursion to a return, a fall or the cap (whether
/// it has left the kernel already is `start`'s distance); `p` is left at its end.
pub(crate) fn excursion_from<P: StepProcess>(
    p: &mut P,
    start: &[f64; NXI],
    kernel: &Kernel,
    stream: Stream,
    require_exit: bool,
    max_steps: u64,
) -> Result<Excursion> {
    p.reset(start, stream)?;
    let d = kernel.distance(start);
    continue_excursion(
        p,
        kernel,
        d >= kernel.d0,
        d,
        require_exit,
        max_steps,
        |_, _| {},
    )
}

/// The steps of each fall among `ex`, and the falls by reason (the last population of a
/// splitting run).
pub(crate) fn falls_of<'a>(
    ex: impl Iterator<Item = &'a Excursion>,
) -> (Vec<u64>, BTreeMap<String, u64>) {
    let mut reasons = empty_reasons();
    let mut steps = Vec::new();
    for e in ex {
        if let ExcursionEnd::Fall(f) = e.end {
            steps.push(e.steps);
            *reasons.entry(f.reason.name().to_string()).or_default() += 1;
        }
    }
    (steps, reasons)
}

/// Summary numbers of a set of excursions.
pub(crate) struct ExcursionStats {
    pub n: u64,
    pub falls: u64,
    pub returns: u64,
    pub censored: u64,
    pub steps: u64,
    pub n_l: f64,
    pub n_l_se: f64,
    pub n_f: f64,
    pub reasons: BTreeMap<String, u64>,
}

pub(crate) fn excursion_stats(ex: &[Excursion]) -> ExcursionStats {
    let mut s = ExcursionStats {
        n: ex.len() as u64,
        falls: 0,
        returns: 0,
        censored: 0,
        steps: 0,
        n_l: f64::NAN,
        n_l_se: f64::NAN,
        n_f: f64::NAN,
        reasons: empty_reasons(),
    };
    let mut ret = Vec::new();
    let mut fall_steps = 0u64;
    for e in ex {
        s.steps += e.steps;
        match e.end {
            ExcursionEnd::Return => {
                s.returns += 1;
                ret.push(e.steps as f64);
            }
            ExcursionEnd::Fall(f) => {
                s.falls += 1;
                fall_steps += e.steps;
                *s.reasons.entry(f.reason.name().to_string()).or_default() += 1;
            }
            ExcursionEnd::Censored => s.censored += 1,
        }
    }
    if !ret.is_empty() {
        let (m, v) = super::stats::mean_var(&ret);
        s.n_l = m;
        s.n_l_se = (v / ret.len() as f64).sqrt();
    }
    if s.falls > 0 {
        s.n_f = fall_steps as f64 / s.falls as f64;
    }
    s
}

/// Renewal MFPT estimate of `proto` from the limit cycle state `xi_l` with limit kernel `kernel`.
pub fn renewal<P: StepProcess>(
    proto: &P,
    xi_l: &[f64; NXI],
    kernel: &Kernel,
    opts: &RenewalOptions,
) -> Result<MfptResult> {
    let run = EstimatorRun::start(
        proto,
        xi_l,
        opts.seed,
        &[
            ("excursions", opts.excursions, 1),
            ("max_excursion_steps", opts.max_excursion_steps, 1),
        ],
    )?;
    let pool = EntrancePool::build(
        proto,
        xi_l,
        kernel,
        &opts.entrance.at_most(opts.excursions),
        opts.seed,
        opts.require_exit,
        opts.max_excursion_steps,
    )?;
    let ex: Vec<Excursion> = (0..opts.excursions)
        .into_par_iter()
        .map(|i| {
            run_excursion(
                proto,
                pool.start(i),
                kernel,
                Stream::derive(opts.seed, &[TAG_RENEWAL, i]),
                opts.require_exit,
                opts.max_excursion_steps,
            )
        })
        .collect::<Result<_>>()?;
    let s = excursion_stats(&ex);
    let n = s.n as f64;
    let lbar = s.steps as f64 / n;
    let fbar = s.falls as f64 / n;
    let (estimate, ci) = if s.falls == 0 {
        // p_f < chi2(2, .975) / (2 n) at 95 %: MFPT > mean(L) / that.
        (
            f64::INFINITY,
            (lbar * 2.0 * n / chi2_quantile(2.0, 0.975), f64::INFINITY),
        )
    } else {
        let r = lbar / fbar;
        // delta method on the ratio: the s.e. of mean(L - r F), clustered on the start states
        let u: Vec<f64> = ex
            .iter()
            .map(|e| e.steps as f64 - r * matches!(e.end, ExcursionEnd::Fall(_)) as u8 as f64)
            .collect();
        let se_u = if u.len() < 2 {
            0.0
        } else {
            clustered_se(&u, pool.clusters(u.len()))
        };
        let rel = se_u / fbar / r;
        (r, lognormal_ci95(r, rel, true))
    };
    let p_f = fbar;
    let mut diag = BTreeMap::new();
    diag.insert("p_f".into(), p_f);
    diag.insert("r".into(), (1.0 - p_f) / p_f);
    diag.insert("n_l".into(), s.n_l);
    diag.insert("n_f".into(), s.n_f);
    diag.insert("returns".into(), s.returns as f64);
    diag.insert("mean_excursion_steps".into(), lbar);
    diag.insert("d0".into(), kernel.d0);
    diag.insert("entrance_states".into(), pool.len() as f64);
    diag.insert("entrance_generations".into(), pool.generations as f64);
    Ok(run.finish(
        "renewal",
        (estimate, ci),
        Tally {
            episodes: s.n,
            falls: s.falls,
            censored: s.censored,
            total_steps: s.steps + pool.steps,
            fall_reasons: s.reasons,
        },
        diag,
        vec![
            format!("kernel: {}", kernel.source),
            entrance_note(&pool),
            format!(
                "return rule: {}",
                if opts.require_exit {
                    "first heel strike inside the kernel after an exit"
                } else {
                    "first heel strike inside the kernel"
                }
            ),
            "MFPT = r n_l + n_f = mean(L)/mean(F); 95% CI: delta method on log".into(),
        ],
    ))
}
