//! Coverage of the estimators' 95 % intervals on synthetic chains whose MFPT is known
//! independently of the estimators.
//!
//! Exact values:
//! - [`GeometricProcess`] with fall probability `p` per step: MFPT = (1 - p) / p (closed form).
//! - [`Ar1Process`] `x' = a x + sigma z`, falling when `|x'| > L`: the MFPT `m(x)` from `x`
//!   solves the first-passage integral equation `m(x) = int_{-L}^{L} phi_sigma(y - a x) (1 +
//!   m(y)) dy` (a Fredholm equation of the second kind), solved here by Nystrom discretisation
//!   with Gauss-Legendre quadrature, piecewise on `[-L, -k]`, `[-k, k]`, `[k, L]` (`k` the kernel
//!   radius), and checked for convergence by halving the number of nodes. The same discretisation
//!   of the two-phase excursion equations (before / after the first exit from the kernel) gives
//!   the renewal target `E[L] / P(fall)` of an excursion from 0, which differs from `m(0)` by
//!   the renewal approximation (returns restart at 0, not where they land); both are printed and
//!   their relative difference is asserted to be far below the intervals' relative width, so the
//!   coverage of `m(0)` is a test of the intervals, not of that approximation.
//!
//! Coverage band: with `n` independent runs whose intervals cover with probability 0.95, the
//! number covering is `X ~ Binomial(n, 0.95)`. For `n = 200` the band is `176 <= X <= 199`
//! (88 % to 99.5 %): exactly, `P(X < 176) = 2.6e-5` and `P(X = 200) = .95^200 = 3.5e-5`, so a
//! correct 95 % interval fails it with probability 6e-5. An interval whose real coverage is 85 %
//! still passes with probability 0.14, one at 80 % with 0.002; one covering 99.9 % of the time
//! passes with probability 0.18. The long measurement (2000 seeds, `#[ignore]`d) uses 92 % to
//! 98 % (`P(fail | 95 %) = 5e-9`; at 92.8 % it fails with probability 0.08, at 90 % it passes
//! with 0.001).
//! The runs use fixed seeds, so the tests are deterministic; the band is what makes a pass
//! meaningful.

// Dense linear algebra reads best with explicit indices (as in the crate).
#![allow(clippy::needless_range_loop)]

use headstab::mfpt::{
    direct, importance, mfpt_ams, rare_is, renewal, AmsOptions, Ar1Process, DirectOptions,
    GeometricProcess, IsGrowth, IsOptions, IsProposal, Kernel, MfptResult, RenewalOptions,
};
use std::time::Instant;

const XI0: [f64; 12] = [0.0; 12];
/// Seeds per coverage test.
const SEEDS: u64 = 200;
/// Lowest and highest accepted number of covering runs of [`SEEDS`] (88 % and 99.5 %).
const BAND: (u64, u64) = (176, 199);

/// Gauss-Legendre nodes and weights on [-1, 1] (Newton on the Legendre recurrence).
fn gauss_legendre(n: usize) -> (Vec<f64>, Vec<f64>) {
    let mut x = vec![0.0; n];
    let mut w = vec![0.0; n];
    for i in 0..n {
        let mut z = (std::f64::consts::PI * (i as f64 + 0.75) / (n as f64 + 0.5)).cos();
        let mut dp = 0.0;
        for _ in 0..100 {
            let (mut p0, mut p1) = (1.0, z);
            for k in 2..=n {
                let p2 = ((2 * k - 1) as f64 * z * p1 - (k - 1) as f64 * p0) / k as f64;
                p0 = p1;
                p1 = p2;
            }
            // p1 = P_n(z), p0 = P_{n-1}(z)
            dp = n as f64 * (z * p1 - p0) / (z * z - 1.0);
            let dz = p1 / dp;
            z -= dz;
            if dz.abs() < 1e-15 {
                break;
            }
        }
        x[i] = z;
        w[i] = 2.0 / ((1.0 - z * z) * dp * dp);
    }
    (x, w)
}

/// Quadrature nodes on `[lo, hi]`.
fn nodes(lo: f64, hi: f64, n: usize) -> Vec<(f64, f64)> {
    let (x, w) = gauss_legendre(n);
    let (c, h) = (0.5 * (hi + lo), 0.5 * (hi - lo));
    x.iter()
        .zip(&w)
        .map(|(&x, &w)| (c + h * x, h * w))
        .collect()
}

/// Solve the dense system `a v = b` by Gaussian elimination with partial pivoting.
fn solve(mut a: Vec<Vec<f64>>, mut b: Vec<f64>) -> Vec<f64> {
    let n = b.len();
    for c in 0..n {
        let p = (c..n)
            .max_by(|&i, &j| a[i][c].abs().total_cmp(&a[j][c].abs()))
            .unwrap();
        a.swap(c, p);
        b.swap(c, p);
        for r in c + 1..n {
            let f = a[r][c] / a[c][c];
            if f != 0.0 {
                for k in c..n {
                    a[r][k] -= f * a[c][k];
                }
                b[r] -= f * b[c];
            }
        }
    }
    let mut v = vec![0.0; n];
    for r in (0..n).rev() {
        let s: f64 = (r + 1..n).map(|k| a[r][k] * v[k]).sum();
        v[r] = (b[r] - s) / a[r][r];
    }
    v
}

/// Exact values of the AR(1) chain `x' = a x + sigma z`, `|x'| > lim` a fall, kernel `|x| < k`:
/// `(m(0), renewal target E[L] / P(fall) of an excursion from 0)`, by Nystrom with `n` nodes per
/// piece.
fn ar1_exact(a: f64, sigma: f64, lim: f64, k: f64, n: usize) -> (f64, f64) {
    let phi = |y: f64, x: f64| {
        let u = (y - a * x) / sigma;
        (-0.5 * u * u).exp() / (sigma * (2.0 * std::f64::consts::PI).sqrt())
    };
    let inner = nodes(-k, k, n);
    let outer: Vec<(f64, f64)> = nodes(-lim, -k, n)
        .into_iter()
        .chain(nodes(k, lim, n))
        .collect();
    let all: Vec<(f64, f64)> = inner.iter().chain(&outer).copied().collect();
    // survival probability P(|y| <= lim | x), by the same quadrature
    let stay = |x: f64| all.iter().map(|&(y, w)| w * phi(y, x)).sum::<f64>();

    // m = K (1 + m) on all nodes.
    let na = all.len();
    let mut mat = vec![vec![0.0; na]; na];
    let mut rhs = vec![0.0; na];
    for (i, &(xi, _)) in all.iter().enumerate() {
        for (j, &(yj, wj)) in all.iter().enumerate() {
            mat[i][j] = (i == j) as u8 as f64 - wj * phi(yj, xi);
        }
        rhs[i] = stay(xi);
    }
    let m = solve(mat, rhs);
    let m0 = all
        .iter()
        .zip(&m)
        .map(|(&(y, w), mj)| w * phi(y, 0.0) * (1.0 + mj))
        .sum::<f64>();

    // Phase 2 (after the exit, outside the kernel): l2 = stay + K_out l2, f2 = 1 - stay + K_out f2.
    let no = outer.len();
    let mut mat = vec![vec![0.0; no]; no];
    for (i, &(xi, _)) in outer.iter().enumerate() {
        for (j, &(yj, wj)) in outer.iter().enumerate() {
            mat[i][j] = (i == j) as u8 as f64 - wj * phi(yj, xi);
        }
    }
    let l2 = solve(mat.clone(), outer.iter().map(|&(x, _)| stay(x)).collect());
    let f2 = solve(mat, outer.iter().map(|&(x, _)| 1.0 - stay(x)).collect());
    // Phase 1 (not yet out, inside): l1 = stay + K_in l1 + K_out l2, likewise f1.
    let out_part = |x: f64, v: &[f64]| {
        outer
            .iter()
            .zip(v)
            .map(|(&(y, w), vj)| w * phi(y, x) * vj)
            .sum::<f64>()
    };
    let ni = inner.len();
    let mut mat = vec![vec![0.0; ni]; ni];
    for (i, &(xi, _)) in inner.iter().enumerate() {
        for (j, &(yj, wj)) in inner.iter().enumerate() {
            mat[i][j] = (i == j) as u8 as f64 - wj * phi(yj, xi);
        }
    }
    let l1 = solve(
        mat.clone(),
        inner
            .iter()
            .map(|&(x, _)| stay(x) + out_part(x, &l2))
            .collect(),
    );
    let f1 = solve(
        mat,
        inner
            .iter()
            .map(|&(x, _)| 1.0 - stay(x) + out_part(x, &f2))
            .collect(),
    );
    let in_part = |v: &[f64]| {
        inner
            .iter()
            .zip(v)
            .map(|(&(y, w), vj)| w * phi(y, 0.0) * vj)
            .sum::<f64>()
    };
    let l0 = stay(0.0) + in_part(&l1) + out_part(0.0, &l2);
    let p0 = 1.0 - stay(0.0) + in_part(&f1) + out_part(0.0, &f2);
    (m0, l0 / p0)
}

/// The AR(1) test chain of `tests/mfpt.rs` (a = 0.5, sigma = 1, fall at |x| > 3.5; kernel
/// |x| < 0.3 sd) and its exact MFPT and renewal target.
fn ar1() -> (Ar1Process, Kernel, f64, f64) {
    let p = Ar1Process::new(0.5, 1.0, 3.5).unwrap();
    let var = p.stationary_variance();
    let k = Kernel::new(
        vec![0],
        vec![0.0],
        &[vec![var]],
        0.09,
        0.0,
        "AR(1) variance",
    )
    .unwrap();
    let radius = (0.09 * var).sqrt();
    let (m0, ren) = ar1_exact(0.5, 1.0, 3.5, radius, 64);
    let (m0h, renh) = ar1_exact(0.5, 1.0, 3.5, radius, 32);
    assert!(
        (m0 / m0h - 1.0).abs() < 1e-9,
        "Nystrom not converged: {m0} vs {m0h}"
    );
    assert!(
        (ren / renh - 1.0).abs() < 1e-9,
        "Nystrom not converged: {ren} vs {renh}"
    );
    (p, k, m0, ren)
}

/// The geometric chain (p = 0.05, MFPT 19) with a kernel that every state is in: with
/// `require_exit = false` each excursion is one step, a fall or a return.
fn geometric() -> (GeometricProcess, Kernel, f64) {
    let g = GeometricProcess::new(0.05).unwrap();
    let k = Kernel::new(vec![0], vec![0.0], &[vec![1.0]], 1.0, 0.0, "unit").unwrap();
    let exact = g.exact_mfpt();
    (g, k, exact)
}

/// Run `est` on seeds `0..seeds`, print and return the number of intervals covering `exact`.
fn coverage(name: &str, exact: f64, seeds: u64, est: impl Fn(u64) -> MfptResult) -> u64 {
    let t0 = Instant::now();
    let mut covered = 0;
    let mut rel = 0.0;
    let mut mean = 0.0;
    for seed in 0..seeds {
        let r = est(seed);
        covered += r.covers(exact) as u64;
        rel += r.relative_ci() / seeds as f64;
        mean += r.estimate / seeds as f64;
    }
    eprintln!(
        "{name}: {covered}/{seeds} = {:.1} % of the intervals cover {exact:.4} (mean estimate \
         {mean:.4}, mean relative half-width {rel:.3}) in {:.1}s",
        100.0 * covered as f64 / seeds as f64,
        t0.elapsed().as_secs_f64()
    );
    covered
}

/// Assert `covered` of `seeds` lies in `band`.
fn assert_band(name: &str, covered: u64, seeds: u64, band: (u64, u64)) {
    assert!(
        (band.0..=band.1).contains(&covered),
        "{name}: {covered}/{seeds} covering, outside [{}, {}]",
        band.0,
        band.1
    );
}

/// The estimator configurations under test, on `seed`.
fn direct_ar1(p: &Ar1Process, seed: u64) -> MfptResult {
    let opts = DirectOptions {
        episodes: 500,
        max_steps: 100_000_000,
        seed,
    };
    direct(p, &XI0, &opts).unwrap()
}

fn renewal_ar1(p: &Ar1Process, k: &Kernel, seed: u64) -> MfptResult {
    let opts = RenewalOptions {
        excursions: 5000,
        seed,
        ..Default::default()
    };
    renewal(p, &XI0, k, &opts).unwrap()
}

fn ams_ar1(p: &Ar1Process, k: &Kernel, seed: u64) -> MfptResult {
    let opts = AmsOptions {
        particles: 100,
        runs: 8,
        seed,
        ..Default::default()
    };
    mfpt_ams(p, &XI0, k, &opts).unwrap()
}

/// Importance sampling on the AR(1) chain under `proposal`.
/// The AR(1) importance-sampling configuration: 1000 pilots, 5000 final excursions.
fn is_ar1_options(seed: u64, proposal: IsProposal) -> IsOptions {
    IsOptions {
        pilot: 1000,
        excursions: 5000,
        seed,
        proposal,
        ..Default::default()
    }
}

fn is_ar1_with(p: &Ar1Process, k: &Kernel, seed: u64, proposal: IsProposal) -> MfptResult {
    rare_is(p, &XI0, k, &is_ar1_options(seed, proposal)).unwrap()
}

/// Growth in place ([`IsGrowth`]) from 1000 final excursions to a relative half-width of 0.06,
/// the state tilt refitted before each doubling: most runs need two or three doublings.
/// With `replicates` > 1, that many independent replicates double together.
fn is_grown_ar1(
    p: &Ar1Process,
    k: &Kernel,
    seed: u64,
    proposal: IsProposal,
    replicates: u64,
) -> MfptResult {
    let opts = IsOptions {
        excursions: 1000,
        grow: Some(IsGrowth {
            rel_ci: GROWN_REL_CI,
            max_wall_s: f64::INFINITY,
            max_doublings: 8,
            replicates,
        }),
        ..is_ar1_options(seed, proposal)
    };
    rare_is(p, &XI0, k, &opts).unwrap()
}

/// The target of [`is_grown_ar1`].
const GROWN_REL_CI: f64 = 0.06;

fn is_ar1(p: &Ar1Process, k: &Kernel, seed: u64) -> MfptResult {
    is_ar1_with(p, k, seed, IsProposal::Mixture)
}

fn is_tail_bins_ar1(p: &Ar1Process, k: &Kernel, seed: u64) -> MfptResult {
    is_ar1_with(p, k, seed, IsProposal::TailBins)
}

fn is_state_tilt_ar1(p: &Ar1Process, k: &Kernel, seed: u64) -> MfptResult {
    is_ar1_with(p, k, seed, IsProposal::StateTilt)
}

fn renewal_geo(g: &GeometricProcess, k: &Kernel, seed: u64) -> MfptResult {
    let opts = RenewalOptions {
        excursions: 2000,
        seed,
        require_exit: false,
        ..Default::default()
    };
    renewal(g, &XI0, k, &opts).unwrap()
}

fn ams_geo(g: &GeometricProcess, k: &Kernel, seed: u64) -> MfptResult {
    let opts = AmsOptions {
        particles: 100,
        runs: 8,
        seed,
        require_exit: false,
        ..Default::default()
    };
    mfpt_ams(g, &XI0, k, &opts).unwrap()
}

fn is_geo(g: &GeometricProcess, k: &Kernel, seed: u64) -> MfptResult {
    let opts = IsOptions {
        pilot: 500,
        excursions: 2000,
        seed,
        require_exit: false,
        ..Default::default()
    };
    rare_is(g, &XI0, k, &opts).unwrap()
}

#[test]
fn ar1_exact_value_is_consistent() {
    // The renewal approximation is small next to the intervals of the coverage tests (their
    // mean relative half-widths are >= 0.08), so covering m(0) tests the intervals.
    let (_, _, m0, ren) = ar1();
    eprintln!("AR(1): exact MFPT m(0) = {m0:.6}, renewal target E[L]/P(F) = {ren:.6}");
    assert!((ren / m0 - 1.0).abs() < 0.005, "{m0} vs {ren}");
    assert!(m0 > 100.0 && m0 < 1000.0);
}

#[test]
fn direct_covers_ar1() {
    // The plain sample mean (no renewal approximation): also checks the Nystrom value.
    let (p, _, m0, _) = ar1();
    let c = coverage("direct AR(1)", m0, SEEDS, |s| direct_ar1(&p, s));
    assert_band("direct AR(1)", c, SEEDS, BAND);
}

#[test]
fn renewal_covers_ar1() {
    let (p, k, m0, _) = ar1();
    let c = coverage("renewal AR(1)", m0, SEEDS, |s| renewal_ar1(&p, &k, s));
    assert_band("renewal AR(1)", c, SEEDS, BAND);
}

#[test]
fn ams_covers_ar1() {
    let (p, k, m0, _) = ar1();
    let c = coverage("AMS AR(1)", m0, SEEDS, |s| ams_ar1(&p, &k, s));
    assert_band("AMS AR(1)", c, SEEDS, BAND);
}

#[test]
fn is_covers_ar1() {
    let (p, k, m0, _) = ar1();
    let c = coverage("IS AR(1)", m0, SEEDS, |s| is_ar1(&p, &k, s));
    assert_band("IS AR(1)", c, SEEDS, BAND);
}

#[test]
fn is_tail_bins_covers_ar1() {
    let (p, k, m0, _) = ar1();
    let c = coverage("IS tail bins AR(1)", m0, SEEDS, |s| {
        is_tail_bins_ar1(&p, &k, s)
    });
    assert_band("IS tail bins AR(1)", c, SEEDS, BAND);
}

#[test]
fn is_state_tilt_covers_ar1() {
    let (p, k, m0, _) = ar1();
    let c = coverage("IS state tilt AR(1)", m0, SEEDS, |s| {
        is_state_tilt_ar1(&p, &k, s)
    });
    assert_band("IS state tilt AR(1)", c, SEEDS, BAND);
}

/// The state tilt with a fall-path template over it (`path_template`: a hidden Markov proposal
/// of the draws around the kick, fitted on the pilot's falls and refitted as the sample grows):
/// its likelihood ratios come from the forward filter of the hidden phase, so its intervals must
/// cover the exact MFPT as the state tilt's do, fixed-size and grown in place.
#[test]
fn is_state_tilt_with_a_path_template_covers_ar1() {
    let (p, k, m0, _) = ar1();
    let fitted = std::cell::Cell::new(0u64);
    let c = coverage("IS state tilt + path template, AR(1)", m0, SEEDS, |s| {
        let opts = IsOptions {
            path_template: true,
            ..is_ar1_options(s, IsProposal::StateTilt)
        };
        let r = rare_is(&p, &XI0, &k, &opts).unwrap();
        assert!(
            r.diagnostics.contains_key("template_start"),
            "{s}: no template fitted"
        );
        r
    });
    assert_band("IS state tilt + path template, AR(1)", c, SEEDS, BAND);
    let c = coverage("IS grown, path template, AR(1)", m0, SEEDS / 2, |s| {
        let mut opts = IsOptions {
            path_template: true,
            ..is_ar1_options(s, IsProposal::StateTilt)
        };
        opts.excursions = 1000;
        opts.grow = Some(IsGrowth {
            rel_ci: GROWN_REL_CI,
            max_wall_s: f64::INFINITY,
            max_doublings: 8,
            replicates: 1,
        });
        let r = rare_is(&p, &XI0, &k, &opts).unwrap();
        fitted.set(fitted.get() + r.diagnostics.contains_key("template_start") as u64);
        r
    });
    // 100 seeds: Binomial(100, 0.95) lies in [88, 100] with probability 0.998
    assert_band("IS grown, path template, AR(1)", c, SEEDS / 2, (88, 100));
    assert_eq!(fitted.get(), SEEDS / 2);
}

/// The state tilt fitted down a sigma ladder (the chain's slopes 1.6, 1.37 and 1.17 times its
/// own, each rung with its own kernel and entrance pool): the pilot moves, the estimate must
/// still cover the exact MFPT at the chain's texture.
#[test]
fn is_state_tilt_down_a_sigma_ladder_covers_ar1() {
    let (p, k, m0, _) = ar1();
    let c = coverage("IS state tilt, sigma ladder, AR(1)", m0, SEEDS, |s| {
        let opts = IsOptions {
            ladder: Some(importance::SigmaLadder {
                top: 1.6,
                ratio: 1.25,
            }),
            ..is_ar1_options(s, IsProposal::StateTilt)
        };
        let r = rare_is(&p, &XI0, &k, &opts).unwrap();
        assert_eq!(r.diagnostics["ladder_rungs"], 3.0);
        // the untilted first iteration, then 2 + 2 at each of the 3 rungs and the chain's
        // texture, beyond the top's mixture pilot
        assert!(
            r.diagnostics["ce_iterations"] >= 1.0 + 4.0 * 2.0,
            "{:?}",
            r.diagnostics
        );
        r
    });
    assert_band("IS state tilt, sigma ladder, AR(1)", c, SEEDS, BAND);
}

/// On the AR(1) chain the zero-variance kick from `x` is the slope beyond `limit - a x`:
/// linear in the state, so the state tilt's family holds nearly optimal proposals and the
/// mixture's does not. Over 50 seeds its intervals must be clearly narrower at the same sample
/// (measured over 200: mean relative half-width 0.089 against 0.135).
#[test]
fn the_state_tilt_beats_the_mixture_where_the_optimal_kick_is_linear_in_the_state() {
    let (p, k, _, _) = ar1();
    let mean_rel =
        |f: &dyn Fn(u64) -> MfptResult| (0..50).map(|s| f(s).relative_ci()).sum::<f64>() / 50.0;
    let tilt = mean_rel(&|s| is_state_tilt_ar1(&p, &k, s));
    let mixture = mean_rel(&|s| is_ar1(&p, &k, s));
    eprintln!("mean relative half-width: state tilt {tilt:.3}, mixture {mixture:.3}");
    assert!(
        tilt < 0.8 * mixture,
        "state tilt {tilt} vs mixture {mixture}"
    );
}

/// Growing in place stops on the interval it reports, an optional stopping rule that could
/// bias the interval; the pooled sample mixes proposals refitted along the way. Coverage of the
/// exact MFPT over 200 seeds tests both, and every run must end at its target (reliable, and
/// within `GROWN_REL_CI`) after at least one doubling.
#[test]
fn is_grown_in_place_covers_ar1_and_reaches_its_target() {
    for proposal in [IsProposal::StateTilt, IsProposal::Mixture] {
        grown_coverage(proposal, 1);
    }
}

/// Two replicates grown together: the pool covers, and a run that ends within its target
/// ends with the replicates agreeing.
#[test]
#[ignore = "slow: 200 grown importance-sampling runs of two replicates (release, ~30 s)"]
fn is_grown_replicates_cover_ar1_and_agree() {
    grown_coverage(IsProposal::StateTilt, 2);
}

/// The size of the replicates' agreement test: two unbiased replicates of a fixed size (no
/// doubling) disagree at the 95 % level in about 5 % of the runs. Over 200 seeds the count of
/// disagreeing runs (binomial, mean 10, sd 3.1) must lie in [2, 22]: a test that flags far more
/// would stop good runs from ending, one that flags none could not see a bad replicate.
#[test]
#[ignore = "slow: 200 importance-sampling runs of two replicates (release, ~15 s)"]
fn replicates_disagree_at_the_rate_of_their_test() {
    let (p, k, _, _) = ar1();
    let disagree = (0..SEEDS)
        .filter(|&s| {
            let opts = IsOptions {
                excursions: 1000,
                grow: Some(IsGrowth {
                    rel_ci: f64::INFINITY,
                    max_wall_s: f64::INFINITY,
                    max_doublings: 0,
                    replicates: 2,
                }),
                ..is_ar1_options(s, IsProposal::StateTilt)
            };
            let d = rare_is(&p, &XI0, &k, &opts).unwrap().diagnostics;
            assert_eq!(
                d["replicates_agree"] == 1.0,
                d["replicate_q"] <= 1.959964f64.powi(2)
            );
            d["replicates_agree"] == 0.0
        })
        .count();
    println!("two fixed-size replicates: {disagree}/{SEEDS} disagree at the 95 % level");
    assert!((2..=22).contains(&disagree), "{disagree}/{SEEDS} disagree");
}

fn grown_coverage(proposal: IsProposal, replicates: u64) {
    let (p, k, m0, _) = ar1();
    let name = format!("IS grown in place, {proposal:?}, {replicates} replicate(s), AR(1)");
    let c = coverage(&name, m0, SEEDS, |s| {
        let r = is_grown_ar1(&p, &k, s, proposal, replicates);
        let d = &r.diagnostics;
        assert!(d["doublings"] >= 1.0, "seed {s}: {d:?}");
        assert!(
            r.relative_ci() <= GROWN_REL_CI
                && importance::reliable(d["ess_falls"], d["pareto_k"])
                && d["replicates_agree"] == 1.0,
            "seed {s}: target not reached: {:?}",
            r.notes
        );
        assert!(d["replicate_q"] <= d["replicate_q_critical"], "{d:?}");
        assert_eq!(
            d["final_excursions"],
            replicates as f64 * 1000.0 * 2f64.powf(d["doublings"]),
            "seed {s}: the sample doubles"
        );
        r
    });
    assert_band(&name, c, SEEDS, BAND);
}

#[test]
fn renewal_covers_geometric() {
    let (g, k, exact) = geometric();
    let c = coverage("renewal geometric", exact, SEEDS, |s| {
        renewal_geo(&g, &k, s)
    });
    assert_band("renewal geometric", c, SEEDS, BAND);
}

#[test]
fn ams_covers_geometric() {
    let (g, k, exact) = geometric();
    let c = coverage("AMS geometric", exact, SEEDS, |s| ams_geo(&g, &k, s));
    assert_band("AMS geometric", c, SEEDS, BAND);
}

#[test]
fn is_covers_geometric() {
    let (g, k, exact) = geometric();
    let c = coverage("IS geometric", exact, SEEDS, |s| is_geo(&g, &k, s));
    assert_band("IS geometric", c, SEEDS, BAND);
}

/// Seeds of the long coverage measurement.
const LONG_SEEDS: u64 = 2000;
/// Its band, 92 % to 98 %: for `Binomial(2000, 0.95)` (mean 1900, sd 9.75) both ends are 6.2 sd
/// away (exact tails 4.7e-9 and 1.8e-12); coverage 90 % or 99.5 % fails it almost surely.
///
/// Measured (this file's configurations; seconds on 2 shared cores, release):
/// direct AR(1) 94.7 % (3.4 s), renewal AR(1) 94.2 % (2.5 s), AMS AR(1) 92.8 % (5.8 s),
/// IS AR(1) 94.2 % (12.7 s), IS under the tail bins AR(1) 94.4 % (17.4 s, on a busy machine),
/// IS under the state tilt AR(1) 95.1 % (42.1 s; mean relative half-width 0.089 against the
/// mixture's 0.135),
/// renewal geometric 95.2 % (0.7 s), AMS geometric 96.1 % (0.7 s),
/// IS geometric 95.0 % (1.9 s). AMS on AR(1) under-covers slightly (1857 of 2000, 4.4 sd below
/// 95 %): its `p_f` from 8 runs is right-skewed, and `1 / p_f` is not well described by the
/// log-normal delta interval (its mean estimate, 470 vs 438, shows the same skew).
const LONG_BAND: (u64, u64) = (1840, 1960);

#[test]
#[ignore = "slow: 2000 seeds per estimator and chain (about 30 s on 2 cores); the precise coverage"]
fn coverage_2000_seeds() {
    let (p, k, m0, _) = ar1();
    let (g, kg, exact) = geometric();
    let n = LONG_SEEDS;
    let res = [
        (
            "direct AR(1)",
            coverage("direct AR(1)", m0, n, |s| direct_ar1(&p, s)),
        ),
        (
            "renewal AR(1)",
            coverage("renewal AR(1)", m0, n, |s| renewal_ar1(&p, &k, s)),
        ),
        (
            "AMS AR(1)",
            coverage("AMS AR(1)", m0, n, |s| ams_ar1(&p, &k, s)),
        ),
        (
            "IS AR(1)",
            coverage("IS AR(1)", m0, n, |s| is_ar1(&p, &k, s)),
        ),
        (
            "IS tail bins AR(1)",
            coverage("IS tail bins AR(1)", m0, n, |s| is_tail_bins_ar1(&p, &k, s)),
        ),
        (
            "IS state tilt AR(1)",
            coverage("IS state tilt AR(1)", m0, n, |s| {
                is_state_tilt_ar1(&p, &k, s)
            }),
        ),
        (
            "renewal geometric",
            coverage("renewal geometric", exact, n, |s| renewal_geo(&g, &kg, s)),
        ),
        (
            "AMS geometric",
            coverage("AMS geometric", exact, n, |s| ams_geo(&g, &kg, s)),
        ),
        (
            "IS geometric",
            coverage("IS geometric", exact, n, |s| is_geo(&g, &kg, s)),
        ),
    ];
    for (name, c) in res {
        assert_band(name, c, n, LONG_BAND);
    }
}

/// The AR(1) chain of [`ar1`] (falling beyond `|x| > limit`) with a kernel as wide as the
/// walkers' (`|x| < 2` sd, `d0 = 4`, like `q = 4`): returns land all over it, so restarting
/// each excursion at 0 (the paper's renewal approximation) is biased, and the entrance pool
/// must remove that bias. Returns the chain, the kernel, the exact MFPT from 0 and the renewal
/// target, both converged under halving the Nystrom nodes.
fn ar1_wide(limit: f64) -> (Ar1Process, Kernel, f64, f64) {
    let p = Ar1Process::new(0.5, 1.0, limit).unwrap();
    let var = p.stationary_variance();
    let k = Kernel::new(vec![0], vec![0.0], &[vec![var]], 4.0, 0.0, "AR(1) wide").unwrap();
    let radius = (4.0 * var).sqrt();
    let (m0, ren) = ar1_exact(0.5, 1.0, limit, radius, 64);
    let (m0h, renh) = ar1_exact(0.5, 1.0, limit, radius, 32);
    assert!(
        (m0 / m0h - 1.0).abs() < 1e-9 && (ren / renh - 1.0).abs() < 1e-9,
        "{m0} vs {m0h}, {ren} vs {renh}"
    );
    (p, k, m0, ren)
}

#[test]
fn the_entrance_pool_removes_the_restart_bias_of_a_wide_kernel() {
    use headstab::mfpt::EntranceOptions;
    let (p, k, m0, ren) = ar1_wide(3.5);
    eprintln!("AR(1), wide kernel: m(0) = {m0:.3}, restart-at-0 target = {ren:.3}");
    // The restart approximation is material here (exact, by Nystrom) ...
    assert!((ren / m0 - 1.0).abs() > 0.03, "{m0} vs {ren}");
    let at_cycle = |s| {
        let opts = RenewalOptions {
            excursions: 5000,
            seed: s,
            ..Default::default()
        };
        renewal(&p, &XI0, &k, &opts).unwrap()
    };
    let pooled = |s| {
        let opts = RenewalOptions {
            excursions: 5000,
            seed: s,
            entrance: EntranceOptions::default(),
            ..Default::default()
        };
        renewal(&p, &XI0, &k, &opts).unwrap()
    };
    // ... the estimator restarting at 0 converges to its own target, not to m(0) (the mean of
    // 50 runs has a relative s.e. near 0.6 %, the two targets are 4.9 % apart) ...
    let mean = |f: &dyn Fn(u64) -> MfptResult| (0..50).map(|s| f(s).estimate).sum::<f64>() / 50.0;
    let m_cycle = mean(&at_cycle);
    let m_pool = mean(&pooled);
    eprintln!("mean of 50: restart at 0 {m_cycle:.2}, entrance pool {m_pool:.2}");
    assert!((m_cycle / ren - 1.0).abs() < 0.02, "{m_cycle} vs {ren}");
    assert!((m_pool / m0 - 1.0).abs() < 0.02, "{m_pool} vs {m0}");
    // ... and the entrance-pool estimators cover m(0) itself (importance sampling by default
    // starts from the pool).
    let c = coverage(
        "renewal from the entrance pool, wide kernel",
        m0,
        SEEDS,
        pooled,
    );
    assert_band(
        "renewal from the entrance pool, wide kernel",
        c,
        SEEDS,
        BAND,
    );
    let c = coverage("IS from the entrance pool, wide kernel", m0, SEEDS, |s| {
        is_ar1(&p, &k, s)
    });
    assert_band("IS from the entrance pool, wide kernel", c, SEEDS, BAND);
}

/// Subset simulation in draw space ([`headstab::mfpt::subset`]) on the AR(1) chain with the
/// walkers' kernel width and a fall beyond `|x| > 5` (4.3 stationary sd; the exact MFPT, by
/// Nystrom, is about 6.8e4 steps): its intervals cover the exact value at the nominal rate.
#[test]
fn subset_simulation_covers_a_rare_ar1_mfpt() {
    use headstab::mfpt::{mfpt_subset, SubsetOptions};
    let (p, k, m0, _) = ar1_wide(5.0);
    let flagged = std::sync::Mutex::new((0u64, 0u64)); // (flagged, flagged among the misses)
    let c = coverage("subset simulation, AR(1) |x| > 5", m0, SEEDS, |s| {
        let opts = SubsetOptions {
            seed: s,
            ..Default::default()
        };
        let r = mfpt_subset(&p, &XI0, &k, &opts).unwrap();
        assert!(r.diagnostics["levels_mean"] >= 2.0, "{:?}", r.diagnostics);
        if r.diagnostics["runs_reliable"] < 1.0 {
            let mut f = flagged.lock().unwrap();
            f.0 += 1;
            f.1 += !r.covers(m0) as u64;
        }
        r
    });
    let (f, fm) = *flagged.lock().unwrap();
    eprintln!("subset simulation, AR(1): {f} runs flagged, {fm} of them among the misses");
    assert_band("subset simulation, AR(1) |x| > 5", c, SEEDS, BAND);
}
