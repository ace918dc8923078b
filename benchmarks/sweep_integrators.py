"""The random-gain sweep (MODEL.md section 11) under the default ``auto`` integrator and the
paper's RK4 at 1 ms, each against fine RK4 (0.25 ms) on the same samples and terrain streams.

The sweep's gains range from a quarter to 3x the paper's (``sweep_gain_ranges``), where the
integrators' accuracy was otherwise measured at the paper's gains only. Per integrator: how many
samples get fine RK4's viability verdict and fall step for Models A and B, how many viable
samples fall at fine RK4's step in the rough-terrain robustness episode, and the samples per
second (one process, all cores).

``python benchmarks/sweep_integrators.py [--n 400] [--out sweep_integrators.json]``
"""

from __future__ import annotations

import argparse
import json
import time

import numpy as np

from headstab_gym import _core
from headstab_gym._core import WalkerParams

SCHEMES = {
    "rk4_fine": {"integrator": "rk4", "dt": 2.5e-4},
    "rk4_1ms": {"integrator": "rk4"},
    "auto": {"integrator": "auto"},
}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--n", type=int, default=400, help="samples")
    ap.add_argument("--episodes", type=int, default=1, help="robustness episodes per sample")
    ap.add_argument("--max-steps", type=int, default=5000)
    ap.add_argument("--out", default="sweep_integrators.json")
    a = ap.parse_args()
    opts = {"robustness": True, "sigma": 0.03, "episodes": a.episodes, "max_steps": a.max_steps}
    cols: dict[str, dict[str, np.ndarray]] = {}
    wall: dict[str, float] = {}
    for name, kw in SCHEMES.items():
        t = time.perf_counter()
        cols[name] = _core.sweep_evaluate(0, a.n, opts, WalkerParams(**kw))
        wall[name] = time.perf_counter() - t
        print(f"{name}: {a.n} samples in {wall[name]:.1f} s", flush=True)
    ref = cols["rk4_fine"]
    out = []
    for name in ("rk4_1ms", "auto"):
        c = cols[name]
        row: dict[str, object] = {"scheme": name, "samples": a.n, "wall_s": wall[name]}
        row["samples_per_s"] = a.n / wall[name]
        row["speedup_vs_rk4_1ms"] = wall["rk4_1ms"] / wall[name]
        for m in "AB":
            via = ref[f"viable_{m}"]
            row[f"viable_{m}_fine"] = int(via.sum())
            row[f"same_viability_{m}"] = int((c[f"viable_{m}"] == via).sum())
            row[f"same_flat_steps_{m}"] = int((c[f"steps_{m}"] == ref[f"steps_{m}"]).sum())
            both = via & c[f"viable_{m}"]
            rf, rc = ref[f"robust_{m}"][both], c[f"robust_{m}"][both]
            row[f"robust_compared_{m}"] = int(both.sum())
            row[f"same_robust_steps_{m}"] = int((rf == rc).sum())
            row[f"mean_robust_{m}"] = float(np.mean(rc)) if both.any() else float("nan")
            row[f"mean_robust_{m}_fine"] = float(np.mean(rf)) if both.any() else float("nan")
        out.append(row)
        print(json.dumps(row), flush=True)
    with open(a.out, "w") as f:
        json.dump(out, f, indent=1)


if __name__ == "__main__":
    main()
