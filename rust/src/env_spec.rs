//! What one step of `HeadStabWalker-v0` means, defined once for the vector-env engine
//! ([`crate::batch`]) and the native policy process ([`crate::policy`]): the action modes, how an
//! action becomes neck and head torques, when the policy decides, and the observation layout.
//!
//! A [`ControlSpec`] is also the `control` section of an exported policy file, so a policy is
//! evaluated natively under exactly the settings it was trained with.
//!
//! Every default of the environment lives here (the Python package reads them from the native
//! module): [`DEFAULT_TORQUE_LIMITS`], [`DEFAULT_CONTROL_DT`], [`DEFAULT_SETPOINT_RANGE`],
//! [`DEFAULT_GAIN_SCALE_RANGE`], [`DEFAULT_NECK_MODE`].

use serde::{Deserialize, Serialize};

use crate::control::{NeckDrive, NeckLaw, SetPoint};
use crate::error::{HeadstabError, Result};
use crate::model::{Model, NQ};
use crate::params::WalkerParams;
use crate::walker::WalkerState;

/// Torques (N m) of action +1 on the neck and head joints in `"torque"` and `"residual"` modes,
/// and the strength of the neck and head actuators in every actuated mode: the applied torques
/// saturate there (the built-in `"pd"` mode, the paper's Model B, is not saturated; its PD never
/// comes near the limits).
/// Chosen from the built-in PD's torques on rough terrain (`python -m headstab_gym.calibrate
/// torque-limits`, sigma = 0.03, docs/ARENA.md): largest 38.0 (neck) and 24.8 (head) N m, just
/// after a heel strike (the impact's jump of the neck and head rates), 13.6 and 5.8 N m during
/// the stance; so the limits hold the PD whole, with a margin of 1.3 on its impact peak.
pub const DEFAULT_TORQUE_LIMITS: [f64; 2] = [50.0, 50.0];
/// Control period (s) of the environment: the policy decides every 10 ms (100 Hz) while the
/// physics (and, in `"setpoint"` and `"residual"` modes, the PD) runs at `params.dt`.
pub const DEFAULT_CONTROL_DT: f64 = 0.01;
/// Set-points (rad) of action +1 in `"setpoint"` mode, for `(gamma_ref, beta_ref)`.
pub const DEFAULT_SETPOINT_RANGE: [f64; 2] = [0.3, 0.3];
/// Gain multiplier of action +1 in `"setpoint"` mode with gain scales (action -1 divides).
pub const DEFAULT_GAIN_SCALE_RANGE: f64 = 4.0;
/// Default action mode: set-points of the paper's PD, so that the zero action is exactly Model B
/// at any control period (the arena calibration in `docs/ARENA.md`: the PD played as a policy in
/// torque mode diverges at 5 ms and beyond).
pub const DEFAULT_NECK_MODE: NeckMode = NeckMode::Setpoint;
/// Shortest admissible control period (s): one physics step of 10 microseconds.
pub const MIN_CONTROL_DT: f64 = 1e-5;
/// Longest admissible control period (s): the stall limit's default.
pub const MAX_CONTROL_DT: f64 = 3.0;

/// Who sets the neck and head torques, and what the action means.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum NeckMode {
    /// Model B; the action times the torque limits replaces the neck law's torques (held).
    Torque,
    /// Model B; the action times the torque limits is added to the neck law's torques.
    Residual,
    /// Model B; the action moves the neck law's set-points `(gamma_ref, beta_ref)` (and, with
    /// gain scales, multiplies each joint's torque); the law runs at the physics rate.
    Setpoint,
    /// Model B with its neck law; the action is ignored.
    Pd,
    /// Model A (rigid neck); the action is ignored.
    Rigid,
}

impl NeckMode {
    /// All modes, in a fixed order.
    pub const ALL: [NeckMode; 5] = [
        NeckMode::Torque,
        NeckMode::Residual,
        NeckMode::Setpoint,
        NeckMode::Pd,
        NeckMode::Rigid,
    ];

    /// The mode's name: "torque", "residual", "setpoint", "pd" or "rigid".
    pub fn name(self) -> &'static str {
        match self {
            NeckMode::Torque => "torque",
            NeckMode::Residual => "residual",
            NeckMode::Setpoint => "setpoint",
            NeckMode::Pd => "pd",
            NeckMode::Rigid => "rigid",
        }
    }

    /// Parse a mode name.
    pub fn parse(s: &str) -> Result<Self> {
        NeckMode::ALL
            .iter()
            .copied()
            .find(|m| m.name() == s)
            .ok_or_else(|| {
                HeadstabError::arg(
                    "neck_control",
                    format!(
                        "expected 'torque', 'residual', 'setpoint', 'pd' or 'rigid', got {s:?}"
                    ),
                )
            })
    }

    /// The walker model this mode simulates.
    pub fn model(self) -> Model {
        match self {
            NeckMode::Rigid => Model::A,
            _ => Model::B,
        }
    }

    /// Whether the action drives the neck (torque, residual, setpoint).
    pub fn is_actuated(self) -> bool {
        matches!(
            self,
            NeckMode::Torque | NeckMode::Residual | NeckMode::Setpoint
        )
    }
}

/// When the policy decides.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Default, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum ActAt {
    /// Every `control_dt` seconds, counted from the episode start, through heel strikes.
    #[default]
    Period,
    /// Once per walking step, just after each heel strike (one env step = one walking step).
    HeelStrike,
}

impl ActAt {
    /// "period" or "heel_strike".
    pub fn name(self) -> &'static str {
        match self {
            ActAt::Period => "period",
            ActAt::HeelStrike => "heel_strike",
        }
    }

    /// Parse "period" or "heel_strike".
    pub fn parse(s: &str) -> Result<Self> {
        match s {
            "period" => Ok(ActAt::Period),
            "heel_strike" => Ok(ActAt::HeelStrike),
            _ => Err(HeadstabError::arg(
                "act_at",
                format!("expected 'period' or 'heel_strike', got {s:?}"),
            )),
        }
    }
}

/// The control side of an environment: action mode and scaling, decision timing, neck law and
/// observation layout. The `control` section of a policy file.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct ControlSpec {
    /// Action mode.
    pub mode: NeckMode,
    /// Control period (s) when `act_at` is `Period`.
    pub control_dt: f64,
    /// When the policy decides.
    pub act_at: ActAt,
    /// Torques (N m) of action +1 (`torque` and `residual` modes), and the saturation of the
    /// applied neck and head torques in every actuated mode.
    pub torque_limits: [f64; 2],
    /// Set-points (rad) of action +1 (`setpoint` mode).
    pub setpoint_range: [f64; 2],
    /// The `setpoint` action has two more entries, the log-scales of the neck and head gains.
    pub gain_scales: bool,
    /// Gain multiplier of a gain-scale action of +1 (> 1; -1 divides by it).
    pub gain_scale_range: f64,
    /// The neck law the modes act on; `None`: the paper's PD with the walker's gains.
    pub neck_law: Option<NeckLaw>,
    /// The observation ends with the slope of the next stance (a one-step terrain preview).
    pub observe_next_slope: bool,
    /// The observation ends with the previous (clipped) action, zero after a reset.
    pub observe_previous_action: bool,
}

impl Default for ControlSpec {
    fn default() -> Self {
        ControlSpec::new(DEFAULT_NECK_MODE)
    }
}

/// Largest action dimension of any mode.
pub const MAX_ACTION_DIM: usize = 4;
/// Observation entries before the optional ones: `q (6), q' (6), step_time, slope`.
pub const BASE_OBS_DIM: usize = 2 * NQ + 2;

impl ControlSpec {
    /// The environment's defaults with mode `mode`.
    pub fn new(mode: NeckMode) -> Self {
        ControlSpec {
            mode,
            control_dt: DEFAULT_CONTROL_DT,
            act_at: ActAt::Period,
            torque_limits: DEFAULT_TORQUE_LIMITS,
            setpoint_range: DEFAULT_SETPOINT_RANGE,
            gain_scales: false,
            gain_scale_range: DEFAULT_GAIN_SCALE_RANGE,
            neck_law: None,
            observe_next_slope: false,
            observe_previous_action: false,
        }
    }

    /// Length of the action vector (2, or 4 for set-points with gain scales).
    pub fn action_dim(&self) -> usize {
        if self.mode == NeckMode::Setpoint && self.gain_scales {
            4
        } else {
            2
        }
    }

    /// Length of one observation.
    pub fn obs_dim(&self) -> usize {
        BASE_OBS_DIM
            + usize::from(self.observe_next_slope)
            + if self.observe_previous_action {
                self.action_dim()
            } else {
                0
            }
    }

    /// Names of the observation entries, in order.
    pub fn obs_names(&self) -> Vec<String> {
        let q = ["phi", "l_p", "theta", "alpha", "gamma", "beta"];
        let mut v: Vec<String> = q.iter().map(|s| s.to_string()).collect();
        v.extend(q.iter().map(|s| format!("{s}_dot")));
        v.push("step_time".into());
        v.push("slope".into());
        if self.observe_next_slope {
            v.push("next_slope".into());
        }
        if self.observe_previous_action {
            v.extend((0..self.action_dim()).map(|i| format!("previous_action_{i}")));
        }
        v
    }

    /// Check every field; errors name the argument.
    pub fn validate(&self) -> Result<()> {
        let c = self.control_dt;
        if !(c.is_finite() && (MIN_CONTROL_DT..=MAX_CONTROL_DT).contains(&c)) {
            return Err(HeadstabError::arg(
                "control_dt",
                format!("must lie in [{MIN_CONTROL_DT:e}, {MAX_CONTROL_DT}] s, got {c}"),
            ));
        }
        for (name, v) in [
            ("torque_limits", self.torque_limits),
            ("setpoint_range", self.setpoint_range),
        ] {
            if v.iter().any(|x| !(x.is_finite() && *x > 0.0 && *x <= 1e4)) {
                return Err(HeadstabError::arg(
                    name,
                    format!("both entries must be finite, > 0 and <= 1e4, got {v:?}"),
                ));
            }
        }
        let g = self.gain_scale_range;
        if !(g.is_finite() && g > 1.0 && g <= 1e3) {
            return Err(HeadstabError::arg(
                "gain_scale_range",
                format!("must be finite, > 1 and <= 1000, got {g}"),
            ));
        }
        if let Some(l) = &self.neck_law {
            l.validate()?;
        }
        Ok(())
    }

    /// The neck law the modes act on, for a walker with parameters `p`.
    pub fn law(&self, p: &WalkerParams) -> NeckLaw {
        self.neck_law.unwrap_or_else(|| NeckLaw::paper(p))
    }

    /// The neck control of the built-in modes (`pd`, `rigid`) and of the zero action's start:
    /// what the walker runs before the first decision.
    pub fn resting_control(&self, p: &WalkerParams) -> NeckDrive {
        let a = [0.0; MAX_ACTION_DIM];
        self.neck_control(p, &a[..self.action_dim()])
    }

    /// The neck control of `action` (each entry clipped to [-1, 1]), around the law of `p`.
    /// The zero action gives the law itself in `residual` and `setpoint` modes.
    pub fn neck_control(&self, p: &WalkerParams, action: &[f64]) -> NeckDrive {
        let a = |i: usize| action.get(i).copied().unwrap_or(0.0).clamp(-1.0, 1.0);
        let law = self.law(p);
        match self.mode {
            NeckMode::Torque => {
                NeckDrive::External([a(0) * self.torque_limits[0], a(1) * self.torque_limits[1]])
            }
            NeckMode::Residual => NeckDrive::SetPoint(
                law,
                SetPoint {
                    offset: [a(0) * self.torque_limits[0], a(1) * self.torque_limits[1]],
                    limit: self.torque_limits,
                    ..SetPoint::NONE
                },
            ),
            NeckMode::Setpoint => {
                let scale = |x: f64| {
                    if self.gain_scales {
                        self.gain_scale_range.powf(x)
                    } else {
                        1.0
                    }
                };
                NeckDrive::SetPoint(
                    law,
                    SetPoint {
                        reference: [a(0) * self.setpoint_range[0], a(1) * self.setpoint_range[1]],
                        gain_scale: [scale(a(2)), scale(a(3))],
                        offset: [0.0, 0.0],
                        limit: self.torque_limits,
                    },
                )
            }
            NeckMode::Pd | NeckMode::Rigid => match self.neck_law {
                Some(l) => NeckDrive::Law(l),
                None => NeckDrive::PaperPd,
            },
        }
    }

    /// Write the observation of `state` into `out` (length [`ControlSpec::obs_dim`]):
    /// `q (6), q' (6), step_time, slope[, next_slope][, previous action]`, as float32.
    pub fn observe(
        &self,
        state: &WalkerState,
        next_slope: f64,
        previous_action: &[f64],
        out: &mut [f32],
    ) {
        for k in 0..NQ {
            out[k] = state.q[k] as f32;
            out[NQ + k] = state.qd[k] as f32;
        }
        out[2 * NQ] = state.step_time as f32;
        out[2 * NQ + 1] = state.slope as f32;
        let mut i = BASE_OBS_DIM;
        if self.observe_next_slope {
            out[i] = next_slope as f32;
            i += 1;
        }
        if self.observe_previous_action {
            for k in 0..self.action_dim() {
                out[i + k] = previous_action.get(k).copied().unwrap_or(0.0) as f32;
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn modes_round_trip_and_dims() {
        for m in NeckMode::ALL {
            assert_eq!(NeckMode::parse(m.name()).unwrap(), m);
        }
        assert!(NeckMode::parse("Torque").is_err());
        let mut s = ControlSpec::new(NeckMode::Setpoint);
        assert_eq!((s.action_dim(), s.obs_dim()), (2, 14));
        s.gain_scales = true;
        s.observe_next_slope = true;
        s.observe_previous_action = true;
        assert_eq!((s.action_dim(), s.obs_dim()), (4, 19));
        assert_eq!(s.obs_names().len(), 19);
        assert_eq!(s.obs_names()[14], "next_slope");
        s.mode = NeckMode::Torque;
        assert_eq!((s.action_dim(), s.obs_dim()), (2, 17));
    }

    #[test]
    fn validation_names_the_field() {
        let mut s = ControlSpec {
            control_dt: 1e-16,
            ..ControlSpec::default()
        };
        assert!(format!("{}", s.validate().unwrap_err()).contains("control_dt"));
        s.control_dt = 0.01;
        s.setpoint_range = [0.3, f64::NAN];
        assert!(format!("{}", s.validate().unwrap_err()).contains("setpoint_range"));
        s.setpoint_range = [0.3, 0.3];
        s.gain_scale_range = 1.0;
        assert!(format!("{}", s.validate().unwrap_err()).contains("gain_scale_range"));
    }

    /// A hand computation of each mode's torques at one state.
    #[test]
    fn actions_map_to_torques() {
        let p = WalkerParams::default();
        let q = [0.1, 0.99, 0.3, -0.02, 0.05, -0.01];
        let qd = [1.0, 0.0, -1.0, -0.2, 2.0, -3.0];
        let pd = [-50.0 * 0.05 - 0.6 * 2.0, -150.0 * -0.01 - 1.0 * -3.0];
        let mut s = ControlSpec::new(NeckMode::Torque);
        let t = s.neck_control(&p, &[0.5, -2.0]).torques(&q, &qd, &p);
        assert_eq!(t, [25.0, -50.0]);
        s.mode = NeckMode::Residual;
        let t = s.neck_control(&p, &[0.5, 0.0]).torques(&q, &qd, &p);
        assert!((t[0] - (pd[0] + 25.0)).abs() < 1e-12 && (t[1] - pd[1]).abs() < 1e-12);
        s.mode = NeckMode::Setpoint;
        assert_eq!(s.neck_control(&p, &[0.0, 0.0]).torques(&q, &qd, &p), pd);
        let t = s.neck_control(&p, &[1.0, -0.5]).torques(&q, &qd, &p);
        let want = [
            -50.0 * (0.05 - 0.3) - 0.6 * 2.0,
            -150.0 * (-0.01 + 0.15) - 1.0 * -3.0,
        ];
        assert!((t[0] - want[0]).abs() < 1e-12 && (t[1] - want[1]).abs() < 1e-12);
        s.gain_scales = true;
        let t = s
            .neck_control(&p, &[0.0, 0.0, 1.0, -1.0])
            .torques(&q, &qd, &p);
        assert!((t[0] - 4.0 * pd[0]).abs() < 1e-12 && (t[1] - pd[1] / 4.0).abs() < 1e-12);
        s.mode = NeckMode::Pd;
        assert_eq!(s.neck_control(&p, &[1.0, 1.0]).torques(&q, &qd, &p), pd);
    }
}
