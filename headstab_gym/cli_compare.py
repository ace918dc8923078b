"""``headstab compare``: the leaderboard of neck controllers (:mod:`headstab_gym.leaderboard`)."""

from __future__ import annotations

import argparse
from pathlib import Path
from typing import Any

from headstab_gym import cli_types as ct
from headstab_gym.cli_mfpt import parse_sigmas
from headstab_gym.leaderboard import DEFAULT_BASELINES, controller, score, write
from headstab_gym.streams import LEADERBOARD_SEED


def add_parser(sub: Any) -> None:
    c = sub.add_parser(
        "compare",
        help="leaderboard: MFPT of policies and baselines on the same terrain",
        formatter_class=argparse.ArgumentDefaultsHelpFormatter,
    )
    c.add_argument("--policies", default="", help="comma-separated policy files")
    c.add_argument("--baselines", default=",".join(DEFAULT_BASELINES), help="built-in controllers")
    c.add_argument("--sigmas", type=parse_sigmas, default=parse_sigmas("0.02,0.03"))
    c.add_argument("--method", choices=["auto", "direct", "rare"], default="auto")
    c.add_argument("--rel-ci", type=rel_ci, default=0.1, help="target relative CI half-width")
    c.add_argument(
        "--budget-s", type=ct.positive_float, default=120.0, help="time budget per cell (s)"
    )
    c.add_argument("--seed", type=ct.nonneg_int, default=LEADERBOARD_SEED, help="terrain key")
    c.add_argument("--out", type=ct.out_dir, default="results/leaderboard", help="output directory")
    c.add_argument("--quiet", action="store_true", help="no progress output")


def rel_ci(text: str) -> float:
    v = ct.positive_float(text)
    if not v < 1:
        raise argparse.ArgumentTypeError(f"must lie in (0, 1), got {text}")
    return v


def run(args: argparse.Namespace) -> int:
    specs = [b for b in args.baselines.split(",") if b] + [p for p in args.policies.split(",") if p]
    if not specs:
        raise ValueError("nothing to compare: give --policies and/or --baselines")
    ctrls = [controller(s) for s in specs]
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    rows = score(
        ctrls,
        args.sigmas,
        method=args.method,
        rel_ci=args.rel_ci,
        budget_s=args.budget_s,
        seed=args.seed,
        progress=not args.quiet,
    )
    paths = write(rows, out)
    print(paths["md"].read_text())
    print("wrote " + ", ".join(str(p) for p in paths.values()))
    return 0
