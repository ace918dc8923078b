"""The cart upper-body model: appendix against numerical linearisation, Bode plots, the
head-PD crossover and the velocity-jump response."""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

import numpy as np

from headstab_gym import _core
from headstab_gym._core import WalkerParams
from headstab_gym.reproduce.common import CART_WINDOW_S, Context, _fmt, _plt, _write_csv

# --------------------------------------------------------------------------------------------
# Cart upper-body model


def _cart(ctx: Context) -> None:
    plt = _plt()
    lines = ["## Cart upper-body model (section Linearized dynamics, appendix)", ""]
    typos = _core.cart_appendix_typos()
    lines.append("Typos of the appendix matrices (each checked against the linearisation):")
    lines += [f"- {t}" for t in typos]
    lines.append("")
    lines.append(
        "| model | max abs diff appendix (corrected) − nonlinear FD | as printed − FD | "
        "eigenvalues of A (1/s) |"
    )
    lines.append("|---|---|---|---|")
    for m in "AB":
        fd = _core.cart_linear_model(m, "nonlinear")
        fixed = _core.cart_linear_model(m, "appendix")
        printed = _core.cart_linear_model(m, "appendix_printed")

        def diff(x: Mapping[str, Any], ref: Mapping[str, Any] = fd) -> float:
            return max(float(np.max(np.abs(np.asarray(x[k]) - np.asarray(ref[k])))) for k in "ABCD")

        eig = ", ".join(
            f"{e.real:.4g}" + (f"{e.imag:+.4g}j" if abs(e.imag) > 1e-9 else "")
            for e in fd["eigenvalues"]
        )
        lines.append(f"| {m} | {diff(fixed):.2e} | {diff(printed):.3g} | {eig} |")
    omega = np.logspace(-1, 3, 400)
    fig, ax = plt.subplots(2, 2, figsize=(10, 6), sharex=True)
    bode_rows = []
    for m, color in (("A", "tab:red"), ("B", "tab:blue")):
        b = _core.cart_bode(m, omega)
        ax[0, 0].loglog(omega, b["head_mag"], color=color, label=f"Model {m}")
        ax[1, 0].semilogx(omega, b["head_phase_deg"], color=color)
        ax[0, 1].loglog(omega, b["force_mag"], color=color, label=f"Model {m}")
        ax[1, 1].semilogx(omega, b["force_phase_deg"], color=color)
        for k in range(len(omega)):
            bode_rows.append(
                [
                    m,
                    omega[k],
                    b["head_mag"][k],
                    b["head_phase_deg"][k],
                    b["force_mag"][k],
                    b["force_phase_deg"][k],
                ]
            )
    cross = _core.cart_head_pd_crossover()
    for a in ax.flat:
        a.grid(alpha=0.3, which="both")
        if cross:
            a.axvline(cross, color="gray", ls=":")
    ax[0, 0].set_title("head angle / cart acceleration (rad s²/m)")
    ax[0, 1].set_title("cart force f_t / cart acceleration (kg)")
    ax[1, 0].set_ylabel("phase (deg)")
    ax[1, 0].set_xlabel("ω (rad/s)")
    ax[1, 1].set_xlabel("ω (rad/s)")
    ax[0, 0].legend()
    fig.tight_layout()
    fig.savefig(ctx.fig("cart_bode.png"), dpi=120)
    plt.close(fig)
    _write_csv(
        ctx.out / "cart_bode.csv",
        ["model", "omega", "head_mag", "head_phase_deg", "force_mag", "force_phase_deg"],
        bode_rows,
    )
    ctx.row(
        "cart.head_pd_crossover",
        30.0,
        cross,
        "rad/s",
        "rel10",
        "frequency below which |beta/p''| of Model B is below Model A's |alpha/p''| "
        "(linearised point-mass cart models, identical from the corrected appendix and from the "
        "nonlinear model). The paper reads 30 rad/s off its Bode plot; with uniform-rod "
        "inertias the crossover is {rods}",
    )
    rods = _core.cart_head_pd_crossover(params=_rod_params())
    ctx.rows[-1].explanation = ctx.rows[-1].explanation.format(
        rods=f"{rods:.1f} rad/s" if rods else "absent"
    )
    # impulse response
    fig, ax = plt.subplots(figsize=(7, 4))
    imp_rows = []
    lines += [
        "",
        f"Head-PD crossover: {_fmt(cross)} rad/s (paper: 30 rad/s; uniform-rod inertias: "
        f"{_fmt(rods)} rad/s).",
        "",
        "![cart Bode](cart_bode.png)",
        "",
        "Cart velocity jump 1.2 → 1.0 m/s (the paper's post-impact hip motion):",
        "",
        "| model | impulse (N s) | impulsive work (J) | ∫₀^0.5s f_t p' dt (J) | continuous to ∞ "
        "(J) | total work (J) | nonlinear total (J) | torque work (J) | ΔE (J) |",
        "|---|---|---|---|---|---|---|---|---|",
    ]
    paper_e = {"A": -9.3, "B": -10.3}
    for m, color in (("A", "tab:red"), ("B", "tab:blue")):
        lin = _core.cart_impulse_response(m, duration=20.0, dt=1e-4)
        non = _core.cart_impulse_response(m, duration=20.0, dt=1e-4, method="nonlinear")
        t, p = lin["t"], lin["power"]
        k = int(round(CART_WINDOW_S / 1e-4)) + 1
        window = float(np.sum(0.5 * (p[1:k] + p[: k - 1]) * np.diff(t[:k])))
        lines.append(
            f"| {m} | {lin['impulse']:.4f} | {lin['work_impulsive']:.3f} | {window:.3f} | "
            f"{lin['work_continuous']:.3f} | {lin['work_total']:.3f} | {non['work_total']:.3f} |"
            f" {non['work_torques']:.3f} | {non['energy_change']:.3f} |"
        )
        ctx.row(
            f"cart.impulse_energy.{m}",
            paper_e[m],
            window,
            "J",
            "rel10",
            f"∫ f_t p' dt over the paper's plotted window 0+..{CART_WINDOW_S} s (the continuous "
            f"part; a Dirac cannot be plotted). The whole response: impulsive work "
            f"{lin['work_impulsive']:.2f} J + continuous to ∞ {lin['work_continuous']:.2f} J = "
            f"{lin['work_total']:.2f} J = ΔE {non['energy_change']:.2f} J − torque work "
            f"{non['work_torques']:.2f} J (nonlinear model). Model B's point-mass chain takes no "
            "impulse at all (its three masses keep their velocities; the massless links "
            "rotate)",
        )
        sel = t <= 1.0
        ax.plot(t[sel], p[sel], color=color, label=f"Model {m}")
        for j in np.flatnonzero(t <= 3.0):
            imp_rows.append([m, t[j], lin["force"][j], p[j], lin["head"][j]])
    ax.set_xlabel("time after the jump (s)")
    ax.set_ylabel("cart power f_t p' (W)")
    ax.axvline(CART_WINDOW_S, color="gray", ls=":")
    ax.grid(alpha=0.3)
    ax.legend()
    fig.tight_layout()
    fig.savefig(ctx.fig("cart_power.png"), dpi=120)
    plt.close(fig)
    _write_csv(
        ctx.out / "cart_impulse_response.csv", ["model", "t", "force", "power", "head"], imp_rows
    )
    lines += ["", "![cart power](cart_power.png)", ""]
    ctx.sections.append("\n".join(lines))


def _rod_params() -> WalkerParams:
    """Uniform-rod segment inertias m l^2 / 12 about each mass point (legs: the rest length)."""
    d = WalkerParams()
    return d.replace(
        i_t=d.m_t * d.l_t**2 / 12,
        i_n=d.m_n * d.l_n**2 / 12,
        i_h=d.m_h * d.l_h**2 / 12,
        i_l=d.m_l * d.l_p0**2 / 12,
    )
