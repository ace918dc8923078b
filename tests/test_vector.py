import gymnasium as gym
import numpy as np
import pytest

import headstab_gym  # noqa: F401
from headstab_gym.envs.walker import HeadStabWalkerEnv
from headstab_gym.policies import PDHeadStabilization
from headstab_gym.vector import HeadStabVectorEnv, make_sb3_vec_env

KW = dict(neck_control="torque", terrain_sigma=0.05, reset_noise_scale=0.02)


def test_make_vec_entry_point():
    venv = gym.make_vec("HeadStabWalker-v0", num_envs=4, vectorization_mode="vector_entry_point")
    assert isinstance(venv.unwrapped, HeadStabVectorEnv)
    obs, _ = venv.reset(seed=0)
    assert isinstance(obs, np.ndarray) and obs.shape == (4, 14) and obs.dtype == np.float32
    obs, r, te, tr, info = venv.step(venv.action_space.sample())
    assert obs.shape == (4, 14) and r.shape == (4,) and info["neck_torques"].shape == (4, 2)


def test_vector_equals_single_envs_step_for_step():
    n, horizon, limit = 3, 260, 90
    venv = HeadStabVectorEnv(num_envs=n, max_episode_steps=limit, **KW)
    singles = [gym.wrappers.TimeLimit(HeadStabWalkerEnv(**KW), limit) for _ in range(n)]
    pol = PDHeadStabilization.from_env(venv)
    rng = np.random.default_rng(0)
    vobs, _ = venv.reset(seed=10)
    sobs = [e.reset(seed=10 + i)[0] for i, e in enumerate(singles)]
    np.testing.assert_array_equal(vobs, np.stack(sobs))
    done = [False] * n
    ends = 0
    for _ in range(horizon):
        acts = np.clip(pol(vobs) + rng.normal(0, 0.3, (n, 2)), -1, 1).astype(np.float32)
        vobs, vr, vte, vtr, _ = venv.step(acts)
        for i, e in enumerate(singles):
            if done[i]:  # NEXT_STEP autoreset: the vector env resets now
                o = e.reset()[0]
                r, te, tr = 0.0, False, False
                done[i] = False
            else:
                o, r, te, tr, _ = e.step(acts[i])
                done[i] = te or tr
                ends += done[i]
            np.testing.assert_array_equal(vobs[i], o)
            assert (vr[i], vte[i], vtr[i]) == (r, te, tr)
    assert ends >= n, "the comparison crossed episode ends"


def test_vector_bad_actions():
    venv = HeadStabVectorEnv(num_envs=2)
    venv.reset(seed=0)
    with pytest.raises(ValueError):
        venv.step(np.zeros((3, 2)))
    with pytest.raises(ValueError):
        venv.step(np.array([[0.0, np.nan], [0.0, 0.0]]))


def test_sb3_adapter_semantics_and_training():
    venv = make_sb3_vec_env(num_envs=4, seed=3, max_episode_steps=40, **KW)
    obs = venv.reset()
    assert obs.shape == (4, 14)
    saw_end = False
    for _ in range(45):
        obs, rew, dones, infos = venv.step(np.zeros((4, 2), np.float32))
        assert rew.dtype == np.float32 and obs.shape == (4, 14)
        for i in np.flatnonzero(dones):
            saw_end = True
            assert infos[i]["terminal_observation"].shape == (14,)
            assert "TimeLimit.truncated" in infos[i]
            assert not np.array_equal(infos[i]["terminal_observation"], obs[i])
    assert saw_end
    from stable_baselines3 import PPO

    model = PPO("MlpPolicy", venv, n_steps=16, batch_size=32, n_epochs=1, seed=0, device="cpu")
    model.learn(total_timesteps=128)
    act, _ = model.predict(obs, deterministic=True)
    assert act.shape == (4, 2)


def test_sb3_vec_env_matches_single_env():
    venv = make_sb3_vec_env(num_envs=2, seed=20, max_episode_steps=1000, **KW)
    obs = venv.reset()
    e = HeadStabWalkerEnv(**KW)
    o, _ = e.reset(seed=21)
    np.testing.assert_array_equal(obs[1], o)
    for _ in range(50):
        obs, *_ = venv.step(np.full((2, 2), 0.1, np.float32))
        o, *_ = e.step(np.full(2, 0.1, np.float32))
    np.testing.assert_array_equal(obs[1], o)


@pytest.mark.parametrize("dtype", [np.float64, np.float32])
def test_vector_fast_action_path_rejects_non_finite(dtype):
    from headstab_gym._core import InvalidArgumentError

    venv = HeadStabVectorEnv(num_envs=3)
    venv.reset(seed=0)
    for bad in (np.nan, np.inf, -np.inf):
        a = np.zeros((3, 2), dtype=dtype)
        a[2, 1] = bad
        with pytest.raises(InvalidArgumentError):
            venv.step(a)
    with pytest.raises(ValueError):
        venv.step(np.zeros(2, dtype=dtype))  # (2,) is not (num_envs, 2), even via the core
    one = HeadStabVectorEnv(num_envs=1)
    one.reset(seed=0)
    with pytest.raises(ValueError):
        one.step(np.zeros(2, dtype=dtype))


def test_vector_action_layouts_and_dtypes_agree():
    """float64, float32, lists, ints, non-contiguous and Fortran-ordered actions step alike."""
    n = 4
    rng = np.random.default_rng(1)
    acts = [rng.uniform(-1, 1, (n, 2)).astype(np.float32) for _ in range(30)]
    layouts = {
        "f32": lambda a: a,
        "f64": lambda a: a.astype(np.float64),
        "list": lambda a: a.astype(np.float64).tolist(),
        "fortran": lambda a: np.asfortranarray(a.astype(np.float64)),
        "strided": lambda a: np.repeat(a.astype(np.float64), 2, axis=1)[:, ::2],
        "reversed": lambda a: a[::-1].copy()[::-1],
    }
    runs = {}
    for name, f in layouts.items():
        venv = HeadStabVectorEnv(num_envs=n, **KW)
        out = [venv.reset(seed=5)[0]]
        for a in acts:
            out.append(venv.step(f(a))[0])
        runs[name] = np.stack(out)
    for name, r in runs.items():
        np.testing.assert_array_equal(r, runs["f32"], err_msg=name)
    ints = HeadStabVectorEnv(num_envs=n, **KW)
    ints.reset(seed=5)
    ref = HeadStabVectorEnv(num_envs=n, **KW)
    ref.reset(seed=5)
    z = np.zeros((n, 2), dtype=np.int64)
    np.testing.assert_array_equal(ints.step(z)[0], ref.step(z.astype(np.float32))[0])


def test_vector_infos_masks_and_fall_reason():
    n = 3
    venv = HeadStabVectorEnv(num_envs=n, neck_control="torque", terrain_sigma=0.05)
    venv.reset(seed=0)
    saw_fall = False
    for _ in range(400):  # full neck and head torque: the upper body is thrown and it falls
        _, _, te, _, info = venv.step(np.full((n, 2), 1.0, np.float32))
        for k in ("walking_steps", "slope", "neck_torques"):
            assert info[k].shape[0] == n and info[f"_{k}"].all()
        assert not info["_slope"].flags.writeable
        if te.any():
            saw_fall = True
            assert "fall_reason" in info
            np.testing.assert_array_equal(info["_fall_reason"], te)
            assert all(isinstance(r, str) for r in info["fall_reason"][te])
            assert all(r is None for r in info["fall_reason"][~te])
        else:
            assert "fall_reason" not in info
    assert saw_fall


def test_vector_envs_share_the_single_envs_config():
    from headstab_gym.config import DEFAULTS, EnvConfig

    v = HeadStabVectorEnv(3, terrain_sigma=0.02, neck_control="torque")
    assert isinstance(v.config, EnvConfig)
    assert v.config == DEFAULTS.replace(terrain_sigma=0.02, neck_control="torque")
    assert v.config["terrain_sigma"] == 0.02 and v.torque_limits == DEFAULTS.torque_limits
    sb3 = make_sb3_vec_env(2, terrain_sigma=0.02)
    assert sb3.config == DEFAULTS.replace(terrain_sigma=0.02, max_episode_steps=6000)
    with pytest.raises(ValueError, match="reset options"):
        v.reset(options={"bogus": 1})
