"""Sensitivity of the headline MFPT to each modelling choice the paper leaves open."""

from __future__ import annotations

import math
from typing import Any

from headstab_gym._core import WalkerParams
from headstab_gym.reproduce.cart import _rod_params
from headstab_gym.reproduce.common import SEVERAL_MILLION, Context, _bar, _fmt, _write_csv
from headstab_gym.reproduce.mfpt_curve import _mfpt_estimate, _mfpt_text

# --------------------------------------------------------------------------------------------
# Sensitivity of the headline MFPT to the open modelling choices


def _variants() -> list[tuple[str, str, dict[str, Any]]]:
    """(name, description, how): how has ``params`` / ``method`` / ``options`` / ``skip``."""
    d = WalkerParams()
    return [
        (
            "baseline",
            "MODEL.md contract (integrator 'auto', point masses, θ_c 0.1, lift-off allowed)",
            {},
        ),
        (
            "liftoff_fall",
            "lift-off (toe force clamped to zero) counted as a fall (MODEL.md section 5)",
            {"variant": "liftoff_fall"},
        ),
        (
            "flight_phase",
            "flight phase: the toe leaves the ground at lift-off, floating-base dynamics until "
            "a toe touches down (MODEL.md section 5)",
            {"variant": "flight_phase"},
        ),
        ("inertia_rods", "uniform-rod segment inertias m l²/12", {"params": _rod_params()}),
        (
            "inertia_rods_head_neck",
            "uniform-rod inertias of head and neck only",
            {"params": _rod_params().replace(i_t=0.0, i_l=0.0)},
        ),
        ("theta_c_0.05", "clearance threshold θ_c = 0.05 rad", {"params": d.replace(theta_c=0.05)}),
        ("theta_c_0.2", "clearance threshold θ_c = 0.2 rad", {"params": d.replace(theta_c=0.2)}),
        (
            "rk4_1ms",
            "RK4 at dt = 1 ms (the paper's scheme)",
            {"params": d.replace(integrator="rk4")},
        ),
        (
            "dt_0.5ms",
            "RK4 at dt = 0.5 ms",
            {"params": d.replace(integrator="rk4", dt=5e-4)},
        ),
        (
            "dormand_prince",
            "adaptive Dormand-Prince 5(4) (default tolerances)",
            {"params": d.replace(integrator="dormand_prince")},
        ),
        (
            "renewal_q4",
            "the paper's renewal estimator (limit kernel, MODEL.md default size) instead of direct",
            {"method": "renewal"},
        ),
        (
            "renewal_d0_1000",
            "the paper's Procedure MFPT literally: d0 = 1000 (in stationary-covariance units at "
            "σ) and a return counted at the first heel strike inside the kernel",
            {
                "method": "renewal",
                "options": {"q": 1000.0, "require_exit": False, "max_excursion_steps": 10_000},
            },
        ),
    ]


def _sensitivity(ctx: Context, curve: dict[tuple[str, float], dict[str, Any]]) -> None:
    sig = ctx.preset.sensitivity_sigmas
    variants = _variants()
    cols = [(m, s) for m in "AB" for s in sig]
    table: dict[str, dict[tuple[str, float], dict[str, Any] | None]] = {}
    bar = _bar(ctx, len(variants) * len(cols), "sensitivity")
    for name, _, how in variants:
        table[name] = {}
        for m, s in cols:
            if "skip" in how:
                table[name][(m, s)] = None
            elif name == "baseline" and (m, s) in curve:
                table[name][(m, s)] = curve[(m, s)]
            else:
                table[name][(m, s)] = _mfpt_estimate(
                    ctx,
                    m,
                    s,
                    variant=how.get("variant", name),
                    params=how.get("params"),
                    method=how.get("method", "auto"),
                    options=how.get("options"),
                )
            if bar is not None:
                bar.update(1)
    if bar is not None:
        bar.close()
    lines = ["## Sensitivity of the headline MFPT to the open modelling choices", ""]
    lines.append(
        "| choice | " + " | ".join(f"{m} σ={s}" for m, s in cols) + " | A@0.01 / 23 | B@0.01 |"
    )
    lines.append("|---|" + "---|" * (len(cols) + 2))
    csv_rows = []
    close: list[str] = []
    near: dict[str, list[str]] = {"A": [], "B": []}
    for name, desc, how in variants:
        cells = []
        for c in cols:
            d = table[name][c]
            cells.append("—" if d is None else _mfpt_text(d))
            if d is not None:
                e = d["estimate"]
                csv_rows.append(
                    [name, c[0], c[1], e, d["ci95"][0], d["ci95"][1], d["method"], d.get("error")]
                )
        a01 = table[name].get(("A", 0.01))
        b01 = table[name].get(("B", 0.01))
        ra = _ratio(a01, 23.0)
        rb = _est(b01)
        near_a = ra is not None and 1 / 1.5 <= ra <= 1.5
        near_b = rb is not None and SEVERAL_MILLION[0] <= rb <= SEVERAL_MILLION[1]
        if near_a and near_b:
            close.append(name)
        if near_a:
            near["A"].append(name)
        if near_b:
            near["B"].append(name)
        if "skip" in how:
            desc += f" — {how['skip']}"
        lines.append(
            f"| {name}: {desc} | "
            + " | ".join(cells)
            + f" | {_fmt(ra, 3)}{' ✓' if near_a else ''} | {'✓' if near_b else '✗'} |"
        )
    _write_csv(
        ctx.out / "sensitivity.csv",
        ["choice", "model", "sigma", "mfpt", "ci_lo", "ci_hi", "method", "error"],
        csv_rows,
    )
    lines.append("")
    if 0.01 not in sig:
        lines.append("(σ = 0.01 not in this preset: the paper comparison columns are empty.)")
    elif close:
        lines.append(
            "Choices that bring both A (23 within ×1.5) and B (several million) close to the "
            f"paper: {', '.join(close)}."
        )
    else:
        lines.append(
            "No single choice brings both models close to the paper's numbers at σ = 0.01 "
            "(A 23 within ×1.5 and B in [1e6, 1e7])."
        )
    lines += [
        "",
        "Each cell: MFPT [95 % interval]; `> x` an interval with no fall observed (lower "
        "bound); `*` flagged unreliable by the estimator; `no gait†`: no limit cycle found "
        "from the paper's table under that choice (the error is in `sensitivity.csv`). The "
        "renewal rows evaluate the paper's estimator against the direct/IS baseline on the "
        "same walker.",
        "",
    ]
    ctx.sections.append("\n".join(lines))
    ctx.notes.append(
        "sensitivity: choices close to the paper at σ = 0.01: " + (", ".join(close) or "none")
    )
    if 0.01 in sig:
        for r in ctx.rows:
            for m in "AB":
                if r.id == f"mfpt.{m}.0.01":
                    r.explanation += (
                        "; choices of the sensitivity table that bring it to the paper's value: "
                        + (", ".join(near[m]) or "none")
                        + "; both at once: "
                        + (", ".join(close) or "none")
                    )


def _est(d: dict[str, Any] | None) -> float | None:
    if d is None:
        return None
    e = d["estimate"]
    return math.inf if e is None else float(e)


def _ratio(d: dict[str, Any] | None, ref: float) -> float | None:
    e = _est(d)
    return None if e is None else e / ref
