//! The heel-strike map (MODEL.md section 6) against the laws of impulsive mechanics, with every
//! velocity, momentum and generalized impulse computed from the skeleton's point positions
//! (`common::kin`), never from the crate's Jacobians or mass matrix:
//!
//! - toe-off: the only external impulse acts at the old stance toe (`lambda` along the leg
//!   through the spring, plus whatever lateral impulse the pinned toe carries), so the point
//!   masses' linear momentum jumps by `lambda` along the leg, the angular momentum about that toe
//!   is unchanged, the generalized impulse `M dq'` is `lambda e_lp` and nothing else, and
//!   the hip then recedes from the toe at `v_ref`;
//! - leg exchange: the only impulse acts at the new toe and is lateral to the new leg (the
//!   massless spring-damper passes no axial impulse), so the linear momentum jumps at right angles
//!   to the new leg, the angular momentum about the new toe (spins included) is unchanged, the
//!   generalized impulse on every admissible motion with the new toe pinned is zero, and `l_p'+`
//!   is the hip's velocity along the new leg.

mod common;

use common::kin::{
    angular_momentum, body_rates, dot, generalized_impulse, kinetic_energy, linear_momentum,
    point_velocities, points, unit, HIP, MASS0, NP, SWING_TOE, V2,
};
use headstab::events::{apply_toe_off_impulse, leg_exchange};
use headstab::limit_cycle::paper_table;
use headstab::model::{ALPHA, BETA, GAMMA, LP, NQ, PHI, THETA};
use headstab::{Model, NeckDrive, Walker, WalkerParams};

/// Default parameters and a copy with segment inertias (kg m^2) of a plausible size.
fn parameter_sets() -> [WalkerParams; 2] {
    [
        WalkerParams::default(),
        WalkerParams {
            i_h: 0.02,
            i_n: 0.003,
            i_t: 2.1,
            i_l: 0.9,
            ..WalkerParams::default()
        },
    ]
}

/// The pre-impact state of the paper's table (the swing toe on the ground).
fn pre_impact(model: Model, p: &WalkerParams) -> ([f64; NQ], [f64; NQ]) {
    let w = Walker::new(model, p.clone(), NeckDrive::PaperPd).unwrap();
    let st = w.state_from_section(&paper_table(model)).unwrap();
    (st.q, st.qd)
}

fn sub(a: &[V2; NP], b: &[V2; NP]) -> [V2; NP] {
    let mut d = [[0.0; 2]; NP];
    for i in 0..NP {
        d[i] = [a[i][0] - b[i][0], a[i][1] - b[i][1]];
    }
    d
}

/// Model A's equations hold in the tied directions: project a generalized vector of Model B's
/// layout onto them (alpha, gamma, beta summed).
fn admissible(model: Model, g: [f64; NQ]) -> Vec<f64> {
    match model {
        Model::B => g.to_vec(),
        Model::A => vec![g[PHI], g[LP], g[THETA], g[ALPHA] + g[GAMMA] + g[BETA]],
    }
}

/// Toe-off impulse: independent facts of an impulse applied at the stance toe, `lambda` of it
/// along the leg (linear momentum, angular momentum about the toe, generalized impulse, hip velocity),
/// with and without segment inertias.
#[test]
fn toe_off_impulse_acts_at_the_toe_along_the_leg() {
    for p in parameter_sets() {
        for model in [Model::A, Model::B] {
            let (q, qd0) = pre_impact(model, &p);
            let mut qd1 = qd0;
            let lambda = apply_toe_off_impulse(model, &q, &mut qd1, &p);
            assert!(lambda > 1.0, "{model:?}: lambda {lambda}");
            let r = points(&q, &p);
            let (v0, v1) = (
                point_velocities(&q, &qd0, &p),
                point_velocities(&q, &qd1, &p),
            );
            let (w0, w1) = (body_rates(&q, &qd0, &p), body_rates(&q, &qd1, &p));
            // 1. the ground's impulse along the leg is lambda (the pinned toe may add a lateral
            // constraint impulse): the axial linear-momentum jump equals lambda
            let (p0, p1) = (linear_momentum(&v0, &p), linear_momentum(&v1, &p));
            let axis = unit(r[HIP]);
            let jump = [p1[0] - p0[0], p1[1] - p0[1]];
            assert!(
                (dot(jump, axis) - lambda).abs() < 1e-7 * lambda,
                "{model:?}: axial momentum jump {} vs lambda {lambda}",
                dot(jump, axis)
            );
            // 2. no moment about the toe: angular momentum about it unchanged (spins included)
            let l0 = angular_momentum(&r, &v0, &w0, [0.0, 0.0], &p);
            let l1 = angular_momentum(&r, &v1, &w1, [0.0, 0.0], &p);
            assert!(
                (l1 - l0).abs() < 1e-8 * l0.abs(),
                "{model:?}: L about the toe {l0} -> {l1}"
            );
            // 3. M dq' = lambda e_lp: the generalized impulse of the velocity jump has an l_p
            // component only (Model A: in its tied coordinates)
            let dw: [f64; 5] = std::array::from_fn(|b| w1[b] - w0[b]);
            let g = admissible(model, generalized_impulse(&q, &sub(&v1, &v0), &dw, &p));
            for (k, gk) in g.iter().enumerate() {
                let want = if k == LP { lambda } else { 0.0 };
                assert!(
                    (gk - want).abs() < 1e-7 * lambda,
                    "{model:?}: generalized impulse [{k}] = {gk}, want {want}"
                );
            }
            // 4. the hip recedes from the toe at v_ref afterwards (and at l_p' before)
            let radial = |v: &[V2; NP]| dot(v[HIP], axis);
            assert!((radial(&v1) - p.v_ref).abs() < 1e-9, "{}", radial(&v1));
            assert!((radial(&v0) - qd0[LP]).abs() < 1e-9, "{}", radial(&v0));
            // an impulse adds energy here (the leg pushes off)
            assert!(kinetic_energy(&v1, &w1, &p) > kinetic_energy(&v0, &w0, &p));
        }
    }
}

/// The toe cannot pull: when the leg already extends faster than v_ref, no impulse is applied
/// and the velocities are untouched.
#[test]
fn toe_off_impulse_never_pulls() {
    let p = WalkerParams::default();
    for model in [Model::A, Model::B] {
        let (q, mut qd) = pre_impact(model, &p);
        qd[LP] = p.v_ref + 0.3;
        let before = qd;
        assert_eq!(apply_toe_off_impulse(model, &q, &mut qd, &p), 0.0);
        assert_eq!(qd, before);
    }
}

/// Leg exchange: the configuration is continuous (the new skeleton is the old one seen from the
/// new toe, legs swapped), the impulse at the new toe is lateral to the new leg, the angular
/// momentum about the new toe is conserved with and without segment inertias, no generalized
/// impulse acts on any admissible motion of the new stance (the axial one included), the
/// exchange dissipates energy, and `l_p'+` is the hip's post-exchange velocity along the new leg
/// computed from the skeleton.
#[test]
fn leg_exchange_is_an_inelastic_lateral_impulse_at_the_new_toe() {
    for p in parameter_sets() {
        for model in [Model::A, Model::B] {
            let (q, mut qd) = pre_impact(model, &p);
            apply_toe_off_impulse(model, &q, &mut qd, &p);
            let (qp, qdp, toe) = leg_exchange(model, &q, &qd, &p);
            let r_old = points(&q, &p);
            let v_old = point_velocities(&q, &qd, &p);
            let w_old = body_rates(&q, &qd, &p);
            // the new toe is the old swing toe, on the old ground
            assert!((toe[0] - r_old[SWING_TOE][0]).abs() < 1e-12);
            assert!(toe[1].abs() < 1e-9, "toe height {}", toe[1]);
            // the old skeleton seen from the new toe, the legs' roles swapped
            let mut r_pre = r_old;
            for x in r_pre.iter_mut() {
                *x = [x[0] - toe[0], x[1] - toe[1]];
            }
            r_pre.swap(MASS0, MASS0 + 1);
            let mut v_pre = v_old;
            v_pre.swap(MASS0, MASS0 + 1);
            let mut w_pre = w_old;
            w_pre.swap(0, 1);
            let r_post = points(&qp, &p);
            for i in [HIP, 2, 3, MASS0, MASS0 + 1, MASS0 + 2, MASS0 + 3, MASS0 + 4] {
                for c in 0..2 {
                    assert!(
                        (r_post[i][c] - r_pre[i][c]).abs() < 1e-12,
                        "{model:?}: point {i} moved in the exchange"
                    );
                }
            }
            let v_post = point_velocities(&qp, &qdp, &p);
            let w_post = body_rates(&qp, &qdp, &p);
            // the impulse on the system: lateral to the new leg, and not small
            let (p0, p1) = (linear_momentum(&v_pre, &p), linear_momentum(&v_post, &p));
            let jump = [p1[0] - p0[0], p1[1] - p0[1]];
            let axis = unit(r_post[HIP]);
            let axial = dot(jump, axis);
            let lateral = jump[0] * axis[1] - jump[1] * axis[0];
            let scale = dot(p0, p0).sqrt();
            eprintln!(
                "{model:?} i_l={}: impulse at the new toe: lateral {lateral:.4}, axial {axial:.2e}",
                p.i_l
            );
            assert!(
                lateral.abs() > 1e-3 * scale,
                "{model:?}: lateral impulse {lateral}"
            );
            assert!(
                axial.abs() < 1e-8 * scale,
                "{model:?}: axial impulse {axial} (lateral {lateral})"
            );
            // angular momentum about the new toe, spins included
            let l0 = angular_momentum(&r_pre, &v_pre, &w_pre, [0.0, 0.0], &p);
            let l1 = angular_momentum(&r_post, &v_post, &w_post, [0.0, 0.0], &p);
            assert!(
                (l1 - l0).abs() < 1e-8 * l0.abs(),
                "{model:?} i_l={}: L about the new toe {l0} -> {l1}",
                p.i_l
            );
            // zero generalized impulse on every admissible motion of the new stance
            let dw: [f64; 5] = std::array::from_fn(|b| w_post[b] - w_pre[b]);
            let g = admissible(
                model,
                generalized_impulse(&qp, &sub(&v_post, &v_pre), &dw, &p),
            );
            for (k, gk) in g.iter().enumerate() {
                assert!(
                    gk.abs() < 1e-8 * scale,
                    "{model:?}: generalized impulse [{k}] = {gk}"
                );
            }
            // perfectly inelastic
            assert!(kinetic_energy(&v_post, &w_post, &p) < kinetic_energy(&v_pre, &w_pre, &p));
            // l_p'+ is the hip's velocity along the new leg after the exchange; the hip's
            // velocity itself jumps (it was moving towards the new toe before)
            let along_post = dot(v_post[HIP], axis);
            let along_pre = dot(v_pre[HIP], axis);
            assert!(
                (qdp[LP] - along_post).abs() < 1e-9,
                "{model:?}: l_p'+ {} vs hip {along_post}",
                qdp[LP]
            );
            assert!(
                (along_post - along_pre).abs() > 1e-3,
                "{model:?}: hip velocity along the new leg {along_pre} -> {along_post}"
            );
            // and the stance angle rate is the hip's lateral velocity over the leg length
            let tangential = v_post[HIP][0] * axis[1] - v_post[HIP][1] * axis[0];
            assert!((tangential - p.l_p0 * qdp[PHI]).abs() < 1e-9);
        }
    }
}
