//! One walker in time: single support integrated with event location, the heel-strike map, and the
//! step-to-step (Poincare) map on the paper's 12-entry pre-impact section (MODEL.md sections 5-7).

use std::sync::atomic::{AtomicU64, Ordering};

use serde::{Deserialize, Serialize};

use crate::control::NeckDrive;
use crate::dynamics::Dynamics;
use crate::error::{HeadstabError, Result};
use crate::events::{
    apply_toe_off_impulse, check_fall, check_fall_on, leg_exchange, past_clearance,
    within_envelope, Fall, FallReason, HeelStrikeInfo,
};
use crate::fastmath::sin_cos;
use crate::integrate::{locate_crossing, State, NX};
use crate::model::{
    gravitational_energy, height_above_ground, kinetic_energy, skeleton, swing_toe_height,
    swing_toe_height_rate, swing_toe_height_rate_on, Model, LP, NQ, PHI, THETA, V2,
};
use crate::params::{Integrator, WalkerParams};
use crate::scheme::{neck_is_linear_law, DpScheme, Rk4Scheme, RoswScheme, Scheme};
use crate::section::NXI;
use crate::terrain::SlopeSource;
use crate::trajectory::Trajectory;

/// The complete state of one walker between integration steps.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct WalkerState {
    /// Generalized coordinates (Model B layout; Model A keeps gamma = beta = alpha).
    pub q: [f64; NQ],
    /// Generalized velocities.
    pub qd: [f64; NQ],
    /// Time since the start of the simulation (s).
    pub time: f64,
    /// Time since the last heel strike (s).
    pub step_time: f64,
    /// Slope (rad, uphill > 0) of the ground under the stance toe.
    pub slope: f64,
    /// World position of the stance toe (m).
    pub stance_toe: V2,
    /// Walking steps (heel strikes) completed.
    pub steps: u64,
    /// The swing toe was above the ground at the last sample (heel strike armed).
    pub toe_above: bool,
    /// The toe force clamped to zero at some sample of the current step.
    pub liftoff: bool,
    /// Largest stance-leg extension beyond rest length in the current step (m).
    pub max_extension: f64,
    /// Next trial step of the adaptive integrator (s).
    pub h_adaptive: f64,
    /// Error norm of the adaptive integrator's last accepted step (its PI controller's memory;
    /// 1 at the start of each stance).
    #[serde(default = "one")]
    pub err_prev: f64,
    /// Height (m) of the swing toe above the ground line when `theta` passed the clearance
    /// threshold `theta_c` upwards in the current step (linear in `theta` between the two
    /// integration samples around it); `None` before that. A diagnostic of the scuff rule (MODEL.md
    /// section 5): a toe above the ground there and still descending strikes early. Recorded by
    /// pinned single support only (not by the flight phase).
    #[serde(default)]
    pub clearance_height: Option<f64>,
    /// The watch on the swing toe's first trough past `theta_c` in the current step
    /// ([`WalkerState::clearance_trough`]).
    #[serde(default)]
    pub toe_trough: ToeTrough,
}

impl WalkerState {
    /// The swing toe's first trough past the clearance threshold in the current step: the lowest
    /// height (m) above the ground line of the toe, above the ground since `theta` passed
    /// `theta_c` (or since it came up after it), before its height first rises again. Located by
    /// the parabola through the three integration samples around the lowest one. `None` while
    /// the height has not risen again, or when it never does before the step ends (a toe that
    /// keeps coming down to its heel strike has no trough).
    ///
    /// The scuff rule's second margin (MODEL.md section 5): a trough that reaches the ground is
    /// a heel strike there, early in the swing. [`WalkerState::clearance_height`] says whether
    /// the toe is above the ground at `theta_c`; this says by how much a toe above it then
    /// misses the ground on its way down. Recorded by pinned single support only.
    pub fn clearance_trough(&self) -> Option<f64> {
        match self.toe_trough {
            ToeTrough::Found(h) => Some(h),
            _ => None,
        }
    }
}

/// The watch on the swing toe's first trough past `theta_c` ([`WalkerState::clearance_trough`]),
/// advanced at every integration sample of single support. Samples are `(t, h)`: time since the
/// heel strike (s) and the toe's height (m).
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
pub enum ToeTrough {
    /// The toe has not yet been above the ground with `theta > theta_c`.
    #[default]
    Waiting,
    /// Following the toe above the ground.
    Following {
        /// The sample before `last`.
        prev: (f64, f64),
        /// The last sample.
        last: (f64, f64),
        /// Some sample was lower than the one before it.
        descending: bool,
    },
    /// The height rose again after coming down: the lowest height reached (m).
    Found(f64),
}

impl ToeTrough {
    /// The watch started at the sample pair `(s0, s1)` whose move passes `theta_c` with the
    /// toe above the ground there, or at the first sample `s1` past `theta_c` with the toe above
    /// it (`s0 = s1`).
    fn start(s0: (f64, f64), s1: (f64, f64)) -> Self {
        ToeTrough::Following {
            prev: s0,
            last: s1,
            descending: s1.1 < s0.1,
        }
    }

    /// The watch after the sample `s`.
    fn after_sample(self, s: (f64, f64)) -> Self {
        match self {
            ToeTrough::Following {
                prev,
                last,
                descending,
            } => {
                if s.1 > last.1 && descending {
                    ToeTrough::Found(parabola_low(prev, last, s))
                } else {
                    ToeTrough::Following {
                        prev: last,
                        last: s,
                        descending: descending || s.1 < last.1,
                    }
                }
            }
            other => other,
        }
    }
}

/// The lowest value of the parabola through three samples `(t, h)` whose middle one is the
/// lowest; the middle value where they are collinear or not in time order.
fn parabola_low(a: (f64, f64), b: (f64, f64), c: (f64, f64)) -> f64 {
    let (d1, d2) = (b.0 - a.0, c.0 - b.0);
    if d1 <= 0.0 || d2 <= 0.0 {
        return b.1;
    }
    let curv = ((c.1 - b.1) / d2 - (b.1 - a.1) / d1) / (d1 + d2);
    if !(curv > 0.0 && curv.is_finite()) {
        return b.1;
    }
    // slope at b of p(t) = b.h + s (t - b.t) + curv (t - b.t)^2
    let s = (b.1 - a.1) / d1 + curv * d1;
    b.1 - s * s / (4.0 * curv)
}

fn one() -> f64 {
    1.0
}

/// Time tolerance (s) of [`Walker::integrate`]: a requested duration counts as elapsed when less
/// than this is left (1 ns, far above the rounding of sums of 1 ms steps, far below any step).
pub const GRID_TOL: f64 = 1e-9;

/// Tolerance (m/s) on the swing toe's height rate where [`Walker::locate_graze`] locates the
/// height's minimum in an integration step. The height there is off by about `rate^2 / (2 a)`,
/// `a` the toe's normal acceleration (~10 m/s^2): ~1e-20 m, far below `heel_strike_tol`.
const GRAZE_RATE_TOL: f64 = 1e-9;

/// A completed walking step.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct StepRecord {
    /// 1-based index of the heel strike.
    pub index: u64,
    /// Time of the heel strike (s).
    pub time: f64,
    /// Duration of the single support that ended (s).
    pub period: f64,
    /// Pre-impact state in the paper's order.
    pub xi: [f64; NXI],
    /// Length of the step: distance between the old and new stance toes (m).
    pub step_length: f64,
    /// Horizontal advance of the stance toe (m).
    pub advance: f64,
    /// Slope drawn for the new stance (rad).
    pub next_slope: f64,
    /// The toe force clamped to zero during the step.
    pub liftoff: bool,
    /// Largest leg extension beyond rest length during the step (m).
    pub max_extension: f64,
    /// What the heel-strike map did.
    pub impact: HeelStrikeInfo,
}

/// How an integration call ended.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Advance {
    /// The requested duration elapsed.
    TimeUp,
    /// The state is just before a heel strike (the map is not yet applied).
    PreImpact,
    /// The walker fell.
    Fall(Fall),
}

/// Result of [`Walker::walk`]: the completed steps and the fall that ended it.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct RunOutcome {
    /// Steps completed during the run, in order.
    pub steps: Vec<StepRecord>,
    /// The fall that ended it, if any.
    pub fall: Option<Fall>,
}

/// One walker: its dynamics and the hybrid simulation around them.
#[derive(Debug, Clone)]
pub struct Walker {
    /// Continuous dynamics (model, parameters, neck control).
    pub dynamics: Dynamics,
}

#[inline]
fn pack(q: &[f64; NQ], qd: &[f64; NQ]) -> State {
    let mut x = [0.0; NX];
    x[..NQ].copy_from_slice(q);
    x[NQ..].copy_from_slice(qd);
    x
}

#[inline]
fn unpack(x: &State) -> ([f64; NQ], [f64; NQ]) {
    let mut q = [0.0; NQ];
    let mut qd = [0.0; NQ];
    q.copy_from_slice(&x[..NQ]);
    qd.copy_from_slice(&x[NQ..]);
    (q, qd)
}

impl Walker {
    /// A walker of `model` with validated `params` and neck control `neck`.
    pub fn new(model: Model, params: WalkerParams, neck: NeckDrive) -> Result<Self> {
        Ok(Walker {
            dynamics: Dynamics::new(model, params, neck)?,
        })
    }

    /// The paper's walker: Model A (rigid neck) or Model B (PD head stabilization), default gains.
    pub fn paper(model: Model) -> Self {
        Walker::new(model, WalkerParams::default(), NeckDrive::PaperPd).expect("defaults valid")
    }

    /// Which model.
    pub fn model(&self) -> Model {
        self.dynamics.model
    }

    /// Parameters.
    pub fn params(&self) -> &WalkerParams {
        &self.dynamics.params
    }

    /// Replace the neck control (e.g. a new held action).
    pub fn set_neck(&mut self, neck: NeckDrive) {
        self.dynamics.neck = neck;
    }

    /// Kinetic plus gravitational energy (J), gravity measured in the world frame.
    pub fn mechanical_energy(&self, st: &WalkerState) -> f64 {
        let p = self.params();
        kinetic_energy(&st.q, &st.qd, p)
            + gravitational_energy(&st.q, p)
            + p.total_mass() * p.g * st.stance_toe[1]
    }

    /// Apply the heel-strike map (toe-off impulse, leg exchange) to a pre-impact state and start
    /// the new stance on ground of slope `next_slope`. Counts one walking step.
    pub fn heel_strike(&self, st: &mut WalkerState, next_slope: f64) -> HeelStrikeInfo {
        let p = self.params();
        let model = self.model();
        let mut info = HeelStrikeInfo {
            kinetic_energy_pre: kinetic_energy(&st.q, &st.qd, p),
            ..Default::default()
        };
        if p.toe_off_impulse {
            info.toe_off_impulse = apply_toe_off_impulse(model, &st.q, &mut st.qd, p);
        }
        info.kinetic_energy_after_impulse = kinetic_energy(&st.q, &st.qd, p);
        let (q, qd, toe) = leg_exchange(model, &st.q, &st.qd, p);
        self.start_stance(st, q, qd, toe, next_slope);
        info.toe_displacement = toe;
        info.kinetic_energy_post = kinetic_energy(&st.q, &st.qd, p);
        info
    }

    /// The new stance after a heel strike's leg exchange: the post-impact `(q, q')`, the new
    /// stance toe `toe` (m) from the old one in the old ground-line frame, ground of slope
    /// `next_slope` (rad) under it, the per-step records restarted and one walking step counted.
    /// Shared by [`Walker::heel_strike`] and the flight phase's heel strike.
    pub(crate) fn start_stance(
        &self,
        st: &mut WalkerState,
        q: [f64; NQ],
        qd: [f64; NQ],
        toe: V2,
        next_slope: f64,
    ) {
        let p = self.params();
        st.q = q;
        st.qd = qd;
        st.stance_toe = [st.stance_toe[0] + toe[0], st.stance_toe[1] + toe[1]];
        st.slope = next_slope;
        st.step_time = 0.0;
        st.steps += 1;
        st.toe_above = swing_toe_height(&st.q, st.slope, p) > 0.0;
        st.liftoff = false;
        st.max_extension = st.q[LP] - p.l_p0;
        st.err_prev = 1.0;
        st.clearance_height = None;
        st.toe_trough = ToeTrough::Waiting;
    }

    /// Start of single support on the limit cycle: the pre-impact state `xi` mapped through the
    /// heel strike onto ground of slope `first_slope`. The step counter is reset to zero.
    pub fn start_after_heel_strike(
        &self,
        xi: &[f64; NXI],
        first_slope: f64,
    ) -> Result<WalkerState> {
        let mut st = self.state_from_section(xi)?;
        self.heel_strike(&mut st, first_slope);
        st.steps = 0;
        st.time = 0.0;
        st.stance_toe = [0.0, 0.0];
        Ok(st)
    }

    /// Integrate single support in whole integrator steps until at least `duration` seconds
    /// have elapsed (to [`GRID_TOL`]). Stops early just before a heel strike (located to
    /// `heel_strike_tol` on the toe height, by re-integrating the step; a toe that dips under the
    /// ground and out again inside one step strikes too: MODEL.md section 5, "Grazes") or at a
    /// fall (a state leaving the physical envelope is the fall `Diverged`, the last state inside
    /// kept).
    ///
    /// The integration grid is anchored at the last heel strike whatever the caller's period. A
    /// step that would end more than `dt` past `duration` is cut to end on it
    /// ([`crate::scheme`]'s `fit_to_period`): RK4's steps never are, so under RK4 a control loop
    /// that holds the walker's own neck law (the zero action of the `setpoint` and `residual`
    /// modes) reproduces the free walker bit for bit, the control period ending on the first grid
    /// point at or after it; the long steps of the other schemes end a period at most `dt` late.
    pub fn integrate(
        &self,
        st: &mut WalkerState,
        duration: f64,
        rec: Option<&mut Trajectory>,
    ) -> Result<Advance> {
        match self.integrate_stopping(st, duration, rec, false)? {
            Some(a) => Ok(a),
            None => unreachable!("no lift-off stop requested"),
        }
    }

    /// [`Walker::integrate`], also stopping at a lift-off point when `stop_at_liftoff`: the stance
    /// length reaching `l_p0` from below inside an integration step with `l_p' > 0` and the toe
    /// force clamped to zero (the unilateral toe only), located to `heel_strike_tol` on
    /// `l_p - l_p0`; `Ok(None)` there. This is exactly where the pinned model starts telescoping
    /// beyond rest length; the flight-phase variant ([`crate::flight`]) lets the toe leave the
    /// ground there. A heel strike earlier in the same step wins. Without the stop (or without a
    /// lift-off) the arithmetic is [`Walker::integrate`]'s, bit for bit.
    pub fn integrate_stopping(
        &self,
        st: &mut WalkerState,
        duration: f64,
        rec: Option<&mut Trajectory>,
        stop_at_liftoff: bool,
    ) -> Result<Option<Advance>> {
        let p = self.params();
        let linear_neck = neck_is_linear_law(self.model(), &self.dynamics.neck);
        match p.integrator.resolve(self.model(), linear_neck) {
            Integrator::DormandPrince { rtol, atol, h_max } => {
                let scheme = DpScheme { rtol, atol, h_max };
                self.integrate_with(&scheme, st, duration, rec, stop_at_liftoff)
            }
            Integrator::RosenbrockW { h, h_first } => {
                let scheme = RoswScheme::new(&self.dynamics, h, h_first);
                self.integrate_with(&scheme, st, duration, rec, stop_at_liftoff)
            }
            // `resolve` leaves no `Auto`
            Integrator::Rk4 | Integrator::Auto => {
                self.integrate_with(&Rk4Scheme(p.dt), st, duration, rec, stop_at_liftoff)
            }
        }
    }

    /// [`Walker::integrate`] with one scheme (monomorphised: each scheme's loop carries only its
    /// own per-step data).
    fn integrate_with<S: Scheme>(
        &self,
        scheme: &S,
        st: &mut WalkerState,
        duration: f64,
        mut rec: Option<&mut Trajectory>,
        stop_at_liftoff: bool,
    ) -> Result<Option<Advance>> {
        let p = self.params();
        let d = &self.dynamics;
        let t_end = st.time + duration;
        let slope_sc = sin_cos(st.slope);
        let mut k1_cache: Option<State> = None;
        let mut polls = 0u32;
        loop {
            // Ctrl-C: one relaxed load every 64 integration steps (a walking step at a tiny dt
            // is millions of them); results are unchanged unless a stop was requested
            if polls % 64 == 0 && crate::cancel::requested() {
                return Err(HeadstabError::Interrupted);
            }
            polls = polls.wrapping_add(1);
            let remaining = t_end - st.time;
            if remaining <= GRID_TOL {
                return Ok(Some(Advance::TimeUp));
            }
            let x0 = pack(&st.q, &st.qd);
            let data = scheme.begin(d, &x0, k1_cache.take());
            let (h, x1) = scheme.step(d, st, &x0, &data, remaining);
            if !within_envelope(&x1) {
                // keep the last state inside the envelope: observations stay finite
                return Ok(Some(Advance::Fall(Fall {
                    reason: FallReason::Diverged,
                    forward: st.q[PHI] > 0.0,
                    step_time: st.step_time,
                })));
            }
            let (q1, qd1) = unpack(&x1);
            let sk1 = skeleton(&q1, p);
            let h1 = height_above_ground(sk1.swing_toe, st.slope);
            if stop_at_liftoff && p.toe_unilateral && st.q[LP] < p.l_p0 && x1[LP] >= p.l_p0 {
                let (tau, xs) = locate_crossing(
                    |tau| {
                        let x = scheme.partial(d, &x0, &data, tau);
                        (p.l_p0 - x[LP], x)
                    },
                    p.l_p0 - st.q[LP],
                    h,
                    p.l_p0 - x1[LP],
                    x1,
                    p.heel_strike_tol,
                );
                let (qs, qds) = unpack(&xs);
                let hs = swing_toe_height(&qs, st.slope, p);
                let strike_first = st.toe_above && hs <= 0.0 && past_clearance(&qs, p);
                let pulls = -p.k_toe_p * (qs[LP] - p.l_p0) - p.k_toe_d * qds[LP] < 0.0;
                if !strike_first && qds[LP] > 0.0 && pulls && within_envelope(&xs) {
                    self.note_clearance(st, &qs, hs, st.step_time + tau);
                    st.q = qs;
                    st.qd = qds;
                    st.time += tau;
                    st.step_time += tau;
                    st.toe_above = hs > 0.0;
                    self.update_liftoff(st);
                    if let Some(r) = rec.as_deref_mut() {
                        r.push(self, st, false);
                    }
                    if let Some(fall) = check_fall(&st.q, st.slope, st.step_time, p) {
                        return Ok(Some(Advance::Fall(fall)));
                    }
                    return Ok(None);
                }
            }
            let strike = if !(st.toe_above && past_clearance(&q1, p)) {
                None
            } else if h1 <= 0.0 {
                let h0 = swing_toe_height(&st.q, st.slope, p);
                Some(locate_crossing(
                    |tau| self.toe_height_in_step(scheme, &x0, &data, st.slope, tau),
                    h0,
                    h,
                    h1,
                    x1,
                    p.heel_strike_tol,
                ))
            } else if swing_toe_height_rate_on(sk1.hip, sk1.swing_toe, &q1, &qd1, slope_sc) > 0.0 {
                self.locate_graze(scheme, st, &x0, &data, h, x1)
            } else {
                None
            };
            if let Some((tau, xs)) = strike {
                let (qs, qds) = unpack(&xs);
                if past_clearance(&qs, p) && xs.iter().all(|v| v.is_finite()) {
                    self.note_clearance(st, &qs, 0.0, st.step_time + tau);
                    st.q = qs;
                    st.qd = qds;
                    st.time += tau;
                    st.step_time += tau;
                    self.update_liftoff(st);
                    if let Some(r) = rec.as_deref_mut() {
                        r.push(self, st, true);
                    }
                    if let Some(fall) = check_fall(&st.q, st.slope, st.step_time, p) {
                        return Ok(Some(Advance::Fall(fall)));
                    }
                    return Ok(Some(Advance::PreImpact));
                }
            }
            self.note_clearance(st, &q1, h1, st.step_time + h);
            st.q = q1;
            st.qd = qd1;
            st.time += h;
            st.step_time += h;
            st.toe_above = h1 > 0.0;
            k1_cache = scheme.fsal(&data);
            self.update_liftoff(st);
            if let Some(r) = rec.as_deref_mut() {
                r.push(self, st, false);
            }
            if let Some(fall) = check_fall_on(&sk1, &st.q, st.slope, st.step_time, p) {
                return Ok(Some(Advance::Fall(fall)));
            }
        }
    }

    /// A graze inside the integration step of length `h` from `x0` (the state `st`, swing toe
    /// above the ground past `theta_c`) to `x1` (toe above the ground again and rising): the toe
    /// came down and went up within the step, and may have dipped under the ground between the
    /// two samples, which a test on the samples' signs misses. The height's minimum in the step
    /// is located on the scheme's dense output (where its rate crosses zero upwards); below the
    /// ground there, the heel strike is located between the step's start and it. `None` when the
    /// toe was already rising at `x0` or stays above the ground. The heel-strike guard's rule,
    /// "the height crosses zero from above", holds in continuous time (MODEL.md section 5).
    fn locate_graze<S: Scheme>(
        &self,
        scheme: &S,
        st: &WalkerState,
        x0: &State,
        data: &S::Data,
        h: f64,
        x1: State,
    ) -> Option<(f64, State)> {
        let p = self.params();
        let d = &self.dynamics;
        let rate = |x: &State| {
            let (q, qd) = unpack(x);
            swing_toe_height_rate(&q, &qd, st.slope, p)
        };
        let rate0 = swing_toe_height_rate(&st.q, &st.qd, st.slope, p);
        if rate0 >= 0.0 {
            return None;
        }
        let (t_low, x_low) = locate_crossing(
            |tau| {
                let x = scheme.partial(d, x0, data, tau);
                (-rate(&x), x)
            },
            -rate0,
            h,
            -rate(&x1),
            x1,
            GRAZE_RATE_TOL,
        );
        let (q_low, _) = unpack(&x_low);
        let h_low = swing_toe_height(&q_low, st.slope, p);
        if h_low > 0.0 {
            return None;
        }
        Some(locate_crossing(
            |tau| self.toe_height_in_step(scheme, x0, data, st.slope, tau),
            swing_toe_height(&st.q, st.slope, p),
            t_low,
            h_low,
            x_low,
            p.heel_strike_tol,
        ))
    }

    /// The swing toe's height (m) above the ground of slope `slope` (rad) at `tau` (s) into the
    /// integration step from `x0`, on the scheme's dense output, with the state there: what the
    /// heel strike's location finds the zero of.
    fn toe_height_in_step<S: Scheme>(
        &self,
        scheme: &S,
        x0: &State,
        data: &S::Data,
        slope: f64,
        tau: f64,
    ) -> (f64, State) {
        let x = scheme.partial(&self.dynamics, x0, data, tau);
        let (q, _) = unpack(&x);
        (swing_toe_height(&q, slope, self.params()), x)
    }

    /// Record [`WalkerState::clearance_height`] when the move from `st.q` to `q1` passes
    /// `theta_c` upwards, and advance the watch on [`WalkerState::clearance_trough`]; `h1` is the
    /// swing toe's height at `q1` (m).
    /// `t1` is the sample's time since the heel strike (s).
    fn note_clearance(&self, st: &mut WalkerState, q1: &[f64; NQ], h1: f64, t1: f64) {
        let p = self.params();
        let s1 = (t1, h1);
        if st.clearance_height.is_none() && st.q[THETA] <= p.theta_c && q1[THETA] > p.theta_c {
            let h0 = swing_toe_height(&st.q, st.slope, p);
            let f = (p.theta_c - st.q[THETA]) / (q1[THETA] - st.q[THETA]);
            let hc = h0 + f * (h1 - h0);
            st.clearance_height = Some(hc);
            if hc > 0.0 && h1 > 0.0 {
                st.toe_trough = ToeTrough::start((st.step_time, h0), s1);
            }
        } else {
            st.toe_trough = match st.toe_trough {
                ToeTrough::Waiting
                    if st.clearance_height.is_some() && q1[THETA] > p.theta_c && h1 > 0.0 =>
                {
                    ToeTrough::start(s1, s1)
                }
                // under the ground: a heel strike (this is its last sample), or, with `theta`
                // back at or below `theta_c`, a toe that must come up again
                ToeTrough::Following { .. } if h1 <= 0.0 => ToeTrough::Waiting,
                watch => watch.after_sample(s1),
            };
        }
    }

    pub(crate) fn update_liftoff(&self, st: &mut WalkerState) {
        let p = self.params();
        let ext = st.q[LP] - p.l_p0;
        if ext > st.max_extension {
            st.max_extension = ext;
        }
        if p.toe_unilateral && -p.k_toe_p * ext - p.k_toe_d * st.qd[LP] < 0.0 {
            st.liftoff = true;
        }
    }

    /// Walk one step: integrate to the next heel strike (or a fall), then apply the heel-strike
    /// map with the next slope from `terrain`. `Ok(Err(fall))` when the walker fell.
    pub fn walk_step(
        &self,
        st: &mut WalkerState,
        terrain: &mut dyn SlopeSource,
        rec: Option<&mut Trajectory>,
    ) -> Result<std::result::Result<StepRecord, Fall>> {
        // t_max bounds single support (stall), so an unbounded duration terminates.
        match self.integrate(st, f64::INFINITY, rec)? {
            Advance::PreImpact => Ok(Ok(self.complete_step(st, terrain))),
            Advance::Fall(f) => Ok(Err(f)),
            Advance::TimeUp => unreachable!("infinite duration"),
        }
    }

    /// Finish a walking step from a pre-impact state ([`Advance::PreImpact`]): record its
    /// section, then apply the heel-strike map with the next slope drawn from `terrain`.
    pub fn complete_step(&self, st: &mut WalkerState, terrain: &mut dyn SlopeSource) -> StepRecord {
        let xi = self.section(st);
        let period = st.step_time;
        let liftoff = st.liftoff;
        let max_extension = st.max_extension;
        let next_slope = terrain.next_slope();
        let impact = self.heel_strike(st, next_slope);
        let d = impact.toe_displacement;
        StepRecord {
            index: st.steps,
            time: st.time,
            period,
            xi,
            step_length: (d[0] * d[0] + d[1] * d[1]).sqrt(),
            advance: d[0],
            next_slope,
            liftoff,
            max_extension,
            impact,
        }
    }

    /// Walk up to `max_steps` steps or until a fall.
    pub fn walk(
        &self,
        st: &mut WalkerState,
        terrain: &mut dyn SlopeSource,
        max_steps: u64,
        rec: Option<&mut Trajectory>,
    ) -> Result<RunOutcome> {
        self.walk_counted(st, terrain, max_steps, rec, &AtomicU64::new(0))
    }

    /// [`Walker::walk`], adding one to `done` after every completed walking step, so that
    /// another thread can report progress while it runs.
    pub fn walk_counted(
        &self,
        st: &mut WalkerState,
        terrain: &mut dyn SlopeSource,
        max_steps: u64,
        mut rec: Option<&mut Trajectory>,
        done: &AtomicU64,
    ) -> Result<RunOutcome> {
        let mut out = RunOutcome::default();
        for _ in 0..max_steps {
            match self.walk_step(st, terrain, rec.as_deref_mut())? {
                Ok(r) => {
                    out.steps.push(r);
                    done.fetch_add(1, Ordering::Relaxed);
                }
                Err(f) => {
                    out.fall = Some(f);
                    break;
                }
            }
        }
        Ok(out)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The parabola through three samples of `h(t) = 0.002 + 3 (t - 0.151)^2` (uneven spacing,
    /// the lowest in the middle) has its lowest value 0.002 at 0.151, by hand.
    #[test]
    fn parabola_low_of_a_quadratic_by_hand() {
        let h = |t: f64| 0.002 + 3.0 * (t - 0.151f64).powi(2);
        let low = parabola_low((0.14, h(0.14)), (0.148, h(0.148)), (0.155, h(0.155)));
        assert!((low - 0.002).abs() < 1e-15, "{low:e}");
        // collinear samples: the middle one
        assert_eq!(parabola_low((0.0, 2.0), (1.0, 1.0), (2.0, 0.0)), 1.0);
    }

    /// The watch by hand: a toe coming down through `theta_c` and up again has a trough; one
    /// that keeps coming down has none; one that comes up after `theta_c` (it was below the
    /// ground there) has none until it has come down and risen again.
    #[test]
    fn toe_trough_watch_by_hand() {
        let run = |w: ToeTrough, hs: &[(f64, f64)]| hs.iter().fold(w, |w, &s| w.after_sample(s));
        let h = |t: f64| (t, 1.0 + (t - 2.0).powi(2));
        let down = ToeTrough::start(h(-1.0), h(0.0));
        assert!(matches!(
            down,
            ToeTrough::Following {
                descending: true,
                ..
            }
        ));
        // the parabola through the last three samples is h itself: its low is 1 at t = 2
        match run(down, &[h(1.0), h(2.5), h(3.0)]) {
            ToeTrough::Found(low) => assert!((low - 1.0).abs() < 1e-12, "{low}"),
            w => panic!("{w:?}"),
        }
        let falling = run(
            down,
            &[(1.0, 0.5), (2.0, 0.4), (3.0, 0.3), (4.0, 0.3), (5.0, 0.1)],
        );
        assert!(matches!(falling, ToeTrough::Following { .. }));
        let rising = ToeTrough::start((0.0, 0.1), (0.0, 0.1));
        let up = [(1.0, 0.2), (2.0, 0.3)];
        assert!(matches!(
            run(rising, &up),
            ToeTrough::Following {
                descending: false,
                ..
            }
        ));
        // then down and up: the parabola through (3, 0.25), (4, 0.2), (5, 0.22) has curvature
        // 0.035 and slope -0.015 at 4, so its low is 0.2 - 0.015^2 / 0.14
        let dip = [up[0], up[1], (3.0, 0.25), (4.0, 0.2), (5.0, 0.22)];
        match run(rising, &dip) {
            ToeTrough::Found(low) => {
                assert!(
                    (low - (0.2 - 0.015f64.powi(2) / 0.14)).abs() < 1e-12,
                    "{low}"
                )
            }
            w => panic!("{w:?}"),
        }
        assert_eq!(
            run(ToeTrough::Found(0.2), &[(1.0, 0.1), (2.0, 0.3)]),
            ToeTrough::Found(0.2)
        );
    }
}
