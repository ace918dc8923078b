import copy
import pickle

import pytest

import headstab_gym as hg


def test_defaults_mirror_every_rust_field():
    p = hg.WalkerParams()
    assert set(p.to_dict()) == set(hg.WalkerParams.field_names())
    assert hg.WalkerParams.numeric_fields() == hg.NUMERIC_FIELDS
    assert p.total_mass() == pytest.approx(80.0)
    assert p.k_n_p == 50.0 and p.k_h_p == 150.0 and p.dt == 1e-3
    assert p.integrator == {"kind": "auto"}
    assert p.toe_unilateral and p.toe_off_impulse


def test_round_trips():
    p = hg.WalkerParams(k_hip_p=12.5, integrator="dormand_prince", toe_off_impulse=False)
    assert hg.WalkerParams.from_dict(p.to_dict()) == p
    assert hg.WalkerParams.from_json(p.to_json()) == p
    assert pickle.loads(pickle.dumps(p)) == p
    assert copy.deepcopy(p) == p
    assert p != hg.WalkerParams()
    assert p.integrator["kind"] == "dormand_prince"


def test_rosenbrock_w_and_auto_are_selectable():
    p = hg.WalkerParams(integrator="rosenbrock_w")
    assert p.integrator == {"kind": "rosenbrock_w", "h": 5e-3, "h_first": 3.125e-4}
    assert hg.WalkerParams.from_json(p.to_json()) == p
    q = hg.WalkerParams(integrator={"kind": "rosenbrock_w", "h": 4e-3, "h_first": 5e-4})
    assert q.integrator["h"] == 4e-3
    assert hg.WalkerParams(integrator="auto").integrator == {"kind": "auto"}
    assert hg.WalkerParams(integrator="rk4").integrator == {"kind": "rk4"}
    with pytest.raises(hg.InvalidParameterError, match="integrator.h_first"):
        hg.WalkerParams(integrator={"kind": "rosenbrock_w", "h": 5e-3, "h_first": 0.0})


@pytest.mark.parametrize(
    "field,value",
    [
        ("m_t", 0.0),
        ("l_h", -1.0),
        ("k_t_d", -0.1),
        ("dt", float("nan")),
        ("dt", 1e-16),  # time would no longer advance
        ("dt", 0.5),
        ("theta_c", 2.0),
    ],
)
def test_invalid_values_name_the_field(field, value):
    with pytest.raises(hg.InvalidParameterError) as ei:
        hg.WalkerParams(**{field: value})
    assert ei.value.field == field
    assert isinstance(ei.value, ValueError) and isinstance(ei.value, hg.HeadstabError)
    p = hg.WalkerParams()
    with pytest.raises(hg.InvalidParameterError):
        setattr(p, field, value)
    assert p == hg.WalkerParams(), "a rejected assignment leaves the object unchanged"


def test_unknown_and_mistyped_fields():
    with pytest.raises(hg.InvalidParameterError) as ei:
        hg.WalkerParams(k_hip_q=1.0)
    assert ei.value.field == "k_hip_q"
    with pytest.raises(hg.InvalidParameterError) as ei:
        hg.WalkerParams.from_dict({"m_h": "heavy"})
    assert ei.value.field == "m_h"
    with pytest.raises(hg.InvalidParameterError) as ei:
        hg.WalkerParams(integrator={"kind": "dormand_prince", "rtol": -1, "atol": 1, "h_max": 1})
    assert ei.value.field == "integrator.rtol"
    with pytest.raises(ValueError):
        hg.WalkerParams.from_json("{not json")


def test_replace_validates_together():
    p = hg.WalkerParams().replace(l_p0=0.9, l_l=0.35)
    assert (p.l_p0, p.l_l) == (0.9, 0.35)


def _gen_stub():
    import importlib.util
    from pathlib import Path

    path = Path(__file__).resolve().parents[1] / "scripts" / "gen_stub.py"
    spec = importlib.util.spec_from_file_location("gen_stub", path)
    assert spec is not None and spec.loader is not None
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


def test_the_table_is_every_field_with_unit_default_and_doc():
    table = hg.WalkerParams.field_table()
    names = [row[0] for row in table]
    assert sorted(names) == sorted(hg.WalkerParams.field_names())
    assert [n for n, _, d, _, _ in table if type(d) is float] == hg.NUMERIC_FIELDS
    assert names == list(__import__("json").loads(hg.WalkerParams().to_json()))  # decl. order
    p = hg.WalkerParams()
    for name, unit, default, bounds, doc in table:
        assert unit and doc and "\n" not in doc, name
        assert getattr(p, name) == default, name
        assert (bounds is None) == (name not in hg.NUMERIC_FIELDS), name
        # help(WalkerParams) shows each property's doc and unit
        prop_doc = getattr(hg.WalkerParams, name).__doc__
        assert doc in prop_doc and f"[{unit}]" in prop_doc, (name, prop_doc)


def test_the_committed_stub_is_generated_from_the_table():
    gen = _gen_stub()
    stub = gen.STUB.read_text()
    table = hg.WalkerParams.field_table()
    assert gen.render(stub, table) == stub, "run: python scripts/gen_stub.py"
    section = stub[stub.index(gen.BEGIN) : stub.index(gen.END)]
    flat = " ".join(line.strip().strip('"') for line in section.splitlines())
    for name, unit, _, bounds, doc in table:
        assert f"{name}: " in section or f"def {name}(" in section, name
        assert doc in flat, name
        assert unit == "-" or f"Unit: {unit}." in flat, name
        assert bounds is None or f"Bounds: {bounds}." in flat, name


def _interval(bounds: str, p: hg.WalkerParams) -> tuple[float, float, bool, bool]:
    import math

    def num(s: str) -> float:
        s = s.strip()
        if s == "pi/2":
            return math.pi / 2
        if s in hg.NUMERIC_FIELDS:
            return getattr(p, s)
        return float(s)

    lo, hi = bounds[1:-1].split(",")
    return num(lo), num(hi), bounds[0] == "[", bounds[-1] == "]"


@pytest.mark.parametrize("name", hg.NUMERIC_FIELDS)
def test_the_table_bounds_are_the_validation(name):
    """Each numeric field's advertised bounds are exactly what assignment accepts."""
    import math

    row = next(r for r in hg.WalkerParams.field_table() if r[0] == name)
    lo, hi, lo_in, hi_in = _interval(row[3], hg.WalkerParams())

    def accepted(v: float) -> bool:
        p = hg.WalkerParams()
        for other, *_, bounds, _doc in hg.WalkerParams.field_table():
            if bounds == f"(0, {name})":
                setattr(p, other, 1e-300)  # keep a bound between fields met
        try:
            setattr(p, name, v)
        except hg.InvalidParameterError as e:
            assert e.field == name
            return False
        return True

    def eps(x: float) -> float:
        return 1e-9 * max(abs(x), 1e-9)

    for edge, inside, sign in ((lo, lo_in, -1), (hi, hi_in, 1)):
        if math.isinf(edge):
            assert not accepted(edge)  # every number is finite
            continue
        assert accepted(edge) == inside, (name, edge)
        assert not accepted(edge + sign * eps(edge)), (name, edge)
        assert accepted(edge - sign * eps(edge)), (name, edge)
    assert not accepted(float("nan"))
