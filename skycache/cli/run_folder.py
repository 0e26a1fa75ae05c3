"""The output folder of ``skycache solve``: checked and made before any work, never overwritten silently.

- :func:`new_run_folder`: ``runs/<algorithm>-<scheme>-<YYYYmmdd-HHMMSS>-<4 hex digits>``, created
  atomically (``mkdir`` without ``exist_ok``; another name is drawn when it exists), so two runs
  started in the same second never share a folder.
- :func:`given_run_folder`: ``--out DIR`` must be (or become) a writable folder; one that already
  holds a run's files is refused unless ``--overwrite`` is given.
- :func:`write_atomic_file`: a file written by a function that takes a path (a matplotlib figure)
  appears complete or not at all, like :func:`skycache.provenance.write_atomic`.
"""

from __future__ import annotations

import secrets
import tempfile
import time
from collections.abc import Callable, Iterable
from dataclasses import dataclass
from pathlib import Path

from skycache.errors import OutputError
from skycache.paths import check_output_dir, probe_dir
from skycache.provenance import write_atomic

RUNS = Path("runs")
"""Folder of the default run folders (relative to the working directory)."""
RUN_FILES = (
    "solution.npz",
    "solution.json",
    "scenario.toml",
    "summary.json",
    "trajectories.png",
    "drl_model.pt",
    "drl_model.zip",
)
"""Every file ``skycache solve`` may write into a run folder."""
NAME_TRIES = 100
__all__ = ["OutputError", "RunFolder", "given_run_folder", "new_run_folder", "write_atomic_file"]


@dataclass(frozen=True)
class RunFolder:
    """A run folder that exists and is writable; ``created`` when this process made it."""

    path: Path
    created: bool

    def discard(self) -> None:
        """Remove the folder again if this process made it and nothing was written into it."""
        if self.created:
            try:
                self.path.rmdir()
            except OSError:
                pass

    def remove_stale(self, written: Iterable[Path]) -> list[Path]:
        """Delete the run files of an earlier run (``--overwrite``) that this run did not write; returns them."""
        keep = {Path(p).name for p in written}
        stale = [self.path / name for name in RUN_FILES if name not in keep and (self.path / name).exists()]
        for path in stale:
            path.unlink()
        return stale


def new_run_folder(algorithm: str, scheme: str, root: Path = RUNS) -> RunFolder:
    """A fresh folder ``root/<algorithm>-<scheme>-<time>-<suffix>``, created atomically."""
    check_output_dir(root, "run folder root", OutputError, create=False)
    stamp = time.strftime("%Y%m%d-%H%M%S")
    for _ in range(NAME_TRIES):
        path = root / f"{algorithm}-{scheme}-{stamp}-{secrets.token_hex(2)}"
        try:
            root.mkdir(parents=True, exist_ok=True)
            path.mkdir(exist_ok=False)
        except FileExistsError:
            continue
        except OSError as exc:
            raise OutputError(f"cannot create the run folder {str(path)!r}: {exc.strerror}") from None
        folder = RunFolder(path, created=True)
        _check_writable(folder, "run folder")
        return folder
    raise OutputError(f"no free run folder name under {str(root)!r} after {NAME_TRIES} tries")


def given_run_folder(out: str | Path, overwrite: bool = False) -> RunFolder:
    """``--out``: an existing or new writable folder; one holding a run is refused unless ``overwrite``.

    Raises
    ------
    OutputError
        ``out`` is a file, lies below a file or a link loop, cannot be created or written, or holds
        a run's files (without ``overwrite``); the message names the path and what to do
        (:func:`skycache.paths.check_output_dir`).
    """
    path = check_output_dir(out, "--out", OutputError, create=False)
    held = [name for name in RUN_FILES if (path / name).exists()]
    if held and not overwrite:
        raise OutputError(
            f"--out {str(path)!r} already holds a run ({', '.join(held)}); pass --overwrite to "
            "replace it, or choose another folder"
        )
    existed = path.is_dir()
    try:
        path.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise OutputError(f"--out {str(path)!r}: cannot create the folder ({exc.strerror})") from None
    folder = RunFolder(path, created=not existed)
    _check_writable(folder, "--out")
    return folder


def _check_writable(folder: RunFolder, label: str) -> None:
    """Create and remove a probe file in the folder (the only honest check, whatever the permissions
    say); a folder this process made is removed again when it fails."""
    try:
        probe_dir(folder.path, label, OutputError)
    except OutputError:
        folder.discard()
        raise


def write_atomic_file(path: Path, write: Callable[[Path], object]) -> Path:
    """``write(tmp)`` into a temporary file (same suffix), then its bytes onto ``path`` by
    :func:`~skycache.provenance.write_atomic`: a reader never sees a partial file."""
    with tempfile.TemporaryDirectory(prefix="skycache-") as tmpdir:
        tmp = Path(tmpdir) / path.name
        write(tmp)
        return write_atomic(path, tmp.read_bytes())
