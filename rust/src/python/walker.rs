//! `Walker` (dynamics, step-to-step map, simulation with trajectories) and `LimitCycle`.

use numpy::ndarray::{Array1, Array2};
use numpy::{
    AllowTypeChange, Complex64, IntoPyArray, PyArray1, PyArray2, PyArrayDyn, PyArrayLike1,
    PyArrayLikeDyn, PyUntypedArrayMethods,
};
use std::sync::atomic::{AtomicU64, Ordering};

use pyo3::prelude::*;
use pyo3::types::PyDict;

use super::*;
use crate::batch::cached_limit_cycle;
use crate::control::NeckDrive;
use crate::dynamics::accelerations_with_neck;
use crate::events::FallReason;
use crate::limit_cycle::LimitCycle;
use crate::model::{Model, NQ};
use crate::params::WalkerParams;
use crate::python::errors::to_py;
use crate::section::NXI;
use crate::terrain::check_sigma;
use crate::terrain::{RoughTerrain, SlopeSource};
use crate::trajectory::Trajectory;
use crate::walker::Walker;

// ---------------------------------------------------------------------------------------------
// LimitCycle

/// A fixed point of the step-to-step map on flat ground and the gait it describes.
#[pyclass(name = "LimitCycle", module = "headstab_gym._core", frozen)]
pub struct PyLimitCycle {
    pub(crate) inner: LimitCycle,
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
    pub(crate) model: Model,
    pub(crate) params: WalkerParams,
}

pub(crate) fn fall_name(r: Option<FallReason>) -> Option<&'static str> {
    r.map(|r| r.name())
}

pub(crate) fn rows<const K: usize>(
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
        let walker = Walker::new(self.model, self.params.clone(), NeckDrive::PaperPd)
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
        let inner = guarded_interruptible(py, || cached_limit_cycle(m, p))?;
        Ok(PyLimitCycle { inner })
    }

    /// Walk up to `steps` steps on rough terrain of texture `sigma` (rad) from the limit cycle (or
    /// from the pre-impact state `xi0`), slopes from the stream `(seed, episode)`. Returns a dict
    /// of numpy arrays, one row per completed step, plus `fall_reason` and, with `record=True`, a
    /// `trajectory` dict sampled every `stride` integration steps and at every heel strike.
    /// `progress`, when given, is called about every 20 ms with the walking steps completed so
    /// far (an exception from it stops the walk and is raised); Ctrl-C stops the walk too.
    #[pyo3(signature = (steps, sigma = 0.0, seed = 0, episode = 0, record = false, stride = 1, xi0 = None, progress = None))]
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
        progress: Option<Py<PyAny>>,
    ) -> PyResult<Bound<'py, PyDict>> {
        check_sigma(sigma).map_err(|e| to_py(py, e))?;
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
        if let Some(cb) = &progress {
            if !cb.bind(py).is_callable() {
                return Err(arg_err(py, "progress", "must be callable or None"));
            }
        }
        let (model, params) = (self.model, self.params.clone());
        let done = AtomicU64::new(0);
        let mut reported = 0u64;
        let poll = |py: Python<'_>| -> PyResult<()> {
            let n = done.load(Ordering::Relaxed);
            match &progress {
                Some(cb) if n != reported => {
                    reported = n;
                    cb.call1(py, (n,)).map(|_| ())
                }
                _ => Ok(()),
            }
        };
        let (out, traj, st0) = guarded_interruptible_polling(py, poll, || {
            let xi = match start {
                Some(x) => x,
                None => cached_limit_cycle(model, &params)?.xi,
            };
            let walker = Walker::new(model, params, NeckDrive::PaperPd)?;
            let mut terrain = RoughTerrain::new(sigma, seed, episode);
            let first = terrain.next_slope();
            let mut st = walker.start_after_heel_strike(&xi, first)?;
            let st0 = st.clone();
            let mut traj = record.then(|| Trajectory::new(stride));
            let out = walker.walk_counted(&mut st, &mut terrain, steps, traj.as_mut(), &done)?;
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

pub(crate) fn mat<'py, const K: usize>(
    py: Python<'py>,
    v: &[[f64; K]],
) -> PyResult<Bound<'py, PyArray2<f64>>> {
    let flat: Vec<f64> = v.iter().flatten().copied().collect();
    Ok(Array2::from_shape_vec((v.len(), K), flat)
        .map_err(|e| arg_err(py, "trajectory", e.to_string()))?
        .into_pyarray(py))
}

pub(crate) fn trajectory_dict<'py>(
    py: Python<'py>,
    t: &Trajectory,
) -> PyResult<Bound<'py, PyDict>> {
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
