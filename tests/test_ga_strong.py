"""The strong operator sets (sep-CMA-ES, SBX + polynomial mutation, DE) and Deb's ranking key: the
operators on synthetic problems, the numpy engine on the model, and the Warp and Taichi sep-CMA-ES
kernels against the numpy reference on the same random draws (the PCG streams are shared)."""

import importlib

import numpy as np
import pytest

from skycache import Scenario
from skycache.errors import ConfigError
from skycache.evaluation import CONSTRAINTS, GA_HARD
from skycache.ga import operators_cma as cma
from skycache.ga import operators_de as de
from skycache.ga import operators_sbx as sbx
from skycache.ga.algorithm import ENGINES, make_engine, run_ga, run_ga_batch
from skycache.ga.batch import build_batch
from skycache.ga.config import OPERATOR_SETS, GAConfig
from skycache.ga.encoding import decode
from skycache.ga.initialisation import GenomeFitness, initial_population
from skycache.ga.operators_feasibility import ranking_key
from skycache.ga.operators_random import rand_init, rand_pcg, sample_normals, unit
from skycache.kernels.numpy_backend import evaluate
from skycache.kernels.registry import GPU_BACKENDS

SMALL = Scenario.preset("reference", T=5.0, S=10e6)
RNG = np.random.default_rng(11)
STRONG = [s for s in OPERATOR_SETS if s != "paper"]
DEVICE_BACKENDS = GPU_BACKENDS  # every backend with a device GA engine (kernels.registry)


# ---------------------------------------------------------------------- configuration
def test_operator_set_is_validated():
    assert GAConfig(operators="paper").operators == "paper"
    for bad in ("cma", "", None, 3, "PAPER"):
        with pytest.raises(
            ConfigError,
            match=r"^GA option operators = .*: must be one of 'paper', 'sep-cma', "
            r"'sbx', 'de'$",
        ):
            GAConfig(operators=bad)


@pytest.mark.parametrize("backend", DEVICE_BACKENDS)
def test_device_engines_refuse_the_numpy_only_sets(backend, device):
    batch = build_batch([SMALL], [0], "com", 5.0, 1.0)
    for ops in ("sbx", "de"):
        with pytest.raises(
            ConfigError,
            match=rf"operators = '{ops}': the {backend} engine runs 'paper', 'sep-cma' "
            r"\(the numpy engine runs every set\)",
        ):
            make_engine(backend, batch, GAConfig(population=12, operators=ops), device)


# ---------------------------------------------------------------------- ranking key (Deb's rules)
def test_ranking_key_orders_feasible_by_fitness_then_infeasible_by_violation():
    fitness = np.array([3.0, 0.0, 5.0, 0.0, 1.5])  # 0: a hard constraint failed
    violation = np.array([0.0, 0.2, 0.0, 0.05, 0.0])
    key = ranking_key(fitness, violation)
    np.testing.assert_array_equal(key, [3.0, -0.2, 5.0, -0.05, 1.5])
    assert np.argsort(-key).tolist() == [2, 0, 4, 3, 1]


def test_genome_keys_are_fitness_or_minus_the_summed_hard_violation():
    batch = build_batch([SMALL], [0], "com", 5.0, 1.0)
    genes, fitness, _ = initial_population(batch, GAConfig(population=12))
    bad = genes.copy()
    bad[:, :, : SMALL.N - 1] = np.arange(SMALL.N - 1) % 2  # x zig-zags over the box: (29f) breaks
    rate = GenomeFitness(batch)
    np.testing.assert_array_equal(rate.keys(genes), fitness)  # every initial individual is feasible
    key = rate.keys(bad)
    q, tau, Pu, Ps = decode(bad, batch.bounds, batch.layout)
    ev = evaluate(SMALL.uav(0), q[0][:, None], tau[0][:, None], Pu[0][:, None], Ps[0][:, None])
    assert not ev.constraints["speed"].any()
    expected = -sum(np.maximum(0.0, -ev.margins[k][:, 0]) for k in GA_HARD)
    np.testing.assert_allclose(key[0], expected, rtol=1e-12)
    assert np.all(key < 0) and CONSTRAINTS[: len(GA_HARD)] == GA_HARD  # the device kernels read margins 0..5


# ---------------------------------------------------------------------- shared random streams
def test_pcg_port_is_warps_randf_bit_for_bit():
    wp = pytest.importorskip("warp")
    from skycache.kernels import get_backend

    get_backend("warp", "cpu")  # initialises Warp with the project's cache

    @wp.kernel
    def draws(
        seeds: wp.array(dtype=wp.int32), offsets: wp.array(dtype=wp.int32), out: wp.array2d(dtype=float)
    ):
        i = wp.tid()
        s = wp.rand_init(seeds[i], offsets[i])
        for k in range(3):
            out[i, k] = wp.randf(s)

    seeds = np.array([0, 7, 2**31 - 1, 123456789], dtype=np.int32)
    offsets = np.array([0, 99, 5, 2**30], dtype=np.int32)
    out = wp.zeros((4, 3), dtype=float, device="cpu")
    wp.launch(
        draws,
        dim=4,
        inputs=[wp.array(seeds, device="cpu"), wp.array(offsets, device="cpu")],
        outputs=[out],
        device="cpu",
    )
    s, ours = rand_init(seeds, offsets), []
    for _ in range(3):
        s = rand_pcg(s)
        ours.append(unit(s))
    np.testing.assert_array_equal(out.numpy(), np.stack(ours, axis=1).astype(np.float32))


def test_warp_angles_are_cos_and_sin_to_float32_precision():
    """The device kernels' ``cos 2 pi u``, ``sin 2 pi u`` (turn table + small rotation) lie within 2e-7 of
    the exact values for every 7th of the 2^24 values of ``u`` (with random low bits of the state)."""
    wp = pytest.importorskip("warp")
    from skycache.ga import warp_engine as we
    from skycache.ga.operators_random import turn_table
    from skycache.kernels import get_backend

    get_backend("warp", "cpu")

    @wp.kernel
    def angles(bits: wp.array(dtype=wp.uint32), turn: wp.array2d(dtype=float), out: wp.array(dtype=wp.vec2)):
        i = wp.tid()
        out[i] = we.turn_cos_sin(bits[i], turn)

    k = np.arange(0, 2**24, 7, dtype=np.uint64)
    bits = ((k << 8) | RNG.integers(0, 256, k.size).astype(np.uint64)).astype(np.uint32)
    out = wp.zeros(k.size, dtype=wp.vec2, device="cpu")
    table = wp.array(turn_table().astype(np.float32), dtype=float, device="cpu")
    wp.launch(
        angles,
        dim=k.size,
        inputs=[wp.array(bits, dtype=wp.uint32, device="cpu"), table],
        outputs=[out],
        device="cpu",
    )
    angle = 2 * np.pi * k / 2**24
    np.testing.assert_allclose(out.numpy(), np.stack([np.cos(angle), np.sin(angle)], -1), rtol=0, atol=2e-7)


def test_sample_normals_are_standard_normal_and_keyed_by_population_generation_sample():
    z = sample_normals(np.array([3, 9]), 5, 50, 400)
    assert z.shape == (2, 50, 400) and np.all(np.isfinite(z))
    assert abs(z.mean()) < 4 / np.sqrt(z.size) and abs(z.std() - 1) < 0.02
    assert abs(np.mean(z**4) - 3) < 0.1  # normal kurtosis
    np.testing.assert_array_equal(sample_normals(np.array([9]), 5, 50, 400)[0], z[1])  # batch-independent
    assert not np.any(sample_normals(np.array([3, 9]), 6, 50, 400) == z)
    assert abs(np.corrcoef(z[0, :-1].ravel(), z[0, 1:].ravel())[0, 1]) < 0.02


def test_sample_normals_use_both_box_muller_outputs():
    """Genes 2k and 2k + 1 are ``r cos``, ``r sin`` of one draw: independent normals (uncorrelated, and so
    are their squares), ``r^2`` exponential with mean 2; an odd G drops the last sine only."""
    z = sample_normals(np.array([3, 9]), 5, 50, 400)
    a, b = z[..., 0::2].ravel(), z[..., 1::2].ravel()
    assert abs(np.corrcoef(a, b)[0, 1]) < 0.02 and abs(np.corrcoef(a**2, b**2)[0, 1]) < 0.02
    r2 = a**2 + b**2
    assert abs(r2.mean() - 2) < 0.05 and abs(np.mean(r2 > 2 * np.log(2)) - 0.5) < 0.01
    np.testing.assert_array_equal(sample_normals(np.array([3, 9]), 5, 50, 401)[..., :400], z)


# ---------------------------------------------------------------------- sep-CMA-ES
def test_cma_parameters_match_the_tutorials_defaults():
    """n = 10, lambda = 10 (Hansen 2016 defaults): mu = 5, mueff = 3.1672, cs = 0.2844, chi_n = 3.0847,
    c1 = 2 / (11.3^2 + mueff) = 0.015284, cmu = 2 (mueff - 2 + 1/mueff) / (144 + mueff) = 0.020153, both
    times (n + 2) / 3 = 4 for the diagonal model."""
    p = cma.parameters(10, 10)
    assert p.mu == 5 and p.weights.sum() == pytest.approx(1.0) and np.all(np.diff(p.weights) < 0)
    assert p.mueff == pytest.approx(3.1672, abs=1e-4)
    assert p.cs == pytest.approx(0.2844, abs=1e-4) and p.chin == pytest.approx(3.0847, abs=1e-4)
    assert p.c1 == pytest.approx(4 * 0.015284, rel=1e-3) and p.cmu == pytest.approx(4 * 0.020153, rel=1e-3)
    assert p.ds == pytest.approx(1 + p.cs) and p.hs_limit == pytest.approx(1.4 + 2 / 11)


def run_cma(objective, n: int, generations: int, lam: int = 12, start: float = 0.7, sigma: float = 0.2):
    """sep-CMA-ES on ``objective (B, lam, n) -> key (B, lam)`` (maximised) from m = ``start``, ``sigma``, C = 1."""
    p, mask = cma.parameters(n, lam), np.ones(n, dtype=bool)
    state = cma.CMAState(
        mean=np.full((1, n), start),
        C=np.ones((1, n)),
        sigma=np.array([sigma]),
        ps=np.zeros((1, n)),
        pc=np.zeros((1, n)),
    )
    for g in range(generations):
        x = cma.sample(state, sample_normals(np.array([5]), g, lam, n), mask)
        order = np.argsort(-objective(x), axis=1, kind="stable")[:, : p.mu]
        state = cma.update(state, np.take_along_axis(x, order[..., None], axis=1), p, g)
    return state


def test_cma_learns_a_diagonal_scaling_and_converges_inside_the_box():
    """Maximise -sum 10^(3 i/(n-1)) (x_i - 0.3)^2 (condition 1e3): the diagonal C adapts to the axes."""
    n = 8
    scale = 10.0 ** (3 * np.arange(n) / (n - 1))
    state = run_cma(lambda x: -np.sum(scale * (x - 0.3) ** 2, axis=-1), n, 400)
    assert np.abs(state.mean[0] - 0.3).max() < 1e-4
    step = state.sigma[0] * np.sqrt(state.C[0])
    assert step[0] / step[-1] > 10  # wider along the flat axis (ideal ratio 31.6)


def test_cma_reaches_an_optimum_on_the_bounds_exactly():
    """Maximise sum x over [0, 1]^n: the clipped samples pull the mean onto the upper bound (to rounding),
    and samples land exactly on it in every gene."""
    state = run_cma(lambda x: x.sum(axis=-1), 6, 150)
    assert np.all(np.abs(state.mean - 1.0) < 1e-12)
    x = cma.sample(state, sample_normals(np.array([1]), 0, 200, 6), np.ones(6, dtype=bool))
    assert np.all(x.max(axis=1) == 1.0) and x.min() > 1.0 - 1e-12


def test_cma_step_size_grows_on_a_slope_and_holds_without_selection():
    """Cumulative step-size adaptation, away from the bounds: a linear objective (selection along one
    axis) makes ||p_sigma|| exceed chi_n and sigma grow; a flat one (random selection) keeps it."""
    slope = run_cma(lambda x: x[..., 0], 20, 20, start=0.1, sigma=1e-3)
    assert slope.sigma[0] > 5e-3 and slope.mean[0, 0] < 0.9
    flat = run_cma(lambda x: np.zeros(x.shape[:2]), 20, 30, start=0.5, sigma=1e-3)
    assert 0.5e-3 < flat.sigma[0] < 2e-3


def test_cma_keeps_masked_genes_and_floors_its_state():
    p, mask = cma.parameters(3, 8), np.array([True, False, True, True])
    state = cma.initial_state(RNG.random((2, 8, 4)), mask)
    assert np.all(state.C[:, 1] == 1.0) and np.all(state.C >= cma.C_FLOOR)
    x = cma.sample(state, RNG.standard_normal((2, 8, 4)), mask)
    np.testing.assert_array_equal(x[:, :, 1], np.broadcast_to(state.mean[:, None, 1], (2, 8)))
    assert x.min() >= 0 and x.max() <= 1
    frozen = cma.CMAState(
        mean=state.mean, C=np.full_like(state.C, 1e-30), sigma=np.full(2, 1e-30), ps=state.ps, pc=state.pc
    )
    new = cma.update(frozen, np.repeat(state.mean[:, None], p.mu, axis=1), p, 3)  # samples = mean: y = 0
    assert np.all(new.C == cma.STATE_MIN) and np.all(new.sigma == cma.STATE_MIN)
    np.testing.assert_array_equal(new.mean, state.mean)


# ---------------------------------------------------------------------- SBX, polynomial mutation, DE
def test_sbx_children_stay_in_the_box_and_keep_the_pair_mean_far_from_the_bounds():
    p1, p2 = RNG.random((2, 5, 30)), RNG.random((2, 5, 30))
    u = [RNG.random((2, 5, 30)) for _ in range(3)]
    c1, c2 = sbx.sbx(p1, p2, np.zeros((2, 5)), *u)
    assert c1.min() >= 0 and c2.min() >= 0 and c1.max() <= 1 and c2.max() <= 1
    near1, near2 = 0.5 + 1e-4 * p1, 0.5 + 1e-4 * p2  # bounds 5000 gaps away: both sides spread alike
    n1, n2 = sbx.sbx(near1, near2, np.zeros((2, 5)), *u)
    np.testing.assert_allclose(n1 + n2, near1 + near2, rtol=0, atol=1e-15)
    moved = (c1 != p1) & (c1 != p2)
    np.testing.assert_array_equal(moved, u[0] < 0.5)  # each gene with probability 1/2
    same = sbx.sbx(p1, p2, np.ones((2, 5)), *u)  # u_pair >= rate: copies
    np.testing.assert_array_equal(same[0], p1)
    np.testing.assert_array_equal(same[1], p2)
    assert sbx.spread_factor(np.array([1e9]), np.array([0.5]), 15.0)[0] == pytest.approx(1.0)


def test_polynomial_mutation_moves_only_drawn_genes_and_stays_in_the_box():
    y = RNG.random((3, 40, 50))
    do = RNG.random(y.shape)
    out = sbx.polynomial_mutation(y, do, RNG.random(y.shape), 0.1)
    assert np.array_equal(out[do >= 0.1], y[do >= 0.1]) and np.all(out[do < 0.1] != y[do < 0.1])
    assert out.min() >= 0 and out.max() <= 1
    assert np.abs(out - y).mean() < 0.01  # eta_m = 20: small steps
    np.testing.assert_array_equal(
        sbx.polynomial_mutation(np.ones(5), np.zeros(5), np.full(5, 0.999999), 1.0), 1.0
    )


def test_tournament_returns_the_better_of_two():
    keys = np.array([[1.0, 5.0, -2.0, 3.0]])
    won = sbx.tournament(keys, np.array([[0.0, 0.3, 0.6, 0.9]]), np.array([[0.3, 0.6, 0.9, 0.0]]))
    assert won.tolist() == [[1, 1, 3, 3]]


def test_de_donors_are_distinct_and_uniform():
    B, I = 4, 7
    r0, r1, r2 = de.donors(RNG.random((B, I)), RNG.random((B, I)), RNG.random((B, I)))
    own = np.arange(I)
    for r in (r0, r1, r2):
        assert r.min() >= 0 and r.max() < I and np.all(r != own)
    assert np.all(r0 != r1) and np.all(r0 != r2) and np.all(r1 != r2)
    big = de.donors(*(RNG.random((1, 2000 * I)) for _ in range(3)))[0]
    counts = np.bincount(big.ravel(), minlength=2000 * I)
    assert counts.max() < 10  # no index favoured


def test_de_trials_cross_over_binomially_within_the_evolved_genes():
    B, I, G = 2, 10, 40
    genes = RNG.random((B, I, G))
    mask = np.arange(G) % 4 != 0
    r0, r1, r2 = de.donors(*(RNG.random((B, I)) for _ in range(3)))
    trial = de.trials(genes, r0, r1, r2, RNG.random((B, I, G)), RNG.random((B, I)), mask)
    take = lambda r: np.take_along_axis(genes, r[..., None], axis=1)
    mutant = np.clip(take(r0) + de.F * (take(r1) - take(r2)), 0, 1)
    from_mutant = np.isclose(trial, mutant, atol=0, rtol=0) & ~np.isclose(trial, genes, atol=0, rtol=0)
    np.testing.assert_array_equal(trial[:, :, ~mask], genes[:, :, ~mask])
    assert np.all(from_mutant.sum(-1) >= 1)  # at least one gene always comes from v
    assert 0.8 < from_mutant[:, :, mask].mean() < 0.95  # CR = 0.9


# ---------------------------------------------------------------------- the engines on the model
@pytest.mark.parametrize("ops", STRONG)
def test_strong_sets_are_feasible_elitist_and_reproducible(ops):
    cfg = GAConfig(population=20, max_generations=40, history_every=5, seed=3, operators=ops)
    r = run_ga(SMALL, cfg)
    assert r.evaluation.feasible.all() and all(r.info["hard_constraints_ok"])
    assert np.all(np.diff(r.history) >= 0) and r.history[-1] > r.history[0]
    np.testing.assert_allclose(r.evaluation.fitness / 1e6, r.info["engine_best_fitness_mbit"], rtol=1e-9)
    again = run_ga(SMALL, cfg)
    np.testing.assert_array_equal(again.solution.q, r.solution.q)
    both = run_ga_batch([SMALL], cfg, [3, 5])
    np.testing.assert_array_equal(both[0].solution.q, r.solution.q)


def test_sep_cma_beats_the_papers_operators_on_the_same_budget():
    """Same seeds, same initial populations, I = 20, 150 generations at T = 5 s (mean of 3 seeds)."""

    def mean_total(ops):
        cfg = GAConfig(population=20, max_generations=150, history_every=50, operators=ops)
        return np.mean([r.total_throughput for r in run_ga_batch([SMALL], cfg, [0, 1, 2])])

    paper, strong = mean_total("paper"), mean_total("sep-cma")
    assert strong > 1.1 * paper, (paper / 1e6, strong / 1e6)


@pytest.mark.parametrize("scheme", ["2d-2uav", "3d-op"])
def test_sep_cma_on_the_other_schemes(scheme):
    r = run_ga(SMALL, GAConfig(population=20, max_generations=20, operators="sep-cma"), scheme=scheme, H=5.0)
    assert all(r.info["hard_constraints_ok"])
    if scheme == "2d-2uav":
        assert np.all(r.solution.q[..., 2] == 5.0) and np.all(r.solution.Pu == 5e-3)


def device_pair(backend, device, seeds=(1, 4), I=20, sort=None):
    batch = build_batch([SMALL], list(seeds), "com", 5.0, 1.0)
    cfg = GAConfig(population=I, operators="sep-cma")
    module, cls = ENGINES[backend]
    dev = getattr(importlib.import_module(module), cls)(batch, cfg, device, sort=sort)
    return make_engine("numpy", batch, cfg, "cpu"), dev


@pytest.mark.parametrize("backend", DEVICE_BACKENDS)
def test_device_sep_cma_is_the_numpy_reference_on_the_same_draws(backend, device, assert_cma_matches):
    """The device kernels draw the numpy engine's normal numbers (shared PCG streams) and start from its
    initial population, so generation after generation their strategy state and elitist population equal
    the float64 reference's to float32 precision (as long as no float32 fitness flips a ranking)."""
    ref, dev = device_pair(backend, device)
    ref.initialise(), dev.initialise()
    for _ in range(5):
        ref.step(), dev.step()
        assert_cma_matches(ref, dev)


@pytest.mark.parametrize("backend", DEVICE_BACKENDS)
def test_device_sep_cma_sorts_agree_and_batches_reproduce_runs(backend, device):
    merge, rank = device_pair(backend, device, sort="merge")[1], device_pair(backend, device, sort="rank")[1]
    merge.initialise(), rank.initialise()
    merge.run(6), rank.run(6)
    np.testing.assert_array_equal(merge.population()[0], rank.population()[0])
    cfg = GAConfig(population=20, max_generations=12, history_every=4, operators="sep-cma")
    both = run_ga_batch([SMALL], cfg, [4, 7], backend=backend, device=device)
    for got, s in zip(both, (4, 7)):
        one = run_ga(
            SMALL,
            GAConfig(population=20, max_generations=12, history_every=4, seed=s, operators="sep-cma"),
            backend=backend,
            device=device,
        )
        np.testing.assert_array_equal(got.solution.q, one.solution.q)
        assert got.evaluation.feasible.all() and np.all(np.diff(got.history) >= 0)


@pytest.mark.parametrize("backend", DEVICE_BACKENDS)
def test_device_sep_cma_freezes_stalled_runs(backend, device):
    r = run_ga(
        SMALL,
        GAConfig(
            population=20, max_generations=3000, history_every=5, stall_generations=10, operators="sep-cma"
        ),
        backend=backend,
        device=device,
    )
    assert r.status == "stall" and r.iterations < 3000 and r.history[-1] == r.history[-3]
    assert r.evaluation.feasible.all()
