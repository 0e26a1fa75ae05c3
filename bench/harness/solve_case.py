"""How the harness calls each solver: one :class:`~skycache.result.SolveResult` per :class:`Case`.

Every solver is reached through the registry (:mod:`skycache.solvers`), the same table
``skycache solve`` uses. The solvers are imported only when a case needs them, so an experiment
whose solver is missing (DRL without its optional extra) simply has no cases for it and the report
shows "not run".
"""

from __future__ import annotations

import dataclasses
from typing import Any

from skycache.bench.harness.experiments import Case
from skycache.errors import BackendUnavailableError
from skycache.progress import ProgressCallback
from skycache.result import SolveResult
from skycache.schemes import make_scheme
from skycache.solvers import available_solvers, get_solver, solve

available_algorithms = available_solvers
"""The registry's :func:`~skycache.solvers.available_solvers`, under the harness's name."""


def make_config(algorithm: str, settings: dict[str, Any], seed: int) -> Any:
    """The solver's config object: its defaults with ``settings`` (and the seed, where it has one)."""
    entry = get_solver(algorithm)
    has_seed = any(f.name == "seed" for f in dataclasses.fields(entry.config_type()))
    return entry.make_config({**settings, "seed": seed} if has_seed else settings)


def solve_case(case: Case, progress: ProgressCallback | None = None) -> SolveResult:
    """Run the solver of ``case`` on its scenario, scheme, backend and device through the registry's
    :func:`~skycache.solvers.solve`, which attaches the relaxation bound: the stored case keeps it in
    ``info["certificate"]`` (read by :func:`skycache.bench.report.cells.case_bound`)."""
    config = make_config(case.algorithm, case.config, case.seed)
    scheme = make_scheme(case.scenario(), case.scheme, case.H)
    return solve(case.algorithm, scheme, config, case.backend, case.device, progress)


def available_targets(
    backends: tuple[str, ...] = (), devices: tuple[str, ...] = ("cpu", "cuda")
) -> list[tuple[str, str]]:
    """Every (backend, device) pair of the kernels registry (or of ``backends``) constructible here.

    CUDA pairs are tried only when a CUDA device is visible, so a CPU machine never starts a GPU
    runtime (Taichi would otherwise fall back to the CPU silently).
    """
    from skycache.kernels.registry import BACKENDS, cuda_present, get_backend

    pairs = []
    for device in devices:
        if device == "cuda" and not cuda_present():
            continue
        for name in backends or tuple(BACKENDS):
            try:
                get_backend(name, device)
            except (BackendUnavailableError, ImportError):
                continue
            pairs.append((name, device))
    return pairs
