"""``headstab mfpt`` and ``headstab mfpt-curve``: robustness on rough terrain.

``headstab mfpt --model A|B|zero|PATH --sigma 0.02 [--method auto|direct|renewal|rare]
[--rel-ci 0.1] [--seed 0] [--json F]``
    one MFPT estimate with its 95 % interval, episodes, falls, censoring, steps and wall time.
``headstab mfpt-curve --sigmas 0.005:0.05:10 --models A,B [--out DIR]``
    MFPT against the terrain texture for several walkers: ``mfpt_curve.csv``, ``.json`` and a
    log-scale plot with interval bars (the paper's Fig. PlotIdeal). Finished points are kept in
    the JSON file, so an interrupted run resumes where it stopped.
"""

from __future__ import annotations

import argparse
import csv
import json
import math
from pathlib import Path
from typing import Any

import numpy as np

from headstab_gym.mfpt import METHODS, MfptResult, mfpt


def parse_sigmas(text: str) -> list[float]:
    """``"a:b:n"`` (n values from a to b, log-spaced when ``--log``) or a comma list."""
    if ":" in text:
        parts = text.split(":")
        if len(parts) != 3:
            raise argparse.ArgumentTypeError(f"expected START:STOP:COUNT, got {text!r}")
        a, b, n = float(parts[0]), float(parts[1]), int(parts[2])
        if not (0 <= a < b and n >= 2):
            raise argparse.ArgumentTypeError(f"need 0 <= START < STOP and COUNT >= 2: {text!r}")
        return [float(x) for x in np.linspace(a, b, n)]
    try:
        vals = [float(x) for x in text.split(",") if x.strip()]
    except ValueError as e:
        raise argparse.ArgumentTypeError(str(e)) from e
    if not vals or any(not (math.isfinite(v) and v >= 0) for v in vals):
        raise argparse.ArgumentTypeError(f"sigmas must be finite and >= 0: {text!r}")
    return vals


def _print(r: MfptResult) -> None:
    lo, hi = r.ci95
    print(f"target       {r.target}")
    print(f"sigma        {r.sigma:g} rad")
    print(f"method       {r.method}")
    print(
        f"MFPT         {r.estimate:.6g} steps  (95% CI {lo:.6g} .. {hi:.6g}, ±{r.relative_ci:.1%})"
    )
    print(f"episodes     {r.episodes}   falls {r.falls}   censored {r.censored}")
    if not r.reliable:
        print("warning      the estimator's diagnostics flag this interval as unreliable")
    print(f"steps        {r.total_steps} simulated in {r.wall_time_s:.2f} s")
    print("fall reasons " + ", ".join(f"{k}: {v}" for k, v in r.fall_reasons.items()))
    for n in r.notes:
        print(f"note         {n}")


def run_mfpt(args: argparse.Namespace) -> int:
    r = mfpt(
        args.model,
        args.sigma,
        args.method,
        rel_ci=args.rel_ci,
        seed=args.seed,
        episodes=args.episodes,
        max_steps=args.max_steps,
        progress=not args.quiet,
    )
    _print(r)
    if args.json:
        Path(args.json).write_text(json.dumps(r.to_dict(), indent=2))
        print(f"wrote {args.json}")
    return 0


def _plot(rows: list[dict[str, Any]], path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(6.4, 4.2))
    for model in sorted({r["target"] for r in rows}):
        pts = sorted((r for r in rows if r["target"] == model), key=lambda r: r["sigma"])
        s = np.array([p["sigma"] for p in pts])
        m = np.array([p["estimate"] for p in pts])
        lo = np.array([p["ci95"][0] for p in pts])
        hi = np.array([p["ci95"][1] for p in pts])
        label = {"A": "Model A (rigid neck)", "B": "Model B (head stabilization)"}.get(model, model)
        bars = ax.errorbar(s, m, yerr=[m - lo, hi - m], marker="o", capsize=3, label=label)
        bad = np.array([not p.get("reliable", True) for p in pts])
        if bad.any():  # hollow markers: the estimator's diagnostics flag the interval
            ax.plot(s[bad], m[bad], "o", mfc="white", mec=bars.lines[0].get_color(), ms=9)
    ax.set_yscale("log")
    ax.set_xlabel("terrain texture sigma (rad)")
    ax.set_ylabel("MFPT (steps)")
    ax.set_title("Mean first passage time against ground texture (hollow: unreliable)")
    ax.grid(True, which="both", alpha=0.3)
    ax.legend()
    fig.tight_layout()
    fig.savefig(path, dpi=150)
    plt.close(fig)


def run_curve(args: argparse.Namespace) -> int:
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    jpath = out / "mfpt_curve.json"
    rows: list[dict[str, Any]] = json.loads(jpath.read_text()) if jpath.exists() else []
    done = {(r["target"], round(r["sigma"], 12), r["method_requested"]) for r in rows}
    models = [m.strip() for m in args.models.split(",") if m.strip()]
    todo = [(m, s) for m in models for s in args.sigmas]
    try:
        from tqdm.auto import tqdm

        it = tqdm(todo, desc="mfpt-curve", unit="point")
    except ImportError:  # pragma: no cover
        it = todo
    for model, sigma in it:
        if (model, round(sigma, 12), args.method) in done:
            continue
        r = mfpt(model, sigma, args.method, rel_ci=args.rel_ci, seed=args.seed)
        d = r.to_dict()
        d["method_requested"] = args.method
        rows.append(d)
        jpath.write_text(json.dumps(rows, indent=1))  # checkpoint after every point
    rows = [
        r
        for r in rows
        if r["target"] in models and any(abs(r["sigma"] - s) < 1e-12 for s in args.sigmas)
    ]
    with open(out / "mfpt_curve.csv", "w", newline="") as f:
        w = csv.writer(f)
        w.writerow(
            [
                "target",
                "sigma",
                "method",
                "mfpt",
                "ci_lo",
                "ci_hi",
                "episodes",
                "falls",
                "censored",
                "total_steps",
                "wall_time_s",
            ]
        )
        for r in sorted(rows, key=lambda r: (r["target"], r["sigma"])):
            w.writerow(
                [
                    r["target"],
                    r["sigma"],
                    r["method"],
                    r["estimate"],
                    r["ci95"][0],
                    r["ci95"][1],
                    r["episodes"],
                    r["falls"],
                    r["censored"],
                    r["total_steps"],
                    r["wall_time_s"],
                ]
            )
            print(
                f"{r['target']:>6} sigma={r['sigma']:.4f}  MFPT {r['estimate']:12.5g}  "
                f"[{r['ci95'][0]:.4g}, {r['ci95'][1]:.4g}]  ({r['method']})"
            )
    _plot(rows, out / "mfpt_curve.png")
    print(f"wrote {out / 'mfpt_curve.csv'}, {jpath} and {out / 'mfpt_curve.png'}")
    return 0


def add_parsers(sub: Any) -> None:
    m = sub.add_parser("mfpt", help="mean first passage time on rough terrain")
    m.add_argument("--model", default="B", help="A, B, zero, or an exported policy file")
    m.add_argument("--sigma", type=float, default=0.02, help="terrain texture (rad)")
    m.add_argument("--method", choices=METHODS, default="auto")
    m.add_argument("--rel-ci", type=float, default=0.1, help="target relative 95%% half-width")
    m.add_argument("--seed", type=int, default=0)
    m.add_argument("--episodes", type=int, default=None)
    m.add_argument("--max-steps", type=int, default=1_000_000)
    m.add_argument("--json", default=None, help="write the result here")
    m.add_argument("--quiet", action="store_true", help="no progress bar")
    c = sub.add_parser("mfpt-curve", help="MFPT against sigma for several walkers, with a plot")
    c.add_argument("--sigmas", type=parse_sigmas, default=parse_sigmas("0.005:0.05:10"))
    c.add_argument("--models", default="A,B")
    c.add_argument("--method", choices=METHODS, default="auto")
    c.add_argument("--rel-ci", type=float, default=0.2)
    c.add_argument("--seed", type=int, default=0)
    c.add_argument("--out", default="results/mfpt_curve")
