//! Fixed points of both gaits, their stability, the random-start cross-check, and the
//! heel-strike map on the cycle.

mod common;

use common::{cycle, dist, kin, walker_dt};
use headstab::events::{apply_toe_off_impulse, leg_exchange};
use headstab::limit_cycle::{paper_table, random_start_average};
use headstab::model::LP;
use headstab::{Integrator, Model, NeckDrive, Walker, WalkerParams};

/// The Newton fixed point of the 1 ms RK4 map is a fixed point of the *exact* step-to-step map up
/// to RK4's error: re-integrating one step from it with finer RK4 steps and with the adaptive
/// Dormand-Prince scheme (a second method) returns within the documented 1 ms discretization
/// error (MODEL.md section 8: 4e-8 for A, 3e-4 for B), the two methods agree with each other far
/// better than that, and for Model A the residual behaves as RK4's error, `c (dt0^4 - h^4)`.
/// (The Newton residual itself is what Newton stops at and is not evidence.)
#[test]
fn both_models_have_stable_fixed_points_from_the_paper_table() {
    for model in [Model::A, Model::B] {
        let rk4 = walker_dt(model, 1e-3);
        let c = cycle(&rk4);
        assert!(
            c.floquet_moduli[0] < 1.0,
            "{model:?} moduli {:?}",
            c.floquet_moduli
        );
        assert_eq!(
            c.floquet_moduli.len(),
            if model == Model::B { 11 } else { 7 }
        );
        let residual = |w: &Walker| {
            let (res, next) = w.step_map(&c.xi, 0.0).unwrap();
            assert!(res.fall.is_none());
            (dist(&next, &c.xi), next)
        };
        let (r_half, _) = residual(&walker_dt(model, 5e-4));
        let (r_fine, s_fine) = residual(&walker_dt(model, 1.25e-4));
        let dp = Walker::new(
            model,
            WalkerParams {
                integrator: headstab::Integrator::dormand_prince_default(),
                ..WalkerParams::default()
            },
            NeckDrive::PaperPd,
        )
        .unwrap();
        let (r_dp, s_dp) = residual(&dp);
        let methods = dist(&s_fine, &s_dp);
        eprintln!(
            "{model:?}: return-map residual at the 1 ms fixed point: RK4 0.5 ms {r_half:.3e}, \
             0.125 ms {r_fine:.3e}, DP {r_dp:.3e}; |RK4 fine - DP| {methods:.2e}"
        );
        let bound = if model == Model::B { 1e-3 } else { 2e-7 };
        assert!(r_fine < bound && r_dp < bound, "{model:?}: {r_fine} {r_dp}");
        assert!(
            methods < 0.15 * r_fine,
            "{model:?}: methods differ by {methods}"
        );
        if model == Model::A {
            // RK4 4th order: r(h) = c (dt0^4 - h^4), so r(dt0/2) / r(dt0/8) = (15/16) / (4095/4096)
            let ratio = r_half / r_fine;
            let want = (15.0 / 16.0) / (4095.0 / 4096.0);
            assert!(
                (ratio - want).abs() < 0.01,
                "{model:?}: ratio {ratio} vs {want}"
            );
        }
        // and of the map of the walker itself with the default event tolerance (not Newton's)
        let (r_self, _) = residual(&rk4);
        assert!(r_self < 1e-10, "{model:?}: {r_self}");
        // within a few percent of the paper's table where the entries are not near zero
        let paper = paper_table(model);
        for k in [0usize, 2, 10] {
            let rel = (c.xi[k] - paper[k]).abs() / paper[k].abs();
            assert!(
                rel < 0.05,
                "{model:?} entry {k}: ours {} paper {}",
                c.xi[k],
                paper[k]
            );
        }
        assert!(c.step_period > 0.4 && c.step_period < 0.7);
    }
}

/// Model A's steps are longer than Model B's (paper: 18 % longer).
#[test]
fn rigid_neck_takes_longer_steps() {
    let a = cycle(&Walker::paper(Model::A));
    let b = cycle(&Walker::paper(Model::B));
    assert!(a.step_length > 1.1 * b.step_length);
}

#[test]
fn random_starts_converge_to_the_newton_fixed_point() {
    for model in [Model::A, Model::B] {
        for w in [walker_dt(model, 1e-3), Walker::paper(model)] {
            let c = cycle(&w);
            let mut half = [0.0; 12];
            for (k, h) in half.iter_mut().enumerate() {
                *h = 0.05 * paper_table(model)[k].abs();
            }
            let est = random_start_average(&w, &paper_table(model), &half, 8, 200, 220, 3).unwrap();
            assert!(est.viable >= 6, "{model:?}: {} of 8 viable", est.viable);
            let d = dist(&est.mean, &c.xi);
            eprintln!(
                "{model:?} {:?}: random-start average {d:.2e} from Newton",
                w.params().integrator
            );
            // RK4's map is smooth; the default's Dormand-Prince for A picks its steps from the
            // state, so its map is smooth only piecewise and the average settles within its
            // tolerance-level accuracy (5e-7 from the converged point, tests/integrators.rs)
            let tol = if w.params().integrator == Integrator::Rk4 || model == Model::B {
                1e-8
            } else {
                1e-6
            };
            assert!(d < tol, "{model:?}: {:?}", est.mean);
        }
    }
}

/// On the limit cycle: Model B's new stance leg is barely loaded at heel strike (l_p'+ near
/// zero), Model A's clearly compresses (MODEL.md section 6).
#[test]
fn post_impact_leg_velocity_on_the_cycle() {
    let mut lpd = Vec::new();
    for model in [Model::A, Model::B] {
        let w = Walker::paper(model);
        let c = cycle(&w);
        let mut st = w.state_from_section(&c.xi).unwrap();
        let p = w.params().clone();
        apply_toe_off_impulse(model, &st.q, &mut st.qd, &p);
        // after the toe-off the hip recedes from the old toe at v_ref (skeleton kinematics)
        let hip = kin::points(&st.q, &p)[kin::HIP];
        let v_hip = kin::point_velocities(&st.q, &st.qd, &p)[kin::HIP];
        let radial = kin::dot(v_hip, kin::unit(hip));
        assert!((radial - p.v_ref).abs() < 1e-9, "{model:?}: {radial}");
        let (q, qd, _) = leg_exchange(model, &st.q, &st.qd, &p);
        // l_p'+ is the new hip's velocity along the new leg, from the skeleton
        let hip = kin::points(&q, &p)[kin::HIP];
        let v_hip = kin::point_velocities(&q, &qd, &p)[kin::HIP];
        let along = kin::dot(v_hip, kin::unit(hip));
        assert!(
            (along - qd[LP]).abs() < 1e-9,
            "{model:?}: {along} vs {}",
            qd[LP]
        );
        lpd.push(along);
    }
    eprintln!("l_p'+: A {:.4} B {:.4}", lpd[0], lpd[1]);
    assert!(lpd[0] < -0.1, "Model A l_p'+ = {}", lpd[0]);
    assert!(lpd[1].abs() < 0.05, "Model B l_p'+ = {}", lpd[1]);
}

/// Model B driven through the external-torque hook by stiff springs on the relative angles
/// (gamma - alpha, beta - gamma) approaches Model A's single-support motion as the stiffness
/// grows (error ~ 1/k). The *gait* does not: a spring, however stiff, transmits no impulse, so at
/// heel strike the neck and head velocities jump relative to the torso where Model A's rigid neck
/// carries an impulsive torque; that relative motion is then damped out every step. The stiff-spring
/// fixed point stays ~1.3 (in theta') from Model A's — see the closing note of the core issue.
#[test]
fn stiff_relative_neck_springs_approach_model_a_in_single_support() {
    use headstab::integrate::{rk4_step, State};
    let dt = 1e-4;
    let a = cycle(&walker_dt(Model::A, dt));
    let wa = walker_dt(Model::A, dt);
    let start = wa.start_after_heel_strike(&a.xi, 0.0).unwrap();
    let mut x0: State = [0.0; 12];
    x0[..6].copy_from_slice(&start.q);
    x0[6..].copy_from_slice(&start.qd);
    let flow = |w: &Walker| {
        let f = |s: &State| w.dynamics.rhs(s);
        let mut x = x0;
        for _ in 0..3000 {
            x = rk4_step(&f, &x, dt);
        }
        x
    };
    let xa = flow(&wa);
    let mut last = f64::INFINITY;
    for k in [1e2, 1e3, 1e4] {
        let c_damp = 0.5;
        let neck: headstab::control::NeckFeedback =
            std::sync::Arc::new(move |q: &[f64; 6], qd: &[f64; 6]| {
                [
                    -k * (q[4] - q[3]) - c_damp * (qd[4] - qd[3]),
                    -k * (q[5] - q[4]) - c_damp * (qd[5] - qd[4]),
                ]
            });
        let w = Walker::new(
            Model::B,
            WalkerParams {
                dt,
                ..WalkerParams::default()
            },
            NeckDrive::Feedback(neck),
        )
        .unwrap();
        let xb = flow(&w);
        let d = xa
            .iter()
            .zip(&xb)
            .take(4)
            .chain(xa.iter().zip(&xb).skip(6).take(4))
            .fold(0.0f64, |m, (p, q)| m.max((p - q).abs()));
        eprintln!("k = {k:e}: lower-body + torso distance to Model A after 0.3 s: {d:.3e}");
        assert!(
            d < 0.5 * last,
            "distance {d} did not shrink enough (previous {last})"
        );
        last = d;
    }
    assert!(last < 1e-3, "final distance {last}");
}
