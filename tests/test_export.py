"""Exported SB3 policies: the native MLP equals torch's deterministic action to 1e-5."""

from __future__ import annotations

import json

import gymnasium as gym
import numpy as np
import pytest

import headstab_gym  # noqa: F401
from headstab_gym import InvalidArgumentError
from headstab_gym.export import NativePolicy, export_sb3

sb3 = pytest.importorskip("stable_baselines3")
torch = pytest.importorskip("torch")


def _obs_batch(env: gym.Env, n: int, rng: np.random.Generator) -> np.ndarray:
    """Realistic observations (from rollouts) with random perturbations."""
    obs, _ = env.reset(seed=0)
    rows = []
    for _ in range(n):
        obs, _, term, trunc, _ = env.step(env.action_space.sample())
        rows.append(obs)
        if term or trunc:
            obs, _ = env.reset()
    o = np.array(rows, dtype=np.float32)
    return o + rng.normal(0, 0.1, o.shape).astype(np.float32)


def _torch_actions(model, obs: np.ndarray) -> np.ndarray:
    with torch.no_grad():
        t = torch.as_tensor(obs)
        if hasattr(model.policy, "action_net"):
            latent = model.policy.mlp_extractor.policy_net(t)
            return model.policy.action_net(latent).numpy().astype(np.float64)
        return model.policy.actor(t, deterministic=True).numpy().astype(np.float64)


@pytest.mark.parametrize("algo", ["PPO", "SAC"])
def test_native_mlp_equals_torch(algo: str, tmp_path) -> None:
    env = gym.make("HeadStabWalker-v0", observe_next_slope=(algo == "SAC"))
    kwargs = {"policy_kwargs": {"net_arch": [32, 16]}} if algo == "PPO" else {}
    model = getattr(sb3, algo)("MlpPolicy", env, seed=3, device="cpu", **kwargs)
    rng = np.random.default_rng(0)
    obs = _obs_batch(env, 64, rng)
    path = tmp_path / "policy.json"
    export_sb3(model, path, env=env)
    native = NativePolicy.load(path)
    assert native.obs_dim == obs.shape[1]
    np.testing.assert_allclose(native.raw(obs), _torch_actions(model, obs), atol=1e-5, rtol=0)
    # SB3's own deterministic prediction (clipped to the action space) agrees too
    pred, _ = model.predict(obs, deterministic=True)
    np.testing.assert_allclose(native(obs), pred, atol=1e-5)


def test_vecnormalize_statistics_are_applied(tmp_path) -> None:
    from stable_baselines3.common.vec_env import DummyVecEnv, VecNormalize

    venv = VecNormalize(DummyVecEnv([lambda: gym.make("HeadStabWalker-v0")]), norm_reward=False)
    model = sb3.PPO("MlpPolicy", venv, seed=1, device="cpu", n_steps=64, batch_size=32)
    model.learn(128)  # updates the running statistics
    rng = np.random.default_rng(1)
    obs = _obs_batch(gym.make("HeadStabWalker-v0"), 32, rng)
    text = export_sb3(model, env=venv.envs[0], vec_normalize=venv)
    assert json.loads(text)["mlp"]["obs_norm"] is not None
    expected = _torch_actions(model, venv.normalize_obs(obs).astype(np.float32))
    np.testing.assert_allclose(NativePolicy(text).raw(obs), expected, atol=1e-5, rtol=0)


def test_bad_policy_files_are_rejected() -> None:
    env = gym.make("HeadStabWalker-v0")
    model = sb3.PPO("MlpPolicy", env, seed=0, device="cpu")
    doc = json.loads(export_sb3(model, env=env))
    doc["mlp"]["layers"][0]["bias"] = doc["mlp"]["layers"][0]["bias"][:-1]
    with pytest.raises(InvalidArgumentError, match="layers"):
        NativePolicy(json.dumps(doc))
    with pytest.raises(InvalidArgumentError, match="obs"):
        NativePolicy(export_sb3(model, env=env)).raw(np.zeros((3, 5), np.float32))
    with pytest.raises(ValueError, match="can be exported"):
        export_sb3(model, env=gym.make("HeadStabWalker-v0", neck_control="pd"))
