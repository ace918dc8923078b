//! The PyO3 layer: the native module `headstab_gym._core`.
//!
//! Only conversions live here: numpy arrays in and out, Rust errors to Python exception classes,
//! and the GIL released around every Rust loop. Every bound call runs inside
//! [`guarded`], which also turns a Rust panic into a `HeadstabError` instead of a crash.

mod convert;
mod env;
mod errors;
mod mfpt;
mod params;
mod reproduce;
mod walker;

use numpy::{AllowTypeChange, PyArray1, PyArrayLike1};
use pyo3::prelude::*;
use pyo3::types::{PyDict, PyList};

use crate::error::Result;
use crate::events::FallReason;
use crate::limit_cycle::paper_table;
use crate::model::{skeleton, COORD_NAMES, NQ};
use crate::params::NUMERIC_FIELDS;
use crate::section::SECTION_NAMES;

use errors::*;
use params::*;
use walker::*;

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
