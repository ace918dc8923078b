//! Small statistics helpers: normal and chi-square quantiles, Student t at 97.5 %.

/// Two-sided 95 % normal quantile.
pub const Z975: f64 = 1.959_963_984_540_054;

/// Standard normal quantile (Acklam's rational approximation, |error| < 1.2e-9).
pub fn normal_quantile(p: f64) -> f64 {
    const A: [f64; 6] = [
        -3.969_683_028_665_376e1,
        2.209_460_984_245_205e2,
        -2.759_285_104_469_687e2,
        1.383_577_518_672_69e2,
        -3.066_479_806_614_716e1,
        2.506_628_277_459_239,
    ];
    const B: [f64; 5] = [
        -5.447_609_879_822_406e1,
        1.615_858_368_580_409e2,
        -1.556_989_798_598_866e2,
        6.680_131_188_771_972e1,
        -1.328_068_155_288_572e1,
    ];
    const C: [f64; 6] = [
        -7.784_894_002_430_293e-3,
        -3.223_964_580_411_365e-1,
        -2.400_758_277_161_838,
        -2.549_732_539_343_734,
        4.374_664_141_464_968,
        2.938_163_982_698_783,
    ];
    const D: [f64; 4] = [
        7.784_695_709_041_462e-3,
        3.224_671_290_700_398e-1,
        2.445_134_137_142_996,
        3.754_408_661_907_416,
    ];
    let pl = 0.02425;
    if p <= 0.0 {
        return f64::NEG_INFINITY;
    }
    if p >= 1.0 {
        return f64::INFINITY;
    }
    if p < pl {
        let q = (-2.0 * p.ln()).sqrt();
        (((((C[0] * q + C[1]) * q + C[2]) * q + C[3]) * q + C[4]) * q + C[5])
            / ((((D[0] * q + D[1]) * q + D[2]) * q + D[3]) * q + 1.0)
    } else if p <= 1.0 - pl {
        let q = p - 0.5;
        let r = q * q;
        (((((A[0] * r + A[1]) * r + A[2]) * r + A[3]) * r + A[4]) * r + A[5]) * q
            / (((((B[0] * r + B[1]) * r + B[2]) * r + B[3]) * r + B[4]) * r + 1.0)
    } else {
        -normal_quantile(1.0 - p)
    }
}

/// Chi-square quantile with `k` degrees of freedom: exact for k = 1 (a squared normal) and
/// k = 2, Wilson-Hilferty otherwise.
pub fn chi2_quantile(k: f64, p: f64) -> f64 {
    if (k - 1.0).abs() < 1e-12 {
        return normal_quantile(0.5 + 0.5 * p).powi(2);
    }
    if (k - 2.0).abs() < 1e-12 {
        return -2.0 * (1.0 - p).ln();
    }
    let z = normal_quantile(p);
    let h = 2.0 / (9.0 * k);
    (k * (1.0 - h + z * h.sqrt()).powi(3)).max(0.0)
}

/// Student t quantile at 0.975 with `df` degrees of freedom (table, then the normal).
pub fn t975(df: usize) -> f64 {
    const T: [f64; 30] = [
        12.706, 4.303, 3.182, 2.776, 2.571, 2.447, 2.365, 2.306, 2.262, 2.228, 2.201, 2.179, 2.160,
        2.145, 2.131, 2.120, 2.110, 2.101, 2.093, 2.086, 2.080, 2.074, 2.069, 2.064, 2.060, 2.056,
        2.052, 2.048, 2.045, 2.042,
    ];
    match df {
        0 => f64::INFINITY,
        1..=30 => T[df - 1],
        _ => Z975 + 2.5 / df as f64,
    }
}

/// Mean and unbiased sample variance.
/// `ln erfc(x)` for `x >= 0` (Numerical Recipes' Chebyshev fit, relative error of `erfc` below
/// 1.2e-7 everywhere, in log space so that it never underflows).
fn ln_erfc_pos(x: f64) -> f64 {
    let t = 1.0 / (1.0 + 0.5 * x);
    let poly = -1.265_512_23
        + t * (1.000_023_68
            + t * (0.374_091_96
                + t * (0.096_784_18
                    + t * (-0.186_288_06
                        + t * (0.278_868_07
                            + t * (-1.135_203_98
                                + t * (1.488_515_87 + t * (-0.822_152_23 + t * 0.170_872_77))))))));
    t.ln() - x * x + poly
}

/// Upper tail `Q(x) = P(N(0,1) > x)` (relative error below 1.2e-7, also far in the tail).
pub fn normal_sf(x: f64) -> f64 {
    if x >= 0.0 {
        0.5 * ln_erfc_pos(x / std::f64::consts::SQRT_2).exp()
    } else {
        1.0 - normal_sf(-x)
    }
}

/// `ln Q(x)` (finite far into the tail, where `Q` itself underflows).
pub fn ln_normal_sf(x: f64) -> f64 {
    if x >= 0.0 {
        ln_erfc_pos(x / std::f64::consts::SQRT_2) - std::f64::consts::LN_2
    } else {
        (-normal_sf(-x)).ln_1p()
    }
}

/// Standard error of the mean of `xs` when item `i` belongs to cluster `i mod clusters` (the
/// excursions sharing a start state of an [`super::entrance::EntrancePool`]): the
/// cluster-robust (sandwich) variance `C / (C - 1) sum_c (S_c - n_c m)^2 / n^2` with `S_c` the
/// cluster sums, `n_c` their sizes and `m` the overall mean. With one item per cluster it is the
/// usual `sd / sqrt(n)`. NaN for fewer than two items or clusters.
pub fn clustered_se(xs: &[f64], clusters: usize) -> f64 {
    let n = xs.len();
    let c = clusters.min(n);
    if n < 2 || c < 2 {
        return f64::NAN;
    }
    let m = xs.iter().sum::<f64>() / n as f64;
    let mut dev = vec![0.0f64; c];
    for (i, x) in xs.iter().enumerate() {
        dev[i % c] += x - m;
    }
    let ss: f64 = dev.iter().map(|d| d * d).sum();
    (c as f64 / (c as f64 - 1.0) * ss).sqrt() / n as f64
}

pub fn mean_var(xs: &[f64]) -> (f64, f64) {
    let n = xs.len() as f64;
    if xs.is_empty() {
        return (f64::NAN, f64::NAN);
    }
    let m = xs.iter().sum::<f64>() / n;
    if xs.len() < 2 {
        return (m, f64::NAN);
    }
    let v = xs.iter().map(|x| (x - m) * (x - m)).sum::<f64>() / (n - 1.0);
    (m, v)
}

/// Log-normal 95 % interval `estimate * exp(-+1.96 rel)` for a positive estimate with relative
/// standard error `rel` (the delta method on the log); `(0, inf)` when `defined` is false (no
/// fall observed, so the estimate is unbounded).
pub fn lognormal_ci95(estimate: f64, rel: f64, defined: bool) -> (f64, f64) {
    if !defined {
        return (0.0, f64::INFINITY);
    }
    (
        estimate * (-Z975 * rel).exp(),
        estimate * (Z975 * rel).exp(),
    )
}

/// Pareto tail index `k` of positive weights (importance ratios), the shape of a generalized
/// Pareto distribution fitted to their largest `M = min(n / 5, 3 sqrt n)` values over the next
/// largest, by Zhang and Stephens' (2009) profile-likelihood posterior mean with the weakly
/// informative prior of Vehtari et al. (2024, "Pareto smoothed importance sampling", JMLR 25):
/// the tail estimate is shrunk towards 0.5 as if by 10 further observations. `k < 0.5`: the
/// weights have a finite variance and the central limit interval of their mean is sound;
/// `0.5 <= k < 1`: a finite mean but no finite variance, so the sample variance understates the
/// spread and intervals built from it cover too rarely; `k >= 1`: not even the mean converges.
/// Scale-free (the weights may be given up to a common factor). NaN when fewer than 6 weights
/// are positive and finite (the fit needs 5 exceedances over a sixth).
pub fn pareto_k(weights: &[f64]) -> f64 {
    let mut w: Vec<f64> = weights
        .iter()
        .copied()
        .filter(|x| x.is_finite() && *x > 0.0)
        .collect();
    let n = w.len();
    if n < 6 {
        return f64::NAN;
    }
    w.sort_by(|a, b| a.total_cmp(b));
    let m = ((n as f64 / 5.0).min(3.0 * (n as f64).sqrt()).ceil() as usize).clamp(5, n - 1);
    let cutoff = w[n - m - 1];
    // exceedances over the cutoff, ascending, scaled by the largest (the fit is scale-free)
    let top = w[n - 1] - cutoff;
    if top <= 0.0 {
        return 0.0; // a flat top: no tail at all
    }
    let x: Vec<f64> = w[n - m..].iter().map(|v| (v - cutoff) / top).collect();
    gpd_shape(&x)
}

/// Zhang-Stephens estimate of the generalized Pareto shape of the exceedances `x` (ascending,
/// positive), with the prior of [`pareto_k`].
fn gpd_shape(x: &[f64]) -> f64 {
    const PRIOR_B: f64 = 3.0;
    const PRIOR_K: f64 = 10.0;
    let n = x.len();
    let nf = n as f64;
    let grid = 30 + (nf.sqrt() as usize);
    let quartile = x[((nf / 4.0 + 0.5) as usize).saturating_sub(1)];
    let xmax = x[n - 1];
    let bs: Vec<f64> = (1..=grid)
        .map(|j| {
            (1.0 - (grid as f64 / (j as f64 - 0.5)).sqrt()) / (PRIOR_B * quartile) + 1.0 / xmax
        })
        .collect();
    // k(b) = -mean ln(1 - b x) in Zhang-Stephens' sign (negative for heavy tails); its profile
    // log-likelihood n (ln(-b / k) - k - 1) in the flipped sign used below
    let ks: Vec<f64> = bs
        .iter()
        .map(|&b| x.iter().map(|&xi| (-b * xi).ln_1p()).sum::<f64>() / nf)
        .collect();
    let ll: Vec<f64> = bs
        .iter()
        .zip(&ks)
        .map(|(&b, &k)| nf * ((-b / k).ln() - k - 1.0))
        .collect();
    let lmax = ll.iter().cloned().fold(f64::NEG_INFINITY, f64::max);
    let wts: Vec<f64> = ll
        .iter()
        .map(|l| if l.is_finite() { (l - lmax).exp() } else { 0.0 })
        .collect();
    let wsum: f64 = wts.iter().sum();
    let b_post: f64 = bs.iter().zip(&wts).map(|(b, w)| b * w).sum::<f64>() / wsum;
    let k_post = x.iter().map(|&xi| (-b_post * xi).ln_1p()).sum::<f64>() / nf;
    // k_post is minus Zhang-Stephens' k: the usual shape, positive for heavy tails
    (nf * k_post + PRIOR_K * 0.5) / (nf + PRIOR_K)
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The tail index of samples with a known generalized Pareto tail: Pareto (Lomax) draws
    /// `(U^-xi - 1) / xi` have shape `xi` exactly, and log-normal weights (all moments finite)
    /// read near 0, whatever their common scale.
    #[test]
    fn pareto_k_recovers_known_tail_shapes() {
        use rand::{Rng, SeedableRng};
        use rand_distr::{Distribution, StandardNormal};
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(7);
        for xi in [0.2f64, 0.5, 0.8, 1.2] {
            let mut est = Vec::new();
            for _ in 0..20 {
                let w: Vec<f64> = (0..5000)
                    .map(|_| {
                        let u: f64 = rng.random::<f64>().max(1e-300);
                        1e-7 * (u.powf(-xi) - 1.0) / xi
                    })
                    .collect();
                est.push(pareto_k(&w));
            }
            let mean = est.iter().sum::<f64>() / est.len() as f64;
            assert!((mean - xi).abs() < 0.08, "xi {xi}: mean estimate {mean}");
        }
        let w: Vec<f64> = (0..5000)
            .map(|_| {
                let z: f64 = StandardNormal.sample(&mut rng);
                (3.0 + 0.5 * z).exp()
            })
            .collect();
        let k = pareto_k(&w);
        assert!(k < 0.3, "log-normal(0.5) weights read k = {k}");
        assert!(pareto_k(&[1.0, 2.0]).is_nan());
        // the smallest samples: too few is NaN, six is a finite estimate (no panic)
        assert!(pareto_k(&[1.0, 2.0, 3.0, 4.0, 5.0]).is_nan());
        assert!(pareto_k(&[1.0, 2.0, 3.0, 4.0, 5.0, 9.0]).is_finite());
    }

    /// The normal tail against tabulated values (Abramowitz & Stegun 26.2.3 and the asymptotic
    /// series `Q(x) ~ phi(x) / x (1 - 1/x^2 + 3/x^4)` far out).
    #[test]
    fn normal_tail_matches_tables_and_the_asymptotic_series() {
        for (x, q) in [
            (0.0, 0.5),
            (1.0, 0.158_655_25),
            (3.0, 1.349_898e-3),
            (6.0, 9.865_876e-10),
        ] {
            assert!(
                (normal_sf(x) / q - 1.0).abs() < 1e-6,
                "Q({x}) = {}",
                normal_sf(x)
            );
            assert!((normal_sf(-x) - (1.0 - q)).abs() < 1e-7);
        }
        for x in [12.0f64, 20.0, 35.0] {
            let ln_phi = -0.5 * x * x - 0.5 * (2.0 * std::f64::consts::PI).ln();
            let series = ln_phi - x.ln() + (1.0 - 1.0 / (x * x) + 3.0 / x.powi(4)).ln();
            assert!((ln_normal_sf(x) - series).abs() < 1e-5, "ln Q({x})");
        }
    }

    /// One item per cluster: the usual s.e.; clusters of identical items: the s.e. of the
    /// cluster means over the number of clusters (the repeats add no information).
    #[test]
    fn clustered_se_reduces_to_the_two_textbook_cases() {
        let xs = [1.0, 4.0, 2.0, 8.0, 5.0, 7.0];
        let (_, v) = mean_var(&xs);
        let plain = (v / 6.0).sqrt();
        assert!((clustered_se(&xs, 6) - plain).abs() < 1e-14);
        assert!((clustered_se(&xs, 100) - plain).abs() < 1e-14);
        let y = [3.0, -1.0, 4.0];
        let rep: Vec<f64> = (0..30).map(|i| y[i % 3]).collect();
        let (_, vy) = mean_var(&y);
        assert!((clustered_se(&rep, 3) - (vy / 3.0).sqrt()).abs() < 1e-12);
        assert!(clustered_se(&xs, 1).is_nan());
    }

    /// The normal quantile against tabulated values (Abramowitz & Stegun 26.2 / standard
    /// tables, 6-7 digits).
    #[test]
    fn normal_quantile_matches_tables() {
        for (p, z) in [
            (0.5, 0.0),
            (0.9, 1.281_552),
            (0.975, 1.959_964),
            (0.995, 2.575_829),
            (0.01, -2.326_348),
            (0.001, -3.090_232),
            (1e-6, -4.753_424),
        ] {
            let got = normal_quantile(p);
            assert!((got - z).abs() < 2e-6, "z({p}) = {got}, table {z}");
        }
        assert!((Z975 - 1.959_964).abs() < 1e-6);
    }

    /// Chi-square quantiles against a standard table (3-4 significant digits). k = 2 is exact;
    /// Wilson-Hilferty is within 0.1 % at the upper 0.975 point and within 1 % at the lower 0.025
    /// point from k = 10 on. At small k its lower point is too small (k = 4: 0.449 for 0.484,
    /// -7 %; k = 6: -2.5 %), which widens the direct estimator's censored interval upwards
    /// (conservative); the bounds below pin that down.
    #[test]
    fn chi2_quantile_matches_tables() {
        // (k, p, table value, relative tolerance)
        let cases = [
            (1.0, 0.95, 3.841, 2e-4),
            (1.0, 0.99, 6.635, 2e-4),
            (2.0, 0.975, 7.378, 2e-4),
            (2.0, 0.025, 0.050_64, 2e-3),
            (10.0, 0.975, 20.483, 5e-4),
            (10.0, 0.025, 3.247, 1e-2),
            (20.0, 0.975, 34.170, 5e-4),
            (20.0, 0.025, 9.591, 5e-3),
            (30.0, 0.975, 46.979, 5e-4),
            (30.0, 0.025, 16.791, 3e-3),
            (100.0, 0.975, 129.561, 5e-4),
            (100.0, 0.025, 74.222, 1e-3),
            (4.0, 0.975, 11.143, 3e-3),
            (4.0, 0.025, 0.484, 0.08),
            (6.0, 0.975, 14.449, 3e-3),
            (6.0, 0.025, 1.237, 0.03),
        ];
        for (k, p, table, tol) in cases {
            let got = chi2_quantile(k, p);
            let rel = (got - table).abs() / table;
            assert!(
                rel < tol,
                "chi2({k}, {p}) = {got}, table {table} ({rel:.2e})"
            );
            if p < 0.5 && k > 2.0 {
                // the approximation errs low at the lower point: the interval stays conservative
                assert!(
                    got <= table * (1.0 + 1e-3),
                    "chi2({k}, {p}) = {got} above {table}"
                );
            }
        }
    }

    /// Student t 0.975 quantiles against a standard table: the stored 3-decimal values up to 30
    /// degrees of freedom, and the `z + 2.5 / df` tail beyond (within 1.5e-3, always above the
    /// exact value, i.e. conservative).
    #[test]
    fn t975_matches_tables() {
        for (df, table) in [
            (1, 12.7062),
            (2, 4.3027),
            (5, 2.5706),
            (10, 2.2281),
            (20, 2.0860),
            (30, 2.0423),
        ] {
            let got = t975(df);
            assert!(
                (got - table).abs() < 6e-4,
                "t975({df}) = {got}, table {table}"
            );
        }
        for (df, table) in [
            (31, 2.0395),
            (40, 2.0211),
            (60, 2.0003),
            (120, 1.9799),
            (1000, 1.9623),
        ] {
            let got = t975(df);
            assert!(
                got >= table && got - table < 1.5e-3,
                "t975({df}) = {got}, table {table}"
            );
        }
        assert_eq!(t975(0), f64::INFINITY);
    }
}
