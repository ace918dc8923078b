"""Baseline policies. Every policy follows one protocol: ``policy(obs_batch) -> actions``.

``obs_batch`` is ``(N, obs_dim)`` (or a single ``(obs_dim,)`` observation) in the env's layout;
the result is ``(N, 2)`` (or ``(2,)``) float32 in [-1, 1], the env's normalized action.
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any, Protocol, runtime_checkable

import numpy as np

from headstab_gym._core import WalkerParams
from headstab_gym.envs.walker import DEFAULT_NECK_CONTROL, TORQUE_LIMITS

# observation indices (see HeadStabWalkerEnv's docstring)
GAMMA, BETA, GAMMA_DOT, BETA_DOT = 4, 5, 10, 11


@runtime_checkable
class Policy(Protocol):
    """``policy(obs_batch) -> actions``."""

    def __call__(self, obs: np.ndarray) -> np.ndarray: ...


def _base(env: Any) -> Any:
    return getattr(env, "unwrapped", env)


class PDHeadStabilization:
    """The paper's head stabilization played as a policy in an env of mode ``neck_control``.

    - ``"torque"``: ``tau_n = -K_n,p gamma - K_n,d gamma'``, ``tau_h = -K_h,p beta - K_h,d
      beta'`` computed from the observation with the gains of ``params``, divided by the torque
      limits (held over the control period, so it approaches Model B only as ``control_dt``
      approaches the physics step);
    - ``"setpoint"`` and ``"residual"``: the zero action, which is the paper's PD exactly (the
      env runs it at the physics rate);
    - ``"pd"``, ``"rigid"``: the action is ignored (zeros).

    ``env_kwargs`` holds the env settings it assumes (merged by :func:`headstab_gym.mfpt.mfpt`
    when it evaluates the policy through the vector env).
    """

    def __init__(
        self,
        params: WalkerParams | None = None,
        neck_control: str = DEFAULT_NECK_CONTROL,
        torque_limits: tuple[float, float] = TORQUE_LIMITS,
        action_dim: int = 2,
    ) -> None:
        p = params if params is not None else WalkerParams()
        self.gains = np.array([[p.k_n_p, p.k_n_d], [p.k_h_p, p.k_h_d]], dtype=np.float64)
        self.torque_limits = np.asarray(torque_limits, dtype=np.float64)
        if self.torque_limits.shape != (2,) or not np.all(self.torque_limits > 0):
            raise ValueError(f"torque_limits must be two positive numbers, got {torque_limits}")
        if neck_control not in ("torque", "residual", "setpoint", "pd", "rigid"):
            raise ValueError(f"unknown neck_control {neck_control!r}")
        if action_dim not in (2, 4) or (action_dim == 4 and neck_control != "setpoint"):
            raise ValueError(f"action_dim must be 2 (or 4 in setpoint mode), got {action_dim}")
        self.neck_control = neck_control
        self.action_dim = int(action_dim)
        self.env_kwargs: dict[str, Any] = {"neck_control": neck_control}
        if neck_control == "torque":
            self.env_kwargs["torque_limits"] = tuple(float(v) for v in self.torque_limits)
        if action_dim == 4:
            self.env_kwargs["gain_scales"] = True

    @classmethod
    def from_env(cls, env: Any) -> PDHeadStabilization:
        """The law in the mode, with the gains and torque limits, of ``env`` (single, vector or
        SB3)."""
        base = _base(env)
        core = getattr(base, "core", None) or getattr(base, "_core", None)
        dim = int(core.action_dim) if core is not None else 2
        return cls(
            params=getattr(base, "params", None),
            neck_control=getattr(base, "neck_control", DEFAULT_NECK_CONTROL),
            torque_limits=tuple(getattr(base, "torque_limits", TORQUE_LIMITS)),
            action_dim=dim,
        )

    def torques(self, obs: np.ndarray) -> np.ndarray:
        """The paper's neck and head torques (N m) at the observed state, shape ``(..., 2)``."""
        o = np.asarray(obs, dtype=np.float64)
        k = self.gains
        tau_n = -k[0, 0] * o[..., GAMMA] - k[0, 1] * o[..., GAMMA_DOT]
        tau_h = -k[1, 0] * o[..., BETA] - k[1, 1] * o[..., BETA_DOT]
        return np.stack([tau_n, tau_h], axis=-1)

    def __call__(self, obs: np.ndarray) -> np.ndarray:
        o = np.asarray(obs)
        if self.neck_control != "torque":
            return np.zeros((*o.shape[:-1], self.action_dim), dtype=np.float32)
        a = self.torques(o) / self.torque_limits
        return np.clip(a, -1.0, 1.0).astype(np.float32)


class ZeroTorque:
    """No neck or head torque: the zero action of ``"torque"`` mode (a passive, unactuated neck).

    ``env_kwargs`` selects torque mode when :func:`headstab_gym.mfpt.mfpt` evaluates it; the
    native equivalent is the built-in target ``"zero"``.
    """

    env_kwargs: dict[str, Any] = {"neck_control": "torque"}

    def __call__(self, obs: np.ndarray) -> np.ndarray:
        o = np.asarray(obs)
        return np.zeros((*o.shape[:-1], 2), dtype=np.float32)


#: The tuned PD's policy file, written by ``agents/tune_pd.py`` (its ``meta`` holds the search
#: command, the objective, the number of trials and the held-out scores).
TUNED_PD_FILE = Path(__file__).resolve().parent / "data" / "tuned_pd.json"


class TunedPD:
    """The tuned-PD baseline: the best linear neck law found by a documented search.

    ``tau = bias - K x`` on ``x = (alpha, gamma, beta, alpha', gamma', beta')`` at the physics
    rate, like the paper's PD, with the gains found by ``agents/tune_pd.py`` (Optuna, on the
    tuning streams of :mod:`headstab_gym.streams`, scored on the held-out leaderboard streams);
    the numbers and the commands are in :data:`TUNED_PD_FILE` (``TunedPD().meta``).

    As a policy it plays in the env of ``env_kwargs`` (``neck_control="pd"`` with this law), where
    the action is ignored; :func:`headstab_gym.mfpt.mfpt` evaluates it natively. The law also
    serves as the base of the ``"setpoint"`` and ``"residual"`` modes
    (``gym.make(..., neck_law=TunedPD().neck_law)``).
    """

    name = "tuned_pd"

    def __init__(self, neck_law: dict[str, Any] | None = None) -> None:
        if neck_law is None:
            doc = json.loads(TUNED_PD_FILE.read_text())
            neck_law = doc["control"]["neck_law"]
            self.meta: dict[str, Any] = dict(doc.get("meta") or {})
        else:
            self.meta = {}
        self.neck_law: dict[str, Any] = {
            "neck": [float(v) for v in neck_law["neck"]],
            "head": [float(v) for v in neck_law["head"]],
            "bias": [float(v) for v in neck_law.get("bias", (0.0, 0.0))],
        }
        if len(self.neck_law["neck"]) != 6 or len(self.neck_law["head"]) != 6:
            raise ValueError("a neck law has 6 neck gains and 6 head gains")
        self.env_kwargs: dict[str, Any] = {"neck_control": "pd", "neck_law": self.neck_law}

    def torques(self, obs: np.ndarray) -> np.ndarray:
        """The law's neck and head torques (N m) at the observed state, shape ``(..., 2)``."""
        o = np.asarray(obs, dtype=np.float64)
        x = np.stack([o[..., i] for i in (3, 4, 5, 9, 10, 11)], axis=-1)
        k = np.array([self.neck_law["neck"], self.neck_law["head"]])
        return np.asarray(self.neck_law["bias"]) - x @ k.T

    def __call__(self, obs: np.ndarray) -> np.ndarray:
        o = np.asarray(obs)
        return np.zeros((*o.shape[:-1], 2), dtype=np.float32)


__all__ = ["TUNED_PD_FILE", "PDHeadStabilization", "Policy", "TunedPD", "ZeroTorque"]
