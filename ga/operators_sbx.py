"""SBX + polynomial mutation, the ``"sbx"`` operator set (numpy engine): a real-coded GA in the manner of NSGA-II.

A generation: I parents by binary tournaments on Deb's feasibility key (:mod:`ga.operators_feasibility`),
paired in draw order; each pair is recombined with probability :data:`CROSSOVER_RATE` by bounded
simulated binary crossover (SBX, distribution index :data:`ETA_C`; Deb and Agrawal 1995, "Simulated
Binary Crossover for Continuous Search Space", Complex Systems 9; bounded form of Deb and Goyal 1996),
each gene with probability 1/2; every child gene is then mutated with probability 1/n by bounded
polynomial mutation (index :data:`ETA_M`; Deb 2001, "Multi-Objective Optimization using Evolutionary
Algorithms", section 4.2). Survivors: the I best of parents and children by the key (elitism).
Genes live in [0, 1]; every function works over the leading population axis B and takes its randomness
as arrays of U(0, 1) numbers.
"""

from __future__ import annotations

import numpy as np

ETA_C = 15.0
"""SBX distribution index: children land near their parents, spread ~ 1/(eta + 1) of the parents' gap."""
ETA_M = 20.0
"""Polynomial-mutation distribution index."""
CROSSOVER_RATE = 0.9
"""Probability that a pair is recombined (otherwise its children are copies of the parents)."""


def tournament(keys: np.ndarray, u_a: np.ndarray, u_b: np.ndarray) -> np.ndarray:
    """Binary tournaments: indices ``(B, k)`` of the better (larger key, ``a`` on ties) of two uniform draws."""
    n = keys.shape[1]
    a = np.minimum((u_a * n).astype(np.int64), n - 1)
    b = np.minimum((u_b * n).astype(np.int64), n - 1)
    better_a = np.take_along_axis(keys, a, axis=1) >= np.take_along_axis(keys, b, axis=1)
    return np.where(better_a, a, b)


def spread_factor(beta: np.ndarray, u: np.ndarray, eta: float) -> np.ndarray:
    """Bounded SBX spread ``beta_q`` for a child whose side reaches ``beta`` (>= 1) parent gaps to the bound."""
    alpha = 2.0 - beta ** -(eta + 1.0)
    e = 1.0 / (eta + 1.0)
    return np.where(u <= 1.0 / alpha, (u * alpha) ** e, (1.0 / (2.0 - u * alpha)) ** e)


def sbx(
    p1: np.ndarray,
    p2: np.ndarray,
    u_pair: np.ndarray,
    u_gene: np.ndarray,
    u_beta: np.ndarray,
    u_swap: np.ndarray,
    eta: float = ETA_C,
    rate: float = CROSSOVER_RATE,
) -> tuple[np.ndarray, np.ndarray]:
    """Bounded SBX of parents ``p1, p2 (B, h, G)`` in [0, 1].

    ``u_pair (B, h)`` decides the pair (recombined when < ``rate``), ``u_gene``, ``u_beta``, ``u_swap
    (B, h, G)`` per gene: recombined when < 1/2 and the parents differ, the spread draw, and whether the
    two children swap. With ``y1 <= y2``: ``c1 = (y1 + y2 - bq(1 + 2 y1 / d) d) / 2``,
    ``c2 = (y1 + y2 + bq(1 + 2 (1 - y2) / d) d) / 2``, ``d = y2 - y1``, both clipped to [0, 1].
    """
    y1, y2 = np.minimum(p1, p2), np.maximum(p1, p2)
    gap = y2 - y1
    d = np.maximum(gap, 1e-14)
    c1 = np.clip(0.5 * (y1 + y2 - spread_factor(1.0 + 2.0 * y1 / d, u_beta, eta) * d), 0.0, 1.0)
    c2 = np.clip(0.5 * (y1 + y2 + spread_factor(1.0 + 2.0 * (1.0 - y2) / d, u_beta, eta) * d), 0.0, 1.0)
    swap = u_swap < 0.5
    c1, c2 = np.where(swap, c2, c1), np.where(swap, c1, c2)
    do = (u_pair[..., None] < rate) & (u_gene < 0.5) & (gap > 1e-14)
    return np.where(do, c1, p1), np.where(do, c2, p2)


def polynomial_mutation(
    y: np.ndarray, u_do: np.ndarray, u: np.ndarray, rate: float, eta: float = ETA_M
) -> np.ndarray:
    """Bounded polynomial mutation of genes ``y`` in [0, 1]: a gene with ``u_do < rate`` moves by
    ``dq = (2u + (1 - 2u)(1 - y)^(eta+1))^(1/(eta+1)) - 1`` (u < 1/2, downwards) or
    ``1 - (2(1 - u) + 2(u - 1/2) y^(eta+1))^(1/(eta+1))`` (upwards), clipped to [0, 1]."""
    e = 1.0 / (eta + 1.0)
    down = (2.0 * u + (1.0 - 2.0 * u) * (1.0 - y) ** (eta + 1.0)) ** e - 1.0
    up = 1.0 - (np.maximum(2.0 * (1.0 - u) + 2.0 * (u - 0.5) * y ** (eta + 1.0), 0.0)) ** e
    moved = np.clip(y + np.where(u < 0.5, down, up), 0.0, 1.0)
    return np.where(u_do < rate, moved, y)
