"""Stubs of the native module ``headstab_gym._core`` (checked by ``python -m mypy.stubtest``)."""

from collections.abc import Callable, Sequence
from typing import Any, Literal, Required, TypedDict, final, type_check_only

import numpy as np
from numpy.typing import ArrayLike, NDArray

__version__: str
SECTION_NAMES: list[str]
COORD_NAMES: list[str]
NUMERIC_FIELDS: list[str]
FALL_REASONS: list[str]
SWEEP_GAINS: list[str]
SWEEP_V_REF_SPLIT: float
IS_DEFAULT_EXCURSIONS: int
KICK_DEFAULT_EXCURSIONS: int
IS_DEFAULT_PILOT: int
IS_MIN_ESS: float
IS_MAX_PARETO_K: float
IS_DEFAULT_REPLICATES: int
IS_MAX_RECORD_FALLS: int
SUBSET_DEFAULT_RUNS: int
AMS_DEFAULT_RUNS: int
#: Each option of ``mfpt_kernel_method``: the estimators (``which``) that read it.
KERNEL_OPTIONS: dict[str, tuple[str, ...]]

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

# dicts the native functions return (typing only: at runtime they are plain dicts)

@type_check_only
class IntegratorDict(TypedDict, total=False):
    kind: Required[Literal["rk4", "dormand_prince", "rosenbrock_w", "auto"]]
    rtol: float
    atol: float
    h_max: float
    h: float
    h_first: float

#: The value of one field of ``WalkerParams``: a number, a flag or the integrator.
_FieldValue = float | bool | IntegratorDict

@type_check_only
class NeckLawDict(TypedDict):
    neck: list[float]
    head: list[float]
    bias: list[float]

@type_check_only
class StepMapInfo(TypedDict):
    period: float
    step_vector: tuple[float, float]
    fall_reason: str | None

@type_check_only
class TrajectoryDict(TypedDict):
    t: NDArray[np.float64]
    step: NDArray[np.int64]
    q: NDArray[np.float64]
    qd: NDArray[np.float64]
    f_toe: NDArray[np.float64]
    tau_hip: NDArray[np.float64]
    tau_t: NDArray[np.float64]
    tau_n: NDArray[np.float64]
    tau_h: NDArray[np.float64]
    energy: NDArray[np.float64]
    power: NDArray[np.float64]
    stance_toe: NDArray[np.float64]
    slope: NDArray[np.float64]

@type_check_only
class SimulationDict(TypedDict):
    index: NDArray[np.int64]
    time: NDArray[np.float64]
    period: NDArray[np.float64]
    xi: NDArray[np.float64]
    step_length: NDArray[np.float64]
    advance: NDArray[np.float64]
    next_slope: NDArray[np.float64]
    liftoff: NDArray[np.bool_]
    max_extension: NDArray[np.float64]
    toe_off_impulse: NDArray[np.float64]
    first_slope: float
    steps: int
    fall_reason: str | None
    fall_forward: bool | None
    trajectory: TrajectoryDict | None

@type_check_only
class SkeletonDict(TypedDict):
    hip: tuple[float, float]
    swing_toe: tuple[float, float]
    neck_base: tuple[float, float]
    head_base: tuple[float, float]
    masses: NDArray[np.float64]

@type_check_only
class RenderData(TypedDict):
    stance_toe: tuple[float, float]
    hip: tuple[float, float]
    swing_toe: tuple[float, float]
    neck_base: tuple[float, float]
    head_base: tuple[float, float]
    masses: NDArray[np.float64]
    footholds: NDArray[np.float64]
    slope: float
    time: float
    steps: int

@type_check_only
class EnvState(TypedDict):
    q: NDArray[np.float64]
    qd: NDArray[np.float64]
    time: float
    step_time: float
    slope: float
    next_slope: float
    stance_toe: tuple[float, float]
    steps: int
    seed: int
    episode: int
    elapsed: int
    action: list[float]

@type_check_only
class EnvKwargs(TypedDict):
    """The keyword arguments of ``BatchEnv`` and the Python envs (``env_defaults()``)."""

    neck_control: Literal["torque", "residual", "setpoint", "pd", "rigid"]
    terrain_sigma: float
    control_dt: float
    act_at: Literal["period", "heel_strike"]
    torque_limits: tuple[float, float]
    setpoint_range: tuple[float, float]
    gain_scales: bool
    gain_scale_range: float
    neck_law: NeckLawDict | None
    observe_next_slope: bool
    observe_previous_action: bool
    max_walking_steps: int | None
    max_episode_steps: int | None
    params: WalkerParams
    step_reward: float
    ctrl_cost_weight: float
    fall_penalty: float
    reset_noise_scale: float

@type_check_only
class CartLinearModel(TypedDict):
    A: NDArray[np.float64]
    B: NDArray[np.float64]
    C: NDArray[np.float64]
    D: NDArray[np.float64]
    eigenvalues: NDArray[np.complex128]

@type_check_only
class CartBode(TypedDict):
    omega: NDArray[np.float64]
    head_mag: NDArray[np.float64]
    head_phase_deg: NDArray[np.float64]
    force_mag: NDArray[np.float64]
    force_phase_deg: NDArray[np.float64]

@type_check_only
class ImpulseResponseDict(TypedDict):
    v0: float
    v1: float
    t: NDArray[np.float64]
    force: NDArray[np.float64]
    power: NDArray[np.float64]
    head: NDArray[np.float64]
    impulse: float
    work_impulsive: float
    work_continuous: float
    work_total: float
    work_torques: float
    energy_change: float

@type_check_only
class LimitCycleRecord(TypedDict):
    trajectory: TrajectoryDict
    period: float
    xi_start: NDArray[np.float64]
    xi_end: NDArray[np.float64]
    energy_pre: float
    energy_post: float
    kinetic_pre: float
    kinetic_after_impulse: float
    kinetic_post: float
    toe_off_impulse: float

#: One column of ``sweep_evaluate``: ``index``, ``steps_X``, ``robust_falls_X`` and
#: ``robust_episodes_X`` are uint64, ``viable_X`` and ``liftoff_X`` bool, ``fall_X`` int8 (index
#: into ``FALL_REASONS``, -1 when viable), the gains and ``robust_X`` float64.
_SweepColumn = NDArray[np.uint64] | NDArray[np.float64] | NDArray[np.bool_] | NDArray[np.int8]

@final
class WalkerParams:
    """All parameters of one walker (SI units, radians); every assignment is validated."""

    # BEGIN generated by scripts/gen_stub.py from WalkerParams.field_table()
    g: float
    """Gravitational acceleration, along -y. Unit: m/s^2. Default: 9.81. Bounds: (0, inf)."""
    l_h: float
    """Head link length: neck-head joint to the head mass at its top end (paper: 0.09). Unit: m.
    Default: 0.09. Bounds: (0, inf)."""
    l_n: float
    """Neck link length; its mass sits at the middle (paper: 0.07). Unit: m. Default: 0.07. Bounds:
    (0, inf)."""
    l_t: float
    """Torso link length, hip to neck base; its mass sits at the middle (paper: 0.75). Unit: m.
    Default: 0.75. Bounds: (0, inf)."""
    l_p0: float
    """Rest length of each leg's prismatic toe spring, hip to toe (paper: 1.0). Unit: m. Default:
    1.0. Bounds: (0, inf)."""
    l_l: float
    """Distance from the hip to each leg's point mass, between hip and toe: < l_p0 (paper: 0.40).
    Unit: m. Default: 0.4. Bounds: (0, l_p0)."""
    m_h: float
    """Head mass (paper: 4). Unit: kg. Default: 4.0. Bounds: (0, inf)."""
    m_n: float
    """Neck mass (paper: 1). Unit: kg. Default: 1.0. Bounds: (0, inf)."""
    m_t: float
    """Torso mass (paper: 45). Unit: kg. Default: 45.0. Bounds: (0, inf)."""
    m_l: float
    """Mass of each leg (paper: 15). Unit: kg. Default: 15.0. Bounds: (0, inf)."""
    i_h: float
    """Optional rotational inertia of the head about its mass point (MODEL.md: 0). Unit: kg m^2.
    Default: 0.0. Bounds: [0, inf)."""
    i_n: float
    """Optional rotational inertia of the neck about its mass point (MODEL.md: 0). Unit: kg m^2.
    Default: 0.0. Bounds: [0, inf)."""
    i_t: float
    """Optional rotational inertia of the torso about its mass point (MODEL.md: 0). Unit: kg m^2.
    Default: 0.0. Bounds: [0, inf)."""
    i_l: float
    """Optional rotational inertia of each leg about its mass point (MODEL.md: 0). Unit: kg m^2.
    Default: 0.0. Bounds: [0, inf)."""
    k_toe_p: float
    """Toe spring stiffness K_toe,p (paper: 50000). Unit: N/m. Default: 50000.0. Bounds: [0, inf).
    """
    k_toe_d: float
    """Toe damping K_toe,d (paper: 2000). Unit: N s/m. Default: 2000.0. Bounds: [0, inf)."""
    v_ref: float
    """Toe-off reference leg-extension velocity l_p,r', reached by the impulse at heel strike
    (paper: 1). Unit: m/s. Default: 1.0. Bounds: [0, inf)."""
    k_hip_p: float
    """Hip (inter-leg) stiffness K_hip,p (paper: 10). Unit: N m/rad. Default: 10.0. Bounds: [0,
    inf)."""
    k_hip_d: float
    """Hip damping K_hip,d (paper: 1.5). Unit: N m s/rad. Default: 1.5. Bounds: [0, inf)."""
    theta_r: float
    """Hip reference inter-leg angle theta_r (paper: 0.3). Unit: rad. Default: 0.3. Bounds: (-inf,
    inf)."""
    k_t_p: float
    """Trunk stiffness K_t,p, torque between stance leg and torso (paper: 300). Unit: N m/rad.
    Default: 300.0. Bounds: [0, inf)."""
    k_t_d: float
    """Trunk damping K_t,d (paper: 150). Unit: N m s/rad. Default: 150.0. Bounds: [0, inf)."""
    k_n_p: float
    """Neck stiffness K_n,p at the torso-neck joint, on the absolute neck angle gamma (paper: 50).
    Unit: N m/rad. Default: 50.0. Bounds: [0, inf)."""
    k_n_d: float
    """Neck damping K_n,d (paper: 0.6). Unit: N m s/rad. Default: 0.6. Bounds: [0, inf)."""
    k_h_p: float
    """Head stiffness K_h,p at the neck-head joint, on the absolute head angle beta (paper: 150).
    Unit: N m/rad. Default: 150.0. Bounds: [0, inf)."""
    k_h_d: float
    """Head damping K_h,d (paper: 1). Unit: N m s/rad. Default: 1.0. Bounds: [0, inf)."""
    theta_c: float
    """Clearance threshold theta_c: heel strikes are ignored while theta <= theta_c. Unit: rad.
    Default: 0.1. Bounds: (0, pi/2)."""
    phi_max: float
    """Fall threshold on |phi|: beyond it the walker has toppled (MODEL.md: 1.2). Unit: rad.
    Default: 1.2. Bounds: (0, pi/2)."""
    t_max: float
    """Longest single support before the walk counts as stalled (MODEL.md: 3). Unit: s. Default:
    3.0. Bounds: (0, inf)."""
    dt: float
    """Integration step of RK4, the first trial step of the adaptive scheme, and the Rosenbrock-W
    step while a set-point joint is saturated. Unit: s. Default: 0.001. Bounds: [1e-7, 0.1]."""
    @property
    def integrator(self) -> IntegratorDict:
        """Integrator of the single-support phase: {'kind': 'auto'} (the default: each model's
        fastest scheme that meets MODEL.md section 8's accuracy), {'kind': 'rk4'} (the paper's
        scheme, at dt), {'kind': 'dormand_prince', 'rtol', 'atol', 'h_max'} or {'kind':
        'rosenbrock_w', 'h', 'h_first'} (Python also takes 'auto' / 'rk4' / 'dormand_prince' /
        'rosenbrock_w'). Default: {'kind': 'auto'}."""
    @integrator.setter
    def integrator(self, value: str | IntegratorDict) -> None: ...
    heel_strike_tol: float
    """Heel-strike location tolerance on the swing-toe height (MODEL.md: 1e-12). Unit: m. Default:
    1e-12. Bounds: (0, inf)."""
    toe_unilateral: bool
    """The ground only pushes (MODEL.md); False makes the toe spring bilateral (conservative with
    zero dampers). Default: True."""
    toe_off_impulse: bool
    """Apply the velocity-driven toe-off impulse at heel strike (MODEL.md section 6.1). Default:
    True."""
    # END generated
    def __new__(cls, **kwargs: _FieldValue | str) -> WalkerParams: ...
    @staticmethod
    def numeric_fields() -> list[str]: ...
    @staticmethod
    def field_names() -> list[str]: ...
    @staticmethod
    def field_table() -> list[tuple[str, str, _FieldValue, str | None, str]]:
        """``(name, unit, default, bounds, doc)`` of every field, in declaration order."""
    def replace(self, **kwargs: _FieldValue | str) -> WalkerParams: ...
    def to_dict(self) -> dict[str, _FieldValue]: ...
    @staticmethod
    def from_dict(d: dict[str, _FieldValue | str]) -> WalkerParams: ...
    def to_json(self) -> str: ...
    @staticmethod
    def from_json(text: str) -> WalkerParams: ...
    def total_mass(self) -> float: ...
    def copy(self) -> WalkerParams: ...
    def __copy__(self) -> WalkerParams: ...
    def __deepcopy__(self, _memo: object) -> WalkerParams: ...
    def __eq__(self, value: object, /) -> bool: ...
    def __reduce__(self) -> tuple[Callable[[str], WalkerParams], tuple[str]]: ...

#: What ``params`` arguments accept: a ``WalkerParams``, a dict of fields, or None (defaults).
_ParamsArg = WalkerParams | dict[str, _FieldValue | str] | None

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
    def __new__(cls, model: str = "B", params: _ParamsArg = None) -> Walker: ...
    @property
    def model(self) -> str: ...
    @property
    def params(self) -> WalkerParams: ...
    def accelerations(
        self, q: ArrayLike, qd: ArrayLike, neck_torques: ArrayLike | None = None
    ) -> NDArray[np.float64]: ...
    def step_map(
        self, xi: ArrayLike, slope: float = 0.0
    ) -> tuple[NDArray[np.float64], StepMapInfo]: ...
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
    ) -> SimulationDict: ...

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
        neck_law: NeckLawDict | dict[str, Sequence[float]] | None = ...,
        observe_next_slope: bool = ...,
        observe_previous_action: bool = ...,
        max_walking_steps: int | None = ...,
        max_episode_steps: int | None = ...,
        params: _ParamsArg = ...,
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
    def config(self) -> EnvKwargs: ...
    def control_json(self) -> str: ...
    def snapshot(self) -> str: ...
    @staticmethod
    def restore(text: str) -> BatchEnv: ...
    def __reduce__(self) -> tuple[Callable[[str], BatchEnv], tuple[str]]: ...
    def __copy__(self) -> BatchEnv: ...
    def __deepcopy__(self, memo: object) -> BatchEnv: ...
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
    def state(self, index: int) -> EnvState: ...
    def render_data(self, index: int) -> RenderData: ...

def env_defaults() -> EnvKwargs:
    """The default keyword arguments of ``BatchEnv`` and the Python envs."""

def control_spec_json(**config: object) -> str:
    """The ``control`` section of a policy file for an env built with ``config``."""

def paper_limit_cycle_table(model: str) -> NDArray[np.float64]: ...
def skeleton_points(q: ArrayLike, params: _ParamsArg = None) -> SkeletonDict: ...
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

@final
class MfptResult:
    """One MFPT estimate as the Rust estimators return it (``headstab_gym.mfpt.MfptResult``
    adds the target's name)."""

    @property
    def method(self) -> str: ...
    @property
    def estimate(self) -> float: ...
    @property
    def ci95(self) -> tuple[float, float]: ...
    @property
    def episodes(self) -> int: ...
    @property
    def falls(self) -> int: ...
    @property
    def censored(self) -> int: ...
    @property
    def total_steps(self) -> int: ...
    @property
    def wall_time_s(self) -> float: ...
    @property
    def seed(self) -> int: ...
    @property
    def sigma(self) -> float: ...
    @property
    def fall_reasons(self) -> dict[str, int]: ...
    @property
    def diagnostics(self) -> dict[str, float]: ...
    @property
    def notes(self) -> list[str]: ...
    @property
    def fall_paths(self) -> list[dict[str, Any]]: ...

#: What the MFPT estimators evaluate: a model name, a neck law or a native policy.
_MfptTarget = str | NativePolicy | NeckLawDict | dict[str, Sequence[float]]

def direct_episodes(
    target: _MfptTarget,
    sigma: float,
    seed: int,
    first: int,
    count: int,
    max_steps: int,
    params: _ParamsArg = None,
) -> tuple[NDArray[np.uint64], list[str | None]]:
    """Direct MFPT episodes ``first .. first + count`` (steps, fall reason or None)."""

def summarize_direct(
    steps: ArrayLike, fall_reasons: list[str | None], seed: int, sigma: float
) -> MfptResult:
    """The direct estimate of given episodes."""

def mfpt_kernel_method(
    target: _MfptTarget,
    sigma: float,
    which: Literal["renewal", "ams", "subset", "is", "kick"],
    seed: int = 0,
    options: dict[str, float | bool | str] | None = None,
    params: _ParamsArg = None,
    progress: Callable[[int], object] | None = None,
) -> MfptResult:
    """Renewal (``"renewal"``), AMS (``"ams"``), subset-simulation (``"subset"``),
    importance-sampling (``"is"``) or kick conditional Monte Carlo (``"kick"``, Model B with the
    paper PD only) MFPT."""

def mfpt_mesh(
    target: str,
    sigma: float,
    options: dict[str, float | int] | None = None,
    params: _ParamsArg = None,
) -> MfptResult:
    """Mesh-method (Byl & Tedrake) MFPT of the built-in walker ``"A"`` or ``"B"``."""

# paper reproduction (rust/src/python/reproduce.rs)
def sweep_evaluate(
    first: int,
    count: int,
    options: dict[str, float | bool] | None = None,
    params: _ParamsArg = None,
    indices: ArrayLike | None = None,
) -> dict[str, _SweepColumn]:
    """Random-gain samples ``first .. first + count`` (or ``indices``): a dict of columns."""

def sweep_gain_ranges() -> list[tuple[str, float, float]]:
    """The sampled gains ``(name, min, max)`` (the paper's appendix table)."""

def cart_linear_model(
    model: str, method: str = "nonlinear", params: _ParamsArg = None
) -> CartLinearModel:
    """The linear cart upper-body model: ``A``, ``B``, ``C``, ``D``, ``eigenvalues``."""

def cart_appendix_typos() -> list[str]:
    """The typos of the appendix matrices, one sentence each."""

def cart_bode(
    model: str,
    omega: ArrayLike,
    method: str = "nonlinear",
    params: _ParamsArg = None,
) -> CartBode:
    """Bode diagram of the head angle and the cart force over ``omega`` (rad/s)."""

def cart_head_pd_crossover(
    method: str = "nonlinear",
    params: _ParamsArg = None,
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
    params: _ParamsArg = None,
) -> ImpulseResponseDict:
    """Response to a cart velocity jump ``v0 -> v1``: time series and the cart's work."""

def limit_cycle_record(model: str, params: _ParamsArg = None, stride: int = 1) -> LimitCycleRecord:
    """One recorded step of the flat-ground limit cycle with the impact energies."""

def liftoff_fall_mfpt(
    model: str,
    sigma: float,
    method: str = "direct",
    seed: int = 0,
    episodes: int = 1000,
    max_steps: int = 1000000,
    excursions: int = 10000,
    params: _ParamsArg = None,
) -> MfptResult:
    """MFPT with lift-off counted as a fall (``"direct"`` or ``"is"``)."""

def flight_phase_mfpt(
    model: str,
    sigma: float,
    method: str = "direct",
    seed: int = 0,
    episodes: int = 1000,
    max_steps: int = 1000000,
    excursions: int = 10000,
    params: _ParamsArg = None,
) -> MfptResult:
    """MFPT with the flight phase: the toe leaves the ground at lift-off, floating-base dynamics
    until a toe touches down (``"direct"`` or ``"is"``; ``"direct"`` puts the flight statistics
    in ``diagnostics``, ``flight_*``)."""
