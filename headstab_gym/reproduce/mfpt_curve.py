"""MFPT against terrain texture for Models A and B (the paper's Fig. PlotIdeal), cached per
estimate."""

from __future__ import annotations

import math
from typing import Any

from headstab_gym import _core
from headstab_gym._core import WalkerParams
from headstab_gym.mfpt import MfptResult, default_rare_method, mfpt
from headstab_gym.reproduce.common import (
    SEVERAL_MILLION,
    SIGMAS,
    Context,
    _bar,
    _fmt,
    _plt,
    _write_csv,
)

# --------------------------------------------------------------------------------------------
# MFPT


def _mfpt_estimate(
    ctx: Context,
    model: str,
    sigma: float,
    variant: str = "baseline",
    params: WalkerParams | None = None,
    method: str = "auto",
    options: dict[str, Any] | None = None,
) -> dict[str, Any]:
    pr = ctx.preset
    opts = dict(options or {})
    rare_method = pr.rare_method or default_rare_method(model, sigma, opts)
    key = {
        "kind": "mfpt",
        "model": model,
        "sigma": sigma,
        "variant": variant,
        "method": method,
        "rel_ci": pr.rel_ci,
        "max_wall_s": pr.max_wall_s,
        "excursions": pr.rare_excursions,
        "options": opts,
        "params": None if params is None else params.to_json(),
        "core": _core.__version__,
        # named only where it is the kick, so that importance-sampling estimates keep their keys
        **({"rare_method": "kick"} if rare_method == "kick" and method in ("auto", "rare") else {}),
    }

    def compute() -> dict[str, Any]:
        if variant in ("liftoff_fall", "flight_phase"):
            run = _core.liftoff_fall_mfpt if variant == "liftoff_fall" else _core.flight_phase_mfpt
            # a direct pilot of 64 episodes of at most 5000 walking steps; where one outlives the
            # cap, importance sampling (direct would take hours for a lower bound)
            pilot = run(model, sigma, "direct", seed=0, episodes=64, max_steps=5000, params=params)
            if pilot.censored > 0:
                native = run(
                    model, sigma, "is", seed=0, excursions=pr.rare_excursions, params=params
                )
            else:
                native = run(
                    model,
                    sigma,
                    "direct",
                    seed=0,
                    episodes=max(64, math.ceil((1.96 / pr.rel_ci) ** 2)),
                    max_steps=200_000,
                    params=params,
                )
            return MfptResult._from_core(native, model).to_dict()
        kw: dict[str, Any] = {}
        if method in ("auto", "rare"):
            kw["rare_method"] = rare_method
            if rare_method == "is":  # the preset sizes importance sampling's sample
                kw["excursions"] = opts.pop("excursions", pr.rare_excursions)
                kw["pilot"] = opts.pop("pilot", max(200, pr.rare_excursions // 5))
        if method == "renewal":
            kw["excursions"] = opts.pop("excursions", pr.rare_excursions)
        kw.update(opts)
        r = mfpt(
            model,
            sigma,
            method,
            rel_ci=pr.rel_ci,
            seed=0,
            params=params,
            max_wall_s=pr.max_wall_s,
            budget_steps=2e6 if pr.name != "full" else 2e7,
            **kw,
        )
        d = r.to_dict()
        return d

    def guarded() -> dict[str, Any]:
        try:
            return compute()
        except _core.HeadstabError as e:  # no gait under this choice: a result, not a crash
            return {"error": str(e), "estimate": None, "ci95": [None, None], "method": method}

    return ctx.cached(key, guarded)


def _mfpt_text(d: dict[str, Any]) -> str:
    if "error" in d:
        return "no gait†"
    est = d["estimate"]
    lo, hi = d["ci95"]
    if est is None or not math.isfinite(float(est)):
        return f"> {_fmt(lo, 3)}" if lo else "∞"
    s = f"{_fmt(float(est), 3)} [{_fmt(lo, 2)}, {_fmt(hi, 2) if hi else '∞'}]"
    if d.get("reliable") is False:
        s += "*"
    return s


def _mfpt_curve(ctx: Context) -> dict[tuple[str, float], dict[str, Any]]:
    plt = _plt()
    res: dict[tuple[str, float], dict[str, Any]] = {}
    bar = _bar(ctx, len(ctx.preset.mfpt_sigmas) * 2, "MFPT curve")
    for m in "AB":
        for s in ctx.preset.mfpt_sigmas:
            res[(m, s)] = _mfpt_estimate(ctx, m, s)
            if bar is not None:
                bar.update(1)
    if bar is not None:
        bar.close()
    fig, ax = plt.subplots(figsize=(6, 4))
    rows = []
    for m, color in (("A", "tab:red"), ("B", "tab:blue")):
        xs, ys, lo, hi = [], [], [], []
        for s in ctx.preset.mfpt_sigmas:
            d = res[(m, s)]
            e = d["estimate"]
            e = math.inf if e is None else float(e)
            rows.append([m, s, e, d["ci95"][0], d["ci95"][1], d["method"], d["episodes"]])
            if math.isfinite(e):
                xs.append(s)
                ys.append(e)
                lo.append(e - (d["ci95"][0] or e))
                hi.append((d["ci95"][1] or e) - e)
        ax.errorbar(xs, ys, yerr=[lo, hi], color=color, marker="o", capsize=3, label=f"Model {m}")
    ax.plot([0.01], [23], "r*", ms=12, label="paper: A at 0.01 (23)")
    ax.fill_between([0.009, 0.011], *SEVERAL_MILLION, color="tab:blue", alpha=0.2)
    ax.set_yscale("log")
    ax.set_xlabel("texture σ (rad)")
    ax.set_ylabel("MFPT (steps)")
    ax.grid(alpha=0.3, which="both")
    ax.legend()
    fig.tight_layout()
    fig.savefig(ctx.fig("mfpt_curve.png"), dpi=120)
    plt.close(fig)
    _write_csv(
        ctx.out / "mfpt_curve.csv",
        ["model", "sigma", "mfpt", "ci_lo", "ci_hi", "method", "episodes"],
        rows,
    )
    for m in "AB":
        for s in SIGMAS:
            if (m, s) not in res:
                continue
            d = res[(m, s)]
            e = d["estimate"]
            e = math.inf if e is None else float(e)
            paper: float | None = None
            rule = None
            expl = (
                "the paper shows this point only in Fig. PlotIdeal (no number in the text); its "
                "claim is B above A at every texture"
            )
            if (m, s) == ("A", 0.01):
                paper, rule = 23.0, "factor1.5"
                expl = (
                    "the paper: 'MFPT of the rigid neck model is 23 steps'; see the sensitivity "
                    "table"
                )
            if (m, s) == ("B", 0.01):
                paper, rule = 3e6, "several_million"
                expl = (
                    "the paper: 'several million steps', read as [1e6, 1e7] (3e6 in the paper "
                    "column); see the sensitivity table"
                )
            other = res.get(("A" if m == "B" else "B", s))
            if other is not None and paper is None:
                oe = other["estimate"]
                oe = math.inf if oe is None else float(oe)
                b, a = (e, oe) if m == "B" else (oe, e)
                expl += f"; ours: B {'above' if b > a else 'not above'} A"
            expl += f" ({d['method']}, {d['episodes']} episodes/excursions)"
            if d.get("reliable") is False:
                expl += "; the estimator flags its interval as unreliable"
            ctx.row(f"mfpt.{m}.{s}", paper, e, "steps", rule, expl, tuple(d["ci95"]))
    lines = ["## MFPT against texture (Fig. PlotIdeal)", ""]
    lines.append("| σ (rad) | A | B |")
    lines.append("|---|---|---|")
    for s in ctx.preset.mfpt_sigmas:
        lines.append(f"| {s} | {_mfpt_text(res[('A', s)])} | {_mfpt_text(res[('B', s)])} |")
    lines += [
        "",
        "Estimates with 95 % intervals from `headstab_gym.mfpt.mfpt(method='auto')` (direct "
        "Monte Carlo when affordable, else renewal with importance sampling); `*` marks an "
        "interval the estimator flags as unreliable.",
        "",
        "![MFPT](mfpt_curve.png)",
        "",
    ]
    ctx.sections.append("\n".join(lines))
    return res
