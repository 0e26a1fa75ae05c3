"""The Engine protocol and the shared feasible initialisation with an injected evaluator."""

import dataclasses
import inspect

import numpy as np
import pytest

from skycache import Scenario
from skycache.errors import InfeasibleError
from skycache.ga.algorithm import ENGINES, make_engine
from skycache.ga.batch import build_batch
from skycache.ga.config import GAConfig
from skycache.ga.device_engine import DeviceEngine
from skycache.ga.engine import Engine
from skycache.ga.initialisation import initial_population
from skycache.kernels.numpy_backend import evaluate

SMALL = Scenario.preset("reference", T=5.0, S=10e6)
CFG = GAConfig(population=12, init_max_draws=120)
PROTOCOL_METHODS = ("initialise", "step", "run", "synchronize", "best_fitness", "freeze", "population")


def batch(seeds=(0, 3)):
    return build_batch([SMALL], list(seeds), "com", 5.0, CFG.tau_max)


def engine_device(backend, device):
    return "cpu" if backend == "numpy" else device


def rejecting(name):
    """The reference evaluation with hard constraint ``name`` failing for every point."""

    def evaluate_rejecting(sc, q, tau, Pu, Ps):
        ev = evaluate(sc, q, tau, Pu, Ps)
        return dataclasses.replace(
            ev, constraints={**ev.constraints, name: np.zeros_like(ev.constraints[name])}
        )

    return evaluate_rejecting


@pytest.mark.parametrize("backend", list(ENGINES))
def test_every_engine_satisfies_the_protocol(backend, device):
    eng = make_engine(backend, batch(), CFG, engine_device(backend, device))
    assert isinstance(eng, Engine) and eng.name == backend and eng.device == engine_device(backend, device)
    cls = type(eng)
    for method in PROTOCOL_METHODS:
        owner = next(c for c in cls.__mro__ if method in vars(c))
        assert owner is not Engine or method == "run", f"{cls.__name__}.{method} is the protocol's stub"
        assert list(inspect.signature(getattr(cls, method)).parameters) == list(
            inspect.signature(getattr(Engine, method)).parameters
        ), method
    assert (backend == "numpy") != issubclass(cls, DeviceEngine)
    eng.initialise()
    genes, fitness = eng.population()
    B, I = batch().B, CFG.population
    assert genes.shape == (B, I, batch().layout.size) and fitness.shape == (B, I)
    assert eng.init_draws.shape == (B,) and np.all(eng.init_draws >= I)
    np.testing.assert_allclose(eng.best_fitness(), fitness.max(axis=1), rtol=1e-6)


@pytest.mark.parametrize("backend", list(ENGINES))
def test_initialisation_uses_the_injected_evaluator(backend, device):
    """An evaluator that fails (29b) everywhere leaves no feasible candidate: the error names it."""
    eng = make_engine(backend, batch(), CFG, engine_device(backend, device), evaluate=rejecting("29b"))
    with pytest.raises(
        InfeasibleError,
        match=r"found 0 of I = 12 .* in 120 random draws; constraint '29b' fails "
        r"in 100% of draws",
    ):
        eng.initialise()


def test_injected_fitness_is_what_the_initial_population_is_ranked_by():
    """An evaluator rating every point by minus its reference fitness: the same feasible points are
    drawn (feasibility is the reference's), and they come sorted by the injected fitness."""

    def negated(sc, q, tau, Pu, Ps):
        ev = evaluate(sc, q, tau, Pu, Ps)
        return dataclasses.replace(ev, fitness=-ev.fitness)

    b = batch()
    genes, fitness, draws = initial_population(b, CFG)
    genes_neg, fitness_neg, draws_neg = initial_population(b, CFG, evaluate=negated)
    np.testing.assert_array_equal(draws, draws_neg)
    np.testing.assert_array_equal(genes_neg, genes[:, ::-1])  # distinct fitness: exactly reversed
    np.testing.assert_array_equal(fitness_neg, -fitness[:, ::-1])
    assert np.all(np.diff(fitness, axis=1) < 0) and np.all(fitness > 0)


def test_device_engines_start_from_the_shared_initial_population(device):
    """Warp and Taichi draw no population of their own: their parents are the float32 rounding of
    :func:`initial_population`'s, and the draws counted are the same."""
    b = batch()
    genes, _, draws = initial_population(b, CFG)
    for backend in ("warp", "taichi"):
        eng = make_engine(backend, b, CFG, device)
        eng.initialise()
        np.testing.assert_array_equal(eng.population()[0], genes.astype(np.float32).astype(np.float64))
        np.testing.assert_array_equal(eng.init_draws, draws)
