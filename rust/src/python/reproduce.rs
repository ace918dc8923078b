//! Bindings of the paper-reproduction pieces: the random-gain sweep, the cart upper-body model,
//! one recorded limit cycle, and the lift-off-as-a-fall and flight-phase MFPT variants.

use numpy::ndarray::Array2;
use numpy::{AllowTypeChange, IntoPyArray, PyArray1, PyArrayLike1};
use pyo3::prelude::*;
use pyo3::types::{PyDict, PyList};
use rayon::prelude::*;

use super::mfpt::PyMfptResult;
use super::{arg_err, guarded, guarded_interruptible, model_arg, params_arg, trajectory_dict};
use crate::batch::cached_limit_cycle;
use crate::control::NeckDrive;
use crate::error::{HeadstabError, Result};
use crate::events::FallReason;
use crate::flight::{FlightPhaseProcess, FlightStats};
use crate::limit_cycle::LimitCycle;
use crate::mfpt::direct::{summarize, Episode};
use crate::mfpt::{rare_is, walker_kernel, IsOptions, MfptResult, Stream};
use crate::python::errors::to_py;
use crate::sweep::{SampleResult, Sweep, SweepOptions, GAIN_NAMES, GAIN_RANGES, V_REF_SPLIT};
use crate::terrain::{check_rough_sigma, check_sigma};
use crate::trajectory::Trajectory;
use crate::upper_body::{
    bode, head_pd_crossover, impulse_response_linear, impulse_response_nonlinear, Appendix,
    CartModel, ImpulseResponse, StateSpace, APPENDIX_TYPOS,
};
use crate::variants::{LiftoffFallProcess, LIFTOFF_FALL};
use crate::walker::{Advance, Walker};

// ---------------------------------------------------------------------------------------------
// Sweep

fn sweep_options(py: Python<'_>, options: Option<&Bound<'_, PyDict>>) -> PyResult<SweepOptions> {
    let mut o = SweepOptions::default();
    let Some(d) = options else { return Ok(o) };
    for (k, v) in d.iter() {
        let key: String = k
            .extract()
            .map_err(|_| arg_err(py, "options", "option names must be strings"))?;
        let int = |v: &Bound<'_, PyAny>| -> PyResult<u64> {
            v.extract::<u64>()
                .map_err(|_| arg_err(py, &key, "must be a non-negative integer"))
        };
        match key.as_str() {
            "seed" => o.seed = int(&v)?,
            "viability_steps" => o.viability_steps = int(&v)?,
            "max_steps" => o.max_steps = int(&v)?,
            "episodes" => o.episodes = int(&v)?,
            "robustness" => {
                o.robustness = v
                    .extract()
                    .map_err(|_| arg_err(py, &key, "must be a bool"))?
            }
            "sigma" => {
                o.sigma = v
                    .extract()
                    .map_err(|_| arg_err(py, &key, "must be a number"))?
            }
            _ => return Err(arg_err(py, &key, "unknown sweep option")),
        }
    }
    o.validate().map_err(|e| super::to_py(py, e))?;
    Ok(o)
}

fn fall_code(f: Option<FallReason>) -> i8 {
    match f {
        None => -1,
        Some(r) => FallReason::ALL.iter().position(|x| *x == r).unwrap_or(0) as i8,
    }
}

fn sweep_columns<'py>(py: Python<'py>, rows: &[SampleResult]) -> PyResult<Bound<'py, PyDict>> {
    let d = PyDict::new(py);
    d.set_item(
        "index",
        PyArray1::from_vec(py, rows.iter().map(|r| r.index).collect()),
    )?;
    for (k, name) in GAIN_NAMES.iter().enumerate() {
        d.set_item(
            *name,
            PyArray1::from_vec(py, rows.iter().map(|r| r.gains[k]).collect()),
        )?;
    }
    for (tag, pick) in [
        ("A", (|r: &SampleResult| r.a) as fn(&SampleResult) -> _),
        ("B", |r: &SampleResult| r.b),
    ] {
        let o: Vec<_> = rows.iter().map(pick).collect();
        d.set_item(
            format!("viable_{tag}"),
            PyArray1::from_vec(py, o.iter().map(|x| x.viable).collect()),
        )?;
        d.set_item(
            format!("steps_{tag}"),
            PyArray1::from_vec(py, o.iter().map(|x| x.steps).collect()),
        )?;
        d.set_item(
            format!("fall_{tag}"),
            PyArray1::from_vec(py, o.iter().map(|x| fall_code(x.fall)).collect()),
        )?;
        d.set_item(
            format!("liftoff_{tag}"),
            PyArray1::from_vec(py, o.iter().map(|x| x.liftoff).collect()),
        )?;
        d.set_item(
            format!("robust_{tag}"),
            PyArray1::from_vec(py, o.iter().map(|x| x.robust_mean).collect()),
        )?;
        d.set_item(
            format!("robust_falls_{tag}"),
            PyArray1::from_vec(py, o.iter().map(|x| x.robust_falls).collect()),
        )?;
        d.set_item(
            format!("robust_episodes_{tag}"),
            PyArray1::from_vec(py, o.iter().map(|x| x.robust_episodes).collect()),
        )?;
    }
    Ok(d)
}

/// Evaluate random-gain samples ``first .. first + count`` (or the given ``indices``) of a sweep
/// (MODEL.md section 11), in parallel with the GIL released. Sample ``i`` is a pure function of
/// ``(options["seed"], i)``: any chunking, thread count or machine gives the same bits.
///
/// :param options: ``seed``, ``viability_steps`` (100), ``robustness`` (False), ``sigma``
///     (0.03), ``max_steps`` (100000, per robustness episode), ``episodes`` (1).
/// :param params: base ``WalkerParams`` (everything but the sampled gains; its own gains give
///     the limit cycles the samples start from).
/// :returns: a dict of equal-length numpy columns: ``index``, the gains (``SWEEP_GAINS``
///     names), and per model ``X`` in A, B: ``viable_X``, ``steps_X`` (flat steps walked),
///     ``fall_X`` (index into ``FALL_REASONS``, -1 when viable), ``liftoff_X``, ``robust_X``
///     (mean heel strikes after the viability steps, NaN when not evaluated),
///     ``robust_falls_X``, ``robust_episodes_X``.
#[pyfunction]
#[pyo3(signature = (first, count, options = None, params = None, indices = None))]
fn sweep_evaluate<'py>(
    py: Python<'py>,
    first: u64,
    count: u64,
    options: Option<&Bound<'py, PyDict>>,
    params: Option<&Bound<'py, PyAny>>,
    indices: Option<PyArrayLike1<'py, u64, AllowTypeChange>>,
) -> PyResult<Bound<'py, PyDict>> {
    let opts = sweep_options(py, options)?;
    let base = params_arg(py, params)?;
    let idx: Option<Vec<u64>> = indices.map(|a| a.as_array().iter().copied().collect());
    let rows = guarded_interruptible(py, move || {
        let sweep = Sweep::new(base, opts)?;
        match idx {
            Some(v) => sweep.evaluate_indices(&v),
            None => sweep.evaluate_range(first, count),
        }
    })?;
    sweep_columns(py, &rows)
}

/// The sampled gains: a list of ``(name, min, max)`` (the paper's appendix table, SI units).
#[pyfunction]
fn sweep_gain_ranges() -> Vec<(&'static str, f64, f64)> {
    GAIN_NAMES
        .iter()
        .zip(GAIN_RANGES)
        .map(|(n, (lo, hi))| (*n, lo, hi))
        .collect()
}

// ---------------------------------------------------------------------------------------------
// Cart upper-body model

fn cart_system(
    py: Python<'_>,
    model: &str,
    method: &str,
    params: Option<&Bound<'_, PyAny>>,
) -> PyResult<(CartModel, StateSpace)> {
    let m = model_arg(py, model)?;
    let p = params_arg(py, params)?;
    let which = match method {
        "nonlinear" | "appendix" | "appendix_printed" => method.to_string(),
        _ => {
            return Err(arg_err(
                py,
                "method",
                format!("expected 'nonlinear', 'appendix' or 'appendix_printed', got {method:?}"),
            ))
        }
    };
    guarded(py, move || {
        let cart = CartModel::new(m, p)?;
        let ss = match which.as_str() {
            "nonlinear" => cart.linearize(1e-6)?,
            "appendix" => cart.appendix(Appendix::Corrected)?,
            _ => cart.appendix(Appendix::AsPrinted)?,
        };
        Ok((cart, ss))
    })
}

fn mat2<'py>(py: Python<'py>, m: &nalgebra::DMatrix<f64>) -> PyResult<Bound<'py, PyAny>> {
    let a = Array2::from_shape_fn((m.nrows(), m.ncols()), |(i, j)| m[(i, j)]);
    Ok(a.into_pyarray(py).into_any())
}

/// The linear cart upper-body model ``xi_u' = A xi_u + B p''``, outputs ``y = C xi_u + D p''``
/// (head angle in rad, cart force ``f_t`` in N).
///
/// :param model: ``"A"`` (state ``p, p', alpha, alpha'``) or ``"B"`` (``p, p', alpha, alpha',
///     gamma, gamma', beta, beta'``).
/// :param method: ``"nonlinear"`` (central differences of the nonlinear cart model),
///     ``"appendix"`` (the paper's matrices, typos fixed) or ``"appendix_printed"`` (as printed).
/// :returns: dict with ``A`` (n, n), ``B`` (n,), ``C`` (2, n), ``D`` (2,), ``eigenvalues``
///     (complex, sorted by real part).
#[pyfunction]
#[pyo3(signature = (model, method = "nonlinear", params = None))]
fn cart_linear_model<'py>(
    py: Python<'py>,
    model: &str,
    method: &str,
    params: Option<&Bound<'py, PyAny>>,
) -> PyResult<Bound<'py, PyDict>> {
    let (_, ss) = cart_system(py, model, method, params)?;
    let d = PyDict::new(py);
    d.set_item("A", mat2(py, &ss.a)?)?;
    d.set_item("B", PyArray1::from_slice(py, ss.b.as_slice()))?;
    d.set_item("C", mat2(py, &ss.c)?)?;
    d.set_item("D", PyArray1::from_slice(py, &ss.d))?;
    let eig: Vec<numpy::Complex64> = ss
        .eigenvalues()
        .iter()
        .map(|&(re, im)| numpy::Complex64::new(re, im))
        .collect();
    d.set_item("eigenvalues", PyArray1::from_vec(py, eig))?;
    Ok(d)
}

/// The typos of the appendix matrices fixed by ``method="appendix"``, one sentence each.
#[pyfunction]
fn cart_appendix_typos() -> Vec<&'static str> {
    APPENDIX_TYPOS.to_vec()
}

/// Bode diagram of the cart model at angular frequencies ``omega`` (rad/s, > 0): dict with
/// ``omega``, ``head_mag`` (rad s^2/m), ``head_phase_deg``, ``force_mag`` (kg: the apparent
/// inertia ``|f_t / p''|``), ``force_phase_deg``.
#[pyfunction]
#[pyo3(signature = (model, omega, method = "nonlinear", params = None))]
fn cart_bode<'py>(
    py: Python<'py>,
    model: &str,
    omega: PyArrayLike1<'py, f64, AllowTypeChange>,
    method: &str,
    params: Option<&Bound<'py, PyAny>>,
) -> PyResult<Bound<'py, PyDict>> {
    let (_, ss) = cart_system(py, model, method, params)?;
    let w: Vec<f64> = omega.as_array().iter().copied().collect();
    let b = guarded(py, move || bode(&ss, &w))?;
    let d = PyDict::new(py);
    d.set_item("omega", PyArray1::from_vec(py, b.omega))?;
    d.set_item("head_mag", PyArray1::from_vec(py, b.head_mag))?;
    d.set_item("head_phase_deg", PyArray1::from_vec(py, b.head_phase_deg))?;
    d.set_item("force_mag", PyArray1::from_vec(py, b.force_mag))?;
    d.set_item("force_phase_deg", PyArray1::from_vec(py, b.force_phase_deg))?;
    Ok(d)
}

/// The lowest frequency (rad/s) in ``[lo, hi]`` where the head PD (Model B) stops stabilizing
/// the head better than the rigid trunk (Model A): ``|beta_B / p''| = |alpha_A / p''|``.
/// ``None`` when there is no such crossing. Paper: 30 rad/s.
#[pyfunction]
#[pyo3(signature = (method = "nonlinear", params = None, lo = 0.1, hi = 1e4))]
fn cart_head_pd_crossover(
    py: Python<'_>,
    method: &str,
    params: Option<&Bound<'_, PyAny>>,
    lo: f64,
    hi: f64,
) -> PyResult<Option<f64>> {
    if !(lo.is_finite() && hi.is_finite() && 0.0 < lo && lo < hi) {
        return Err(arg_err(py, "lo", "need 0 < lo < hi, both finite"));
    }
    let (_, a) = cart_system(py, "A", method, params)?;
    let (_, b) = cart_system(py, "B", method, params)?;
    guarded(py, move || Ok(head_pd_crossover(&a, &b, lo, hi)))
}

fn impulse_dict<'py>(py: Python<'py>, r: ImpulseResponse) -> PyResult<Bound<'py, PyDict>> {
    let d = PyDict::new(py);
    d.set_item("v0", r.v0)?;
    d.set_item("v1", r.v1)?;
    d.set_item("t", PyArray1::from_vec(py, r.t))?;
    d.set_item("force", PyArray1::from_vec(py, r.force))?;
    d.set_item("power", PyArray1::from_vec(py, r.power))?;
    d.set_item("head", PyArray1::from_vec(py, r.head))?;
    d.set_item("impulse", r.impulse)?;
    d.set_item("work_impulsive", r.work_impulsive)?;
    d.set_item("work_continuous", r.work_continuous)?;
    d.set_item("work_total", r.work_total)?;
    d.set_item("work_torques", r.work_torques)?;
    d.set_item("energy_change", r.energy_change)?;
    Ok(d)
}

/// Response of the cart model to a cart velocity jump ``v0 -> v1`` (m/s) at ``t = 0`` from the
/// upright equilibrium, for ``duration`` s sampled every ``dt`` s (<= 1 ms).
///
/// :param method: ``"linear"`` (the linearisation of the nonlinear model; ``linear_method``
///     picks another linear model) or ``"nonlinear"``.
/// :returns: dict with time series ``t``, ``force`` (N), ``power`` (``f_t p'``, W), ``head``
///     (rad), and the ``impulse`` (N s) and work (J): ``work_impulsive`` (during the jump),
///     ``work_continuous`` (after it), ``work_total``; for the nonlinear model also
///     ``work_torques`` and ``energy_change`` (kinetic + gravitational), which balance.
#[pyfunction]
#[pyo3(signature = (model, v0 = 1.2, v1 = 1.0, duration = 3.0, dt = 1e-4, method = "linear", linear_method = "nonlinear", params = None))]
#[allow(clippy::too_many_arguments)]
fn cart_impulse_response<'py>(
    py: Python<'py>,
    model: &str,
    v0: f64,
    v1: f64,
    duration: f64,
    dt: f64,
    method: &str,
    linear_method: &str,
    params: Option<&Bound<'py, PyAny>>,
) -> PyResult<Bound<'py, PyDict>> {
    let r = match method {
        "linear" => {
            let (_, ss) = cart_system(py, model, linear_method, params)?;
            guarded(py, move || {
                impulse_response_linear(&ss, v0, v1, duration, dt)
            })?
        }
        "nonlinear" => {
            let (cart, _) = cart_system(py, model, "nonlinear", params)?;
            guarded(py, move || {
                impulse_response_nonlinear(&cart, v0, v1, duration, dt)
            })?
        }
        _ => {
            return Err(arg_err(
                py,
                "method",
                format!("expected 'linear' or 'nonlinear', got {method:?}"),
            ))
        }
    };
    impulse_dict(py, r)
}

// ---------------------------------------------------------------------------------------------
// One recorded limit cycle

/// One step of the limit cycle on flat ground, recorded: from the pre-impact state on the
/// cycle, the heel-strike map (toe-off impulse, leg exchange), then single support to the next
/// pre-impact state.
///
/// :param stride: record every ``stride``-th integration step (and the heel strike).
/// :returns: dict with ``trajectory`` (as ``Walker.simulate``'s, its first sample the
///     post-impact state), ``period`` (s), ``xi_start`` / ``xi_end`` (the section states, equal
///     on the cycle), and the energies (J) of the impact: ``energy_pre`` (mechanical, before it),
///     ``kinetic_pre``, ``kinetic_after_impulse``, ``kinetic_post``, ``energy_post``, and
///     ``toe_off_impulse`` (N s).
#[pyfunction]
#[pyo3(signature = (model, params = None, stride = 1))]
fn limit_cycle_record<'py>(
    py: Python<'py>,
    model: &str,
    params: Option<&Bound<'py, PyAny>>,
    stride: usize,
) -> PyResult<Bound<'py, PyDict>> {
    let m = model_arg(py, model)?;
    let p = params_arg(py, params)?;
    if stride == 0 {
        return Err(arg_err(py, "stride", "must be >= 1"));
    }
    let out = guarded_interruptible(py, move || {
        let xi = cached_limit_cycle(m, &p)?.xi;
        let walker = Walker::new(m, p, NeckDrive::PaperPd)?;
        let mut st = walker.state_from_section(&xi)?;
        let energy_pre = walker.mechanical_energy(&st);
        let info = walker.heel_strike(&mut st, 0.0);
        st.steps = 0;
        st.time = 0.0;
        st.stance_toe = [0.0, 0.0];
        let energy_post = walker.mechanical_energy(&st);
        let mut traj = Trajectory::new(stride);
        // the first sample: the post-impact state
        traj.record(&walker, &st);
        match walker.integrate(&mut st, f64::INFINITY, Some(&mut traj))? {
            Advance::PreImpact => {}
            Advance::Fall(f) => {
                return Err(HeadstabError::UnexpectedFall {
                    during: "recording the limit cycle".into(),
                    reason: f.reason,
                })
            }
            Advance::TimeUp => unreachable!("infinite duration"),
        }
        let xi_end = walker.section(&st);
        Ok((
            traj,
            xi,
            xi_end,
            st.step_time,
            energy_pre,
            energy_post,
            info,
        ))
    })?;
    let (traj, xi, xi_end, period, energy_pre, energy_post, info) = out;
    let d = PyDict::new(py);
    d.set_item("trajectory", trajectory_dict(py, &traj)?)?;
    d.set_item("period", period)?;
    d.set_item("xi_start", PyArray1::from_slice(py, &xi))?;
    d.set_item("xi_end", PyArray1::from_slice(py, &xi_end))?;
    d.set_item("energy_pre", energy_pre)?;
    d.set_item("energy_post", energy_post)?;
    d.set_item("kinetic_pre", info.kinetic_energy_pre)?;
    d.set_item("kinetic_after_impulse", info.kinetic_energy_after_impulse)?;
    d.set_item("kinetic_post", info.kinetic_energy_post)?;
    d.set_item("toe_off_impulse", info.toe_off_impulse)?;
    Ok(d)
}

// ---------------------------------------------------------------------------------------------
// Lift-off counted as a fall

/// The arguments shared by the modelling-choice variants' MFPT functions: `sigma` a texture,
/// the counts >= 1, `method` `"direct"` or `"is"` (the latter on rough terrain only).
fn check_variant_args(
    py: Python<'_>,
    sigma: f64,
    method: &str,
    episodes: u64,
    max_steps: u64,
    excursions: u64,
) -> PyResult<String> {
    check_sigma(sigma).map_err(|e| to_py(py, e))?;
    if episodes == 0 || max_steps == 0 || excursions == 0 {
        return Err(arg_err(
            py,
            "episodes",
            "episodes, max_steps and excursions must be >= 1",
        ));
    }
    match method {
        "direct" => Ok(method.to_string()),
        "is" => {
            check_rough_sigma(sigma, "importance sampling").map_err(|e| to_py(py, e))?;
            Ok(method.to_string())
        }
        _ => Err(arg_err(
            py,
            "method",
            format!("expected 'direct' or 'is', got {method:?}"),
        )),
    }
}

/// Renewal with importance sampling for a variant's step process `proto`, from `cycle` with the
/// paper-PD kernel of `walker`'s parameters (the estimators' kernel) and `excursions` final
/// excursions.
fn variant_is<P: crate::mfpt::StepProcess + Clone + Send + Sync>(
    proto: &P,
    walker: &Walker,
    cycle: &LimitCycle,
    sigma: f64,
    seed: u64,
    excursions: u64,
) -> Result<MfptResult> {
    let pd = Walker::new(walker.model(), walker.params().clone(), NeckDrive::PaperPd)?;
    let kernel = walker_kernel(
        &pd,
        cycle,
        sigma,
        crate::mfpt::kernel::DEFAULT_Q,
        crate::mfpt::kernel::DEFAULT_RANK_TOL,
    )?;
    let opts = IsOptions {
        seed,
        excursions,
        ..IsOptions::default()
    };
    rare_is(proto, &cycle.xi, &kernel, &opts)
}

/// MFPT of the walker with lift-off counted as a fall (``variants.rs``), as the typed result
/// ``mfpt_kernel_method`` returns. ``method="direct"``: ``episodes`` episodes capped at
/// ``max_steps`` (episode ``i`` on terrain stream ``(seed, i)``, as the direct estimator); the
/// fall reasons count lift-off falls under ``"liftoff"``. ``method="is"``: renewal with
/// importance sampling (``excursions`` excursions); there the lift-off falls are counted under
/// ``"toppled"`` (the estimator's table knows only the core's reasons).
#[pyfunction]
#[pyo3(signature = (model, sigma, method = "direct", seed = 0, episodes = 1000, max_steps = 1_000_000, excursions = 10_000, params = None))]
#[allow(clippy::too_many_arguments)]
fn liftoff_fall_mfpt(
    py: Python<'_>,
    model: &str,
    sigma: f64,
    method: &str,
    seed: u64,
    episodes: u64,
    max_steps: u64,
    excursions: u64,
    params: Option<&Bound<'_, PyAny>>,
) -> PyResult<PyMfptResult> {
    let m = model_arg(py, model)?;
    let p = params_arg(py, params)?;
    let method = check_variant_args(py, sigma, method, episodes, max_steps, excursions)?;
    guarded_interruptible(py, move || {
        let t0 = std::time::Instant::now();
        let cycle = cached_limit_cycle(m, &p)?;
        let walker = Walker::new(m, p, NeckDrive::PaperPd)?;
        let proto = LiftoffFallProcess::new(&walker, sigma)?;
        let xi = cycle.xi;
        let mut r = if method == "direct" {
            let eps: Vec<(Episode, bool)> = (0..episodes)
                .into_par_iter()
                .map(|i| {
                    use crate::mfpt::{StepOutcome, StepProcess};
                    let mut pr = proto.clone();
                    pr.reset(&xi, Stream::episode(seed, i))?;
                    while pr.steps() < max_steps {
                        if let StepOutcome::Fall(f) = pr.step()? {
                            let lift = LiftoffFallProcess::is_liftoff(&f);
                            return Ok((
                                Episode {
                                    steps: pr.steps(),
                                    fall: Some(f),
                                },
                                lift,
                            ));
                        }
                    }
                    Ok((
                        Episode {
                            steps: pr.steps(),
                            fall: None,
                        },
                        false,
                    ))
                })
                .collect::<Result<_>>()?;
            let lifts = eps.iter().filter(|e| e.1).count() as u64;
            let plain: Vec<Episode> = eps.into_iter().map(|e| e.0).collect();
            let mut r = summarize(&plain, seed, sigma);
            if let Some(t) = r.fall_reasons.get_mut(FallReason::Toppled.name()) {
                *t -= lifts;
            }
            r.fall_reasons.insert(LIFTOFF_FALL.to_string(), lifts);
            r
        } else {
            let mut r = variant_is(&proto, &walker, &cycle, sigma, seed, excursions)?;
            r.notes
                .push("lift-off falls are counted under 'toppled'".to_string());
            r
        };
        r.notes
            .push("variant: lift-off (toe force clamped to zero) counted as a fall".to_string());
        r.wall_time_s = t0.elapsed().as_secs_f64();
        Ok(r)
    })
    .map(PyMfptResult::from)
}

// ---------------------------------------------------------------------------------------------
// Flight phase

/// MFPT of the walker with the flight phase (``flight.rs``, MODEL.md section 5): at lift-off the
/// stance toe leaves the ground and the walker flies on floating-base dynamics until the old toe
/// touches down again (re-pinned, single support goes on) or the swing toe strikes (a heel strike
/// without the toe-off impulse). As the typed result ``mfpt_kernel_method`` returns.
/// ``method="direct"``: ``episodes`` episodes capped at ``max_steps`` (episode ``i`` on terrain
/// stream ``(seed, i)``, as the direct estimator; an episode without lift-off is the pinned
/// walker's bit for bit); ``diagnostics`` then holds the flight statistics summed over the
/// episodes: ``flight_liftoffs``, ``flight_ended_old_toe`` (a), ``flight_ended_heel_strike`` (b),
/// ``flight_ended_fall``, ``flight_grazing``, ``flight_repinned_extending``, ``flight_time_s``
/// (total), ``flight_time_mean_s``, ``flight_time_max_s``, ``flight_steps`` (heel strikes) and
/// ``flight_liftoffs_per_step``. ``method="is"``: renewal with importance sampling
/// (``excursions`` excursions), without the flight statistics.
#[pyfunction]
#[pyo3(signature = (model, sigma, method = "direct", seed = 0, episodes = 1000, max_steps = 1_000_000, excursions = 10_000, params = None))]
#[allow(clippy::too_many_arguments)]
fn flight_phase_mfpt(
    py: Python<'_>,
    model: &str,
    sigma: f64,
    method: &str,
    seed: u64,
    episodes: u64,
    max_steps: u64,
    excursions: u64,
    params: Option<&Bound<'_, PyAny>>,
) -> PyResult<PyMfptResult> {
    let m = model_arg(py, model)?;
    let p = params_arg(py, params)?;
    let method = check_variant_args(py, sigma, method, episodes, max_steps, excursions)?;
    guarded_interruptible(py, move || {
        use crate::mfpt::{StepOutcome, StepProcess};
        let t0 = std::time::Instant::now();
        let cycle = cached_limit_cycle(m, &p)?;
        let walker = Walker::new(m, p, NeckDrive::PaperPd)?;
        let proto = FlightPhaseProcess::new(&walker, sigma)?;
        let xi = cycle.xi;
        let mut r = if method == "direct" {
            let eps: Vec<(Episode, FlightStats)> = (0..episodes)
                .into_par_iter()
                .map(|i| {
                    let mut pr = proto.clone();
                    pr.reset(&xi, Stream::episode(seed, i))?;
                    let mut fall = None;
                    while pr.steps() < max_steps {
                        if let StepOutcome::Fall(f) = pr.step()? {
                            fall = Some(f);
                            break;
                        }
                    }
                    crate::cancel::tick();
                    let e = Episode {
                        steps: pr.steps(),
                        fall,
                    };
                    Ok((e, pr.stats))
                })
                .collect::<Result<_>>()?;
            let mut s = FlightStats::default();
            for (_, st) in &eps {
                s.add(st);
            }
            let plain: Vec<Episode> = eps.into_iter().map(|e| e.0).collect();
            let mut r = summarize(&plain, seed, sigma);
            let d = &mut r.diagnostics;
            d.insert("flight_liftoffs".into(), s.liftoffs as f64);
            d.insert("flight_ended_old_toe".into(), s.ended_old_toe as f64);
            d.insert(
                "flight_ended_heel_strike".into(),
                s.ended_heel_strike as f64,
            );
            d.insert("flight_ended_fall".into(), s.ended_fall as f64);
            d.insert("flight_grazing".into(), s.grazing as f64);
            d.insert(
                "flight_repinned_extending".into(),
                s.repinned_extending as f64,
            );
            d.insert("flight_time_s".into(), s.flight_time);
            d.insert(
                "flight_time_mean_s".into(),
                if s.liftoffs > 0 {
                    s.flight_time / s.liftoffs as f64
                } else {
                    0.0
                },
            );
            d.insert("flight_time_max_s".into(), s.flight_time_max);
            d.insert("flight_steps".into(), s.steps as f64);
            d.insert(
                "flight_liftoffs_per_step".into(),
                s.liftoffs as f64 / (s.steps.max(1)) as f64,
            );
            r
        } else {
            variant_is(&proto, &walker, &cycle, sigma, seed, excursions)?
        };
        r.notes.push(
            "variant: flight phase (the toe leaves the ground at lift-off; floating-base \
             dynamics until a toe touches down)"
                .to_string(),
        );
        r.wall_time_s = t0.elapsed().as_secs_f64();
        Ok(r)
    })
    .map(PyMfptResult::from)
}

/// Register this file's functions on the module.
pub(crate) fn register(m: &Bound<'_, PyModule>) -> PyResult<()> {
    let py = m.py();
    m.add_function(wrap_pyfunction!(sweep_evaluate, m)?)?;
    m.add_function(wrap_pyfunction!(sweep_gain_ranges, m)?)?;
    m.add_function(wrap_pyfunction!(cart_linear_model, m)?)?;
    m.add_function(wrap_pyfunction!(cart_appendix_typos, m)?)?;
    m.add_function(wrap_pyfunction!(cart_bode, m)?)?;
    m.add_function(wrap_pyfunction!(cart_head_pd_crossover, m)?)?;
    m.add_function(wrap_pyfunction!(cart_impulse_response, m)?)?;
    m.add_function(wrap_pyfunction!(limit_cycle_record, m)?)?;
    m.add_function(wrap_pyfunction!(liftoff_fall_mfpt, m)?)?;
    m.add_function(wrap_pyfunction!(flight_phase_mfpt, m)?)?;
    m.add("SWEEP_GAINS", PyList::new(py, GAIN_NAMES)?)?;
    m.add("SWEEP_V_REF_SPLIT", V_REF_SPLIT)?;
    Ok(())
}
