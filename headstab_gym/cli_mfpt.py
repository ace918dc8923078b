"""``headstab mfpt`` and ``headstab mfpt-curve``: robustness on rough terrain.

``headstab mfpt --model A|B|zero|PATH --sigma 0.02 [--method auto|direct|renewal|rare]
[--rel-ci 0.1] [--seed 0] [--max-wall-s 600] [--json F]``
    one MFPT estimate with its 95 % interval, episodes, falls, censoring, steps and wall time.
``headstab mfpt-curve --sigmas 0.005:0.05:10 --models A,B,POLICY.json [--out DIR]``
    MFPT against the terrain texture for several walkers: ``mfpt_curve.csv``, ``.json`` and a
    log-scale plot with interval bars (the paper's Fig. PlotIdeal; hollow markers and the CSV's
    ``reliable`` column: intervals the estimator's diagnostics flag). Finished points are kept in
    the JSON file under a key of every setting that changes a result (target as given and, for
    a policy file, the SHA-256 of its contents; sigma, method, rel-ci, seed, episodes,
    max-steps, max-wall-s, the importance-sampling proposal and the sigma ladder in effect), so
    an interrupted run resumes where it stopped and a run with other settings computes its own
    points; the CSV and the plot show the points of the current settings only (a policy file
    labelled by its file name). ``--ladder-top`` / ``--no-ladder`` set the state tilt's sigma
    ladder (default ``WALKER_LADDER_TOP``); ``--path-template`` adds importance sampling's
    fall-path template (``path_template=True``)
"""

from __future__ import annotations

import argparse
import csv
import hashlib
import json
import math
import os
from pathlib import Path
from typing import Any

import numpy as np

from headstab_gym import _core
from headstab_gym import cli_types as ct
from headstab_gym.mfpt import (
    KICK_DEFAULT_MAX_SIGMA,
    METHODS,
    PROPOSALS,
    RARE_METHODS,
    WALKER_LADDER_TOP,
    WALKER_PROPOSAL,
    MfptResult,
    default_rare_method,
    mfpt,
    walker_ladder_top,
)


def parse_sigmas(text: str) -> list[float]:
    """``"a:b:n"`` (n evenly spaced values from a to b) or a comma list, each in
    ``[0, MAX_SIGMA]`` rad."""
    if ":" in text:
        parts = text.split(":")
        if len(parts) != 3:
            raise argparse.ArgumentTypeError(f"expected START:STOP:COUNT, got {text!r}")
        a, b, n = float(parts[0]), float(parts[1]), int(parts[2])
        if not (0 <= a < b <= ct.MAX_SIGMA and n >= 2):
            raise argparse.ArgumentTypeError(
                f"need 0 <= START < STOP <= {ct.MAX_SIGMA} and COUNT >= 2: {text!r}"
            )
        return [float(x) for x in np.linspace(a, b, n)]
    try:
        vals = [float(x) for x in text.split(",") if x.strip()]
    except ValueError as e:
        raise argparse.ArgumentTypeError(str(e)) from e
    if not vals or any(not (math.isfinite(v) and 0 <= v <= ct.MAX_SIGMA) for v in vals):
        raise argparse.ArgumentTypeError(f"sigmas must lie in [0, {ct.MAX_SIGMA}] rad: {text!r}")
    return vals


def _print(r: MfptResult) -> None:
    lo, hi = r.ci95
    print(f"target       {r.target}")
    print(f"sigma        {r.sigma:g} rad")
    print(f"method       {r.method}")
    print(
        f"MFPT         {r.estimate:.6g} steps  (95% CI {lo:.6g} .. {hi:.6g}, ±{r.relative_ci:.1%})"
    )
    print(f"episodes     {r.episodes}   falls {r.falls}   censored {r.censored}")
    if not r.reliable:
        print("warning      the estimator's diagnostics flag this interval as unreliable")
    print(f"steps        {r.total_steps} simulated in {r.wall_time_s:.2f} s")
    print("fall reasons " + ", ".join(f"{k}: {v}" for k, v in r.fall_reasons.items()))
    for n in r.notes:
        print(f"note         {n}")


def run_mfpt(args: argparse.Namespace) -> int:
    r = mfpt(
        args.model,
        args.sigma,
        args.method,
        rel_ci=args.rel_ci,
        seed=args.seed,
        episodes=args.episodes,
        max_steps=args.max_steps,
        max_wall_s=args.max_wall_s,
        progress=not args.quiet,
        rare_method=args.rare_method,
        **is_options(args),
    )
    _print(r)
    if args.json:
        Path(args.json).write_text(json.dumps(r.to_dict(), indent=2))
        print(f"wrote {args.json}")
    return 0


def is_options(args: argparse.Namespace) -> dict[str, Any]:
    """``proposal=``, ``ladder_top=`` and ``path_template=`` for ``mfpt()`` when
    ``--proposal``, ``--ladder-top``, ``--no-ladder`` or ``--path-template`` was given (the
    estimator's defaults otherwise); the direct and mesh
    methods draw no importance samples, so they get none."""
    if _samples_no_proposal(args):
        return {}
    if getattr(args, "rare_method", None) not in (None, "is"):
        if (
            args.proposal is not None
            or args.no_ladder
            or args.ladder_top is not None
            or args.path_template
        ):
            raise SystemExit(
                f"--proposal, --ladder-top, --no-ladder and --path-template are "
                f"importance-sampling options; --rare-method {args.rare_method} takes none"
            )
        return {}
    out: dict[str, Any] = {}
    if args.proposal is not None:
        out["proposal"] = args.proposal
    if args.no_ladder:
        out["ladder_top"] = None
    elif args.ladder_top is not None:
        out["ladder_top"] = args.ladder_top
    if args.path_template:
        out["path_template"] = True
    return out


def _ladder_in_effect(target: str, sigma: float, args: argparse.Namespace) -> float | None:
    """The ladder top a point's importance sampling runs with (``None``: no ladder; the
    renewal estimator samples no proposal to fit)."""
    if args.method not in ("rare", "auto") or args.no_ladder:
        return None
    if args.ladder_top is not None:
        return float(args.ladder_top)
    return walker_ladder_top(target, sigma, args.proposal)


def _samples_no_proposal(args: argparse.Namespace) -> bool:
    return args.method in ("direct", "mesh")


_DEFAULT_PROPOSAL_KEY = f"default ({WALKER_PROPOSAL} for A and B)"


def _plot(rows: list[dict[str, Any]], path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(6.4, 4.2))
    # one line per target as given (two policy files may share a file name)
    for model in dict.fromkeys(r["key"]["target"] for r in rows):
        pts = sorted((r for r in rows if r["key"]["target"] == model), key=lambda r: r["sigma"])
        s = np.array([p["sigma"] for p in pts])
        m = np.array([p["estimate"] for p in pts])
        lo = np.array([p["ci95"][0] for p in pts])
        hi = np.array([p["ci95"][1] for p in pts])
        name = pts[0]["label"]
        label = {"A": "Model A (rigid neck)", "B": "Model B (head stabilization)"}.get(name, name)
        bars = ax.errorbar(s, m, yerr=[m - lo, hi - m], marker="o", capsize=3, label=label)
        bad = np.array([not p.get("reliable", True) for p in pts])
        if bad.any():  # hollow markers: the estimator's diagnostics flag the interval
            ax.plot(s[bad], m[bad], "o", mfc="white", mec=bars.lines[0].get_color(), ms=9)
    ax.set_yscale("log")
    ax.set_xlabel("terrain texture sigma (rad)")
    ax.set_ylabel("MFPT (steps)")
    ax.set_title("Mean first passage time against ground texture (hollow: unreliable)")
    ax.grid(True, which="both", alpha=0.3)
    ax.legend()
    fig.tight_layout()
    fig.savefig(path, dpi=150)
    plt.close(fig)


#: Built-in walkers ``mfpt`` accepts by name (any other target is a policy file).
BUILTIN_TARGETS = ("a", "b", "zero", "rigid", "pd")


def _curve_target(text: str) -> dict[str, Any]:
    """What identifies a target of ``mfpt-curve``: the name as given on the command line, for a
    policy file the SHA-256 of its contents (a retrained file at the same path is another
    target), and the label shown in the CSV and the plot (the file name)."""
    if text.lower() in BUILTIN_TARGETS:
        return {"target": text, "sha256": None, "label": text}
    p = Path(text)
    if not p.is_file():
        raise ValueError(
            f"--models: {text!r} is neither a built-in walker ({', '.join(BUILTIN_TARGETS)}) "
            "nor a policy file"
        )
    from headstab_gym.export import NativePolicy

    data = p.read_bytes()
    NativePolicy(data.decode())  # a bad file is refused before any point is computed
    return {"target": text, "sha256": hashlib.sha256(data).hexdigest(), "label": p.name}


def curve_key(t: dict[str, Any], sigma: float, args: argparse.Namespace) -> dict[str, Any]:
    """Every setting that changes a point of the curve; a finished point is reused only when
    its key equals this one."""
    base = {
        "target": t["target"],
        "sha256": t["sha256"],
        "sigma": round(float(sigma), 12),
        "method": args.method,
        "rel_ci": float(args.rel_ci),
        "seed": int(args.seed),
        "episodes": args.episodes,
        "max_steps": args.max_steps,
        "max_wall_s": float(args.max_wall_s),
    }
    if args.method in ("rare", "auto") and (
        default_rare_method(t["target"], sigma, is_options(args)) == "kick"
    ):
        # the kick's conditional Monte Carlo (named only where it is the method, so that the
        # importance-sampling points keep their keys); it fits no proposal
        return {**base, "rare_method": "kick"}
    return {
        **base,
        # the proposal in effect (the default named, so that a change of default recomputes)
        **(
            {}
            if _samples_no_proposal(args)
            else {"proposal": args.proposal or _DEFAULT_PROPOSAL_KEY}
        ),
        # the sigma ladder in effect, named only where there is one (points without keep their
        # keys)
        **({"ladder_top": top} if (top := _ladder_in_effect(t["target"], sigma, args)) else {}),
        # the fall-path template, named only where it is on
        **({"path_template": True} if is_options(args).get("path_template") else {}),
        # a grown importance-sampling point's independent replicates
        **({} if _samples_no_proposal(args) else {"replicates": _core.IS_DEFAULT_REPLICATES}),
    }


def _write_json(path: Path, rows: list[dict[str, Any]]) -> None:
    """Replace ``path`` atomically: a Ctrl-C while writing leaves the previous checkpoint."""
    tmp = path.with_name(path.name + ".tmp")
    tmp.write_text(json.dumps(rows, indent=1))
    os.replace(tmp, path)


def run_curve(args: argparse.Namespace) -> int:
    models = [m.strip() for m in args.models.split(",") if m.strip()]
    if not models:
        raise ValueError("--models: give at least one walker or policy file")
    if args.method != "direct" and min(args.sigmas) <= 0:
        raise ValueError(
            f"--sigmas: the {args.method} estimator needs sigma > 0 (rough terrain); "
            "use --method direct for flat ground"
        )
    targets = [_curve_target(m) for m in models]
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    jpath = out / "mfpt_curve.json"
    try:
        rows: list[dict[str, Any]] = json.loads(jpath.read_text()) if jpath.exists() else []
    except json.JSONDecodeError as e:
        raise ValueError(f"{jpath} is not a curve checkpoint ({e}); move it away") from None
    if not isinstance(rows, list) or not all(isinstance(r, dict) for r in rows):
        raise ValueError(f"{jpath} is not a curve checkpoint (expected a list of rows)")
    # rows of other settings (or of an older format, without a key) stay in the file, unused
    found: dict[str, dict[str, Any]] = {}
    for r in rows:
        if isinstance(r.get("key"), dict):
            found[json.dumps(r["key"], sort_keys=True)] = r
    # a target or sigma given twice is one point
    wanted_by_key: dict[str, tuple[dict[str, Any], float, dict[str, Any]]] = {}
    for t in targets:
        for s in args.sigmas:
            k = curve_key(t, s, args)
            wanted_by_key.setdefault(json.dumps(k, sort_keys=True), (t, s, k))
    wanted = list(wanted_by_key.values())
    todo = [w for w in wanted if json.dumps(w[2], sort_keys=True) not in found]
    from tqdm.auto import tqdm

    bar = tqdm(
        total=len(wanted),
        initial=len(wanted) - len(todo),
        desc="mfpt-curve",
        unit="point",
        disable=args.quiet,
    )
    try:
        for t, sigma, key in todo:
            bar.set_postfix_str(f"{t['label']} sigma={sigma:g}", refresh=False)
            r = mfpt(
                t["target"],
                sigma,
                args.method,
                rel_ci=args.rel_ci,
                seed=args.seed,
                episodes=key["episodes"],
                max_steps=key["max_steps"],
                max_wall_s=key["max_wall_s"],
                progress=not args.quiet,
                **is_options(args),
            )
            d = r.to_dict()
            d["method_requested"] = args.method
            d["label"] = t["label"]
            d["key"] = key
            rows.append(d)
            found[json.dumps(key, sort_keys=True)] = d
            _write_json(jpath, rows)  # checkpoint after every point
            bar.update(1)
    finally:
        bar.close()
    current = [found[json.dumps(k, sort_keys=True)] for _, _, k in wanted]
    with open(out / "mfpt_curve.csv", "w", newline="") as f:
        w = csv.writer(f)
        w.writerow(
            [
                "target",
                "sigma",
                "method",
                "mfpt",
                "ci_lo",
                "ci_hi",
                "episodes",
                "falls",
                "censored",
                "total_steps",
                "wall_time_s",
                "reliable",
            ]
        )
        for r in current:
            w.writerow(
                [
                    r["label"],
                    r["sigma"],
                    r["method"],
                    r["estimate"],
                    r["ci95"][0],
                    r["ci95"][1],
                    r["episodes"],
                    r["falls"],
                    r["censored"],
                    r["total_steps"],
                    r["wall_time_s"],
                    r.get("reliable", True),
                ]
            )
            print(
                f"{r['label']:>6} sigma={r['sigma']:.4f}  MFPT {r['estimate']:12.5g}  "
                f"[{r['ci95'][0]:.4g}, {r['ci95'][1]:.4g}]  ({r['method']})"
            )
    _plot(current, out / "mfpt_curve.png")
    print(f"wrote {out / 'mfpt_curve.csv'}, {jpath} and {out / 'mfpt_curve.png'}")
    return 0


def rel_ci(text: str) -> float:
    """A relative 95 % half-width in (0, 1)."""
    v = ct.positive_float(text)
    if not v < 1:
        raise argparse.ArgumentTypeError(f"must lie in (0, 1), got {text}")
    return v


def mfpt_target(text: str) -> str:
    """``A``, ``B``, ``zero`` or an existing policy file (not a directory)."""
    if text.lower() in BUILTIN_TARGETS:
        return text
    p = Path(text)
    if p.is_dir():
        raise argparse.ArgumentTypeError(f"{text!r} is a directory; expected A, B, zero or a file")
    if not p.is_file():
        raise argparse.ArgumentTypeError(f"expected A, B, zero or a policy file, got {text!r}")
    return text


def _estimator_options(p: argparse.ArgumentParser, rel_ci_default: float) -> None:
    """The estimator's options, shared by ``mfpt`` and ``mfpt-curve``."""
    p.add_argument("--method", choices=METHODS, default="auto", help="estimator")
    p.add_argument(
        "--rel-ci", type=rel_ci, default=rel_ci_default, help="target relative 95%% half-width"
    )
    p.add_argument("--seed", type=ct.nonneg_int, default=0, help="terrain seed")
    p.add_argument(
        "--episodes",
        type=ct.positive_int,
        default=None,
        help="direct episodes; None: enough for --rel-ci",
    )
    p.add_argument(
        "--max-steps", type=ct.positive_int, default=1_000_000, help="cap per direct episode"
    )
    p.add_argument(
        "--max-wall-s",
        type=ct.positive_float,
        default=600.0,
        help="time budget (s) of one estimate: the rare-event sample grows until it is spent",
    )
    add_is_options(p)


def add_is_options(p: argparse.ArgumentParser) -> None:
    """The importance-sampling options: ``--proposal``, the sigma ladder (``--ladder-top``,
    ``--no-ladder``) and ``--path-template``, read back by ``is_options``."""
    p.add_argument(
        "--proposal",
        choices=PROPOSALS,
        default=None,
        help="importance-sampling proposal (default: state_tilt for A and B, mixture otherwise)",
    )
    ladder = p.add_mutually_exclusive_group()
    ladder.add_argument(
        "--ladder-top",
        type=ct.positive_float,
        default=None,
        help="fit the state tilt at this texture (rad, above sigma) and carry it down "
        "(default: "
        + ", ".join(f"{v:g} for {k} below it" for k, v in WALKER_LADDER_TOP.items())
        + ", none otherwise)",
    )
    ladder.add_argument(
        "--no-ladder", action="store_true", help="fit the state tilt at sigma itself"
    )
    p.add_argument(
        "--path-template",
        action="store_true",
        help="add the fall-path template over the proposal (precursors, kick and the slopes "
        "after it proposed together; docs/MODEL.md section 9)",
    )


def add_parsers(sub: Any) -> None:
    fmt = argparse.ArgumentDefaultsHelpFormatter
    m = sub.add_parser("mfpt", help="mean first passage time on rough terrain", formatter_class=fmt)
    m.add_argument(
        "--model", type=mfpt_target, default="B", help="A, B, zero, or an exported policy file"
    )
    m.add_argument("--sigma", type=ct.sigma, default=0.02, help="terrain texture (rad)")
    _estimator_options(m, rel_ci_default=0.1)
    m.add_argument(
        "--rare-method",
        choices=RARE_METHODS,
        default=None,
        help="rare-event method of --method rare/auto: importance sampling (is), splitting of "
        "the walker's state (ams), subset simulation of the slope draws (subset) or conditional "
        "Monte Carlo over the kick (kick; Model B with the paper PD only); default: kick for B "
        f"at sigma <= {KICK_DEFAULT_MAX_SIGMA:g}, is otherwise",
    )
    m.add_argument("--json", type=ct.out_file, default=None, help="write the result here")
    m.add_argument("--quiet", action="store_true", help="no progress bar")
    c = sub.add_parser(
        "mfpt-curve",
        help="MFPT against sigma for several walkers, with a plot",
        formatter_class=fmt,
    )
    c.add_argument(
        "--sigmas",
        type=parse_sigmas,
        default="0.005:0.05:10",  # a string default goes through parse_sigmas
        help="START:STOP:COUNT (evenly spaced) or a comma list (rad)",
    )
    c.add_argument("--models", default="A,B", help="comma list of A, B, zero or policy files")
    _estimator_options(c, rel_ci_default=0.2)
    c.add_argument("--out", type=ct.out_dir, default="results/mfpt_curve", help="output directory")
    c.add_argument("--quiet", action="store_true", help="no progress bars")
