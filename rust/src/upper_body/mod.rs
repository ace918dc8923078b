//! The cart upper-body model (MODEL.md section 10; the paper's section "Linearized dynamics" and
//! its appendix "Linearized dynamics of cart-upper body model").
//!
//! Everything above the hip rides on a cart at the hip that moves horizontally with a prescribed
//! acceleration `p''` (m/s^2). Model A: torso, neck and head are one rigid body (one angle
//! `alpha`); Model B: the torso-neck-head chain with absolute angles `alpha, gamma, beta` (rad,
//! from the vertical, positive leaning forward, as in [`crate::model`]). The same PD torques as the
//! walker: the trunk torque `tau_t = -K_t,p alpha - K_t,d alpha'` acts between cart and torso, the
//! neck and head torques between torso-neck and neck-head (Model B). State
//! `xi_u = (p, p', alpha, alpha', gamma, gamma', beta, beta')` (Model A: the first four). Outputs:
//! the head angle (`beta`; `alpha` for Model A, whose head is the trunk) and the horizontal force
//! `f_t` (N) of the cart on the torso, `f_t = sum_k m_k x_k''`.
//!
//! Three routes to the linear model `xi_u' = A xi_u + B p''`, `y = C xi_u + D p''`:
//! - [`CartModel::appendix`] with [`Appendix::AsPrinted`]: the appendix matrices exactly as
//!   printed (the 7-entry `H` of Model B padded with a zero);
//! - [`Appendix::Corrected`]: the same matrices with their typos fixed (see [`APPENDIX_TYPOS`]);
//! - [`CartModel::linearize`]: central differences of the nonlinear cart model
//!   ([`CartModel::derivative`]), an independent derivation (Lagrange's equations of the point
//!   masses rather than Newton-Euler per segment).
//!
//! Then Bode plots ([`StateSpace::frequency_response`]), the frequency below which the head PD
//! stabilizes the head better than the rigid trunk ([`head_pd_crossover`]), and the response to a
//! cart velocity jump `1.2 -> 1.0 m/s` with the cart's work ([`impulse_response_linear`],
//! [`impulse_response_nonlinear`]).

use nalgebra::{Complex, DMatrix, DVector};
use serde::{Deserialize, Serialize};

use crate::error::{HeadstabError, Result};
use crate::model::Model;
use crate::params::WalkerParams;

mod frequency;
mod response;
pub use frequency::{bode, head_pd_crossover, log_grid, Bode};
pub use response::{impulse_response_linear, impulse_response_nonlinear, ImpulseResponse};

/// The typos of the appendix matrices that [`Appendix::Corrected`] fixes, each checked against
/// the finite-difference linearisation of the nonlinear cart model in the tests.
pub const APPENDIX_TYPOS: [&str; 4] = [
    "Model B, H: printed with 7 entries and the 1 in the first row (it would feed p'' into p); \
     the 8-entry H has its 1 in the second row (p'' drives p')",
    "Model A, L: the (2,1) entry is printed m I; Newton's law m (p'' + l_1 alpha'') = f_t needs \
     m l_1",
    "Model A, E: the (1,3) entry is printed -K_t,p + l_1 m; the gravity moment needs \
     -K_t,p + l_1 m g",
    "Model B, L: the alpha'', gamma'' and beta'' columns of the Euler rows carry -I_i (printed 0, \
     which is right only for point masses: exact for MODEL.md's default zero inertias)",
];

/// Which version of the appendix matrices.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Appendix {
    /// Exactly as printed (Model B's 7-entry H padded with a trailing zero).
    AsPrinted,
    /// With [`APPENDIX_TYPOS`] fixed.
    Corrected,
}

/// A single-input (p'', m/s^2) linear system with two outputs: the head angle (rad) and `f_t` (N).
#[derive(Debug, Clone, PartialEq)]
pub struct StateSpace {
    /// State matrix (n x n).
    pub a: DMatrix<f64>,
    /// Input column (n).
    pub b: DVector<f64>,
    /// Output rows (2 x n): head angle, f_t.
    pub c: DMatrix<f64>,
    /// Feed-through of p'' into (head angle, f_t).
    pub d: [f64; 2],
}

/// Output index of the head angle in [`StateSpace`].
pub const OUT_HEAD: usize = 0;
/// Output index of the cart force `f_t`.
pub const OUT_FORCE: usize = 1;

impl StateSpace {
    /// State dimension.
    pub fn dim(&self) -> usize {
        self.a.nrows()
    }

    /// Eigenvalues of `A` (1/s), as (re, im), sorted by real part.
    pub fn eigenvalues(&self) -> Vec<(f64, f64)> {
        let mut v: Vec<(f64, f64)> = self
            .a
            .complex_eigenvalues()
            .iter()
            .map(|c| (c.re, c.im))
            .collect();
        v.sort_by(|x, y| x.partial_cmp(y).unwrap_or(std::cmp::Ordering::Equal));
        v
    }

    /// The transfer function of output `out` at `s = j omega` (omega in rad/s):
    /// `C (sI - A)^-1 B + D`. `None` when `sI - A` is singular (omega on an undamped pole).
    pub fn frequency_response(&self, out: usize, omega: f64) -> Option<Complex<f64>> {
        let n = self.dim();
        let s = Complex::new(0.0, omega);
        let m = DMatrix::from_fn(n, n, |i, j| {
            let d = if i == j { s } else { Complex::new(0.0, 0.0) };
            d - Complex::new(self.a[(i, j)], 0.0)
        });
        let b = DVector::from_fn(n, |i, _| Complex::new(self.b[i], 0.0));
        let x = m.lu().solve(&b)?;
        let mut y = Complex::new(self.d[out], 0.0);
        for i in 0..n {
            y += x[i] * self.c[(out, i)];
        }
        Some(y)
    }

    /// Largest absolute entry-wise difference to `other` over A, B, C, D (same dimensions).
    pub fn max_abs_diff(&self, other: &StateSpace) -> f64 {
        let mut m: f64 = 0.0;
        for (x, y) in self.a.iter().zip(other.a.iter()) {
            m = m.max((x - y).abs());
        }
        for (x, y) in self.b.iter().zip(other.b.iter()) {
            m = m.max((x - y).abs());
        }
        for (x, y) in self.c.iter().zip(other.c.iter()) {
            m = m.max((x - y).abs());
        }
        for k in 0..2 {
            m = m.max((self.d[k] - other.d[k]).abs());
        }
        m
    }
}

/// The cart upper-body model of one walker: its masses, lengths and PD gains.
#[derive(Debug, Clone, PartialEq)]
pub struct CartModel {
    /// A (rigid upper body) or B (articulated torso-neck-head).
    pub model: Model,
    /// The walker parameters (only g, the upper-body lengths, masses and inertias and the trunk,
    /// neck and head gains are used).
    pub params: WalkerParams,
}

/// Upper-body angles of the cart model: 1 (Model A) or 3 (Model B).
fn n_angles(model: Model) -> usize {
    match model {
        Model::A => 1,
        Model::B => 3,
    }
}

impl CartModel {
    /// A cart model with validated parameters.
    pub fn new(model: Model, params: WalkerParams) -> Result<Self> {
        params.validate()?;
        Ok(CartModel { model, params })
    }

    /// The paper's upper body (default parameters).
    pub fn paper(model: Model) -> Self {
        CartModel {
            model,
            params: WalkerParams::default(),
        }
    }

    /// State dimension (4 for A, 8 for B).
    pub fn dim(&self) -> usize {
        2 + 2 * n_angles(self.model)
    }

    /// Index of the head angle in the state (beta for B, alpha for A).
    pub fn head_index(&self) -> usize {
        match self.model {
            Model::A => 2,
            Model::B => 6,
        }
    }

    /// Point masses (torso, neck, head) with their lever coefficients `c[k][j]`: mass `k` sits at
    /// `hip + sum_j c[k][j] e(u_j)`.
    fn chain(&self) -> ([f64; 3], Vec<[f64; 3]>) {
        let p = &self.params;
        let m = [p.m_t, p.m_n, p.m_h];
        let c = match self.model {
            Model::B => vec![
                [0.5 * p.l_t, 0.0, 0.0],
                [p.l_t, 0.5 * p.l_n, 0.0],
                [p.l_t, p.l_n, p.l_h],
            ],
            Model::A => vec![
                [0.5 * p.l_t, 0.0, 0.0],
                [p.l_t + 0.5 * p.l_n, 0.0, 0.0],
                [p.l_t + p.l_n + p.l_h, 0.0, 0.0],
            ],
        };
        (m, c)
    }

    fn inertias(&self) -> [f64; 3] {
        let p = &self.params;
        match self.model {
            Model::B => [p.i_t, p.i_n, p.i_h],
            Model::A => [p.i_t + p.i_n + p.i_h, 0.0, 0.0],
        }
    }

    /// Generalized forces of the PD torques on the angles (N m).
    fn torques(&self, u: &[f64], ud: &[f64]) -> [f64; 3] {
        let p = &self.params;
        let tau_t = -p.k_t_p * u[0] - p.k_t_d * ud[0];
        match self.model {
            Model::A => [tau_t, 0.0, 0.0],
            Model::B => {
                let tau_n = -p.k_n_p * u[1] - p.k_n_d * ud[1];
                let tau_h = -p.k_h_p * u[2] - p.k_h_d * ud[2];
                [tau_t - tau_n, tau_n - tau_h, tau_h]
            }
        }
    }

    /// Mass matrix of the angles and the cart coupling `b` (`M u'' + b p'' + ... = Q`).
    fn mass_and_coupling(&self, u: &[f64]) -> (DMatrix<f64>, DVector<f64>) {
        let n = n_angles(self.model);
        let (m, c) = self.chain();
        let inertia = self.inertias();
        let mut mm = DMatrix::zeros(n, n);
        let mut b = DVector::zeros(n);
        for k in 0..3 {
            for i in 0..n {
                b[i] += m[k] * c[k][i] * u[i].cos();
                for j in 0..n {
                    mm[(i, j)] += m[k] * c[k][i] * c[k][j] * (u[i] - u[j]).cos();
                }
            }
        }
        for i in 0..n {
            mm[(i, i)] += inertia[i];
        }
        (mm, b)
    }

    /// The nonlinear cart dynamics: `xi_u'` and the cart force `f_t` (N) at state `x` under cart
    /// acceleration `pdd` (m/s^2). Lagrange's equations of the point masses (plus the optional
    /// segment inertias), solved by Cholesky.
    pub fn derivative(&self, x: &[f64], pdd: f64) -> Result<(Vec<f64>, f64)> {
        let n = n_angles(self.model);
        if x.len() != 2 + 2 * n {
            return Err(HeadstabError::arg(
                "x",
                format!("expected {} entries, got {}", 2 + 2 * n, x.len()),
            ));
        }
        let u: Vec<f64> = (0..n).map(|j| x[2 + 2 * j]).collect();
        let ud: Vec<f64> = (0..n).map(|j| x[3 + 2 * j]).collect();
        let (m, c) = self.chain();
        let g = self.params.g;
        let (mm, b) = self.mass_and_coupling(&u);
        let q = self.torques(&u, &ud);
        let mut rhs = DVector::zeros(n);
        for i in 0..n {
            let mut r = q[i] - b[i] * pdd;
            for k in 0..3 {
                r += g * m[k] * c[k][i] * u[i].sin();
                for j in 0..n {
                    r += m[k] * c[k][i] * c[k][j] * (u[j] - u[i]).sin() * ud[j] * ud[j];
                }
            }
            rhs[i] = r;
        }
        let udd = mm
            .cholesky()
            .ok_or_else(|| HeadstabError::arg("params", "cart mass matrix not positive definite"))?
            .solve(&rhs);
        let mut f_t = 0.0;
        for k in 0..3 {
            let mut ax = pdd;
            for j in 0..n {
                ax += c[k][j] * (u[j].cos() * udd[j] - u[j].sin() * ud[j] * ud[j]);
            }
            f_t += m[k] * ax;
        }
        let mut xd = vec![0.0; 2 + 2 * n];
        xd[0] = x[1];
        xd[1] = pdd;
        for j in 0..n {
            xd[2 + 2 * j] = ud[j];
            xd[3 + 2 * j] = udd[j];
        }
        Ok((xd, f_t))
    }

    /// Kinetic plus gravitational energy (J) of the upper body at state `x`, gravity measured
    /// from the hip height.
    pub fn energy(&self, x: &[f64]) -> f64 {
        let n = n_angles(self.model);
        let (m, c) = self.chain();
        let inertia = self.inertias();
        let mut e = 0.0;
        for k in 0..3 {
            let (mut vx, mut vy, mut y) = (x[1], 0.0, 0.0);
            for j in 0..n {
                let (s, co) = x[2 + 2 * j].sin_cos();
                vx += c[k][j] * co * x[3 + 2 * j];
                vy -= c[k][j] * s * x[3 + 2 * j];
                y += c[k][j] * co;
            }
            e += 0.5 * m[k] * (vx * vx + vy * vy) + m[k] * self.params.g * y;
        }
        for j in 0..n {
            e += 0.5 * inertia[j] * x[3 + 2 * j] * x[3 + 2 * j];
        }
        e
    }

    /// Power (W) of the PD torques on the upper body, `Q . u'` (the trunk torque's reaction on
    /// the non-rotating cart does no work).
    pub fn torque_power(&self, x: &[f64]) -> f64 {
        let n = n_angles(self.model);
        let u: Vec<f64> = (0..n).map(|j| x[2 + 2 * j]).collect();
        let ud: Vec<f64> = (0..n).map(|j| x[3 + 2 * j]).collect();
        let q = self.torques(&u, &ud);
        (0..n).map(|j| q[j] * ud[j]).sum()
    }

    /// The linear model from central differences (step `h`, in state units and m/s^2) of
    /// [`CartModel::derivative`] around the upright equilibrium at rest.
    pub fn linearize(&self, h: f64) -> Result<StateSpace> {
        let n = self.dim();
        let head = self.head_index();
        let mut a = DMatrix::zeros(n, n);
        let mut c = DMatrix::zeros(2, n);
        let x0 = vec![0.0; n];
        for j in 0..n {
            let mut xp = x0.clone();
            let mut xm = x0.clone();
            xp[j] += h;
            xm[j] -= h;
            let (fp, tp) = self.derivative(&xp, 0.0)?;
            let (fm, tm) = self.derivative(&xm, 0.0)?;
            for i in 0..n {
                a[(i, j)] = (fp[i] - fm[i]) / (2.0 * h);
            }
            c[(OUT_HEAD, j)] = if j == head { 1.0 } else { 0.0 };
            c[(OUT_FORCE, j)] = (tp - tm) / (2.0 * h);
        }
        let (fp, tp) = self.derivative(&x0, h)?;
        let (fm, tm) = self.derivative(&x0, -h)?;
        let b = DVector::from_fn(n, |i, _| (fp[i] - fm[i]) / (2.0 * h));
        Ok(StateSpace {
            a,
            b,
            c,
            d: [0.0, (tp - tm) / (2.0 * h)],
        })
    }

    /// The linear model from the appendix matrices `L z + E xi_u + F p'' = 0`,
    /// `xi_u' = G z + M xi_u + H p''`, as printed or corrected ([`APPENDIX_TYPOS`]). The force
    /// output is the `f_t` entry of `z = -L^-1 (E xi_u + F p'')`.
    pub fn appendix(&self, which: Appendix) -> Result<StateSpace> {
        let p = &self.params;
        let g = p.g;
        let fixed = which == Appendix::Corrected;
        let (l, e, f, gm, h, f_row) = match self.model {
            Model::B => {
                let (lt1, lt2) = (0.5 * p.l_t, 0.5 * p.l_t);
                let (ln1, ln2) = (0.5 * p.l_n, 0.5 * p.l_n);
                let (mt, mn, mh) = (p.m_t, p.m_n, p.m_h);
                let m = mt + mn + mh;
                let (it, inn, ih) = if fixed {
                    (p.i_t, p.i_n, p.i_h)
                } else {
                    (0.0, 0.0, 0.0)
                };
                // z = (alpha'', f_t, gamma'', p1'', f_n, beta'', p2'', f_h)
                #[rustfmt::skip]
                let l = DMatrix::from_row_slice(8, 8, &[
                    -it, -lt1, 0.0, 0.0, -lt2, 0.0, 0.0, 0.0,
                    mt * lt1, -1.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0,
                    p.l_t, 0.0, 0.0, -1.0, 0.0, 0.0, 0.0, 0.0,
                    0.0, 0.0, -inn, 0.0, -ln1, 0.0, 0.0, -ln2,
                    0.0, 0.0, mn * ln1, mn, -1.0, 0.0, 0.0, 1.0,
                    0.0, 0.0, p.l_n, 1.0, 0.0, 0.0, -1.0, 0.0,
                    0.0, 0.0, 0.0, 0.0, 0.0, -ih, 0.0, -p.l_h,
                    0.0, 0.0, 0.0, 0.0, 0.0, mh * p.l_h, mh, -1.0,
                ]);
                let e02 = -p.k_t_p + lt1 * m * g + lt2 * (mn + mh) * g;
                let e34 = -p.k_n_p + ln1 * (mn + mh) * g + ln2 * mh * g;
                let e66 = -p.k_h_p + p.l_h * mh * g;
                let mut e = DMatrix::zeros(8, 8);
                e[(0, 2)] = e02;
                e[(0, 3)] = -p.k_t_d;
                e[(0, 4)] = p.k_n_p;
                e[(0, 5)] = p.k_n_d;
                e[(3, 4)] = e34;
                e[(3, 5)] = -p.k_n_d;
                e[(3, 6)] = p.k_h_p;
                e[(3, 7)] = p.k_h_d;
                e[(6, 6)] = e66;
                e[(6, 7)] = -p.k_h_d;
                let f = DVector::from_row_slice(&[0.0, mt, 1.0, 0.0, 0.0, 0.0, 0.0, 0.0]);
                let mut gm = DMatrix::zeros(8, 8);
                gm[(3, 0)] = 1.0;
                gm[(5, 2)] = 1.0;
                gm[(7, 5)] = 1.0;
                let mut h = DVector::zeros(8);
                h[if fixed { 1 } else { 0 }] = 1.0;
                (l, e, f, gm, h, 1)
            }
            Model::A => {
                let (m, l1, inertia) = rigid_upper_body(p);
                let ia = if fixed {
                    inertia + p.i_t + p.i_n + p.i_h
                } else {
                    inertia
                };
                let l21 = if fixed { m * l1 } else { m * inertia };
                let gg = if fixed { g } else { 1.0 };
                let l = DMatrix::from_row_slice(2, 2, &[-ia, -l1, l21, -1.0]);
                let mut e = DMatrix::zeros(2, 4);
                e[(0, 2)] = -p.k_t_p + l1 * m * gg;
                e[(0, 3)] = -p.k_t_d;
                let f = DVector::from_row_slice(&[0.0, m]);
                let mut gm = DMatrix::zeros(4, 2);
                gm[(3, 0)] = 1.0;
                let h = DVector::from_row_slice(&[0.0, 1.0, 0.0, 0.0]);
                (l, e, f, gm, h, 1)
            }
        };
        let n = self.dim();
        let lu = l.lu();
        let le = lu
            .solve(&e)
            .ok_or_else(|| HeadstabError::arg("params", "appendix matrix L is singular"))?;
        let lf = lu
            .solve(&f)
            .ok_or_else(|| HeadstabError::arg("params", "appendix matrix L is singular"))?;
        let mut shift = DMatrix::zeros(n, n);
        for i in (0..n).step_by(2) {
            shift[(i, i + 1)] = 1.0;
        }
        let a = shift - &gm * &le;
        let b = h - &gm * &lf;
        let mut c = DMatrix::zeros(2, n);
        c[(OUT_HEAD, self.head_index())] = 1.0;
        for j in 0..n {
            c[(OUT_FORCE, j)] = -le[(f_row, j)];
        }
        Ok(StateSpace {
            a,
            b,
            c,
            d: [0.0, -lf[f_row]],
        })
    }
}

/// Model A's rigid upper body as the appendix defines it: total mass `m` (kg), hip-to-CoM distance
/// `l_1` (m) and the moment of inertia about the CoM `I` (kg m^2) of the three point masses.
pub fn rigid_upper_body(p: &WalkerParams) -> (f64, f64, f64) {
    let m = p.m_t + p.m_n + p.m_h;
    let arms = [
        (p.m_t, 0.5 * p.l_t),
        (p.m_n, p.l_t + 0.5 * p.l_n),
        (p.m_h, p.l_t + p.l_n + p.l_h),
    ];
    let l1 = arms.iter().map(|(mk, r)| mk * r).sum::<f64>() / m;
    let inertia = arms.iter().map(|(mk, r)| mk * (l1 - r) * (l1 - r)).sum();
    (m, l1, inertia)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn paper(model: Model) -> CartModel {
        CartModel::paper(model)
    }

    #[test]
    fn corrected_appendix_matches_the_nonlinear_linearisation() {
        for model in [Model::A, Model::B] {
            let cart = paper(model);
            let fd = cart.linearize(1e-6).unwrap();
            let app = cart.appendix(Appendix::Corrected).unwrap();
            let scale = fd.a.amax().max(1.0);
            let d = app.max_abs_diff(&fd);
            assert!(d < 1e-6 * scale, "{model:?}: corrected appendix off by {d}");
        }
    }

    #[test]
    fn corrected_appendix_with_inertias_matches_too() {
        let params = WalkerParams {
            i_t: 45.0 * 0.75 * 0.75 / 12.0,
            i_n: 0.07 * 0.07 / 12.0,
            i_h: 4.0 * 0.09 * 0.09 / 12.0,
            ..WalkerParams::default()
        };
        for model in [Model::A, Model::B] {
            let cart = CartModel::new(model, params.clone()).unwrap();
            let fd = cart.linearize(1e-6).unwrap();
            let app = cart.appendix(Appendix::Corrected).unwrap();
            let d = app.max_abs_diff(&fd);
            assert!(d < 1e-6 * fd.a.amax().max(1.0), "{model:?}: off by {d}");
        }
    }

    #[test]
    fn the_printed_appendix_differs_where_the_typos_are() {
        // the typos are real: the printed matrices give a different system
        for model in [Model::A, Model::B] {
            let cart = paper(model);
            let fd = cart.linearize(1e-6).unwrap();
            let printed = cart.appendix(Appendix::AsPrinted).unwrap();
            assert!(printed.max_abs_diff(&fd) > 1e-2, "{model:?}");
        }
        // Model B's printed H drives p' = ... + p'' into the position row
        let printed = paper(Model::B).appendix(Appendix::AsPrinted).unwrap();
        assert_eq!(printed.b[1], 0.0);
    }

    #[test]
    fn linear_model_is_stable_with_the_stiff_neck_mode() {
        let b = paper(Model::B).linearize(1e-6).unwrap();
        let eig = b.eigenvalues();
        // two zero eigenvalues of the free cart position/velocity, the rest strictly stable
        let fastest = eig.first().unwrap().0;
        assert!(fastest < -1000.0, "stiff mode {fastest}");
        let unstable = eig.iter().filter(|e| e.0 > 1e-9).count();
        assert_eq!(unstable, 0, "{eig:?}");
    }

    #[test]
    fn low_frequency_force_is_the_total_mass() {
        // a slowly accelerated upright body follows the cart: f_t / p'' -> m (and for Model A
        // at omega -> 0 the same), and at high frequency Model B's apparent inertia is lower
        for model in [Model::A, Model::B] {
            let ss = paper(model).linearize(1e-6).unwrap();
            let g = ss.frequency_response(OUT_FORCE, 1e-3).unwrap();
            assert!((g.norm() - 50.0).abs() < 1e-2, "{model:?}: {}", g.norm());
        }
        let a = paper(Model::A).linearize(1e-6).unwrap();
        let b = paper(Model::B).linearize(1e-6).unwrap();
        let w = 300.0;
        assert!(
            b.frequency_response(OUT_FORCE, w).unwrap().norm()
                < a.frequency_response(OUT_FORCE, w).unwrap().norm()
        );
    }

    #[test]
    fn rigid_impulse_matches_the_hand_computation() {
        // rigid body hit at the hip: Delta v_c = Delta v I / (I + m l1^2) (angular momentum
        // about the hip conserved through the impulse)
        let cart = paper(Model::A);
        let (m, l1, inertia) = rigid_upper_body(&cart.params);
        let r = impulse_response_nonlinear(&cart, 1.2, 1.0, 0.01, 1e-4).unwrap();
        let expected = m * (-0.2) * inertia / (inertia + m * l1 * l1);
        assert!(
            (r.impulse - expected).abs() < 1e-12,
            "{} vs {expected}",
            r.impulse
        );
    }

    #[test]
    fn nonlinear_impulse_response_balances_energy() {
        // the cart's work plus the PD torques' work is the change of kinetic + potential energy
        for model in [Model::A, Model::B] {
            let r = impulse_response_nonlinear(&paper(model), 1.2, 1.0, 3.0, 1e-4).unwrap();
            let lhs = r.work_total + r.work_torques;
            assert!(
                (lhs - r.energy_change).abs() < 1e-4,
                "{model:?}: {lhs} vs {}",
                r.energy_change
            );
            // long after, the body is at rest upright at 1 m/s: the kinetic energy of the 50 kg
            // fell by 11 J (Model A's slowest mode decays at about 0.6 1/s)
            let r = impulse_response_nonlinear(&paper(model), 1.2, 1.0, 30.0, 2e-4).unwrap();
            assert!((r.energy_change + 11.0).abs() < 1e-3, "{}", r.energy_change);
        }
    }

    #[test]
    fn linear_and_nonlinear_impulse_responses_agree() {
        for model in [Model::A, Model::B] {
            let cart = paper(model);
            let lin = impulse_response_linear(&cart.linearize(1e-6).unwrap(), 1.2, 1.0, 3.0, 1e-4)
                .unwrap();
            let non = impulse_response_nonlinear(&cart, 1.2, 1.0, 3.0, 1e-4).unwrap();
            assert!((lin.impulse - non.impulse).abs() < 1e-6);
            // small motion: the linearisation error is second order in the 0.2 m/s jump
            assert!(
                (lin.work_total - non.work_total).abs() < 0.02 * non.work_total.abs(),
                "{model:?}: {} vs {}",
                lin.work_total,
                non.work_total
            );
        }
    }

    #[test]
    fn crossover_is_where_the_head_gains_meet() {
        let a = paper(Model::A).linearize(1e-6).unwrap();
        let b = paper(Model::B).linearize(1e-6).unwrap();
        let w = head_pd_crossover(&a, &b, 0.1, 1e4).expect("a crossover");
        let ga = a.frequency_response(OUT_HEAD, w).unwrap().norm();
        let gb = b.frequency_response(OUT_HEAD, w).unwrap().norm();
        assert!((ga / gb - 1.0).abs() < 1e-6);
        // below it, the head PD is better
        let w2 = 0.5 * w;
        assert!(
            b.frequency_response(OUT_HEAD, w2).unwrap().norm()
                < a.frequency_response(OUT_HEAD, w2).unwrap().norm()
        );
    }

    #[test]
    fn bad_arguments_are_named() {
        let cart = paper(Model::B);
        assert!(matches!(
            cart.derivative(&[0.0; 3], 0.0),
            Err(HeadstabError::InvalidArgument { name, .. }) if name == "x"
        ));
        let ss = cart.linearize(1e-6).unwrap();
        assert!(bode(&ss, &[0.0]).is_err());
        assert!(impulse_response_linear(&ss, 1.2, 1.0, 1.0, 0.01).is_err());
    }
}
