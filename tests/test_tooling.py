import os
import subprocess
import sys
import sysconfig
from pathlib import Path

import numpy as np
import pytest

from headstab_gym import SECTION_NAMES
from headstab_gym.cli import main

ROOT = Path(__file__).resolve().parents[1]


def test_stubs_match_the_binary():
    env = {**os.environ, "MYPYPATH": str(ROOT)}
    out = subprocess.run(
        [sys.executable, "-m", "mypy.stubtest", "headstab_gym._core", "--ignore-missing-stub"],
        capture_output=True,
        text=True,
        cwd=ROOT,
        env=env,
    )
    assert out.returncode == 0, out.stdout + out.stderr


def test_cli_limit_cycle(capsys):
    assert main(["limit-cycle", "--model", "A"]) == 0
    out = capsys.readouterr().out
    for name in SECTION_NAMES:
        assert name in out
    assert "Floquet" in out and "paper" in out


def test_cli_simulate_csv_and_video(tmp_path, capsys):
    csv = tmp_path / "steps.csv"
    gif = tmp_path / "walk.gif"
    rc = main(
        [
            "simulate",
            "--model",
            "B",
            "--sigma",
            "0.02",
            "--steps",
            "4",
            "--seed",
            "0",
            "--csv",
            str(csv),
            "--video",
            str(gif),
            "--fps",
            "10",
        ]
    )
    assert rc == 0
    out = capsys.readouterr().out
    assert "walked all 4 steps" in out or "fell after" in out
    rows = np.genfromtxt(csv, delimiter=",", names=True)
    assert len(rows) == 4 and "theta" in rows.dtype.names
    assert gif.stat().st_size > 1000


def test_console_script_installed():
    """The installed ``headstab`` entry point itself runs: the console script that the package's
    metadata declares, in this interpreter's scripts directory. Skipped only when the package is
    not installed here (e.g. imported from a source tree), never replaced by ``python -m``."""
    from importlib import metadata

    try:
        eps = metadata.distribution("headstab-gym").entry_points
    except metadata.PackageNotFoundError:
        pytest.skip("headstab-gym is not installed in this interpreter (no console script)")
    (ep,) = [e for e in eps if e.group == "console_scripts" and e.name == "headstab"]
    assert ep.value == "headstab_gym.cli:main"
    name = "headstab.exe" if os.name == "nt" else "headstab"
    script = Path(sysconfig.get_path("scripts")) / name
    if not script.exists():
        pytest.skip(f"headstab-gym is installed but its console script is missing: {script}")
    out = subprocess.run([str(script), "--help"], capture_output=True, text=True, timeout=60)
    assert out.returncode == 0, out.stderr
    assert "limit-cycle" in out.stdout
    import headstab_gym

    out = subprocess.run([str(script), "--version"], capture_output=True, text=True, timeout=60)
    assert out.returncode == 0 and out.stdout.split() == ["headstab", headstab_gym.__version__]


@pytest.mark.parametrize("model", ["A", "B"])
def test_cli_limit_cycle_explains_the_sign_of_theta_dot(model, capsys):
    from headstab_gym import Walker, paper_limit_cycle_table
    from headstab_gym.cli import theta_dot_note

    assert main(["limit-cycle", "--model", model]) == 0
    out = capsys.readouterr().out
    k = SECTION_NAMES.index("theta_dot")
    ours = Walker(model).limit_cycle().xi[k]
    paper = paper_limit_cycle_table(model)[k]
    assert ours * paper < 0  # the disagreement the note explains
    notes = [line for line in out.splitlines() if line.startswith("note: theta_dot")]
    assert len(notes) == 1
    assert f"{ours:+.3g}" in notes[0] and f"{paper:+.3g}" in notes[0]
    assert "forward" in notes[0] and "opposite" in notes[0]
    # no note when the signs agree
    xi = list(Walker(model).limit_cycle().xi)
    assert theta_dot_note(xi, xi) is None


def test_a_closed_stdout_pipe_is_not_an_error():
    """`headstab limit-cycle | head -1`: the reader goes away; no error, no traceback."""
    proc = subprocess.Popen(
        [sys.executable, "-m", "headstab_gym", "limit-cycle", "--model", "A"],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        cwd=ROOT,
    )
    assert proc.stdout is not None and proc.stderr is not None
    proc.stdout.close()  # before the command writes anything
    err = proc.stderr.read().decode()
    assert proc.wait(timeout=60) == 0, err
    assert "Broken pipe" not in err and "Traceback" not in err and "Exception" not in err
