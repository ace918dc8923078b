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
    assert p.integrator == {"kind": "rk4"}
    assert p.toe_unilateral and p.toe_off_impulse


def test_round_trips():
    p = hg.WalkerParams(k_hip_p=12.5, integrator="dormand_prince", toe_off_impulse=False)
    assert hg.WalkerParams.from_dict(p.to_dict()) == p
    assert hg.WalkerParams.from_json(p.to_json()) == p
    assert pickle.loads(pickle.dumps(p)) == p
    assert copy.deepcopy(p) == p
    assert p != hg.WalkerParams()
    assert p.integrator["kind"] == "dormand_prince"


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
