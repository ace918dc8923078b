"""``REPORT.md``: the paper-vs-headstab table, the sensitivity table and the figures."""

from __future__ import annotations

import json
import os
import platform

from headstab_gym import _core
from headstab_gym.reproduce.common import VERDICT_RULES, Context, _fmt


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
        "Verdict rules: " + VERDICT_RULES,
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
