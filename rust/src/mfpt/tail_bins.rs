//! The log-tail histogram proposal of importance sampling: a change of measure of the
//! standardised slope draws that makes every large slope likely in proportion to its
//! hazard, so that the weight of a fall hardly depends on the threshold the state it came from
//! set.
//!
//! **Why.** At small texture a fall needs one slope beyond a threshold `t(xi)` that the state
//! sets (about 6-7 std at sigma 0.01 for Model B, [`super::threshold`]). Under a Gaussian kick
//! `N(m, s^2)` ([`super::tilt::Tilt`], fitted by cross-entropy) the likelihood ratio of a draw
//! `e` falls like `exp(-m e)`: a fall through a state whose threshold lies one kick width below
//! the kick's mean weighs hundreds of times the typical fall, and at sigma 0.01 such falls made
//! the weights heavy-tailed (Pareto index 0.6-0.8, intervals narrower than the seed-to-seed
//! spread). Here the kick density on a bin `[lo, hi]` of the tail is proportional to the
//! normal's hazard `lambda(e) = phi(e) / Q(e)`: `ln Q(e)` is uniform on the bin, so a
//! draw beyond any threshold `t` inside a bin of mass `c` weighs about `L Q(e) / c` (`L =
//! ln(Q(lo) / Q(hi))`), close to its own nominal tail probability `Q(t)` over `c / L`. Whatever
//! the threshold, the falls it causes carry weights within a bin's factor `Q(lo) / Q(hi)` of
//! one another; with the masses uniform over the bins spanning `[a, b]`, of total `c_total` on
//! one side, the relative second moment of `P(e > t)`'s estimate is about
//! `ln(Q(a) / Q(b)) / (2 c_total)` (on average over the bins) for every `t` in
//! `[a, b]` at once. More precisely, for a threshold in bin `j` it is about `L_j / (2 c_j)`
//! with `L_j` about the bin's edge times its width: it grows only linearly with the threshold
//! while `1 / Q(t)` grows like `exp(t^2 / 2)`.
//!
//! **The measure.** `q(e) = base phi(e) + sum_j up[j] h_j(e) + sum_j down[j] h_j(-e)` with
//! `h_j(e) = lambda(e) [lo_j <= e < hi_j] / L_j` a density on bin `j` (`edges` in std units,
//! `edges[j] = lo_j`, `edges[j + 1] = hi_j`, the same bins on both sides). The likelihood ratio
//! of a draw in up-bin `j` is `1 / (base + up[j] / (L_j Q(e)))`, of a draw outside every bin
//! `1 / base`: at most `1 / base` per draw (a defensive proposal). A kick draw picks its bin by
//! mass, then `Q(e) = Q(lo) exp(-v L)` with `v` uniform: inverse-CDF sampling, exact far into
//! the tail.
//!
//! **Fitting.** [`TailBins::fit`]: cross-entropy (weighted EM) over the draws of the falling
//! pilot excursions, weighted by their likelihood ratios: the new mass of a bin is the weighted
//! share of draws the bin's component is responsible for, `base` the rest (the kick mass
//! clamped to `[1e-3, 1 - min_base]`). The fit is then smoothed over two bins either way and
//! mixed with the log-tail-uniform profile at share [`FLOOR`] (defensive: a bin the pilot never
//! needed still proposes its slopes). Measured on Model B at sigma 0.0125: without the
//! smoothing the fit piled the mass into the bin `[4.5, 5)` std, and the few falls through
//! slopes of 5-5.5 std (states with a higher threshold) carried 14 % of the total weight.
//!
//! **Measured** (Model B; docs/MODEL.md section 9): better weights than the mixture at sigma
//! 0.02 (effective falls 590-720, Pareto index 0.32-0.38), agreeing with direct Monte Carlo at
//! 0.0175, no better than the mixture at 0.01, hence not the default ([`super::IsProposal`]).

use std::sync::Arc;

use super::stats::ln_normal_sf;
use super::tilt::{log_add, upper_tail_draw};
use crate::error::{HeadstabError, Result};

/// Share of the kick mass [`TailBins::fit`] keeps log-tail-uniform (proportional to each bin's
/// `L_j`).
pub const FLOOR: f64 = 0.05;
/// Half-width (bins) of the smoothing of a fit.
const SMOOTH_BINS: usize = 2;
/// Width of a bin (std units).
pub const BIN_STD: f64 = 0.5;
/// The lowest bin edge (std units): smaller draws are nominal under every fit.
pub const FIRST_EDGE_STD: f64 = 1.5;
/// The bins reach slopes of this size (rad; at least 8 std): Model B falls within one step from
/// its limit cycle beyond 0.21 rad ([`super::mesh`]), so larger slopes need no proposal.
pub const LAST_EDGE_RAD: f64 = 0.25;

/// The log-tail histogram proposal (module docs).
#[derive(Debug, Clone, PartialEq)]
pub struct TailBins {
    /// Weight of the nominal `N(0, 1)`.
    pub base: f64,
    /// Bin edges (std units, positive, increasing); bin `j` is `[edges[j], edges[j + 1])`.
    pub edges: Vec<f64>,
    /// Masses of the uphill bins (`e > 0`).
    pub up: Vec<f64>,
    /// Masses of the downhill bins (`e < 0`, mirrored).
    pub down: Vec<f64>,
    ln_q: Vec<f64>,
}

impl TailBins {
    /// Bins of [`BIN_STD`] from [`FIRST_EDGE_STD`] to `max(8, LAST_EDGE_RAD / sigma)` std, the
    /// kick mass `1 - base` spread evenly over them (equal masses per bin; inside each bin the
    /// density is log-tail-uniform).
    pub fn uniform_for_sigma(sigma: f64, base: f64) -> Result<TailBins> {
        if !(sigma.is_finite() && sigma > 0.0) {
            return Err(HeadstabError::arg(
                "sigma",
                format!("the tail-bin proposal needs a texture > 0, got {sigma}"),
            ));
        }
        let last = (LAST_EDGE_RAD / sigma).max(8.0);
        let n = ((last - FIRST_EDGE_STD) / BIN_STD).ceil() as usize;
        let edges: Vec<f64> = (0..=n)
            .map(|j| FIRST_EDGE_STD + BIN_STD * j as f64)
            .collect();
        TailBins::uniform(edges, base)
    }

    /// Bins on `edges`, the kick mass `1 - base` spread evenly.
    pub fn uniform(edges: Vec<f64>, base: f64) -> Result<TailBins> {
        let n = edges.len().saturating_sub(1);
        let c = if n > 0 {
            (1.0 - base) / (2 * n) as f64
        } else {
            0.0
        };
        let t = TailBins {
            base,
            ln_q: edges.iter().map(|&e| ln_normal_sf(e)).collect(),
            up: vec![c; n],
            down: vec![c; n],
            edges,
        };
        t.check()?;
        Ok(t)
    }

    /// Edges positive and increasing, at least one bin, masses >= 0 summing to 1 with `base`,
    /// `base > 0`.
    pub fn check(&self) -> Result<()> {
        let n = self.edges.len().saturating_sub(1);
        let total = self.base + self.up.iter().sum::<f64>() + self.down.iter().sum::<f64>();
        let ok = n >= 1
            && self.edges[0] > 0.0
            && self
                .edges
                .windows(2)
                .all(|w| w[1] > w[0] && w[1].is_finite())
            && self.up.len() == n
            && self.down.len() == n
            && self.base > 0.0
            && self.up.iter().chain(&self.down).all(|c| *c >= 0.0)
            && (total - 1.0).abs() < 1e-9;
        if !ok {
            return Err(HeadstabError::arg(
                "tail bins",
                "positive increasing edges, one mass per bin and side, masses >= 0 summing to 1 \
                 with a positive base",
            ));
        }
        Ok(())
    }

    /// The bin of `|e|`, if any.
    fn bin(&self, a: f64) -> Option<usize> {
        let n = self.up.len();
        if a < self.edges[0] || a >= self.edges[n] {
            return None;
        }
        let j = self.edges.partition_point(|&x| x <= a) - 1;
        Some(j.min(n - 1))
    }

    /// `ln L_j = ln(ln Q(lo_j) - ln Q(hi_j))`.
    fn ln_len(&self, j: usize) -> f64 {
        (self.ln_q[j] - self.ln_q[j + 1]).ln()
    }

    /// `ln(q(e) / phi(e))`: `ln(base + c_j / (L_j Q(|e|)))` in a bin, `ln base` outside.
    fn ln_density_ratio(&self, e: f64) -> f64 {
        let lb = self.base.ln();
        match self.bin(e.abs()) {
            Some(j) => {
                let c = if e > 0.0 { self.up[j] } else { self.down[j] };
                if c > 0.0 {
                    log_add(lb, c.ln() - self.ln_len(j) - ln_normal_sf(e.abs()))
                } else {
                    lb
                }
            }
            None => lb,
        }
    }

    /// `log N(e; 0, 1) - log q(e)` (the log likelihood ratio of one draw).
    pub fn log_ratio(&self, e: f64) -> f64 {
        -self.ln_density_ratio(e)
    }

    /// One draw from `q`: `z` the nominal draw, `u` picks the component, `v` in (0, 1] places a
    /// kick inside its bin.
    pub fn draw(&self, z: f64, u: f64, v: f64) -> f64 {
        if u < self.base {
            return z;
        }
        let mut acc = self.base;
        for (side, masses) in [(1.0, &self.up), (-1.0, &self.down)] {
            for (j, &c) in masses.iter().enumerate() {
                acc += c;
                if u < acc && c > 0.0 {
                    let len = self.ln_q[j] - self.ln_q[j + 1];
                    let e = upper_tail_draw(self.edges[j], (-v * len).exp())
                        .clamp(self.edges[j], self.edges[j + 1]);
                    return side * e;
                }
            }
        }
        z // rounding: u beyond the last mass
    }

    /// Cross-entropy update (module docs) from the falling excursions' draws with their
    /// likelihood weights (any common scale); `min_base` bounds `base` from below.
    pub fn fit(&self, elite: &[(f64, &[f64])], min_base: f64) -> TailBins {
        let n = self.up.len();
        let mut t = self.clone();
        let total: f64 = elite.iter().map(|(w, d)| w * d.len() as f64).sum();
        if total.is_nan() || total <= 0.0 {
            return t;
        }
        for _ in 0..50 {
            let (mut up, mut down) = (vec![0.0; n], vec![0.0; n]);
            for (w, draws) in elite {
                for &e in draws.iter() {
                    let Some(j) = t.bin(e.abs()) else { continue };
                    let c = if e > 0.0 { t.up[j] } else { t.down[j] };
                    if c <= 0.0 {
                        continue;
                    }
                    // responsibility of the bin's component: 1 - base phi / q
                    let r = 1.0 - (t.base.ln() - t.ln_density_ratio(e)).exp();
                    if e > 0.0 {
                        up[j] += w * r;
                    } else {
                        down[j] += w * r;
                    }
                }
            }
            let kick: f64 = (up.iter().sum::<f64>() + down.iter().sum::<f64>()) / total;
            let kick = kick.clamp(1e-3, 1.0 - min_base);
            let mass: f64 = up.iter().sum::<f64>() + down.iter().sum::<f64>();
            if mass.is_nan() || mass <= 0.0 {
                break; // no fall drew inside a bin: keep the proposal
            }
            let scale = kick / mass;
            let mut next = t.clone();
            for j in 0..n {
                next.up[j] = scale * up[j];
                next.down[j] = scale * down[j];
            }
            next.base = 1.0 - next.up.iter().sum::<f64>() - next.down.iter().sum::<f64>();
            let change = (next.base - t.base).abs()
                + next
                    .up
                    .iter()
                    .zip(&t.up)
                    .chain(next.down.iter().zip(&t.down))
                    .map(|(a, b)| (a - b).abs())
                    .sum::<f64>();
            t = next;
            if change < 1e-10 {
                break;
            }
        }
        t.defend();
        t
    }

    /// The defensive finish of a fit: each side's masses smoothed over `+-SMOOTH_BINS` bins
    /// (binomial kernel), so that a state whose threshold lies a bin or two beyond where the
    /// pilot's falls drew is still proposed at a comparable rate, then mixed with the
    /// log-tail-uniform profile (masses proportional to `L_j`) at share [`FLOOR`], which bounds
    /// the relative second moment at every threshold in the bins. The kick mass is kept.
    fn defend(&mut self) {
        let n = self.up.len();
        let lens: Vec<f64> = (0..n).map(|j| self.ln_q[j] - self.ln_q[j + 1]).collect();
        let len_total: f64 = 2.0 * lens.iter().sum::<f64>();
        let kick = 1.0 - self.base;
        let kernel = [1.0, 4.0, 6.0, 4.0, 1.0];
        for side in [&mut self.up, &mut self.down] {
            let mut sm = vec![0.0; n];
            for (j, &c) in side.iter().enumerate() {
                // mass beyond either end is reflected back so that it stays in the bins
                for (o, kw) in kernel.iter().enumerate() {
                    let i = j as i64 + o as i64 - SMOOTH_BINS as i64;
                    let i = if i < 0 {
                        -i - 1
                    } else if i >= n as i64 {
                        2 * n as i64 - i - 1
                    } else {
                        i
                    };
                    sm[i.clamp(0, n as i64 - 1) as usize] += c * kw / 16.0;
                }
            }
            for j in 0..n {
                side[j] = (1.0 - FLOOR) * sm[j] + FLOOR * kick * lens[j] / len_total;
            }
        }
        self.base = 1.0 - self.up.iter().sum::<f64>() - self.down.iter().sum::<f64>();
    }

    /// The kick mass of the uphill and the downhill bins.
    pub fn kick_masses(&self) -> (f64, f64) {
        (self.up.iter().sum(), self.down.iter().sum())
    }

    /// The lower edge (std units, signed) of the heaviest bin.
    pub fn heaviest_bin(&self) -> f64 {
        let (mut best, mut at) = (-1.0, f64::NAN);
        for (side, masses) in [(1.0, &self.up), (-1.0, &self.down)] {
            for (j, &c) in masses.iter().enumerate() {
                if c > best {
                    best = c;
                    at = side * self.edges[j];
                }
            }
        }
        at
    }
}

/// A shared proposal, as the noise sources hold it.
pub type SharedTailBins = Arc<TailBins>;

#[cfg(test)]
mod tests {
    use super::*;
    use crate::mfpt::stats::{ln_normal_sf, normal_sf};
    use rand::{Rng, SeedableRng};
    use rand_distr::{Distribution, StandardNormal};

    /// Importance sampling under the uniform log-tail proposal reproduces nominal tail
    /// probabilities over many orders of magnitude with the same sample (Q(3), Q(6), Q(9): the
    /// relative error bound of the module docs is threshold-free), draws land in their bins,
    /// and no weight exceeds `1 / base`.
    #[test]
    fn uniform_log_tail_proposal_estimates_every_tail_at_once() {
        let bins = TailBins::uniform_for_sigma(0.025, 0.9).unwrap(); // 1.5 .. 10 std
        assert_eq!(bins.edges.len(), 18);
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(11);
        let n = 200_000;
        let ts = [3.0, 6.0, 9.0, -4.5];
        let mut acc = [0.0f64; 4];
        let mut sq = [0.0f64; 4];
        let mut mean_e2 = 0.0;
        let mut w_max = 0.0f64;
        for _ in 0..n {
            let z: f64 = StandardNormal.sample(&mut rng);
            let (u, v): (f64, f64) = (rng.random(), 1.0 - rng.random::<f64>());
            let e = bins.draw(z, u, v);
            let w = bins.log_ratio(e).exp();
            w_max = w_max.max(w);
            mean_e2 += w * e * e;
            for (k, &t) in ts.iter().enumerate() {
                let hit = if t > 0.0 { e > t } else { e < t };
                if hit {
                    acc[k] += w;
                    sq[k] += w * w;
                }
            }
        }
        for (k, &t) in ts.iter().enumerate() {
            let p = acc[k] / n as f64;
            let se = ((sq[k] / n as f64 - p * p) / n as f64).sqrt();
            let truth = normal_sf(t.abs());
            assert!(
                (p - truth).abs() < 4.0 * se,
                "Q({t}): {p} +- {se}, truth {truth}"
            );
            // the module docs' bound at a threshold on a bin's lower edge: sqrt(L_j / (2 c_j n))
            // with c_j = 0.05 / 17 the bin's mass (L_j grows like the edge: 0.47 at 1.5, 4.6 at 9)
            let j = bins.bin(t.abs()).unwrap();
            let l_j = ln_normal_sf(bins.edges[j]) - ln_normal_sf(bins.edges[j + 1]);
            let bound = (l_j / (2.0 * 0.05 / 17.0 * n as f64)).sqrt();
            assert!(se / p < 1.15 * bound, "Q({t}) rel se {} > {bound}", se / p);
        }
        assert!((mean_e2 / n as f64 - 1.0).abs() < 0.02);
        assert!(w_max <= 1.0 / 0.9 * (1.0 + 1e-9), "{w_max}");
    }

    /// The fit moves the kick mass to the bins the falls' draws used (draws near 5 std, weighted
    /// equally), keeping the floor in every other bin.
    #[test]
    fn fit_concentrates_mass_where_the_falls_drew() {
        let bins = TailBins::uniform_for_sigma(0.025, 0.9).unwrap();
        let draws: Vec<Vec<f64>> = (0..200)
            .map(|i| vec![0.1 * (i % 7) as f64 - 0.3, 5.0 + 0.002 * i as f64, -0.5])
            .collect();
        let elite: Vec<(f64, &[f64])> = draws.iter().map(|d| (1.0, d.as_slice())).collect();
        let fit = bins.fit(&elite, 0.9);
        fit.check().unwrap();
        assert_eq!(fit.heaviest_bin(), 5.0);
        let (up, down) = fit.kick_masses();
        assert!(up > 10.0 * down, "{up} {down}");
        assert!(fit.down.iter().all(|&c| c > 0.0));
        assert!(fit.base >= 0.9 - 1e-12);
    }
}
