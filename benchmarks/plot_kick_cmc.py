"""Plot the kick conditional Monte Carlo's measurements (``docs/figures/kick_cmc_b.csv``,
written from the runs of ``cargo run --release --example kick_cmc``; docs/MODEL.md section 9):
the per-excursion fall probability against the scan's cell width, one panel per texture, one
line per clearance threshold ``theta_c`` (colour; green: ``theta_c`` 0.1 with the edge search,
red: with its Lipschitz rule too),
seed (marker) and blind-tail share (dashed), with 95 % error bars.

``python benchmarks/plot_kick_cmc.py [--csv docs/figures/kick_cmc_b.csv] [--out
docs/figures/kick_cmc_b.png]``

Under the contract's ``theta_c`` = 0.1 rad the estimate rises as the cell narrows (the fall
slivers of the scuff rule enter the scan); with the edge search (``edge_tol`` > 0), which
follows the slivers however narrow, it does not move, and neither does it under 0.2 rad.
"""

from __future__ import annotations

import argparse
import csv
from collections import defaultdict
from pathlib import Path


def load(path: Path) -> list[dict[str, float]]:
    """The CSV's rows, numbers as floats (the model column dropped)."""
    with path.open(newline="") as f:
        return [{k: float(v) for k, v in row.items() if k != "model"} for row in csv.DictReader(f)]


def plot(rows: list[dict[str, float]], out: Path) -> None:
    """One panel per texture: ``p_f`` against the cell width, error bars 1.96 se."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    sigmas = sorted({r["sigma"] for r in rows})
    fig, axes = plt.subplots(1, len(sigmas), figsize=(4.2 * len(sigmas), 3.6), squeeze=False)
    for ax, sigma in zip(axes[0], sigmas, strict=True):
        Key = tuple[float, float, float, float, float]
        lines: dict[Key, list[dict[str, float]]] = defaultdict(list)
        for r in rows:
            if r["sigma"] == sigma:
                key = (
                    r["theta_c"],
                    r["seed"],
                    r.get("tail_share", 0.0),
                    r.get("edge_tol", 0.0),
                    r.get("lipschitz", 0.0),
                )
                lines[key].append(r)
        for (theta_c, seed, tail, edge, lip), pts in sorted(lines.items()):
            pts.sort(key=lambda r: r["cell_std"])
            x = [r["cell_std"] for r in pts]
            y = [r["p_f"] for r in pts]
            err = [r["p_f"] * r["rel_half_width"] for r in pts]
            ax.errorbar(
                x,
                y,
                yerr=err,
                marker="o" if seed == 1 else "s",
                color="C3" if lip > 0 else "C2" if edge > 0 else "C0" if theta_c < 0.15 else "C1",
                linestyle="--" if tail > 0 else "-",
                capsize=3,
                label=f"theta_c {theta_c:g}, seed {seed:g}"
                + (f", tail {tail:g}" if tail else "")
                + (f", edge search {edge:g}" if edge else "")
                + (f", Lipschitz {lip:g}" if lip else ""),
            )
        ax.set_xscale("log")
        ax.set_xticks([0.0125, 0.025, 0.05, 0.1], ["0.0125", "0.025", "0.05", "0.1"])
        ax.minorticks_off()
        ax.set_yscale("log")
        ax.set_xlabel("scan cell (std)")
        ax.set_ylabel("p_f per excursion")
        ax.set_title(f"Model B, sigma {sigma:g}")
        ax.legend(fontsize=7)
    fig.tight_layout()
    out.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(out, dpi=120)
    plt.close(fig)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--csv", type=Path, default=Path("docs/figures/kick_cmc_b.csv"))
    ap.add_argument("--out", type=Path, default=Path("docs/figures/kick_cmc_b.png"))
    args = ap.parse_args()
    rows = load(args.csv)
    plot(rows, args.out)
    print(f"wrote {args.out} ({len(rows)} runs)")


if __name__ == "__main__":
    main()
