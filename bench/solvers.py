"""How the harness calls each solver: one :class:`~skycache.result.SolveResult` per :class:`Case`.

The solvers are imported only when a case needs them, so an experiment whose solver is missing
(DRL without its optional extra) simply has no cases for it and the report shows "not run".
"""

from __future__ import annotations

import ast
import dataclasses
import functools
import hashlib
import importlib
import importlib.util
from pathlib import Path
from typing import Any

from skycache.bench.experiments import Case
from skycache.errors import BackendUnavailableError, SkycacheError
from skycache.progress import ProgressCallback
from skycache.result import SolveResult

SOLVERS: dict[str, tuple[str, str, str, str]] = {
    "bcd": ("skycache.bcd.solver", "run_bcd", "skycache.bcd.config", "BCDConfig"),
    "ga": ("skycache.ga.algorithm", "run_ga", "skycache.ga.config", "GAConfig"),
    "drl": ("skycache.drl.agent", "run_drl", "skycache.drl.config", "DRLConfig"),
}
"""Algorithm -> (module of the entry point, its name, module of the config class, its name)."""


def available_algorithms(candidates: tuple[str, ...] = tuple(SOLVERS)) -> tuple[str, ...]:
    """Those of ``candidates`` whose solver module imports and provides its entry point.

    Importing is the only honest check (DRL needs torch, which a package may lack); it is done
    only for the candidates asked about.
    """
    found = []
    for name in candidates:
        module, entry, _, _ = SOLVERS[name]
        try:
            if importlib.util.find_spec(module) is not None and hasattr(
                importlib.import_module(module), entry
            ):
                found.append(name)
        except ImportError:
            continue
    return tuple(found)


SOURCE_PACKAGES = ("kernels", "skycache")
"""Packages whose code, besides the solver's own, decides a solve's outcome (model, schemes, backends)."""
DEVICE_BACKENDS = ("warp", "taichi")
NO_OUTCOME = frozenset(
    {"cli.py", "plotting.py", "progress.py", "errors.py", "__main__.py", "samples.py", "jit_cache.py"}
)
"""Modules that cannot change a solve's numbers (CLI, plots, progress bars, messages, test samples, caches)."""


@functools.cache
def source_fingerprint(algorithm: str, backend: str) -> str:
    """A short hash of the code a solve of ``algorithm`` on ``backend`` runs.

    Covers the Python and TOML files of the solver's package, ``kernels`` and ``skycache``, except
    :data:`NO_OUTCOME`, the ``cli`` folders and the other device backends' files
    (``<name>_backend.py``, ``<name>_engine.py``). Python files enter as their syntax tree without
    bare string statements, so comments, docstrings and formatting do not count as a change. Stored with
    every case: ``skycache bench --rerun-stale`` re-solves the cases whose code changed since.
    """
    skip = NO_OUTCOME | {
        f"{o}_{kind}.py" for o in DEVICE_BACKENDS if o != backend for kind in ("backend", "engine")
    }
    digest = hashlib.sha1()
    for package in (SOLVERS[algorithm][0].split(".")[0], *SOURCE_PACKAGES):
        spec = importlib.util.find_spec(package)
        if spec is None or not spec.submodule_search_locations:
            continue
        root = Path(next(iter(spec.submodule_search_locations)))
        files = sorted(
            p
            for p in root.rglob("*")
            if p.suffix in (".py", ".toml") and "cli" not in p.parts and p.name not in skip
        )
        for path in files:
            digest.update(str(path.relative_to(root.parent)).encode())
            digest.update(_code_of(path))
    return digest.hexdigest()[:12]


def _code_of(path: Path) -> bytes:
    """A file's content as far as it can change results: for Python, the AST without bare strings."""
    text = path.read_bytes()
    if path.suffix != ".py":
        return text
    try:
        tree = ast.parse(text)
    except SyntaxError:
        return text
    for node in ast.walk(tree):
        for name in ("body", "orelse", "finalbody"):
            stmts = getattr(node, name, None)
            if isinstance(stmts, list) and stmts and isinstance(stmts[0], ast.stmt):
                kept = [s for s in stmts if not _is_bare_string(s)]
                setattr(node, name, kept or [ast.Pass()])
    return ast.dump(tree).encode()


def _is_bare_string(stmt: ast.stmt) -> bool:
    """A docstring or attribute docstring: a statement that is only a string literal."""
    return (
        isinstance(stmt, ast.Expr)
        and isinstance(stmt.value, ast.Constant)
        and isinstance(stmt.value.value, str)
    )


def make_config(algorithm: str, settings: dict[str, Any], seed: int) -> Any:
    """The solver's config object: its defaults with ``settings`` (and the seed, where it has one)."""
    _, _, module, cls_name = SOLVERS[algorithm]
    cls = getattr(importlib.import_module(module), cls_name)
    names = {f.name for f in dataclasses.fields(cls)}
    unknown = sorted(set(settings) - names)
    if unknown:
        raise SkycacheError(f"{cls_name} has no option {unknown[0]!r}; options: {', '.join(sorted(names))}")
    values = {k: (tuple(v) if isinstance(v, list) else v) for k, v in settings.items()}
    if "seed" in names:
        values["seed"] = seed
    return cls(**values)


def solve_case(case: Case, progress: ProgressCallback | None = None) -> SolveResult:
    """Run the solver of ``case`` on its scenario, scheme, backend and device."""
    module, entry, _, _ = SOLVERS[case.algorithm]
    run = getattr(importlib.import_module(module), entry)
    config = make_config(case.algorithm, case.config, case.seed)
    return run(
        case.scenario(),
        config=config,
        backend=case.backend,
        device=case.device,
        scheme=case.scheme,
        H=case.H,
        progress=progress,
    )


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
