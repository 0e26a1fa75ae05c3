"""Theorem 1 checked: the closed-form DTS against the exact LP P1^tau at the initial point."""

from __future__ import annotations

import numpy as np
import pytest

from skycache import Scenario, Solution, bcd
from skycache.bcd.dts import compare_dts, dts_lp
from skycache.errors import SolverFailedError
from skycache.kernels.numpy_backend import dts_closed_form as reference_formula
from skycache.kernels.numpy_backend import evaluate


def test_closed_form_is_the_reference_formula():
    assert bcd.dts_closed_form is reference_formula


def test_reference_closed_form_is_feasible_but_not_optimal():
    sc = Scenario.preset("reference")
    x0 = Solution.initial(sc)
    cmp = compare_dts(sc, x0)
    assert cmp["lp_status"] == "optimal"
    for name in ("energy", "29b", "bounds"):
        assert cmp["constraints_closed_form"][name].all() and cmp["constraints_lp"][name].all()
    # the LP is optimal, so never worse; here it is strictly better for both UAVs (about 7 %)
    assert np.all(cmp["F_lp"] > cmp["F_closed_form"] * 1.01)
    assert np.all(cmp["relative_gap"] < 0.2)
    # why: the closed form balances energy slot by slot (29d tight in each slot); the LP uses the
    # cumulative (29d): it harvests (most of) one slot near the BS and spends the bank on tau = 1 later
    tau = cmp["tau_lp"]
    assert np.all(tau.min(axis=1) < 0.2) and np.all((tau > 1 - 1e-6).sum(axis=1) >= sc.N // 2)


def test_lp_solvers_agree():
    sc = Scenario.preset("reference")
    x0 = Solution.initial(sc)
    F = [
        evaluate(sc, x0.q, dts_lp(sc, x0.q, x0.Pu, x0.Ps, solver=s), x0.Pu, x0.Ps).throughput
        for s in ("HIGHS", "CLARABEL")
    ]
    np.testing.assert_allclose(F[0], F[1], rtol=1e-5)


def test_paper_preset_initial_point_admits_no_tau():
    """In `paper`, flight energy in slot 1 exceeds any harvest: the LP is infeasible, the closed form breaks (29d)."""
    sc = Scenario.preset("paper")
    x0 = Solution.initial(sc)
    cmp = compare_dts(sc, x0)
    assert cmp["tau_lp"] is None and "infeasible" in cmp["lp_status"]
    assert not cmp["constraints_closed_form"]["energy"].any()
    assert np.allclose(cmp["tau_closed_form"], 0.1)  # X1 < E_fly in every slot -> safeguard low value
    with pytest.raises(SolverFailedError):
        dts_lp(sc, x0.q, x0.Pu, x0.Ps)
