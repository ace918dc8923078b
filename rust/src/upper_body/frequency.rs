//! Frequency responses of the linear cart model: Bode diagrams of the head angle and the cart
//! force per unit cart acceleration, and the frequency below which the head PD beats the rigid
//! trunk.

use serde::{Deserialize, Serialize};

use super::{StateSpace, OUT_FORCE, OUT_HEAD};
use crate::error::{HeadstabError, Result};

/// A Bode diagram of both outputs on a frequency grid.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Bode {
    /// Angular frequencies (rad/s).
    pub omega: Vec<f64>,
    /// |head angle / p''| (rad s^2 / m).
    pub head_mag: Vec<f64>,
    /// Phase of head angle / p'' (degrees, unwrapped).
    pub head_phase_deg: Vec<f64>,
    /// |f_t / p''| (kg: the apparent inertia).
    pub force_mag: Vec<f64>,
    /// Phase of f_t / p'' (degrees, unwrapped).
    pub force_phase_deg: Vec<f64>,
}

fn unwrap_deg(ph: &mut [f64]) {
    for k in 1..ph.len() {
        while ph[k] - ph[k - 1] > 180.0 {
            ph[k] -= 360.0;
        }
        while ph[k] - ph[k - 1] < -180.0 {
            ph[k] += 360.0;
        }
    }
}

/// The Bode diagram of `ss` at `omega` (rad/s, > 0).
pub fn bode(ss: &StateSpace, omega: &[f64]) -> Result<Bode> {
    let mut out = Bode {
        omega: omega.to_vec(),
        head_mag: vec![],
        head_phase_deg: vec![],
        force_mag: vec![],
        force_phase_deg: vec![],
    };
    for &w in omega {
        if !(w.is_finite() && w > 0.0) {
            return Err(HeadstabError::arg(
                "omega",
                "frequencies must be finite and > 0",
            ));
        }
        for (output, mag, phase) in [
            (OUT_HEAD, &mut out.head_mag, &mut out.head_phase_deg),
            (OUT_FORCE, &mut out.force_mag, &mut out.force_phase_deg),
        ] {
            let g = ss
                .frequency_response(output, w)
                .ok_or_else(|| HeadstabError::arg("omega", format!("{w} rad/s is a pole")))?;
            mag.push(g.norm());
            phase.push(g.arg().to_degrees());
        }
    }
    unwrap_deg(&mut out.head_phase_deg);
    unwrap_deg(&mut out.force_phase_deg);
    Ok(out)
}

/// `n` log-spaced frequencies from `lo` to `hi` (rad/s).
pub fn log_grid(lo: f64, hi: f64, n: usize) -> Vec<f64> {
    let n = n.max(2);
    (0..n)
        .map(|k| lo * (hi / lo).powf(k as f64 / (n - 1) as f64))
        .collect()
}

/// The lowest frequency (rad/s) in `[lo, hi]` at which the head PD (Model B, `b`) stops
/// stabilizing the head better than the rigid trunk (Model A, `a`): the first crossing of
/// `|beta_B / p''| = |alpha_A / p''|` going up from `lo` where B is better, located by bisection
/// on log-frequency to a relative 1e-10. `None` when B is not better at `lo` or never crosses.
pub fn head_pd_crossover(a: &StateSpace, b: &StateSpace, lo: f64, hi: f64) -> Option<f64> {
    let diff = |w: f64| -> Option<f64> {
        Some(
            b.frequency_response(OUT_HEAD, w)?.norm().ln()
                - a.frequency_response(OUT_HEAD, w)?.norm().ln(),
        )
    };
    if diff(lo)? >= 0.0 {
        return None;
    }
    let grid = log_grid(lo, hi, 2000);
    for k in 1..grid.len() {
        if diff(grid[k])? >= 0.0 {
            let (mut x0, mut x1) = (grid[k - 1].ln(), grid[k].ln());
            while x1 - x0 > 1e-10 {
                let xm = 0.5 * (x0 + x1);
                if diff(xm.exp())? < 0.0 {
                    x0 = xm;
                } else {
                    x1 = xm;
                }
            }
            return Some((0.5 * (x0 + x1)).exp());
        }
    }
    None
}
