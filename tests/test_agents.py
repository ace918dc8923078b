"""The agents/ scripts: train a tiny PPO on the native vector env, export it, compare MFPTs."""

from __future__ import annotations

import importlib.util
import json
from pathlib import Path

import pytest

pytest.importorskip("stable_baselines3")
pytest.importorskip("yaml")

AGENTS = Path(__file__).resolve().parents[1] / "agents"


def _load(name: str):
    spec = importlib.util.spec_from_file_location(name, AGENTS / f"{name}.py")
    mod = importlib.util.module_from_spec(spec)
    assert spec.loader is not None
    spec.loader.exec_module(mod)
    return mod


def test_train_export_and_compare(tmp_path) -> None:
    run = tmp_path / "run"
    assert _load("train").main(["--timesteps", "512", "--num-envs", "4", "--out", str(run)]) == 0
    policy = json.loads((run / "policy.json").read_text())
    assert policy["format"] == "headstab-policy-v2"
    assert policy["control"]["mode"] == "residual"
    assert policy["mlp"]["obs_norm"] is not None
    out = tmp_path / "cmp"
    args = [
        "--policies",
        str(run / "policy.json"),
        "--baselines",
        "B",
        "--sigmas",
        "0.05",
        "--method",
        "direct",
        "--rel-ci",
        "0.5",
        "--out",
        str(out),
    ]
    assert _load("compare").main(args) == 0
    rows = json.loads((out / "compare.json").read_text())
    assert [r["target"] for r in rows] == ["B", "policy"]
    assert all(r["falls"] > 0 for r in rows)
