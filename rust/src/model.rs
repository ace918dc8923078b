//! Kinematics of the walker's point masses in single support (MODEL.md sections 1-2).
//!
//! Generalized coordinates, always stored in Model B's layout
//! `q = (phi, l_p, theta, alpha, gamma, beta)`:
//! - `phi` (rad): stance-leg angle from the vertical, > 0 when the hip is ahead of the stance toe;
//! - `l_p` (m): stance-leg length (toe spring; rest length `l_p0`);
//! - `theta` (rad): inter-leg angle, > 0 when the swing leg is ahead;
//! - `alpha`, `gamma`, `beta` (rad): absolute torso, neck and head angles from the vertical,
//!   positive leaning forward.
//!
//! Model A (rigid neck) is the same chain with `gamma = beta = alpha`; its states are stored in the
//! same 6-vector with the ties holding exactly.
//!
//! Positions are in a frame with its origin at the stance toe P, x forward, y up (gravity along -y).
//! With `e(u) = (sin u, cos u)` and `d(u) = (sin u, -cos u)`:
//! hip `H = l_p e(phi)`, swing toe `H + l_p0 d(theta - phi)`, torso mass `H + l_t/2 e(alpha)` etc.

use serde::{Deserialize, Serialize};

use crate::fastmath::sin_cos;
use crate::params::WalkerParams;

/// Number of generalized coordinates of the stored state (Model B layout).
pub const NQ: usize = 6;
/// Index of the stance-leg angle phi.
pub const PHI: usize = 0;
/// Index of the stance-leg length l_p.
pub const LP: usize = 1;
/// Index of the inter-leg angle theta.
pub const THETA: usize = 2;
/// Index of the torso angle alpha.
pub const ALPHA: usize = 3;
/// Index of the neck angle gamma.
pub const GAMMA: usize = 4;
/// Index of the head angle beta.
pub const BETA: usize = 5;

/// Names of the generalized coordinates, in storage order.
pub const COORD_NAMES: [&str; NQ] = ["phi", "l_p", "theta", "alpha", "gamma", "beta"];

/// Which walker of the paper.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
pub enum Model {
    /// Rigid neck: torso, neck and head form one rigid body (4 DoF).
    A,
    /// Head stabilization: PD-controlled neck and head joints (6 DoF).
    B,
}

impl Model {
    /// Parse "A"/"B" (case-insensitive).
    pub fn parse(s: &str) -> Option<Model> {
        match s.trim().to_ascii_uppercase().as_str() {
            "A" => Some(Model::A),
            "B" => Some(Model::B),
            _ => None,
        }
    }

    /// Impose the model's ties on a state (Model A: gamma = beta = alpha and their rates).
    pub fn tie(self, q: &mut [f64; NQ], qd: &mut [f64; NQ]) {
        if self == Model::A {
            q[GAMMA] = q[ALPHA];
            q[BETA] = q[ALPHA];
            qd[GAMMA] = qd[ALPHA];
            qd[BETA] = qd[ALPHA];
        }
    }
}

/// Index of the stance-leg point mass in [`Skeleton::masses`] and [`mass_jacobians`].
pub const STANCE_LEG: usize = 0;
/// Swing-leg point mass.
pub const SWING_LEG: usize = 1;
/// Torso point mass.
pub const TORSO: usize = 2;
/// Neck point mass.
pub const NECK: usize = 3;
/// Head point mass.
pub const HEAD: usize = 4;
/// Number of point masses.
pub const N_MASSES: usize = 5;

/// A 2-vector (x forward, y up).
pub type V2 = [f64; 2];

#[inline(always)]
pub(crate) fn dot(a: V2, b: V2) -> f64 {
    a[0] * b[0] + a[1] * b[1]
}

/// Positions of the joints and point masses in the stance-toe frame (m).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Skeleton {
    /// Hip H.
    pub hip: V2,
    /// Swing toe (at rest length l_p0 from the hip).
    pub swing_toe: V2,
    /// Neck base N0 (top of the torso).
    pub neck_base: V2,
    /// Head base N1 (top of the neck).
    pub head_base: V2,
    /// Point masses: stance leg, swing leg, torso, neck, head.
    pub masses: [V2; N_MASSES],
}

/// Joint and mass positions for configuration `q`.
pub fn skeleton(q: &[f64; NQ], p: &WalkerParams) -> Skeleton {
    let (sp, cp) = sin_cos(q[PHI]);
    let (ss, cs) = sin_cos(q[THETA] - q[PHI]);
    let (sa, ca) = sin_cos(q[ALPHA]);
    let (sg, cg) = sin_cos(q[GAMMA]);
    let (sb, cb) = sin_cos(q[BETA]);
    let lp = q[LP];
    let hip = [lp * sp, lp * cp];
    let swing_toe = [hip[0] + p.l_p0 * ss, hip[1] - p.l_p0 * cs];
    let neck_base = [hip[0] + p.l_t * sa, hip[1] + p.l_t * ca];
    let head_base = [neck_base[0] + p.l_n * sg, neck_base[1] + p.l_n * cg];
    let masses = [
        [(lp - p.l_l) * sp, (lp - p.l_l) * cp],
        [hip[0] + p.l_l * ss, hip[1] - p.l_l * cs],
        [hip[0] + 0.5 * p.l_t * sa, hip[1] + 0.5 * p.l_t * ca],
        [
            neck_base[0] + 0.5 * p.l_n * sg,
            neck_base[1] + 0.5 * p.l_n * cg,
        ],
        [head_base[0] + p.l_h * sb, head_base[1] + p.l_h * cb],
    ];
    Skeleton {
        hip,
        swing_toe,
        neck_base,
        head_base,
        masses,
    }
}

/// Masses (kg) of the point masses in [`Skeleton::masses`] order.
pub fn masses(p: &WalkerParams) -> [f64; N_MASSES] {
    [p.m_l, p.m_l, p.m_t, p.m_n, p.m_h]
}

/// Jacobian `J_i = d r_i / d q` (2 x 6) of every point mass, written out term by term. This is the
/// reference against which the closed-form mass matrix of [`crate::dynamics`] is tested, and what
/// the heel-strike map uses to carry the point-mass velocities across the leg exchange.
pub fn mass_jacobians(q: &[f64; NQ], p: &WalkerParams) -> [[V2; NQ]; N_MASSES] {
    let (sp, cp) = sin_cos(q[PHI]);
    let (ss, cs) = sin_cos(q[THETA] - q[PHI]);
    let (sa, ca) = sin_cos(q[ALPHA]);
    let (sg, cg) = sin_cos(q[GAMMA]);
    let (sb, cb) = sin_cos(q[BETA]);
    let lp = q[LP];
    let e_phi = [sp, cp];
    let t_phi = [cp, -sp]; // d e(phi) / d phi
    let t_s = [cs, ss]; // d d(psi) / d psi, psi = theta - phi
    let t_a = [ca, -sa];
    let t_g = [cg, -sg];
    let t_b = [cb, -sb];
    let z = [0.0, 0.0];
    let mut j = [[z; NQ]; N_MASSES];
    let scale = |v: V2, s: f64| [v[0] * s, v[1] * s];
    let add = |a: V2, b: V2| [a[0] + b[0], a[1] + b[1]];
    // stance leg mass (lp - l_l) e(phi)
    j[STANCE_LEG][PHI] = scale(t_phi, lp - p.l_l);
    j[STANCE_LEG][LP] = e_phi;
    // everything above the hip shares dH/dq
    let dh_phi = scale(t_phi, lp);
    for jm in j.iter_mut().skip(1) {
        jm[PHI] = dh_phi;
        jm[LP] = e_phi;
    }
    // swing leg: + l_l d(theta - phi)
    j[SWING_LEG][PHI] = add(dh_phi, scale(t_s, -p.l_l));
    j[SWING_LEG][THETA] = scale(t_s, p.l_l);
    // torso
    j[TORSO][ALPHA] = scale(t_a, 0.5 * p.l_t);
    // neck
    j[NECK][ALPHA] = scale(t_a, p.l_t);
    j[NECK][GAMMA] = scale(t_g, 0.5 * p.l_n);
    // head
    j[HEAD][ALPHA] = scale(t_a, p.l_t);
    j[HEAD][GAMMA] = scale(t_g, p.l_n);
    j[HEAD][BETA] = scale(t_b, p.l_h);
    j
}

/// Velocities (m/s) of the point masses, `v_i = J_i(q) q'`.
pub fn mass_velocities(q: &[f64; NQ], qd: &[f64; NQ], p: &WalkerParams) -> [V2; N_MASSES] {
    let j = mass_jacobians(q, p);
    let mut v = [[0.0; 2]; N_MASSES];
    for i in 0..N_MASSES {
        for k in 0..NQ {
            v[i][0] += j[i][k][0] * qd[k];
            v[i][1] += j[i][k][1] * qd[k];
        }
    }
    v
}

/// Absolute angular-velocity row of each segment (leg, leg, torso, neck, head) with respect to q',
/// used for the optional segment inertias. Angles are measured clockwise (the `e(u)` convention).
pub fn segment_rate_rows() -> [[f64; NQ]; N_MASSES] {
    let mut w = [[0.0; NQ]; N_MASSES];
    w[STANCE_LEG][PHI] = 1.0;
    // swing leg direction d(theta - phi) = e(pi - theta + phi)
    w[SWING_LEG][PHI] = 1.0;
    w[SWING_LEG][THETA] = -1.0;
    w[TORSO][ALPHA] = 1.0;
    w[NECK][GAMMA] = 1.0;
    w[HEAD][BETA] = 1.0;
    w
}

/// Segment inertias (kg m^2) in [`segment_rate_rows`] order.
pub fn segment_inertias(p: &WalkerParams) -> [f64; N_MASSES] {
    [p.i_l, p.i_l, p.i_t, p.i_n, p.i_h]
}

/// Kinetic energy (J) of the chain: point masses plus optional segment inertias.
pub fn kinetic_energy(q: &[f64; NQ], qd: &[f64; NQ], p: &WalkerParams) -> f64 {
    let v = mass_velocities(q, qd, p);
    let m = masses(p);
    let mut ke = 0.0;
    for i in 0..N_MASSES {
        ke += 0.5 * m[i] * dot(v[i], v[i]);
    }
    let w = segment_rate_rows();
    let inertia = segment_inertias(p);
    for i in 0..N_MASSES {
        let om: f64 = (0..NQ).map(|k| w[i][k] * qd[k]).sum();
        ke += 0.5 * inertia[i] * om * om;
    }
    ke
}

/// Gravitational potential energy (J) with respect to the stance toe's height.
pub fn gravitational_energy(q: &[f64; NQ], p: &WalkerParams) -> f64 {
    let s = skeleton(q, p);
    let m = masses(p);
    (0..N_MASSES).map(|i| m[i] * p.g * s.masses[i][1]).sum()
}

/// Height (m) of point `r` (stance-toe frame) above the ground line through the stance toe with
/// slope `slope` (rad, uphill > 0): `n . r`, `n = (-sin s, cos s)`.
#[inline]
pub fn height_above_ground(r: V2, slope: f64) -> f64 {
    let (s, c) = sin_cos(slope);
    -s * r[0] + c * r[1]
}

/// Height (m) of the swing toe above the stance ground line, the heel-strike guard function.
#[inline]
pub fn swing_toe_height(q: &[f64; NQ], slope: f64, p: &WalkerParams) -> f64 {
    let (sp, cp) = sin_cos(q[PHI]);
    let (ss, cs) = sin_cos(q[THETA] - q[PHI]);
    let x = q[LP] * sp + p.l_p0 * ss;
    let y = q[LP] * cp - p.l_p0 * cs;
    height_above_ground([x, y], slope)
}

/// Rate of change (m/s) of the swing toe's height above the stance ground line of slope `slope`
/// (rad), `dh/dt = grad h . qd`: negative while the toe comes down. With [`swing_toe_height`], the
/// graze test of the heel-strike guard (MODEL.md section 5).
#[inline]
pub fn swing_toe_height_rate(q: &[f64; NQ], qd: &[f64; NQ], slope: f64, p: &WalkerParams) -> f64 {
    let (sp, cp) = sin_cos(q[PHI]);
    let (ss, cs) = sin_cos(q[THETA] - q[PHI]);
    let hip = [q[LP] * sp, q[LP] * cp];
    let toe = [hip[0] + p.l_p0 * ss, hip[1] - p.l_p0 * cs];
    swing_toe_height_rate_on(hip, toe, q, qd, sin_cos(slope))
}

/// [`swing_toe_height_rate`] from the hip and swing-toe positions of [`skeleton`] at `q` (no
/// trigonometry) and the slope's `(sin, cos)`.
#[inline]
pub fn swing_toe_height_rate_on(
    hip: V2,
    toe: V2,
    q: &[f64; NQ],
    qd: &[f64; NQ],
    (s, c): (f64, f64),
) -> f64 {
    // hip = l_p (sin phi, cos phi); toe - hip = l_p0 (sin psi, -cos psi), psi = theta - phi
    let (lpd, phid, psid) = (qd[LP], qd[PHI], qd[THETA] - qd[PHI]);
    let vx = lpd * hip[0] / q[LP] + hip[1] * phid + (hip[1] - toe[1]) * psid;
    let vy = lpd * hip[1] / q[LP] - hip[0] * phid + (toe[0] - hip[0]) * psid;
    -s * vx + c * vy
}

/// Solve the heel-strike condition for phi: the swing toe on the ground line of slope `slope`,
/// given theta and l_p. Returns the root nearest the symmetric guess `theta / 2` (Newton from
/// there), or `None` if the geometry admits none.
pub fn phi_at_heel_strike(theta: f64, lp: f64, slope: f64, p: &WalkerParams) -> Option<f64> {
    let mut phi = 0.5 * theta;
    let mut q = [0.0; NQ];
    q[LP] = lp;
    q[THETA] = theta;
    for _ in 0..60 {
        q[PHI] = phi;
        let f = swing_toe_height(&q, slope, p);
        // d/dphi of the toe position: lp t_phi - l_p0 t_s
        let (sp, cp) = sin_cos(phi);
        let (ss, cs) = sin_cos(theta - phi);
        let dx = lp * cp - p.l_p0 * cs;
        let dy = -lp * sp - p.l_p0 * ss;
        let df = height_above_ground([dx, dy], slope);
        if df.abs() < 1e-14 {
            return None;
        }
        let step = f / df;
        phi -= step;
        if step.abs() < 1e-15 {
            break;
        }
    }
    q[PHI] = phi;
    let f = swing_toe_height(&q, slope, p);
    (phi.is_finite() && f.abs() < 1e-11 && phi.abs() < std::f64::consts::FRAC_PI_2).then_some(phi)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn sample_q() -> [f64; NQ] {
        [0.27, 0.987, 0.52, -0.03, -0.026, -0.0045]
    }

    #[test]
    fn jacobians_match_finite_differences_of_positions() {
        let p = WalkerParams::default();
        let q = sample_q();
        let j = mass_jacobians(&q, &p);
        let h = 1e-6;
        for k in 0..NQ {
            let mut qp = q;
            let mut qm = q;
            qp[k] += h;
            qm[k] -= h;
            let sp = skeleton(&qp, &p);
            let sm = skeleton(&qm, &p);
            for i in 0..N_MASSES {
                for c in 0..2 {
                    let fd = (sp.masses[i][c] - sm.masses[i][c]) / (2.0 * h);
                    assert!((fd - j[i][k][c]).abs() < 1e-8, "mass {i} coord {k}");
                }
            }
        }
    }

    #[test]
    fn toe_height_rate_is_the_derivative_of_the_height_along_qd() {
        let p = WalkerParams::default();
        let q = sample_q();
        let qd = [-1.1, 0.07, 1.9, 0.3, -0.2, 0.4];
        for slope in [-0.04, 0.0, 0.03] {
            let e = 1e-6;
            let along = |t: f64| -> [f64; NQ] { std::array::from_fn(|k| q[k] + t * qd[k]) };
            let fd = (swing_toe_height(&along(e), slope, &p)
                - swing_toe_height(&along(-e), slope, &p))
                / (2.0 * e);
            let rate = swing_toe_height_rate(&q, &qd, slope, &p);
            assert!(
                (rate - fd).abs() < 1e-8,
                "slope {slope}: {rate} against {fd}"
            );
            let sk = skeleton(&q, &p);
            let on = swing_toe_height_rate_on(sk.hip, sk.swing_toe, &q, &qd, sin_cos(slope));
            assert!((on - rate).abs() < 1e-14);
        }
    }

    #[test]
    fn heel_strike_phi_puts_toe_on_ground() {
        let p = WalkerParams::default();
        for slope in [-0.05, 0.0, 0.04] {
            let phi = phi_at_heel_strike(0.52, 0.987, slope, &p).unwrap();
            let q = [phi, 0.987, 0.52, 0.0, 0.0, 0.0];
            assert!(swing_toe_height(&q, slope, &p).abs() < 1e-12);
            assert!(phi > 0.0 && phi < 0.52);
        }
    }

    #[test]
    fn upright_stance_geometry() {
        let p = WalkerParams::default();
        let q = [0.0, 1.0, 0.0, 0.0, 0.0, 0.0];
        let s = skeleton(&q, &p);
        assert!((s.masses[HEAD][1] - 1.91).abs() < 1e-12);
        assert!(s.swing_toe[1].abs() < 1e-12);
        assert!((s.masses[SWING_LEG][1] - 0.6).abs() < 1e-12);
        assert!((s.masses[STANCE_LEG][1] - 0.6).abs() < 1e-12);
    }
}
