"""The device-resident API of the Warp and Taichi backends (the kernels.layout contract).

A batch uploaded once and evaluated on the device gives the same numbers as ``evaluate`` on host
arrays, also when one launch mixes scenarios and UAVs; the device DTS launch equals
``dts_closed_form``; bad batch arguments raise one-line errors.
"""

from __future__ import annotations

import functools

import numpy as np
import pytest

from skycache.errors import ShapeError
from skycache.kernels import CONSTRAINTS, get_backend
from skycache.kernels.params import pack_params
from skycache.kernels.samples import random_population
from skycache.scenario import Scenario

pytestmark = pytest.mark.backends("warp", "taichi")


@functools.cache
def backend(name: str, device: str):
    """One backend object per (name, device) for the session."""
    return get_backend(name, device)


def test_batch_fields_have_the_documented_layout(backend_name, device):
    be = backend(backend_name, device)
    sc = Scenario.preset("reference")
    batch = be.new_batch(pack_params([(sc, 0), (sc, 1)]), np.array([0, 1, 1], dtype=np.int32), sc.N)
    R, N = 3, sc.N
    expected = {
        "x": (N + 1, R),
        "y": (N + 1, R),
        "z": (N + 1, R),
        "tau": (N, R),
        "Pu": (N, R),
        "Ps": (N, R),
        "params": (2, len(pack_params([(sc, 0)])[0])),
        "row_param": (R,),
        "fitness": (R,),
        "throughput": (R,),
        "uplink": (R,),
        "margins": (len(CONSTRAINTS), R),
        "first_violation": (R,),
    }
    for name, shape in expected.items():
        assert tuple(getattr(batch, name).shape) == shape, name
    assert be.to_numpy(batch, "row_param").tolist() == [0, 1, 1]
    assert be.to_numpy(batch, "first_violation").dtype == np.int32
    assert be.to_numpy(batch, "x").dtype == np.float32
    assert be.jit_seconds is not None and be.jit_seconds >= 0.0


def test_mixed_scenario_launch_equals_per_scenario_evaluate(backend_name, device):
    """One launch over rows of two scenarios (a P_WPT / c_r sweep) == evaluate of each scenario alone."""
    be = backend(backend_name, device)
    sc_a = Scenario.preset("reference")
    sc_b = sc_a.replace(P_WPT=2e4, c_r=0.9)
    P = 6
    qa, ta, ua, sa, _ = random_population(sc_a, P, np.random.default_rng(1))
    qb, tb, ub, sb, _ = random_population(sc_b, P, np.random.default_rng(2))
    M, N = sc_a.M, sc_a.N
    params = pack_params([(sc_a, 0), (sc_a, 1), (sc_b, 0), (sc_b, 1)])
    row_param = np.concatenate([np.tile([0, 1], P), np.tile([2, 3], P)]).astype(np.int32)
    batch = be.new_batch(params, row_param, N)
    be.load(
        batch,
        np.concatenate([qa.reshape(-1, N + 1, 3), qb.reshape(-1, N + 1, 3)]),
        *(np.concatenate([a.reshape(-1, N), b.reshape(-1, N)]) for a, b in ((ta, tb), (ua, ub), (sa, sb))),
    )
    be.run_fitness(batch)
    be.synchronize()
    ev_a = be.evaluate(sc_a, qa, ta, ua, sa)
    ev_b = be.evaluate(sc_b, qb, tb, ub, sb)
    R_half = P * M
    for field, attr in (
        ("fitness", "fitness"),
        ("throughput", "throughput"),
        ("uplink", "uplink"),
        ("first_violation", "first_violation_29d"),
    ):
        got = be.to_numpy(batch, field)
        np.testing.assert_array_equal(got[:R_half], getattr(ev_a, attr).reshape(-1), err_msg=field)
        np.testing.assert_array_equal(got[R_half:], getattr(ev_b, attr).reshape(-1), err_msg=field)
    margins = be.to_numpy(batch, "margins")
    for i, k in enumerate(CONSTRAINTS):
        np.testing.assert_array_equal(margins[i, :R_half], ev_a.margins[k].reshape(-1), err_msg=k)
        np.testing.assert_array_equal(margins[i, R_half:], ev_b.margins[k].reshape(-1), err_msg=k)
    assert not np.array_equal(ev_a.fitness, ev_b.fitness)


def test_repeated_launches_and_reload(backend_name, device):
    """run_fitness is repeatable, and load() replaces the population in the same buffers."""
    be = backend(backend_name, device)
    sc = Scenario.preset("reference", M=1)
    q1, t1, u1, s1, _ = random_population(sc, 8, np.random.default_rng(3))
    q2, t2, u2, s2, _ = random_population(sc, 8, np.random.default_rng(4))
    batch = be.new_batch(pack_params([(sc, 0)]), np.zeros(8, dtype=np.int32), sc.N)
    be.load(batch, q1[:, 0], t1[:, 0], u1[:, 0], s1[:, 0])
    be.run_fitness(batch)
    first = be.to_numpy(batch, "throughput")
    be.run_fitness(batch)
    np.testing.assert_array_equal(be.to_numpy(batch, "throughput"), first)
    be.load(batch, q2[:, 0], t2[:, 0], u2[:, 0], s2[:, 0])
    be.run_fitness(batch)
    np.testing.assert_array_equal(
        be.to_numpy(batch, "throughput"), be.evaluate(sc, q2, t2, u2, s2).throughput[:, 0]
    )


def test_device_dts_equals_host_dts(backend_name, device):
    be = backend(backend_name, device)
    sc = Scenario.preset("paper")
    q, tau, Pu, Ps, _ = random_population(sc, 5, np.random.default_rng(5))
    batch = be.new_batch(pack_params([(sc, 0), (sc, 1)]), np.tile([0, 1], 5).astype(np.int32), sc.N)
    be.load(
        batch, q.reshape(-1, sc.N + 1, 3), tau.reshape(-1, sc.N), Pu.reshape(-1, sc.N), Ps.reshape(-1, sc.N)
    )
    be.run_dts(batch, (0.2, 0.8))
    host = be.dts_closed_form(sc, q, Pu, Ps, (0.2, 0.8))
    np.testing.assert_array_equal(be.to_numpy(batch, "tau").T.reshape(5, 2, sc.N), host)


def test_bad_batch_arguments_raise_shape_errors(backend_name, device):
    be = backend(backend_name, device)
    sc = Scenario.preset("reference")
    params = pack_params([(sc, 0)])
    with pytest.raises(ShapeError, match="row_param entries must lie in"):
        be.new_batch(params, np.array([0, 1]), sc.N)
    with pytest.raises(ShapeError, match="params has shape"):
        be.new_batch(params[:, :5], np.array([0]), sc.N)
    batch = be.new_batch(params, np.array([0, 0]), sc.N)
    with pytest.raises(ShapeError, match=r"q has shape \(2, 40, 3\); expected \(2, 41, 3\)"):
        be.load(batch, np.zeros((2, sc.N, 3)), *(np.zeros((2, sc.N)),) * 3)
    with pytest.raises(ShapeError, match="NaN"):
        be.load(batch, np.zeros((2, sc.N + 1, 3)), np.full((2, sc.N), np.nan), *(np.zeros((2, sc.N)),) * 2)
    with pytest.raises(ShapeError, match="per_slot=True"):
        be.run_slots(batch)
    with pytest.raises(ShapeError, match="no field 'Rd'"):
        be.to_numpy(batch, "Rd")
