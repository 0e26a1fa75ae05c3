"""Warp and Taichi (float32) against the numpy float64 reference.

Throughput and fitness agree to rel 1e-4; a feasibility flag may differ only where the numpy
margin lies inside the float32 tolerance band; the closed-form DTS agrees to 1e-4.
Run one backend with ``pytest --backend warp``; the default runs both.
"""

from __future__ import annotations

import functools

import numpy as np
import pytest

import skycache.kernels.numpy_backend as nb
from skycache.evaluation import GA_HARD, TOL
from skycache.kernels import CONSTRAINTS, get_backend
from skycache.kernels.samples import random_population
from skycache.scenario import Scenario
from skycache.solution import Solution

pytestmark = pytest.mark.backends("warp", "taichi")

BAND = 2 * TOL["float32"]
"""Half-width of the tolerance band around a margin of 0 where float32 and float64 may disagree."""
RTOL = 1e-4
CASES = [(preset, M, T) for preset in ("reference", "paper") for M in (1, 2, 5) for T in (20.0, 60.0)]
"""(preset, M, T): N = 40 for T = 20 s and N = 120 for T = 60 s at dt = 0.5 s."""


@functools.cache
def backend(name: str, device: str):
    """One backend object per (name, device) for the whole session: kernels compile once."""
    return get_backend(name, device)


def scenario(preset: str, M: int, T: float) -> Scenario:
    # the paper preset is infeasible for (29d) as printed (MODEL.md section 2); E0 = 30 J gives it a feasible mix
    return Scenario.preset(preset, M=M, T=T, **({"E0": 30.0} if preset == "paper" else {}))


def assert_agree(ev, ref) -> None:
    """Every parity rule: values to rel 1e-4, flags except inside the band."""
    np.testing.assert_allclose(ev.throughput, ref.throughput, rtol=RTOL, atol=1.0)
    np.testing.assert_allclose(ev.uplink, ref.uplink, rtol=RTOL, atol=1.0)
    for k in CONSTRAINTS:
        np.testing.assert_allclose(ev.margins[k], ref.margins[k], rtol=RTOL, atol=BAND / 2, err_msg=k)
        differ = ev.constraints[k] != ref.constraints[k]
        outside = differ & (np.abs(ref.margins[k]) > BAND)
        assert not outside.any(), (
            f"{k}: flags differ outside the float32 band at {np.argwhere(outside).tolist()}"
        )
    same = np.logical_and.reduce([ev.constraints[k] == ref.constraints[k] for k in CONSTRAINTS])
    np.testing.assert_allclose(ev.fitness[same], ref.fitness[same], rtol=RTOL, atol=1.0)
    energy_same = ev.constraints["energy"] == ref.constraints["energy"]
    first_ok = (ev.first_violation_29d == ref.first_violation_29d) | ~energy_same
    assert first_ok.all()
    for k in ("D", "Ru", "Rd", "E_fly", "E_tx", "E_h"):
        # per slot, float32 input rounding (e.g. 1 - tau for tau ~ 1) allows an error of 1e-6 of the field's scale
        scale = np.abs(getattr(ref, k)).max()
        np.testing.assert_allclose(getattr(ev, k), getattr(ref, k), rtol=RTOL, atol=1e-6 * scale, err_msg=k)


@pytest.mark.parametrize("preset,M,T", CASES, ids=[f"{p}-M{M}-N{int(T / 0.5)}" for p, M, T in CASES])
def test_random_population_matches_numpy(backend_name, device, preset, M, T):
    sc = scenario(preset, M, T)
    q, tau, Pu, Ps, _ = random_population(sc, 48, np.random.default_rng(M * 1000 + int(T)))
    ref = nb.evaluate(sc, q, tau, Pu, Ps)
    hard = np.logical_and.reduce([ref.constraints[k] for k in GA_HARD])
    assert hard.any() and not hard.all(), "the sample must mix individuals that pass and fail the hard rules"
    ev = backend(backend_name, device).evaluate(sc, q, tau, Pu, Ps)
    assert ev.backend == backend_name and ev.dtype == "float32" and ev.tol == TOL["float32"]
    assert ev.throughput.shape == (48, M)
    assert_agree(ev, ref)


def test_edge_cases_match_numpy(backend_name, device):
    """Steps exactly at Vmax dt, (29d) exactly at the budget, and Rd = Ru in every slot."""
    sc = Scenario.preset("reference", M=1)
    N = sc.N
    qI, qF = sc.qI_array[0], sc.qF_array[0]
    # 1) straight flight qI -> qF with the first two steps exactly Vmax dt = 10 m, then hover at qF
    q_step = np.repeat(qF[None], N + 1, axis=0)
    q_step[0] = qI
    q_step[1] = qI + [sc.step_max, 0, 0]
    assert np.allclose(np.linalg.norm(np.diff(q_step, axis=0), axis=1)[:2], sc.step_max)
    tau = np.full(N, 0.5)
    Pu, Ps = np.full(N, 2e-3), np.full(N, 0.03)
    ref = nb.evaluate(sc, q_step[None], tau[None], Pu[None], Ps[None])
    assert ref.margins["speed"][0] == 0.0 and ref.constraints["speed"][0]
    # 2) same trajectory, E0 set so the cumulative energy (29d) meets the budget exactly in its worst slot
    sc_paper = Scenario.preset("paper", M=1)
    slot = nb.evaluate(sc_paper, q_step[None], tau[None], Pu[None], Ps[None])
    deficit = np.cumsum(sc_paper.flight_energy_scale * slot.E_fly + slot.E_tx) - np.cumsum(slot.E_h)
    sc_budget = sc_paper.replace(E0=float(deficit.max()))
    ref_budget = nb.evaluate(sc_budget, q_step[None], tau[None], Pu[None], Ps[None])
    assert abs(ref_budget.margins["energy"][0]) < 1e-12
    # 3) Ps chosen so that Rd = Ru in every slot: Ps (1 - eta w0 ddu^-a) = g Pu dsu^a ddu^-a
    dsu, ddu = nb.distances(sc, q_step[1:])
    Ps_eq = sc.cache_gain * Pu * dsu**sc.alpha / (ddu**sc.alpha - sc.eta * sc.w0)
    ref_eq = nb.evaluate(sc, q_step[None], tau[None], Pu[None], Ps_eq[None])
    np.testing.assert_allclose(ref_eq.Rd, ref_eq.Ru, rtol=1e-12)

    be = backend(backend_name, device)
    for s, ps, r in ((sc, Ps, ref), (sc_budget, Ps, ref_budget), (sc, Ps_eq, ref_eq)):
        ev = be.evaluate(s, q_step[None], tau[None], Pu[None], ps[None])
        assert_agree(ev, r)
    assert be.evaluate(sc, q_step[None], tau[None], Pu[None], Ps[None]).constraints["speed"][0]
    ev_budget = be.evaluate(sc_budget, q_step[None], tau[None], Pu[None], Ps[None])
    assert ev_budget.constraints["energy"][0] and ev_budget.first_violation_29d[0] == -1


def assert_dts_agree(tau, sc: Scenario, q, Pu, Ps) -> None:
    """``tau`` equals numpy's closed form to 1e-4, except where a float32 rounding may flip a branch:
    ``Rd ~ Ru`` (either rule of Theorem 1) or a raw value ~0 or ~1 (either side of the safeguard)."""
    ref = nb.dts_closed_form(sc, q, Pu, Ps)
    dsu, ddu = nb.distances(sc, q[..., 1:, :])
    Ru, Rd = nb.uplink_rate(sc, Ps, dsu), nb.sink_rate(sc, Ps, Pu, dsu, ddu)
    X1 = sc.mu * sc.dt * sc.w0 * sc.P_WPT / dsu**sc.alpha
    E_fly = sc.flight_energy_scale * nb.flight_energy(sc, nb.step_lengths(q))
    with np.errstate(divide="ignore"):  # rule (a) as float32 would take it where its Rd - Ru rounds positive
        rule_a = sc.c_r * sc.S / (sc.N * sc.dt * np.abs(Rd - Ru))
    rule_b = (X1 - E_fly) / (X1 + sc.dt * (sc.Pb + Pu))
    raw = np.where(Rd > Ru, rule_a, rule_b)
    ok = np.abs(tau - ref) <= 1e-4
    branch = np.abs(Rd - Ru) <= 1e-5 * np.maximum(Rd, Ru)
    either_rule = np.isclose(tau, nb.safeguard(rule_a, (0.1, 0.9)), atol=1e-4) | np.isclose(
        tau, nb.safeguard(rule_b, (0.1, 0.9)), atol=1e-4
    )
    near_bound = (np.abs(raw) < 1e-5) | (np.abs(raw - 1.0) < 1e-5)
    bound_side = near_bound & (
        np.isclose(tau, raw, atol=1e-4) | np.isin(tau.astype(np.float32), np.float32([0.1, 0.9]))
    )
    assert (ok | (branch & either_rule) | bound_side).all()


@pytest.mark.parametrize("preset", ["reference", "paper"])
def test_dts_closed_form_matches_numpy(backend_name, device, preset):
    sc = Scenario.preset(preset, M=2)
    q, _, Pu, Ps, _ = random_population(sc, 32, np.random.default_rng(7))
    tau = backend(backend_name, device).dts_closed_form(sc, q, Pu, Ps)
    assert tau.shape == (32, 2, sc.N)
    assert_dts_agree(tau, sc, q, Pu, Ps)


def test_dts_closed_form_at_rd_equal_ru(backend_name, device):
    sc = Scenario.preset("reference", M=1)
    q = Solution.initial(sc).q[None]
    Pu = np.full((1, 1, sc.N), 3e-3)
    dsu, ddu = nb.distances(sc, q[..., 1:, :])
    Ps = sc.cache_gain * Pu * dsu**sc.alpha / (ddu**sc.alpha - sc.eta * sc.w0)
    tau = backend(backend_name, device).dts_closed_form(sc, q, Pu, Ps)
    assert_dts_agree(tau, sc, q, Pu, Ps)
