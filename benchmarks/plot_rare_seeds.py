"""Plot the seed-to-seed runs of ``benchmarks/rare_seeds.py`` (its JSON-lines file): for each
texture the MFPT of every seed with its 95 % interval (filled marker: ``reliable``; open:
flagged), divided by the median of that texture's seeds (the MFPTs span twenty decades), with
each texture's median and wall times in the labels. With ``--baseline``, a second file's runs
(other settings, e.g. an earlier default) beside them in another colour, divided by the same
median, so that the shift between the two shows.

``python benchmarks/plot_rare_seeds.py [--jsonl docs/figures/kick_seeds_b.jsonl] [--out
docs/figures/kick_seeds_b.png] [--baseline docs/figures/kick_seeds_b_height_margin.jsonl]
[--labels "trough and height margins,height margin only"]``
"""

from __future__ import annotations

import argparse
import json
from collections import defaultdict
from pathlib import Path
from typing import Any


def load(path: Path) -> list[dict[str, Any]]:
    """The file's runs, one JSON object per line."""
    return [json.loads(line) for line in path.read_text().splitlines() if line.strip()]


def _by_sigma(rows: list[dict[str, Any]]) -> dict[float, list[dict[str, Any]]]:
    groups: dict[float, list[dict[str, Any]]] = defaultdict(list)
    for r in rows:
        groups[r["sigma"]].append(r)
    for rs in groups.values():
        rs.sort(key=lambda r: r["seed"])
    return groups


def _median(rs: list[dict[str, Any]]) -> float:
    return sorted(r["estimate"] for r in rs)[len(rs) // 2]


def plot(
    rows: list[dict[str, Any]],
    out: Path,
    baseline: list[dict[str, Any]] | None = None,
    labels: tuple[str, str] = ("", ""),
) -> None:
    """MFPT against texture, seeds side by side, error bars the 95 % intervals; the baseline's
    runs (if any) to the right of each texture's, in a second colour."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib.lines import Line2D

    main = _by_sigma(rows)
    base = _by_sigma(baseline or [])
    sigmas = sorted(main)
    fig, ax = plt.subplots(figsize=(7.5 if base else 7.0, 4.4))
    sets = [(main, "C0", 0.0 if not base else -0.2)] + ([(base, "C1", 0.2)] if base else [])
    width = 0.6 if not base else 0.35
    for i, sigma in enumerate(sigmas):
        med = _median(main[sigma])
        for groups, color, shift in sets:
            rs = groups.get(sigma, [])
            n = len(rs)
            for j, r in enumerate(rs):
                x = i + shift + width * (j - (n - 1) / 2) / max(n, 1)
                lo, hi = (v / med for v in r["ci95"])
                est = r["estimate"] / med
                ax.errorbar(
                    [x],
                    [est],
                    yerr=[[est - lo], [hi - est]],
                    marker="o",
                    color=color,
                    mfc=color if r["reliable"] else "white",
                    capsize=2,
                )
    ticks = []
    for sigma in sigmas:
        walls = [r["wall_time_s"] for r in main[sigma]]
        ticks.append(
            f"{sigma:g}\nmedian {_median(main[sigma]):.3g}\n{min(walls):.0f}-{max(walls):.0f} s"
        )
    ax.set_xticks(range(len(sigmas)), ticks)
    ax.set_yscale("log")
    ax.set_xlabel("sigma (rad); wall time per run, 2 cores")
    ax.set_ylabel("MFPT / median of the seeds, 95 % interval")
    models = sorted({r["model"] for r in rows})
    methods = sorted({r.get("method", "?") for r in rows})
    ax.set_title(f"Model {', '.join(models)}: seeds side by side ({', '.join(methods)})")
    handles = [
        Line2D([], [], marker="o", color="gray", linestyle="", label="reliable"),
        Line2D([], [], marker="o", color="gray", mfc="white", linestyle="", label="flagged"),
    ]
    if base:
        for (_, color, _), label in zip(sets, labels, strict=True):
            handles.append(Line2D([], [], marker="o", color=color, linestyle="", label=label))
    ax.legend(handles=handles, fontsize=8, loc="best")
    fig.tight_layout()
    out.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(out, dpi=120)
    plt.close(fig)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--jsonl", type=Path, default=Path("docs/figures/kick_seeds_b.jsonl"))
    ap.add_argument("--out", type=Path, default=Path("docs/figures/kick_seeds_b.png"))
    ap.add_argument("--baseline", type=Path, default=None)
    ap.add_argument("--labels", default="these runs,baseline")
    args = ap.parse_args()
    rows = load(args.jsonl)
    baseline = load(args.baseline) if args.baseline else None
    first, _, second = args.labels.partition(",")
    plot(rows, args.out, baseline, (first, second))
    n_base = f" beside {len(baseline)} baseline runs" if baseline else ""
    print(f"wrote {args.out} ({len(rows)} runs{n_base})")


if __name__ == "__main__":
    main()
