//! Joint torques and generalized forces (MODEL.md section 3) against virtual work computed from
//! the skeleton: each joint torque does work at the *relative* angular velocity of the two
//! bodies it connects (body angles from the directions between the skeleton's points, rates by
//! finite differences of positions, `common::kin`), and the toe force at the rate of the
//! toe-hip distance. None of it uses `control::generalized_forces`, the crate's Jacobians or
//! its mass matrix.

mod common;

use common::kin::{
    body_rate_jacobian, body_rates, dot, point_jacobian, point_velocities, points, unit, HIP,
};
use headstab::control::{generalized_forces, JointTorques};
use headstab::dynamics::Dynamics;
use headstab::model::{gravitational_energy, kinetic_energy, Model, ALPHA, BETA, GAMMA, NQ};
use headstab::{NeckDrive, WalkerParams};

/// Generalized forces of the torques by virtual work on the skeleton: `Q_k = f dl/dq_k +
/// sum_j tau_j d(relative angle_j)/dq_k`, with the relative angles of MODEL.md section 3:
/// hip `theta` = stance leg minus swing leg (> 0 with the swing leg ahead), trunk = torso minus
/// stance leg, neck = neck minus torso, head = head minus neck (absolute angles clockwise from
/// the vertical, each body's from the direction between its two end points).
fn virtual_work_forces(q: &[f64; NQ], t: &JointTorques, p: &WalkerParams) -> [f64; NQ] {
    let w = body_rate_jacobian(q, p);
    let j = point_jacobian(q, p);
    let axis = unit(points(q, p)[HIP]);
    std::array::from_fn(|k| {
        let w = w[k];
        t.f_toe * dot(j[k][HIP], axis)
            + t.tau_hip * (w[0] - w[1])
            + t.tau_t * (w[2] - w[0])
            + t.tau_n * (w[3] - w[2])
            + t.tau_h * (w[4] - w[3])
    })
}

fn states() -> Vec<([f64; NQ], [f64; NQ])> {
    vec![
        (
            [0.21, 0.985, 0.48, -0.03, -0.02, 0.01],
            [-1.3, 0.02, 1.1, -0.28, -0.07, -0.013],
        ),
        (
            [-0.3, 1.02, -0.55, 0.2, -0.4, 0.6],
            [0.7, -0.3, -2.0, 1.1, 3.0, -4.0],
        ),
        (
            [0.05, 0.97, 0.1, -0.5, 0.3, -0.2],
            [1.5, 0.5, 0.4, -0.9, 2.2, 1.7],
        ),
    ]
}

/// Each joint's torque alone: its generalized force equals the virtual work of the torque at
/// the relative rotation of the two bodies it connects (per coordinate: sign and moment arm),
/// and its power `Q . q'` equals `tau * (relative angular velocity)` from the skeleton's point
/// velocities. A sign swapped between two joints, or a reaction put on the wrong body, fails here
/// (the "internal torques sum to zero" check cannot see either).
#[test]
fn each_joint_torque_does_work_at_the_relative_rotation_it_spans() {
    let p = WalkerParams::default();
    for (q, qd) in states() {
        let omega = body_rates(&q, &qd, &p);
        let v = point_velocities(&q, &qd, &p);
        let leg_rate = dot(v[HIP], unit(points(&q, &p)[HIP]));
        let zero = JointTorques::default();
        let cases: [(&str, JointTorques, f64); 5] = [
            (
                "toe",
                JointTorques {
                    f_toe: 830.0,
                    ..zero
                },
                leg_rate,
            ),
            (
                "hip",
                JointTorques {
                    tau_hip: 1.7,
                    ..zero
                },
                omega[0] - omega[1],
            ),
            (
                "trunk",
                JointTorques {
                    tau_t: -2.3,
                    ..zero
                },
                omega[2] - omega[0],
            ),
            (
                "neck",
                JointTorques { tau_n: 3.1, ..zero },
                omega[3] - omega[2],
            ),
            (
                "head",
                JointTorques {
                    tau_h: -0.9,
                    ..zero
                },
                omega[4] - omega[3],
            ),
        ];
        for (name, t, rel_rate) in cases {
            let g = generalized_forces(&t);
            let want = virtual_work_forces(&q, &t, &p);
            for k in 0..NQ {
                assert!(
                    (g[k] - want[k]).abs() < 1e-8 * (1.0 + want[k].abs()),
                    "{name}: Q[{k}] = {} but virtual work gives {}",
                    g[k],
                    want[k]
                );
            }
            let power: f64 = (0..NQ).map(|k| g[k] * qd[k]).sum();
            let magnitude = t.f_toe + t.tau_hip + t.tau_t + t.tau_n + t.tau_h;
            let physical = magnitude * rel_rate;
            assert!(
                (power - physical).abs() < 1e-8 * (1.0 + physical.abs()),
                "{name}: power {power} vs tau * relative rate {physical}"
            );
        }
    }
}

/// The PD laws' torques of a walker, all together: the mechanical power `q' . Q` the dynamics
/// reports equals the sum over joints of torque times relative angular velocity (plus toe force
/// times leg-length rate) from the skeleton.
#[test]
fn mechanical_power_is_the_sum_of_joint_powers() {
    let p = WalkerParams::default();
    for model in [Model::A, Model::B] {
        let d = Dynamics::new(model, p.clone(), NeckDrive::PaperPd).unwrap();
        for (q0, qd0) in states() {
            let (mut q, mut qd) = (q0, qd0);
            q[1] = 0.98; // compressed toe spring: a non-zero toe force
            model.tie(&mut q, &mut qd);
            let t = d.torques(&q, &qd);
            let omega = body_rates(&q, &qd, &p);
            let v = point_velocities(&q, &qd, &p);
            let leg_rate = dot(v[HIP], unit(points(&q, &p)[HIP]));
            let physical = t.f_toe * leg_rate
                + t.tau_hip * (omega[0] - omega[1])
                + t.tau_t * (omega[2] - omega[0])
                + t.tau_n * (omega[3] - omega[2])
                + t.tau_h * (omega[4] - omega[3]);
            let power = d.mechanical_power(&q, &qd);
            assert!(
                (power - physical).abs() < 1e-7 * (1.0 + physical.abs()),
                "{model:?}: {power} vs {physical}"
            );
            assert!(t.f_toe > 0.0);
        }
    }
}

/// Lagrange's equations by finite differences: `d/dt(dL/dq') - dL/dq`, with `L = T - V_g`, along
/// the computed motion `q'' = f(q, q')`, equals the generalized forces obtained by *virtual work
/// on the skeleton* (not the crate's generalized-force code), with segment inertias.
#[test]
fn accelerations_satisfy_lagrange_with_virtual_work_forces() {
    let p = WalkerParams {
        i_h: 0.02,
        i_n: 0.003,
        i_t: 2.1,
        i_l: 0.9,
        ..WalkerParams::default()
    };
    // the gait-like state and a fast one (the third of `states`)
    let all = states();
    for ((q0, qd0), tol) in [(all[0], 2e-3), (all[2], 0.1)] {
        for model in [Model::B, Model::A] {
            let (mut q, mut qd) = (q0, qd0);
            model.tie(&mut q, &mut qd);
            let d = Dynamics::new(model, p.clone(), NeckDrive::PaperPd).unwrap();
            let qdd = d.accelerations(&q, &qd).unwrap();
            let forces = virtual_work_forces(&q, &d.torques(&q, &qd), &p);
            let lag = |q: &[f64; NQ], qd: &[f64; NQ]| {
                kinetic_energy(q, qd, &p) - gravitational_energy(q, &p)
            };
            let h = 1e-4;
            let momentum = |t: f64| -> [f64; NQ] {
                let mut qq = q;
                let mut vv = qd;
                for i in 0..NQ {
                    qq[i] += t * qd[i] + 0.5 * t * t * qdd[i];
                    vv[i] += t * qdd[i];
                }
                std::array::from_fn(|i| {
                    let mut vp = vv;
                    let mut vm = vv;
                    vp[i] += h;
                    vm[i] -= h;
                    (lag(&qq, &vp) - lag(&qq, &vm)) / (2.0 * h)
                })
            };
            let (pp, pm) = (momentum(h), momentum(-h));
            let mut resid: [f64; NQ] = std::array::from_fn(|i| {
                let mut qp = q;
                let mut qm = q;
                qp[i] += h;
                qm[i] -= h;
                let dl_dq = (lag(&qp, &qd) - lag(&qm, &qd)) / (2.0 * h);
                (pp[i] - pm[i]) / (2.0 * h) - dl_dq - forces[i]
            });
            if model == Model::A {
                resid[ALPHA] += resid[GAMMA] + resid[BETA];
                resid[GAMMA] = 0.0;
                resid[BETA] = 0.0;
            }
            for (i, r) in resid.iter().enumerate() {
                // forces are O(1e3) N: 1e-6 relative; a wrong term shows as O(1-100)
                // generalized forces here are O(1e2-1e3); the finite differences (h = 1e-4)
                // leave up to ~1e-3 at the gait-like state and ~4e-2 at the fast one (neck and
                // head accelerations of 1e3 rad/s^2); a wrong or mis-signed term shows as O(1-100)
                assert!(r.abs() < tol, "{model:?} coordinate {i}: residual {r}");
            }
        }
    }
}
