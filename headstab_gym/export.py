"""Export neck controllers to native policy files (``headstab-policy-v2``).

A file holds everything the core needs to act exactly as the controller does in
``HeadStabWalker-v0``: the network's weights and activations, the VecNormalize observation
statistics (if any), and the env's ``control`` section it was trained with (action mode, control
period or per-step decisions, torque limits, set-point ranges and gain scales, neck law,
observation layout) with the walker parameters. The deterministic action is reproduced: PPO/A2C
take the Gaussian mean, SAC/TD3 the tanh-squashed actor output; the env then clips to [-1, 1].
A file without a network is a fixed neck law (:func:`export_neck_law`), as the tuned PD ships.
``headstab-policy-v1`` files (torque and residual modes) still load.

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

FORMAT = "headstab-policy-v2"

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
    core = getattr(base, "core", None) or getattr(base, "_core", None)
    if core is None:
        raise ValueError(f"cannot read the control settings of {env!r}: not a headstab env")
    control = json.loads(core.control_json())
    if control["mode"] not in ("torque", "residual", "setpoint"):
        raise ValueError(
            "only 'torque', 'residual' and 'setpoint' policies can be exported, "
            f"env has {control['mode']!r}"
        )
    return control, core.params.to_dict()


def export_sb3(
    model: Any,
    path: str | Path | None = None,
    *,
    env: Any = None,
    vec_normalize: Any = None,
    control: dict[str, Any] | None = None,
    meta: dict[str, Any] | None = None,
) -> str:
    """Write ``model``'s deterministic policy as a ``headstab-policy-v1`` JSON file.

    :param model: a trained SB3 ``PPO``, ``A2C``, ``SAC``, ``TD3`` or ``DDPG`` with an MLP policy.
    :param path: where to write the file (``None``: only return the text).
    :param env: the training env (single, vector or SB3 VecEnv adapter); its control section and
        ``params`` are recorded.
    :param vec_normalize: the ``VecNormalize`` wrapper used in training, if any.
    :param control: explicit control settings (a policy file's ``control`` section) instead of
        ``env``'s.
    :param meta: provenance recorded in the file (training command, seeds, scores).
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
    doc: dict[str, Any] = {"format": FORMAT, "control": control, "params": params, "mlp": mlp}
    if meta is not None:
        doc["meta"] = meta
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
    def action_dim(self) -> int:
        """Action length."""
        return int(self._core.action_dim)

    @property
    def control(self) -> dict[str, Any]:
        """The env settings (the file's ``control`` section, completed with the defaults)."""
        return json.loads(self._core.control_json())

    @property
    def env_kwargs(self) -> dict[str, Any]:
        """Keyword arguments of ``HeadStabWalker-v0`` that reproduce the policy's env."""
        c = self.control
        kw: dict[str, Any] = {
            "neck_control": c["mode"],
            "control_dt": c["control_dt"],
            "act_at": c["act_at"],
            "torque_limits": tuple(c["torque_limits"]),
            "setpoint_range": tuple(c["setpoint_range"]),
            "gain_scales": c["gain_scales"],
            "gain_scale_range": c["gain_scale_range"],
            "neck_law": c["neck_law"],
            "observe_next_slope": c["observe_next_slope"],
            "observe_previous_action": c["observe_previous_action"],
        }
        if self.doc.get("params") is not None:
            from headstab_gym._core import WalkerParams

            kw["params"] = WalkerParams.from_dict(self.doc["params"])
        return kw

    @property
    def meta(self) -> dict[str, Any]:
        """Provenance recorded at export (may be empty)."""
        return dict(self.doc.get("meta") or {})

    def raw(self, obs: np.ndarray) -> np.ndarray:
        """Network outputs before clipping, ``(N, action_dim)`` float64."""
        return self._core.act(np.asarray(obs, dtype=np.float32))

    def __call__(self, obs: np.ndarray) -> np.ndarray:
        o = np.asarray(obs, dtype=np.float32)
        a = np.clip(self.raw(o), -1.0, 1.0).astype(np.float32)
        return a[0] if o.ndim == 1 else a


def export_neck_law(
    neck_law: dict[str, Any],
    path: str | Path | None = None,
    *,
    params: Any = None,
    meta: dict[str, Any] | None = None,
) -> str:
    """Write a fixed neck law (no network: mode ``"pd"``) as a policy file.

    :param neck_law: ``{"neck": 6 gains, "head": 6 gains, "bias": 2 torques}`` on
        ``(alpha, gamma, beta, alpha', gamma', beta')`` (see ``TunedPD``).
    :param params: walker parameters (default: the paper's).
    :param meta: provenance recorded in the file.
    :return: the JSON text.
    """
    from headstab_gym._core import control_spec_json

    control = json.loads(control_spec_json(neck_control="pd", neck_law=neck_law))
    doc: dict[str, Any] = {
        "format": FORMAT,
        "control": control,
        "params": params.to_dict() if params is not None else None,
        "mlp": None,
    }
    if meta is not None:
        doc["meta"] = meta
    text = json.dumps(doc)
    _NativePolicy(text)
    if path is not None:
        Path(path).write_text(text)
    return text


__all__ = ["FORMAT", "NativePolicy", "export_neck_law", "export_sb3"]
