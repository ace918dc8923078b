"""Gymnasium and Python conventions: copies step as their originals, autoreset modes."""

from __future__ import annotations

import copy
import pickle

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.vector import AutoresetMode

import headstab_gym  # noqa: F401
from headstab_gym.envs.walker import HeadStabWalkerEnv
from headstab_gym.vector import HeadStabVectorEnv, make_sb3_vec_env


def _actions(shape, t):
    return np.random.default_rng(t).uniform(-0.3, 0.3, shape).astype(np.float32)


@pytest.mark.parametrize("how", ["deepcopy", "pickle"])
def test_single_env_copy_steps_identically(how):
    env = gym.make("HeadStabWalker-v0", observe_next_slope=True, terrain_sigma=0.04)
    env.reset(seed=3)
    for t in range(300):
        env.step(_actions((2,), t))
    twin = copy.deepcopy(env) if how == "deepcopy" else pickle.loads(pickle.dumps(env))
    ended = 0
    for t in range(2000):
        a = _actions((2,), 1000 + t)
        x, y = env.step(a), twin.step(a)
        np.testing.assert_array_equal(x[0], y[0])
        assert x[1:4] == y[1:4] and x[4]["walking_steps"] == y[4]["walking_steps"]
        if x[2] or x[3]:
            ended += 1
            np.testing.assert_array_equal(env.reset()[0], twin.reset()[0])
    assert ended > 0  # the copies also agree on the next episode's terrain


def test_vector_and_sb3_envs_pickle():
    v = HeadStabVectorEnv(3, terrain_sigma=0.05)
    v.reset(seed=1)
    for t in range(100):
        v.step(_actions((3, 2), t))
    w = pickle.loads(pickle.dumps(v))
    for t in range(400):
        a = _actions((3, 2), t)
        np.testing.assert_array_equal(v.step(a)[0], w.step(a)[0])
    s = make_sb3_vec_env(2, seed=0)
    s.reset()
    s2 = copy.deepcopy(s)
    a = _actions((2, 2), 0)
    s.step_async(a)
    s2.step_async(a)
    np.testing.assert_array_equal(s.step_wait()[0], s2.step_wait()[0])


def test_autoreset_modes():
    kw = {"neck_control": "torque", "terrain_sigma": 0.05}
    hold = np.full((2, 2), 0.3)  # throws the head over: every episode ends quickly
    same = HeadStabVectorEnv(2, autoreset_mode=AutoresetMode.SAME_STEP, **kw)
    nxt = HeadStabVectorEnv(2, autoreset_mode="NEXT_STEP", **kw)
    assert same.metadata["autoreset_mode"] == AutoresetMode.SAME_STEP
    o1, info = same.reset(seed=0)
    o2, _ = nxt.reset(seed=0)
    assert set(info) >= {"seed", "episode", "slope"}
    for _ in range(500):
        o1, _, t1, _, i1 = same.step(hold)
        o2, _, t2, _, _ = nxt.step(hold)
        np.testing.assert_array_equal(t1, t2)
        if t1.any():
            break
    assert t1.any()
    done = np.flatnonzero(t1)
    # same-step: the final observation is the next-step env's last one; obs already restarted
    for i in done:
        np.testing.assert_array_equal(i1["final_obs"][i], o2[i])
    assert i1["_final_obs"][done].all() and "fall_reason" in i1["final_info"]
    o2, r2, *_ = nxt.step(hold)  # next-step: this step only resets
    np.testing.assert_array_equal(o1[done], o2[done])
    assert np.all(r2[done] == 0)
    off = HeadStabVectorEnv(2, autoreset_mode="DISABLED", **kw)
    off.reset(seed=0)
    with pytest.raises(ValueError, match="reset_mask"):
        for _ in range(500):
            off.step(hold)
    obs, _ = off.reset(options={"reset_mask": np.array([True, True])})
    off.step(hold)


def test_env_rejects_unknown_reset_options():
    v = HeadStabVectorEnv(1)
    with pytest.raises(ValueError, match="reset options"):
        v.reset(options={"bogus": 1})


def test_render_mode_reaches_the_sb3_adapter():
    s = make_sb3_vec_env(1, render_mode="rgb_array")
    assert s.render_mode == "rgb_array"
    s.reset()
    frames = s.get_images()
    assert frames[0].ndim == 3


def test_single_env_human_render_is_optional():
    env = HeadStabWalkerEnv(render_mode="rgb_array")
    env.reset(seed=0)
    assert env.render().dtype == np.uint8


def test_vector_env_truncates_on_the_time_limit_step_like_gymnasium():
    """A fall on the TimeLimit's last step is terminated and truncated, as TimeLimit reports."""
    kw = {"neck_control": "torque", "torque_limits": (1e4, 1e4), "max_episode_steps": 1}
    v = HeadStabVectorEnv(1, **kw)
    v.reset(seed=0)
    _, _, term, trunc, info = v.step(np.ones((1, 2)))
    assert term[0] and trunc[0] and info["fall_reason"][0] == "diverged"
    single = gym.wrappers.TimeLimit(
        HeadStabWalkerEnv(neck_control="torque", torque_limits=(1e4, 1e4)), max_episode_steps=1
    )
    single.reset(seed=0)
    assert single.step(np.ones(2))[2:4] == (True, True)


def test_sb3_adapter_attributes_and_methods_by_index():
    s = make_sb3_vec_env(3, seed=0)
    s.reset()
    assert len(s.get_attr("control_dt", indices=[0, 2])) == 2
    states = s.env_method("state", indices=[1, 2])
    assert [st["seed"] for st in states] == [1, 2]
    with pytest.raises(ValueError, match="shared"):
        s.set_attr("terrain_sigma", 0.02, indices=[0])
    s.set_attr("terrain_sigma", 0.02)
    assert s.get_attr("terrain_sigma") == [0.02] * 3


def test_sb3_video_recorder(tmp_path):
    from stable_baselines3.common.vec_env import VecVideoRecorder

    s = make_sb3_vec_env(2, seed=0, render_mode="rgb_array")
    rec = VecVideoRecorder(
        s, str(tmp_path), record_video_trigger=lambda t: t == 0, video_length=5, name_prefix="w"
    )
    rec.reset()
    for _ in range(6):
        rec.step(np.zeros((2, 2), np.float32))
    rec.close()
    videos = list(tmp_path.glob("w*.mp4"))
    assert len(videos) == 1 and videos[0].stat().st_size > 0
