"""Which code a stored case was solved by: a short hash of the solver's sources, per backend.

Stored with every case; ``skycache bench --rerun-stale`` re-solves the cases whose hash differs
from the current code's, and the report names the hashes it shows.
"""

from __future__ import annotations

import ast
import functools
import hashlib
import importlib.util
import re
from pathlib import Path

from skycache.errors import SkycacheError
from skycache.kernels.registry import BACKENDS
from skycache.solvers import SOLVERS, get_solver

SOURCE_PACKAGES = ("skycache.kernels", "skycache")
"""Packages whose code, besides the solver's own, decides a solve's outcome (model kernels; ground:
scenario, schemes, solution, evaluation, presets)."""
REGISTRY = "skycache.solvers"
"""Every case is solved through the registry's ``solve``, which attaches the bound and polishes."""
DATA_PACKAGES = ("skycache.presets",)
"""Packages whose TOML files the ground reads (``Scenario.preset``): every file of them counts."""
NO_OUTCOME = frozenset(
    {"cli.py", "plotting.py", "progress.py", "errors.py", "__main__.py", "samples.py", "jit_cache.py"}
)
"""Modules that cannot change a solve's numbers (CLI, plots, progress bars, messages, test samples, caches)."""
MODULE_NAME = re.compile(r"skycache(\.[A-Za-z_]\w*)+")
"""A string naming a module, as the lazy tables write them (``"skycache.bcd.solver"``)."""


def source_roots(algorithm: str) -> dict[str, Path]:
    """Installed package -> source folder, for the solver's own package and :data:`SOURCE_PACKAGES`."""
    roots = {}
    for package in (*get_solver(algorithm).sources(), *SOURCE_PACKAGES):
        spec = importlib.util.find_spec(package)
        if spec is None or not spec.submodule_search_locations:
            raise SkycacheError(f"source of package {package!r} not found (is skycache installed?)")
        roots[package] = Path(next(iter(spec.submodule_search_locations)))
    return roots


def backend_modules(backend: str, with_ga: bool = True) -> tuple[str, ...]:
    """The modules that are ``backend``'s own (:data:`skycache.kernels.registry.BACKENDS`): its kernels
    module and, ``with_ga``, its GA engine (``skycache.ga.<ga_engine>``)."""
    entry = BACKENDS[backend]
    return (entry.module, *((f"skycache.ga.{entry.ga_engine[0]}",) if with_ga else ()))


def source_files(algorithm: str, backend: str) -> list[tuple[str, Path]]:
    """(name, path) of every file :func:`source_fingerprint` covers, sorted by name.

    The modules a solve of ``algorithm`` on ``backend`` can run: the import graph (every ``import``
    statement, also inside functions, resolved in the source folders of :func:`source_roots`) from
    the solver's packages and ``backend``'s own modules (:func:`backend_modules`: its kernels and, for
    a solver that runs the GA, its GA engine; the registries import them by name only), stopping at
    the other backends' own modules; with every ``__init__`` on the way, less :data:`NO_OUTCOME` and
    ``cli`` packages; and the TOML files of :data:`DATA_PACKAGES`. Editing the Taichi engine therefore
    changes the Taichi fingerprints only. The name is the installed package and the path inside it
    (``skycache.kernels/numpy_backend.py``), so it does not depend on where the folders lie.
    """
    if backend not in BACKENDS:
        raise SkycacheError(f"unknown backend {backend!r}; backends: {', '.join(BACKENDS)}")
    roots = source_roots(algorithm)
    entry = get_solver(algorithm)
    sources = (entry.package, *entry.sources())
    with_ga = "skycache.ga" in sources
    stop = {m for other in BACKENDS if other != backend for m in backend_modules(other)}
    foreign = {e.package for e in SOLVERS.values()} - set(sources)
    todo = [REGISTRY, *sources, *backend_modules(backend, with_ga)]
    files: dict[str, Path] = {}
    seen: set[str] = set()
    while todo:
        module = todo.pop()
        if module in seen:
            continue
        seen.add(module)
        found = _module_file(module, roots)
        if found is None:
            continue
        name, path = found
        if path.name in NO_OUTCOME or "cli" in module.split(".")[1:]:
            continue
        files[name] = path
        parent = module.rpartition(".")[0]
        todo += [parent] if parent else []
        todo += [m for m, lazy in _imports(path, module, roots) if not (lazy and _foreign(m, stop, foreign))]
    for package in DATA_PACKAGES:
        folder = _package_folder(package, roots)
        for path in sorted(folder.glob("*.toml")) if folder else ():
            files[_name_of(path, roots)] = path
    return sorted(files.items())


def _foreign(module: str, stop: set[str], packages: set[str]) -> bool:
    """True for a module a lazy table names that this solve does not run: another backend's own module,
    or a module of another solver's package."""
    return module in stop or any(module == p or module.startswith(p + ".") for p in packages)


def _package_folder(module: str, roots: dict[str, Path]) -> Path | None:
    """The folder a package ``module`` would live in, under the longest matching root; None outside them."""
    best = max((p for p in roots if module == p or module.startswith(p + ".")), key=len, default=None)
    if best is None:
        return None
    return roots[best].joinpath(*module[len(best) :].split(".")[1:])


def _module_file(module: str, roots: dict[str, Path]) -> tuple[str, Path] | None:
    """(name, path) of ``module``'s source (a module file or a package's ``__init__``); None if not ours."""
    folder = _package_folder(module, roots)
    if folder is None:
        return None
    for path in (folder / "__init__.py", folder.with_suffix(".py")):
        if path.is_file():
            return _name_of(path, roots), path
    return None


def _name_of(path: Path, roots: dict[str, Path]) -> str:
    """``package/relative/path`` of a file under the deepest root that holds it."""
    package, root = max(
        ((p, r) for p, r in roots.items() if path.is_relative_to(r)), key=lambda pr: len(pr[1].parts)
    )
    return f"{package}/{path.relative_to(root).as_posix()}"


def _imports(path: Path, module: str, roots: dict[str, Path]) -> list[tuple[str, bool]]:
    """(module, lazy) of every skycache module a file imports: ``import`` and ``from ... import``
    anywhere in the file (``from package import name`` counts ``package.name`` where that is a
    module), and, lazy, a string that is a module name (the tables that ``importlib`` reads)."""
    tree = ast.parse(path.read_bytes(), filename=str(path))
    package = module if path.name == "__init__.py" else module.rpartition(".")[0]
    found = []
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            found += [(a.name, False) for a in node.names]
        elif isinstance(node, ast.ImportFrom):
            base = node.module or ""
            if node.level:
                parts = package.split(".")
                base = ".".join(parts[: len(parts) - node.level + 1] + ([base] if base else []))
            found.append((base, False))
            found += [
                (f"{base}.{a.name}", False) for a in node.names if _module_file(f"{base}.{a.name}", roots)
            ]
        elif (
            isinstance(node, ast.Constant)
            and isinstance(node.value, str)
            and MODULE_NAME.fullmatch(node.value)
        ):
            found.append((node.value, True))
    return [(m, lazy) for m, lazy in found if m == "skycache" or m.startswith("skycache.")]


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
