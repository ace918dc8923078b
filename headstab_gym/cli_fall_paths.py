"""``headstab fall-paths``: which falls carry the rare-event MFPT's fall probability.

``headstab fall-paths --model B --sigma 0.0075 [--top 20] [--excursions 20000] [--seed 0]
[--proposal P] [--ladder-top S | --no-ladder] [--out DIR]``
    one importance-sampling run of ``excursions`` final excursions (``mfpt(..., "rare",
    excursions=..., record_falls=top)``) and its ``top`` heaviest falls, draw by draw:
    ``fall_paths.csv`` (one row per draw: rank, replicate, ``ln W``, share of ``p_f``, step,
    standardised draw, slope in rad, the draw's log likelihood ratio, the kernel distance of
    the state it was drawn in), ``fall_paths_by_kick.csv`` (the recorded falls binned by their
    largest draw, 0.5 std wide: how many falls each bin holds, its share of ``p_f`` and its
    effective falls), ``fall_paths.json`` (the whole result, and the bins under ``by_kick``)
    and ``fall_paths.png`` (the paths' draws aligned at their largest draw, shaded by weight;
    the cumulative share of ``p_f`` against rank; the bins' shares of the falls and of
    ``p_f``). When a few falls carry most of ``p_f`` (the result's ``pareto_k`` near or above
    0.7), their draws show the path the proposal under-samples, and the bins show where the
    proposal spends its falls against where ``p_f`` lies. With ``--top`` at least the run's
    falls, every fall is recorded and the bins cover the whole final sample.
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

#: Width of the largest-draw bins of ``fall_paths_by_kick.csv`` (std units).
KICK_BIN_STD: float = 0.5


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
    bins = by_kick(r)
    (out / "fall_paths.json").write_text(json.dumps({**r.to_dict(), "by_kick": bins}, indent=1))
    write_csv(r, out / "fall_paths.csv")
    write_bins(bins, out / "fall_paths_by_kick.csv")
    plot(r, bins, out / "fall_paths.png")
    print(summary(r, bins))
    print(
        f"wrote {out / 'fall_paths.csv'}, {out / 'fall_paths_by_kick.csv'}, "
        f"{out / 'fall_paths.json'} and {out / 'fall_paths.png'}"
    )
    return 0


def by_kick(r: MfptResult, width: float = KICK_BIN_STD) -> list[dict[str, float]]:
    """The recorded falls binned by their largest draw (``width`` std wide bins, empty ones
    left out): per bin its edges, the falls in it, their share of the recorded falls, their
    share of ``p_f`` and their Kish effective number ``(sum W)^2 / sum W^2``, both from the
    falls' ``weight_share`` (``W`` over a common sum; 0 where every share in the bin underflows
    to 0)."""
    acc: dict[int, list[float]] = {}
    for p in r.fall_paths:
        if not p["draws"]:
            continue
        a = acc.setdefault(math.floor(max(p["draws"]) / width), [0.0, 0.0, 0.0])
        a[0] += 1
        a[1] += p["weight_share"]
        a[2] += p["weight_share"] ** 2
    n = sum(a[0] for a in acc.values())
    return [
        {
            "kick_lo": b * width,
            "kick_hi": (b + 1) * width,
            "falls": int(a[0]),
            "share_of_falls": a[0] / n,
            "share_of_p_f": a[1],
            "effective_falls": a[1] * a[1] / a[2] if a[2] > 0 else 0.0,
        }
        for b, a in sorted(acc.items())
    ]


def write_bins(bins: list[dict[str, float]], path: Path) -> None:
    """One row per largest-draw bin."""
    keys = ["kick_lo", "kick_hi", "falls", "share_of_falls", "share_of_p_f", "effective_falls"]
    with open(path, "w", newline="") as f:
        w = csv.DictWriter(f, fieldnames=keys)
        w.writeheader()
        w.writerows(bins)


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


def summary(r: MfptResult, bins: list[dict[str, float]]) -> str:
    """The estimate, its weight diagnostics, the heaviest falls and the largest-draw bins."""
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
    recorded = sum(b["falls"] for b in bins)
    of = "every fall" if recorded >= r.falls else f"the {recorded} heaviest of {r.falls} falls"
    lines.append(f"{of}, by largest draw (std): falls, % of them, % of p_f, effective falls")
    # the bins above the last one with 0.1 % of p_f are printed as one row (the CSV has them)
    heavy = [i for i, b in enumerate(bins) if b["share_of_p_f"] >= 1e-3]
    last = heavy[-1] if heavy else len(bins) - 1
    for b in bins[: last + 1]:
        lines.append(
            f"  [{b['kick_lo']:5.1f}, {b['kick_hi']:5.1f})  {b['falls']:7d}"
            f"  {100 * b['share_of_falls']:6.1f}  {100 * b['share_of_p_f']:6.1f}"
            f"  {b['effective_falls']:8.1f}"
        )
    rest = bins[last + 1 :]
    if rest:
        lines.append(
            f"  [{rest[0]['kick_lo']:5.1f}, {rest[-1]['kick_hi']:5.1f})"
            f"  {sum(b['falls'] for b in rest):7d}"
            f"  {100 * sum(b['share_of_falls'] for b in rest):6.1f}"
            f"  {100 * sum(b['share_of_p_f'] for b in rest):6.1f}  (in {len(rest)} bins)"
        )
    return "\n".join(lines)


def plot(r: MfptResult, bins: list[dict[str, float]], path: Path) -> None:
    """The paths' draws aligned at their largest draw (darker: heavier), the cumulative share
    of ``p_f`` against rank, and the largest-draw bins' shares of the falls and of ``p_f``."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, (ax, ax2, ax3) = plt.subplots(
        1, 3, figsize=(14, 4), gridspec_kw={"width_ratios": [2, 1, 1]}
    )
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
    mid = [0.5 * (b["kick_lo"] + b["kick_hi"]) for b in bins]
    wd = 0.4 * KICK_BIN_STD
    ax3.bar([m - wd / 2 for m in mid], [b["share_of_falls"] for b in bins], wd, label="falls")
    ax3.bar([m + wd / 2 for m in mid], [b["share_of_p_f"] for b in bins], wd, label="p_f")
    ax3.set_xlabel("largest draw of the fall (std)")
    ax3.set_ylabel("share")
    ax3.set_title("where the falls are, where p_f is")
    ax3.legend()
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)
