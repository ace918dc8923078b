import subprocess
import sys

import gymnasium as gym
import numpy as np
import pytest

import headstab_gym as hg
from headstab_gym.envs.walker import DEFAULT_CONTROL_DT, TORQUE_LIMITS, HeadStabWalkerEnv
from headstab_gym.policies import PDHeadStabilization, ZeroTorque


def rollout(env, seed, n, policy=None, reset_seed=True):
    obs, _ = env.reset(seed=seed) if reset_seed else env.reset()
    out = [obs]
    for _ in range(n):
        a = np.zeros(2, np.float32) if policy is None else policy(obs)
        obs, r, term, trunc, info = env.step(a)
        out.append(np.r_[obs, r, term, trunc, info["walking_steps"]])
        if term or trunc:
            break
    return out


def test_gymnasium_check_env():
    from gymnasium.utils.env_checker import check_env

    env = HeadStabWalkerEnv(render_mode="rgb_array")
    check_env(env, skip_render_check=False)


def test_sb3_check_env():
    from stable_baselines3.common.env_checker import check_env

    check_env(HeadStabWalkerEnv(), warn=True)


def test_make_without_prior_import():
    code = (
        "import gymnasium as gym\n"
        "env = gym.make('headstab_gym:HeadStabWalker-v0')\n"
        "obs, info = env.reset(seed=0)\n"
        "print(obs.shape, env.spec.max_episode_steps)\n"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.split()[0] == "(14,)"


def test_spaces_and_layout():
    env = gym.make("HeadStabWalker-v0", observe_next_slope=True)
    assert env.observation_space.shape == (15,) and env.observation_space.dtype == np.float32
    assert env.action_space.shape == (2,) and env.action_space.dtype == np.float32
    obs, info = env.reset(seed=1)
    assert obs.dtype == np.float32
    base = env.unwrapped
    assert len(base.obs_names) == 15
    assert base.metadata["render_fps"] == round(1 / DEFAULT_CONTROL_DT)
    assert gym.make("HeadStabWalker-v0", control_dt=0.02).unwrapped.metadata["render_fps"] == 50


def test_same_seed_same_episode():
    env = HeadStabWalkerEnv(terrain_sigma=0.03, reset_noise_scale=0.01)
    a = rollout(env, 7, 400)
    b = rollout(env, 7, 400)
    c = rollout(env, 8, 400)
    assert len(a) == len(b)
    for x, y in zip(a, b, strict=True):
        np.testing.assert_array_equal(x, y)
    assert not np.array_equal(a[1], c[1])
    # the episodes after a seeded reset are deterministic too
    env2 = HeadStabWalkerEnv(terrain_sigma=0.03, reset_noise_scale=0.01)
    rollout(env, 7, 5)
    rollout(env2, 7, 5)
    x = rollout(env, None, 50, reset_seed=False)
    y = rollout(env2, None, 50, reset_seed=False)
    for u, v in zip(x, y, strict=True):
        np.testing.assert_array_equal(u, v)


def test_bad_actions_raise():
    env = HeadStabWalkerEnv()
    env.reset(seed=0)
    for bad in ([np.nan, 0.0], [0.0, np.inf], np.zeros(3), np.zeros((1, 2)), "x"):
        with pytest.raises(ValueError):
            env.step(bad)
    with pytest.raises(ValueError):
        HeadStabWalkerEnv(neck_control="magic")
    with pytest.raises(hg.InvalidParameterError):
        HeadStabWalkerEnv(params={"k_n_p": -1.0})
    with pytest.raises(ValueError):
        HeadStabWalkerEnv(control_dt=0.0)


def test_falls_terminate_with_reason():
    env = HeadStabWalkerEnv(neck_control="rigid", terrain_sigma=0.08)
    env.reset(seed=0)
    for _ in range(20000):
        _, _, term, trunc, info = env.step(np.zeros(2, np.float32))
        if term:
            assert info["fall_reason"] in hg.FALL_REASONS
            break
    else:
        pytest.fail("rigid walker on sigma=0.08 should fall")


def test_reward_counts_steps_minus_cost():
    """reward = steps - w * duration * |a|^2 - fall penalty, summed over an episode (hand sum)."""
    w = 2.0
    env = HeadStabWalkerEnv(ctrl_cost_weight=w, terrain_sigma=0.0, fall_penalty=7.0)
    env.reset(seed=0)
    a = np.array([0.5, -0.25], np.float32)
    total_steps, total_r = 0, 0.0
    while total_steps < 3:
        _, r, term, _, info = env.step(a)
        assert not term
        total_r += r
        total_steps = info["walking_steps"]
    t = env.core.state(0)["time"]
    assert total_r == pytest.approx(total_steps - w * t * (0.5**2 + 0.25**2), rel=1e-9)
    # a fall costs the penalty: a torque-mode action that throws the head over
    env = HeadStabWalkerEnv(neck_control="torque", fall_penalty=7.0, ctrl_cost_weight=0.0)
    env.reset(seed=0)
    before = 0
    for _ in range(10_000):
        _, r, term, _, info = env.step(np.array([1.0, 1.0], np.float32))
        if term:
            break
        assert r == info["walking_steps"] - before
        before = info["walking_steps"]
    assert term
    assert r == info["walking_steps"] - before - 7.0


def test_modes_rigid_ignores_action_residual_zero_is_pd():
    outs = {}
    for mode, a in [("rigid", 0.0), ("rigid", 1.0), ("pd", 1.0), ("residual", 0.0)]:
        env = HeadStabWalkerEnv(neck_control=mode)
        outs[(mode, a)] = np.concatenate(rollout(env, 3, 120, policy=lambda o, a=a: np.full(2, a)))
    np.testing.assert_array_equal(outs[("rigid", 0.0)], outs[("rigid", 1.0)])
    np.testing.assert_array_equal(outs[("pd", 1.0)], outs[("residual", 0.0)])
    o = outs[("rigid", 0.0)][:14]
    assert o[3] == o[4] == o[5], "model A: gamma = beta = alpha"


def test_pd_env_walks_the_simulate_terrain():
    env = HeadStabWalkerEnv(neck_control="pd", terrain_sigma=0.03)
    obs, info = env.reset(seed=5)
    sim = hg.Walker("B").simulate(8, sigma=0.03, seed=5)
    assert info["slope"] == sim["first_slope"]
    slopes = []
    while len(slopes) < 5:
        _, _, term, _, info = env.step(np.zeros(2, np.float32))
        assert not term
        if info["walking_steps"] > len(slopes):
            slopes.append(info["slope"])
    np.testing.assert_array_equal(slopes, sim["next_slope"][:5])


def test_pd_torques_within_limits_on_rough_terrain():
    """The torque limits represent the PD (built-in and held) without clipping."""
    from headstab_gym._core import BatchEnv

    for mode in ("pd", "torque"):
        env = BatchEnv(
            24,
            neck_control=mode,
            control_dt=1e-3,
            terrain_sigma=0.03,
            max_walking_steps=15,
            torque_limits=(1e3, 1e3),
        )
        obs = env.reset(list(range(24)))
        pol = PDHeadStabilization(neck_control="torque", torque_limits=(1e3, 1e3))
        alive = np.ones(24, bool)
        worst = np.zeros(2)
        while alive.any():
            act = pol(obs) if mode == "torque" else np.zeros((24, 2))
            obs, _, term, trunc, _, _, tq, *_ = env.step(act)
            worst = np.maximum(worst, np.abs(tq[alive]).max(axis=0))
            alive &= ~(term | trunc)
        assert np.all(worst < np.array(TORQUE_LIMITS)), (mode, worst)
        assert worst.max() > 1.0


def _hold_difference(dt: float, seconds: float = 0.5, seed: int = 0) -> float:
    """Largest |alpha, gamma, beta| difference over ``seconds`` between the built-in PD and the
    PD computed from the observation and held over ``control_dt = params.dt = dt``."""
    from headstab_gym._core import BatchEnv

    p = hg.WalkerParams(dt=dt, integrator="rk4")
    a = BatchEnv(1, neck_control="pd", params=p, control_dt=dt)
    b = BatchEnv(1, neck_control="torque", params=p, control_dt=dt)
    oa, ob = a.reset([seed]), b.reset([seed])
    pol = PDHeadStabilization(params=p, neck_control="torque")
    worst = 0.0
    for _ in range(int(round(seconds / dt))):
        act = pol(ob)
        oa, *_ = a.step(np.zeros((1, 2)))
        ob, _, term, *_ = b.step(act)
        worst = max(worst, float(np.max(np.abs(oa[0, 3:6].astype(float) - ob[0, 3:6]))))
        if term[0]:
            break
    return worst


def test_pd_policy_hold_difference_shrinks_with_step():
    """Sample-and-hold of the PD is a first-order perturbation: halving the period at least
    roughly halves the difference from the continuous law."""
    d = [_hold_difference(dt) for dt in (1e-3, 5e-4, 2.5e-4)]
    assert d[0] < 1e-2
    assert d[1] < 0.7 * d[0] and d[2] < 0.7 * d[1], d


def test_policies_protocol():
    env = HeadStabWalkerEnv()
    obs, _ = env.reset(seed=0)
    for pol in (PDHeadStabilization.from_env(env), ZeroTorque()):
        assert isinstance(pol, hg.policies.Policy) if hasattr(hg, "policies") else True
        a = pol(obs)
        assert a.shape == (2,) and a.dtype == np.float32
        b = pol(np.stack([obs, obs]))
        assert b.shape == (2, 2)
    p = PDHeadStabilization.from_env(env)
    tau = p.torques(obs)
    par = env.params
    assert tau[0] == pytest.approx(-par.k_n_p * obs[4] - par.k_n_d * obs[10])


def test_render_rgb_array():
    env = HeadStabWalkerEnv(render_mode="rgb_array", render_size=(120, 160))
    env.reset(seed=0)
    for _ in range(70):
        env.step(np.zeros(2, np.float32))
    frame = env.render()
    assert frame.shape == (120, 160, 3) and frame.dtype == np.uint8
    assert frame.std() > 5


def test_docstring_has_gymnasiums_sections_and_nothing_else():
    import re

    doc = HeadStabWalkerEnv.__doc__ or ""
    heads = re.findall(r"^\s*## (.+)$", doc, flags=re.M)
    assert heads == [
        "Description",
        "Action Space",
        "Observation Space",
        "Rewards",
        "Starting State",
        "Episode End",
        "Arguments",
        "Version History",
    ]
    assert doc.lstrip().startswith("## Description")


def test_docstring_arguments_are_the_defaults():
    """The ``gym.make`` call of the Arguments section spells out the real defaults."""
    import ast
    import re
    import textwrap

    from headstab_gym.config import DEFAULTS, EnvConfig

    block = re.search(r"```python\n(.*?)```", HeadStabWalkerEnv.__doc__ or "", flags=re.S)
    assert block is not None
    call = ast.parse(textwrap.dedent(block.group(1))).body[0].value
    assert isinstance(call, ast.Call)
    listed = {k.arg: ast.literal_eval(k.value) for k in call.keywords}
    assert listed.pop("render_mode") is None
    assert listed.pop("params") is None  # None: the default WalkerParams
    expected = {k: v for k, v in DEFAULTS.items() if k not in ("params", "max_episode_steps")}
    assert listed == expected
    assert isinstance(HeadStabWalkerEnv().config, EnvConfig)


def test_reset_options_are_refused_not_ignored():
    env = HeadStabWalkerEnv()
    env.reset(seed=0, options=None)
    env.reset(options={})
    with pytest.raises(ValueError, match="reset options"):
        env.reset(options={"reset_mask": [True]})


def test_one_default_for_every_constructor():
    """Every constructor takes its defaults from the core's env_defaults() (env_spec.rs), the
    torque limits included (once (10, 10) in the core binding, (50, 50) elsewhere)."""
    from headstab_gym import _core
    from headstab_gym.config import DEFAULTS, EnvConfig
    from headstab_gym.vector import HeadStabVectorEnv

    core = _core.env_defaults()
    assert dict(DEFAULTS) == dict(core) and list(DEFAULTS) == list(core)
    assert EnvConfig() == DEFAULTS and hg.ENV_DEFAULTS is DEFAULTS
    assert tuple(core["torque_limits"]) == TORQUE_LIMITS == (50.0, 50.0)
    assert EnvConfig.from_core(_core.BatchEnv()) == DEFAULTS
    assert HeadStabWalkerEnv().config == DEFAULTS
    assert HeadStabVectorEnv(2).config == DEFAULTS
    assert HeadStabWalkerEnv().torque_limits == TORQUE_LIMITS
    assert _core.BatchEnv().torque_limits == TORQUE_LIMITS
    assert tuple(PDHeadStabilization().torque_limits) == TORQUE_LIMITS
    control = __import__("json").loads(_core.control_spec_json())
    assert tuple(control["torque_limits"]) == TORQUE_LIMITS
    assert gym.make("HeadStabWalker-v0").spec.max_episode_steps == round(60 / DEFAULTS.control_dt)
