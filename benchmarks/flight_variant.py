"""MFPT under the flight-phase variant against the pinned contract and lift-off-as-a-fall
(MODEL.md section 5), direct Monte Carlo on the same terrain streams (episode i on stream
(seed, i) in all three), with the flight statistics.

    python benchmarks/flight_variant.py [--episodes-a 4000] [--episodes-b 2000] [--out FILE]
"""

from __future__ import annotations

import argparse
import json
import time
from typing import Any

from headstab_gym import _core
from headstab_gym.mfpt import mfpt

CASES = [("A", 0.01), ("A", 0.02), ("A", 0.03), ("B", 0.02), ("B", 0.03)]


def _cell(r: Any) -> str:
    lo, hi = r.ci95
    return f"{r.estimate:.4g} [{lo:.4g}, {hi:.4g}]"


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--episodes-a", type=int, default=4000)
    ap.add_argument("--episodes-b", type=int, default=2000)
    ap.add_argument("--max-steps", type=int, default=200_000)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--out", default=None)
    a = ap.parse_args()
    rows = []
    print(
        "| model, σ | episodes | pinned (contract) | flight phase | lift-off as fall | lift-offs "
        "per step | mean / max flight (ms) | ended by (a) old toe / (b) heel strike / fall | "
        "(a) re-pinned still lengthening | wall pinned / flight (s) |"
    )
    print("|---|---|---|---|---|---|---|---|---|---|")
    for model, sigma in CASES:
        n = a.episodes_a if model == "A" else a.episodes_b
        t0 = time.perf_counter()
        pinned = mfpt(model, sigma, "direct", seed=a.seed, episodes=n, max_steps=a.max_steps)
        t1 = time.perf_counter()
        flight = _core.flight_phase_mfpt(
            model, sigma, "direct", seed=a.seed, episodes=n, max_steps=a.max_steps
        )
        t2 = time.perf_counter()
        lift = _core.liftoff_fall_mfpt(
            model, sigma, "direct", seed=a.seed, episodes=n, max_steps=a.max_steps
        )
        d = flight.diagnostics
        lo = d["flight_liftoffs"]
        row = {
            "model": model,
            "sigma": sigma,
            "episodes": n,
            "pinned": [pinned.estimate, *pinned.ci95],
            "flight": [flight.estimate, *flight.ci95],
            "liftoff_fall": [lift.estimate, *lift.ci95],
            "flight_fall_reasons": flight.fall_reasons,
            "pinned_fall_reasons": pinned.fall_reasons,
            "diagnostics": {k: v for k, v in d.items() if k.startswith("flight_")},
            "wall_pinned_s": t1 - t0,
            "wall_flight_s": t2 - t1,
        }
        rows.append(row)
        pc = f"{pinned.estimate:.4g} [{pinned.ci95[0]:.4g}, {pinned.ci95[1]:.4g}]"
        print(
            f"| {model}, {sigma} | {n} | {pc} | {_cell(flight)} | {_cell(lift)} | "
            f"{d['flight_liftoffs_per_step']:.3g} ({int(lo)}) | "
            f"{1e3 * d['flight_time_mean_s']:.3g} / {1e3 * d['flight_time_max_s']:.3g} | "
            f"{int(d['flight_ended_old_toe'])} / {int(d['flight_ended_heel_strike'])} / "
            f"{int(d['flight_ended_fall'])} | {int(d['flight_repinned_extending'])} | "
            f"{t1 - t0:.0f} / {t2 - t1:.0f} |",
            flush=True,
        )
    if a.out:
        with open(a.out, "w") as f:
            json.dump(rows, f, indent=1)


if __name__ == "__main__":
    main()
