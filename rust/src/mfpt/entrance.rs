//! The limit kernel's entrance distribution: where the excursions of [`super::renewal`](mod@super::renewal) come
//! back into the kernel, the start states of the excursions the renewal-type estimators simulate.
//!
//! The renewal identity `MFPT = E[L] / P(F)` (excursion length `L`, fall indicator `F`) is exact
//! for a chain that regenerates: every excursion must start from the distribution the returns
//! arrive with. Restarting every excursion at the limit cycle `xi_l` (the paper's estimator) is
//! an approximation, and a biased one: the returns land anywhere in the kernel (an ellipsoid of
//! a few stationary standard deviations), where a fall is more likely than from its centre.
//! Measured on Model B at sigma 0.02: importance sampling from `xi_l` reads 6.4 % above a direct
//! Monte Carlo value of 6000 episodes, its intervals covering that value in 11 of 20 seeds.
//!
//! [`EntrancePool::build`] samples the entrance distribution by running `states` independent
//! chains of `generations` consecutive untilted excursions: chain `j` starts at `xi_l`, and each
//! excursion (stream `(seed, TAG_ENTRANCE, j, g)`) starts where the previous one returned; a
//! chain whose excursion falls or hits the step cap restarts at `xi_l` (so the pool follows the
//! quasi-stationary entrance law, conditioned on not falling, which is what a long walk that has
//! not fallen yet sees). Entry `j` of the pool is chain `j`'s last return state. The kernel map
//! contracts fast (its Floquet moduli are below 0.5), so a few generations forget the start:
//! [`DEFAULT_GENERATIONS`] is 3. With `generations = 0` the pool is `xi_l` alone (the paper's
//! restart). An estimator running `n` excursions uses at most `n` entries
//! ([`EntranceOptions::at_most`]); excursion `i` starts at entry `i mod states`; the estimators'
//! standard errors are clustered on the pool entry ([`super::stats::clustered_se`]), so the
//! randomness of the pool is in their intervals.

use rayon::prelude::*;
use serde::{Deserialize, Serialize};

use super::renewal::{continue_excursion, ExcursionEnd};
use super::{check_count, Kernel, StepProcess, Stream};
use crate::error::Result;
use crate::section::NXI;

pub(crate) const TAG_ENTRANCE: u64 = 0x656E_7472;
/// Default chains (pool entries) of the entrance pool.
pub const DEFAULT_STATES: u64 = 2000;
/// Default excursions per chain (0: restart at the limit cycle, the paper's approximation).
pub const DEFAULT_GENERATIONS: u64 = 3;

/// How the start states of the excursions are drawn (module docs).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub struct EntranceOptions {
    /// Independent chains, one pool entry each (>= 1).
    pub states: u64,
    /// Untilted excursions per chain (0: every excursion starts at `xi_l`).
    pub generations: u64,
}

impl EntranceOptions {
    /// Every excursion starts at the limit cycle (the paper's renewal estimator).
    /// (`states` is kept at the default so that raising `generations` alone samples a pool.)
    pub const AT_CYCLE: EntranceOptions = EntranceOptions {
        states: DEFAULT_STATES,
        generations: 0,
    };
}

impl EntranceOptions {
    /// These options with at most `n` pool entries (an estimator running `n` excursions needs
    /// no more start states than that).
    pub fn at_most(self, n: u64) -> Self {
        EntranceOptions {
            states: self.states.min(n.max(1)),
            ..self
        }
    }
}

impl Default for EntranceOptions {
    fn default() -> Self {
        EntranceOptions {
            states: DEFAULT_STATES,
            generations: DEFAULT_GENERATIONS,
        }
    }
}

/// Sampled start states of the excursions, and what sampling them cost.
#[derive(Debug, Clone, PartialEq)]
pub struct EntrancePool {
    /// The start states (pre-impact sections, paper order); at least one.
    pub states: Vec<[f64; NXI]>,
    /// Walking steps simulated to build the pool.
    pub steps: u64,
    /// Pool excursions that fell (their chain restarted at `xi_l`).
    pub falls: u64,
    /// Pool excursions stopped by the step cap (their chain restarted at `xi_l`).
    pub censored: u64,
    /// Excursions per chain.
    pub generations: u64,
}

impl EntrancePool {
    /// The pool `{xi_l}`: every excursion starts on the limit cycle.
    pub fn at_cycle(xi_l: &[f64; NXI]) -> Self {
        EntrancePool {
            states: vec![*xi_l],
            steps: 0,
            falls: 0,
            censored: 0,
            generations: 0,
        }
    }

    /// Sample the entrance distribution of `kernel` under the untilted `proto` (module docs).
    /// Deterministic in `seed` whatever the thread count.
    pub fn build<P: StepProcess>(
        proto: &P,
        xi_l: &[f64; NXI],
        kernel: &Kernel,
        opts: &EntranceOptions,
        seed: u64,
        require_exit: bool,
        max_excursion_steps: u64,
    ) -> Result<Self> {
        check_count("entrance_states", opts.states, 1)?;
        if opts.generations == 0 {
            return Ok(Self::at_cycle(xi_l));
        }
        let chains: Vec<([f64; NXI], u64, u64, u64)> = (0..opts.states)
            .into_par_iter()
            .map(|j| -> Result<([f64; NXI], u64, u64, u64)> {
                let (mut x, mut steps, mut falls, mut censored) = (*xi_l, 0u64, 0u64, 0u64);
                for g in 0..opts.generations {
                    let mut p = proto.clone();
                    p.reset(&x, Stream::derive(seed, &[TAG_ENTRANCE, j, g]))?;
                    let d = kernel.distance(&x);
                    let ex = continue_excursion(
                        &mut p,
                        kernel,
                        d >= kernel.d0,
                        d,
                        require_exit,
                        max_excursion_steps,
                        |_, _| {},
                    )?;
                    steps += ex.steps;
                    x = match ex.end {
                        ExcursionEnd::Return => p.section(),
                        ExcursionEnd::Fall(_) => {
                            falls += 1;
                            *xi_l
                        }
                        ExcursionEnd::Censored => {
                            censored += 1;
                            *xi_l
                        }
                    };
                }
                Ok((x, steps, falls, censored))
            })
            .collect::<Result<_>>()?;
        Ok(EntrancePool {
            steps: chains.iter().map(|c| c.1).sum(),
            falls: chains.iter().map(|c| c.2).sum(),
            censored: chains.iter().map(|c| c.3).sum(),
            states: chains.into_iter().map(|c| c.0).collect(),
            generations: opts.generations,
        })
    }

    /// The start state of excursion `i`: entry `i mod len`.
    pub fn start(&self, i: u64) -> &[f64; NXI] {
        &self.states[(i % self.states.len() as u64) as usize]
    }

    /// Pool entries (the clusters of the estimators' standard errors).
    pub fn len(&self) -> usize {
        self.states.len()
    }

    /// Independent clusters among `n` excursions started from the pool: `n` for the pool at
    /// the cycle (a fixed start shares nothing random), else one per entry.
    pub fn clusters(&self, n: usize) -> usize {
        if self.generations == 0 {
            n
        } else {
            self.len()
        }
    }

    /// Always false (a pool has at least one entry).
    pub fn is_empty(&self) -> bool {
        self.states.is_empty()
    }

    /// Mean kernel distance of the entries (0 for the pool at the cycle).
    pub fn mean_distance(&self, kernel: &Kernel) -> f64 {
        self.states.iter().map(|x| kernel.distance(x)).sum::<f64>() / self.len() as f64
    }
}

/// The note the estimators attach to their result: where the excursions started.
pub(crate) fn entrance_note(pool: &EntrancePool) -> String {
    if pool.generations == 0 {
        "excursions start at the limit cycle (the paper's renewal approximation)".into()
    } else {
        format!(
            "excursions start from {} entrance states ({} untilted excursions per chain); \
             standard errors clustered on them",
            pool.len(),
            pool.generations
        )
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::mfpt::Ar1Process;

    fn ar1_kernel(rho: f64, sigma: f64) -> Kernel {
        // On the AR(1) chain of `chains.rs` the state is xi[0]; a kernel of one stationary std.
        let var = sigma * sigma / (1.0 - rho * rho);
        Kernel::new(vec![0], vec![0.0], &[vec![var]], 1.0, 0.0, "test").unwrap()
    }

    #[test]
    fn the_pool_at_the_cycle_is_the_cycle_and_generations_zero_builds_it() {
        let xi = [0.0; NXI];
        let p = Ar1Process::new(0.5, 0.3, 4.0).unwrap();
        let k = ar1_kernel(0.5, 0.3);
        let opts = EntranceOptions {
            states: 10,
            generations: 0,
        };
        let pool = EntrancePool::build(&p, &xi, &k, &opts, 1, true, 1000).unwrap();
        assert_eq!(pool, EntrancePool::at_cycle(&xi));
        assert_eq!(pool.start(7), &xi);
    }

    #[test]
    fn returns_land_inside_the_kernel_and_spread_like_its_stationary_law() {
        // AR(1) x' = rho x + s e: a return is a heel strike inside |x| < sd after an exit, so
        // the entries lie inside the kernel, and they are not all at the centre: their mean
        // squared distance is a sizeable fraction of the kernel's d0 = 1 (for a uniform-ish law
        // on (-1, 1) in std units, about 1/3).
        let (rho, s) = (0.5, 0.3);
        let p = Ar1Process::new(rho, s, 10.0).unwrap();
        let k = ar1_kernel(rho, s);
        let opts = EntranceOptions {
            states: 4000,
            generations: 3,
        };
        let pool = EntrancePool::build(&p, &[0.0; NXI], &k, &opts, 7, true, 10_000).unwrap();
        assert_eq!(pool.len(), 4000);
        assert!(pool.states.iter().all(|x| k.distance(x) < k.d0));
        let m = pool.mean_distance(&k);
        assert!(m > 0.2 && m < 0.5, "mean distance {m}");
        // deterministic in the seed
        let again = EntrancePool::build(&p, &[0.0; NXI], &k, &opts, 7, true, 10_000).unwrap();
        assert_eq!(pool, again);
    }
}
