"""The arena: baselines played as policies, the blow-up guard, observation flags, the streams."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest

import headstab_gym as hg
from headstab_gym import streams
from headstab_gym.export import NativePolicy, export_neck_law
from headstab_gym.mfpt import mfpt
from headstab_gym.policies import PDHeadStabilization, TunedPD
from headstab_gym.vector import HeadStabVectorEnv


@pytest.mark.parametrize(
    "mode, extra",
    [
        ("setpoint", {"control_dt": 0.01}),
        ("setpoint", {"control_dt": 0.0137, "observe_previous_action": True}),
        ("residual", {"control_dt": 0.05}),
        ("setpoint", {"act_at": "heel_strike", "gain_scales": True, "observe_next_slope": True}),
    ],
)
def test_zero_action_is_model_b_exactly(mode, extra):
    """The paper's PD played as a policy through the env (Python loop over the vector env) and
    the native walker meet the same slopes and walk the same number of steps, episode by episode,
    at any control period under RK4 (whose steps a control period never cuts): the zero
    set-point/residual action is Model B. (Under the default's long steps a period cuts a step,
    so there the agreement is statistical: `test_arena_criterion_default_env`.)"""
    pol = PDHeadStabilization(neck_control=mode, action_dim=4 if extra.get("gain_scales") else 2)
    rk4 = hg.WalkerParams(integrator="rk4")
    a = mfpt(pol, 0.03, "direct", episodes=48, seed=5, params=rk4, env_kwargs=extra)
    b = mfpt("B", 0.03, "direct", episodes=48, seed=5, params=rk4)
    assert (a.estimate, a.total_steps, a.falls) == (b.estimate, b.total_steps, b.falls)


def test_arena_criterion_default_env():
    """In the env `gym.make` gives, the paper's PD played as a policy walks as far as the built-in
    Model B (95 % intervals overlap at sigma 0.03 over 1000 episodes)."""
    env = gym.make("HeadStabWalker-v0")
    pol = PDHeadStabilization.from_env(env)
    cfg = env.unwrapped.config
    kw = {k: cfg[k] for k in ("neck_control", "control_dt", "act_at", "gain_scales")}
    a = mfpt(pol, 0.03, "direct", episodes=1000, seed=11, env_kwargs=kw, num_envs=256)
    b = mfpt("B", 0.03, "direct", episodes=1000, seed=11)
    assert a.ci95[0] <= b.ci95[1] and b.ci95[0] <= a.ci95[1], (a, b)
    assert a.falls == 1000 and 25 < b.estimate < 45


def test_torque_mode_pd_needs_a_fast_loop():
    """Held over the physics step, the PD computed from the observation is Model B within the
    intervals; held over 10 ms it is unstable (the neck-head mode is at -1.7e3 1/s): the arena
    default cannot be torque mode at 10 ms."""
    fast = mfpt(
        PDHeadStabilization(neck_control="torque"),
        0.03,
        "direct",
        episodes=200,
        seed=3,
        env_kwargs={"control_dt": 0.001},
    )
    slow = mfpt(
        PDHeadStabilization(neck_control="torque"),
        0.03,
        "direct",
        episodes=200,
        seed=3,
        env_kwargs={"control_dt": 0.01},
    )
    b = mfpt("B", 0.03, "direct", episodes=200, seed=3)
    assert fast.ci95[0] <= b.ci95[1] and b.ci95[0] <= fast.ci95[1]
    assert slow.ci95[1] < b.ci95[0]


@pytest.mark.parametrize("mode", ["torque", "residual", "setpoint"])
def test_random_actions_never_give_inf_observations(mode):
    """Random actions in every mode: observations stay finite and inside the envelope (rates at
    most MAX_RATE = 200 1/s); a blow-up ends the episode as the fall `diverged`."""
    venv = HeadStabVectorEnv(
        32, neck_control=mode, gain_scales=(mode == "setpoint"), max_episode_steps=3000
    )
    obs, _ = venv.reset(seed=0)
    rng = np.random.default_rng(0)
    reasons: set[str] = set()
    worst = 0.0
    for _ in range(600):
        obs, _, term, _, info = venv.step(rng.uniform(-1, 1, venv.action_space.shape))
        assert np.all(np.isfinite(obs))
        worst = max(worst, float(np.abs(obs[:, 6:12]).max()))
        if "fall_reason" in info:
            reasons |= {
                r for r, m in zip(info["fall_reason"], info["_fall_reason"], strict=True) if m
            }
    assert worst <= 200.0 + 1e-3
    assert reasons <= set(hg.FALL_REASONS)
    if mode == "torque":
        assert "diverged" in reasons, reasons


def test_observation_flags():
    """`next_slope` is the slope the next stance gets; `previous_action` is the clipped action."""
    env = hg.envs.walker.HeadStabWalkerEnv(
        observe_next_slope=True, observe_previous_action=True, gain_scales=True, terrain_sigma=0.01
    )
    assert env.obs_names[14:] == ["next_slope"] + [f"previous_action_{i}" for i in range(4)]
    obs, _ = env.reset(seed=3)
    assert np.all(obs[15:] == 0)
    a = np.array([0.2, -1.5, 0.25, -3.0], np.float32)
    steps = 0
    while steps < 3:
        pending = obs[14]
        obs, _, term, _, info = env.step(a)
        assert not term
        np.testing.assert_array_equal(obs[15:], np.clip(a, -1, 1))
        if info["walking_steps"] > steps:
            steps = info["walking_steps"]
            assert obs[13] == pending  # the previewed slope is now under the stance


def test_streams_are_disjoint():
    keys = [streams.training_key(s, i) for s in (0, 1, 2**20 - 1) for i in (0, 2**16 - 1)]
    assert all(streams.is_training_key(k) for k in keys)
    for k in (streams.SELECTION_SEED, streams.TUNING_SEED, streams.LEADERBOARD_SEED, 0, 12345):
        assert not streams.is_training_key(k)
    assert len({streams.SELECTION_SEED, streams.TUNING_SEED, streams.LEADERBOARD_SEED}) == 3
    with pytest.raises(ValueError):
        streams.training_key(2**20, 0)
    with pytest.raises(ValueError):
        streams.training_key(0, 2**16)


def test_tuned_pd_native_equals_env_path(tmp_path):
    """The tuned PD evaluated natively (a law target, and its exported file) and through the env
    (mode "pd" with the law, decisions every 10 ms) walks the same steps under RK4, whose steps
    a control period never cuts (under the default the env path's cut steps make the agreement
    statistical, as for the paper's PD: `test_arena_criterion_default_env`)."""
    t = TunedPD()
    assert t.meta.get("found_by") == "agents/tune_pd.py"
    rk4 = hg.WalkerParams(integrator="rk4")
    a = mfpt(t, 0.03, "direct", episodes=40, seed=2, params=rk4)
    b = mfpt(t.__call__, 0.03, "direct", episodes=40, seed=2, params=rk4, env_kwargs=t.env_kwargs)
    path = tmp_path / "law.json"
    export_neck_law(t.neck_law, path)
    c = mfpt(NativePolicy.load(path), 0.03, "direct", episodes=40, seed=2, params=rk4)
    assert a.total_steps == b.total_steps == c.total_steps
    # a law is a law: the paper's gains as a law are Model B
    p = hg.WalkerParams()
    paper = {"neck": [0, p.k_n_p, 0, 0, p.k_n_d, 0], "head": [0, 0, p.k_h_p, 0, 0, p.k_h_d]}
    assert (
        mfpt(paper, 0.03, "direct", episodes=40, seed=2).total_steps
        == mfpt("B", 0.03, "direct", episodes=40, seed=2).total_steps
    )


def test_bad_env_arguments_name_themselves():
    from headstab_gym import InvalidArgumentError

    for kw, name in [
        ({"observe_next_slope": "no"}, "observe_next_slope"),
        ({"control_dt": 1e-16}, "control_dt"),
        ({"terrain_sigma": 1e300}, "terrain_sigma"),
        ({"torque_limits": (1.0,)}, "torque_limits"),
        ({"max_walking_steps": -1}, "max_walking_steps"),
        ({"act_at": "sometimes"}, "act_at"),
        ({"neck_law": {"neck": [0] * 6}}, "neck_law"),
        ({"sigma": 0.02}, "sigma"),
    ]:
        with pytest.raises(InvalidArgumentError) as e:
            hg.envs.walker.HeadStabWalkerEnv(**kw)
        assert e.value.name.startswith(name), (kw, e.value)
    with pytest.raises(InvalidArgumentError):
        HeadStabVectorEnv(1.5)
    env = hg.envs.walker.HeadStabWalkerEnv(terrain_sigma=np.float32(0.02))
    assert env.config["terrain_sigma"] == pytest.approx(0.02)
