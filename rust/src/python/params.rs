//! `WalkerParams`: every number of the model, validated on assignment.

use pyo3::prelude::*;

use crate::error::HeadstabError;
use pyo3::types::PyDict;

use super::*;
use crate::model::Model;
use crate::params::{Integrator, WalkerParams, NUMERIC_FIELDS};

// ---------------------------------------------------------------------------------------------
// WalkerParams

/// All parameters of one walker (SI units, radians). Keyword arguments override the paper's
/// defaults; every assignment is validated and a bad value raises `InvalidParameterError` naming
/// the field (the object is left unchanged).
#[pyclass(name = "WalkerParams", module = "headstab_gym._core")]
#[derive(Clone)]
pub struct PyWalkerParams {
    pub(crate) inner: WalkerParams,
}

pub(crate) const BOOL_FIELDS: [&str; 2] = ["toe_unilateral", "toe_off_impulse"];

pub(crate) fn parse_integrator(py: Python<'_>, v: &Bound<'_, PyAny>) -> PyResult<Integrator> {
    let text: String = if let Ok(s) = v.extract::<String>() {
        match s.as_str() {
            "rk4" => return Ok(Integrator::Rk4),
            "dormand_prince" => return Ok(Integrator::dormand_prince_default()),
            _ => {
                return Err(param_err(
                    py,
                    "integrator",
                    format!("expected 'rk4', 'dormand_prince' or a dict, got {s:?}"),
                ))
            }
        }
    } else {
        py.import("json")?
            .call_method1("dumps", (v,))
            .map_err(|_| param_err(py, "integrator", "must be a str or a JSON-able dict"))?
            .extract()?
    };
    serde_json::from_str(&text).map_err(|e| param_err(py, "integrator", format!("{e}")))
}

pub(crate) fn integrator_dict<'py>(
    py: Python<'py>,
    i: &Integrator,
) -> PyResult<Bound<'py, PyDict>> {
    let d = PyDict::new(py);
    match *i {
        Integrator::Rk4 => d.set_item("kind", "rk4")?,
        Integrator::DormandPrince { rtol, atol, h_max } => {
            d.set_item("kind", "dormand_prince")?;
            d.set_item("rtol", rtol)?;
            d.set_item("atol", atol)?;
            d.set_item("h_max", h_max)?;
        }
    }
    Ok(d)
}

/// Apply one named value to `p` (no whole-struct validation).
pub(crate) fn apply_field(
    py: Python<'_>,
    p: &mut WalkerParams,
    name: &str,
    v: &Bound<'_, PyAny>,
) -> PyResult<()> {
    if NUMERIC_FIELDS.contains(&name) {
        if v.is_instance_of::<pyo3::types::PyBool>() {
            return Err(param_err(py, name, "must be a number, got a bool"));
        }
        let x: f64 = v
            .extract()
            .map_err(|_| param_err(py, name, format!("must be a number, got {v}")))?;
        p.set(name, x).map_err(|e| to_py(py, e))
    } else if BOOL_FIELDS.contains(&name) {
        let b: bool = v
            .cast::<pyo3::types::PyBool>()
            .map_err(|_| param_err(py, name, format!("must be a bool, got {v}")))?
            .is_true();
        if name == "toe_unilateral" {
            p.toe_unilateral = b;
        } else {
            p.toe_off_impulse = b;
        }
        Ok(())
    } else if name == "integrator" {
        p.integrator = parse_integrator(py, v)?;
        Ok(())
    } else {
        Err(param_err(py, name, "unknown parameter"))
    }
}

/// A validation error caused by assigning `field`: when it names another field (a constraint
/// between two fields), name the assigned one and say which constraint it broke.
pub(crate) fn blame(e: HeadstabError, field: &str) -> HeadstabError {
    match e {
        HeadstabError::InvalidParameter {
            field: other,
            reason,
        } if other != field => {
            HeadstabError::param(field, format!("conflicts with `{other}`: {other} {reason}"))
        }
        e => e,
    }
}

pub(crate) fn params_with(
    py: Python<'_>,
    base: &WalkerParams,
    kwargs: Option<&Bound<'_, PyDict>>,
) -> PyResult<WalkerParams> {
    let mut p = base.clone();
    if let Some(kw) = kwargs {
        for (k, v) in kw.iter() {
            let name: String = k
                .extract()
                .map_err(|_| arg_err(py, "params", "parameter names must be strings"))?;
            apply_field(py, &mut p, &name, &v)?;
        }
    }
    p.validate().map_err(|e| to_py(py, e))?;
    Ok(p)
}

macro_rules! params_class {
    ($(($f:ident, $set:ident)),* $(,)?) => {
        #[pymethods]
        impl PyWalkerParams {
            $(
                #[getter]
                fn $f(&self) -> f64 {
                    self.inner.$f
                }
                #[setter]
                fn $set(&mut self, py: Python<'_>, v: &Bound<'_, PyAny>) -> PyResult<()> {
                    let mut p = self.inner.clone();
                    apply_field(py, &mut p, stringify!($f), v)?;
                    p.validate().map_err(|e| to_py(py, blame(e, stringify!($f))))?;
                    self.inner = p;
                    Ok(())
                }
            )*

            #[new]
            #[pyo3(signature = (**kwargs))]
            fn new(py: Python<'_>, kwargs: Option<&Bound<'_, PyDict>>) -> PyResult<Self> {
                Ok(PyWalkerParams { inner: params_with(py, &WalkerParams::default(), kwargs)? })
            }

            /// Integrator: `{"kind": "rk4"}` or `{"kind": "dormand_prince", "rtol", "atol",
            /// "h_max"}`; assign a dict or the strings "rk4" / "dormand_prince".
            #[getter]
            fn integrator<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyDict>> {
                integrator_dict(py, &self.inner.integrator)
            }
            #[setter]
            fn set_integrator(&mut self, py: Python<'_>, v: &Bound<'_, PyAny>) -> PyResult<()> {
                let mut p = self.inner.clone();
                apply_field(py, &mut p, "integrator", v)?;
                p.validate().map_err(|e| to_py(py, e))?;
                self.inner = p;
                Ok(())
            }
            /// The ground only pushes (unilateral toe spring).
            #[getter]
            fn toe_unilateral(&self) -> bool {
                self.inner.toe_unilateral
            }
            #[setter]
            fn set_toe_unilateral(&mut self, py: Python<'_>, v: &Bound<'_, PyAny>) -> PyResult<()> {
                apply_field(py, &mut self.inner, "toe_unilateral", v)
            }
            /// Apply the velocity-driven toe-off impulse at heel strike.
            #[getter]
            fn toe_off_impulse(&self) -> bool {
                self.inner.toe_off_impulse
            }
            #[setter]
            fn set_toe_off_impulse(&mut self, py: Python<'_>, v: &Bound<'_, PyAny>) -> PyResult<()> {
                apply_field(py, &mut self.inner, "toe_off_impulse", v)
            }

            /// Names of the numeric fields, in declaration order.
            #[staticmethod]
            fn numeric_fields() -> Vec<&'static str> {
                NUMERIC_FIELDS.to_vec()
            }

            /// Names of every field (numeric, integrator, flags).
            #[staticmethod]
            fn field_names() -> Vec<&'static str> {
                let mut v = NUMERIC_FIELDS.to_vec();
                v.push("integrator");
                v.extend(BOOL_FIELDS);
                v
            }

            /// A copy with the given fields replaced (validated together).
            #[pyo3(signature = (**kwargs))]
            fn replace(&self, py: Python<'_>, kwargs: Option<&Bound<'_, PyDict>>) -> PyResult<Self> {
                Ok(PyWalkerParams { inner: params_with(py, &self.inner, kwargs)? })
            }

            /// Plain dict of every field (JSON-compatible).
            fn to_dict<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyDict>> {
                let d = PyDict::new(py);
                for name in NUMERIC_FIELDS {
                    d.set_item(name, self.inner.get(name).unwrap_or(f64::NAN))?;
                }
                d.set_item("integrator", integrator_dict(py, &self.inner.integrator)?)?;
                d.set_item("toe_unilateral", self.inner.toe_unilateral)?;
                d.set_item("toe_off_impulse", self.inner.toe_off_impulse)?;
                Ok(d)
            }

            /// From a dict as written by `to_dict`; missing fields take their defaults, unknown
            /// ones raise `InvalidParameterError`.
            #[staticmethod]
            fn from_dict(py: Python<'_>, d: &Bound<'_, PyDict>) -> PyResult<Self> {
                Ok(PyWalkerParams { inner: params_with(py, &WalkerParams::default(), Some(d))? })
            }

            /// Pretty JSON of every field (the core's serde format).
            fn to_json(&self) -> String {
                self.inner.to_json()
            }

            /// Parse JSON written by `to_json` (or by the Rust core).
            #[staticmethod]
            fn from_json(py: Python<'_>, text: &str) -> PyResult<Self> {
                let v = py
                    .import("json")?
                    .call_method1("loads", (text,))
                    .map_err(|e| arg_err(py, "text", format!("not valid JSON: {e}")))?;
                let d = v
                    .cast_into::<PyDict>()
                    .map_err(|_| arg_err(py, "text", "JSON must be an object"))?;
                Self::from_dict(py, &d)
            }

            /// Total mass (kg).
            fn total_mass(&self) -> f64 {
                self.inner.total_mass()
            }

            fn copy(&self) -> Self {
                self.clone()
            }

            fn __copy__(&self) -> Self {
                self.clone()
            }

            fn __deepcopy__(&self, _memo: &Bound<'_, PyAny>) -> Self {
                self.clone()
            }

            fn __eq__(&self, other: &Bound<'_, PyAny>) -> bool {
                match other.extract::<PyRef<'_, PyWalkerParams>>() {
                    Ok(o) => o.inner == self.inner,
                    Err(_) => false,
                }
            }

            fn __repr__(&self) -> String {
                let d = WalkerParams::default();
                let mut parts = Vec::new();
                for name in NUMERIC_FIELDS {
                    let v = self.inner.get(name).unwrap_or(f64::NAN);
                    if Some(v) != d.get(name) {
                        parts.push(format!("{name}={v}"));
                    }
                }
                if self.inner.integrator != d.integrator {
                    parts.push(format!("integrator={:?}", self.inner.integrator));
                }
                if self.inner.toe_unilateral != d.toe_unilateral {
                    parts.push(format!("toe_unilateral={}", self.inner.toe_unilateral));
                }
                if self.inner.toe_off_impulse != d.toe_off_impulse {
                    parts.push(format!("toe_off_impulse={}", self.inner.toe_off_impulse));
                }
                format!("WalkerParams({})", parts.join(", "))
            }

            fn __reduce__<'py>(slf: &Bound<'py, Self>) -> PyResult<(Bound<'py, PyAny>, (String,))> {
                let cls = slf.get_type().getattr("from_json")?;
                Ok((cls, (slf.borrow().inner.to_json(),)))
            }
        }
    };
}

params_class!(
    (g, set_g),
    (l_h, set_l_h),
    (l_n, set_l_n),
    (l_t, set_l_t),
    (l_p0, set_l_p0),
    (l_l, set_l_l),
    (m_h, set_m_h),
    (m_n, set_m_n),
    (m_t, set_m_t),
    (m_l, set_m_l),
    (i_h, set_i_h),
    (i_n, set_i_n),
    (i_t, set_i_t),
    (i_l, set_i_l),
    (k_toe_p, set_k_toe_p),
    (k_toe_d, set_k_toe_d),
    (v_ref, set_v_ref),
    (k_hip_p, set_k_hip_p),
    (k_hip_d, set_k_hip_d),
    (theta_r, set_theta_r),
    (k_t_p, set_k_t_p),
    (k_t_d, set_k_t_d),
    (k_n_p, set_k_n_p),
    (k_n_d, set_k_n_d),
    (k_h_p, set_k_h_p),
    (k_h_d, set_k_h_d),
    (theta_c, set_theta_c),
    (phi_max, set_phi_max),
    (t_max, set_t_max),
    (dt, set_dt),
    (heel_strike_tol, set_heel_strike_tol),
);

pub(crate) fn params_arg(
    py: Python<'_>,
    params: Option<&Bound<'_, PyAny>>,
) -> PyResult<WalkerParams> {
    match params {
        None => Ok(WalkerParams::default()),
        Some(p) if p.is_none() => Ok(WalkerParams::default()),
        Some(p) => {
            if let Ok(w) = p.extract::<PyRef<'_, PyWalkerParams>>() {
                Ok(w.inner.clone())
            } else if let Ok(d) = p.cast::<PyDict>() {
                params_with(py, &WalkerParams::default(), Some(d))
            } else {
                Err(arg_err(
                    py,
                    "params",
                    "must be a WalkerParams, a dict or None",
                ))
            }
        }
    }
}

pub(crate) fn model_arg(py: Python<'_>, model: &str) -> PyResult<Model> {
    Model::parse(model)
        .ok_or_else(|| arg_err(py, "model", format!("expected 'A' or 'B', got {model:?}")))
}

pub(crate) fn model_name(m: Model) -> &'static str {
    match m {
        Model::A => "A",
        Model::B => "B",
    }
}
