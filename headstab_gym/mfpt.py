"""Mean first passage time (MFPT): mean walking steps before a fall, on rough terrain.

Every episode starts on the paper-PD limit cycle of its model, just after a heel strike (its first
slope drawn then), and scores the heel strikes it reaches before falling (MODEL.md section 9).
The estimators run in Rust, in parallel, deterministic by seed whatever the thread count:

- ``"direct"``: episodes to a fall or a cap; the sample mean, or with censored episodes the
  geometric MLE with its chi-square interval;
- ``"renewal"``: the paper's limit-kernel estimator (excursions from the cycle to a fall or a
  return into the kernel);
- ``"rare"``: renewal with the per-excursion fall probability estimated by a rare-event method
  whose cost does not grow with the MFPT (importance sampling of the slopes; adaptive
  multilevel splitting with ``rare_method="ams"``; subset simulation in the space of the
  slope draws with ``rare_method="subset"``; conditional Monte Carlo over the kick, Model B
  only, with ``rare_method="kick"``);
- ``"mesh"``: Byl and Tedrake's mesh method for the built-in walkers ``"A"`` and ``"B"``: the
  step-to-step chain discretised on a grid of the last few slopes (the state they lead to from
  the limit cycle), solved for its quasi-stationary leak; deterministic, no sampling, its
  cost independent of the MFPT (its interval is a mesh-refinement error indicator);
- ``"auto"``: a short direct pilot, then direct if the requested relative precision is affordable,
  else rare-event.

What can be evaluated: ``"A"`` (rigid neck), ``"B"`` (paper PD), ``"zero"`` (Model B, no neck
torque), an exported policy (:class:`~headstab_gym.export.NativePolicy` or the path of its JSON
file), all at core speed; or any Python callable ``policy(obs_batch) -> actions``, which runs
through the native vector env (direct only; slower: a Python call per control period).
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable
from dataclasses import asdict, dataclass, field, replace
from pathlib import Path
from typing import Any, Literal, cast

import numpy as np

from headstab_gym import _core
from headstab_gym._core import FALL_REASONS
from headstab_gym.export import NativePolicy

METHODS = ("auto", "direct", "renewal", "rare", "mesh")
#: Importance-sampling proposals (the ``proposal`` option).
PROPOSALS = ("mixture", "tail_bins", "state_tilt", "threshold")
#: The proposal of the built-in walkers' importance sampling (``"rare"`` and ``"auto"``) when
#: no ``proposal`` option is given: the state tilt (kick means linear in the pre-impact state).
#: Policies and neck laws keep the core's default, the mixture (their processes do not show the
#: proposal their states). Measured on Model B (closing note of issue 10, docs/MODEL.md section
#: 9): calibrated like the mixture at sigma 0.02 and 0.0175 (18/20 and 20/20 intervals covering
#: direct Monte Carlo, against 20/20 and 19/20), and at sigma 0.01 five seeds pairwise
#: overlapping (1.37e8-1.61e8, when each doubling still reran the pilot) where the mixture's
#: five spread from 1.33e8 to 2.56e8 with two disjoint intervals.
WALKER_PROPOSAL = "state_tilt"
#: The sigma ladder of the built-in walkers' state tilt when no ``ladder_top`` option is given:
#: below its walker's entry (rad), the proposal is fitted at that texture, where falls are
#: common, and carried down to ``sigma`` in rungs at most ``ladder_ratio`` apart (docs/MODEL.md
#: section 9; only the fit moves, so the estimate stays unbiased). Model B only. Measured there
#: (closing note of issue 10; five seeds, ``mfpt("B", s, "rare", rel_ci=0.3, max_wall_s=300)``):
#: at sigma 0.0075 the five intervals overlap pairwise and four of five have agreeing
#: replicates, where without it two of four seeds had disagreeing replicates and one interval
#: was disjoint from the others; at sigma 0.01 no measurable change; all are still flagged
#: (heavy weight tails). Model A's hardest point (sigma 0.005) has light weight tails (Pareto k
#: 0.33) and keeps the plain pilot. ``ladder_top=None`` turns it off.
WALKER_LADDER_TOP: dict[str, float] = {"B": 0.0125}
#: Largest terrain texture (rad) accepted (the core's bound).
MAX_SIGMA = 0.5


def _real(
    name: str,
    v: Any,
    low: float,
    high: float,
    open_low: bool = False,
    open_high: bool = False,
) -> float:
    """``v`` as a float in the stated range (any real type: int, float, numpy scalars)."""
    import numbers

    if isinstance(v, bool) or not isinstance(v, numbers.Real):
        raise ValueError(f"{name} must be a real number, got {v!r}")
    x = float(v)
    ok = math.isfinite(x) and (x > low if open_low else x >= low)
    ok = ok and (x < high if open_high else x <= high)
    if not ok:
        lo, hi = ("(" if open_low else "[") + f"{low:g}", f"{high:g}" + (")" if open_high else "]")
        raise ValueError(f"{name} must lie in {lo}, {hi}, got {v!r}")
    return x


def _count(name: str, v: Any, low: int = 1) -> int:
    """``v`` as an integer >= ``low`` (and < 2**64); never a bool or a float."""
    import numbers

    if isinstance(v, bool) or not isinstance(v, numbers.Integral):
        raise ValueError(f"{name} must be an integer, got {v!r}")
    x = int(v)
    if not (low <= x < 2**64):
        raise ValueError(f"{name} must lie in [{low}, 2**64), got {v!r}")
    return x


#: Importance-sampling estimates with fewer effective falls than this are flagged unreliable
#: (the core's ``importance::MIN_ESS``, where the measurements behind it are recorded).
MIN_ESS: float = _core.IS_MIN_ESS
#: Importance-sampling estimates whose fall weights have a Pareto tail index
#: (``diagnostics["pareto_k"]``, Vehtari et al.'s PSIS diagnostic) at or above this are flagged
#: unreliable (the core's ``importance::MAX_PARETO_K``, with its measurements).
MAX_PARETO_K: float = _core.IS_MAX_PARETO_K
#: The rules behind ``MfptResult.reliable``, by the names ``unreliable_because`` gives.
RELIABILITY_RULES: tuple[str, ...] = (
    "replicates disagree",
    "tail not light at two sizes",
    "subset runs uneven or at the level cap",
    f"effective falls < {MIN_ESS:g}",
    f"pareto_k >= {MAX_PARETO_K:g}",
    "splitting runs extinct",
)


def unreliable_because(diagnostics: dict[str, float]) -> list[str]:
    """The rules of ``RELIABILITY_RULES`` that an estimate's ``diagnostics`` fail (empty: the
    estimate is reliable; see ``MfptResult.reliable``). Works on the diagnostics of a result
    read back from JSON as well."""
    d = diagnostics
    ess, k = d.get("ess_falls"), d.get("pareto_k")
    failed = (
        d.get("replicates_agree", 1.0) < 1.0,
        d.get("tail_reliable", 1.0) < 1.0,
        d.get("runs_reliable", 1.0) < 1.0,
        ess is not None and ess < MIN_ESS,
        k is not None and not k < MAX_PARETO_K,  # NaN (too few falls to fit) is unreliable
        d.get("runs_extinct", 0) > 0,
    )
    return [name for name, f in zip(RELIABILITY_RULES, failed, strict=True) if f]


#: The rare-event methods (``rare_method``): importance sampling, splitting of the walker's
#: state, subset simulation of the slope draws, conditional Monte Carlo over the kick (Model B
#: with the paper PD only).
RARE_METHODS: tuple[str, ...] = ("is", "ams", "subset", "kick")

#: Model B's rare-event default at and below this texture (rad): the kick's conditional Monte
#: Carlo (``"kick"``), above it importance sampling. Measured (docs/MODEL.md section 9): five
#: seeds each of ``mfpt("B", s, "rare", rare_method=m)`` at 0.01, 0.0075 and 0.005 read
#: reliable and pairwise overlapping under the kick in 5-10 min, while importance sampling is
#: flagged (heavy-tailed weights) at 0.0075 and 0.005 and reads 1.2e8-1.4e8 flagged at 0.01; at
#: 0.0125 importance sampling is reliable within 5 min and the kick takes about 6.
KICK_DEFAULT_MAX_SIGMA = 0.01

#: Options only importance sampling takes: given any, the default rare-event method stays
#: ``"is"`` (:func:`default_rare_method`). From the core's table of the estimators that read
#: each option (``_core.KERNEL_OPTIONS``; an option the chosen estimator does not read is an
#: error).
IS_ONLY_OPTIONS = frozenset(
    name for name, readers in _core.KERNEL_OPTIONS.items() if tuple(readers) == ("is",)
)


def default_rare_method(target: Any, sigma: float, options: Any = ()) -> str:
    """The rare-event method ``mfpt`` uses when ``rare_method`` is not given: ``"kick"`` for
    Model B with the paper PD (``"B"`` or ``"pd"``, any case) at ``sigma <=``
    ``KICK_DEFAULT_MAX_SIGMA`` when no importance-sampling option (``IS_ONLY_OPTIONS``) is
    among ``options`` (names), ``"is"`` otherwise."""
    is_b = isinstance(target, str) and target.strip().lower() in ("b", "pd")
    if is_b and sigma <= KICK_DEFAULT_MAX_SIGMA and not IS_ONLY_OPTIONS.intersection(options):
        return "kick"
    return "is"


@dataclass(frozen=True)
class MfptResult:
    """One MFPT estimate.

    :param target: what was evaluated ("A", "B", "zero", "native_policy", "python_policy").
    :param method: the estimator that produced it.
    :param estimate: MFPT (walking steps); ``inf`` when nothing fell.
    :param ci95: 95 % confidence interval ``(lo, hi)``.
    :param episodes: episodes (direct), excursions (renewal) or particles (rare).
    :param falls: falls observed.
    :param censored: episodes stopped by the cap.
    :param total_steps: walking steps simulated in all.
    :param wall_time_s: wall-clock time (s).
    :param seed: run seed.
    :param sigma: terrain texture (rad).
    :param fall_reasons: falls by reason.
    :param diagnostics: method-specific numbers.
    :param notes: how the estimate was made.
    :param fall_paths: importance sampling with the ``record_falls`` option: the final sample's
        heaviest falls, heaviest first, each a dict of ``replicate``, ``log_weight`` (``ln W``),
        ``weight_share`` (``W / sum W F``, its share of the pooled ``p_f``), ``steps``,
        ``reason``, ``draws`` (standardised slopes: slope = ``sigma * draw`` rad, uphill
        positive), ``log_ratios`` (each draw's log likelihood ratio; they sum to
        ``log_weight``) and ``kernel_distance`` (of the pre-impact state each slope was drawn
        in, in kernel thresholds; state tilt only, else empty). Empty otherwise.
    """

    target: str
    method: str
    estimate: float
    ci95: tuple[float, float]
    episodes: int
    falls: int
    censored: int
    total_steps: int
    wall_time_s: float
    seed: int
    sigma: float
    fall_reasons: dict[str, int] = field(default_factory=dict)
    diagnostics: dict[str, float] = field(default_factory=dict)
    notes: list[str] = field(default_factory=list)
    fall_paths: list[dict[str, Any]] = field(default_factory=list)

    @property
    def reliable(self) -> bool:
        """False when the estimator's own diagnostics say its interval is not trustworthy:
        importance sampling with fewer than ``MIN_ESS`` effective falls, with heavy-tailed
        weights (Pareto tail index ``pareto_k`` >= ``MAX_PARETO_K``), and for a grown run
        also one whose weights (pooled and in every replicate) were not reliable at the last
        two sizes (``tail_reliable``) or whose independent replicates disagree
        (``replicates_agree``); or splitting whose runs went extinct; or subset simulation
        whose runs' estimates are too uneven for their spread to be an interval (``runs_ess``
        below half the runs) or that stopped at its level cap (``runs_reliable``).

        A necessary screen, not a test that finds the misses: weights a sample never drew cannot
        show in its diagnostics, and a fixed-size run (``excursions=``) whose effective falls sit
        near ``MIN_ESS`` passes more often when it reads high (measured where direct Monte Carlo
        can tell: ``benchmarks/flag_discrimination.py``, docs/MODEL.md section 9). The grown
        call (no ``excursions``) requires the rules at two sizes and agreeing replicates."""
        return not unreliable_because(self.diagnostics)

    @property
    def relative_ci(self) -> float:
        """Relative half-width of the interval."""
        lo, hi = self.ci95
        return (hi - lo) / (2.0 * self.estimate) if self.estimate > 0 else math.inf

    def to_dict(self) -> dict[str, Any]:
        """Plain dict (JSON-ready)."""
        d = asdict(self)
        d["ci95"] = list(self.ci95)
        d["relative_ci"] = self.relative_ci
        d["reliable"] = self.reliable
        if not self.fall_paths:
            del d["fall_paths"]  # only runs that recorded falls carry them
        return d

    @classmethod
    def _from_core(cls, r: _core.MfptResult, target: str, wall: float | None = None) -> MfptResult:
        """The Python result of the core's typed result ``r`` for ``target`` (``wall``: the wall
        time of the whole call, when it is longer than the estimator's own)."""
        return cls(
            target=target,
            method=r.method,
            estimate=r.estimate,
            ci95=r.ci95,
            episodes=r.episodes,
            falls=r.falls,
            censored=r.censored,
            total_steps=r.total_steps,
            wall_time_s=float(wall if wall is not None else r.wall_time_s),
            seed=r.seed,
            sigma=r.sigma,
            fall_reasons=r.fall_reasons,
            diagnostics=r.diagnostics,
            notes=r.notes,
            fall_paths=r.fall_paths,
        )


def walker_ladder_top(target: Any, sigma: float, proposal: str | None = None) -> float | None:
    """The ``ladder_top`` importance sampling of ``target`` at ``sigma`` gets when its options
    name none: ``WALKER_LADDER_TOP``'s entry for a built-in walker (``"A"``, ``"B"``, any case)
    when ``sigma`` lies below it and the proposal (``None``: the walkers' default,
    ``WALKER_PROPOSAL``) is the state tilt, the only proposal a ladder carries; else ``None``."""
    if not isinstance(target, str):
        return None
    top = WALKER_LADDER_TOP.get(target.strip().upper())
    if top is None or (proposal or WALKER_PROPOSAL) != "state_tilt" or not sigma < top:
        return None
    return top


def _resolve(target: Any) -> tuple[Any, str]:
    """(core target, name): strings for the built-in walkers, a core NativePolicy, or None for
    a Python callable."""
    if isinstance(target, NativePolicy):
        return target._core, "native_policy"
    if isinstance(target, dict):
        return target, "neck_law"
    law = getattr(target, "neck_law", None)
    if isinstance(law, dict):
        return law, getattr(target, "name", "neck_law")
    if isinstance(target, _core.NativePolicy):
        return target, "native_policy"
    if isinstance(target, (str, Path)):
        s = str(target)
        if s.strip().lower() in ("a", "b", "zero", "rigid", "pd"):
            return s.strip().upper() if len(s.strip()) == 1 else s.strip().lower(), s.strip()
        p = Path(s)
        if p.exists():
            return NativePolicy.load(p)._core, "native_policy"
        raise ValueError(
            "target must be 'A', 'B', 'zero', a policy file, a NativePolicy or a callable; "
            f"got {s!r}"
        )
    if callable(target):
        return None, "python_policy"
    raise ValueError(f"cannot evaluate {target!r}: not a model name, policy or callable")


def _progress(total: int | None, desc: str, enabled: bool, unit: str = "ep"):
    if not enabled:
        return None
    try:
        from tqdm.auto import tqdm
    except ImportError:  # pragma: no cover - tqdm is a dependency
        return None
    return tqdm(total=total, desc=desc, unit=unit, leave=False)


def _direct_native(
    core_target: Any,
    name: str,
    sigma: float,
    seed: int,
    episodes: int,
    max_steps: int,
    params: Any,
    progress: bool,
    chunk: int | None = None,
    falls_needed: int | None = None,
    budget_s: float | None = None,
) -> tuple[MfptResult, np.ndarray, list[str | None]]:
    """Direct episodes ``0, 1, ...`` (episode ``j`` on stream ``(seed, j)``) in parallel chunks,
    until ``episodes`` ran, or (when given) ``falls_needed`` falls were seen or ``budget_s``
    seconds passed, whichever comes first. The estimate depends only on the episodes run."""
    t0 = time.perf_counter()
    steps: list[np.ndarray] = []
    reasons: list[str | None] = []
    bar = _progress(episodes, f"MFPT {name} sigma={sigma:g}", progress)
    chunk = chunk or max(8, min(256, episodes // 20 or 8))
    done = 0
    falls = 0
    while done < episodes:
        n = min(chunk, episodes - done)
        s, r = _core.direct_episodes(core_target, sigma, seed, done, n, max_steps, params)
        steps.append(np.asarray(s))
        reasons.extend(r)
        falls += sum(x is not None for x in r)
        done += n
        if bar is not None:
            bar.update(n)
            bar.set_postfix(falls=falls, refresh=False)
        if falls_needed is not None and falls >= falls_needed:
            break
        if budget_s is not None:
            spent = time.perf_counter() - t0
            if spent >= budget_s:
                break
            # keep a chunk to about a tenth of the budget
            per_episode = spent / done
            chunk = int(max(2, min(4 * chunk, 0.1 * budget_s / max(per_episode, 1e-9))))
    if bar is not None:
        bar.close()
    all_steps = np.concatenate(steps)
    res = MfptResult._from_core(
        _core.summarize_direct(all_steps, reasons, seed, sigma), name, time.perf_counter() - t0
    )
    if done < episodes:
        why = "falls reached" if falls_needed is not None and falls >= falls_needed else "budget"
        res = replace(res, notes=[*res.notes, f"direct: stopped after {done} episodes ({why})"])
    return res, all_steps, reasons


#: Episodes of the first chunk of a budgeted direct run (run in parallel).
DIRECT_CHUNK = 16

#: ``"auto"``'s direct pilot: this many episodes, capped at ``AUTO_PILOT_CAP`` steps, the cap
#: ten times longer while fewer than ``AUTO_PILOT_FALLS`` episodes fell and the longer pilot
#: costs at most a tenth of ``budget_steps``. Direct is chosen when at least that many fell
#: and the falls the requested precision needs, at the pilot's censored (geometric) MLE of the
#: MFPT, cost at most ``budget_steps``: a walker whose MFPT is a few thousand steps is
#: measured directly, not by a rare-event estimator.
AUTO_PILOT_EPISODES = 64
AUTO_PILOT_CAP = 500
AUTO_PILOT_FALLS = 10


def _auto_pilot(
    core_target: Any, name: str, sigma: float, seed: int, params: Any, budget_steps: float
) -> tuple[MfptResult, int]:
    """``"auto"``'s direct pilot (:data:`AUTO_PILOT_EPISODES`): the last one run, and its cap."""
    cap = AUTO_PILOT_CAP
    while True:
        pilot, _, _ = _direct_native(
            core_target, name, sigma, seed, AUTO_PILOT_EPISODES, cap, params, progress=False
        )
        if pilot.falls >= AUTO_PILOT_FALLS or AUTO_PILOT_EPISODES * cap * 10 > budget_steps / 10:
            return pilot, cap
        cap *= 10


def direct_cap(budget_s: float, per_step: float) -> int:
    """Walking-step cap per direct episode so that a chunk of :data:`DIRECT_CHUNK` episodes takes
    at most a quarter of ``budget_s`` at ``per_step`` seconds per step (between 1000 and 10**6):
    a budgeted direct run then ends near its budget whatever the controller's MFPT."""
    cap = budget_s / (4 * DIRECT_CHUNK * max(per_step, 1e-9))
    return int(min(1_000_000, max(1000, cap)))


def _direct_python(
    policy: Callable[[np.ndarray], np.ndarray],
    sigma: float,
    seed: int,
    episodes: int,
    max_steps: int,
    params: Any,
    num_envs: int,
    env_kwargs: dict[str, Any],
    progress: bool,
) -> MfptResult:
    """Direct MFPT of a Python policy through the native vector env (batched calls).

    Episode ``j`` runs on terrain stream ``(seed, j)``, exactly the stream of episode ``j`` of the
    native direct estimator, so a policy and a built-in walker meet the same slopes.
    """
    from headstab_gym.vector import HeadStabVectorEnv

    t0 = time.perf_counter()
    n = max(1, min(num_envs, episodes))
    # no time limit: episodes end at a fall or at the walking-step cap (censored)
    kw: dict[str, Any] = dict(getattr(policy, "env_kwargs", None) or {})
    kw.update(env_kwargs)
    for key in ("terrain_sigma", "max_walking_steps", "max_episode_steps"):
        if key in kw:
            raise ValueError(
                f"env_kwargs must not set {key!r}: mfpt sets it (sigma, max_steps, no time limit)"
            )
    kw.update(terrain_sigma=sigma, max_walking_steps=max_steps, max_episode_steps=None)
    if params is not None:
        kw["params"] = params
    venv = HeadStabVectorEnv(num_envs=n, **kw)
    core = venv.core
    shape = venv.action_space.shape
    obs = np.stack([core.reset_episode(i, seed, i) for i in range(n)])
    steps = np.zeros(episodes, dtype=np.uint64)
    reasons: list[str | None] = [None] * episodes
    episode_of = np.arange(n)  # the episode each sub-env runs; -1 when idle
    started = n
    bar = _progress(episodes, "MFPT python policy", progress)
    while (episode_of >= 0).any():
        actions = np.asarray(policy(obs), dtype=np.float32)
        if actions.shape != shape:
            raise ValueError(
                f"the policy returned actions of shape {actions.shape} for observations of "
                f"shape {obs.shape}; expected {shape}"
            )
        obs, _, term, trunc, walked, _, _, fall, _, _ = core.step(actions)
        for i in np.flatnonzero((term | trunc) & (episode_of >= 0)):
            j = int(episode_of[i])
            steps[j] = int(walked[i])
            reasons[j] = FALL_REASONS[int(fall[i])] if term[i] else None
            if bar is not None:
                bar.update(1)
            if started < episodes:
                obs[i] = core.reset_episode(int(i), seed, started)
                episode_of[i] = started
                started += 1
            else:
                episode_of[i] = -1
    venv.close()
    if bar is not None:
        bar.close()
    core_result = _core.summarize_direct(steps, reasons, seed, sigma)
    return MfptResult._from_core(core_result, "python_policy", time.perf_counter() - t0)


def mfpt(
    target: Any,
    sigma: float,
    method: str = "auto",
    *,
    rel_ci: float = 0.1,
    seed: int = 0,
    params: Any = None,
    episodes: int | None = None,
    max_steps: int = 1_000_000,
    budget_steps: float = 2e7,
    rare_method: str | None = None,
    max_wall_s: float = 600.0,
    budget_s: float | None = None,
    progress: bool = False,
    num_envs: int = 64,
    env_kwargs: dict[str, Any] | None = None,
    **options: Any,
) -> MfptResult:
    """Estimate the MFPT of ``target`` on terrain of texture ``sigma`` (rad).

    :param target: ``"A"``, ``"B"``, ``"zero"``, a policy file path, a ``NativePolicy``, or a
        Python callable ``policy(obs_batch) -> actions`` (evaluated through the vector env).
    :param sigma: slope standard deviation (rad), >= 0.
    :param method: ``"auto"``, ``"direct"``, ``"renewal"``, ``"rare"`` or ``"mesh"`` (built-in
        walkers ``"A"`` and ``"B"`` only; options ``coords``, ``k``, ``n``, ``r``, ``stretch``,
        ``quad``, ``span``, ``scan``, ``max_iter``, ``tol``: see :func:`mfpt_mesh`).
    :param rel_ci: requested relative half-width of the 95 % interval (``"auto"`` and the default
        episode count of ``"direct"``).
    :param seed: run seed (same seed, same result, whatever the thread count).
    :param params: ``WalkerParams`` (or a dict) for the built-in walkers.
    :param episodes: direct episodes (default: enough for ``rel_ci`` at the pilot's MFPT).
    :param max_steps: cap per direct episode; capped episodes are censored, never dropped.
    :param budget_steps: ``"auto"`` uses direct when its expected cost, from a direct pilot
        (:data:`AUTO_PILOT_EPISODES`), is below this many steps.
    :param rare_method: ``None`` (the default: :func:`default_rare_method`, the kick for
        Model B at ``sigma <= KICK_DEFAULT_MAX_SIGMA``, importance sampling otherwise),
        ``"is"`` (importance sampling), ``"ams"`` (multilevel splitting of the
        walker's state), ``"subset"`` (subset simulation of the slope draws; options
        ``samples``, ``runs``, ``level_p``, ``rho``, ``max_levels``) or ``"kick"`` (conditional
        Monte Carlo over the first large slope of each excursion, with the scan's edge search
        for the fall slivers of the scuff rule; Model B with the paper PD only; options
        ``excursions`` (default ``_core.KICK_DEFAULT_EXCURSIONS``), ``pilot``, ``pilot_rounds``,
        ``level``, ``k_max``, ``horizon``, ``cell``, ``span``, ``defensive``, ``tail_share``,
        ``tail_depth``, ``edge_tol``, ``early_window``, ``n_l_excursions``,
        ``clearance_lipschitz`` (m of the swing toe's height at ``theta_c``, or of its first
        trough after it, per rad of kick; default 2; 0 turns the Lipschitz rule off):
        ``rust/src/mfpt/kick_cmc.rs``).
    :param max_wall_s: the rare-event sample doubles (``"rare"`` without an ``excursions``
        option, and ``"auto"`` from it; splitting under ``"auto"``: at most three times) until
        the interval is reliable and within ``rel_ci``, or this budget (s) is spent;
        importance sampling grows its final sample in place (one pilot, stopped at half the
        budget, the proposal refitted on the falls so far before each doubling, a doubling
        drawn in slices none of which starts when it would end past the budget: the run ends
        near it, past it by at most its entrance pool and first 10,000 final excursions),
        splitting reruns while the next run fits in the budget; for a policy or
        neck law (never sent to the rare-event estimators, whose kernel is the paper PD's) it is
        the budget of the direct episodes.
    :param budget_s: ``"direct"`` without ``episodes``: run episodes until the falls needed for
        ``rel_ci`` were seen or this many seconds passed (at most ``100 * falls needed``
        episodes); the estimate then rests on the episodes run (reported in ``episodes``).
    :param progress: show a progress bar.
    :param num_envs: vector-env width for Python callables.
    :param env_kwargs: extra env arguments for Python callables (``neck_control`` etc.).
    :param options: method options passed to the Rust estimators (``_core.KERNEL_OPTIONS``
        names the estimators that read each one; an option the chosen estimator does not read
        is an error): ``excursions``, ``pilot``, ``particles``, ``runs``, ...;
        ``entrance_states`` and ``entrance_generations`` (where the excursions start: the
        kernel's entrance distribution, sampled by that many chains of that many excursions;
        importance sampling and splitting default to 2000 and 3,
        ``"renewal"`` to 0 generations, the paper's restart at the limit cycle); for
        importance sampling ``proposal``: ``"mixture"`` (the cross-entropy Gaussian mixture,
        the default for policies and neck laws), ``"tail_bins"`` (the cross-entropy log-tail
        histogram), ``"state_tilt"`` (the mixture with kick means linear in the pre-impact
        state, near and far from the cycle, fitted by cross-entropy; built-in walkers only, and
        their default: ``WALKER_PROPOSAL``) or ``"threshold"``
        (the state-dependent fall-threshold proposal, built-in walkers only, with
        ``kick_weight``, ``kick_margin`` and ``kick_horizon``); ``grow_rel_ci``,
        ``grow_max_wall_s`` and ``grow_max_doublings`` grow importance sampling's final sample
        in place from ``excursions`` (what ``"rare"`` sets from ``rel_ci`` and ``max_wall_s``),
        in ``grow_replicates`` independent replicates (default the core's
        ``IS_DEFAULT_REPLICATES``, 2) that must agree before the run stops; ``ladder_top``
        (rad, above ``sigma``) fits the state tilt down a ladder of textures from it, rungs at
        most ``ladder_ratio`` apart (default 1.25), carrying the proposal down in radians
        (only the pilot moves: ``n_l`` and the final sample stay at ``sigma``); a built-in
        walker below its ``WALKER_LADDER_TOP`` entry gets that top unless ``ladder_top`` is
        given (``None``: no ladder); ``record_falls`` (importance sampling: keep that many of
        the final sample's heaviest falls, draw by draw, in ``MfptResult.fall_paths``, to see
        which paths carry ``p_f``; recording changes no result); ``path_template`` (bool,
        importance sampling: a hidden Markov fall-path template over the fitted proposal,
        proposing precursor slopes, kick and the slopes after it together, fitted by
        cross-entropy after the pilot and refitted as the sample grows; off by default;
        ``diagnostics['template_replicates']`` counts the replicates that drew with one, and a
        note counts those that never saw enough falls to fit it).
    :raises ValueError: bad arguments (``InvalidArgumentError`` names the argument).
    """
    if method not in METHODS:
        raise ValueError(f"method must be one of {METHODS}, got {method!r}")
    if method == "mesh":
        return mfpt_mesh(target, sigma, params=params, **options)
    sigma = _real("sigma", sigma, 0.0, MAX_SIGMA)
    if method in ("renewal", "rare", "auto") and sigma <= 0:
        raise ValueError(
            f"the {method} estimator needs sigma > 0 (rough terrain), got {sigma}; on flat ground "
            "the walkers never fall (use method='direct' to confirm: every episode is censored)"
        )
    rel_ci = _real("rel_ci", rel_ci, 0.0, 1.0, open_low=True, open_high=True)
    if episodes is not None:
        episodes = _count("episodes", episodes)
    max_steps = _count("max_steps", max_steps)
    seed = _count("seed", seed, low=0)
    num_envs = _count("num_envs", num_envs)
    if budget_s is not None:
        budget_s = _real("budget_s", budget_s, 0.0, math.inf, open_low=True)
    max_wall_s = _real("max_wall_s", max_wall_s, 0.0, math.inf, open_low=True)
    if method in ("direct",) and options:
        raise ValueError(
            f"unknown options for the direct estimator: {sorted(options)} (options go to the "
            "renewal and rare-event estimators)"
        )
    if rare_method is not None and rare_method not in RARE_METHODS:
        raise ValueError(f"rare_method must be one of {RARE_METHODS}, got {rare_method!r}")
    core_target, name = _resolve(target)
    if rare_method is None:
        rare_method = default_rare_method(core_target, sigma, options)
    no_ladder = "ladder_top" in options and options["ladder_top"] is None
    if no_ladder:
        del options["ladder_top"]
    if isinstance(core_target, str) and method in ("rare", "auto") and rare_method == "is":
        options.setdefault("proposal", WALKER_PROPOSAL)
        top = walker_ladder_top(core_target, sigma, options["proposal"])
        if top is not None and not no_ladder:
            options.setdefault("ladder_top", top)
    falls_needed = math.ceil((1.96 / rel_ci) ** 2)
    if core_target is None:
        if method not in ("auto", "direct"):
            raise ValueError("Python callables are evaluated with the direct method only")
        return _direct_python(
            target,
            float(sigma),
            seed,
            episodes or falls_needed,
            max_steps,
            params,
            num_envs,
            env_kwargs or {},
            progress,
        )
    if method == "direct":
        if episodes is None and budget_s is not None:
            return _direct_native(
                core_target,
                name,
                sigma,
                seed,
                100 * falls_needed,
                max_steps,
                params,
                progress,
                chunk=DIRECT_CHUNK,
                falls_needed=falls_needed,
                budget_s=budget_s,
            )[0]
        return _direct_native(
            core_target, name, sigma, seed, episodes or falls_needed, max_steps, params, progress
        )[0]
    if method == "rare" and rare_method == "is" and "excursions" not in options:
        return _rare_grown(
            core_target, name, sigma, seed, "is", params, options, progress, rel_ci, max_wall_s
        )
    if method in ("renewal", "rare"):
        return _rare_or_renewal(
            core_target, name, sigma, seed, method, rare_method, params, options, progress
        )
    # auto: a pilot tells the scale; then the cheaper method for the requested precision
    t_auto = time.perf_counter()
    pilot, pilot_cap = _auto_pilot(core_target, name, sigma, seed, params, budget_steps)
    expected_cost = (pilot.estimate if math.isfinite(pilot.estimate) else math.inf) * falls_needed
    if pilot.falls >= AUTO_PILOT_FALLS and expected_cost <= budget_steps:
        res, _, _ = _direct_native(
            core_target,
            name,
            sigma,
            seed,
            episodes or falls_needed,
            max_steps,
            params,
            progress,
        )
        note = (
            f"auto: direct ({pilot.falls} of {pilot.episodes} pilot episodes of at most "
            f"{pilot_cap} steps fell: MFPT about {pilot.estimate:.3g}, "
            f"{falls_needed} falls for rel_ci {rel_ci:g} within budget_steps {budget_steps:g})"
        )
        return replace(res, notes=[*res.notes, note], wall_time_s=time.perf_counter() - t_auto)
    if not isinstance(core_target, str):
        # a policy or a neck law: the rare-event estimators regenerate in the limit kernel of the
        # paper's PD, which another gait seldom visits, so their cost has no bound; stay direct,
        # within the wall-time budget (censored episodes, geometric MLE)
        per_step = pilot.wall_time_s / max(pilot.total_steps, 1)
        res, _, _ = _direct_native(
            core_target,
            name,
            sigma,
            seed,
            episodes or 100 * falls_needed,
            min(max_steps, direct_cap(max_wall_s, per_step)),
            params,
            progress,
            chunk=DIRECT_CHUNK,
            falls_needed=None if episodes else falls_needed,
            budget_s=max_wall_s,
        )
        note = "auto: direct for a controller other than the built-in walkers (the rare-event "
        note += "kernel is the paper PD's)"
        return replace(res, notes=[*res.notes, note], wall_time_s=time.perf_counter() - t_auto)
    # rare event: grow the final sample until the interval is tight enough (or the budget ends)
    res = _rare_grown(
        core_target,
        name,
        sigma,
        seed,
        rare_method,
        params,
        options,
        progress,
        rel_ci,
        max_wall_s,
        # splitting reruns its whole sample: at most three times; importance sampling grows in
        # place, bounded by max_wall_s alone
        rounds=None if rare_method == "is" else 3,
    )
    notes = [*res.notes, "auto: wall time includes the pilot and every rare-event attempt"]
    return replace(res, notes=notes, wall_time_s=time.perf_counter() - t_auto)


def mfpt_mesh(target: Any, sigma: float, *, params: Any = None, **options: Any) -> MfptResult:
    """The mesh-method MFPT (Byl and Tedrake) of the built-in walker ``target`` (``"A"`` or
    ``"B"``, paper PD) at terrain texture ``sigma`` (rad, > 0); deterministic, no sampling.

    The estimate is the MFPT from the limit cycle (walking steps, counted as the direct estimator
    counts them); ``diagnostics`` add the quasi-stationary leak rate (falls per step) and MFPT,
    the coarse-mesh estimate, the boundary mass share and the fall probability at the limit cycle.
    ``ci95`` is a mesh-refinement error indicator (the estimate times ``exp(+-|ln(fine /
    coarse)|)``, coarse = every other node), not a statistical interval.

    Defaults (measured): the last 3 slopes on 15 nodes each for B, the last 5 on 7 for A (its
    three slow modes need the longer memory).

    Accuracy, measured against direct Monte Carlo: B 50.3 against 34.5 at sigma 0.03 (1.46x)
    and 1418 against 440 at 0.02 (3.2x); A 7.84 against 6.96 and 18.5 against 11.07. Read it as
    an order-of-magnitude cross-check that needs no sampling: forgetting slopes older than ``k``
    steps biases the MFPT high, more so at small sigma, and ``ci95`` does not show that error.

    :param options: ``coords`` (``"history"``, the default: the last ``k`` slopes; or
        ``"principal"``: principal directions of the linearised stationary covariance), ``k``
        (mesh dimension, 1..6), ``n`` (nodes per dimension, odd), ``r`` (box
        half-width, std), ``stretch`` (grid stretch, 0 = uniform), ``quad`` (quadrature points
        per 1-std slope interval), ``span`` (quadrature span, std), ``scan`` (slopes of the
        fall-set scan), ``max_iter``, ``tol`` (propagation of the chain).
    :raises ValueError: a policy or neck-law target, ``sigma <= 0``, an unknown or bad option.
    """
    if not isinstance(target, str) or target.strip().lower() not in ("a", "b", "rigid", "pd"):
        raise ValueError(
            f"the mesh method evaluates the built-in walkers 'A' and 'B' only, got {target!r}"
        )
    sigma = _real("sigma", sigma, 0.0, MAX_SIGMA, open_low=True)
    t0 = time.perf_counter()
    core_result = _core.mfpt_mesh(target.strip(), sigma, options, params)
    return MfptResult._from_core(core_result, target.strip(), time.perf_counter() - t0)


def _rare_grown(
    core_target: Any,
    name: str,
    sigma: float,
    seed: int,
    rare_method: str,
    params: Any,
    options: dict[str, Any],
    progress: bool,
    rel_ci: float,
    max_wall_s: float,
    rounds: int | None = None,
) -> MfptResult:
    """A rare-event estimate whose sample doubles (``excursions`` from the given value or the
    core's ``IS_DEFAULT_EXCURSIONS``) until the interval is reliable and within ``rel_ci``,
    ``max_wall_s`` is spent, or ``rounds`` doublings were made (``None``: no
    limit). Importance sampling grows its final sample in place, in the core
    (``grow_rel_ci``, ``grow_max_wall_s``, ``grow_max_doublings``): the pilot runs once, the
    proposal is refitted on the falls so far before each doubling, and it stops only when the
    weight diagnostics were reliable at its size and at one at most half of it (a heavy tail's
    large weights are rare; stopping at the first size that looks light favours samples that
    have not drawn them) and its independent replicates (``grow_replicates``) agree (a
    proposal fitted where it seldom samples a fall path reads high with light-looking
    weights). Splitting reruns, each run a
    complete, independent estimate (the same seed, a larger sample: twice the excursions, or
    for splitting (subset simulation, AMS) twice the independent runs); the last one is
    returned, with the wall time of all of them."""
    t0 = time.perf_counter()
    opts = dict(options)
    # what a rerun doubles: splitting's independent runs, the others' excursions
    size_key = "runs" if rare_method in ("subset", "ams") else "excursions"
    default_size = {
        "subset": _core.SUBSET_DEFAULT_RUNS,
        "ams": _core.AMS_DEFAULT_RUNS,
        "kick": _core.KICK_DEFAULT_EXCURSIONS,
    }.get(rare_method, _core.IS_DEFAULT_EXCURSIONS)
    opts.setdefault(size_key, default_size)
    if rare_method == "is":
        opts["grow_rel_ci"] = rel_ci
        opts["grow_max_wall_s"] = max_wall_s
        if rounds is not None:
            opts["grow_max_doublings"] = rounds
        res = _rare_or_renewal(core_target, name, sigma, seed, "rare", "is", params, opts, progress)
        if res.relative_ci > rel_ci or not res.reliable:
            notes = [
                *res.notes,
                f"rare: requested relative CI {rel_ci:g} with a reliable weight diagnostic not "
                f"reached within max_wall_s = {max_wall_s:g} s",
            ]
            res = replace(res, notes=notes)
        return replace(res, wall_time_s=time.perf_counter() - t0)
    label = f"MFPT {name} sigma={sigma:g} ({rare_method})"
    bar = _progress(None if rounds is None else rounds + 1, label, progress, unit="run")
    res = _rare_or_renewal(
        core_target, name, sigma, seed, "rare", rare_method, params, opts, progress
    )
    runs = 1
    while not (res.relative_ci <= rel_ci and res.reliable):
        if bar is not None:
            bar.set_postfix(mfpt=f"{res.estimate:.3g}", rel_ci=f"{res.relative_ci:.2f}")
            bar.update(1)
        spent = time.perf_counter() - t0
        if (rounds is not None and runs > rounds) or spent + 2.0 * res.wall_time_s > max_wall_s:
            break
        opts[size_key] = int(opts[size_key]) * 2
        res = _rare_or_renewal(
            core_target, name, sigma, seed, "rare", rare_method, params, opts, progress
        )
        runs += 1
    if bar is not None:
        bar.close()
    notes = list(res.notes)
    if res.relative_ci > rel_ci or not res.reliable:
        notes.append(
            f"rare: requested relative CI {rel_ci:g} with a reliable weight diagnostic not "
            f"reached within max_wall_s = {max_wall_s:g} s ({runs} runs)"
        )
    notes.append(
        f"rare: {runs} run(s), the sample ({size_key}) doubled each time; wall time includes all"
    )
    return replace(res, notes=notes, wall_time_s=time.perf_counter() - t0)


def _rare_or_renewal(
    core_target: Any,
    name: str,
    sigma: float,
    seed: int,
    method: str,
    rare_method: str,
    params: Any,
    options: dict[str, Any],
    progress: bool = False,
) -> MfptResult:
    """One kernel-method run; with ``progress``, a bar of the excursions finished (of the
    requested number for renewal; importance sampling's cross-entropy rounds and splitting's
    branches make theirs open-ended, so the bar shows the count and the rate)."""
    if sigma <= 0:
        raise ValueError("renewal and rare-event estimators need sigma > 0")
    if method != "renewal" and rare_method not in RARE_METHODS:
        raise ValueError(f"rare_method must be one of {RARE_METHODS}, got {rare_method!r}")
    which = cast(
        Literal["renewal", "is", "ams", "subset", "kick"],
        "renewal" if method == "renewal" else rare_method,
    )
    n = options.get("excursions", 2000)  # the core's default for renewal
    total = int(n) if which == "renewal" and isinstance(n, int) else None
    bar = _progress(total, f"MFPT {name} sigma={sigma:g} ({which})", progress, unit="exc")
    t0 = time.perf_counter()
    try:
        core_result = _core.mfpt_kernel_method(
            core_target,
            sigma,
            which,
            seed,
            options,
            params,
            progress=None if bar is None else (lambda n: bar.update(n - bar.n)),
        )
        if bar is not None and total is not None:
            bar.update(total - bar.n)  # every excursion ran
    finally:
        if bar is not None:
            bar.close()
    return MfptResult._from_core(core_result, name, time.perf_counter() - t0)


__all__ = [
    "KICK_DEFAULT_MAX_SIGMA",
    "METHODS",
    "RARE_METHODS",
    "RELIABILITY_RULES",
    "MfptResult",
    "default_rare_method",
    "mfpt",
    "mfpt_mesh",
    "unreliable_because",
]
