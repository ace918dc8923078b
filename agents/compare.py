"""Baseline-versus-policy robustness: the leaderboard (``headstab compare``) from the agents folder.

    python agents/compare.py --policies runs/ppo/policy.json --sigmas 0.02,0.03,0.04

Same arguments as ``headstab compare`` (see :mod:`headstab_gym.leaderboard`): every controller
(Model B with the paper's PD, the tuned PD, the rigid neck, zero neck torque, and each policy
file, all evaluated natively) meets the same terrain streams with the same estimator at each
texture. Writes ``leaderboard.md``, ``.csv``, ``.json`` and a log-scale plot to ``--out``.
"""

from __future__ import annotations

import sys

from headstab_gym.cli import main as headstab_main


def main(argv: list[str] | None = None) -> int:
    return headstab_main(["compare", *(sys.argv[1:] if argv is None else argv)])


if __name__ == "__main__":
    raise SystemExit(main())
