"""A long direct Monte Carlo reference MFPT, to check the rare-event estimators where they are
otherwise checked only against each other (Model B at sigma 0.0125: MFPT about 5e5 steps, so
some 400 falls, 2e8 walking steps, take about 1.5 hours on 2 cores).

``python benchmarks/direct_reference.py --model B --sigma 0.0125 --budget-s 5400
[--seed 0] [--chunk 8] [--max-steps 4000000] [--out direct_B_0.0125.jsonl]
[--compare rare_seeds.jsonl ...]``

Episode ``j`` runs on stream ``(seed, j)`` (``_core.direct_episodes``, the path of
``mfpt(..., "direct")``), from the limit cycle, to a fall or ``--max-steps`` walking steps
(censored, never dropped). Resumable: every finished chunk of episodes is one line of ``--out``
(JSON), a rerun continues at the next episode, and the estimate depends only on the episodes
run, whatever the chunks or the thread count. ``--budget-s 0`` only summarises. ``--compare``
lists, for rare-event runs written by ``benchmarks/rare_seeds.py``, whether each interval covers
the direct value, next to its ``reliable`` flag.
"""

from __future__ import annotations

import argparse
import json
import math
import time
from pathlib import Path
from typing import Any

import numpy as np
from tqdm import tqdm

from headstab_gym import _core
from headstab_gym.mfpt import MfptResult


def _load(path: Path, repair: bool = False) -> list[dict[str, Any]]:
    """The JSON lines of ``path``. With ``repair``, a last line cut short (the run was killed
    while appending it) is dropped from the file, so that the next chunk appends cleanly."""
    if not path.exists():
        return []
    lines = [line for line in path.read_text().splitlines() if line.strip()]
    try:
        rows = [json.loads(line) for line in lines]
    except json.JSONDecodeError:
        if not repair:
            raise
        rows = [json.loads(line) for line in lines[:-1]]
        path.write_text("".join(line + "\n" for line in lines[:-1]))
    return rows


def _check_settings(chunks: list[dict[str, Any]], settings: dict[str, Any], path: Path) -> None:
    for c in chunks:
        old = {k: c[k] for k in settings}
        if old != settings:
            raise SystemExit(f"{path} holds episodes with other settings {old}; use another --out")


def estimate(chunks: list[dict[str, Any]], model: str, seed: int, sigma: float) -> MfptResult:
    """The direct estimate (mean, or the geometric MLE when any episode is censored) of every
    episode the file holds, in episode order."""
    chunks = sorted(chunks, key=lambda c: c["first"])
    steps = np.array([s for c in chunks for s in c["steps"]], dtype=np.uint64)
    reasons: list[str | None] = [r for c in chunks for r in c["reasons"]]
    wall = sum(c["wall_s"] for c in chunks)
    return MfptResult._from_core(_core.summarize_direct(steps, reasons, seed, sigma), model, wall)


def _log_se(ci95: tuple[float, float] | list[float]) -> float:
    """Standard error of ``ln MFPT`` read off a 95 % interval."""
    return (math.log(ci95[1]) - math.log(ci95[0])) / (2 * 1.96)


def compare(res: MfptResult, files: list[Path], model: str, sigma: float) -> str:
    """Each rare-event run of ``files`` at ``(model, sigma)`` against the direct value: whether
    its interval covers the direct estimate, and ``z``, the difference of the logs over both
    standard errors (the direct value has its own error, often larger than the run's); then the
    runs pooled (inverse-variance in ``ln MFPT``), Cochran's Q of their spread, and the pooled
    value's ``z`` against the direct one."""
    lo, hi = res.ci95
    ln_d, se_d = math.log(res.estimate), _log_se(res.ci95)
    out = [
        f"\nrare-event runs against direct {res.estimate:.4g} [{lo:.4g}, {hi:.4g}]\n",
        "| file | seed | options | estimate [95 %] | covers direct | z | reliable | wall (s) |",
        "|---|---|---|---|---|---|---|---|",
    ]
    ln_r, se_r = [], []
    for f in files:
        for r in _load(f):
            if r["model"] != model or abs(r["sigma"] - sigma) > 1e-12:
                continue
            rlo, rhi = r["ci95"]
            covers = rlo <= res.estimate <= rhi
            ln_r.append(math.log(r["estimate"]))
            se_r.append(_log_se(r["ci95"]))
            z = (ln_r[-1] - ln_d) / math.hypot(se_r[-1], se_d)
            out.append(
                f"| {f.name} | {r['seed']} | {json.dumps(r['options'])} | {r['estimate']:.3g} "
                f"[{rlo:.3g}, {rhi:.3g}] | {'yes' if covers else 'NO'} | {z:+.2f} | "
                f"{'yes' if r['reliable'] else 'no'} | {r['wall_time_s']:.0f} |"
            )
    if len(ln_r) >= 2:
        w = [1 / s**2 for s in se_r]
        m = sum(wi * x for wi, x in zip(w, ln_r, strict=True)) / sum(w)
        se_m = 1 / math.sqrt(sum(w))
        q = sum(wi * (x - m) ** 2 for wi, x in zip(w, ln_r, strict=True))
        z = (m - ln_d) / math.hypot(se_m, se_d)
        out.append(
            f"\n{len(ln_r)} runs pooled: {math.exp(m):.4g} (standard error of ln {se_m:.3f}), "
            f"Cochran's Q {q:.1f} on {len(ln_r) - 1} degrees of freedom; against direct: "
            f"z {z:+.2f}"
        )
    return "\n".join(out)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawTextHelpFormatter)
    ap.add_argument("--model", default="B", choices=["A", "B"])
    ap.add_argument("--sigma", type=float, required=True)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--budget-s", type=float, default=3600.0)
    ap.add_argument("--chunk", type=int, default=8, help="episodes per parallel call")
    ap.add_argument("--max-steps", type=int, default=4_000_000)
    ap.add_argument("--out", type=Path)
    ap.add_argument("--compare", type=Path, nargs="*", default=[])
    a = ap.parse_args()
    if a.chunk < 1 or a.max_steps < 1 or a.budget_s < 0 or not a.sigma > 0:
        raise SystemExit("--chunk and --max-steps must be >= 1, --budget-s >= 0, --sigma > 0")
    out = a.out or Path(f"direct_{a.model}_{a.sigma:g}.jsonl")
    settings = {"model": a.model, "sigma": a.sigma, "seed": a.seed, "max_steps": a.max_steps}
    chunks = _load(out, repair=True)
    _check_settings(chunks, settings, out)
    first = max((c["first"] + c["count"] for c in chunks), default=0)
    falls = sum(r is not None for c in chunks for r in c["reasons"])
    t0 = time.perf_counter()
    bar = tqdm(desc=f"direct {a.model} sigma={a.sigma:g}", unit="ep", initial=first)
    bar.set_postfix(falls=falls)
    while time.perf_counter() - t0 < a.budget_s:
        t = time.perf_counter()
        s, r = _core.direct_episodes(a.model, a.sigma, a.seed, first, a.chunk, a.max_steps, None)
        chunk = {
            **settings,
            "first": first,
            "count": a.chunk,
            "steps": [int(x) for x in s],
            "reasons": list(r),
            "wall_s": time.perf_counter() - t,
        }
        with out.open("a") as f:
            f.write(json.dumps(chunk) + "\n")
        chunks.append(chunk)
        first += a.chunk
        falls += sum(x is not None for x in r)
        bar.update(a.chunk)
        bar.set_postfix(falls=falls)
    bar.close()
    if not chunks:
        raise SystemExit(f"{out} holds no episodes yet")
    res = estimate(chunks, a.model, a.seed, a.sigma)
    lo, hi = res.ci95
    print(
        f"{a.model} sigma {a.sigma:g}: direct MFPT {res.estimate:.4g} [{lo:.4g}, {hi:.4g}] "
        f"(relative half-width {res.relative_ci:.3f}) from {res.episodes} episodes, "
        f"{res.falls} falls, {res.censored} censored, {res.total_steps:.3g} walking steps, "
        f"{res.wall_time_s:.0f} s of walking"
    )
    if a.compare:
        print(compare(res, a.compare, a.model, a.sigma))


if __name__ == "__main__":
    main()
