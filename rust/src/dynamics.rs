//! Reduced-coordinate equations of motion `M(q) q'' + h(q, q') = Q` (MODEL.md section 3).
//!
//! `M = sum_i m_i J_i^T J_i` and `h = sum_i m_i J_i^T (J_i' q' + g e_y)` are written in closed form
//! (each sine and cosine computed once per evaluation, no allocation); the test module checks them
//! against the term-by-term Jacobians of [`crate::model::mass_jacobians`], the Hessian of the
//! kinetic energy and a finite-difference Lagrangian. Model A is the 6x6 system with the alpha,
//! gamma, beta rows and columns summed (`q_B = T q_A`, `M_A = T^T M_B T`).

use crate::control::{generalized_forces, joint_torques, JointTorques, NeckDrive};
use crate::error::{HeadstabError, Result};
use crate::fastmath::sin_cos;
use crate::model::{Model, ALPHA, BETA, GAMMA, LP, NQ, PHI, THETA};
use crate::params::WalkerParams;

/// Symmetric mass matrix and bias vector at one state.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct MassBias {
    /// Mass matrix M(q) (kg, kg m, kg m^2 by entry), full symmetric storage.
    pub m: [[f64; NQ]; NQ],
    /// Bias h(q, q') = Coriolis/centrifugal + gravity terms (N, N m).
    pub h: [f64; NQ],
}

/// M(q) and h(q, q') in Model B coordinates, closed form.
#[inline]
pub fn mass_and_bias(q: &[f64; NQ], qd: &[f64; NQ], p: &WalkerParams) -> MassBias {
    let (sp, cp) = sin_cos(q[PHI]);
    let psi = q[THETA] - q[PHI];
    let (ss, cs) = sin_cos(psi);
    let (sa, ca) = sin_cos(q[ALPHA]);
    let (sg, cg) = sin_cos(q[GAMMA]);
    let (sb, cb) = sin_cos(q[BETA]);
    let lp = q[LP];
    let (ll, lt, ln, lh) = (p.l_l, p.l_t, p.l_n, p.l_h);
    let (m0, m1, m2, m3, m4) = (p.m_l, p.m_l, p.m_t, p.m_n, p.m_h);
    let mu = m1 + m2 + m3 + m4;

    // unit vectors: e(phi), its derivative, d(psi)'s derivative, e(.)' of the upper angles
    let e_phi = [sp, cp];
    let t_phi = [cp, -sp];
    let u_s = [ss, -cs];
    let t_s = [cs, ss];
    let e_a = [sa, ca];
    let t_a = [ca, -sa];
    let e_g = [sg, cg];
    let t_g = [cg, -sg];
    let e_b = [sb, cb];
    let t_b = [cb, -sb];
    let dot = |a: [f64; 2], b: [f64; 2]| a[0] * b[0] + a[1] * b[1];

    let ca_coef = 0.5 * m2 * lt + (m3 + m4) * lt;
    let cg_coef = 0.5 * m3 * ln + m4 * ln;
    let cb_coef = m4 * lh;
    let sw = m1 * ll;

    // lp t_phi . v and e_phi . v for the composite vectors C[k]
    let tp_s = dot(t_phi, t_s);
    let ep_s = dot(e_phi, t_s);
    let tp_a = dot(t_phi, t_a);
    let ep_a = dot(e_phi, t_a);
    let tp_g = dot(t_phi, t_g);
    let ep_g = dot(e_phi, t_g);
    let tp_b = dot(t_phi, t_b);
    let ep_b = dot(e_phi, t_b);
    let ta_g = dot(t_a, t_g);
    let ta_b = dot(t_a, t_b);
    let tg_b = dot(t_g, t_b);

    let mut m = [[0.0; NQ]; NQ];
    m[PHI][PHI] = m0 * (lp - ll) * (lp - ll) + mu * lp * lp - 2.0 * lp * sw * tp_s + m1 * ll * ll;
    m[PHI][LP] = -sw * ep_s;
    m[LP][LP] = m0 + mu;
    m[PHI][THETA] = lp * sw * tp_s - m1 * ll * ll;
    m[LP][THETA] = sw * ep_s;
    m[THETA][THETA] = m1 * ll * ll;
    m[PHI][ALPHA] = lp * ca_coef * tp_a;
    m[LP][ALPHA] = ca_coef * ep_a;
    m[PHI][GAMMA] = lp * cg_coef * tp_g;
    m[LP][GAMMA] = cg_coef * ep_g;
    m[PHI][BETA] = lp * cb_coef * tp_b;
    m[LP][BETA] = cb_coef * ep_b;
    m[ALPHA][ALPHA] = 0.25 * m2 * lt * lt + (m3 + m4) * lt * lt;
    m[ALPHA][GAMMA] = lt * cg_coef * ta_g;
    m[ALPHA][BETA] = lt * cb_coef * ta_b;
    m[GAMMA][GAMMA] = 0.25 * m3 * ln * ln + m4 * ln * ln;
    m[GAMMA][BETA] = ln * cb_coef * tg_b;
    m[BETA][BETA] = m4 * lh * lh;
    // optional segment inertias (angular-rate rows: see model::segment_rate_rows)
    m[PHI][PHI] += 2.0 * p.i_l;
    m[PHI][THETA] -= p.i_l;
    m[THETA][THETA] += p.i_l;
    m[ALPHA][ALPHA] += p.i_t;
    m[GAMMA][GAMMA] += p.i_n;
    m[BETA][BETA] += p.i_h;
    for i in 0..NQ {
        for j in 0..i {
            m[i][j] = m[j][i];
        }
    }

    // velocity-product accelerations J_i' q' (q'' = 0), plus gravity
    let (phid, lpd) = (qd[PHI], qd[LP]);
    let psid = qd[THETA] - phid;
    let (ad, gd, bd) = (qd[ALPHA], qd[GAMMA], qd[BETA]);
    let cor = 2.0 * lpd * phid;
    let acc_h = [
        cor * t_phi[0] - lp * phid * phid * e_phi[0],
        cor * t_phi[1] - lp * phid * phid * e_phi[1] + p.g,
    ];
    let r0 = (lp - ll) * phid * phid;
    let f0 = [
        m0 * (cor * t_phi[0] - r0 * e_phi[0]),
        m0 * (cor * t_phi[1] - r0 * e_phi[1] + p.g),
    ];
    let w_s = ll * psid * psid;
    let f1 = [
        m1 * (acc_h[0] - w_s * u_s[0]),
        m1 * (acc_h[1] - w_s * u_s[1]),
    ];
    let a2 = 0.5 * lt * ad * ad;
    let f2 = [m2 * (acc_h[0] - a2 * e_a[0]), m2 * (acc_h[1] - a2 * e_a[1])];
    let a3 = lt * ad * ad;
    let g3 = 0.5 * ln * gd * gd;
    let f3 = [
        m3 * (acc_h[0] - a3 * e_a[0] - g3 * e_g[0]),
        m3 * (acc_h[1] - a3 * e_a[1] - g3 * e_g[1]),
    ];
    let g4 = ln * gd * gd;
    let b4 = lh * bd * bd;
    let f4 = [
        m4 * (acc_h[0] - a3 * e_a[0] - g4 * e_g[0] - b4 * e_b[0]),
        m4 * (acc_h[1] - a3 * e_a[1] - g4 * e_g[1] - b4 * e_b[1]),
    ];
    let f_up = [f1[0] + f2[0] + f3[0] + f4[0], f1[1] + f2[1] + f3[1] + f4[1]];
    let f34 = [f3[0] + f4[0], f3[1] + f4[1]];
    let mut h = [0.0; NQ];
    h[PHI] = (lp - ll) * dot(t_phi, f0) + lp * dot(t_phi, f_up) - ll * dot(t_s, f1);
    h[LP] = dot(e_phi, [f0[0] + f_up[0], f0[1] + f_up[1]]);
    h[THETA] = ll * dot(t_s, f1);
    h[ALPHA] = dot(
        t_a,
        [
            0.5 * lt * f2[0] + lt * f34[0],
            0.5 * lt * f2[1] + lt * f34[1],
        ],
    );
    h[GAMMA] = dot(
        t_g,
        [0.5 * ln * f3[0] + ln * f4[0], 0.5 * ln * f3[1] + ln * f4[1]],
    );
    h[BETA] = lh * dot(t_b, f4);
    MassBias { m, h }
}

/// Reduce a Model B system to Model A's 4x4 one (alpha, gamma, beta summed into slot ALPHA).
#[inline]
pub fn reduce_to_model_a(m: &mut [[f64; NQ]; NQ], rhs: &mut [f64; NQ]) {
    for row in m.iter_mut() {
        row[ALPHA] += row[GAMMA] + row[BETA];
    }
    for c in 0..=ALPHA {
        m[ALPHA][c] += m[GAMMA][c] + m[BETA][c];
    }
    for c in 0..ALPHA {
        m[c][ALPHA] = m[ALPHA][c];
    }
    rhs[ALPHA] += rhs[GAMMA] + rhs[BETA];
}

/// Solve `M x = b` exploiting the sparsity of the walker's mass matrix: theta couples only to
/// (phi, l_p), and so does the upper-body block (alpha, gamma, beta). Eliminating theta and the
/// upper block first (closed-form 1x1 and 3x3 inverses, independent of each other) leaves a 2x2
/// Schur complement on (phi, l_p). This is an exact factorisation of the SPD system with a short
/// dependency chain (three independent divisions instead of a serial Cholesky). `upper` is 3 for
/// Model B and 1 for Model A (whose upper block is the summed alpha entry).
#[inline(always)]
fn solve_arrowhead(m: &[[f64; NQ]; NQ], b: &mut [f64; NQ], upper: usize) -> bool {
    // theta
    let mtt = m[THETA][THETA];
    if mtt.is_nan() || mtt <= 0.0 {
        return false;
    }
    let itt = 1.0 / mtt;
    let mtc = [m[THETA][PHI], m[THETA][LP]];
    // upper block inverse (symmetric)
    let mut inv = [[0.0; 3]; 3];
    if upper == 3 {
        let (a, bb, c) = (m[ALPHA][ALPHA], m[ALPHA][GAMMA], m[ALPHA][BETA]);
        let (d, e, f) = (m[GAMMA][GAMMA], m[GAMMA][BETA], m[BETA][BETA]);
        let c00 = d * f - e * e;
        let c01 = c * e - bb * f;
        let c02 = bb * e - c * d;
        let det = a * c00 + bb * c01 + c * c02;
        if det.is_nan() || det <= 0.0 {
            return false;
        }
        let r = 1.0 / det;
        inv[0][0] = c00 * r;
        inv[0][1] = c01 * r;
        inv[0][2] = c02 * r;
        inv[1][1] = (a * f - c * c) * r;
        inv[1][2] = (bb * c - a * e) * r;
        inv[2][2] = (a * d - bb * bb) * r;
        inv[1][0] = inv[0][1];
        inv[2][0] = inv[0][2];
        inv[2][1] = inv[1][2];
    } else {
        let a = m[ALPHA][ALPHA];
        if a.is_nan() || a <= 0.0 {
            return false;
        }
        inv[0][0] = 1.0 / a;
    }
    let uidx = [ALPHA, GAMMA, BETA];
    // Y = M_UU^-1 [M_UC | b_U]
    let mut y = [[0.0; 3]; 3]; // columns: phi, lp, b
    for i in 0..upper {
        for (col, src) in [(0, None), (1, None), (2, Some(()))] {
            let mut s = 0.0;
            for k in 0..upper {
                let v = match (col, src) {
                    (0, _) => m[uidx[k]][PHI],
                    (1, _) => m[uidx[k]][LP],
                    _ => b[uidx[k]],
                };
                s += inv[i][k] * v;
            }
            y[i][col] = s;
        }
    }
    // Schur complement on (phi, lp)
    let mut s00 = m[PHI][PHI] - mtc[0] * mtc[0] * itt;
    let mut s01 = m[PHI][LP] - mtc[0] * mtc[1] * itt;
    let mut s11 = m[LP][LP] - mtc[1] * mtc[1] * itt;
    let mut r0 = b[PHI] - mtc[0] * b[THETA] * itt;
    let mut r1 = b[LP] - mtc[1] * b[THETA] * itt;
    for k in 0..upper {
        let (cp, cl) = (m[uidx[k]][PHI], m[uidx[k]][LP]);
        s00 -= cp * y[k][0];
        s01 -= cp * y[k][1];
        s11 -= cl * y[k][1];
        r0 -= cp * y[k][2];
        r1 -= cl * y[k][2];
    }
    let det = s00 * s11 - s01 * s01;
    if det.is_nan() || det <= 0.0 || s00 <= 0.0 {
        return false;
    }
    let rd = 1.0 / det;
    let x_phi = (s11 * r0 - s01 * r1) * rd;
    let x_lp = (s00 * r1 - s01 * r0) * rd;
    let x_theta = (b[THETA] - mtc[0] * x_phi - mtc[1] * x_lp) * itt;
    let mut xu = [0.0; 3];
    for (i, x) in xu.iter_mut().enumerate().take(upper) {
        *x = y[i][2] - y[i][0] * x_phi - y[i][1] * x_lp;
    }
    b[PHI] = x_phi;
    b[LP] = x_lp;
    b[THETA] = x_theta;
    b[ALPHA] = xu[0];
    if upper == 3 {
        b[GAMMA] = xu[1];
        b[BETA] = xu[2];
    } else {
        b[GAMMA] = xu[0];
        b[BETA] = xu[0];
    }
    true
}

/// Solve `M x = rhs` in place for the model's mass matrix `m` (Model B layout, as returned by
/// [`mass_and_bias`]). Model A's system is the 6x6 one reduced to 4x4 ([`reduce_to_model_a`]) and
/// its solution is expanded back with `gamma = beta = alpha` entries. The one solver of the crate:
/// the dynamics, the toe-off impulse and the leg exchange all use it. Returns false when `m` is not
/// positive definite.
#[inline]
pub fn solve_mass(model: Model, m: &[[f64; NQ]; NQ], rhs: &mut [f64; NQ]) -> bool {
    match model {
        Model::B => solve_arrowhead(m, rhs, 3),
        Model::A => {
            let mut m = *m;
            reduce_to_model_a(&mut m, rhs);
            solve_arrowhead(&m, rhs, 1)
        }
    }
}

/// Solve `M q'' = Q - h` for the model (see [`solve_mass`]). `None` if M is not positive definite
/// (a degenerate configuration).
#[inline]
pub fn solve_accelerations(
    model: Model,
    mb: &MassBias,
    gen_forces: &[f64; NQ],
) -> Option<[f64; NQ]> {
    let mut rhs = [0.0; NQ];
    for i in 0..NQ {
        rhs[i] = gen_forces[i] - mb.h[i];
    }
    solve_mass(model, &mb.m, &mut rhs).then_some(rhs)
}

/// The continuous single-support dynamics of one walker.
#[derive(Debug, Clone)]
pub struct Dynamics {
    /// Which walker.
    pub model: Model,
    /// Its parameters.
    pub params: WalkerParams,
    /// Source of the neck and head torques (ignored by Model A).
    pub neck: NeckDrive,
}

impl Dynamics {
    /// New dynamics with validated parameters.
    pub fn new(model: Model, params: WalkerParams, neck: NeckDrive) -> Result<Self> {
        params.validate()?;
        Ok(Dynamics {
            model,
            params,
            neck,
        })
    }

    /// All joint torques at `(q, q')`, with the neck torques of this dynamics' neck control.
    #[inline]
    pub fn torques(&self, q: &[f64; NQ], qd: &[f64; NQ]) -> JointTorques {
        let neck = match self.model {
            Model::B => self.neck.torques(q, qd, &self.params),
            Model::A => [0.0, 0.0],
        };
        joint_torques(q, qd, neck, &self.params)
    }

    /// q'' at `(q, q')` (Model B layout; Model A's tied entries equal alpha''). `None` when the
    /// mass matrix is singular or the result non-finite.
    #[inline]
    pub fn accelerations(&self, q: &[f64; NQ], qd: &[f64; NQ]) -> Option<[f64; NQ]> {
        let t = self.torques(q, qd);
        let mb = mass_and_bias(q, qd, &self.params);
        let qdd = solve_accelerations(self.model, &mb, &generalized_forces(&t))?;
        qdd.iter().all(|v| v.is_finite()).then_some(qdd)
    }

    /// First-order form `x' = f(x)` with `x = (q, q')`. Non-finite entries signal failure.
    #[inline]
    pub fn rhs(&self, x: &[f64; 2 * NQ]) -> [f64; 2 * NQ] {
        let mut q = [0.0; NQ];
        let mut qd = [0.0; NQ];
        q.copy_from_slice(&x[..NQ]);
        qd.copy_from_slice(&x[NQ..]);
        let qdd = self.accelerations(&q, &qd).unwrap_or([f64::NAN; NQ]);
        let mut out = [0.0; 2 * NQ];
        out[..NQ].copy_from_slice(&qd);
        out[NQ..].copy_from_slice(&qdd);
        out
    }

    /// [`Dynamics::rhs`] and the mass matrix `M(q)` it factorised (Model B layout), for the
    /// linearly implicit integrator's W matrix ([`crate::wmatrix`]). The same arithmetic as
    /// `rhs`, so the first stage is bit for bit `rhs(x)`.
    #[inline]
    pub fn rhs_and_mass(&self, x: &[f64; 2 * NQ]) -> ([f64; 2 * NQ], [[f64; NQ]; NQ]) {
        let mut q = [0.0; NQ];
        let mut qd = [0.0; NQ];
        q.copy_from_slice(&x[..NQ]);
        qd.copy_from_slice(&x[NQ..]);
        let t = self.torques(&q, &qd);
        let mb = mass_and_bias(&q, &qd, &self.params);
        let qdd = solve_accelerations(self.model, &mb, &generalized_forces(&t))
            .filter(|a| a.iter().all(|v| v.is_finite()))
            .unwrap_or([f64::NAN; NQ]);
        let mut out = [0.0; 2 * NQ];
        out[..NQ].copy_from_slice(&qd);
        out[NQ..].copy_from_slice(&qdd);
        (out, mb.m)
    }

    /// Mechanical power (W): d/dt(kinetic + gravitational) = q' . Q, the power of every spring,
    /// damper and actuator (the paper's mechanical power, impulses excluded).
    pub fn mechanical_power(&self, q: &[f64; NQ], qd: &[f64; NQ]) -> f64 {
        let g = generalized_forces(&self.torques(q, qd));
        let n = NQ;
        (0..n).map(|i| g[i] * qd[i]).sum()
    }
}

/// q'' for arbitrary neck torques (N m) — the function `(q, q', neck torques) -> q''` that callers
/// verify and linearise. Model A ignores `neck`.
pub fn accelerations_with_neck(
    model: Model,
    params: &WalkerParams,
    q: &[f64; NQ],
    qd: &[f64; NQ],
    neck: Option<[f64; 2]>,
) -> Result<[f64; NQ]> {
    if q.iter().chain(qd.iter()).any(|v| !v.is_finite()) {
        return Err(HeadstabError::arg("state", "q and q' must be finite"));
    }
    let mut q = *q;
    let mut qd = *qd;
    model.tie(&mut q, &mut qd);
    let control = match neck {
        Some(t) => NeckDrive::External(t),
        None => NeckDrive::PaperPd,
    };
    let dynamics = Dynamics {
        model,
        params: params.clone(),
        neck: control,
    };
    dynamics
        .accelerations(&q, &qd)
        .ok_or_else(|| HeadstabError::arg("state", "mass matrix singular or result non-finite"))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::model::{
        kinetic_energy, mass_jacobians, masses, segment_inertias, segment_rate_rows, N_MASSES,
    };

    /// Factor and solve `A x = b` in place for a fixed size `N` (fully unrolled by the compiler):
    /// Cholesky `A = L L^T` with the reciprocal diagonal kept, then two triangular solves.
    /// Returns false when `A` is not positive definite.
    fn cholesky_solve_fixed<const N: usize>(a: &mut [[f64; N]; N], b: &mut [f64; N]) -> bool {
        let mut inv = [0.0; N];
        for j in 0..N {
            let mut d = a[j][j];
            for k in 0..j {
                d -= a[j][k] * a[j][k];
            }
            if d.is_nan() || d <= 0.0 {
                return false;
            }
            let r = 1.0 / d.sqrt();
            inv[j] = r;
            for i in (j + 1)..N {
                let mut s = a[i][j];
                for k in 0..j {
                    s -= a[i][k] * a[j][k];
                }
                a[i][j] = s * r;
            }
        }
        for i in 0..N {
            let mut s = b[i];
            for k in 0..i {
                s -= a[i][k] * b[k];
            }
            b[i] = s * inv[i];
        }
        for i in (0..N).rev() {
            let mut s = b[i];
            for k in (i + 1)..N {
                s -= a[k][i] * b[k];
            }
            b[i] = s * inv[i];
        }
        true
    }

    /// Dense reference solve: full Cholesky of the (reduced) mass matrix.
    fn solve_dense(model: Model, mb: &MassBias, gen_forces: &[f64; NQ]) -> Option<[f64; NQ]> {
        let mut rhs = [0.0; NQ];
        for i in 0..NQ {
            rhs[i] = gen_forces[i] - mb.h[i];
        }
        let mut m = mb.m;
        if model == Model::B {
            return cholesky_solve_fixed::<NQ>(&mut m, &mut rhs).then_some(rhs);
        }
        reduce_to_model_a(&mut m, &mut rhs);
        let mut m4 = [[0.0; 4]; 4];
        for i in 0..4 {
            for j in 0..=i {
                m4[i][j] = m[i][j];
            }
        }
        let mut r4 = [rhs[0], rhs[1], rhs[2], rhs[3]];
        cholesky_solve_fixed::<4>(&mut m4, &mut r4)
            .then_some([r4[0], r4[1], r4[2], r4[3], r4[3], r4[3]])
    }

    fn sample() -> ([f64; NQ], [f64; NQ]) {
        (
            [0.21, 0.985, 0.48, -0.03, -0.02, 0.01],
            [-1.3, 0.02, 1.1, -0.28, -0.07, -0.013],
        )
    }

    fn params_with_inertia() -> WalkerParams {
        WalkerParams {
            i_h: 0.02,
            i_n: 0.003,
            i_t: 2.1,
            i_l: 0.9,
            ..WalkerParams::default()
        }
    }

    fn reference_mass_matrix(q: &[f64; NQ], p: &WalkerParams) -> [[f64; NQ]; NQ] {
        let j = mass_jacobians(q, p);
        let m = masses(p);
        let w = segment_rate_rows();
        let inertia = segment_inertias(p);
        let mut out = [[0.0; NQ]; NQ];
        for i in 0..N_MASSES {
            for a in 0..NQ {
                for b in 0..NQ {
                    out[a][b] += m[i] * (j[i][a][0] * j[i][b][0] + j[i][a][1] * j[i][b][1]);
                    out[a][b] += inertia[i] * w[i][a] * w[i][b];
                }
            }
        }
        out
    }

    #[test]
    fn mass_matrix_matches_jacobians_and_is_spd() {
        for p in [WalkerParams::default(), params_with_inertia()] {
            let (q, qd) = sample();
            let mb = mass_and_bias(&q, &qd, &p);
            let r = reference_mass_matrix(&q, &p);
            for a in 0..NQ {
                for b in 0..NQ {
                    assert!((mb.m[a][b] - r[a][b]).abs() < 1e-12, "M[{a}][{b}]");
                    assert_eq!(mb.m[a][b], mb.m[b][a]);
                }
            }
            let mut l = mb.m;
            let mut x = [1.0; NQ];
            assert!(
                cholesky_solve_fixed::<NQ>(&mut l, &mut x),
                "not positive definite"
            );
        }
    }

    #[test]
    fn mass_matrix_is_hessian_of_kinetic_energy() {
        let p = params_with_inertia();
        let (q, qd) = sample();
        let mb = mass_and_bias(&q, &qd, &p);
        let h = 1e-3; // KE is exactly quadratic in q': central differences are exact up to rounding
        for a in 0..NQ {
            for b in 0..NQ {
                let ke = |da: f64, db: f64| {
                    let mut v = qd;
                    v[a] += da;
                    v[b] += db;
                    kinetic_energy(&q, &v, &p)
                };
                let fd = (ke(h, h) - ke(h, -h) - ke(-h, h) + ke(-h, -h)) / (4.0 * h * h);
                assert!(
                    (fd - mb.m[a][b]).abs() < 1e-6,
                    "d2T/dqd{a}dqd{b}: {fd} vs {}",
                    mb.m[a][b]
                );
            }
        }
    }

    // Lagrange's equations along the computed motion are checked in rust/tests/torques.rs
    // against generalized forces from virtual work on the skeleton (not `generalized_forces`),
    // next to a per-joint check of each torque's sign and moment arm.

    #[test]
    fn structured_solve_equals_dense_cholesky() {
        let p = params_with_inertia();
        let (q, qd) = sample();
        let mb = mass_and_bias(&q, &qd, &p);
        let f = [3.0, -700.0, 2.0, -15.0, 1.5, -0.7];
        for model in [Model::A, Model::B] {
            let a = solve_accelerations(model, &mb, &f).unwrap();
            let b = solve_dense(model, &mb, &f).unwrap();
            for i in 0..NQ {
                assert!(
                    (a[i] - b[i]).abs() < 1e-10 * (1.0 + b[i].abs()),
                    "{model:?} {i}"
                );
            }
        }
    }

    #[test]
    fn model_a_ignores_neck_torques() {
        let p = WalkerParams::default();
        let (q, qd) = sample();
        let a = accelerations_with_neck(Model::A, &p, &q, &qd, Some([10.0, -20.0])).unwrap();
        let b = accelerations_with_neck(Model::A, &p, &q, &qd, Some([0.0, 0.0])).unwrap();
        for i in 0..NQ {
            assert!((a[i] - b[i]).abs() < 1e-10);
        }
        assert!(accelerations_with_neck(Model::B, &p, &[f64::NAN; NQ], &qd, None).is_err());
    }
}
