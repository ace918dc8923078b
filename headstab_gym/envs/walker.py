"""``HeadStabWalker-v0``: the anthropometric walker of the paper with an actuated neck and head."""

from __future__ import annotations

from typing import Any, SupportsFloat

import gymnasium as gym
import numpy as np
from gymnasium import spaces

from headstab_gym._core import BatchEnv, WalkerParams

#: Neck and head torques (N m) of action +1, per joint. Chosen by
#: ``python -m headstab_gym.calibrate torque-limits`` (see the class docstring).
TORQUE_LIMITS: tuple[float, float] = (50.0, 50.0)
#: Default control period (s). Chosen by ``python -m headstab_gym.calibrate control-dt``.
DEFAULT_CONTROL_DT: float = 0.01
#: Default env-step limit of the registered id (TimeLimit): 60 s of walking at the default period.
DEFAULT_MAX_EPISODE_STEPS: int = int(round(60.0 / DEFAULT_CONTROL_DT))
#: Paper's robustness texture (rad), MODEL.md section 4.
DEFAULT_TERRAIN_SIGMA: float = 0.03

NECK_CONTROLS = ("torque", "residual", "pd", "rigid")


def obs_layout(observe_next_slope: bool = False) -> list[str]:
    """Names of the observation entries, in order."""
    q = ["phi", "l_p", "theta", "alpha", "gamma", "beta"]
    names = q + [f"{n}_dot" for n in q] + ["step_time", "slope"]
    if observe_next_slope:
        names.append("next_slope")
    return names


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


class HeadStabWalkerEnv(gym.Env[np.ndarray, np.ndarray]):
    """
    ## Description

    The planar anthropometric walker of *"On the mechanical contribution of head stabilization to
    passive dynamics of anthropometric walkers"* (80 kg, 1.91 m): two legs with toe springs, a
    torso, and a neck and head on actuated joints, walking on rough terrain whose slope changes at
    every heel strike (MODEL.md). The hybrid dynamics (single support, heel strikes, falls) are
    integrated exactly in the Rust core with RK4 at ``params.dt`` (1 ms); one env step integrates
    ``control_dt`` seconds with the action held, through any heel strikes in between.

    The agent controls the neck torque ``tau_n`` (torso-neck joint) and the head torque ``tau_h``
    (neck-head joint). The paper's Model B stabilizes the head with a PD law
    ``tau_n = -K_n,p gamma - K_n,d gamma'``, ``tau_h = -K_h,p beta - K_h,d beta'`` on the absolute
    neck and head angles; Model A has a rigid neck. The task is to keep walking.

    ## Action Space

    ``Box(-1, 1, (2,), float32)``: ``(tau_n, tau_h)`` divided by the torque limits
    ``TORQUE_LIMITS = (50, 50)`` N m (actions outside [-1, 1] are clipped; NaN, inf or a wrong
    shape raise ``ValueError``). What the action does depends on ``neck_control``:

    - ``"torque"`` (default): the scaled action replaces the neck and head torques.
    - ``"residual"``: the scaled action is added to the paper's PD torques.
    - ``"pd"``: the paper's Model B; the action is ignored.
    - ``"rigid"``: the paper's Model A (rigid neck); the action is ignored.

    The limits come from measuring the PD baseline (``python -m headstab_gym.calibrate
    torque-limits``): over 200 rough-terrain episodes (sigma = 0.03 rad, up to 100 steps, 3.86
    million 1 ms samples) the built-in PD's largest |tau_n| was 30.7 N m and |tau_h| 18.7 N m,
    reached in the first millisecond after heel strikes, when the impact makes gamma' jump to
    about -20 rad/s (99.9th percentiles: 7.1 and 3.7 N m). The same law held over 1 ms steps in
    ``"torque"`` mode peaks at 36.5 and 37.6 N m. 50 N m represents both without clipping.

    ## Observation Space

    ``Box(-inf, inf, (14,), float32)`` (15 with ``observe_next_slope=True``), Model B coordinates
    for both models (Model A has gamma = beta = alpha):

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

    ## Rewards

    ``step_reward`` (default 1) per walking step (heel strike) completed during the env step,
    minus the torque cost ``ctrl_cost_weight * control_dt * ((tau_n / L_n)^2 + (tau_h / L_h)^2)``
    (default weight 0.1 per second) with the neck torques applied at the start of the env step
    (held over it in ``"torque"`` mode) and ``L`` the torque limits.

    ## Starting State

    The start of single support on the model's limit cycle (Newton fixed point of the
    step-to-step map on flat ground, computed once per process and parameter set), mapped through
    the heel strike onto the first slope of the episode's terrain. ``reset_noise_scale`` adds
    Gaussian noise of that standard deviation to every free entry of the pre-impact state before
    the heel strike. Everything is a deterministic function of the seed: ``reset(seed=s)`` starts
    episode 0 of stream ``s``; later ``reset()`` calls start episodes 1, 2, ... of the same stream.

    ## Episode End

    - Termination: the walker falls (``info["fall_reason"]`` is ``"body_contact"`` (hip, neck or
      head at the ground), ``"toppled"`` (|phi| > phi_max) or ``"stall"`` (no heel strike for
      ``t_max`` s)).
    - Truncation: ``max_walking_steps`` walking steps were completed (default: no limit), or the
      TimeLimit of the registered id (``max_episode_steps``, default 6000 env steps = 60 s).

    ``info`` always holds ``walking_steps`` (this episode), ``new_steps`` (this env step),
    ``slope``, and ``neck_torques`` (tau_n, tau_h in N m, applied at the start of the step).

    ## Arguments

    ```python
    gym.make("headstab_gym:HeadStabWalker-v0", neck_control="torque", terrain_sigma=0.03,
             control_dt=0.01, max_walking_steps=None, params=None, observe_next_slope=False,
             step_reward=1.0, ctrl_cost_weight=0.1, reset_noise_scale=0.0, render_mode=None)
    ```

    - ``neck_control``: ``"torque"``, ``"residual"``, ``"pd"`` or ``"rigid"`` (see above).
    - ``terrain_sigma``: standard deviation (rad) of the slope drawn at every heel strike.
    - ``control_dt``: control period (s); the physics keeps ``params.dt``. Default 10 ms, by
      ``python -m headstab_gym.calibrate control-dt`` (1024 episodes on sigma = 0.03 rad, the
      same terrain streams for every row; MFPT = mean walking steps before the fall):

      | control_dt | MFPT, PDHeadStabilization in "torque" mode | / built-in PD (33.87) |
      |---|---|---|
      | 1 ms | 29.71 +- 0.84 | 0.877 |
      | 2 ms | 29.11 +- 0.82 | 0.860 |
      | 5 ms | 27.78 +- 0.77 | 0.820 |
      | 10 ms | 29.05 +- 0.78 | 0.858 |
      | 20 ms | 20.46 +- 0.58 | 0.604 |
      | 50 ms | 18.46 +- 0.46 | 0.545 |

      No period reaches the 90% target, not even 1 ms: holding the PD torque over each physics
      step already costs about 12% of the MFPT, because the stiff, lightly damped head-neck mode
      is excited at every heel strike. The ratio is flat (within one standard error) up to
      10 ms and collapses at 20 ms, so 10 ms is the longest period that keeps the held PD's
      1 ms performance (98% of it).
    - ``max_walking_steps``: truncate after that many walking steps.
    - ``params``: a ``WalkerParams`` (or dict) replacing the paper's values.
    - ``observe_next_slope``: append the next stance's slope to the observation.
    - ``step_reward``, ``ctrl_cost_weight``: reward weights.
    - ``reset_noise_scale``: initial-state noise (see Starting State).
    - ``render_mode``: ``"rgb_array"`` (uint8 H x W x 3) or ``"human"`` (a matplotlib window);
      ``metadata["render_fps"] = 1 / control_dt``.

    ## Version History

    - v0: initial release.
    """

    metadata: dict[str, Any] = {
        "render_modes": ["human", "rgb_array"],
        "render_fps": int(round(1.0 / DEFAULT_CONTROL_DT)),
    }

    def __init__(
        self,
        neck_control: str = "torque",
        terrain_sigma: float = DEFAULT_TERRAIN_SIGMA,
        control_dt: float = DEFAULT_CONTROL_DT,
        max_walking_steps: int | None = None,
        params: WalkerParams | dict[str, Any] | None = None,
        observe_next_slope: bool = False,
        step_reward: float = 1.0,
        ctrl_cost_weight: float = 0.1,
        reset_noise_scale: float = 0.0,
        torque_limits: tuple[float, float] = TORQUE_LIMITS,
        render_mode: str | None = None,
        render_size: tuple[int, int] = (480, 640),
    ) -> None:
        if neck_control not in NECK_CONTROLS:
            raise ValueError(f"neck_control must be one of {NECK_CONTROLS}, got {neck_control!r}")
        if render_mode is not None and render_mode not in self.metadata["render_modes"]:
            raise ValueError(
                f"render_mode must be None, 'human' or 'rgb_array', got {render_mode!r}"
            )
        self.neck_control = neck_control
        self.control_dt = float(control_dt)
        self.observe_next_slope = bool(observe_next_slope)
        self._core = BatchEnv(
            1,
            neck_control=neck_control,
            params=params,
            control_dt=self.control_dt,
            terrain_sigma=float(terrain_sigma),
            max_walking_steps=max_walking_steps,
            observe_next_slope=self.observe_next_slope,
            torque_limits=(float(torque_limits[0]), float(torque_limits[1])),
            step_reward=float(step_reward),
            ctrl_cost_weight=float(ctrl_cost_weight),
            reset_noise_scale=float(reset_noise_scale),
            autoreset="disabled",
        )
        self.params = self._core.params
        self.torque_limits = self._core.torque_limits
        self.obs_names = obs_layout(self.observe_next_slope)
        self.action_space = spaces.Box(-1.0, 1.0, shape=(2,), dtype=np.float32)
        self.observation_space = spaces.Box(
            -np.inf, np.inf, shape=(self._core.obs_dim,), dtype=np.float32
        )
        self.metadata = {**self.metadata, "render_fps": max(1, int(round(1.0 / self.control_dt)))}
        self.render_mode = render_mode
        self.render_size = render_size
        self._seeded = False
        self._viewer: Any = None

    @property
    def core(self) -> BatchEnv:
        """The Rust engine (one walker)."""
        return self._core

    def reset(
        self, *, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[np.ndarray, dict[str, Any]]:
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
        a = check_action(action, (2,))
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
