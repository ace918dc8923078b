"""Progress bars (tqdm, with rate) on the long commands, and ``--quiet``."""

from __future__ import annotations

import time
from pathlib import Path

import pytest

from headstab_gym import Walker
from headstab_gym.cli import main

# each command with arguments that finish in well under a second
COMMANDS = {
    "simulate": ["simulate", "--model", "A", "--sigma", "0.02", "--steps", "30"],
    "mfpt": ["mfpt", "--model", "A", "--sigma", "0.04", "--method", "direct", "--episodes", "20"],
    "mfpt-curve": [
        "mfpt-curve",
        "--sigmas",
        "0.04,0.05",
        "--models",
        "A",
        "--method",
        "direct",
        "--rel-ci",
        "0.5",
    ],
}
BAR_TEXT = {"simulate": "simulate", "mfpt": "MFPT A", "mfpt-curve": "mfpt-curve"}


def _argv(cmd: str, tmp_path: Path) -> list[str]:
    argv = list(COMMANDS[cmd])
    if cmd == "mfpt-curve":
        argv += ["--out", str(tmp_path / "curve")]
    return argv


@pytest.mark.parametrize("cmd", sorted(COMMANDS))
def test_long_commands_show_a_progress_bar(cmd, tmp_path, capsys) -> None:
    assert main(_argv(cmd, tmp_path)) == 0
    err = capsys.readouterr().err
    assert BAR_TEXT[cmd] in err
    assert "it/s" in err or "/s]" in err  # tqdm's rate


@pytest.mark.parametrize("cmd", sorted(COMMANDS))
def test_quiet_prints_no_bar(cmd, tmp_path, capsys) -> None:
    assert main([*_argv(cmd, tmp_path), "--quiet"]) == 0
    out = capsys.readouterr()
    assert out.err == ""
    assert out.out  # the results are still printed


def test_simulate_bar_counts_the_steps_walked(capsys) -> None:
    assert main(["simulate", "--model", "B", "--sigma", "0", "--steps", "12"]) == 0
    assert "12/12" in capsys.readouterr().err


def test_simulate_progress_callback_reports_steps_and_can_stop_the_walk() -> None:
    w = Walker("B")
    seen: list[int] = []
    r = w.simulate(200, sigma=0.0, progress=seen.append)
    assert r["steps"] == 200
    assert seen == sorted(seen) and all(0 <= n <= 200 for n in seen)
    # the same walk without a callback: the callback changes nothing
    plain = w.simulate(200, sigma=0.0)
    assert (plain["xi"] == r["xi"]).all() and (plain["time"] == r["time"]).all()

    class Stop(Exception):
        pass

    def stop(n: int) -> None:
        raise Stop(n)

    # 10**6 flat-ground steps would take minutes; the exception stops the walk at once
    t0 = time.perf_counter()
    with pytest.raises(Stop):
        w.simulate(1_000_000, sigma=0.0, progress=stop)
    assert time.perf_counter() - t0 < 5.0
    with pytest.raises(ValueError, match="progress"):
        w.simulate(3, progress=42)


def test_kernel_methods_report_finished_excursions(capsys) -> None:
    from headstab_gym import _core
    from headstab_gym.mfpt import mfpt

    seen: list[int] = []
    a = _core.mfpt_kernel_method("A", 0.03, "renewal", 1, {"excursions": 300}, None, seen.append)
    b = _core.mfpt_kernel_method("A", 0.03, "renewal", 1, {"excursions": 300}, None)
    # the callback changes no result
    assert (a.estimate, a.ci95, a.total_steps) == (b.estimate, b.ci95, b.total_steps)
    assert seen == sorted(seen) and all(0 < n <= 300 for n in seen)
    r = mfpt("A", 0.03, "renewal", excursions=300, seed=1, progress=True)
    err = capsys.readouterr().err
    assert "(renewal)" in err and "/300 [" in err and "exc/s" in err  # total and rate
    assert r.episodes == 300
    mfpt("A", 0.03, "renewal", excursions=300, seed=1)
    assert capsys.readouterr().err == ""
