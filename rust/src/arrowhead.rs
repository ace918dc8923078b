//! Exact block factorisation of the matrices with the walker's sparsity: the mass matrix `M(q)`
//! and the linearly implicit integrator's W matrix `c M + D + K / c` ([`crate::wmatrix`]).
//!
//! In `q = (phi, l_p, theta, alpha, gamma, beta)` the inter-leg angle theta couples only to the
//! hub `H = (phi, l_p)`, and so does the upper-body block `U = (alpha, gamma, beta)` (one summed
//! entry for Model A's rigid upper body): an arrowhead whose leaves are theta (1x1) and U (3x3 or
//! 1x1). Eliminating the two leaves (independent of each other, closed-form inverses) leaves a 2x2
//! Schur complement on the hub. No symmetry is assumed (the W matrix is not symmetric: the gains
//! of a general neck law are not). [`Arrow::new`] factors once per integration step and
//! [`Arrow::solve`] then costs about `U^2 + 4 U + 10` multiplications per stage. The dynamics keep
//! their own symmetric solver ([`crate::dynamics::solve_mass`]), so the explicit schemes are
//! unchanged by this module.

use crate::model::{Model, ALPHA, BETA, GAMMA, LP, NQ, PHI, THETA};

/// A 6x6 matrix in Model B's coordinate order.
pub type Mat6 = [[f64; NQ]; NQ];

const UPPER: [usize; 3] = [ALPHA, GAMMA, BETA];

/// Inverse of a general 3x3 matrix by cofactors; `None` when singular or not finite.
#[inline(always)]
pub fn inv3(a: &[[f64; 3]; 3]) -> Option<[[f64; 3]; 3]> {
    let c00 = a[1][1] * a[2][2] - a[1][2] * a[2][1];
    let c01 = a[1][2] * a[2][0] - a[1][0] * a[2][2];
    let c02 = a[1][0] * a[2][1] - a[1][1] * a[2][0];
    let det = a[0][0] * c00 + a[0][1] * c01 + a[0][2] * c02;
    if !(det.is_finite() && det != 0.0) {
        return None;
    }
    let r = 1.0 / det;
    Some([
        [
            c00 * r,
            (a[0][2] * a[2][1] - a[0][1] * a[2][2]) * r,
            (a[0][1] * a[1][2] - a[0][2] * a[1][1]) * r,
        ],
        [
            c01 * r,
            (a[0][0] * a[2][2] - a[0][2] * a[2][0]) * r,
            (a[0][2] * a[1][0] - a[0][0] * a[1][2]) * r,
        ],
        [
            c02 * r,
            (a[0][1] * a[2][0] - a[0][0] * a[2][1]) * r,
            (a[0][0] * a[1][1] - a[0][1] * a[1][0]) * r,
        ],
    ])
}

/// The arrowhead factorisation with an upper block of size `U` (3: Model B, 1: Model A).
#[derive(Debug, Clone, Copy)]
pub struct Arrow<const U: usize> {
    inv_tt: f64,
    /// `S_tt^-1 S_tH`.
    y_t: [f64; 2],
    /// `S_Ht`.
    s_ht: [f64; 2],
    inv_u: [[f64; U]; U],
    /// `S_UU^-1 S_UH`.
    y_u: [[f64; 2]; U],
    /// `S_HU`.
    s_hu: [[f64; U]; 2],
    inv_sc: [[f64; 2]; 2],
}

/// The blocks of an arrowhead matrix: hub H = (phi, l_p), theta, upper block U.
#[derive(Debug, Clone, Copy)]
pub struct Blocks<const U: usize> {
    /// `S_HH`.
    pub hh: [[f64; 2]; 2],
    /// `S_Ht` (column theta of the hub rows).
    pub ht: [f64; 2],
    /// `S_tH`.
    pub th: [f64; 2],
    /// `S_tt`.
    pub tt: f64,
    /// `S_HU`.
    pub hu: [[f64; U]; 2],
    /// `S_UH`.
    pub uh: [[f64; 2]; U],
    /// `S_UU`.
    pub uu: [[f64; U]; U],
}

impl Blocks<3> {
    /// Model B's blocks of a 6x6 matrix with the arrowhead sparsity (entries theta-U ignored).
    #[inline(always)]
    pub fn of_b(s: &Mat6) -> Self {
        let mut hu = [[0.0; 3]; 2];
        let mut uh = [[0.0; 2]; 3];
        let mut uu = [[0.0; 3]; 3];
        for i in 0..3 {
            hu[0][i] = s[PHI][UPPER[i]];
            hu[1][i] = s[LP][UPPER[i]];
            uh[i] = [s[UPPER[i]][PHI], s[UPPER[i]][LP]];
            for j in 0..3 {
                uu[i][j] = s[UPPER[i]][UPPER[j]];
            }
        }
        Blocks {
            hh: [[s[PHI][PHI], s[PHI][LP]], [s[LP][PHI], s[LP][LP]]],
            ht: [s[PHI][THETA], s[LP][THETA]],
            th: [s[THETA][PHI], s[THETA][LP]],
            tt: s[THETA][THETA],
            hu,
            uh,
            uu,
        }
    }
}

impl Blocks<1> {
    /// Model A's blocks of a 6x6 Model B matrix: `T^T S T`, the upper rows and columns summed
    /// (gamma = beta = alpha).
    #[inline(always)]
    pub fn of_a(s: &Mat6) -> Self {
        let row = |r: usize| s[r][ALPHA] + s[r][GAMMA] + s[r][BETA];
        let col = |c: usize| s[ALPHA][c] + s[GAMMA][c] + s[BETA][c];
        Blocks {
            hh: [[s[PHI][PHI], s[PHI][LP]], [s[LP][PHI], s[LP][LP]]],
            ht: [s[PHI][THETA], s[LP][THETA]],
            th: [s[THETA][PHI], s[THETA][LP]],
            tt: s[THETA][THETA],
            hu: [[row(PHI)], [row(LP)]],
            uh: [[col(PHI), col(LP)]],
            uu: [[row(ALPHA) + row(GAMMA) + row(BETA)]],
        }
    }
}

impl<const U: usize> Arrow<U> {
    /// Factor the blocks with the inverse `inv_u` of `S_UU` given; `None` when a pivot is
    /// singular or not finite.
    #[inline(always)]
    pub fn with_inverse(b: &Blocks<U>, inv_u: [[f64; U]; U]) -> Option<Self> {
        if !(b.tt.is_finite() && b.tt != 0.0) {
            return None;
        }
        let inv_tt = 1.0 / b.tt;
        let y_t = [inv_tt * b.th[0], inv_tt * b.th[1]];
        let mut y_u = [[0.0; 2]; U];
        for i in 0..U {
            for c in 0..2 {
                let mut s = 0.0;
                for k in 0..U {
                    s += inv_u[i][k] * b.uh[k][c];
                }
                y_u[i][c] = s;
            }
        }
        let mut sc = b.hh;
        for r in 0..2 {
            for c in 0..2 {
                let mut s = sc[r][c] - b.ht[r] * y_t[c];
                for k in 0..U {
                    s -= b.hu[r][k] * y_u[k][c];
                }
                sc[r][c] = s;
            }
        }
        let det = sc[0][0] * sc[1][1] - sc[0][1] * sc[1][0];
        if !(det.is_finite() && det != 0.0) {
            return None;
        }
        let rd = 1.0 / det;
        Some(Arrow {
            inv_tt,
            y_t,
            s_ht: b.ht,
            inv_u,
            y_u,
            s_hu: b.hu,
            inv_sc: [
                [sc[1][1] * rd, -sc[0][1] * rd],
                [-sc[1][0] * rd, sc[0][0] * rd],
            ],
        })
    }

    /// Solve `S x = b` with `b = (b_H, b_t, b_U)`; returns `(x_H, x_t, x_U)`.
    #[inline(always)]
    pub fn solve(&self, bh: [f64; 2], bt: f64, bu: [f64; U]) -> ([f64; 2], f64, [f64; U]) {
        let zt = self.inv_tt * bt;
        let mut zu = [0.0; U];
        for i in 0..U {
            let mut s = 0.0;
            for k in 0..U {
                s += self.inv_u[i][k] * bu[k];
            }
            zu[i] = s;
        }
        let mut rh = [0.0; 2];
        for r in 0..2 {
            let mut s = bh[r] - self.s_ht[r] * zt;
            for k in 0..U {
                s -= self.s_hu[r][k] * zu[k];
            }
            rh[r] = s;
        }
        let xh = [
            self.inv_sc[0][0] * rh[0] + self.inv_sc[0][1] * rh[1],
            self.inv_sc[1][0] * rh[0] + self.inv_sc[1][1] * rh[1],
        ];
        let xt = zt - self.y_t[0] * xh[0] - self.y_t[1] * xh[1];
        let mut xu = [0.0; U];
        for i in 0..U {
            xu[i] = zu[i] - self.y_u[i][0] * xh[0] - self.y_u[i][1] * xh[1];
        }
        (xh, xt, xu)
    }
}

impl Arrow<3> {
    /// Factor Model B's blocks.
    #[inline(always)]
    pub fn new(b: &Blocks<3>) -> Option<Self> {
        Arrow::with_inverse(b, inv3(&b.uu)?)
    }

    /// Solve `S x = b` in place, `b` in Model B layout.
    #[inline(always)]
    pub fn solve6(&self, b: &mut [f64; NQ]) {
        let (xh, xt, xu) = self.solve([b[PHI], b[LP]], b[THETA], [b[ALPHA], b[GAMMA], b[BETA]]);
        *b = [xh[0], xh[1], xt, xu[0], xu[1], xu[2]];
    }
}

impl Arrow<1> {
    /// Factor Model A's blocks.
    #[inline(always)]
    pub fn new(b: &Blocks<1>) -> Option<Self> {
        let a = b.uu[0][0];
        if !(a.is_finite() && a != 0.0) {
            return None;
        }
        Arrow::with_inverse(b, [[1.0 / a]])
    }

    /// Solve `T^T S T x = T^T b` in place, `b` in Model B layout (its upper entries summed),
    /// `x` expanded with the ties (gamma = beta = alpha).
    #[inline(always)]
    pub fn solve6(&self, b: &mut [f64; NQ]) {
        let (xh, xt, xu) = self.solve([b[PHI], b[LP]], b[THETA], [b[ALPHA] + b[GAMMA] + b[BETA]]);
        *b = [xh[0], xh[1], xt, xu[0], xu[0], xu[0]];
    }
}

/// The factorisation of either model.
#[derive(Debug, Clone, Copy)]
pub enum ArrowFactor {
    /// Model A (upper block summed).
    A(Arrow<1>),
    /// Model B.
    B(Arrow<3>),
}

impl ArrowFactor {
    /// Factor the 6x6 matrix `s` (Model B layout, arrowhead sparsity) for `model`.
    #[inline(always)]
    pub fn new(model: Model, s: &Mat6) -> Option<Self> {
        match model {
            Model::A => Arrow::<1>::new(&Blocks::of_a(s)).map(ArrowFactor::A),
            Model::B => Arrow::<3>::new(&Blocks::of_b(s)).map(ArrowFactor::B),
        }
    }

    /// Solve in place (Model A: reduced right-hand side, tied solution).
    #[inline(always)]
    pub fn solve6(&self, b: &mut [f64; NQ]) {
        match self {
            ArrowFactor::A(f) => f.solve6(b),
            ArrowFactor::B(f) => f.solve6(b),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A non-symmetric matrix with the arrowhead sparsity, solved against Gaussian elimination.
    #[test]
    fn solves_nonsymmetric_arrowheads_of_both_sizes() {
        let mut s = [[0.0; NQ]; NQ];
        for i in 0..NQ {
            for j in 0..NQ {
                let theta_upper = (i == THETA && j >= ALPHA) || (j == THETA && i >= ALPHA);
                if !theta_upper {
                    s[i][j] =
                        ((i * 7 + j * 3) as f64 * 0.71).sin() + if i == j { 4.0 } else { 0.0 };
                }
            }
        }
        let b0 = [1.0, -2.0, 0.5, 3.0, -1.5, 0.25];
        // Model B: dense elimination with partial pivoting as the reference
        let dense = |a: &Mat6, b: &[f64; NQ], n: usize, map: &[usize]| -> Vec<f64> {
            let mut m = vec![vec![0.0; n + 1]; n];
            for (r, &i) in map.iter().enumerate().take(n) {
                m[r][n] = b[i];
                for (c, &j) in map.iter().enumerate().take(n) {
                    m[r][c] = a[i][j];
                }
            }
            for k in 0..n {
                let p = (k..n)
                    .max_by(|&x, &y| m[x][k].abs().total_cmp(&m[y][k].abs()))
                    .unwrap();
                m.swap(k, p);
                for r in (k + 1)..n {
                    let f = m[r][k] / m[k][k];
                    for c in k..=n {
                        m[r][c] -= f * m[k][c];
                    }
                }
            }
            let mut x = vec![0.0; n];
            for k in (0..n).rev() {
                let mut v = m[k][n];
                for c in (k + 1)..n {
                    v -= m[k][c] * x[c];
                }
                x[k] = v / m[k][k];
            }
            x
        };
        let want = dense(&s, &b0, 6, &[0, 1, 2, 3, 4, 5]);
        let mut b = b0;
        ArrowFactor::new(Model::B, &s).unwrap().solve6(&mut b);
        for i in 0..NQ {
            assert!(
                (b[i] - want[i]).abs() < 1e-12,
                "B {i}: {} vs {}",
                b[i],
                want[i]
            );
        }
        // Model A: T^T S T x = T^T b, by building the reduced 4x4 system explicitly
        let mut s4 = [[0.0; NQ]; NQ];
        let t = |i: usize| -> Vec<usize> {
            if i == ALPHA {
                vec![ALPHA, GAMMA, BETA]
            } else {
                vec![i]
            }
        };
        let mut b4 = [0.0; NQ];
        for i in 0..4 {
            for &a in &t(i) {
                b4[i] += b0[a];
                for j in 0..4 {
                    for &c in &t(j) {
                        s4[i][j] += s[a][c];
                    }
                }
            }
        }
        let mut b = b0;
        ArrowFactor::new(Model::A, &s).unwrap().solve6(&mut b);
        let want = dense(&s4, &b4, 4, &[0, 1, 2, 3]);
        for i in 0..4 {
            assert!((b[i] - want[i]).abs() < 1e-12, "A {i}");
        }
        assert_eq!((b[GAMMA], b[BETA]), (b[ALPHA], b[ALPHA]));
    }

    #[test]
    fn singular_pivots_are_refused() {
        let mut s = [[0.0; NQ]; NQ];
        for i in 0..NQ {
            s[i][i] = 1.0;
        }
        s[GAMMA][GAMMA] = 0.0;
        s[BETA][BETA] = 0.0;
        assert!(ArrowFactor::new(Model::B, &s).is_none());
        s[THETA][THETA] = f64::NAN;
        assert!(ArrowFactor::new(Model::A, &s).is_none());
    }
}
