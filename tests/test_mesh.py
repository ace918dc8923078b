"""The mesh method (Byl and Tedrake): deterministic MFPT from a discretised step-to-step chain.

Reference values are direct Monte Carlo (RK4 1 ms, default parameters), never the mesh's own
output: Model B MFPT 34.5 [33.2, 35.9] at sigma 0.03, Model A 6.96 at sigma 0.03.
"""

from __future__ import annotations

import math

import pytest

from headstab_gym.mfpt import METHODS, mfpt

#: Direct Monte Carlo MFPTs of the project's validation runs.
DIRECT_B_003 = 34.5
DIRECT_A_003 = 6.96


def test_mesh_is_a_method() -> None:
    assert "mesh" in METHODS


def test_mesh_b_at_003_agrees_with_direct() -> None:
    # default mesh: the last 3 slopes, 15 nodes each (3375 nodes, ~25 s on one core)
    r = mfpt("B", 0.03, "mesh")
    assert r.method == "mesh" and r.target == "B"
    assert r.episodes == 0 and r.total_steps == 0  # nothing is sampled
    # measured 50.3: 46 % high, the error of forgetting slopes older than 3 steps (a 4-slope
    # memory gives 42.7); stated tolerance: within 60 % of direct
    assert abs(r.estimate / DIRECT_B_003 - 1.0) < 0.6, r.estimate
    d = r.diagnostics
    assert d["nodes"] == 15**3 and d["k"] == 3
    assert 0.0 < d["leak_rate"] < 1.0
    # the quasi-stationary MFPT and the MFPT from the cycle differ by the steps of forgetting
    assert abs(d["mfpt_quasi_stationary"] - r.estimate) < 5.0
    assert r.ci95[0] <= r.estimate <= r.ci95[1]
    # from the limit cycle, one step falls only for slopes beyond 0.2 rad (7 std)
    assert d["fall_prob_at_xi_l"] < 1e-9
    assert d["boundary_share"] < 1e-6


@pytest.mark.slow
def test_mesh_a_at_003_agrees_with_direct() -> None:
    # Model A has three slow modes (Floquet moduli 0.76, 0.75, 0.75): its default memory is 5
    # slopes (7 nodes each, 16807 nodes, ~30 s); measured 7.84, 13 % high
    r = mfpt("A", 0.03, "mesh")
    assert r.diagnostics["k"] == 5 and r.diagnostics["n"] == 7
    assert abs(r.estimate / DIRECT_A_003 - 1.0) < 0.2, r.estimate


@pytest.mark.slow
def test_mesh_b_at_003_direct_in_the_same_run() -> None:
    direct = mfpt("B", 0.03, "direct", episodes=2000, seed=3)
    mesh = mfpt("B", 0.03, "mesh", k=4, n=9)  # measured 42.7
    assert abs(mesh.estimate / direct.estimate - 1.0) < 0.35, (mesh.estimate, direct.ci95)


def test_mesh_is_deterministic_and_small_meshes_run() -> None:
    a = mfpt("A", 0.05, "mesh", k=2, n=7)
    b = mfpt("A", 0.05, "mesh", k=2, n=7)
    assert a.estimate == b.estimate and a.diagnostics["nodes"] == 49
    assert math.isfinite(a.estimate) and a.estimate > 1.0
    p = mfpt("A", 0.05, "mesh", coords="principal", k=1, n=9)
    assert p.diagnostics["history_coords"] == 0.0 and "captured_variance" in p.diagnostics


@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        (dict(k=0), "k"),
        (dict(k=7), "k"),
        (dict(n=10), "odd"),
        (dict(n=3), "n"),
        (dict(r=-1.0), "r"),
        (dict(stretch=20.0), "stretch"),
        (dict(quad=0), "quad"),
        (dict(coords="polar"), "coords"),
        (dict(k=True), "k"),
        (dict(nodes=5), "unknown mesh option"),
    ],
)
def test_bad_mesh_options_raise(kwargs, match) -> None:
    with pytest.raises(ValueError, match=match):
        mfpt("B", 0.03, "mesh", **kwargs)


def test_mesh_targets_and_sigma() -> None:
    with pytest.raises(ValueError, match="built-in walkers"):
        mfpt("zero", 0.03, "mesh")
    with pytest.raises(ValueError, match="built-in walkers"):
        mfpt({"kind": "pd"}, 0.03, "mesh")
    with pytest.raises(ValueError, match="built-in walkers"):
        mfpt(lambda obs: obs, 0.03, "mesh")
    with pytest.raises(ValueError, match="sigma"):
        mfpt("B", 0.0, "mesh")
