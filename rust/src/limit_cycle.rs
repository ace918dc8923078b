//! Limit cycle of the step-to-step map on flat ground, its Floquet multipliers, and the paper's
//! random-start averaging method as a cross-check (MODEL.md section 7).

use nalgebra::DMatrix;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rayon::prelude::*;
use serde::{Deserialize, Serialize};

use crate::error::{HeadstabError, Result};
use crate::model::Model;
use crate::section::{free_components, NXI};
use crate::terrain::RoughTerrain;
use crate::walker::Walker;

/// The paper's Table "value of the limit-cycle state" in [`crate::section::SECTION_NAMES`] order.
/// Model A's gamma, beta entries are those of alpha (rigid neck). Used only as a starting guess
/// and for comparison, never as a result.
pub fn paper_table(model: Model) -> [f64; NXI] {
    match model {
        Model::A => [
            6.23e-1, -2.64e-1, 1.58, 0.0, -2.88e-2, -2.83e-1, -2.88e-2, -2.83e-1, -2.88e-2,
            -2.83e-1, -1.12e-2, 1.53e-2,
        ],
        Model::B => [
            5.17e-1, 1.07, 1.32, 0.0, -2.89e-2, -2.77e-1, -2.60e-2, -6.60e-2, -4.49e-3, -1.32e-2,
            -1.28e-2, 4.40e-3,
        ],
    }
}

/// Options of the Newton solver.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct NewtonOptions {
    /// Stop when the max-norm of `S(xi) - xi` is below this.
    pub tol: f64,
    /// Largest number of Newton iterations.
    pub max_iter: usize,
    /// Relative finite-difference step of the Jacobian.
    pub fd_step: f64,
}

impl Default for NewtonOptions {
    fn default() -> Self {
        NewtonOptions {
            tol: 1e-11,
            max_iter: 30,
            fd_step: 1e-6,
        }
    }
}

/// A fixed point of the step-to-step map and the gait it describes.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct LimitCycle {
    /// Which model.
    pub model: Model,
    /// Pre-impact state on the cycle, paper order.
    pub xi: [f64; NXI],
    /// Max-norm of `S(xi) - xi` at the returned point.
    pub residual: f64,
    /// Newton iterations used.
    pub iterations: usize,
    /// Duration of one step (s).
    pub step_period: f64,
    /// Distance between successive stance toes (m).
    pub step_length: f64,
    /// Mean forward speed (m/s).
    pub speed: f64,
    /// Floquet multipliers (eigenvalues of dS/dxi on the free components), as (re, im), sorted by
    /// decreasing modulus.
    pub floquet: Vec<(f64, f64)>,
    /// Their moduli, decreasing.
    pub floquet_moduli: Vec<f64>,
    /// The Jacobian dS/dxi on the free components (row-major), central differences.
    pub jacobian: Vec<Vec<f64>>,
}

fn embed(model: Model, base: &[f64; NXI], z: &[f64]) -> [f64; NXI] {
    let mut xi = *base;
    for (k, &i) in free_components(model).iter().enumerate() {
        xi[i] = z[k];
    }
    xi[3] = 0.0;
    if model == Model::A {
        xi[6] = xi[4];
        xi[8] = xi[4];
        xi[7] = xi[5];
        xi[9] = xi[5];
    }
    xi
}

fn restrict(model: Model, xi: &[f64; NXI]) -> Vec<f64> {
    free_components(model).iter().map(|&i| xi[i]).collect()
}

/// A walker configured for fixed-point work: tighter event location, so that the map is smooth
/// to near machine precision and finite differences are clean.
fn precise(walker: &Walker) -> Walker {
    let mut w = walker.clone();
    w.dynamics.params.heel_strike_tol = w.dynamics.params.heel_strike_tol.min(1e-14);
    w
}

fn map_free(walker: &Walker, z: &[f64]) -> Result<Vec<f64>> {
    let model = walker.model();
    let xi = embed(model, &[0.0; NXI], z);
    let (res, out) = walker.step_map(&xi, 0.0)?;
    if let Some(f) = res.fall {
        return Err(HeadstabError::UnexpectedFall {
            during: "from a Newton trial state".into(),
            reason: f.reason,
        });
    }
    Ok(restrict(model, &out))
}

fn jacobian(walker: &Walker, z: &[f64], fd_step: f64) -> Result<DMatrix<f64>> {
    let n = z.len();
    let cols: Vec<Result<Vec<f64>>> = (0..n)
        .into_par_iter()
        .map(|j| {
            let h = fd_step * z[j].abs().max(0.1);
            let mut zp = z.to_vec();
            let mut zm = z.to_vec();
            zp[j] += h;
            zm[j] -= h;
            let fp = map_free(walker, &zp)?;
            let fm = map_free(walker, &zm)?;
            Ok((0..n).map(|i| (fp[i] - fm[i]) / (2.0 * h)).collect())
        })
        .collect();
    let mut jac = DMatrix::zeros(n, n);
    for (j, c) in cols.into_iter().enumerate() {
        let c = c?;
        for i in 0..n {
            jac[(i, j)] = c[i];
        }
    }
    Ok(jac)
}

fn max_abs(v: &[f64]) -> f64 {
    v.iter().fold(0.0, |m, x| m.max(x.abs()))
}

/// Newton's method on the free components of the section, from `guess` (paper order), with a
/// finite-difference Jacobian and step halving; then the Floquet multipliers and gait metrics.
pub fn find_limit_cycle(
    walker: &Walker,
    guess: &[f64; NXI],
    opts: &NewtonOptions,
) -> Result<LimitCycle> {
    let w = precise(walker);
    let model = w.model();
    let mut z = restrict(model, guess);
    let n = z.len();
    let fz = map_free(&w, &z)?;
    let mut r: Vec<f64> = (0..n).map(|i| fz[i] - z[i]).collect();
    let mut iterations = 0;
    while max_abs(&r) > opts.tol {
        if iterations >= opts.max_iter {
            return Err(HeadstabError::no_fixed_point(format!(
                "no convergence in {} iterations (residual {:.3e})",
                opts.max_iter,
                max_abs(&r)
            )));
        }
        iterations += 1;
        let js = jacobian(&w, &z, opts.fd_step)?;
        let a = js - DMatrix::identity(n, n);
        let rhs = nalgebra::DVector::from_iterator(n, r.iter().map(|v| -v));
        let delta = a
            .lu()
            .solve(&rhs)
            .ok_or_else(|| HeadstabError::no_fixed_point("singular Newton matrix"))?;
        let mut lam = 1.0;
        let base = max_abs(&r);
        let mut last_failure = None;
        loop {
            let zt: Vec<f64> = (0..n).map(|i| z[i] + lam * delta[i]).collect();
            match map_free(&w, &zt) {
                Ok(ft) => {
                    let rt: Vec<f64> = (0..n).map(|i| ft[i] - zt[i]).collect();
                    if max_abs(&rt) < base || lam < 1e-3 {
                        z = zt;
                        r = rt;
                        break;
                    }
                }
                // a stop request is not a trial state that fell: unwind at once
                Err(HeadstabError::Interrupted) => return Err(HeadstabError::Interrupted),
                Err(e) => last_failure = Some(Box::new(e)),
            }
            lam *= 0.5;
            if lam < 1e-4 {
                return Err(HeadstabError::NoFixedPoint {
                    reason: "line search failed (the walker falls near the guess)".into(),
                    cause: last_failure,
                });
            }
        }
    }
    let xi = embed(model, guess, &z);
    let (res, _) = w.step_map(&xi, 0.0)?;
    let js = jacobian(&w, &z, opts.fd_step)?;
    let eig = js.complex_eigenvalues();
    let mut floquet: Vec<(f64, f64)> = eig.iter().map(|c| (c.re, c.im)).collect();
    floquet.sort_by(|a, b| {
        let ma = a.0.hypot(a.1);
        let mb = b.0.hypot(b.1);
        mb.partial_cmp(&ma).unwrap_or(std::cmp::Ordering::Equal)
    });
    let floquet_moduli = floquet.iter().map(|c| c.0.hypot(c.1)).collect();
    let d = res.toe_displacement;
    let step_length = (d[0] * d[0] + d[1] * d[1]).sqrt();
    let jacobian = (0..n)
        .map(|i| (0..n).map(|j| js[(i, j)]).collect())
        .collect();
    Ok(LimitCycle {
        model,
        xi,
        residual: max_abs(&r),
        iterations,
        step_period: res.period,
        step_length,
        speed: d[0] / res.period,
        floquet,
        floquet_moduli,
        jacobian,
    })
}

/// The paper's limit cycle solved from its own table as the starting guess.
pub fn paper_limit_cycle(walker: &Walker) -> Result<LimitCycle> {
    find_limit_cycle(
        walker,
        &paper_table(walker.model()),
        &NewtonOptions::default(),
    )
}

/// Result of the paper's random-start method.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct RandomStartEstimate {
    /// Mean of the pre-impact states of steps `first..last` over the viable starts.
    pub mean: [f64; NXI],
    /// Standard deviation of those states.
    pub std: [f64; NXI],
    /// Starts tried.
    pub starts: usize,
    /// Starts that walked `last` steps without falling.
    pub viable: usize,
}

/// The paper's method: simulate on flat ground from `starts` states drawn uniformly in
/// `center +- half_width` (per component, paper order), and average the pre-impact states of steps
/// `first` (exclusive) to `last` (inclusive) of the starts that do not fall (paper: 400-500).
pub fn random_start_average(
    walker: &Walker,
    center: &[f64; NXI],
    half_width: &[f64; NXI],
    starts: usize,
    first: u64,
    last: u64,
    seed: u64,
) -> Result<RandomStartEstimate> {
    if last <= first {
        return Err(HeadstabError::arg("last", "must exceed `first`"));
    }
    let model = walker.model();
    let runs: Vec<Option<Vec<[f64; NXI]>>> = (0..starts)
        .into_par_iter()
        .map(|i| {
            let mut rng = ChaCha8Rng::seed_from_u64(seed);
            rng.set_stream(i as u64);
            let mut xi = *center;
            for k in 0..NXI {
                if half_width[k] > 0.0 {
                    xi[k] += rng.random_range(-half_width[k]..=half_width[k]);
                }
            }
            xi[3] = 0.0;
            let xi = embed(model, &xi, &restrict(model, &xi));
            let mut st = walker.start_after_heel_strike(&xi, 0.0).ok()?;
            let mut flat = RoughTerrain::flat();
            let mut kept = Vec::new();
            for step in 1..=last {
                match walker.walk_step(&mut st, &mut flat, None) {
                    Ok(Ok(r)) => {
                        if step > first {
                            kept.push(r.xi);
                        }
                    }
                    _ => return None,
                }
            }
            Some(kept)
        })
        .collect();
    let mut sum = [0.0; NXI];
    let mut sq = [0.0; NXI];
    let mut count = 0usize;
    let mut viable = 0usize;
    for states in runs.into_iter().flatten() {
        viable += 1;
        for s in states {
            count += 1;
            for k in 0..NXI {
                sum[k] += s[k];
                sq[k] += s[k] * s[k];
            }
        }
    }
    if count == 0 {
        return Err(HeadstabError::no_fixed_point(
            "no random start walked to the averaging window",
        ));
    }
    let mut mean = [0.0; NXI];
    let mut std = [0.0; NXI];
    for k in 0..NXI {
        mean[k] = sum[k] / count as f64;
        std[k] = (sq[k] / count as f64 - mean[k] * mean[k]).max(0.0).sqrt();
    }
    Ok(RandomStartEstimate {
        mean,
        std,
        starts,
        viable,
    })
}
