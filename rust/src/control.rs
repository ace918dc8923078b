//! Joint torques and the toe force (MODEL.md section 3), and the neck-control modes.
//!
//! Sign conventions: each torque acts on the distal body of its joint and its reaction on the
//! proximal one, so that with `q = (phi, l_p, theta, alpha, gamma, beta)`:
//! `Q_lp = f_toe`, `Q_theta = tau_hip`, `Q_alpha += tau_t, Q_phi -= tau_t`,
//! `Q_gamma += tau_n, Q_alpha -= tau_n`, `Q_beta += tau_h, Q_gamma -= tau_h`.

use std::fmt;
use std::sync::Arc;

use serde::{Deserialize, Serialize};

use crate::model::{ALPHA, BETA, GAMMA, LP, NQ, PHI, THETA};
use crate::params::WalkerParams;

/// A state-feedback neck law `(q, q') -> (tau_n, tau_h)` in N m.
pub type NeckFeedback = Arc<dyn Fn(&[f64; NQ], &[f64; NQ]) -> [f64; 2] + Send + Sync>;

/// Index of each entry of the upper-body state `x = (alpha, gamma, beta, alpha', gamma', beta')`
/// that a [`NeckLaw`] feeds back.
pub const UPPER_BODY_STATE: [&str; 6] = [
    "alpha",
    "gamma",
    "beta",
    "alpha_dot",
    "gamma_dot",
    "beta_dot",
];

/// A linear neck law evaluated at every dynamics evaluation (the physics rate):
///
/// `tau_n = bias_n - sum_j neck[j] (x_j - r_j)`, `tau_h = bias_h - sum_j head[j] (x_j - r_j)`,
///
/// on the upper body's absolute angles and rates `x = (alpha, gamma, beta, alpha', gamma',
/// beta')` (rad, rad/s; [`UPPER_BODY_STATE`]), with the reference `r = (0, gamma_ref, beta_ref,
/// 0, 0, 0)` (zero unless a set-point action moves it). Gains on angles are in N m/rad, on rates
/// in N m s/rad; `bias` in N m. The paper's head stabilization is the diagonal law
/// [`NeckLaw::paper`]; the tuned PD of `headstab_gym.policies.TunedPD` is a full one.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct NeckLaw {
    /// Gains of the neck torque `tau_n` on `x`.
    pub neck: [f64; 6],
    /// Gains of the head torque `tau_h` on `x`.
    pub head: [f64; 6],
    /// Constant torques `(tau_n, tau_h)` (N m).
    #[serde(default)]
    pub bias: [f64; 2],
}

impl NeckLaw {
    /// The paper's head stabilization with the gains of `p`:
    /// `tau_n = -K_n,p gamma - K_n,d gamma'`, `tau_h = -K_h,p beta - K_h,d beta'`.
    pub fn paper(p: &WalkerParams) -> Self {
        NeckLaw {
            neck: [0.0, p.k_n_p, 0.0, 0.0, p.k_n_d, 0.0],
            head: [0.0, 0.0, p.k_h_p, 0.0, 0.0, p.k_h_d],
            bias: [0.0, 0.0],
        }
    }

    /// Every entry finite; errors name the field.
    pub fn validate(&self) -> crate::error::Result<()> {
        let all = self.neck.iter().chain(&self.head).chain(&self.bias);
        if all.clone().any(|v| !v.is_finite()) {
            return Err(crate::error::HeadstabError::arg(
                "neck_law",
                "gains and bias must be finite",
            ));
        }
        Ok(())
    }

    /// `(tau_n, tau_h)` (N m) at `(q, q')` with the set-points `(gamma_ref, beta_ref)` (rad).
    ///
    /// For the paper's diagonal law and zero set-points this is bit-for-bit
    /// `(-K_n,p gamma - K_n,d gamma', -K_h,p beta - K_h,d beta')`: the extra terms are exact
    /// zeros.
    #[inline]
    pub fn torques(&self, q: &[f64; NQ], qd: &[f64; NQ], set_point: [f64; 2]) -> [f64; 2] {
        let x = [
            q[ALPHA],
            q[GAMMA] - set_point[0],
            q[BETA] - set_point[1],
            qd[ALPHA],
            qd[GAMMA],
            qd[BETA],
        ];
        let dot = |k: &[f64; 6]| {
            let mut s = k[0] * x[0];
            for j in 1..6 {
                s += k[j] * x[j];
            }
            s
        };
        [
            self.bias[0] - dot(&self.neck),
            self.bias[1] - dot(&self.head),
        ]
    }
}

/// What a policy asks of a [`NeckLaw`] (the `setpoint` and `residual` actions): new references
/// for the absolute neck and head angles, scales of each joint's torque (1 = unchanged), a
/// torque added to it, and the actuator's strength that saturates the result:
/// `tau = clamp(gain_scale * law(q, q'; reference) + offset, -limit, limit)` per joint (N m).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SetPoint {
    /// `(gamma_ref, beta_ref)` (rad).
    pub reference: [f64; 2],
    /// Multipliers of the neck law's and the head law's torques `(s_n, s_h)` (> 0).
    pub gain_scale: [f64; 2],
    /// Torques added after scaling `(tau_n, tau_h)` (N m).
    pub offset: [f64; 2],
    /// Largest magnitude of the applied torques `(tau_n, tau_h)` (N m; infinite: none).
    pub limit: [f64; 2],
}

impl SetPoint {
    /// The law unchanged (and unsaturated).
    pub const NONE: SetPoint = SetPoint {
        reference: [0.0, 0.0],
        gain_scale: [1.0, 1.0],
        offset: [0.0, 0.0],
        limit: [f64::INFINITY, f64::INFINITY],
    };
}

/// What drives the neck torque `tau_n` (torso-neck joint) and head torque `tau_h` (neck-head
/// joint) inside the dynamics, evaluated at every right-hand side. Not a mode: the env's one mode
/// enum is [`crate::env_spec::NeckMode`] (Python's `neck_control=`), which resolves to a drive at
/// each decision ([`crate::env_spec::ControlSpec::neck_control`]). Model A ties the neck and head
/// to the torso, so these torques are internal there and ignored.
#[derive(Clone, Default)]
pub enum NeckDrive {
    /// The paper's head stabilization, [`NeckLaw::paper`] of the walker's parameters.
    #[default]
    PaperPd,
    /// A linear law at the physics rate.
    Law(NeckLaw),
    /// Constant external torques `(tau_n, tau_h)` (N m) replacing the law (the RL action in
    /// torque mode, held over a control period).
    External([f64; 2]),
    /// A law with moved set-points, scaled gains, an added torque and a saturation
    /// ([`SetPoint`]).
    SetPoint(NeckLaw, SetPoint),
    /// A state feedback replacing the PD, evaluated at every dynamics evaluation.
    Feedback(NeckFeedback),
}

impl fmt::Debug for NeckDrive {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            NeckDrive::PaperPd => write!(f, "PaperPd"),
            NeckDrive::Law(l) => write!(f, "Law({l:?})"),
            NeckDrive::External(t) => write!(f, "External({t:?})"),
            NeckDrive::SetPoint(l, s) => write!(f, "SetPoint({l:?}, {s:?})"),
            NeckDrive::Feedback(_) => write!(f, "Feedback(<fn>)"),
        }
    }
}

/// The paper's neck and head PD torques `(tau_n, tau_h)` (N m) on the absolute angles.
#[inline]
pub fn paper_neck_pd(q: &[f64; NQ], qd: &[f64; NQ], p: &WalkerParams) -> [f64; 2] {
    NeckLaw::paper(p).torques(q, qd, [0.0, 0.0])
}

impl NeckDrive {
    /// Neck and head torques `(tau_n, tau_h)` (N m) at state `(q, q')`.
    #[inline]
    pub fn torques(&self, q: &[f64; NQ], qd: &[f64; NQ], p: &WalkerParams) -> [f64; 2] {
        match self {
            NeckDrive::PaperPd => paper_neck_pd(q, qd, p),
            NeckDrive::Law(l) => l.torques(q, qd, [0.0, 0.0]),
            NeckDrive::External(t) => *t,
            NeckDrive::SetPoint(l, s) => {
                let t = l.torques(q, qd, s.reference);
                let j = |i: usize| {
                    (s.gain_scale[i] * t[i] + s.offset[i]).clamp(-s.limit[i], s.limit[i])
                };
                [j(0), j(1)]
            }
            NeckDrive::Feedback(f) => f(q, qd),
        }
    }
}

/// Forces and torques acting in single support at one instant.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct JointTorques {
    /// Axial toe force along the stance leg (N), >= 0 when the toe is unilateral.
    pub f_toe: f64,
    /// Hip torque on the inter-leg angle (N m).
    pub tau_hip: f64,
    /// Trunk torque between stance leg and torso (N m).
    pub tau_t: f64,
    /// Neck torque at the torso-neck joint (N m).
    pub tau_n: f64,
    /// Head torque at the neck-head joint (N m).
    pub tau_h: f64,
    /// True when the toe spring-damper would pull and the force was clamped to zero.
    pub toe_clamped: bool,
}

/// The torques of MODEL.md section 3 with the neck and head torques `neck` supplied by the caller.
#[inline]
pub fn joint_torques(
    q: &[f64; NQ],
    qd: &[f64; NQ],
    neck: [f64; 2],
    p: &WalkerParams,
) -> JointTorques {
    let raw = -p.k_toe_p * (q[LP] - p.l_p0) - p.k_toe_d * qd[LP];
    let (f_toe, toe_clamped) = if p.toe_unilateral && raw < 0.0 {
        (0.0, true)
    } else {
        (raw, false)
    };
    JointTorques {
        f_toe,
        tau_hip: -p.k_hip_p * (q[THETA] - p.theta_r) - p.k_hip_d * qd[THETA],
        tau_t: -p.k_t_p * q[ALPHA] - p.k_t_d * qd[ALPHA],
        tau_n: neck[0],
        tau_h: neck[1],
        toe_clamped,
    }
}

/// Generalized forces Q (Model B layout) of the torques.
#[inline]
pub fn generalized_forces(t: &JointTorques) -> [f64; NQ] {
    let mut g = [0.0; NQ];
    g[LP] = t.f_toe;
    g[THETA] = t.tau_hip;
    g[ALPHA] = t.tau_t - t.tau_n;
    g[PHI] = -t.tau_t;
    g[GAMMA] = t.tau_n - t.tau_h;
    g[BETA] = t.tau_h;
    g
}

/// Potential energy (J) of the conservative springs: the toe spring (only while compressed if
/// unilateral) and the hip spring, which act on relative coordinates. The trunk, neck and head PD
/// laws act on *absolute* angles with their reactions on the proximal body, so they are actuators,
/// not springs with a potential: their work is in the mechanical power, not here.
pub fn spring_energy(q: &[f64; NQ], p: &WalkerParams) -> f64 {
    let dl = q[LP] - p.l_p0;
    let toe = if p.toe_unilateral && dl > 0.0 {
        0.0
    } else {
        0.5 * p.k_toe_p * dl * dl
    };
    toe + 0.5 * p.k_hip_p * (q[THETA] - p.theta_r).powi(2)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn toe_cannot_pull() {
        let p = WalkerParams::default();
        let mut q = [0.0; NQ];
        q[LP] = 1.01;
        let t = joint_torques(&q, &[0.0; NQ], [0.0, 0.0], &p);
        assert_eq!(t.f_toe, 0.0);
        assert!(t.toe_clamped);
        q[LP] = 0.99;
        let t = joint_torques(&q, &[0.0; NQ], [0.0, 0.0], &p);
        assert!((t.f_toe - 500.0).abs() < 1e-9);
    }

    #[test]
    fn residual_adds_to_pd() {
        let p = WalkerParams::default();
        let q = [0.0, 1.0, 0.3, 0.01, 0.02, 0.03];
        let qd = [0.0, 0.0, 0.0, 0.1, 0.2, 0.3];
        let pd = NeckDrive::PaperPd.torques(&q, &qd, &p);
        let residual = SetPoint {
            offset: [1.0, -2.0],
            ..SetPoint::NONE
        };
        let r = NeckDrive::SetPoint(NeckLaw::paper(&p), residual).torques(&q, &qd, &p);
        assert!((r[0] - pd[0] - 1.0).abs() < 1e-12 && (r[1] - pd[1] + 2.0).abs() < 1e-12);
        assert_eq!(
            NeckDrive::External([4.0, 5.0]).torques(&q, &qd, &p),
            [4.0, 5.0]
        );
    }

    /// The law reproduces the paper's PD bit for bit, and a zero set-point action changes
    /// nothing; a set-point and a scale act as a hand computation says.
    #[test]
    fn neck_law_matches_the_paper_pd_and_hand_computations() {
        let p = WalkerParams::default();
        let q = [0.1, 0.98, 0.4, -0.031, 0.027, -0.0043];
        let qd = [1.2, 0.01, -0.9, -0.28, -17.3, 0.6];
        let hand = [
            -p.k_n_p * q[GAMMA] - p.k_n_d * qd[GAMMA],
            -p.k_h_p * q[BETA] - p.k_h_d * qd[BETA],
        ];
        assert_eq!(paper_neck_pd(&q, &qd, &p), hand);
        let law = NeckLaw::paper(&p);
        let zero = SetPoint {
            limit: [50.0, 50.0],
            ..SetPoint::NONE
        };
        assert_eq!(NeckDrive::SetPoint(law, zero).torques(&q, &qd, &p), hand);
        let sp = SetPoint {
            reference: [0.2, -0.1],
            gain_scale: [2.0, 0.5],
            offset: [1.0, -2.0],
            limit: [50.0, 50.0],
        };
        let t = NeckDrive::SetPoint(law, sp).torques(&q, &qd, &p);
        let want_n = 2.0 * (-50.0 * (0.027 - 0.2) - 0.6 * -17.3) + 1.0;
        let want_h = 0.5 * (-150.0 * (-0.0043 + 0.1) - 1.0 * 0.6) - 2.0;
        assert!((t[0] - want_n).abs() < 1e-12 && (t[1] - want_h).abs() < 1e-12);
        // the actuator saturates
        let strong = SetPoint {
            gain_scale: [4.0, 4.0],
            reference: [0.6, 0.6],
            ..sp
        };
        let t = NeckDrive::SetPoint(law, strong).torques(&q, &qd, &p);
        assert_eq!(t, [50.0, 50.0]);
        // a cross term: tau_n on the torso angle
        let mut cross = law;
        cross.neck[0] = 10.0;
        cross.bias = [1.5, -0.5];
        let t = NeckDrive::Law(cross).torques(&q, &qd, &p);
        assert!((t[0] - (1.5 - 10.0 * -0.031 + hand[0])).abs() < 1e-12);
        assert!((t[1] - (-0.5 + hand[1])).abs() < 1e-12);
    }
}
