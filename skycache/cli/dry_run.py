"""``skycache solve --dry-run``: what a solve would run, with its estimated time and memory, solving nothing.

The estimates are the cost models of the NLP (:func:`skycache.nlp.estimate.estimate`) and of the
portfolio (:func:`skycache.portfolio.estimate`); the GA's memory is its guard's
(:func:`skycache.ga.limits.batch_bytes`); BCD and DRL have no cost model and say so.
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
    lines = [run]
    estimate = None
    if entry.name == "nlp":
        from skycache.nlp.estimate import estimate as nlp_estimate

        estimate = nlp_estimate(scheme, config)
    elif entry.name == "best":
        from skycache.portfolio import estimate as portfolio_estimate

        estimate = portfolio_estimate(scheme, config, backend)
    elif entry.name == "ga":
        from skycache.ga.limits import batch_bytes

        need = batch_bytes(sc.M, config.population, sc.N)
        lines.append(
            f"estimate: peak memory ~{need / 2**20:.0f} MiB ({sc.M} populations x {config.population} "
            f"individuals x {sc.N} slots); time: at most {config.max_generations} generations (not estimated)"
        )
    elif entry.name == "bcd":
        from skycache.bcd.limits import process_bytes

        lines.append(
            f"estimate: peak memory ~{process_bytes(sc.N) / 2**20:.0f} MiB (cvxpy's subproblems at "
            f"N = {sc.N} slots, bcd/limits.py); time not estimated"
        )
    else:
        lines.append(f"estimate: solver {entry.name} has no cost model (time and memory not estimated)")
    if estimate is not None:
        lines.append(
            f"estimate: ~{estimate.seconds:.3g} s of CPU on one core without other load, peak memory "
            f"~{estimate.peak_bytes / 2**20:.0f} MiB; {estimate.detail}"
        )
    available = available_memory()
    if available is not None:
        lines.append(f"memory available now: {available / 2**30:.3g} GiB")
    return lines
