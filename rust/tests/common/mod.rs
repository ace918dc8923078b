//! Helpers shared by the integration tests.
#![allow(dead_code)]

use headstab::limit_cycle::{find_limit_cycle, paper_table, LimitCycle, NewtonOptions};
use headstab::{Model, NeckControl, Walker, WalkerParams};

/// The paper's walker with `dt` (s).
pub fn walker_dt(model: Model, dt: f64) -> Walker {
    Walker::new(
        model,
        WalkerParams {
            dt,
            ..WalkerParams::default()
        },
        NeckControl::PaperPd,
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
