"""Baseline policies. Every policy follows one protocol: ``policy(obs_batch) -> actions``.

``obs_batch`` is ``(N, obs_dim)`` (or a single ``(obs_dim,)`` observation) in the env's layout;
the result is ``(N, 2)`` (or ``(2,)``) float32 in [-1, 1], the env's normalized action.
"""

from __future__ import annotations

from typing import Any, Protocol, runtime_checkable

import numpy as np

from headstab_gym._core import WalkerParams
from headstab_gym.envs.walker import TORQUE_LIMITS

# observation indices (see HeadStabWalkerEnv's docstring)
GAMMA, BETA, GAMMA_DOT, BETA_DOT = 4, 5, 10, 11


@runtime_checkable
class Policy(Protocol):
    """``policy(obs_batch) -> actions``."""

    def __call__(self, obs: np.ndarray) -> np.ndarray: ...


def _limits_of(env: Any) -> tuple[float, float]:
    base = getattr(env, "unwrapped", env)
    return tuple(getattr(base, "torque_limits", TORQUE_LIMITS))  # type: ignore[return-value]


class PDHeadStabilization:
    """The paper's head stabilization computed from the observation.

    ``tau_n = -K_n,p gamma - K_n,d gamma'``, ``tau_h = -K_h,p beta - K_h,d beta'`` with the gains
    of ``params``, divided by the env's torque limits. In ``"torque"`` mode this reproduces the
    built-in ``"pd"`` mode up to holding the torque over each control period.
    """

    def __init__(
        self,
        params: WalkerParams | None = None,
        torque_limits: tuple[float, float] = TORQUE_LIMITS,
    ) -> None:
        p = params if params is not None else WalkerParams()
        self.gains = np.array([[p.k_n_p, p.k_n_d], [p.k_h_p, p.k_h_d]], dtype=np.float64)
        self.torque_limits = np.asarray(torque_limits, dtype=np.float64)
        if self.torque_limits.shape != (2,) or np.any(self.torque_limits <= 0):
            raise ValueError(f"torque_limits must be two positive numbers, got {torque_limits}")

    @classmethod
    def from_env(cls, env: Any) -> PDHeadStabilization:
        """The law with the gains and torque limits of ``env`` (single, vector or SB3)."""
        base = getattr(env, "unwrapped", env)
        params = getattr(base, "params", None)
        return cls(params=params, torque_limits=_limits_of(env))

    def torques(self, obs: np.ndarray) -> np.ndarray:
        """Neck and head torques (N m), shape ``(..., 2)``."""
        o = np.asarray(obs, dtype=np.float64)
        k = self.gains
        tau_n = -k[0, 0] * o[..., GAMMA] - k[0, 1] * o[..., GAMMA_DOT]
        tau_h = -k[1, 0] * o[..., BETA] - k[1, 1] * o[..., BETA_DOT]
        return np.stack([tau_n, tau_h], axis=-1)

    def __call__(self, obs: np.ndarray) -> np.ndarray:
        a = self.torques(obs) / self.torque_limits
        return np.clip(a, -1.0, 1.0).astype(np.float32)


class ZeroTorque:
    """No neck or head torque (a passive, unactuated neck in ``"torque"`` mode)."""

    def __call__(self, obs: np.ndarray) -> np.ndarray:
        o = np.asarray(obs)
        return np.zeros((*o.shape[:-1], 2), dtype=np.float32)


__all__ = ["PDHeadStabilization", "Policy", "ZeroTorque"]
