"""``headstab reproduce``: every table and figure of the paper, beside ours, in one directory.

Writes ``DIR/REPORT.md`` (the paper-vs-headstab table, the sensitivity table, the figures and
how they were made), ``DIR/results.json`` (one row ``{"id", "paper", "ours", "ci95", "unit",
"verdict", "explanation"}`` per number; ``paper`` and ``verdict`` are null where the paper prints
no number), PNG figures, CSV data and the random-gain sweeps as Parquet (``DIR/sweeps/``).

Presets (sample sizes in :data:`PRESETS`, stated in the report): ``smoke`` (CI, about a minute),
``quick`` (at most 15 minutes on 2 cores) and ``full`` (the paper's 2,270,600 gain
combinations). Every expensive result is kept on disk as it is finished (MFPT estimates in
``DIR/cache/``, sweep chunks in ``DIR/sweeps/``), so ``--resume`` continues an interrupted run
without recomputing anything.

The verdict rules are :data:`headstab_gym.reproduce.common.VERDICT_RULES`, beside the function
that applies them.
"""

from __future__ import annotations

import json
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

from headstab_gym import sweeps
from headstab_gym.reproduce.cart import _cart
from headstab_gym.reproduce.common import PRESETS, Context, Preset, Row, _json_default
from headstab_gym.reproduce.cycles import _energy, _limit_cycles
from headstab_gym.reproduce.mfpt_curve import _mfpt_curve
from headstab_gym.reproduce.random_gains import _sweeps
from headstab_gym.reproduce.report import _report
from headstab_gym.reproduce.sensitivity import _sensitivity

SECTIONS = ("limit_cycles", "energy", "cart", "mfpt", "sensitivity", "sweeps")


def run(
    out: str | Path,
    preset: str = "quick",
    *,
    backend: str = "local",
    address: str | None = None,
    workers: int | None = None,
    resume: bool = False,
    progress: bool = True,
) -> list[dict[str, Any]]:
    """Regenerate every table and figure into ``out``; returns the ``results.json`` rows.

    :param preset: ``"smoke"``, ``"quick"`` or ``"full"`` (:data:`PRESETS`).
    :param backend: ``"local"`` or ``"ray"`` for the sweeps (see :mod:`headstab_gym.sweeps`).
    :param address: Ray cluster address; None starts a local Ray instance.
    :param workers: CPUs of a local Ray instance.
    :param resume: continue a run already in ``out`` (finished results are reused).
    :raises ValueError: unknown preset or backend, or ``out`` holds a run and ``resume`` is off.
    """
    if preset not in PRESETS:
        raise ValueError(f"preset must be one of {tuple(PRESETS)}, got {preset!r}")
    if backend not in sweeps.BACKENDS:
        raise ValueError(f"backend must be one of {sweeps.BACKENDS}, got {backend!r}")
    outp = Path(out)
    if (outp / "cache").exists() and any((outp / "cache").iterdir()) and not resume:
        raise ValueError(
            f"{outp} already holds a reproduction run; pass --resume to continue it or choose "
            "another --out"
        )
    outp.mkdir(parents=True, exist_ok=True)
    ctx = Context(outp, PRESETS[preset], backend, address, workers, resume, progress)
    t0 = time.perf_counter()

    def timed(name: str, fn: Callable[[], Any]) -> Any:
        t = time.perf_counter()
        r = fn()
        ctx.timings[name] = time.perf_counter() - t
        return r

    timed("limit cycles", lambda: _limit_cycles(ctx))
    timed("energy", lambda: _energy(ctx))
    timed("cart", lambda: _cart(ctx))
    curve = timed("MFPT", lambda: _mfpt_curve(ctx))
    timed("sensitivity", lambda: _sensitivity(ctx, curve))
    stats = timed("sweeps", lambda: _sweeps(ctx))
    (outp / "timing.json").write_text(
        json.dumps({"sections": ctx.timings, "sweeps": stats}, indent=2, default=_json_default)
    )
    _report(ctx, time.perf_counter() - t0)
    return [r.to_dict() for r in ctx.rows]


__all__ = ["PRESETS", "Preset", "Row", "run"]
