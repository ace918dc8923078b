"""Plot the seed-to-seed runs of ``benchmarks/rare_seeds.py`` (its JSON-lines file): for each
texture the MFPT of every seed with its 95 % interval (filled marker: ``reliable``; open:
flagged), divided by the median of that texture's seeds (the MFPTs span twenty decades), with
each texture's median and wall times in the labels.

``python benchmarks/plot_rare_seeds.py [--jsonl docs/figures/kick_seeds_b.jsonl] [--out
docs/figures/kick_seeds_b.png]``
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


def plot(rows: list[dict[str, Any]], out: Path) -> None:
    """MFPT against texture, seeds side by side, error bars the 95 % intervals."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    groups: dict[tuple[str, float], list[dict[str, Any]]] = defaultdict(list)
    for r in rows:
        groups[(r["model"], r["sigma"])].append(r)
    sigmas = sorted({s for _, s in groups})
    fig, ax = plt.subplots(figsize=(7.0, 4.2))
    for i, sigma in enumerate(sigmas):
        for model, s in groups:
            if s != sigma:
                continue
            rs = sorted(groups[(model, s)], key=lambda r: r["seed"])
            n = len(rs)
            med = sorted(r["estimate"] for r in rs)[n // 2]
            for j, r in enumerate(rs):
                x = i + 0.6 * (j - (n - 1) / 2) / max(n, 1)
                lo, hi = (v / med for v in r["ci95"])
                est = r["estimate"] / med
                ax.errorbar(
                    [x],
                    [est],
                    yerr=[[est - lo], [hi - est]],
                    marker="o",
                    color="C0",
                    mfc="C0" if r["reliable"] else "white",
                    capsize=2,
                )
    labels = []
    for sigma in sigmas:
        runs = [r for (m, s), rs in groups.items() if s == sigma for r in rs]
        walls = [r["wall_time_s"] for r in runs]
        med = sorted(r["estimate"] for r in runs)[len(runs) // 2]
        labels.append(f"{sigma:g}\nmedian {med:.3g}\n{min(walls):.0f}-{max(walls):.0f} s")
    ax.set_xticks(range(len(sigmas)), labels)
    ax.set_yscale("log")
    ax.set_xlabel("sigma (rad); wall time per run, 2 cores")
    ax.set_ylabel("MFPT / median of the seeds, 95 % interval")
    models = sorted({m for m, _ in groups})
    methods = sorted({r.get("method", "?") for r in rows})
    ax.set_title(f"Model {', '.join(models)}: seeds side by side ({', '.join(methods)})")
    fig.tight_layout()
    out.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(out, dpi=120)
    plt.close(fig)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--jsonl", type=Path, default=Path("docs/figures/kick_seeds_b.jsonl"))
    ap.add_argument("--out", type=Path, default=Path("docs/figures/kick_seeds_b.png"))
    args = ap.parse_args()
    rows = load(args.jsonl)
    plot(rows, args.out)
    print(f"wrote {args.out} ({len(rows)} runs)")


if __name__ == "__main__":
    main()
