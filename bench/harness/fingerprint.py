"""Which code a stored case was solved by: a short hash of the solver's sources, per backend.

Stored with every case; ``skycache bench --rerun-stale`` re-solves the cases whose hash differs
from the current code's, and the report names the hashes it shows.
"""

from __future__ import annotations

import ast
import functools
import hashlib
import importlib.util
from pathlib import Path

from skycache.errors import SkycacheError
from skycache.solvers import get_solver

SOURCE_PACKAGES = ("skycache.kernels", "skycache")
"""Packages whose code, besides the solver's own, decides a solve's outcome (model kernels; ground:
scenario, schemes, solution, evaluation, presets)."""
DEVICE_BACKENDS = ("warp", "taichi")
NO_OUTCOME = frozenset(
    {"cli.py", "plotting.py", "progress.py", "errors.py", "__main__.py", "samples.py", "jit_cache.py"}
)
"""Modules that cannot change a solve's numbers (CLI, plots, progress bars, messages, test samples, caches)."""


def source_roots(algorithm: str) -> dict[str, Path]:
    """Installed package -> source folder, for the solver's own package and :data:`SOURCE_PACKAGES`."""
    roots = {}
    for package in (*get_solver(algorithm).sources(), *SOURCE_PACKAGES):
        spec = importlib.util.find_spec(package)
        if spec is None or not spec.submodule_search_locations:
            raise SkycacheError(f"source of package {package!r} not found (is skycache installed?)")
        roots[package] = Path(next(iter(spec.submodule_search_locations)))
    return roots


def source_files(algorithm: str, backend: str) -> list[tuple[str, Path]]:
    """(name, path) of every file :func:`source_fingerprint` covers, sorted by name.

    The Python and TOML files of :func:`source_roots`, except :data:`NO_OUTCOME`, ``cli`` folders
    and the other device backends' files (``<name>_backend.py``, ``<name>_engine.py``). The name is
    the installed package and the path inside it (``skycache.kernels/numpy_backend.py``), so it
    does not depend on where the folders lie.
    """
    skip = NO_OUTCOME | {
        f"{o}_{kind}.py" for o in DEVICE_BACKENDS if o != backend for kind in ("backend", "engine")
    }
    files = []
    for package, root in source_roots(algorithm).items():
        for path in root.rglob("*"):
            rel = path.relative_to(root)
            if path.suffix in (".py", ".toml") and "cli" not in rel.parts[:-1] and path.name not in skip:
                files.append((f"{package}/{rel.as_posix()}", path))
    return sorted(files)


@functools.cache
def source_fingerprint(algorithm: str, backend: str) -> str:
    """A short hash of the code a solve of ``algorithm`` on ``backend`` runs (:func:`source_files`).

    Python files enter as their syntax tree without bare string statements, so comments,
    docstrings and formatting do not count as a change. Stored with every case: ``skycache bench
    --rerun-stale`` re-solves the cases whose code changed since.
    """
    return digest_files(source_files(algorithm, backend))


def digest_files(files: list[tuple[str, Path]]) -> str:
    """12 hex digits of SHA-1 over each file's name and :func:`_code_of` content, in the given order."""
    digest = hashlib.sha1()
    for name, path in files:
        digest.update(name.encode())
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
