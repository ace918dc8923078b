//! Strict conversions of Python arguments: each names the argument it rejects (a bool is not a
//! number, a string is not a bool, a float is not a count).

use pyo3::prelude::*;
use pyo3::types::{PyBool, PyDict};

use super::{arg_err, to_py};
use crate::control::NeckLaw;

/// A real number: int, float or a numpy scalar; never a bool or a string.
pub(super) fn real(py: Python<'_>, name: &str, v: &Bound<'_, PyAny>) -> PyResult<f64> {
    if v.is_instance_of::<PyBool>() || v.is_instance_of::<pyo3::types::PyString>() {
        return Err(arg_err(py, name, format!("must be a real number, got {v}")));
    }
    v.extract::<f64>()
        .map_err(|_| arg_err(py, name, format!("must be a real number, got {v}")))
}

/// A bool (Python or numpy); never a string or a number.
pub(super) fn flag(py: Python<'_>, name: &str, v: &Bound<'_, PyAny>) -> PyResult<bool> {
    let is_bool = v.is_instance_of::<PyBool>()
        || v.get_type()
            .name()
            .map(|n| n == "bool" || n == "bool_")
            .unwrap_or(false);
    if !is_bool {
        return Err(arg_err(py, name, format!("must be True or False, got {v}")));
    }
    v.extract::<bool>()
        .map_err(|_| arg_err(py, name, format!("must be True or False, got {v}")))
}

/// A non-negative integer (Python int or numpy integer); never a float or a bool.
pub(super) fn count(py: Python<'_>, name: &str, v: &Bound<'_, PyAny>) -> PyResult<u64> {
    if v.is_instance_of::<PyBool>() {
        return Err(arg_err(py, name, format!("must be an integer, got {v}")));
    }
    v.extract::<u64>().map_err(|_| {
        arg_err(
            py,
            name,
            format!("must be an integer in [0, 2**64 - 1], got {v}"),
        )
    })
}

/// Exactly `N` real numbers.
pub(super) fn reals<const N: usize>(
    py: Python<'_>,
    name: &str,
    v: &Bound<'_, PyAny>,
) -> PyResult<[f64; N]> {
    let bad = || arg_err(py, name, format!("must be {N} real numbers, got {v}"));
    if v.is_instance_of::<pyo3::types::PyString>() {
        return Err(bad());
    }
    let items: Vec<Bound<'_, PyAny>> = v
        .try_iter()
        .map_err(|_| bad())?
        .collect::<PyResult<_>>()
        .map_err(|_| bad())?;
    if items.len() != N {
        return Err(bad());
    }
    let mut out = [0.0; N];
    for (o, it) in out.iter_mut().zip(&items) {
        *o = real(py, name, it).map_err(|_| bad())?;
    }
    Ok(out)
}

/// A neck law from `{"neck": 6 reals, "head": 6 reals, "bias": 2 reals (optional)}` or None.
pub(super) fn neck_law_arg(py: Python<'_>, v: &Bound<'_, PyAny>) -> PyResult<Option<NeckLaw>> {
    if v.is_none() {
        return Ok(None);
    }
    let d = v.cast::<PyDict>().map_err(|_| {
        arg_err(
            py,
            "neck_law",
            "must be None or a dict with 'neck' and 'head' (6 gains each) and optional 'bias'",
        )
    })?;
    let mut law = NeckLaw {
        neck: [0.0; 6],
        head: [0.0; 6],
        bias: [0.0; 2],
    };
    let mut seen = (false, false);
    for (k, val) in d.iter() {
        let key: String = k
            .extract()
            .map_err(|_| arg_err(py, "neck_law", "keys must be strings"))?;
        match key.as_str() {
            "neck" => {
                law.neck = reals::<6>(py, "neck_law.neck", &val)?;
                seen.0 = true;
            }
            "head" => {
                law.head = reals::<6>(py, "neck_law.head", &val)?;
                seen.1 = true;
            }
            "bias" => law.bias = reals::<2>(py, "neck_law.bias", &val)?,
            other => {
                return Err(arg_err(
                    py,
                    "neck_law",
                    format!("unknown key {other:?} (neck, head, bias)"),
                ))
            }
        }
    }
    if !(seen.0 && seen.1) {
        return Err(arg_err(py, "neck_law", "needs both 'neck' and 'head'"));
    }
    law.validate().map_err(|e| to_py(py, e))?;
    Ok(Some(law))
}

pub(super) fn neck_law_dict<'py>(py: Python<'py>, law: &NeckLaw) -> PyResult<Bound<'py, PyDict>> {
    let d = PyDict::new(py);
    d.set_item("neck", law.neck.to_vec())?;
    d.set_item("head", law.head.to_vec())?;
    d.set_item("bias", law.bias.to_vec())?;
    Ok(d)
}
