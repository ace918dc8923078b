//! Unit tests of the flight phase: free-flight invariants, the scheme's order, the touchdown
//! maps' momentum balances, the pinned <-> floating maps.

use super::*;
use crate::control::NeckDrive;
use crate::events::angular_momentum_about;
use crate::model::{kinetic_energy, mass_velocities};

/// The walker with every PD gain zeroed (no torque, no damping anywhere in flight).
fn free_walker(model: Model) -> Walker {
    let p = WalkerParams {
        k_hip_p: 0.0,
        k_hip_d: 0.0,
        k_t_p: 0.0,
        k_t_d: 0.0,
        k_n_p: 0.0,
        k_n_d: 0.0,
        k_h_p: 0.0,
        k_h_d: 0.0,
        ..WalkerParams::default()
    };
    Walker::new(model, p, NeckDrive::PaperPd).unwrap()
}

fn sample(model: Model) -> FlightState {
    let mut x = [
        0.12, 0.98, 0.21, 0.47, -0.03, 0.04, -0.02, // z
        1.1, 0.35, -1.2, 1.9, -0.4, 2.5, -3.0, // z'
    ];
    if model == Model::A {
        x[FGAMMA] = x[FALPHA];
        x[FBETA] = x[FALPHA];
        x[NZ + FGAMMA] = x[NZ + FALPHA];
        x[NZ + FBETA] = x[NZ + FALPHA];
    }
    x
}

fn fly_for(w: &Walker, x: &FlightState, t: f64, h: f64) -> FlightState {
    let n = (t / h).round() as usize;
    let mut x = *x;
    for _ in 0..n {
        let k1 = flight_rhs(w, &x);
        x = flight_rk4(w, &x, &k1, h);
    }
    x
}

fn energy(w: &Walker, x: &FlightState) -> f64 {
    let p = w.params();
    kinetic_energy_floating(&x[..NZ], &x[NZ..], p) + gravitational_energy_floating(&x[..NZ], p)
}

/// With no torques in flight: energy and linear momentum are conserved, and the centre of
/// mass follows the parabola of free fall (acceleration exactly -g). With the PD torques on, the
/// torques are internal: momentum and the parabola hold all the same.
#[test]
fn free_flight_conserves_energy_and_momentum_and_falls_with_g() {
    for model in [Model::A, Model::B] {
        for free in [true, false] {
            let w = if free {
                free_walker(model)
            } else {
                Walker::paper(model)
            };
            let p = w.params().clone();
            let x0 = sample(model);
            let (c0, l0) = centre_of_mass_and_momentum(&x0[..NZ], &x0[NZ..], &p);
            let e0 = energy(&w, &x0);
            let mt = p.total_mass();
            let t = 0.25;
            let x1 = fly_for(&w, &x0, t, 1e-4);
            // momentum and the centre of mass are not linear in the state: RK4 keeps them to its
            // truncation error, larger with Model B's stiff neck mode under the PD gains
            let tol = if free { 1e-9 } else { 1e-7 };
            let (c1, l1) = centre_of_mass_and_momentum(&x1[..NZ], &x1[NZ..], &p);
            assert!((l1[0] - l0[0]).abs() < tol * mt, "{model:?} x momentum");
            assert!(
                (l1[1] - (l0[1] - mt * p.g * t)).abs() < tol * mt,
                "{model:?} free={free} y momentum {} {}",
                l1[1],
                l0[1] - mt * p.g * t
            );
            let vy = l0[1] / mt;
            let fall = c0[1] + vy * t - 0.5 * p.g * t * t;
            assert!(
                (c1[1] - fall).abs() < tol,
                "{model:?} com y {}",
                c1[1] - fall
            );
            assert!((c1[0] - (c0[0] + l0[0] / mt * t)).abs() < tol);
            if free {
                let e1 = energy(&w, &x1);
                assert!(
                    (e1 - e0).abs() < 1e-9 * e0.abs(),
                    "{model:?} energy {e0} {e1}"
                );
            }
        }
    }
}

/// RK4's global error in flight falls like h^4: the ratio of the errors at h and h/2 tends to
/// 16 (Model B from above: its stiff neck mode, MODEL.md section 8, is resolved only at small h).
#[test]
fn flight_integration_converges_at_fourth_order() {
    for model in [Model::A, Model::B] {
        let w = Walker::paper(model);
        let x0 = sample(model);
        let t = 0.2;
        let h = if model == Model::A { 2e-3 } else { 2.5e-4 };
        let reference = fly_for(&w, &x0, t, h / 32.0);
        let err = |h: f64| {
            let x = fly_for(&w, &x0, t, h);
            (0..NF)
                .map(|i| (x[i] - reference[i]).abs())
                .fold(0.0, f64::max)
        };
        let (e1, e2, e4) = (err(h), err(h / 2.0), err(h / 4.0));
        let (r1, r2) = (e1 / e2, e2 / e4);
        assert!(
            r1 > 14.0 && r2 > 14.0 && r2 < 18.0,
            "{model:?} ratios {r1} {r2}"
        );
    }
}

/// The velocity-product accelerations are the time derivative of the point-mass velocities
/// along `z'` at constant `z'` (central differences).
#[test]
fn velocity_products_match_finite_differences() {
    let p = WalkerParams::default();
    let x = sample(Model::B);
    let (z, zd) = (&x[..NZ], &x[NZ..]);
    let a = velocity_product_accelerations(z, zd, &p);
    let eps = 1e-6;
    let mut zp = [0.0; NZ];
    let mut zm = [0.0; NZ];
    for k in 0..NZ {
        zp[k] = z[k] + eps * zd[k];
        zm[k] = z[k] - eps * zd[k];
    }
    let vp = mass_velocities_floating(&zp, zd, &p);
    let vm = mass_velocities_floating(&zm, zd, &p);
    for i in 0..N_MASSES {
        for c in 0..2 {
            let fd = (vp[i][c] - vm[i][c]) / (2.0 * eps);
            assert!(
                (fd - a[i][c]).abs() < 1e-6,
                "mass {i} axis {c}: {fd} {}",
                a[i][c]
            );
        }
    }
    // the Jacobians are the derivatives of the positions
    let j = floating_jacobians(z, &p);
    for k in 0..NZ {
        let mut zp = [0.0; NZ];
        zp.copy_from_slice(z);
        let mut zm = zp;
        zp[k] += eps;
        zm[k] -= eps;
        let (sp, sm) = (skeleton_floating(&zp, &p), skeleton_floating(&zm, &p));
        for i in 0..N_MASSES {
            for c in 0..2 {
                let fd = (sp.masses[i][c] - sm.masses[i][c]) / (2.0 * eps);
                assert!((fd - j[i][k][c]).abs() < 1e-8);
            }
        }
    }
}

/// Pinned -> floating keeps every point mass where it is and as fast as it was; re-pinning the
/// toe at once gives the pinned state back (nothing to absorb: the toe moves only axially).
#[test]
fn pinned_floating_round_trip() {
    for model in [Model::A, Model::B] {
        let p = WalkerParams::default();
        let mut q = [0.23, p.l_p0, 0.44, -0.03, -0.02, 0.01];
        let mut qd = [1.3, 0.07, -1.1, -0.28, -0.07, 0.4];
        model.tie(&mut q, &mut qd);
        let x = to_floating(&q, &qd);
        let (z, zd) = (&x[..NZ], &x[NZ..]);
        let (sp, sf) = (skeleton(&q, &p), skeleton_floating(z, &p));
        let (vp, vf) = (
            mass_velocities(&q, &qd, &p),
            mass_velocities_floating(z, zd, &p),
        );
        for i in 0..N_MASSES {
            for c in 0..2 {
                assert!((sp.masses[i][c] - sf.masses[i][c]).abs() < 1e-15);
                assert!((vp[i][c] - vf[i][c]).abs() < 1e-13);
            }
        }
        let toe = old_toe(z, &p);
        assert!(toe[0].abs() < 1e-15 && toe[1].abs() < 1e-15);
        let (q2, qd2, toe2) = touchdown_old_toe(model, &x, &p);
        assert_eq!(toe, toe2);
        for k in 0..NQ {
            assert!((q2[k] - q[k]).abs() < 1e-15, "q {k}");
            assert!(
                (qd2[k] - qd[k]).abs() < 1e-12,
                "qd {k}: {} {}",
                qd2[k],
                qd[k]
            );
        }
        // and back: floating -> pinned -> floating keeps the configuration
        let x3 = to_floating(&q2, &qd2);
        for k in 0..NZ {
            assert!((x3[k] - x[k]).abs() < 1e-15);
        }
    }
}

/// Lateral (perpendicular to the leg) velocity of the pinned toe at `q` reconstructed from the
/// floating velocities of the pinned state: `H' - l_p0 phi' t(phi)` minus its axial part.
fn toe_velocity(q: &[f64; NQ], qd: &[f64; NQ], p: &WalkerParams) -> (f64, f64) {
    let x = to_floating(q, qd);
    let (sp, cp) = sin_cos(q[PHI]);
    let v = [
        x[NZ + FX] - p.l_p0 * qd[PHI] * cp,
        x[NZ + FY] + p.l_p0 * qd[PHI] * sp,
    ];
    (v[0] * sp + v[1] * cp, v[0] * cp - v[1] * sp) // (axial, lateral)
}

/// The touchdowns: angular momentum about the contact point is conserved (the only impulse acts
/// there), the toe's impulse has no component along the leg (the massless spring-damper passes
/// none), the contact toe ends at rest laterally, and kinetic energy is lost.
#[test]
fn touchdown_maps_conserve_angular_momentum_about_the_contact() {
    for model in [Model::A, Model::B] {
        let p = WalkerParams::default();
        let x = sample(model);
        let (z, zd) = (&x[..NZ], &x[NZ..]);
        let ke = kinetic_energy_floating(z, zd, &p);
        let (_, lin_pre) = centre_of_mass_and_momentum(z, zd, &p);
        for b in [false, true] {
            let (q, qd, toe) = if b {
                heel_strike_from_flight(model, &x, &p)
            } else {
                touchdown_old_toe(model, &x, &p)
            };
            let l_pre = angular_momentum_floating(z, zd, toe, &p);
            let l_post = angular_momentum_about(&q, &qd, [0.0, 0.0], &p);
            assert!(
                (l_pre - l_post).abs() < 1e-10 * l_pre.abs().max(1.0),
                "{model:?} b={b}: {l_pre} {l_post}"
            );
            // the new configuration: same points, the contact toe at the frame's new origin
            let sk_post = skeleton(&q, &p);
            let sk_pre = skeleton_floating(z, &p);
            assert!((sk_post.hip[0] + toe[0] - sk_pre.hip[0]).abs() < 1e-13);
            assert!((sk_post.hip[1] + toe[1] - sk_pre.hip[1]).abs() < 1e-13);
            // impulse = change of linear momentum, perpendicular to the new stance leg
            let v = mass_velocities(&q, &qd, &p);
            let m = masses(&p);
            let lin_post = (0..N_MASSES).fold([0.0; 2], |a, i| {
                [a[0] + m[i] * v[i][0], a[1] + m[i] * v[i][1]]
            });
            let (sp, cp) = sin_cos(q[PHI]);
            let axial = (lin_post[0] - lin_pre[0]) * sp + (lin_post[1] - lin_pre[1]) * cp;
            assert!(axial.abs() < 1e-10, "{model:?} b={b} axial impulse {axial}");
            let (ax, lat) = toe_velocity(&q, &qd, &p);
            assert!(lat.abs() < 1e-12 && (ax - qd[LP]).abs() < 1e-12);
            assert!(kinetic_energy(&q, &qd, &p) < ke);
        }
    }
}
