"""What a neck controller does with the head: neck and head angles and torques, against Model B.

    python agents/posture.py --policies agents/champion/policy.json --sigma 0.03 --json posture.json

Each controller walks ``--episodes`` episodes of up to ``--steps`` walking steps through
``HeadStabWalker-v0`` (a policy file with the settings it was trained with; Model B as the
zero action of the set-point mode, which is the paper's PD exactly) on the leaderboard's terrain
streams. Recorded at every heel strike (the post-impact state the policy decides from): the
absolute neck and head angles ``gamma``, ``beta`` and the trunk angle ``alpha`` (rad, from the
vertical, positive leaning forward, MODEL.md section 2), and the neck and head torques the env
reports for the step (``info["neck_torques"]``, N m, applied at the start of the step, just after
the impact, where the set-point controllers' torques peak). Printed: the 1st, 50th and 99th
percentiles and the largest magnitude of each, per controller; ``--json`` writes them.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path
from typing import Any

import numpy as np

from headstab_gym.envs.walker import HeadStabWalkerEnv
from headstab_gym.export import NativePolicy
from headstab_gym.streams import LEADERBOARD_SEED

#: Indices of alpha, gamma, beta in the observation (q = phi, l_p, theta, alpha, gamma, beta).
ANGLES = {"alpha": 3, "gamma": 4, "beta": 5}


def walk(policy: NativePolicy | None, sigma: float, episodes: int, steps: int) -> dict[str, Any]:
    """Angles at heel strikes and step torques of ``policy`` (None: Model B)."""
    if policy is None:
        kw: dict[str, Any] = {"act_at": "heel_strike"}
    else:
        kw = dict(policy.env_kwargs)
    kw.update(terrain_sigma=sigma, max_walking_steps=steps)
    env = HeadStabWalkerEnv(**kw)
    rec: dict[str, list[float]] = {k: [] for k in (*ANGLES, "tau_neck", "tau_head")}
    walked = []
    for ep in range(episodes):
        # episode ep of the seed's stream: seeded once, later resets continue the stream
        obs, info = env.reset(seed=LEADERBOARD_SEED) if ep == 0 else env.reset()
        done = False
        while not done:
            for k, i in ANGLES.items():
                rec[k].append(float(obs[i]))
            act = np.zeros(env.action_space.shape, np.float32) if policy is None else policy(obs)
            obs, _, term, trunc, info = env.step(act)
            tau = info.get("neck_torques")
            if tau is not None:
                rec["tau_neck"].append(float(tau[0]))
                rec["tau_head"].append(float(tau[1]))
            done = term or trunc
        walked.append(int(info["walking_steps"]))
    out: dict[str, Any] = {"episodes": episodes, "mean_steps_walked": float(np.mean(walked))}
    for k, v in rec.items():
        a = np.asarray(v)
        if a.size:
            p1, p50, p99 = np.percentile(a, [1, 50, 99])
            out[k] = {"p1": p1, "p50": p50, "p99": p99, "max_abs": float(np.abs(a).max())}
    return out


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(
        description=__doc__.split("\n\n")[0],
        formatter_class=argparse.ArgumentDefaultsHelpFormatter,
    )
    ap.add_argument("--policies", required=True, help="comma-separated policy files")
    ap.add_argument("--sigma", type=float, default=0.03)
    ap.add_argument("--episodes", type=int, default=20)
    ap.add_argument("--steps", type=int, default=200, help="walking steps per episode at most")
    ap.add_argument("--json", default=None)
    args = ap.parse_args(argv)
    rows = {"Model B (paper PD)": walk(None, args.sigma, args.episodes, args.steps)}
    for p in [p for p in args.policies.split(",") if p]:
        rows[p] = walk(NativePolicy.load(p), args.sigma, args.episodes, args.steps)
    for name, r in rows.items():
        print(f"{name}  (mean walking steps {r['mean_steps_walked']:.1f} of {args.steps})")
        for k in (*ANGLES, "tau_neck", "tau_head"):
            if k in r:
                s = r[k]
                unit = "N m" if k.startswith("tau") else "rad"
                print(
                    f"  {k:>8} p1 {s['p1']:8.3f}  p50 {s['p50']:8.3f}  p99 {s['p99']:8.3f}"
                    f"  max|.| {s['max_abs']:8.3f} {unit}"
                )
    if args.json:
        Path(args.json).write_text(json.dumps(rows, indent=1))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
