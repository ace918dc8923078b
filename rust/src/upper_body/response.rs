//! The response of the cart upper-body model to a cart velocity jump (the paper's 1.2 -> 1.0 m/s
//! impulse): cart force, power and work, linear (state space) and nonlinear (impulsive map, then
//! RK4 with the work integrals carried in the state).

use nalgebra::{DMatrix, DVector};
use serde::{Deserialize, Serialize};

use super::{n_angles, CartModel, StateSpace, OUT_FORCE, OUT_HEAD};
use crate::error::{HeadstabError, Result};

/// The response to a cart velocity jump `v0 -> v1` (m/s) at `t = 0` from the upright
/// equilibrium: time series of the cart force and power after the jump, and the cart's work.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ImpulseResponse {
    /// Velocity before the jump (m/s).
    pub v0: f64,
    /// Velocity after the jump (m/s).
    pub v1: f64,
    /// Sample times after the jump (s).
    pub t: Vec<f64>,
    /// Cart force f_t (N) at the samples (the impulsive part excluded).
    pub force: Vec<f64>,
    /// Cart power f_t p' (W) at the samples.
    pub power: Vec<f64>,
    /// Head angle (rad) at the samples.
    pub head: Vec<f64>,
    /// Impulse (N s) of the cart on the upper body during the jump.
    pub impulse: f64,
    /// Work (J) of the cart during the jump: impulse times the mean of v0 and v1.
    pub work_impulsive: f64,
    /// Work (J) of the cart after the jump: the integral of the power (nonlinear model: integrated
    /// with the state; linear model: trapezoid on the samples).
    pub work_continuous: f64,
    /// Total work of the cart (J): impulsive plus continuous.
    pub work_total: f64,
    /// Work of the PD torques on the upper body (J) over the response (nonlinear model only;
    /// NaN for the linear one).
    pub work_torques: f64,
    /// Change of kinetic plus gravitational energy (J) from just before the jump to the end.
    pub energy_change: f64,
}

/// The sampled part of a response: times (s), cart force (N), cart power (W), head angle (rad).
struct Series {
    t: Vec<f64>,
    force: Vec<f64>,
    power: Vec<f64>,
    head: Vec<f64>,
}

impl ImpulseResponse {
    /// Assemble a response: the impulsive work is the impulse times the mean of the two
    /// velocities (the velocity is linear in the impulse during the jump).
    fn new(
        v0: f64,
        v1: f64,
        s: Series,
        impulse: f64,
        work_continuous: f64,
        work_torques: f64,
        energy_change: f64,
    ) -> Self {
        let work_impulsive = impulse * 0.5 * (v0 + v1);
        ImpulseResponse {
            v0,
            v1,
            t: s.t,
            force: s.force,
            power: s.power,
            head: s.head,
            impulse,
            work_impulsive,
            work_continuous,
            work_total: work_impulsive + work_continuous,
            work_torques,
            energy_change,
        }
    }
}

fn rk4_lin(a: &DMatrix<f64>, x: &DVector<f64>, h: f64) -> DVector<f64> {
    let k1 = a * x;
    let k2 = a * (x + &k1 * (0.5 * h));
    let k3 = a * (x + &k2 * (0.5 * h));
    let k4 = a * (x + &k3 * h);
    x + (k1 + k2 * 2.0 + k3 * 2.0 + k4) * (h / 6.0)
}

fn check_jump(v0: f64, v1: f64, duration: f64, dt: f64) -> Result<()> {
    if !(v0.is_finite() && v1.is_finite()) {
        return Err(HeadstabError::arg("v0", "velocities must be finite"));
    }
    if !(duration.is_finite() && duration > 0.0) {
        return Err(HeadstabError::arg("duration", "must be finite and > 0"));
    }
    if !(dt.is_finite() && dt > 0.0 && dt <= 1e-3) {
        return Err(HeadstabError::arg(
            "dt",
            "must lie in (0, 1e-3] s (stiff neck mode)",
        ));
    }
    Ok(())
}

fn trapezoid(t: &[f64], y: &[f64]) -> f64 {
    (1..t.len())
        .map(|k| 0.5 * (y[k] + y[k - 1]) * (t[k] - t[k - 1]))
        .sum()
}

/// The velocity-jump response of the linear system `ss` (cart velocity `v0 -> v1` at `t = 0`),
/// integrated by RK4 at step `dt` (s) for `duration` s. The jump is the impulse `p'' = (v1 - v0)
/// delta(t)`: the state jumps by `B (v1 - v0)` and `f_t` carries the impulse `D_f (v1 - v0)`.
pub fn impulse_response_linear(
    ss: &StateSpace,
    v0: f64,
    v1: f64,
    duration: f64,
    dt: f64,
) -> Result<ImpulseResponse> {
    check_jump(v0, v1, duration, dt)?;
    let dv = v1 - v0;
    let mut x = &ss.b * dv;
    let steps = (duration / dt).round() as usize;
    let (mut t, mut force, mut power, mut head) = (vec![], vec![], vec![], vec![]);
    for k in 0..=steps {
        let f = (ss.c.row(OUT_FORCE) * &x)[0];
        t.push(k as f64 * dt);
        force.push(f);
        power.push(f * (v0 + x[1]));
        head.push((ss.c.row(OUT_HEAD) * &x)[0]);
        if k < steps {
            x = rk4_lin(&ss.a, &x, dt);
        }
    }
    let work_continuous = trapezoid(&t, &power);
    let series = Series {
        t,
        force,
        power,
        head,
    };
    let impulse = ss.d[OUT_FORCE] * dv;
    Ok(ImpulseResponse::new(
        v0,
        v1,
        series,
        impulse,
        work_continuous,
        f64::NAN,
        f64::NAN,
    ))
}

/// The velocity-jump response of the nonlinear cart model: the jump is the impulsive map
/// `M Delta u' = -b (v1 - v0)` (only the hip force is impulsive), then RK4 at `dt` for
/// `duration` s with `p'' = 0`. Also returns the torque work and the energy change, so that
/// `work_total + work_torques = energy_change` can be checked.
pub fn impulse_response_nonlinear(
    cart: &CartModel,
    v0: f64,
    v1: f64,
    duration: f64,
    dt: f64,
) -> Result<ImpulseResponse> {
    check_jump(v0, v1, duration, dt)?;
    let n = n_angles(cart.model);
    let dim = cart.dim();
    let mut x = vec![0.0; dim];
    x[1] = v0;
    let e_before = cart.energy(&x);
    let (mm, b) = cart.mass_and_coupling(&vec![0.0; n]);
    let dv = v1 - v0;
    let du = mm
        .cholesky()
        .ok_or_else(|| HeadstabError::arg("params", "cart mass matrix not positive definite"))?
        .solve(&(-b * dv));
    let (m, c) = cart.chain();
    let mut impulse = 0.0;
    for k in 0..3 {
        let mut dx = dv;
        for j in 0..n {
            dx += c[k][j] * du[j];
        }
        impulse += m[k] * dx;
    }
    x[1] = v1;
    for j in 0..n {
        x[3 + 2 * j] = du[j];
    }
    let steps = (duration / dt).round() as usize;
    let (mut t, mut force, mut power, mut head) = (vec![], vec![], vec![], vec![]);
    // the state extended by the two work integrals (cart, torques), integrated in the same RK4
    // stages so that the energy balance holds to the integrator's order
    let f = |y: &[f64]| -> Result<(Vec<f64>, f64)> {
        let (mut d, ft) = cart.derivative(&y[..dim], 0.0)?;
        d.push(ft * y[1]);
        d.push(cart.torque_power(&y[..dim]));
        Ok((d, ft))
    };
    let mut y = x.clone();
    y.extend([0.0, 0.0]);
    let ny = y.len();
    for k in 0..=steps {
        let (_, ft) = f(&y)?;
        t.push(k as f64 * dt);
        force.push(ft);
        power.push(ft * y[1]);
        head.push(y[cart.head_index()]);
        if k < steps {
            let (k1, _) = f(&y)?;
            let y2: Vec<f64> = (0..ny).map(|i| y[i] + 0.5 * dt * k1[i]).collect();
            let (k2, _) = f(&y2)?;
            let y3: Vec<f64> = (0..ny).map(|i| y[i] + 0.5 * dt * k2[i]).collect();
            let (k3, _) = f(&y3)?;
            let y4: Vec<f64> = (0..ny).map(|i| y[i] + dt * k3[i]).collect();
            let (k4, _) = f(&y4)?;
            for i in 0..ny {
                y[i] += dt / 6.0 * (k1[i] + 2.0 * k2[i] + 2.0 * k3[i] + k4[i]);
            }
        }
    }
    let energy_change = cart.energy(&y[..dim]) - e_before;
    let series = Series {
        t,
        force,
        power,
        head,
    };
    Ok(ImpulseResponse::new(
        v0,
        v1,
        series,
        impulse,
        y[dim],
        y[dim + 1],
        energy_change,
    ))
}
