"""The command line's contract for bad input: ``headstab: error: ...`` naming the option, exit
code 2, no traceback, and nothing computed before the check."""

from __future__ import annotations

import subprocess
import sys

import pytest

import headstab_gym
from headstab_gym.cli import main


def _usage_error(argv: list[str], capsys: pytest.CaptureFixture) -> str:
    """The message after ``error:`` (the usage lines before it list every option, so a check on
    the whole of stderr would find any option's name there whatever went wrong)."""
    with pytest.raises(SystemExit) as e:
        main(argv)
    assert e.value.code == 2
    err = capsys.readouterr().err
    assert "error:" in err and "Traceback" not in err
    return err.split("error:", 1)[1]


@pytest.mark.parametrize(
    "argv, names",
    [
        (["simulate", "--steps", "-1"], "--steps"),
        (["simulate", "--steps", "100000000"], "--steps"),
        (["simulate", "--fps", "0", "--video", "x.gif"], "--fps"),
        (["simulate", "--sigma", "nan"], "--sigma"),
        (["simulate", "--sigma", "1e300"], "--sigma"),
        (["simulate", "--seed", "-1"], "--seed"),
        (["simulate", "--csv", "/no/such/dir/steps.csv"], "--csv"),
        (["mfpt", "--model", "B", "--sigma", "-0.1"], "--sigma"),
        (["mfpt", "--model", "B", "--sigma", "0.02", "--rel-ci", "2"], "--rel-ci"),
        (["mfpt", "--model", "B", "--sigma", "0.02", "--json", "/no/such/dir/r.json"], "--json"),
        (["compare", "--sigmas", "0.02", "--budget-s", "0"], "--budget-s"),
        (["compare", "--sigmas", "x"], "--sigmas"),
    ],
)
def test_bad_arguments_are_usage_errors_naming_the_option(argv, names, capsys, tmp_path):
    """The error message itself (not the usage lines) blames the option at fault."""
    err = _usage_error(argv, capsys)
    assert f"argument {names}" in err, err


def test_a_directory_as_model_is_a_usage_error(tmp_path, capsys):
    """``--model`` naming a directory (not A, B, zero or a policy file) fails before any work,
    and the message says that ``--model`` is at fault and why."""
    err = _usage_error(["mfpt", "--model", str(tmp_path), "--sigma", "0.02"], capsys)
    assert "argument --model" in err and "directory" in err, err


def test_version_is_the_package_version():
    out = subprocess.run(
        [sys.executable, "-m", "headstab_gym", "--version"], capture_output=True, text=True
    )
    assert out.returncode == 0 and out.stdout.split() == ["headstab", headstab_gym.__version__]


def test_help_shows_defaults():
    out = subprocess.run(
        [sys.executable, "-m", "headstab_gym", "simulate", "--help"], capture_output=True, text=True
    )
    assert out.returncode == 0 and "(default: 0.02)" in out.stdout
