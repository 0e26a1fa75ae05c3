"""Differential evolution, the ``"de"`` operator set (numpy engine): DE/rand/1/bin with one-to-one survival.

Each individual i gets a trial ``v = x_r0 + F (x_r1 - x_r2)`` (r0, r1, r2 distinct and different from i),
crossed over binomially with ``x_i`` (each gene from ``v`` with probability :data:`CR`, one random gene
always), clipped to [0, 1]; the trial replaces ``x_i`` when its feasibility key is larger (Deb's rules,
:mod:`ga.operators_feasibility`). Storn and Price 1997, "Differential Evolution - A Simple and Efficient
Heuristic for Global Optimization over Continuous Spaces", J. Global Optim. 11. Every function works over
the leading population axis B and takes its randomness as arrays of U(0, 1) numbers.
"""

from __future__ import annotations

import numpy as np

F = 0.5
"""Differential weight."""
CR = 0.9
"""Binomial crossover rate."""


def donors(u0: np.ndarray, u1: np.ndarray, u2: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Indices ``r0, r1, r2 (B, I)``, pairwise distinct and different from their row's own index i.

    ``r0`` is uniform over the I - 1 others, ``r1`` over the I - 2 left, ``r2`` over the I - 3 left
    (each drawn from the remaining ranks and shifted past the ones taken, in increasing order).
    """
    I = u0.shape[1]
    taken = [np.broadcast_to(np.arange(I), u0.shape)]
    out = []
    for k, u in enumerate((u0, u1, u2)):
        r = np.minimum((u * (I - 1 - k)).astype(np.int64), I - 2 - k)
        for t in np.sort(np.stack(taken), axis=0):
            r = r + (r >= t)
        taken.append(r)
        out.append(r)
    return out[0], out[1], out[2]


def trials(
    genes: np.ndarray,
    r0: np.ndarray,
    r1: np.ndarray,
    r2: np.ndarray,
    u_cross: np.ndarray,
    u_first: np.ndarray,
    mask: np.ndarray,
    weight: float = F,
    rate: float = CR,
) -> np.ndarray:
    """DE/rand/1/bin trials of ``genes (B, I, G)``: ``u_cross (B, I, G)`` picks the genes taken from the mutant,
    ``u_first (B, I)`` the evolved gene always taken; ``mask (G,)`` the evolved genes. Clipped to [0, 1]."""
    take = lambda r: np.take_along_axis(genes, r[..., None], axis=1)
    mutant = take(r0) + weight * (take(r1) - take(r2))
    evolved = np.flatnonzero(mask)
    first = evolved[np.minimum((u_first * evolved.size).astype(np.int64), evolved.size - 1)]
    cross = ((u_cross < rate) | (np.arange(genes.shape[2]) == first[..., None])) & mask
    return np.clip(np.where(cross, mutant, genes), 0.0, 1.0)
