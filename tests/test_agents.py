"""The agents/ tooling: train on the native vector env, export, reload, score; the leaderboard."""

from __future__ import annotations

import importlib.util
import json
import math
from pathlib import Path

import numpy as np
import pytest

pytest.importorskip("stable_baselines3")
pytest.importorskip("yaml")

from headstab_gym import streams  # noqa: E402
from headstab_gym.export import NativePolicy  # noqa: E402
from headstab_gym.mfpt import mfpt  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
AGENTS = ROOT / "agents"


def _load(name: str):
    spec = importlib.util.spec_from_file_location(name, AGENTS / f"{name}.py")
    mod = importlib.util.module_from_spec(spec)
    assert spec.loader is not None
    spec.loader.exec_module(mod)
    return mod


@pytest.mark.parametrize(
    "algo, env_kwargs",
    [
        ("ppo", ["act_at=heel_strike", "gain_scales=True", "observe_next_slope=True"]),
        ("sac", ["observe_previous_action=True"]),
    ],
)
def test_train_save_reload_export_and_score(tmp_path, algo, env_kwargs) -> None:
    """A few thousand steps on the vector env; the exported native policy acts as SB3's
    deterministic policy (two implementations, f32 vs torch), reloads, and walks."""
    run = tmp_path / "run"
    args = [
        "--algo", algo, "--timesteps", "3000", "--num-envs", "4", "--out", str(run),
        "--eval-freq", "1500", "--eval-episodes", "16", "--save-freq", "1000", "--quiet",
        "--env-kwargs", *env_kwargs,
    ]  # fmt: skip
    if algo == "sac":
        args += ["--hyperparams", "learning_starts=200", "batch_size=64"]
    assert _load("train").main(args) == 0
    rec = json.loads((run / "train.json").read_text())
    lo, hi = rec["training_terrain_keys"]
    assert streams.is_training_key(lo) and streams.is_training_key(hi)
    assert rec["selection_seed"] == streams.SELECTION_SEED
    assert len(rec["evaluations"]) >= 2 and rec["package_version"]
    for name in ("policy.json", "final_policy.json", "model.zip", "vecnormalize.pkl", "best"):
        assert (run / name).exists(), name
    assert list((run / "checkpoints").glob("model_*_steps.zip"))
    pol = NativePolicy.load(run / "final_policy.json")
    assert pol.control["act_at"] == ("heel_strike" if algo == "ppo" else "period")
    # the native policy computes what SB3 computes
    from stable_baselines3 import PPO, SAC
    from stable_baselines3.common.vec_env import VecNormalize

    model = {"ppo": PPO, "sac": SAC}[algo].load(run / "model.zip", device="cpu")
    from headstab_gym.vector import make_sb3_vec_env

    venv = VecNormalize.load(str(run / "vecnormalize.pkl"), make_sb3_vec_env(4, **pol.env_kwargs))
    venv.training = False
    rng = np.random.default_rng(0)
    obs = venv.venv.reset() + rng.normal(0, 0.05, (4, pol.obs_dim)).astype(np.float32)
    want, _ = model.predict(venv.normalize_obs(obs), deterministic=True)
    got = pol(obs)
    np.testing.assert_allclose(got, np.clip(want, -1, 1), atol=2e-5)
    r = mfpt(pol, 0.05, "direct", episodes=8)
    assert r.episodes == 8 and r.falls + r.censored == 8


def test_resume_continues_from_the_last_checkpoint(tmp_path) -> None:
    run = tmp_path / "run"
    base = ["--timesteps", "2048", "--num-envs", "4", "--out", str(run), "--no-eval",
            "--save-freq", "1024", "--quiet"]  # fmt: skip
    train = _load("train")
    assert train.main(base) == 0
    assert train.main([*base[:1], "4096", *base[2:], "--resume"]) == 0
    rec = json.loads((run / "train.json").read_text())
    assert rec["resumed_from"] is not None and rec["timesteps"] >= 4096


def test_overrides_parse_like_rl_zoo() -> None:
    train = _load("train")
    assert train.parse_overrides(["gamma=0.999", "n_steps:64", "policy_kwargs=dict(a=1)"]) == {
        "gamma": 0.999,
        "n_steps": 64,
        "policy_kwargs": "dict(a=1)",
    }
    hp = train.load_hyperparams("ppo")
    run = train.resolve(hp, {"observe_next_slope": True})
    assert run["env_kwargs"]["observe_next_slope"] is True
    assert isinstance(run["algo_kwargs"]["policy_kwargs"], dict)
    with pytest.raises(ValueError):
        train.parse_overrides(["gamma"])


def test_leaderboard_tiny_budget(tmp_path) -> None:
    from headstab_gym.cli import main

    pol = tmp_path / "law.json"
    from headstab_gym.export import export_neck_law
    from headstab_gym.policies import TunedPD

    export_neck_law(TunedPD().neck_law, pol)
    out = tmp_path / "lb"
    rc = main(
        ["compare", "--baselines", "B,A", "--policies", str(pol), "--sigmas", "0.05",
         "--budget-s", "1", "--rel-ci", "0.5", "--out", str(out), "--quiet"]
    )  # fmt: skip
    assert rc == 0
    rows = json.loads((out / "leaderboard.json").read_text())
    assert [r["controller"] for r in rows] == ["B", "A", "law"]
    assert len({r["method"] for r in rows}) == 1  # one estimator per texture
    assert all(r["seed"] == streams.LEADERBOARD_SEED for r in rows)
    for name in ("leaderboard.md", "leaderboard.csv", "leaderboard.png"):
        assert (out / name).stat().st_size > 0
    assert "Model B (paper PD)" in (out / "leaderboard.md").read_text()


def test_champion_loads_and_walks() -> None:
    """The shipped champion walks further than Model B at sigma 0.03 (intervals separated).
    Its MFPT there is about 170 times Model B's (its README), so a dozen episodes separate the
    intervals (each of its episodes is thousands of steps: 150 took three minutes here)."""
    path = AGENTS / "champion" / "policy.json"
    pol = NativePolicy.load(path)
    assert pol.meta.get("name") == "champion"
    a = mfpt(pol, 0.03, "direct", episodes=12, seed=7)
    b = mfpt("B", 0.03, "direct", episodes=150, seed=7)
    assert a.ci95[0] > b.ci95[1], (a.ci95, b.ci95)


def test_leaderboard_budget_bounds_a_controller_that_never_falls(tmp_path) -> None:
    """At sigma 0.005 Model B does not fall: direct episodes are capped from the budget and the
    row is a lower bound, reported as such, instead of running 10**6-step episodes."""
    from headstab_gym.cli import main

    out = tmp_path / "lb"
    rc = main(
        ["compare", "--baselines", "B", "--sigmas", "0.005", "--method", "direct",
         "--budget-s", "1", "--out", str(out), "--quiet"]
    )  # fmt: skip
    assert rc == 0
    (row,) = json.loads((out / "leaderboard.json").read_text())
    assert row["falls"] == 0 and row["censored"] == row["episodes"] >= 16
    assert math.isinf(row["mfpt"]) and 1000 <= row["max_steps"] < 1_000_000
    # the interval's lower end is total steps over the chi-square quantile of one fall (3.689)
    total = row["episodes"] * row["max_steps"]
    assert row["ci_lo"] == pytest.approx(total / 3.6889, rel=1e-3)
    assert row["wall_s"] < 30  # the cell ends; a 10**6-step cap would take ~30 min here
    assert "> " in (out / "leaderboard.md").read_text()


def test_default_ppo_file_is_the_champion_configuration() -> None:
    """``agents/train.py`` without options trains the champion's configuration (one definition
    of the measured best settings, shipped where RL-Zoo3 finds it)."""
    import yaml

    from headstab_gym.hyperparams import path as hp_path

    shipped = yaml.safe_load(Path(hp_path("ppo")).read_text())
    champion = yaml.safe_load((AGENTS / "champion" / "hyperparams.yml").read_text())
    assert shipped == champion


def test_compare_creates_its_output_directory_with_parents(tmp_path, monkeypatch) -> None:
    """The default ``--out results/leaderboard`` works in a fresh directory (no ``results/``);
    an output path under a file is refused as a usage error (exit 2)."""
    from headstab_gym.cli import main

    monkeypatch.chdir(tmp_path)
    args = ["compare", "--baselines", "A", "--sigmas", "0.05", "--budget-s", "1", "--quiet"]
    assert main(args) == 0
    assert (tmp_path / "results" / "leaderboard" / "leaderboard.md").stat().st_size > 0
    (tmp_path / "afile").write_text("x")
    with pytest.raises(SystemExit) as e:
        main([*args, "--out", "afile/lb"])
    assert e.value.code == 2
