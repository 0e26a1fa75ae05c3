"""GA operators (paper Section IV): crossover, mutation, selection ranks, feasible initialisation."""

import numpy as np
import pytest

from skycache import Scenario
from skycache.errors import ConfigError
from skycache.evaluation import GA_HARD
from skycache.ga import operators as op
from skycache.ga.batch import build_batch
from skycache.ga.config import GAConfig, rank_slices
from skycache.ga.encoding import BLOCKS, GeneLayout, decode
from skycache.ga.numpy_engine import NumpyEngine
from skycache.kernels.numpy_backend import evaluate

RNG = np.random.default_rng(7)


def test_gene_layout_blocks_tile_the_genome():
    lay = GeneLayout(N=10)
    assert lay.size == 3 * 9 + 3 * 10
    covered = np.concatenate([np.arange(lay.size)[lay.block(b)] for b in BLOCKS])
    assert np.array_equal(covered, np.arange(lay.size))


def test_crossover_children_are_convex_combinations():
    B, I, G = 3, 20, 27
    genes = RNG.random((B, I, G))
    father, mother = op.draw_pairs(RNG.random((B, I // 2)), RNG.random((B, I // 2)), I)
    assert np.all(father != mother)
    u = RNG.random((B, I // 2))
    kids = op.crossover(genes, father, mother, u)
    f = np.take_along_axis(genes, father[..., None], 1)
    m = np.take_along_axis(genes, mother[..., None], 1)
    np.testing.assert_allclose(kids[:, 0::2], u[..., None] * f + (1 - u[..., None]) * m, rtol=0, atol=1e-15)
    np.testing.assert_allclose(kids[:, 1::2], (1 - u[..., None]) * f + u[..., None] * m, rtol=0, atol=1e-15)
    np.testing.assert_allclose(kids[:, 0::2] + kids[:, 1::2], f + m, atol=1e-14)  # the pair's sum is kept
    lo, hi = np.minimum(f, m), np.maximum(f, m)
    assert np.all(kids[:, 0::2] >= lo - 1e-15) and np.all(kids[:, 0::2] <= hi + 1e-15)
    assert kids.min() >= 0.0 and kids.max() <= 1.0


def test_mutation_changes_one_gene_per_block_of_each_mutant_only():
    N, B, I = 6, 2, 20
    lay = GeneLayout(N)
    starts, lengths = lay.starts_lengths()
    kids = RNG.random((B, I, lay.size))
    n = GAConfig(population=I).mutants
    assert n == 2
    which = op.mutants(RNG.random((B, I)), n)
    new = op.mutate(kids, which, RNG.random((B, n, 6)), RNG.random((B, n, 6)), starts, lengths)
    changed = new != kids
    for b in range(B):
        assert len(set(which[b].tolist())) == n
        others = np.setdiff1d(np.arange(I), which[b])
        assert not changed[b, others].any()
        for i in which[b]:
            per_block = [changed[b, i, lay.block(blk)].sum() for blk in BLOCKS]
            assert per_block == [1] * 6
    assert new.min() >= 0 and new.max() <= 1


def test_selection_keeps_exactly_the_specified_ranks():
    assert [list(r) for r in rank_slices(100, (0.4, 0.4, 0.2))] == [
        list(range(40)),
        list(range(66, 106)),
        list(range(180, 200)),
    ]
    I = 30
    fitness = RNG.permutation(2 * I).astype(float)[None]  # distinct values: rank k has value 2I-1-k
    genes = fitness[..., None] * np.ones((1, 2 * I, 4))
    kept, kept_fit = op.select(genes, fitness, op.survivor_ranks(I, (0.4, 0.4, 0.2)))
    ranks = (2 * I - 1 - kept_fit[0]).astype(int)
    assert ranks.tolist() == list(range(12)) + list(range(20, 32)) + list(range(54, 60))
    assert np.array_equal(kept[0, :, 0], kept_fit[0])


def test_bad_config_is_refused_with_the_option_name():
    with pytest.raises(ConfigError, match="population"):
        GAConfig(population=7)
    with pytest.raises(ConfigError, match="tau_max"):
        GAConfig(tau_max=1.5)


@pytest.mark.parametrize("scheme", ["com", "2d-2uav"])
def test_initial_population_is_feasible_by_the_reference(scheme):
    sc = Scenario.preset("reference", T=5.0)
    cfg = GAConfig(population=30)
    batch = build_batch([sc], [0], scheme, 5.0, cfg.tau_max)
    eng = NumpyEngine(batch, cfg)
    eng.initialise()
    assert np.all(eng.init_draws >= cfg.population)
    q, tau, Pu, Ps = decode(eng.genes, batch.bounds, batch.layout)
    run_sc = batch.runs[0].scheme.scenario
    ev = evaluate(
        run_sc, np.swapaxes(q, 0, 1), np.swapaxes(tau, 0, 1), np.swapaxes(Pu, 0, 1), np.swapaxes(Ps, 0, 1)
    )
    for k in GA_HARD:
        assert ev.constraints[k].all(), k
    np.testing.assert_allclose(ev.fitness.T, eng.fitness, rtol=1e-12)
    assert np.all(np.diff(eng.fitness, axis=1) <= 0)  # stored best first
    if scheme == "2d-2uav":
        assert np.all(q[..., 2] == 5.0)
        assert np.all(Pu == batch.runs[0].scheme.Pu) and np.all(Ps == batch.runs[0].scheme.Ps)


def test_waypoint_sampler_meets_speed_box_and_reach():
    sc = Scenario.preset("reference", T=5.0, Vmax=4.5)  # tight: 2.25 m per slot, 20 m to fly in 10 slots
    batch = build_batch([sc], [0], "com", 5.0, 1.0)
    N = sc.N
    q_in = op.sample_waypoints(RNG.random((2, 50)), RNG.random((2, 50, N - 1, 3)), batch.bounds, N)
    q = np.concatenate(
        [
            np.broadcast_to(batch.bounds.qI[:, None, None], (2, 50, 1, 3)),
            q_in,
            np.broadcast_to(batch.bounds.qF[:, None, None], (2, 50, 1, 3)),
        ],
        axis=2,
    )
    D = np.linalg.norm(np.diff(q, axis=2), axis=-1)
    assert D.max() <= sc.step_max
    assert np.all(q >= np.array(sc.box_lo)) and np.all(q <= np.array(sc.box_hi))
