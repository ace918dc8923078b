"""The leaderboard: MFPT of neck controllers against the paper's baselines, on the same terrain.

``headstab compare --policies agents/champion/policy.json --sigmas 0.02,0.03``

Every controller is scored at each texture with the same estimator and the same terrain streams:
episode ``j`` of every controller runs on the slopes of stream ``(seed, j)``, with ``seed`` the
leaderboard's held-out key (:data:`headstab_gym.streams.LEADERBOARD_SEED`) unless told otherwise.
At a texture, ``--method auto`` runs a short direct pilot of every controller and then uses the
direct estimator for all of them if each fits the time budget per cell, else the rare-event one
for all, unless a controller other than the built-in walkers takes part: the rare-event
estimators regenerate in the limit kernel of the paper's PD, which a learned gait seldom visits,
so their cost has no bound there, and ``auto`` stays direct. The direct estimator holds the budget
per cell: episodes are capped at ``max_steps`` walking steps (chosen from the pilot's speed so that
one chunk of episodes takes at most a quarter of the budget; capped episodes are censored, and the
estimate is the geometric MLE, total steps over falls, with its chi-square interval: with no fall
it is a lower bound, ``[lo, inf)``). Outputs: ``leaderboard.md`` (Markdown table),
``leaderboard.csv``, ``leaderboard.json`` and ``leaderboard.png`` (log-scale MFPT against
texture, one line per controller).

Controllers: ``B`` (the paper's PD head stabilization), ``A`` (rigid neck), ``zero`` (no neck
torque), ``tuned_pd`` (:class:`headstab_gym.policies.TunedPD`), and policy files
(``headstab-policy-v1``/``-v2``, learned networks or fixed laws), all evaluated natively.
"""

from __future__ import annotations

import csv
import json
import math
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from headstab_gym.export import NativePolicy
from headstab_gym.mfpt import MfptResult, direct_cap, mfpt
from headstab_gym.streams import LEADERBOARD_SEED

#: Labels of the built-in controllers.
BUILTIN_LABELS = {
    "B": "Model B (paper PD)",
    "tuned_pd": "tuned PD",
    "A": "Model A (rigid neck)",
    "zero": "zero neck torque",
}
#: The baselines every leaderboard shows by default, in order.
DEFAULT_BASELINES = ("B", "tuned_pd", "A", "zero")


@dataclass
class Controller:
    """One leaderboard entry: ``key`` (short name), ``label`` and what :func:`mfpt` evaluates."""

    key: str
    label: str
    target: Any


def controller(spec: str) -> Controller:
    """A built-in name (``B``, ``A``, ``zero``, ``tuned_pd``) or a policy file path."""
    if spec in ("B", "A", "zero"):
        return Controller(spec, BUILTIN_LABELS[spec], spec)
    if spec == "tuned_pd":
        from headstab_gym.policies import TunedPD

        return Controller(spec, BUILTIN_LABELS[spec], TunedPD())
    path = Path(spec)
    if not path.is_file():
        raise ValueError(f"controller {spec!r} is neither B, A, zero, tuned_pd nor a policy file")
    pol = NativePolicy.load(path)
    name = str(pol.meta.get("name") or (path.parent.name if path.stem == "policy" else path.stem))
    return Controller(name, str(pol.meta.get("label") or name), pol)


#: Built-in walkers, the only controllers the rare-event estimators are used for by ``auto``
#: (as in :func:`headstab_gym.mfpt.mfpt`).
KERNEL_WALKERS = ("A", "B", "zero")


def _pilot(c: Controller, sigma: float, seed: int) -> tuple[float, float]:
    """(MFPT estimate, seconds per walking step) from 64 direct episodes capped at 500 steps."""
    r = mfpt(c.target, sigma, "direct", episodes=64, max_steps=500, seed=seed)
    per_step = r.wall_time_s / max(r.total_steps, 1)
    est = r.estimate if math.isfinite(r.estimate) else math.inf
    return est, per_step


def score(
    controllers: list[Controller],
    sigmas: list[float],
    method: str = "auto",
    rel_ci: float = 0.1,
    budget_s: float = 120.0,
    seed: int = LEADERBOARD_SEED,
    progress: bool = True,
) -> list[dict[str, Any]]:
    """One row per (controller, sigma); at each sigma every controller uses the same estimator."""
    if method not in ("auto", "direct", "rare"):
        raise ValueError(f"method must be 'auto', 'direct' or 'rare', got {method!r}")
    if not (budget_s > 0):
        raise ValueError(f"budget_s must be > 0, got {budget_s}")
    falls_needed = math.ceil((1.96 / rel_ci) ** 2)
    rows: list[dict[str, Any]] = []
    for sigma in sigmas:
        chosen = method
        pilots = {c.key: _pilot(c, sigma, seed) for c in controllers} if method != "rare" else {}
        if method == "auto":
            fits = all(est * falls_needed * per <= budget_s for est, per in pilots.values())
            walkers_only = all(c.key in KERNEL_WALKERS for c in controllers)
            chosen = "direct" if fits or not walkers_only else "rare"
        results: dict[str, MfptResult] = {}
        caps: dict[str, int | None] = {}
        for c in controllers:
            t0 = time.perf_counter()
            if chosen == "direct":
                caps[c.key] = direct_cap(budget_s, pilots[c.key][1])
                r = mfpt(
                    c.target,
                    sigma,
                    "direct",
                    rel_ci=rel_ci,
                    seed=seed,
                    budget_s=budget_s,
                    max_steps=caps[c.key],
                    progress=progress,
                )
            else:
                caps[c.key] = None
                # one estimator for every controller at a texture: importance sampling (the
                # kick, mfpt's default for Model B at small sigma, evaluates Model B only)
                r = mfpt(
                    c.target,
                    sigma,
                    "rare",
                    rel_ci=rel_ci,
                    seed=seed,
                    progress=progress,
                    rare_method="is",
                )
            results[c.key] = r
            row = {
                "controller": c.key,
                "label": c.label,
                "sigma": sigma,
                "method": r.method,
                "mfpt": r.estimate,
                "ci_lo": r.ci95[0],
                "ci_hi": r.ci95[1],
                "episodes": r.episodes,
                "falls": r.falls,
                "censored": r.censored,
                "max_steps": caps[c.key],
                "reliable": r.reliable,
                "wall_s": time.perf_counter() - t0,
                "seed": seed,
            }
            rows.append(row)
            if progress:
                print(
                    f"{c.label:>28} sigma={sigma:.3f} MFPT {r.estimate:10.4g} "
                    f"[{r.ci95[0]:.4g}, {r.ci95[1]:.4g}] ({r.method}, {r.episodes} ep, "
                    f"{row['wall_s']:.1f} s)",
                    flush=True,
                )
        ref = results.get("B")
        for row in rows:
            if row["sigma"] == sigma:
                row["vs_B"] = row["mfpt"] / ref.estimate if ref is not None else None
                row["separated_from_B"] = (
                    None
                    if ref is None
                    else bool(row["ci_lo"] > ref.ci95[1] or row["ci_hi"] < ref.ci95[0])
                )
    return rows


def _ref(rows: list[dict[str, Any]], sigma: float) -> float | None:
    """Model B's MFPT at ``sigma`` among ``rows``, if present and finite."""
    for r in rows:
        if r["controller"] == "B" and r["sigma"] == sigma and math.isfinite(r["mfpt"]):
            return float(r["mfpt"])
    return None


def markdown(rows: list[dict[str, Any]]) -> str:
    """Controllers as rows, textures as columns: MFPT [95 % CI] (x Model B)."""
    sigmas = sorted({r["sigma"] for r in rows})
    keys: list[str] = []
    for r in rows:
        if r["controller"] not in keys:
            keys.append(r["controller"])
    label = {r["controller"]: r["label"] for r in rows}
    cell = {(r["controller"], r["sigma"]): r for r in rows}
    head = "| controller | " + " | ".join(f"sigma = {s:g}" for s in sigmas) + " |"
    lines = [head, "|---|" + "---|" * len(sigmas)]
    for k in keys:
        parts = []
        for s in sigmas:
            r = cell.get((k, s))
            if r is None:
                parts.append("")
                continue
            ratio = f" (x{r['vs_B']:.2f})" if r.get("vs_B") is not None and k != "B" else ""
            flag = "" if r["reliable"] else " (unreliable)"
            if math.isfinite(r["mfpt"]):
                parts.append(f"{r['mfpt']:.4g} [{r['ci_lo']:.4g}, {r['ci_hi']:.4g}]{ratio}{flag}")
            else:  # no fall within the budget: the interval's lower end is what is known
                lo_ratio = f" (> x{r['ci_lo'] / ref:.1f})" if (ref := _ref(rows, s)) else ""
                parts.append(f"> {r['ci_lo']:.4g} (no fall in {r['episodes']} ep){lo_ratio}")
        lines.append(f"| {label[k]} | " + " | ".join(parts) + " |")
    methods = sorted({(r["sigma"], r["method"]) for r in rows})
    lines.append("")
    lines.append(
        "MFPT = mean walking steps before a fall (95 % interval); estimator per texture: "
        + ", ".join(f"{s:g}: {m}" for s, m in methods)
        + f"; terrain seed {rows[0]['seed']} for every controller."
    )
    return "\n".join(lines) + "\n"


def plot(rows: list[dict[str, Any]], path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(6.4, 4.2))
    keys: list[str] = []
    for r in rows:
        if r["controller"] not in keys:
            keys.append(r["controller"])
    for k in keys:
        pts = sorted((r for r in rows if r["controller"] == k), key=lambda r: r["sigma"])
        fin = [p for p in pts if math.isfinite(p["mfpt"])]
        s = np.array([p["sigma"] for p in fin])
        m = np.array([p["mfpt"] for p in fin])
        lo = np.array([p["ci_lo"] for p in fin])
        hi = np.array([min(p["ci_hi"], 1e300) for p in fin])
        line = ax.errorbar(
            s, m, yerr=[m - lo, hi - m], marker="o", capsize=3, label=pts[0]["label"]
        )
        bounds = [p for p in pts if not math.isfinite(p["mfpt"])]
        if bounds:  # no fall seen: the lower end of the interval, drawn as an upward triangle
            ax.plot(
                [p["sigma"] for p in bounds],
                [p["ci_lo"] for p in bounds],
                linestyle="none",
                marker="^",
                markersize=9,
                color=line[0].get_color(),
            )
    ax.set_yscale("log")
    ax.set_xlabel("terrain texture sigma (rad)")
    ax.set_ylabel("MFPT (walking steps)")
    ax.set_title("Neck controllers on rough terrain (95 % intervals; ^: lower bound)")
    ax.grid(True, which="both", alpha=0.3)
    ax.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(path, dpi=150)
    plt.close(fig)


def write(rows: list[dict[str, Any]], out: Path) -> dict[str, Path]:
    """Write the table, CSV, JSON and plot into ``out``; returns their paths."""
    out.mkdir(parents=True, exist_ok=True)
    paths = {
        "md": out / "leaderboard.md",
        "csv": out / "leaderboard.csv",
        "json": out / "leaderboard.json",
        "png": out / "leaderboard.png",
    }
    paths["md"].write_text(markdown(rows))
    paths["json"].write_text(json.dumps(rows, indent=1))
    with open(paths["csv"], "w", newline="") as f:
        w = csv.DictWriter(f, fieldnames=list(rows[0].keys()))
        w.writeheader()
        w.writerows(rows)
    plot(rows, paths["png"])
    return paths


__all__ = ["DEFAULT_BASELINES", "Controller", "controller", "markdown", "score", "write"]
