"""One device-model source, two DSLs: :mod:`kernels.device_model` built for Warp and for Taichi.

``kernels/device_model.py`` is written once in the Python that both ``@wp.func`` and ``@ti.func`` compile.
It names no DSL: its math, vector and struct constructors, type annotations and decorator come from a
:class:`Namespace` that each backend fills with its own (:data:`kernels.warp_backend.NAMESPACE`,
:data:`kernels.taichi_backend.NAMESPACE`). :func:`build` executes the file once per DSL as a module of its
own (``skycache.kernels.device_model_<dsl>``) with that namespace as ``dsl``, so every function there is
decorated by that DSL's ``func`` and calls between them resolve to the decorated ones (both DSLs read a
function's source through :mod:`inspect` and its names from the module's globals at compile time). A
module of a higher layer written the same way is built by naming it (the GA engines' decoding,
``build(namespace, "skycache.ga.device_decode")``).
:func:`generated` adds functions whose source is made from a table (the parameter-row reader of
:func:`kernels.params.reader_source`), registered with :mod:`linecache` so that both DSLs can read it.
"""

from __future__ import annotations

import importlib.util
import linecache
import sys
from dataclasses import dataclass
from types import ModuleType
from typing import Any

from skycache.errors import BackendUnavailableError

SOURCE = "skycache.kernels.device_model"
"""The module whose file :func:`build` builds once per DSL unless told another."""


@dataclass(frozen=True)
class Namespace:
    """What :mod:`kernels.device_model` takes from a DSL (``dsl.<name>`` there).

    Attributes
    ----------
    name : str                 "warp" or "taichi"
    func : callable            the function decorator (``wp.func``, ``ti.func``)
    struct : callable          ``struct(name, {field: type})`` -> a struct type (``S()`` zeroed, ``S(**fields)``)
    f32, i32 : type            float32 / int32: annotations and casts (``f32(n)``)
    vec2, vec3 : type          float32 2- and 3-vectors: annotations and constructors (one value per component)
    vector : callable          ``vector(n)`` -> the float32 n-vector type
    table, column, ints : Any  annotations of a 2-D float32 array, a 1-D float32 array, a 1-D int32 array
    log2, pow, sqrt, abs, min, max : callable   float32 math (min/max of two values, per component on vectors)
    length, length_sq : callable  ``||v||`` and ``v . v`` of a vec3
    float_bits : callable      the int32 bit pattern of a float32
    """

    name: str
    func: Any
    struct: Any
    f32: Any
    i32: Any
    vec2: Any
    vec3: Any
    vector: Any
    table: Any
    column: Any
    ints: Any
    log2: Any
    pow: Any
    sqrt: Any
    abs: Any
    min: Any
    max: Any
    length: Any
    length_sq: Any
    float_bits: Any


_building: list[tuple[Namespace, str]] = []
"""The namespace and module name of each module :func:`build` is executing (a module built while another
builds, as the GA's decoding builds the device model, stacks on it)."""
_built: dict[tuple[str, str], ModuleType] = {}


def target(source: str = SOURCE) -> Namespace:
    """The DSL namespace the module ``source`` is being built for; only :func:`build` sets one.

    Raises
    ------
    BackendUnavailableError
        the module imported directly (it has no meaning outside a DSL).
    """
    if not _building:
        raise BackendUnavailableError(
            f"{source} is built per DSL by skycache.kernels.dsl.build; import skycache.kernels.warp_backend "
            "or skycache.kernels.taichi_backend (or their GA engines) instead"
        )
    return _building[-1][0]


def building() -> str:
    """The name of the module :func:`build` is executing (``skycache.kernels.device_model_warp``, ...): the
    module a struct factory puts its structs in."""
    return _building[-1][1]


def build(namespace: Namespace, source: str = SOURCE) -> ModuleType:
    """The module ``source`` compiled by ``namespace``'s DSL: its file executed as module ``<source>_<name>``
    (``skycache.kernels.device_model_warp``) with ``dsl = namespace`` (once per process, module and DSL)."""
    key = (source, namespace.name)
    if key in _built:
        return _built[key]
    spec = importlib.util.find_spec(source)
    name = f"{source}_{namespace.name}"
    module_spec = importlib.util.spec_from_file_location(name, spec.origin)
    module = importlib.util.module_from_spec(module_spec)
    sys.modules[name] = module  # both DSLs find a function's module by its __module__
    _building.append((namespace, name))
    try:
        module_spec.loader.exec_module(module)
    except BaseException:
        del sys.modules[name]
        raise
    finally:
        _building.pop()
    _built[key] = module
    return module


def generated(globals_: dict[str, Any], name: str, source: str) -> Any:
    """Function ``name`` defined by ``source`` in the module of ``globals_`` (its DSL decorator applied by
    the source itself); the source is registered with :mod:`linecache` under a file name of its own, where
    ``inspect.getsource`` finds it for the DSL's compiler."""
    filename = f"<{globals_['__name__']}.{name}>"
    lines = source.splitlines(keepends=True)
    linecache.cache[filename] = (len(source), None, lines, filename)
    exec(compile(source, filename, "exec", dont_inherit=True), globals_)  # noqa: S102 (source built from the parameter table)
    return globals_[name]
