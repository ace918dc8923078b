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
