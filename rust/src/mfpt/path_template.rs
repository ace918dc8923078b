//! The path-template proposal of importance sampling: a hidden Markov change of measure of the
//! standardised slope draws that proposes a whole fall path, precursor slopes, kick and the
//! slopes after it, together.
//!
//! **Why.** At small texture the falls that carry `p_f` are not single large slopes. The
//! heaviest falls of Model B at sigma 0.0075 ([`super::fall_paths`], docs/MODEL.md section 9)
//! read, draw by draw, one to three downhill slopes of about 1 std, an uphill kick of 6.6-7.0
//! std, a slope of about -0.7 std and one of about +2 std, then the fall. A per-draw proposal,
//! even one that depends on the pre-impact state ([`super::state_tilt`]), draws the precursors
//! at their nominal rate and so spends most of its falls on direct kicks of about 9 std from
//! ordinary states, whose weights are e^17 smaller: the heavy falls are rare in its sample and
//! its weights heavy-tailed (`pareto_k` 0.8-1.1).
//!
//! **The measure.** A hidden phase `c_t` in `0..=L` per draw: `c = 0` draws from the base
//! measure `b` (the fitted mixture or state tilt, set before each draw as usual), `c = p >= 1`
//! from template entry `p - 1`, `(1 - DEFENSIVE) N(mu_{p-1}, s_{p-1}^2) + DEFENSIVE N(0, 1)`.
//! The phase is a Markov chain: from `0` or the last entry `L`, entry 1 follows with probability
//! `start`, else `0`; entry `p < L` is followed by `p + 1`. The first draw of an excursion starts
//! at entry `p` in `1..=kick + 1` (a template may have begun before the excursion) with
//! probability `start` each. The proposal of draw `t` is the predictive mixture
//! `q(e | e_<t) = sum_c pi_t(c) f_c(e)`, `pi_t` the phase's law given the draws so far (the
//! forward filter of the hidden chain); a draw picks `c` from `pi_t`, then `e` from `f_c`. Its
//! likelihood ratio `phi(e) / q(e | e_<t)` is exact whatever the template: the estimate is
//! unbiased, and since every component keeps a nominal share (`b` has one, the entries
//! `DEFENSIVE`), a draw weighs at most `1 / min(base share, DEFENSIVE)`.
//!
//! **Fitting** ([`PathTemplate::fit`]): cross-entropy on the falling excursions, weighted by
//! their likelihood ratios. Each fall is aligned at its largest draw (the kick, at least
//! [`KICK_MIN_STD`]); entry `r` of the template is the weighted mean and std of the draws `r -
//! kick` after it ([`PRECURSORS`] before, [`AFTER`] after), where the fall has them; `start` is
//! the weighted number of kicks per draw of the falls, clamped to `[START_MIN, START_MAX]`.
//! The template's entries are not independent: from the falls' weighted covariance over the
//! aligned window, each entry's mean is linear in the entries before it (`coef`), so that a kick
//! after steeper precursors is proposed lower, as the falls have it.
//!
//! **Where it goes** ([`super::importance::IsOptions::path_template`]): over the cross-entropy
//! mixture or the state tilt, fitted by `ce_updates` more cross-entropy iterations after the
//! pilot and refitted with the proposal before each doubling of a grown sample.
//!
//! **Measured** (Model B, docs/MODEL.md section 9): at sigma 0.0075 and 0.01, two to ten times
//! the effective falls of the state tilt alone at the same sample; the weights' tail is lighter
//! (`pareto_k` 0.6-0.8 where it read 0.8-1.1) but not light enough for `reliable` in most runs.

use super::tilt::log_add;
use crate::error::{HeadstabError, Result};

/// Template entries before the kick.
pub const PRECURSORS: usize = 3;
/// Template entries after the kick.
pub const AFTER: usize = 2;
/// A fall is fitted only if its largest draw is at least this (std units).
pub const KICK_MIN_STD: f64 = 3.0;
/// Nominal share of every template entry.
pub const DEFENSIVE: f64 = 0.1;
/// Bounds of the fitted per-draw start probability.
pub const START_MIN: f64 = 0.005;
/// See [`START_MIN`].
pub const START_MAX: f64 = 0.1;
/// Floor of an entry's std (std units). The fit is weighted by the falls' likelihood ratios,
/// which a few heavy falls dominate, so the fitted stds sit on this floor (Model B at sigma
/// 0.0075): it sets how far the template reaches beyond the falls it was fitted on. Chosen on
/// a first version without `coef` (seed 0, 20,000 final excursions: 10.8, 91.4 and 6.8
/// effective falls with floors 0.2, 0.4 and 0.6; seeds 1 and 4 read 4.3 and 3.1 at 0.4, 53.9
/// and 2.5 at 0.6): noisy, not tuned further.
pub const MIN_SCALE: f64 = 0.4;

/// A fall-path template (module docs): the per-draw probability that a template starts, and
/// the normal law of each of its entries (standardised units).
#[derive(Debug, Clone, PartialEq)]
pub struct PathTemplate {
    /// Probability that a template starts at a draw (after phase 0 or the last entry).
    pub start: f64,
    /// Means of the entries, in order.
    pub means: Vec<f64>,
    /// Stds of the entries (> 0), given the entries before them.
    pub scales: Vec<f64>,
    /// `coef[r][s]`: how entry `r`'s mean moves with entry `s < r`'s deviation from its mean
    /// (the conditional law of a Gaussian path; `coef[r]` has `r` entries).
    pub coef: Vec<Vec<f64>>,
    /// Index of the kick among the entries.
    pub kick: usize,
}

impl PathTemplate {
    /// Entries, a start probability in (0, 1), finite means, positive stds.
    pub fn check(&self) -> Result<()> {
        let ok = !self.means.is_empty()
            && self.means.len() == self.scales.len()
            && self.kick < self.means.len()
            && self.start > 0.0
            && self.start * (self.kick + 1) as f64 <= 0.5
            && self.coef.len() == self.means.len()
            && self
                .coef
                .iter()
                .enumerate()
                .all(|(r, c)| c.len() == r && c.iter().all(|x| x.is_finite()))
            && self.means.iter().all(|m| m.is_finite())
            && self.scales.iter().all(|s| s.is_finite() && *s > 0.0);
        if !ok {
            return Err(HeadstabError::arg(
                "path template",
                "entries with finite means and positive stds, a kick among them, and a start \
                 probability in (0, 0.5 / (kick + 1)]",
            ));
        }
        Ok(())
    }

    /// Number of entries `L`.
    pub fn len(&self) -> usize {
        self.means.len()
    }

    /// Whether it has no entry (never, once checked).
    pub fn is_empty(&self) -> bool {
        self.means.is_empty()
    }

    /// The phase law of an excursion's first draw (`pi_1`, `L + 1` entries).
    pub fn initial(&self) -> Vec<f64> {
        let mut pi = vec![0.0; self.len() + 1];
        for p in pi.iter_mut().skip(1).take(self.kick + 1) {
            *p = self.start;
        }
        pi[0] = 1.0 - self.start * (self.kick + 1) as f64;
        pi
    }

    /// The mean of entry `p` (0-based) drawn after `history`, the excursion's draws so far
    /// (the entries before it are its last `p` draws; those before the excursion count at their
    /// means).
    fn entry_mean(&self, p: usize, history: &[f64]) -> f64 {
        let n = history.len();
        let mut m = self.means[p];
        for (s, c) in self.coef[p].iter().enumerate() {
            if let Some(i) = (n + s).checked_sub(p) {
                m += c * (history[i] - self.means[s]);
            }
        }
        m
    }

    /// `ln(f_p(e) / phi(e))` of entry `p` (0-based) after `history` (in logs: far from the
    /// entry's mean the ratio of the densities over- or underflows).
    fn ln_entry_ratio(&self, p: usize, history: &[f64], e: f64) -> f64 {
        // ln N(e; mean, s^2) - ln phi(e): the normalising constants cancel (as in
        // `Tilt::log_ratio`)
        let s = self.scales[p];
        let u = (e - self.entry_mean(p, history)) / s;
        let ln_n_over_phi = 0.5 * e * e - 0.5 * u * u - s.ln();
        log_add((1.0 - DEFENSIVE).ln() + ln_n_over_phi, DEFENSIVE.ln())
    }

    /// Which component a draw takes, from the uniform `u`: `None` the base measure, `Some(p)`
    /// entry `p`.
    pub fn pick(&self, pi: &[f64], u: f64) -> Option<usize> {
        let mut acc = pi[0];
        if u < acc {
            return None;
        }
        for (p, w) in pi.iter().enumerate().skip(1) {
            acc += w;
            if u < acc {
                return Some(p - 1);
            }
        }
        None // rounding: u beyond the last weight
    }

    /// A draw of entry `p` after `history`: `z` standard normal, `v` uniform picks the
    /// defensive share.
    pub fn entry_draw(&self, p: usize, history: &[f64], z: f64, v: f64) -> f64 {
        if v < DEFENSIVE {
            z
        } else {
            self.entry_mean(p, history) + self.scales[p] * z
        }
    }

    /// For the draw `e` made after `history` under the phase law `pi`, with `ln_base_ratio =
    /// ln(b(e) / phi(e))`: its log likelihood ratio `ln phi(e) - ln q(e)`, and `pi` replaced by
    /// the next draw's phase law.
    pub fn observe(&self, pi: &mut [f64], history: &[f64], ln_base_ratio: f64, e: f64) -> f64 {
        let l = self.len();
        // the phase's posterior given this draw, in logs
        let mut post = vec![f64::NEG_INFINITY; l + 1];
        if pi[0] > 0.0 {
            post[0] = pi[0].ln() + ln_base_ratio;
        }
        for p in 1..=l {
            if pi[p] > 0.0 {
                post[p] = pi[p].ln() + self.ln_entry_ratio(p - 1, history, e);
            }
        }
        let ln_q = post.iter().fold(f64::NEG_INFINITY, |a, &b| log_add(a, b));
        let share = |x: f64| (x - ln_q).exp();
        // the next phase: after 0 or the last entry a template starts with probability `start`
        let free = share(post[0]) + share(post[l]);
        for p in (2..=l).rev() {
            pi[p] = share(post[p - 1]);
        }
        pi[1] = free * self.start;
        pi[0] = free * (1.0 - self.start);
        -ln_q
    }

    /// Cross-entropy fit (module docs) on falls `(weight, draws)` (weights on any common
    /// scale). `None` when no fall has a kick of at least [`KICK_MIN_STD`].
    pub fn fit(falls: &[(f64, &[f64])]) -> Option<PathTemplate> {
        let l = PRECURSORS + 1 + AFTER;
        let (mut sw, mut swm, mut sws) = (vec![0.0; l], vec![0.0; l], vec![0.0; l]);
        let (mut kicks, mut draws) = (0.0, 0.0);
        // the complete windows (every entry inside the fall), for the entries' covariance
        let mut windows: Vec<(f64, Vec<f64>)> = Vec::new();
        for &(w, d) in falls {
            if !(w.is_finite() && w > 0.0) || d.is_empty() {
                continue;
            }
            draws += w * d.len() as f64;
            let (k, &big) = d
                .iter()
                .enumerate()
                .max_by(|a, b| a.1.total_cmp(b.1))
                .expect("not empty");
            if big < KICK_MIN_STD {
                continue;
            }
            kicks += w;
            if k >= PRECURSORS && k + AFTER < d.len() {
                windows.push((w, d[k - PRECURSORS..=k + AFTER].to_vec()));
            }
            for r in 0..l {
                let Some(i) = (k + r).checked_sub(PRECURSORS) else {
                    continue;
                };
                if let Some(&e) = d.get(i) {
                    sw[r] += w;
                    swm[r] += w * e;
                    sws[r] += w * e * e;
                }
            }
        }
        if kicks <= 0.0 {
            return None;
        }
        let mut means = vec![0.0; l];
        let mut scales = vec![1.0; l];
        for r in 0..l {
            // an entry too few falls have (a template starts mostly at the excursion's first
            // draws) stays nominal
            if sw[r] > 0.2 * kicks {
                let m = swm[r] / sw[r];
                means[r] = m;
                scales[r] = (sws[r] / sw[r] - m * m)
                    .max(0.0)
                    .sqrt()
                    .clamp(MIN_SCALE, 2.0);
            }
        }
        let mut coef: Vec<Vec<f64>> = (0..l).map(|r| vec![0.0; r]).collect();
        let sw_full: f64 = windows.iter().map(|(w, _)| w).sum();
        if sw_full > 0.5 * kicks {
            // the conditional law of each entry given those before it, from the windows'
            // weighted covariance (ridge 1e-3 on the regressors)
            let mu: Vec<f64> = (0..l)
                .map(|r| windows.iter().map(|(w, x)| w * x[r]).sum::<f64>() / sw_full)
                .collect();
            let cov = nalgebra::DMatrix::from_fn(l, l, |a, b| {
                windows
                    .iter()
                    .map(|(w, x)| w * (x[a] - mu[a]) * (x[b] - mu[b]))
                    .sum::<f64>()
                    / sw_full
            });
            for r in 1..l {
                let mut a = cov.view((0, 0), (r, r)).into_owned();
                for i in 0..r {
                    a[(i, i)] += 1e-3;
                }
                let rhs = cov.view((0, r), (r, 1)).into_owned();
                let Some(b) = a.cholesky().map(|c| c.solve(&rhs)) else {
                    continue;
                };
                let var = cov[(r, r)] - (b.transpose() * &rhs)[(0, 0)];
                coef[r] = b.iter().copied().collect();
                means[r] = mu[r];
                scales[r] = var.max(0.0).sqrt().clamp(MIN_SCALE, 2.0);
            }
            means[0] = mu[0];
        }
        let start = (kicks / draws).clamp(START_MIN, START_MAX);
        let t = PathTemplate {
            start,
            means,
            scales,
            coef,
            kick: PRECURSORS,
        };
        t.check().ok().map(|_| t)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::{Rng, SeedableRng};
    use rand_chacha::ChaCha8Rng;
    use rand_distr::{Distribution, StandardNormal};

    fn template() -> PathTemplate {
        PathTemplate {
            start: 0.1,
            means: vec![-1.0, 3.0, 3.0],
            scales: vec![0.7, 0.5, 0.5],
            coef: vec![vec![], vec![-0.5], vec![0.0, 0.3]],
            kick: 1,
        }
    }

    /// Sequences of 6 draws under the template over a nominal base: the likelihood ratios have
    /// mean 1, and they estimate `P(e_2 + e_3 > 5.5)` of i.i.d. normals, exactly `Q(5.5 /
    /// sqrt 2)`, at a precision direct sampling would need a hundred times the draws for.
    #[test]
    fn observe_gives_exact_likelihood_ratios() {
        let t = template();
        t.check().unwrap();
        let mut rng = ChaCha8Rng::seed_from_u64(7);
        let n = 200_000;
        let (mut sum_w, mut sum_f, mut sum_f2) = (0.0, 0.0, 0.0);
        let mut fired = 0u64;
        for _ in 0..n {
            let mut pi = t.initial();
            let mut lw = 0.0;
            let mut d: Vec<f64> = Vec::with_capacity(6);
            for _ in 0..6 {
                let z: f64 = StandardNormal.sample(&mut rng);
                let (u, v): (f64, f64) = (rng.random(), rng.random());
                let e = match t.pick(&pi, u) {
                    None => z,
                    Some(p) => t.entry_draw(p, &d, z, v),
                };
                lw += t.observe(&mut pi, &d, 0.0, e);
                assert!((pi.iter().sum::<f64>() - 1.0).abs() < 1e-12);
                d.push(e);
            }
            let w = lw.exp();
            sum_w += w;
            if d[1] + d[2] > 5.5 {
                fired += 1;
                sum_f += w;
                sum_f2 += w * w;
            }
        }
        let nf = n as f64;
        let mean_w = sum_w / nf;
        assert!((mean_w - 1.0).abs() < 0.03, "E[W] = {mean_w}");
        let p = sum_f / nf;
        let se = ((sum_f2 / nf - p * p) / nf).sqrt();
        let exact = crate::mfpt::stats::normal_sf(5.5 / 2f64.sqrt());
        assert!(fired > 2_000, "the template proposes the event: {fired}");
        assert!(
            (p - exact).abs() < 4.0 * se,
            "p = {p} +- {se}, exact {exact}"
        );
        assert!(se / p < 0.2, "relative error {}", se / p);
    }

    /// The fit recovers where the falls' draws lie around their kick, and refuses kick-less
    /// falls.
    #[test]
    fn fit_aligns_the_falls_at_their_kick() {
        let a = [0.3, -1.0, -1.2, -0.8, 6.8, -0.7, 2.0];
        let b = [-1.2, -1.0, -1.0, 7.0, -0.5, 2.2];
        let falls: Vec<(f64, &[f64])> = vec![(1.0, &a), (1.0, &b)];
        let t = PathTemplate::fit(&falls).unwrap();
        assert_eq!(t.kick, PRECURSORS);
        assert!((t.means[PRECURSORS] - 6.9).abs() < 1e-12);
        assert!((t.means[PRECURSORS + 2] - 2.1).abs() < 1e-12);
        assert!((t.means[0] - (-1.1)).abs() < 1e-12);
        // two kicks in 13 draws, clamped
        assert_eq!(t.start, (2.0f64 / 13.0).clamp(START_MIN, START_MAX));
        let quiet = [0.1, 2.0, -0.5];
        assert!(PathTemplate::fit(&[(1.0, &quiet[..])]).is_none());
    }

    /// On synthetic falls whose kick is lower the more downhill their precursors were (kick =
    /// 7 + 0.6 (sum of precursors + 3) + N(0, 0.5^2)), the fit recovers that dependence as the
    /// kick's regression on its precursors, and the conditional std.
    #[test]
    fn fit_recovers_the_kicks_dependence_on_its_precursors() {
        let mut rng = ChaCha8Rng::seed_from_u64(3);
        let mut n = || -> f64 { StandardNormal.sample(&mut rng) };
        let paths: Vec<Vec<f64>> = (0..4000)
            .map(|_| {
                let pre: Vec<f64> = (0..3).map(|_| -1.0 + 0.5 * n()).collect();
                let kick = 7.0 + 0.6 * (pre.iter().sum::<f64>() + 3.0) + 0.5 * n();
                let mut d = vec![0.2 * n()];
                d.extend(pre);
                d.extend([kick, -0.7 + 0.5 * n(), 2.0 + 0.6 * n()]);
                d
            })
            .collect();
        let falls: Vec<(f64, &[f64])> = paths.iter().map(|d| (1.0, d.as_slice())).collect();
        let t = PathTemplate::fit(&falls).unwrap();
        for c in &t.coef[PRECURSORS] {
            assert!((c - 0.6).abs() < 0.05, "{:?}", t.coef[PRECURSORS]);
        }
        assert!(
            (t.scales[PRECURSORS] - 0.5).abs() < 0.03,
            "{}",
            t.scales[PRECURSORS]
        );
        assert!((t.means[PRECURSORS] - 7.0).abs() < 0.05);
        // the entries after the kick do not depend on it
        assert!(t.coef[PRECURSORS + 2].iter().all(|c| c.abs() < 0.1));
        assert!((t.scales[PRECURSORS + 2] - 0.6).abs() < 0.03);
    }

    /// Draws far from every entry's mean (a far state's base measure can propose slopes of tens
    /// of std): the likelihood ratio stays finite, within the defensive bound, and the phase law
    /// a probability vector.
    #[test]
    fn far_draws_keep_the_filter_finite() {
        let mut t = template();
        t.scales = vec![2.0, 2.0, 2.0];
        for e in [-60.0, -30.0, 0.0, 30.0, 60.0] {
            let mut pi = vec![0.2, 0.3, 0.3, 0.2];
            let lr = t.observe(&mut pi, &[40.0, -40.0], 0.0, e);
            assert!(
                lr.is_finite() && lr <= -(0.2f64 + 0.8 * DEFENSIVE).ln() + 1e-12,
                "{e}: {lr}"
            );
            assert!(pi.iter().all(|p| p.is_finite() && *p >= 0.0), "{e}: {pi:?}");
            assert!((pi.iter().sum::<f64>() - 1.0).abs() < 1e-12);
        }
    }
}
