"""One device-model source for both DSLs (``kernels/device_model.py``, built by ``kernels.dsl``): the Warp and
the Taichi backends' model functions come from the same file and cover the same names, and the parameter
struct is generated from the table of ``kernels.params`` (a new Scenario parameter is a column; the device
model names the columns it reads)."""

import ast
import dataclasses
import importlib
from pathlib import Path

import pytest

from skycache import Scenario
from skycache.errors import BackendUnavailableError, ScenarioError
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


def test_the_reader_fills_each_named_field_from_its_column():
    names = ("B", "Ws", "tol", "qF", "theta")
    tree = ast.parse(params.reader_source("read_row", "Model", names))
    assigned = {}
    for node in ast.walk(tree):
        if isinstance(node, ast.Assign) and isinstance(node.targets[0], ast.Attribute):
            columns = [c.slice.elts[1].value for c in ast.walk(node.value) if isinstance(c, ast.Subscript)]
            assigned[node.targets[0].attr] = columns
    assert list(assigned) == list(names)
    for name in ("B", "tol", "theta"):
        assert assigned[name] == [params.COL[name]]
    for name in ("Ws", "qF"):
        assert assigned[name] == [params.COL[f"{name}_{a}"] for a in "xyz"]
    with pytest.raises(ScenarioError, match="'gamma' is no column of kernels.params"):
        params.struct_fields(("B", "gamma"), float, tuple)


@pytest.mark.parametrize("backend", ["warp", "taichi"])
def test_the_model_struct_is_its_columns_plus_the_per_row_products(backend):
    dm = built(backend)
    fields = set(dm.Model.vars if backend == "warp" else dm.Model.members)
    assert fields == set(dm.PARAMETERS) | DERIVED_FIELDS
    assert set(dm.PARAMETERS) <= set(params.SCALARS) | set(params.POINTS)


@pytest.mark.parametrize("backend", ["warp", "taichi"])
def test_the_device_model_is_in_its_backends_source_fingerprint(backend):
    """kernels.dsl loads the file by name, not by an import: the harness's import graph must still see it, so
    that stored results of the Warp and Taichi solvers go stale when the model changes."""
    from skycache.bench.harness import fingerprint

    for algorithm in ("ga", "bcd", "best"):
        names = {name for name, _ in fingerprint.source_files(algorithm, backend)}
        assert {"skycache.kernels/device_model.py", "skycache.kernels/dsl.py"} <= names, algorithm
    assert "skycache.kernels/device_model.py" not in {n for n, _ in fingerprint.source_files("ga", "numpy")}
    # the GA engines' decoding (ga/device_decode.py, built by name too) counts for the GA's solves on the backend
    for algorithm in ("ga", "best"):
        assert "skycache.ga/device_decode.py" in {n for n, _ in fingerprint.source_files(algorithm, backend)}
    assert "skycache.ga/device_decode.py" not in {n for n, _ in fingerprint.source_files("ga", "numpy")}
    assert "skycache.ga/device_decode.py" not in {n for n, _ in fingerprint.source_files("bcd", backend)}


@pytest.mark.parametrize("backend", ["warp", "taichi"])
def test_each_ga_engine_builds_its_decoding_from_the_one_source_file_on_its_model(backend):
    """``ga/device_decode.py`` is built per DSL as the device model is, and on that DSL's model build: Taichi's
    engine on the backend's, Warp's on the build without libm calls (``VECTOR_NAMESPACE``: the same source
    with ``kernels.warp_math``'s ``log2`` and ``pow``)."""
    pytest.importorskip(backend)
    gd = importlib.import_module(f"skycache.ga.{backend}_engine").gd
    source = SOURCE.parents[1] / "ga" / "device_decode.py"
    assert Path(gd.__file__).resolve() == source
    name = "warp_vector" if backend == "warp" else backend
    assert gd.__name__ == f"skycache.ga.device_decode_{name}"
    assert Path(gd.dm.__file__).resolve() == SOURCE
    assert gd.dm.__name__ == f"skycache.kernels.device_model_{name}"
    if backend == "warp":
        from skycache.kernels import warp_math

        assert gd.dm is not built(backend)
        assert (gd.dm.dsl.pow, gd.dm.dsl.log2) == (warp_math.pow, warp_math.log2)
    else:
        assert gd.dm is built(backend)
    tree = ast.parse(source.read_text())
    names = {node.name for node in tree.body if isinstance(node, ast.FunctionDef)}
    assert {"population", "decoded_point", "decoded_radio", "serial_margins", "decoded_terms"} <= names
    if backend == "warp":
        import warp as wp

        assert all(isinstance(getattr(gd, n), wp.Function) for n in names)
    else:
        assert all(getattr(getattr(gd, n), "_is_taichi_function", False) for n in names)
    import sys

    sys.modules.pop("skycache.ga.device_decode", None)
    with pytest.raises(BackendUnavailableError, match="skycache.ga.device_decode is built per DSL"):
        importlib.import_module("skycache.ga.device_decode")


@pytest.mark.parametrize("backend", ["warp", "taichi"])
def test_a_slots_terms_are_as_many_as_the_engines_buffers_hold(backend):
    from skycache.ga.device_engine import KEY_TERMS

    dm = built(backend)
    assert (dm.vec7._length_ if backend == "warp" else dm.vec7.n) == KEY_TERMS


def split_and_walk_margins(backend: str):
    """Margins (9, R) of random rows by the row walk (``row_add``, ``row_margins``) and by the split row pass
    (``slot_terms``, ``sums_add``, ``sums_margins``), computed by ``backend`` in one kernel."""
    import numpy as np

    from skycache.kernels.layout import population_rows, slot_major
    from skycache.kernels.samples import random_population

    dm = built(backend)
    sc = Scenario.preset("reference", T=10.0)
    pool = random_population(sc, 64, np.random.default_rng(3))[:4]
    _, params, row_param, *rows = population_rows(sc, *pool)
    R, N = row_param.size, sc.N
    fields = slot_major(R, N, *rows)
    args = [params.astype(np.float32), row_param, *(fields[k] for k in ("x", "y", "z", "tau", "Pu", "Ps"))]
    out = np.zeros((2, 9, R), dtype=np.float32)

    if backend == "warp":
        import warp as wp

        wp.init()

        @wp.kernel
        def both(
            params: wp.array2d(dtype=float),
            row_param: wp.array(dtype=wp.int32),
            x: wp.array2d(dtype=float),
            y: wp.array2d(dtype=float),
            z: wp.array2d(dtype=float),
            tau: wp.array2d(dtype=float),
            Pu: wp.array2d(dtype=float),
            Ps: wp.array2d(dtype=float),
            out: wp.array3d(dtype=float),
        ):
            r = wp.tid()
            m = dm.model_29d(params, row_param[r])
            q0 = dm.waypoint(x, y, z, 0, r)
            acc = dm.row_start(m, q0)
            a = dm.sums_start(m, q0)
            q_prev = q0
            for n in range(tau.shape[0]):
                q = dm.waypoint(x, y, z, n + 1, r)
                acc = dm.row_add(acc, m, n, q_prev, q, tau[n, r], Pu[n, r], Ps[n, r])
                a = dm.sums_add(a, dm.slot_terms(m, q_prev, q, wp.vec3(tau[n, r], Pu[n, r], Ps[n, r])))
                q_prev = q
            g = dm.row_margins(acc, m, q0, q_prev)
            h = dm.sums_margins(a, m, q0, q_prev)
            out[0, 0, r] = g.F
            out[1, 0, r] = h.F
            out[0, 1, r] = g.U
            out[1, 1, r] = h.U
            out[0, 2, r] = g.speed
            out[1, 2, r] = h.speed
            out[0, 3, r] = g.end
            out[1, 3, r] = h.end
            out[0, 4, r] = g.box
            out[1, 4, r] = h.box
            out[0, 5, r] = g.bounds
            out[1, 5, r] = h.bounds
            out[0, 6, r] = g.energy
            out[1, 6, r] = h.energy
            out[0, 7, r] = g.b29
            out[1, 7, r] = h.b29
            out[0, 8, r] = g.c29
            out[1, 8, r] = h.c29

        arrays = [wp.array(a, device="cpu") for a in args]
        result = wp.zeros(out.shape, dtype=float, device="cpu")
        wp.launch(both, dim=R, inputs=arrays, outputs=[result], device="cpu")
        return result.numpy()
    from skycache.kernels.taichi_backend import init_taichi

    init_taichi("cpu")
    import taichi as ti

    nd2 = ti.types.ndarray(dtype=ti.f32, ndim=2)

    @ti.kernel
    def both_ti(
        params: nd2,
        row_param: ti.types.ndarray(dtype=ti.i32, ndim=1),
        x: nd2,
        y: nd2,
        z: nd2,
        tau: nd2,
        Pu: nd2,
        Ps: nd2,
        out: ti.types.ndarray(dtype=ti.f32, ndim=3),
    ):
        for r in range(row_param.shape[0]):
            m = dm.model_29d(params, row_param[r])
            q0 = dm.waypoint(x, y, z, 0, r)
            acc = dm.row_start(m, q0)
            a = dm.sums_start(m, q0)
            q_prev = q0
            for n in range(tau.shape[0]):
                q = dm.waypoint(x, y, z, n + 1, r)
                acc = dm.row_add(acc, m, n, q_prev, q, tau[n, r], Pu[n, r], Ps[n, r])
                a = dm.sums_add(a, dm.slot_terms(m, q_prev, q, ti.math.vec3(tau[n, r], Pu[n, r], Ps[n, r])))
                q_prev = q
            g = dm.row_margins(acc, m, q0, q_prev)
            h = dm.sums_margins(a, m, q0, q_prev)
            gs = ti.Vector([g.F, g.U, g.speed, g.end, g.box, g.bounds, g.energy, g.b29, g.c29])
            hs = ti.Vector([h.F, h.U, h.speed, h.end, h.box, h.bounds, h.energy, h.b29, h.c29])
            for k in ti.static(range(9)):
                out[0, k, r] = gs[k]
                out[1, k, r] = hs[k]

    both_ti(*args, out)
    return out


@pytest.mark.parametrize("backend", ["warp", "taichi"])
def test_the_split_row_pass_gives_the_row_walks_margins_bit_for_bit(backend):
    """The GA engines' GPU path sums each slot's ``slot_terms`` (``sums_add``); the fitness kernel and the CPU
    path walk the row (``row_add``): the same margins, exactly (sums in slot order, monotone slacks)."""
    import numpy as np

    pytest.importorskip(backend)
    walk, split = split_and_walk_margins(backend)
    assert np.isfinite(walk).all()
    np.testing.assert_array_equal(split, walk)
