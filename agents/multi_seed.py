"""Train one configuration with several seeds, then score every seed on the leaderboard streams.

    python agents/multi_seed.py --seeds 0,1,2 --out runs/champion -- \\
        --conf-file agents/champion/hyperparams.yml

Everything after ``--`` goes to ``agents/train.py`` (except ``--seed`` and ``--out``, set per
seed: ``OUT/seed_K``). Seeds run one after the other (``--jobs 2`` runs two at a time, each with
one torch thread); a seed whose ``train.json`` exists is skipped, so a killed driver resumes. Then
each seed's ``policy.json`` is scored with :func:`headstab_gym.leaderboard.score` against Model B
at ``--sigmas`` on the held-out leaderboard streams; ``OUT/seeds.md`` and ``OUT/seeds.json`` hold
the table (MFPT with 95 % interval per seed and sigma, training wall time, selection score).
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
import time
from pathlib import Path

from headstab_gym.cli_mfpt import parse_sigmas
from headstab_gym.leaderboard import controller, markdown, score

HERE = Path(__file__).resolve().parent


def main(argv: list[str] | None = None) -> int:
    argv = list(sys.argv[1:] if argv is None else argv)
    rest: list[str] = []
    if "--" in argv:
        i = argv.index("--")
        argv, rest = argv[:i], argv[i + 1 :]
    ap = argparse.ArgumentParser(
        description=__doc__.split("\n\n")[0],
        formatter_class=argparse.ArgumentDefaultsHelpFormatter,
    )
    ap.add_argument("--seeds", default="0,1,2")
    ap.add_argument("--out", default="runs/multi_seed")
    ap.add_argument("--jobs", type=int, default=1, help="seeds trained at once")
    ap.add_argument("--sigmas", type=parse_sigmas, default=parse_sigmas("0.02,0.03"))
    ap.add_argument("--budget-s", type=float, default=300.0, help="leaderboard budget per cell")
    ap.add_argument("--rel-ci", type=float, default=0.1)
    ap.add_argument("--no-score", action="store_true", help="train only")
    args = ap.parse_args(argv)
    for flag in ("--seed", "--out"):
        if flag in rest:
            raise SystemExit(f"{flag} is set per seed by the driver; remove it after --")
    seeds = [int(s) for s in args.seeds.split(",") if s]
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    todo = [s for s in seeds if not (out / f"seed_{s}" / "train.json").exists()]
    running: list[tuple[int, subprocess.Popen[bytes]]] = []
    t0 = time.perf_counter()
    while todo or running:
        while todo and len(running) < max(1, args.jobs):
            s = todo.pop(0)
            cmd = [sys.executable, str(HERE / "train.py"), *rest, "--seed", str(s)]
            cmd += ["--out", str(out / f"seed_{s}")]
            print("+", " ".join(cmd), flush=True)
            running.append((s, subprocess.Popen(cmd)))
        time.sleep(1.0)
        for s, p in list(running):
            if p.poll() is not None:
                running.remove((s, p))
                if p.returncode != 0:
                    raise SystemExit(f"seed {s} failed with exit code {p.returncode}")
    train_wall = time.perf_counter() - t0
    if args.no_score:
        return 0
    ctrls = [controller("B")] + [controller(str(out / f"seed_{s}" / "policy.json")) for s in seeds]
    for s, c in zip(seeds, ctrls[1:], strict=True):
        c.key = c.label = f"seed {s}"
    rows = score(ctrls, args.sigmas, method="direct", rel_ci=args.rel_ci, budget_s=args.budget_s)
    for s in seeds:
        rec = json.loads((out / f"seed_{s}" / "train.json").read_text())
        for r in rows:
            if r["controller"] == f"seed {s}":
                r["train_wall_s"] = rec["wall_time_s"]
                r["selection_score"] = rec.get("best_selection_score")
    (out / "seeds.json").write_text(json.dumps(rows, indent=1))
    (out / "seeds.md").write_text(markdown(rows))
    print(markdown(rows))
    print(f"driver wall time {train_wall:.0f} s; wrote {out}/seeds.md")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
