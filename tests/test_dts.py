"""Theorem 1 closed-form DTS with the authors' safeguard (MODEL.md section 7)."""

import numpy as np
import pytest

from skycache import Scenario, Solution
from skycache.bcd import dts_closed_form
from skycache.kernels.numpy_backend import evaluate, safeguard
from tests.test_numpy_backend import one_slot


def test_energy_branch_by_hand():
    sc, q, _, Pu, Ps = one_slot("reference")
    # Rd = 3.83e6 < Ru = 6.17e6 -> tau = (X1 - s E_fly) / (X1 + dt (Pb + Pu)),
    # X1 = mu dt w0 P_WPT / dsu^a = 0.84*0.5*1e-3*1e4/158.4893192 = 0.0265002085 J, s E_fly = 1.0611249e-3 J
    # tau = (0.0265002085 - 0.0010611249) / (0.0265002085 + 0.5*(1e-6 + 0.004)) = 0.8925772359
    assert dts_closed_form(sc, q, Pu, Ps)[0, 0] == pytest.approx(0.8925772358690017, rel=1e-12)


def hover(preset: str, point: list[float], **overrides) -> tuple[Scenario, Solution]:
    """One UAV hovering at ``point`` for T = 20 s with Pu = 5 mW, Ps = 16 dBm."""
    sc = Scenario.preset(preset, M=1, qI=[point], qF=[point], **overrides)
    s = Solution.initial(sc)
    return sc, Solution(np.tile(np.asarray(point, float), (1, sc.N + 1, 1)), s.tau, s.Pu, s.Ps)


def test_rate_branch_near_the_sink():
    # at (15, 0, 3): ddu = 3 m, dsu = sqrt(109) m -> Rd > Ru, tau = c_r S / (N dt (Rd - Ru))
    sc, s = hover("reference", [15.0, 0.0, 3.0])
    ev = evaluate(sc, s.q, s.tau, s.Pu, s.Ps)
    gap = ev.Rd - ev.Ru
    assert np.all(gap > 1e6)
    tau = dts_closed_form(sc, s.q, s.Pu, s.Ps)
    np.testing.assert_allclose(tau, 0.45 * 70e6 / (40 * 0.5 * gap), rtol=1e-12)
    assert np.all((tau > 0.1) & (tau < 0.9))
    # a demand so large that the rule asks for tau >= 1: the safeguard returns bounds[1]
    big = sc.replace(S=1e9)
    np.testing.assert_array_equal(dts_closed_form(big, s.q, s.Pu, s.Ps, bounds=(0.2, 0.8)), 0.8)


def test_energy_branch_below_zero_uses_the_lower_bound():
    # paper preset: flight energy in J ((P0 + P1) dt = 0.296 J per hover slot) exceeds X1 far from the BS -> tau <= 0
    sc, s = hover("paper", [0.0, 10.0, 10.0])
    ev = evaluate(sc, s.q, s.tau, s.Pu, s.Ps)
    assert np.all(ev.Rd < ev.Ru)
    np.testing.assert_array_equal(dts_closed_form(sc, s.q, s.Pu, s.Ps, bounds=(0.1, 0.9)), 0.1)


def test_safeguard_replaces_only_values_outside_the_open_interval():
    raw = np.array([-0.2, 0.0, 0.05, 0.5, 0.95, 1.0, 3.0])
    np.testing.assert_array_equal(safeguard(raw, (0.1, 0.9)), [0.1, 0.1, 0.05, 0.5, 0.95, 0.9, 0.9])
    np.testing.assert_array_equal(safeguard(raw, (0.0, 1.0)), [0.0, 0.0, 0.05, 0.5, 0.95, 1.0, 1.0])


def test_batch_axes():
    sc = Scenario.preset("paper", T=5.0)
    s = Solution.initial(sc)
    one = dts_closed_form(sc, s.q, s.Pu, s.Ps)
    many = dts_closed_form(sc, np.stack([s.q] * 3), np.stack([s.Pu] * 3), np.stack([s.Ps] * 3))
    assert many.shape == (3, 2, sc.N)
    np.testing.assert_array_equal(many[1], one)
