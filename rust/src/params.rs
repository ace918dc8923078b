//! Every number of the walker model (MODEL.md sections 1-8), with units, defaults and validation.
//!
//! The defaults are the paper's: Table "parameters of our simulated walker" for the bodies and the
//! supplementary material ("Actuation Models") for the gains, at full scale (80 kg, 1.91 m). The
//! struct round-trips through JSON so that any run can be reproduced from a file; unknown fields
//! are rejected rather than silently ignored.

use serde::{Deserialize, Serialize};

use crate::error::{HeadstabError, Result};

/// Numerical integrator of the single-support phase.
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
#[serde(tag = "kind", rename_all = "snake_case", deny_unknown_fields)]
pub enum Integrator {
    /// Classic fixed-step 4th-order Runge-Kutta with step [`WalkerParams::dt`]. MODEL.md's reference.
    #[default]
    Rk4,
    /// Adaptive Dormand-Prince 5(4) with a PI step-size controller. `rtol`/`atol` are the local
    /// error tolerances (relative, absolute in SI units of the state), `h_max` caps the step (s).
    /// Explicit, so the stiff neck-head mode still bounds the step near 2 ms.
    DormandPrince {
        /// Relative local error tolerance (dimensionless).
        rtol: f64,
        /// Absolute local error tolerance (state units: rad, m, rad/s, m/s).
        atol: f64,
        /// Largest step (s).
        h_max: f64,
    },
}

impl Integrator {
    /// The adaptive scheme at tolerances that meet MODEL.md section 8's acceptance against the
    /// converged fixed point (measured: 2e-8 for Model B, 5e-9 for A, where RK4 at 1 ms is off by
    /// 3.3e-4 and 4.4e-8) and run faster than RK4 at 1 ms (see `benches/walking.rs` and
    /// `rust/tests/integrators.rs`).
    pub fn dormand_prince_default() -> Self {
        Integrator::DormandPrince {
            rtol: 1e-6,
            atol: 1e-7,
            h_max: 5e-3,
        }
    }
}

/// All parameters of one walker. SI units throughout; angles in radians, measured from the
/// vertical, positive leaning forward (MODEL.md section 2).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct WalkerParams {
    /// Gravitational acceleration (m/s^2), along -y.
    pub g: f64,
    /// Head link length (m): neck-head joint to the head mass at the top end. Paper: 0.09.
    pub l_h: f64,
    /// Neck link length (m); its mass sits at the middle. Paper: 0.07.
    pub l_n: f64,
    /// Torso link length (m), hip to neck base; its mass sits at the middle. Paper: 0.75.
    pub l_t: f64,
    /// Rest length of each leg's prismatic toe spring (m), hip to toe. Paper: 1.0.
    pub l_p0: f64,
    /// Distance from the hip to each leg's point mass (m). Paper: 0.40.
    pub l_l: f64,
    /// Head mass (kg). Paper: 4.
    pub m_h: f64,
    /// Neck mass (kg). Paper: 1.
    pub m_n: f64,
    /// Torso mass (kg). Paper: 45.
    pub m_t: f64,
    /// Mass of each leg (kg). Paper: 15.
    pub m_l: f64,
    /// Optional rotational inertia of the head about its mass point (kg m^2). MODEL.md: 0.
    pub i_h: f64,
    /// Optional rotational inertia of the neck about its mass point (kg m^2). MODEL.md: 0.
    pub i_n: f64,
    /// Optional rotational inertia of the torso about its mass point (kg m^2). MODEL.md: 0.
    pub i_t: f64,
    /// Optional rotational inertia of each leg about its mass point (kg m^2). MODEL.md: 0.
    pub i_l: f64,
    /// Toe spring stiffness K_toe,p (N/m). Paper: 50000.
    pub k_toe_p: f64,
    /// Toe damping K_toe,d (N s/m). Paper: 2000.
    pub k_toe_d: f64,
    /// Toe-off reference leg-extension velocity l_p,r' (m/s), reached by the velocity-driven impulse
    /// at heel strike. Paper: 1.
    pub v_ref: f64,
    /// Hip (inter-leg) stiffness K_hip,p (N m/rad). Paper: 10.
    pub k_hip_p: f64,
    /// Hip damping K_hip,d (N m s/rad). Paper: 1.5.
    pub k_hip_d: f64,
    /// Hip reference inter-leg angle theta_r (rad). Paper: 0.3.
    pub theta_r: f64,
    /// Trunk stiffness K_t,p (N m/rad), torque between stance leg and torso. Paper: 300.
    pub k_t_p: f64,
    /// Trunk damping K_t,d (N m s/rad). Paper: 150.
    pub k_t_d: f64,
    /// Neck stiffness K_n,p (N m/rad), torso-neck joint, on the absolute neck angle gamma. Paper: 50.
    pub k_n_p: f64,
    /// Neck damping K_n,d (N m s/rad). Paper: 0.6.
    pub k_n_d: f64,
    /// Head stiffness K_h,p (N m/rad), neck-head joint, on the absolute head angle beta. Paper: 150.
    pub k_h_p: f64,
    /// Head damping K_h,d (N m s/rad). Paper: 1.
    pub k_h_d: f64,
    /// Clearance threshold theta_c (rad): heel strikes are ignored while theta <= theta_c. 0.1.
    pub theta_c: f64,
    /// Fall threshold on |phi| (rad): beyond it the walker has toppled. MODEL.md: 1.2.
    pub phi_max: f64,
    /// Longest single support (s) before the walk counts as stalled. MODEL.md: 3.
    pub t_max: f64,
    /// Integration step (s) of RK4, and the first trial step of the adaptive scheme. 1 ms.
    pub dt: f64,
    /// Integrator of the single-support phase.
    pub integrator: Integrator,
    /// Heel-strike location tolerance (m) on the swing-toe height. MODEL.md: 1e-12.
    pub heel_strike_tol: f64,
    /// The ground only pushes (true, MODEL.md). `false` makes the toe spring bilateral, which with
    /// zero dampers makes the single-support dynamics conservative (energy tests).
    pub toe_unilateral: bool,
    /// Apply the velocity-driven toe-off impulse at heel strike (MODEL.md section 6.1).
    pub toe_off_impulse: bool,
}

impl Default for WalkerParams {
    fn default() -> Self {
        WalkerParams {
            g: 9.81,
            l_h: 0.09,
            l_n: 0.07,
            l_t: 0.75,
            l_p0: 1.0,
            l_l: 0.40,
            m_h: 4.0,
            m_n: 1.0,
            m_t: 45.0,
            m_l: 15.0,
            i_h: 0.0,
            i_n: 0.0,
            i_t: 0.0,
            i_l: 0.0,
            k_toe_p: 50_000.0,
            k_toe_d: 2_000.0,
            v_ref: 1.0,
            k_hip_p: 10.0,
            k_hip_d: 1.5,
            theta_r: 0.3,
            k_t_p: 300.0,
            k_t_d: 150.0,
            k_n_p: 50.0,
            k_n_d: 0.6,
            k_h_p: 150.0,
            k_h_d: 1.0,
            theta_c: 0.1,
            phi_max: 1.2,
            t_max: 3.0,
            dt: 1e-3,
            integrator: Integrator::Rk4,
            heel_strike_tol: 1e-12,
            toe_unilateral: true,
            toe_off_impulse: true,
        }
    }
}

/// Smallest admissible integration step (s): at 0.1 us one walking step is already about five
/// million RK4 steps (seconds of work); below it a step would take hours, and at 1e-16 s the
/// time would no longer advance.
pub const MIN_DT: f64 = 1e-7;

/// Names of the numeric fields, in declaration order (used by the Python mirror and sweeps).
pub const NUMERIC_FIELDS: [&str; 31] = [
    "g",
    "l_h",
    "l_n",
    "l_t",
    "l_p0",
    "l_l",
    "m_h",
    "m_n",
    "m_t",
    "m_l",
    "i_h",
    "i_n",
    "i_t",
    "i_l",
    "k_toe_p",
    "k_toe_d",
    "v_ref",
    "k_hip_p",
    "k_hip_d",
    "theta_r",
    "k_t_p",
    "k_t_d",
    "k_n_p",
    "k_n_d",
    "k_h_p",
    "k_h_d",
    "theta_c",
    "phi_max",
    "t_max",
    "dt",
    "heel_strike_tol",
];

impl WalkerParams {
    /// Validating constructor: returns `params` if every field is admissible, else an
    /// [`HeadstabError::InvalidParameter`] naming the first offending field.
    pub fn new(params: WalkerParams) -> Result<Self> {
        params.validate()?;
        Ok(params)
    }

    /// Value of a numeric field by name.
    pub fn get(&self, name: &str) -> Option<f64> {
        Some(match name {
            "g" => self.g,
            "l_h" => self.l_h,
            "l_n" => self.l_n,
            "l_t" => self.l_t,
            "l_p0" => self.l_p0,
            "l_l" => self.l_l,
            "m_h" => self.m_h,
            "m_n" => self.m_n,
            "m_t" => self.m_t,
            "m_l" => self.m_l,
            "i_h" => self.i_h,
            "i_n" => self.i_n,
            "i_t" => self.i_t,
            "i_l" => self.i_l,
            "k_toe_p" => self.k_toe_p,
            "k_toe_d" => self.k_toe_d,
            "v_ref" => self.v_ref,
            "k_hip_p" => self.k_hip_p,
            "k_hip_d" => self.k_hip_d,
            "theta_r" => self.theta_r,
            "k_t_p" => self.k_t_p,
            "k_t_d" => self.k_t_d,
            "k_n_p" => self.k_n_p,
            "k_n_d" => self.k_n_d,
            "k_h_p" => self.k_h_p,
            "k_h_d" => self.k_h_d,
            "theta_c" => self.theta_c,
            "phi_max" => self.phi_max,
            "t_max" => self.t_max,
            "dt" => self.dt,
            "heel_strike_tol" => self.heel_strike_tol,
            _ => return None,
        })
    }

    /// Set a numeric field by name (no validation; call [`WalkerParams::validate`] afterwards).
    pub fn set(&mut self, name: &str, value: f64) -> Result<()> {
        let slot = match name {
            "g" => &mut self.g,
            "l_h" => &mut self.l_h,
            "l_n" => &mut self.l_n,
            "l_t" => &mut self.l_t,
            "l_p0" => &mut self.l_p0,
            "l_l" => &mut self.l_l,
            "m_h" => &mut self.m_h,
            "m_n" => &mut self.m_n,
            "m_t" => &mut self.m_t,
            "m_l" => &mut self.m_l,
            "i_h" => &mut self.i_h,
            "i_n" => &mut self.i_n,
            "i_t" => &mut self.i_t,
            "i_l" => &mut self.i_l,
            "k_toe_p" => &mut self.k_toe_p,
            "k_toe_d" => &mut self.k_toe_d,
            "v_ref" => &mut self.v_ref,
            "k_hip_p" => &mut self.k_hip_p,
            "k_hip_d" => &mut self.k_hip_d,
            "theta_r" => &mut self.theta_r,
            "k_t_p" => &mut self.k_t_p,
            "k_t_d" => &mut self.k_t_d,
            "k_n_p" => &mut self.k_n_p,
            "k_n_d" => &mut self.k_n_d,
            "k_h_p" => &mut self.k_h_p,
            "k_h_d" => &mut self.k_h_d,
            "theta_c" => &mut self.theta_c,
            "phi_max" => &mut self.phi_max,
            "t_max" => &mut self.t_max,
            "dt" => &mut self.dt,
            "heel_strike_tol" => &mut self.heel_strike_tol,
            _ => return Err(HeadstabError::param(name, "unknown parameter")),
        };
        *slot = value;
        Ok(())
    }

    /// Check every field; the error names the first offending one.
    pub fn validate(&self) -> Result<()> {
        for name in NUMERIC_FIELDS {
            let v = self.get(name).expect("listed field");
            if !v.is_finite() {
                return Err(HeadstabError::param(
                    name,
                    format!("must be finite, got {v}"),
                ));
            }
        }
        let positive = [
            "g",
            "l_h",
            "l_n",
            "l_t",
            "l_p0",
            "l_l",
            "m_h",
            "m_n",
            "m_t",
            "m_l",
            "t_max",
            "dt",
            "heel_strike_tol",
        ];
        for name in positive {
            let v = self.get(name).expect("listed field");
            if v <= 0.0 {
                return Err(HeadstabError::param(name, format!("must be > 0, got {v}")));
            }
        }
        let non_negative = [
            "i_h", "i_n", "i_t", "i_l", "k_toe_p", "k_toe_d", "k_hip_p", "k_hip_d", "k_t_p",
            "k_t_d", "k_n_p", "k_n_d", "k_h_p", "k_h_d", "v_ref",
        ];
        for name in non_negative {
            let v = self.get(name).expect("listed field");
            if v < 0.0 {
                return Err(HeadstabError::param(name, format!("must be >= 0, got {v}")));
            }
        }
        if self.l_l >= self.l_p0 {
            return Err(HeadstabError::param(
                "l_l",
                format!(
                    "leg mass must sit between hip and toe (l_l < l_p0 = {}), got {}",
                    self.l_p0, self.l_l
                ),
            ));
        }
        if !(self.theta_c > 0.0 && self.theta_c < std::f64::consts::FRAC_PI_2) {
            return Err(HeadstabError::param(
                "theta_c",
                format!("must lie in (0, pi/2), got {}", self.theta_c),
            ));
        }
        if !(self.phi_max > 0.0 && self.phi_max < std::f64::consts::FRAC_PI_2) {
            return Err(HeadstabError::param(
                "phi_max",
                format!("must lie in (0, pi/2), got {}", self.phi_max),
            ));
        }
        if !(MIN_DT..=0.1).contains(&self.dt) {
            return Err(HeadstabError::param(
                "dt",
                format!("must lie in [{MIN_DT:e}, 0.1] s, got {}", self.dt),
            ));
        }
        if let Integrator::DormandPrince { rtol, atol, h_max } = self.integrator {
            for (name, v) in [
                ("integrator.rtol", rtol),
                ("integrator.atol", atol),
                ("integrator.h_max", h_max),
            ] {
                if !(v.is_finite() && v > 0.0) {
                    return Err(HeadstabError::param(
                        name,
                        format!("must be finite and > 0, got {v}"),
                    ));
                }
            }
        }
        Ok(())
    }

    /// Total mass (kg): head, neck, torso and both legs.
    pub fn total_mass(&self) -> f64 {
        self.m_h + self.m_n + self.m_t + 2.0 * self.m_l
    }

    /// Serialize to pretty JSON.
    pub fn to_json(&self) -> String {
        serde_json::to_string_pretty(self).expect("plain struct serializes")
    }

    /// Parse from JSON (missing fields take their defaults, unknown fields are an error) and
    /// validate.
    pub fn from_json(text: &str) -> Result<Self> {
        let p: WalkerParams =
            serde_json::from_str(text).map_err(|e| HeadstabError::Serde(e.to_string()))?;
        p.validate()?;
        Ok(p)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn defaults_are_valid_and_80kg() {
        let p = WalkerParams::default();
        p.validate().unwrap();
        assert!((p.total_mass() - 80.0).abs() < 1e-12);
        // 1.91 m tall standing: leg + torso + neck + head.
        assert!((p.l_p0 + p.l_t + p.l_n + p.l_h - 1.91).abs() < 1e-12);
    }

    #[test]
    fn json_round_trip() {
        let p = WalkerParams {
            k_hip_p: 12.5,
            integrator: Integrator::dormand_prince_default(),
            ..WalkerParams::default()
        };
        let back = WalkerParams::from_json(&p.to_json()).unwrap();
        assert_eq!(p, back);
    }

    #[test]
    fn dt_is_bounded_on_both_sides() {
        for (dt, ok) in [
            (1e-16, false),
            (9e-8, false),
            (MIN_DT, true),
            (0.1, true),
            (0.2, false),
        ] {
            let p = WalkerParams {
                dt,
                ..WalkerParams::default()
            };
            assert_eq!(p.validate().is_ok(), ok, "dt = {dt}");
        }
    }

    #[test]
    fn json_rejects_unknown_field() {
        let err = WalkerParams::from_json(r#"{"k_hip_q": 1.0}"#).unwrap_err();
        assert!(matches!(err, HeadstabError::Serde(_)));
    }

    #[test]
    fn invalid_values_name_the_field() {
        let cases: Vec<(&str, f64)> = vec![
            ("m_t", 0.0),
            ("l_h", -1.0),
            ("k_t_d", -0.1),
            ("dt", f64::NAN),
            ("g", f64::INFINITY),
            ("theta_c", 2.0),
            ("theta_c", 0.0),
            ("k_n_p", -5.0),
        ];
        for (field, value) in cases {
            let mut p = WalkerParams::default();
            p.set(field, value).unwrap();
            match p.validate() {
                Err(HeadstabError::InvalidParameter { field: f, .. }) => assert_eq!(f, field),
                other => panic!("{field}={value}: expected InvalidParameter, got {other:?}"),
            }
        }
        let p = WalkerParams {
            integrator: Integrator::DormandPrince {
                rtol: -1.0,
                atol: 1e-9,
                h_max: 1e-3,
            },
            ..WalkerParams::default()
        };
        assert!(matches!(
            p.validate(),
            Err(HeadstabError::InvalidParameter { field, .. }) if field == "integrator.rtol"
        ));
        assert!(WalkerParams::default().set("nope", 1.0).is_err());
    }

    #[test]
    fn every_listed_field_is_gettable() {
        let p = WalkerParams::default();
        for name in NUMERIC_FIELDS {
            assert!(p.get(name).is_some(), "{name}");
        }
    }
}
