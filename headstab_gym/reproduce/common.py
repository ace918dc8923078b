"""Shared pieces of ``headstab reproduce``: presets, the paper's printed numbers, the verdict
rule, result rows and the run context."""

from __future__ import annotations

import csv
import hashlib
import json
import math
import os
from collections.abc import Callable
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any

import numpy as np

SIGMAS = (0.01, 0.02, 0.03, 0.05)
SENSITIVITY_SIGMAS = (0.01, 0.02, 0.03)
#: The paper's "several million" steps (Model B at sigma = 0.01), read as this interval.
SEVERAL_MILLION = (1e6, 1e7)
#: The window (s) over which the paper's cart power curves are integrated: "after 0.5 seconds
#: the cart has almost no need for power" (its Fig. linearcartpower shows the continuous part).
CART_WINDOW_S = 0.5


@dataclass(frozen=True)
class Preset:
    """Sample sizes of one run.

    :param viability: random-gain samples of the viability sweep (paper: 2,270,600).
    :param robustness: samples of the robustness sweep (its first samples are the viability
        sweep's; paper: 7713 low-energy samples viable for both walkers, about 45,600 drawn).
    :param robust_max_steps: cap of a robustness episode (censored beyond).
    :param robust_episodes: robustness episodes per viable sample and model.
    :param rel_ci: requested relative half-width of the MFPT intervals.
    :param max_wall_s: time budget of one rare-event MFPT estimate.
    :param rare_excursions: excursions of the first importance-sampling attempt.
    :param sensitivity_sigmas: textures of the sensitivity table.
    :param rare_method: rare-event method of the MFPT estimates (``None``: ``mfpt``'s default,
        :func:`headstab_gym.mfpt.default_rare_method`: the kick's conditional Monte Carlo for
        Model B at sigma <= 0.01, 5-10 minutes a point at its default sample). The smoke and
        quick presets name importance sampling, whose sample ``rare_excursions`` sizes.
    """

    name: str
    viability: int
    robustness: int
    robust_max_steps: int
    robust_episodes: int
    rel_ci: float
    max_wall_s: float
    rare_excursions: int
    sensitivity_sigmas: tuple[float, ...] = SENSITIVITY_SIGMAS
    mfpt_sigmas: tuple[float, ...] = SIGMAS
    rare_method: str | None = None


PRESETS: dict[str, Preset] = {
    "smoke": Preset(
        "smoke",
        48,
        16,
        300,
        1,
        0.5,
        5.0,
        300,
        sensitivity_sigmas=(0.03,),
        mfpt_sigmas=(0.03,),
        rare_method="is",
    ),
    "quick": Preset("quick", 3000, 600, 5000, 1, 0.25, 10.0, 1000, rare_method="is"),
    "full": Preset("full", 2_270_600, 45_600, 100_000, 4, 0.1, 600.0, 10_000),
}

# --------------------------------------------------------------------------------------------
# The paper's numbers (where it prints them)

PAPER_SHARES = {
    # viability, all 2,270,600 combinations
    "viability.none": 1_121_695 / 2_270_600,
    "viability.both": 523_867 / 2_270_600,
    "viability.B_only": 482_781 / 2_270_600,
    "viability.A_only": 142_257 / 2_270_600,
    # v_ref < 2 m/s: 1,445,360 combinations
    "viability.low.both": 383_930 / 1_445_360,
    "viability.low.B_only": 312_286 / 1_445_360,
    "viability.low.A_only": 27_774 / 1_445_360,
}
PAPER_ROBUSTNESS = {
    "robustness.low.A": 167.0,
    "robustness.low.B": 754.0,
    "robustness.low.B_better_share": 0.58,
    "robustness.high.A": 10537.0,
    "robustness.high.B": 222.0,
}


#: How a number is marked "agree" (applied by :func:`_verdict`, quoted in the report).
VERDICT_RULES = (
    "limit-cycle entries and the step-length ratio agree within 5 %; the cart numbers within "
    "10 %; viability shares within 3 percentage points; the robustness means within a factor "
    "1.5 and the B-better share within 5 points; MFPT(A, 0.01) within a factor 1.5 of 23 and "
    'MFPT(B, 0.01) inside "several million" read as [1e6, 1e7].'
)


def _verdict(kind: str, ours: float, paper: float) -> str:
    """agree / differ by the rule of ``kind`` (module docstring)."""
    if not (math.isfinite(ours) and math.isfinite(paper)):
        return "differ"
    if kind == "rel5":
        ok = abs(ours - paper) <= 0.05 * abs(paper)
    elif kind == "rel10":
        ok = abs(ours - paper) <= 0.10 * abs(paper)
    elif kind == "share3":
        ok = abs(ours - paper) <= 0.03
    elif kind == "share5":
        ok = abs(ours - paper) <= 0.05
    elif kind == "factor1.5":
        ok = ours > 0 and paper > 0 and max(ours / paper, paper / ours) <= 1.5
    elif kind == "several_million":
        ok = SEVERAL_MILLION[0] <= ours <= SEVERAL_MILLION[1]
    elif kind == "zero":
        ok = abs(ours - paper) <= 1e-3
    else:
        raise ValueError(kind)
    return "agree" if ok else "differ"


def _num(x: Any) -> float | None:
    if x is None:
        return None
    x = float(x)
    return x if math.isfinite(x) else None


@dataclass
class Row:
    """One number of the paper beside ours."""

    id: str
    paper: float | None
    ours: float | None
    ci95: list[float | None] | None
    unit: str
    verdict: str | None
    explanation: str

    def to_dict(self) -> dict[str, Any]:
        return asdict(self)


class Context:
    """One run: output directory, preset, backend, collected rows and report sections."""

    def __init__(
        self,
        out: Path,
        preset: Preset,
        backend: str,
        address: str | None,
        workers: int | None,
        resume: bool,
        progress: bool,
    ) -> None:
        self.out = out
        self.preset = preset
        self.backend = backend
        self.address = address
        self.workers = workers
        self.resume = resume
        self.progress = progress
        self.rows: list[Row] = []
        self.sections: list[str] = []
        self.timings: dict[str, float] = {}
        self.notes: list[str] = []
        (out / "cache").mkdir(parents=True, exist_ok=True)

    def row(
        self,
        id: str,
        paper: float | None,
        ours: float | None,
        unit: str,
        rule: str | None,
        explanation: str,
        ci95: tuple[float, float] | None = None,
    ) -> Row:
        o = _num(ours)
        verdict = None
        if paper is not None and rule is not None:
            verdict = _verdict(rule, o if o is not None else math.nan, paper)
        r = Row(
            id,
            paper,
            o,
            None if ci95 is None else [_num(ci95[0]), _num(ci95[1])],
            unit,
            verdict,
            explanation,
        )
        self.rows.append(r)
        return r

    def cached(self, key: dict[str, Any], fn: Callable[[], dict[str, Any]]) -> dict[str, Any]:
        """``fn()`` (a JSON-able dict), kept in ``cache/`` under a hash of ``key``."""
        text = json.dumps(key, sort_keys=True)
        h = hashlib.sha256(text.encode()).hexdigest()[:20]
        path = self.out / "cache" / f"{key.get('kind', 'item')}-{h}.json"
        if path.exists():
            return json.loads(path.read_text())["value"]
        value = fn()
        tmp = path.with_suffix(".tmp")
        tmp.write_text(json.dumps({"key": key, "value": value}, default=_json_default))
        os.replace(tmp, path)
        return value

    def fig(self, name: str) -> Path:
        return self.out / name


def _json_default(o: Any) -> Any:
    if isinstance(o, np.ndarray):
        return o.tolist()
    if isinstance(o, (np.floating, np.integer)):
        return o.item()
    raise TypeError(type(o))


def _plt() -> Any:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def _fmt(x: float | None, digits: int = 4) -> str:
    if x is None:
        return "—"
    if x == 0:
        return "0"
    a = abs(x)
    if a >= 1e5 or a < 1e-3:
        return f"{x:.{digits - 1}e}"
    return f"{x:.{digits}g}"


def _write_csv(path: Path, header: list[str], rows: list[list[Any]]) -> None:
    with open(path, "w", newline="") as fh:
        w = csv.writer(fh)
        w.writerow(header)
        w.writerows(rows)


def _bar(ctx: Context, total: int, desc: str) -> Any:
    if not ctx.progress:
        return None
    from tqdm.auto import tqdm

    return tqdm(total=total, desc=desc, unit="item")
