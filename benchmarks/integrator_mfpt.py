"""MFPT of Models A and B under the paper's RK4 at 1 ms, Rosenbrock-W and the default ``auto``
scheme, direct estimator on the same terrain streams, with the wall time of each.

``python benchmarks/integrator_mfpt.py [--episodes 2000] [--out integrator_mfpt.json]``
(about 3 minutes on 2 cores): the table of docs/MODEL.md section 8.
"""

from __future__ import annotations

import argparse
import json
import time

from headstab_gym._core import WalkerParams
from headstab_gym.mfpt import mfpt

INTEGRATORS = ("rk4", "rosenbrock_w", "auto")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--episodes", type=int, default=2000)
    ap.add_argument("--seed", type=int, default=2024)
    ap.add_argument("--out", default="integrator_mfpt.json")
    a = ap.parse_args()
    rows = []
    for model in ("A", "B"):
        for sigma in (0.02, 0.03):
            for integ in INTEGRATORS:
                t = time.perf_counter()
                r = mfpt(
                    model,
                    sigma,
                    "direct",
                    episodes=a.episodes,
                    seed=a.seed,
                    max_steps=200_000,
                    params=WalkerParams(integrator=integ),
                )
                row = {
                    "model": model,
                    "sigma": sigma,
                    "integrator": integ,
                    "estimate": r.estimate,
                    "ci95": list(r.ci95),
                    "censored": r.censored,
                    "steps": r.total_steps,
                    "wall_s": time.perf_counter() - t,
                }
                rows.append(row)
                print(json.dumps(row), flush=True)
    with open(a.out, "w") as f:
        json.dump(rows, f, indent=1)


if __name__ == "__main__":
    main()
