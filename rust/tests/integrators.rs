//! MODEL.md section 8: the adaptive Dormand-Prince scheme against RK4.
//!
//! RK4 at 1 ms is itself ~1e-4 away from the converged fixed point of Model B (its stiff
//! neck-head mode, eigenvalue near -1.6e3 1/s, puts h*lambda at -1.6), so "reproduce the RK4 1 ms
//! fixed point to 1e-6" cannot be met by any accurate scheme; the acceptance is checked against
//! the converged RK4 reference (dt = 62.5 us), which RK4 at 1 ms misses by the amount printed.

mod common;

use common::{cycle, dist, episodes, walker_dt};
use headstab::{Integrator, Model, NeckDrive, Walker, WalkerParams};

fn dp_walker(model: Model) -> Walker {
    Walker::new(
        model,
        WalkerParams {
            integrator: Integrator::dormand_prince_default(),
            ..WalkerParams::default()
        },
        NeckDrive::PaperPd,
    )
    .unwrap()
}

#[test]
fn dormand_prince_reproduces_the_converged_fixed_point() {
    for model in [Model::A, Model::B] {
        let reference = cycle(&walker_dt(model, 6.25e-5)).xi;
        let rk4_1ms = cycle(&walker_dt(model, 1e-3)).xi;
        let dp = cycle(&dp_walker(model)).xi;
        eprintln!(
            "{model:?}: |DP - ref| = {:.2e}, |RK4 1 ms - ref| = {:.2e}",
            dist(&dp, &reference),
            dist(&rk4_1ms, &reference)
        );
        assert!(dist(&dp, &reference) < 1e-6);
    }
}

#[test]
fn dormand_prince_gives_the_same_fall_steps_on_rough_terrain() {
    for model in [Model::A, Model::B] {
        let fine = walker_dt(model, 1.25e-4);
        let xi = cycle(&fine).xi;
        let dp = dp_walker(model);
        let a = episodes(&fine, &xi, 0.03, 11, 16, 300);
        let b = episodes(&dp, &xi, 0.03, 11, 16, 300);
        let same = a.iter().zip(&b).filter(|(x, y)| x.steps == y.steps).count();
        let rk4 = episodes(&walker_dt(model, 1e-3), &xi, 0.03, 11, 16, 300);
        let same_rk4 = a
            .iter()
            .zip(&rk4)
            .filter(|(x, y)| x.steps == y.steps)
            .count();
        eprintln!(
            "{model:?}: DP {same}/16, RK4 1 ms {same_rk4}/16 episodes fall at the reference step"
        );
        assert_eq!(same, 16);
    }
}

fn walker_with(model: Model, integrator: Integrator) -> Walker {
    Walker::new(
        model,
        WalkerParams {
            integrator,
            ..WalkerParams::default()
        },
        NeckDrive::PaperPd,
    )
    .unwrap()
}

/// The graded Rosenbrock-W grid (0.3125 ms doubling to 5 ms) and the default `Auto`
/// (Rosenbrock-W up to 7.5 ms for B, Dormand-Prince at rtol 3e-6 for A): fixed points at least
/// as close to the converged one as RK4 at 1 ms is for Model B (MODEL.md's 3.3e-4). Measured:
/// Rosenbrock-W 6.0e-5 for B (RK4 at 1 ms: 3.3e-4) but 1.6e-4 for A (RK4 at 1 ms: 4.4e-8;
/// Model A has no stiff mode, so the third-order 5 ms steps only lose there); `Auto` 2.0e-4 for
/// B and 5.0e-7 for A.
#[test]
fn rosenbrock_w_and_auto_meet_the_fixed_point_acceptance() {
    for model in [Model::A, Model::B] {
        let reference = cycle(&walker_dt(model, 6.25e-5)).xi;
        let rk4 = dist(&cycle(&walker_dt(model, 1e-3)).xi, &reference);
        for integ in [Integrator::rosenbrock_w_default(), Integrator::Auto] {
            let got = dist(&cycle(&walker_with(model, integ)).xi, &reference);
            eprintln!("{model:?} {integ:?}: |xi - ref| = {got:.2e}, RK4 1 ms {rk4:.2e}");
            assert!(got <= rk4.max(3.3e-4), "{model:?} {integ:?}: {got:e}");
        }
    }
}

/// Episodes that fall at the same step as fine RK4 (125 us), for `integ` and for RK4 at 1 ms,
/// from fine RK4's fixed point on the same terrain streams (seed 11).
fn same_fall_steps(model: Model, integ: Integrator, sigma: f64, n: u64, cap: u64) -> [usize; 2] {
    let fine = walker_dt(model, 1.25e-4);
    let xi = cycle(&fine).xi;
    let reference = episodes(&fine, &xi, sigma, 11, n, cap);
    let count = |w: &Walker| {
        let got = episodes(w, &xi, sigma, 11, n, cap);
        reference
            .iter()
            .zip(&got)
            .filter(|(a, b)| a.steps == b.steps)
            .count()
    };
    [
        count(&walker_with(model, integ)),
        count(&walker_dt(model, 1e-3)),
    ]
}

#[test]
fn rosenbrock_w_falls_at_the_reference_step_as_often_as_rk4() {
    let [same, same_rk4] = same_fall_steps(Model::B, Integrator::Auto, 0.03, 16, 300);
    eprintln!("B: Auto (Rosenbrock-W, 7.5 ms) {same}/16, RK4 1 ms {same_rk4}/16 at sigma 0.03");
    assert!(same >= same_rk4, "{same} < {same_rk4}");
}

/// MODEL.md section 8's fall-step acceptance for Model B in full: 64 seeded episodes at sigma
/// 0.02 and 0.03 each (cap 2000 steps), against fine RK4. Measured: the default `Auto` for
/// Model B (Rosenbrock-W up to 7.5 ms) 63/64 and 62/64 where RK4 at 1 ms gets 56 and 60 (the
/// 5 ms `rosenbrock_w` the same); for Model A (Dormand-Prince) 64/64 and 64/64 as RK4. About
/// 70 s on two shared cores.
#[test]
#[ignore = "slow: 2 x 64 fine-RK4 episodes (about a minute on two cores)"]
fn rosenbrock_w_meets_the_fall_step_acceptance_in_full() {
    for sigma in [0.02, 0.03] {
        let [same, same_rk4] = same_fall_steps(Model::B, Integrator::Auto, sigma, 64, 2000);
        eprintln!("B sigma {sigma}: Auto (Rosenbrock-W, 7.5 ms) {same}/64, RK4 1 ms {same_rk4}/64");
        assert!(same >= same_rk4, "sigma {sigma}: {same} < {same_rk4}");
        let [same, same_rk4] = same_fall_steps(Model::A, Integrator::Auto, sigma, 64, 2000);
        eprintln!("A sigma {sigma}: Auto (Dormand-Prince) {same}/64, RK4 1 ms {same_rk4}/64");
        assert!(same >= same_rk4, "A sigma {sigma}: {same} < {same_rk4}");
    }
}
