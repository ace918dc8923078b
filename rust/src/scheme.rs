//! The integration schemes as [`crate::Walker::integrate`] drives them: one accepted step from a
//! state, and the same scheme's shortened step for event location.
//!
//! Each [`crate::Integrator`] is one implementation of the crate-private trait `Scheme`, so the
//! integrate loop is monomorphised per scheme (each carries only its own per-step data). RK4 and
//! Dormand-Prince do exactly the arithmetic they did inline before (bit for bit); the
//! Rosenbrock-W scheme adds the W matrix of [`crate::wmatrix`] on the graded grid of
//! [`crate::Integrator::RosenbrockW`].

use crate::control::NeckDrive;
use crate::dynamics::Dynamics;
use crate::integrate::{
    dp_step, error_norm, pi_factor, rk4_step_with_k1, rosw_step, State, NX, ROSW_GAMMA,
};
use crate::model::{Model, NQ};
use crate::walker::WalkerState;
use crate::wmatrix::{neck_saturated, LinearForces, WFactor};

/// One integration scheme.
pub(crate) trait Scheme {
    /// What one step computes at its start `x0` and the event location reuses.
    type Data;
    /// The step's data at `x0`; `k1` is `f(x0)` when the previous step provided it (FSAL).
    fn begin(&self, d: &Dynamics, x0: &State, k1: Option<State>) -> Self::Data;
    /// One accepted step from `x0` (the adaptive scheme updates `st.h_adaptive`, `st.err_prev`):
    /// its size and end state. `remaining` (s, > 0, infinite without a control period) is the
    /// time left in the caller's period: a step that would end more than `WalkerParams::dt`
    /// past it is shortened to end on it ([`fit_to_period`]), so a control period ends at most
    /// one RK4 step late, whatever the scheme's step.
    fn step(
        &self,
        d: &Dynamics,
        st: &mut WalkerState,
        x0: &State,
        data: &Self::Data,
        remaining: f64,
    ) -> (f64, State);
    /// The same scheme's step of size `tau` from `x0` (event location).
    fn partial(&self, d: &Dynamics, x0: &State, data: &Self::Data, tau: f64) -> State;
    /// `f` at the end of the last accepted step, when the scheme computed it.
    fn fsal(&self, _data: &Self::Data) -> Option<State> {
        None
    }
}

/// The step `h` (s) fitted to a control period with `remaining` seconds left: `h` itself unless
/// it would end more than `slack` (s) past the period, else `remaining`. RK4 at `dt` with
/// `slack = dt` is never shortened, so its grid stays anchored at the last heel strike and a
/// control loop holding the walker's own neck law reproduces the free walker bit for bit; the
/// long steps of the adaptive and Rosenbrock-W schemes are cut at the period's end instead of
/// stretching it (a 2 ms period under 5 ms steps would otherwise last 5 ms).
#[inline]
pub(crate) fn fit_to_period(h: f64, remaining: f64, slack: f64) -> f64 {
    if h > remaining + slack {
        remaining
    } else {
        h
    }
}

/// Classic RK4 with a fixed step (s). Its step is never cut at a control period's end
/// ([`fit_to_period`] with a slack of one step).
pub(crate) struct Rk4Scheme(pub f64);

impl Scheme for Rk4Scheme {
    type Data = State;
    #[inline]
    fn begin(&self, d: &Dynamics, x0: &State, k1: Option<State>) -> State {
        k1.unwrap_or_else(|| d.rhs(x0))
    }
    #[inline]
    fn step(
        &self,
        d: &Dynamics,
        _st: &mut WalkerState,
        x0: &State,
        k1: &State,
        _remaining: f64,
    ) -> (f64, State) {
        (self.0, self.partial(d, x0, k1, self.0))
    }
    #[inline]
    fn partial(&self, d: &Dynamics, x0: &State, k1: &State, tau: f64) -> State {
        rk4_step_with_k1(&|x: &State| d.rhs(x), x0, k1, tau)
    }
}

/// Adaptive Dormand-Prince 5(4) with the PI controller.
pub(crate) struct DpScheme {
    pub rtol: f64,
    pub atol: f64,
    pub h_max: f64,
}

/// `f(x0)` and, after the step, `f(x1)` (the first stage of the next step).
pub(crate) struct DpData {
    k1: State,
    k7: std::cell::Cell<Option<State>>,
}

impl Scheme for DpScheme {
    type Data = DpData;
    #[inline]
    fn begin(&self, d: &Dynamics, x0: &State, k1: Option<State>) -> DpData {
        DpData {
            k1: k1.unwrap_or_else(|| d.rhs(x0)),
            k7: std::cell::Cell::new(None),
        }
    }
    #[inline]
    fn step(
        &self,
        d: &Dynamics,
        st: &mut WalkerState,
        x0: &State,
        data: &DpData,
        remaining: f64,
    ) -> (f64, State) {
        let f = |x: &State| d.rhs(x);
        let (rtol, atol, h_max) = (self.rtol, self.atol, self.h_max);
        let h_natural = st.h_adaptive.min(h_max);
        let mut h = fit_to_period(h_natural, remaining, d.params.dt);
        let cut = h < h_natural;
        let err_prev = st.err_prev;
        let mut tries = 0;
        loop {
            let s = dp_step(&f, x0, &data.k1, h);
            let err = error_norm(&s.err, x0, &s.x, rtol, atol);
            tries += 1;
            if err <= 1.0 || h < 1e-9 || tries > 60 {
                // a non-finite err (NaN) lands here through `h` shrinking: keep going
                let fac = if err.is_finite() {
                    pi_factor(err, err_prev)
                } else {
                    0.2
                };
                st.err_prev = err.max(1e-4);
                st.h_adaptive = (h * fac).min(h_max);
                if cut && tries == 1 {
                    // a step cut at a period's end says nothing against the natural one
                    st.h_adaptive = st.h_adaptive.max(h_natural);
                }
                data.k7.set(Some(s.k7));
                return (h, s.x);
            }
            if !err.is_finite() {
                h *= 0.2;
            } else {
                h *= pi_factor(err, err_prev).min(1.0);
            }
        }
    }
    #[inline]
    fn partial(&self, d: &Dynamics, x0: &State, data: &DpData, tau: f64) -> State {
        dp_step(&|x: &State| d.rhs(x), x0, &data.k1, tau).x
    }
    fn fsal(&self, data: &DpData) -> Option<State> {
        data.k7.get()
    }
}

/// ROS34PW2 on the graded grid: the step after `step_time` seconds of stance is
/// `min(h, step_time + h_first)`, i.e. `h_first, 2 h_first, 4 h_first, ...` up to `h` (the
/// doubling sequence from each heel strike, a function of the time since it alone).
///
/// A saturable set-point law (the env's `setpoint` and `residual` modes) adds one rule: while a
/// joint is at its torque limit at the step's start or end, the step is `dt` instead (redone
/// if the full step ended saturated). The clamp is a kink in the forces: a joint that leaves
/// saturation inside a long step would bring back the stiff PD mode that the step's W matrix,
/// built without that joint's gains, does not damp (measured: without the rule 3 and 6 of 24
/// saturating env episodes fall where fine RK4 does, with it 24 and 23;
/// `tests/rosenbrock_env.rs`).
pub(crate) struct RoswScheme {
    h: f64,
    h_first: f64,
    /// The linear forces when they do not depend on the state (toe pushing), else `None`.
    lin: Option<LinearForces>,
    /// The largest step while a neck joint is saturated ([`neck_saturated`]) at a step's start
    /// or end: `WalkerParams::dt` (RK4's step).
    h_free: f64,
    /// The drive can saturate (a set-point law with a finite limit, Model B).
    guard: bool,
}

impl RoswScheme {
    /// The scheme for dynamics `d` with largest step `h` and first step `h_first` (s).
    pub(crate) fn new(d: &Dynamics, h: f64, h_first: f64) -> Self {
        RoswScheme {
            h,
            h_first: h_first.min(h),
            lin: LinearForces::constant(d.model, &d.neck, &d.params),
            h_free: d.params.dt.min(h),
            guard: d.model == Model::B
                && matches!(&d.neck, NeckDrive::SetPoint(_, s) if s.limit.iter().any(|v| v.is_finite())),
        }
    }

    #[inline]
    fn solve_step(&self, d: &Dynamics, x0: &State, data: &RoswData, h: f64) -> State {
        match WFactor::new(d.model, &data.m, &data.lin, 1.0 / (h * ROSW_GAMMA)) {
            Some(wf) => {
                rosw_step(
                    &|x: &State| d.rhs(x),
                    &|r: &State| wf.solve(r),
                    x0,
                    &data.k1,
                    h,
                )
                .x
            }
            // a singular W matrix: the step fails (the walker's envelope check ends it)
            None => [f64::NAN; NX],
        }
    }
}

/// `f(x0)`, `M(q0)` and the linear part of the generalized forces at `x0`.
pub(crate) struct RoswData {
    k1: State,
    m: [[f64; NQ]; NQ],
    lin: LinearForces,
    /// A neck joint is saturated at `x0` ([`neck_saturated`]).
    free: bool,
}

impl Scheme for RoswScheme {
    type Data = RoswData;
    #[inline]
    fn begin(&self, d: &Dynamics, x0: &State, _k1: Option<State>) -> RoswData {
        let (k1, m) = d.rhs_and_mass(x0);
        let mut q = [0.0; NQ];
        let mut qd = [0.0; NQ];
        q.copy_from_slice(&x0[..NQ]);
        qd.copy_from_slice(&x0[NQ..]);
        let p = &d.params;
        let lin = match self.lin {
            Some(l) => l.toe_pushing(LinearForces::toe_pushes(&q, &qd, p), p),
            None => LinearForces::new(d.model, &d.neck, &q, &qd, p),
        };
        let free = self.guard && neck_saturated(d.model, &d.neck, &q, &qd);
        RoswData { k1, m, lin, free }
    }
    #[inline]
    fn step(
        &self,
        d: &Dynamics,
        st: &mut WalkerState,
        x0: &State,
        data: &RoswData,
        remaining: f64,
    ) -> (f64, State) {
        let h = fit_to_period(
            (st.step_time + self.h_first).min(self.h),
            remaining,
            d.params.dt,
        );
        let x1 = self.solve_step(d, x0, data, h);
        if self.guard && h > self.h_free {
            let free_at_end = || {
                let (mut q, mut qd) = ([0.0; NQ], [0.0; NQ]);
                q.copy_from_slice(&x1[..NQ]);
                qd.copy_from_slice(&x1[NQ..]);
                neck_saturated(d.model, &d.neck, &q, &qd)
            };
            if data.free || free_at_end() {
                return (self.h_free, self.solve_step(d, x0, data, self.h_free));
            }
        }
        (h, x1)
    }
    #[inline]
    fn partial(&self, d: &Dynamics, x0: &State, data: &RoswData, tau: f64) -> State {
        self.solve_step(d, x0, data, tau)
    }
}

/// Whether the neck torques of `neck` are a linear law in the physics, with nothing held added
/// to it: the paper's PD, a law, a set-point action (moved references, scaled gains, a
/// saturation); what [`crate::Integrator::Auto`] resolves on. Held torques (the `torque` mode,
/// a `residual` action's offsets) and a feedback closure are not: the W matrix has no gains for
/// them, and a large held torque on the light neck makes the configuration dependence of
/// `M^-1 Q`, which the W matrix leaves out, stiff (measured: 25-50 N m offsets put the
/// 5 ms steps 0.2 m off fine RK4 after 25 walking steps; `tests/rosenbrock_env.rs`). Model A
/// has none to speak of (its neck is rigid) and counts as `true`.
pub fn neck_is_linear_law(model: Model, neck: &NeckDrive) -> bool {
    model == Model::A
        || match neck {
            NeckDrive::External(_) | NeckDrive::Feedback(_) => false,
            NeckDrive::SetPoint(_, s) => s.offset == [0.0, 0.0],
            NeckDrive::PaperPd | NeckDrive::Law(_) => true,
        }
}
