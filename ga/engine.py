"""What every GA engine provides (:class:`Engine`): ``ga.numpy_engine``, ``ga.warp_engine``, ``ga.taichi_engine``.

An engine owns the B populations of a :class:`~skycache.ga.batch.GABatch`; the driver
(:mod:`ga.algorithm`) owns the stopping rules and the bookkeeping. Engines are built as
``cls(batch, config, device, evaluate=...)`` (:func:`ga.algorithm.make_engine`): ``evaluate`` is the
float64 model that draws the feasible initial population (:mod:`ga.initialisation`).
"""

from __future__ import annotations

from typing import Protocol, runtime_checkable

import numpy as np


@runtime_checkable
class Engine(Protocol):
    """The B populations of a batch and one method per phase of the paper's GA (Section IV).

    ``name`` is the backend ("numpy", "warp", "taichi"), ``device`` "cpu" or "cuda", ``init_draws (B,)``
    int64 the candidates each population drew to find I feasible ones. The engines subclass it.

    Methods
    -------
    initialise()        fill every population with I individuals that meet every hard constraint (MODEL.md 6)
    step()              one generation: pairs, crossover, mutation, offspring fitness, survivor selection
    run(generations)    that many generations (device engines: launches only, no host copy); inherited
    synchronize()       wait for every launch (for timing)
    best_fitness()      best fitness [bit] of every population, ``(B,)``
    freeze(pops)        stop evolving populations ``pops``; the others go on unchanged
    population()        genes ``(B, I, G)`` float64 in [0, 1] and fitness ``(B, I)`` [bit], best first
    """

    name: str
    device: str
    init_draws: np.ndarray

    def initialise(self) -> None: ...
    def step(self) -> None: ...
    def synchronize(self) -> None: ...
    def best_fitness(self) -> np.ndarray: ...
    def freeze(self, pops: range | np.ndarray) -> None: ...
    def population(self) -> tuple[np.ndarray, np.ndarray]: ...

    def run(self, generations: int) -> None:
        """``generations`` generations."""
        for _ in range(generations):
            self.step()
