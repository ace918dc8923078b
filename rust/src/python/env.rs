//! Bindings of the environment engine: `BatchEnv` (the engine of `HeadStabWalker-v0` and its
//! vector env) and `env_defaults()`, the one source of the env's default arguments.

use numpy::ndarray::Array2;
use numpy::{
    AllowTypeChange, IntoPyArray, PyArray1, PyArray2, PyArrayDyn, PyArrayLikeDyn, PyArrayMethods,
};
use pyo3::prelude::*;
use pyo3::types::{PyDict, PyTuple};

use super::convert::{count, flag, neck_law_arg, neck_law_dict, real, reals};
use super::PyWalkerParams;
use super::{arg_err, fall_name, guarded, guarded_gil, mat, model_name, params_arg, to_py};
use crate::batch::{AutoReset, BatchEnv, BatchSnapshot, EnvConfig, EnvSlot, StepOut};
use crate::env_spec::{ActAt, NeckMode, DEFAULT_NECK_MODE};
use crate::events::FallReason;
use crate::model::skeleton;

/// The names `BatchEnv` and the Python envs accept as configuration, in documentation order.
pub(super) const CONFIG_KEYS: [&str; 18] = [
    "neck_control",
    "terrain_sigma",
    "control_dt",
    "act_at",
    "torque_limits",
    "setpoint_range",
    "gain_scales",
    "gain_scale_range",
    "neck_law",
    "observe_next_slope",
    "observe_previous_action",
    "max_walking_steps",
    "max_episode_steps",
    "params",
    "step_reward",
    "ctrl_cost_weight",
    "fall_penalty",
    "reset_noise_scale",
];

fn optional_count(py: Python<'_>, name: &str, v: &Bound<'_, PyAny>) -> PyResult<Option<u64>> {
    if v.is_none() {
        Ok(None)
    } else {
        count(py, name, v).map(Some)
    }
}

/// An env configuration from keyword arguments over the defaults; unknown keys are errors.
pub(super) fn env_config(py: Python<'_>, kw: Option<&Bound<'_, PyDict>>) -> PyResult<EnvConfig> {
    let mut cfg = EnvConfig::new(DEFAULT_NECK_MODE);
    let Some(kw) = kw else {
        return Ok(cfg);
    };
    for (k, v) in kw.iter() {
        let key: String = k.extract()?;
        let c = &mut cfg.control;
        match key.as_str() {
            "neck_control" => {
                let s: String = v.extract().map_err(|_| {
                    arg_err(py, "neck_control", format!("must be a string, got {v}"))
                })?;
                c.mode = NeckMode::parse(&s).map_err(|e| to_py(py, e))?;
            }
            "control_dt" => c.control_dt = real(py, &key, &v)?,
            "act_at" => {
                let s: String = v
                    .extract()
                    .map_err(|_| arg_err(py, "act_at", format!("must be a string, got {v}")))?;
                c.act_at = ActAt::parse(&s).map_err(|e| to_py(py, e))?;
            }
            "torque_limits" => c.torque_limits = reals::<2>(py, &key, &v)?,
            "setpoint_range" => c.setpoint_range = reals::<2>(py, &key, &v)?,
            "gain_scales" => c.gain_scales = flag(py, &key, &v)?,
            "gain_scale_range" => c.gain_scale_range = real(py, &key, &v)?,
            "neck_law" => c.neck_law = neck_law_arg(py, &v)?,
            "observe_next_slope" => c.observe_next_slope = flag(py, &key, &v)?,
            "observe_previous_action" => c.observe_previous_action = flag(py, &key, &v)?,
            "terrain_sigma" => cfg.terrain_sigma = real(py, &key, &v)?,
            "max_walking_steps" => cfg.max_walking_steps = optional_count(py, &key, &v)?,
            "max_episode_steps" => cfg.max_episode_steps = optional_count(py, &key, &v)?,
            "params" => cfg.params = params_arg(py, Some(&v))?,
            "step_reward" => cfg.step_reward = real(py, &key, &v)?,
            "ctrl_cost_weight" => cfg.ctrl_cost_weight = real(py, &key, &v)?,
            "fall_penalty" => cfg.fall_penalty = real(py, &key, &v)?,
            "reset_noise_scale" => cfg.reset_noise_scale = real(py, &key, &v)?,
            _ => {
                return Err(arg_err(
                    py,
                    &key,
                    format!(
                        "unknown env argument (accepted: {})",
                        CONFIG_KEYS.join(", ")
                    ),
                ))
            }
        }
    }
    cfg.validate().map_err(|e| to_py(py, e))?;
    Ok(cfg)
}

/// The configuration as the keyword arguments that rebuild it.
pub(super) fn config_dict<'py>(py: Python<'py>, cfg: &EnvConfig) -> PyResult<Bound<'py, PyDict>> {
    let c = &cfg.control;
    let d = PyDict::new(py);
    d.set_item("neck_control", c.mode.name())?;
    d.set_item("terrain_sigma", cfg.terrain_sigma)?;
    d.set_item("control_dt", c.control_dt)?;
    d.set_item("act_at", c.act_at.name())?;
    d.set_item("torque_limits", (c.torque_limits[0], c.torque_limits[1]))?;
    d.set_item("setpoint_range", (c.setpoint_range[0], c.setpoint_range[1]))?;
    d.set_item("gain_scales", c.gain_scales)?;
    d.set_item("gain_scale_range", c.gain_scale_range)?;
    match &c.neck_law {
        Some(l) => d.set_item("neck_law", neck_law_dict(py, l)?)?,
        None => d.set_item("neck_law", py.None())?,
    }
    d.set_item("observe_next_slope", c.observe_next_slope)?;
    d.set_item("observe_previous_action", c.observe_previous_action)?;
    d.set_item("max_walking_steps", cfg.max_walking_steps)?;
    d.set_item("max_episode_steps", cfg.max_episode_steps)?;
    d.set_item(
        "params",
        PyWalkerParams {
            inner: cfg.params.clone(),
        },
    )?;
    d.set_item("step_reward", cfg.step_reward)?;
    d.set_item("ctrl_cost_weight", cfg.ctrl_cost_weight)?;
    d.set_item("fall_penalty", cfg.fall_penalty)?;
    d.set_item("reset_noise_scale", cfg.reset_noise_scale)?;
    Ok(d)
}

/// The default configuration of `HeadStabWalker-v0` (the keyword arguments of ``BatchEnv`` and
/// of the Python envs), the one place these defaults are defined.
#[pyfunction]
fn env_defaults(py: Python<'_>) -> PyResult<Bound<'_, PyDict>> {
    config_dict(py, &EnvConfig::new(DEFAULT_NECK_MODE))
}

/// The ``control`` section (a policy file's) of an env configuration, as JSON.
#[pyfunction]
#[pyo3(signature = (**config))]
fn control_spec_json(py: Python<'_>, config: Option<&Bound<'_, PyDict>>) -> PyResult<String> {
    let cfg = env_config(py, config)?;
    serde_json::to_string(&cfg.control).map_err(|e| arg_err(py, "config", e.to_string()))
}

// ---------------------------------------------------------------------------------------------
// BatchEnv

/// The environment engine: `num_envs` walkers stepped together in Rust (rayon, GIL released).
/// Used by `HeadStabWalkerEnv` (one walker) and `HeadStabVectorEnv`; not meant to be used
/// directly. Keyword arguments: see `env_defaults()`.
#[pyclass(name = "BatchEnv", module = "headstab_gym._core")]
pub struct PyBatchEnv {
    inner: BatchEnv,
    n: usize,
    d: usize,
    k: usize,
}

fn fall_code(r: Option<FallReason>) -> i8 {
    match r {
        None => -1,
        Some(r) => FallReason::ALL.iter().position(|&x| x == r).unwrap_or(0) as i8,
    }
}

fn actions_shape_err(py: Python<'_>, n: usize, k: usize, shape: &[usize]) -> PyErr {
    let want = if n == 1 {
        format!("({k},) or (1, {k})")
    } else {
        format!("({n}, {k})")
    };
    arg_err(
        py,
        "action",
        format!("expected shape {want}, got {shape:?}"),
    )
}

/// Copy `n` rows of `k` actions out of an array view, checking finiteness on the way.
fn actions_from_view<T: Copy + Into<f64>>(
    py: Python<'_>,
    v: numpy::ndarray::ArrayViewD<'_, T>,
    n: usize,
    k: usize,
) -> PyResult<Vec<f64>> {
    let ok = match v.shape() {
        [m] => n == 1 && *m == k,
        [m, c] => *m == n && *c == k,
        _ => false,
    };
    if !ok {
        return Err(actions_shape_err(py, n, k, v.shape()));
    }
    let out: Vec<f64> = v.iter().map(|&x| x.into()).collect();
    if !out.iter().all(|a| a.is_finite()) {
        return Err(arg_err(py, "action", "must be finite (got NaN or inf)"));
    }
    Ok(out)
}

fn actions_arg(py: Python<'_>, a: &Bound<'_, PyAny>, n: usize, k: usize) -> PyResult<Vec<f64>> {
    // fast paths: float64 / float32 arrays are read in place (no conversion, no temporary)
    if let Ok(arr) = a.cast::<PyArrayDyn<f64>>() {
        if let Ok(r) = arr.try_readonly() {
            return actions_from_view(py, r.as_array(), n, k);
        }
    }
    if let Ok(arr) = a.cast::<PyArrayDyn<f32>>() {
        if let Ok(r) = arr.try_readonly() {
            return actions_from_view(py, r.as_array(), n, k);
        }
    }
    let arr = PyArrayLikeDyn::<f64, AllowTypeChange>::extract(a.as_borrowed()).map_err(|_| {
        arg_err(
            py,
            "action",
            format!("must be an array of numbers, got {a}"),
        )
    })?;
    actions_from_view(py, arr.as_array(), n, k)
}

impl PyBatchEnv {
    /// Env `index`, or a ValueError naming the index.
    fn slot(&self, py: Python<'_>, index: usize) -> PyResult<&EnvSlot> {
        let n = self.inner.slots.len();
        self.inner
            .slots
            .get(index)
            .ok_or_else(|| arg_err(py, "index", format!("{index} out of range for {n} envs")))
    }
}

#[pymethods]
impl PyBatchEnv {
    #[new]
    #[pyo3(signature = (num_envs = None, autoreset = "disabled", **config))]
    fn new(
        py: Python<'_>,
        num_envs: Option<&Bound<'_, PyAny>>,
        autoreset: &str,
        config: Option<&Bound<'_, PyDict>>,
    ) -> PyResult<Self> {
        let n = match num_envs {
            Some(v) => count(py, "num_envs", v)?,
            None => 1,
        };
        if !(1..=1_000_000).contains(&n) {
            return Err(arg_err(
                py,
                "num_envs",
                format!("must lie in [1, 1000000], got {n}"),
            ));
        }
        let n = n as usize;
        let autoreset = match autoreset {
            "disabled" => AutoReset::Disabled,
            "next_step" => AutoReset::NextStep,
            "same_step" => AutoReset::SameStep,
            _ => {
                return Err(arg_err(
                    py,
                    "autoreset",
                    "expected 'disabled', 'next_step' or 'same_step'",
                ))
            }
        };
        let mut cfg = env_config(py, config)?;
        cfg.autoreset = autoreset;
        let (d, k) = (cfg.obs_dim(), cfg.action_dim());
        let inner = guarded(py, move || BatchEnv::new(cfg, n))?;
        Ok(PyBatchEnv { inner, n, d, k })
    }

    #[getter]
    fn num_envs(&self) -> usize {
        self.n
    }

    #[getter]
    fn obs_dim(&self) -> usize {
        self.d
    }

    #[getter]
    fn action_dim(&self) -> usize {
        self.k
    }

    #[getter]
    fn control_dt(&self) -> f64 {
        self.inner.config().control.control_dt
    }

    #[getter]
    fn torque_limits(&self) -> (f64, f64) {
        let t = self.inner.config().control.torque_limits;
        (t[0], t[1])
    }

    /// The action mode ("torque", "residual", "setpoint", "pd", "rigid").
    #[getter]
    fn neck_control(&self) -> &'static str {
        self.inner.config().control.mode.name()
    }

    #[getter]
    fn model(&self) -> &'static str {
        model_name(self.inner.config().control.mode.model())
    }

    #[getter]
    fn params(&self) -> PyWalkerParams {
        PyWalkerParams {
            inner: self.inner.config().params.clone(),
        }
    }

    /// Names of the observation entries, in order.
    #[getter]
    fn obs_names(&self) -> Vec<String> {
        self.inner.config().control.obs_names()
    }

    /// The configuration as the keyword arguments that rebuild it.
    fn config<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyDict>> {
        config_dict(py, self.inner.config())
    }

    /// The ``control`` section of a policy file for this env, as JSON.
    fn control_json(&self, py: Python<'_>) -> PyResult<String> {
        serde_json::to_string(&self.inner.config().control)
            .map_err(|e| arg_err(py, "control", e.to_string()))
    }

    /// The terrain texture (rad) of the episodes that start from now on.
    #[getter]
    fn terrain_sigma(&self) -> f64 {
        self.inner.config().terrain_sigma
    }

    /// Change the terrain texture (rad) from each env's next reset on (a curriculum).
    #[setter]
    fn set_terrain_sigma(&mut self, py: Python<'_>, sigma: &Bound<'_, PyAny>) -> PyResult<()> {
        let s = real(py, "terrain_sigma", sigma)?;
        self.inner.set_terrain_sigma(s).map_err(|e| to_py(py, e))
    }

    /// The whole engine as JSON (configuration, every walker's state, counters and held action):
    /// ``BatchEnv.restore(text)`` continues exactly where this one is.
    fn snapshot(&self, py: Python<'_>) -> PyResult<String> {
        serde_json::to_string(&self.inner.snapshot())
            .map_err(|e| arg_err(py, "snapshot", e.to_string()))
    }

    /// The engine of a ``snapshot()``.
    #[staticmethod]
    fn restore(py: Python<'_>, text: &str) -> PyResult<Self> {
        let snap: BatchSnapshot = serde_json::from_str(text)
            .map_err(|e| arg_err(py, "snapshot", format!("not a BatchEnv snapshot: {e}")))?;
        let inner = guarded(py, move || BatchEnv::restore(&snap))?;
        let cfg = inner.config();
        let (n, d, k) = (inner.len(), cfg.obs_dim(), cfg.action_dim());
        Ok(PyBatchEnv { inner, n, d, k })
    }

    /// Pickling and copying go through ``snapshot``/``restore`` (a copy steps as its original).
    fn __reduce__<'py>(slf: &Bound<'py, Self>) -> PyResult<(Bound<'py, PyAny>, (String,))> {
        let py = slf.py();
        let text = slf.borrow().snapshot(py)?;
        Ok((slf.get_type().getattr("restore")?, (text,)))
    }

    fn __copy__(&self, py: Python<'_>) -> PyResult<Self> {
        Self::restore(py, &self.snapshot(py)?)
    }

    fn __deepcopy__(&self, py: Python<'_>, _memo: &Bound<'_, PyAny>) -> PyResult<Self> {
        Self::restore(py, &self.snapshot(py)?)
    }

    /// The pre-impact limit-cycle state episodes start from.
    #[getter]
    fn cycle_xi<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray1<f64>> {
        PyArray1::from_slice(py, &self.inner.cycle_xi())
    }

    /// Reset every env (seeds: one int or None per env; None continues with the next episode of
    /// the env's last seed). Returns the observations (num_envs, obs_dim) float32.
    #[pyo3(signature = (seeds = None))]
    fn reset<'py>(
        &mut self,
        py: Python<'py>,
        seeds: Option<&Bound<'py, PyAny>>,
    ) -> PyResult<Bound<'py, PyArray2<f32>>> {
        let seeds: Vec<Option<u64>> = match seeds {
            None => vec![None; self.n],
            Some(s) if s.is_none() => vec![None; self.n],
            Some(s) => {
                let items: Vec<Bound<'py, PyAny>> = s
                    .try_iter()
                    .map_err(|_| arg_err(py, "seeds", "must be a sequence of int or None"))?
                    .collect::<PyResult<_>>()?;
                items
                    .iter()
                    .map(|v| {
                        if v.is_none() {
                            Ok(None)
                        } else {
                            count(py, "seed", v).map(Some)
                        }
                    })
                    .collect::<PyResult<_>>()?
            }
        };
        if seeds.len() != self.n {
            return Err(arg_err(
                py,
                "seeds",
                format!("expected {} seeds, got {}", self.n, seeds.len()),
            ));
        }
        let inner = &mut self.inner;
        guarded(py, || {
            for (i, s) in seeds.iter().enumerate() {
                inner.reset(i, *s)?;
            }
            Ok(())
        })?;
        self.observations(py)
    }

    /// Reset env `index` only; returns its observation (obs_dim,).
    #[pyo3(signature = (index, seed = None))]
    fn reset_one<'py>(
        &mut self,
        py: Python<'py>,
        index: usize,
        seed: Option<&Bound<'py, PyAny>>,
    ) -> PyResult<Bound<'py, PyArray1<f32>>> {
        let seed = match seed {
            Some(s) if !s.is_none() => Some(count(py, "seed", s)?),
            _ => None,
        };
        let inner = &mut self.inner;
        guarded(py, || inner.reset(index, seed))?;
        let mut o = vec![0.0f32; self.d];
        self.inner.observe(index, &mut o);
        Ok(PyArray1::from_vec(py, o))
    }

    /// Reset env `index` to episode `episode` of the run seeded `seed` (the terrain of episode
    /// `episode` of the direct MFPT estimator with that seed); returns its observation.
    fn reset_episode<'py>(
        &mut self,
        py: Python<'py>,
        index: usize,
        seed: &Bound<'py, PyAny>,
        episode: &Bound<'py, PyAny>,
    ) -> PyResult<Bound<'py, PyArray1<f32>>> {
        let seed = count(py, "seed", seed)?;
        let episode = count(py, "episode", episode)?;
        let inner = &mut self.inner;
        guarded(py, || inner.reset_episode(index, seed, episode))?;
        let mut o = vec![0.0f32; self.d];
        self.inner.observe(index, &mut o);
        Ok(PyArray1::from_vec(py, o))
    }

    /// Current observations (num_envs, obs_dim) float32.
    fn observations<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyArray2<f32>>> {
        let mut o = vec![0.0f32; self.n * self.d];
        self.inner.observe_all(&mut o);
        Ok(Array2::from_shape_vec((self.n, self.d), o)
            .map_err(|e| arg_err(py, "obs", e.to_string()))?
            .into_pyarray(py))
    }

    /// One env step of every env. `actions` (num_envs, action_dim) in [-1, 1] (clipped).
    /// Returns `(obs, reward, terminated, truncated, walking_steps, slope, neck_torques,
    /// fall_code, was_reset, final_obs)`; fall_code indexes `FALL_REASONS` (-1: no fall);
    /// final_obs holds the last observation of episodes that ended (same-step autoreset only).
    fn step<'py>(
        &mut self,
        py: Python<'py>,
        actions: &Bound<'py, PyAny>,
    ) -> PyResult<Bound<'py, PyTuple>> {
        let acts = actions_arg(py, actions, self.n, self.k)?;
        let (n, d) = (self.n, self.d);
        // numpy-owned outputs (no Rust-owned base object per array); the observation buffers
        // are written in place with the GIL released
        let obs = PyArray2::<f32>::zeros(py, [n, d], false);
        let fo = PyArray2::<f32>::zeros(py, [n, d], false);
        let inner = &mut self.inner;
        let outs = {
            // SAFETY: both arrays were just created here and are not shared with Python yet
            let (o, f) = unsafe { (obs.as_slice_mut()?, fo.as_slice_mut()?) };
            guarded(py, move || inner.step(&acts, o, f))?
        };
        let col = |f: &dyn Fn(&StepOut) -> f64| -> Vec<f64> { outs.iter().map(f).collect() };
        let flags = |f: &dyn Fn(&StepOut) -> bool| -> Vec<bool> { outs.iter().map(f).collect() };
        let tq = PyArray2::<f64>::zeros(py, [n, 2], false);
        {
            // SAFETY: as above
            let t = unsafe { tq.as_slice_mut()? };
            for (row, o) in t.chunks_mut(2).zip(outs.iter()) {
                row.copy_from_slice(&o.neck_torques);
            }
        }
        let steps: Vec<i64> = outs.iter().map(|o| o.walking_steps as i64).collect();
        let falls: Vec<i8> = outs.iter().map(|o| fall_code(o.fall)).collect();
        let items: Vec<Bound<'py, PyAny>> = vec![
            obs.into_any(),
            PyArray1::from_slice(py, &col(&|o| o.reward)).into_any(),
            PyArray1::from_slice(py, &flags(&|o| o.terminated)).into_any(),
            PyArray1::from_slice(py, &flags(&|o| o.truncated)).into_any(),
            PyArray1::from_slice(py, &steps).into_any(),
            PyArray1::from_slice(py, &col(&|o| o.slope)).into_any(),
            tq.into_any(),
            PyArray1::from_slice(py, &falls).into_any(),
            PyArray1::from_slice(py, &flags(&|o| o.was_reset)).into_any(),
            fo.into_any(),
        ];
        PyTuple::new(py, items)
    }

    /// One env step of a single-env batch: `(obs, reward, terminated, truncated, walking_steps,
    /// slope, tau_n, tau_h, fall_reason)` with obs (obs_dim,) float32.
    #[allow(clippy::type_complexity)]
    fn step_single<'py>(
        &mut self,
        py: Python<'py>,
        action: &Bound<'py, PyAny>,
    ) -> PyResult<(
        Bound<'py, PyArray1<f32>>,
        f64,
        bool,
        bool,
        u64,
        f64,
        f64,
        f64,
        Option<&'static str>,
    )> {
        if self.n != 1 {
            return Err(arg_err(py, "action", "step_single needs num_envs == 1"));
        }
        let acts = actions_arg(py, action, 1, self.k)?;
        let d = self.d;
        let inner = &mut self.inner;
        let (obs, o) = guarded_gil(py, || {
            let mut obs = vec![0.0f32; d];
            let mut fo = vec![0.0f32; d];
            let outs = inner
                .step(&acts, &mut obs, &mut fo)
                .map_err(|e| to_py(py, e))?;
            Ok((obs, outs[0]))
        })?;
        Ok((
            PyArray1::from_vec(py, obs),
            o.reward,
            o.terminated,
            o.truncated,
            o.walking_steps,
            o.slope,
            o.neck_torques[0],
            o.neck_torques[1],
            fall_name(o.fall),
        ))
    }

    /// Step `steps` times with the zero action for every env, entirely in Rust (the core's own
    /// throughput, for benchmarks). Returns the walking steps completed.
    fn run_native(&mut self, py: Python<'_>, steps: usize) -> PyResult<u64> {
        let (n, d, k) = (self.n, self.d, self.k);
        let inner = &mut self.inner;
        guarded(py, move || {
            let acts = vec![0.0; n * k];
            let mut obs = vec![0.0f32; n * d];
            let mut fo = vec![0.0f32; n * d];
            let mut total = 0u64;
            for _ in 0..steps {
                let outs = inner.step(&acts, &mut obs, &mut fo)?;
                total += outs.iter().map(|o| u64::from(o.new_steps)).sum::<u64>();
            }
            Ok(total)
        })
    }

    /// State of env `index`: q, qd, time, step_time, slope, next_slope, stance_toe, steps, seed,
    /// episode, elapsed, action (the held action).
    fn state<'py>(&self, py: Python<'py>, index: usize) -> PyResult<Bound<'py, PyDict>> {
        let slot = self.slot(py, index)?;
        let st = &slot.state;
        let d = PyDict::new(py);
        d.set_item("q", PyArray1::from_slice(py, &st.q))?;
        d.set_item("qd", PyArray1::from_slice(py, &st.qd))?;
        d.set_item("time", st.time)?;
        d.set_item("step_time", st.step_time)?;
        d.set_item("slope", st.slope)?;
        d.set_item("next_slope", slot.next_slope())?;
        d.set_item("stance_toe", (st.stance_toe[0], st.stance_toe[1]))?;
        d.set_item("steps", st.steps)?;
        d.set_item("seed", slot.seed)?;
        d.set_item("episode", slot.episode)?;
        d.set_item("elapsed", slot.elapsed)?;
        d.set_item("action", slot.held.action[..self.k].to_vec())?;
        Ok(d)
    }

    /// World positions (m) for drawing env `index`: stance_toe, hip, swing_toe, neck_base,
    /// head_base, masses (5, 2), and footholds (K, 3) = (x, y, slope) of recent stance toes.
    fn render_data<'py>(&self, py: Python<'py>, index: usize) -> PyResult<Bound<'py, PyDict>> {
        let slot = self.slot(py, index)?;
        let st = &slot.state;
        let s = skeleton(&st.q, &self.inner.config().params);
        let o = st.stance_toe;
        let w = |p: [f64; 2]| (p[0] + o[0], p[1] + o[1]);
        let d = PyDict::new(py);
        d.set_item("stance_toe", (o[0], o[1]))?;
        d.set_item("hip", w(s.hip))?;
        d.set_item("swing_toe", w(s.swing_toe))?;
        d.set_item("neck_base", w(s.neck_base))?;
        d.set_item("head_base", w(s.head_base))?;
        let m: Vec<[f64; 2]> = s
            .masses
            .iter()
            .map(|&p| [p[0] + o[0], p[1] + o[1]])
            .collect();
        d.set_item("masses", mat(py, &m)?)?;
        let f: Vec<[f64; 3]> = slot
            .footholds
            .iter()
            .map(|(p, sl)| [p[0], p[1], *sl])
            .collect();
        d.set_item("footholds", mat(py, &f)?)?;
        d.set_item("slope", st.slope)?;
        d.set_item("time", st.time)?;
        d.set_item("steps", st.steps)?;
        Ok(d)
    }
}

/// Register this file's classes and functions on the module.
pub(crate) fn register(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add_class::<PyBatchEnv>()?;
    m.add_function(wrap_pyfunction!(env_defaults, m)?)?;
    m.add_function(wrap_pyfunction!(control_spec_json, m)?)?;
    Ok(())
}
