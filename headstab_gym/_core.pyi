"""Stubs of the native module ``headstab_gym._core`` (checked by ``python -m mypy.stubtest``)."""

from collections.abc import Callable, Sequence
from typing import Any, final

import numpy as np
from numpy.typing import ArrayLike, NDArray

__version__: str
SECTION_NAMES: list[str]
COORD_NAMES: list[str]
NUMERIC_FIELDS: list[str]
FALL_REASONS: list[str]
SWEEP_GAINS: list[str]
SWEEP_V_REF_SPLIT: float

class HeadstabError(Exception): ...

class InvalidParameterError(HeadstabError, ValueError):
    field: str
    reason: str

class InvalidArgumentError(HeadstabError, ValueError):
    name: str
    reason: str

class SimulationDivergedError(HeadstabError):
    t: float
    steps: int

class NoFixedPointError(HeadstabError): ...

@final
class WalkerParams:
    g: float
    l_h: float
    l_n: float
    l_t: float
    l_p0: float
    l_l: float
    m_h: float
    m_n: float
    m_t: float
    m_l: float
    i_h: float
    i_n: float
    i_t: float
    i_l: float
    k_toe_p: float
    k_toe_d: float
    v_ref: float
    k_hip_p: float
    k_hip_d: float
    theta_r: float
    k_t_p: float
    k_t_d: float
    k_n_p: float
    k_n_d: float
    k_h_p: float
    k_h_d: float
    theta_c: float
    phi_max: float
    t_max: float
    dt: float
    heel_strike_tol: float
    @property
    def integrator(self) -> dict[str, Any]: ...
    @integrator.setter
    def integrator(self, v: str | dict[str, Any]) -> None: ...
    toe_unilateral: bool
    toe_off_impulse: bool
    def __new__(cls, **kwargs: Any) -> WalkerParams: ...
    @staticmethod
    def numeric_fields() -> list[str]: ...
    @staticmethod
    def field_names() -> list[str]: ...
    def replace(self, **kwargs: Any) -> WalkerParams: ...
    def to_dict(self) -> dict[str, Any]: ...
    @staticmethod
    def from_dict(d: dict[str, Any]) -> WalkerParams: ...
    def to_json(self) -> str: ...
    @staticmethod
    def from_json(text: str) -> WalkerParams: ...
    def total_mass(self) -> float: ...
    def copy(self) -> WalkerParams: ...
    def __copy__(self) -> WalkerParams: ...
    def __deepcopy__(self, _memo: Any) -> WalkerParams: ...
    def __eq__(self, value: object, /) -> bool: ...
    def __reduce__(self) -> tuple[Any, tuple[str]]: ...

@final
class LimitCycle:
    @property
    def model(self) -> str: ...
    @property
    def xi(self) -> NDArray[np.float64]: ...
    @property
    def step_period(self) -> float: ...
    @property
    def step_length(self) -> float: ...
    @property
    def speed(self) -> float: ...
    @property
    def floquet(self) -> NDArray[np.complex128]: ...
    @property
    def floquet_moduli(self) -> NDArray[np.float64]: ...
    @property
    def residual(self) -> float: ...
    @property
    def iterations(self) -> int: ...
    @property
    def jacobian(self) -> NDArray[np.float64]: ...
    @property
    def stable(self) -> bool: ...

@final
class Walker:
    def __new__(
        cls, model: str = "B", params: WalkerParams | dict[str, Any] | None = None
    ) -> Walker: ...
    @property
    def model(self) -> str: ...
    @property
    def params(self) -> WalkerParams: ...
    def accelerations(
        self, q: ArrayLike, qd: ArrayLike, neck_torques: ArrayLike | None = None
    ) -> NDArray[np.float64]: ...
    def step_map(
        self, xi: ArrayLike, slope: float = 0.0
    ) -> tuple[NDArray[np.float64], dict[str, Any]]: ...
    def limit_cycle(self) -> LimitCycle: ...
    def simulate(
        self,
        steps: int,
        sigma: float = 0.0,
        seed: int = 0,
        episode: int = 0,
        record: bool = False,
        stride: int = 1,
        xi0: ArrayLike | None = None,
        progress: Callable[[int], object] | None = None,
    ) -> dict[str, Any]: ...

@final
class BatchEnv:
    def __new__(
        cls,
        num_envs: int | None = None,
        autoreset: str = "disabled",
        *,
        neck_control: str = ...,
        terrain_sigma: float = ...,
        control_dt: float = ...,
        act_at: str = ...,
        torque_limits: tuple[float, float] = ...,
        setpoint_range: tuple[float, float] = ...,
        gain_scales: bool = ...,
        gain_scale_range: float = ...,
        neck_law: dict[str, Any] | None = ...,
        observe_next_slope: bool = ...,
        observe_previous_action: bool = ...,
        max_walking_steps: int | None = ...,
        max_episode_steps: int | None = ...,
        params: WalkerParams | dict[str, Any] | None = ...,
        step_reward: float = ...,
        ctrl_cost_weight: float = ...,
        fall_penalty: float = ...,
        reset_noise_scale: float = ...,
    ) -> BatchEnv: ...
    @property
    def num_envs(self) -> int: ...
    @property
    def obs_dim(self) -> int: ...
    @property
    def action_dim(self) -> int: ...
    @property
    def control_dt(self) -> float: ...
    @property
    def torque_limits(self) -> tuple[float, float]: ...
    @property
    def neck_control(self) -> str: ...
    @property
    def model(self) -> str: ...
    @property
    def params(self) -> WalkerParams: ...
    @property
    def obs_names(self) -> list[str]: ...
    def config(self) -> dict[str, Any]: ...
    def control_json(self) -> str: ...
    def snapshot(self) -> str: ...
    @staticmethod
    def restore(text: str) -> BatchEnv: ...
    def __reduce__(self) -> tuple[Any, tuple[str]]: ...
    def __copy__(self) -> BatchEnv: ...
    def __deepcopy__(self, memo: Any) -> BatchEnv: ...
    @property
    def terrain_sigma(self) -> float: ...
    @terrain_sigma.setter
    def terrain_sigma(self, value: float) -> None: ...
    @property
    def cycle_xi(self) -> NDArray[np.float64]: ...
    def reset(self, seeds: Sequence[int | None] | None = None) -> NDArray[np.float32]: ...
    def reset_one(self, index: int, seed: int | None = None) -> NDArray[np.float32]: ...
    def reset_episode(self, index: int, seed: int, episode: int) -> NDArray[np.float32]: ...
    def observations(self) -> NDArray[np.float32]: ...
    def step(
        self, actions: ArrayLike
    ) -> tuple[
        NDArray[np.float32],
        NDArray[np.float64],
        NDArray[np.bool_],
        NDArray[np.bool_],
        NDArray[np.int64],
        NDArray[np.float64],
        NDArray[np.float64],
        NDArray[np.int8],
        NDArray[np.bool_],
        NDArray[np.float32],
    ]: ...
    def step_single(
        self, action: ArrayLike
    ) -> tuple[NDArray[np.float32], float, bool, bool, int, float, float, float, str | None]: ...
    def run_native(self, steps: int) -> int: ...
    def state(self, index: int) -> dict[str, Any]: ...
    def render_data(self, index: int) -> dict[str, Any]: ...

def env_defaults() -> dict[str, Any]:
    """The default keyword arguments of ``BatchEnv`` and the Python envs."""

def control_spec_json(**config: Any) -> str:
    """The ``control`` section of a policy file for an env built with ``config``."""

def paper_limit_cycle_table(model: str) -> NDArray[np.float64]: ...
def skeleton_points(
    q: ArrayLike, params: WalkerParams | dict[str, Any] | None = None
) -> dict[str, Any]: ...
def _panic_for_tests() -> None: ...

@final
class NativePolicy:
    """A neck controller exported by ``headstab_gym.export`` (a network or a fixed law)."""

    def __new__(cls, json: str) -> NativePolicy: ...
    @property
    def obs_dim(self) -> int: ...
    @property
    def action_dim(self) -> int: ...
    def control_json(self) -> str: ...
    def to_json(self) -> str: ...
    def act(self, obs: ArrayLike) -> NDArray[np.float64]: ...

def direct_episodes(
    target: str | NativePolicy | dict[str, Any],
    sigma: float,
    seed: int,
    first: int,
    count: int,
    max_steps: int,
    params: WalkerParams | dict[str, Any] | None = None,
) -> tuple[NDArray[np.uint64], list[str | None]]:
    """Direct MFPT episodes ``first .. first + count`` (steps, fall reason or None)."""

def summarize_direct(
    steps: ArrayLike, fall_reasons: list[str | None], seed: int, sigma: float
) -> str:
    """The direct estimate of given episodes, as JSON."""

def mfpt_kernel_method(
    target: str | NativePolicy | dict[str, Any],
    sigma: float,
    which: str,
    seed: int = 0,
    options: dict[str, Any] | None = None,
    params: WalkerParams | dict[str, Any] | None = None,
    progress: Callable[[int], object] | None = None,
) -> str:
    """Renewal (``"renewal"``), AMS (``"ams"``) or importance-sampling (``"is"``) MFPT, as JSON."""

# paper reproduction (rust/src/python/reproduce.rs)
def sweep_evaluate(
    first: int,
    count: int,
    options: dict[str, Any] | None = None,
    params: WalkerParams | dict[str, Any] | None = None,
    indices: ArrayLike | None = None,
) -> dict[str, NDArray[Any]]:
    """Random-gain samples ``first .. first + count`` (or ``indices``): a dict of columns."""

def sweep_gain_ranges() -> list[tuple[str, float, float]]:
    """The sampled gains ``(name, min, max)`` (the paper's appendix table)."""

def cart_linear_model(
    model: str, method: str = "nonlinear", params: WalkerParams | dict[str, Any] | None = None
) -> dict[str, NDArray[Any]]:
    """The linear cart upper-body model: ``A``, ``B``, ``C``, ``D``, ``eigenvalues``."""

def cart_appendix_typos() -> list[str]:
    """The typos of the appendix matrices, one sentence each."""

def cart_bode(
    model: str,
    omega: ArrayLike,
    method: str = "nonlinear",
    params: WalkerParams | dict[str, Any] | None = None,
) -> dict[str, NDArray[np.float64]]:
    """Bode diagram of the head angle and the cart force over ``omega`` (rad/s)."""

def cart_head_pd_crossover(
    method: str = "nonlinear",
    params: WalkerParams | dict[str, Any] | None = None,
    lo: float = 0.1,
    hi: float = 1e4,
) -> float | None:
    """Lowest frequency (rad/s) where the head PD stops beating the rigid trunk."""

def cart_impulse_response(
    model: str,
    v0: float = 1.2,
    v1: float = 1.0,
    duration: float = 3.0,
    dt: float = 1e-4,
    method: str = "linear",
    linear_method: str = "nonlinear",
    params: WalkerParams | dict[str, Any] | None = None,
) -> dict[str, Any]:
    """Response to a cart velocity jump ``v0 -> v1``: time series and the cart's work."""

def limit_cycle_record(
    model: str, params: WalkerParams | dict[str, Any] | None = None, stride: int = 1
) -> dict[str, Any]:
    """One recorded step of the flat-ground limit cycle with the impact energies."""

def liftoff_fall_mfpt(
    model: str,
    sigma: float,
    method: str = "direct",
    seed: int = 0,
    episodes: int = 1000,
    max_steps: int = 1000000,
    excursions: int = 10000,
    params: WalkerParams | dict[str, Any] | None = None,
) -> str:
    """MFPT with lift-off counted as a fall, as JSON (``"direct"`` or ``"is"``)."""
