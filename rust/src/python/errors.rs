//! Exceptions: the core's errors as Python exception classes, and the guards that release the GIL
//! around Rust work and turn a panic into `HeadstabError` instead of a crash.

use std::panic::{catch_unwind, AssertUnwindSafe};

use pyo3::exceptions::{PyException, PyValueError};
use pyo3::prelude::*;
use pyo3::sync::PyOnceLock;
use pyo3::types::{PyDict, PyTuple, PyType};
use pyo3::IntoPyObjectExt;

use crate::error::{HeadstabError, Result};

// ---------------------------------------------------------------------------------------------
// Exceptions

pub(crate) struct ErrorTypes {
    pub(crate) base: Py<PyType>,
    pub(crate) param: Py<PyType>,
    pub(crate) arg: Py<PyType>,
    pub(crate) diverged: Py<PyType>,
    pub(crate) no_fixed_point: Py<PyType>,
}

pub(crate) static ERRORS: PyOnceLock<ErrorTypes> = PyOnceLock::new();

pub(crate) fn make_type<'py>(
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

pub(crate) fn errors(py: Python<'_>) -> &ErrorTypes {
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

pub(crate) fn instance(
    py: Python<'_>,
    ty: &Py<PyType>,
    msg: String,
    attrs: &[(&str, PyObject)],
) -> PyErr {
    let make = || -> PyResult<PyErr> {
        let inst = ty.bind(py).call1((msg,))?;
        for (k, v) in attrs {
            inst.setattr(*k, v)?;
        }
        Ok(PyErr::from_value(inst))
    };
    make().unwrap_or_else(|e| e)
}

pub(crate) type PyObject = Py<PyAny>;

pub(crate) fn obj<'py, T: IntoPyObject<'py>>(py: Python<'py>, v: T) -> PyObject {
    match v.into_bound_py_any(py) {
        Ok(b) => b.unbind(),
        Err(_) => py.None(),
    }
}

/// The error's message followed by its chain of causes (`a: b: c`), each named once.
fn message_with_causes(e: &HeadstabError) -> String {
    let mut msg = e.to_string();
    let mut cause = std::error::Error::source(e);
    while let Some(c) = cause {
        let text = c.to_string();
        if !msg.contains(&text) {
            msg.push_str(": ");
            msg.push_str(&text);
        }
        cause = c.source();
    }
    msg
}

/// Map a core error to its Python exception class.
pub(crate) fn to_py(py: Python<'_>, e: HeadstabError) -> PyErr {
    let t = errors(py);
    let msg = message_with_causes(&e);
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
        HeadstabError::Json { what, source } => instance(
            py,
            &t.arg,
            msg,
            &[
                ("name", obj(py, what)),
                ("reason", obj(py, source.to_string())),
            ],
        ),
        HeadstabError::Diverged { t: time, steps } => instance(
            py,
            &t.diverged,
            msg,
            &[("t", obj(py, time)), ("steps", obj(py, steps))],
        ),
        HeadstabError::NoFixedPoint { .. } => instance(py, &t.no_fixed_point, msg, &[]),
        HeadstabError::UnexpectedFall { reason, .. } => {
            instance(py, &t.base, msg, &[("reason", obj(py, reason.name()))])
        }
        HeadstabError::Interrupted => pyo3::exceptions::PyKeyboardInterrupt::new_err(msg),
        HeadstabError::NotContracting(_) | HeadstabError::CachePoisoned(_) => {
            instance(py, &t.base, msg, &[])
        }
    }
}

pub(crate) fn panic_message(p: Box<dyn std::any::Any + Send>) -> String {
    if let Some(s) = p.downcast_ref::<&str>() {
        (*s).to_string()
    } else if let Some(s) = p.downcast_ref::<String>() {
        s.clone()
    } else {
        "unknown panic payload".to_string()
    }
}

/// Run `f` with the GIL released; errors become Python exceptions and panics `HeadstabError`.
pub(crate) fn guarded<T: Send, F: FnOnce() -> Result<T> + Send>(
    py: Python<'_>,
    f: F,
) -> PyResult<T> {
    unwound(py, py.detach(|| catch_unwind(AssertUnwindSafe(f))))
}

/// The outcome of guarded work as a Python result: its value, its error as a Python exception,
/// or a panic as `HeadstabError` naming it.
fn unwound<T>(py: Python<'_>, out: std::thread::Result<Result<T>>) -> PyResult<T> {
    match out {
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

/// Like [`guarded`], for calls that may run long: the work runs on a scoped thread while this
/// thread polls Python's signal handlers every 20 ms; a pending `KeyboardInterrupt` (Ctrl-C)
/// asks the core to stop ([`crate::cancel`], polled every 64 integration steps) and is raised
/// once the work has unwound.
pub(crate) fn guarded_interruptible<T: Send, F: FnOnce() -> Result<T> + Send>(
    py: Python<'_>,
    f: F,
) -> PyResult<T> {
    guarded_interruptible_polling(py, |_| Ok(()), f)
}

/// [`guarded_interruptible`] that also calls `poll` with the GIL held at every 20 ms check
/// (a progress report); an exception from `poll` stops the work as Ctrl-C does and is raised.
pub(crate) fn guarded_interruptible_polling<T, F, P>(
    py: Python<'_>,
    mut poll: P,
    f: F,
) -> PyResult<T>
where
    T: Send,
    F: FnOnce() -> Result<T> + Send,
    P: FnMut(Python<'_>) -> PyResult<()> + Send,
{
    crate::cancel::clear();
    let mut pending: Option<PyErr> = None;
    let out = py.detach(|| {
        std::thread::scope(|s| {
            let h = s.spawn(|| catch_unwind(AssertUnwindSafe(f)));
            while !h.is_finished() {
                std::thread::sleep(std::time::Duration::from_millis(20));
                if pending.is_none() {
                    if let Err(e) = Python::attach(|py| {
                        py.check_signals()?;
                        poll(py)
                    }) {
                        pending = Some(e);
                        crate::cancel::request();
                    }
                }
            }
            h.join().unwrap_or_else(Err)
        })
    });
    crate::cancel::clear();
    if let Some(e) = pending {
        return Err(e);
    }
    unwound(py, out)
}

/// Like [`guarded`] but keeping the GIL (for short calls that touch Python objects).
pub(crate) fn guarded_gil<T, F: FnOnce() -> PyResult<T>>(py: Python<'_>, f: F) -> PyResult<T> {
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

pub(crate) fn arg_err(py: Python<'_>, name: &str, reason: impl Into<String>) -> PyErr {
    to_py(py, HeadstabError::arg(name, reason))
}

pub(crate) fn param_err(py: Python<'_>, field: &str, reason: impl Into<String>) -> PyErr {
    to_py(py, HeadstabError::param(field, reason))
}
