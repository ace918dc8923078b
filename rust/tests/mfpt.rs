//! MFPT estimators: coverage on synthetic chains with known answers, agreement between
//! estimators, determinism across thread counts, input validation.
//!
//! Long validations on the walkers are `#[ignore]`d (run with `-- --ignored`); the
//! `mfpt` example prints the full tables.

mod common;

use headstab::limit_cycle::paper_limit_cycle;
use headstab::mfpt::{
    direct, kernel::DEFAULT_RANK_TOL, mfpt_ams, mfpt_subset, rare_is, renewal, walker_kernel,
    AmsOptions, Ar1Process, DirectOptions, GeometricProcess, IsOptions, IsProposal, Kernel,
    MfptResult, RenewalOptions, StepOutcome, StepProcess, Stream, SubsetOptions, Tilt,
    WalkerProcess,
};
use headstab::{HeadstabError, Model, Walker};

const XI0: [f64; 12] = [0.0; 12];

fn pool(n: usize) -> rayon::ThreadPool {
    rayon::ThreadPoolBuilder::new()
        .num_threads(n)
        .build()
        .unwrap()
}

fn overlap(a: &MfptResult, b: &MfptResult) -> bool {
    a.ci95.0 <= b.ci95.1 && b.ci95.0 <= a.ci95.1
}

fn assert_arg<T: std::fmt::Debug>(r: headstab::Result<T>, name: &str) {
    match r {
        Err(HeadstabError::InvalidArgument { name: n, .. }) => assert_eq!(n, name),
        other => panic!("expected InvalidArgument({name}), got {other:?}"),
    }
}

#[test]
fn direct_ci_covers_geometric_mfpt() {
    // Constant fall probability 0.05: MFPT = 19 exactly.
    let g = GeometricProcess::new(0.05).unwrap();
    let exact = g.exact_mfpt();
    let reps = 200;
    let mut covered = 0;
    for seed in 0..reps {
        let r = direct(
            &g,
            &XI0,
            &DirectOptions {
                episodes: 200,
                max_steps: 1_000_000,
                seed,
            },
        )
        .unwrap();
        assert_eq!(r.censored, 0);
        assert_eq!(r.falls, 200);
        covered += r.covers(exact) as u32;
    }
    let frac = covered as f64 / reps as f64;
    eprintln!("uncensored coverage {frac}");
    assert!(frac >= 0.90, "coverage {frac}");
}

#[test]
fn censored_mle_ci_covers_geometric_mfpt() {
    // Cap at 20 steps with MFPT 49: most episodes are censored, never dropped.
    let g = GeometricProcess::new(0.02).unwrap();
    let exact = g.exact_mfpt();
    let reps = 200;
    let mut covered = 0;
    let mut mean_est = 0.0;
    for seed in 0..reps {
        let r = direct(
            &g,
            &XI0,
            &DirectOptions {
                episodes: 300,
                max_steps: 20,
                seed: 1000 + seed,
            },
        )
        .unwrap();
        assert!(r.censored > 100);
        assert_eq!(r.episodes, 300);
        assert_eq!(r.falls + r.censored, 300);
        covered += r.covers(exact) as u32;
        mean_est += r.estimate / reps as f64;
    }
    let frac = covered as f64 / reps as f64;
    eprintln!("censored coverage {frac}, mean estimate {mean_est} (exact {exact})");
    assert!(frac >= 0.90, "coverage {frac}");
    assert!((mean_est / exact - 1.0).abs() < 0.05);
}

fn ar1() -> (Ar1Process, Kernel) {
    // x' = 0.5 x + z, fall when |x'| > 3.5: MFPT ~ 4e2 steps.
    let p = Ar1Process::new(0.5, 1.0, 3.5).unwrap();
    let var = p.stationary_variance();
    // Kernel |x| < 0.3 sd.
    let k = Kernel::new(
        vec![0],
        vec![0.0],
        &[vec![var]],
        0.09,
        0.0,
        "AR(1) variance",
    )
    .unwrap();
    (p, k)
}

#[test]
fn ar1_renewal_rare_and_is_agree_with_direct() {
    let (p, k) = ar1();
    let d = direct(
        &p,
        &XI0,
        &DirectOptions {
            episodes: 20_000,
            max_steps: 10_000_000,
            seed: 1,
        },
    )
    .unwrap();
    let rn = renewal(
        &p,
        &XI0,
        &k,
        &RenewalOptions {
            excursions: 50_000,
            seed: 2,
            ..Default::default()
        },
    )
    .unwrap();
    let am = mfpt_ams(
        &p,
        &XI0,
        &k,
        &AmsOptions {
            particles: 200,
            runs: 16,
            seed: 3,
            ..Default::default()
        },
    )
    .unwrap();
    let is = rare_is(
        &p,
        &XI0,
        &k,
        &IsOptions {
            pilot: 2000,
            excursions: 20_000,
            seed: 4,
            ..Default::default()
        },
    )
    .unwrap();
    for r in [&d, &rn, &am, &is] {
        eprintln!(
            "{:>9} {:9.2} [{:9.2}, {:9.2}] steps {}",
            r.method, r.estimate, r.ci95.0, r.ci95.1, r.total_steps
        );
    }
    assert!(d.relative_ci() < 0.05);
    assert!(overlap(&d, &rn), "renewal {rn:?}");
    assert!(overlap(&d, &am), "ams {am:?}");
    assert!(overlap(&d, &is), "is {is:?}");
    // The rare-event estimators simulate far fewer steps than direct MC.
    assert!(am.total_steps < d.total_steps / 4);
    assert!(is.total_steps < d.total_steps / 4);
}

/// The fall-path recorder ([`IsOptions::record_falls`]) against facts it does not compute: the
/// AR(1) chain's recurrence `x' = 0.5 x + e` links each recorded state to the next through the
/// recorded draw, and the last draw leaves `|x| <= 3.5`; the per-draw log likelihood ratios
/// sum to the fall's weight; a share times the final sample's size and `p_f` (= sum W F / N)
/// gives the weight back; the 10 kept are the heaviest 10 of a 40-fall record; all the falls
/// recorded share the whole of `p_f`; recording changes no result.
#[test]
fn recorded_fall_paths_are_the_heaviest_and_their_weights_add_up() {
    let (p, k) = ar1();
    let base = IsOptions {
        pilot: 2000,
        excursions: 5000,
        seed: 7,
        proposal: IsProposal::StateTilt,
        ..Default::default()
    };
    let plain = rare_is(&p, &XI0, &k, &base).unwrap();
    let rec = rare_is(
        &p,
        &XI0,
        &k,
        &IsOptions {
            record_falls: 10,
            ..base
        },
    )
    .unwrap();
    let more = rare_is(
        &p,
        &XI0,
        &k,
        &IsOptions {
            record_falls: 40,
            ..base
        },
    )
    .unwrap();
    assert_eq!((plain.estimate, plain.ci95), (rec.estimate, rec.ci95));
    assert_eq!(plain.falls, rec.falls);
    assert!(plain.fall_paths.is_empty());
    assert_eq!(rec.fall_paths.len(), 10);
    assert_eq!(rec.fall_paths[..], more.fall_paths[..10]);
    // every fall recorded: the shares are the whole of p_f
    let all = rare_is(
        &p,
        &XI0,
        &k,
        &IsOptions {
            record_falls: 100_000,
            ..base
        },
    )
    .unwrap();
    assert_eq!(all.fall_paths.len() as u64, all.falls);
    let total: f64 = all.fall_paths.iter().map(|f| f.weight_share).sum();
    assert!((total - 1.0).abs() < 1e-9, "{total}");
    let n = rec.diagnostics["final_excursions"];
    let p_f = rec.diagnostics["p_f"];
    for (i, f) in rec.fall_paths.iter().enumerate() {
        if i > 0 {
            assert!(f.log_weight <= rec.fall_paths[i - 1].log_weight);
        }
        let sum: f64 = f.log_ratios.iter().sum();
        assert!((sum - f.log_weight).abs() < 1e-9 * (1.0 + f.log_weight.abs()));
        assert!((f.weight_share * n * p_f / f.log_weight.exp() - 1.0).abs() < 1e-9);
        assert_eq!(f.draws.len(), f.log_ratios.len());
        assert_eq!(f.kernel_distance.len(), f.draws.len());
        assert_eq!(f.steps + 1, f.draws.len() as u64);
        // states: kernel distance = x^2 / (var d0), so |x| from it
        let var = p.stationary_variance();
        let x: Vec<f64> = f
            .kernel_distance
            .iter()
            .map(|d| (d * 0.09 * var).sqrt())
            .collect();
        // |x_{j+1}| = |0.5 x_j + e_j| for one sign of x_j
        let next = |j: usize| {
            let (a, b) = (0.5 * x[j] + f.draws[j], 0.5 * x[j] - f.draws[j]);
            [a.abs(), b.abs()]
        };
        for j in 0..f.draws.len() - 1 {
            let d = next(j).map(|v| (v - x[j + 1]).abs());
            assert!(d[0].min(d[1]) < 1e-6, "fall {i} draw {j}: {d:?}");
            assert!(x[j + 1] <= 3.5);
        }
        // the last draw takes the chain past the limit
        let last = next(f.draws.len() - 1);
        assert!(last[0].max(last[1]) > 3.5, "fall {i}: {last:?}");
    }
}

#[test]
fn deterministic_across_thread_counts() {
    let (p, k) = ar1();
    let run = |threads: usize| {
        pool(threads).install(|| {
            let d = direct(
                &p,
                &XI0,
                &DirectOptions {
                    episodes: 500,
                    max_steps: 1000,
                    seed: 9,
                },
            );
            let rn = renewal(
                &p,
                &XI0,
                &k,
                &RenewalOptions {
                    excursions: 500,
                    seed: 9,
                    ..Default::default()
                },
            );
            let am = mfpt_ams(
                &p,
                &XI0,
                &k,
                &AmsOptions {
                    particles: 30,
                    runs: 4,
                    seed: 9,
                    ..Default::default()
                },
            );
            let is = rare_is(
                &p,
                &XI0,
                &k,
                &IsOptions {
                    pilot: 200,
                    excursions: 500,
                    seed: 9,
                    ..Default::default()
                },
            );
            let ss = mfpt_subset(
                &p,
                &XI0,
                &k,
                &SubsetOptions {
                    samples: 100,
                    runs: 4,
                    seed: 9,
                    ..Default::default()
                },
            );
            [
                d.unwrap(),
                rn.unwrap(),
                am.unwrap(),
                is.unwrap(),
                ss.unwrap(),
            ]
        })
    };
    let (a, b) = (run(1), run(2));
    for (x, y) in a.iter().zip(&b) {
        assert!(x.same_as(y), "{x:?} vs {y:?}");
    }
    // The walker: short direct run on Model A.
    let w = Walker::paper(Model::A);
    let cycle = paper_limit_cycle(&w).unwrap();
    let wp = WalkerProcess::new(&w, 0.03).unwrap();
    let opts = DirectOptions {
        episodes: 24,
        max_steps: 200,
        seed: 5,
    };
    let r1 = pool(1).install(|| direct(&wp, &cycle.xi, &opts).unwrap());
    let r2 = pool(2).install(|| direct(&wp, &cycle.xi, &opts).unwrap());
    assert!(r1.same_as(&r2));
    // and subset simulation on the walker, scored by its stance-leg rate
    let k = walker_kernel(&w, &cycle, 0.03, 4.0, DEFAULT_RANK_TOL).unwrap();
    let opts = SubsetOptions {
        samples: 50,
        runs: 3,
        seed: 5,
        ..Default::default()
    };
    let s1 = pool(1).install(|| mfpt_subset(&wp, &cycle.xi, &k, &opts).unwrap());
    let s2 = pool(2).install(|| mfpt_subset(&wp, &cycle.xi, &k, &opts).unwrap());
    assert!(s1.same_as(&s2) && s1.estimate.is_finite());
}

#[test]
fn walker_model_a_estimators_agree() {
    // Model A at sigma = 0.01 (MFPT ~ 50 steps): direct, renewal and importance sampling.
    let w = Walker::paper(Model::A);
    let cycle = paper_limit_cycle(&w).unwrap();
    let sigma = 0.01;
    let p = WalkerProcess::new(&w, sigma).unwrap();
    let k = walker_kernel(&w, &cycle, sigma, 4.0, DEFAULT_RANK_TOL).unwrap();
    assert!(k.source.contains("lyapunov"));
    let d = direct(
        &p,
        &cycle.xi,
        &DirectOptions {
            episodes: 300,
            max_steps: 100_000,
            seed: 11,
        },
    )
    .unwrap();
    let rn = renewal(
        &p,
        &cycle.xi,
        &k,
        &RenewalOptions {
            excursions: 300,
            seed: 12,
            ..Default::default()
        },
    )
    .unwrap();
    let is = rare_is(
        &p,
        &cycle.xi,
        &k,
        &IsOptions {
            pilot: 100,
            excursions: 300,
            seed: 13,
            ..Default::default()
        },
    )
    .unwrap();
    for r in [&d, &rn, &is] {
        eprintln!(
            "{:>9} {:7.2} [{:7.2}, {:7.2}] steps {} {:.1}s",
            r.method, r.estimate, r.ci95.0, r.ci95.1, r.total_steps, r.wall_time_s
        );
        // the table is pre-filled with every reason at zero, so its size says nothing; its
        // counts must add up to the falls and name only real reasons
        assert_eq!(r.fall_reasons.values().sum::<u64>(), r.falls);
        let names: Vec<&str> = headstab::FallReason::ALL.iter().map(|f| f.name()).collect();
        assert!(r.fall_reasons.keys().all(|k| names.contains(&k.as_str())));
    }
    // direct's table, rebuilt from scratch: the same episodes (same seed and streams), their
    // falls counted here
    let eps = common::episodes(&w, &cycle.xi, sigma, 11, 300, 100_000);
    let mut counts = std::collections::BTreeMap::<String, u64>::new();
    for e in &eps {
        if let Some(f) = e.fall {
            *counts.entry(f.reason.name().to_string()).or_default() += 1;
        }
    }
    assert!(!counts.is_empty());
    for (name, n) in &d.fall_reasons {
        assert_eq!(*n, counts.get(name).copied().unwrap_or(0), "reason {name}");
    }
    assert_eq!(counts.values().sum::<u64>(), d.falls);
    eprintln!("direct's falls by reason, recounted: {counts:?}");
    assert!(overlap(&d, &rn));
    assert!(overlap(&d, &is));
}

/// A process without random draws: only the required methods, the trait's defaults for the rest
/// (sigma 0, no tilt, `reseed` a no-op); it walks 3 steps and falls.
#[derive(Debug, Clone)]
struct Deterministic {
    steps: u64,
}

impl StepProcess for Deterministic {
    fn reset(&mut self, _xi: &[f64; 12], _stream: Stream) -> headstab::Result<()> {
        self.steps = 0;
        Ok(())
    }
    fn step(&mut self) -> headstab::Result<StepOutcome> {
        if self.steps == 3 {
            return Ok(StepOutcome::Fall(headstab::Fall {
                reason: headstab::FallReason::Toppled,
                forward: true,
                step_time: 0.0,
            }));
        }
        self.steps += 1;
        Ok(StepOutcome::Step(XI0))
    }
    fn section(&self) -> [f64; 12] {
        XI0
    }
    fn steps(&self) -> u64 {
        self.steps
    }
}

#[test]
fn trait_defaults_without_noise() {
    let mut p = Deterministic { steps: 0 };
    assert!(p.noise().is_none());
    assert_eq!(p.sigma(), 0.0);
    assert_eq!(p.log_weight(), 0.0);
    assert!(p.noise_draws().is_empty());
    p.reseed(Stream::episode(1, 2));
    assert_arg(p.set_tilt(Tilt::gaussian(0.0, 2.0)), "tilt");
    let r = direct(
        &p,
        &XI0,
        &DirectOptions {
            episodes: 4,
            max_steps: 10,
            seed: 0,
        },
    )
    .unwrap();
    assert_eq!((r.estimate, r.falls, r.total_steps), (3.0, 4, 12));
}

#[test]
fn trait_defaults_with_noise() {
    // The defaults read the process's TerrainNoise: sigma, tilt from the next draw on (the
    // default timing), recorded draws and their log weight, reseeding.
    let mut p = Ar1Process::new(0.5, 0.7, 10.0).unwrap();
    assert_eq!(p.sigma(), 0.7);
    p.reset(&XI0, Stream::episode(3, 0)).unwrap();
    p.step().unwrap();
    assert!(p.noise_draws().is_empty());
    let t = Tilt::gaussian(1.0, 1.5);
    p.set_tilt(t).unwrap();
    p.step().unwrap();
    assert_eq!(p.noise_draws().len(), 1);
    let e = p.noise_draws()[0];
    assert!((p.log_weight() - t.log_ratio(e)).abs() < 1e-12);
    // a clone reseeded on another stream draws another future; on the same stream, the same
    let (mut a, mut b, mut c) = (p.clone(), p.clone(), p.clone());
    a.reseed(Stream::episode(9, 9));
    b.reseed(Stream::episode(9, 9));
    c.reseed(Stream::episode(9, 8));
    let (sa, sb, sc) = (a.step().unwrap(), b.step().unwrap(), c.step().unwrap());
    assert_eq!(sa, sb);
    assert_ne!(sa, sc);
    // the tilt is kept across reset, the draws and weight restart
    p.reset(&XI0, Stream::episode(3, 1)).unwrap();
    assert!(p.noise_draws().is_empty() && p.log_weight() == 0.0);
    p.step().unwrap();
    assert_eq!(p.noise_draws().len(), 1);
}

#[test]
fn set_tilt_timing_walker_now_liftoff_variant_at_reset() {
    // Documented difference: WalkerProcess tilts from the next draw, LiftoffFallProcess from the
    // next reset; from a reset on, both draw the same slopes.
    use headstab::variants::LiftoffFallProcess;
    let w = Walker::paper(Model::A);
    let xi = paper_limit_cycle(&w).unwrap().xi;
    let t = Tilt::gaussian(0.0, 2.0);
    let mut a = WalkerProcess::new(&w, 0.001).unwrap();
    let mut b = LiftoffFallProcess::new(&w, 0.001).unwrap();
    a.reset(&xi, Stream::episode(4, 0)).unwrap();
    b.reset(&xi, Stream::episode(4, 0)).unwrap();
    a.set_tilt(t).unwrap();
    b.set_tilt(t).unwrap();
    a.step().unwrap();
    b.step().unwrap();
    assert!(a.log_weight() != 0.0, "walker: tilted at once");
    assert_eq!(b.log_weight(), 0.0, "variant: not before the reset");
    a.reset(&xi, Stream::episode(4, 0)).unwrap();
    b.reset(&xi, Stream::episode(4, 0)).unwrap();
    assert_eq!(a.log_weight(), b.log_weight());
    assert_eq!(a.noise_draws(), b.noise_draws());
    assert_eq!(a.step().unwrap(), b.step().unwrap());
    assert_eq!(a.noise_draws(), b.noise_draws());
}

#[test]
fn walker_model_b_ams_agrees_with_direct() {
    // AMS on a walker, where direct MC is cheap: Model B at sigma = 0.04 (MFPT ~ 20 steps).
    let w = Walker::paper(Model::B);
    let cycle = paper_limit_cycle(&w).unwrap();
    let sigma = 0.04;
    let p = WalkerProcess::new(&w, sigma).unwrap();
    let k = walker_kernel(&w, &cycle, sigma, 4.0, DEFAULT_RANK_TOL).unwrap();
    let d = direct(
        &p,
        &cycle.xi,
        &DirectOptions {
            episodes: 400,
            max_steps: 100_000,
            seed: 31,
        },
    )
    .unwrap();
    let am = mfpt_ams(
        &p,
        &cycle.xi,
        &k,
        &AmsOptions {
            particles: 50,
            runs: 4,
            seed: 32,
            ..Default::default()
        },
    )
    .unwrap();
    for r in [&d, &am] {
        eprintln!(
            "{:>9} {:7.2} [{:7.2}, {:7.2}] steps {} {:.1}s",
            r.method, r.estimate, r.ci95.0, r.ci95.1, r.total_steps, r.wall_time_s
        );
    }
    assert_eq!(am.diagnostics["runs_extinct"], 0.0, "{am:?}");
    assert!(am.estimate.is_finite() && am.ci95.1.is_finite());
    assert!(overlap(&d, &am), "direct {:?} vs ams {:?}", d.ci95, am.ci95);
}

#[test]
fn bad_inputs_are_invalid_arguments() {
    let w = Walker::paper(Model::A);
    assert_arg(WalkerProcess::new(&w, f64::NAN), "sigma");
    assert_arg(WalkerProcess::new(&w, -0.01), "sigma");
    assert_arg(Ar1Process::new(0.5, f64::INFINITY, 1.0), "sigma");
    assert_arg(GeometricProcess::new(0.0), "p");
    let (p, k) = ar1();
    assert_arg(
        direct(
            &p,
            &XI0,
            &DirectOptions {
                episodes: 0,
                max_steps: 10,
                seed: 0,
            },
        ),
        "episodes",
    );
    assert_arg(
        direct(
            &p,
            &XI0,
            &DirectOptions {
                episodes: 5,
                max_steps: 0,
                seed: 0,
            },
        ),
        "max_steps",
    );
    let mut bad = XI0;
    bad[2] = f64::NAN;
    assert_arg(direct(&p, &bad, &DirectOptions::default()), "xi_start");
    assert_arg(
        renewal(
            &p,
            &XI0,
            &k,
            &RenewalOptions {
                excursions: 0,
                ..Default::default()
            },
        ),
        "excursions",
    );
    assert_arg(
        mfpt_ams(
            &p,
            &XI0,
            &k,
            &AmsOptions {
                particles: 1,
                ..Default::default()
            },
        ),
        "particles",
    );
    assert_arg(
        mfpt_ams(
            &p,
            &XI0,
            &k,
            &AmsOptions {
                runs: 1,
                ..Default::default()
            },
        ),
        "runs",
    );
    assert_arg(
        rare_is(
            &p,
            &XI0,
            &k,
            &IsOptions {
                elite: 1.5,
                ..Default::default()
            },
        ),
        "elite",
    );
    assert_arg(
        rare_is(
            &p,
            &XI0,
            &k,
            &IsOptions {
                excursions: 0,
                ..Default::default()
            },
        ),
        "excursions",
    );
    assert_arg(
        rare_is(&Deterministic { steps: 0 }, &XI0, &k, &IsOptions::default()),
        "tilt",
    );
    // the state tilt needs a process that shows its states: refused, naming the option
    let g = GeometricProcess::new(0.05).unwrap();
    let unit = Kernel::new(vec![0], vec![0.0], &[vec![1.0]], 1.0, 0.0, "unit").unwrap();
    assert_arg(
        rare_is(
            &g,
            &XI0,
            &unit,
            &IsOptions {
                proposal: IsProposal::StateTilt,
                ..Default::default()
            },
        ),
        "proposal",
    );
    assert_arg(
        Kernel::new(vec![0], vec![0.0], &[vec![1.0]], 0.0, 0.0, "x"),
        "d0",
    );
    assert_arg(
        Kernel::new(vec![0, 1], vec![0.0], &[vec![1.0]], 1.0, 0.0, "x"),
        "cov",
    );
    assert_arg(
        Kernel::new(vec![0], vec![0.0], &[vec![f64::NAN]], 1.0, 0.0, "x"),
        "cov",
    );
    let cycle = paper_limit_cycle(&w).unwrap();
    assert_arg(walker_kernel(&w, &cycle, 0.0, 4.0, 1e-3), "sigma");
    assert_arg(walker_kernel(&w, &cycle, 0.01, -1.0, 1e-3), "q");
    assert_arg(walker_kernel(&w, &cycle, f64::NAN, 4.0, 1e-3), "sigma");
    let mut wp = WalkerProcess::new(&w, 0.01).unwrap();
    assert_arg(wp.set_tilt(Tilt::gaussian(0.0, -1.0)), "tilt");
}

#[test]
#[ignore = "long: Model B at sigma = 0.02 (MFPT ~ 450), all estimators vs direct"]
fn walker_model_b_validation() {
    let w = Walker::paper(Model::B);
    let cycle = paper_limit_cycle(&w).unwrap();
    let sigma = 0.02;
    let p = WalkerProcess::new(&w, sigma).unwrap();
    let k = walker_kernel(&w, &cycle, sigma, 4.0, DEFAULT_RANK_TOL).unwrap();
    let d = direct(
        &p,
        &cycle.xi,
        &DirectOptions {
            episodes: 400,
            max_steps: 1_000_000,
            seed: 21,
        },
    )
    .unwrap();
    let is = rare_is(
        &p,
        &cycle.xi,
        &k,
        &IsOptions {
            pilot: 500,
            excursions: 2000,
            seed: 22,
            ..Default::default()
        },
    )
    .unwrap();
    let rn = renewal(
        &p,
        &cycle.xi,
        &k,
        &RenewalOptions {
            excursions: 1000,
            seed: 23,
            ..Default::default()
        },
    )
    .unwrap();
    for r in [&d, &rn, &is] {
        eprintln!(
            "{:>9} {:7.2} [{:7.2}, {:7.2}] steps {} {:.1}s",
            r.method, r.estimate, r.ci95.0, r.ci95.1, r.total_steps, r.wall_time_s
        );
    }
    assert!(overlap(&d, &is));
    assert!(overlap(&d, &rn));
}

/// The direct estimator's point estimates and intervals by hand, with the quantiles taken from
/// standard tables (not from the code): uncensored, the sample mean +- 1.96 s / sqrt(n);
/// censored, the geometric MLE S / f with `[2S / chi2(2f+2, .975), 2S / chi2(2f, .025)]`. The
/// upper limit at f = 2 uses chi2(4, .025), where the Wilson-Hilferty approximation is 7 % low
/// (0.449 for the table's 0.484): the interval is that much wider above, never narrower.
#[test]
fn direct_intervals_by_hand_from_tabulated_quantiles() {
    use headstab::mfpt::direct::{summarize, Episode};
    use headstab::{Fall, FallReason};
    let fall = |reason| {
        Some(Fall {
            reason,
            forward: true,
            step_time: 0.4,
        })
    };
    let eps = [10u64, 20, 30].map(|steps| Episode {
        steps,
        fall: fall(FallReason::Toppled),
    });
    let r = summarize(&eps, 0, 0.01);
    let half = 1.959_964 * 10.0 / 3f64.sqrt();
    assert!((r.estimate - 20.0).abs() < 1e-12);
    assert!((r.ci95.0 - (20.0 - half)).abs() < 1e-5 && (r.ci95.1 - (20.0 + half)).abs() < 1e-5);
    assert_eq!(r.fall_reasons["toppled"], 3);
    let eps = [
        Episode {
            steps: 5,
            fall: fall(FallReason::BodyContact),
        },
        Episode {
            steps: 10,
            fall: None,
        },
        Episode {
            steps: 15,
            fall: fall(FallReason::Stall),
        },
    ];
    let r = summarize(&eps, 0, 0.01);
    assert_eq!((r.falls, r.censored, r.total_steps), (2, 1, 30));
    assert!((r.estimate - 15.0).abs() < 1e-12);
    let lo = 60.0 / 14.449; // chi2(6, 0.975)
    let hi = 60.0 / 0.4844; // chi2(4, 0.025)
    assert!((r.ci95.0 / lo - 1.0).abs() < 3e-3, "{:?} vs {lo}", r.ci95);
    assert!(
        r.ci95.1 >= hi && r.ci95.1 < 1.08 * hi,
        "{:?} vs {hi}",
        r.ci95
    );
    assert_eq!(r.fall_reasons["body_contact"], 1);
    assert_eq!(r.fall_reasons["stall"], 1);
    assert_eq!(r.fall_reasons["toppled"], 0);
}

/// Subset simulation's scripted draws are the slopes the walker walks (each step's next slope,
/// in std units), then the stream's, all with likelihood ratio 1.
#[test]
fn scripted_draws_are_the_slopes_walked() {
    use std::sync::Arc;
    let w = Walker::paper(Model::B);
    let cycle = paper_limit_cycle(&w).unwrap();
    let mut p = WalkerProcess::new(&w, 0.01).unwrap();
    p.set_script(Arc::new(vec![0.0; 11])).unwrap();
    p.reset(&cycle.xi, Stream::derive(1, &[2])).unwrap();
    for _ in 0..12 {
        assert!(matches!(p.step().unwrap(), StepOutcome::Step(_)));
    }
    let d = p.noise_draws();
    assert_eq!(d.len(), 13);
    assert_eq!(&d[..11], &[0.0; 11][..]);
    // after the script, nominal draws from the stream (not zero)
    assert!(d[11] != 0.0 && d[12] != 0.0);
    assert_eq!(p.noise_log_ratios().iter().sum::<f64>(), 0.0);
}
