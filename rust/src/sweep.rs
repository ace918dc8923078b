//! Random control parameters (MODEL.md section 11; the paper's section "Sensitivity to control
//! parameters" and its appendix table): viability and robustness of both walkers for gains drawn
//! uniformly in the paper's ranges.
//!
//! Sample `index` of a sweep seeded `seed` is a pure function of `(seed, index)`: its gains come
//! from [`Stream::derive`]`(seed, [GAINS_TAG, index])` and its rough-terrain slopes from
//! `(seed, [TERRAIN_TAG, index, episode])`, shared by Models A and B (common random numbers). So
//! a sweep may be cut into chunks of any size, evaluated on any number of threads or machines
//! and resumed anywhere: every sample's result is bit for bit the same.
//!
//! Per sample and model:
//! - viability: start on flat ground at the limit cycle of the *default* gains (the paper's
//!   initial state for every combination), walk up to `viability_steps` (100) steps; viable when
//!   no fall;
//! - robustness (viable samples, when asked): continue from the state after step 100 on rough
//!   terrain of texture `sigma` (0.03 rad; the appendix's "0.3 rad" is a typo for the main text's
//!   0.03): the first rough slope is the one drawn at heel strike 100. Count the heel strikes
//!   after step 100 until a fall, capped at `max_steps` (a capped episode is censored). With
//!   `episodes > 1` the episodes restart from the same state at step 100 on independent slopes.

use rand::Rng;
use rand_distr::{Distribution, StandardNormal};
use rayon::prelude::*;
use serde::{Deserialize, Serialize};

use crate::batch::cached_limit_cycle;
use crate::control::NeckDrive;
use crate::error::{HeadstabError, Result};
use crate::events::FallReason;
use crate::mfpt::Stream;
use crate::model::Model;
use crate::params::WalkerParams;
use crate::section::NXI;
use crate::terrain::SlopeSource;
use crate::walker::{Walker, WalkerState};

/// Names of the sampled gains, in draw order ([`WalkerParams`] field names).
pub const GAIN_NAMES: [&str; 7] = [
    "k_toe_p", "k_toe_d", "v_ref", "k_hip_p", "k_hip_d", "k_t_p", "k_t_d",
];

/// Uniform ranges (min, max) of the gains in [`GAIN_NAMES`] order: the paper's appendix table
/// ("The range of values for sampling random parameters"), SI units (N/m, N s/m, m/s, N m/rad,
/// N m s/rad, N m/rad, N m s/rad). The table's "3 2m/s" for v_ref reads 3 m/s.
pub const GAIN_RANGES: [(f64, f64); 7] = [
    (12_500.0, 150_000.0),
    (500.0, 6_000.0),
    (0.25, 3.0),
    (2.5, 30.0),
    (0.375, 4.5),
    (75.0, 600.0),
    (37.5, 300.0),
];

/// The impulse velocity (m/s) splitting low- and high-energy gaits (paper: 2 m/s).
pub const V_REF_SPLIT: f64 = 2.0;

/// Stream tag of the gain draws.
pub const GAINS_TAG: u64 = 0x6761_696e; // "gain"
/// Stream tag of the rough-terrain slopes.
pub const TERRAIN_TAG: u64 = 0x7465_7272; // "terr"

/// What a sweep evaluates.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct SweepOptions {
    /// Sweep seed.
    pub seed: u64,
    /// Flat-ground steps of the viability test (paper: 100).
    pub viability_steps: u64,
    /// Evaluate the robustness of viable samples.
    pub robustness: bool,
    /// Texture (rad) of the robustness test (paper: 0.03).
    pub sigma: f64,
    /// Step cap of one robustness episode (censored beyond).
    pub max_steps: u64,
    /// Robustness episodes per viable sample and model.
    pub episodes: u64,
}

impl Default for SweepOptions {
    fn default() -> Self {
        SweepOptions {
            seed: 0,
            viability_steps: 100,
            robustness: false,
            sigma: 0.03,
            max_steps: 100_000,
            episodes: 1,
        }
    }
}

impl SweepOptions {
    /// Check the options; the error names the first bad one.
    pub fn validate(&self) -> Result<()> {
        if self.viability_steps == 0 {
            return Err(HeadstabError::arg("viability_steps", "must be >= 1"));
        }
        crate::terrain::check_sigma(self.sigma)?;
        if self.max_steps == 0 {
            return Err(HeadstabError::arg("max_steps", "must be >= 1"));
        }
        if self.episodes == 0 {
            return Err(HeadstabError::arg("episodes", "must be >= 1"));
        }
        Ok(())
    }
}

/// The gains of sample `index` of a sweep seeded `seed`, in [`GAIN_NAMES`] order.
pub fn sample_gains(seed: u64, index: u64) -> [f64; 7] {
    let mut rng = Stream::derive(seed, &[GAINS_TAG, index]).rng();
    let mut g = [0.0; 7];
    for (k, (lo, hi)) in GAIN_RANGES.iter().enumerate() {
        let u: f64 = rng.random();
        g[k] = lo + (hi - lo) * u;
    }
    g
}

/// `base` with the gains of [`GAIN_NAMES`] replaced.
pub fn with_gains(base: &WalkerParams, gains: &[f64; 7]) -> Result<WalkerParams> {
    let mut p = base.clone();
    for (name, v) in GAIN_NAMES.iter().zip(gains) {
        p.set(name, *v)?;
    }
    p.validate()?;
    Ok(p)
}

/// One model's result on one sample.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct ModelOutcome {
    /// No fall in the viability steps.
    pub viable: bool,
    /// Flat-ground steps walked (the viability steps when viable).
    pub steps: u64,
    /// Why it fell on flat ground (None when viable).
    pub fall: Option<FallReason>,
    /// The stance toe's spring clamped to zero force in some flat-ground step (MODEL.md 5).
    pub liftoff: bool,
    /// Mean heel strikes after the viability steps before a fall, over the robustness episodes
    /// (capped episodes count their cap); NaN when not evaluated.
    pub robust_mean: f64,
    /// Robustness episodes that fell (the others hit the cap).
    pub robust_falls: u64,
    /// Robustness episodes run.
    pub robust_episodes: u64,
}

/// The result of one sample.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct SampleResult {
    /// Sample index.
    pub index: u64,
    /// Its gains, [`GAIN_NAMES`] order.
    pub gains: [f64; 7],
    /// Model A (rigid neck).
    pub a: ModelOutcome,
    /// Model B (head stabilization).
    pub b: ModelOutcome,
}

/// `sigma N(0, 1)` slopes from a ChaCha8 stream.
struct Slopes {
    sigma: f64,
    rng: rand_chacha::ChaCha8Rng,
}

impl SlopeSource for Slopes {
    fn next_slope(&mut self) -> f64 {
        let z: f64 = StandardNormal.sample(&mut self.rng);
        self.sigma * z
    }
}

/// The evaluator of a sweep: base parameters (everything but the sampled gains) and the start
/// states (the default gains' limit cycles).
#[derive(Debug, Clone)]
pub struct Sweep {
    /// Parameters of every sample but the sampled gains.
    pub base: WalkerParams,
    /// Options.
    pub opts: SweepOptions,
    /// Pre-impact start states of Models A and B: the limit cycles of `base`.
    pub start: [[f64; NXI]; 2],
}

impl Sweep {
    /// A sweep over `base` (its own gains give the start states).
    pub fn new(base: WalkerParams, opts: SweepOptions) -> Result<Self> {
        base.validate()?;
        opts.validate()?;
        let start = [
            cached_limit_cycle(Model::A, &base)?.xi,
            cached_limit_cycle(Model::B, &base)?.xi,
        ];
        Ok(Sweep { base, opts, start })
    }

    fn run_model(&self, model: Model, index: u64, params: &WalkerParams) -> Result<ModelOutcome> {
        let o = &self.opts;
        let walker = Walker::new(model, params.clone(), NeckDrive::PaperPd)?;
        let xi = self.start[if model == Model::A { 0 } else { 1 }];
        let mut st = walker.start_after_heel_strike(&xi, 0.0)?;
        let mut flat = crate::terrain::RoughTerrain::flat();
        let mut out = ModelOutcome {
            viable: false,
            steps: 0,
            fall: None,
            liftoff: false,
            robust_mean: f64::NAN,
            robust_falls: 0,
            robust_episodes: 0,
        };
        // the state before the last flat step: each robustness episode walks that step again
        // (deterministic) so that its heel strike draws the episode's first rough slope
        let mut before_last: Option<WalkerState> = None;
        for k in 0..o.viability_steps {
            if k + 1 == o.viability_steps {
                before_last = Some(st.clone());
            }
            match walker.walk_step(&mut st, &mut flat, None)? {
                Ok(r) => out.liftoff |= r.liftoff,
                Err(f) => {
                    out.steps = st.steps;
                    out.fall = Some(f.reason);
                    return Ok(out);
                }
            }
        }
        out.viable = true;
        out.steps = st.steps;
        if !o.robustness {
            return Ok(out);
        }
        let mut total = 0u64;
        for e in 0..o.episodes {
            let mut s = before_last.clone().expect("viability_steps >= 1");
            let mut terrain = Slopes {
                sigma: o.sigma,
                rng: Stream::derive(o.seed, &[TERRAIN_TAG, index, e]).rng(),
            };
            // the 100th step again (deterministic), its heel strike drawing the first slope
            if let Err(f) = walker.walk_step(&mut s, &mut terrain, None)? {
                return Err(HeadstabError::UnexpectedFall {
                    during: format!("replaying the last flat step of sample {index}"),
                    reason: f.reason,
                });
            }
            let mut walked = 0u64;
            let mut fell = false;
            while walked < o.max_steps {
                match walker.walk_step(&mut s, &mut terrain, None)? {
                    Ok(_) => walked += 1,
                    Err(_) => {
                        fell = true;
                        break;
                    }
                }
            }
            total += walked;
            out.robust_falls += u64::from(fell);
        }
        out.robust_episodes = o.episodes;
        out.robust_mean = total as f64 / o.episodes as f64;
        Ok(out)
    }

    /// Evaluate sample `index`.
    pub fn evaluate(&self, index: u64) -> Result<SampleResult> {
        let gains = sample_gains(self.opts.seed, index);
        let params = with_gains(&self.base, &gains)?;
        Ok(SampleResult {
            index,
            gains,
            a: self.run_model(Model::A, index, &params)?,
            b: self.run_model(Model::B, index, &params)?,
        })
    }

    /// Evaluate samples `first .. first + count` in parallel (rayon), in index order.
    pub fn evaluate_range(&self, first: u64, count: u64) -> Result<Vec<SampleResult>> {
        first
            .checked_add(count)
            .ok_or_else(|| HeadstabError::arg("count", "first + count overflows"))?;
        (first..first + count)
            .into_par_iter()
            .map(|i| self.evaluate(i))
            .collect()
    }

    /// Evaluate the given sample indices in parallel, in the given order.
    pub fn evaluate_indices(&self, indices: &[u64]) -> Result<Vec<SampleResult>> {
        indices.par_iter().map(|&i| self.evaluate(i)).collect()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn gains_are_uniform_in_the_paper_ranges() {
        // coverage: each gain's draws fill its range with the uniform mean and variance
        let n = 20_000;
        let draws: Vec<[f64; 7]> = (0..n).map(|i| sample_gains(7, i)).collect();
        for k in 0..7 {
            let (lo, hi) = GAIN_RANGES[k];
            let xs: Vec<f64> = draws.iter().map(|g| (g[k] - lo) / (hi - lo)).collect();
            assert!(xs.iter().all(|&u| (0.0..1.0).contains(&u)));
            let mean = xs.iter().sum::<f64>() / n as f64;
            let var = xs.iter().map(|u| (u - mean) * (u - mean)).sum::<f64>() / n as f64;
            // 5 sigma of the sample mean of U(0,1): 5 sqrt(1/12/n)
            assert!(
                (mean - 0.5).abs() < 5.0 * (1.0 / 12.0 / n as f64).sqrt(),
                "{k}: {mean}"
            );
            assert!((var - 1.0 / 12.0).abs() < 0.005, "{k}: {var}");
        }
        // pure function of (seed, index); different seeds differ
        assert_eq!(sample_gains(7, 123), sample_gains(7, 123));
        assert_ne!(sample_gains(7, 123), sample_gains(8, 123));
    }

    #[test]
    fn default_gains_are_viable_for_both_walkers() {
        // the paper's own gains walk 100 steps from their limit cycle
        let sweep = Sweep::new(WalkerParams::default(), SweepOptions::default()).unwrap();
        let p = WalkerParams::default();
        for model in [Model::A, Model::B] {
            let o = sweep.run_model(model, 0, &p).unwrap();
            assert!(
                o.viable && o.steps == 100 && o.fall.is_none(),
                "{model:?}: {o:?}"
            );
        }
    }

    #[test]
    fn chunking_and_threads_do_not_change_results() {
        let opts = SweepOptions {
            seed: 3,
            viability_steps: 20,
            robustness: true,
            max_steps: 200,
            ..SweepOptions::default()
        };
        let sweep = Sweep::new(WalkerParams::default(), opts).unwrap();
        let whole = sweep.evaluate_range(0, 12).unwrap();
        let mut parts = sweep.evaluate_range(0, 5).unwrap();
        parts.extend(sweep.evaluate_indices(&[5, 6, 7, 8, 9, 10, 11]).unwrap());
        let pool = rayon::ThreadPoolBuilder::new()
            .num_threads(1)
            .build()
            .unwrap();
        let serial = pool.install(|| sweep.evaluate_range(0, 12).unwrap());
        // bitwise: NaN-aware comparison through the serialized form
        let j = |v: &Vec<SampleResult>| serde_json::to_string(v).unwrap();
        assert_eq!(j(&whole), j(&parts));
        assert_eq!(j(&whole), j(&serial));
    }

    #[test]
    fn robustness_continues_the_viability_run() {
        // sigma = 0: the robustness episode is flat walking and hits the cap for a viable sample
        let opts = SweepOptions {
            viability_steps: 10,
            robustness: true,
            sigma: 0.0,
            max_steps: 30,
            ..SweepOptions::default()
        };
        let sweep = Sweep::new(WalkerParams::default(), opts).unwrap();
        let p = WalkerParams::default();
        let o = sweep.run_model(Model::B, 0, &p).unwrap();
        assert!(o.viable);
        assert_eq!(
            (o.robust_mean, o.robust_falls, o.robust_episodes),
            (30.0, 0, 1)
        );
        // and it is the uninterrupted flat walk: 10 + 30 steps of the same walker
        let walker = Walker::new(Model::B, p, NeckDrive::PaperPd).unwrap();
        let mut st = walker
            .start_after_heel_strike(&sweep.start[1], 0.0)
            .unwrap();
        let out = walker
            .walk(&mut st, &mut crate::terrain::RoughTerrain::flat(), 40, None)
            .unwrap();
        assert!(out.fall.is_none() && out.steps.len() == 40);
    }

    #[test]
    fn bad_options_are_named() {
        let bad = SweepOptions {
            episodes: 0,
            ..SweepOptions::default()
        };
        assert!(matches!(
            Sweep::new(WalkerParams::default(), bad),
            Err(HeadstabError::InvalidArgument { name, .. }) if name == "episodes"
        ));
    }
}
