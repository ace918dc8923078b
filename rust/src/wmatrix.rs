//! The W matrix of the linearly implicit (Rosenbrock-W) integrator, from the PD structure of the
//! generalized forces and the arrowhead structure of the mass matrix.
//!
//! The stiff mode of Model B is the light neck-head chain's PD damping (eigenvalue near
//! -1.7e3 1/s). Every joint torque is a constant-gain linear law, so the generalized forces are
//! `Q = Q0 - K q - D q'` with constant `K`, `D` (N/m, N m/rad; N s/m, N m s/rad by entry) while the
//! toe spring pushes: [`LinearForces`]. The Jacobian of `x' = f(x)`, `x = (q, q')`, is then
//! approximated by
//!
//! `J = [[0, I], [-M^-1 K, -M^-1 D]]`
//!
//! with `M = M(q)` at the start of the step (the velocity-dependent bias and the configuration
//! dependence of `M^-1 (Q - h)` are left out: a W-method keeps its order for any `J`). Solving
//! `(c I - J) u = r`, `c = 1 / (h gamma)`, reduces to one 6x6 system for the velocity part,
//!
//! `(c M + D + K / c) u_v = M r_v - K r_q / c`,   `u_q = (r_q + u_v) / c`,
//!
//! whose matrix has the sparsity of `M` (theta couples only to (phi, l_p), and so does the upper
//! body block (alpha, gamma, beta); the trunk law's reaction on phi sits in the (phi, alpha)
//! entry, already non-zero in `M`). [`WFactor`] factors it once per step with
//! [`crate::arrowhead`] (theta and the upper block eliminated first, a 2x2 Schur complement on
//! (phi, l_p) left; Model A's upper block summed); each stage then costs a product with the
//! sparse `M` and `K` and an arrowhead solve, about 80 multiplications.

use crate::arrowhead::{Arrow, ArrowFactor, Blocks, Mat6};
use crate::control::{NeckDrive, NeckLaw};
use crate::integrate::{State, NX};
use crate::model::{Model, ALPHA, BETA, GAMMA, LP, NQ, PHI, THETA};
use crate::params::WalkerParams;

/// Upper-body indices in the neck law's state order (alpha, gamma, beta).
const UPPER: [usize; 3] = [ALPHA, GAMMA, BETA];

/// Stiffness `K = -dQ/dq` and damping `D = -dQ/dq'` of the generalized forces at one state,
/// stored by their non-zero entries: (l_p, l_p) the toe, (theta, theta) the hip, (phi, alpha) the
/// trunk law's reaction, and the upper-body block (alpha, gamma, beta) squared (trunk, neck and
/// head laws).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct LinearForces {
    /// Toe (N/m, N s/m); zero while the spring does not push.
    pub toe: [f64; 2],
    /// Hip (N m/rad, N m s/rad).
    pub hip: [f64; 2],
    /// Entry (phi, alpha) of `K` and `D`.
    pub phi_alpha: [f64; 2],
    /// Upper block of `K` (rows and columns alpha, gamma, beta).
    pub k_uu: [[f64; 3]; 3],
    /// Upper block of `D`.
    pub d_uu: [[f64; 3]; 3],
}

impl LinearForces {
    /// The linear part of the generalized forces of MODEL.md section 3 at `(q, q')`: toe spring
    /// (only while it pushes, as the force law), hip, trunk, and the neck and head gains of
    /// `neck` (Model B only; Model A's neck torques are internal).
    ///
    /// The neck gains: the law's for [`NeckDrive::PaperPd`] and `Law`; for `SetPoint` the law's
    /// times its gain scales, and zero for a joint whose torque is saturated at `(q, q')` (the
    /// clamp makes it locally constant); none for constant `External` torques; forward
    /// differences of the closure on the upper-body angles and rates for `Feedback`.
    pub fn new(
        model: Model,
        neck: &NeckDrive,
        q: &[f64; NQ],
        qd: &[f64; NQ],
        p: &WalkerParams,
    ) -> Self {
        Self::with_gains(model, neck_gains(model, neck, q, qd, p), p)
            .toe_pushing(Self::toe_pushes(q, qd, p), p)
    }

    /// The forces with the neck gains `d(tau_n, tau_h)/d(alpha, gamma, beta, alpha', gamma',
    /// beta')` given and the toe spring pushing.
    pub fn with_gains(model: Model, gains: [[f64; 6]; 2], p: &WalkerParams) -> Self {
        let mut k_uu = [[0.0; 3]; 3];
        let mut d_uu = [[0.0; 3]; 3];
        // tau_t = -K_t,p alpha - K_t,d alpha': Q_alpha += tau_t, Q_phi -= tau_t
        k_uu[0][0] = p.k_t_p;
        d_uu[0][0] = p.k_t_d;
        if model == Model::B {
            // tau_n: Q_gamma += tau_n, Q_alpha -= tau_n; tau_h: Q_beta += tau_h, Q_gamma -= tau_h
            for j in 0..3 {
                let (gn, gh) = (gains[0][j], gains[1][j]);
                let (rn, rh) = (gains[0][3 + j], gains[1][3 + j]);
                k_uu[0][j] += gn;
                k_uu[1][j] -= gn - gh;
                k_uu[2][j] -= gh;
                d_uu[0][j] += rn;
                d_uu[1][j] -= rn - rh;
                d_uu[2][j] -= rh;
            }
        }
        LinearForces {
            toe: [p.k_toe_p, p.k_toe_d],
            hip: [p.k_hip_p, p.k_hip_d],
            phi_alpha: [-p.k_t_p, -p.k_t_d],
            k_uu,
            d_uu,
        }
    }

    /// The same forces with the toe spring pushing (`true`) or slack (`false`, no toe terms).
    pub fn toe_pushing(mut self, pushing: bool, p: &WalkerParams) -> Self {
        self.toe = if pushing {
            [p.k_toe_p, p.k_toe_d]
        } else {
            [0.0, 0.0]
        };
        self
    }

    /// The linear forces for `neck` when they do not depend on the state, with the toe pushing:
    /// every drive of Model A (its neck torques are internal), and of Model B the paper's PD, a
    /// law, external torques and an unsaturable set-point (infinite limits). `None` for a
    /// `Feedback` law (its gains are differenced at each state) and a set-point with a finite
    /// limit (a saturated joint has no gain), which [`LinearForces::new`] evaluates per step.
    pub fn constant(model: Model, neck: &NeckDrive, p: &WalkerParams) -> Option<Self> {
        let state_dependent = match neck {
            NeckDrive::Feedback(_) => true,
            NeckDrive::SetPoint(_, s) => s.limit.iter().any(|l| l.is_finite()),
            _ => false,
        };
        if model == Model::B && state_dependent {
            return None;
        }
        let z = [0.0; NQ];
        Some(Self::with_gains(
            model,
            neck_gains(model, neck, &z, &z, p),
            p,
        ))
    }

    /// Whether the toe spring pushes at `(q, q')` (its law's unclamped force is >= 0).
    #[inline]
    pub fn toe_pushes(q: &[f64; NQ], qd: &[f64; NQ], p: &WalkerParams) -> bool {
        !p.toe_unilateral || -p.k_toe_p * (q[LP] - p.l_p0) - p.k_toe_d * qd[LP] >= 0.0
    }

    /// `K` and `D` as dense 6x6 matrices (Model B order).
    pub fn dense(&self) -> (Mat6, Mat6) {
        let mut k = [[0.0; NQ]; NQ];
        let mut d = [[0.0; NQ]; NQ];
        k[LP][LP] = self.toe[0];
        d[LP][LP] = self.toe[1];
        k[THETA][THETA] = self.hip[0];
        d[THETA][THETA] = self.hip[1];
        k[PHI][ALPHA] = self.phi_alpha[0];
        d[PHI][ALPHA] = self.phi_alpha[1];
        for i in 0..3 {
            for j in 0..3 {
                k[UPPER[i]][UPPER[j]] = self.k_uu[i][j];
                d[UPPER[i]][UPPER[j]] = self.d_uu[i][j];
            }
        }
        (k, d)
    }
}

/// Whether a set-point law of Model B has a joint at its torque limit at `(q, q')` (the clamp
/// makes that joint's torque locally constant, its gains vanish from the Jacobian, and the light
/// neck moves as a free link on that side). `false` for every other drive and for Model A.
#[inline]
pub fn neck_saturated(model: Model, neck: &NeckDrive, q: &[f64; NQ], qd: &[f64; NQ]) -> bool {
    if model == Model::A {
        return false;
    }
    match neck {
        NeckDrive::SetPoint(l, s) if s.limit.iter().any(|v| v.is_finite()) => {
            let t = l.torques(q, qd, s.reference);
            (0..2).any(|i| (s.gain_scale[i] * t[i] + s.offset[i]).abs() >= s.limit[i])
        }
        _ => false,
    }
}

/// `d(tau_n, tau_h) / d(alpha, gamma, beta, alpha', gamma', beta')` of a neck drive at `(q, q')`
/// (zero for Model A, whose neck torques are internal).
fn neck_gains(
    model: Model,
    neck: &NeckDrive,
    q: &[f64; NQ],
    qd: &[f64; NQ],
    p: &WalkerParams,
) -> [[f64; 6]; 2] {
    if model == Model::A {
        return [[0.0; 6]; 2];
    }
    let of_law = |l: &NeckLaw, s: [f64; 2]| {
        let mut g = [[0.0; 6]; 2];
        for j in 0..6 {
            g[0][j] = -s[0] * l.neck[j];
            g[1][j] = -s[1] * l.head[j];
        }
        g
    };
    match neck {
        NeckDrive::PaperPd => of_law(&NeckLaw::paper(p), [1.0, 1.0]),
        NeckDrive::Law(l) => of_law(l, [1.0, 1.0]),
        NeckDrive::SetPoint(l, s) => {
            // tau_i = clamp(s_i law_i + offset_i, +-limit_i): a clamped joint is locally constant
            let t = l.torques(q, qd, s.reference);
            let mut scale = s.gain_scale;
            for i in 0..2 {
                if (s.gain_scale[i] * t[i] + s.offset[i]).abs() >= s.limit[i] {
                    scale[i] = 0.0;
                }
            }
            of_law(l, scale)
        }
        NeckDrive::External(_) => [[0.0; 6]; 2],
        NeckDrive::Feedback(f) => {
            let t0 = f(q, qd);
            let mut g = [[0.0; 6]; 2];
            for j in 0..6 {
                let (mut qq, mut vv) = (*q, *qd);
                let slot = if j < 3 {
                    &mut qq[UPPER[j]]
                } else {
                    &mut vv[UPPER[j - 3]]
                };
                let step = 1e-7 * slot.abs().max(1.0);
                *slot += step;
                let t = f(&qq, &vv);
                g[0][j] = (t[0] - t0[0]) / step;
                g[1][j] = (t[1] - t0[1]) / step;
            }
            if g.iter().flatten().all(|v| v.is_finite()) {
                g
            } else {
                [[0.0; 6]; 2]
            }
        }
    }
}

/// The factorised W matrix of one step (module docs): solves `(c I - J) u = r`.
#[derive(Debug, Clone, Copy)]
pub struct WFactor<'m> {
    c: f64,
    /// `M(q0)`.
    m: &'m Mat6,
    /// The non-zero entries of `K / c`: (l_p, l_p), (theta, theta), (phi, alpha), and the upper
    /// block (alpha, gamma, beta) squared.
    k_lp: f64,
    k_th: f64,
    k_pa: f64,
    k_uu: [[f64; 3]; 3],
    arrow: ArrowFactor,
}

impl<'m> WFactor<'m> {
    /// Factor `S = c M + D + K / c` for the model (`m` the mass matrix at the step start, Model B
    /// layout as returned by [`crate::dynamics::mass_and_bias`]). `None` when a pivot is singular
    /// or not finite.
    #[inline]
    pub fn new(model: Model, m: &'m Mat6, lin: &LinearForces, c: f64) -> Option<Self> {
        let ic = 1.0 / c;
        let mut k_uu = [[0.0; 3]; 3];
        let mut s_uu = [[0.0; 3]; 3];
        for i in 0..3 {
            for j in 0..3 {
                k_uu[i][j] = ic * lin.k_uu[i][j];
                s_uu[i][j] = c * m[UPPER[i]][UPPER[j]] + lin.d_uu[i][j] + k_uu[i][j];
            }
        }
        let k_lp = ic * lin.toe[0];
        let k_th = ic * lin.hip[0];
        let k_pa = ic * lin.phi_alpha[0];
        let hh = [
            [c * m[PHI][PHI], c * m[PHI][LP]],
            [c * m[LP][PHI], c * m[LP][LP] + lin.toe[1] + k_lp],
        ];
        let ht = [c * m[PHI][THETA], c * m[LP][THETA]];
        let th = [c * m[THETA][PHI], c * m[THETA][LP]];
        let tt = c * m[THETA][THETA] + lin.hip[1] + k_th;
        let mut hu = [[0.0; 3]; 2];
        let mut uh = [[0.0; 2]; 3];
        for i in 0..3 {
            hu[0][i] = c * m[PHI][UPPER[i]];
            hu[1][i] = c * m[LP][UPPER[i]];
            uh[i] = [c * m[UPPER[i]][PHI], c * m[UPPER[i]][LP]];
        }
        hu[0][0] += lin.phi_alpha[1] + k_pa;
        let arrow = match model {
            Model::B => ArrowFactor::B(Arrow::<3>::new(&Blocks {
                hh,
                ht,
                th,
                tt,
                hu,
                uh,
                uu: s_uu,
            })?),
            Model::A => {
                let sum3 = |v: [f64; 3]| v[0] + v[1] + v[2];
                let uu: f64 = s_uu.iter().map(|r| sum3(*r)).sum();
                ArrowFactor::A(Arrow::<1>::new(&Blocks {
                    hh,
                    ht,
                    th,
                    tt,
                    hu: [[sum3(hu[0])], [sum3(hu[1])]],
                    uh: [[
                        uh[0][0] + uh[1][0] + uh[2][0],
                        uh[0][1] + uh[1][1] + uh[2][1],
                    ]],
                    uu: [[uu]],
                })?)
            }
        };
        Some(WFactor {
            c,
            m,
            k_lp,
            k_th,
            k_pa,
            k_uu,
            arrow,
        })
    }

    /// `u` with `(c I - J) u = r` (module docs).
    #[inline]
    pub fn solve(&self, r: &State) -> State {
        let m = self.m;
        let v = [r[NQ], r[NQ + 1], r[NQ + 2], r[NQ + 3], r[NQ + 4], r[NQ + 5]];
        // b = M r_v - (K / c) r_q, with M's zeros (theta, upper) skipped
        let row = |i: usize| {
            m[i][0] * v[0]
                + m[i][1] * v[1]
                + m[i][2] * v[2]
                + m[i][3] * v[3]
                + m[i][4] * v[4]
                + m[i][5] * v[5]
        };
        let mut b = [0.0; NQ];
        b[PHI] = row(PHI) - self.k_pa * r[ALPHA];
        b[LP] = row(LP) - self.k_lp * r[LP];
        b[THETA] = m[THETA][PHI] * v[PHI] + m[THETA][LP] * v[LP] + m[THETA][THETA] * v[THETA]
            - self.k_th * r[THETA];
        for a in 0..3 {
            let i = UPPER[a];
            b[i] = m[i][PHI] * v[PHI]
                + m[i][LP] * v[LP]
                + m[i][ALPHA] * v[ALPHA]
                + m[i][GAMMA] * v[GAMMA]
                + m[i][BETA] * v[BETA]
                - self.k_uu[a][0] * r[ALPHA]
                - self.k_uu[a][1] * r[GAMMA]
                - self.k_uu[a][2] * r[BETA];
        }
        self.arrow.solve6(&mut b);
        let ic = 1.0 / self.c;
        let mut u = [0.0; NX];
        for i in 0..NQ {
            u[i] = (r[i] + b[i]) * ic;
            u[NQ + i] = b[i];
        }
        u
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::control::{generalized_forces, SetPoint};
    use crate::dynamics::{mass_and_bias, Dynamics};

    fn sample() -> ([f64; NQ], [f64; NQ]) {
        (
            [0.21, 0.985, 0.48, -0.03, -0.02, 0.01],
            [-1.3, -0.02, 1.1, -0.28, -0.07, -0.013],
        )
    }

    /// K and D are the derivatives of the generalized forces: central differences of Q agree.
    #[test]
    fn linear_forces_are_derivatives_of_the_generalized_forces() {
        let p = WalkerParams::default();
        let (q, qd) = sample();
        let law = NeckLaw {
            neck: [3.0, 50.0, -2.0, 0.5, 0.6, 0.1],
            head: [1.0, -4.0, 150.0, 0.2, 0.3, 1.0],
            bias: [0.3, -0.1],
        };
        let controls = [
            NeckDrive::PaperPd,
            NeckDrive::Law(law),
            NeckDrive::SetPoint(
                law,
                SetPoint {
                    reference: [0.1, -0.2],
                    gain_scale: [2.0, 0.5],
                    ..SetPoint::NONE
                },
            ),
            // the env's set-point and residual actions (finite limits, not reached here)
            NeckDrive::SetPoint(
                law,
                SetPoint {
                    reference: [0.1, -0.2],
                    gain_scale: [2.0, 0.5],
                    offset: [0.0, 0.0],
                    limit: [50.0, 50.0],
                },
            ),
            NeckDrive::SetPoint(
                law,
                SetPoint {
                    offset: [1.0, -2.0],
                    limit: [50.0, 50.0],
                    ..SetPoint::NONE
                },
            ),
            // saturated: the neck torque (about 14 N m here) at a 5 N m limit, then the head
            // torque (about -16 N m) at 10 N m; a clamped joint contributes no gain
            NeckDrive::SetPoint(
                law,
                SetPoint {
                    reference: [0.1, -0.2],
                    gain_scale: [2.0, 0.5],
                    offset: [0.0, 0.0],
                    limit: [5.0, 100.0],
                },
            ),
            NeckDrive::SetPoint(
                law,
                SetPoint {
                    reference: [0.1, -0.2],
                    gain_scale: [2.0, 0.5],
                    offset: [0.0, 0.0],
                    limit: [100.0, 10.0],
                },
            ),
            NeckDrive::External([1.0, -2.0]),
            NeckDrive::Feedback(std::sync::Arc::new(|q: &[f64; NQ], qd: &[f64; NQ]| {
                [
                    -80.0 * q[GAMMA] - 2.0 * qd[GAMMA] * qd[GAMMA],
                    -9.0 * qd[BETA] * q[ALPHA],
                ]
            })),
        ];
        for neck in controls {
            let dyn_ = Dynamics::new(Model::B, p.clone(), neck.clone()).unwrap();
            let lin = LinearForces::new(Model::B, &neck, &q, &qd, &p);
            let (lin_k, lin_d) = lin.dense();
            let qf = |q: &[f64; NQ], qd: &[f64; NQ]| generalized_forces(&dyn_.torques(q, qd));
            let h = 1e-6;
            for j in 0..NQ {
                for (is_rate, mat) in [(false, &lin_k), (true, &lin_d)] {
                    let (mut qp, mut qm, mut vp, mut vm) = (q, q, qd, qd);
                    if is_rate {
                        vp[j] += h;
                        vm[j] -= h;
                    } else {
                        qp[j] += h;
                        qm[j] -= h;
                    }
                    let (a, b) = (qf(&qp, &vp), qf(&qm, &vm));
                    for i in 0..NQ {
                        let fd = -(a[i] - b[i]) / (2.0 * h);
                        assert!(
                            (fd - mat[i][j]).abs() < 1e-4 * (1.0 + fd.abs()),
                            "{neck:?} rate={is_rate} [{i}][{j}]: fd {fd} vs {}",
                            mat[i][j]
                        );
                    }
                }
            }
        }
    }

    /// The structured solve inverts `c I - J` with `J` built densely from M, K and D.
    #[test]
    fn factor_solves_the_dense_w_system() {
        let p = WalkerParams {
            i_t: 1.2,
            i_l: 0.7,
            ..WalkerParams::default()
        };
        let (q0, qd0) = sample();
        for model in [Model::B, Model::A] {
            let (mut q, mut qd) = (q0, qd0);
            model.tie(&mut q, &mut qd);
            let m = mass_and_bias(&q, &qd, &p).m;
            let lin = LinearForces::new(model, &NeckDrive::PaperPd, &q, &qd, &p);
            let c = 1.0 / (2e-3 * crate::integrate::ROSW_GAMMA);
            let w = WFactor::new(model, &m, &lin, c).unwrap();
            let mut r = [0.0; NX];
            for (i, v) in r.iter_mut().enumerate() {
                *v = (i as f64 * 0.37).sin() * (1.0 + i as f64);
            }
            if model == Model::A {
                r[GAMMA] = r[ALPHA];
                r[BETA] = r[ALPHA];
                r[NQ + GAMMA] = r[NQ + ALPHA];
                r[NQ + BETA] = r[NQ + ALPHA];
            }
            let u = w.solve(&r);
            let (lk, ld) = lin.dense();
            // residual of c u_q - u_v = r_q and M (c u_v - r_v) + K u_q + D u_v = 0, the second
            // in the model's own coordinates (Model A: T^T applied)
            let mut res2 = [0.0; NQ];
            for i in 0..NQ {
                assert!(
                    (c * u[i] - u[NQ + i] - r[i]).abs() < 1e-9 * c,
                    "{model:?} row {i}"
                );
                for j in 0..NQ {
                    res2[i] += m[i][j] * (c * u[NQ + j] - r[NQ + j])
                        + lk[i][j] * u[j]
                        + ld[i][j] * u[NQ + j];
                }
            }
            if model == Model::A {
                res2[ALPHA] += res2[GAMMA] + res2[BETA];
                res2[GAMMA] = 0.0;
                res2[BETA] = 0.0;
            }
            let scale: f64 = r.iter().map(|v| v.abs()).fold(0.0, f64::max) * c * 100.0;
            for (i, v) in res2.iter().enumerate() {
                assert!(v.abs() < 1e-12 * scale, "{model:?} velocity row {i}: {v}");
            }
        }
    }
}
