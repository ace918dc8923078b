"""Paper reproduction: resumable sweeps (kill, Ctrl-C, Ray = local), the cart model's physics
through the bindings, one recorded limit cycle's energy, and the ``headstab reproduce`` smoke run.
"""

from __future__ import annotations

import json
import math
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from headstab_gym import _core, sweeps
from headstab_gym._core import InvalidArgumentError, WalkerParams
from headstab_gym.cli import main

SPEC = sweeps.SweepSpec(n=60, seed=5, viability_steps=12, robustness=True, max_steps=60)

_CHILD = """
import sys
from headstab_gym import sweeps
spec = sweeps.SweepSpec(**{spec})
sweeps.run(sys.argv[1], spec, chunk=2, progress=False)
"""


def _child(path: Path) -> subprocess.Popen[bytes]:
    code = _CHILD.format(spec=repr(SPEC.__dict__))
    env = dict(os.environ, RAYON_NUM_THREADS="1")
    return subprocess.Popen([sys.executable, "-c", code, str(path)], env=env)


def _wait_for_parts(path: Path, proc: subprocess.Popen[bytes], k: int) -> None:
    deadline = time.monotonic() + 120
    while len(list(path.glob("part-*.parquet"))) < k:
        assert proc.poll() is None, "the sweep finished before it could be interrupted"
        assert time.monotonic() < deadline
        time.sleep(0.02)


def test_sweep_killed_and_resumed_equals_an_uninterrupted_run(tmp_path: Path) -> None:
    whole, st = sweeps.run(tmp_path / "whole", SPEC, chunk=5, progress=False)
    assert whole.num_rows == SPEC.n and st.computed == SPEC.n
    cut = tmp_path / "cut"
    proc = _child(cut)
    _wait_for_parts(cut, proc, 2)
    proc.kill()
    proc.wait()
    kept = sweeps.load(cut).num_rows
    assert 0 < kept < SPEC.n
    resumed, st = sweeps.run(cut, SPEC, chunk=3, resume=True, progress=False)
    # nothing finished was lost, nothing finished was recomputed
    assert st.found == kept and st.found + st.computed == SPEC.n
    assert sweeps.identical(whole, resumed)


def test_ctrl_c_writes_the_chunk_in_flight_and_stops(tmp_path: Path) -> None:
    path = tmp_path / "sigint"
    proc = _child(path)
    _wait_for_parts(path, proc, 1)
    proc.send_signal(signal.SIGINT)
    assert proc.wait(timeout=120) != 0
    assert not list(path.glob(".part-*"))  # no half-written file left behind
    done = sweeps.load(path).num_rows
    if done < SPEC.n:
        _, st = sweeps.run(path, SPEC, resume=True, progress=False)
        assert st.found == done


def test_a_sweep_directory_is_not_reused_by_accident(tmp_path: Path) -> None:
    sweeps.run(tmp_path, SPEC, progress=False)
    with pytest.raises(ValueError, match="resume"):
        sweeps.run(tmp_path, SPEC, progress=False)
    other = sweeps.SweepSpec(**{**SPEC.__dict__, "seed": 6})
    with pytest.raises(ValueError, match="seed"):
        sweeps.run(tmp_path, other, resume=True, progress=False)


def test_ray_backend_equals_local_bit_for_bit(tmp_path: Path) -> None:
    pytest.importorskip("ray")
    local, _ = sweeps.run(tmp_path / "local", SPEC, progress=False)
    ray_t, st = sweeps.run(
        tmp_path / "ray", SPEC, backend="ray", workers=2, chunk=4, progress=False
    )
    assert st.workers == 2 and st.computed == SPEC.n
    assert sweeps.identical(local, ray_t)


def test_sweep_samples_depend_only_on_seed_and_index() -> None:
    a = _core.sweep_evaluate(0, 6, SPEC.options())
    b = _core.sweep_evaluate(0, 0, SPEC.options(), indices=[5, 3, 4])
    for name in a:
        x, y = np.asarray(a[name])[[5, 3, 4]], np.asarray(b[name])
        assert x.tobytes() == y.tobytes(), name
    lo = {n: (x, y) for n, x, y in _core.sweep_gain_ranges()}
    for name, (x, y) in lo.items():
        assert np.all((a[name] >= x) & (a[name] < y))


def test_bad_sweep_options_are_named() -> None:
    with pytest.raises(InvalidArgumentError, match="bogus"):
        _core.sweep_evaluate(0, 1, {"bogus": 1})
    with pytest.raises(InvalidArgumentError, match="episodes"):
        _core.sweep_evaluate(0, 1, {"episodes": 0})
    with pytest.raises(ValueError, match="backend"):
        sweeps.run("/nonexistent", SPEC, backend="dask")


def test_cart_model_physics_through_the_bindings() -> None:
    # a slow cart acceleration drags the whole 50 kg upper body: |f_t / p''| -> 50 kg
    for m in "AB":
        b = _core.cart_bode(m, [1e-3])
        assert abs(b["force_mag"][0] - 50.0) < 0.01
        # the corrected appendix is the nonlinear model's linearisation
        fd = _core.cart_linear_model(m, "nonlinear")
        app = _core.cart_linear_model(m, "appendix")
        assert np.allclose(fd["A"], app["A"], atol=1e-4, rtol=1e-6)
        r = _core.cart_impulse_response(m, duration=3.0, method="nonlinear")
        assert abs(r["work_total"] + r["work_torques"] - r["energy_change"]) < 1e-4
    # a head-PD crossover exists and sits where the two head gains meet
    w = _core.cart_head_pd_crossover()
    assert w is not None
    ga = _core.cart_bode("A", [w])["head_mag"][0]
    gb = _core.cart_bode("B", [w])["head_mag"][0]
    assert math.isclose(ga, gb, rel_tol=1e-6)
    with pytest.raises(InvalidArgumentError, match="method"):
        _core.cart_linear_model("A", "guess")


def test_recorded_limit_cycle_closes_and_its_power_integrates_to_its_energy() -> None:
    for m in "AB":
        errors = []
        for dt in (1e-3, 5e-4):
            rec = _core.limit_cycle_record(m, params=WalkerParams(dt=dt, integrator="rk4"))
            assert np.max(np.abs(rec["xi_end"] - rec["xi_start"])) < 1e-9
            tr = rec["trajectory"]
            integral = np.sum(0.5 * (tr["power"][1:] + tr["power"][:-1]) * np.diff(tr["t"]))
            change = tr["energy"][-1] - tr["energy"][0]
            errors.append(integral - change)
            # what the impacts add and remove is what single support dissipates
            impacts = rec["kinetic_post"] - rec["kinetic_pre"]
            assert abs(impacts + change) < 1e-6
        # the power q'.Q integrates to the energy change up to the trapezoid's O(dt^2) error
        assert 3.5 < errors[0] / errors[1] < 4.6, errors
        assert abs(errors[1]) < 1e-3 * abs(change)


def test_reproduce_smoke_writes_every_artifact(
    tmp_path: Path, capsys: pytest.CaptureFixture
) -> None:
    out = tmp_path / "rep"
    assert main(["reproduce", "--smoke", "--out", str(out), "--quiet"]) == 0
    rows = json.loads((out / "results.json").read_text())
    keys = {"id", "paper", "ours", "ci95", "unit", "verdict", "explanation"}
    assert all(set(r) == keys for r in rows)
    assert all(r["verdict"] in ("agree", "differ", None) for r in rows)
    assert all(r["verdict"] is None or r["paper"] is not None for r in rows)
    ids = {r["id"] for r in rows}
    expected = {
        "limit_cycle.A.theta",
        "limit_cycle.B.beta_dot",
        "cart.impulse_energy.A",
        "cart.impulse_energy.B",
        "cart.head_pd_crossover",
        "viability.none",
        "viability.both",
        "viability.B_only",
        "viability.A_only",
        "viability.low.both",
        "viability.low.B_only",
        "viability.low.A_only",
        "robustness.low.A",
        "robustness.low.B",
        "robustness.low.B_better_share",
        "robustness.high.A",
        "robustness.high.B",
        "mfpt.A.0.03",
        "mfpt.B.0.03",
    }
    assert expected <= ids, expected - ids
    for name in (
        "REPORT.md",
        "mechanical_energy.png",
        "cart_bode.png",
        "cart_power.png",
        "mfpt_curve.png",
        "viability.png",
        "robustness_density.png",
        "sensitivity.csv",
    ):
        assert (out / name).stat().st_size > 0, name
    report = (out / "REPORT.md").read_text()
    assert "Paper vs headstab" in report and "Sensitivity" in report
    # both lift-off variants are measured, not skipped (MODEL.md section 5)
    sens = (out / "sensitivity.csv").read_text()
    assert "liftoff_fall," in sens and "flight_phase," in sens
    # a second run refuses the directory; with --resume it reuses every finished result
    assert main(["reproduce", "--smoke", "--out", str(out), "--quiet"]) == 2
    kept = {p: p.stat().st_mtime_ns for p in (out / "cache").iterdir()}
    kept |= {p: p.stat().st_mtime_ns for p in (out / "sweeps").rglob("part-*.parquet")}
    assert main(["reproduce", "--smoke", "--out", str(out), "--quiet", "--resume"]) == 0
    assert json.loads((out / "results.json").read_text()) == rows
    now = {p: p.stat().st_mtime_ns for p in (out / "cache").iterdir()}
    now |= {p: p.stat().st_mtime_ns for p in (out / "sweeps").rglob("part-*.parquet")}
    assert now == kept  # nothing recomputed, nothing added
