"""The GA operators of the paper (Section IV, ``published.toml [ga_settings]``) as free functions.

Every function works over the leading population axes ``(B, ...)`` and takes its randomness as
arrays of U(0, 1) numbers, so the numpy, Warp and Taichi engines implement the same arithmetic
and a batch of populations is one vectorised call. Fitness is maximised.
"""

from __future__ import annotations

import numpy as np

from skycache.ga.config import GAConfig, rank_slices
from skycache.ga.encoding import Bounds

STEP_SAFETY = 1.0 - 1e-5
"""Initial steps are at most ``STEP_SAFETY * Vmax dt``, inside the float32 engines' guard band on (29f)
(:data:`ga.device_data.GUARD`), so every initial individual is feasible on every engine."""


# ---------------------------------------------------------------------- initialisation
def step_caps(u_cap: np.ndarray, bounds: Bounds, N: int) -> np.ndarray:
    """Per-individual step cap ``s = d_min + (L - d_min) u^2`` [m], ``u_cap (B, P)`` -> ``(B, P)``.

    ``L = Vmax dt`` (29f, times :data:`STEP_SAFETY`) and ``d_min = ||qF - qI|| / N`` (the shortest cap
    that still reaches qF). Flight energy grows like ``D^3`` (9), so an initial population of only
    long random steps is rarely energy-feasible (29d); drawing the cap spreads the individuals
    from near-straight slow flights to agile ones.
    """
    L = bounds.step_max * STEP_SAFETY
    d_min = np.minimum(np.linalg.norm(bounds.qF - bounds.qI, axis=-1) / N * (1.0 + 1e-6), L)
    return d_min[:, None] + (L - d_min)[:, None] * u_cap**2


def sample_waypoints(u_cap: np.ndarray, u_ball: np.ndarray, bounds: Bounds, N: int) -> np.ndarray:
    """Random feasible waypoints 1..N-1 for ``P`` individuals of each of ``B`` populations.

    With the individual's step cap ``s`` (:func:`step_caps`), waypoint n is drawn uniformly in the
    ball of radius ``s`` around waypoint n-1 (29f) and projected onto the flight box (a
    projection onto a convex set containing q[n-1] keeps the step <= s). It is then pulled towards
    ``c = q[n-1] + min(1, s/d) (qF - q[n-1])`` until qF is reachable in the remaining ``N-n``
    steps (ball, reach ball and box are convex and contain c), so every trajectory meets (29f),
    (29g) and the box by construction. A pinned altitude (span 0) stays pinned.

    Parameters
    ----------
    u_cap : (B, P) and u_ball : (B, P, N-1, 3) U(0,1) numbers
    Returns
    -------
    q_inner : (B, P, N-1, 3) [m]
    """
    cap = step_caps(u_cap, bounds, N)
    lo, hi = bounds.lo[:, None, :], (bounds.lo + bounds.span)[:, None, :]
    qF = bounds.qF[:, None, :]
    prev = np.broadcast_to(bounds.qI[:, None, :], cap.shape + (3,))
    out = np.empty(u_ball.shape)
    for n in range(1, N):
        u = u_ball[:, :, n - 1]
        z = 2.0 * u[..., 0] - 1.0
        phi = 2.0 * np.pi * u[..., 1]
        r = cap * np.cbrt(u[..., 2])
        ring = np.sqrt(np.maximum(1.0 - z * z, 0.0))
        p = prev + r[..., None] * np.stack([ring * np.cos(phi), ring * np.sin(phi), z], axis=-1)
        p = np.clip(p, lo, hi)
        out[:, :, n - 1] = p = pull_into_reach(prev, p, qF, cap, (N - n) * cap)
        prev = p
    return out


def pull_into_reach(
    prev: np.ndarray, p: np.ndarray, qF: np.ndarray, L: np.ndarray, reach: np.ndarray
) -> np.ndarray:
    """Move ``p`` along the segment to ``c`` (a point within ``L`` of ``prev`` and ``reach`` of qF)
    just far enough that ``||p - qF|| <= reach``; points already in reach are kept."""
    to_end = qF - prev
    d = np.linalg.norm(to_end, axis=-1)
    c = prev + (np.minimum(1.0, L / np.maximum(d, 1e-300)))[..., None] * to_end
    a, v = c - qF, p - c
    av, vv, aa = (a * v).sum(-1), (v * v).sum(-1), (a * a).sum(-1)
    disc = np.maximum(av * av - vv * (aa - reach * reach), 0.0)
    t = np.clip((-av + np.sqrt(disc)) / np.maximum(vv, 1e-300), 0.0, 1.0)
    far = np.linalg.norm(p - qF, axis=-1) > reach
    return np.where(far[..., None], c + t[..., None] * v, p)


# ---------------------------------------------------------------------- variation
def draw_pairs(u_father: np.ndarray, u_mother: np.ndarray, I: int) -> tuple[np.ndarray, np.ndarray]:
    """Parent indices of ``I/2`` pairs drawn uniformly, the two of a pair distinct: ``(B, I/2)`` each."""
    father = np.minimum((u_father * I).astype(np.int64), I - 1)
    mother = (father + 1 + np.minimum((u_mother * (I - 1)).astype(np.int64), I - 2)) % I
    return father, mother


def crossover(genes: np.ndarray, father: np.ndarray, mother: np.ndarray, u: np.ndarray) -> np.ndarray:
    """Arithmetic crossover, one ``u ~ U(0,1)`` per pair: ``c1 = u f + (1-u) m``, ``c2 = (1-u) f + u m``.

    ``genes (B, I, G)``, ``father, mother, u (B, I/2)`` -> offspring ``(B, I, G)``: children of pair
    k at rows 2k and 2k+1. Children are convex combinations, so they stay in [0, 1].
    """
    f = np.take_along_axis(genes, father[..., None], axis=1)
    m = np.take_along_axis(genes, mother[..., None], axis=1)
    w = u[..., None]
    kids = np.empty((genes.shape[0], 2 * father.shape[1], genes.shape[2]), dtype=genes.dtype)
    kids[:, 0::2] = w * f + (1.0 - w) * m
    kids[:, 1::2] = (1.0 - w) * f + w * m
    return kids


def mutants(u_keys: np.ndarray, count: int) -> np.ndarray:
    """Indices ``(B, count)`` of the distinct offspring to mutate: the ``count`` smallest keys."""
    return np.argsort(u_keys, axis=-1, kind="stable")[:, :count]


def mutate(
    offspring: np.ndarray,
    which: np.ndarray,
    u_pos: np.ndarray,
    u_val: np.ndarray,
    starts: np.ndarray,
    lengths: np.ndarray,
) -> np.ndarray:
    """Replacement mutation: in each offspring ``which (B, n)``, one gene of every block is redrawn.

    ``u_pos, u_val (B, n, nb)`` pick the gene inside block j (``starts[j] + floor(u lengths[j])``)
    and its new value ``u_val`` in [0, 1]. Returns a mutated copy of ``offspring (B, I, G)``.
    """
    out = offspring.copy()
    pos = starts + np.minimum((u_pos * lengths).astype(np.int64), lengths - 1)  # (B, n, nb)
    b = np.arange(out.shape[0])[:, None, None]
    out[b, which[..., None], pos] = u_val
    return out


def evolved_mask(G: int, starts: np.ndarray, lengths: np.ndarray) -> np.ndarray:
    """``(G,)`` bool: the genes of the evolved blocks ``starts, lengths`` (:meth:`ga.batch.GABatch.evolved_starts_lengths`)."""
    mask = np.zeros(G, dtype=bool)
    for s, n in zip(starts, lengths):
        mask[s : s + n] = True
    return mask


# ---------------------------------------------------------------------- selection
def survivor_ranks(I: int, split: tuple[float, float, float]) -> np.ndarray:
    """The ranks kept from the 2I sorted parents+offspring (see :func:`ga.config.rank_slices`)."""
    return np.concatenate([np.asarray(r) for r in rank_slices(I, split)])


def kept_ranks(config: GAConfig) -> np.ndarray:
    """The survivor ranks of the configured operator set: the paper's slices (:func:`survivor_ranks`) for
    ``"paper"``, the I best for the elitist sets."""
    I = config.population
    return survivor_ranks(I, config.selection) if config.operators == "paper" else np.arange(I)


def select(genes: np.ndarray, fitness: np.ndarray, ranks: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Survivor selection: sort ``genes (B, 2I, G)`` by ``fitness (B, 2I)`` descending (stable) and keep
    the rows at ``ranks``; returns survivors ``(B, I, G)`` and their fitness, best first."""
    order = np.argsort(-fitness, axis=-1, kind="stable")[:, ranks]
    return np.take_along_axis(genes, order[..., None], axis=1), np.take_along_axis(fitness, order, axis=1)
