"""Cost model of the direct NLP: time and peak memory of a solve, estimated before it runs.

Measured on the project's 2-core CPU (docs/nlp.md, "Where the time goes" and "Units of the decision
vector") for the ``banded`` formulation: a start costs about ``ITERATIONS_PER_START x sqrt(N)`` IPOPT
iterations of about ``SECONDS_PER_ITERATION_SLOT x N`` CPU seconds each (a banded KKT factorisation
and the function evaluations are O(N) per iteration), so about ``c N^1.5`` per start; solved first on
the coarse grid (``NLPConfig.coarse_slots``), a start costs a start of the coarse grid plus about
``REFINE_ITERATIONS`` iterations at N, so about ``c N``; building the solver (CasADi's symbolic
derivatives) costs about ``BUILD_SECONDS_PER_SLOT x N``, once for N and once for the coarse grid. The ``cumulative`` formulation
factors a dense lower-triangular Jacobian: its per-iteration cost is taken as O(N^2).
Memory: the Python process with CasADi loaded plus an O(N) KKT system (O(N^2) for ``cumulative``).
The figures are CPU seconds of one core without other load; a loaded machine's wall time is
longer.
"""

from __future__ import annotations

from dataclasses import dataclass

from skycache.nlp.config import NLPConfig
from skycache.nlp.starts import generated_paths, start_powers
from skycache.schemes import Scheme

ITERATIONS_PER_START = 18.0
"""IPOPT iterations of one start per square root of the slot count (whole solves, reference preset: 74,
112, 248, 312 iterations per start at N = 40, 100, 200, 400, that is 11.7-17.5 sqrt(N); the upper end)."""
REFINE_ITERATIONS = 80.0
"""IPOPT iterations of a start prolonged from the coarse grid at N slots (whole solves, reference preset,
``coarse_slots`` 40: 40-75 per start at N = 100, 200, 400; the upper end, a little more)."""
SECONDS_PER_ITERATION = 2.5e-4
SECONDS_PER_ITERATION_SLOT = 2.6e-5
"""CPU seconds of one IPOPT iteration, ``SECONDS_PER_ITERATION + SECONDS_PER_ITERATION_SLOT x N``
(``banded``; measured 1.34, 2.75, 5.37 ms at N = 40, 100, 200)."""
BUILD_SECONDS_PER_SLOT = 2.2e-3
"""CPU seconds to build the solver per slot (CasADi's exact Hessian), once per N in a process
(measured 0.08, 0.20, 0.43 s at N = 40, 100, 200)."""
BASE_BYTES = 100 * 2**20
"""Resident memory of a process with skycache, numpy, scipy and CasADi loaded [bytes] (measured 107 MiB
at N = 40)."""
BYTES_PER_SLOT = 170 * 2**10
"""Peak memory per slot of the ``banded`` solver (KKT factors, CasADi work arrays) [bytes] (peak
resident 107, 116, 133 MiB at N = 40, 100, 200)."""


@dataclass(frozen=True)
class Estimate:
    """An estimated run: ``seconds`` (CPU of one core, no other load), ``peak_bytes`` and what it counts."""

    seconds: float
    peak_bytes: int
    detail: str

    def line(self) -> str:
        """The line ``solve --dry-run`` prints of it."""
        return (
            f"estimate: ~{self.seconds:.3g} s of CPU on one core without other load, peak memory "
            f"~{self.peak_bytes / 2**20:.0f} MiB; {self.detail}"
        )


def iteration_seconds(N: int, formulation: str = "banded") -> float:
    """Estimated CPU seconds of one IPOPT iteration for one UAV of N slots."""
    per_iteration = SECONDS_PER_ITERATION + SECONDS_PER_ITERATION_SLOT * N
    if formulation == "cumulative":
        per_iteration *= max(1.0, N / 40.0)  # the dense triangle: O(N^2) per iteration
    return per_iteration


def start_seconds(N: int, formulation: str = "banded", coarse: int | None = None) -> float:
    """Estimated CPU seconds of one IPOPT start for one UAV of N slots; ``coarse``: the slot count of
    the coarse grid it is solved on first (``NLPConfig.coarse_for``), else None."""
    if coarse is None:
        return ITERATIONS_PER_START * N**0.5 * iteration_seconds(N, formulation)
    return start_seconds(coarse, formulation) + REFINE_ITERATIONS * iteration_seconds(N, formulation)


def estimate(scheme: Scheme, config: NLPConfig | None = None, extra_starts: int = 0) -> Estimate:
    """Estimated time and peak memory of :func:`skycache.nlp.solve` on ``scheme`` (module docstring).

    Every generated start of every UAV is counted (``config.max_starts`` caps them; the stall rule
    ``stall_starts`` can only make a run shorter), plus ``extra_starts`` per UAV (user starts).
    """
    config = config or NLPConfig()
    sc = scheme.scenario
    N, M = sc.N, sc.M
    splits = len(start_powers(scheme, N, config.powers))
    starts = [len(generated_paths(scheme, m, config)) * splits + extra_starts for m in range(M)]
    if config.max_starts is not None:
        starts = [min(k, config.max_starts) for k in starts]
    total = sum(starts)
    coarse = config.coarse_for(N)
    each = start_seconds(N, config.formulation, coarse)
    seconds = BUILD_SECONDS_PER_SLOT * (N + (coarse or 0)) + total * each
    per_slot = BYTES_PER_SLOT * (N if config.formulation == "cumulative" else 1)
    peak = BASE_BYTES + per_slot * N
    detail = (
        f"{total} IPOPT starts ({', '.join(map(str, starts))} per UAV) of N = {N} slots, "
        f"{config.formulation} formulation, "
        + ("" if coarse is None else f"each solved first on {coarse} slots, ")
        + f"~{each:.2g} s each"
    )
    return Estimate(seconds=seconds, peak_bytes=int(peak), detail=detail)


def estimate_line(scheme: Scheme, config: NLPConfig | None, backend: str) -> str:
    """The NLP's ``solve --dry-run`` line (its registry entry's ``estimate``): :func:`estimate`'s time and memory."""
    return estimate(scheme, config).line()
