"""``HeadStabWalker-v0``: the anthropometric walker of the paper with an actuated neck and head."""

from __future__ import annotations

from typing import Any, SupportsFloat

import gymnasium as gym
import numpy as np
from gymnasium import spaces

from headstab_gym._core import BatchEnv
from headstab_gym.config import DEFAULT_MAX_EPISODE_STEPS as DEFAULT_MAX_EPISODE_STEPS
from headstab_gym.config import DEFAULTS, EnvConfig, make_core

#: The env's default arguments (:data:`headstab_gym.config.DEFAULTS`, from the Rust core).
ENV_DEFAULTS: EnvConfig = DEFAULTS
#: Neck and head torques (N m) of action +1 in ``"torque"`` and ``"residual"`` modes.
TORQUE_LIMITS: tuple[float, float] = DEFAULTS.torque_limits
#: Default control period (s).
DEFAULT_CONTROL_DT: float = DEFAULTS.control_dt
#: Default action mode.
DEFAULT_NECK_CONTROL: str = DEFAULTS.neck_control
#: Default terrain texture (rad).
DEFAULT_TERRAIN_SIGMA: float = DEFAULTS.terrain_sigma

NECK_CONTROLS = ("torque", "residual", "setpoint", "pd", "rigid")


def obs_layout(**config: Any) -> list[str]:
    """Names of the observation entries of an env built with ``config``, in order."""
    return list(BatchEnv(1, **config).obs_names)


def check_action(action: Any, shape: tuple[int, ...]) -> np.ndarray:
    """The action as a float64 array of ``shape``; ``ValueError`` if NaN/inf or misshaped."""
    try:
        a = np.asarray(action, dtype=np.float64)
    except (TypeError, ValueError) as e:
        raise ValueError(f"action must be numeric with shape {shape}, got {action!r}") from e
    if a.shape != shape:
        raise ValueError(f"action must have shape {shape}, got {a.shape}")
    if not np.all(np.isfinite(a)):
        raise ValueError(f"action must be finite, got {a}")
    return a


def spaces_of(core: BatchEnv) -> tuple[spaces.Box, spaces.Box]:
    """(action space, observation space) of one env of ``core``."""
    act = spaces.Box(-1.0, 1.0, shape=(core.action_dim,), dtype=np.float32)
    obs = spaces.Box(-np.inf, np.inf, shape=(core.obs_dim,), dtype=np.float32)
    return act, obs


class HeadStabWalkerEnv(gym.Env[np.ndarray, np.ndarray]):
    """
    ## Description

    The planar anthropometric walker of *"On the mechanical contribution of head stabilization to
    passive dynamics of anthropometric walkers"* (80 kg, 1.91 m): two legs with toe springs, a
    torso, and a neck and head on actuated joints, walking on rough terrain whose slope changes at
    every heel strike (MODEL.md). The hybrid dynamics (single support, heel strikes, falls) are
    integrated exactly in the Rust core with RK4 at ``params.dt`` (1 ms). The policy decides every
    ``control_dt`` seconds (default 10 ms) with the action held through any heel strikes in
    between, or once per walking step (``act_at="heel_strike"``). The task is to keep walking:
    the paper's metric is the mean number of walking steps before a fall (MFPT).

    The paper's Model B stabilizes the head with a PD law on the absolute neck and head angles,
    ``tau_n = -K_n,p gamma - K_n,d gamma'``, ``tau_h = -K_h,p beta - K_h,d beta'``, evaluated at
    the physics rate; Model A has a rigid neck.

    ## Action Space

    ``Box(-1, 1, (2,), float32)`` (``(4,)`` with ``gain_scales=True``); entries beyond [-1, 1] are
    clipped, NaN, inf or a wrong shape raise ``ValueError``. ``neck_control`` says what it does:

    - ``"setpoint"`` (default): the action moves the PD's set-points,
      ``gamma_ref = a_0 * setpoint_range[0]``, ``beta_ref = a_1 * setpoint_range[1]`` (rad,
      default 0.3), and with ``gain_scales=True`` multiplies each joint's PD torque by
      ``gain_scale_range ** a_2`` and ``gain_scale_range ** a_3`` (default range 4). The PD runs
      at the physics rate, so the zero action is exactly Model B at any control period.
    - ``"residual"``: ``a * torque_limits`` (N m, default 50) is added to the PD torques; the
      zero action is also exactly Model B.
    - ``"torque"``: ``a * torque_limits`` replaces the neck and head torques, held over the
      control period.
    - ``"pd"``: Model B (or ``neck_law``); the action is ignored.
    - ``"rigid"``: Model A (rigid neck); the action is ignored.

    In every actuated mode the applied neck and head torques saturate at ``torque_limits`` (the
    actuators' strength; the paper's PD stays far below it).

    ``neck_law`` (a dict of gains, see ``headstab_gym.policies.TunedPD``) replaces the paper's PD
    as the law that ``"setpoint"``, ``"residual"`` and ``"pd"`` act on.

    ## Observation Space

    ``Box(-inf, inf, (14,), float32)``, plus one entry with ``observe_next_slope`` and
    ``action_dim`` entries with ``observe_previous_action``; Model B coordinates for both models
    (Model A has gamma = beta = alpha). ``env.unwrapped.obs_names`` lists them.

    | index | name | unit |
    |-------|------|------|
    | 0 | phi: stance-leg angle from the vertical | rad |
    | 1 | l_p: stance-leg length | m |
    | 2 | theta: inter-leg angle | rad |
    | 3 | alpha: torso angle (absolute) | rad |
    | 4 | gamma: neck angle (absolute) | rad |
    | 5 | beta: head angle (absolute) | rad |
    | 6-11 | their time derivatives | rad/s, m/s |
    | 12 | time since the last heel strike | s |
    | 13 | slope of the ground under the stance (uphill > 0) | rad |
    | 14 | slope of the next stance (only with ``observe_next_slope``) | rad |
    | next | previous action, clipped (only with ``observe_previous_action``) | 1 |

    ## Rewards

    ``step_reward`` (default 1) per walking step (heel strike) completed during the env step,
    minus ``ctrl_cost_weight * duration * sum(a_i^2)`` (the clipped action over the simulated
    ``duration`` of the step: the cost of leaving the neck law; default weight 0.1 per second),
    minus ``fall_penalty`` (default 0) on the step in which the walker falls.

    ## Starting State

    The start of single support on the model's limit cycle (Newton fixed point of the
    step-to-step map on flat ground, computed once per process and parameter set), mapped through
    the heel strike onto the first slope of the episode's terrain. ``reset_noise_scale`` adds
    Gaussian noise of that standard deviation to every free entry of the pre-impact state before
    the heel strike. Everything is a deterministic function of the seed: ``reset(seed=s)`` starts
    episode 0 of terrain stream ``s``; later ``reset()`` calls start episodes 1, 2, ... of it.
    ``reset`` takes no options (``options`` must be None or empty; anything else raises
    ``ValueError``). ``info`` holds ``walking_steps`` (0), ``slope``, ``seed`` and ``episode``.

    ## Episode End

    - Termination: the walker falls; ``info["fall_reason"]`` is ``"body_contact"`` (hip, neck or
      head at the ground), ``"toppled"`` (|phi| > phi_max), ``"stall"`` (no heel strike for
      ``t_max`` s) or ``"diverged"`` (a rate beyond 200 1/s or a non-finite state: the last
      finite state is observed).
    - Truncation: ``max_walking_steps`` walking steps were completed (default: no limit), or the
      TimeLimit of the registered id (``max_episode_steps``, default 6000 env steps = 60 s).

    ``info`` always holds ``walking_steps`` (this episode), ``slope``, and ``neck_torques``
    (tau_n, tau_h in N m, applied at the start of the step).

    ## Arguments

    ```python
    gym.make("headstab_gym:HeadStabWalker-v0", neck_control="setpoint", terrain_sigma=0.03,
             control_dt=0.01, act_at="period", torque_limits=(50, 50),
             setpoint_range=(0.3, 0.3), gain_scales=False, gain_scale_range=4.0, neck_law=None,
             observe_next_slope=False, observe_previous_action=False, max_walking_steps=None,
             params=None, step_reward=1.0, ctrl_cost_weight=0.1, fall_penalty=0.0,
             reset_noise_scale=0.0, render_mode=None)
    ```

    The defaults are ``headstab_gym.config.DEFAULTS`` (an ``EnvConfig``, defined once in the Rust
    core); ``env.unwrapped.config`` is the resolved ``EnvConfig`` of an env. An unknown argument
    or a value of the wrong type raises ``InvalidArgumentError`` naming it.
    ``render_mode``: ``"rgb_array"`` (uint8 H x W x 3) or ``"human"`` (a matplotlib window);
    ``metadata["render_fps"] = 1 / control_dt``. ``docs/ARENA.md`` records how the defaults were
    chosen, with the commands that measured them.

    ## Version History

    - v0: initial release.
    """

    metadata: dict[str, Any] = {
        "render_modes": ["human", "rgb_array"],
        "render_fps": int(round(1.0 / DEFAULT_CONTROL_DT)),
    }

    def __init__(
        self,
        render_mode: str | None = None,
        render_size: tuple[int, int] = (480, 640),
        **config: Any,
    ) -> None:
        if render_mode is not None and render_mode not in self.metadata["render_modes"]:
            raise ValueError(
                f"render_mode must be None, 'human' or 'rgb_array', got {render_mode!r}"
            )
        self._core, self.config = make_core(1, "disabled", config)
        self.neck_control: str = self.config.neck_control
        self.control_dt: float = self.config.control_dt
        self.params = self.config.params
        self.torque_limits: tuple[float, float] = self.config.torque_limits
        self.obs_names: list[str] = list(self._core.obs_names)
        self.action_space, self.observation_space = spaces_of(self._core)
        self.metadata = {**self.metadata, "render_fps": max(1, int(round(1.0 / self.control_dt)))}
        self.render_mode = render_mode
        self.render_size = render_size
        self._action_shape = (self._core.action_dim,)
        self._seeded = False
        self._viewer: Any = None

    @property
    def core(self) -> BatchEnv:
        """The Rust engine (one walker)."""
        return self._core

    def reset(
        self, *, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[np.ndarray, dict[str, Any]]:
        if options:
            raise ValueError(f"HeadStabWalker-v0 takes no reset options, got {sorted(options)}")
        super().reset(seed=seed)
        if seed is not None:
            self._core.reset_one(0, int(seed))
            self._seeded = True
        elif not self._seeded:
            self._core.reset_one(0, int(self.np_random.integers(0, 2**63 - 1)))
            self._seeded = True
        else:
            self._core.reset_one(0, None)
        obs = self._core.observations()[0]
        st = self._core.state(0)
        info = {
            "walking_steps": 0,
            "slope": st["slope"],
            "seed": st["seed"],
            "episode": st["episode"],
        }
        if self.render_mode == "human":
            self.render()
        return obs, info

    def step(self, action: Any) -> tuple[np.ndarray, SupportsFloat, bool, bool, dict[str, Any]]:
        a = check_action(action, self._action_shape)
        obs, reward, terminated, truncated, steps, slope, tau_n, tau_h, fall = (
            self._core.step_single(a)
        )
        info: dict[str, Any] = {
            "walking_steps": steps,
            "slope": slope,
            "neck_torques": np.array([tau_n, tau_h]),
        }
        if fall is not None:
            info["fall_reason"] = fall
        if self.render_mode == "human":
            self.render()
        return obs, reward, terminated, truncated, info

    def render(self) -> np.ndarray | None:  # type: ignore[override]
        if self.render_mode is None:
            gym.logger.warn(
                "render() called without a render_mode; pass render_mode='rgb_array' or 'human'."
            )
            return None
        from headstab_gym.rendering import draw_walker

        h, w = self.render_size
        frame = draw_walker(self._core.render_data(0), width=w, height=h)
        if self.render_mode == "rgb_array":
            return frame
        from headstab_gym.rendering import HumanViewer

        if self._viewer is None:
            self._viewer = HumanViewer(fps=self.metadata["render_fps"])
        self._viewer.show(frame)
        return None

    def close(self) -> None:
        if self._viewer is not None:
            self._viewer.close()
            self._viewer = None

    def __getstate__(self) -> dict[str, Any]:
        # the engine pickles through its snapshot (walker state, terrain position, counters); a
        # render window does not travel
        state = dict(self.__dict__)
        state["_viewer"] = None
        return state
