"""The Warp GA engine and the Warp fitness kernel are one model (``kernels.device_model`` built for Warp: ``Model``, ``slot``,
``row_add``, ``row_margins``, ``ga_fitness``): an offspring's fitness in the engine, decoded on the device
by its one-lane CPU path, is ``fitness_row``'s of the engine's build of the model (libm-free ``log2`` and
``pow``, ``kernels.warp_backend.VECTOR_NAMESPACE``) on the same float32 decoded rows, bit for bit, and
``fitness_kernel``'s (libm's) to a few float32 ulp."""

import functools

import numpy as np
import pytest

from skycache import Scenario
from skycache.ga import device_data as dd
from skycache.ga.batch import build_batch
from skycache.ga.config import GAConfig
from skycache.kernels import layout

wp = pytest.importorskip("warp")

SC = Scenario.preset("reference", T=5.0, S=10e6)
I = 20


@functools.cache
def vector_fitness_kernel():
    """``fitness_kernel`` of the engine's build of the device model (``ga.warp_engine.dm``)."""
    from skycache.ga import warp_engine as we

    a2, a1, i1 = wp.array2d(dtype=float), wp.array(dtype=float), wp.array(dtype=wp.int32)

    @wp.kernel(enable_backward=False)
    def vector_fitness(
        params: a2,
        row_param: i1,
        x: a2,
        y: a2,
        z: a2,
        tau: a2,
        Pu: a2,
        Ps: a2,
        fitness: a1,
        throughput: a1,
        uplink: a1,
        margins_out: a2,
        first_violation: i1,
    ):
        we.dm.fitness_row(
            params,
            row_param,
            x,
            y,
            z,
            tau,
            Pu,
            Ps,
            fitness,
            throughput,
            uplink,
            margins_out,
            first_violation,
            wp.tid(),
        )

    return vector_fitness


def decode32(genes: np.ndarray, table: np.ndarray, N: int, tau_max: float):
    """``q (R, N+1, 3)``, ``tau, Pu, Ps (R, N)`` of float32 genome rows ``(B, R_b, G)`` with float32 arithmetic
    in the device's order (``ga.warp_engine.decoded_point``, ``decoded_radio``)."""
    B, R, _ = genes.shape
    W = N - 1
    rows = []
    for b in range(B):
        t, g = table[b], genes[b]
        lo, span = t[dd.T_LO : dd.T_LO + 3], t[dd.T_SPAN : dd.T_SPAN + 3]
        inner = np.stack([lo[a] + g[:, a * W : (a + 1) * W] * span[a] for a in range(3)], axis=-1)
        ends = [np.broadcast_to(t[k : k + 3], (R, 1, 3)) for k in (dd.T_QI, dd.T_QF)]
        q = np.concatenate([ends[0], inner, ends[1]], axis=1)
        tau = g[:, 3 * W : 3 * W + N] * np.float32(tau_max)
        if t[dd.T_FIXED] > 0.5:
            Pu = np.full((R, N), t[dd.T_PUFIX], dtype=np.float32)
            Ps = np.full((R, N), t[dd.T_PSFIX], dtype=np.float32)
        else:
            Pu = g[:, 3 * W + N : 3 * W + 2 * N] * t[dd.T_PUMAX]
            Ps = g[:, 3 * W + 2 * N :] * np.minimum(t[dd.T_PSMAX], t[dd.T_PMAX] - Pu)
        rows.append((q, tau, Pu, Ps))
    return tuple(np.concatenate(parts) for parts in zip(*rows))


@pytest.mark.parametrize("operators", ["paper", "sep-cma"])
@pytest.mark.parametrize("scheme", ["com", "2d-2uav"])
def test_warp_engine_rates_offspring_as_the_fitness_kernel(operators, scheme):
    """Two populations, one generation: the offspring rows' stored fitness (the paper's) or ranking key
    (sep-CMA-ES: equal to the fitness where positive) is ``fitness_kernel``'s on the decoded rows, exactly."""
    from skycache.ga.warp_engine import WarpEngine

    cfg = GAConfig(operators=operators, population=I)
    batch = build_batch([SC], [3], scheme, 5.0, cfg.tau_max)
    eng = WarpEngine(batch, cfg, "cpu")
    eng.initialise()
    B, N, G = batch.B, batch.N, batch.layout.size
    free = eng.be.download(eng.free[eng.cur])
    eng.run(1)
    rows = np.arange(B)[:, None]
    kids = eng.be.download(eng.pool).reshape(B, 2 * I, G)[rows, free]
    key = eng.be.download(eng.pool_fit).reshape(B, 2 * I)[rows, free]
    q, tau, Pu, Ps = decode32(kids, dd.decode_table(batch), N, cfg.tau_max)
    fb = eng.be.new_batch(dd.device_params(batch), np.repeat(batch.param_row, I), N)
    eng.be.load(fb, q, tau, Pu, Ps)
    eng.be.run_fitness(fb)
    libm = eng.be.to_numpy(fb, "fitness").reshape(B, I)
    wp.launch(
        vector_fitness_kernel(),
        dim=B * I,
        inputs=[fb.fields[k] for k in layout.FITNESS_INPUTS],
        outputs=[fb.fields[k] for k in layout.OUTPUT_FIELDS],
        device="cpu",
    )
    fitness = eng.be.to_numpy(fb, "fitness").reshape(B, I)
    np.testing.assert_allclose(fitness, libm, rtol=2e-6, atol=0.0)
    np.testing.assert_array_equal(np.where(key > 0, key, 0.0), fitness)
    assert (fitness > 0).any(), "some offspring must be feasible for the check to cover the objective"
    if operators == "sep-cma":  # Deb's key of the others: minus their summed violation, in the kernel's order
        m = np.maximum(np.float32(0.0), -eng.be.to_numpy(fb, "margins").reshape(7, B, I))
        v = ((m[0] + m[1]) + m[2]) + m[3]  # speed, end points, box, bounds
        violation = -((v + m[4]) + m[5])  # energy (29d), then (29b)
        np.testing.assert_array_equal(key[key <= 0], violation[key <= 0])
        assert (key < 0).any(), "some samples must be infeasible for the check to cover Deb's key"
