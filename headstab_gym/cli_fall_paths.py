"""``headstab fall-paths``: which falls carry the rare-event MFPT's fall probability.

``headstab fall-paths --model B --sigma 0.0075 [--top 20] [--excursions 20000] [--seed 0]
[--proposal P] [--ladder-top S | --no-ladder] [--out DIR]``
    one importance-sampling run of ``excursions`` final excursions (``mfpt(..., "rare",
    excursions=..., record_falls=top)``) and its ``top`` heaviest falls, draw by draw:
    ``fall_paths.csv`` (one row per draw: rank, replicate, ``ln W``, share of ``p_f``, step,
    standardised draw, slope in rad, the draw's log likelihood ratio, the kernel distance of
    the state it was drawn in), ``fall_paths.json`` (the whole result) and ``fall_paths.png``
    (the paths' draws aligned at their largest draw, shaded by weight, and the cumulative share
    of ``p_f`` against rank). When a few falls carry most of ``p_f`` (the result's
    ``pareto_k`` near or above 0.7), their draws show the path the proposal under-samples.
"""

from __future__ import annotations

import argparse
import csv
import json
import math
from pathlib import Path
from typing import Any

from headstab_gym import _core
from headstab_gym import cli_types as ct
from headstab_gym.cli_mfpt import add_is_options, is_options
from headstab_gym.mfpt import MfptResult, mfpt

#: Largest ``--top``: the core's bound on recorded falls.
MAX_TOP: int = _core.IS_MAX_RECORD_FALLS


def top_count(text: str) -> int:
    """A number of falls to record, 1 to ``MAX_TOP``."""
    v = ct.positive_int(text)
    if v > MAX_TOP:
        raise argparse.ArgumentTypeError(f"at most {MAX_TOP} falls are recorded, got {v}")
    return v


def add_parser(sub: Any) -> None:
    fmt = argparse.ArgumentDefaultsHelpFormatter
    p = sub.add_parser(
        "fall-paths",
        help="the heaviest falls of a rare-event MFPT run, draw by draw, with a plot",
        formatter_class=fmt,
    )
    p.add_argument("--model", choices=["A", "B"], default="B", help="built-in walker")
    p.add_argument("--sigma", type=ct.sigma, default=0.0075, help="terrain texture (rad)")
    p.add_argument("--top", type=top_count, default=20, help="heaviest falls kept")
    p.add_argument(
        "--excursions", type=ct.positive_int, default=20_000, help="final excursions of the run"
    )
    p.add_argument("--seed", type=ct.nonneg_int, default=0, help="run seed")
    add_is_options(p)
    p.add_argument("--out", type=ct.out_dir, default="results/fall_paths", help="output directory")
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    p.set_defaults(method="rare")  # the estimator, for is_options


def run(args: argparse.Namespace) -> int:
    r = mfpt(
        args.model,
        args.sigma,
        "rare",
        seed=args.seed,
        progress=not args.quiet,
        excursions=args.excursions,
        record_falls=args.top,
        **is_options(args),
    )
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    (out / "fall_paths.json").write_text(json.dumps(r.to_dict(), indent=1))
    write_csv(r, out / "fall_paths.csv")
    plot(r, out / "fall_paths.png")
    print(summary(r))
    print(f"wrote {out / 'fall_paths.csv'}, {out / 'fall_paths.json'} and {out / 'fall_paths.png'}")
    return 0


def write_csv(r: MfptResult, path: Path) -> None:
    """One row per draw of every recorded fall."""
    with open(path, "w", newline="") as f:
        w = csv.writer(f)
        w.writerow(
            [
                "rank",
                "replicate",
                "log_weight",
                "weight_share",
                "step",
                "draw",
                "slope_rad",
                "log_ratio",
                "kernel_distance",
            ]
        )
        for rank, p in enumerate(r.fall_paths):
            dist = p["kernel_distance"]
            for i, (e, lr) in enumerate(zip(p["draws"], p["log_ratios"], strict=True)):
                w.writerow(
                    [
                        rank,
                        p["replicate"],
                        p["log_weight"],
                        p["weight_share"],
                        i,
                        e,
                        r.sigma * e,
                        lr,
                        dist[i] if i < len(dist) else "",
                    ]
                )


def summary(r: MfptResult) -> str:
    """The estimate, its weight diagnostics and the heaviest falls in one table."""
    d = r.diagnostics
    paths = r.fall_paths
    lines = [
        f"{r.target} sigma={r.sigma:g}: MFPT {r.estimate:.4g} [{r.ci95[0]:.4g}, {r.ci95[1]:.4g}]"
        f"  {r.falls} falls, {d.get('ess_falls', math.nan):.1f} effective, "
        f"pareto_k {d.get('pareto_k', math.nan):.2f}, reliable {r.reliable}",
        f"the {len(paths)} heaviest falls carry "
        f"{100 * sum(p['weight_share'] for p in paths):.1f} % of p_f",
        "rank  share %   ln W   steps  largest draw (std)  draws around it (std)",
    ]
    for rank, p in enumerate(paths[:10]):
        e = p["draws"]
        k = max(range(len(e)), key=lambda i: e[i]) if e else 0
        around = " ".join(f"{x:+.2f}" for x in e[max(0, k - 3) : k + 4])
        lines.append(
            f"{rank:4d}  {100 * p['weight_share']:7.3f}  {p['log_weight']:6.1f}  {p['steps']:6d}"
            f"  {e[k] if e else math.nan:18.2f}  {around}"
        )
    return "\n".join(lines)


def plot(r: MfptResult, path: Path) -> None:
    """The paths' draws aligned at their largest draw (darker: heavier), and the cumulative
    share of ``p_f`` against rank."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, (ax, ax2) = plt.subplots(1, 2, figsize=(10, 4), gridspec_kw={"width_ratios": [2, 1]})
    paths = r.fall_paths
    top = paths[0]["log_weight"] if paths else 0.0
    for p in reversed(paths):  # the heaviest drawn last, on top
        e = p["draws"]
        if not e:
            continue
        k = max(range(len(e)), key=lambda i: e[i])
        shade = max(0.05, math.exp((p["log_weight"] - top) / 4))
        ax.plot(
            [i - k for i in range(len(e))],
            e,
            "-o",
            ms=2.5,
            lw=0.8,
            color=(0.1, 0.2, 0.6, min(1.0, shade)),
        )
    ax.axhline(0, color="0.6", lw=0.5)
    ax.set_xlim(-8, 8)
    ax.set_xlabel("draw index relative to the largest draw")
    ax.set_ylabel("standardised slope draw e (slope = sigma e)")
    ax.set_title(f"Model {r.target}, sigma {r.sigma:g}: the {len(paths)} heaviest falls")
    cum, total = [], 0.0
    for p in paths:
        total += p["weight_share"]
        cum.append(total)
    ax2.plot(range(1, len(cum) + 1), cum, "-o", ms=3)
    ax2.set_ylim(0, 1)
    ax2.set_xlabel("rank")
    ax2.set_ylabel("cumulative share of p_f")
    ax2.set_title(f"pareto_k {r.diagnostics.get('pareto_k', math.nan):.2f}")
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)
