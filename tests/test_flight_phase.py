"""The flight-phase MFPT variant (``flight_phase_mfpt``, MODEL.md section 5): its argument
checks, its flight statistics, and its agreement with the pinned walker where nothing lifts
off."""

from __future__ import annotations

import math

import pytest

from headstab_gym import _core
from headstab_gym.mfpt import MfptResult
from headstab_gym.reproduce.sensitivity import _variants

FLIGHT_KEYS = (
    "flight_liftoffs",
    "flight_ended_old_toe",
    "flight_ended_heel_strike",
    "flight_ended_fall",
    "flight_time_s",
    "flight_time_mean_s",
    "flight_time_max_s",
    "flight_steps",
)


@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        ({"model": "C"}, "model"),
        ({"sigma": -0.01}, "sigma"),
        ({"sigma": math.nan}, "sigma"),
        ({"method": "renewal"}, "method"),
        ({"episodes": 0}, "episodes"),
        ({"max_steps": 0}, "max_steps"),
        ({"method": "is", "sigma": 0.0}, "sigma"),
    ],
)
def test_bad_arguments_are_value_errors(kwargs: dict[str, object], match: str) -> None:
    args: dict[str, object] = {"model": "A", "sigma": 0.02, "episodes": 4, **kwargs}
    with pytest.raises(ValueError, match=match):
        _core.flight_phase_mfpt(**args)  # type: ignore[arg-type]


def test_flight_statistics_add_up() -> None:
    r = _core.flight_phase_mfpt("B", 0.03, episodes=24, max_steps=2000, seed=1)
    d = r.diagnostics
    for k in FLIGHT_KEYS:
        assert k in d, k
    assert d["flight_liftoffs"] > 0  # Model B lifts off on rough terrain (MODEL.md section 5)
    ended = d["flight_ended_old_toe"] + d["flight_ended_heel_strike"] + d["flight_ended_fall"]
    assert ended == d["flight_liftoffs"]
    assert 0 < d["flight_time_mean_s"] <= d["flight_time_max_s"] <= d["flight_time_s"]
    assert r.falls + r.censored == r.episodes == 24
    assert any("flight phase" in n for n in r.notes)
    res = MfptResult._from_core(r, "B")
    assert res.estimate is not None and res.estimate > 0


def test_without_liftoff_it_is_the_pinned_walker() -> None:
    # on flat ground nothing lifts off: both variants and the contract walk the same capped
    # episodes (the lift-off-as-a-fall variant has nothing to count either)
    f = _core.flight_phase_mfpt("B", 0.0, episodes=4, max_steps=30)
    lf = _core.liftoff_fall_mfpt("B", 0.0, episodes=4, max_steps=30)
    assert f.diagnostics["flight_liftoffs"] == 0
    assert f.censored == lf.censored == 4
    assert f.total_steps == lf.total_steps == 120


def test_the_sensitivity_table_runs_the_variant() -> None:
    names = {name: how for name, _, how in _variants()}
    assert names["flight_phase"] == {"variant": "flight_phase"}
    assert "skip" not in names["flight_phase"]
