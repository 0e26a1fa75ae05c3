"""The device-resident Warp and Taichi GA engines against each other and the numpy reference.

Runs on ``--device`` (root conftest; default cpu, cuda skips without a GPU), which also points the
Warp/Taichi kernel caches at a temporary directory.
"""

import importlib

import numpy as np
import pytest

from skycache import Scenario
from skycache.errors import ConfigError
from skycache.ga.algorithm import ENGINES, make_engine, run_ga, run_ga_batch
from skycache.ga.batch import build_batch
from skycache.ga.config import GAConfig
from skycache.kernels.registry import GPU_BACKENDS

SMALL = Scenario.preset("reference", T=5.0, S=10e6)
DEVICE_BACKENDS = GPU_BACKENDS  # every backend with a device GA engine (kernels.registry)


def engine(backend, device, seeds=(1,), I=20, sort=None):
    """A device engine running the paper's operators (sep-CMA-ES on the device: tests/test_ga_strong.py)."""
    batch = build_batch([SMALL], list(seeds), "com", 5.0, 1.0)
    cfg = GAConfig(population=I, operators="paper")
    if sort is None:
        return make_engine(backend, batch, cfg, device)
    module, cls = ENGINES[backend]
    return getattr(importlib.import_module(module), cls)(batch, cfg, device, sort=sort)


def test_warp_and_taichi_draw_the_same_generations(device):
    """Both engines use the same PCG streams and operators, so their genes agree bit for bit while
    their float32 fitness values (which differ in the last bits: different libm) order alike.

    CPU only: on an H100 the genes differed after a few generations, most likely because Taichi
    compiles CUDA code with fast math and the two compilers contract multiply-adds differently."""
    if device != "cpu":
        pytest.skip(
            "bit-identical Warp/Taichi genes hold on the CPU only (CUDA fast math and FMA contraction)"
        )
    w, t = engine("warp", device), engine("taichi", device)
    w.initialise(), t.initialise()
    np.testing.assert_array_equal(w.population()[0], t.population()[0])
    w.run(5), t.run(5)
    gw, fw = w.population()
    gt, ft = t.population()
    np.testing.assert_array_equal(gw, gt)
    np.testing.assert_allclose(fw, ft, rtol=1e-5)
    assert np.all(np.diff(fw, axis=1) <= 0)  # survivors stored best first


@pytest.mark.parametrize("backend", DEVICE_BACKENDS)
def test_merge_and_rank_sorts_agree(backend, device):
    if device != "cpu":  # the merge is one lane's: elsewhere it is refused in one line (seen on an H100)
        with pytest.raises(ConfigError, match="sort = 'merge' on device"):
            engine(backend, device, sort="merge")
        return
    a, b = engine(backend, device, sort="merge"), engine(backend, device, sort="rank")
    a.initialise(), b.initialise()
    a.run(4), b.run(4)
    np.testing.assert_array_equal(a.population()[0], b.population()[0])


@pytest.mark.parametrize("ops", ["paper", "sep-cma"])
@pytest.mark.parametrize("backend", DEVICE_BACKENDS)
def test_device_run_is_feasible_reproducible_and_elitist(backend, device, ops):
    cfg = GAConfig(population=20, max_generations=30, history_every=3, seed=2, operators=ops)
    r = run_ga(SMALL, cfg, backend=backend, device=device)
    ev = r.evaluation
    assert ev.feasible.all()
    np.testing.assert_allclose(ev.fitness / 1e6, r.info["engine_best_fitness_mbit"], rtol=1e-4)
    assert np.all(np.diff(r.history) >= 0)
    again = run_ga(SMALL, cfg, backend=backend, device=device)
    np.testing.assert_array_equal(again.solution.q, r.solution.q)
    np.testing.assert_array_equal(again.history, r.history)
    assert r.backend == backend and set(r.timings) == {"setup", "init", "loop", "total"}


@pytest.mark.parametrize("backend", DEVICE_BACKENDS)
def test_device_batch_equals_separate_runs(backend, device):
    cfg = GAConfig(population=20, max_generations=9, history_every=3, operators="paper")
    both = run_ga_batch([SMALL], cfg, [4, 7], backend=backend, device=device)
    for got, s in zip(both, (4, 7)):
        one = run_ga(
            SMALL,
            GAConfig(population=20, max_generations=9, history_every=3, seed=s, operators="paper"),
            backend=backend,
            device=device,
        )
        np.testing.assert_array_equal(got.solution.q, one.solution.q)


@pytest.mark.parametrize("backend", DEVICE_BACKENDS)
def test_2d_scheme_on_device_keeps_altitude_and_powers(backend, device):
    r = run_ga(
        SMALL,
        GAConfig(population=20, max_generations=10),
        backend=backend,
        device=device,
        scheme="2d-2uav",
        H=5.0,
    )
    assert np.all(r.solution.q[..., 2] == 5.0) and np.all(r.solution.Pu == 5e-3)
    assert all(r.info["hard_constraints_ok"])


def test_backends_reach_similar_best_fitness(device):
    """The paper's operators: mean best total throughput over 4 seeds, 80 generations of I = 30. The
    engines draw different random numbers (numpy Generator vs PCG), and single runs spread by ~4 % around
    their mean here, so the means (standard error ~2 %) must agree within 6 %. (sep-CMA-ES shares its
    draws across the engines and is compared generation by generation in tests/test_ga_strong.py.)"""
    cfg = GAConfig(population=30, max_generations=80, history_every=20, operators="paper")
    means = {
        be: np.mean(
            [
                r.total_throughput
                for r in run_ga_batch(
                    [SMALL], cfg, [0, 1, 2, 3], backend=be, device="cpu" if be == "numpy" else device
                )
            ]
        )
        for be in ("numpy", *DEVICE_BACKENDS)
    }
    for be in DEVICE_BACKENDS:
        assert means[be] == pytest.approx(means["numpy"], rel=0.06), means


def hazard(kind: str):
    """A one-UAV point that violates (29d) or (29f) by 5e-6 relative: infeasible for the float64
    reference (tol 1e-9) but inside a float32 kernel's own tolerance (1e-5)."""
    from skycache import Solution
    from skycache.kernels.numpy_backend import evaluate

    base = Scenario.preset("reference", T=5.0, M=1, qI=[[0.0, 10.0, 10.0]], qF=[[20.0, 10.0, 10.0]])
    s = Solution.initial(base)
    delta = 5e-6
    if kind == "energy":
        ev0 = evaluate(base.replace(flight_energy_scale=0.0), s.q, s.tau, s.Pu, s.Ps)
        radio_slack = np.cumsum(ev0.E_h - ev0.E_tx, axis=-1)[0]  # E0 + sum E_h - sum E_tx per slot [J]
        fly = np.cumsum(ev0.E_fly, axis=-1)[0]
        sc = base.replace(flight_energy_scale=float(np.min((radio_slack + delta) / fly)))
    else:
        D = evaluate(base, s.q, s.tau, s.Pu, s.Ps).D
        sc = base.replace(Vmax=float(D.max() / base.dt / (1 + delta)))
    ref = evaluate(sc, s.q, s.tau, s.Pu, s.Ps)
    assert ref.margins[kind][0] == pytest.approx(-delta, rel=1e-3) and not ref.constraints[kind][0]
    return sc, s


@pytest.mark.parametrize("kind", ["energy", "speed"])
@pytest.mark.parametrize("backend", DEVICE_BACKENDS)
def test_guard_bands_reject_points_inside_the_float32_tolerance(backend, device, kind):
    """The GA's guarded parameter table (ga.device_data) rejects what a plain float32 table accepts."""
    from skycache.ga.device_data import device_params
    from skycache.kernels import get_backend
    from skycache.kernels.params import pack_params, scenario_rows

    sc, s = hazard(kind)
    be = get_backend(backend, device)
    rows = (s.q, s.tau, s.Pu, s.Ps)
    plain = be.new_batch(pack_params(scenario_rows(sc)), np.zeros(1, np.int32), sc.N)
    be.load(plain, *rows)
    be.run_fitness(plain)
    assert be.to_numpy(plain, "fitness")[0] > 0  # the hazard the guard removes
    guarded = be.new_batch(
        device_params(build_batch([sc], [0], "com", 5.0, 1.0)), np.zeros(1, np.int32), sc.N
    )
    be.load(guarded, *rows)
    be.run_fitness(guarded)
    assert be.to_numpy(guarded, "fitness")[0] == 0


@pytest.mark.parametrize("backend", DEVICE_BACKENDS)
def test_device_stall_freezes_and_stops(backend, device):
    r = run_ga(
        SMALL,
        GAConfig(population=20, max_generations=3000, history_every=5, stall_generations=10),
        backend=backend,
        device=device,
    )
    assert r.status == "stall" and r.iterations < 3000 and r.history[-1] == r.history[-3]
    assert r.evaluation.feasible.all()
