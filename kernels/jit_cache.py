"""How the Warp and Taichi runtimes start: their kernel cache and a quiet start-up.

The cache is ``$SKYCACHE_KERNEL_CACHE`` when set, else ``<user cache>/skycache/kernels`` (``$XDG_CACHE_HOME``
or ``~/.cache``), one sub-directory per backend, created on first use; the test and benchmark suites
point it at a temporary directory (root ``conftest.py``). A warm cache turns seconds of compiling into
milliseconds of loading (``backend.jit_seconds`` times the first launches). Warp and Taichi start
without printing anything but real warnings (:func:`native_stderr_without`, :data:`TAICHI_ENV`).
"""

from __future__ import annotations

import contextlib
import os
import sys
import tempfile
from collections.abc import Iterator
from pathlib import Path

from skycache.errors import BackendUnavailableError

CACHE_ENV = "SKYCACHE_KERNEL_CACHE"
"""Environment variable that overrides the kernel cache directory."""
NO_DRIVER = "Warp CUDA warning: Could not find or load the NVIDIA CUDA driver"
"""Start of the line native ``wp.init()`` prints without a CUDA driver (no Warp setting covers it)."""
TAICHI_ENV = {"ENABLE_TAICHI_HEADER_PRINT": "0", "TI_ENABLE_PYBUF": "0", "TI_SKIP_VERSION_CHECK": "ON"}
"""Defaults ``import skycache.kernels`` sets for Taichi (a user's value wins): no banner, no print-buffer
flush around each kernel call where stdout is not a console, no request to metadata.taichi.graphics."""


def kernel_cache_root() -> Path:
    """``$SKYCACHE_KERNEL_CACHE``, else ``<user cache>/skycache/kernels`` (not created here)."""
    root = os.environ.get(CACHE_ENV)
    if root:
        return Path(root).expanduser()
    return Path(os.environ.get("XDG_CACHE_HOME") or Path.home() / ".cache") / "skycache" / "kernels"


def kernel_cache_dir(backend: str) -> Path:
    """The (created) cache directory of ``backend`` ("warp" or "taichi").

    Raises
    ------
    BackendUnavailableError
        it or a folder above it is a file, it cannot be created, or it is not writable.
    """
    path = kernel_cache_root() / backend
    hint = f"; set {CACHE_ENV} to a writable directory"
    try:
        path.mkdir(parents=True, exist_ok=True)
    except (FileExistsError, NotADirectoryError):
        file = next((p for p in (path, *path.parents) if p.exists() and not p.is_dir()), path)
        raise BackendUnavailableError(
            f"kernel cache {path} is not usable: {file} is a file, not a directory{hint}"
        ) from None
    except OSError as exc:
        raise BackendUnavailableError(
            f"kernel cache {path} cannot be created: {exc.strerror}{hint}"
        ) from None
    if not os.access(path, os.W_OK | os.X_OK):
        raise BackendUnavailableError(f"kernel cache {path} is not writable{hint}")
    return path


def quiet_taichi_environment() -> None:
    """Set :data:`TAICHI_ENV` in ``os.environ`` where the user has not set these variables."""
    for key, value in TAICHI_ENV.items():
        os.environ.setdefault(key, value)


@contextlib.contextmanager
def native_stderr_without(prefix: str) -> Iterator[None]:
    """Capture file descriptor 2 for the block (native code writes there directly), then write back every
    captured line that does not start with ``prefix``."""
    sys.stderr.flush()
    saved = os.dup(2)
    with tempfile.TemporaryFile() as captured:
        os.dup2(captured.fileno(), 2)
        try:
            yield
        finally:
            sys.stderr.flush()
            os.dup2(saved, 2)
            os.close(saved)
            captured.seek(0)
            lines = captured.read().decode(errors="replace").splitlines(keepends=True)
            sys.stderr.write("".join(line for line in lines if not line.startswith(prefix)))
            sys.stderr.flush()
