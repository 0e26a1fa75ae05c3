"""Root pytest configuration shared by ``tests/`` and ``bench/suites/``: the backend switch and JIT caches.

Options
-------
``--backend numpy|warp|taichi``  the backend under test. Without it, a test marked
    ``@pytest.mark.backends("warp", "taichi")`` runs once per listed backend that is installed
    (parity tests, benchmarks), and every other test that uses ``backend_name`` gets "numpy".
``--device cpu|cuda``            the device (default cpu); cuda cases skip with a reason without a GPU.

Fixtures: ``backend_name``, ``device``, ``kernel_cache`` (session). The Warp and Taichi kernel caches
are pointed at a temporary directory in :func:`pytest_configure`, i.e. before any test module can
import warp or taichi; the directory lives for the session, so every test shares compiled kernels.
"""

from __future__ import annotations

import importlib
import os
import shutil
import tempfile
from pathlib import Path

import pytest

from skycache.kernels.registry import BACKENDS, DEVICES

BACKEND_CHOICES = tuple(BACKENDS)
DEVICE_CHOICES = DEVICES
_CACHE_VARS = ("SKYCACHE_KERNEL_CACHE", "WARP_CACHE_PATH", "TI_OFFLINE_CACHE_FILE_PATH")
_BENCH = Path(__file__).parent / "bench"
_SUITES = _BENCH / "suites"


class _InstalledModule(pytest.Module):
    """A benchmark suite imported under its installed name, ``skycache.bench.suites.<file>``, and no other."""

    def _getobj(self):
        return importlib.import_module(f"skycache.bench.suites.{self.path.stem}")


def pytest_collect_directory(path: Path, parent: pytest.Collector) -> pytest.Collector | None:
    """``bench/`` and its sub-packages are collected as plain folders: pytest's Package would import
    their ``__init__`` under the folder's name (``bench``, ``suites``), not the installed one."""
    if path == _BENCH or path.parent == _BENCH:
        return pytest.Dir.from_parent(parent, path=path)
    return None


def pytest_pycollect_makemodule(module_path: Path, parent: pytest.Collector) -> pytest.Module | None:
    if module_path.parent == _SUITES:
        return _InstalledModule.from_parent(parent, path=module_path)
    return None


def pytest_addoption(parser: pytest.Parser) -> None:
    group = parser.getgroup("skycache", "skycache compute backend")
    group.addoption(
        "--backend",
        choices=BACKEND_CHOICES,
        default=None,
        help="backend under test (default: every installed one for multi-backend tests, else numpy)",
    )
    group.addoption(
        "--device", choices=DEVICE_CHOICES, default="cpu", help="device under test (default: cpu)"
    )


def pytest_configure(config: pytest.Config) -> None:
    config.addinivalue_line(
        "markers", "backends(*names): run once per listed backend that is installed (narrowed by --backend)"
    )
    root = Path(tempfile.mkdtemp(prefix="skycache-kernel-cache-"))
    config._skycache_saved_env = {k: os.environ.get(k) for k in _CACHE_VARS}
    config._skycache_cache = root
    os.environ["SKYCACHE_KERNEL_CACHE"] = str(root)
    os.environ["WARP_CACHE_PATH"] = str(root / "warp")
    os.environ["TI_OFFLINE_CACHE_FILE_PATH"] = str(root / "taichi")


def pytest_unconfigure(config: pytest.Config) -> None:
    root = getattr(config, "_skycache_cache", None)
    if root is None:
        return
    for key, value in config._skycache_saved_env.items():
        if value is None:
            os.environ.pop(key, None)
        else:
            os.environ[key] = value
    shutil.rmtree(root, ignore_errors=True)


def pytest_generate_tests(metafunc: pytest.Metafunc) -> None:
    if "backend_name" not in metafunc.fixturenames:
        return
    from skycache.kernels.registry import available_backends

    chosen = metafunc.config.getoption("--backend")
    marker = metafunc.definition.get_closest_marker("backends")
    if marker is None:
        names = [chosen or "numpy"]
    else:
        names = [n for n in marker.args if chosen in (None, n)]
    params = []
    for name in names:
        marks = (
            []
            if name in available_backends()
            else [pytest.mark.skip(reason=f"backend {name!r} is not installed")]
        )
        params.append(pytest.param(name, id=name, marks=marks))
    if not params:
        params = [
            pytest.param(
                chosen,
                id=chosen,
                marks=pytest.mark.skip(
                    reason=f"--backend {chosen} is not among this test's backends {marker.args}"
                ),
            )
        ]
    metafunc.parametrize("backend_name", params)


@pytest.fixture(scope="session")
def device(pytestconfig: pytest.Config) -> str:
    """The ``--device`` under test; skips every test using it when cuda is asked for without a GPU."""
    name = pytestconfig.getoption("--device")
    if name == "cuda":
        from skycache.kernels.registry import cuda_present

        if not cuda_present():
            pytest.skip("--device cuda: no CUDA driver or GPU on this machine")
    return name


@pytest.fixture(scope="session", autouse=True)
def kernel_cache(pytestconfig: pytest.Config) -> Path:
    """The session's temporary Warp/Taichi kernel cache root (set before warp or taichi is imported)."""
    return pytestconfig._skycache_cache
