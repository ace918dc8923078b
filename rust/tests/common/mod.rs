//! Helpers shared by the integration tests.
#![allow(dead_code)]

use headstab::limit_cycle::{find_limit_cycle, paper_table, LimitCycle, NewtonOptions};
use headstab::mfpt::direct::{run_one, Episode};
use headstab::mfpt::{Stream, WalkerProcess};
use headstab::{Integrator, Model, NeckDrive, Walker, WalkerParams};
use rayon::prelude::*;

/// The paper's walker under RK4 (the paper's scheme) at step `dt` (s).
pub fn walker_dt(model: Model, dt: f64) -> Walker {
    Walker::new(
        model,
        WalkerParams {
            dt,
            integrator: Integrator::Rk4,
            ..WalkerParams::default()
        },
        NeckDrive::PaperPd,
    )
    .unwrap()
}

/// Fixed point from the paper's table.
pub fn cycle(w: &Walker) -> LimitCycle {
    find_limit_cycle(w, &paper_table(w.model()), &NewtonOptions::default()).unwrap()
}

/// Max-norm distance of two section vectors.
pub fn dist(a: &[f64; 12], b: &[f64; 12]) -> f64 {
    a.iter().zip(b).fold(0.0, |m, (x, y)| m.max((x - y).abs()))
}

/// Episodes `0..n` of a run seeded `seed` on terrain of texture `sigma`, from `xi`, in parallel
/// (the direct MFPT estimator's episodes).
pub fn episodes(
    w: &Walker,
    xi: &[f64; 12],
    sigma: f64,
    seed: u64,
    n: u64,
    max: u64,
) -> Vec<Episode> {
    let p = WalkerProcess::new(w, sigma).unwrap();
    (0..n)
        .into_par_iter()
        .map(|i| run_one(&p, xi, Stream::episode(seed, i), max).unwrap())
        .collect()
}
pub mod kin;
