"""The device engines' random streams in numpy: the PCG hash of ``wp.rand_init`` / ``wp.randf``
(Jarzynski and Olano 2020), vectorised, so the numpy engine can draw the very numbers the Warp and
Taichi kernels draw (the sep-CMA-ES operator set does, :mod:`ga.operators_cma`).

All arithmetic is on ``uint32`` arrays and wraps modulo 2**32 as in the kernels.
"""

from __future__ import annotations

import numpy as np

TWO_PI = 2.0 * np.pi
TURN_BITS = 8
"""The device kernels take ``cos``, ``sin`` of ``2 pi u`` from a table of ``2^TURN_BITS`` angles (:func:`turn_table`)."""


def turn_table() -> np.ndarray:
    """``(2^TURN_BITS, 2)``: ``cos``, ``sin`` of ``2 pi j / 2^TURN_BITS``, the device kernels' coarse angles.

    A device kernel splits ``u = (state >> 8) / 2^24`` into its top :data:`TURN_BITS` bits (a row of this
    table) and the remaining 16 bits, a small angle ``d < 2 pi / 256`` (Taylor polynomials of degree 4 and
    5), and rotates: ``cos 2 pi u`` and ``sin 2 pi u`` within 1.2e-7 of the exact values, no libm call. This
    module's :func:`sample_normals` takes the exact values (float64), the reference of both.
    """
    angle = TWO_PI * np.arange(2**TURN_BITS) / 2**TURN_BITS
    return np.stack([np.cos(angle), np.sin(angle)], axis=1)


def rand_pcg(state: np.ndarray) -> np.ndarray:
    """PCG hash of 32-bit states (Warp's ``rand_pcg``)."""
    s = np.asarray(state, dtype=np.uint32)
    b = s * np.uint32(747796405) + np.uint32(2891336453)
    c = ((b >> ((b >> np.uint32(28)) + np.uint32(4))) ^ b) * np.uint32(277803737)
    return (c >> np.uint32(22)) ^ c


def rand_init(seed: np.ndarray, offset: np.ndarray) -> np.ndarray:
    """Stream start of ``(seed, offset)``, as ``wp.rand_init(seed, offset)`` (int32 arguments, wrapped)."""
    as_u32 = lambda v: np.asarray(v, dtype=np.int64).astype(np.uint32)
    return rand_pcg(as_u32(seed) + rand_pcg(as_u32(offset)))


def unit(state: np.ndarray) -> np.ndarray:
    """The U[0, 1) number of an advanced state, as ``wp.randf``: ``(state >> 8) / 2^24`` (exact in float32)."""
    return (state >> np.uint32(8)).astype(np.float64) * (1.0 / 16777216.0)


def sample_normals(seeds: np.ndarray, generation: int, I: int, G: int) -> np.ndarray:
    """Standard normal numbers ``z (B, I, G)`` of one generation, as the device engines draw them.

    Sample i of population b has the stream ``s = rand_init(seed_b, generation I + i)``; the gene pair
    k (genes 2k and 2k + 1) hashes ``t = rand_init(s, k)`` and advances it twice, ``u1 = randf``,
    ``u2 = randf``; Box-Muller with both outputs, ``r = sqrt(-2 ln(1 - u1))`` (``1 - u1`` lies in (0, 1],
    so the log is finite), ``z_2k = r cos(2 pi u2)``, ``z_2k+1 = r sin(2 pi u2)`` (independent standard
    normals; an odd G drops the last sine). One log, one square root, one hash chain and one angle per
    two genes.
    """
    P = (G + 1) // 2
    s = rand_init(np.asarray(seeds, dtype=np.int64)[:, None], generation * I + np.arange(I)[None, :])
    t = rand_init(s.astype(np.int64)[..., None], np.arange(P)[None, None, :])
    a = rand_pcg(t)
    u1, u2 = unit(a), unit(rand_pcg(a))
    r, angle = np.sqrt(-2.0 * np.log(1.0 - u1)), TWO_PI * u2
    z = np.stack([r * np.cos(angle), r * np.sin(angle)], axis=-1)
    return z.reshape(*z.shape[:-2], 2 * P)[..., :G]
