//! `WalkerParams`: every number of the model, validated on assignment.

use pyo3::prelude::*;
use pyo3::types::{PyBool, PyDict, PyFloat};

use super::*;
use crate::error::HeadstabError;
use crate::model::Model;
use crate::params::{
    walker_params_table, Bound as ParamBound, FieldKind, FieldSpec, Integrator, WalkerParams,
    FIELDS, NUMERIC_FIELDS,
};

// ---------------------------------------------------------------------------------------------
// WalkerParams

/// All parameters of one walker (SI units, radians). Keyword arguments override the paper's
/// defaults; every assignment is validated and a bad value raises `InvalidParameterError` naming
/// the field (the object is left unchanged). Each field's unit, default, bounds and doc:
/// `WalkerParams.field_table()`.
#[pyclass(name = "WalkerParams", module = "headstab_gym._core")]
#[derive(Clone)]
pub struct PyWalkerParams {
    pub(crate) inner: WalkerParams,
}

pub(crate) fn parse_integrator(py: Python<'_>, v: &Bound<'_, PyAny>) -> PyResult<Integrator> {
    let text: String = if let Ok(s) = v.extract::<String>() {
        match s.as_str() {
            "rk4" => return Ok(Integrator::Rk4),
            "dormand_prince" => return Ok(Integrator::dormand_prince_default()),
            "rosenbrock_w" => return Ok(Integrator::rosenbrock_w_default()),
            "auto" => return Ok(Integrator::Auto),
            _ => {
                return Err(param_err(
                    py,
                    "integrator",
                    format!(
                        "expected 'rk4', 'dormand_prince', 'rosenbrock_w', 'auto' or a dict, \
                         got {s:?}"
                    ),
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
        Integrator::RosenbrockW { h, h_first } => {
            d.set_item("kind", "rosenbrock_w")?;
            d.set_item("h", h)?;
            d.set_item("h_first", h_first)?;
        }
        Integrator::Auto => d.set_item("kind", "auto")?,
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
    let Some(spec) = WalkerParams::spec(name) else {
        return Err(param_err(py, name, "unknown parameter"));
    };
    match spec.kind {
        FieldKind::Number => {
            if v.is_instance_of::<PyBool>() {
                return Err(param_err(py, name, "must be a number, got a bool"));
            }
            let x: f64 = v
                .extract()
                .map_err(|_| param_err(py, name, format!("must be a number, got {v}")))?;
            p.set(name, x).map_err(|e| to_py(py, e))
        }
        FieldKind::Flag => {
            let b = v
                .cast::<PyBool>()
                .map_err(|_| param_err(py, name, format!("must be a bool, got {v}")))?
                .is_true();
            *p.flag_mut(name).expect("a flag of the table") = b;
            Ok(())
        }
        FieldKind::Integrator => {
            p.integrator = parse_integrator(py, v)?;
            Ok(())
        }
    }
}

/// A validation error caused by assigning `field`: when it names another field (a constraint
/// between two fields), name the assigned one and say which constraint it broke. An error on a
/// part of the field (`integrator.rtol`) keeps its name.
pub(crate) fn blame(e: HeadstabError, field: &str) -> HeadstabError {
    match e {
        HeadstabError::InvalidParameter {
            field: other,
            reason,
        } if other != field && !other.starts_with(&format!("{field}.")) => {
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

/// A field's value as Python sees it: a float, a bool, or the integrator's dict.
trait FieldPy {
    fn to_py<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyAny>>;
}

impl FieldPy for f64 {
    fn to_py<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyAny>> {
        Ok(PyFloat::new(py, *self).into_any())
    }
}

impl FieldPy for bool {
    fn to_py<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyAny>> {
        Ok(PyBool::new(py, *self).to_owned().into_any())
    }
}

impl FieldPy for Integrator {
    fn to_py<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyAny>> {
        Ok(integrator_dict(py, self)?.into_any())
    }
}

/// Fields in the order `to_dict` and `field_names` list them: the numbers, the integrator, the
/// flags (each group in declaration order).
fn dict_order() -> impl Iterator<Item = &'static FieldSpec> {
    [FieldKind::Number, FieldKind::Integrator, FieldKind::Flag]
        .into_iter()
        .flat_map(|k| FIELDS.iter().filter(move |f| f.kind == k))
}

/// The Python side of the parameter table (`crate::params::walker_params_table`): one property
/// per field, its docstring the table's doc and unit, every assignment validated.
macro_rules! params_class {
    ($($f:ident / $set:ident : $ty:ty = $def:expr, $unit:literal, $bound:expr, $doc:literal;)*) => {
        impl PyWalkerParams {
            /// The Python value of field `name` (`None`: no such field).
            fn field_object<'py>(
                &self,
                py: Python<'py>,
                name: &str,
            ) -> PyResult<Option<Bound<'py, PyAny>>> {
                match name {
                    $(stringify!($f) => FieldPy::to_py(&self.inner.$f, py).map(Some),)*
                    _ => Ok(None),
                }
            }
        }

        #[pymethods]
        impl PyWalkerParams {
            $(
                #[doc = concat!($doc, " [", $unit, "]")]
                #[getter]
                fn $f<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyAny>> {
                    FieldPy::to_py(&self.inner.$f, py)
                }
                #[setter]
                fn $set(&mut self, py: Python<'_>, v: &Bound<'_, PyAny>) -> PyResult<()> {
                    self.assign(py, stringify!($f), v)
                }
            )*

            #[new]
            #[pyo3(signature = (**kwargs))]
            fn new(py: Python<'_>, kwargs: Option<&Bound<'_, PyDict>>) -> PyResult<Self> {
                Ok(PyWalkerParams {
                    inner: params_with(py, &WalkerParams::default(), kwargs)?,
                })
            }

            /// Names of the numeric fields, in declaration order.
            #[staticmethod]
            fn numeric_fields() -> Vec<&'static str> {
                NUMERIC_FIELDS.to_vec()
            }

            /// Names of every field: the numbers, the integrator, the flags.
            #[staticmethod]
            fn field_names() -> Vec<&'static str> {
                dict_order().map(|f| f.name).collect()
            }

            /// The parameter table, one ``(name, unit, default, bounds, doc)`` per field in declaration
            /// order: ``bounds`` is the admissible set in interval notation (``"(0, inf)"``,
            /// ``"[1e-7, 0.1]"``, ``"(0, l_p0)"``: below another field), ``None`` for the integrator and
            /// the flags. Every numeric field must also be finite.
            #[staticmethod]
            #[allow(clippy::type_complexity)]
            fn field_table(
                py: Python<'_>,
            ) -> PyResult<
                Vec<(
                    &'static str,
                    &'static str,
                    Bound<'_, PyAny>,
                    Option<String>,
                    &'static str,
                )>,
            > {
                let d = PyWalkerParams {
                    inner: WalkerParams::default(),
                };
                FIELDS
                    .iter()
                    .map(|f| {
                        let default = d.field_object(py, f.name)?.expect("a field of the table");
                        let bounds = (f.bound != ParamBound::NotNumeric).then(|| f.bound.interval());
                        Ok((f.name, f.unit, default, bounds, f.doc))
                    })
                    .collect()
            }

            /// A copy with the given fields replaced (validated together).
            #[pyo3(signature = (**kwargs))]
            fn replace(&self, py: Python<'_>, kwargs: Option<&Bound<'_, PyDict>>) -> PyResult<Self> {
                Ok(PyWalkerParams {
                    inner: params_with(py, &self.inner, kwargs)?,
                })
            }

            /// Plain dict of every field (JSON-compatible).
            fn to_dict<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyDict>> {
                let d = PyDict::new(py);
                for f in dict_order() {
                    d.set_item(f.name, self.field_object(py, f.name)?)?;
                }
                Ok(d)
            }

            /// From a dict as written by `to_dict`; missing fields take their defaults, unknown
            /// ones raise `InvalidParameterError`.
            #[staticmethod]
            fn from_dict(py: Python<'_>, d: &Bound<'_, PyDict>) -> PyResult<Self> {
                Ok(PyWalkerParams {
                    inner: params_with(py, &WalkerParams::default(), Some(d))?,
                })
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

            /// ``WalkerParams(...)`` with the fields that differ from the defaults.
            fn __repr__(&self, py: Python<'_>) -> PyResult<String> {
                let d = PyWalkerParams {
                    inner: WalkerParams::default(),
                };
                let mut parts = Vec::new();
                for f in FIELDS.iter() {
                    let v = self.field_object(py, f.name)?.expect("a field of the table");
                    let dv = d.field_object(py, f.name)?.expect("a field of the table");
                    if !v.eq(&dv)? {
                        parts.push(format!("{}={}", f.name, v.repr()?));
                    }
                }
                Ok(format!("WalkerParams({})", parts.join(", ")))
            }

            fn __reduce__<'py>(slf: &Bound<'py, Self>) -> PyResult<(Bound<'py, PyAny>, (String,))> {
                let cls = slf.get_type().getattr("from_json")?;
                Ok((cls, (slf.borrow().inner.to_json(),)))
            }
        }
    };
}

walker_params_table!(params_class);

impl PyWalkerParams {
    /// Assign `v` to field `name`, validated with every other field; on error `self` is left
    /// unchanged and the error names `name`.
    fn assign(&mut self, py: Python<'_>, name: &str, v: &Bound<'_, PyAny>) -> PyResult<()> {
        let mut p = self.inner.clone();
        apply_field(py, &mut p, name, v)?;
        p.validate().map_err(|e| to_py(py, blame(e, name)))?;
        self.inner = p;
        Ok(())
    }
}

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
