//! The PyO3 layer: the native module `headstab_gym._core`.
//!
//! Only conversions live here: numpy arrays in and out, Rust errors to Python exception classes,
//! and the GIL released around every Rust loop. Every bound call runs inside
//! [`guarded`], which also turns a Rust panic into a `HeadstabError` instead of a crash.

mod env;
mod mfpt;
mod reproduce;

use std::panic::{catch_unwind, AssertUnwindSafe};

use numpy::ndarray::{Array1, Array2};
use numpy::{
    AllowTypeChange, Complex64, IntoPyArray, PyArray1, PyArray2, PyArrayDyn, PyArrayLike1,
    PyArrayLikeDyn, PyUntypedArrayMethods,
};
use pyo3::exceptions::{PyException, PyValueError};
use pyo3::prelude::*;
use pyo3::sync::PyOnceLock;
use pyo3::types::{PyDict, PyList, PyTuple, PyType};
use pyo3::IntoPyObjectExt;

use crate::batch::cached_limit_cycle;
use crate::control::NeckControl;
use crate::dynamics::accelerations_with_neck;
use crate::error::{HeadstabError, Result};
use crate::events::FallReason;
use crate::limit_cycle::{paper_table, LimitCycle};
use crate::model::{skeleton, Model, COORD_NAMES, NQ};
use crate::params::{Integrator, WalkerParams, NUMERIC_FIELDS};
use crate::terrain::{RoughTerrain, SlopeSource};
use crate::walker::{Trajectory, Walker, NXI, SECTION_NAMES};

// ---------------------------------------------------------------------------------------------
// Exceptions

struct ErrorTypes {
    base: Py<PyType>,
    param: Py<PyType>,
    arg: Py<PyType>,
    diverged: Py<PyType>,
    no_fixed_point: Py<PyType>,
}

static ERRORS: PyOnceLock<ErrorTypes> = PyOnceLock::new();

fn make_type<'py>(
    py: Python<'py>,
    name: &str,
    bases: Vec<Bound<'py, PyAny>>,
    doc: &str,
) -> PyResult<Py<PyType>> {
    let ns = PyDict::new(py);
    ns.set_item("__module__", "headstab_gym._core")?;
    ns.set_item("__doc__", doc)?;
    let t = py
        .import("builtins")?
        .getattr("type")?
        .call1((name, PyTuple::new(py, bases)?, ns))?;
    Ok(t.cast_into::<PyType>()?.unbind())
}

fn errors(py: Python<'_>) -> &ErrorTypes {
    ERRORS.get_or_init(py, || {
        let build = || -> PyResult<ErrorTypes> {
            let exc = py.get_type::<PyException>().into_any();
            let value = py.get_type::<PyValueError>().into_any();
            let base = make_type(
                py,
                "HeadstabError",
                vec![exc],
                "Base class of every error raised by headstab.",
            )?;
            let b = base.bind(py).clone().into_any();
            let param = make_type(
                py,
                "InvalidParameterError",
                vec![b.clone(), value.clone()],
                "A walker parameter is out of range; `field` names it, `reason` says why.",
            )?;
            let arg = make_type(
                py,
                "InvalidArgumentError",
                vec![b.clone(), value],
                "An argument (state vector, action, option) is unusable; `name` names it.",
            )?;
            let diverged = make_type(
                py,
                "SimulationDivergedError",
                vec![b.clone()],
                "The state became non-finite during integration (`t`, `steps` say where).",
            )?;
            let no_fixed_point = make_type(
                py,
                "NoFixedPointError",
                vec![b],
                "The limit-cycle Newton solver did not converge.",
            )?;
            Ok(ErrorTypes {
                base,
                param,
                arg,
                diverged,
                no_fixed_point,
            })
        };
        build().expect("creating the exception classes cannot fail")
    })
}

fn instance(py: Python<'_>, ty: &Py<PyType>, msg: String, attrs: &[(&str, PyObject)]) -> PyErr {
    let make = || -> PyResult<PyErr> {
        let inst = ty.bind(py).call1((msg,))?;
        for (k, v) in attrs {
            inst.setattr(*k, v)?;
        }
        Ok(PyErr::from_value(inst))
    };
    make().unwrap_or_else(|e| e)
}

type PyObject = Py<PyAny>;

fn obj<'py, T: IntoPyObject<'py>>(py: Python<'py>, v: T) -> PyObject {
    match v.into_bound_py_any(py) {
        Ok(b) => b.unbind(),
        Err(_) => py.None(),
    }
}

/// Map a core error to its Python exception class.
fn to_py(py: Python<'_>, e: HeadstabError) -> PyErr {
    let t = errors(py);
    let msg = e.to_string();
    match e {
        HeadstabError::InvalidParameter { field, reason } => instance(
            py,
            &t.param,
            msg,
            &[("field", obj(py, field)), ("reason", obj(py, reason))],
        ),
        HeadstabError::InvalidArgument { name, reason } => instance(
            py,
            &t.arg,
            msg,
            &[("name", obj(py, name)), ("reason", obj(py, reason))],
        ),
        HeadstabError::Diverged { t: time, steps } => instance(
            py,
            &t.diverged,
            msg,
            &[("t", obj(py, time)), ("steps", obj(py, steps))],
        ),
        HeadstabError::NoFixedPoint(_) => instance(py, &t.no_fixed_point, msg, &[]),
        HeadstabError::StepMap(_) | HeadstabError::Serde(_) => instance(py, &t.base, msg, &[]),
    }
}

fn panic_message(p: Box<dyn std::any::Any + Send>) -> String {
    if let Some(s) = p.downcast_ref::<&str>() {
        (*s).to_string()
    } else if let Some(s) = p.downcast_ref::<String>() {
        s.clone()
    } else {
        "unknown panic payload".to_string()
    }
}

/// Run `f` with the GIL released; errors become Python exceptions and panics `HeadstabError`.
fn guarded<T: Send, F: FnOnce() -> Result<T> + Send>(py: Python<'_>, f: F) -> PyResult<T> {
    match py.detach(|| catch_unwind(AssertUnwindSafe(f))) {
        Ok(Ok(v)) => Ok(v),
        Ok(Err(e)) => Err(to_py(py, e)),
        Err(p) => Err(instance(
            py,
            &errors(py).base,
            format!("internal error (Rust panic): {}", panic_message(p)),
            &[],
        )),
    }
}

/// Like [`guarded`] but keeping the GIL (for short calls that touch Python objects).
fn guarded_gil<T, F: FnOnce() -> PyResult<T>>(py: Python<'_>, f: F) -> PyResult<T> {
    match catch_unwind(AssertUnwindSafe(f)) {
        Ok(r) => r,
        Err(p) => Err(instance(
            py,
            &errors(py).base,
            format!("internal error (Rust panic): {}", panic_message(p)),
            &[],
        )),
    }
}

fn arg_err(py: Python<'_>, name: &str, reason: impl Into<String>) -> PyErr {
    to_py(py, HeadstabError::arg(name, reason))
}

fn param_err(py: Python<'_>, field: &str, reason: impl Into<String>) -> PyErr {
    to_py(py, HeadstabError::param(field, reason))
}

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

const BOOL_FIELDS: [&str; 2] = ["toe_unilateral", "toe_off_impulse"];

fn parse_integrator(py: Python<'_>, v: &Bound<'_, PyAny>) -> PyResult<Integrator> {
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

fn integrator_dict<'py>(py: Python<'py>, i: &Integrator) -> PyResult<Bound<'py, PyDict>> {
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
fn apply_field(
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

fn params_with(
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
                    p.validate().map_err(|e| to_py(py, e))?;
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

fn params_arg(py: Python<'_>, params: Option<&Bound<'_, PyAny>>) -> PyResult<WalkerParams> {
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

fn model_arg(py: Python<'_>, model: &str) -> PyResult<Model> {
    Model::parse(model)
        .ok_or_else(|| arg_err(py, "model", format!("expected 'A' or 'B', got {model:?}")))
}

fn model_name(m: Model) -> &'static str {
    match m {
        Model::A => "A",
        Model::B => "B",
    }
}

// ---------------------------------------------------------------------------------------------
// LimitCycle

/// A fixed point of the step-to-step map on flat ground and the gait it describes.
#[pyclass(name = "LimitCycle", module = "headstab_gym._core", frozen)]
pub struct PyLimitCycle {
    inner: LimitCycle,
}

#[pymethods]
impl PyLimitCycle {
    /// "A" or "B".
    #[getter]
    fn model(&self) -> &'static str {
        model_name(self.inner.model)
    }
    /// Pre-impact state on the cycle, in `SECTION_NAMES` order.
    #[getter]
    fn xi<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray1<f64>> {
        PyArray1::from_slice(py, &self.inner.xi)
    }
    /// Duration of one step (s).
    #[getter]
    fn step_period(&self) -> f64 {
        self.inner.step_period
    }
    /// Distance between successive stance toes (m).
    #[getter]
    fn step_length(&self) -> f64 {
        self.inner.step_length
    }
    /// Mean forward speed (m/s).
    #[getter]
    fn speed(&self) -> f64 {
        self.inner.speed
    }
    /// Floquet multipliers (complex), by decreasing modulus.
    #[getter]
    fn floquet<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray1<Complex64>> {
        let v: Vec<Complex64> = self
            .inner
            .floquet
            .iter()
            .map(|&(re, im)| Complex64::new(re, im))
            .collect();
        PyArray1::from_vec(py, v)
    }
    /// Moduli of the Floquet multipliers, decreasing.
    #[getter]
    fn floquet_moduli<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray1<f64>> {
        PyArray1::from_slice(py, &self.inner.floquet_moduli)
    }
    /// Max-norm of `S(xi) - xi` at the fixed point.
    #[getter]
    fn residual(&self) -> f64 {
        self.inner.residual
    }
    /// Newton iterations used.
    #[getter]
    fn iterations(&self) -> usize {
        self.inner.iterations
    }
    /// Jacobian of the step map on the free components.
    #[getter]
    fn jacobian<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyArray2<f64>>> {
        PyArray2::from_vec2(py, &self.inner.jacobian)
            .map_err(|e| arg_err(py, "jacobian", e.to_string()))
    }
    /// True when every Floquet multiplier lies inside the unit circle.
    #[getter]
    fn stable(&self) -> bool {
        self.inner.floquet_moduli.iter().all(|&m| m < 1.0)
    }
    fn __repr__(&self) -> String {
        format!(
            "LimitCycle(model={:?}, step_period={:.6}, step_length={:.6}, speed={:.6}, max|floquet|={:.4})",
            model_name(self.inner.model),
            self.inner.step_period,
            self.inner.step_length,
            self.inner.speed,
            self.inner.floquet_moduli.first().copied().unwrap_or(f64::NAN)
        )
    }
}

// ---------------------------------------------------------------------------------------------
// Walker

/// One walker of the paper: `model="A"` (rigid neck) or `"B"` (PD head stabilization).
#[pyclass(name = "Walker", module = "headstab_gym._core")]
pub struct PyWalker {
    model: Model,
    params: WalkerParams,
}

fn fall_name(r: Option<FallReason>) -> Option<&'static str> {
    r.map(|r| r.name())
}

fn rows<const K: usize>(
    py: Python<'_>,
    name: &str,
    a: &PyArrayLikeDyn<'_, f64, AllowTypeChange>,
) -> PyResult<(Vec<[f64; K]>, bool)> {
    let shape = a.shape().to_vec();
    let batched = match shape.as_slice() {
        [k] if *k == K => false,
        [_, k] if *k == K => true,
        _ => {
            return Err(arg_err(
                py,
                name,
                format!("expected shape ({K},) or (N, {K}), got {shape:?}"),
            ))
        }
    };
    let v = a.as_array();
    let flat: Vec<f64> = v.iter().copied().collect();
    let out = flat
        .chunks(K)
        .map(|c| {
            let mut r = [0.0; K];
            r.copy_from_slice(c);
            r
        })
        .collect();
    Ok((out, batched))
}

#[pymethods]
impl PyWalker {
    #[new]
    #[pyo3(signature = (model = "B", params = None))]
    fn new(py: Python<'_>, model: &str, params: Option<&Bound<'_, PyAny>>) -> PyResult<Self> {
        let model = model_arg(py, model)?;
        let params = params_arg(py, params)?;
        params.validate().map_err(|e| to_py(py, e))?;
        Ok(PyWalker { model, params })
    }

    /// "A" or "B".
    #[getter]
    fn model(&self) -> &'static str {
        model_name(self.model)
    }

    /// A copy of the parameters.
    #[getter]
    fn params(&self) -> PyWalkerParams {
        PyWalkerParams {
            inner: self.params.clone(),
        }
    }

    /// q'' for states `q`, `qd` of shape (6,) or (N, 6) (Model B layout). `neck_torques`
    /// (tau_n, tau_h) in N m, shape (2,) or (N, 2), replaces the paper's PD; None uses the PD.
    /// Model A ties gamma = beta = alpha and ignores the neck torques.
    #[pyo3(signature = (q, qd, neck_torques = None))]
    fn accelerations<'py>(
        &self,
        py: Python<'py>,
        q: PyArrayLikeDyn<'py, f64, AllowTypeChange>,
        qd: PyArrayLikeDyn<'py, f64, AllowTypeChange>,
        neck_torques: Option<PyArrayLikeDyn<'py, f64, AllowTypeChange>>,
    ) -> PyResult<Bound<'py, PyArrayDyn<f64>>> {
        let (qs, bq) = rows::<NQ>(py, "q", &q)?;
        let (qds, bqd) = rows::<NQ>(py, "qd", &qd)?;
        if qs.len() != qds.len() || bq != bqd {
            return Err(arg_err(py, "qd", "q and qd must have the same shape"));
        }
        let taus: Option<Vec<[f64; 2]>> = match &neck_torques {
            None => None,
            Some(t) => {
                let (ts, _) = rows::<2>(py, "neck_torques", t)?;
                if ts.len() == 1 {
                    Some(vec![ts[0]; qs.len()])
                } else if ts.len() == qs.len() {
                    Some(ts)
                } else {
                    return Err(arg_err(py, "neck_torques", "one row per state, or one row"));
                }
            }
        };
        let model = self.model;
        let params = &self.params;
        let out: Vec<f64> = guarded(py, || {
            let mut out = Vec::with_capacity(qs.len() * NQ);
            for (k, (a, b)) in qs.iter().zip(&qds).enumerate() {
                let t = taus.as_ref().map(|t| t[k]);
                out.extend(accelerations_with_neck(model, params, a, b, t)?);
            }
            Ok(out)
        })?;
        let shape: Vec<usize> = if bq { vec![qs.len(), NQ] } else { vec![NQ] };
        Ok(Array1::from_vec(out)
            .into_shape_with_order(shape)
            .map_err(|e| arg_err(py, "q", e.to_string()))?
            .into_pyarray(py))
    }

    /// The step-to-step map: from the pre-impact state `xi` (12 entries, `SECTION_NAMES` order),
    /// heel strike onto ground of slope `slope`, then single support to the next pre-impact state.
    /// Returns `(xi_next, info)` with info keys period, step_vector, fall_reason (None unless the
    /// walker fell, in which case xi_next is the state at the fall).
    #[pyo3(signature = (xi, slope = 0.0))]
    fn step_map<'py>(
        &self,
        py: Python<'py>,
        xi: PyArrayLike1<'py, f64, AllowTypeChange>,
        slope: f64,
    ) -> PyResult<(Bound<'py, PyArray1<f64>>, Bound<'py, PyDict>)> {
        let v = xi
            .as_slice()
            .map_err(|e| arg_err(py, "xi", e.to_string()))?;
        if v.len() != NXI {
            return Err(arg_err(
                py,
                "xi",
                format!("expected 12 entries, got {}", v.len()),
            ));
        }
        if !slope.is_finite() {
            return Err(arg_err(py, "slope", "must be finite"));
        }
        let mut x = [0.0; NXI];
        x.copy_from_slice(v);
        let walker = Walker::new(self.model, self.params.clone(), NeckControl::PaperPd)
            .map_err(|e| to_py(py, e))?;
        let (res, next) = guarded(py, || walker.step_map(&x, slope))?;
        let info = PyDict::new(py);
        info.set_item("period", res.period)?;
        info.set_item(
            "step_vector",
            (res.toe_displacement[0], res.toe_displacement[1]),
        )?;
        info.set_item("fall_reason", fall_name(res.fall.map(|f| f.reason)))?;
        Ok((PyArray1::from_slice(py, &next), info))
    }

    /// The limit cycle (Newton from the paper's table), cached per (model, params) in the process.
    fn limit_cycle(&self, py: Python<'_>) -> PyResult<PyLimitCycle> {
        let (m, p) = (self.model, &self.params);
        let inner = guarded(py, || cached_limit_cycle(m, p))?;
        Ok(PyLimitCycle { inner })
    }

    /// Walk up to `steps` steps on rough terrain of texture `sigma` (rad) from the limit cycle (or
    /// from the pre-impact state `xi0`), slopes from the stream `(seed, episode)`. Returns a dict
    /// of numpy arrays, one row per completed step, plus `fall_reason` and, with `record=True`, a
    /// `trajectory` dict sampled every `stride` integration steps and at every heel strike.
    #[pyo3(signature = (steps, sigma = 0.0, seed = 0, episode = 0, record = false, stride = 1, xi0 = None))]
    #[allow(clippy::too_many_arguments)]
    fn simulate<'py>(
        &self,
        py: Python<'py>,
        steps: u64,
        sigma: f64,
        seed: u64,
        episode: u64,
        record: bool,
        stride: usize,
        xi0: Option<PyArrayLike1<'py, f64, AllowTypeChange>>,
    ) -> PyResult<Bound<'py, PyDict>> {
        if !(sigma.is_finite() && sigma >= 0.0) {
            return Err(arg_err(
                py,
                "sigma",
                format!("must be finite and >= 0, got {sigma}"),
            ));
        }
        if stride == 0 {
            return Err(arg_err(py, "stride", "must be >= 1"));
        }
        let start: Option<[f64; NXI]> = match &xi0 {
            None => None,
            Some(a) => {
                let v = a
                    .as_slice()
                    .map_err(|e| arg_err(py, "xi0", e.to_string()))?;
                if v.len() != NXI {
                    return Err(arg_err(py, "xi0", "expected 12 entries"));
                }
                let mut x = [0.0; NXI];
                x.copy_from_slice(v);
                Some(x)
            }
        };
        let (model, params) = (self.model, self.params.clone());
        let (out, traj, st0) = guarded(py, move || {
            let xi = match start {
                Some(x) => x,
                None => cached_limit_cycle(model, &params)?.xi,
            };
            let walker = Walker::new(model, params, NeckControl::PaperPd)?;
            let mut terrain = RoughTerrain::new(sigma, seed, episode);
            let first = terrain.next_slope();
            let mut st = walker.start_after_heel_strike(&xi, first)?;
            let st0 = st.clone();
            let mut traj = record.then(|| Trajectory::new(stride));
            let out = walker.walk(&mut st, &mut terrain, steps, traj.as_mut())?;
            Ok((out, traj, st0))
        })?;
        let d = PyDict::new(py);
        let n = out.steps.len();
        let col = |f: &dyn Fn(&crate::walker::StepRecord) -> f64| -> Vec<f64> {
            out.steps.iter().map(f).collect()
        };
        d.set_item(
            "index",
            PyArray1::from_vec(py, out.steps.iter().map(|s| s.index as i64).collect()),
        )?;
        d.set_item("time", PyArray1::from_vec(py, col(&|s| s.time)))?;
        d.set_item("period", PyArray1::from_vec(py, col(&|s| s.period)))?;
        let xi: Vec<f64> = out.steps.iter().flat_map(|s| s.xi).collect();
        d.set_item(
            "xi",
            Array2::from_shape_vec((n, NXI), xi)
                .map_err(|e| arg_err(py, "xi", e.to_string()))?
                .into_pyarray(py),
        )?;
        d.set_item(
            "step_length",
            PyArray1::from_vec(py, col(&|s| s.step_length)),
        )?;
        d.set_item("advance", PyArray1::from_vec(py, col(&|s| s.advance)))?;
        d.set_item("next_slope", PyArray1::from_vec(py, col(&|s| s.next_slope)))?;
        d.set_item(
            "liftoff",
            PyArray1::from_vec(py, out.steps.iter().map(|s| s.liftoff).collect()),
        )?;
        d.set_item(
            "max_extension",
            PyArray1::from_vec(py, col(&|s| s.max_extension)),
        )?;
        d.set_item(
            "toe_off_impulse",
            PyArray1::from_vec(py, col(&|s| s.impact.toe_off_impulse)),
        )?;
        d.set_item("first_slope", st0.slope)?;
        d.set_item("steps", n)?;
        d.set_item("fall_reason", fall_name(out.fall.map(|f| f.reason)))?;
        d.set_item("fall_forward", out.fall.map(|f| f.forward))?;
        match traj {
            None => d.set_item("trajectory", py.None())?,
            Some(t) => d.set_item("trajectory", trajectory_dict(py, &t)?)?,
        }
        Ok(d)
    }

    fn __repr__(&self) -> String {
        format!("Walker(model={:?})", model_name(self.model))
    }
}

fn mat<'py, const K: usize>(
    py: Python<'py>,
    v: &[[f64; K]],
) -> PyResult<Bound<'py, PyArray2<f64>>> {
    let flat: Vec<f64> = v.iter().flatten().copied().collect();
    Ok(Array2::from_shape_vec((v.len(), K), flat)
        .map_err(|e| arg_err(py, "trajectory", e.to_string()))?
        .into_pyarray(py))
}

fn trajectory_dict<'py>(py: Python<'py>, t: &Trajectory) -> PyResult<Bound<'py, PyDict>> {
    let d = PyDict::new(py);
    d.set_item("t", PyArray1::from_slice(py, &t.t))?;
    d.set_item(
        "step",
        PyArray1::from_vec(py, t.step.iter().map(|&s| s as i64).collect()),
    )?;
    d.set_item("q", mat(py, &t.q)?)?;
    d.set_item("qd", mat(py, &t.qd)?)?;
    d.set_item("f_toe", PyArray1::from_slice(py, &t.f_toe))?;
    d.set_item("tau_hip", PyArray1::from_slice(py, &t.tau_hip))?;
    d.set_item("tau_t", PyArray1::from_slice(py, &t.tau_t))?;
    d.set_item("tau_n", PyArray1::from_slice(py, &t.tau_n))?;
    d.set_item("tau_h", PyArray1::from_slice(py, &t.tau_h))?;
    d.set_item("energy", PyArray1::from_slice(py, &t.energy))?;
    d.set_item("power", PyArray1::from_slice(py, &t.power))?;
    d.set_item("stance_toe", mat(py, &t.stance_toe)?)?;
    d.set_item("slope", PyArray1::from_slice(py, &t.slope))?;
    Ok(d)
}

// ---------------------------------------------------------------------------------------------
// Module

/// The paper's limit-cycle table (starting guess and comparison, never a result).
#[pyfunction]
fn paper_limit_cycle_table<'py>(
    py: Python<'py>,
    model: &str,
) -> PyResult<Bound<'py, PyArray1<f64>>> {
    let m = model_arg(py, model)?;
    Ok(PyArray1::from_slice(py, &paper_table(m)))
}

/// Joint and mass positions (m) of configuration `q` (6,) relative to the stance toe: a dict with
/// hip, swing_toe, neck_base, head_base (x, y) and masses (5, 2) (stance leg, swing leg, torso,
/// neck, head).
#[pyfunction]
#[pyo3(signature = (q, params = None))]
fn skeleton_points<'py>(
    py: Python<'py>,
    q: PyArrayLike1<'py, f64, AllowTypeChange>,
    params: Option<&Bound<'py, PyAny>>,
) -> PyResult<Bound<'py, PyDict>> {
    let p = params_arg(py, params)?;
    let v = q.as_slice().map_err(|e| arg_err(py, "q", e.to_string()))?;
    if v.len() != NQ || v.iter().any(|x| !x.is_finite()) {
        return Err(arg_err(py, "q", "expected 6 finite entries"));
    }
    let mut qq = [0.0; NQ];
    qq.copy_from_slice(v);
    let s = skeleton(&qq, &p);
    let d = PyDict::new(py);
    d.set_item("hip", (s.hip[0], s.hip[1]))?;
    d.set_item("swing_toe", (s.swing_toe[0], s.swing_toe[1]))?;
    d.set_item("neck_base", (s.neck_base[0], s.neck_base[1]))?;
    d.set_item("head_base", (s.head_base[0], s.head_base[1]))?;
    d.set_item("masses", mat(py, &s.masses)?)?;
    Ok(d)
}

/// Raise a Rust panic inside a guarded call (tests that panics never crash Python).
#[pyfunction]
fn _panic_for_tests(py: Python<'_>) -> PyResult<()> {
    guarded(py, || -> Result<()> {
        panic!("deliberate panic for tests")
    })
}

#[pymodule]
#[pyo3(name = "_core")]
fn core_module(m: &Bound<'_, PyModule>) -> PyResult<()> {
    let py = m.py();
    let e = errors(py);
    m.add("HeadstabError", e.base.bind(py))?;
    m.add("InvalidParameterError", e.param.bind(py))?;
    m.add("InvalidArgumentError", e.arg.bind(py))?;
    m.add("SimulationDivergedError", e.diverged.bind(py))?;
    m.add("NoFixedPointError", e.no_fixed_point.bind(py))?;
    m.add_class::<PyWalkerParams>()?;
    m.add_class::<PyWalker>()?;
    m.add_class::<PyLimitCycle>()?;
    env::register(m)?;
    mfpt::register(m)?;
    reproduce::register(m)?;
    m.add_function(wrap_pyfunction!(paper_limit_cycle_table, m)?)?;
    m.add_function(wrap_pyfunction!(_panic_for_tests, m)?)?;
    m.add_function(wrap_pyfunction!(skeleton_points, m)?)?;
    m.add("SECTION_NAMES", PyList::new(py, SECTION_NAMES)?)?;
    m.add("COORD_NAMES", PyList::new(py, COORD_NAMES)?)?;
    m.add("NUMERIC_FIELDS", PyList::new(py, NUMERIC_FIELDS)?)?;
    m.add(
        "FALL_REASONS",
        PyList::new(py, FallReason::ALL.iter().map(|r| r.name()))?,
    )?;
    m.add("__version__", env!("CARGO_PKG_VERSION"))?;
    Ok(())
}
