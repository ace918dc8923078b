"""Measurements behind the env's documented defaults, through the env a user builds.

``python -m headstab_gym.calibrate torque-limits``  the built-in PD's torques on rough terrain
``python -m headstab_gym.calibrate arena``          the paper's PD played as a policy, per action
                                                    mode and control period, against Model B

Every measurement builds its env with ``HeadStabVectorEnv(**config)`` over the defaults of
``headstab_gym.ENV_DEFAULTS`` (the one place they are defined), changing only what the row says,
and evaluates policies with :func:`headstab_gym.mfpt.mfpt` on the same terrain streams as the
built-in walkers. The results are recorded in ``docs/ARENA.md``.
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import numpy as np

from headstab_gym.envs.walker import DEFAULT_TERRAIN_SIGMA
from headstab_gym.mfpt import mfpt
from headstab_gym.policies import PDHeadStabilization


def pd_torque_range(
    episodes: int = 200, max_steps: int = 100, sigma: float = DEFAULT_TERRAIN_SIGMA, seed: int = 0
) -> dict[str, Any]:
    """Neck/head torques of the built-in PD (``neck_control="pd"``) at every physics step of
    ``episodes`` rough episodes (control period = physics step), and at the instant just after
    every heel strike (a second pass with one decision per walking step, whose reported torque is
    the PD's at the post-impact state: the impact's jump of the neck and head rates makes these
    the PD's largest torques, and a period that straddles the impact starts before it)."""
    from headstab_gym.vector import HeadStabVectorEnv

    probe = HeadStabVectorEnv(1)
    dt = probe.params.dt
    venv = HeadStabVectorEnv(
        episodes,
        neck_control="pd",
        control_dt=dt,
        terrain_sigma=sigma,
        max_walking_steps=max_steps,
    )
    tqs, envs, idx = [], [], []
    final = np.zeros(episodes, dtype=np.int64)
    prev = np.zeros(episodes, dtype=np.int64)
    fell = np.zeros(episodes, dtype=bool)
    for alive, term, steps, tq in _zero_action_episodes(venv, seed):
        tqs.append(np.abs(tq[alive]))
        envs.append(np.flatnonzero(alive))
        idx.append(prev[alive])
        prev = steps.copy()
        fell |= term & alive
        final = np.where(alive, steps, final)
    t, e, k = np.concatenate(tqs), np.concatenate(envs), np.concatenate(idx)
    # samples of the step that ended in the fall (the fall itself) vs completed walking steps
    in_fall = fell[e] & (k >= final[e])
    w = t[~in_fall]
    post = _post_impact_torques(episodes, max_steps, sigma, seed)
    both = np.concatenate([t, post])
    return {
        "samples": int(len(t)),
        "max_all": t.max(axis=0).tolist(),
        "max": w.max(axis=0).tolist(),
        "p999": np.percentile(w, 99.9, axis=0).tolist(),
        "p99": np.percentile(w, 99.0, axis=0).tolist(),
        "falls": int(fell.sum()),
        "post_impact_samples": int(len(post)),
        "max_post_impact": post.max(axis=0).tolist(),
        "p99_post_impact": np.percentile(post, 99.0, axis=0).tolist(),
        "max_with_impacts": both.max(axis=0).tolist(),
    }


def _post_impact_torques(episodes: int, max_steps: int, sigma: float, seed: int) -> np.ndarray:
    """|tau_n|, |tau_h| of the PD at the post-impact state of every heel strike (and at the
    start state) of the same episodes: the zero set-point action decided once per walking step,
    which is the built-in PD exactly."""
    from headstab_gym.vector import HeadStabVectorEnv

    venv = HeadStabVectorEnv(
        episodes,
        act_at="heel_strike",
        terrain_sigma=sigma,
        max_walking_steps=max_steps,
    )
    tqs = [np.abs(tq[alive]) for alive, _, _, tq in _zero_action_episodes(venv, seed)]
    return np.concatenate(tqs)


def _zero_action_episodes(venv: Any, seed: int) -> Iterator[tuple[np.ndarray, ...]]:
    """Step every env of ``venv`` (env ``i`` on episode ``i`` of ``seed``) with the zero action
    until each episode ends; yields, per step, the mask of envs still in their episode before
    it, and the step's terminated flags, walking-step counts and applied torques."""
    core = venv.core
    n = core.num_envs
    for i in range(n):
        core.reset_episode(i, seed, i)
    alive = np.ones(n, dtype=bool)
    zero = np.zeros((n, core.action_dim))
    while alive.any():
        _, _, term, trunc, steps, _, tq, _, _, _ = core.step(zero)
        yield alive.copy(), term, steps, tq
        alive &= ~(term | trunc)


def arena_table(
    modes: tuple[str, ...] = ("setpoint", "residual", "torque"),
    periods: tuple[float, ...] = (0.001, 0.002, 0.005, 0.01, 0.02, 0.05),
    episodes: int = 1000,
    sigma: float = DEFAULT_TERRAIN_SIGMA,
    seed: int = 0,
    progress: bool = True,
) -> dict[str, Any]:
    """MFPT of the paper's PD played as a policy (:class:`PDHeadStabilization`) in each action
    mode at each control period, through the vector env, against the built-in Model B on the
    same ``episodes`` terrain streams (direct estimator, seed ``seed``)."""
    ref = mfpt("B", sigma, "direct", episodes=episodes, seed=seed)
    rows = []
    for mode in modes:
        for dt in periods:
            t0 = time.perf_counter()
            pol = PDHeadStabilization(neck_control=mode)
            r = mfpt(
                pol,
                sigma,
                "direct",
                episodes=episodes,
                seed=seed,
                env_kwargs={"control_dt": dt},
                num_envs=256,
            )
            row = {
                "neck_control": mode,
                "control_dt": dt,
                "mfpt": r.estimate,
                "ci95": list(r.ci95),
                "ratio": r.estimate / ref.estimate,
                "overlaps_model_b": bool(r.ci95[0] <= ref.ci95[1] and ref.ci95[0] <= r.ci95[1]),
                "fall_reasons": r.fall_reasons,
                "seconds": time.perf_counter() - t0,
            }
            rows.append(row)
            if progress:
                print(
                    f"  {mode:8s} {dt * 1e3:5.1f} ms  MFPT {r.estimate:7.2f} "
                    f"[{r.ci95[0]:.2f}, {r.ci95[1]:.2f}]  ratio {row['ratio']:.3f}",
                    file=sys.stderr,
                )
    return {
        "sigma": sigma,
        "episodes": episodes,
        "seed": seed,
        "model_b": {"mfpt": ref.estimate, "ci95": list(ref.ci95)},
        "rows": rows,
    }


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(
        prog="python -m headstab_gym.calibrate",
        description=__doc__.split("\n\n")[0],
        formatter_class=argparse.ArgumentDefaultsHelpFormatter,
    )
    ap.add_argument("what", choices=["torque-limits", "arena"])
    ap.add_argument("--episodes", type=int, default=1000, help="arena: episodes per cell")
    ap.add_argument("--sigma", type=float, default=DEFAULT_TERRAIN_SIGMA, help="texture (rad)")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--json", type=Path, default=None, help="also write the result here")
    args = ap.parse_args(argv)
    if args.what == "torque-limits":
        r = pd_torque_range(sigma=args.sigma, seed=args.seed)
        print(f"PD torques over {r['samples']} samples, {r['falls']} falls (N m): tau_n, tau_h")
        print("  (max_all includes the falls; the others only completed walking steps)")
        for k in ("max_all", "max", "p999", "p99"):
            print(f"  {k:7s} {r[k][0]:8.3f} {r[k][1]:8.3f}")
        print(f"just after the {r['post_impact_samples']} heel strikes (and starts):")
        for k in ("max_post_impact", "p99_post_impact", "max_with_impacts"):
            print(f"  {k:16s} {r[k][0]:8.3f} {r[k][1]:8.3f}")
    else:
        r = arena_table(episodes=args.episodes, sigma=args.sigma, seed=args.seed)
        b = r["model_b"]
        print(
            f"Model B (built-in PD): MFPT {b['mfpt']:.2f} [{b['ci95'][0]:.2f}, "
            f"{b['ci95'][1]:.2f}] at sigma {r['sigma']}, {r['episodes']} episodes"
        )
        print("| neck_control | control_dt | MFPT of the PD as a policy [95 % CI] | / Model B |")
        print("|---|---|---|---|")
        for row in r["rows"]:
            lo, hi = row["ci95"]
            print(
                f"| {row['neck_control']} | {row['control_dt'] * 1e3:g} ms "
                f"| {row['mfpt']:.2f} [{lo:.2f}, {hi:.2f}] | {row['ratio']:.3f} |"
            )
    if args.json is not None:
        args.json.write_text(json.dumps(r, indent=1))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
