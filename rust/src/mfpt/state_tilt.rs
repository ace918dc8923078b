//! A state-dependent importance-sampling proposal fitted by cross-entropy on state features:
//! the defensive Gaussian mixture of [`super::tilt::Tilt`] whose kick means are linear in the
//! pre-impact state the slope is drawn in, with separate weights and coefficients near the
//! limit cycle and far from it.
//!
//! **Why.** At small texture a fall of Model B is one large slope (about 5 std at sigma 0.01)
//! met in a state whose fall threshold it nearly reaches, followed by a cascade of unlucky
//! slopes (`cargo run --release --example fall_profile`). The state-independent mixture puts
//! its kick at the average fall draw and leaves the continuation nominal: falls through states
//! with a lower threshold, or through a smaller kick and a luckier continuation, are rare under
//! it and carry the largest weights (Pareto index 0.6-0.9 at sigma 0.01). Here the kick mean
//! follows the state (`mean = beta . f(xi)`), so that a state with a lower threshold gets a
//! smaller kick, and the draws of the cascade (states far from the cycle) get their own,
//! fitted measure.
//!
//! **The measure.** Features `f(xi) = (1, z)`, `z = W (xi_K - m) / sqrt(d0)` the whitened
//! deviation from the kernel's centre on its components, in units of the kernel's radius
//! (`|z|^2` is the kernel's distance over its threshold `d0`, so below 1 inside the kernel;
//! `W` from the eigen-decomposition of its pseudo-inverse covariance; rank `r` features). A
//! state is *far* when `|z|^2` exceeds [`FAR_KERNELS`] (with the default kernel, `q = 4`
//! stationary Mahalanobis units, that is 16 units: beyond nearly all of the stationary law of
//! rank 4), else *near*. Each regime has its own `base N(0,1) + w+ N(beta+ . f,
//! s+^2) + w- N(beta- . f, s-^2)`; the likelihood ratio of a draw is at most `1 / base`
//! (defensive), with `base >= 0.9` near (so the many steps of a long excursion drift its
//! weight little) and `base >=` [`MIN_BASE_FAR`] far (the cascade is a few steps long).
//!
//! **Fitting.** [`StateTilt::fit`]: cross-entropy over the draws of the falling pilot
//! excursions, weighted by their likelihood ratios, by EM per regime: responsibilities, then
//! per kick a weighted ridge regression of the draws on the features ([`RIDGE`] on the slope
//! coefficients, none on the intercept) and the weighted residual spread (at least 0.3 std).
//! It starts from the fitted state-independent mixture ([`StateTilt::from_tilt`]), which is the
//! special case with zero slope coefficients. Unbiased whatever the fit: the fit shapes the
//! variance only.
//!
//! **Measured** (Model B, 2 cores; docs/MODEL.md section 9): its intervals cover direct Monte
//! Carlo like the mixture's at sigma 0.02 and 0.0175 (18 and 20 of 20 seeds); at sigma 0.01
//! five seeds of the growing default call read 1.37e8-1.61e8, pairwise overlapping, where the
//! mixture's spread over 1.33e8-2.56e8 with two disjoint intervals; at equal cost it had 2-5
//! times the mixture's effective falls there. The constants were chosen on three seeds at
//! sigma 0.01 (20 000 excursions): a far threshold of 2 or 8 kernels and a kick std floor of
//! 0.3 or 1.0 gave fewer effective falls than 4 and 0.8. On the AR(1) chain of
//! `rust/tests/mfpt_coverage.rs`, whose zero-variance kick is exactly linear in the state, its
//! intervals are 1.5 times narrower than the mixture's at the same sample.

use nalgebra::{DMatrix, DVector};

use super::kernel::Kernel;
use super::tilt::{Kick, Tilt};
use crate::error::{HeadstabError, Result};
use crate::section::NXI;

/// A state is far from the cycle when its kernel distance exceeds this many kernel thresholds
/// `d0`.
pub const FAR_KERNELS: f64 = 4.0;
/// Smallest nominal share near the cycle: the cross-entropy mixture's bound.
pub const MIN_BASE_NEAR: f64 = super::importance::MIN_BASE;
/// Smallest nominal share far from the cycle.
pub const MIN_BASE_FAR: f64 = 0.5;
/// Ridge penalty on the slope coefficients, relative to the responsibility mass of the kick.
pub const RIDGE: f64 = 0.005;
/// Smallest kick std (std units).
const MIN_SCALE: f64 = 0.8;
/// EM iterations per fit.
const EM_ITERS: usize = 40;

/// One kick whose mean is linear in the features.
#[derive(Debug, Clone, PartialEq)]
pub struct LinearKick {
    /// Mixture weight.
    pub weight: f64,
    /// Mean coefficients on `(1, z_1, .., z_r)` (std units).
    pub coef: Vec<f64>,
    /// Std (std units, > 0).
    pub scale: f64,
}

/// The measure of one regime: nominal share and two kicks.
#[derive(Debug, Clone, PartialEq)]
pub struct Regime {
    /// Weight of the nominal N(0, 1).
    pub base: f64,
    /// The kicks.
    pub kicks: [LinearKick; 2],
}

/// The state-dependent proposal (module docs).
#[derive(Debug, Clone, PartialEq)]
pub struct StateTilt {
    /// Section components of the features (the kernel's).
    indices: Vec<usize>,
    /// Centre on those components.
    mean: Vec<f64>,
    /// Whitening rows: `z_k = w[k] . (xi_K - mean)`.
    w: Vec<Vec<f64>>,
    /// Far threshold on `|z|^2` (kernel thresholds).
    pub far_distance: f64,
    /// Near (index 0) and far (index 1) measures.
    pub regimes: [Regime; 2],
}

/// A fall's draws for [`StateTilt::fit`]: its likelihood-ratio weight, the pre-impact states the
/// draws were made in and the draws.
pub type FitSample<'a> = (f64, &'a [[f64; NXI]], &'a [f64]);

impl StateTilt {
    /// The state-independent mixture `tilt` as a state tilt on `kernel`'s features (both
    /// regimes equal, zero slope coefficients).
    pub fn from_tilt(tilt: &Tilt, kernel: &Kernel) -> Result<Self> {
        tilt.check()?;
        let n = kernel.indices.len();
        let c = DMatrix::from_fn(n, n, |i, j| kernel.c[i][j]);
        let eig = c.symmetric_eigen();
        let lmax = eig.eigenvalues.max();
        let mut w = Vec::new();
        for k in 0..n {
            let l = eig.eigenvalues[k];
            if l > 1e-12 * lmax {
                let s = (l / kernel.d0).sqrt();
                w.push(eig.eigenvectors.column(k).iter().map(|v| v * s).collect());
            }
        }
        if w.is_empty() {
            return Err(HeadstabError::arg("kernel", "kernel covariance has rank 0"));
        }
        let r = w.len();
        let regime = || Regime {
            base: tilt.base,
            kicks: tilt.kicks.map(|k| {
                let mut coef = vec![0.0; r + 1];
                coef[0] = k.mean;
                LinearKick {
                    weight: k.weight,
                    coef,
                    scale: k.scale,
                }
            }),
        };
        Ok(StateTilt {
            indices: kernel.indices.clone(),
            mean: kernel.mean.clone(),
            w,
            far_distance: FAR_KERNELS,
            regimes: [regime(), regime()],
        })
    }

    /// This proposal carried to a texture `1 / factor` times its own (`factor = sigma_from /
    /// sigma_to > 0`, the rungs of [`super::importance::SigmaLadder`]) so that it proposes the
    /// same slopes in radians from the same states: the features' whitening times `factor`
    /// (the kernel's covariance scales with the texture squared, so a state's `z` grows by
    /// `factor`), the kicks' intercepts times `factor` (a mean in std units), the far
    /// threshold on `|z|^2` times `factor^2`; the slope coefficients, weights and kick stds
    /// (std units) unchanged. Small-noise large deviations behind it: a fall's most likely
    /// slopes, in radians, do not depend on the texture, and the optimal proposal is the
    /// nominal draw shifted onto them, its spread in std units 1.
    pub fn transported(&self, factor: f64) -> Result<StateTilt> {
        if !(factor.is_finite() && factor > 0.0) {
            return Err(HeadstabError::arg(
                "factor",
                format!("must be finite and > 0, got {factor}"),
            ));
        }
        let mut t = self.clone();
        for row in &mut t.w {
            row.iter_mut().for_each(|v| *v *= factor);
        }
        for g in &mut t.regimes {
            for k in &mut g.kicks {
                k.coef[0] *= factor;
            }
        }
        t.far_distance *= factor * factor;
        Ok(t)
    }

    /// Number of features (1 + rank).
    pub fn features_len(&self) -> usize {
        self.w.len() + 1
    }

    /// The features `(1, z)` of `xi`.
    pub fn features(&self, xi: &[f64; NXI]) -> Vec<f64> {
        let dev: Vec<f64> = self
            .indices
            .iter()
            .zip(&self.mean)
            .map(|(&i, m)| xi[i] - m)
            .collect();
        let mut f = Vec::with_capacity(self.w.len() + 1);
        f.push(1.0);
        for row in &self.w {
            f.push(row.iter().zip(&dev).map(|(a, b)| a * b).sum());
        }
        f
    }

    /// Regime index of features `f` (0 near, 1 far).
    fn regime_of(&self, f: &[f64]) -> usize {
        let d: f64 = f[1..].iter().map(|z| z * z).sum();
        (d > self.far_distance) as usize
    }

    /// The mixture a slope drawn in the pre-impact state `xi` comes from.
    pub fn tilt_at(&self, xi: &[f64; NXI]) -> Tilt {
        let f = self.features(xi);
        let g = &self.regimes[self.regime_of(&f)];
        let mean = |k: &LinearKick| k.coef.iter().zip(&f).map(|(a, b)| a * b).sum::<f64>();
        Tilt {
            base: g.base,
            kicks: [0, 1].map(|c| Kick {
                weight: g.kicks[c].weight,
                mean: mean(&g.kicks[c]),
                scale: g.kicks[c].scale,
            }),
        }
    }

    /// Cross-entropy update (module docs) on the falls `elite`; a regime no fall drew in keeps
    /// its measure. Each sample's states and draws must have equal lengths.
    pub fn fit(&self, elite: &[FitSample<'_>]) -> Result<StateTilt> {
        let nf = self.features_len();
        // per regime: (weight, features, draw)
        let mut data: [Vec<(f64, Vec<f64>, f64)>; 2] = [Vec::new(), Vec::new()];
        for &(w, states, draws) in elite {
            if states.len() != draws.len() {
                return Err(HeadstabError::arg(
                    "elite",
                    format!("{} states for {} draws", states.len(), draws.len()),
                ));
            }
            if !(w.is_finite() && w >= 0.0) {
                return Err(HeadstabError::arg("elite", format!("weight {w}")));
            }
            for (xi, &e) in states.iter().zip(draws) {
                let f = self.features(xi);
                data[self.regime_of(&f)].push((w, f, e));
            }
        }
        let mut next = self.clone();
        for (g, rows) in data.iter().enumerate() {
            let total: f64 = rows.iter().map(|r| r.0).sum();
            if total <= 0.0 {
                continue;
            }
            let min_base = if g == 0 { MIN_BASE_NEAR } else { MIN_BASE_FAR };
            let mut reg = next.regimes[g].clone();
            let mut resp: Vec<[f64; 3]> = Vec::with_capacity(rows.len());
            for _ in 0..EM_ITERS {
                let mut mass = [0.0f64; 3];
                // per kick: sum r f f^T (row-major) and sum r e f
                let mut xtx = [vec![0.0f64; nf * nf], vec![0.0f64; nf * nf]];
                let mut xty = [vec![0.0f64; nf], vec![0.0f64; nf]];
                resp.clear();
                for (w, f, e) in rows {
                    let mut l = [f64::NEG_INFINITY; 3];
                    if reg.base > 0.0 {
                        l[0] = reg.base.ln() - 0.5 * e * e;
                    }
                    for c in 0..2 {
                        let k = &reg.kicks[c];
                        if k.weight > 0.0 {
                            let m: f64 = k.coef.iter().zip(f).map(|(a, b)| a * b).sum();
                            let u = (e - m) / k.scale;
                            l[c + 1] = k.weight.ln() - 0.5 * u * u - k.scale.ln();
                        }
                    }
                    let top = l.iter().cloned().fold(f64::NEG_INFINITY, f64::max);
                    let z: f64 = l.iter().map(|x| (x - top).exp()).sum();
                    let r: [f64; 3] = [0, 1, 2].map(|c| w * (l[c] - top).exp() / z);
                    for c in 0..3 {
                        mass[c] += r[c];
                    }
                    for c in 0..2 {
                        let rc = r[c + 1];
                        if rc == 0.0 {
                            continue;
                        }
                        for i in 0..nf {
                            let ri = rc * f[i];
                            xty[c][i] += (rc * e) * f[i];
                            for j in 0..nf {
                                xtx[c][i * nf + j] += ri * f[j];
                            }
                        }
                    }
                    resp.push(r);
                }
                let base = (mass[0] / total).clamp(min_base, 0.999);
                let kick_mass = mass[1] + mass[2];
                for c in 0..2 {
                    if mass[c + 1] <= 1e-300 * total {
                        reg.kicks[c].weight = 0.0;
                        continue;
                    }
                    // the weight is updated even if the regression below fails
                    reg.kicks[c].weight = (1.0 - base) * mass[c + 1] / kick_mass;
                    let mut a = DMatrix::from_row_slice(nf, nf, &xtx[c]);
                    for i in 1..nf {
                        a[(i, i)] += RIDGE * mass[c + 1];
                    }
                    let b = DVector::from_column_slice(&xty[c]);
                    let Some(beta) = a.cholesky().map(|ch| ch.solve(&b)) else {
                        continue;
                    };
                    let mut ss = 0.0;
                    for ((_, f, e), r) in rows.iter().zip(&resp) {
                        let m: f64 = beta.iter().zip(f).map(|(a, b)| a * b).sum();
                        ss += r[c + 1] * (e - m) * (e - m);
                    }
                    reg.kicks[c] = LinearKick {
                        weight: reg.kicks[c].weight,
                        coef: beta.iter().cloned().collect(),
                        scale: (ss / mass[c + 1]).max(MIN_SCALE * MIN_SCALE).sqrt(),
                    };
                }
                let kicks: f64 = reg.kicks.iter().map(|k| k.weight).sum();
                reg.base = 1.0 - kicks;
            }
            next.regimes[g] = reg;
        }
        Ok(next)
    }

    /// Size of the largest slope coefficient of each regime's heavier kick (std units per unit
    /// whitened deviation; 0 for a state-independent tilt).
    pub fn largest_slope_coefficients(&self) -> [f64; 2] {
        self.regimes.clone().map(|g| {
            let k = if g.kicks[0].weight >= g.kicks[1].weight {
                &g.kicks[0]
            } else {
                &g.kicks[1]
            };
            k.coef[1..].iter().fold(0.0f64, |m, c| m.max(c.abs()))
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::mfpt::process::Stream;
    use crate::mfpt::tilt::TiltedNormal;
    use rand::Rng;

    fn kernel() -> Kernel {
        // two components, independent, std 0.5 and 2
        Kernel::new(
            vec![0, 1],
            vec![1.0, -1.0],
            &[vec![0.25, 0.0], vec![0.0, 4.0]],
            4.0,
            0.0,
            "test",
        )
        .unwrap()
    }

    fn state(z: [f64; 2]) -> [f64; NXI] {
        let mut xi = [0.0; NXI];
        xi[0] = 1.0 + 0.5 * z[0];
        xi[1] = -1.0 + 2.0 * z[1];
        xi
    }

    /// The features are the whitened deviation: their squared norm is the kernel distance over
    /// its threshold.
    #[test]
    fn features_whiten_the_kernel_distance() {
        let k = kernel();
        let st = StateTilt::from_tilt(&Tilt::IDENTITY, &k).unwrap();
        for z in [[0.3, -1.2], [2.0, 0.5], [-4.0, 3.0]] {
            let xi = state(z);
            let f = st.features(&xi);
            assert_eq!(f[0], 1.0);
            let d: f64 = f[1..].iter().map(|v| v * v).sum();
            let dk = k.distance(&xi) / k.d0;
            assert!((d - dk).abs() < 1e-12, "{d} vs {dk}");
        }
    }

    /// Fitted on draws whose kick mean depends linearly on the state, the cross-entropy update
    /// recovers that dependence (a hand-set truth, 40 000 draws), and a sample drawn under the
    /// fitted state tilt, reweighted, reproduces a nominal tail probability in each regime.
    #[test]
    fn fit_recovers_a_state_dependent_kick_and_stays_unbiased() {
        let k = kernel();
        let start = Tilt {
            base: 0.9,
            kicks: [
                Kick {
                    weight: 0.1,
                    mean: 3.0,
                    scale: 1.0,
                },
                Kick {
                    weight: 0.0,
                    mean: -3.0,
                    scale: 1.0,
                },
            ],
        };
        let st = StateTilt::from_tilt(&start, &k).unwrap();
        let mut rng = Stream::derive(5, &[1]).rng();
        let (mut states, mut draws) = (Vec::new(), Vec::new());
        for _ in 0..40_000 {
            let z = [rng.random_range(-1.5..1.5), rng.random_range(-1.5..1.5)];
            let xi = state(z);
            let f = st.features(&xi);
            // truth: 90 % of the draws nominal, 10 % from N(5 + 0.8 z_a, 1.2^2), where z_a is
            // the first whitened feature
            let e = if rng.random::<f64>() < 0.9 {
                rand_distr::Distribution::sample(&rand_distr::StandardNormal, &mut rng)
            } else {
                5.0 + 0.8 * f[1]
                    + 1.2
                        * rand_distr::Distribution::<f64>::sample(
                            &rand_distr::StandardNormal,
                            &mut rng,
                        )
            };
            states.push(xi);
            draws.push(e);
        }
        let fit = st.fit(&[(1.0, &states, &draws)]).unwrap();
        let near = &fit.regimes[0];
        assert!((near.base - 0.9).abs() < 0.01, "{}", near.base);
        let kick = &near.kicks[0];
        assert!((kick.coef[0] - 5.0).abs() < 0.1, "{:?}", kick.coef);
        assert!((kick.coef[1] - 0.8).abs() < 0.1, "{:?}", kick.coef);
        assert!(kick.coef[2].abs() < 0.1, "{:?}", kick.coef);
        assert!((kick.scale - 1.2).abs() < 0.1, "{}", kick.scale);
        // the far regime never saw a draw: unchanged
        assert_eq!(fit.regimes[1], st.regimes[1]);

        // unbiased: P(e > 4) = Q(4) = 3.167124e-5 in a near and a far state
        for z in [[1.0, -0.5], [4.0, 2.0]] {
            let xi = state(z);
            let t = fit.tilt_at(&xi);
            let mut src = TiltedNormal::new(Stream::derive(9, &[z[0].to_bits()]), t);
            let n = 200_000;
            let mut acc = 0.0;
            for _ in 0..n {
                let before = src.log_w;
                let e = src.draw();
                acc += (src.log_w - before).exp() * (e > 4.0) as u8 as f64;
            }
            let q = acc / n as f64;
            assert!((q / 3.167_124e-5 - 1.0).abs() < 0.05, "{z:?}: {q}");
        }
    }

    /// Carried to another texture, the proposal proposes the same slopes in radians from the
    /// same states: at every state the kick means times the texture agree, and the regime
    /// (near or far) is the same. The kernel of the other texture is built from the covariance
    /// scaled by hand, not by [`Kernel::rescaled`], whose whitening the features would share.
    #[test]
    fn transported_proposes_the_same_slopes_in_radians() {
        let k = kernel();
        let (sigma_from, sigma_to) = (0.02, 0.008);
        let f = sigma_from / sigma_to;
        let from = StateTilt {
            regimes: [
                Regime {
                    base: 0.9,
                    kicks: [
                        LinearKick {
                            weight: 0.08,
                            coef: vec![4.0, 0.7, -0.3],
                            scale: 1.1,
                        },
                        LinearKick {
                            weight: 0.02,
                            coef: vec![-3.0, 0.2, 0.5],
                            scale: 0.9,
                        },
                    ],
                },
                Regime {
                    base: 0.6,
                    kicks: [
                        LinearKick {
                            weight: 0.3,
                            coef: vec![2.0, -0.4, 0.9],
                            scale: 1.0,
                        },
                        LinearKick {
                            weight: 0.1,
                            coef: vec![-1.0, 0.1, 0.1],
                            scale: 1.3,
                        },
                    ],
                },
            ],
            ..StateTilt::from_tilt(&Tilt::IDENTITY, &k).unwrap()
        };
        let to = from.transported(f).unwrap();
        // the kernel at the lower texture: covariance / f^2, built from scratch
        let k_to = Kernel::new(
            vec![0, 1],
            vec![1.0, -1.0],
            &[vec![0.25 / (f * f), 0.0], vec![0.0, 4.0 / (f * f)]],
            4.0,
            0.0,
            "test",
        )
        .unwrap();
        let fresh = StateTilt::from_tilt(&Tilt::IDENTITY, &k_to).unwrap();
        let mut regimes_seen = [0; 2];
        for z in [[0.3, -1.2], [2.0, 0.5], [-4.0, 3.0], [1.0, 1.0], [0.1, 0.0]] {
            let xi = state(z);
            // the features at the lower texture are the fresh kernel's (up to eigenvector
            // signs, so compare their norms)
            let d_to: f64 = to.features(&xi)[1..].iter().map(|v| v * v).sum();
            let d_fresh: f64 = fresh.features(&xi)[1..].iter().map(|v| v * v).sum();
            assert!((d_to / d_fresh - 1.0).abs() < 1e-12, "{d_to} vs {d_fresh}");
            let g = from.regime_of(&from.features(&xi));
            assert_eq!(g, to.regime_of(&to.features(&xi)), "{z:?}");
            regimes_seen[g] += 1;
            let (a, b) = (from.tilt_at(&xi), to.tilt_at(&xi));
            assert_eq!(a.base, b.base);
            for c in 0..2 {
                let (ka, kb) = (a.kicks[c], b.kicks[c]);
                assert!(
                    (sigma_from * ka.mean - sigma_to * kb.mean).abs() < 1e-12,
                    "{z:?}: {} rad vs {} rad",
                    sigma_from * ka.mean,
                    sigma_to * kb.mean
                );
                assert_eq!((ka.weight, ka.scale), (kb.weight, kb.scale));
            }
        }
        assert!(
            regimes_seen[0] > 0 && regimes_seen[1] > 0,
            "{regimes_seen:?}"
        );
        assert!(from.transported(0.0).is_err() && from.transported(f64::NAN).is_err());
    }

    #[test]
    fn bad_samples_are_named() {
        let st = StateTilt::from_tilt(&Tilt::IDENTITY, &kernel()).unwrap();
        let xi = [[0.0; NXI]; 2];
        assert!(st.fit(&[(1.0, &xi, &[0.0])]).is_err());
        assert!(st.fit(&[(f64::NAN, &xi, &[0.0, 1.0])]).is_err());
    }
}
