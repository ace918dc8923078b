"""Train a neck controller for HeadStabWalker-v0 with Stable-Baselines3 and export it natively.

    python agents/train.py --algo ppo --timesteps 2000000 --seed 0 --out runs/ppo
    python agents/train.py --algo sac --conf-file headstab_gym/hyperparams/sac.yml \\
        --hyperparams learning_rate=1e-4 --env-kwargs observe_next_slope=True

Hyperparameters come from an RL-Zoo3 file (``headstab_gym/hyperparams/<algo>.yml`` by default,
keyed by the env id; the same file works with ``python -m rl_zoo3.train --conf-file``; a2c has no
file of its own: pass ``--conf-file``), overridden by
``--hyperparams key=value`` (or ``key:value``) and ``--env-kwargs key=value``.

Training runs on the native vector env (``make_sb3_vec_env``) with terrain keys from the training
range of :mod:`headstab_gym.streams`; an evaluation callback measures the MFPT of the current
policy natively (exported, in Rust) on the held-out selection streams and keeps the best model.
The run directory receives ``policy.json`` (best by the selection MFPT), ``final_policy.json``,
``model.zip``, ``vecnormalize.pkl``, ``best/``, ``checkpoints/``, ``monitor.csv``,
``evaluations.csv``, TensorBoard logs (``tb/``, when tensorboard is installed) and ``train.json``
(package version, command, seeds, settings, wall time, the evaluation curve). A killed run
resumes from its last checkpoint with ``--resume``.
"""

from __future__ import annotations

import argparse
import csv
import json
import math
import shlex
import subprocess
import sys
import time
from pathlib import Path
from typing import Any

import numpy as np
import yaml

import headstab_gym
from headstab_gym import hyperparams
from headstab_gym.envs.walker import HeadStabWalkerEnv
from headstab_gym.export import NativePolicy, export_sb3
from headstab_gym.mfpt import mfpt
from headstab_gym.streams import SELECTION_SEED, training_key
from headstab_gym.vector import make_sb3_vec_env

HERE = Path(__file__).resolve().parent
ENV_ID = "HeadStabWalker-v0"
ALGOS = ("ppo", "sac", "td3", "a2c")


# ---------------------------------------------------------------------------------------------
# configuration


def load_hyperparams(algo: str, conf_file: str | Path | None = None) -> dict[str, Any]:
    """The RL-Zoo3 entry of ``ENV_ID`` in ``conf_file`` (default ``hyperparams/<algo>.yml``)."""
    path = Path(conf_file) if conf_file else hyperparams.path(algo)
    doc = yaml.safe_load(path.read_text())
    if ENV_ID not in doc:
        raise ValueError(f"{path} has no entry for {ENV_ID!r}")
    return dict(doc[ENV_ID])


def parse_overrides(items: list[str] | None) -> dict[str, Any]:
    """``key=value`` (or RL-Zoo3's ``key:value``) pairs; values are YAML (numbers, bools, lists,
    strings)."""
    out: dict[str, Any] = {}
    for item in items or []:
        sep = "=" if "=" in item else ":"
        if sep not in item:
            raise ValueError(f"expected key=value, got {item!r}")
        key, value = item.split(sep, 1)
        key = key.strip()
        if not key:
            raise ValueError(f"empty key in {item!r}")
        out[key] = yaml.safe_load(value) if value.strip() else None
    return out


def eval_python(text: str) -> Any:
    """RL-Zoo3's string values (``policy_kwargs``, ``normalize``): a Python expression over
    ``dict`` and ``torch.nn`` only."""
    import torch.nn as nn

    return eval(text, {"__builtins__": {}}, {"dict": dict, "nn": nn})  # noqa: S307


def schedule(value: Any) -> Any:
    """RL-Zoo3 schedules: ``"lin_3e-4"`` decays linearly to 0; numbers stay constant."""
    if isinstance(value, str) and value.startswith("lin_"):
        v0 = float(value[4:])
        return lambda progress_remaining: progress_remaining * v0
    return value


def resolve(hp: dict[str, Any], env_overrides: dict[str, Any]) -> dict[str, Any]:
    """Split an RL-Zoo3 entry into (algorithm kwargs, run settings)."""
    hp = dict(hp)
    run = {
        "n_envs": int(hp.pop("n_envs", 8)),
        "n_timesteps": int(float(hp.pop("n_timesteps", 1e6))),
        "policy": hp.pop("policy", "MlpPolicy"),
        "normalize": hp.pop("normalize", True),
        "env_kwargs": {**dict(hp.pop("env_kwargs", None) or {}), **env_overrides},
        "noise_type": hp.pop("noise_type", None),
        "noise_std": float(hp.pop("noise_std", 0.1)),
    }
    if isinstance(run["normalize"], str):
        run["normalize"] = eval_python(run["normalize"])
    if isinstance(hp.get("policy_kwargs"), str):
        hp["policy_kwargs"] = eval_python(hp["policy_kwargs"])
    for key in ("learning_rate", "clip_range"):
        if key in hp:
            hp[key] = schedule(hp[key])
    for key in ("train_freq",):
        if isinstance(hp.get(key), list):
            hp[key] = tuple(hp[key])
    run["algo_kwargs"] = hp
    return run


# ---------------------------------------------------------------------------------------------
# callbacks


def _base_callback() -> type:
    from stable_baselines3.common.callbacks import BaseCallback

    return BaseCallback


class MfptEvaluator:
    """Measures the MFPT of the current policy natively on the selection streams."""

    def __init__(
        self,
        out: Path,
        env_kwargs: dict[str, Any],
        sigmas: list[float],
        episodes: int,
        max_steps: int,
        seed: int = SELECTION_SEED,
    ) -> None:
        self.out = out
        self.sigmas = sigmas
        self.episodes = episodes
        self.max_steps = max_steps
        self.seed = seed
        self.single = HeadStabWalkerEnv(**env_kwargs)
        self.curve: list[dict[str, Any]] = []
        self.best_score = -math.inf

    def score(self, model: Any, vec_normalize: Any) -> dict[str, Any]:
        text = export_sb3(model, None, env=self.single, vec_normalize=vec_normalize)
        pol = NativePolicy(text)
        t0 = time.perf_counter()
        row: dict[str, Any] = {}
        logs = []
        for s in self.sigmas:
            r = mfpt(
                pol, s, "direct", episodes=self.episodes, max_steps=self.max_steps, seed=self.seed
            )
            row[f"mfpt_{s:g}"] = r.estimate
            row[f"ci_lo_{s:g}"], row[f"ci_hi_{s:g}"] = r.ci95
            logs.append(math.log(max(r.estimate, 1e-9)))
        row["score"] = float(math.exp(np.mean(logs)))
        row["eval_s"] = time.perf_counter() - t0
        row["policy_text"] = text
        return row


def make_callbacks(args: argparse.Namespace, evaluator: MfptEvaluator | None, total: int) -> Any:
    from stable_baselines3.common.callbacks import CallbackList, CheckpointCallback

    BaseCallback = _base_callback()
    out = Path(args.out)

    class Progress(BaseCallback):  # type: ignore[misc, valid-type]
        """tqdm over the environment steps, with the last selection MFPT."""

        def _on_training_start(self) -> None:
            from tqdm.auto import tqdm

            self.bar = tqdm(
                total=total,
                initial=self.model.num_timesteps,
                unit="step",
                desc="train",
                disable=args.quiet,
                dynamic_ncols=True,
            )
            self.last = self.model.num_timesteps

        def _on_step(self) -> bool:
            self.bar.update(self.model.num_timesteps - self.last)
            self.last = self.model.num_timesteps
            if evaluator is not None and evaluator.curve:
                self.bar.set_postfix(mfpt=f"{evaluator.curve[-1]['score']:.4g}", refresh=False)
            return True

        def _on_training_end(self) -> None:
            self.bar.close()

    class Evaluate(BaseCallback):  # type: ignore[misc, valid-type]
        """Every ``eval_freq`` steps: native MFPT on the selection streams; keep the best."""

        def __init__(self) -> None:
            super().__init__()
            self.next_at = 0

        def _on_training_start(self) -> None:
            assert evaluator is not None
            done = [r["timesteps"] for r in evaluator.curve]
            self.next_at = (max(done) if done else 0) + args.eval_freq

        def _on_step(self) -> bool:
            if evaluator is None or self.model.num_timesteps < self.next_at:
                return True
            self.next_at = self.model.num_timesteps + args.eval_freq
            self.evaluate()
            return True

        def evaluate(self) -> None:
            assert evaluator is not None
            vn = self.model.get_vec_normalize_env()
            row = evaluator.score(self.model, vn)
            text = row.pop("policy_text")
            row["timesteps"] = int(self.model.num_timesteps)
            row["wall_s"] = time.perf_counter() - T0
            evaluator.curve.append(row)
            for k, v in row.items():
                if k.startswith("mfpt_") or k == "score":
                    self.logger.record(f"eval/{k}", v)
            if row["score"] > evaluator.best_score:
                evaluator.best_score = row["score"]
                best = out / "best"
                best.mkdir(exist_ok=True)
                self.model.save(best / "model.zip")
                if vn is not None:
                    vn.save(str(best / "vecnormalize.pkl"))
                (best / "policy.json").write_text(text)
                (best / "eval.json").write_text(json.dumps(row, indent=1))
            write_evaluations(out, evaluator.curve)

    class Curriculum(BaseCallback):  # type: ignore[misc, valid-type]
        """Move the training texture linearly from ``lo`` to ``hi`` over the run (each env takes
        the new value at its next reset)."""

        def __init__(self, lo: float, hi: float) -> None:
            super().__init__()
            self.lo, self.hi = lo, hi

        def _on_step(self) -> bool:
            frac = min(1.0, self.model.num_timesteps / max(total, 1))
            sigma = self.lo + (self.hi - self.lo) * frac
            if self.n_calls % 100 == 1:
                self.training_env.set_attr("terrain_sigma", sigma)
                self.logger.record("train/terrain_sigma", sigma)
            return True

    cbs: list[Any] = [Progress()]
    if args.sigma_curriculum:
        lo, hi = (float(v) for v in args.sigma_curriculum.split(":"))
        cbs.append(Curriculum(lo, hi))
    if evaluator is not None:
        cbs.append(Evaluate())
    if args.save_freq > 0:
        cbs.append(
            CheckpointCallback(
                save_freq=max(1, args.save_freq // args.n_envs_resolved),
                save_path=str(out / "checkpoints"),
                name_prefix="model",
                save_vecnormalize=True,
                save_replay_buffer=False,
            )
        )
    return CallbackList(cbs)


def write_evaluations(out: Path, curve: list[dict[str, Any]]) -> None:
    if not curve:
        return
    keys = list(curve[0].keys())
    with open(out / "evaluations.csv", "w", newline="") as f:
        w = csv.DictWriter(f, fieldnames=keys)
        w.writeheader()
        for row in curve:
            w.writerow(row)


def read_evaluations(out: Path) -> list[dict[str, Any]]:
    path = out / "evaluations.csv"
    if not path.exists():
        return []
    with open(path) as f:
        return [{k: float(v) for k, v in row.items()} for row in csv.DictReader(f)]


def latest_checkpoint(out: Path) -> tuple[Path, Path | None, int] | None:
    ckpts = sorted(
        (out / "checkpoints").glob("model_*_steps.zip"),
        key=lambda p: int(p.stem.split("_")[1]),
    )
    if not ckpts:
        return None
    last = ckpts[-1]
    steps = int(last.stem.split("_")[1])
    vn = out / "checkpoints" / f"model_vecnormalize_{steps}_steps.pkl"
    return last, (vn if vn.exists() else None), steps


def git_commit() -> str | None:
    try:
        out = subprocess.run(
            ["git", "rev-parse", "HEAD"], capture_output=True, text=True, cwd=HERE, check=True
        )
        return out.stdout.strip()
    except (OSError, subprocess.CalledProcessError):
        return None


# ---------------------------------------------------------------------------------------------
# main

T0 = time.perf_counter()
#: CPU seconds of this process (all its threads) at start: train.json reports core time too.
C0 = time.process_time()


def build_parser() -> argparse.ArgumentParser:
    ap = argparse.ArgumentParser(
        description=__doc__.split("\n\n")[0],
        formatter_class=argparse.ArgumentDefaultsHelpFormatter,
    )
    ap.add_argument("--algo", default="ppo", choices=ALGOS)
    ap.add_argument(
        "--conf-file", default=None, help="RL-Zoo3 yml (default headstab_gym/hyperparams/ALGO.yml)"
    )
    ap.add_argument("--hyperparams", nargs="*", default=[], help="key=value overrides")
    ap.add_argument("--env-kwargs", nargs="*", default=[], help="key=value env overrides")
    ap.add_argument("--timesteps", type=int, default=None, help="override n_timesteps")
    ap.add_argument("--num-envs", type=int, default=None, help="override n_envs")
    ap.add_argument("--seed", type=int, default=0, help="run seed (terrain keys, torch, SB3)")
    ap.add_argument("--out", default="runs/ppo", help="run directory")
    ap.add_argument("--eval-freq", type=int, default=100_000, help="env steps between evals")
    ap.add_argument("--eval-sigmas", default="", help="selection textures (default: training's)")
    ap.add_argument("--eval-episodes", type=int, default=200)
    ap.add_argument("--eval-max-steps", type=int, default=5000, help="cap per eval episode")
    ap.add_argument("--no-eval", action="store_true", help="skip the selection callback")
    ap.add_argument("--save-freq", type=int, default=250_000, help="env steps per checkpoint")
    ap.add_argument(
        "--sigma-curriculum",
        default="",
        help="LO:HI moves the training texture linearly from LO to HI (rad) over the run",
    )
    ap.add_argument("--resume", action="store_true", help="continue from the last checkpoint")
    ap.add_argument("--threads", type=int, default=1, help="torch threads")
    ap.add_argument("--quiet", action="store_true", help="no progress bar")
    return ap


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    import torch
    from stable_baselines3 import A2C, PPO, SAC, TD3
    from stable_baselines3.common.noise import NormalActionNoise
    from stable_baselines3.common.vec_env import VecMonitor, VecNormalize

    torch.set_num_threads(max(1, args.threads))
    algo_cls = {"ppo": PPO, "sac": SAC, "td3": TD3, "a2c": A2C}[args.algo]
    hp = load_hyperparams(args.algo, args.conf_file)
    hp.update(parse_overrides(args.hyperparams))
    run = resolve(hp, parse_overrides(args.env_kwargs))
    n_envs = args.num_envs or run["n_envs"]
    args.n_envs_resolved = n_envs
    timesteps = args.timesteps or run["n_timesteps"]
    env_kwargs = run["env_kwargs"]
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)

    base_key = training_key(args.seed, 0)
    venv: Any = VecMonitor(
        make_sb3_vec_env(n_envs, seed=base_key, **env_kwargs), filename=str(out / "monitor.csv")
    )
    algo_kwargs = dict(run["algo_kwargs"])
    normalize = run["normalize"]
    norm_kwargs = normalize if isinstance(normalize, dict) else {}
    if normalize:
        gamma = float(algo_kwargs.get("gamma", 0.99))
        venv = VecNormalize(
            venv, gamma=gamma, **{"norm_obs": True, "norm_reward": True, **norm_kwargs}
        )
    if run["noise_type"] == "normal":
        dim = venv.action_space.shape[0]
        algo_kwargs["action_noise"] = NormalActionNoise(
            np.zeros(dim), run["noise_std"] * np.ones(dim)
        )
    tb = None
    try:
        import tensorboard  # noqa: F401

        tb = str(out / "tb")
    except ImportError:
        pass

    evaluator = None
    if not args.no_eval:
        sigmas = (
            [float(s) for s in args.eval_sigmas.split(",") if s]
            if args.eval_sigmas
            else [float(venv.get_attr("config")[0]["terrain_sigma"])]
        )
        evaluator = MfptEvaluator(out, env_kwargs, sigmas, args.eval_episodes, args.eval_max_steps)

    resumed_from = None
    ck = latest_checkpoint(out) if args.resume else None
    if ck is not None:
        path, vn_path, steps = ck
        if normalize and vn_path is not None:
            inner = venv.venv
            venv = VecNormalize.load(str(vn_path), inner)
        model = algo_cls.load(path, env=venv, device="cpu", tensorboard_log=tb)
        resumed_from = steps
        if evaluator is not None:
            evaluator.curve = read_evaluations(out)
            if evaluator.curve:
                evaluator.best_score = max(r["score"] for r in evaluator.curve)
    else:
        model = algo_cls(
            run["policy"],
            venv,
            seed=args.seed,
            device="cpu",
            verbose=0,
            tensorboard_log=tb,
            **algo_kwargs,
        )
    remaining = max(0, timesteps - model.num_timesteps)
    t0 = time.perf_counter()
    model.learn(
        remaining,
        callback=make_callbacks(args, evaluator, timesteps),
        reset_num_timesteps=resumed_from is None,
        tb_log_name=args.algo,
    )
    wall = time.perf_counter() - t0
    model.save(out / "model.zip")
    vn = model.get_vec_normalize_env()
    if vn is not None:
        vn.save(str(out / "vecnormalize.pkl"))
    single = HeadStabWalkerEnv(**env_kwargs)
    meta = {
        "algo": args.algo,
        "seed": args.seed,
        "timesteps": int(model.num_timesteps),
        "command": shlex.join([sys.executable, *sys.argv]) if argv is None else shlex.join(argv),
    }
    export_sb3(model, out / "final_policy.json", env=single, vec_normalize=vn, meta=meta)
    final_row = None
    if evaluator is not None:
        # the final policy competes with the checkpoints for "best"
        row = evaluator.score(model, vn)
        text = row.pop("policy_text")
        row["timesteps"] = int(model.num_timesteps)
        row["wall_s"] = time.perf_counter() - T0
        evaluator.curve.append(row)
        write_evaluations(out, evaluator.curve)
        final_row = row
        if row["score"] > evaluator.best_score:
            evaluator.best_score = row["score"]
            best = out / "best"
            best.mkdir(exist_ok=True)
            (best / "policy.json").write_text(text)
            model.save(best / "model.zip")
            if vn is not None:
                vn.save(str(best / "vecnormalize.pkl"))
            (best / "eval.json").write_text(json.dumps(row, indent=1))
    best_policy = out / "best" / "policy.json"
    chosen = best_policy if best_policy.exists() else out / "final_policy.json"
    doc = json.loads(chosen.read_text())
    doc["meta"] = {**meta, "selected_by": "selection MFPT" if evaluator else "final"}
    if evaluator is not None:
        doc["meta"]["selection_score"] = evaluator.best_score
    (out / "policy.json").write_text(json.dumps(doc))
    record = {
        "package_version": headstab_gym.__version__,
        "git_commit": git_commit(),
        "command": meta["command"],
        "algo": args.algo,
        "seed": args.seed,
        "training_terrain_keys": [base_key, base_key + n_envs - 1],
        "selection_seed": SELECTION_SEED if evaluator else None,
        "timesteps": int(model.num_timesteps),
        "n_envs": n_envs,
        "env_kwargs": {
            k: (v if not hasattr(v, "to_dict") else v.to_dict()) for k, v in env_kwargs.items()
        },
        "hyperparams": {k: str(v) for k, v in hp.items()},
        "wall_time_s": wall,
        # core-seconds of training, selection and export (all threads), comparable across loads
        "cpu_time_s": time.process_time() - C0,
        "resumed_from": resumed_from,
        "evaluations": evaluator.curve if evaluator else [],
        "final_evaluation": final_row,
        "best_selection_score": evaluator.best_score if evaluator else None,
    }
    (out / "train.json").write_text(json.dumps(record, indent=1))
    best_txt = f", best selection MFPT {evaluator.best_score:.4g}" if evaluator else ""
    steps = int(model.num_timesteps)
    print(f"trained {steps} steps in {wall:.0f} s{best_txt}; wrote {out}/policy.json")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
