"""The device GA engines (ga.warp_engine, ga.taichi_engine: K generations per launch, a block per
population) against the numpy operators on the device's own random draws and the float64 reference.

The draws are rebuilt on the host: the PCG hash of ``wp.rand_init`` / ``wp.randf`` keyed by the
population's seed and ``gen * (I/2 + 1) + k`` (pair k; the mutation plan at k = I/2), as
ga.warp_engine documents; sep-CMA-ES draws the numpy engine's normal numbers. Runs on ``--device`` (root conftest; cuda cases skip without a GPU).
"""

import importlib

import numpy as np
import pytest

from skycache import Scenario
from skycache.errors import ConfigError
from skycache.ga import operators as op
from skycache.ga.algorithm import ENGINES, make_engine, run_ga, run_ga_batch
from skycache.ga.batch import build_batch
from skycache.ga.config import GAConfig
from skycache.ga.device_engine import KEY_TERMS, DeviceEngine
from skycache.ga.encoding import decode
from skycache.ga.engine import Engine
from skycache.kernels.numpy_backend import evaluate
from skycache.kernels.registry import GPU_BACKENDS

SMALL = Scenario.preset("reference", T=5.0, S=10e6)
I = 20
PAPER = GAConfig(operators="paper", population=I)
CLEAR = 1e-3
"""Rows whose margins of (29f), (29d), (29b), (29c) lie farther than this from 0 are unaffected by float32
rounding and by the device engines' guard bands (ga.device_data: ~4e-6 of a bound of each right-hand side);
box, bounds and end points hold by construction of the decoding."""
PUSHED = ("speed", "energy", "29b", "29c")
DEVICE_BACKENDS = GPU_BACKENDS  # every backend with a device GA engine (kernels.registry)
U32 = 0xFFFFFFFF


# ---------------------------------------------------------------------- the device's random draws
def pcg(state: int) -> int:
    """The PCG hash of ``wp.rand_pcg`` (Jarzynski and Olano 2020) on a 32-bit state."""
    b = (state * 747796405 + 2891336453) & U32
    c = (((b >> ((b >> 28) + 4)) ^ b) * 277803737) & U32
    return (c >> 22) ^ c


class Stream:
    """``wp.rand_init(seed, offset)`` and successive ``wp.randf`` draws (float32 values, as float)."""

    def __init__(self, seed: int, offset: int) -> None:
        self.state = pcg((seed + pcg(offset)) & U32)

    def randf(self) -> float:
        self.state = pcg(self.state)
        return float(np.float32((self.state >> 8) * np.float32(1.0 / 16777216.0)))


def device_draws(seed: int, gen: int, n_mut: int, lengths: np.ndarray):
    """One generation's draws of one population: pair draws ``(h, 3)`` (father, mother, weight) and the
    plan: mutants by partial Fisher-Yates, and per mutant and evolved block a position and a value draw."""
    h = I // 2
    pairs = np.array(
        [[s.randf(), s.randf(), s.randf()] for s in (Stream(seed, gen * (h + 1) + k) for k in range(h))]
    )
    plan = Stream(seed, gen * (h + 1) + h)
    perm, which = list(range(I)), []
    u_pos, u_val = np.zeros((n_mut, len(lengths))), np.zeros((n_mut, len(lengths)))
    for j in range(n_mut):
        k = j + min(int(np.float32(plan.randf()) * np.float32(I - j)), I - j - 1)
        perm[j], perm[k] = perm[k], perm[j]
        which.append(perm[j])
        for blk in range(len(lengths)):
            u_pos[j, blk], u_val[j, blk] = plan.randf(), plan.randf()
    return pairs, np.array(which), u_pos, u_val


def device_engine(backend, device, seeds=(1, 2), **options):
    """A device engine of ``backend`` for SMALL (scheme com, I = 20) and its batch; ``options`` go to the class."""
    batch = build_batch([SMALL], list(seeds), "com", 5.0, 1.0)
    module, cls = ENGINES[backend]
    return batch, getattr(importlib.import_module(module), cls)(batch, PAPER, device, **options)


# ---------------------------------------------------------------------- operators on fixed draws
@pytest.mark.parametrize("backend", DEVICE_BACKENDS)
def test_device_generation_is_the_numpy_operators_on_the_device_draws(backend, device):
    """Two generations: the offspring are op.crossover + op.mutate of the parents on the rebuilt draws, their
    fitness is the float64 reference's to rel 1e-4 away from constraint boundaries, and the new parents are
    op.select of parents + offspring (stable rank sort, 40/40/20 ranks)."""
    batch, eng = device_engine(backend, device)
    eng.initialise()
    starts, lengths = batch.evolved_starts_lengths()
    ranks = op.survivor_ranks(I, PAPER.selection)
    clear_rows = 0
    for gen in range(2):
        genes, fit = eng.population()
        free = eng.be.download(eng.free[eng.cur])
        draws = [device_draws(int(s), gen, PAPER.mutants, lengths) for s in eng.be.download(eng.seeds)]
        pairs = np.stack([d[0] for d in draws])
        father, mother = op.draw_pairs(pairs[..., 0], pairs[..., 1], I)
        kids = op.crossover(genes, father, mother, pairs[..., 2])
        kids = op.mutate(
            kids,
            np.stack([d[1] for d in draws]),
            np.stack([d[2] for d in draws]),
            np.stack([d[3] for d in draws]),
            starts,
            lengths,
        )
        eng.run(1)
        pool = eng.be.download(eng.pool).reshape(batch.B, 2 * I, -1)
        pool_fit = eng.be.download(eng.pool_fit).reshape(batch.B, 2 * I)
        rows = np.arange(batch.B)[:, None]
        dev_kids, kid_fit = pool[rows, free].astype(np.float64), pool_fit[rows, free].astype(np.float64)
        np.testing.assert_allclose(dev_kids, kids, rtol=0, atol=2e-7)
        # fitness of the offspring (decoding included) against the float64 reference
        q, tau, Pu, Ps = decode(dev_kids, batch.bounds, batch.layout)
        for b in range(batch.B):
            ref = evaluate(
                SMALL.uav(int(batch.uav[b])), q[b][:, None], tau[b][:, None], Pu[b][:, None], Ps[b][:, None]
            )
            clear = np.logical_and.reduce([np.abs(ref.margins[k][:, 0]) > CLEAR for k in PUSHED])
            np.testing.assert_allclose(kid_fit[b][clear], ref.fitness[clear, 0], rtol=1e-4, atol=1.0)
            clear_rows += clear.sum()
        # rank sort and survivor selection
        sel_genes, sel_fit = op.select(
            np.concatenate([genes, dev_kids], axis=1), np.concatenate([fit, kid_fit], axis=1), ranks
        )
        new_genes, new_fit = eng.population()
        np.testing.assert_array_equal(new_fit, sel_fit)
        np.testing.assert_array_equal(new_genes, np.clip(sel_genes, 0.0, 1.0))
        np.testing.assert_allclose(eng.best_fitness(), new_fit[:, 0], rtol=0)
    assert clear_rows >= 0.5 * 2 * batch.B * I, "too few offspring away from every constraint boundary"


def serial_and_lanes(make, device):
    """Warp engines from ``make`` (:func:`device_engine` or :func:`device_cma`) after 4 generations: the
    one-lane CPU path, and the GPU code path (32 lanes, rank sort, chunks of 7 rows) on CPU fibers."""
    import warp as wp

    if device != "cpu":
        pytest.skip("CPU fibers emulate the GPU block on the CPU")
    _, serial = make("warp", device)
    serial.initialise()
    serial.run(4)
    wp.config.enable_cpu_blocks = True
    try:
        _, lanes = make("warp", device, sort="rank", block_dim=32, chunk=7)
        lanes.initialise()
        lanes.run(4)
    finally:
        wp.config.enable_cpu_blocks = False
    return serial, lanes


def test_warp_lanes_over_slots_match_one_lane_per_population(device):
    """The GPU code path (32 lanes: lanes over genes and over (row, slot) in chunks of 7 rows, the rank
    sort, block barriers) run on CPU fibers gives the genes and fitness of the one-lane CPU path."""
    serial, lanes = serial_and_lanes(device_engine, device)
    np.testing.assert_array_equal(lanes.population()[0], serial.population()[0])
    np.testing.assert_array_equal(lanes.population()[1], serial.population()[1])


# ---------------------------------------------------------------------- runs
@pytest.mark.parametrize("scheme", ["com", "2d-2uav"])
@pytest.mark.parametrize("backend", DEVICE_BACKENDS)
def test_paper_quality_matches_numpy_over_20_seeds(backend, device, scheme):
    """Mean best total throughput over 20 seeds (40 generations of I = 20): the device engine's mean lies
    within two standard errors of the numpy engine's (its own random streams, the float64 reference)."""
    cfg = GAConfig(operators="paper", population=I, max_generations=40, history_every=20)
    totals = {
        b: np.array(
            [
                r.total_throughput
                for r in run_ga_batch(
                    [SMALL], cfg, list(range(20)), backend=b, device=d, scheme=scheme, H=5.0
                )
            ]
        )
        for b, d in (("numpy", "cpu"), (backend, device))
    }
    spread = np.hypot(totals["numpy"].std(ddof=1), totals[backend].std(ddof=1)) / np.sqrt(20)
    assert abs(totals[backend].mean() - totals["numpy"].mean()) <= 2 * spread
    assert totals[backend].std() > 0


@pytest.mark.parametrize("backend", DEVICE_BACKENDS)
def test_device_batch_of_hundreds_in_one_launch(backend, device):
    """B = 300 populations (150 seeds x 2 UAVs) evolve in one launch per history sample: each run equals
    its separate run, every returned point meets every hard constraint, and the history never decreases."""
    cfg = GAConfig(operators="paper", population=I, max_generations=6, history_every=3)
    seeds = list(range(150))
    results = run_ga_batch([SMALL], cfg, seeds, backend=backend, device=device)
    assert results[0].info["batch_populations"] == 300
    for s in (0, 149):
        one = run_ga(
            SMALL,
            GAConfig(operators="paper", population=I, max_generations=6, history_every=3, seed=s),
            backend=backend,
            device=device,
        )
        np.testing.assert_array_equal(results[s].solution.q, one.solution.q)
        np.testing.assert_array_equal(results[s].history, one.history)
    assert all(all(r.info["hard_constraints_ok"]) and np.all(np.diff(r.history) >= 0) for r in results)


@pytest.mark.parametrize("backend", DEVICE_BACKENDS)
def test_device_stall_freezes_and_2d_scheme_keeps_its_fixed_genes(backend, device):
    r = run_ga(
        SMALL,
        GAConfig(
            operators="paper",
            population=I,
            max_generations=3000,
            history_every=5,
            stall_generations=10,
        ),
        backend=backend,
        device=device,
    )
    assert r.status == "stall" and r.iterations < 3000 and r.history[-1] == r.history[-3]
    assert r.evaluation.feasible.all()
    r2 = run_ga(
        SMALL,
        GAConfig(operators="paper", population=I, max_generations=10),
        backend=backend,
        device=device,
        scheme="2d-2uav",
        H=5.0,
    )
    assert np.all(r2.solution.q[..., 2] == 5.0) and np.all(r2.solution.Pu == 5e-3)


def test_frozen_population_keeps_its_state(device):
    _, eng = device_engine("taichi", device)
    eng.initialise()
    eng.run(2)
    before = eng.population()
    eng.freeze([1])
    eng.run(3)
    after = eng.population()
    np.testing.assert_array_equal(after[0][1], before[0][1])
    np.testing.assert_array_equal(after[1][1], before[1][1])
    assert not np.array_equal(after[0][0], before[0][0])
    np.testing.assert_array_equal(eng.best_fitness(), after[1].max(axis=1))


# ---------------------------------------------------------------------- sep-CMA-ES
CMA = GAConfig(population=I, operators="sep-cma")


def device_cma(backend, device, seeds=(1, 4), **options):
    """The numpy engine and a device sep-CMA-ES engine of ``backend`` on the same batch (SMALL, com, I = 20)."""
    batch = build_batch([SMALL], list(seeds), "com", 5.0, 1.0)
    module, cls = ENGINES[backend]
    dev = getattr(importlib.import_module(module), cls)(batch, CMA, device, **options)
    return make_engine("numpy", batch, CMA, "cpu"), dev


@pytest.mark.parametrize("backend", DEVICE_BACKENDS)
def test_device_sep_cma_is_the_numpy_reference_generation_by_generation(backend, device, assert_cma_matches):
    """One launch per generation, then one launch of 4: the device kernel draws the numpy engine's normal
    numbers (shared PCG streams) from its initial population, so its strategy state (mean, C, sigma, both
    paths) and its elitist population equal the float64 reference's to float32 precision."""
    ref, dev = device_cma(backend, device)
    ref.initialise(), dev.initialise()
    for steps in (1, 1, 1, 4):
        for _ in range(steps):
            ref.step()
        dev.run(steps)
        assert_cma_matches(ref, dev)
        np.testing.assert_array_equal(dev.best_fitness(), dev.population()[1][:, 0])


def test_warp_sep_cma_lanes_match_one_lane_per_population(device):
    """sep-CMA-ES's GPU code path (32 lanes over (sample, gene pair), (row, slot) in chunks of 7 rows, the rank
    sorts, genes, the tile_sum of ||p_sigma||) on CPU fibers runs the one-lane path's generations (to float32
    rounding: the block reduction adds in another order)."""
    serial, lanes = serial_and_lanes(device_cma, device)
    np.testing.assert_allclose(lanes.population()[0], serial.population()[0], rtol=0, atol=1e-6)
    np.testing.assert_allclose(lanes.population()[1], serial.population()[1], rtol=1e-6)
    np.testing.assert_allclose(lanes.cma_state().sigma, serial.cma_state().sigma, rtol=1e-6)


@pytest.mark.parametrize("backend", DEVICE_BACKENDS)
def test_device_sep_cma_quality_matches_numpy_over_20_seeds(backend, device):
    """Mean best total throughput over 20 seeds (60 generations of I = 20): the device engine's mean lies
    within one standard deviation of the seeds of the numpy engine's (the float64 reference)."""
    cfg = GAConfig(population=I, max_generations=60, history_every=30, operators="sep-cma")
    totals = {
        b: np.array(
            [r.total_throughput for r in run_ga_batch([SMALL], cfg, list(range(20)), backend=b, device=d)]
        )
        for b, d in (("numpy", "cpu"), (backend, device))
    }
    assert abs(totals[backend].mean() - totals["numpy"].mean()) <= totals["numpy"].std(ddof=1)
    assert totals[backend].std() > 0


@pytest.mark.parametrize("backend", DEVICE_BACKENDS)
def test_device_sep_cma_batches_reproduce_runs_and_stall(backend, device):
    """Two seeds in one batch give their separate runs; a stall freezes a run (its history flat after)."""
    cfg = {
        "population": I,
        "max_generations": 12,
        "history_every": 4,
        "operators": "sep-cma",
    }
    both = run_ga_batch([SMALL], GAConfig(**cfg), [4, 7], backend=backend, device=device)
    for got, s in zip(both, (4, 7)):
        one = run_ga(SMALL, GAConfig(**cfg, seed=s), backend=backend, device=device)
        np.testing.assert_array_equal(got.solution.q, one.solution.q)
        assert got.evaluation.feasible.all() and np.all(np.diff(got.history) >= 0)
    r = run_ga(
        SMALL,
        GAConfig(**{**cfg, "max_generations": 3000, "history_every": 5}, stall_generations=10),
        backend=backend,
        device=device,
    )
    assert r.status == "stall" and r.iterations < 3000 and r.history[-1] == r.history[-3]
    assert r.evaluation.feasible.all()


# ---------------------------------------------------------------------- selection and options
def test_backend_selects_its_engine(device):
    from skycache.ga.taichi_engine import TaichiEngine
    from skycache.ga.warp_engine import WarpEngine

    batch = build_batch([SMALL], [0], "com", 5.0, 1.0)
    for backend, cls in (("warp", WarpEngine), ("taichi", TaichiEngine)):
        eng = make_engine(backend, batch, PAPER, device)
        assert type(eng) is cls and isinstance(eng, Engine) and isinstance(eng, DeviceEngine)
        assert eng.name == backend
    assert make_engine("numpy", batch, PAPER, "cpu").name == "numpy"
    with pytest.raises(TypeError, match="engine"):  # one device engine: the option is gone
        GAConfig(engine="fused")


@pytest.mark.parametrize("bad", [{"block_dim": 100}, {"block_dim": True}, {"chunk": 0}, {"chunk": I + 1}])
def test_device_engine_options_are_checked(bad, device):
    with pytest.raises(ConfigError, match=f"^GA engine {next(iter(bad))} = "):
        device_engine("warp", device, **bad)


def test_a_block_the_gpu_cannot_launch_is_a_config_error(monkeypatch):
    """Warp's CUDA error 701 at the first launch (an H100: 512 and 1024 lanes, too many registers) names
    block_dim; any other launch error stays what it was."""
    from skycache.ga.warp_engine import WarpEngine

    def refused(self, generations, src):
        raise RuntimeError(
            "Error launching kernel: Warp CUDA error 701: too many resources requested for launch"
        )

    monkeypatch.setattr(WarpEngine, "launch", refused)
    with pytest.raises(
        ConfigError, match="^GA engine block_dim = 512: WarpEngine's kernel needs more registers"
    ):
        device_engine("warp", "cpu", block_dim=512)
    monkeypatch.setattr(WarpEngine, "launch", lambda self, g, s: (_ for _ in ()).throw(RuntimeError("other")))
    with pytest.raises(RuntimeError, match="^other$"):
        device_engine("warp", "cpu", block_dim=512)


def test_device_engine_refuses_other_operator_sets_and_a_gpu_merge():
    from skycache.ga.warp_engine import WarpEngine

    batch = build_batch([SMALL], [0], "com", 5.0, 1.0)
    with pytest.raises(ConfigError, match="the warp engine runs 'paper', 'sep-cma'"):
        WarpEngine(batch, GAConfig(population=I, operators="sbx"), "cpu")
    with pytest.raises(ConfigError, match="sort = 'merge' on device 'cuda'"):
        WarpEngine(batch, PAPER, "cuda", sort="merge")


@pytest.mark.parametrize("ops", ["paper", "sep-cma"])
def test_taichi_lanes_path_compiles_on_the_cpu(device, monkeypatch, ops):
    """Taichi's GPU path (lanes over genes and (row, slot), rank sort) cannot run on the CPU, whose
    threads have no block barrier; with the barrier stubbed out it must still compile (types, shapes),
    and a launch of 0 generations leaves the populations as they were."""
    import taichi as ti

    from skycache.ga.taichi_engine import TaichiEngine

    if device != "cpu":
        pytest.skip("the lanes path runs for real on a GPU (the other tests)")

    class LanesOnCpu(TaichiEngine):
        def allocate(self) -> None:
            super().allocate()
            self.lanes = 32
            self.slots = self.be.allocate((self.batch.B, self.chunk * self.batch.N, KEY_TERMS), "float32")
            self.red = self.be.allocate((self.batch.B, 32), "float32")

    @ti.func
    def no_barrier():
        pass

    monkeypatch.setattr(ti.simt.block, "sync", no_barrier)
    batch = build_batch([SMALL], [1, 2], "com", 5.0, 1.0)
    eng = LanesOnCpu(batch, PAPER if ops == "paper" else CMA, device, sort="rank", chunk=7)
    eng.initialise()
    before = eng.population()
    eng.launch(0, eng.cur)
    eng.cur = 1 - eng.cur
    np.testing.assert_array_equal(eng.population()[0], before[0])
