"""Scenario presets, derived constants (MODEL.md section 3), validation and TOML round trip."""

import math

import pytest

from skycache import Scenario
from skycache.errors import ParameterTypeError, ScenarioError
from skycache.scenario import extended_endpoints


def test_reference_derived_constants_match_model_md():
    sc = Scenario.preset("reference")
    # MODEL.md section 3: P0 = 0.037632 W, P1 = 0.2777919 W, v0 = 0.5050763 m/s,
    # k1 = 0.046875, k2 = 1.96, k3 = 0.00924875
    assert sc.P0 == pytest.approx(0.037632, abs=1e-6)
    assert sc.P1 == pytest.approx(0.2777919, abs=1e-6)
    assert sc.v0 == pytest.approx(0.5050763, abs=1e-6)
    assert sc.k1 == pytest.approx(0.046875, abs=1e-6)
    assert sc.k2 == pytest.approx(1.96, abs=1e-6)
    assert sc.k3 == pytest.approx(0.00924875, abs=1e-6)
    # theta = exp(-0.5772156649) * 1e-3 / 1e-9 = 0.5614594836 * 1e6
    assert sc.theta == pytest.approx(561459.4835668851, rel=1e-12)
    assert sc.N == 40
    assert sc.cache_gain == 2.0  # 1 + ceil(0.45)


def test_paper_preset_differs_where_model_md_says():
    ref, pap = Scenario.preset("reference"), Scenario.preset("paper")
    assert (pap.alpha, pap.S, pap.delta, pap.flight_energy_scale, pap.cache_gain) == (
        2.3,
        50e6,
        0.1,
        1.0,
        1.0,
    )
    # P0 scales with delta: 0.1 / 0.012 * 0.037632 = 0.3136 W
    assert pap.P0 == pytest.approx(0.3136, rel=1e-12)
    same = [
        k
        for k in ref.to_dict()
        if k not in ("alpha", "S", "delta", "flight_energy_scale", "cache_gain_offset")
    ]
    assert all(ref.to_dict()[k] == pap.to_dict()[k] for k in same)


def test_overrides_and_replace():
    sc = Scenario.preset("reference", T=30.0)
    assert sc.N == 60
    assert sc.replace(dt=0.25).N == 120
    assert sc.replace(c_r=0.0).cache_gain == 1.0
    assert Scenario.preset("paper", c_r=0.0).cache_gain == 0.0


def test_extended_endpoints_extend_the_paper_pair():
    qI, qF = extended_endpoints(5)
    assert qI[:2] == [[0.0, 10.0, 10.0], [0.0, 10.0, 5.0]]
    assert qI[4] == [0.0, 6.0, 10.0] and qF[3] == [20.0, 8.0, 5.0]
    sc = Scenario.preset("reference", M=10)
    assert sc.M == 10 and sc.qI[9] == (0.0, 2.0, 5.0)
    with pytest.raises(ScenarioError, match="M <= 12"):
        Scenario.preset("reference", M=13)


def test_toml_round_trip(tmp_path):
    sc = Scenario.preset("paper", T=25.0, M=3, c_r=0.7)
    back = Scenario.from_toml(sc.to_toml(tmp_path / "s.toml"))
    assert back == sc


@pytest.mark.parametrize(
    ("overrides", "match"),
    [
        ({"T": -1.0}, "'T' must be > 0"),
        ({"T": 0.0}, "'T' must be > 0"),
        ({"dt": 0.0}, "'dt' must be > 0"),
        ({"dt": 0.3}, "T/dt must be a positive integer"),
        ({"Vmax": 0.0}, "'Vmax' must be > 0"),
        ({"alpha": -2.0}, "'alpha' must be > 0"),
        ({"c_r": 1.5}, r"'c_r' must lie in \[0, 1\]"),
        ({"mu": -0.1}, r"'mu' must lie in \[0, 1\]"),
        ({"eta": 2.0}, r"'eta' must lie in \[0, 1\]"),
        ({"P_WPT": -1.0}, "'P_WPT' must be >= 0"),
        ({"Pu_max": -1e-3}, "'Pu_max' must be >= 0"),
        ({"P_max": -1.0}, "'P_max' must be >= 0"),
        ({"B": -1.0}, "'B' must be > 0"),
        ({"S": -5.0}, "'S' must be >= 0"),
        ({"sigma2": -1e-9}, "'sigma2' must be > 0"),
        ({"w0": 0.0}, "'w0' must be > 0"),
        ({"T": math.nan}, "'T' must be finite"),
        ({"P_WPT": math.inf}, "'P_WPT' must be finite"),
        ({"Ws": [0.0, math.nan, 0.0]}, "'Ws' must be finite"),
        ({"qI": [[0.0, 10.0, 10.0]]}, "'qI' has 1 points; expected M = 2"),
        ({"qF": [[20.0, 10.0, 10.0]] * 3}, "'qF' has 3 points; expected M = 2"),
        ({"qI": [[0.0, 10.0, 10.0], [0.0, 10.0, 1.0]]}, r"qI\[1\] .* outside the flight box"),
        ({"qF": [[25.0, 10.0, 10.0], [20.0, 10.0, 5.0]]}, r"qF\[0\] .* outside the flight box"),
        ({"T": 1.0, "Vmax": 5.0}, "farther than Vmax\\*T = 5.000 m"),
        ({"box_lo": [0.0, 0.0, 12.0]}, "box_lo .* must be below box_hi"),
        ({"M": 0}, "'M' must be an integer >= 1"),
        ({"M": 2.5}, "'M' must be an integer >= 1"),
        ({"foo": 1.0}, "unknown parameter 'foo'"),
    ],
)
def test_bad_values_name_the_parameter(overrides, match):
    with pytest.raises(ValueError, match=match):
        Scenario.preset("reference", **overrides)


def test_non_numeric_is_a_type_error():
    with pytest.raises(ParameterTypeError, match="'T' must be a number"):
        Scenario.preset("reference", T="twenty")
    with pytest.raises(TypeError, match="'Ws' must hold numbers"):
        Scenario.preset("reference", Ws=["a", 0, 0])


def test_unknown_preset():
    with pytest.raises(ScenarioError, match="unknown preset 'foo'; available presets: reference, paper"):
        Scenario.preset("foo")


def test_bad_toml_files(tmp_path):
    with pytest.raises(ScenarioError, match="does not exist"):
        Scenario.from_toml(tmp_path / "missing.toml")
    bad = tmp_path / "bad.toml"
    bad.write_text(Scenario.preset().to_toml_string() + "bogus = 3\n")
    with pytest.raises(ScenarioError, match="unknown parameter 'bogus'"):
        Scenario.from_toml(bad)
    bad.write_text("T = = 3\n")
    with pytest.raises(ScenarioError, match="not valid TOML"):
        Scenario.from_toml(bad)


def test_changing_M_keeps_custom_end_points_and_adds_extended_ones():
    sc = Scenario.preset("reference").replace(qI=[[0.0, 3.0, 4.0], [0.0, 7.0, 6.0]])
    grown = sc.replace(M=3)
    assert grown.qI[:2] == sc.qI and grown.qF[:2] == sc.qF
    assert list(grown.qI[2]) == [0.0, 8.0, 10.0] and list(grown.qF[2]) == [20.0, 8.0, 10.0]
    shrunk = grown.replace(M=1)
    assert shrunk.qI == sc.qI[:1] and shrunk.qF == sc.qF[:1]
    assert Scenario.preset("reference").replace(M=4) == Scenario.preset("reference", M=4)
