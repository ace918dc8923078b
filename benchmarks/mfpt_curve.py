"""The MFPT curve of Models A and B against terrain texture with 95 % intervals (the paper's
Fig. PlotIdeal with error bars), through the user's call ``mfpt(model, sigma, "auto")``.

``python benchmarks/mfpt_curve.py [--sigmas 0.005,...,0.05] [--rel-ci 0.3] [--budget-s 240]
[--max-total-s 3600] [--out mfpt_curve]``

Writes ``OUT/points.jsonl`` (one finished estimate per line), ``OUT/mfpt_curve.csv`` and
``OUT/mfpt_curve.png``; intervals that the estimator flags unreliable (``MfptResult.reliable``)
are drawn hollow. Resumable: a rerun keeps the points the file holds (same settings) and
computes the rest; ``--max-total-s`` stops starting new points once it is spent (rerun to go
on), and Ctrl-C loses at most the point in progress.
"""

from __future__ import annotations

import argparse
import csv
import json
import math
import time
from pathlib import Path
from typing import Any

from tqdm import tqdm

from headstab_gym.mfpt import mfpt

SIGMAS = "0.005,0.0075,0.01,0.0125,0.015,0.02,0.03,0.04,0.05"


def _key(d: dict[str, Any]) -> tuple[Any, ...]:
    return (d["model"], d["sigma"], d["rel_ci"], d["budget_s"], d["seed"])


def plot(points: list[dict[str, Any]], path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(6.5, 4.2))
    for model, color in (("A", "tab:red"), ("B", "tab:blue")):
        pts = sorted((p for p in points if p["model"] == model), key=lambda p: p["sigma"])
        pts = [p for p in pts if math.isfinite(p["estimate"])]
        if not pts:
            continue
        xs = [p["sigma"] for p in pts]
        ys = [p["estimate"] for p in pts]
        ax.plot(xs, ys, color=color, lw=1, alpha=0.6)
        for p in pts:
            lo, hi = p["ci95"]
            e = p["estimate"]
            ax.errorbar(
                [p["sigma"]],
                [e],
                yerr=[[e - lo], [(hi if math.isfinite(hi) else e) - e]],
                color=color,
                marker="o",
                mfc=color if p["reliable"] else "white",
                capsize=3,
                ls="none",
            )
        ax.plot([], [], color=color, marker="o", label=f"Model {model}")
    ax.plot([], [], color="gray", marker="o", mfc="white", ls="none", label="flagged unreliable")
    ax.set_yscale("log")
    ax.set_xlabel("texture σ (rad)")
    ax.set_ylabel("MFPT (steps)")
    ax.grid(alpha=0.3, which="both")
    ax.legend()
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--models", default="A,B")
    ap.add_argument("--sigmas", default=SIGMAS)
    ap.add_argument("--rel-ci", type=float, default=0.3)
    ap.add_argument("--budget-s", type=float, default=240.0, help="max_wall_s of each point")
    ap.add_argument("--max-total-s", type=float, default=3600.0)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--out", default="mfpt_curve")
    a = ap.parse_args()
    out = Path(a.out)
    out.mkdir(parents=True, exist_ok=True)
    store = out / "points.jsonl"
    points = (
        [json.loads(line) for line in store.read_text().splitlines() if line.strip()]
        if store.exists()
        else []
    )
    done = {_key(p) for p in points}
    todo = [
        (m, float(s))
        for m in a.models.split(",")
        for s in a.sigmas.split(",")
        if (m, float(s), a.rel_ci, a.budget_s, a.seed) not in done
    ]
    t0 = time.perf_counter()
    bar = tqdm(todo, desc="MFPT curve", unit="pt")
    for model, sigma in bar:
        if time.perf_counter() - t0 > a.max_total_s:
            bar.write(f"--max-total-s {a.max_total_s:g} spent; rerun to compute the rest")
            break
        bar.set_postfix(model=model, sigma=sigma)
        r = mfpt(model, sigma, "auto", rel_ci=a.rel_ci, max_wall_s=a.budget_s, seed=a.seed)
        p = r.to_dict()
        p.update(model=model, sigma=sigma, rel_ci=a.rel_ci, budget_s=a.budget_s, seed=a.seed)
        points.append(p)
        with store.open("a") as f:
            f.write(json.dumps(p) + "\n")
        bar.write(
            f"{model} sigma {sigma}: {r.estimate:.4g} [{r.ci95[0]:.4g}, {r.ci95[1]:.4g}] "
            f"{r.method} reliable={r.reliable} {r.wall_time_s:.0f} s"
        )
    bar.close()
    mine = [
        p
        for p in points
        if (p["rel_ci"], p["budget_s"], p["seed"]) == (a.rel_ci, a.budget_s, a.seed)
    ]
    with (out / "mfpt_curve.csv").open("w", newline="") as f:
        w = csv.writer(f)
        w.writerow(["model", "sigma", "mfpt", "ci_lo", "ci_hi", "method", "reliable", "wall_s"])
        for p in sorted(mine, key=lambda p: (p["model"], p["sigma"])):
            w.writerow(
                [
                    p["model"],
                    p["sigma"],
                    p["estimate"],
                    *p["ci95"],
                    p["method"],
                    p["reliable"],
                    round(p["wall_time_s"], 1),
                ]
            )
    plot(mine, out / "mfpt_curve.png")
    print(f"wrote {out}/mfpt_curve.csv and {out}/mfpt_curve.png ({len(mine)} points)")


if __name__ == "__main__":
    main()
