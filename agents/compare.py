"""Baseline-versus-policy robustness: MFPT of learned neck controllers against the paper's PD.

    python agents/compare.py --policies runs/ppo/policy.json --sigmas 0.02,0.03,0.04

Every walker is measured with the same estimator and seed at each texture: Model B with the
paper's PD ("B"), the rigid neck ("A"), no neck torque ("zero"), and each exported policy
(evaluated natively at core speed). Writes ``compare.csv``, ``compare.json`` and a log-scale
plot with 95 % interval bars to ``--out``.
"""

from __future__ import annotations

import argparse
import csv
import json
from pathlib import Path

from headstab_gym.cli_mfpt import _plot, parse_sigmas
from headstab_gym.mfpt import METHODS, mfpt


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--policies", default="", help="comma-separated policy.json files")
    ap.add_argument("--baselines", default="B,A,zero")
    ap.add_argument("--sigmas", type=parse_sigmas, default=parse_sigmas("0.02,0.03,0.04"))
    ap.add_argument("--method", choices=METHODS, default="auto")
    ap.add_argument("--rel-ci", type=float, default=0.1)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--out", default="results/compare")
    args = ap.parse_args(argv)
    targets = [t for t in args.baselines.split(",") if t] + [
        p for p in args.policies.split(",") if p
    ]
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    rows = []
    for t in targets:
        for s in args.sigmas:
            r = mfpt(t, s, args.method, rel_ci=args.rel_ci, seed=args.seed, progress=True)
            d = r.to_dict()
            d["target"] = Path(t).stem if t.endswith(".json") else t
            rows.append(d)
            print(
                f"{d['target']:>12} sigma={s:.3f} MFPT {r.estimate:10.4g} "
                f"[{r.ci95[0]:.4g}, {r.ci95[1]:.4g}] ({r.method}, {r.wall_time_s:.1f} s)"
            )
    (out / "compare.json").write_text(json.dumps(rows, indent=1))
    with open(out / "compare.csv", "w", newline="") as f:
        w = csv.writer(f)
        w.writerow(["target", "sigma", "method", "mfpt", "ci_lo", "ci_hi", "episodes", "falls"])
        for d in rows:
            w.writerow(
                [
                    d["target"],
                    d["sigma"],
                    d["method"],
                    d["estimate"],
                    d["ci95"][0],
                    d["ci95"][1],
                    d["episodes"],
                    d["falls"],
                ]
            )
    _plot(rows, out / "compare.png")
    print(f"wrote {out}/compare.csv, compare.json, compare.png")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
