//! The env's control loop, written once for the vector-env engine ([`crate::batch`]) and the
//! native policy process ([`crate::policy::PolicyProcess`]): an action is clipped to [-1, 1],
//! turned into the neck control of the [`ControlSpec`]'s mode and held
//!
//! - for `control_dt` seconds of simulated time (`act_at = "period"`), through heel strikes, the
//!   period counted from the decision and ending at most `dt` after it (RK4's steps are never
//!   cut, the long steps of the other schemes are; see [`Walker::integrate`]); or
//! - for one walking step (`act_at = "heel_strike"`): a decision at the start of every stance.
//!
//! The observation layout and the torque scaling live in [`ControlSpec::observe`] and
//! [`ControlSpec::neck_control`]; this module owns the hold.

use crate::env_spec::{ActAt, ControlSpec, MAX_ACTION_DIM};
use crate::error::Result;
use crate::walker::{Advance, Walker, WalkerState, GRID_TOL};

/// The action a controller holds: its clipped entries and the time left in the control period.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct HeldAction {
    /// The action, clipped to [-1, 1] (unused entries zero).
    pub action: [f64; MAX_ACTION_DIM],
    /// Seconds left in the current hold (0: decide at the next instant; infinite while a
    /// per-walking-step decision holds).
    pub period_left: f64,
}

impl HeldAction {
    /// Clip and store `action` (its first `dim` entries), without starting a hold.
    fn set(&mut self, action: &[f64], dim: usize) {
        self.action = [0.0; MAX_ACTION_DIM];
        for (k, v) in action.iter().take(dim).enumerate() {
            self.action[k] = v.clamp(-1.0, 1.0);
        }
    }

    /// Back to the start of an episode: the zero action, a decision due, and `walker` on the
    /// mode's resting neck law (the zero action's).
    pub fn reset(&mut self, spec: &ControlSpec, walker: &mut Walker) {
        *self = HeldAction::default();
        walker.set_neck(spec.resting_control(walker.params()));
    }

    /// Whether the controller decides before the walker moves on.
    pub fn decision_due(&self) -> bool {
        self.period_left <= GRID_TOL
    }

    /// A decision: hold `action` (ignored, and the resting law kept, in the modes without an
    /// action) from now for one control period or one walking step, and set `walker`'s neck
    /// control to it.
    pub fn decide(&mut self, spec: &ControlSpec, walker: &mut Walker, action: &[f64]) {
        if spec.mode.is_actuated() {
            let k = spec.action_dim();
            self.set(action, k);
            walker.set_neck(spec.neck_control(walker.params(), &self.action[..k]));
        }
        self.period_left = match spec.act_at {
            ActAt::Period => spec.control_dt,
            ActAt::HeelStrike => f64::INFINITY,
        };
    }

    /// Integrate single support under the held action until the hold ends
    /// ([`Advance::TimeUp`], a decision due), just before a heel strike (the caller applies it,
    /// then calls [`HeldAction::after_heel_strike`]) or at a fall.
    pub fn advance(&mut self, walker: &Walker, st: &mut WalkerState) -> Result<Advance> {
        let t0 = st.time;
        let adv = walker.integrate(st, self.period_left, None)?;
        self.period_left -= st.time - t0;
        if adv == Advance::TimeUp {
            self.period_left = 0.0;
        }
        Ok(adv)
    }

    /// A heel strike was applied: a per-walking-step hold ends with it.
    pub fn after_heel_strike(&mut self, spec: &ControlSpec) {
        if spec.act_at == ActAt::HeelStrike {
            self.period_left = 0.0;
        }
    }
}
