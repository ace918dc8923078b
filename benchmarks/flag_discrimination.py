"""Does ``reliable`` flag the rare-event runs that miss? Where direct Monte Carlo can check them
(Model B at sigma 0.02 or 0.0175), many short runs of the user's rare-event call, each against a
direct reference much tighter than they are, sorted into a 2 x 2 table: covering or missing the
reference, flagged or not; then each rule of ``MfptResult.reliable`` (``RELIABILITY_RULES``)
on its own.

``python benchmarks/flag_discrimination.py --model B --sigma 0.02 --seeds 200
[--options '{"excursions": 1000, "pilot": 300}'] [--reference-episodes 16000]
[--out flag_discrimination]``

Runs are kept short (``--options``: a fixed sample, small pilots) so that some of their intervals
miss: at the estimator's default sizes they cover at about the nominal rate (tests/
test_calibration.py) and a table of rare misses says little. A run *misses* when its 95 %
interval excludes the reference estimate (the reference's own relative half-width is printed;
it should be several times below the runs'). If the diagnostic works, misses are far more
frequent among flagged runs than among reliable ones, and the reliable runs miss at about the
nominal 5 %.

The reference is ``mfpt(model, sigma, "direct", episodes=E, seed=99, max_steps=1_000_000)``,
the calibration test's. Resumable: the reference is kept in ``--out``/reference.json and every
finished run is one line of ``--out``/runs.jsonl (a rerun skips the seeds it holds, for the same
model, sigma and options). Writes ``--out``/flag_discrimination.{md,csv,png} (the CSV: one row
a run, its interval, flags and whether it misses).
"""

from __future__ import annotations

import argparse
import csv
import json
import math
from pathlib import Path
from typing import Any

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
from tqdm import tqdm  # noqa: E402

from headstab_gym.mfpt import (  # noqa: E402
    MAX_PARETO_K,
    MIN_ESS,
    RELIABILITY_RULES,
    mfpt,
    unreliable_because,
)


def _load(path: Path) -> list[dict[str, Any]]:
    """The runs in ``path``; a last line cut short by a kill (no newline) is dropped from the
    file, so that its seed reruns and the next run appends cleanly."""
    if not path.exists():
        return []
    text = path.read_text()
    if text and not text.endswith("\n"):
        text = text[: text.rfind("\n") + 1]
        path.write_text(text)
    return [json.loads(line) for line in text.splitlines() if line.strip()]


def reference(out: Path, model: str, sigma: float, episodes: int) -> dict[str, Any]:
    """The direct reference (computed once, then read back from ``out``/reference.json)."""
    path = out / "reference.json"
    key = {"model": model, "sigma": sigma, "episodes": episodes, "seed": 99}
    if path.exists():
        ref = json.loads(path.read_text())
        if all(ref.get(k) == v for k, v in key.items()):
            return ref
    print(f"direct reference: {episodes} episodes of {model} at sigma {sigma} ...", flush=True)
    r = mfpt(model, sigma, "direct", episodes=episodes, seed=99, max_steps=1_000_000)
    if r.censored:
        raise SystemExit(f"the reference has {r.censored} censored episodes; raise max_steps")
    ref = {**key, "estimate": r.estimate, "ci95": list(r.ci95), "relative_ci": r.relative_ci}
    path.write_text(json.dumps(ref, indent=1) + "\n")
    return ref


def table(ref: dict[str, Any], rows: list[dict[str, Any]]) -> str:
    """The 2 x 2 table and the rules one by one, as markdown."""
    x = ref["estimate"]
    miss = [not (r["ci95"][0] <= x <= r["ci95"][1]) for r in rows]
    rel = [bool(r["reliable"]) for r in rows]
    n = len(rows)

    def frac(k: int, m: int) -> str:
        return f"{k}/{m} ({100 * k / m:.0f} %)" if m else "0/0"

    hw = sorted(r["relative_ci"] for r in rows)
    out = [
        f"reference (direct, {ref['episodes']} episodes, seed 99): {x:.4g} "
        f"[{ref['ci95'][0]:.4g}, {ref['ci95'][1]:.4g}], relative half-width "
        f"{ref['relative_ci']:.3f}; the {n} runs' median {hw[n // 2]:.3f}\n",
        "| | covers | misses | miss rate |",
        "|---|---|---|---|",
    ]
    for label, want in (("reliable", True), ("flagged", False)):
        idx = [i for i in range(n) if rel[i] == want]
        k = sum(miss[i] for i in idx)
        out.append(f"| {label} | {len(idx) - k} | {k} | {frac(k, len(idx))} |")
    k_all = sum(miss)
    out.append(f"| all | {n - k_all} | {k_all} | {frac(k_all, n)} |")
    out += [
        "",
        "| rule | runs it flags | misses it flags | miss rate among them |",
        "|---|---|---|---|",
    ]
    failed = [unreliable_because(r["diagnostics"]) for r in rows]
    for name in RELIABILITY_RULES:
        idx = [i for i in range(n) if name in failed[i]]
        k = sum(miss[i] for i in idx)
        out.append(f"| {name} | {len(idx)} | {frac(k, k_all)} | {frac(k, len(idx))} |")
    return "\n".join(out)


def write_csv(ref: dict[str, Any], rows: list[dict[str, Any]], path: Path) -> None:
    """One row a run: its interval, weight diagnostics, ``reliable`` and whether it misses."""
    x = ref["estimate"]
    with path.open("w", newline="") as f:
        w = csv.writer(f)
        w.writerow(
            ["seed", "estimate", "ci_low", "ci_high", "relative_ci", "ess_falls", "pareto_k"]
            + ["reliable", "misses", "reference"]
        )
        for r in rows:
            d = r["diagnostics"]
            lo, hi = r["ci95"]
            w.writerow(
                [r["seed"], r["estimate"], lo, hi, r["relative_ci"], d.get("ess_falls")]
                + [d.get("pareto_k"), int(bool(r["reliable"])), int(not lo <= x <= hi), x]
            )


def plot(ref: dict[str, Any], rows: list[dict[str, Any]], path: Path, title: str) -> None:
    """Each run's log error against its effective falls and Pareto k, flagged runs hollow."""
    x = ref["estimate"]
    fig, axes = plt.subplots(1, 2, figsize=(10, 4), sharey=True)
    for ax, key, label in (
        (axes[0], "ess_falls", "effective falls"),
        (axes[1], "pareto_k", "Pareto k of the fall weights"),
    ):
        for want, face in ((True, "C0"), (False, "none")):
            pts = [r for r in rows if bool(r["reliable"]) == want]
            missing = [not (r["ci95"][0] <= x <= r["ci95"][1]) for r in pts]
            for m, edge in ((False, "C0"), (True, "C3")):
                sel = [r for r, mm in zip(pts, missing, strict=True) if mm == m]
                ax.scatter(
                    [r["diagnostics"].get(key, math.nan) for r in sel],
                    [math.log(r["estimate"] / x) for r in sel],
                    facecolors=face if face == "none" else edge,
                    edgecolors=edge,
                    s=18,
                    label=f"{'reliable' if want else 'flagged'}, "
                    f"{'misses' if m else 'covers'} ({len(sel)})",
                )
        ax.axhline(0.0, color="k", lw=0.8)
        ax.set_xlabel(label)
    axes[0].axvline(MIN_ESS, color="grey", ls="--", lw=0.8)
    axes[0].set_xscale("log")
    axes[1].axvline(MAX_PARETO_K, color="grey", ls="--", lw=0.8)
    axes[0].set_ylabel("ln(estimate / direct)")
    axes[0].legend(fontsize=7)
    fig.suptitle(title, fontsize=9)
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--model", default="B", choices=["A", "B"])
    ap.add_argument("--sigma", type=float, default=0.02)
    ap.add_argument("--seeds", type=int, default=200)
    ap.add_argument("--options", default='{"excursions": 1000, "pilot": 300}')
    ap.add_argument("--reference-episodes", type=int, default=16000)
    ap.add_argument("--out", type=Path, default=Path("flag_discrimination"))
    a = ap.parse_args()
    if a.seeds < 1 or a.reference_episodes < 1 or not a.sigma > 0:
        raise SystemExit("--seeds and --reference-episodes must be >= 1, --sigma > 0")
    options = json.loads(a.options)
    if not isinstance(options, dict):
        raise SystemExit("--options must be a JSON object of mfpt() options")
    a.out.mkdir(parents=True, exist_ok=True)
    ref = reference(a.out, a.model, a.sigma, a.reference_episodes)
    runs_path = a.out / "runs.jsonl"
    same = {"model": a.model, "sigma": a.sigma, "options": options}
    rows = [r for r in _load(runs_path) if all(r.get(k) == v for k, v in same.items())]
    done = {r["seed"] for r in rows}
    todo = [s for s in range(a.seeds) if s not in done]
    for seed in tqdm(todo, desc=f"{a.model} sigma {a.sigma}", unit="run"):
        r = mfpt(a.model, a.sigma, "rare", seed=seed, **options)
        row = {**same, "seed": seed, **r.to_dict()}
        rows.append(row)
        with runs_path.open("a") as f:
            f.write(json.dumps(row) + "\n")
    rows = sorted((r for r in rows if r["seed"] < a.seeds), key=lambda r: r["seed"])
    title = f"Model {a.model}, sigma {a.sigma}, mfpt(..., 'rare', {json.dumps(options)})"
    text = f"{title}\n\n{table(ref, rows)}\n"
    (a.out / "flag_discrimination.md").write_text(text)
    write_csv(ref, rows, a.out / "flag_discrimination.csv")
    plot(ref, rows, a.out / "flag_discrimination.png", title)
    print(text)
    print(f"wrote {a.out}/flag_discrimination.{{md,csv,png}}, runs in {runs_path}")


if __name__ == "__main__":
    main()
