"""Generated inputs: env configurations, walker parameters, actions and policy files.

Every generated case must either work or raise a clear error of the documented class naming
the argument: never a Rust panic crossing into Python (``HeadstabError`` "internal error"), never
a hang, never a silent acceptance of an invalid value. The case counts add up to more than
10,000 per run (``FUZZ_EXAMPLES`` scales them).
"""

from __future__ import annotations

import json
import math
import os

import numpy as np
import pytest

hypothesis = pytest.importorskip("hypothesis")
from hypothesis import HealthCheck, given, settings  # noqa: E402
from hypothesis import strategies as st  # noqa: E402

import headstab_gym as hg  # noqa: E402
from headstab_gym import HeadstabError, InvalidArgumentError, InvalidParameterError  # noqa: E402
from headstab_gym._core import BatchEnv, NativePolicy, control_spec_json  # noqa: E402

N = int(os.environ.get("FUZZ_EXAMPLES", "1"))


def fast(n: int) -> settings:
    return settings(
        max_examples=n * N,
        deadline=None,
        derandomize=True,
        suppress_health_check=[HealthCheck.too_slow],
        database=None,
    )


# values that break naive coercions
weird = st.one_of(
    st.none(),
    st.booleans(),
    st.integers(min_value=-(2**70), max_value=2**70),
    st.floats(allow_nan=True, allow_infinity=True),
    st.text(max_size=5),
    st.lists(st.floats(allow_nan=True, allow_infinity=True), max_size=3),
    st.just(np.float32(0.02)),
    st.just(np.int64(3)),
    st.just((1.0,)),
    st.just({"neck": [0.0] * 6}),
)

KEYS = list(hg.ENV_DEFAULTS) + ["sigma", "torque_limit", "observe_next"]


def _not_a_panic(e: BaseException) -> None:
    assert "internal error" not in str(e), f"a Rust panic crossed into Python: {e}"


def _is_valid(key: str, value: object) -> bool | None:
    """Independent statement of the documented bounds (None: not decided here)."""
    real = isinstance(value, (int, float, np.floating, np.integer)) and not isinstance(value, bool)
    if key == "terrain_sigma":
        return real and math.isfinite(float(value)) and 0 <= float(value) <= 0.5
    if key == "control_dt":
        return real and math.isfinite(float(value)) and 1e-5 <= float(value) <= 3.0
    if key in ("observe_next_slope", "observe_previous_action", "gain_scales"):
        return isinstance(value, (bool, np.bool_))
    if key in ("ctrl_cost_weight", "fall_penalty"):
        return real and math.isfinite(float(value)) and float(value) >= 0
    if key == "reset_noise_scale":
        return real and math.isfinite(float(value)) and 0 <= float(value) <= 0.2
    if key == "step_reward":
        return real and math.isfinite(float(value))
    if key in ("max_walking_steps", "max_episode_steps"):
        if value is None:
            return True
        return (
            isinstance(value, (int, np.integer))
            and not isinstance(value, bool)
            and (1 <= int(value) < 2**64)
        )
    if key not in hg.ENV_DEFAULTS:
        return False
    return None


@fast(3000)
@given(key=st.sampled_from(KEYS), value=weird)
def test_env_arguments(key, value):
    try:
        env = BatchEnv(1, **{key: value})
    except (InvalidArgumentError, InvalidParameterError) as e:
        _not_a_panic(e)
        name = e.name if isinstance(e, InvalidArgumentError) else e.field
        if key != "params":  # a params dict's error names the field inside it
            assert name.split(".")[0] in (key, "neck_law"), (key, name, e)
        assert _is_valid(key, value) is not True, f"{key}={value!r} is valid but was refused: {e}"
        return
    assert _is_valid(key, value) is not False, f"{key}={value!r} was silently accepted"
    cfg = env.config()
    if key in ("terrain_sigma", "control_dt", "fall_penalty", "ctrl_cost_weight"):
        assert cfg[key] == pytest.approx(float(value))


@fast(3000)
@given(
    name=st.sampled_from(list(hg.NUMERIC_FIELDS)),
    value=st.floats(allow_nan=True, allow_infinity=True, width=64),
)
def test_walker_params(name, value):
    p = hg.WalkerParams()
    before = p.to_dict()
    try:
        setattr(p, name, value)
    except InvalidParameterError as e:
        _not_a_panic(e)
        assert e.field == name
        assert p.to_dict() == before  # unchanged on refusal
        return
    assert math.isfinite(value), f"{name}={value} accepted"
    assert getattr(p, name) == value


@fast(2000)
@given(
    shape=st.sampled_from([(2,), (1, 2), (2, 1), (3,), (1, 3), (0,), (2, 2)]),
    fill=st.floats(allow_nan=True, allow_infinity=True, width=32),
)
def test_actions(shape, fill):
    env = _ENV
    a = np.full(shape, fill, dtype=np.float32)
    try:
        env.step(a)
    except InvalidArgumentError as e:
        _not_a_panic(e)
        assert e.name == "action"
        assert shape not in ((2,), (1, 2)) or not math.isfinite(fill)
        return
    assert shape in ((2,), (1, 2)) and math.isfinite(fill)


_ENV = BatchEnv(1, autoreset="next_step")

_BASE_POLICY = json.loads(
    json.dumps(
        {
            "format": "headstab-policy-v2",
            "control": json.loads(control_spec_json()),
            "params": None,
            "mlp": {
                "layers": [
                    {"weight": [[0.01] * 14] * 3, "bias": [0.0] * 3},
                    {"weight": [[0.1] * 3] * 2, "bias": [0.0, 0.0]},
                ],
                "activation": "tanh",
                "output_activation": "identity",
                "obs_norm": {"mean": [0.0] * 14, "var": [1.0] * 14, "clip": 10.0, "epsilon": 1e-8},
            },
        }
    )
)
PATHS = [
    ("format",),
    ("control", "mode"),
    ("control", "control_dt"),
    ("control", "act_at"),
    ("control", "torque_limits"),
    ("control", "setpoint_range"),
    ("control", "gain_scales"),
    ("control", "neck_law"),
    ("mlp", "activation"),
    ("mlp", "layers", 0, "bias"),
    ("mlp", "layers", 1, "weight", 0, 1),
    ("mlp", "obs_norm", "var", 3),
    ("mlp", "obs_norm", "epsilon"),
    ("mlp", "obs_norm", "clip"),
    ("mlp", "obs_norm"),
    ("params",),
    ("extra",),
]


@fast(2500)
@given(path=st.sampled_from(PATHS), value=weird)
def test_policy_files(path, value):
    doc = json.loads(json.dumps(_BASE_POLICY))
    node = doc
    for k in path[:-1]:
        node = node[k]
    node[path[-1]] = value
    try:
        text = json.dumps(doc)  # NaN/inf become the non-JSON tokens NaN/Infinity
    except (TypeError, ValueError):
        return
    try:
        pol = NativePolicy(text)
    except HeadstabError as e:
        _not_a_panic(e)
        assert str(e)
        return
    # accepted: it must act finitely on a finite observation
    out = pol.act(np.zeros((1, pol.obs_dim), dtype=np.float32))
    assert np.all(np.isfinite(out)), (path, value)
