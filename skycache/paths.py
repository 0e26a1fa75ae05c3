"""The one check of every file and folder argument: what is wrong with a path, in one line.

Every command and public function that reads or writes a user's path goes through these helpers,
so a scenario file, a solution file or run folder, a results file, a sweep file, a benchmark or
notes file, ``--out`` and ``report --out`` all say the same thing for the same fault:

- :func:`check_input_file`: the path names a readable regular file (not a folder, not below a
  regular file, no symbolic link loop, not a device or FIFO, not empty unless allowed).
- :func:`read_text` / :func:`read_bytes`: the checked file's contents; text must be UTF-8.
- :func:`check_input_dir`: the path names a readable folder.
- :func:`check_output_file`: a file that may be created (its missing parent folders too) or is
  replaced/updated in place: not a folder, not below a regular file, its folder writable.
- :func:`check_output_dir`: a folder that exists or can be created, and is writable (probed by
  creating a file: the only honest check, whatever the permission bits say and for root too).

Each raises the ``error`` class it is given (a :class:`~skycache.errors.SkycacheError` that is a
``ValueError``: ``ScenarioError`` for a scenario file, ``SolutionFileError`` for a solution, ...;
default :class:`~skycache.errors.PathError`) with the message ``"<what> '<path>' <why>"``, and a
:class:`~skycache.errors.PathTypeError` (a ``TypeError``) when the argument is not a path at all.
Missing parent folders of an output are created, like ``mkdir -p``; a missing parent of an input
is "does not exist".
"""

from __future__ import annotations

import errno
import os
import stat
import tempfile
from pathlib import Path

from skycache.errors import PathError, PathTypeError, SkycacheError
from skycache.provenance import write_atomic

ErrorType = type[SkycacheError]

_KINDS = {
    stat.S_IFDIR: "a folder",
    stat.S_IFCHR: "a character device",
    stat.S_IFBLK: "a block device",
    stat.S_IFIFO: "a FIFO (named pipe)",
    stat.S_IFSOCK: "a socket",
}


def as_path(path: object, what: str) -> Path:
    """``path`` as a :class:`Path`; a :class:`PathTypeError` unless it is a non-empty str or ``os.PathLike``."""
    if isinstance(path, bytes) or not isinstance(path, (str, os.PathLike)):
        raise PathTypeError(f"{what} must be a path (str or os.PathLike), got {type(path).__name__} {path!r}")
    text = os.fspath(path)
    if not isinstance(text, str) or not text:
        raise PathTypeError(f"{what} must be a non-empty path, got {path!r}")
    if "\x00" in text:
        raise PathTypeError(f"{what} {text!r} holds a NUL character, which no path may hold")
    return Path(text)


def _label(what: str, path: Path) -> str:
    return f"{what} {str(path)!r}"


def _blocking_file(path: Path) -> Path | None:
    """The nearest ancestor of ``path`` that exists and is not a folder (the path lies below it)."""
    for parent in path.parents:
        try:
            st = parent.stat()
        except OSError:
            continue
        return None if stat.S_ISDIR(st.st_mode) else parent
    return None


def _os_reason(exc: OSError, path: Path) -> str:
    """Why an ``OSError`` on ``path`` happened, in words ("is a symbolic link loop", ...)."""
    code = exc.errno
    if code == errno.ENOENT:
        return "does not exist"
    if code == errno.ELOOP:
        return "is a symbolic link loop (or a chain of more than 40 links)"
    if code == errno.ENOTDIR:
        below = _blocking_file(path)
        return f"lies below the file {str(below)!r}, which is not a folder" if below else "lies below a file"
    if code in (errno.EACCES, errno.EPERM):
        return f"cannot be accessed (permission denied: {exc.strerror})"
    if code == errno.ENAMETOOLONG:
        return "is too long a name for this file system"
    if code == errno.EISDIR:
        return "is a folder"
    return f"cannot be accessed ({exc.strerror or exc})"


def _stat(path: Path, what: str, error: ErrorType) -> os.stat_result:
    try:
        return path.stat()
    except OSError as exc:
        raise error(f"{_label(what, path)} {_os_reason(exc, path)}") from None


def check_input_file(
    path: object, what: str, error: ErrorType = PathError, empty_ok: bool = False, expected: str = ""
) -> Path:
    """``path`` if it names an existing, readable, regular file (and a non-empty one unless ``empty_ok``).

    ``what`` names the argument in messages ("scenario file", "--results"); ``expected`` says what
    the file should be ("a scenario TOML file") after "expected".

    Raises
    ------
    error
        the file does not exist (or its folder does not), lies below a regular file, is a symbolic
        link loop, is a folder or another non-regular file, cannot be opened, or is empty.
    PathTypeError
        ``path`` is not a str or ``os.PathLike``.
    """
    p = as_path(path, what)
    want = f"; expected {expected}" if expected else "; expected a file"
    st = _stat(p, what, error)
    kind = stat.S_IFMT(st.st_mode)
    if kind != stat.S_IFREG:
        raise error(f"{_label(what, p)} is {_KINDS.get(kind, 'not a regular file')}{want}")
    try:
        with p.open("rb"):
            pass
    except OSError as exc:
        raise error(f"{_label(what, p)} cannot be read ({exc.strerror or exc})") from None
    if st.st_size == 0 and not empty_ok:
        raise error(f"{_label(what, p)} is empty (0 bytes){want}")
    return p


def read_bytes(
    path: object, what: str, error: ErrorType = PathError, empty_ok: bool = False, expected: str = ""
) -> bytes:
    """The contents of the file :func:`check_input_file` accepts (a read error is ``error`` too)."""
    p = check_input_file(path, what, error, empty_ok, expected)
    try:
        return p.read_bytes()
    except OSError as exc:
        raise error(f"{_label(what, p)} cannot be read ({exc.strerror or exc})") from None


def read_text(
    path: object, what: str, error: ErrorType = PathError, empty_ok: bool = False, expected: str = ""
) -> str:
    """The UTF-8 text of the file :func:`check_input_file` accepts; binary data is ``error``, naming the first bad byte."""
    data = read_bytes(path, what, error, empty_ok, expected)
    try:
        return data.decode("utf-8")
    except UnicodeDecodeError as exc:
        want = f"; expected {expected}" if expected else ""
        raise error(
            f"{_label(what, Path(os.fspath(path)))} is not UTF-8 text (byte {data[exc.start]:#04x} at "
            f"offset {exc.start}: binary data?){want}"
        ) from None


def check_input_dir(path: object, what: str, error: ErrorType = PathError) -> Path:
    """``path`` if it names an existing folder that can be listed."""
    p = as_path(path, what)
    st = _stat(p, what, error)
    if not stat.S_ISDIR(st.st_mode):
        kind = _KINDS.get(stat.S_IFMT(st.st_mode), "a file")
        raise error(f"{_label(what, p)} is {kind}; expected a folder")
    try:
        os.listdir(p)
    except OSError as exc:
        raise error(f"{_label(what, p)} cannot be read ({exc.strerror or exc})") from None
    return p


def _check_parents(p: Path, what: str, error: ErrorType) -> None:
    """Refuse an output path below a regular file or below a symbolic link loop."""
    below = _blocking_file(p)
    if below is not None:
        raise error(f"{_label(what, p)} lies below the file {str(below)!r}; no folder can be made there")
    for parent in p.parents:
        try:
            parent.lstat()
        except OSError:
            continue
        try:
            parent.stat()
        except OSError as exc:
            raise error(f"{_label(what, p)}: its folder {str(parent)!r} {_os_reason(exc, parent)}") from None
        return


def probe_dir(folder: Path, what: str, error: ErrorType = PathError) -> None:
    """Raise ``error`` unless a file can be created in the existing ``folder``."""
    _probe(folder, what, folder, error)


def _probe(folder: Path, what: str, label: Path, error: ErrorType) -> None:
    """Create and remove a file in ``folder``: the only check of writability that root cannot fool."""
    try:
        fd, probe = tempfile.mkstemp(dir=folder, prefix=".skycache-probe-")
        os.close(fd)
        os.unlink(probe)
    except OSError as exc:
        raise error(f"{_label(what, label)}: the folder is not writable ({exc.strerror or exc})") from None


def check_output_dir(path: object, what: str, error: ErrorType = PathError, create: bool = True) -> Path:
    """``path`` as a writable folder, made (with missing parents) and probed when ``create``; else
    only checked to be a folder or creatable (the caller makes and probes it with :func:`probe_dir`).

    Raises
    ------
    error
        ``path`` is a file (or another non-folder), lies below a regular file or a symbolic link
        loop, is itself a link loop, or cannot be created or written.
    """
    p = as_path(path, what)
    try:
        st = p.stat()
    except FileNotFoundError:
        st = None
        if p.is_symlink():
            raise error(f"{_label(what, p)} is a dangling symbolic link; expected a folder") from None
    except OSError as exc:
        if exc.errno == errno.ENOTDIR:
            _check_parents(p, what, error)
        raise error(f"{_label(what, p)} {_os_reason(exc, p)}; expected a folder") from None
    if st is not None and not stat.S_ISDIR(st.st_mode):
        kind = _KINDS.get(stat.S_IFMT(st.st_mode), "a file")
        raise error(f"{_label(what, p)} is {kind}; give a folder for the results")
    _check_parents(p, what, error)
    if not create:
        return p
    if st is None:
        try:
            p.mkdir(parents=True, exist_ok=True)
        except OSError as exc:
            raise error(f"{_label(what, p)}: cannot create the folder ({exc.strerror or exc})") from None
    _probe(p, what, p, error)
    return p


def check_output_file(
    path: object, what: str, error: ErrorType = PathError, create_parents: bool = True
) -> Path:
    """``path`` as a file that can be written: an existing regular file that opens for reading and
    writing, or a new one in a writable folder (missing parents made when ``create_parents``, else
    only checked to be creatable: not below a regular file or a link loop).

    Raises
    ------
    error
        ``path`` is a folder (or another non-regular file), a symbolic link loop, lies below a
        regular file, or its folder cannot be created or written.
    """
    p = as_path(path, what)
    try:
        st = p.stat()
    except FileNotFoundError:
        st = None
    except OSError as exc:
        if exc.errno == errno.ENOTDIR:
            _check_parents(p, what, error)
        raise error(f"{_label(what, p)} {_os_reason(exc, p)}") from None
    if st is not None:
        kind = stat.S_IFMT(st.st_mode)
        if kind != stat.S_IFREG:
            raise error(f"{_label(what, p)} is {_KINDS.get(kind, 'not a regular file')}; expected a file")
        try:
            with p.open("r+b"):
                pass
        except OSError as exc:
            raise error(f"{_label(what, p)} cannot be opened for writing ({exc.strerror or exc})") from None
        return p
    _check_parents(p, what, error)
    parent = p.parent
    if not parent.exists():
        if not create_parents:
            return p
        try:
            parent.mkdir(parents=True, exist_ok=True)
        except OSError as exc:
            raise error(f"{_label(what, p)}: cannot create its folder ({exc.strerror or exc})") from None
    _probe(parent, what, p, error)
    return p


def write_file(path: object, data: bytes | str, what: str, error: ErrorType = PathError) -> Path:
    """Write ``data`` atomically (:func:`skycache.provenance.write_atomic`) to a checked output file;
    a failure while writing (disk full, ...) is ``error`` naming the file."""
    p = check_output_file(path, what, error)
    try:
        return write_atomic(p, data)
    except OSError as exc:
        raise error(f"{_label(what, p)} cannot be written ({exc.strerror or exc})") from None


__all__ = [
    "as_path",
    "check_input_dir",
    "check_input_file",
    "check_output_dir",
    "check_output_file",
    "probe_dir",
    "read_bytes",
    "read_text",
    "write_file",
]
