"""The device-to-device copy bandwidth of a CUDA device: the practical roofline for the kernels.

The kernel targets are stated as a fraction of this number measured in the same run, since the
datasheet peak (H100 SXM 3.35 TB/s, H200 4.8 TB/s) is not reachable by any kernel.
"""

from __future__ import annotations

import time

BYTES_PER_SLOT_EVAL = 24
"""Bytes one slot evaluation reads: x, y, z, tau, Pu, Ps in float32 (the kernels' roofline model)."""


def device_copy_bandwidth(device: str = "cuda", nbytes: int = 1 << 30, repeats: int = 20) -> float:
    """Bytes per second moved by ``wp.copy`` between two device buffers, counting read + write.

    Parameters
    ----------
    device : Warp device name ("cuda", "cuda:0")
    nbytes : size of each buffer [byte]
    repeats : timed copies (after two warm-up copies)
    """
    import warp as wp

    wp.init()
    n = nbytes // 4
    src = wp.zeros(n, dtype=wp.float32, device=device)
    dst = wp.empty(n, dtype=wp.float32, device=device)
    for _ in range(2):
        wp.copy(dst, src)
    wp.synchronize_device(device)
    t0 = time.perf_counter()
    for _ in range(repeats):
        wp.copy(dst, src)
    wp.synchronize_device(device)
    seconds = (time.perf_counter() - t0) / repeats
    return 2.0 * n * 4 / seconds


def roofline_fraction(slot_evals_per_s: float, copy_bytes_per_s: float) -> float:
    """Fraction of the copy bandwidth a kernel reaches at ``BYTES_PER_SLOT_EVAL`` bytes per slot-eval."""
    return slot_evals_per_s * BYTES_PER_SLOT_EVAL / copy_bytes_per_s
