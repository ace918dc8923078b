//! Every number of the walker model (MODEL.md sections 1-8), with units, defaults and validation.
//!
//! The defaults are the paper's: Table "parameters of our simulated walker" for the bodies and the
//! supplementary material ("Actuation Models") for the gains, at full scale (80 kg, 1.91 m). The
//! struct round-trips through JSON so that any run can be reproduced from a file; unknown fields
//! are rejected rather than silently ignored.

use serde::{Deserialize, Serialize};

use crate::error::{HeadstabError, Result};
use crate::model::Model;

/// Numerical integrator of the single-support phase.
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
#[serde(tag = "kind", rename_all = "snake_case", deny_unknown_fields)]
pub enum Integrator {
    /// Classic fixed-step 4th-order Runge-Kutta with step [`WalkerParams::dt`]: the paper's
    /// scheme, MODEL.md's reference.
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
    /// Linearly implicit Rosenbrock-W scheme ROS34PW2 (Rang and Angermann 2005: order 3 for any
    /// approximate Jacobian, L-stable, stiffly accurate) on a graded grid: each stance starts
    /// with the step `h_first` (s), which doubles at every step up to `h` (s). Its W matrix
    /// treats the linear part of the generalized forces implicitly (the PD gains of the toe, hip,
    /// trunk, neck and head, a saturated joint excepted; [`crate::wmatrix`]), so the stiff
    /// neck-head mode does not bound the step; the short first steps resolve the impact
    /// transient of that mode (time constant ~0.6 ms). [`Integrator::rosenbrock_w_default`] (5 ms
    /// steps) is `"rosenbrock_w"`; Model B's scheme under [`Integrator::Auto`] (the default) is
    /// [`Integrator::rosenbrock_w_model_b`] (7.5 ms).
    RosenbrockW {
        /// Largest step (s), reached after the grading.
        h: f64,
        /// First step after each heel strike (s).
        h_first: f64,
    },
    /// Each model's fastest scheme that meets MODEL.md section 8's acceptance, resolved at each
    /// integration call ([`Integrator::resolve`]): Model B the graded Rosenbrock-W grid up to
    /// 7.5 ms steps ([`Integrator::rosenbrock_w_model_b`]) while a linear law drives the neck (RK4 at `dt`
    /// under held torques, a residual action's offsets included, or a feedback closure), Model
    /// A Dormand-Prince ([`Integrator::dormand_prince_model_a`]). The default; under a control
    /// loop the long steps are cut at each period's end, so a period ends at most `dt` late.
    #[default]
    Auto,
}

impl Integrator {
    /// The scheme this integrator means for `model`, `linear_neck` telling whether the neck and
    /// head torques are a linear law with nothing held added (the paper's PD, a law, a set-point
    /// action; [`crate::scheme::neck_is_linear_law`]): [`Integrator::Auto`] is Model B's graded
    /// Rosenbrock-W grid with such a law and RK4 at `dt` without one (held torques or a feedback
    /// closure: the W matrix has no gains for them), and Model A's Dormand-Prince. Any other
    /// integrator is unchanged.
    pub fn resolve(self, model: Model, linear_neck: bool) -> Integrator {
        match (self, model) {
            (Integrator::Auto, Model::B) if linear_neck => Integrator::rosenbrock_w_model_b(),
            (Integrator::Auto, Model::B) => Integrator::Rk4,
            (Integrator::Auto, Model::A) => Integrator::dormand_prince_model_a(),
            (other, _) => other,
        }
    }

    /// The graded Rosenbrock-W grid with steps from 0.3125 ms doubling to 5 ms (~115 steps per
    /// walking step of Model B where RK4 at 1 ms takes ~550). Accuracy and speed against RK4:
    /// `rust/tests/integrators.rs`, `benches/walking.rs`, README "Numerical notes". 5 ms divides
    /// the env's 10 ms control period, so after the first period of a stance every period ends
    /// on the grid.
    pub fn rosenbrock_w_default() -> Self {
        Integrator::RosenbrockW {
            h: 5e-3,
            h_first: 3.125e-4,
        }
    }

    /// Model B's scheme under [`Integrator::Auto`]: the graded Rosenbrock-W grid with steps from
    /// 0.3125 ms doubling to 7.5 ms (~80 steps per walking step). Measured against the converged
    /// fixed point (RK4 at 62.5 us) with 64 seeded rough-terrain episodes per texture against
    /// fine RK4 (`examples/accuracy.rs`), largest step 5 / 6.25 / 7.5 / 10 ms: fixed point
    /// 6.0e-5 / 1.15e-4 / 2.0e-4 / 4.4e-4 off (RK4 at 1 ms: 3.3e-4, the bound), fall steps at
    /// sigma 0.02 63 / 63 / 63 / 63 and at 0.03 62 / 62 / 62 / 60 of 64 (RK4 at 1 ms: 56 and
    /// 60); walking steps per second 13.6k / 17.9k / 20.7k (RK4 at 1 ms: 4.6k; `benches/walking.rs`
    /// in one run). 7.5 ms is the longest step inside the bound. Model A has no stiff mode and
    /// the third-order steps lose there (4.9e-4 at 7.5 ms, 1.6e-4 at 5 ms), so it is Model B's only.
    pub fn rosenbrock_w_model_b() -> Self {
        Integrator::RosenbrockW {
            h: 7.5e-3,
            h_first: 3.125e-4,
        }
    }

    /// Model A's scheme under [`Integrator::Auto`]: Dormand-Prince 5(4) at rtol 3e-6, atol 3e-7,
    /// steps up to 20 ms (Model A has no stiff mode, so the explicit fifth-order scheme takes
    /// long steps).
    pub fn dormand_prince_model_a() -> Self {
        Integrator::DormandPrince {
            rtol: 3e-6,
            atol: 3e-7,
            h_max: 2e-2,
        }
    }

    /// The adaptive scheme at tolerances that meet MODEL.md section 8's acceptance against the
    /// converged fixed point (measured: 2e-8 for Model B, 5e-9 for A, where RK4 at 1 ms is off by
    /// 3.3e-4 and 4.4e-8; `rust/tests/integrators.rs`). Speed against RK4 at 1 ms (flat ground,
    /// one thread, 6000 steps): Model A 2.4x faster (14.7k against 6.0k steps/s); Model B 0.68x
    /// (3.1k against 4.6k), its step bounded by the stiff neck-head mode (`benches/walking.rs`
    /// measures both).
    pub fn dormand_prince_default() -> Self {
        Integrator::DormandPrince {
            rtol: 1e-6,
            atol: 1e-7,
            h_max: 5e-3,
        }
    }
}

/// How a numeric field of [`WalkerParams`] is bounded (every numeric field must also be finite).
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Bound {
    /// Any finite value.
    Finite,
    /// `> 0`.
    Positive,
    /// `>= 0`.
    NonNegative,
    /// `> 0` and below the named field (checked after every single-field bound).
    PositiveBelow(&'static str),
    /// In the open interval `(lo, hi)`.
    Open(f64, f64),
    /// In the closed interval `[lo, hi]`.
    Closed(f64, f64),
    /// Not a number (the integrator, the flags): no bound of its own.
    NotNumeric,
}

/// `x` as the bounds and messages print it (`pi/2` by name).
fn bound_value(x: f64) -> String {
    if x == std::f64::consts::FRAC_PI_2 {
        "pi/2".into()
    } else if x.is_infinite() {
        if x > 0.0 { "inf" } else { "-inf" }.into()
    } else if x != 0.0 && x.abs() < 1e-3 {
        format!("{x:e}")
    } else {
        format!("{x}")
    }
}

impl Bound {
    /// The admissible set in interval notation: `(0, inf)`, `[0, inf)`, `(0, pi/2)`,
    /// `[1e-7, 0.1]`, `(0, l_p0)`, `(-inf, inf)`; empty for a non-numeric field.
    pub fn interval(&self) -> String {
        match *self {
            Bound::Finite => "(-inf, inf)".into(),
            Bound::Positive => "(0, inf)".into(),
            Bound::NonNegative => "[0, inf)".into(),
            Bound::PositiveBelow(other) => format!("(0, {other})"),
            Bound::Open(lo, hi) => format!("({}, {})", bound_value(lo), bound_value(hi)),
            Bound::Closed(lo, hi) => format!("[{}, {}]", bound_value(lo), bound_value(hi)),
            Bound::NotNumeric => String::new(),
        }
    }

    /// Check the single-field part of the bound (finiteness is checked before, the field
    /// comparison of [`Bound::PositiveBelow`] after, by [`WalkerParams::validate`]).
    fn check(&self, name: &'static str, unit: &str, v: f64) -> Result<()> {
        let fail = |reason: String| Err(HeadstabError::param(name, reason));
        match *self {
            Bound::Finite | Bound::NotNumeric => Ok(()),
            Bound::Positive | Bound::PositiveBelow(_) if v <= 0.0 => {
                fail(format!("must be > 0, got {v}"))
            }
            Bound::NonNegative if v < 0.0 => fail(format!("must be >= 0, got {v}")),
            Bound::Open(lo, hi) if !(v > lo && v < hi) => {
                fail(format!("must lie in {}, got {v}", self.interval()))
            }
            Bound::Closed(lo, hi) if !(lo..=hi).contains(&v) => {
                let unit = if unit.is_empty() {
                    String::new()
                } else {
                    format!(" {unit}")
                };
                fail(format!("must lie in {}{unit}, got {v}", self.interval()))
            }
            _ => Ok(()),
        }
    }
}

/// What a field of [`WalkerParams`] holds.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum FieldKind {
    /// A real number (`f64`): in [`NUMERIC_FIELDS`], with get/set by name.
    Number,
    /// A flag (`bool`).
    Flag,
    /// The [`Integrator`].
    Integrator,
}

/// One row of the parameter table: [`FIELDS`].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct FieldSpec {
    /// Field name (Rust, JSON and Python).
    pub name: &'static str,
    /// SI unit (`rad` for angles, `1` for dimensionless numbers, `-` for flags and the
    /// integrator).
    pub unit: &'static str,
    /// The validation bound.
    pub bound: Bound,
    /// One-line description.
    pub doc: &'static str,
    /// What the field holds.
    pub kind: FieldKind,
}

/// The types a field of [`WalkerParams`] may have; numbers are reachable by name.
pub(crate) trait FieldValue {
    const KIND: FieldKind;
    fn as_f64(&self) -> Option<f64> {
        None
    }
    fn as_f64_mut(&mut self) -> Option<&mut f64> {
        None
    }
    fn as_flag_mut(&mut self) -> Option<&mut bool> {
        None
    }
}

impl FieldValue for f64 {
    const KIND: FieldKind = FieldKind::Number;
    fn as_f64(&self) -> Option<f64> {
        Some(*self)
    }
    fn as_f64_mut(&mut self) -> Option<&mut f64> {
        Some(self)
    }
}

impl FieldValue for bool {
    const KIND: FieldKind = FieldKind::Flag;
    fn as_flag_mut(&mut self) -> Option<&mut bool> {
        Some(self)
    }
}

impl FieldValue for Integrator {
    const KIND: FieldKind = FieldKind::Integrator;
}

/// Smallest admissible integration step (s): at 0.1 us one walking step is already about five
/// million RK4 steps (seconds of work); below it a step would take hours, and at 1e-16 s the
/// time would no longer advance.
pub const MIN_DT: f64 = 1e-7;

/// THE table of the walker's parameters, the one place each is defined: one row per field, in
/// declaration order (also the JSON order),
///
/// `name / python_setter: type = default, "unit", bound, "one-line doc";`
///
/// handed to the macro `$callback`. It generates the struct [`WalkerParams`], its `Default`,
/// [`FIELDS`], [`NUMERIC_FIELDS`], get/set by name and the single-field part of
/// [`WalkerParams::validate`] (here), and the Python class's properties, their docstrings and
/// `WalkerParams.field_table()` (`python/params.rs`), from which `scripts/gen_stub.py` writes
/// the stub's field section. Defaults are the paper's (Table "parameters of our simulated
/// walker"; gains: supplementary "Actuation Models"); MODEL.md sections 1-8.
macro_rules! walker_params_table {
    ($callback:ident) => {
        $callback! {
            g / set_g: f64 = 9.81, "m/s^2", Bound::Positive,
                "Gravitational acceleration, along -y.";
            l_h / set_l_h: f64 = 0.09, "m", Bound::Positive,
                "Head link length: neck-head joint to the head mass at its top end (paper: 0.09).";
            l_n / set_l_n: f64 = 0.07, "m", Bound::Positive,
                "Neck link length; its mass sits at the middle (paper: 0.07).";
            l_t / set_l_t: f64 = 0.75, "m", Bound::Positive,
                "Torso link length, hip to neck base; its mass sits at the middle (paper: 0.75).";
            l_p0 / set_l_p0: f64 = 1.0, "m", Bound::Positive,
                "Rest length of each leg's prismatic toe spring, hip to toe (paper: 1.0).";
            l_l / set_l_l: f64 = 0.40, "m", Bound::PositiveBelow("l_p0"),
                "Distance from the hip to each leg's point mass, between hip and toe: < l_p0 (paper: 0.40).";
            m_h / set_m_h: f64 = 4.0, "kg", Bound::Positive,
                "Head mass (paper: 4).";
            m_n / set_m_n: f64 = 1.0, "kg", Bound::Positive,
                "Neck mass (paper: 1).";
            m_t / set_m_t: f64 = 45.0, "kg", Bound::Positive,
                "Torso mass (paper: 45).";
            m_l / set_m_l: f64 = 15.0, "kg", Bound::Positive,
                "Mass of each leg (paper: 15).";
            i_h / set_i_h: f64 = 0.0, "kg m^2", Bound::NonNegative,
                "Optional rotational inertia of the head about its mass point (MODEL.md: 0).";
            i_n / set_i_n: f64 = 0.0, "kg m^2", Bound::NonNegative,
                "Optional rotational inertia of the neck about its mass point (MODEL.md: 0).";
            i_t / set_i_t: f64 = 0.0, "kg m^2", Bound::NonNegative,
                "Optional rotational inertia of the torso about its mass point (MODEL.md: 0).";
            i_l / set_i_l: f64 = 0.0, "kg m^2", Bound::NonNegative,
                "Optional rotational inertia of each leg about its mass point (MODEL.md: 0).";
            k_toe_p / set_k_toe_p: f64 = 50000.0, "N/m", Bound::NonNegative,
                "Toe spring stiffness K_toe,p (paper: 50000).";
            k_toe_d / set_k_toe_d: f64 = 2000.0, "N s/m", Bound::NonNegative,
                "Toe damping K_toe,d (paper: 2000).";
            v_ref / set_v_ref: f64 = 1.0, "m/s", Bound::NonNegative,
                "Toe-off reference leg-extension velocity l_p,r', reached by the impulse at heel strike (paper: 1).";
            k_hip_p / set_k_hip_p: f64 = 10.0, "N m/rad", Bound::NonNegative,
                "Hip (inter-leg) stiffness K_hip,p (paper: 10).";
            k_hip_d / set_k_hip_d: f64 = 1.5, "N m s/rad", Bound::NonNegative,
                "Hip damping K_hip,d (paper: 1.5).";
            theta_r / set_theta_r: f64 = 0.3, "rad", Bound::Finite,
                "Hip reference inter-leg angle theta_r (paper: 0.3).";
            k_t_p / set_k_t_p: f64 = 300.0, "N m/rad", Bound::NonNegative,
                "Trunk stiffness K_t,p, torque between stance leg and torso (paper: 300).";
            k_t_d / set_k_t_d: f64 = 150.0, "N m s/rad", Bound::NonNegative,
                "Trunk damping K_t,d (paper: 150).";
            k_n_p / set_k_n_p: f64 = 50.0, "N m/rad", Bound::NonNegative,
                "Neck stiffness K_n,p at the torso-neck joint, on the absolute neck angle gamma (paper: 50).";
            k_n_d / set_k_n_d: f64 = 0.6, "N m s/rad", Bound::NonNegative,
                "Neck damping K_n,d (paper: 0.6).";
            k_h_p / set_k_h_p: f64 = 150.0, "N m/rad", Bound::NonNegative,
                "Head stiffness K_h,p at the neck-head joint, on the absolute head angle beta (paper: 150).";
            k_h_d / set_k_h_d: f64 = 1.0, "N m s/rad", Bound::NonNegative,
                "Head damping K_h,d (paper: 1).";
            theta_c / set_theta_c: f64 = 0.1, "rad", Bound::Open(0.0, std::f64::consts::FRAC_PI_2),
                "Clearance threshold theta_c: heel strikes are ignored while theta <= theta_c.";
            phi_max / set_phi_max: f64 = 1.2, "rad", Bound::Open(0.0, std::f64::consts::FRAC_PI_2),
                "Fall threshold on |phi|: beyond it the walker has toppled (MODEL.md: 1.2).";
            t_max / set_t_max: f64 = 3.0, "s", Bound::Positive,
                "Longest single support before the walk counts as stalled (MODEL.md: 3).";
            dt / set_dt: f64 = 1e-3, "s", Bound::Closed(MIN_DT, 0.1),
                "Integration step of RK4, the first trial step of the adaptive scheme, and the Rosenbrock-W step while a set-point joint is saturated.";
            integrator / set_integrator: Integrator = Integrator::Auto, "-", Bound::NotNumeric,
                "Integrator of the single-support phase: {'kind': 'auto'} (the default: each model's fastest scheme that meets MODEL.md section 8's accuracy), {'kind': 'rk4'} (the paper's scheme, at dt), {'kind': 'dormand_prince', 'rtol', 'atol', 'h_max'} or {'kind': 'rosenbrock_w', 'h', 'h_first'} (Python also takes 'auto' / 'rk4' / 'dormand_prince' / 'rosenbrock_w').";
            heel_strike_tol / set_heel_strike_tol: f64 = 1e-12, "m", Bound::Positive,
                "Heel-strike location tolerance on the swing-toe height (MODEL.md: 1e-12).";
            toe_unilateral / set_toe_unilateral: bool = true, "-", Bound::NotNumeric,
                "The ground only pushes (MODEL.md); False makes the toe spring bilateral (conservative with zero dampers).";
            toe_off_impulse / set_toe_off_impulse: bool = true, "-", Bound::NotNumeric,
                "Apply the velocity-driven toe-off impulse at heel strike (MODEL.md section 6.1).";
        }
    };
}
// used by the Python bindings (`python/params.rs`)
#[cfg_attr(not(feature = "python"), allow(unused_imports))]
pub(crate) use walker_params_table;

/// The Rust side of the table: the struct, its defaults, [`FIELDS`] and access by name.
macro_rules! define_walker_params {
    ($($f:ident / $set:ident : $ty:ty = $def:expr, $unit:literal, $bound:expr, $doc:literal;)*) => {
        /// All parameters of one walker. SI units throughout; angles in radians, measured from
        /// the vertical, positive leaning forward (MODEL.md section 2). Generated from the table
        /// `walker_params_table!` (each field's unit, default, bound and doc: [`FIELDS`]).
        #[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
        #[serde(default, deny_unknown_fields)]
        pub struct WalkerParams {
            $(
                #[doc = concat!($doc, " Unit: `", $unit, "`. Default: `", stringify!($def), "`.")]
                pub $f: $ty,
            )*
        }

        impl Default for WalkerParams {
            fn default() -> Self {
                WalkerParams { $($f: $def,)* }
            }
        }

        /// Every field of [`WalkerParams`] (name, unit, bound, doc, kind), in declaration order.
        pub const FIELDS: [FieldSpec; [$(stringify!($f)),*].len()] = [
            $(
                FieldSpec {
                    name: stringify!($f),
                    unit: $unit,
                    bound: $bound,
                    doc: $doc,
                    kind: <$ty as FieldValue>::KIND,
                },
            )*
        ];

        impl WalkerParams {
            /// Value of a numeric field by name.
            pub fn get(&self, name: &str) -> Option<f64> {
                match name {
                    $(stringify!($f) => FieldValue::as_f64(&self.$f),)*
                    _ => None,
                }
            }

            fn number_mut(&mut self, name: &str) -> Option<&mut f64> {
                match name {
                    $(stringify!($f) => FieldValue::as_f64_mut(&mut self.$f),)*
                    _ => None,
                }
            }

            /// A flag by name, to set it (`None` for any other name).
            pub fn flag_mut(&mut self, name: &str) -> Option<&mut bool> {
                match name {
                    $(stringify!($f) => FieldValue::as_flag_mut(&mut self.$f),)*
                    _ => None,
                }
            }
        }
    };
}

walker_params_table!(define_walker_params);

const fn count_numeric() -> usize {
    let mut n = 0;
    let mut i = 0;
    while i < FIELDS.len() {
        if matches!(FIELDS[i].kind, FieldKind::Number) {
            n += 1;
        }
        i += 1;
    }
    n
}

/// Names of the numeric fields, in declaration order (used by the Python mirror and sweeps).
pub const NUMERIC_FIELDS: [&str; count_numeric()] = {
    let mut out = [""; count_numeric()];
    let (mut i, mut j) = (0, 0);
    while i < FIELDS.len() {
        if matches!(FIELDS[i].kind, FieldKind::Number) {
            out[j] = FIELDS[i].name;
            j += 1;
        }
        i += 1;
    }
    out
};

impl WalkerParams {
    /// The table row of field `name`.
    pub fn spec(name: &str) -> Option<&'static FieldSpec> {
        FIELDS.iter().find(|f| f.name == name)
    }

    /// Set a numeric field by name (no validation; call [`WalkerParams::validate`] afterwards).
    pub fn set(&mut self, name: &str, value: f64) -> Result<()> {
        let slot = self
            .number_mut(name)
            .ok_or_else(|| HeadstabError::param(name, "unknown parameter"))?;
        *slot = value;
        Ok(())
    }

    /// Check every field against its bound in [`FIELDS`], then the bounds between fields and the
    /// integrator's tolerances; the error names the first offending field.
    pub fn validate(&self) -> Result<()> {
        let numeric = || FIELDS.iter().filter(|f| f.kind == FieldKind::Number);
        for f in numeric() {
            let v = self.get(f.name).expect("numeric field");
            if !v.is_finite() {
                return Err(HeadstabError::param(
                    f.name,
                    format!("must be finite, got {v}"),
                ));
            }
        }
        for f in numeric() {
            f.bound
                .check(f.name, f.unit, self.get(f.name).expect("numeric field"))?;
        }
        for f in numeric() {
            if let Bound::PositiveBelow(other) = f.bound {
                let (v, limit) = (self.get(f.name), self.get(other));
                if let (Some(v), Some(limit)) = (v, limit) {
                    if v >= limit {
                        return Err(HeadstabError::param(
                            f.name,
                            format!("must be < {other} = {limit}, got {v}"),
                        ));
                    }
                }
            }
        }
        if let Integrator::RosenbrockW { h, h_first } = self.integrator {
            for (name, v) in [("integrator.h", h), ("integrator.h_first", h_first)] {
                if !(v.is_finite() && v > 0.0 && v <= 0.1) {
                    return Err(HeadstabError::param(
                        name,
                        format!("must be finite, > 0 and <= 0.1 s, got {v}"),
                    ));
                }
            }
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
            serde_json::from_str(text).map_err(|e| HeadstabError::json("walker parameters", e))?;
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
        assert!(matches!(err, HeadstabError::Json { .. }));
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
    fn the_table_lists_every_field_once_with_unit_and_doc() {
        let json: serde_json::Value =
            serde_json::from_str(&WalkerParams::default().to_json()).unwrap();
        let keys: Vec<&str> = json
            .as_object()
            .unwrap()
            .keys()
            .map(|k| k.as_str())
            .collect();
        let names: Vec<&str> = FIELDS.iter().map(|f| f.name).collect();
        assert_eq!(keys, names, "the table is the struct, in order");
        for f in FIELDS {
            assert!(
                !f.unit.is_empty() && !f.doc.is_empty() && !f.doc.contains('\n'),
                "{}",
                f.name
            );
            assert_eq!(WalkerParams::spec(f.name), Some(&f));
            assert_eq!(
                f.kind == FieldKind::Number,
                f.bound != Bound::NotNumeric,
                "{}: numbers and only numbers are bounded",
                f.name
            );
        }
        assert_eq!(NUMERIC_FIELDS.len(), 31);
        assert_eq!(NUMERIC_FIELDS[30], "heel_strike_tol");
    }

    #[test]
    fn bounds_are_the_validation() {
        // just outside each finite end of every bound is rejected, the end itself or just inside
        // accepted, with the field named
        for f in FIELDS.iter().filter(|f| f.kind == FieldKind::Number) {
            let (lo, hi, lo_in, hi_in) = match f.bound {
                Bound::Finite => continue,
                Bound::Positive => (0.0, f64::INFINITY, false, false),
                Bound::NonNegative => (0.0, f64::INFINITY, true, false),
                Bound::PositiveBelow(o) => {
                    (0.0, WalkerParams::default().get(o).unwrap(), false, false)
                }
                Bound::Open(lo, hi) => (lo, hi, false, false),
                Bound::Closed(lo, hi) => (lo, hi, true, true),
                Bound::NotNumeric => unreachable!(),
            };
            let ok = |v: f64| {
                let mut p = WalkerParams::default();
                for g in FIELDS {
                    if g.bound == Bound::PositiveBelow(f.name) {
                        p.set(g.name, 1e-300).unwrap(); // keep the bound between fields met
                    }
                }
                p.set(f.name, v).unwrap();
                match p.validate() {
                    Ok(()) => true,
                    Err(HeadstabError::InvalidParameter { field, .. }) => {
                        assert_eq!(field, f.name);
                        false
                    }
                    Err(e) => panic!("{e}"),
                }
            };
            let eps = |x: f64| 1e-9 * x.abs().max(1e-9);
            assert_eq!(ok(lo), lo_in, "{} = {lo}", f.name);
            assert!(!ok(lo - eps(lo)), "{}", f.name);
            assert!(ok(lo + eps(lo)), "{}", f.name);
            if hi.is_finite() {
                assert_eq!(ok(hi), hi_in, "{} = {hi}", f.name);
                assert!(!ok(hi + eps(hi)), "{}", f.name);
            }
        }
    }

    #[test]
    fn every_listed_field_is_gettable() {
        let p = WalkerParams::default();
        for name in NUMERIC_FIELDS {
            assert!(p.get(name).is_some(), "{name}");
        }
    }
}
