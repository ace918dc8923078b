//! One-step integrators of the single-support phase: classic RK4, adaptive Dormand-Prince 5(4),
//! and the linearly implicit Rosenbrock-W scheme ROS34PW2 (order 3 for any approximate Jacobian,
//! with an embedded order-2 estimate; the walker runs it on a graded grid, [`crate::scheme`]).
//!
//! All are written over the first-order state `x = (q, q')` (12 entries) and take a closure for
//! `x' = f(x)` (the Rosenbrock-W step also a closure solving with its W matrix), so that event
//! location can re-integrate a fraction of a step with exactly the same scheme (the located event
//! is exact with respect to the discrete flow, not an interpolant).

#![allow(clippy::excessive_precision)] // published tableaux, quoted digit for digit

/// Length of the first-order state.
pub const NX: usize = 12;

/// A first-order state `(q, q')`.
pub type State = [f64; NX];

#[inline(always)]
fn axpy(x: &State, h: f64, k: &State) -> State {
    let mut out = [0.0; NX];
    for i in 0..NX {
        out[i] = x[i] + h * k[i];
    }
    out
}

/// One classic RK4 step of size `h` from `x`, given `k1 = f(x)`.
#[inline]
pub fn rk4_step_with_k1<F: Fn(&State) -> State>(f: &F, x: &State, k1: &State, h: f64) -> State {
    let k2 = f(&axpy(x, 0.5 * h, k1));
    let k3 = f(&axpy(x, 0.5 * h, &k2));
    let k4 = f(&axpy(x, h, &k3));
    let mut out = [0.0; NX];
    let h6 = h / 6.0;
    for i in 0..NX {
        out[i] = x[i] + h6 * (k1[i] + 2.0 * (k2[i] + k3[i]) + k4[i]);
    }
    out
}

/// One classic RK4 step of size `h` from `x`.
#[inline]
pub fn rk4_step<F: Fn(&State) -> State>(f: &F, x: &State, h: f64) -> State {
    let k1 = f(x);
    rk4_step_with_k1(f, x, &k1, h)
}

// Dormand-Prince 5(4) tableau.
const A21: f64 = 1.0 / 5.0;
const A31: f64 = 3.0 / 40.0;
const A32: f64 = 9.0 / 40.0;
const A41: f64 = 44.0 / 45.0;
const A42: f64 = -56.0 / 15.0;
const A43: f64 = 32.0 / 9.0;
const A51: f64 = 19372.0 / 6561.0;
const A52: f64 = -25360.0 / 2187.0;
const A53: f64 = 64448.0 / 6561.0;
const A54: f64 = -212.0 / 729.0;
const A61: f64 = 9017.0 / 3168.0;
const A62: f64 = -355.0 / 33.0;
const A63: f64 = 46732.0 / 5247.0;
const A64: f64 = 49.0 / 176.0;
const A65: f64 = -5103.0 / 18656.0;
const B1: f64 = 35.0 / 384.0;
const B3: f64 = 500.0 / 1113.0;
const B4: f64 = 125.0 / 192.0;
const B5: f64 = -2187.0 / 6784.0;
const B6: f64 = 11.0 / 84.0;
// error coefficients b - b*
const E1: f64 = 71.0 / 57600.0;
const E3: f64 = -71.0 / 16695.0;
const E4: f64 = 71.0 / 1920.0;
const E5: f64 = -17253.0 / 339200.0;
const E6: f64 = 22.0 / 525.0;
const E7: f64 = -1.0 / 40.0;

/// Result of one Dormand-Prince step.
#[derive(Debug, Clone, Copy)]
pub struct DpStep {
    /// 5th-order solution at `t + h`.
    pub x: State,
    /// `f` at the new point (first stage of the next step, FSAL).
    pub k7: State,
    /// Local error estimate (5th minus 4th order).
    pub err: State,
}

/// One Dormand-Prince 5(4) step of size `h` from `x` with `k1 = f(x)`.
#[inline]
pub fn dp_step<F: Fn(&State) -> State>(f: &F, x: &State, k1: &State, h: f64) -> DpStep {
    let mut y = [0.0; NX];
    for i in 0..NX {
        y[i] = x[i] + h * A21 * k1[i];
    }
    let k2 = f(&y);
    for i in 0..NX {
        y[i] = x[i] + h * (A31 * k1[i] + A32 * k2[i]);
    }
    let k3 = f(&y);
    for i in 0..NX {
        y[i] = x[i] + h * (A41 * k1[i] + A42 * k2[i] + A43 * k3[i]);
    }
    let k4 = f(&y);
    for i in 0..NX {
        y[i] = x[i] + h * (A51 * k1[i] + A52 * k2[i] + A53 * k3[i] + A54 * k4[i]);
    }
    let k5 = f(&y);
    for i in 0..NX {
        y[i] = x[i] + h * (A61 * k1[i] + A62 * k2[i] + A63 * k3[i] + A64 * k4[i] + A65 * k5[i]);
    }
    let k6 = f(&y);
    let mut xn = [0.0; NX];
    for i in 0..NX {
        xn[i] = x[i] + h * (B1 * k1[i] + B3 * k3[i] + B4 * k4[i] + B5 * k5[i] + B6 * k6[i]);
    }
    let k7 = f(&xn);
    let mut err = [0.0; NX];
    for i in 0..NX {
        err[i] = h * (E1 * k1[i] + E3 * k3[i] + E4 * k4[i] + E5 * k5[i] + E6 * k6[i] + E7 * k7[i]);
    }
    DpStep { x: xn, k7, err }
}

/// Scaled RMS norm of a local error estimate (<= 1 means accept).
#[inline]
pub fn error_norm(err: &State, x0: &State, x1: &State, rtol: f64, atol: f64) -> f64 {
    let mut s = 0.0;
    for i in 0..NX {
        let sc = atol + rtol * x0[i].abs().max(x1[i].abs());
        let r = err[i] / sc;
        s += r * r;
    }
    (s / NX as f64).sqrt()
}

/// Step-size factor of the PI controller (Hairer-Wanner, order 5 error estimate).
#[inline]
pub fn pi_factor(err: f64, err_prev: f64) -> f64 {
    const SAFETY: f64 = 0.9;
    const ALPHA: f64 = 0.7 / 5.0;
    const BETA: f64 = 0.4 / 5.0;
    if err == 0.0 {
        return 5.0;
    }
    let fac = SAFETY * err.powf(-ALPHA) * err_prev.max(1e-4).powf(BETA);
    fac.clamp(0.2, 5.0)
}

/// ROS34PW2 (Rang and Angermann, BIT 45, 2005): 4 stages, order 3 for any approximation of the
/// Jacobian (a W-method), embedded order 2, L-stable and stiffly accurate. `ROSW_GAMMA` is the
/// diagonal of its stage table, so every stage solves with the same matrix `I / (h gamma) - J`.
pub const ROSW_GAMMA: f64 = 4.358_665_215_084_590_0e-1;
/// The published tableau (alpha_ij, gamma_ij, b_i, embedded b_i), kept to check the
/// transformed coefficients below (see the tests).
pub const ROSW_ALPHA: [[f64; 4]; 4] = [
    [0.0; 4],
    [8.717_330_430_169_180_1e-1, 0.0, 0.0, 0.0],
    [
        8.445_706_001_536_942_3e-1,
        -1.129_906_423_648_418_5e-1,
        0.0,
        0.0,
    ],
    [0.0, 0.0, 1.0, 0.0],
];
/// Off-diagonal stage table gamma_ij of ROS34PW2 (the diagonal is [`ROSW_GAMMA`]).
pub const ROSW_GAMMA_TABLE: [[f64; 4]; 4] = [
    [0.0; 4],
    [-8.717_330_430_169_180_1e-1, 0.0, 0.0, 0.0],
    [
        -9.033_805_701_304_408_2e-1,
        5.418_067_238_809_532_6e-2,
        0.0,
        0.0,
    ],
    [
        2.421_238_070_609_534_6e-1,
        -1.223_250_583_904_514_7,
        5.452_602_553_351_021_4e-1,
        0.0,
    ],
];
/// Weights b_i of ROS34PW2 (order 3).
pub const ROSW_B: [f64; 4] = [
    2.421_238_070_609_534_6e-1,
    -1.223_250_583_904_514_7,
    1.545_260_255_335_102_0,
    4.358_665_215_084_590_0e-1,
];
/// Embedded weights of ROS34PW2 (order 2).
pub const ROSW_B_HAT: [f64; 4] = [
    3.781_090_314_581_936_9e-1,
    -9.604_229_221_242_317_8e-2,
    5.0e-1,
    2.179_332_607_542_295_0e-1,
];

// Transformed coefficients (Hairer-Wanner IV.7, (7.25)): with U = Gamma K,
// a = alpha Gamma^-1, c = diag(1/gamma) - Gamma^-1, m = b Gamma^-1, e = (b - b_hat) Gamma^-1;
// computed in 40-digit arithmetic and checked against the tableau in the tests.
const RA21: f64 = 2.0;
const RA31: f64 = 1.419_217_317_455_764_65;
const RA32: f64 = -2.592_322_116_729_697_137_8e-1;
const RA41: f64 = 4.184_760_482_319_160_731_2;
const RA42: f64 = -2.851_920_173_554_959_137e-1;
const RA43: f64 = 2.294_280_360_279_041_716_7;
const RC21: f64 = -4.588_560_720_558_083_486_1;
const RC31: f64 = -4.184_760_482_319_160_731_2;
const RC32: f64 = 2.851_920_173_554_959_137e-1;
const RC41: f64 = -6.368_179_200_128_357_763_5;
const RC42: f64 = -6.795_620_944_466_836_184_4;
const RC43: f64 = 2.870_098_604_331_056_089_2;
// m = (RA41, RA42, RA43, 1): the method is stiffly accurate (x1 = Y4 + U4).
const RE1: f64 = 2.777_499_476_479_681_103_8e-1;
const RE2: f64 = -1.403_239_895_175_999_024_2;
const RE3: f64 = 1.772_630_127_667_550_745_2;
const RE4: f64 = 0.5;

/// Result of one Rosenbrock-W step.
#[derive(Debug, Clone, Copy)]
pub struct RoswStep {
    /// 3rd-order solution at `t + h`.
    pub x: State,
    /// Local error estimate (3rd minus embedded 2nd order).
    pub err: State,
}

/// One ROS34PW2 step of size `h` from `x` with `k1 = f(x)`. `solve(r)` must return `u` with
/// `(I / (h ROSW_GAMMA) - J) u = r` for a fixed approximation `J` of the Jacobian of `f` (any
/// `J` keeps order 3; a `J` that captures the stiff modes makes the step stable for them).
/// Four evaluations of `f` (the first given) and four solves.
#[inline]
pub fn rosw_step<F: Fn(&State) -> State, S: Fn(&State) -> State>(
    f: &F,
    solve: &S,
    x: &State,
    k1: &State,
    h: f64,
) -> RoswStep {
    let ih = 1.0 / h;
    let u1 = solve(k1);
    let mut y = [0.0; NX];
    let mut r = [0.0; NX];
    for i in 0..NX {
        y[i] = x[i] + RA21 * u1[i];
    }
    let f2 = f(&y);
    for i in 0..NX {
        r[i] = f2[i] + ih * (RC21 * u1[i]);
    }
    let u2 = solve(&r);
    for i in 0..NX {
        y[i] = x[i] + RA31 * u1[i] + RA32 * u2[i];
    }
    let f3 = f(&y);
    for i in 0..NX {
        r[i] = f3[i] + ih * (RC31 * u1[i] + RC32 * u2[i]);
    }
    let u3 = solve(&r);
    for i in 0..NX {
        y[i] = x[i] + RA41 * u1[i] + RA42 * u2[i] + RA43 * u3[i];
    }
    let f4 = f(&y);
    for i in 0..NX {
        r[i] = f4[i] + ih * (RC41 * u1[i] + RC42 * u2[i] + RC43 * u3[i]);
    }
    let u4 = solve(&r);
    let mut xn = [0.0; NX];
    let mut err = [0.0; NX];
    for i in 0..NX {
        xn[i] = y[i] + u4[i];
        err[i] = RE1 * u1[i] + RE2 * u2[i] + RE3 * u3[i] + RE4 * u4[i];
    }
    RoswStep { x: xn, err }
}

/// Illinois (modified regula falsi) on `tau in (0, h]` for `g(tau) = 0` with `g(0) = g0 > 0`,
/// `g(h) = g1 <= 0`; stops when `|g| <= tol` (or the bracket cannot shrink). Returns the root and
/// the state there.
/// Generic over the state type `T` (the walker's [`State`], the flight phase's longer one).
pub fn locate_crossing<T: Copy, G: FnMut(f64) -> (f64, T)>(
    mut g: G,
    g0: f64,
    h: f64,
    g1: f64,
    x1: T,
    tol: f64,
) -> (f64, T) {
    let (mut a, mut fa) = (0.0, g0);
    let (mut b, mut fb) = (h, g1);
    let mut best = (h, x1, g1.abs());
    if g1.abs() <= tol {
        return (h, x1);
    }
    let mut side = 0;
    for _ in 0..100 {
        let mut c = b - fb * (b - a) / (fb - fa);
        if !(c > a && c < b) {
            c = 0.5 * (a + b);
        }
        let (fc, xc) = g(c);
        if fc.abs() < best.2 {
            best = (c, xc, fc.abs());
        }
        if fc.abs() <= tol || (b - a) < 1e-16 {
            return (c, xc);
        }
        if fc > 0.0 {
            a = c;
            fa = fc;
            if side == 1 {
                fb *= 0.5;
            }
            side = 1;
        } else {
            b = c;
            fb = fc;
            if side == -1 {
                fa *= 0.5;
            }
            side = -1;
        }
    }
    (best.0, best.1)
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Harmonic oscillators in every slot: the exact solution is known.
    fn osc(x: &State) -> State {
        let mut d = [0.0; NX];
        for i in 0..6 {
            d[i] = x[6 + i];
            d[6 + i] = -(1.0 + i as f64) * x[i];
        }
        d
    }

    fn exact(t: f64) -> State {
        let mut x = [0.0; NX];
        for i in 0..6 {
            let w = (1.0 + i as f64).sqrt();
            x[i] = (w * t).cos();
            x[6 + i] = -w * (w * t).sin();
        }
        x
    }

    fn err_after(h: f64, t: f64, dp: bool) -> f64 {
        let mut x = exact(0.0);
        let n = (t / h).round() as usize;
        for _ in 0..n {
            x = if dp {
                dp_step(&osc, &x, &osc(&x), h).x
            } else {
                rk4_step(&osc, &x, h)
            };
        }
        let e = exact(n as f64 * h);
        (0..NX).map(|i| (x[i] - e[i]).abs()).fold(0.0, f64::max)
    }

    #[test]
    fn rk4_is_fourth_order() {
        let e1 = err_after(0.02, 2.0, false);
        let e2 = err_after(0.01, 2.0, false);
        let ratio = e1 / e2;
        assert!((ratio - 16.0).abs() < 1.5, "ratio {ratio}");
    }

    /// The transformed coefficients used by [`rosw_step`] are those of the published tableau:
    /// `a = alpha Gamma^-1`, `c = diag(1/gamma) - Gamma^-1`, `m = b Gamma^-1`, computed here in
    /// f64 by forward substitution.
    #[test]
    fn rosw_transformed_coefficients_match_the_tableau() {
        let mut g = ROSW_GAMMA_TABLE;
        for (i, row) in g.iter_mut().enumerate() {
            row[i] = ROSW_GAMMA;
        }
        // Gamma^-1 (lower triangular)
        let mut gi = [[0.0; 4]; 4];
        for j in 0..4 {
            for i in j..4 {
                let mut s = if i == j { 1.0 } else { 0.0 };
                for k in j..i {
                    s -= g[i][k] * gi[k][j];
                }
                gi[i][j] = s / g[i][i];
            }
        }
        let a = |i: usize, j: usize| (0..4).map(|k| ROSW_ALPHA[i][k] * gi[k][j]).sum::<f64>();
        let c = |i: usize, j: usize| -gi[i][j];
        let m = |v: &[f64; 4], j: usize| (0..4).map(|k| v[k] * gi[k][j]).sum::<f64>();
        let close = |x: f64, y: f64| (x - y).abs() < 1e-13 * (1.0 + y.abs());
        assert!(close(a(1, 0), RA21));
        assert!(close(a(2, 0), RA31) && close(a(2, 1), RA32));
        assert!(close(a(3, 0), RA41) && close(a(3, 1), RA42) && close(a(3, 2), RA43));
        assert!(close(c(1, 0), RC21));
        assert!(close(c(2, 0), RC31) && close(c(2, 1), RC32));
        assert!(close(c(3, 0), RC41) && close(c(3, 1), RC42) && close(c(3, 2), RC43));
        // stiffly accurate: m = (a_4j, 1)
        let mb: Vec<f64> = (0..4).map(|j| m(&ROSW_B, j)).collect();
        assert!(close(mb[0], RA41) && close(mb[1], RA42) && close(mb[2], RA43));
        assert!(close(mb[3], 1.0));
        let e = [RE1, RE2, RE3, RE4];
        for (j, ej) in e.iter().enumerate() {
            assert!(close(mb[j] - m(&ROSW_B_HAT, j), *ej), "e{j}");
        }
    }

    /// (c I - J)^-1 by Gauss-Jordan for the test systems.
    fn w_solve(j: &[[f64; NX]; NX], c: f64, r: &State) -> State {
        let mut a = [[0.0; NX + 1]; NX];
        for i in 0..NX {
            for k in 0..NX {
                a[i][k] = if i == k { c } else { 0.0 } - j[i][k];
            }
            a[i][NX] = r[i];
        }
        for k in 0..NX {
            let p = (k..NX)
                .max_by(|&x, &y| a[x][k].abs().total_cmp(&a[y][k].abs()))
                .unwrap();
            a.swap(k, p);
            for i in 0..NX {
                if i != k {
                    let f = a[i][k] / a[k][k];
                    for col in k..=NX {
                        a[i][col] -= f * a[k][col];
                    }
                }
            }
        }
        let mut u = [0.0; NX];
        for i in 0..NX {
            u[i] = a[i][NX] / a[i][i];
        }
        u
    }

    fn rosw_err_after(h: f64, t: f64, jac: &[[f64; NX]; NX]) -> f64 {
        let mut x = exact(0.0);
        let n = (t / h).round() as usize;
        let c = 1.0 / (h * ROSW_GAMMA);
        for _ in 0..n {
            x = rosw_step(&osc, &|r: &State| w_solve(jac, c, r), &x, &osc(&x), h).x;
        }
        let e = exact(n as f64 * h);
        (0..NX).map(|i| (x[i] - e[i]).abs()).fold(0.0, f64::max)
    }

    /// Third order whatever the Jacobian approximation (the W-method property): the exact
    /// Jacobian of the oscillators, none (J = 0), and a wrong one.
    #[test]
    fn rosenbrock_w_is_third_order_for_any_jacobian() {
        let mut exact_j = [[0.0; NX]; NX];
        for i in 0..6 {
            exact_j[i][6 + i] = 1.0;
            exact_j[6 + i][i] = -(1.0 + i as f64);
        }
        let mut wrong = exact_j;
        for i in 0..6 {
            wrong[6 + i][6 + i] = -3.0;
            wrong[6 + i][i] *= 0.5;
        }
        for jac in [exact_j, [[0.0; NX]; NX], wrong] {
            let ratio = rosw_err_after(0.02, 2.0, &jac) / rosw_err_after(0.01, 2.0, &jac);
            assert!(ratio > 6.5 && ratio < 10.0, "ratio {ratio}");
        }
    }

    /// L-stable: a stiff linear decay is damped in one large step (the stability function
    /// vanishes like 1/z as z = h lambda -> -inf), where RK4 explodes.
    #[test]
    fn rosenbrock_w_damps_a_stiff_mode_in_one_step() {
        let lam = -1e6;
        let f = |x: &State| {
            let mut d = [0.0; NX];
            for i in 0..NX {
                d[i] = lam * x[i];
            }
            d
        };
        let mut jac = [[0.0; NX]; NX];
        for (i, row) in jac.iter_mut().enumerate() {
            row[i] = lam;
        }
        let h = 0.01;
        let x0 = [1.0; NX];
        let s = rosw_step(
            &f,
            &|r: &State| w_solve(&jac, 1.0 / (h * ROSW_GAMMA), r),
            &x0,
            &f(&x0),
            h,
        );
        let z = (h * lam).abs();
        assert!(s.x.iter().all(|v| v.abs() < 10.0 / z), "{:?}", s.x);
        assert!(rk4_step(&f, &x0, h)[0].abs() > 1e6);
    }

    #[test]
    fn dormand_prince_is_fifth_order() {
        let e1 = err_after(0.04, 2.0, true);
        let e2 = err_after(0.02, 2.0, true);
        let ratio = e1 / e2;
        assert!(ratio > 25.0 && ratio < 40.0, "ratio {ratio}");
    }
}
