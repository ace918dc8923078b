"""Measurements behind the env's documented defaults (run once, numbers go in the docstrings).

``python -m headstab_gym.calibrate torque-limits``  PD torque range on rough terrain
``python -m headstab_gym.calibrate control-dt``     MFPT of PD-in-torque-mode vs the built-in PD
``python -m headstab_gym.calibrate pd-hold``        built-in PD vs the held PD at control_dt = dt
"""

from __future__ import annotations

import argparse
import time
from typing import Any

import numpy as np

from headstab_gym._core import BatchEnv, WalkerParams
from headstab_gym.envs.walker import DEFAULT_TERRAIN_SIGMA, TORQUE_LIMITS
from headstab_gym.policies import PDHeadStabilization


def pd_torque_range(
    episodes: int = 200, max_steps: int = 100, sigma: float = DEFAULT_TERRAIN_SIGMA, seed: int = 0
) -> dict[str, Any]:
    """Neck/head torques of the built-in PD at every 1 ms sample of ``episodes`` rough episodes."""
    p = WalkerParams()
    env = BatchEnv(
        episodes,
        neck_control="pd",
        control_dt=p.dt,
        terrain_sigma=sigma,
        max_walking_steps=max_steps,
        autoreset="disabled",
    )
    env.reset([seed + i for i in range(episodes)])
    alive = np.ones(episodes, dtype=bool)
    zero = np.zeros((episodes, 2))
    # per sample: |torques|, env, walking steps completed before the sample
    tqs, envs, idx = [], [], []
    final = np.zeros(episodes, dtype=np.int64)
    prev = np.zeros(episodes, dtype=np.int64)
    fell = np.zeros(episodes, dtype=bool)
    while alive.any():
        _, _, term, trunc, steps, _, tq, _, _, _ = env.step(zero)
        tqs.append(np.abs(tq[alive]))
        envs.append(np.flatnonzero(alive))
        idx.append(prev[alive])
        prev = steps.copy()
        fell |= term & alive
        final = np.where(alive, steps, final)
        alive &= ~(term | trunc)
    t, e, k = np.concatenate(tqs), np.concatenate(envs), np.concatenate(idx)
    # samples of the step that ended in the fall (the fall itself) vs completed walking steps
    in_fall = fell[e] & (k >= final[e])
    w = t[~in_fall]
    return {
        "samples": len(t),
        "max_all": t.max(axis=0),
        "max": w.max(axis=0),
        "p999": np.percentile(w, 99.9, axis=0),
        "p99": np.percentile(w, 99.0, axis=0),
        "falls": int(fell.sum()),
    }


def first_passage_steps(
    neck_control: str,
    control_dt: float,
    policy: Any = None,
    num_envs: int = 256,
    episodes_per_env: int = 4,
    sigma: float = DEFAULT_TERRAIN_SIGMA,
    seed: int = 0,
    cap: int = 1000,
    params: WalkerParams | None = None,
) -> np.ndarray:
    """Walking steps before the fall of the first ``episodes_per_env`` episodes of every env
    (censored at ``cap``). Episodes are the deterministic streams ``(seed + i, k)``."""
    env = BatchEnv(
        num_envs,
        neck_control=neck_control,
        params=params,
        control_dt=control_dt,
        terrain_sigma=sigma,
        max_walking_steps=cap,
        autoreset="next_step",
    )
    obs = env.reset([seed + i for i in range(num_envs)])
    got: list[list[int]] = [[] for _ in range(num_envs)]
    zero = np.zeros((num_envs, 2), dtype=np.float32)
    while min(len(g) for g in got) < episodes_per_env:
        a = zero if policy is None else policy(obs)
        obs, _, term, trunc, steps, *_ = env.step(a)
        for i in np.flatnonzero(term | trunc):
            got[i].append(int(steps[i]))
    return np.array([g[:episodes_per_env] for g in got], dtype=np.float64).ravel()


def control_dt_table(
    periods: tuple[float, ...] = (0.001, 0.002, 0.005, 0.01, 0.02, 0.03, 0.05),
    num_envs: int = 256,
    episodes_per_env: int = 4,
) -> list[dict[str, float]]:
    """MFPT (mean walking steps to a fall) of PDHeadStabilization in torque mode per period,
    against the built-in PD on the same episodes."""
    ref = first_passage_steps("pd", 0.01, None, num_envs, episodes_per_env).mean()
    pol = PDHeadStabilization(torque_limits=TORQUE_LIMITS)
    rows = []
    for dt in periods:
        t0 = time.perf_counter()
        m = first_passage_steps("torque", dt, pol, num_envs, episodes_per_env)
        rows.append(
            {
                "control_dt": dt,
                "mfpt": float(m.mean()),
                "sem": float(m.std(ddof=1) / np.sqrt(len(m))),
                "pd_mfpt": float(ref),
                "ratio": float(m.mean() / ref),
                "seconds": time.perf_counter() - t0,
            }
        )
    return rows


def pd_hold_difference(
    dt: float, seconds: float = 0.5, sigma: float = DEFAULT_TERRAIN_SIGMA, seed: int = 0
) -> float:
    """Max over ``seconds`` of the difference (rad) of the absolute torso, neck and head angles
    (continuous through heel strikes) between torque mode driven by the PD policy at
    ``control_dt = dt`` and the built-in PD, both with physics step ``params.dt = dt``, same
    terrain."""
    p = WalkerParams(dt=dt)
    kw: dict[str, Any] = {"params": p, "control_dt": dt, "terrain_sigma": sigma}
    a = BatchEnv(1, neck_control="pd", **kw)
    b = BatchEnv(1, neck_control="torque", **kw)
    oa = a.reset([seed])
    ob = b.reset([seed])
    pol = PDHeadStabilization(params=p, torque_limits=b.torque_limits)
    zero = np.zeros((1, 2))
    worst = 0.0
    for _ in range(int(round(seconds / dt))):
        act = pol(ob)
        oa, *_ = a.step(zero)
        ob, _, term, *_ = b.step(act)
        d = oa[0, 3:6].astype(np.float64) - ob[0, 3:6]
        worst = max(worst, float(np.max(np.abs(d))))
        if term[0]:
            break
    return worst


def main(argv: list[str] | None = None) -> None:
    ap = argparse.ArgumentParser(prog="python -m headstab_gym.calibrate")
    ap.add_argument("what", choices=["torque-limits", "control-dt", "pd-hold", "all"])
    args = ap.parse_args(argv)
    if args.what in ("torque-limits", "all"):
        r = pd_torque_range()
        print(
            f"PD torques over {r['samples']} 1 ms samples, {r['falls']} falls (N m): tau_n, tau_h"
        )
        print("  (max_all includes the falls; the others only completed walking steps)")
        for k in ("max_all", "max", "p999", "p99"):
            print(f"  {k:5s} {r[k][0]:8.3f} {r[k][1]:8.3f}")
    if args.what in ("control-dt", "all"):
        print("| control_dt (s) | MFPT torque+PD policy (steps) | built-in PD MFPT | ratio |")
        print("|---|---|---|---|")
        for row in control_dt_table():
            print(
                f"| {row['control_dt']:.3f} | {row['mfpt']:.2f} +- {row['sem']:.2f} "
                f"| {row['pd_mfpt']:.2f} | {row['ratio']:.3f} |"
            )
    if args.what in ("pd-hold", "all"):
        print("| dt = control_dt (s) | max |alpha, gamma, beta diff.| in the first 0.5 s (rad) |")
        print("|---|---|")
        for dt in (0.001, 0.0005, 0.00025, 0.000125):
            print(f"| {dt:.5f} | {pd_hold_difference(dt):.3e} |")


if __name__ == "__main__":
    main()
