//! Bindings of the native policies and the MFPT estimators.

use std::sync::Arc;

use numpy::ndarray::Array2;
use numpy::{AllowTypeChange, IntoPyArray, PyArray2, PyArrayLikeDyn, PyUntypedArrayMethods};
use pyo3::prelude::*;

use super::{arg_err, guarded, guarded_gil};
use crate::policy::{NeckPolicy, PolicyFile};

/// A learned neck controller exported by `headstab_gym.export.export_sb3`, evaluated in Rust.
///
/// :param json: the policy file's text (format ``headstab-policy-v1``).
#[pyclass(name = "NativePolicy", module = "headstab_gym._core", frozen)]
pub struct PyNativePolicy {
    pub(crate) file: Arc<PolicyFile>,
    pub(crate) text: String,
}

#[pymethods]
impl PyNativePolicy {
    #[new]
    fn new(py: Python<'_>, json: String) -> PyResult<Self> {
        let text = json.clone();
        let file = guarded(py, move || PolicyFile::from_json(&json))?;
        Ok(PyNativePolicy {
            file: Arc::new(file),
            text,
        })
    }

    /// Length of the observation the policy expects.
    #[getter]
    fn obs_dim(&self) -> usize {
        self.file.control.obs_dim()
    }

    /// The policy file as JSON text.
    fn to_json(&self) -> String {
        self.text.clone()
    }

    /// Raw network outputs (before clipping to [-1, 1]) for a batch ``(N, obs_dim)`` or one
    /// observation ``(obs_dim,)``; always returns ``(N, 2)`` float64.
    fn act<'py>(
        &self,
        py: Python<'py>,
        obs: PyArrayLikeDyn<'py, f32, AllowTypeChange>,
    ) -> PyResult<Bound<'py, PyArray2<f64>>> {
        let d = self.file.control.obs_dim();
        let shape = obs.shape().to_vec();
        let rows = match shape.as_slice() {
            [n] if *n == d => 1,
            [r, n] if *n == d => *r,
            _ => {
                return Err(arg_err(
                    py,
                    "obs",
                    format!("expected shape (N, {d}) or ({d},), got {shape:?}"),
                ))
            }
        };
        let flat: Vec<f32> = obs.as_array().iter().copied().collect();
        if flat.iter().any(|v| !v.is_finite()) {
            return Err(arg_err(py, "obs", "observations must be finite"));
        }
        let file = self.file.clone();
        let out = guarded(py, move || {
            let mut out = Array2::<f64>::zeros((rows, 2));
            for (i, row) in flat.chunks(d).enumerate() {
                let a = file.mlp.act(row);
                out[(i, 0)] = a[0];
                out[(i, 1)] = a[1];
            }
            Ok(out)
        })?;
        guarded_gil(py, || Ok(out.into_pyarray(py)))
    }
}

/// Register this file's classes and functions on the module.
pub(crate) fn register(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add_class::<PyNativePolicy>()?;
    Ok(())
}
