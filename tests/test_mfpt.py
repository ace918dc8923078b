"""MFPT from Python: determinism, the native and Python-callable paths, the command line."""

from __future__ import annotations

import json
import math
from typing import Any

import numpy as np
import pytest

from headstab_gym import FALL_REASONS, InvalidArgumentError, _core
from headstab_gym.cli import main as cli_main
from headstab_gym.mfpt import (
    KICK_DEFAULT_MAX_SIGMA,
    MfptResult,
    _direct_native,
    _rare_grown,
    default_rare_method,
    mfpt,
)
from headstab_gym.policies import ZeroTorque


def test_direct_is_deterministic_and_chunk_invariant() -> None:
    a, steps_a, _ = _direct_native("A", "A", 0.03, 5, 40, 10_000, None, False, chunk=7)
    b, steps_b, _ = _direct_native("A", "A", 0.03, 5, 40, 10_000, None, False, chunk=40)
    np.testing.assert_array_equal(steps_a, steps_b)
    assert a.estimate == b.estimate and a.ci95 == b.ci95
    c = mfpt("A", 0.03, "direct", episodes=40, seed=6)
    assert c.estimate != a.estimate  # another seed, other terrain
    assert isinstance(a, MfptResult) and a.method == "direct" and a.falls == 40
    # no censoring: the sample mean with the normal interval, by hand from the episode lengths
    x = steps_a.astype(float)
    half = 1.959963984540054 * x.std(ddof=1) / np.sqrt(len(x))
    assert a.estimate == pytest.approx(x.mean(), rel=1e-12)
    assert a.ci95 == pytest.approx((max(x.mean() - half, 0.0), x.mean() + half), rel=1e-9)
    assert sum(a.fall_reasons.values()) == a.falls
    assert a.total_steps == int(steps_a.sum())


def test_censored_episodes_are_kept_with_the_geometric_mle() -> None:
    r = mfpt("B", 0.03, "direct", episodes=30, max_steps=20)
    assert r.censored > 0 and r.episodes == 30
    assert "geometric" in " ".join(r.notes)
    assert math.isfinite(r.estimate) and r.ci95[1] > r.estimate


def test_python_callable_agrees_with_the_native_walker() -> None:
    """ZeroTorque through the vector env and the native zero-torque walker are the same
    dynamics on different terrain draws: their estimates agree within the intervals."""
    py = mfpt(ZeroTorque(), 0.03, "direct", episodes=60, num_envs=16)
    native = mfpt("zero", 0.03, "direct", episodes=60)
    assert py.target == "python_policy" and py.episodes == 60
    lo = max(py.ci95[0], native.ci95[0])
    hi = min(py.ci95[1], native.ci95[1])
    assert lo <= hi, (py.ci95, native.ci95)


def test_bad_arguments_raise_clear_errors() -> None:
    with pytest.raises(ValueError, match="sigma"):
        mfpt("A", -0.1)
    with pytest.raises(ValueError, match="sigma"):
        mfpt("A", float("nan"))
    with pytest.raises(ValueError, match="method"):
        mfpt("A", 0.01, "fastest")
    with pytest.raises(ValueError, match="target"):
        mfpt("C", 0.01)
    with pytest.raises(ValueError, match="episodes"):
        mfpt("A", 0.01, "direct", episodes=0)
    with pytest.raises(InvalidArgumentError, match="target"):
        _direct_native(3.0, "x", 0.01, 0, 1, 10, None, False)


def test_cli_mfpt_and_resumable_curve(tmp_path, capsys) -> None:
    out = tmp_path / "r.json"
    assert (
        cli_main(
            [
                "mfpt",
                "--model",
                "A",
                "--sigma",
                "0.04",
                "--method",
                "direct",
                "--episodes",
                "20",
                "--quiet",
                "--json",
                str(out),
            ]
        )
        == 0
    )
    assert "MFPT" in capsys.readouterr().out
    assert json.loads(out.read_text())["episodes"] == 20
    args = [
        "mfpt-curve",
        "--sigmas",
        "0.04,0.05",
        "--models",
        "A",
        "--method",
        "direct",
        "--rel-ci",
        "0.5",
        "--out",
        str(tmp_path / "curve"),
    ]
    assert cli_main(args) == 0
    rows = json.loads((tmp_path / "curve" / "mfpt_curve.json").read_text())
    assert len(rows) == 2
    assert (tmp_path / "curve" / "mfpt_curve.png").stat().st_size > 1000
    csv_lines = (tmp_path / "curve" / "mfpt_curve.csv").read_text().splitlines()
    assert len(csv_lines) == 3 and csv_lines[0].endswith(",reliable")
    # a second run finds both points done and recomputes nothing
    (tmp_path / "curve" / "mfpt_curve.png").unlink()
    assert cli_main(args) == 0
    assert json.loads((tmp_path / "curve" / "mfpt_curve.json").read_text()) == rows


def test_kernel_methods_run_and_validate_options() -> None:
    ren = mfpt("A", 0.03, "renewal", excursions=200, seed=1)
    assert ren.method == "renewal" and ren.episodes == 200
    # the interval is a real interval around a positive estimate (its coverage is tested on the
    # AR(1) chain, whose exact MFPT is known: rust/tests/mfpt_coverage.rs)
    assert 0 < ren.ci95[0] < ren.ci95[1] and ren.relative_ci < 1.0
    assert any("lyapunov" in n for n in ren.notes)
    direct = mfpt("A", 0.03, "direct", episodes=400, seed=1)
    # the renewal approximation (restart at the cycle) is biased by ~10 % here; same scale
    assert 0.5 < ren.estimate / direct.estimate < 2.0
    with pytest.raises(InvalidArgumentError, match="particle"):
        mfpt("A", 0.03, "rare", rare_method="ams", particle=10)
    with pytest.raises(ValueError, match="sigma"):
        mfpt("A", 0.0, "renewal")
    with pytest.raises(ValueError, match="rare_method"):
        mfpt("A", 0.03, "rare", rare_method="magic")


KERNEL_METHODS = ("renewal", "ams", "subset", "is", "kick")


def test_each_estimator_parses_its_own_options_and_refuses_the_others() -> None:
    """Every option of the core's table reaches a parser in each estimator said to read it (a
    value of no type is refused for its type, naming the option, not as unknown), and every
    other estimator refuses it as not its own rather than ignoring it; an unknown name is
    refused with the list of what the estimator reads. Nothing is computed: options are read
    before the walker's limit cycle is."""
    table = _core.KERNEL_OPTIONS
    assert set().union(*map(set, table.values())) == set(KERNEL_METHODS)
    for name, readers in table.items():
        for which in KERNEL_METHODS:
            with pytest.raises(InvalidArgumentError) as err:
                _core.mfpt_kernel_method("B", 0.03, which, 0, {name: object()})
            assert err.value.name == name
            if which in readers:
                assert err.value.reason.startswith("must be"), (name, which, err.value.reason)
            else:
                assert f'not an option of the "{which}" estimator' in err.value.reason
    for which in KERNEL_METHODS:
        with pytest.raises(InvalidArgumentError, match="unknown option") as err:
            _core.mfpt_kernel_method("B", 0.03, which, 0, {"bogus": 1})
        own = [n for n, r in table.items() if which in r]
        assert err.value.reason.endswith(", ".join(own) + ")")
    # through the user's call: an importance-sampling option given to the kick is refused
    with pytest.raises(InvalidArgumentError, match="proposal"):
        mfpt("B", 0.03, "rare", rare_method="kick", proposal="mixture")


def test_a_grown_splitting_sample_doubles_its_independent_runs() -> None:
    """A rerun of adaptive multilevel splitting doubles its independent runs (what it reads),
    so the second estimate comes from twice the sample of the first."""
    opts: dict[str, Any] = {"particles": 10, "runs": 2, "max_excursion_steps": 2000}
    first = mfpt("A", 0.03, "rare", rare_method="ams", seed=4, **opts)
    grown = _rare_grown("A", "A", 0.03, 4, "ams", None, opts, False, 1e-6, math.inf, rounds=1)
    assert first.diagnostics["runs"] == 2.0 and grown.diagnostics["runs"] == 4.0
    assert grown.estimate != first.estimate


def _agree(a: MfptResult, b: MfptResult) -> bool:
    """Two estimates within 1.96 joint standard errors of each other (log scale, from their
    95 % intervals)."""
    d = abs(math.log(a.estimate / b.estimate))
    se = math.hypot(*(math.log(r.ci95[1] / r.ci95[0]) / 3.92 for r in (a, b)))
    return d < 1.96 * se


def test_auto_measures_directly_what_its_pilot_shows_to_be_cheap() -> None:
    """``"auto"`` goes direct when the pilot's falls say the requested precision is affordable,
    also when some pilot episodes outlived the cap: Model A at sigma 0.0075 (MFPT near 190,
    about a twentieth of 64 episodes walk past 500 steps) is measured by direct Monte Carlo,
    and agrees with importance sampling, a second method."""
    r = mfpt("A", 0.0075, "auto", rel_ci=0.3, seed=2)
    assert r.method == "direct" and r.falls >= math.ceil((1.96 / 0.3) ** 2)
    assert any(n.startswith("auto: direct") and "at most 500 steps" in n for n in r.notes)
    rare = mfpt("A", 0.0075, "rare", excursions=10_000, seed=2)
    assert rare.method == "rare_is" and _agree(r, rare), (r.ci95, rare.ci95)


@pytest.mark.slow
def test_auto_lengthens_its_pilot_before_it_leaves_direct_monte_carlo() -> None:
    """Model A at sigma 0.005 (MFPT near 1e4): every episode of the 500-step pilot is censored;
    the pilot is rerun ten times longer, finds falls, and the point is measured directly (a few
    hundred thousand steps, where importance sampling spent its 600 s budget and stayed
    flagged: docs/MODEL.md section 9), in agreement with importance sampling."""
    r = mfpt("A", 0.005, "auto", rel_ci=0.3, seed=1)
    assert r.method == "direct" and r.falls >= math.ceil((1.96 / 0.3) ** 2)
    assert any(n.startswith("auto: direct") and "at most 5000 steps" in n for n in r.notes)
    rare = mfpt("A", 0.005, "rare", excursions=20_000, seed=1)
    assert _agree(r, rare), (r.ci95, rare.ci95)


def test_subset_simulation_agrees_with_direct_and_names_bad_options() -> None:
    """Subset simulation of the slope draws (one level deep here: Model A at sigma 0.0075, MFPT
    near 190) agrees with direct Monte Carlo, a second method sharing none of its machinery,
    within their joint 95 % intervals; the same seed gives the same estimate; bad options are
    refused by name. Its coverage of an exact MFPT is tested on the AR(1) chain
    (rust/tests/mfpt_coverage.rs)."""
    sub = mfpt("A", 0.0075, "rare", rare_method="subset", samples=250, runs=6, seed=3)
    assert sub.method == "rare_subset" and sub.diagnostics["levels_mean"] >= 1.0
    assert sub.diagnostics["runs"] == 6.0 and "runs_ess" in sub.diagnostics
    direct = mfpt("A", 0.0075, "direct", episodes=300, seed=3)
    d = abs(math.log(sub.estimate / direct.estimate))
    se = math.hypot(
        math.log(sub.ci95[1] / sub.ci95[0]) / 3.92, math.log(direct.ci95[1] / direct.ci95[0]) / 3.92
    )
    assert d < 1.96 * se, (sub.estimate, sub.ci95, direct.estimate, direct.ci95)
    again = mfpt("A", 0.0075, "rare", rare_method="subset", samples=250, runs=6, seed=3)
    assert again.estimate == sub.estimate
    for bad in ({"level_p": 0.9}, {"rho": 1.0}, {"samples": 5}):
        with pytest.raises(ValueError, match=next(iter(bad))):
            mfpt("A", 0.0075, "rare", rare_method="subset", **bad)
    with pytest.raises(SystemExit, match="importance-sampling options"):
        cli_main(["mfpt", "--model", "B", "--rare-method", "subset", "--proposal", "mixture"])


def test_kick_method_runs_from_python_and_refuses_what_it_cannot_evaluate() -> None:
    """``rare_method="kick"`` (conditional Monte Carlo over the kick, rust/src/mfpt/kick_cmc.rs)
    through the user's call: a result whose interval surrounds its estimate, whose fall count
    matches its reasons, the same numbers again from the same seed; a walker other than B with
    the paper PD, and a bad option, refused by name. Its unbiasedness is tested against plain
    excursions in rust/tests/kick_cmc.rs, its agreement with direct Monte Carlo at sigma 0.02 in
    tests/test_validation.py."""
    small = dict(excursions=40, pilot=20, pilot_rounds=1, n_l_excursions=200, edge_tol=0.05)
    r = mfpt("B", 0.03, "rare", rare_method="kick", seed=2, **small)
    assert r.method == "rare_kick" and r.ci95[0] < r.estimate < r.ci95[1]
    assert r.falls == sum(r.fall_reasons.values()) > 0
    d = r.diagnostics
    assert 0 < d["p_f"] < 1 and d["n_l"] > 0 and d["returns"] > 0 and "ess_falls" in d
    again = mfpt("B", 0.03, "rare", rare_method="kick", seed=2, **small)
    assert again.estimate == r.estimate and again.ci95 == r.ci95
    for target in ("A", "zero"):
        with pytest.raises(ValueError, match="target"):
            mfpt(target, 0.03, "rare", rare_method="kick", **small)
    for bad, name in (({"edge_tol": -1.0}, "edge_tol"), ({"cells": 0.1}, "cells")):
        with pytest.raises(ValueError, match=name):
            mfpt("B", 0.03, "rare", rare_method="kick", **{**small, **bad})


def test_the_default_rare_method_is_the_kick_for_model_b_at_small_sigma() -> None:
    """Without ``rare_method``, Model B (paper PD, by either name) at sigma <=
    ``KICK_DEFAULT_MAX_SIGMA`` is estimated by the kick's conditional Monte Carlo, and
    everything else by importance sampling, as is Model B given an option only importance
    sampling takes; the user's call and ``headstab mfpt`` both follow it (the method the result
    names)."""
    s = KICK_DEFAULT_MAX_SIGMA
    assert default_rare_method("B", s) == default_rare_method(" pd ", s / 2) == "kick"
    assert default_rare_method("B", s * 1.25) == "is"
    assert default_rare_method("A", s / 2) == default_rare_method("zero", s / 2) == "is"
    assert default_rare_method("B", s, {"proposal": "mixture"}) == "is"
    assert default_rare_method("B", s, {"excursions": 10, "edge_tol": 0.1}) == "kick"
    assert default_rare_method({"kp": [1.0, 1.0]}, s) == "is"
    small = dict(excursions=10, pilot=10, pilot_rounds=1, n_l_excursions=50, edge_tol=0.2)
    assert mfpt("B", s, "rare", seed=1, **small).method == "rare_kick"
    small_is = dict(excursions=50, pilot=20, ladder_top=None, entrance_states=50)
    assert mfpt("B", s, "rare", rare_method="is", seed=1, **small_is).method == "rare_is"


def test_every_argument_is_checked_before_any_work() -> None:
    """Real number types are accepted (numpy scalars); absurd textures, estimators that need rough
    terrain on flat ground, unknown options, bools and floats as counts are refused, each naming
    its argument, within milliseconds (no pilot runs first)."""
    import time

    import numpy as np

    r = mfpt("A", np.float32(0.04), "direct", episodes=np.int64(8))
    assert r.episodes == 8 and abs(r.sigma - 0.04) < 1e-7
    bad = [
        (dict(sigma=1e300), "sigma"),
        (dict(sigma=0.6), "sigma"),
        (dict(sigma=0.0, method="auto"), "sigma > 0"),
        (dict(sigma=0.0, method="rare"), "sigma > 0"),
        (dict(method="direct", episodes=1.5), "episodes"),
        (dict(method="direct", episodes=True), "episodes"),
        (dict(seed=-1), "seed"),
        (dict(seed=2**64), "seed"),
        (dict(max_steps=0), "max_steps"),
        (dict(rel_ci=0.0), "rel_ci"),
        (dict(budget_s=float("nan"), method="direct"), "budget_s"),
        (dict(method="direct", excursions=10), "unknown options"),
        (dict(rare_method="mcmc"), "rare_method"),
    ]
    for kw, name in bad:
        kw = {"sigma": 0.02, **kw}
        t0 = time.perf_counter()
        with pytest.raises(ValueError, match=name):
            mfpt("B", **kw)
        assert time.perf_counter() - t0 < 1.0, kw  # refused up front, not after a pilot


def test_python_policy_output_shape_and_env_overrides_are_checked() -> None:
    """A callable returning (action_dim, n) for n observations is refused, not reshaped;
    env_kwargs cannot override what the estimator sets (the texture the result reports)."""
    import numpy as np

    with pytest.raises(ValueError, match=r"expected \(2, 2\)|shape"):
        mfpt(lambda o: np.zeros((2, len(o) + 1)), 0.03, episodes=2, num_envs=2)
    with pytest.raises(ValueError, match=r"\(4, 2\)"):
        mfpt(lambda o: np.zeros((2, len(o))), 0.03, episodes=4, num_envs=4)
    for key in ("terrain_sigma", "max_walking_steps", "max_episode_steps"):
        with pytest.raises(ValueError, match=key):
            mfpt(lambda o: np.zeros((len(o), 2)), 0.03, episodes=2, env_kwargs={key: 1})


def test_auto_keeps_a_neck_law_off_the_pd_kernel_within_its_budget() -> None:
    """``auto`` never sends a controller other than the built-in walkers to the rare-event
    estimators (their kernel is the paper PD's): at sigma 0.005, where nothing falls, a tuned
    neck law gets a budgeted direct run, a lower bound, instead of an unbounded rare-event one."""
    import time

    from headstab_gym.policies import TunedPD

    t0 = time.perf_counter()
    r = mfpt(TunedPD(), 0.005, "auto", max_wall_s=2.0)
    assert r.method == "direct" and r.falls == 0 and r.censored == r.episodes >= 16
    assert r.ci95[0] > 0 and r.estimate == float("inf")
    assert any("kernel" in n for n in r.notes)
    assert time.perf_counter() - t0 < 30  # the pilot plus about the budget, not hours


def test_results_cross_the_boundary_typed() -> None:
    """The core hands back a typed result (no JSON text to parse), with every number as the
    estimator computed it: ``inf`` stays ``inf``, counts are ints."""
    from headstab_gym import FALL_REASONS, _core

    steps = np.array([12, 7, 30], dtype=np.uint64)
    r = _core.summarize_direct(steps, ["toppled", None, None], 3, 0.02)
    assert isinstance(r, _core.MfptResult) and not isinstance(r, str)
    assert (r.method, r.episodes, r.falls, r.censored, r.total_steps) == ("direct", 3, 1, 2, 49)
    assert (r.seed, r.sigma) == (3, 0.02)
    assert r.estimate == 49.0  # the geometric MLE: exposure / falls
    assert isinstance(r.ci95, tuple) and r.ci95[0] < 49.0 < r.ci95[1]
    assert set(r.fall_reasons) == set(FALL_REASONS) and r.fall_reasons["toppled"] == 1
    assert all(type(v) is int for v in r.fall_reasons.values())
    assert all(type(v) is float for v in r.diagnostics.values())
    assert r.diagnostics["max_steps_seen"] == 30.0
    none = _core.summarize_direct(steps, [None, None, None], 3, 0.02)
    assert math.isinf(none.estimate) and math.isinf(none.ci95[1])
    assert math.isinf(none.diagnostics["geometric_mle"])
    # the Python result is built from it field by field
    py = MfptResult._from_core(r, "B", wall=1.5)
    assert (py.target, py.wall_time_s, py.estimate, py.ci95) == ("B", 1.5, 49.0, r.ci95)
    assert py.fall_reasons == r.fall_reasons and py.notes == r.notes
    assert json.loads(json.dumps(py.to_dict()))["falls"] == 1
    k = _core.mfpt_kernel_method("A", 0.03, "renewal", 1, {"excursions": 50})
    assert isinstance(k, _core.MfptResult) and k.method == "renewal" and k.episodes == 50


def test_the_python_package_parses_no_core_json() -> None:
    """The estimators' results are never JSON text on the way to Python."""
    import inspect

    import headstab_gym.mfpt as m

    src = inspect.getsource(m)
    assert "json.loads" not in src and "import json" not in src


def test_rare_grows_its_sample_in_place_until_the_interval_is_met():
    """``"rare"`` without ``excursions``: importance sampling from 10,000 final excursions,
    doubled in place (the pilot run once, the proposal refitted on the falls so far) until the
    interval is reliable and within ``rel_ci``. On Model A at sigma 0.03 one run gives a
    relative half-width near 0.020, so asking for 0.016 takes one doubling (half-width about
    0.020 / sqrt 2): 10,000 more final excursions, 1,000 more untilted ones for the mean return
    length ``n_l`` (whose error would otherwise bound the width) and no second cross-entropy
    pilot. An explicit ``excursions`` runs exactly that sample. (One replicate here; the
    default two are tested below.)"""
    grown = mfpt("A", 0.03, "rare", rel_ci=0.016, max_wall_s=600.0, seed=1, grow_replicates=1)
    once = mfpt("A", 0.03, "rare", excursions=10_000, seed=1)
    assert once.relative_ci > 0.016 and grown.relative_ci <= 0.016 and grown.reliable
    assert grown.diagnostics["doublings"] == 1
    # the final sample doubled (10,000 more) and n_l's untilted one (1,000 more); no new pilot
    assert grown.episodes - once.episodes == 11_000
    assert 0.55 < grown.relative_ci / once.relative_ci < 0.9  # about 1 / sqrt 2
    assert grown.ci95[0] < once.ci95[1] and once.ci95[0] < grown.ci95[1]
    assert any("grown in place" in n and "reached" in n for n in grown.notes), grown.notes
    assert "doublings" not in once.diagnostics
    # a budget spent before the pilots start: the cross-entropy pilot stops after its untilted
    # first iteration (it gives n_l, and here already a mixture fit: most of its excursions
    # fall), so the state tilt is never fitted (its state coefficients stay 0) and the first
    # final sample, drawn whole under that mixture, must still agree with direct Monte Carlo;
    # no doubling, and the run says it missed its target
    short = mfpt("A", 0.03, "rare", rel_ci=0.001, max_wall_s=1e-6, seed=1, grow_replicates=1)
    d = short.diagnostics
    assert d["doublings"] == 0 and d["ce_iterations"] == 1 and d["pilots_cut"] == 1
    assert once.diagnostics["ce_iterations"] > 1 and d["final_excursions"] == 10_000
    assert d["state_near_largest_coefficient"] == 0.0
    assert once.diagnostics["state_near_largest_coefficient"] != 0.0
    direct = mfpt("A", 0.03, "direct", episodes=400, seed=1)
    assert short.ci95[0] < direct.ci95[1] and direct.ci95[0] < short.ci95[1], (short, direct)
    assert any("stopped at its share of max_wall_s" in n for n in short.notes), short.notes
    assert any("not reached" in n for n in short.notes), short.notes
    # one size cannot show reliable weights at two sizes: the run is flagged
    assert short.diagnostics["tail_reliable"] == 0 and not short.reliable
    assert grown.diagnostics["tail_reliable"] == 1
    with pytest.raises(ValueError, match="max_wall_s"):
        mfpt("A", 0.03, "rare", excursions=100, grow_max_wall_s=-1.0, grow_rel_ci=0.1)


def test_rare_grows_two_independent_replicates_that_must_agree():
    """By default a grown importance-sampling run is two replicates fitted apart (replicate 0
    on the run's seed, replicate 1 on a derived one), doubling together; ``p_f`` pools them and
    the run stops only when Cochran's heterogeneity of their ``ln p_f`` is below its 95 %
    critical value (3.84). Replicate 0 is the one-replicate run of the same seed and size; the
    pooled interval is narrower than it and overlaps it; zero replicates are refused."""
    two = mfpt("A", 0.03, "rare", rel_ci=0.05, seed=2)
    d = two.diagnostics
    # one doubling: the weight diagnostics must be reliable at two successive sizes
    assert d["replicates"] == 2 and d["doublings"] == 1 and two.reliable
    assert d["final_excursions"] == 2 * 20_000
    assert d["replicates_agree"] == 1 and d["replicate_q"] <= d["replicate_q_critical"]
    assert d["tail_reliable"] == 1
    assert abs(d["replicate_q_critical"] - 1.959964**2) < 1e-4
    one = mfpt("A", 0.03, "rare", rel_ci=0.05, seed=2, grow_replicates=1)
    assert one.diagnostics["doublings"] == 1 and one.diagnostics["final_excursions"] == 20_000
    assert d["replicate0_p_f"] == one.diagnostics["p_f"]
    # the pool of two equal samples: the mean of their p_f, with about 1/sqrt 2 the error
    assert abs(d["p_f"] - 0.5 * (d["replicate0_p_f"] + d["replicate1_p_f"])) < 1e-12 * d["p_f"]
    assert 0.55 < two.relative_ci / one.relative_ci < 0.9
    assert two.ci95[0] < one.ci95[1] and one.ci95[0] < two.ci95[1]
    assert any("2 independent replicates" in n for n in two.notes), two.notes
    with pytest.raises(InvalidArgumentError, match="replicates"):
        mfpt("A", 0.03, "rare", rel_ci=0.05, grow_replicates=0)


def test_tail_bin_proposal_agrees_with_direct_monte_carlo() -> None:
    """Importance sampling under the log-tail histogram against a second method, direct Monte
    Carlo on Model A at sigma 0.01 (MFPT about 49): the two intervals overlap; the proposal is
    defensive (nominal share >= 0.9) and reports its weight diagnostics; an unknown proposal
    is named in the error."""
    tb = mfpt("A", 0.01, "rare", proposal="tail_bins", excursions=10_000, seed=3)
    direct = mfpt("A", 0.01, "direct", episodes=3000, seed=3)
    assert tb.ci95[0] < direct.ci95[1] and direct.ci95[0] < tb.ci95[1], (tb, direct)
    d = tb.diagnostics
    assert d["bins_base"] >= 0.9 - 1e-12 and 0 < d["max_weight_share"] < 1
    assert "tail_bins" not in tb.method and any("log-tail" in n for n in tb.notes)
    with pytest.raises(InvalidArgumentError, match="proposal"):
        mfpt("A", 0.01, "rare", proposal="gaussian", excursions=100)


def test_state_tilt_proposal_agrees_with_direct_monte_carlo() -> None:
    """Importance sampling under the state tilt (kick means linear in the pre-impact state)
    against a second method, direct Monte Carlo on Model A at sigma 0.01 (MFPT about 49): the
    two intervals overlap; both regimes stay defensive (nominal share >= 0.9 near the cycle,
    >= 0.5 far from it)."""
    st = mfpt("A", 0.01, "rare", proposal="state_tilt", excursions=10_000, seed=3)
    direct = mfpt("A", 0.01, "direct", episodes=3000, seed=3)
    assert st.ci95[0] < direct.ci95[1] and direct.ci95[0] < st.ci95[1], (st, direct)
    d = st.diagnostics
    assert d["state_near_base"] >= 0.9 - 1e-12 and d["state_far_base"] >= 0.5 - 1e-12
    assert any("state tilt" in n for n in st.notes)


def test_path_template_agrees_with_direct_monte_carlo_and_names_a_bad_value() -> None:
    """Importance sampling with a fall-path template over the state tilt (a hidden Markov
    proposal of the draws around the kick, its likelihood ratios from the forward filter)
    against a second method, direct Monte Carlo on Model A at sigma 0.01 (MFPT about 49): the
    two intervals overlap; the fitted template is reported (its kick the largest entry, a start
    probability within its bounds); a run whose pilot is too short to see ten falls with a kick
    draws without one and says so (``template_replicates`` 0, and a note), and grown in place
    gets one at the refit before a doubling; a value that is not a bool, and a proposal it does
    not go over, are refused by name."""
    pt = mfpt("A", 0.01, "rare", excursions=10_000, seed=3, path_template=True)
    direct = mfpt("A", 0.01, "direct", episodes=3000, seed=3)
    assert pt.ci95[0] < direct.ci95[1] and direct.ci95[0] < pt.ci95[1], (pt, direct)
    d = pt.diagnostics
    entries = {k: v for k, v in d.items() if k.startswith("template_entry") and "mean" in k}
    assert len(entries) == 6 and max(entries, key=entries.get) == "template_entry+0_mean"
    assert 0.005 - 1e-12 <= d["template_start"] <= 0.1 + 1e-12
    assert any("fall-path template" in n for n in pt.notes), pt.notes
    assert d["template_replicates"] == 1
    assert not any("drew without" in n for n in pt.notes), pt.notes
    # Model B at sigma 0.0075: a 20-excursion pilot sees too few falls with a kick
    short_pilot: dict[str, Any] = {
        "seed": 1,
        "path_template": True,
        "pilot": 20,
        "entrance_states": 100,
        "excursions": 200,
    }
    short = mfpt("B", 0.0075, "rare", **short_pilot)
    assert short.diagnostics["template_replicates"] == 0
    assert "template_start" not in short.diagnostics
    assert any("1 of 1 replicate(s) drew without a fall-path" in n for n in short.notes), (
        short.notes
    )
    # grown in place, the same short pilot: one of two replicates saw too few kick falls; the
    # refit before the one doubling fits it on the final sample's falls
    grown = {
        dbl: mfpt(
            "B",
            0.0075,
            "rare",
            **short_pilot,
            grow_rel_ci=0.01,
            grow_max_wall_s=1e9,
            grow_max_doublings=dbl,
        )
        for dbl in (0, 1)
    }
    assert grown[0].diagnostics["replicates"] == 2
    assert grown[0].diagnostics["template_replicates"] == 1
    assert any("1 of 2 replicate(s) drew without" in n for n in grown[0].notes), grown[0].notes
    assert grown[1].diagnostics["doublings"] == 1
    assert grown[1].diagnostics["template_replicates"] == 2
    assert "template_start" in grown[1].diagnostics
    assert not any("drew without" in n for n in grown[1].notes), grown[1].notes
    plain = mfpt("A", 0.01, "rare", excursions=200, pilot=200, entrance_states=100, seed=1)
    assert "template_start" not in plain.diagnostics
    assert "template_replicates" not in plain.diagnostics
    with pytest.raises(InvalidArgumentError, match="path_template"):
        mfpt("A", 0.01, "rare", excursions=100, path_template="yes")
    for other in ("tail_bins", "threshold"):
        with pytest.raises(InvalidArgumentError, match="path_template"):
            mfpt("A", 0.01, "rare", excursions=100, path_template=True, proposal=other)


def test_sigma_ladder_agrees_with_direct_monte_carlo_and_names_bad_rungs() -> None:
    """The state tilt fitted down a sigma ladder (rungs 0.0125 and 0.0112 rad for Model A at
    0.01) against a second method, direct Monte Carlo: the intervals overlap, the rungs are
    reported; a top not above sigma, a ratio not above 1 and a ladder under another proposal
    are refused by name."""
    lad = mfpt("A", 0.01, "rare", excursions=10_000, seed=3, ladder_top=0.0125, ladder_ratio=1.12)
    direct = mfpt("A", 0.01, "direct", episodes=3000, seed=3)
    assert lad.ci95[0] < direct.ci95[1] and direct.ci95[0] < lad.ci95[1], (lad, direct)
    assert lad.diagnostics["ladder_rungs"] == 2
    assert any("sigma ladder (rungs 0.0125, 0.0112 rad" in n for n in lad.notes), lad.notes
    with pytest.raises(InvalidArgumentError, match="ladder_top"):
        mfpt("A", 0.01, "rare", excursions=100, ladder_top=0.01)
    with pytest.raises(InvalidArgumentError, match="ladder_ratio"):
        mfpt("A", 0.01, "rare", excursions=100, ladder_top=0.02, ladder_ratio=1.0)
    with pytest.raises(InvalidArgumentError, match="ladder_top"):
        mfpt("A", 0.01, "rare", excursions=100, ladder_ratio=1.5)
    with pytest.raises(InvalidArgumentError, match="state_tilt"):
        mfpt("A", 0.01, "rare", excursions=100, ladder_top=0.02, proposal="mixture")


def test_model_b_below_its_ladder_top_is_fitted_down_the_ladder_by_default() -> None:
    """``WALKER_LADDER_TOP``: Model B's importance sampling below 0.0125 rad fits its state tilt
    down a ladder from there unless told otherwise (the core reports the rungs it ran); at the
    top itself, for Model A, under another proposal or with ``ladder_top=None`` there is none."""
    from headstab_gym.mfpt import WALKER_LADDER_TOP, walker_ladder_top

    top = WALKER_LADDER_TOP["B"]
    assert walker_ladder_top("b", 0.9 * top) == top
    assert walker_ladder_top("B", top) is None and walker_ladder_top("A", 0.005) is None
    assert walker_ladder_top("B", 0.9 * top, "mixture") is None
    small = {"excursions": 200, "pilot": 400, "entrance_states": 200, "seed": 1}
    lad = mfpt("B", 0.011, "rare", **small)
    assert lad.diagnostics["ladder_rungs"] == 1
    assert any(f"sigma ladder (rungs {top:g} rad" in n for n in lad.notes), lad.notes
    plain = mfpt("B", 0.011, "rare", ladder_top=None, **small)
    assert plain.diagnostics["ladder_rungs"] == 0
    assert not any("sigma ladder" in n for n in plain.notes)


def test_recorded_fall_paths_add_up_to_their_weights_and_change_no_result() -> None:
    """``record_falls``: the heaviest falls of the final sample, heaviest first; each one's
    per-draw log likelihood ratios sum to its ``ln W``, its share times the final sample's size
    and ``p_f`` (the mean of ``W F``) gives ``W`` back, its first slope is drawn at an entrance
    state (inside the kernel), and the estimate is the one of the same run unrecorded."""
    kw = {"excursions": 3000, "pilot": 500, "entrance_states": 300, "seed": 2}
    rec = mfpt("A", 0.01, "rare", record_falls=6, **kw)
    plain = mfpt("A", 0.01, "rare", **kw)
    assert (rec.estimate, rec.ci95, rec.falls) == (plain.estimate, plain.ci95, plain.falls)
    assert plain.fall_paths == [] and "fall_paths" not in plain.to_dict()
    paths = rec.fall_paths
    assert len(paths) == 6
    lw = [p["log_weight"] for p in paths]
    assert lw == sorted(lw, reverse=True)
    n, p_f = rec.diagnostics["final_excursions"], rec.diagnostics["p_f"]
    for p in paths:
        assert math.isclose(sum(p["log_ratios"]), p["log_weight"], rel_tol=1e-9, abs_tol=1e-9)
        assert math.isclose(p["weight_share"] * n * p_f, math.exp(p["log_weight"]), rel_tol=1e-9)
        assert len(p["draws"]) == len(p["log_ratios"]) == len(p["kernel_distance"])
        assert p["kernel_distance"][0] < 1.0
        assert p["reason"] in FALL_REASONS
    assert json.loads(json.dumps(rec.to_dict()))["fall_paths"] == paths
    for bad in (-1, 10**6, 1.5):
        with pytest.raises(InvalidArgumentError, match="record_falls"):
            mfpt("A", 0.01, "rare", record_falls=bad, **kw)


def test_unreliable_because_names_each_failed_rule_and_reliable_follows_it() -> None:
    from headstab_gym.mfpt import MAX_PARETO_K, MIN_ESS, RELIABILITY_RULES, unreliable_because

    clean = {"ess_falls": 2 * MIN_ESS, "pareto_k": 0.5 * MAX_PARETO_K}
    assert unreliable_because(clean) == []
    # each rule tripped alone, by a hand-made diagnostic, in the order of RELIABILITY_RULES
    trips = [
        {"replicates_agree": 0.0},
        {"tail_reliable": 0.0},
        {"runs_reliable": 0.0},
        {"ess_falls": MIN_ESS - 1},
        {"pareto_k": MAX_PARETO_K},
        {"runs_extinct": 1.0},
    ]
    for name, trip in zip(RELIABILITY_RULES, trips, strict=True):
        d = {**clean, **trip}
        assert unreliable_because(d) == [name]
        res = MfptResult("B", "rare_is", 1.0, (0.5, 2.0), 1, 1, 0, 1, 0.0, 0, 0.01, diagnostics=d)
        assert not res.reliable
    assert unreliable_because({"pareto_k": math.nan}) == [f"pareto_k >= {MAX_PARETO_K:g}"]
    assert MfptResult("B", "direct", 1.0, (0.5, 2.0), 1, 1, 0, 1, 0.0, 0, 0.01).reliable
