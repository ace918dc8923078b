"""Random control parameters: viability shares and robustness of the low- and high-energy groups."""

from __future__ import annotations

import math
from dataclasses import asdict
from pathlib import Path
from typing import Any

import numpy as np

from headstab_gym import _core, sweeps
from headstab_gym._core import FALL_REASONS
from headstab_gym.reproduce.common import PAPER_ROBUSTNESS, PAPER_SHARES, Context, _fmt, _plt

# --------------------------------------------------------------------------------------------
# Random control parameters


def _sweep_dir(ctx: Context, name: str) -> Path:
    return ctx.out / "sweeps" / name


def _run_sweep(ctx: Context, name: str, spec: sweeps.SweepSpec) -> tuple[Any, sweeps.SweepStats]:
    return sweeps.run(
        _sweep_dir(ctx, name),
        spec,
        backend=ctx.backend,
        address=ctx.address,
        workers=ctx.workers,
        resume=ctx.resume,
        progress=ctx.progress,
        desc=name,
    )


def _share_ci(k: int, n: int) -> tuple[float, float]:
    """Wilson 95 % interval of a proportion k / n."""
    if n == 0:
        return (math.nan, math.nan)
    z = 1.96
    p = k / n
    den = 1 + z * z / n
    c = (p + z * z / (2 * n)) / den
    h = z * math.sqrt(p * (1 - p) / n + z * z / (4 * n * n)) / den
    return (c - h, c + h)


def _mean_ci(x: np.ndarray) -> tuple[float, tuple[float, float]]:
    if len(x) == 0:
        return math.nan, (math.nan, math.nan)
    m = float(np.mean(x))
    se = float(np.std(x, ddof=1) / math.sqrt(len(x))) if len(x) > 1 else math.inf
    return m, (m - 1.96 * se, m + 1.96 * se)


def _sweeps(ctx: Context) -> dict[str, Any]:
    pr = ctx.preset
    via_spec = sweeps.SweepSpec(n=pr.viability, seed=0)
    rob_spec = sweeps.SweepSpec(
        n=pr.robustness,
        seed=0,
        robustness=True,
        sigma=0.03,
        max_steps=pr.robust_max_steps,
        episodes=pr.robust_episodes,
    )
    via, via_stats = _run_sweep(ctx, "viability", via_spec)
    rob, rob_stats = _run_sweep(ctx, "robustness", rob_spec)
    va = via.column("viable_A").to_numpy()
    vb = via.column("viable_B").to_numpy()
    vref = via.column("v_ref").to_numpy()
    n = len(va)
    low = vref < _core.SWEEP_V_REF_SPLIT
    groups = {
        "none": ~va & ~vb,
        "both": va & vb,
        "B_only": vb & ~va,
        "A_only": va & ~vb,
    }
    lines = ["## Random control parameters (Figs. randomize-viability, randomizedDensity)", ""]
    lines.append(
        f"Viability sweep: {n} samples (paper: 2,270,600); robustness sweep: {rob.num_rows} "
        f"samples, σ = 0.03, {pr.robust_episodes} episode(s) per viable sample and model, cap "
        f"{pr.robust_max_steps} steps."
    )
    lines.append("")
    lines.append("| share | ours (all) | paper (all) | ours (v_ref < 2) | paper (v_ref < 2) |")
    lines.append("|---|---|---|---|---|")
    for g, mask in groups.items():
        k = int(mask.sum())
        ci = _share_ci(k, n)
        ours = k / n
        ctx.row(
            f"viability.{g}",
            PAPER_SHARES[f"viability.{g}"],
            ours,
            "share",
            "share3",
            _viability_explanation(g),
            ci,
        )
        nl = int(low.sum())
        kl = int((mask & low).sum())
        pl = PAPER_SHARES.get(f"viability.low.{g}")
        if pl is not None:
            ctx.row(
                f"viability.low.{g}",
                pl,
                kl / max(nl, 1),
                "share",
                "share3",
                _viability_explanation(g) + " (samples with v_ref < 2 m/s)",
                _share_ci(kl, nl),
            )
        lines.append(
            f"| {g} | {ours:.1%} | {PAPER_SHARES[f'viability.{g}']:.1%} | {kl / max(nl, 1):.1%}"
            f" | {'—' if pl is None else f'{pl:.1%}'} |"
        )
    a_only_v = vref[groups["A_only"]]
    b_v = vref[vb]
    for rid, paper, vals, who in (
        ("viability.A_only.mean_v_ref", 2.31, a_only_v, "viable only for A"),
        ("viability.B.mean_v_ref", 1.68, b_v, "viable for B"),
    ):
        m, ci = _mean_ci(vals)
        ctx.row(
            rid,
            paper,
            m,
            "m/s",
            "rel10",
            f"mean toe-off velocity v_ref of the {len(vals)} samples {who} (paper: A-only "
            "viability comes with stronger impulses)",
            ci,
        )
    # bar chart
    plt = _plt()
    fig, axs = plt.subplots(2, 1, figsize=(7, 6))
    _viability_bars(axs[0], {"all": np.ones(n, bool)}, groups)
    _viability_bars(axs[1], {"v_ref < 2": low, "v_ref > 2": ~low}, groups)
    fig.tight_layout()
    fig.savefig(ctx.fig("viability.png"), dpi=120)
    plt.close(fig)
    # robustness
    ra = rob.column("robust_A").to_numpy()
    rb = rob.column("robust_B").to_numpy()
    rva = rob.column("viable_A").to_numpy()
    rvb = rob.column("viable_B").to_numpy()
    rlow = rob.column("v_ref").to_numpy() < _core.SWEEP_V_REF_SPLIT
    cens_a = rob.column("robust_falls_A").to_numpy() < rob.column("robust_episodes_A").to_numpy()
    cens_b = rob.column("robust_falls_B").to_numpy() < rob.column("robust_episodes_B").to_numpy()
    both = rva & rvb
    lo_both = both & rlow
    hi_both = both & ~rlow
    lines += ["", "Robustness at σ = 0.03 (samples viable for both walkers):", ""]
    lines.append("| group | samples | mean A | mean B | B better | censored A / B |")
    lines.append("|---|---|---|---|---|---|")
    for gname, mask in (("low", lo_both), ("high", hi_both)):
        k = int(mask.sum())
        ma, cia = _mean_ci(ra[mask])
        mb, cib = _mean_ci(rb[mask])
        better = int((rb[mask] > ra[mask]).sum())
        censor = f"{int(cens_a[mask].sum())} / {int(cens_b[mask].sum())}"
        note = (
            f"mean over {k} samples of the steps after step 100 before a fall "
            f"({pr.robust_episodes} episode(s) each, cap {pr.robust_max_steps}; censored "
            f"A/B {censor}, counted at the cap: a lower bound)"
        )
        ctx.row(f"robustness.{gname}.A", PAPER_ROBUSTNESS[f"robustness.{gname}.A"], ma, "steps",
                "factor1.5", note, cia)  # fmt: skip
        ctx.row(f"robustness.{gname}.B", PAPER_ROBUSTNESS[f"robustness.{gname}.B"], mb, "steps",
                "factor1.5", note, cib)  # fmt: skip
        if gname == "low":
            ctx.row(
                "robustness.low.B_better_share",
                0.58,
                better / max(k, 1),
                "share",
                "share5",
                "share of low-energy both-viable samples where B walks more steps than A (one "
                "noisy episode per sample pulls this share toward 50 %)"
                if pr.robust_episodes == 1
                else "share of low-energy both-viable samples where B walks more steps than A",
                _share_ci(better, k),
            )
        lines.append(
            f"| {gname} energy | {k} | {_fmt(ma)} | {_fmt(mb)} | "
            f"{better / max(k, 1):.0%} | {censor} |"
        )
    fig, ax = plt.subplots(figsize=(7, 4))
    sel_a = ra[lo_both]
    sel_b = rb[lo_both]
    top = max(1.0, float(np.nanmax(np.r_[sel_a, sel_b, 1.0])))
    bins = 10 ** np.arange(0, math.log10(top) + 0.25, 0.25)
    ax.hist(np.maximum(sel_a, 1), bins=bins, alpha=0.6, color="tab:red", label="Model A")
    ax.hist(np.maximum(sel_b, 1), bins=bins, alpha=0.6, color="tab:blue", label="Model B")
    ax.set_xscale("log")
    ax.set_xlabel("steps before a fall after step 100 (σ = 0.03); ticks ×10^(1/4)")
    ax.set_ylabel("samples (v_ref < 2, viable for both)")
    ax.legend()
    fig.tight_layout()
    fig.savefig(ctx.fig("robustness_density.png"), dpi=120)
    plt.close(fig)
    lines += [
        "",
        "![viability](viability.png)",
        "",
        "![robustness](robustness_density.png)",
        "",
        "Sweep data: `sweeps/viability/part-*.parquet`, `sweeps/robustness/part-*.parquet` "
        "(one row per sample: index, gains, per model viability, flat steps, fall reason as an "
        f"index into {FALL_REASONS}, lift-off flag, robustness).",
        "",
        f"Sweep timing ({ctx.backend} backend): viability {via_stats.computed} samples computed "
        f"in {via_stats.wall_s:.1f} s on {via_stats.workers} worker(s) "
        f"({_per_core(via_stats)} samples/s/core); robustness {rob_stats.computed} in "
        f"{rob_stats.wall_s:.1f} s.",
        "",
    ]
    ctx.sections.append("\n".join(lines))
    return {"viability": asdict(via_stats), "robustness": asdict(rob_stats)}


def _per_core(s: sweeps.SweepStats) -> str:
    if s.computed == 0 or s.wall_s <= 0:
        return "—"
    return f"{s.computed / s.wall_s / max(s.workers, 1):.2f}"


def _viability_explanation(group: str) -> str:
    return {
        "none": "viable for neither walker (100 flat steps from the default gains' limit cycle)",
        "both": "viable for both walkers",
        "B_only": "viable for the head-stabilized walker only",
        "A_only": "viable for the rigid-neck walker only",
    }[group]


def _viability_bars(ax: Any, sets: dict[str, np.ndarray], groups: dict[str, np.ndarray]) -> None:
    names = list(sets)
    total = [int(sets[k].sum()) for k in names]
    vb = [int((sets[k] & (groups["both"] | groups["B_only"])).sum()) for k in names]
    va = [int((sets[k] & (groups["both"] | groups["A_only"])).sum()) for k in names]
    x = np.arange(len(names))
    ax.bar(x, total, color="0.9", edgecolor="k", label="sampled")
    ax.bar(x, vb, color="0.6", width=0.6, label="viable B (head stab.)")
    ax.bar(x, va, fill=False, hatch="//", width=0.6, label="viable A (rigid)")
    ax.set_xticks(x, names)
    ax.set_ylabel("gain combinations")
    ax.legend(fontsize=8)
