//! Discrete events of the hybrid dynamics: falls (MODEL.md section 5) and the heel-strike map
//! (section 6: toe-off impulse, then leg exchange by conservation of generalized momentum).

use serde::{Deserialize, Serialize};

use crate::dynamics::{mass_and_bias, solve_mass};
use crate::model::{
    height_above_ground, mass_jacobians, mass_velocities, masses, segment_inertias,
    segment_rate_rows, skeleton, Model, Skeleton, LP, NQ, N_MASSES, PHI, STANCE_LEG, SWING_LEG,
    THETA, V2,
};
use crate::params::WalkerParams;

/// Why an episode ended.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum FallReason {
    /// Hip, neck base, head base or head mass at or below the ground line.
    BodyContact,
    /// |phi| beyond `phi_max`: the hip is too low to recover.
    Toppled,
    /// No heel strike within `t_max` of the last one.
    Stall,
    /// The state left the physical envelope: a generalized velocity beyond [`MAX_RATE`] in
    /// magnitude, or a non-finite value (a blow-up, typically under extreme external neck
    /// torques). The last state inside the envelope is kept; the episode ends as a fall.
    Diverged,
}

/// Largest admissible magnitude of any generalized velocity (rad/s for the angles, m/s for
/// `l_p`). On the paper's gaits the largest rate is the neck's impact jump: at most about 50 rad/s
/// over 64 rough-terrain episodes at sigma = 0.03 (Model B, built-in PD). Four times that, a head
/// spinning at 32 turns per second, is a numerical blow-up, not walking.
pub const MAX_RATE: f64 = 200.0;

/// Whether `(q, q')` is inside the physical envelope: every entry finite and every rate at most
/// [`MAX_RATE`] in magnitude.
#[inline]
pub fn within_envelope(x: &[f64]) -> bool {
    let n = x.len() / 2;
    x[..n].iter().all(|v| v.is_finite()) && x[n..].iter().all(|v| v.abs() <= MAX_RATE)
}

impl FallReason {
    /// Snake-case name, as reported to Python and in data files.
    pub fn name(self) -> &'static str {
        match self {
            FallReason::BodyContact => "body_contact",
            FallReason::Toppled => "toppled",
            FallReason::Stall => "stall",
            FallReason::Diverged => "diverged",
        }
    }

    /// All reasons, in a fixed order (for counting tables).
    pub const ALL: [FallReason; 4] = [
        FallReason::BodyContact,
        FallReason::Toppled,
        FallReason::Stall,
        FallReason::Diverged,
    ];
}

/// A detected fall.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Fall {
    /// Which fall condition fired.
    pub reason: FallReason,
    /// True for a forward fall (phi > 0: the hip ahead of the stance toe).
    pub forward: bool,
    /// Time since the last heel strike (s).
    pub step_time: f64,
}

/// Check the fall conditions at configuration `q` on ground slope `slope`, `step_time` seconds
/// after the last heel strike.
pub fn check_fall(q: &[f64; NQ], slope: f64, step_time: f64, p: &WalkerParams) -> Option<Fall> {
    check_fall_on(&skeleton(q, p), q, slope, step_time, p)
}

/// [`check_fall`] with the skeleton already computed (the integrator shares it with the
/// heel-strike guard).
#[inline]
pub fn check_fall_on(
    s: &Skeleton,
    q: &[f64; NQ],
    slope: f64,
    step_time: f64,
    p: &WalkerParams,
) -> Option<Fall> {
    let fall = |reason| {
        Some(Fall {
            reason,
            forward: q[PHI] > 0.0,
            step_time,
        })
    };
    if q[PHI].abs() > p.phi_max {
        return fall(FallReason::Toppled);
    }
    let points: [V2; 4] = [
        s.hip,
        s.neck_base,
        s.head_base,
        s.masses[crate::model::HEAD],
    ];
    if points.iter().any(|&r| height_above_ground(r, slope) <= 0.0) {
        return fall(FallReason::BodyContact);
    }
    if step_time > p.t_max {
        return fall(FallReason::Stall);
    }
    None
}

/// What the heel-strike map did.
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
pub struct HeelStrikeInfo {
    /// Toe-off impulse along the old stance leg (N s); 0 when none was applied.
    pub toe_off_impulse: f64,
    /// Position of the new stance toe relative to the old one (m), world axes.
    pub toe_displacement: [f64; 2],
    /// Kinetic energy just before the toe-off impulse (J).
    pub kinetic_energy_pre: f64,
    /// Kinetic energy after the impulse, before the exchange (J).
    pub kinetic_energy_after_impulse: f64,
    /// Kinetic energy after the leg exchange (J).
    pub kinetic_energy_post: f64,
}

/// Step 1 of the heel-strike map: velocity-driven toe-off impulse along the stance leg, reaching
/// `l_p' = v_ref` exactly: `lambda = (v_ref - l_p') / (M^-1)_{lp,lp}`, `q' += M^-1 e_lp lambda`,
/// applied only when `lambda > 0`. Returns lambda (N s), 0 if none was applied.
pub fn apply_toe_off_impulse(
    model: Model,
    q: &[f64; NQ],
    qd: &mut [f64; NQ],
    p: &WalkerParams,
) -> f64 {
    let m = mass_and_bias(q, &[0.0; NQ], p).m;
    let mut col = [0.0; NQ];
    col[LP] = 1.0;
    let ok = solve_mass(model, &m, &mut col);
    debug_assert!(ok, "mass matrix is positive definite for finite states");
    let lambda = (p.v_ref - qd[LP]) / col[LP];
    if lambda > 0.0 {
        for i in 0..NQ {
            qd[i] += col[i] * lambda;
        }
        lambda
    } else {
        0.0
    }
}

/// Step 2: leg exchange. The swing toe becomes the stance toe; `phi+ = phi - theta`,
/// `theta+ = -theta`, `l_p+ = l_p0`, upper-body angles unchanged; velocities from
/// `M(q+) q'+ = sum_i m_i J_i(q+)^T v_i^-` (plus the segment-inertia terms), with the two legs'
/// point masses swapping roles. Returns the new `(q, q')` and the new toe relative to the old.
pub fn leg_exchange(
    model: Model,
    q: &[f64; NQ],
    qd: &[f64; NQ],
    p: &WalkerParams,
) -> ([f64; NQ], [f64; NQ], V2) {
    let v_pre = mass_velocities(q, qd, p);
    let toe = skeleton(q, p).swing_toe;
    let w = segment_rate_rows();
    let mut omega_pre = [0.0; N_MASSES];
    for i in 0..N_MASSES {
        omega_pre[i] = (0..NQ).map(|k| w[i][k] * qd[k]).sum();
    }
    let (qp, qdp) = exchange_legs(model, q, &v_pre, &omega_pre, p);
    (qp, qdp, toe)
}

/// The leg exchange from the point-mass velocities `v` (m/s) and segment rates `omega` (rad/s)
/// just before it, in [`crate::model::masses`] order (the legs as before the exchange): the new
/// configuration (`phi+ = phi - theta`, `theta+ = -theta`, `l_p+ = l_p0`) and its velocities by
/// [`project_momentum`] with the two legs' roles swapped. [`leg_exchange`] is this with the
/// velocities of a pinned state; the flight phase ([`crate::flight`]) calls it with floating
/// ones.
pub fn exchange_legs(
    model: Model,
    q: &[f64; NQ],
    v: &[V2; N_MASSES],
    omega: &[f64; N_MASSES],
    p: &WalkerParams,
) -> ([f64; NQ], [f64; NQ]) {
    let mut qp = *q;
    qp[PHI] = q[PHI] - q[THETA];
    qp[THETA] = -q[THETA];
    qp[LP] = p.l_p0;
    // the old swing leg becomes the new stance leg and vice versa
    let mut v_new = *v;
    v_new[STANCE_LEG] = v[SWING_LEG];
    v_new[SWING_LEG] = v[STANCE_LEG];
    let mut omega_new = *omega;
    omega_new.swap(STANCE_LEG, SWING_LEG);
    let qdp = project_momentum(model, &qp, &v_new, &omega_new, p);
    (qp, qdp)
}

/// Perfectly inelastic, no-slip contact of the stance toe at configuration `q` (pinned
/// coordinates): the velocities `q'+` with `M(q) q'+ = sum_i m_i J_i(q)^T v_i +
/// sum_i I_i w_i^T omega_i` (conservation of generalized momentum; the toe's impulse is lateral
/// only, its axial motion going through the massless spring-damper), from the point-mass
/// velocities `v` (m/s) and segment rates `omega` (rad/s) just before contact.
pub fn project_momentum(
    model: Model,
    q: &[f64; NQ],
    v: &[V2; N_MASSES],
    omega: &[f64; N_MASSES],
    p: &WalkerParams,
) -> [f64; NQ] {
    let w = segment_rate_rows();
    let j = mass_jacobians(q, p);
    let m = masses(p);
    let inertia = segment_inertias(p);
    let mut rhs = [0.0; NQ];
    for (k, r) in rhs.iter_mut().enumerate() {
        for i in 0..N_MASSES {
            *r += m[i] * (j[i][k][0] * v[i][0] + j[i][k][1] * v[i][1]);
            *r += inertia[i] * w[i][k] * omega[i];
        }
    }
    let mm = mass_and_bias(q, &[0.0; NQ], p).m;
    let ok = solve_mass(model, &mm, &mut rhs);
    debug_assert!(ok, "mass matrix is positive definite for finite states");
    rhs
}

/// Angular momentum (kg m^2/s, clockwise positive as the angles) of the point masses about `o`.
pub fn angular_momentum_about(q: &[f64; NQ], qd: &[f64; NQ], o: V2, p: &WalkerParams) -> f64 {
    let s = skeleton(q, p);
    let v = mass_velocities(q, qd, p);
    let m = masses(p);
    let mut l = 0.0;
    for i in 0..N_MASSES {
        let r = [s.masses[i][0] - o[0], s.masses[i][1] - o[1]];
        // clockwise positive: -(r x v)_z
        l -= m[i] * (r[0] * v[i][1] - r[1] * v[i][0]);
    }
    l
}

/// Whether the swing toe may strike now: theta beyond the clearance threshold.
#[inline]
pub fn past_clearance(q: &[f64; NQ], p: &WalkerParams) -> bool {
    q[THETA] > p.theta_c
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::model::{kinetic_energy, phi_at_heel_strike};

    /// A pre-impact state of Model B near the paper's limit cycle.
    fn pre_impact(model: Model) -> ([f64; NQ], [f64; NQ], WalkerParams) {
        let p = WalkerParams::default();
        let theta = 0.517;
        let lp = 1.0 - 0.0128;
        let phi = phi_at_heel_strike(theta, lp, 0.0, &p).unwrap();
        let mut q = [phi, lp, theta, -0.0289, -0.026, -0.0045];
        let mut qd = [1.32, 0.0044, -1.07, -0.277, -0.066, -0.0132];
        model.tie(&mut q, &mut qd);
        (q, qd, p)
    }

    // The toe-off impulse and the leg exchange are checked against impulsive mechanics computed
    // from the skeleton's point positions (momenta, generalized impulses, hip velocities) in
    // rust/tests/impact.rs; the fall conditions against hand-computed geometry on slopes in
    // rust/tests/falls.rs.

    /// `angular_momentum_about` is conserved by the leg exchange about the new toe (the only
    /// impulse acts there), and the exchange dissipates energy.
    #[test]
    fn leg_exchange_conserves_angular_momentum_about_the_new_toe() {
        for model in [Model::A, Model::B] {
            let (q, mut qd, p) = pre_impact(model);
            apply_toe_off_impulse(model, &q, &mut qd, &p);
            let (qp, qdp, toe) = leg_exchange(model, &q, &qd, &p);
            // the new toe sits on the old ground (heel-strike condition)
            assert!(toe[1].abs() < 1e-12);
            // angular momentum about the new toe is conserved (only a toe impulse acts)
            let l_pre = angular_momentum_about(&q, &qd, toe, &p);
            let l_post = angular_momentum_about(&qp, &qdp, [0.0, 0.0], &p);
            assert!(
                (l_pre - l_post).abs() < 1e-9 * l_pre.abs(),
                "{l_pre} {l_post}"
            );
            // perfectly inelastic: the exchange dissipates energy
            assert!(kinetic_energy(&qp, &qdp, &p) < kinetic_energy(&q, &qd, &p));
        }
    }

    #[test]
    fn falls_are_detected() {
        let p = WalkerParams::default();
        let q = [1.3, 1.0, 0.2, 0.0, 0.0, 0.0];
        assert_eq!(
            check_fall(&q, 0.0, 0.1, &p).unwrap().reason,
            FallReason::Toppled
        );
        let q = [1.1, 1.0, 0.4, 3.0, 3.0, 3.0];
        assert_eq!(
            check_fall(&q, 0.0, 0.1, &p).unwrap().reason,
            FallReason::BodyContact
        );
        let q = [0.2, 1.0, 0.4, 0.0, 0.0, 0.0];
        assert!(check_fall(&q, 0.0, 0.1, &p).is_none());
        assert_eq!(
            check_fall(&q, 0.0, 3.5, &p).unwrap().reason,
            FallReason::Stall
        );
    }
}
