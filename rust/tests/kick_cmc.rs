//! Conditional Monte Carlo over the kick ([`headstab::mfpt::kick_cmc`]): unbiased against plain
//! renewal excursions where falls are common, and deterministic whatever the thread count.

use headstab::limit_cycle::paper_limit_cycle;
use headstab::mfpt::kernel::{DEFAULT_Q, DEFAULT_RANK_TOL};
use headstab::mfpt::kick_cmc::{kick_cmc, kick_steps, KickCmcOptions, SlopeProposal};
use headstab::mfpt::{
    renewal, walker_kernel, EntranceOptions, EntrancePool, RenewalOptions, WalkerProcess,
};
use headstab::{Model, Walker};

fn options(sigma: f64, excursions: u64, seed: u64) -> KickCmcOptions {
    let p = |mean: f64, scale: f64| SlopeProposal { mean, scale };
    KickCmcOptions {
        sigma,
        excursions,
        seed,
        level: 0.033 / sigma,
        k_max: 10.0,
        horizon: 4,
        cell: 0.1,
        span: 1.0,
        defensive: 0.1,
        tail_share: 0.1,
        tail_depth: 1.0,
        edge_tol: 0.05,
        early_window: 0.1,
        clearance_lipschitz: 0.0,
        // deliberately not the fall path: the estimate must not depend on the proposals
        pre: vec![p(-0.3, 1.0), p(-0.6, 0.9)],
        after: vec![p(-0.5, 0.8), p(0.8, 0.8)],
        pilot_rounds: 1,
        pilot: 100,
        max_excursion_steps: 100_000,
        require_exit: true,
        entrance: EntranceOptions::default(),
        n_l_excursions: 100,
    }
}

/// Model B at sigma 0.03, where about one excursion in six falls: the fall probability of the
/// kick decomposition (truncated base paths, precursors, scanned kicks, importance-sampled
/// slopes after them) agrees with the plain fraction of falling renewal excursions from the
/// same entrance distribution, within four combined standard errors (with a blind tail beside
/// the cells).
#[test]
fn kick_cmc_agrees_with_plain_excursions() {
    let sigma = 0.03;
    let w = Walker::paper(Model::B);
    let c = paper_limit_cycle(&w).unwrap();
    let kernel = walker_kernel(&w, &c, sigma, DEFAULT_Q, DEFAULT_RANK_TOL).unwrap();
    let proc_ = WalkerProcess::new(&w, sigma).unwrap();
    let plain = renewal(
        &proc_,
        &c.xi,
        &kernel,
        &RenewalOptions {
            excursions: 20_000,
            seed: 11,
            entrance: EntranceOptions::default(),
            ..RenewalOptions::default()
        },
    )
    .unwrap();
    let p_plain = plain.diagnostics["p_f"];
    let se_plain = (p_plain * (1.0 - p_plain) / 20_000.0).sqrt();
    let pool = EntrancePool::build(
        &proc_,
        &c.xi,
        &kernel,
        &EntranceOptions::default(),
        12,
        true,
        100_000,
    )
    .unwrap();
    let r = kick_cmc(&w, &kernel, &pool, &options(sigma, 1500, 13)).unwrap();
    let z = (r.p_f - p_plain) / (r.se * r.se + se_plain * se_plain).sqrt();
    eprintln!(
        "plain p_f {p_plain:.4} +- {se_plain:.4}, kick_cmc {:.4} +- {:.4} (ESS {:.0}), z {z:.2}",
        r.p_f, r.se, r.ess
    );
    assert!(p_plain > 0.05 && r.se > 0.0);
    assert!(z.abs() < 4.0, "z = {z}");
}

/// The same seed gives the same scores on one thread and on two.
#[test]
fn kick_cmc_is_deterministic_across_threads() {
    let sigma = 0.02;
    let w = Walker::paper(Model::B);
    let c = paper_limit_cycle(&w).unwrap();
    let kernel = walker_kernel(&w, &c, sigma, DEFAULT_Q, DEFAULT_RANK_TOL).unwrap();
    let proc_ = WalkerProcess::new(&w, sigma).unwrap();
    let pool = EntrancePool::build(
        &proc_,
        &c.xi,
        &kernel,
        &EntranceOptions {
            states: 20,
            generations: 2,
        },
        3,
        true,
        100_000,
    )
    .unwrap();
    let o = KickCmcOptions {
        pilot: 20,
        ..options(sigma, 40, 4)
    };
    let run = |threads: usize| {
        rayon::ThreadPoolBuilder::new()
            .num_threads(threads)
            .build()
            .unwrap()
            .install(|| kick_cmc(&w, &kernel, &pool, &o).unwrap())
    };
    let (a, b) = (run(1), run(2));
    assert_eq!(a.scores, b.scores);
    assert_eq!(a.pre, b.pre);
    assert!(a.p_f > 0.0);
}

/// Unusable options are errors naming the option.
#[test]
fn kick_cmc_rejects_bad_options() {
    let o = options(0.02, 10, 0);
    for (bad, name) in [
        (
            KickCmcOptions {
                sigma: f64::NAN,
                ..o.clone()
            },
            "sigma",
        ),
        (
            KickCmcOptions {
                excursions: 1,
                ..o.clone()
            },
            "excursions",
        ),
        (
            KickCmcOptions {
                k_max: 0.5,
                ..o.clone()
            },
            "k_max",
        ),
        (
            KickCmcOptions {
                cell: 0.0,
                ..o.clone()
            },
            "cell",
        ),
        (
            KickCmcOptions {
                edge_tol: -0.1,
                ..o.clone()
            },
            "edge_tol",
        ),
        (
            KickCmcOptions {
                early_window: 0.0,
                ..o.clone()
            },
            "early_window",
        ),
        (
            KickCmcOptions {
                clearance_lipschitz: f64::NAN,
                ..o.clone()
            },
            "clearance_lipschitz",
        ),
        (
            KickCmcOptions {
                defensive: 1.0,
                ..o.clone()
            },
            "defensive",
        ),
        (
            KickCmcOptions {
                pre: vec![SlopeProposal {
                    mean: 0.0,
                    scale: -1.0,
                }],
                ..o.clone()
            },
            "pre",
        ),
    ] {
        let msg = bad.check().unwrap_err().to_string();
        assert!(msg.contains(name), "{msg}");
    }
}

/// On flat ground from the limit cycle's pre-impact state, `kick_steps` walks the cycle: every
/// heel strike at the fixed point's `theta`, every step as long as the first, no fall.
#[test]
fn kick_steps_walk_the_limit_cycle_on_flat_ground() {
    let w = Walker::paper(Model::B);
    let c = paper_limit_cycle(&w).unwrap();
    let steps = kick_steps(&w, 0.01, &c.xi, 0.0, &[0.0, 0.0, 0.0]).unwrap();
    assert_eq!(steps.len(), 4);
    for st in &steps {
        assert!(!st.fell);
        assert!(
            (st.theta - c.xi[0]).abs() < 1e-6,
            "{} vs {}",
            st.theta,
            c.xi[0]
        );
        assert!((st.period - steps[0].period).abs() < 1e-6);
        assert!(st.period > 0.2 && st.period < 1.0);
    }
}
