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

Verdict rules (one place: :func:`_verdict`): limit-cycle entries and the step-length ratio agree
within 5 %; the cart numbers within 10 %; viability shares within 3 percentage points; the
robustness means within a factor 1.5 and the B-better share within 5 points; MFPT(A, 0.01)
within a factor 1.5 of 23 and MFPT(B, 0.01) inside "several million" read as [1e6, 1e7].
"""

from __future__ import annotations

import csv
import hashlib
import json
import math
import os
import platform
import time
from collections.abc import Callable
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any

import numpy as np

from headstab_gym import _core, sweeps
from headstab_gym._core import FALL_REASONS, SECTION_NAMES, Walker, WalkerParams
from headstab_gym.mfpt import mfpt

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


PRESETS: dict[str, Preset] = {
    "smoke": Preset(
        "smoke", 48, 16, 300, 1, 0.5, 5.0, 300, sensitivity_sigmas=(0.03,), mfpt_sigmas=(0.03,)
    ),
    "quick": Preset("quick", 3000, 600, 5000, 1, 0.25, 10.0, 1000),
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
        rec = _core.limit_cycle_record(m, stride=1)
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

        def diff(x: dict[str, Any], ref: dict[str, Any] = fd) -> float:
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
    }

    def compute() -> dict[str, Any]:
        if variant == "liftoff_fall":
            text = _core.liftoff_fall_mfpt(
                model,
                sigma,
                "direct",
                seed=0,
                episodes=max(64, math.ceil((1.96 / pr.rel_ci) ** 2)),
                max_steps=200_000,
                params=params,
            )
            d = json.loads(text)
            d["estimate"] = math.inf if d["estimate"] is None else d["estimate"]
            return d
        kw: dict[str, Any] = {}
        if method in ("auto", "rare"):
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


# --------------------------------------------------------------------------------------------
# Sensitivity of the headline MFPT to the open modelling choices


def _variants() -> list[tuple[str, str, dict[str, Any]]]:
    """(name, description, how): how has ``params`` / ``method`` / ``options`` / ``skip``."""
    d = WalkerParams()
    return [
        ("baseline", "MODEL.md contract (RK4 1 ms, point masses, θ_c 0.1, lift-off allowed)", {}),
        (
            "liftoff_fall",
            "lift-off (toe force clamped to zero) counted as a fall (MODEL.md section 5)",
            {"variant": "liftoff_fall"},
        ),
        (
            "flight_phase",
            "flight phase on floating-base dynamics until a toe touches down",
            {"skip": "not implemented (MODEL.md: 'a later option')"},
        ),
        ("inertia_rods", "uniform-rod segment inertias m l²/12", {"params": _rod_params()}),
        (
            "inertia_rods_head_neck",
            "uniform-rod inertias of head and neck only",
            {"params": _rod_params().replace(i_t=0.0, i_l=0.0)},
        ),
        ("theta_c_0.05", "clearance threshold θ_c = 0.05 rad", {"params": d.replace(theta_c=0.05)}),
        ("theta_c_0.2", "clearance threshold θ_c = 0.2 rad", {"params": d.replace(theta_c=0.2)}),
        ("dt_0.5ms", "RK4 at dt = 0.5 ms", {"params": d.replace(dt=5e-4)}),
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


# --------------------------------------------------------------------------------------------
# Report


def _bar(ctx: Context, total: int, desc: str) -> Any:
    if not ctx.progress:
        return None
    from tqdm.auto import tqdm

    return tqdm(total=total, desc=desc, unit="item")


def _report(ctx: Context, wall: float) -> None:
    pr = ctx.preset
    head = [
        "# headstab reproduce: the paper beside headstab",
        "",
        f"Preset `{pr.name}`; backend `{ctx.backend}`; headstab {_core.__version__}; "
        f"{platform.platform()}, {os.cpu_count()} CPUs, load average "
        f"{', '.join(f'{x:.1f}' for x in os.getloadavg())} at the end; "
        f"RAYON_NUM_THREADS={os.environ.get('RAYON_NUM_THREADS', 'all')}. Wall time "
        f"{wall:.0f} s ({', '.join(f'{k} {v:.0f} s' for k, v in ctx.timings.items())}).",
        "",
        f"Sample sizes: viability sweep {pr.viability}, robustness sweep {pr.robustness} "
        f"(cap {pr.robust_max_steps}, {pr.robust_episodes} episode(s)), MFPT relative interval "
        f"{pr.rel_ci}, rare-event budget {pr.max_wall_s} s per estimate, first importance-sampling"
        f" sample {pr.rare_excursions} excursions.",
        "",
        "## Paper vs headstab",
        "",
        "Verdict rules: "
        + (__doc__ or "")
        .split("Verdict rules (one place: :func:`_verdict`): ")[1]
        .split("\n\n")[0]
        .replace("\n", " "),
        "",
        "| id | paper | ours | 95 % CI | unit | verdict | explanation |",
        "|---|---|---|---|---|---|---|",
    ]
    for r in ctx.rows:
        ci = "—" if r.ci95 is None else f"[{_fmt(r.ci95[0], 3)}, {_fmt(r.ci95[1], 3)}]"
        head.append(
            f"| {r.id} | {_fmt(r.paper)} | {_fmt(r.ours)} | {ci} | {r.unit} | "
            f"{r.verdict or '—'} | {r.explanation} |"
        )
    n_agree = sum(r.verdict == "agree" for r in ctx.rows)
    n_differ = sum(r.verdict == "differ" for r in ctx.rows)
    head += ["", f"{n_agree} agree, {n_differ} differ, {len(ctx.rows) - n_agree - n_differ} "
             "without a number in the paper.", ""]  # fmt: skip
    text = "\n".join(head + ctx.sections)
    (ctx.out / "REPORT.md").write_text(text + "\n")
    (ctx.out / "results.json").write_text(
        json.dumps([r.to_dict() for r in ctx.rows], indent=2, allow_nan=False)
    )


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
