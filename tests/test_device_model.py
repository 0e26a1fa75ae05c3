"""One device-model source for both DSLs (``kernels/device_model.py``, built by ``kernels.dsl``): the Warp and
the Taichi backends' model functions come from the same file and cover the same names, and the parameter
struct is the parameter table of ``kernels.params`` (a new Scenario parameter is a column and a field)."""

import ast
import dataclasses
import importlib
from pathlib import Path

import pytest

from skycache import Scenario
from skycache.errors import BackendUnavailableError
from skycache.kernels import params

SOURCE = Path(__file__).resolve().parents[1] / "kernels" / "device_model.py"
DERIVED_FIELDS = {"eta_w0", "harvest", "fly"}


def defined_functions() -> set[str]:
    """Names of the functions kernels/device_model.py defines (read from its text)."""
    tree = ast.parse(SOURCE.read_text())
    return {node.name for node in tree.body if isinstance(node, ast.FunctionDef)}


def built(backend: str):
    """The device model as that backend built it."""
    pytest.importorskip(backend)
    return importlib.import_module(f"skycache.kernels.{backend}_backend").dm


@pytest.mark.parametrize("backend", ["warp", "taichi"])
def test_each_backend_builds_its_model_functions_from_the_one_source_file(backend):
    dm = built(backend)
    assert Path(dm.__file__).resolve() == SOURCE
    names = defined_functions() | {"read_row"}
    assert names <= set(vars(dm))
    if backend == "warp":
        import warp as wp

        def is_dsl(fn) -> bool:
            return isinstance(fn, wp.Function)
    else:

        def is_dsl(fn) -> bool:
            return getattr(fn, "_is_taichi_function", False)

    # every function is the DSL's (a wp.func Function, a ti.func), none left as plain Python
    assert [name for name in sorted(names) if not is_dsl(getattr(dm, name))] == []


def test_both_backends_build_the_same_names():
    warp_dm, taichi_dm = built("warp"), built("taichi")
    public = {n for n in vars(warp_dm) if not n.startswith("_")}
    assert public == {n for n in vars(taichi_dm) if not n.startswith("_")}
    assert warp_dm is not taichi_dm


def test_the_device_model_is_not_imported_outside_a_dsl():
    import sys

    sys.modules.pop("skycache.kernels.device_model", None)
    with pytest.raises(BackendUnavailableError, match="built per DSL"):
        importlib.import_module("skycache.kernels.device_model")


def test_every_float_parameter_of_the_scenario_is_a_column():
    floats = [f.name for f in dataclasses.fields(Scenario) if f.type in ("float", float)]
    assert floats == list(params.SCALARS[: len(floats)])
    assert set(params.DERIVED) <= set(params.SCALARS)
    sc = Scenario.preset("reference")
    row = params.param_row(sc, 1)
    for name in params.SCALARS[:-1]:
        assert row[params.COL[name]] == getattr(sc, name), name
    for name in params.POINTS:
        point = {"qI": sc.qI[1], "qF": sc.qF[1]}.get(name) or getattr(sc, name)
        assert list(row[[params.COL[f"{name}_{a}"] for a in "xyz"]]) == list(point), name


def test_the_reader_fills_every_field_of_the_struct_from_its_column():
    source = params.reader_source("read_row", "Model")
    tree = ast.parse(source)
    assigned = {}
    for node in ast.walk(tree):
        if isinstance(node, ast.Assign) and isinstance(node.targets[0], ast.Attribute):
            columns = [c.slice.elts[1].value for c in ast.walk(node.value) if isinstance(c, ast.Subscript)]
            assigned[node.targets[0].attr] = columns
    assert set(assigned) == set(params.struct_fields(float, tuple))
    for name in params.SCALARS:
        assert assigned[name] == [params.COL[name]]
    for name in params.POINTS:
        assert assigned[name] == [params.COL[f"{name}_{a}"] for a in "xyz"]


@pytest.mark.parametrize("backend", ["warp", "taichi"])
def test_the_model_struct_is_the_table_plus_the_per_row_products(backend):
    dm = built(backend)
    fields = set(dm.Model.vars if backend == "warp" else dm.Model.members)
    assert fields == set(params.struct_fields(float, tuple)) | DERIVED_FIELDS


@pytest.mark.parametrize("backend", ["warp", "taichi"])
def test_the_device_model_is_in_its_backends_source_fingerprint(backend):
    """kernels.dsl loads the file by name, not by an import: the harness's import graph must still see it, so
    that stored results of the Warp and Taichi solvers go stale when the model changes."""
    from skycache.bench.harness import fingerprint

    for algorithm in ("ga", "bcd", "best"):
        names = {name for name, _ in fingerprint.source_files(algorithm, backend)}
        assert {"skycache.kernels/device_model.py", "skycache.kernels/dsl.py"} <= names, algorithm
    assert "skycache.kernels/device_model.py" not in {n for n, _ in fingerprint.source_files("ga", "numpy")}
