"""Train a neck controller for HeadStabWalker-v0 with Stable-Baselines3 and export it natively.

    python agents/train.py --algo ppo --timesteps 200000 --out runs/ppo_residual

Hyperparameters come from ``agents/hyperparams/<algo>.yml`` (RL-Zoo3 layout), overridable on
the command line. The run directory receives ``model.zip``, ``vecnormalize.pkl``, the
``policy.json`` export for the native Rust evaluator (``headstab mfpt --model policy.json``), and
``train.json`` with the settings. Training uses the native vector env through the SB3 adapter.
"""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path
from typing import Any

import gymnasium as gym
import yaml

import headstab_gym  # noqa: F401  (registers the env)
from headstab_gym.export import export_sb3
from headstab_gym.vector import make_sb3_vec_env

HERE = Path(__file__).resolve().parent


def load_hyperparams(algo: str) -> dict[str, Any]:
    path = HERE / "hyperparams" / f"{algo}.yml"
    return dict(yaml.safe_load(path.read_text())["HeadStabWalker-v0"])


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--algo", default="ppo", choices=["ppo"])
    ap.add_argument("--timesteps", type=int, default=None, help="override n_timesteps")
    ap.add_argument("--num-envs", type=int, default=None, help="override n_envs")
    ap.add_argument("--sigma", type=float, default=None, help="override terrain_sigma (rad)")
    ap.add_argument("--neck-control", choices=["torque", "residual"], default=None)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--out", default="runs/ppo")
    args = ap.parse_args(argv)

    from stable_baselines3 import PPO
    from stable_baselines3.common.callbacks import ProgressBarCallback
    from stable_baselines3.common.vec_env import VecMonitor, VecNormalize

    hp = load_hyperparams(args.algo)
    env_kwargs = dict(hp.pop("env_kwargs", {}))
    if args.sigma is not None:
        env_kwargs["terrain_sigma"] = args.sigma
    if args.neck_control is not None:
        env_kwargs["neck_control"] = args.neck_control
    n_envs = args.num_envs or int(hp.pop("n_envs"))
    hp.pop("n_envs", None)
    timesteps = args.timesteps or int(hp.pop("n_timesteps"))
    hp.pop("n_timesteps", None)
    normalize = bool(hp.pop("normalize", True))
    policy = hp.pop("policy")
    if isinstance(hp.get("policy_kwargs"), str):
        hp["policy_kwargs"] = eval(hp["policy_kwargs"], {"dict": dict})  # RL-Zoo3 convention

    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    venv = VecMonitor(make_sb3_vec_env(n_envs, seed=args.seed, **env_kwargs))
    if normalize:
        venv = VecNormalize(venv, norm_obs=True, norm_reward=True, gamma=hp.get("gamma", 0.99))
    model = PPO(policy, venv, seed=args.seed, device="cpu", verbose=0, **hp)
    t0 = time.perf_counter()
    try:
        cb = ProgressBarCallback()
        model.learn(timesteps, callback=cb)
    except ImportError:  # ProgressBarCallback needs tqdm and rich
        model.learn(timesteps)
    wall = time.perf_counter() - t0
    model.save(out / "model.zip")
    if normalize:
        venv.save(str(out / "vecnormalize.pkl"))
    single = gym.make("HeadStabWalker-v0", **env_kwargs)
    export_sb3(model, out / "policy.json", env=single, vec_normalize=venv if normalize else None)
    (out / "train.json").write_text(
        json.dumps(
            {
                "algo": args.algo,
                "timesteps": timesteps,
                "n_envs": n_envs,
                "env_kwargs": env_kwargs,
                "hyperparams": {k: str(v) for k, v in hp.items()},
                "seed": args.seed,
                "wall_time_s": wall,
            },
            indent=2,
        )
    )
    print(f"trained {timesteps} steps in {wall:.0f} s; wrote {out}/policy.json")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
