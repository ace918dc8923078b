"""RL-Zoo3 hyperparameter files of ``HeadStabWalker-v0`` (PPO, SAC, TD3), shipped with the package.

``agents/train.py`` reads them by default; RL-Zoo3 takes the same files::

    python -m rl_zoo3.train --algo ppo --env HeadStabWalker-v0 --gym-packages headstab_gym \\
        --conf-file "$(python -m headstab_gym.hyperparams ppo)"
"""

from __future__ import annotations

from pathlib import Path

HERE = Path(__file__).resolve().parent
ALGOS = ("ppo", "sac", "td3")


def path(algo: str) -> Path:
    """The hyperparameter file of ``algo`` (``ppo``, ``sac`` or ``td3``)."""
    if algo not in ALGOS:
        raise ValueError(f"no hyperparameter file for {algo!r}; have {ALGOS}")
    return HERE / f"{algo}.yml"
