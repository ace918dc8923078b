"""The ``headstab`` command line.

``headstab limit-cycle --model A|B``
    solve the fixed point and print it beside the paper's table, with period, length, speed and
    Floquet multipliers.
``headstab simulate --model B --sigma 0.02 --steps 100 --seed 0 [--csv F] [--video F] [--quiet]``
    walk on rough terrain, print a per-step summary and the fall reason, write the per-step
    records as CSV and an optional video (.gif with Pillow, .mp4 with imageio[ffmpeg]).
``headstab mfpt ...``, ``headstab mfpt-curve ...``
    robustness on rough terrain (see :mod:`headstab_gym.cli_mfpt`).
``headstab fall-paths --model B --sigma 0.0075 [--top 20]``
    the heaviest falls of a rare-event run, draw by draw (see :mod:`headstab_gym.cli_fall_paths`).
``headstab compare --policies P.json --sigmas 0.02,0.03``
    the leaderboard: policies against the baselines on the same terrain
    (see :mod:`headstab_gym.leaderboard`).
``headstab reproduce [--quick|--full] --out DIR [--backend local|ray] [--address A] [--resume]``
    every table and figure of the paper beside ours (see :mod:`headstab_gym.reproduce`).
"""

from __future__ import annotations

import argparse
import csv
import os
import sys
from collections.abc import Mapping
from typing import Any

import numpy as np

from headstab_gym import __version__, cli_compare, cli_fall_paths, cli_mfpt
from headstab_gym import cli_types as ct
from headstab_gym._core import (
    SECTION_NAMES,
    HeadstabError,
    Walker,
    paper_limit_cycle_table,
    skeleton_points,
)


def _limit_cycle(args: argparse.Namespace) -> int:
    w = Walker(args.model)
    lc = w.limit_cycle()
    paper = paper_limit_cycle_table(args.model)
    print(
        f"Model {args.model} limit cycle (Newton, residual {lc.residual:.2e}, "
        f"{lc.iterations} iterations)"
    )
    print(f"{'entry':>14} {'ours':>13} {'paper':>13} {'difference':>12}")
    for name, ours, ref in zip(SECTION_NAMES, lc.xi, paper, strict=True):
        print(f"{name:>14} {ours:13.5e} {ref:13.5e} {ours - ref:12.3e}")
    note = theta_dot_note(lc.xi, paper)
    if note:
        print(note)
    print(f"step period  {lc.step_period:.6f} s")
    print(f"step length  {lc.step_length:.6f} m")
    print(f"speed        {lc.speed:.6f} m/s")
    mods = ", ".join(f"{m:.4f}" for m in lc.floquet_moduli)
    print(f"|Floquet multipliers| {mods}")
    print(f"stable: {lc.stable}")
    return 0


def theta_dot_note(ours: Any, paper: Any) -> str | None:
    """One line explaining the sign of theta_dot when ours and the paper's table disagree."""
    k = SECTION_NAMES.index("theta_dot")
    a, b = float(ours[k]), float(paper[k])
    if a * b >= 0:
        return None
    motion = "retracting, theta falling" if a < 0 else "still swinging forward"
    return (
        f"note: theta_dot is d(theta)/dt, positive when the swing leg moves forward relative to "
        f"the stance leg; ours ({a:+.3g} rad/s: at heel strike the swing leg is {motion}) has "
        f"the opposite sign of the paper's entry ({b:+.3g}), in both models (docs/MODEL.md, "
        f"section 2): the paper's column most likely reports the inter-leg rate with "
        f"the opposite orientation (backward swing positive), so compare magnitudes."
    )


def _frames(
    w: Walker, traj: Mapping[str, Any], fps: float, size: tuple[int, int]
) -> list[np.ndarray]:
    from headstab_gym.rendering import draw_walker

    t = traj["t"]
    if len(t) == 0:
        return []
    toe = traj["stance_toe"]
    slope = traj["slope"]
    # footholds: the stance toe and its slope at every change of stance
    change = np.r_[True, np.any(np.diff(toe, axis=0) != 0, axis=1)]
    holds = np.c_[toe[change], slope[change]]
    first_of = np.cumsum(change) - 1
    out = []
    params = w.params
    for target in np.arange(t[0], t[-1], 1.0 / fps):
        k = min(int(np.searchsorted(t, target)), len(t) - 1)
        s = skeleton_points(traj["q"][k], params)
        ox, oy = toe[k]
        data = {key: (v[0] + ox, v[1] + oy) for key, v in s.items() if key != "masses"}
        data["masses"] = s["masses"] + np.array([ox, oy])
        data["stance_toe"] = (ox, oy)
        j = first_of[k]
        data["footholds"] = holds[max(0, j - 10) : j + 1]
        data["time"] = float(t[k])
        data["steps"] = int(traj["step"][k])
        out.append(draw_walker(data, width=size[1], height=size[0]))
    return out


def _write_video(path: str, frames: list[np.ndarray], fps: float) -> None:
    if path.lower().endswith(".gif"):
        from PIL import Image

        imgs = [Image.fromarray(f) for f in frames]
        imgs[0].save(path, save_all=True, append_images=imgs[1:], duration=int(1000 / fps), loop=0)
        return
    try:
        import imageio.v2 as imageio
    except ImportError as e:  # pragma: no cover - depends on the environment
        raise SystemExit("--video needs imageio (pip install 'headstab-gym[video]')") from e
    imageio.mimsave(path, frames, fps=fps)


def _simulate(args: argparse.Namespace) -> int:
    from tqdm.auto import tqdm

    w = Walker(args.model)
    record = args.video is not None
    with tqdm(total=args.steps, desc="simulate", unit="step", disable=args.quiet) as bar:
        r = w.simulate(
            args.steps,
            sigma=args.sigma,
            seed=args.seed,
            record=record,
            stride=1,
            progress=None if args.quiet else (lambda n: bar.update(n - bar.n)),
        )
        bar.update(r["steps"] - bar.n)
    print(
        f"Model {args.model}, sigma = {args.sigma} rad, seed {args.seed}: first slope "
        f"{r['first_slope']:+.4f}"
    )
    print(f"{'step':>5} {'time':>9} {'period':>8} {'length':>8} {'next slope':>11} {'theta':>8}")
    for k in range(r["steps"]):
        print(
            f"{r['index'][k]:5d} {r['time'][k]:9.4f} {r['period'][k]:8.4f} "
            f"{r['step_length'][k]:8.4f} {r['next_slope'][k]:+11.4f} {r['xi'][k, 0]:8.4f}"
        )
    if r["fall_reason"] is None:
        print(f"walked all {r['steps']} steps without falling")
    else:
        side = "forward" if r["fall_forward"] else "backward"
        print(f"fell after {r['steps']} steps: {r['fall_reason']} ({side})")
    if args.csv:
        with open(args.csv, "w", newline="") as fh:
            wr = csv.writer(fh)
            wr.writerow(
                [
                    "index",
                    "time",
                    "period",
                    "step_length",
                    "advance",
                    "next_slope",
                    "liftoff",
                    "max_extension",
                    "toe_off_impulse",
                    *SECTION_NAMES,
                ]
            )
            for k in range(r["steps"]):
                wr.writerow(
                    [
                        r["index"][k],
                        r["time"][k],
                        r["period"][k],
                        r["step_length"][k],
                        r["advance"][k],
                        r["next_slope"][k],
                        int(r["liftoff"][k]),
                        r["max_extension"][k],
                        r["toe_off_impulse"][k],
                        *r["xi"][k],
                    ]
                )
        print(f"wrote {args.csv}")
    if args.video:
        frames = _frames(w, r["trajectory"], args.fps, (360, 480))
        _write_video(args.video, frames, args.fps)
        print(f"wrote {args.video} ({len(frames)} frames at {args.fps} fps)")
    return 0


def build_parser() -> argparse.ArgumentParser:
    fmt = argparse.ArgumentDefaultsHelpFormatter
    ap = argparse.ArgumentParser(
        prog="headstab", description=__doc__.split("\n\n")[0], formatter_class=fmt
    )
    ap.add_argument("--version", action="version", version=f"headstab {__version__}")
    sub = ap.add_subparsers(dest="cmd", required=True)
    lc = sub.add_parser(
        "limit-cycle", help="fixed point beside the paper's table", formatter_class=fmt
    )
    lc.add_argument("--model", choices=["A", "B"], default="B")
    sim = sub.add_parser("simulate", help="walk on rough terrain", formatter_class=fmt)
    sim.add_argument("--model", choices=["A", "B"], default="B")
    sim.add_argument("--sigma", type=ct.sigma, default=0.02, help="terrain texture (rad)")
    sim.add_argument(
        "--steps",
        type=positive_steps,
        default=100,
        help=f"walking steps (at most {ct.MAX_SIMULATE_STEPS})",
    )
    sim.add_argument("--seed", type=ct.nonneg_int, default=0)
    sim.add_argument("--csv", type=ct.out_file, default=None, help="write per-step records here")
    sim.add_argument(
        "--video", type=ct.out_file, default=None, help="write a video here (.gif or .mp4)"
    )
    sim.add_argument("--fps", type=ct.positive_float, default=30.0)
    sim.add_argument("--quiet", action="store_true", help="no progress bar")
    cli_mfpt.add_parsers(sub)
    cli_fall_paths.add_parser(sub)
    cli_compare.add_parser(sub)
    rep = sub.add_parser(
        "reproduce", help="the paper's tables and figures beside ours", formatter_class=fmt
    )
    size = rep.add_mutually_exclusive_group()
    for name in ("smoke", "quick", "full"):
        size.add_argument(f"--{name}", dest="preset", action="store_const", const=name)
    rep.add_argument("--out", type=ct.out_dir, required=True, help="output directory")
    rep.add_argument("--backend", choices=["local", "ray"], default="local")
    rep.add_argument("--address", default=None, help="Ray cluster address (default: local)")
    rep.add_argument(
        "--workers", type=ct.positive_int, default=None, help="CPUs of a local Ray instance"
    )
    rep.add_argument("--resume", action="store_true", help="continue a run in --out")
    rep.add_argument("--quiet", action="store_true", help="no progress bars")
    return ap


def positive_steps(text: str) -> int:
    v = ct.positive_int(text)
    if v > ct.MAX_SIMULATE_STEPS:
        raise argparse.ArgumentTypeError(
            f"at most {ct.MAX_SIMULATE_STEPS} steps are kept in memory, got {v}; "
            "use `headstab mfpt` for long runs"
        )
    return v


def main(argv: list[str] | None = None) -> int:
    """Run the command; exit code 0 on success, 2 on bad input (with ``headstab: error: ...``),
    130 on Ctrl-C (no traceback)."""
    ap = build_parser()
    args = ap.parse_args(argv)
    try:
        code = _dispatch(args)
        sys.stdout.flush()  # a closed pipe surfaces here, not at interpreter shutdown
        return code
    except KeyboardInterrupt:
        print("headstab: interrupted", file=sys.stderr)
        return 130
    except BrokenPipeError:
        # the reader of stdout went away (`headstab limit-cycle | head`): not an error; keep
        # Python's shutdown from failing on the closed pipe once more
        os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())
        return 0
    except (HeadstabError, ValueError, OSError) as e:
        print(f"headstab: error: {e}", file=sys.stderr)
        return 2


def _dispatch(args: argparse.Namespace) -> int:
    if args.cmd == "limit-cycle":
        return _limit_cycle(args)
    if args.cmd == "mfpt":
        return cli_mfpt.run_mfpt(args)
    if args.cmd == "mfpt-curve":
        return cli_mfpt.run_curve(args)
    if args.cmd == "fall-paths":
        return cli_fall_paths.run(args)
    if args.cmd == "compare":
        return cli_compare.run(args)
    if args.cmd == "reproduce":
        from headstab_gym import reproduce

        rows = reproduce.run(
            args.out,
            args.preset or "quick",
            backend=args.backend,
            address=args.address,
            workers=args.workers,
            resume=args.resume,
            progress=not args.quiet,
        )
        agree = sum(r["verdict"] == "agree" for r in rows)
        print(f"wrote {args.out}/REPORT.md and results.json ({len(rows)} rows, {agree} agree)")
        return 0
    return _simulate(args)


if __name__ == "__main__":
    sys.exit(main())
