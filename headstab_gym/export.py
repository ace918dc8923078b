"""Export Stable-Baselines3 neck controllers to the native Rust MLP (``headstab-policy-v1``).

The exported file holds everything the core needs to act exactly as the trained policy does in
``HeadStabWalker-v0``: the network's weights and activations, the VecNormalize observation
statistics (if any), and the env settings the policy was trained with (action mode, control
period, torque limits, observation layout, walker parameters). The deterministic action is
reproduced: PPO/A2C take the Gaussian mean, SAC/TD3 the tanh-squashed actor output; the env then
clips to [-1, 1] and scales by the torque limits.

>>> from headstab_gym.export import export_sb3, NativePolicy     # doctest: +SKIP
>>> text = export_sb3(model, "policy.json", env=env, vec_normalize=vn)  # doctest: +SKIP
>>> NativePolicy.load("policy.json")(obs_batch)                 # doctest: +SKIP
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import numpy as np

from headstab_gym._core import NativePolicy as _NativePolicy

FORMAT = "headstab-policy-v1"

_ACTIVATIONS = {
    "Tanh": "tanh",
    "ReLU": "relu",
    "ELU": "elu",
    "Sigmoid": "sigmoid",
    "Identity": "identity",
}


def _sequential_layers(seq: Any) -> tuple[list[dict[str, Any]], list[str]]:
    """Dense layers and the activation following each (``identity`` when none)."""
    import torch.nn as nn

    layers: list[dict[str, Any]] = []
    acts: list[str] = []
    for mod in seq if isinstance(seq, nn.Sequential) else [seq]:
        if isinstance(mod, nn.Linear):
            layers.append(
                {
                    "weight": mod.weight.detach().cpu().double().numpy().tolist(),
                    "bias": mod.bias.detach().cpu().double().numpy().tolist(),
                }
            )
            acts.append("identity")
        elif type(mod).__name__ in _ACTIVATIONS:
            if not layers:
                raise ValueError("an activation before the first linear layer is not supported")
            acts[-1] = _ACTIVATIONS[type(mod).__name__]
        elif isinstance(mod, nn.Flatten):
            continue
        else:
            raise ValueError(f"unsupported module in the policy network: {type(mod).__name__}")
    return layers, acts


def _mlp_of(model: Any) -> dict[str, Any]:
    """The deterministic actor of an SB3 model as dense layers."""
    policy = model.policy
    extractor = getattr(policy, "features_extractor", None)
    if extractor is not None and type(extractor).__name__ != "FlattenExtractor":
        raise ValueError(f"only FlattenExtractor features are supported, got {type(extractor)}")
    if hasattr(policy, "mlp_extractor") and hasattr(policy, "action_net"):  # PPO, A2C
        if getattr(policy, "squash_output", False):
            raise ValueError("squashed-output actor-critic policies (gSDE) are not supported")
        hidden, acts = _sequential_layers(policy.mlp_extractor.policy_net)
        head, head_acts = _sequential_layers(policy.action_net)
        layers, acts = hidden + head, acts + head_acts
    elif hasattr(policy, "actor") and hasattr(policy.actor, "latent_pi"):  # SAC
        hidden, acts = _sequential_layers(policy.actor.latent_pi)
        head, head_acts = _sequential_layers(policy.actor.mu)
        layers, acts = hidden + head, acts + head_acts
        acts[-1] = "tanh"
    elif hasattr(policy, "actor") and hasattr(policy.actor, "mu"):  # TD3, DDPG
        layers, acts = _sequential_layers(policy.actor.mu)
    else:
        raise ValueError(f"unsupported SB3 policy: {type(policy).__name__}")
    hidden_acts = set(acts[:-1])
    if len(hidden_acts) > 1:
        raise ValueError(f"mixed hidden activations are not supported: {hidden_acts}")
    return {
        "layers": layers,
        "activation": hidden_acts.pop() if hidden_acts else "identity",
        "output_activation": acts[-1],
        "obs_norm": None,
    }


def _control_of(env: Any) -> tuple[dict[str, Any], dict[str, Any] | None]:
    base = getattr(env, "unwrapped", env)
    mode = getattr(base, "neck_control", "torque")
    if mode not in ("torque", "residual"):
        raise ValueError(f"only 'torque' and 'residual' policies can be exported, env has {mode!r}")
    names = list(getattr(base, "obs_names", []))
    control = {
        "mode": mode,
        "control_dt": float(base.control_dt),
        "torque_limits": [float(v) for v in base.torque_limits],
        "observe_next_slope": bool(names and names[-1] == "next_slope"),
    }
    params = getattr(base, "params", None)
    return control, (params.to_dict() if params is not None else None)


def export_sb3(
    model: Any,
    path: str | Path | None = None,
    *,
    env: Any = None,
    vec_normalize: Any = None,
    control: dict[str, Any] | None = None,
) -> str:
    """Write ``model``'s deterministic policy as a ``headstab-policy-v1`` JSON file.

    :param model: a trained SB3 ``PPO``, ``A2C``, ``SAC``, ``TD3`` or ``DDPG`` with an MLP policy.
    :param path: where to write the file (``None``: only return the text).
    :param env: the training env (single, vector or SB3 VecEnv adapter) — its ``neck_control``,
        ``control_dt``, ``torque_limits``, observation layout and ``params`` are recorded.
    :param vec_normalize: the ``VecNormalize`` wrapper used in training, if any.
    :param control: explicit control settings instead of ``env``'s.
    :return: the JSON text.
    """
    mlp = _mlp_of(model)
    params = None
    if control is None:
        if env is None:
            raise ValueError("pass the training env (or explicit control settings)")
        control, params = _control_of(env)
    if vec_normalize is not None and getattr(vec_normalize, "norm_obs", False):
        rms = vec_normalize.obs_rms
        mlp["obs_norm"] = {
            "mean": np.asarray(rms.mean, dtype=np.float64).tolist(),
            "var": np.asarray(rms.var, dtype=np.float64).tolist(),
            "clip": float(vec_normalize.clip_obs),
            "epsilon": float(vec_normalize.epsilon),
        }
    doc = {"format": FORMAT, "control": control, "params": params, "mlp": mlp}
    text = json.dumps(doc)
    _NativePolicy(text)  # validate shapes and values in the core before writing
    if path is not None:
        Path(path).write_text(text)
    return text


class NativePolicy:
    """An exported policy evaluated in Rust, following the ``policy(obs_batch) -> actions``
    protocol (actions clipped to [-1, 1], float32)."""

    def __init__(self, text: str) -> None:
        self._core = _NativePolicy(text)
        self.text = text
        self.doc = json.loads(text)

    @classmethod
    def load(cls, path: str | Path) -> NativePolicy:
        """Read a ``headstab-policy-v1`` file."""
        return cls(Path(path).read_text())

    @property
    def obs_dim(self) -> int:
        """Observation length."""
        return int(self._core.obs_dim)

    @property
    def control(self) -> dict[str, Any]:
        """The env settings the policy was trained with."""
        return dict(self.doc["control"])

    def raw(self, obs: np.ndarray) -> np.ndarray:
        """Network outputs before clipping, ``(N, 2)`` float64."""
        return self._core.act(np.asarray(obs, dtype=np.float32))

    def __call__(self, obs: np.ndarray) -> np.ndarray:
        o = np.asarray(obs, dtype=np.float32)
        a = np.clip(self.raw(o), -1.0, 1.0).astype(np.float32)
        return a[0] if o.ndim == 1 else a


__all__ = ["FORMAT", "NativePolicy", "export_sb3"]
