"""Ctrl-C (SIGINT) inside long native calls: the core polls the cancel flag every 64
integration steps, so a walk of a million steps or a limit cycle at a tiny time step stops
within a second, and the command line exits with 130 and no traceback."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]


#: A shell that starts a job in the background without job control makes it ignore SIGINT, and
#: its children inherit that; Python then installs no KeyboardInterrupt handler. The child
#: restores the interactive default, so the test sees what a user at a terminal sees.
_INTERACTIVE_SIGINT = "import signal\nsignal.signal(signal.SIGINT, signal.default_int_handler)\n"


def _start(code: str) -> subprocess.Popen[str]:
    env = {**os.environ, "PYTHONUNBUFFERED": "1"}
    return subprocess.Popen(
        [sys.executable, "-c", _INTERACTIVE_SIGINT + code],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        env=env,
        cwd=ROOT,
    )


def _interrupt(proc: subprocess.Popen[str], ready: str) -> tuple[int, str, float]:
    """Wait for the line ``ready`` on stdout, let the long call start, send SIGINT; the exit
    code, stderr and the seconds from the signal to the exit."""
    assert proc.stdout is not None
    line = proc.stdout.readline()
    assert line.strip() == ready, (line, proc.stderr.read() if proc.stderr else "")
    time.sleep(1.0)  # inside the native call by now
    assert proc.poll() is None, "finished before it could be interrupted"
    t0 = time.monotonic()
    proc.send_signal(signal.SIGINT)
    try:
        _, err = proc.communicate(timeout=20)
    except subprocess.TimeoutExpired:
        proc.kill()
        proc.communicate()
        pytest.fail("SIGINT did not stop the call within 20 s")
    return proc.returncode, err, time.monotonic() - t0


def _ctrl_c_stops(setup: str, call: str) -> None:
    """Run ``setup``, then the long ``call`` in a child; SIGINT must raise KeyboardInterrupt
    out of it (the child exits 130) within 3 s."""
    code = (
        f"{setup}\n"
        "print('ready', flush=True)\n"
        "try:\n"
        f"    {call}\n"
        "except KeyboardInterrupt:\n"
        "    print('stopped', flush=True)\n"
        "    raise SystemExit(130)\n"
    )
    rc, err, dt = _interrupt(_start(code), "ready")
    assert rc == 130, err
    assert dt < 3.0


def test_ctrl_c_stops_a_long_cli_simulate_with_exit_130() -> None:
    code = (
        "import sys\n"
        "from headstab_gym.cli import main\n"
        "print('ready', flush=True)\n"
        "sys.exit(main(['simulate', '--sigma', '0', '--steps', '1000000']))\n"
    )
    rc, err, dt = _interrupt(_start(code), "ready")
    assert rc == 130, err
    assert "interrupted" in err and "Traceback" not in err
    assert dt < 3.0


def test_ctrl_c_stops_a_limit_cycle_at_a_tiny_time_step() -> None:
    _ctrl_c_stops(
        "from headstab_gym import Walker, WalkerParams\n"
        "w = Walker('B', WalkerParams(dt=1e-7, integrator='rk4'))",
        "w.limit_cycle()",
    )


def test_ctrl_c_stops_the_flight_phase_mfpt() -> None:
    _ctrl_c_stops(
        "from headstab_gym import _core",
        "_core.flight_phase_mfpt('B', 0.03, episodes=10_000_000)",
    )
