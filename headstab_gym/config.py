"""The configuration of ``HeadStabWalker-v0``, defined once.

Every default lives in the Rust core (``rust/src/env_spec.rs`` and
``rust/src/batch/config.rs``), handed out by ``headstab_gym._core.env_defaults()``;
:class:`EnvConfig` is its typed Python face, and
:func:`make_core` is the one place the envs (the single env, the native vector env and the
Stable-Baselines3 adapter) build their Rust engine from keyword arguments.
"""

from __future__ import annotations

from collections.abc import Iterator, Mapping
from dataclasses import dataclass, field, fields, replace
from typing import Any, Literal

from headstab_gym._core import BatchEnv, WalkerParams, env_defaults

_CORE_DEFAULTS = env_defaults()


def _default(name: str) -> Any:
    return _CORE_DEFAULTS[name]


@dataclass(frozen=True)
class EnvConfig(Mapping[str, Any]):
    """The keyword arguments of ``HeadStabWalker-v0`` (and of its vector envs), resolved.

    The field defaults are the core's (``env_defaults()``); ``EnvConfig()`` is the default env.
    A config is also a read-only mapping from argument name to value, so ``env.config["sigma"]``
    and ``BatchEnv(1, **config)`` work. The meaning of each argument: the env's docstring and
    ``docs/MODEL.md``.
    """

    neck_control: Literal["torque", "residual", "setpoint", "pd", "rigid"] = _default(
        "neck_control"
    )
    terrain_sigma: float = _default("terrain_sigma")
    control_dt: float = _default("control_dt")
    act_at: Literal["period", "heel_strike"] = _default("act_at")
    torque_limits: tuple[float, float] = _default("torque_limits")
    setpoint_range: tuple[float, float] = _default("setpoint_range")
    gain_scales: bool = _default("gain_scales")
    gain_scale_range: float = _default("gain_scale_range")
    neck_law: dict[str, list[float]] | None = _default("neck_law")
    observe_next_slope: bool = _default("observe_next_slope")
    observe_previous_action: bool = _default("observe_previous_action")
    max_walking_steps: int | None = _default("max_walking_steps")
    max_episode_steps: int | None = _default("max_episode_steps")
    params: WalkerParams = field(default_factory=lambda: _default("params").copy())
    step_reward: float = _default("step_reward")
    ctrl_cost_weight: float = _default("ctrl_cost_weight")
    fall_penalty: float = _default("fall_penalty")
    reset_noise_scale: float = _default("reset_noise_scale")

    @classmethod
    def from_core(cls, core: BatchEnv) -> EnvConfig:
        """The configuration a core was built with."""
        return cls(**core.config())

    def replace(self, **changes: Any) -> EnvConfig:
        """A copy with ``changes`` (not validated: :func:`make_core` validates)."""
        return replace(self, **changes)

    def __getitem__(self, key: str) -> Any:
        if key not in _NAMES:
            raise KeyError(key)
        return getattr(self, key)

    def __iter__(self) -> Iterator[str]:
        return iter(_NAMES)

    def __len__(self) -> int:
        return len(_NAMES)


_NAMES: tuple[str, ...] = tuple(f.name for f in fields(EnvConfig))

#: The default configuration.
DEFAULTS = EnvConfig()
#: Env-step limit of the registered id (TimeLimit): 60 s of walking at the default period.
DEFAULT_MAX_EPISODE_STEPS: int = int(round(60.0 / DEFAULTS.control_dt))


def make_core(
    num_envs: int,
    autoreset: Literal["disabled", "next_step", "same_step"],
    config: Mapping[str, Any],
) -> tuple[BatchEnv, EnvConfig]:
    """The Rust engine of ``num_envs`` walkers for the keyword arguments ``config`` (over
    :data:`DEFAULTS`; an unknown argument or a bad value raises ``InvalidArgumentError`` naming
    it), and the resolved configuration."""
    core = BatchEnv(num_envs, autoreset=autoreset, **config)
    return core, EnvConfig.from_core(core)


__all__ = ["DEFAULTS", "DEFAULT_MAX_EPISODE_STEPS", "EnvConfig", "make_core"]
