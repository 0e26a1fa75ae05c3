"""``skycache solve --dry-run``: what a solve would run, with its estimated time and memory, solving nothing.

The estimate line is the solver registry entry's (``SolverEntry.estimate``): the cost models of the NLP
(:func:`skycache.nlp.estimate.estimate`) and of the portfolio (:func:`skycache.portfolio.estimate`), the
memory of the GA's and BCD's guards (:mod:`skycache.ga.limits`, :mod:`skycache.bcd.limits`); DRL has no
cost model and says so.
"""

from __future__ import annotations

from skycache.memory import available_memory
from skycache.schemes import Scheme
from skycache.solvers import SolverEntry


def dry_run_lines(entry: SolverEntry, scheme: Scheme, config, backend: str, device: str) -> list[str]:
    """The lines ``--dry-run`` prints: the run (solver, target, scheme, sizes), the estimate, the memory available."""
    sc = scheme.scenario
    run = (
        f"would run: {entry.name} on {backend}/{device}, scheme {scheme.name}, M = {sc.M} UAVs, "
        f"N = {sc.N} slots (T = {sc.T:g} s, dt = {sc.dt:g} s)"
    )
    lines = [run, entry.estimate_line(scheme, config, backend)]
    available = available_memory()
    if available is not None:
        lines.append(f"memory available now: {available / 2**30:.3g} GiB")
    return lines
