"""Seed-to-seed check of the rare-event MFPT: for each texture, five (``--seeds``) independent
runs of ``mfpt(model, sigma, "rare", seed=s, rel_ci=...)`` (the user's call), their intervals,
weight diagnostics (effective falls, Pareto tail index, largest weight's share) and wall times,
then whether the intervals overlap pairwise and whether ``reliable`` flagged the runs that
disagree with the others.

``python benchmarks/rare_seeds.py --model B --sigmas 0.0125,0.01 [--seeds 5 | --seed-list 0,4]
[--rel-ci 0.3] [--max-wall-s 600] [--out rare_seeds.jsonl]``

Resumable: every finished run is one line of ``--out`` (JSON), and a rerun skips the
(model, sigma, seed, rel_ci, max_wall_s, options) it already holds. ``--summary`` prints the table
of what the file holds without running anything.
"""

from __future__ import annotations

import argparse
import json
import math
import time
from pathlib import Path
from typing import Any

from headstab_gym.mfpt import mfpt


def _key(d: dict[str, Any]) -> tuple[Any, ...]:
    return (
        d["model"],
        d["sigma"],
        d["seed"],
        d["rel_ci"],
        d["max_wall_s"],
        json.dumps(d["options"], sort_keys=True),
    )


def _load(path: Path) -> list[dict[str, Any]]:
    if not path.exists():
        return []
    return [json.loads(line) for line in path.read_text().splitlines() if line.strip()]


def summary(rows: list[dict[str, Any]]) -> str:
    """A markdown table per (model, sigma, settings) with the pairwise-overlap verdict."""
    groups: dict[tuple[Any, ...], list[dict[str, Any]]] = {}
    for r in rows:
        groups.setdefault(_key(r)[:2] + _key(r)[3:], []).append(r)
    out = []
    for g, rs in sorted(groups.items(), key=lambda kv: (kv[0][0], -kv[0][1])):
        rs.sort(key=lambda r: r["seed"])
        out.append(f"\n{g[0]} sigma {g[1]} rel_ci {g[2]} max_wall_s {g[3]} options {g[4]}\n")
        out.append(
            "| seed | estimate [95 %] | rel. half-width | ESS | Pareto k | max share "
            "| reliable | wall (s) |"
        )
        out.append("|---|---|---|---|---|---|---|---|")
        for r in rs:
            d = r["diagnostics"]
            lo, hi = r["ci95"]
            out.append(
                f"| {r['seed']} | {r['estimate']:.3g} [{lo:.3g}, {hi:.3g}] | "
                f"{r['relative_ci']:.2f} | {d.get('ess_falls', math.nan):.0f} | "
                f"{d.get('pareto_k', math.nan):.2f} | {d.get('max_weight_share', math.nan):.3f} | "
                f"{'yes' if r['reliable'] else 'no'} | {r['wall_time_s']:.0f} |"
            )
        lo_max = max(r["ci95"][0] for r in rs)
        hi_min = min(r["ci95"][1] for r in rs)
        rel = [r for r in rs if r["reliable"]]
        verdict = "overlap pairwise" if lo_max <= hi_min else "do NOT overlap pairwise"
        out.append(
            f"\nall {len(rs)} intervals {verdict} (largest lower end {lo_max:.3g}, smallest "
            f"upper end {hi_min:.3g})"
        )
        if rel and len(rel) < len(rs):
            lo_r = max(r["ci95"][0] for r in rel)
            hi_r = min(r["ci95"][1] for r in rel)
            out.append(
                f"; the {len(rel)} reliable ones "
                + ("overlap pairwise" if lo_r <= hi_r else "do NOT overlap pairwise")
            )
    return "\n".join(out)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--model", default="B")
    ap.add_argument("--sigmas", default="0.0125,0.01")
    ap.add_argument("--seeds", type=int, default=5, help="seeds 0 .. SEEDS-1")
    ap.add_argument("--seed-list", default=None, help="comma-separated seeds (instead of --seeds)")
    ap.add_argument("--rel-ci", type=float, default=0.3)
    ap.add_argument("--max-wall-s", type=float, default=600.0)
    ap.add_argument("--options", default="{}", help="JSON of further mfpt() options")
    ap.add_argument("--out", default="rare_seeds.jsonl")
    ap.add_argument("--summary", action="store_true")
    a = ap.parse_args()
    out = Path(a.out)
    rows = _load(out)
    if not a.summary:
        done = {_key(r) for r in rows}
        options = json.loads(a.options)
        seeds = [int(s) for s in a.seed_list.split(",")] if a.seed_list else list(range(a.seeds))
        for sigma in (float(s) for s in a.sigmas.split(",")):
            for seed in seeds:
                row: dict[str, Any] = {
                    "model": a.model,
                    "sigma": sigma,
                    "seed": seed,
                    "rel_ci": a.rel_ci,
                    "max_wall_s": a.max_wall_s,
                    "options": options,
                }
                if _key(row) in done:
                    continue
                t = time.perf_counter()
                r = mfpt(
                    a.model,
                    sigma,
                    "rare",
                    seed=seed,
                    rel_ci=a.rel_ci,
                    max_wall_s=a.max_wall_s,
                    **options,
                )
                row.update(r.to_dict())
                row["wall_time_s"] = time.perf_counter() - t
                rows.append(row)
                with out.open("a") as f:
                    f.write(json.dumps(row) + "\n")
                d = r.diagnostics
                print(
                    f"{a.model} sigma {sigma} seed {seed}: {r.estimate:.3g} "
                    f"[{r.ci95[0]:.3g}, {r.ci95[1]:.3g}] ess {d.get('ess_falls', 0):.0f} "
                    f"k {d.get('pareto_k', math.nan):.2f} reliable {r.reliable} "
                    f"{row['wall_time_s']:.0f} s",
                    flush=True,
                )
    print(summary(rows))


if __name__ == "__main__":
    main()
