"""Limit cycles of Models A and B beside the paper's table, and the mechanical energy over one
cycle."""

from __future__ import annotations

import numpy as np

from headstab_gym import _core
from headstab_gym._core import SECTION_NAMES, Walker
from headstab_gym.reproduce.common import Context, _fmt, _plt, _write_csv

# --------------------------------------------------------------------------------------------
# Limit cycles


LC_EXPLAIN = {
    "theta_dot": (
        "opposite sign in both models. With MODEL.md's convention (theta > 0 when the swing leg "
        "is ahead) the inter-leg angle is still opening at heel strike for A and closing for B; "
        "the paper's column may use another sign or angle definition (MODEL.md's preamble notes "
        "the same)"
    ),
    "alpha": (
        "torso lean 16-19 % more negative than the paper's, as MODEL.md records for every "
        "implementation of its contract; the paper averaged noisy ODE states (random starts, "
        "steps 400-500) and its toe-off is a velocity motor over one 1 ms step rather than "
        "MODEL.md's closed-form impulse"
    ),
    "lp_dot": (
        "leg-extension rate at heel strike is 10-26 % off (MODEL.md): a small number (mm/s) "
        "sensitive to the toe-spring transient and to how the paper's ODE contact settled"
    ),
}


def _limit_cycles(ctx: Context) -> None:
    lines = ["## Limit cycles (Table limit-cycle)", ""]
    lines.append(
        "Fixed point of the step-to-step map on flat ground by Newton (MODEL.md section 7), "
        "beside the paper's random-start averages."
    )
    lines.append("")
    lines.append("| entry | A ours | A paper | B ours | B paper |")
    lines.append("|---|---|---|---|---|")
    cycles = {}
    for m in "AB":
        lc = Walker(m).limit_cycle()
        cycles[m] = lc
    csv_rows = []
    for k, name in enumerate(SECTION_NAMES):
        cells = []
        for m in "AB":
            ours = float(cycles[m].xi[k])
            paper = float(_core.paper_limit_cycle_table(m)[k])
            tied = m == "A" and name in ("gamma", "gamma_dot", "beta", "beta_dot")
            cells += [_fmt(ours), "—" if tied else _fmt(paper)]
            csv_rows.append([m, name, ours, None if tied else paper])
            if tied or name == "eta":
                continue
            expl = LC_EXPLAIN.get(name, "")
            r = ctx.row(
                f"limit_cycle.{m}.{name}",
                paper,
                ours,
                _unit(name),
                "rel5",
                expl,
            )
            if r.verdict == "agree" and not expl:
                r.explanation = "within 5 %"
            elif r.verdict == "differ" and not expl:
                r.explanation = "outside the 5 % tolerance; no modelling choice identified"
        lines.append(f"| {name} | " + " | ".join(cells) + " |")
    _write_csv(ctx.out / "limit_cycles.csv", ["model", "entry", "ours", "paper"], csv_rows)
    lines.append("")
    lines.append("| | A | B |")
    lines.append("|---|---|---|")
    for label, get in [
        ("step period (s)", lambda c: c.step_period),
        ("step length (m)", lambda c: c.step_length),
        ("speed (m/s)", lambda c: c.speed),
        ("Newton residual", lambda c: c.residual),
        ("max Floquet modulus", lambda c: float(c.floquet_moduli[0])),
    ]:
        lines.append(f"| {label} | {_fmt(get(cycles['A']))} | {_fmt(get(cycles['B']))} |")
    mods = {m: ", ".join(f"{x:.3f}" for x in cycles[m].floquet_moduli) for m in "AB"}
    lines.append("")
    lines.append(f"Floquet moduli, A: {mods['A']}; B: {mods['B']}.")
    ratio = cycles["A"].step_length / cycles["B"].step_length
    ctx.row(
        "limit_cycle.step_length_ratio",
        1.18,
        ratio,
        "A/B",
        "rel5",
        "the paper: '18 % longer steps for Model A'",
    )
    lines.append("")
    ctx.sections.append("\n".join(lines))


def _unit(name: str) -> str:
    if name.startswith("lp_minus"):
        return "m"
    if name == "lp_dot":
        return "m/s"
    return "rad/s" if name.endswith("_dot") else "rad"


# --------------------------------------------------------------------------------------------
# Mechanical energy over a cycle


def _energy(ctx: Context) -> None:
    plt = _plt()
    fig, ax = plt.subplots(3, 1, figsize=(7, 8), sharex=True)
    lines = ["## Mechanical energy over one limit cycle (Fig. MechanicalEnergyPlot)", ""]
    lines.append(
        "| model | period (s) | toe-off impulse (N s) | impulse work (J) | leg exchange (J) | "
        "single support: E(end) − E(start) (J) | ∫P dt, trapezoid at 1 ms (J) | cycle balance (J)"
        " |"
    )
    lines.append("|---|---|---|---|---|---|---|---|")
    data = []
    for m, color in (("A", "tab:red"), ("B", "tab:blue")):
        # RK4 at 1 ms (the paper's scheme): samples dense enough for the trapezoid rule (the
        # default's steps reach 5 ms for B and 20 ms for A)
        rec = _core.limit_cycle_record(m, params=_core.WalkerParams(integrator="rk4"), stride=1)
        tr = rec["trajectory"]
        t, p = tr["t"], tr["power"]
        pct = 100 * t / rec["period"]
        integral = float(np.sum(0.5 * (p[1:] + p[:-1]) * np.diff(t)))
        cont = float(tr["energy"][-1] - tr["energy"][0])
        impulse_work = rec["kinetic_after_impulse"] - rec["kinetic_pre"]
        exchange = rec["kinetic_post"] - rec["kinetic_after_impulse"]
        balance = impulse_work + exchange + cont
        lines.append(
            f"| {m} | {rec['period']:.4f} | {rec['toe_off_impulse']:.3f} | {impulse_work:.3f} | "
            f"{exchange:.3f} | {cont:.3f} | {integral:.3f} | {balance:.2e} |"
        )
        ctx.row(
            f"energy.{m}.cycle_balance",
            0.0,
            balance,
            "J",
            "zero",
            "the paper: the mechanical power has zero integral over the cycle once the "
            "impulses are counted. Ours: toe-off input + leg-exchange loss + the single-support "
            f"energy change; the power integral ∫P dt ({integral:.3f} J, trapezoid on the 1 ms "
            f"samples) matches the single-support change ({cont:.3f} J) to the quadrature error",
        )
        swing = tr["q"][:, 2] - tr["q"][:, 0]  # absolute swing-leg angle: theta - phi
        swing_rate = tr["qd"][:, 2] - tr["qd"][:, 0]
        ax[0].plot(pct, p, color=color, label=f"Model {m}")
        ax[1].plot(pct, swing_rate, color=color)
        ax[2].plot(pct, swing, color=color)
        for k in range(len(t)):
            data.append([m, t[k], pct[k], p[k], tr["energy"][k], swing[k], swing_rate[k]])
    ax[0].set_ylim(-400, 200)
    ax[0].set_ylabel("mechanical power (W)")
    ax[0].legend()
    ax[1].set_ylabel("swing-leg angular velocity (rad/s)")
    ax[2].set_ylabel("swing-leg angle θ−φ (rad)")
    ax[2].set_xlabel("% of the limit cycle")
    for a in ax:
        a.grid(alpha=0.3)
    fig.tight_layout()
    fig.savefig(ctx.fig("mechanical_energy.png"), dpi=120)
    plt.close(fig)
    _write_csv(
        ctx.out / "mechanical_energy.csv",
        ["model", "t", "cycle_pct", "power", "energy", "swing_angle", "swing_rate"],
        data,
    )
    lines += [
        "",
        "Power = d(kinetic + gravitational)/dt in single support (the impulses at the ends of "
        "the cycle are left out of the curve, as in the paper; the post-impact dip is clipped "
        "at -400 W). Swing-leg angle: absolute, θ − φ from the vertical (MODEL.md section 2).",
        "",
        "![mechanical energy](mechanical_energy.png)",
        "",
    ]
    ctx.sections.append("\n".join(lines))
