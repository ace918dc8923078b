//! Kinematics of the walker computed from the skeleton's point *positions* only: velocities by
//! finite differences of `model::skeleton` along the motion, body angles from the directions
//! between points, momenta and generalized impulses from those. Nothing here uses the crate's
//! Jacobians (`model::mass_jacobians`, `mass_velocities`, `segment_rate_rows`), its mass matrix or
//! its generalized-force code, so the tests built on it check those against an independent
//! computation.
#![allow(dead_code)]

use headstab::model::{skeleton, NQ};
use headstab::WalkerParams;

/// A 2-vector (x forward, y up).
pub type V2 = [f64; 2];

/// Number of tracked points: hip, swing toe, neck base, head base, then the five point masses.
pub const NP: usize = 9;
/// Index of the hip among the tracked points.
pub const HIP: usize = 0;
/// Swing toe.
pub const SWING_TOE: usize = 1;
/// Neck base (top of the torso).
pub const NECK_BASE: usize = 2;
/// Head base (top of the neck).
pub const HEAD_BASE: usize = 3;
/// First point mass (stance leg); then swing leg, torso, neck, head.
pub const MASS0: usize = 4;

/// The five point masses' values (kg) straight from the parameters: stance leg, swing leg,
/// torso, neck, head.
pub fn point_masses(p: &WalkerParams) -> [f64; 5] {
    [p.m_l, p.m_l, p.m_t, p.m_n, p.m_h]
}

/// The five bodies' rotational inertias (kg m^2), same order.
pub fn body_inertias(p: &WalkerParams) -> [f64; 5] {
    [p.i_l, p.i_l, p.i_t, p.i_n, p.i_h]
}

/// Tracked point positions (stance-toe frame, the toe at the origin).
pub fn points(q: &[f64; NQ], p: &WalkerParams) -> [V2; NP] {
    let s = skeleton(q, p);
    [
        s.hip,
        s.swing_toe,
        s.neck_base,
        s.head_base,
        s.masses[0],
        s.masses[1],
        s.masses[2],
        s.masses[3],
        s.masses[4],
    ]
}

/// The five bodies as (proximal, distal) point pairs' direction vectors: stance leg toe -> hip,
/// swing leg hip -> swing toe, torso hip -> neck base, neck neck base -> head base, head head
/// base -> head mass.
pub fn body_directions(r: &[V2; NP]) -> [V2; 5] {
    let d = |a: V2, b: V2| [b[0] - a[0], b[1] - a[1]];
    [
        r[HIP],
        d(r[HIP], r[SWING_TOE]),
        d(r[HIP], r[NECK_BASE]),
        d(r[NECK_BASE], r[HEAD_BASE]),
        d(r[HEAD_BASE], r[MASS0 + 4]),
    ]
}

/// Velocities of the tracked points for the motion `q + t q'` at t = 0: 5-point central
/// differences of the positions (truncation ~ h^4, h = 1e-3 / max(1, |q'|)).
pub fn point_velocities(q: &[f64; NQ], qd: &[f64; NQ], p: &WalkerParams) -> [V2; NP] {
    let scale = qd.iter().fold(1.0f64, |m, v| m.max(v.abs()));
    let h = 1e-3 / scale;
    let at = |t: f64| {
        let mut qq = *q;
        for i in 0..NQ {
            qq[i] += t * qd[i];
        }
        points(&qq, p)
    };
    let (p2, p1, m1, m2) = (at(2.0 * h), at(h), at(-h), at(-2.0 * h));
    let mut v = [[0.0; 2]; NP];
    for i in 0..NP {
        for c in 0..2 {
            v[i][c] = (-p2[i][c] + 8.0 * p1[i][c] - 8.0 * m1[i][c] + m2[i][c]) / (12.0 * h);
        }
    }
    v
}

/// Absolute angle (rad, clockwise from the vertical, the `e(u) = (sin u, cos u)` convention) of a
/// direction vector.
pub fn angle_of(d: V2) -> f64 {
    d[0].atan2(d[1])
}

/// Rate (rad/s, clockwise positive) of the angle of direction `d` moving with `dd`.
pub fn angle_rate(d: V2, dd: V2) -> f64 {
    (d[1] * dd[0] - d[0] * dd[1]) / (d[0] * d[0] + d[1] * d[1])
}

/// Absolute angular rates (rad/s, clockwise positive) of the five bodies, from the directions
/// between the points and their finite-difference velocities.
pub fn body_rates(q: &[f64; NQ], qd: &[f64; NQ], p: &WalkerParams) -> [f64; 5] {
    let r = points(q, p);
    let v = point_velocities(q, qd, p);
    let d = body_directions(&r);
    // the directions are differences of points: their rates are differences of velocities
    let dv = body_directions(&v);
    let mut out = [0.0; 5];
    for b in 0..5 {
        out[b] = angle_rate(d[b], dv[b]);
    }
    out
}

/// Jacobian of the tracked points with respect to q (column k = velocities for q' = e_k).
pub fn point_jacobian(q: &[f64; NQ], p: &WalkerParams) -> [[V2; NP]; NQ] {
    let mut j = [[[0.0; 2]; NP]; NQ];
    for (k, col) in j.iter_mut().enumerate() {
        let mut e = [0.0; NQ];
        e[k] = 1.0;
        *col = point_velocities(q, &e, p);
    }
    j
}

/// Jacobian of the body angles with respect to q (column k = body rates for q' = e_k).
pub fn body_rate_jacobian(q: &[f64; NQ], p: &WalkerParams) -> [[f64; 5]; NQ] {
    let mut j = [[0.0; 5]; NQ];
    for (k, col) in j.iter_mut().enumerate() {
        let mut e = [0.0; NQ];
        e[k] = 1.0;
        *col = body_rates(q, &e, p);
    }
    j
}

/// Linear momentum (kg m/s) of the point masses from their velocities.
pub fn linear_momentum(v: &[V2; NP], p: &WalkerParams) -> V2 {
    let m = point_masses(p);
    let mut out = [0.0; 2];
    for i in 0..5 {
        out[0] += m[i] * v[MASS0 + i][0];
        out[1] += m[i] * v[MASS0 + i][1];
    }
    out
}

/// Angular momentum (kg m^2/s, clockwise positive) about point `o` of the point masses at `r`
/// moving with `v`, plus the bodies' spin `sum I_b omega_b`.
pub fn angular_momentum(
    r: &[V2; NP],
    v: &[V2; NP],
    omega: &[f64; 5],
    o: V2,
    p: &WalkerParams,
) -> f64 {
    let m = point_masses(p);
    let inertia = body_inertias(p);
    let mut l = 0.0;
    for i in 0..5 {
        let x = [r[MASS0 + i][0] - o[0], r[MASS0 + i][1] - o[1]];
        let u = v[MASS0 + i];
        l -= m[i] * (x[0] * u[1] - x[1] * u[0]);
        l += inertia[i] * omega[i];
    }
    l
}

/// Kinetic energy (J) of point masses and body spins.
pub fn kinetic_energy(v: &[V2; NP], omega: &[f64; 5], p: &WalkerParams) -> f64 {
    let m = point_masses(p);
    let inertia = body_inertias(p);
    (0..5)
        .map(|i| {
            let u = v[MASS0 + i];
            0.5 * m[i] * (u[0] * u[0] + u[1] * u[1]) + 0.5 * inertia[i] * omega[i] * omega[i]
        })
        .sum()
}

/// Generalized impulse (N s, N m s) in the coordinates at `q` of the velocity jumps `dv` of the
/// point masses and `domega` of the bodies: `sum_i m_i (dr_i/dq)^T dv_i + sum_b I_b
/// (domega_b/dq')^T domega_b`, with both Jacobians from finite differences of positions. This
/// is `M(q) dq'` when the jump is one of q' at `q`, computed without the mass-matrix code.
pub fn generalized_impulse(
    q: &[f64; NQ],
    dv: &[V2; NP],
    domega: &[f64; 5],
    p: &WalkerParams,
) -> [f64; NQ] {
    let j = point_jacobian(q, p);
    let w = body_rate_jacobian(q, p);
    let m = point_masses(p);
    let inertia = body_inertias(p);
    let mut out = [0.0; NQ];
    for k in 0..NQ {
        for i in 0..5 {
            out[k] += m[i]
                * (j[k][MASS0 + i][0] * dv[MASS0 + i][0] + j[k][MASS0 + i][1] * dv[MASS0 + i][1]);
            out[k] += inertia[i] * w[k][i] * domega[i];
        }
    }
    out
}

/// Unit vector of `d`.
pub fn unit(d: V2) -> V2 {
    let n = (d[0] * d[0] + d[1] * d[1]).sqrt();
    [d[0] / n, d[1] / n]
}

/// Dot product.
pub fn dot(a: V2, b: V2) -> f64 {
    a[0] * b[0] + a[1] * b[1]
}

/// Height of `r` above the line through the origin of slope `s` (uphill > 0), written out from
/// MODEL.md section 4 (`n = (-sin s, cos s)`).
pub fn height(r: V2, s: f64) -> f64 {
    -s.sin() * r[0] + s.cos() * r[1]
}
