//! Bindings of the native policies and the MFPT estimators.

use std::sync::Arc;

use numpy::ndarray::Array2;
use numpy::{AllowTypeChange, IntoPyArray, PyArray2, PyArrayLikeDyn, PyUntypedArrayMethods};
use pyo3::prelude::*;

use numpy::{PyArray1, PyArrayLike1};
use pyo3::types::{PyList, PyTuple};
use rayon::prelude::*;

use super::{
    arg_err, guarded, guarded_gil, guarded_interruptible, guarded_interruptible_polling, params_arg,
};
use crate::batch::cached_limit_cycle;
use crate::control::NeckDrive;
use crate::error::{HeadstabError, Result};
use crate::events::{Fall, FallReason};
use crate::mfpt::direct::{run_one, summarize, Episode};
use crate::mfpt::importance::{SigmaLadder, DEFAULT_LADDER_RATIO, DEFAULT_REPLICATES};
use crate::mfpt::kernel::{linearized_covariance, DEFAULT_Q, DEFAULT_RANK_TOL};
use crate::mfpt::{
    mfpt_ams, mfpt_kick, mfpt_subset, rare_is, rare_is_threshold, renewal, threshold,
    walker_kernel, AmsOptions, IsGrowth, IsOptions, IsProposal, KickCmcOptions, MfptResult,
    RenewalOptions, Stream, SubsetOptions, ThresholdProposal, WalkerProcess,
};
use crate::model::Model;
use crate::params::WalkerParams;
use crate::policy::{MlpNet, NeckPolicy, PolicyFile, PolicyProcess};
use crate::python::errors::to_py;
use crate::section::NXI;
use crate::terrain::{check_rough_sigma, check_sigma};
use crate::walker::Walker;
use pyo3::types::PyDict;

/// What an MFPT call evaluates.
#[allow(clippy::large_enum_variant)] // built once per call
enum Target {
    /// A walker with a built-in neck control.
    Walker(Walker),
    /// Model B driven by a native policy at its control period.
    Policy(PolicyProcess),
}

/// Resolve `target` ("A", "B", "zero", a neck-law dict or a NativePolicy) into a process source
/// and the pre-impact state the episodes start from (the paper-PD limit cycle of the model).
fn target_arg(
    py: Python<'_>,
    target: &Bound<'_, PyAny>,
    params: Option<&Bound<'_, PyAny>>,
    sigma: f64,
) -> PyResult<(Target, [f64; NXI], String)> {
    if let Ok(p) = target.extract::<PyRef<'_, PyNativePolicy>>() {
        let file = p.file.clone();
        let wp = match (&file.params, params) {
            (_, Some(p)) if !p.is_none() => params_arg(py, Some(p))?,
            (Some(fp), _) => fp.clone(),
            (None, _) => WalkerParams::default(),
        };
        let control = file.control.clone();
        let (t, xi) = guarded(py, move || {
            let xi = cached_limit_cycle(Model::B, &wp)?.xi;
            let t = match &file.mlp {
                Some(mlp) => {
                    let policy: Arc<dyn NeckPolicy> = Arc::new(mlp.compile());
                    Target::Policy(PolicyProcess::new(wp, policy, control, sigma)?)
                }
                None => {
                    let neck = control.resting_control(&wp);
                    Target::Walker(Walker::new(Model::B, wp, neck)?)
                }
            };
            Ok((t, xi))
        })?;
        return Ok((t, xi, "native_policy".into()));
    }
    if let Ok(d) = target.cast::<PyDict>() {
        let law = super::convert::neck_law_arg(py, d.as_any())?.expect("a dict is not None");
        let wp = params_arg(py, params)?;
        let (walker, xi) = guarded(py, move || {
            let xi = cached_limit_cycle(Model::B, &wp)?.xi;
            Ok((Walker::new(Model::B, wp, NeckDrive::Law(law))?, xi))
        })?;
        return Ok((Target::Walker(walker), xi, "neck_law".into()));
    }
    let name: String = target.extract().map_err(|_| {
        arg_err(
            py,
            "target",
            "must be 'A', 'B', 'zero', a neck-law dict or a NativePolicy",
        )
    })?;
    let wp = params_arg(py, params)?;
    let (model, neck) = match name.trim().to_ascii_lowercase().as_str() {
        "a" | "rigid" => (Model::A, NeckDrive::PaperPd),
        "b" | "pd" => (Model::B, NeckDrive::PaperPd),
        "zero" => (Model::B, NeckDrive::External([0.0, 0.0])),
        _ => {
            return Err(arg_err(
                py,
                "target",
                format!(
                    "expected 'A', 'B', 'zero', a neck-law dict or a NativePolicy, got {name:?}"
                ),
            ))
        }
    };
    let (walker, xi) = guarded(py, move || {
        let xi = cached_limit_cycle(model, &wp)?.xi;
        Ok((Walker::new(model, wp, neck)?, xi))
    })?;
    Ok((Target::Walker(walker), xi, name))
}

/// Run `$body` with `$p` bound to the target's process (a generic StepProcess).
macro_rules! with_process {
    ($target:expr, $sigma:expr, |$p:ident| $body:expr) => {
        match $target {
            Target::Walker(w) => {
                let $p = WalkerProcess::new(w, $sigma)?;
                $body
            }
            Target::Policy(pp) => {
                let $p = pp.clone();
                $body
            }
        }
    };
}

/// One MFPT estimate of the Rust estimators, as they return it (``headstab_gym.mfpt.MfptResult``
/// adds the target's name and the wall time of the whole call). Non-finite numbers stay what they
/// are: ``estimate`` and the interval's upper end are ``inf`` when nothing fell.
#[pyclass(name = "MfptResult", module = "headstab_gym._core", frozen)]
pub struct PyMfptResult {
    pub(crate) inner: MfptResult,
}

impl From<MfptResult> for PyMfptResult {
    fn from(inner: MfptResult) -> Self {
        PyMfptResult { inner }
    }
}

#[pymethods]
impl PyMfptResult {
    /// The estimator: ``"direct"``, ``"renewal"``, ``"rare_is"``, ``"rare_ams"`` or ``"mesh"``.
    #[getter]
    fn method(&self) -> &str {
        &self.inner.method
    }

    /// Estimated MFPT (walking steps); ``inf`` when nothing fell.
    #[getter]
    fn estimate(&self) -> f64 {
        self.inner.estimate
    }

    /// 95 % confidence interval ``(lo, hi)`` (walking steps).
    #[getter]
    fn ci95(&self) -> (f64, f64) {
        self.inner.ci95
    }

    /// Episodes (direct), excursions (renewal) or initial particles over all repetitions (rare).
    #[getter]
    fn episodes(&self) -> u64 {
        self.inner.episodes
    }

    /// Falls observed.
    #[getter]
    fn falls(&self) -> u64 {
        self.inner.falls
    }

    /// Episodes or excursions stopped by the step cap.
    #[getter]
    fn censored(&self) -> u64 {
        self.inner.censored
    }

    /// Walking steps simulated in all.
    #[getter]
    fn total_steps(&self) -> u64 {
        self.inner.total_steps
    }

    /// Wall-clock time of the estimator (s).
    #[getter]
    fn wall_time_s(&self) -> f64 {
        self.inner.wall_time_s
    }

    /// Run seed.
    #[getter]
    fn seed(&self) -> u64 {
        self.inner.seed
    }

    /// Slope texture (rad).
    #[getter]
    fn sigma(&self) -> f64 {
        self.inner.sigma
    }

    /// Falls by reason (every reason of ``FALL_REASONS`` listed, zeros included).
    #[getter]
    fn fall_reasons(&self) -> std::collections::BTreeMap<String, u64> {
        self.inner.fall_reasons.clone()
    }

    /// Method-specific numbers (``p_f``, ``n_l``, ``ess_falls``, ...), by name.
    #[getter]
    fn diagnostics(&self) -> std::collections::BTreeMap<String, f64> {
        self.inner.diagnostics.clone()
    }

    /// The recorded heaviest falls (importance sampling with ``record_falls``), heaviest first:
    /// one dict each, with ``replicate``, ``log_weight``, ``weight_share``, ``steps``,
    /// ``reason``, ``draws``, ``log_ratios`` and ``kernel_distance`` (see
    /// ``headstab_gym.mfpt.MfptResult``); empty otherwise.
    #[getter]
    fn fall_paths<'py>(&self, py: Python<'py>) -> PyResult<Vec<Bound<'py, PyDict>>> {
        self.inner
            .fall_paths
            .iter()
            .map(|f| {
                let d = PyDict::new(py);
                d.set_item("replicate", f.replicate)?;
                d.set_item("log_weight", f.log_weight)?;
                d.set_item("weight_share", f.weight_share)?;
                d.set_item("steps", f.steps)?;
                d.set_item("reason", &f.reason)?;
                d.set_item("draws", f.draws.clone())?;
                d.set_item("log_ratios", f.log_ratios.clone())?;
                d.set_item("kernel_distance", f.kernel_distance.clone())?;
                Ok(d)
            })
            .collect()
    }

    /// How the estimate was made.
    #[getter]
    fn notes(&self) -> Vec<String> {
        self.inner.notes.clone()
    }

    fn __repr__(&self) -> String {
        let r = &self.inner;
        format!(
            "MfptResult(method={:?}, estimate={}, ci95=({}, {}), episodes={}, falls={})",
            r.method, r.estimate, r.ci95.0, r.ci95.1, r.episodes, r.falls
        )
    }
}

/// Direct episodes ``first .. first + count`` of a run seeded ``seed`` (episode ``i`` on terrain
/// stream ``(seed, i)``), in parallel with the GIL released. Returns ``(steps, fall_reasons)``:
/// heel strikes before the fall or the cap, and the reason (``None`` when censored).
///
/// :param target: ``"A"``, ``"B"``, ``"zero"`` (Model B, no neck torque) or a :class:`NativePolicy`.
#[pyfunction]
#[pyo3(signature = (target, sigma, seed, first, count, max_steps, params=None))]
#[allow(clippy::too_many_arguments)]
fn direct_episodes<'py>(
    py: Python<'py>,
    target: &Bound<'py, PyAny>,
    sigma: f64,
    seed: u64,
    first: u64,
    count: u64,
    max_steps: u64,
    params: Option<&Bound<'py, PyAny>>,
) -> PyResult<(Bound<'py, PyArray1<u64>>, Bound<'py, PyList>)> {
    check_sigma(sigma).map_err(|e| to_py(py, e))?;
    if max_steps == 0 {
        return Err(arg_err(py, "max_steps", "must be >= 1"));
    }
    let (target, xi, _) = target_arg(py, target, params, sigma)?;
    let eps: Vec<Episode> = guarded_interruptible(py, move || {
        with_process!(&target, sigma, |p| (first..first + count)
            .into_par_iter()
            .map(|i| run_one(&p, &xi, Stream::episode(seed, i), max_steps))
            .collect::<Result<Vec<_>>>())
    })?;
    let steps = PyArray1::from_vec(py, eps.iter().map(|e| e.steps).collect());
    let reasons = PyList::new(py, eps.iter().map(|e| e.fall.map(|f| f.reason.name())))?;
    Ok((steps, reasons))
}

/// The direct estimate (sample mean, or the censored geometric MLE) of externally simulated
/// episodes. ``fall_reasons[i]`` is ``None`` for a censored episode.
#[pyfunction]
fn summarize_direct(
    py: Python<'_>,
    steps: PyArrayLike1<'_, u64, AllowTypeChange>,
    fall_reasons: Vec<Option<String>>,
    seed: u64,
    sigma: f64,
) -> PyResult<PyMfptResult> {
    let steps: Vec<u64> = steps.as_array().iter().copied().collect();
    if steps.len() != fall_reasons.len() || steps.is_empty() {
        return Err(arg_err(
            py,
            "steps",
            "steps and fall_reasons must have the same, non-zero length",
        ));
    }
    let mut eps = Vec::with_capacity(steps.len());
    for (s, r) in steps.iter().zip(&fall_reasons) {
        let fall = match r {
            None => None,
            Some(name) => {
                let reason = FallReason::ALL
                    .iter()
                    .copied()
                    .find(|x| x.name() == name)
                    .ok_or_else(|| {
                        arg_err(py, "fall_reasons", format!("unknown reason {name:?}"))
                    })?;
                Some(Fall {
                    reason,
                    forward: true,
                    step_time: 0.0,
                })
            }
        };
        eps.push(Episode { steps: *s, fall });
    }
    guarded(py, move || Ok(summarize(&eps, seed, sigma).into()))
}

/// A neck controller exported by `headstab_gym.export`, evaluated in Rust: a learned network, or
/// a fixed neck law (a file without a network).
///
/// :param json: the policy file's text (format ``headstab-policy-v2``, or ``-v1``).
#[pyclass(name = "NativePolicy", module = "headstab_gym._core", frozen)]
pub struct PyNativePolicy {
    pub(crate) file: Arc<PolicyFile>,
    pub(crate) net: Option<Arc<MlpNet>>,
    pub(crate) text: String,
}

#[pymethods]
impl PyNativePolicy {
    #[new]
    fn new(py: Python<'_>, json: String) -> PyResult<Self> {
        let text = json.clone();
        let file = guarded(py, move || PolicyFile::from_json(&json))?;
        let net = file.mlp.as_ref().map(|m| Arc::new(m.compile()));
        Ok(PyNativePolicy {
            file: Arc::new(file),
            net,
            text,
        })
    }

    /// Length of the action the policy outputs.
    #[getter]
    fn action_dim(&self) -> usize {
        self.file.control.action_dim()
    }

    /// The ``control`` section (the env settings it was trained with) as JSON.
    fn control_json(&self, py: Python<'_>) -> PyResult<String> {
        serde_json::to_string(&self.file.control).map_err(|e| arg_err(py, "control", e.to_string()))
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
    /// observation ``(obs_dim,)``; always returns ``(N, action_dim)`` float64 (zeros for a fixed
    /// neck law).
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
        let net = self.net.clone();
        let k = self.file.control.action_dim();
        let out = guarded(py, move || {
            let mut out = Array2::<f64>::zeros((rows, k));
            if let Some(net) = net {
                let mut a = vec![0.0; k];
                for (i, row) in flat.chunks(d).enumerate() {
                    net.act(row, &mut a);
                    for j in 0..k {
                        out[(i, j)] = a[j];
                    }
                }
            }
            Ok(out)
        })?;
        guarded_gil(py, || Ok(out.into_pyarray(py)))
    }
}

/// The kernel-based estimators (`which` of `mfpt_kernel_method`) that read each option of
/// [`kernel_options`]. An option the chosen estimator does not read is an error, not ignored; the
/// Python layer reads the table as `_core.KERNEL_OPTIONS` (which options only importance sampling
/// takes decides the default rare-event method).
pub(crate) const KERNEL_OPTIONS: &[(&str, &[&str])] = &[
    ("q", ALL_KERNEL),
    ("rank_tol", ALL_KERNEL),
    ("excursions", &["renewal", "is", "kick"]),
    ("max_excursion_steps", ALL_KERNEL),
    ("require_exit", ALL_KERNEL),
    ("entrance_states", ALL_KERNEL),
    ("entrance_generations", ALL_KERNEL),
    ("particles", &["ams"]),
    ("runs", &["ams", "subset"]),
    ("max_iter", &["ams"]),
    ("samples", &["subset"]),
    ("level_p", &["subset"]),
    ("rho", &["subset"]),
    ("max_levels", &["subset"]),
    ("pilot", &["is", "kick"]),
    ("proposal", &["is"]),
    ("kick_weight", &["is"]),
    ("kick_margin", &["is"]),
    ("kick_horizon", &["is"]),
    ("ce_iters", &["is"]),
    ("ce_updates", &["is"]),
    ("elite", &["is"]),
    ("record_falls", &["is"]),
    ("path_template", &["is"]),
    ("ladder_top", &["is"]),
    ("ladder_ratio", &["is"]),
    ("grow_rel_ci", &["is"]),
    ("grow_max_wall_s", &["is"]),
    ("grow_max_doublings", &["is"]),
    ("grow_replicates", &["is"]),
    ("pilot_rounds", &["kick"]),
    ("level", &["kick"]),
    ("k_max", &["kick"]),
    ("horizon", &["kick"]),
    ("cell", &["kick"]),
    ("span", &["kick"]),
    ("defensive", &["kick"]),
    ("tail_share", &["kick"]),
    ("tail_depth", &["kick"]),
    ("edge_tol", &["kick"]),
    ("early_window", &["kick"]),
    ("n_l_excursions", &["kick"]),
    ("clearance_lipschitz", &["kick"]),
];

/// Every kernel-based estimator.
const ALL_KERNEL: &[&str] = &["renewal", "ams", "subset", "is", "kick"];

/// The options of [`KERNEL_OPTIONS`] that `which` reads, comma-separated (for error messages).
fn options_of(which: &str) -> String {
    KERNEL_OPTIONS
        .iter()
        .filter(|(_, m)| m.contains(&which))
        .map(|(k, _)| *k)
        .collect::<Vec<_>>()
        .join(", ")
}

/// Options of the kernel-based estimators, from a Python dict (unknown keys are errors).
struct KernelOptions {
    q: f64,
    rank_tol: f64,
    /// Importance sampling under the state-dependent threshold proposal (not cross-entropy).
    threshold: bool,
    kick_weight: f64,
    kick_margin: f64,
    kick_horizon: u64,
    renewal: RenewalOptions,
    ams: AmsOptions,
    subset: SubsetOptions,
    is: IsOptions,
    kick: KickCmcOptions,
}

/// The options of estimator `which` from `opts`: a key `which` does not read (in
/// [`KERNEL_OPTIONS`]) is an error naming the estimators that do, an unknown key one listing
/// what `which` reads.
fn kernel_options(
    py: Python<'_>,
    which: &str,
    seed: u64,
    sigma: f64,
    opts: Option<&Bound<'_, PyDict>>,
) -> PyResult<KernelOptions> {
    let mut k = KernelOptions {
        q: DEFAULT_Q,
        rank_tol: DEFAULT_RANK_TOL,
        threshold: false,
        kick_weight: threshold::DEFAULT_WEIGHT,
        kick_margin: threshold::DEFAULT_MARGIN,
        kick_horizon: threshold::DEFAULT_HORIZON,
        renewal: RenewalOptions {
            seed,
            ..RenewalOptions::default()
        },
        ams: AmsOptions {
            seed,
            ..AmsOptions::default()
        },
        subset: SubsetOptions {
            seed,
            ..SubsetOptions::default()
        },
        is: IsOptions {
            seed,
            ..IsOptions::default()
        },
        kick: KickCmcOptions::model_b(sigma, seed),
    };
    let Some(opts) = opts else { return Ok(k) };
    for (key, value) in opts.iter() {
        let key: String = key.extract()?;
        match KERNEL_OPTIONS.iter().find(|(name, _)| *name == key) {
            None => {
                return Err(arg_err(
                    py,
                    &key,
                    format!(
                        "unknown option (the {which:?} estimator reads: {})",
                        options_of(which)
                    ),
                ))
            }
            Some((_, readers)) if !readers.contains(&which) => {
                return Err(arg_err(
                    py,
                    &key,
                    format!(
                        "not an option of the {which:?} estimator (read by {}; {which:?} reads: \
                         {})",
                        readers.join(", "),
                        options_of(which)
                    ),
                ))
            }
            Some(_) => {}
        }
        let int = |v: &Bound<'_, PyAny>| -> PyResult<u64> {
            v.extract::<u64>()
                .map_err(|_| arg_err(py, &key, "must be a non-negative integer"))
        };
        let float = |v: &Bound<'_, PyAny>| -> PyResult<f64> {
            v.extract::<f64>()
                .map_err(|_| arg_err(py, &key, "must be a number"))
        };
        match key.as_str() {
            "q" => k.q = float(&value)?,
            "rank_tol" => k.rank_tol = float(&value)?,
            "excursions" => {
                let n = int(&value)?;
                k.renewal.excursions = n;
                k.is.excursions = n;
                k.kick.excursions = n;
            }
            "max_excursion_steps" => {
                let n = int(&value)?;
                k.renewal.max_excursion_steps = n;
                k.ams.max_excursion_steps = n;
                k.subset.max_excursion_steps = n;
                k.is.max_excursion_steps = n;
                k.kick.max_excursion_steps = n;
            }
            "require_exit" => {
                let b: bool = value
                    .extract()
                    .map_err(|_| arg_err(py, &key, "must be a bool"))?;
                k.renewal.require_exit = b;
                k.ams.require_exit = b;
                k.subset.require_exit = b;
                k.is.require_exit = b;
                k.kick.require_exit = b;
            }
            "entrance_states" => {
                let n = int(&value)?;
                k.renewal.entrance.states = n;
                k.ams.entrance.states = n;
                k.subset.entrance.states = n;
                k.is.entrance.states = n;
                k.kick.entrance.states = n;
            }
            "entrance_generations" => {
                let n = int(&value)?;
                k.renewal.entrance.generations = n;
                k.ams.entrance.generations = n;
                k.subset.entrance.generations = n;
                k.is.entrance.generations = n;
                k.kick.entrance.generations = n;
            }
            "proposal" => {
                let v: String = value.extract().map_err(|_| {
                    arg_err(
                        py,
                        &key,
                        "must be 'mixture', 'tail_bins', 'state_tilt' or 'threshold'",
                    )
                })?;
                k.threshold = v == "threshold";
                if !k.threshold {
                    k.is.proposal = IsProposal::parse(&v).map_err(|_| {
                        arg_err(
                            py,
                            &key,
                            format!("must be 'mixture', 'tail_bins', 'state_tilt' or 'threshold', got {v:?}"),
                        )
                    })?;
                }
            }
            "kick_weight" => k.kick_weight = float(&value)?,
            "kick_margin" => k.kick_margin = float(&value)?,
            "kick_horizon" => k.kick_horizon = int(&value)?,
            "particles" => k.ams.particles = int(&value)?,
            "runs" => {
                let n = int(&value)?;
                k.ams.runs = n;
                k.subset.runs = n;
            }
            "samples" => k.subset.samples = int(&value)?,
            "level_p" => k.subset.level_p = float(&value)?,
            "rho" => k.subset.rho = float(&value)?,
            "max_levels" => k.subset.max_levels = int(&value)?,
            "max_iter" => k.ams.max_iter = int(&value)?,
            "pilot" => {
                let n = int(&value)?;
                k.is.pilot = n;
                k.kick.pilot = n;
            }
            "pilot_rounds" => k.kick.pilot_rounds = int(&value)?,
            "level" => k.kick.level = float(&value)?,
            "k_max" => k.kick.k_max = float(&value)?,
            "horizon" => k.kick.horizon = int(&value)?,
            "cell" => k.kick.cell = float(&value)?,
            "span" => k.kick.span = float(&value)?,
            "defensive" => k.kick.defensive = float(&value)?,
            "tail_share" => k.kick.tail_share = float(&value)?,
            "tail_depth" => k.kick.tail_depth = float(&value)?,
            "edge_tol" => k.kick.edge_tol = float(&value)?,
            "early_window" => k.kick.early_window = float(&value)?,
            "n_l_excursions" => k.kick.n_l_excursions = int(&value)?,
            "clearance_lipschitz" => k.kick.clearance_lipschitz = float(&value)?,
            "ce_iters" => k.is.ce_iters = int(&value)?,
            "ce_updates" => k.is.ce_updates = int(&value)?,
            "elite" => k.is.elite = float(&value)?,
            "record_falls" => k.is.record_falls = int(&value)?,
            "path_template" => {
                k.is.path_template = value
                    .extract()
                    .map_err(|_| arg_err(py, &key, "must be a bool"))?;
            }
            "ladder_top" | "ladder_ratio" => {
                let l = k.is.ladder.get_or_insert(SigmaLadder {
                    top: f64::NAN,
                    ratio: DEFAULT_LADDER_RATIO,
                });
                if key == "ladder_top" {
                    l.top = float(&value)?;
                } else {
                    l.ratio = float(&value)?;
                }
            }
            "grow_rel_ci" | "grow_max_wall_s" | "grow_max_doublings" | "grow_replicates" => {
                let g = k.is.grow.get_or_insert(IsGrowth {
                    rel_ci: f64::INFINITY,
                    max_wall_s: f64::INFINITY,
                    max_doublings: u64::MAX,
                    replicates: DEFAULT_REPLICATES,
                });
                match key.as_str() {
                    "grow_rel_ci" => g.rel_ci = float(&value)?,
                    "grow_max_wall_s" => g.max_wall_s = float(&value)?,
                    "grow_replicates" => g.replicates = int(&value)?,
                    _ => g.max_doublings = int(&value)?,
                }
            }
            // a name in KERNEL_OPTIONS without an arm here (tests/test_mfpt.py parses each)
            _ => return Err(arg_err(py, &key, "listed but not parsed (a bug)")),
        }
    }
    Ok(k)
}

/// A kernel-based MFPT estimate: ``which`` is ``"renewal"`` (the paper's limit-kernel
/// estimator), ``"ams"`` (renewal + adaptive multilevel splitting of the per-excursion fall
/// probability) or ``"is"`` (renewal + importance sampling of the slopes). The kernel is the
/// linearised stationary covariance of the paper-PD walker of the target's model at ``sigma``
/// (a learned controller uses Model B's). ``progress``, when given, is called about every 20 ms
/// with the number of excursions (for splitting: excursion segments) finished so far.
#[pyfunction]
#[pyo3(signature = (target, sigma, which, seed=0, options=None, params=None, progress=None))]
#[allow(clippy::too_many_arguments)]
fn mfpt_kernel_method(
    py: Python<'_>,
    target: &Bound<'_, PyAny>,
    sigma: f64,
    which: &str,
    seed: u64,
    options: Option<&Bound<'_, PyDict>>,
    params: Option<&Bound<'_, PyAny>>,
    progress: Option<Py<PyAny>>,
) -> PyResult<PyMfptResult> {
    check_rough_sigma(sigma, "a rare-event estimator").map_err(|e| to_py(py, e))?;
    if !matches!(which, "renewal" | "ams" | "subset" | "is" | "kick") {
        return Err(arg_err(
            py,
            "which",
            format!("expected 'renewal', 'ams', 'subset', 'is' or 'kick', got {which:?}"),
        ));
    }
    let opts = kernel_options(py, which, seed, sigma, options)?;
    let (target, xi, _) = target_arg(py, target, params, sigma)?;
    let which = which.to_string();
    if let Some(cb) = &progress {
        if !cb.bind(py).is_callable() {
            return Err(arg_err(py, "progress", "must be callable or None"));
        }
    }
    crate::cancel::reset_ticks();
    let mut reported = 0u64;
    let poll = |py: Python<'_>| -> PyResult<()> {
        let n = crate::cancel::ticks();
        match &progress {
            Some(cb) if n != reported => {
                reported = n;
                cb.call1(py, (n,)).map(|_| ())
            }
            _ => Ok(()),
        }
    };
    guarded_interruptible_polling(py, poll, move || {
        let (model, wp) = match &target {
            Target::Walker(w) => (w.model(), w.params().clone()),
            Target::Policy(p) => (Model::B, p.walker().params().clone()),
        };
        let pd = Walker::new(model, wp.clone(), NeckDrive::PaperPd)?;
        let cycle = cached_limit_cycle(model, &wp)?;
        let kernel = walker_kernel(&pd, &cycle, sigma, opts.q, opts.rank_tol)?;
        let proposal = if which == "is" && opts.threshold {
            let Target::Walker(w) = &target else {
                return Err(HeadstabError::arg(
                    "proposal",
                    "the threshold proposal needs a built-in walker (A, B or zero), not a policy",
                ));
            };
            let cov = linearized_covariance(&pd, &cycle)?;
            Some(ThresholdProposal::new(
                w,
                &cycle,
                &cov,
                sigma,
                opts.kick_weight,
                opts.kick_margin,
                opts.kick_horizon,
            )?)
        } else {
            None
        };
        if which == "kick" {
            let Target::Walker(w) = &target else {
                return Err(HeadstabError::arg(
                    "target",
                    "the kick method evaluates the built-in walker 'B' (paper PD), not a policy",
                ));
            };
            if w.model() != Model::B || !matches!(w.dynamics.neck, NeckDrive::PaperPd) {
                return Err(HeadstabError::arg(
                    "target",
                    "the kick method evaluates the built-in walker 'B' (paper PD) only: its \
                     proposals follow that walker's fall path",
                ));
            }
            return Ok(PyMfptResult::from(mfpt_kick(w, &xi, &kernel, &opts.kick)?));
        }
        let r = with_process!(&target, sigma, |p| match (which.as_str(), &proposal) {
            ("renewal", _) => renewal(&p, &xi, &kernel, &opts.renewal)?,
            ("ams", _) => mfpt_ams(&p, &xi, &kernel, &opts.ams)?,
            ("subset", _) => mfpt_subset(&p, &xi, &kernel, &opts.subset)?,
            (_, Some(tp)) => rare_is_threshold(&p, &xi, &kernel, &opts.is, tp.clone())?,
            _ => rare_is(&p, &xi, &kernel, &opts.is)?,
        });
        Ok(PyMfptResult::from(r))
    })
}

/// Options of the mesh method from a Python dict (unknown keys are errors).
fn mesh_options(
    py: Python<'_>,
    model: Model,
    opts: Option<&Bound<'_, PyDict>>,
) -> PyResult<crate::mfpt::MeshOptions> {
    let mut o = crate::mfpt::MeshOptions::for_model(model);
    let Some(opts) = opts else { return Ok(o) };
    for (key, value) in opts.iter() {
        let key: String = key.extract()?;
        let int = |v: &Bound<'_, PyAny>| -> PyResult<usize> {
            if v.is_instance_of::<pyo3::types::PyBool>() {
                return Err(arg_err(py, &key, "must be a non-negative integer"));
            }
            v.extract::<usize>()
                .map_err(|_| arg_err(py, &key, "must be a non-negative integer"))
        };
        let float = |v: &Bound<'_, PyAny>| -> PyResult<f64> {
            if v.is_instance_of::<pyo3::types::PyBool>() {
                return Err(arg_err(py, &key, "must be a number"));
            }
            v.extract::<f64>()
                .map_err(|_| arg_err(py, &key, "must be a number"))
        };
        match key.as_str() {
            "coords" => {
                let name: String = value
                    .extract()
                    .map_err(|_| arg_err(py, &key, "must be 'principal' or 'history'"))?;
                o.coords = crate::mfpt::mesh::Coords::parse(&name).map_err(|e| to_py(py, e))?;
            }
            "k" => o.k = int(&value)?,
            "n" => o.n = int(&value)?,
            "r" => o.r = Some(float(&value)?),
            "stretch" => o.stretch = Some(float(&value)?),
            "quad" => o.quad = int(&value)?,
            "span" => o.span = float(&value)?,
            "scan" => o.scan = int(&value)?,
            "max_iter" => o.max_iter = int(&value)?,
            "tol" => o.tol = float(&value)?,
            _ => return Err(arg_err(
                py,
                &key,
                "unknown mesh option (coords, k, n, r, stretch, quad, span, scan, max_iter, tol)",
            )),
        }
    }
    o.check().map_err(|e| to_py(py, e))?;
    Ok(o)
}

/// The mesh-method MFPT (Byl and Tedrake; deterministic, no sampling) of the built-in walker
/// ``target`` (``"A"`` or ``"B"``, paper PD) at texture ``sigma`` (rad): the step-to-step chain
/// discretised on a grid of slope histories (default) or of the leading principal directions of
/// the linearised stationary covariance (``rust/src/mfpt/mesh.rs``). ``ci95`` is a mesh-refinement error indicator (the
/// coarse mesh of every other node), not a statistical interval. Default options per model
/// (``MeshOptions::for_model``): the last 3 slopes on 15 nodes for B, 5 on 7 for A.
#[pyfunction]
#[pyo3(signature = (target, sigma, options=None, params=None))]
fn mfpt_mesh(
    py: Python<'_>,
    target: &Bound<'_, PyAny>,
    sigma: f64,
    options: Option<&Bound<'_, PyDict>>,
    params: Option<&Bound<'_, PyAny>>,
) -> PyResult<PyMfptResult> {
    check_rough_sigma(sigma, "the mesh method").map_err(|e| to_py(py, e))?;
    let model =
        match target.extract::<String>() {
            Ok(name) => match name.trim().to_ascii_lowercase().as_str() {
                "a" | "rigid" => Model::A,
                "b" | "pd" => Model::B,
                _ => {
                    return Err(arg_err(
                        py,
                        "target",
                        format!(
                        "the mesh method evaluates the built-in walkers 'A' and 'B', got {name:?}"
                    ),
                    ))
                }
            },
            Err(_) => return Err(arg_err(
                py,
                "target",
                "the mesh method evaluates the built-in walkers 'A' and 'B' only (not a policy \
                 or a neck law)",
            )),
        };
    let opts = mesh_options(py, model, options)?;
    let wp = params_arg(py, params)?;
    guarded_interruptible(py, move || {
        let walker = Walker::new(model, wp.clone(), NeckDrive::PaperPd)?;
        let cycle = cached_limit_cycle(model, &wp)?;
        Ok(PyMfptResult::from(crate::mfpt::mfpt_mesh(
            &walker, &cycle, sigma, &opts,
        )?))
    })
}

/// Register this file's classes and functions on the module.
pub(crate) fn register(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add_class::<PyNativePolicy>()?;
    m.add_class::<PyMfptResult>()?;
    m.add_function(wrap_pyfunction!(direct_episodes, m)?)?;
    m.add_function(wrap_pyfunction!(summarize_direct, m)?)?;
    m.add_function(wrap_pyfunction!(mfpt_kernel_method, m)?)?;
    m.add_function(wrap_pyfunction!(mfpt_mesh, m)?)?;
    // importance sampling's defaults, for the Python layer that grows its sample from them
    let is = IsOptions::default();
    m.add("IS_DEFAULT_EXCURSIONS", is.excursions)?;
    m.add(
        "KICK_DEFAULT_EXCURSIONS",
        crate::mfpt::kick_cmc::DEFAULT_EXCURSIONS,
    )?;
    m.add("IS_DEFAULT_PILOT", is.pilot)?;
    m.add("IS_MIN_ESS", crate::mfpt::importance::MIN_ESS)?;
    m.add("IS_MAX_PARETO_K", crate::mfpt::importance::MAX_PARETO_K)?;
    m.add("IS_DEFAULT_REPLICATES", DEFAULT_REPLICATES)?;
    // subset simulation's run count, which the Python layer doubles
    m.add("SUBSET_DEFAULT_RUNS", SubsetOptions::default().runs)?;
    // adaptive multilevel splitting's run count, which the Python layer doubles
    m.add("AMS_DEFAULT_RUNS", AmsOptions::default().runs)?;
    let table = PyDict::new(m.py());
    for (name, readers) in KERNEL_OPTIONS {
        table.set_item(*name, PyTuple::new(m.py(), readers.iter())?)?;
    }
    m.add("KERNEL_OPTIONS", table)?;
    m.add(
        "IS_MAX_RECORD_FALLS",
        crate::mfpt::importance::MAX_RECORD_FALLS,
    )?;
    Ok(())
}
