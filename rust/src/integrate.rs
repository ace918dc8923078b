//! One-step integrators of the single-support phase: classic RK4 and adaptive Dormand-Prince 5(4).
//!
//! Both are written over the first-order state `x = (q, q')` (12 entries) and take a closure for
//! `x' = f(x)`, so that event location can re-integrate a fraction of a step with exactly the same
//! scheme (the located event is exact with respect to the discrete flow, not an interpolant).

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

/// Illinois (modified regula falsi) on `tau in (0, h]` for `g(tau) = 0` with `g(0) = g0 > 0`,
/// `g(h) = g1 <= 0`; stops when `|g| <= tol` (or the bracket cannot shrink). Returns the root and
/// the state there.
pub fn locate_crossing<G: FnMut(f64) -> (f64, State)>(
    mut g: G,
    g0: f64,
    h: f64,
    g1: f64,
    x1: State,
    tol: f64,
) -> (f64, State) {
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

    #[test]
    fn dormand_prince_is_fifth_order() {
        let e1 = err_after(0.04, 2.0, true);
        let e2 = err_after(0.02, 2.0, true);
        let ratio = e1 / e2;
        assert!(ratio > 25.0 && ratio < 40.0, "ratio {ratio}");
    }
}
