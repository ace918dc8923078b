//! Energy conservation of the single-support dynamics and 4th-order convergence of RK4.

use headstab::control::spring_energy;
use headstab::integrate::{rk4_step, State};
use headstab::model::{gravitational_energy, kinetic_energy, Model};
use headstab::{NeckDrive, Walker, WalkerParams};

/// Every damper and PD gain zero except the hip spring, toe spring bilateral.
fn conservative() -> WalkerParams {
    WalkerParams {
        k_toe_d: 0.0,
        k_hip_d: 0.0,
        k_t_p: 0.0,
        k_t_d: 0.0,
        k_n_p: 0.0,
        k_n_d: 0.0,
        k_h_p: 0.0,
        k_h_d: 0.0,
        toe_unilateral: false,
        toe_off_impulse: false,
        ..WalkerParams::default()
    }
}

/// A gentle start near the upright stance: without trunk, neck and head control the walker is
/// an unstable chain of inverted pendulums, so a start close to upright keeps the 1 s motion in a
/// physically meaningful range (the torso and head still drift and the legs swing).
fn start() -> State {
    [
        0.02, 0.99, 0.35, 0.01, 0.005, -0.005, 0.1, 0.02, -0.3, 0.02, -0.01, 0.01,
    ]
}

fn total_energy(x: &State, p: &WalkerParams) -> f64 {
    let q: [f64; 6] = x[..6].try_into().unwrap();
    let qd: [f64; 6] = x[6..].try_into().unwrap();
    kinetic_energy(&q, &qd, p) + gravitational_energy(&q, p) + spring_energy(&q, p)
}

/// Largest relative energy error over 1 s with step `dt`.
fn drift(model: Model, dt: f64) -> f64 {
    drift_with(model, dt, conservative())
}

fn drift_with(model: Model, dt: f64, p: WalkerParams) -> f64 {
    let w = Walker::new(model, p.clone(), NeckDrive::PaperPd).unwrap();
    let mut x = start();
    let mut q: [f64; 6] = x[..6].try_into().unwrap();
    let mut qd: [f64; 6] = x[6..].try_into().unwrap();
    model.tie(&mut q, &mut qd);
    x[..6].copy_from_slice(&q);
    x[6..].copy_from_slice(&qd);
    let e0 = total_energy(&x, &p);
    let n = (1.0 / dt).round() as usize;
    let f = |s: &State| w.dynamics.rhs(s);
    let mut worst: f64 = 0.0;
    for _ in 0..n {
        x = rk4_step(&f, &x, dt);
        worst = worst.max((total_energy(&x, &p) - e0).abs() / e0.abs());
    }
    worst
}

#[test]
fn energy_drift_is_fourth_order_and_small() {
    // Model A: exactly the configuration and bounds.
    {
        let model = Model::A;
        let d1 = drift(model, 1e-3);
        let d2 = drift(model, 5e-4);
        let d3 = drift(model, 2.5e-4);
        let (r1, r2) = (d1 / d2, d2 / d3);
        eprintln!("{model:?}: drift {d1:.3e} {d2:.3e} {d3:.3e}, ratios {r1:.2} {r2:.2}");
        assert!(
            d3 < 1e-5,
            "{model:?}: relative drift {d3:e} over 1 s at 0.25 ms"
        );
        // RK4 is 4th order: each halving of dt divides the drift by 2^4 = 16 (measured 17.1 and
        // 16.6); a 3rd- or 5th-order error (8 or 32) falls outside
        for r in [r1, r2] {
            assert!((12.0..24.0).contains(&r), "{model:?}: halving ratio {r}");
        }
    }
}

/// Model B with every gain zero but the hip spring leaves the point-mass neck and head as a free
/// double inverted pendulum on the torso, whose folding mode (light neck, head mass nearly fixed)
/// is far faster than the gait: at 0.25 ms its drift is 2.5e-3. The drift is 4th order once dt
/// resolves it (the measured ratios are above 16 while still pre-asymptotic) and below 1e-5 at
/// 62.5 us.
#[test]
fn free_neck_energy_drift_is_fourth_order_at_fine_steps() {
    let d1 = drift(Model::B, 2.5e-4);
    let d2 = drift(Model::B, 1.25e-4);
    let d3 = drift(Model::B, 6.25e-5);
    eprintln!("B free neck: drift {d1:.3e} {d2:.3e} {d3:.3e}");
    for r in [d1 / d2, d2 / d3] {
        assert!((12.0..40.0).contains(&r), "halving ratio {r}");
    }
    assert!(d3 < 1e-5, "relative drift {d3:e} at 62.5 us");
}

/// RK4 on a smooth swing (bilateral toe, paper gains): the end-state error against a fine
/// reference falls by ~16 per halving.
#[test]
fn rk4_converges_at_fourth_order_on_a_swing() {
    for model in [Model::A, Model::B] {
        let p = WalkerParams {
            toe_unilateral: false,
            ..WalkerParams::default()
        };
        let w = Walker::new(model, p, NeckDrive::PaperPd).unwrap();
        let f = |s: &State| w.dynamics.rhs(s);
        let mut x0 = [
            -0.25, 0.99, -0.5, -0.03, -0.026, -0.004, 1.3, 0.0, 1.1, -0.27, -0.06, -0.01,
        ];
        if model == Model::A {
            x0[4] = x0[3];
            x0[5] = x0[3];
            x0[10] = x0[9];
            x0[11] = x0[9];
        }
        let run = |dt: f64| {
            let n = (0.2 / dt).round() as usize;
            let mut x = x0;
            for _ in 0..n {
                x = rk4_step(&f, &x, dt);
            }
            x
        };
        let reference = run(1.5625e-5);
        let err = |dt: f64| {
            let x = run(dt);
            x.iter()
                .zip(&reference)
                .fold(0.0f64, |m, (a, b)| m.max((a - b).abs()))
        };
        let (e1, e2, e3) = (err(5e-4), err(2.5e-4), err(1.25e-4));
        let (r1, r2) = (e1 / e2, e2 / e3);
        eprintln!("{model:?}: errors {e1:.3e} {e2:.3e} {e3:.3e}, ratios {r1:.2} {r2:.2}");
        // 2^4 = 16 per halving (A: 16.3, 16.0). Model B's first halving is pre-asymptotic
        // (measured 25): at 0.5 ms its stiff neck-head mode has h lambda = -0.8
        let first = if model == Model::A {
            12.0..20.0
        } else {
            12.0..32.0
        };
        assert!(first.contains(&r1), "{model:?}: first ratio {r1}");
        assert!((12.0..20.0).contains(&r2), "{model:?}: ratio {r2}");
    }
}
