"""headstab_gym: planar anthropometric walkers with active head stabilization.

The physics (exact hybrid dynamics, terrain, falls, batched stepping) lives in the Rust core,
exposed as the native module :mod:`headstab_gym._core`. This package adds the Gymnasium
environments, baseline policies and the ``headstab`` command line.

``import headstab_gym`` registers ``HeadStabWalker-v0``;
``gym.make("headstab_gym:HeadStabWalker-v0")`` works without a prior import.
"""

from __future__ import annotations

from headstab_gym._core import (
    COORD_NAMES,
    FALL_REASONS,
    NUMERIC_FIELDS,
    SECTION_NAMES,
    HeadstabError,
    InvalidArgumentError,
    InvalidParameterError,
    LimitCycle,
    NoFixedPointError,
    SimulationDivergedError,
    Walker,
    WalkerParams,
    paper_limit_cycle_table,
)
from headstab_gym._core import __version__ as __version__

ENV_ID = "HeadStabWalker-v0"
# after the native module
from headstab_gym.config import DEFAULTS as ENV_DEFAULTS  # noqa: E402
from headstab_gym.config import EnvConfig  # noqa: E402

__all__ = [
    "COORD_NAMES",
    "ENV_DEFAULTS",
    "ENV_ID",
    "EnvConfig",
    "FALL_REASONS",
    "NUMERIC_FIELDS",
    "SECTION_NAMES",
    "HeadstabError",
    "InvalidArgumentError",
    "InvalidParameterError",
    "LimitCycle",
    "NoFixedPointError",
    "SimulationDivergedError",
    "Walker",
    "WalkerParams",
    "paper_limit_cycle_table",
    "register_envs",
]


def register_envs() -> None:
    """Register ``HeadStabWalker-v0`` with Gymnasium (idempotent)."""
    import gymnasium as gym

    from headstab_gym.config import DEFAULT_MAX_EPISODE_STEPS

    if ENV_ID in gym.registry:
        return
    gym.register(
        id=ENV_ID,
        entry_point="headstab_gym.envs.walker:HeadStabWalkerEnv",
        vector_entry_point="headstab_gym.vector:HeadStabVectorEnv",
        max_episode_steps=DEFAULT_MAX_EPISODE_STEPS,
    )


register_envs()
