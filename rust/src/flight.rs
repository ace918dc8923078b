//! The flight-phase variant (MODEL.md section 5, "a later option"): the stance toe really leaves
//! the ground where the pinned model would start telescoping, and the walker flies on
//! floating-base dynamics until a toe touches down.
//!
//! **Coordinates in flight** (SI units, angles in rad with the signs of [`crate::model`]):
//! `z = (x, y, phi, theta, alpha, gamma, beta)` ([`NZ`] = 7, Model A keeping
//! `gamma = beta = alpha`), where `(x, y)` (m) is the hip H in the frame of the current ground
//! line (origin at the stance toe P of the step before lift-off, x forward, y up), `phi` is the
//! absolute angle of the old stance leg (its toe at `H - l_p0 e(phi)`), `theta` the inter-leg
//! angle and the upper-body angles absolute, all exactly as in single support. The old stance
//! leg is held at its rest length `l_p0`: its toe is massless, so with no ground force the
//! spring-damper carries no force, and starting at rest length (lift-off happens at `l_p = l_p0`)
//! it stays there. The point masses, their Jacobians and the segment rate rows are those of
//! [`crate::model`] (the pinned Jacobian columns re-read for a free hip); M and h are
//! `sum_i m_i J_i^T J_i` and `sum_i m_i J_i^T (J_i' z' + g e_y)` (plus the optional segment
//! inertias), solved by a dense Cholesky factorisation.
//!
//! **Generalized forces in flight**: the hip, trunk, neck and head torques of MODEL.md section 3
//! (the walker's own [`crate::control::NeckDrive`]), with the same signs (they act on relative
//! angles, so `Q_x = Q_y = 0`); the toe spring exerts nothing.
//!
//! **Events** (located inside the integration step to `heel_strike_tol` on the toe height by
//! the Illinois method on the step re-run with a shortened step, as heel strike):
//! - lift-off (pinned to flight): [`Walker::integrate_stopping`]; the point-mass velocities are
//!   continuous (no impulse: the toe is massless), [`to_floating`];
//! - (a) the old stance toe comes back to the ground line: perfectly inelastic, no-slip
//!   touchdown, re-pinned as the stance toe with `l_p = l_p0`, the velocities by conservation of
//!   generalized momentum ([`touchdown_old_toe`]), then single support goes on;
//! - (b) the swing toe reaches the ground line with `theta > theta_c`: a heel strike without the
//!   toe-off impulse (the old toe is airborne), the leg exchange from the floating velocities
//!   ([`heel_strike_from_flight`]); one walking step is counted and the next slope drawn.
//!
//! Falls (`toppled` on the old stance leg's `phi`, `body_contact`, `stall`) are checked after
//! every flight step as in single support; a state leaving the physical envelope is the fall
//! `diverged` (MODEL.md section 5 of the project). The flight phase is integrated by classic RK4
//! at `dt / FLIGHT_SUBSTEPS` whatever the walker's `integrator` (flights last tens of
//! milliseconds): without the ground holding the stance leg, Model B's stiffest mode is faster
//! than in single support (the linearised flight dynamics just after a heel strike have an
//! eigenvalue near -2.6e3 1/s, against -1.6e3 in stance), beyond RK4's stability bound
//! `|lambda h| < 2.78` at 1 ms; at `dt` itself some Model B flights on rough terrain blew up (3
//! of 100 episodes at sigma 0.03), at `dt / 2` and below none did and the MFPT no longer
//! changed. The linearisation also has one unstable real mode (near +31 1/s): the trunk PD acts
//! on the torso's absolute angle and in flight its reaction spins the free legs.
//!
//! The section state of a heel strike from flight has `l_p - l_p0 = 0` and `l_p' = 0` (the old
//! stance leg at rest length, no axial motion relative to its airborne toe).

use crate::control::generalized_forces;
use crate::error::{HeadstabError, Result};
use crate::events::{
    check_fall_on, exchange_legs, project_momentum, within_envelope, Fall, FallReason,
};
use crate::fastmath::sin_cos;
use crate::integrate::locate_crossing;
use crate::mfpt::{StepOutcome, StepProcess, Stream};
use crate::model::{
    height_above_ground, mass_jacobians, masses, segment_inertias, segment_rate_rows, skeleton,
    swing_toe_height, Model, Skeleton, HEAD, LP, NECK, NQ, N_MASSES, PHI, STANCE_LEG, SWING_LEG,
    TORSO, V2,
};
use crate::params::WalkerParams;
use crate::section::NXI;
use crate::terrain::{SlopeSource, TerrainNoise};
use crate::walker::{Advance, Walker, WalkerState};

/// Number of flight coordinates `z = (x, y, phi, theta, alpha, gamma, beta)`.
pub const NZ: usize = 7;
/// Index of the hip's x (m).
pub const FX: usize = 0;
/// Index of the hip's y (m).
pub const FY: usize = 1;
/// Index of the old stance leg's angle phi (rad).
pub const FPHI: usize = 2;
/// Index of the inter-leg angle theta (rad).
pub const FTHETA: usize = 3;
/// Index of the torso angle alpha (rad).
pub const FALPHA: usize = 4;
/// Index of the neck angle gamma (rad).
pub const FGAMMA: usize = 5;
/// Index of the head angle beta (rad).
pub const FBETA: usize = 6;
/// RK4 steps of the flight phase per walker step `dt` (see the module docs).
pub const FLIGHT_SUBSTEPS: u32 = 4;
/// Length of the first-order flight state `(z, z')`.
pub const NF: usize = 2 * NZ;
/// A first-order flight state `(z, z')`.
pub type FlightState = [f64; NF];

/// Flight coordinate of each pinned angle (`None` for `l_p`).
const FROM_PINNED: [Option<usize>; NQ] = [
    Some(FPHI),
    None,
    Some(FTHETA),
    Some(FALPHA),
    Some(FGAMMA),
    Some(FBETA),
];

/// The pinned configuration with the same angles and `l_p = l_p0` (the old stance toe at its
/// origin).
pub fn pinned_q(z: &[f64], p: &WalkerParams) -> [f64; NQ] {
    [z[FPHI], p.l_p0, z[FTHETA], z[FALPHA], z[FGAMMA], z[FBETA]]
}

/// The pinned velocities with the same angular rates and `l_p' = 0`.
pub fn pinned_qd(zd: &[f64]) -> [f64; NQ] {
    [zd[FPHI], 0.0, zd[FTHETA], zd[FALPHA], zd[FGAMMA], zd[FBETA]]
}

/// Joint and mass positions (m) in flight, in the ground-line frame: [`skeleton`] of
/// [`pinned_q`] moved so that its hip is at `(x, y)`.
pub fn skeleton_floating(z: &[f64], p: &WalkerParams) -> Skeleton {
    let mut s = skeleton(&pinned_q(z, p), p);
    let d = [z[FX] - s.hip[0], z[FY] - s.hip[1]];
    let mv = |r: &mut V2| {
        r[0] += d[0];
        r[1] += d[1];
    };
    mv(&mut s.hip);
    mv(&mut s.swing_toe);
    mv(&mut s.neck_base);
    mv(&mut s.head_base);
    for m in s.masses.iter_mut() {
        mv(m);
    }
    s
}

/// Position (m) of the old stance toe, `H - l_p0 e(phi)`, in the ground-line frame.
pub fn old_toe(z: &[f64], p: &WalkerParams) -> V2 {
    let (sp, cp) = sin_cos(z[FPHI]);
    [z[FX] - p.l_p0 * sp, z[FY] - p.l_p0 * cp]
}

/// Jacobians `d r_i / d z` (2 x 7) of the point masses in flight: the pinned columns of
/// [`mass_jacobians`] at [`pinned_q`] with the hip's own motion `l_p0 t(phi)` taken out of the phi
/// column and the hip's `(x, y)` as two unit columns.
pub fn floating_jacobians(z: &[f64], p: &WalkerParams) -> [[V2; NZ]; N_MASSES] {
    let q = pinned_q(z, p);
    let jp = mass_jacobians(&q, p);
    let (sp, cp) = sin_cos(q[PHI]);
    let dh_phi = [p.l_p0 * cp, -p.l_p0 * sp]; // d(l_p0 e(phi)) / d phi
    let mut j = [[[0.0; 2]; NZ]; N_MASSES];
    for i in 0..N_MASSES {
        j[i][FX] = [1.0, 0.0];
        j[i][FY] = [0.0, 1.0];
        for k in 0..NQ {
            if let Some(c) = FROM_PINNED[k] {
                j[i][c] = jp[i][k];
            }
        }
        j[i][FPHI] = [j[i][FPHI][0] - dh_phi[0], j[i][FPHI][1] - dh_phi[1]];
    }
    j
}

/// Absolute angular-rate rows of the segments with respect to `z'` (the pinned rows of
/// [`segment_rate_rows`], re-indexed; the hip's translation rotates nothing).
pub fn floating_rate_rows() -> [[f64; NZ]; N_MASSES] {
    let w = segment_rate_rows();
    let mut out = [[0.0; NZ]; N_MASSES];
    for i in 0..N_MASSES {
        for k in 0..NQ {
            if let Some(c) = FROM_PINNED[k] {
                out[i][c] = w[i][k];
            }
        }
    }
    out
}

fn mat_vec(j: &[[V2; NZ]; N_MASSES], zd: &[f64]) -> [V2; N_MASSES] {
    let mut v = [[0.0; 2]; N_MASSES];
    for i in 0..N_MASSES {
        for k in 0..NZ {
            v[i][0] += j[i][k][0] * zd[k];
            v[i][1] += j[i][k][1] * zd[k];
        }
    }
    v
}

/// Velocities (m/s) of the point masses in flight.
pub fn mass_velocities_floating(z: &[f64], zd: &[f64], p: &WalkerParams) -> [V2; N_MASSES] {
    mat_vec(&floating_jacobians(z, p), zd)
}

/// Absolute angular rates (rad/s) of the segments in flight.
pub fn segment_rates_floating(zd: &[f64]) -> [f64; N_MASSES] {
    let w = floating_rate_rows();
    let mut om = [0.0; N_MASSES];
    for i in 0..N_MASSES {
        om[i] = (0..NZ).map(|k| w[i][k] * zd[k]).sum();
    }
    om
}

/// The velocity-product accelerations `J_i' z'` (m/s^2) of the point masses (their acceleration
/// when `z'' = 0`): the centripetal terms of the links hanging from the hip. With `e(u) =
/// (sin u, cos u)`, `d(u) = (sin u, -cos u)` and `e'' = -e u'^2`, `d'' = -d u'^2`.
pub fn velocity_product_accelerations(z: &[f64], zd: &[f64], p: &WalkerParams) -> [V2; N_MASSES] {
    let e = |u: f64| {
        let (s, c) = sin_cos(u);
        [s, c]
    };
    let (sp, cp) = sin_cos(z[FTHETA] - z[FPHI]);
    let d_s = [sp, -cp];
    let psid = zd[FTHETA] - zd[FPHI];
    let (e_p, e_a, e_g, e_b) = (e(z[FPHI]), e(z[FALPHA]), e(z[FGAMMA]), e(z[FBETA]));
    let (wp, wa, wg, wb) = (
        zd[FPHI] * zd[FPHI],
        zd[FALPHA] * zd[FALPHA],
        zd[FGAMMA] * zd[FGAMMA],
        zd[FBETA] * zd[FBETA],
    );
    let comb = |terms: &[(f64, V2)]| {
        let mut r = [0.0; 2];
        for (c, v) in terms {
            r[0] += c * v[0];
            r[1] += c * v[1];
        }
        r
    };
    let mut a = [[0.0; 2]; N_MASSES];
    // stance mass H - l_l e(phi)
    a[STANCE_LEG] = comb(&[(p.l_l * wp, e_p)]);
    // swing mass H + l_l d(theta - phi)
    a[SWING_LEG] = comb(&[(-p.l_l * psid * psid, d_s)]);
    a[TORSO] = comb(&[(-0.5 * p.l_t * wa, e_a)]);
    a[NECK] = comb(&[(-p.l_t * wa, e_a), (-0.5 * p.l_n * wg, e_g)]);
    a[HEAD] = comb(&[(-p.l_t * wa, e_a), (-p.l_n * wg, e_g), (-p.l_h * wb, e_b)]);
    a
}

/// Kinetic energy (J) in flight: point masses plus the optional segment inertias.
pub fn kinetic_energy_floating(z: &[f64], zd: &[f64], p: &WalkerParams) -> f64 {
    let v = mass_velocities_floating(z, zd, p);
    let om = segment_rates_floating(zd);
    let (m, inertia) = (masses(p), segment_inertias(p));
    (0..N_MASSES)
        .map(|i| {
            0.5 * m[i] * (v[i][0] * v[i][0] + v[i][1] * v[i][1]) + 0.5 * inertia[i] * om[i] * om[i]
        })
        .sum()
}

/// Gravitational energy (J) in flight, with respect to the frame's origin.
pub fn gravitational_energy_floating(z: &[f64], p: &WalkerParams) -> f64 {
    let s = skeleton_floating(z, p);
    let m = masses(p);
    (0..N_MASSES).map(|i| m[i] * p.g * s.masses[i][1]).sum()
}

/// Centre of mass (m) and total linear momentum (kg m/s) in flight.
pub fn centre_of_mass_and_momentum(z: &[f64], zd: &[f64], p: &WalkerParams) -> (V2, V2) {
    let s = skeleton_floating(z, p);
    let v = mass_velocities_floating(z, zd, p);
    let m = masses(p);
    let mt: f64 = m.iter().sum();
    let (mut c, mut l) = ([0.0; 2], [0.0; 2]);
    for i in 0..N_MASSES {
        for a in 0..2 {
            c[a] += m[i] * s.masses[i][a] / mt;
            l[a] += m[i] * v[i][a];
        }
    }
    (c, l)
}

/// Angular momentum (kg m^2/s, clockwise positive as the angles) of the point masses and
/// segment inertias about the point `o` (ground-line frame), in flight.
pub fn angular_momentum_floating(z: &[f64], zd: &[f64], o: V2, p: &WalkerParams) -> f64 {
    let s = skeleton_floating(z, p);
    let v = mass_velocities_floating(z, zd, p);
    let om = segment_rates_floating(zd);
    let (m, inertia) = (masses(p), segment_inertias(p));
    let mut l = 0.0;
    for i in 0..N_MASSES {
        let r = [s.masses[i][0] - o[0], s.masses[i][1] - o[1]];
        l -= m[i] * (r[0] * v[i][1] - r[1] * v[i][0]);
        l += inertia[i] * om[i];
    }
    l
}

/// Solve `A x = b` (first `n` rows and columns) by Cholesky; false when not positive definite.
fn cholesky_solve(a: &mut [[f64; NZ]; NZ], b: &mut [f64; NZ], n: usize) -> bool {
    for j in 0..n {
        let mut d = a[j][j];
        for k in 0..j {
            d -= a[j][k] * a[j][k];
        }
        if d.is_nan() || d <= 0.0 {
            return false;
        }
        let l = d.sqrt();
        a[j][j] = l;
        for i in (j + 1)..n {
            let mut s = a[i][j];
            for k in 0..j {
                s -= a[i][k] * a[j][k];
            }
            a[i][j] = s / l;
        }
    }
    for i in 0..n {
        let mut s = b[i];
        for k in 0..i {
            s -= a[i][k] * b[k];
        }
        b[i] = s / a[i][i];
    }
    for i in (0..n).rev() {
        let mut s = b[i];
        for k in (i + 1)..n {
            s -= a[k][i] * b[k];
        }
        b[i] = s / a[i][i];
    }
    true
}

/// `z''` (m/s^2, rad/s^2) in flight at `(z, z')` for `walker` (its model, parameters and neck
/// drive). Model A's tied entries equal alpha''. `None` when M is singular or the result
/// non-finite.
pub fn flight_accelerations(walker: &Walker, z: &[f64], zd: &[f64]) -> Option<[f64; NZ]> {
    let p = walker.params();
    let model = walker.model();
    let mut j = floating_jacobians(z, p);
    let mut w = floating_rate_rows();
    let a = velocity_product_accelerations(z, zd, p);
    let t = walker.dynamics.torques(&pinned_q(z, p), &pinned_qd(zd));
    let qp = generalized_forces(&t);
    let mut force = [0.0; NZ];
    for k in 0..NQ {
        if let Some(c) = FROM_PINNED[k] {
            force[c] = qp[k];
        }
    }
    let n = match model {
        Model::B => NZ,
        Model::A => {
            // gamma = beta = alpha: sum their columns into alpha's
            for i in 0..N_MASSES {
                for c in 0..2 {
                    j[i][FALPHA][c] += j[i][FGAMMA][c] + j[i][FBETA][c];
                }
                w[i][FALPHA] += w[i][FGAMMA] + w[i][FBETA];
            }
            force[FALPHA] += force[FGAMMA] + force[FBETA];
            FALPHA + 1
        }
    };
    let (m, inertia) = (masses(p), segment_inertias(p));
    let mut mm = [[0.0; NZ]; NZ];
    let mut rhs = [0.0; NZ];
    for i in 0..N_MASSES {
        let acc = [a[i][0], a[i][1] + p.g];
        for r in 0..n {
            rhs[r] -= m[i] * (j[i][r][0] * acc[0] + j[i][r][1] * acc[1]);
            for c in 0..=r {
                mm[r][c] += m[i] * (j[i][r][0] * j[i][c][0] + j[i][r][1] * j[i][c][1])
                    + inertia[i] * w[i][r] * w[i][c];
            }
        }
    }
    for r in 0..n {
        rhs[r] += force[r];
    }
    if !cholesky_solve(&mut mm, &mut rhs, n) {
        return None;
    }
    if model == Model::A {
        rhs[FGAMMA] = rhs[FALPHA];
        rhs[FBETA] = rhs[FALPHA];
    }
    rhs.iter().all(|v| v.is_finite()).then_some(rhs)
}

/// First-order flight right-hand side `x' = f(x)`, `x = (z, z')`; non-finite on failure.
pub fn flight_rhs(walker: &Walker, x: &FlightState) -> FlightState {
    let zdd = flight_accelerations(walker, &x[..NZ], &x[NZ..]).unwrap_or([f64::NAN; NZ]);
    let mut out = [0.0; NF];
    out[..NZ].copy_from_slice(&x[NZ..]);
    out[NZ..].copy_from_slice(&zdd);
    out
}

/// One classic RK4 step of size `h` (s) of the flight dynamics from `x` with `k1 = f(x)`.
pub fn flight_rk4(walker: &Walker, x: &FlightState, k1: &FlightState, h: f64) -> FlightState {
    let f = |y: &FlightState| flight_rhs(walker, y);
    let ax = |k: &FlightState, s: f64| {
        let mut y = *x;
        for i in 0..NF {
            y[i] += s * k[i];
        }
        y
    };
    let k2 = f(&ax(k1, 0.5 * h));
    let k3 = f(&ax(&k2, 0.5 * h));
    let k4 = f(&ax(&k3, h));
    let mut out = [0.0; NF];
    let h6 = h / 6.0;
    for i in 0..NF {
        out[i] = x[i] + h6 * (k1[i] + 2.0 * (k2[i] + k3[i]) + k4[i]);
    }
    out
}

/// Pinned to floating (lift-off): the same point-mass positions and velocities. The hip is at
/// `l_p e(phi)` from the stance toe, moving at `l_p' e(phi) + l_p phi' t(phi)`; the angles and
/// their rates are unchanged. The old toe is then at `(l_p - l_p0) e(phi)`: on the ground to the
/// lift-off tolerance.
pub fn to_floating(q: &[f64; NQ], qd: &[f64; NQ]) -> FlightState {
    let (sp, cp) = sin_cos(q[PHI]);
    let mut x = [0.0; NF];
    x[FX] = q[LP] * sp;
    x[FY] = q[LP] * cp;
    x[NZ + FX] = qd[LP] * sp + q[LP] * qd[PHI] * cp;
    x[NZ + FY] = qd[LP] * cp - q[LP] * qd[PHI] * sp;
    for k in 0..NQ {
        if let Some(c) = FROM_PINNED[k] {
            x[c] = q[k];
            x[NZ + c] = qd[k];
        }
    }
    x
}

/// Touchdown (a): the old stance toe re-pinned where it is. Returns the pinned `(q, q')`
/// (`l_p = l_p0`, the velocities by [`project_momentum`] from the floating point-mass velocities)
/// and the toe's position in the ground-line frame (the new origin).
pub fn touchdown_old_toe(
    model: Model,
    x: &FlightState,
    p: &WalkerParams,
) -> ([f64; NQ], [f64; NQ], V2) {
    let (z, zd) = (&x[..NZ], &x[NZ..]);
    let q = pinned_q(z, p);
    let v = mass_velocities_floating(z, zd, p);
    let om = segment_rates_floating(zd);
    let qd = project_momentum(model, &q, &v, &om, p);
    (q, qd, old_toe(z, p))
}

/// Touchdown (b): a heel strike from flight, the leg exchange of MODEL.md section 6 step 2 from
/// the floating velocities (no toe-off impulse: the old toe is airborne). Returns the new pinned
/// `(q, q')` and the new stance toe (the swing toe) in the ground-line frame.
pub fn heel_strike_from_flight(
    model: Model,
    x: &FlightState,
    p: &WalkerParams,
) -> ([f64; NQ], [f64; NQ], V2) {
    let (z, zd) = (&x[..NZ], &x[NZ..]);
    let v = mass_velocities_floating(z, zd, p);
    let om = segment_rates_floating(zd);
    let (q, qd) = exchange_legs(model, &pinned_q(z, p), &v, &om, p);
    (q, qd, skeleton_floating(z, p).swing_toe)
}

/// How flights ended, summed over the episodes of a [`FlightPhaseProcess`].
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct FlightStats {
    /// Lift-offs (flights started).
    pub liftoffs: u64,
    /// Flights ended by the old stance toe touching down (a).
    pub ended_old_toe: u64,
    /// Flights ended by a heel strike of the swing toe (b).
    pub ended_heel_strike: u64,
    /// Flights ended by a fall.
    pub ended_fall: u64,
    /// Of the (a) touchdowns: grazing lift-offs, where the old toe could not rise above the
    /// ground within the first flight step and was re-pinned at once (no flight).
    pub grazing: u64,
    /// Re-pinned touchdowns after which the stance leg still lengthens (`l_p' > 0` at
    /// `l_p = l_p0`): single support then telescopes as the pinned contract does.
    pub repinned_extending: u64,
    /// Total time in flight (s).
    pub flight_time: f64,
    /// Longest flight (s).
    pub flight_time_max: f64,
    /// Walking steps (heel strikes) counted.
    pub steps: u64,
}

impl FlightStats {
    /// Add another's counts.
    pub fn add(&mut self, o: &FlightStats) {
        self.liftoffs += o.liftoffs;
        self.ended_old_toe += o.ended_old_toe;
        self.ended_heel_strike += o.ended_heel_strike;
        self.ended_fall += o.ended_fall;
        self.grazing += o.grazing;
        self.repinned_extending += o.repinned_extending;
        self.flight_time += o.flight_time;
        self.flight_time_max = self.flight_time_max.max(o.flight_time_max);
        self.steps += o.steps;
    }
}

enum FlightEnd {
    Repinned,
    HeelStrike([f64; NXI]),
    Fall(Fall),
}

#[derive(Clone, Copy, PartialEq)]
enum Touch {
    OldToe,
    Grazing,
    Swing,
}

/// The walker with the flight phase (see the module docs). Slopes are drawn exactly as
/// [`crate::mfpt::WalkerProcess`] draws them (one [`TerrainNoise`] episode per [`Stream`], the
/// first slope at the reset, one per heel strike), and single support is
/// [`Walker::integrate`]'s arithmetic, so an episode without lift-off walks the same steps bit
/// for bit as the pinned walker.
#[derive(Debug, Clone)]
pub struct FlightPhaseProcess<'w> {
    walker: &'w Walker,
    noise: TerrainNoise,
    state: Option<WalkerState>,
    xi: [f64; NXI],
    /// Flight statistics since the last [`StepProcess::reset`].
    pub stats: FlightStats,
}

impl<'w> FlightPhaseProcess<'w> {
    /// The process of `walker` on terrain of texture `sigma` (finite, >= 0).
    pub fn new(walker: &'w Walker, sigma: f64) -> Result<Self> {
        Ok(FlightPhaseProcess {
            walker,
            noise: TerrainNoise::new(sigma)?,
            state: None,
            xi: [0.0; NXI],
            stats: FlightStats::default(),
        })
    }

    /// The full state (after `reset`; in single support between steps).
    pub fn state(&self) -> Option<&WalkerState> {
        self.state.as_ref()
    }

    fn step_from(&mut self, st: &mut WalkerState) -> Result<StepOutcome> {
        loop {
            match self
                .walker
                .integrate_stopping(st, f64::INFINITY, None, true)?
            {
                Some(Advance::PreImpact) => {
                    let rec = self.walker.complete_step(st, &mut self.noise);
                    self.xi = rec.xi;
                    self.stats.steps += 1;
                    return Ok(StepOutcome::Step(rec.xi));
                }
                Some(Advance::Fall(f)) => return Ok(StepOutcome::Fall(f)),
                Some(Advance::TimeUp) => unreachable!("infinite duration"),
                None => match self.fly(st)? {
                    FlightEnd::Repinned => continue,
                    FlightEnd::HeelStrike(xi) => {
                        self.xi = xi;
                        self.stats.steps += 1;
                        return Ok(StepOutcome::Step(xi));
                    }
                    FlightEnd::Fall(f) => return Ok(StepOutcome::Fall(f)),
                },
            }
        }
    }

    /// Integrate a flight from the lift-off state `st` to a touchdown or a fall.
    fn fly(&mut self, st: &mut WalkerState) -> Result<FlightEnd> {
        let w = self.walker;
        let p = w.params();
        let model = w.model();
        let h = p.dt / f64::from(FLIGHT_SUBSTEPS);
        let slope = st.slope;
        let t0 = st.time;
        self.stats.liftoffs += 1;
        let mut x = to_floating(&st.q, &st.qd);
        let old_h = |x: &FlightState| height_above_ground(old_toe(&x[..NZ], p), slope);
        let swing_h =
            |x: &FlightState| height_above_ground(skeleton_floating(&x[..NZ], p).swing_toe, slope);
        let mut armed = old_h(&x) > 0.0;
        let mut polls = 0u32;
        let end = loop {
            if polls % 64 == 0 && crate::cancel::requested() {
                return Err(HeadstabError::Interrupted);
            }
            polls = polls.wrapping_add(1);
            let x0 = x;
            let k1 = flight_rhs(w, &x0);
            let x1 = flight_rk4(w, &x0, &k1, h);
            if !within_envelope(&x1) {
                break FlightEnd::Fall(Fall {
                    reason: FallReason::Diverged,
                    forward: x0[FPHI] > 0.0,
                    step_time: st.step_time,
                });
            }
            let partial = |tau: f64| flight_rk4(w, &x0, &k1, tau);
            let mut event: Option<(f64, FlightState, Touch)> = None;
            let ho1 = old_h(&x1);
            if ho1 <= 0.0 {
                // bracket start: the step start once the toe has been above the ground, else a
                // point inside the first step where it is
                let start = if armed {
                    Some((0.0, old_h(&x0)))
                } else {
                    [0.5, 0.25, 0.125, 0.0625, 0.03125]
                        .iter()
                        .map(|f| (f * h, old_h(&partial(f * h))))
                        .find(|(_, g)| *g > 0.0)
                };
                event = Some(match start {
                    Some((a, ga)) => {
                        let (tau, xs) = locate_crossing(
                            |s| {
                                let xs = partial(a + s);
                                (old_h(&xs), xs)
                            },
                            ga,
                            h - a,
                            ho1,
                            x1,
                            p.heel_strike_tol,
                        );
                        (a + tau, xs, Touch::OldToe)
                    }
                    None => (0.0, x0, Touch::Grazing),
                });
            }
            let hs1 = swing_h(&x1);
            if st.toe_above && hs1 <= 0.0 && x1[FTHETA] > p.theta_c {
                let (tau, xs) = locate_crossing(
                    |s| {
                        let xs = partial(s);
                        (swing_h(&xs), xs)
                    },
                    swing_h(&x0),
                    h,
                    hs1,
                    x1,
                    p.heel_strike_tol,
                );
                let ok = xs[FTHETA] > p.theta_c && xs.iter().all(|v| v.is_finite());
                if ok && event.map_or(true, |(t, _, _)| tau < t) {
                    event = Some((tau, xs, Touch::Swing));
                }
            }
            if let Some((tau, xs, touch)) = event {
                st.time += tau;
                st.step_time += tau;
                let sk = skeleton_floating(&xs[..NZ], p);
                let q_eq = pinned_q(&xs[..NZ], p);
                if let Some(f) = check_fall_on(&sk, &q_eq, slope, st.step_time, p) {
                    break FlightEnd::Fall(f);
                }
                break match touch {
                    Touch::OldToe | Touch::Grazing => {
                        let (q, qd, toe) = touchdown_old_toe(model, &xs, p);
                        self.repin(st, q, qd, toe);
                        if touch == Touch::Grazing {
                            self.stats.grazing += 1;
                        }
                        FlightEnd::Repinned
                    }
                    Touch::Swing => {
                        st.q = q_eq;
                        st.qd = pinned_qd(&xs[NZ..]);
                        let xi = w.section(st);
                        let next = self.noise.next_slope();
                        let (q, qd, toe) = heel_strike_from_flight(model, &xs, p);
                        w.start_stance(st, q, qd, toe, next);
                        FlightEnd::HeelStrike(xi)
                    }
                };
            }
            x = x1;
            st.time += h;
            st.step_time += h;
            st.toe_above = hs1 > 0.0;
            armed |= ho1 > 0.0;
            let sk = skeleton_floating(&x[..NZ], p);
            if let Some(f) = check_fall_on(&sk, &pinned_q(&x[..NZ], p), slope, st.step_time, p) {
                break FlightEnd::Fall(f);
            }
        };
        let dt = st.time - t0;
        self.stats.flight_time += dt;
        self.stats.flight_time_max = self.stats.flight_time_max.max(dt);
        match end {
            FlightEnd::Repinned => self.stats.ended_old_toe += 1,
            FlightEnd::HeelStrike(_) => self.stats.ended_heel_strike += 1,
            FlightEnd::Fall(_) => {
                self.stats.ended_fall += 1;
                // keep the last flight configuration visible as a pinned-like state
                st.q = pinned_q(&x[..NZ], p);
                st.qd = pinned_qd(&x[NZ..]);
            }
        }
        Ok(end)
    }

    fn repin(&mut self, st: &mut WalkerState, q: [f64; NQ], qd: [f64; NQ], toe: V2) {
        let p = self.walker.params();
        st.q = q;
        st.qd = qd;
        st.stance_toe = [st.stance_toe[0] + toe[0], st.stance_toe[1] + toe[1]];
        st.toe_above = swing_toe_height(&st.q, st.slope, p) > 0.0;
        st.err_prev = 1.0;
        if qd[LP] > 0.0 {
            self.stats.repinned_extending += 1;
        }
        self.walker.update_liftoff(st);
    }
}

impl StepProcess for FlightPhaseProcess<'_> {
    fn reset(&mut self, xi: &[f64; NXI], stream: Stream) -> Result<()> {
        self.noise.restart(stream);
        let first = self.noise.slope();
        self.state = Some(self.walker.start_after_heel_strike(xi, first)?);
        self.xi = *xi;
        self.stats = FlightStats::default();
        Ok(())
    }

    fn step(&mut self) -> Result<StepOutcome> {
        let mut st = self
            .state
            .take()
            .ok_or_else(|| HeadstabError::arg("process", "step() before reset()"))?;
        let out = self.step_from(&mut st);
        self.state = Some(st);
        out
    }

    fn section(&self) -> [f64; NXI] {
        self.xi
    }

    fn steps(&self) -> u64 {
        self.state.as_ref().map_or(0, |s| s.steps)
    }

    fn noise(&self) -> Option<&TerrainNoise> {
        Some(&self.noise)
    }

    fn noise_mut(&mut self) -> Option<&mut TerrainNoise> {
        Some(&mut self.noise)
    }
}

#[cfg(test)]
mod tests;
