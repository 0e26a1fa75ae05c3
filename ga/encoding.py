r"""The genome of one UAV and its linear decoding (paper Section IV; MODEL.md section 9 "GA gene scaling").

A genome is ``G = 3 (N-1) + 3 N`` genes in [0, 1], in six blocks:
``x, y, z`` of waypoints 1..N-1 (end points q[0] = qI, q[N] = qF are pinned, (29g), not genes),
then ``tau, Pu, Ps`` of slots 1..N. Decoding is linear:

- ``q[n] = box_lo + g (box_hi - box_lo)``  (the flight box; a scheme may pin z at H),
- ``tau = g tau_max``, ``Pu = g Pu_max``, ``Ps = g min(Ps_max, P_max - Pu)``  ((29e), (29h)),

so every decoded power and ratio is inside its bounds by construction. Schemes with fixed
altitude or powers (``2d-2uav``) decode those blocks to the fixed values and never evolve them.
"""

from __future__ import annotations

from dataclasses import dataclass, fields

import numpy as np

from skycache.schemes import Scheme

BLOCKS = ("x", "y", "z", "tau", "Pu", "Ps")


@dataclass(frozen=True)
class GeneLayout:
    """Where each block lives in a genome of a scenario with ``N`` slots."""

    N: int

    @property
    def size(self) -> int:
        """Genes per genome, ``G = 3 (N-1) + 3 N``."""
        return 3 * (self.N - 1) + 3 * self.N

    def block(self, name: str) -> slice:
        """The gene slice of block ``name`` (one of :data:`BLOCKS`)."""
        starts, lengths = self.starts_lengths()
        k = BLOCKS.index(name)
        return slice(int(starts[k]), int(starts[k] + lengths[k]))

    def starts_lengths(self) -> tuple[np.ndarray, np.ndarray]:
        """(6,) start index and (6,) length of every block, in :data:`BLOCKS` order."""
        lengths = np.array([self.N - 1] * 3 + [self.N] * 3)
        return np.cumsum(lengths) - lengths, lengths


@dataclass(frozen=True)
class Bounds:
    """Decoding constants of B populations (one UAV of one scheme-applied scenario each).

    ``lo, span (B, 3)`` [m] sampling/decoding box (span 0 in z for a pinned altitude), ``qI, qF (B, 3)``
    [m], ``Pu_max, Ps_max, P_max (B,)`` [W], ``Pu_fixed, Ps_fixed (B,)`` [W] (NaN: evolved),
    ``tau_max`` [-], ``step_max (B,)`` [m] = Vmax dt.
    """

    lo: np.ndarray
    span: np.ndarray
    qI: np.ndarray
    qF: np.ndarray
    Pu_max: np.ndarray
    Ps_max: np.ndarray
    P_max: np.ndarray
    Pu_fixed: np.ndarray
    Ps_fixed: np.ndarray
    step_max: np.ndarray
    tau_max: float

    def take(self, idx: np.ndarray) -> Bounds:
        """The bounds of populations ``idx`` only."""
        return Bounds(
            *(getattr(self, f.name)[idx] for f in fields(self) if f.name != "tau_max"), tau_max=self.tau_max
        )


def bounds_for(entries: list[tuple[Scheme, int]], tau_max: float) -> Bounds:
    """:class:`Bounds` of the populations ``(scheme, uav index)``, in that order."""
    rows = []
    for scheme, m in entries:
        sc = scheme.scenario
        lo, hi = np.array(sc.box_lo, float), np.array(sc.box_hi, float)
        if scheme.altitude is not None:
            lo[2] = hi[2] = scheme.altitude
        nan = float("nan")
        rows.append(
            (
                lo,
                hi - lo,
                sc.qI_array[m],
                sc.qF_array[m],
                sc.Pu_max,
                sc.Ps_max,
                sc.P_max,
                nan if scheme.Pu is None else scheme.Pu,
                nan if scheme.Ps is None else scheme.Ps,
                sc.step_max,
            )
        )
    cols = list(zip(*rows))
    stack = [np.array(c, dtype=float) for c in cols]
    return Bounds(*stack, tau_max=float(tau_max))


def decode(genes: np.ndarray, bounds: Bounds, layout: GeneLayout) -> tuple[np.ndarray, ...]:
    """Genes ``(B, P, G)`` -> ``q (B, P, N+1, 3)`` [m], ``tau, Pu, Ps (B, P, N)`` (float64).

    Population ``b`` uses row ``b`` of ``bounds``; end points are pinned (29g).
    """
    B, P, _ = genes.shape
    N = layout.N
    q = np.empty((B, P, N + 1, 3))
    q[:, :, 0] = bounds.qI[:, None]
    q[:, :, N] = bounds.qF[:, None]
    for axis, name in enumerate("xyz"):
        g = genes[:, :, layout.block(name)]
        q[:, :, 1:N, axis] = bounds.lo[:, None, None, axis] + g * bounds.span[:, None, None, axis]
    tau = genes[:, :, layout.block("tau")] * bounds.tau_max
    fixed = np.isfinite(bounds.Pu_fixed)[:, None, None]
    Pu = np.where(
        fixed, bounds.Pu_fixed[:, None, None], genes[:, :, layout.block("Pu")] * bounds.Pu_max[:, None, None]
    )
    Ps_cap = np.minimum(bounds.Ps_max[:, None, None], bounds.P_max[:, None, None] - Pu)
    Ps = np.where(fixed, bounds.Ps_fixed[:, None, None], genes[:, :, layout.block("Ps")] * Ps_cap)
    return q, tau, Pu, Ps


def encode_waypoints(q_inner: np.ndarray, bounds: Bounds) -> np.ndarray:
    """Inverse of the position decoding: waypoints 1..N-1 ``(B, P, N-1, 3)`` -> genes ``(B, P, 3 (N-1))``.

    A pinned axis (span 0) encodes to 0.
    """
    span = bounds.span[:, None, None, :]
    g = np.where(span > 0, (q_inner - bounds.lo[:, None, None, :]) / np.where(span > 0, span, 1.0), 0.0)
    g = np.clip(g, 0.0, 1.0)
    return np.concatenate([g[..., 0], g[..., 1], g[..., 2]], axis=-1)
