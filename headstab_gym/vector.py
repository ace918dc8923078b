"""Native vector environments: N walkers stepped in Rust (rayon, GIL released).

- :class:`HeadStabVectorEnv`: a ``gymnasium.vector.VectorEnv`` with autoreset ``NEXT_STEP``,
  reached by ``gym.make_vec("HeadStabWalker-v0", num_envs=N,
  vectorization_mode="vector_entry_point")``.
- :class:`SB3VecEnv`: a Stable-Baselines3 ``VecEnv`` over the same engine (same-step autoreset,
  ``terminal_observation`` and ``TimeLimit.truncated`` in the infos).

Seeding: ``reset(seed=s)`` seeds sub-env ``i`` with ``s + i``, so sub-env ``i`` replays exactly
the single env reset with ``seed=s + i`` (and its later episodes the single env's ``reset()``).
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import gymnasium as gym
import numpy as np
from gymnasium.vector import AutoresetMode, VectorEnv
from gymnasium.vector.utils import batch_space

from headstab_gym._core import FALL_REASONS, BatchEnv
from headstab_gym.config import DEFAULT_MAX_EPISODE_STEPS, DEFAULTS, make_core
from headstab_gym.envs.walker import check_action, spaces_of

_FALLS = np.array([*FALL_REASONS, None], dtype=object)  # index -1 -> None
_FAST_DTYPES = (np.dtype(np.float64), np.dtype(np.float32))


def _fast_actions(actions: Any, shape: tuple[int, int]) -> Any:
    """``actions`` as the core takes them, validated.

    The common case (a float32/float64 ndarray of the right shape) goes to the core untouched: it
    reads the array in place and raises ``InvalidArgumentError`` (a ``ValueError``) on NaN/inf.
    Anything else goes through :func:`check_action`.
    """
    if type(actions) is np.ndarray and actions.shape == shape and actions.dtype in _FAST_DTYPES:
        return actions
    return check_action(actions, shape)


def _readonly_ones(n: int) -> np.ndarray:
    m = np.ones(n, dtype=bool)
    m.flags.writeable = False
    return m


def _seeds(seed: int | Sequence[int | None] | None, n: int) -> list[int | None]:
    if seed is None:
        return [None] * n
    if isinstance(seed, (int, np.integer)):
        return [int(seed) + i for i in range(n)]
    seeds = list(seed)
    if len(seeds) != n:
        raise ValueError(f"expected {n} seeds, got {len(seeds)}")
    return [None if s is None else int(s) for s in seeds]


class HeadStabVectorEnv(VectorEnv[np.ndarray, np.ndarray, np.ndarray]):
    """``num_envs`` copies of ``HeadStabWalker-v0`` stepped together in Rust.

    Accepts the single env's arguments (``max_episode_steps`` is the per-sub-env TimeLimit,
    applied in Rust). Observations come back as one ``(num_envs, obs_dim)`` float32 array.
    ``autoreset_mode`` (``metadata["autoreset_mode"]``): ``NEXT_STEP`` (default) resets a sub-env
    on the step after its episode ended (its action ignored, reward 0, ``terminated = truncated
    = False``); ``SAME_STEP`` (what CleanRL expects) resets it within the ending step and puts the
    last observation and info in ``infos["final_obs"]`` and ``infos["final_info"]`` (masked by
    ``_final_obs``, ``_final_info``); ``DISABLED`` never resets: ``reset(options={"reset_mask":
    mask})`` does. ``reset`` returns infos ``seed``, ``episode`` and ``slope`` per sub-env.
    Per-sub-env Gymnasium wrappers need ``gym.make_vec(..., vectorization_mode="sync",
    wrappers=[...])``; on the native vector env use the vector wrappers
    (``gymnasium.wrappers.vector``).

    ``infos`` holds arrays ``walking_steps``, ``slope``, ``neck_torques`` (num_envs, 2) and
    ``fall_reason`` (object array, masked by ``_fall_reason``, present only on steps where some
    sub-env fell), Gymnasium's vector convention. The masks of the always-present keys are one
    shared read-only all-True array.

    ``step`` hands a float32/float64 action array of shape ``(num_envs, action_dim)`` to the core
    as is (read in place, NaN/inf rejected there with ``InvalidArgumentError``, a ``ValueError``);
    any other input is converted and checked in Python first.
    """

    metadata: dict[str, Any] = {
        "autoreset_mode": AutoresetMode.NEXT_STEP,
        "render_modes": ["rgb_array"],
        "render_fps": int(round(1.0 / DEFAULTS.control_dt)),
    }

    def __init__(
        self,
        num_envs: int = 1,
        render_mode: str | None = None,
        render_size: tuple[int, int] = (240, 320),
        autoreset_mode: AutoresetMode | str = AutoresetMode.NEXT_STEP,
        **config: Any,
    ) -> None:
        if render_mode not in (None, "rgb_array"):
            raise ValueError(f"render_mode must be None or 'rgb_array', got {render_mode!r}")
        try:
            mode = AutoresetMode(autoreset_mode)
        except ValueError:
            mode = {m.name: m for m in AutoresetMode}.get(str(autoreset_mode).upper())  # type: ignore[assignment]
            if mode is None:
                raise ValueError(
                    f"autoreset_mode must be one of {[m.name for m in AutoresetMode]}, "
                    f"got {autoreset_mode!r}"
                ) from None
        self.autoreset_mode = mode
        core_mode = {
            AutoresetMode.NEXT_STEP: "next_step",
            AutoresetMode.SAME_STEP: "same_step",
            AutoresetMode.DISABLED: "disabled",
        }[mode]
        self._core, self.config = make_core(num_envs, core_mode, config)
        self.num_envs = self._core.num_envs
        self.neck_control: str = self.config.neck_control
        self.control_dt: float = self.config.control_dt
        self.torque_limits: tuple[float, float] = self.config.torque_limits
        self.params = self.config.params
        self.obs_names: list[str] = list(self._core.obs_names)
        self.single_action_space, self.single_observation_space = spaces_of(self._core)
        self.action_space = batch_space(self.single_action_space, self.num_envs)
        self.observation_space = batch_space(self.single_observation_space, self.num_envs)
        self.metadata = {**self.metadata, "render_fps": max(1, int(round(1.0 / self.control_dt)))}
        self.render_mode = render_mode
        self.render_size = render_size
        self._seeded = False
        self._action_shape = (self.num_envs, self._core.action_dim)
        self._all = _readonly_ones(self.num_envs)  # the info masks of always-present keys
        self._ended = np.zeros(self.num_envs, dtype=bool)  # DISABLED: waiting for reset_mask
        self.metadata = {**self.metadata, "autoreset_mode": mode}

    @property
    def core(self) -> BatchEnv:
        """The Rust engine."""
        return self._core

    def reset(
        self,
        *,
        seed: int | Sequence[int | None] | None = None,
        options: dict[str, Any] | None = None,
    ) -> tuple[np.ndarray, dict[str, Any]]:
        """Reset every sub-env (``seed``: one int for all, sub-env ``i`` gets ``seed + i``, or one
        per sub-env). ``options={"reset_mask": mask}`` resets only the masked sub-envs (the
        ``DISABLED`` autoreset protocol) and returns every observation."""
        options = dict(options or {})
        mask = options.pop("reset_mask", None)
        if options:
            raise ValueError(f"unknown reset options {sorted(options)} (only 'reset_mask')")
        if isinstance(seed, (int, np.integer)):
            super().reset(seed=int(seed))
        seeds = _seeds(seed, self.num_envs)
        if seed is None and not self._seeded:
            base = int(np.random.SeedSequence().generate_state(1, dtype=np.uint64)[0] >> 1)
            seeds = _seeds(base, self.num_envs)
        if any(s is not None for s in seeds):
            self._seeded = True
        if mask is None:
            obs = self._core.reset(seeds)
            which = self._all
        else:
            which = np.asarray(mask, dtype=bool)
            if which.shape != (self.num_envs,):
                raise ValueError(
                    f"reset_mask must have shape ({self.num_envs},), got {which.shape}"
                )
            for i in np.flatnonzero(which):
                self._core.reset_one(int(i), seeds[i])
            obs = self._core.observations()
        self._ended[which] = False
        states = [self._core.state(i) for i in range(self.num_envs)]
        infos: dict[str, Any] = {
            "seed": np.array([st["seed"] for st in states], dtype=np.uint64),
            "_seed": which,
            "episode": np.array([st["episode"] for st in states], dtype=np.int64),
            "_episode": which,
            "slope": np.array([st["slope"] for st in states]),
            "_slope": which,
        }
        return obs, infos

    def step(
        self, actions: Any
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, dict[str, Any]]:
        if self.autoreset_mode == AutoresetMode.DISABLED and self._ended.any():
            raise ValueError(
                f"sub-envs {np.flatnonzero(self._ended).tolist()} ended; with autoreset DISABLED, "
                "reset them first: reset(options={'reset_mask': mask})"
            )
        a = _fast_actions(actions, self._action_shape)
        obs, reward, terminated, truncated, steps, slope, torques, fall, _reset, final = (
            self._core.step(a)
        )
        mask = self._all
        infos: dict[str, Any] = {
            "walking_steps": steps,
            "_walking_steps": mask,
            "slope": slope,
            "_slope": mask,
            "neck_torques": torques,
            "_neck_torques": mask,
        }
        if fall.max() >= 0:
            fell = fall >= 0
            infos["fall_reason"] = _FALLS[fall]
            infos["_fall_reason"] = fell
        done = terminated | truncated
        if self.autoreset_mode == AutoresetMode.SAME_STEP and done.any():
            # the ended episodes' last observations and infos; `obs` already starts the next
            final_obs = np.empty(self.num_envs, dtype=object)
            for i in np.flatnonzero(done):
                final_obs[i] = final[i]
            final_info = {
                "walking_steps": steps,
                "_walking_steps": done,
                "slope": slope,
                "_slope": done,
            }
            if "fall_reason" in infos:
                final_info["fall_reason"] = infos["fall_reason"]
                final_info["_fall_reason"] = infos["_fall_reason"]
            infos.update(final_obs=final_obs, _final_obs=done, final_info=final_info)
            infos["_final_info"] = done
        elif self.autoreset_mode == AutoresetMode.DISABLED:
            self._ended |= done
        return obs, reward, terminated, truncated, infos

    def render(self) -> tuple[np.ndarray, ...] | None:
        if self.render_mode != "rgb_array":
            return None
        from headstab_gym.rendering import draw_walker

        h, w = self.render_size
        return tuple(
            draw_walker(self._core.render_data(i), width=w, height=h) for i in range(self.num_envs)
        )

    def close_extras(self, **kwargs: Any) -> None:
        return None


def _sb3_base() -> type:
    try:
        from stable_baselines3.common.vec_env import VecEnv
    except ImportError as e:  # pragma: no cover - depends on the environment
        raise gym.error.DependencyNotInstalled(
            "SB3VecEnv needs stable-baselines3: pip install 'headstab-gym[sb3]'"
        ) from e
    return VecEnv


def make_sb3_vec_env(num_envs: int = 8, seed: int | None = None, **env_kwargs: Any) -> Any:
    """A Stable-Baselines3 ``VecEnv`` of ``num_envs`` walkers stepped in Rust.

    Same arguments as the env (plus ``max_episode_steps``, default the registered limit). Episode
    ends are reset within the step (SB3 semantics): ``infos[i]["terminal_observation"]`` holds the
    last observation and ``infos[i]["TimeLimit.truncated"]`` says whether it was a truncation.
    """
    env_kwargs.setdefault("max_episode_steps", DEFAULT_MAX_EPISODE_STEPS)
    cls = _sb3_class()
    venv = cls(num_envs, **env_kwargs)
    if seed is not None:
        venv.seed(seed)
    return venv


_SB3_CLASS: type | None = None


def _sb3_class() -> type:
    global _SB3_CLASS
    if _SB3_CLASS is not None:
        return _SB3_CLASS
    base = _sb3_base()

    class SB3VecEnv(base):  # type: ignore[valid-type, misc]
        """Stable-Baselines3 ``VecEnv`` over the Rust engine (same-step autoreset)."""

        def __init__(self, num_envs: int = 8, render_mode: str | None = None, **kw: Any) -> None:
            self._core, self.config = make_core(num_envs, "same_step", kw)
            self.neck_control: str = self.config.neck_control
            self.control_dt = self.config.control_dt
            self.torque_limits: tuple[float, float] = self.config.torque_limits
            self.params = self.config.params
            self.obs_names: list[str] = list(self._core.obs_names)
            act_space, obs_space = spaces_of(self._core)
            self.render_mode = render_mode
            super().__init__(num_envs, obs_space, act_space)
            self._actions: np.ndarray | None = None
            self._ever_seeded = False
            self._episode_returns = np.zeros(num_envs)
            self._episode_lengths = np.zeros(num_envs, dtype=np.int64)

        def reset(self) -> np.ndarray:
            seeds = list(self._seeds)
            if not self._ever_seeded and all(s is None for s in seeds):
                base = int(np.random.SeedSequence().generate_state(1, dtype=np.uint64)[0] >> 1)
                seeds = _seeds(base, self.num_envs)
            if any(s is not None for s in seeds):
                self._ever_seeded = True
            obs = self._core.reset(seeds)
            self._reset_seeds()
            self._reset_options()
            self._episode_returns[:] = 0.0
            self._episode_lengths[:] = 0
            return obs

        def step_async(self, actions: np.ndarray) -> None:
            self._actions = _fast_actions(actions, (self.num_envs, self._core.action_dim))

        def step_wait(self) -> tuple[np.ndarray, np.ndarray, np.ndarray, list[dict[str, Any]]]:
            assert self._actions is not None, "step_async must be called first"
            obs, reward, term, trunc, steps, slope, torques, fall, _reset, final = self._core.step(
                self._actions
            )
            self._actions = None
            dones = term | trunc
            self._episode_returns += reward
            self._episode_lengths += 1
            infos: list[dict[str, Any]] = [
                {"walking_steps": w, "slope": s, "neck_torques": t}
                for w, s, t in zip(steps.tolist(), slope.tolist(), torques, strict=True)
            ]
            for i in np.flatnonzero(dones).tolist():
                info = infos[i]
                info["terminal_observation"] = final[i]
                info["TimeLimit.truncated"] = bool(trunc[i] and not term[i])
                info["episode"] = {
                    "r": float(self._episode_returns[i]),
                    "l": int(self._episode_lengths[i]),
                }
                self._episode_returns[i] = 0.0
                self._episode_lengths[i] = 0
                if fall[i] >= 0:
                    info["fall_reason"] = FALL_REASONS[int(fall[i])]
            return obs, reward.astype(np.float32), dones, infos

        def close(self) -> None:
            return None

        @property
        def terrain_sigma(self) -> float:
            """Terrain texture (rad) of the episodes that start from now on (settable: a
            curriculum changes it between episodes)."""
            return float(self._core.terrain_sigma)

        @terrain_sigma.setter
        def terrain_sigma(self, value: float) -> None:
            self._core.terrain_sigma = value

        def get_attr(self, attr_name: str, indices: Any = None) -> list[Any]:
            return [getattr(self, attr_name) for _ in self._get_indices(indices)]

        def set_attr(self, attr_name: str, value: Any, indices: Any = None) -> None:
            """Attributes belong to the one native engine, shared by every sub-env: setting one
            for a strict subset of the sub-envs is refused."""
            if len(self._get_indices(indices)) != self.num_envs:
                raise ValueError(
                    f"{attr_name!r} is shared by all {self.num_envs} sub-envs of the native "
                    "engine; set it for all of them (indices=None)"
                )
            setattr(self, attr_name, value)

        def env_method(
            self, method_name: str, *method_args: Any, indices: Any = None, **method_kwargs: Any
        ) -> list[Any]:
            """Per-sub-env methods: ``state(i)`` and ``render_data(i)`` of the engine are called
            with each index; any other method of the adapter once per index."""
            idx = list(self._get_indices(indices))
            if method_name in ("state", "render_data"):
                return [getattr(self._core, method_name)(int(i)) for i in idx]
            return [getattr(self, method_name)(*method_args, **method_kwargs) for _ in idx]

        def env_is_wrapped(self, wrapper_class: type, indices: Any = None) -> list[bool]:
            return [False for _ in self._get_indices(indices)]

        def get_images(self) -> list[np.ndarray]:
            from headstab_gym.rendering import draw_walker

            return [
                draw_walker(self._core.render_data(i), width=320, height=240)
                for i in range(self.num_envs)
            ]

    # picklable by name: `headstab_gym.vector.SB3VecEnv` resolves to this class
    SB3VecEnv.__qualname__ = "SB3VecEnv"
    SB3VecEnv.__module__ = __name__
    _SB3_CLASS = SB3VecEnv
    return SB3VecEnv


def __getattr__(name: str) -> Any:
    if name == "SB3VecEnv":
        return _sb3_class()
    raise AttributeError(name)
