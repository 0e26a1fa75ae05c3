"""The import layers of skycache, checked on the source tree (AST, no imports executed).

ground (scenario, solution, evaluation, errors, ...) <- kernels <- ga / bcd / drl / nlp <- the solver
registry <- bench.harness <- bench.report / bench.studies <- bench.suites <- cli. A module may import its
own layer and the layers below it; the solver packages are peers and never import each other, nor do
the report and the studies; the CLI is the only roof. Lazy imports inside
functions and module names written as strings (``importlib.import_module("skycache.ga.cli")``) count.
"""

from __future__ import annotations

import ast
import re
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
FOLDERS = {
    "skycache": "skycache",
    "kernels": "skycache.kernels",
    "ga": "skycache.ga",
    "bcd": "skycache.bcd",
    "drl": "skycache.drl",
    "nlp": "skycache.nlp",
    "bench": "skycache.bench",
}
"""Source folder -> installed package (pyproject.toml ``package-dir``)."""
LAYERS = (
    ("ground", ("skycache",)),
    ("kernels", ("skycache.kernels",)),
    ("solvers", ("skycache.ga", "skycache.bcd", "skycache.drl", "skycache.nlp")),
    ("registry", ("skycache.solvers", "skycache.portfolio")),
    ("harness", ("skycache.bench", "skycache.bench.harness")),
    ("bench jobs", ("skycache.bench.report", "skycache.bench.studies")),
    ("suites", ("skycache.bench.suites",)),
    ("cli", ("skycache.cli", "skycache.__main__")),
)
"""Bottom to top; a module belongs to the layer of its longest matching prefix (docs/layout.md)."""
PEERS = ("solvers", "bench jobs")
"""Layers whose packages never import each other."""
MODULE_STRING = re.compile(r"skycache(\.[A-Za-z_]\w*)+")


def layer_of(module: str) -> tuple[int, str]:
    """(layer index, owning prefix) of a ``skycache`` module name."""
    best = (-1, "")
    for index, (_, prefixes) in enumerate(LAYERS):
        for prefix in prefixes:
            if (module == prefix or module.startswith(prefix + ".")) and len(prefix) > len(best[1]):
                best = (index, prefix)
    return best


def module_name(path: Path, root: Path) -> str:
    rel = path.relative_to(root).with_suffix("")
    parts = [FOLDERS[rel.parts[0]].split(".")] + [list(rel.parts[1:])]
    name = ".".join(p for group in parts for p in group)
    return name.removesuffix(".__init__")


def imported_modules(path: Path, module: str) -> list[tuple[int, str]]:
    """(line, module) of every skycache import in a file, including string module names."""
    tree = ast.parse(path.read_text(), filename=str(path))
    package = module if path.name == "__init__.py" else module.rpartition(".")[0]
    found = []
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            found += [(node.lineno, a.name) for a in node.names]
        elif isinstance(node, ast.ImportFrom):
            base = node.module or ""
            if node.level:
                anchor = package.split(".")[: len(package.split(".")) - (node.level - 1)]
                base = ".".join(anchor + ([base] if base else []))
            found += [(node.lineno, f"{base}.{a.name}" if base else a.name) for a in node.names]
        elif (
            isinstance(node, ast.Constant)
            and isinstance(node.value, str)
            and MODULE_STRING.fullmatch(node.value)
        ):
            found.append((node.lineno, node.value))
    return [(line, name) for line, name in found if name == "skycache" or name.startswith("skycache.")]


def violations(root: Path) -> list[str]:
    """Every import that points to a higher layer, or from one solver package into another."""
    out = []
    for folder in FOLDERS:
        for path in sorted((root / folder).rglob("*.py")):
            module = module_name(path, root)
            here, own = layer_of(module)
            for line, target in imported_modules(path, module):
                there, other = layer_of(target)
                upward = there > here
                sideways = there == here and LAYERS[here][0] in PEERS and other != own
                if upward or sideways:
                    out.append(
                        f"{path.relative_to(root)}:{line}: {module} ({LAYERS[here][0]}) imports "
                        f"{target} ({LAYERS[there][0]})"
                    )
    return sorted(out)


def test_the_source_tree_keeps_its_layers():
    assert violations(ROOT) == []


def test_every_source_module_has_a_layer():
    for folder in FOLDERS:
        for path in (ROOT / folder).rglob("*.py"):
            assert layer_of(module_name(path, ROOT))[0] >= 0, path


def _tree(tmp_path: Path, files: dict[str, str]) -> Path:
    for folder in FOLDERS:
        (tmp_path / folder).mkdir()
        (tmp_path / folder / "__init__.py").write_text("")
    for name, text in files.items():
        (tmp_path / name).parent.mkdir(parents=True, exist_ok=True)
        (tmp_path / name).write_text(text)
    return tmp_path


def test_an_upward_import_is_reported(tmp_path):
    root = _tree(
        tmp_path,
        {
            "skycache/result.py": "from skycache.kernels.numpy_backend import evaluate\n",
            "kernels/layout.py": "def f():\n    import skycache.bench.harness.store\n",
            "ga/encoding.py": "from skycache.scenario import Scenario\n",
        },
    )
    found = violations(root)
    assert len(found) == 2
    assert found[0].startswith(
        "kernels/layout.py:2: skycache.kernels.layout (kernels) imports skycache.bench.harness.store"
    )
    assert found[1].startswith("skycache/result.py:1: skycache.result (ground) imports skycache.kernels")


def test_solver_peers_lazy_strings_and_relative_imports_are_checked(tmp_path):
    root = _tree(
        tmp_path,
        {
            "ga/algorithm.py": "from ..bcd import solver\n",
            "bcd/solver.py": "MODULES = {'x': 'skycache.drl.agent'}\nfrom . import dts\n",
            "bench/report.py": "from skycache.cli import main\n",
            "skycache/solvers.py": "import skycache.ga.algorithm\n",
        },
    )
    found = violations(root)
    assert [f.split(":")[0] for f in found] == [
        "bcd/solver.py",
        "bench/report.py",
        "ga/algorithm.py",
    ]
    assert "imports skycache.drl.agent (solvers)" in found[0]
    assert "imports skycache.bcd.solver (solvers)" in found[2]


def test_the_bench_jobs_are_layered_harness_report_and_studies_suites(tmp_path):
    root = _tree(
        tmp_path,
        {
            "bench/harness/store.py": "from skycache.bench.report.table import Table\n",
            "bench/report/document.py": "from skycache.bench.studies import bandwidth\n"
            "from skycache.bench.harness.store import Row\n",
            "bench/studies/gpu_measure.py": "from skycache.bench.harness.measured_on import extra_info\n",
            "bench/suites/test_bench_ga.py": "from skycache.bench.studies.authors_ga import SCRIPT\n",
            "bench/report/cells.py": "import skycache.bench.suites.test_bench_ga\n",
        },
    )
    found = violations(root)
    assert [f.split(":")[0] for f in found] == [
        "bench/harness/store.py",
        "bench/report/cells.py",
        "bench/report/document.py",
    ]
    assert "(harness) imports skycache.bench.report.table.Table (bench jobs)" in found[0]
    assert "(bench jobs) imports skycache.bench.suites.test_bench_ga (suites)" in found[1]
    assert "(bench jobs) imports skycache.bench.studies.bandwidth (bench jobs)" in found[2]
