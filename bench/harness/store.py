"""The harness's results file: one SQLite row per finished case, written the moment it finishes.

A row is keyed by ``(experiment, case_key)``; re-running an experiment skips every key already
stored, so a killed run resumes where it stopped and loses nothing (each row is committed on its
own). A failed case is stored too, with its status and error; ``retry_failed`` runs it again.
``solve_key`` identifies the solve itself (scenario, scheme, algorithm, configuration, backend,
device, seed), so a case that another experiment already solved is copied instead of re-run;
``source`` fingerprints the solver's code, so cases solved by older code can be found and re-run.

The file is marked as skycache's (``PRAGMA application_id`` = :data:`APPLICATION_ID`,
``user_version`` = :data:`SCHEMA_VERSION`); any other SQLite file is refused before anything is
written into it, and a damaged one is reported in one line. It runs in WAL mode, and a process
claims a case (table ``claims``: host, pid and start time of the owner) before solving it, so
several ``skycache bench`` processes can share one file without solving any case twice.

A committed report keeps its store compressed, ``results.sqlite.xz`` (:data:`COMPRESSED_SUFFIX`): such a
file is opened read-only, unpacked into memory (``skycache report --results FILE.xz`` renders it as it
is); adding results to it needs the plain file (``xz -dk FILE.xz``).
"""

from __future__ import annotations

import functools
import io
import json
import lzma
import os
import socket
import sqlite3
import uuid
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from skycache.errors import SkycacheError
from skycache.paths import check_input_file, check_output_file
from skycache.provenance import utc_now
from skycache.solution import Solution

SCHEMA_VERSION = 2
OK = "ok"
"""Status of a case whose solver returned; every other status is a failure."""

_COLUMNS = {
    "experiment": "TEXT NOT NULL",
    "case_key": "TEXT NOT NULL",
    "solve_key": "TEXT NOT NULL",
    "mode": "TEXT NOT NULL",
    "label": "TEXT NOT NULL",
    "params": "TEXT NOT NULL",
    "algorithm": "TEXT NOT NULL",
    "variant": "TEXT NOT NULL",
    "scheme": "TEXT NOT NULL",
    "backend": "TEXT NOT NULL",
    "device": "TEXT NOT NULL",
    "device_name": "TEXT",
    "seed": "INTEGER",
    "status": "TEXT NOT NULL",
    "solver_status": "TEXT",
    "error": "TEXT",
    "throughput_mbit": "REAL",
    "throughput_per_uav_mbit": "TEXT",
    "feasible": "INTEGER",
    "iterations": "INTEGER",
    "evaluations": "INTEGER",
    "time_total_s": "REAL",
    "timings": "TEXT",
    "history_mbit": "TEXT",
    "info": "TEXT",
    "scenario": "TEXT NOT NULL",
    "config": "TEXT NOT NULL",
    "versions": "TEXT NOT NULL",
    "machine": "TEXT NOT NULL",
    "started_at": "TEXT",
    "finished_at": "TEXT",
    "source": "TEXT",
    "reused_from": "INTEGER",
    "solution": "BLOB",
}
_JSON = (
    "params",
    "throughput_per_uav_mbit",
    "timings",
    "history_mbit",
    "info",
    "scenario",
    "config",
    "versions",
    "machine",
)


class ResultsFileError(SkycacheError, ValueError):
    """The results file is not a skycache results database, is damaged, or has another schema version."""


APPLICATION_ID = 0x534B5943
"""``PRAGMA application_id`` of a skycache results file (ASCII "SKYC")."""
LEGACY_VERSION = 1
"""Files of earlier skycache: no application id, ``meta.schema_version`` 1, no claims; upgraded on first write."""
SQLITE_MAGIC = b"SQLite format 3\x00"
BUSY_TIMEOUT_S = 60.0
"""How long a process waits for another one's write transaction before giving up."""
CLAIMED, STORED, BUSY = "claimed", "stored", "busy"
"""Outcomes of :meth:`ResultStore.claim`: ours to solve, stored meanwhile, held by a live process."""
_TABLES = {"meta", "cases", "runs"}
COMPRESSED_SUFFIX = ".xz"
"""A results file whose name ends so is an xz-compressed store: read-only (see the module docstring)."""


@dataclass(frozen=True)
class Owner:
    """Who holds a claim: host name, process id, the process's start time (clock ticks after boot,
    None where ``/proc`` is missing) and a token of the :class:`ResultStore` object."""

    host: str
    pid: int
    started: int | None
    token: str

    @classmethod
    def current(cls) -> Owner:
        return cls(socket.gethostname(), os.getpid(), _process_start(os.getpid()), uuid.uuid4().hex)

    def alive(self) -> bool:
        """False only when the owner is certainly gone: a process of this host that no longer runs,
        is a zombie, or whose pid now belongs to a process started at another time."""
        if self.host != socket.gethostname():
            return True  # another machine's process cannot be checked from here
        if self.pid <= 0:
            return False
        try:
            os.kill(self.pid, 0)
        except ProcessLookupError:
            return False
        except PermissionError:
            pass
        stat = _proc_stat(self.pid)
        if stat is None:
            return True
        state, started = stat
        return state != "Z" and (self.started is None or started == self.started)


def _proc_stat(pid: int) -> tuple[str, int] | None:
    """(state, start time in clock ticks) of a process from ``/proc/<pid>/stat``, None where unknown."""
    try:
        fields = Path(f"/proc/{pid}/stat").read_text().rpartition(")")[2].split()
        return fields[0], int(fields[19])
    except (OSError, IndexError, ValueError):
        return None


def _process_start(pid: int) -> int | None:
    stat = _proc_stat(pid)
    return stat[1] if stat else None


def _guarded(method: Callable) -> Callable:
    """Turn an SQLite error of a store method into one :class:`ResultsFileError` line."""

    @functools.wraps(method)
    def wrapper(self: ResultStore, *args: Any, **kwargs: Any) -> Any:
        try:
            return method(self, *args, **kwargs)
        except sqlite3.DatabaseError as exc:
            raise self.file_error(exc) from None

    return wrapper


@dataclass
class Row:
    """One stored case: a typed attribute per column of :data:`_COLUMNS` (JSON columns decoded,
    ``solution`` a :class:`Solution`, None where it was not read)."""

    id: int
    experiment: str
    case_key: str
    solve_key: str
    mode: str
    label: str
    params: dict[str, Any]
    algorithm: str
    variant: str
    scheme: str
    backend: str
    device: str
    device_name: str | None
    seed: int | None
    status: str
    solver_status: str | None
    error: str | None
    throughput_mbit: float | None
    throughput_per_uav_mbit: list[float] | None
    feasible: int | None
    iterations: int | None
    evaluations: int | None
    time_total_s: float | None
    timings: dict[str, float] | None
    history_mbit: list[float] | None
    info: dict[str, Any] | None
    scenario: dict[str, Any]
    config: dict[str, Any]
    versions: dict[str, str]
    machine: dict[str, Any]
    started_at: str | None
    finished_at: str | None
    source: str | None
    reused_from: int | None
    solution: Solution | None = None

    @classmethod
    def from_columns(cls, id: int, values: dict[str, Any]) -> Row:
        """The row of ``values`` by column name; a column it lacks is None (``solution`` when not read).

        Raises
        ------
        KeyError
            ``values`` names a column that :data:`_COLUMNS` does not have.
        """
        unknown = sorted(set(values) - set(_COLUMNS))
        if unknown:
            raise KeyError(f"results file has no column {unknown[0]!r}")
        return cls(int(id), **{name: values.get(name) for name in _COLUMNS})

    @property
    def ok(self) -> bool:
        """True when the solver returned (the numbers are usable)."""
        return self.status == OK

    def columns(self) -> dict[str, Any]:
        """The stored columns by name, in :data:`_COLUMNS` order (without ``id``)."""
        return {name: getattr(self, name) for name in _COLUMNS}


class ResultStore:
    """A SQLite results file, created on first use unless ``create`` is False.

    Opening checks that the file is a skycache results file (or empty) and undamaged; reading never
    changes it. A file of an earlier skycache is upgraded (application id, claims table, WAL) on the
    first write.

    >>> store = ResultStore(":memory:")
    >>> store.finished_keys("gpu-table")
    set()
    """

    def __init__(self, path: str | Path, create: bool = True) -> None:
        self.path = str(path)
        self.owner = Owner.current()
        self.read_only = self.path.endswith(COMPRESSED_SUFFIX)
        if self.read_only:
            self.db = self._open_compressed(Path(self.path))
            self._current = self._state() == "current"
            return
        if self.path != ":memory:":
            # a folder, a path below a file, a link loop, an unreadable file: one line each (skycache.paths)
            if create:
                file = check_output_file(path, "results file", ResultsFileError)
            else:
                file = check_input_file(path, "results file", ResultsFileError, empty_ok=True)
            if file.is_file():
                self._check_header(file)
        try:
            self.db = sqlite3.connect(self.path, timeout=BUSY_TIMEOUT_S, isolation_level=None)
            # In WAL mode a commit survives a killed process without an fsync of its own (only a power
            # cut may lose the last few); syncing every claim and case cost ~10 ms per case.
            self.db.execute("PRAGMA synchronous = NORMAL")
        except sqlite3.DatabaseError as exc:
            raise self.file_error(exc) from None
        try:
            state = self._state()
            if state == "fresh" and not create:
                raise ResultsFileError(f"results file {self.path!r} is empty: it holds no skycache results")
            self._current = state == "current"
            if state == "fresh":
                self._upgrade()
        except sqlite3.DatabaseError as exc:
            self.db.close()
            raise self.file_error(exc) from None
        except BaseException:
            self.db.close()
            raise

    def _open_compressed(self, file: Path) -> sqlite3.Connection:
        """An in-memory copy of the xz-compressed store ``file`` (read-only, see the module docstring)."""
        if not file.is_file():
            what = "is not a file" if file.exists() else "does not exist"
            raise ResultsFileError(f"results file {self.path!r} {what}")
        try:
            data = lzma.decompress(file.read_bytes())
        except (lzma.LZMAError, EOFError) as exc:
            raise ResultsFileError(
                f"results file {self.path!r} is not an xz file or is damaged ({exc})"
            ) from None
        except OSError as exc:
            raise ResultsFileError(f"results file {self.path!r} cannot be read ({exc.strerror})") from None
        if not data.startswith(SQLITE_MAGIC):
            raise ResultsFileError(f"results file {self.path!r} does not hold a SQLite database")
        # bytes 18-19 of the header say "WAL" (2) for a file in WAL mode, which an in-memory copy cannot
        # open; 1 (rollback journal) reads the same pages
        data = data[:18] + b"\x01\x01" + data[20:]
        db = sqlite3.connect(":memory:", isolation_level=None)
        try:
            db.deserialize(data)
        except sqlite3.DatabaseError as exc:
            db.close()
            raise self.file_error(exc) from None
        return db

    def _refuse_write(self) -> None:
        if self.read_only:
            raise ResultsFileError(
                f"results file {self.path!r} is compressed and read-only: unpack it first "
                f"(xz -dk {self.path}) and use the .sqlite file"
            )

    def _check_header(self, file: Path) -> None:
        with file.open("rb") as fh:
            head = fh.read(len(SQLITE_MAGIC))
        if head and head != SQLITE_MAGIC:
            raise ResultsFileError(
                f"results file {self.path!r} is not a SQLite database (it starts with {head[:8]!r})"
            )

    def file_error(self, exc: sqlite3.DatabaseError) -> ResultsFileError:
        """The one-line error for an SQLite failure on this file."""
        text = str(exc).splitlines()[0] if str(exc) else type(exc).__name__
        if "not a database" in text:
            what = f"is not a SQLite database or is damaged ({text})"
        elif "malformed" in text or "corrupt" in text:
            what = f"is damaged ({text})"
        elif "locked" in text or "busy" in text:
            what = f"stayed locked by another process for {BUSY_TIMEOUT_S:g} s ({text})"
        elif "unable to open" in text:
            what = f"cannot be opened ({text})"
        else:
            what = f"cannot be used ({type(exc).__name__}: {text})"
        return ResultsFileError(f"results file {self.path!r} {what}")

    @_guarded
    def _state(self) -> str:
        """``"current"``, ``"legacy"`` (an earlier skycache's file) or ``"fresh"`` (empty); else an error."""
        app = self.db.execute("PRAGMA application_id").fetchone()[0]
        version = self.db.execute("PRAGMA user_version").fetchone()[0]
        tables = {r[0] for r in self.db.execute("SELECT name FROM sqlite_master WHERE type = 'table'")}
        tables -= {"sqlite_sequence", "sqlite_stat1"}
        if app == 0 and version == 0 and not tables:
            return "fresh"
        legacy = app == 0 and _TABLES <= tables and self._meta_version() == str(LEGACY_VERSION)
        if app != APPLICATION_ID and not legacy:
            found = f"application id {app:#x}" if app else f"tables {', '.join(sorted(tables)) or 'none'}"
            raise ResultsFileError(
                f"results file {self.path!r} is not a skycache results file ({found}); skycache writes nothing into it"
            )
        if not legacy and version != SCHEMA_VERSION:
            raise ResultsFileError(
                f"results file {self.path!r} has schema version {version}; this skycache reads version {SCHEMA_VERSION}"
            )
        check = self.db.execute("PRAGMA quick_check(1)").fetchone()[0]
        if check != "ok":
            first = next((line for line in check.splitlines() if not line.startswith("***")), check)
            raise ResultsFileError(
                f"results file {self.path!r} is damaged (integrity check: {first.strip()})"
            )
        return "legacy" if legacy else "current"

    def _meta_version(self) -> str | None:
        row = self.db.execute("SELECT value FROM meta WHERE key = 'schema_version'").fetchone()
        return row[0] if row else None

    @contextmanager
    def _write(self) -> Iterator[None]:
        """One write transaction, taken at once (``BEGIN IMMEDIATE``: no other writer in between)."""
        self._refuse_write()
        if not self._current:
            self._upgrade()
        self.db.execute("BEGIN IMMEDIATE")
        try:
            yield
        except BaseException:
            self.db.execute("ROLLBACK")
            raise
        self.db.execute("COMMIT")

    def _upgrade(self) -> None:
        """Create the schema in a fresh file or complete an earlier skycache's file, then switch to WAL."""
        self._refuse_write()
        cols = ", ".join(f"{name} {kind}" for name, kind in _COLUMNS.items())
        self.db.execute("BEGIN IMMEDIATE")
        try:
            if self._state() == "current":  # another process set the file up meanwhile
                self.db.execute("ROLLBACK")
                self._current = True
                return
            self.db.execute("CREATE TABLE IF NOT EXISTS meta (key TEXT PRIMARY KEY, value TEXT)")
            self.db.execute(
                f"CREATE TABLE IF NOT EXISTS cases (id INTEGER PRIMARY KEY AUTOINCREMENT, {cols}, "
                "UNIQUE (experiment, case_key))"
            )
            self.db.execute("CREATE INDEX IF NOT EXISTS cases_solve ON cases (solve_key, status)")
            self.db.execute(
                "CREATE TABLE IF NOT EXISTS runs (id INTEGER PRIMARY KEY AUTOINCREMENT, experiment TEXT, "
                "options TEXT, started_at TEXT, finished_at TEXT, seconds REAL, counts TEXT)"
            )
            self.db.execute(
                "CREATE TABLE IF NOT EXISTS claims (experiment TEXT NOT NULL, case_key TEXT NOT NULL, "
                "host TEXT NOT NULL, pid INTEGER NOT NULL, started INTEGER, token TEXT NOT NULL, "
                "claimed_at TEXT NOT NULL, PRIMARY KEY (experiment, case_key))"
            )
            self.db.execute(
                "INSERT OR REPLACE INTO meta VALUES ('schema_version', ?)", (str(SCHEMA_VERSION),)
            )
            self.db.execute(f"PRAGMA application_id = {APPLICATION_ID}")
            self.db.execute(f"PRAGMA user_version = {SCHEMA_VERSION}")
        except BaseException:
            self.db.execute("ROLLBACK")
            raise
        self.db.execute("COMMIT")
        self.db.execute("PRAGMA journal_mode = WAL")
        self._current = True

    def close(self) -> None:
        self.db.close()

    # ------------------------------------------------------------------ claims
    @_guarded
    def claim(self, experiment: str, case_key: str, since: int = 0) -> str:
        """Claim a case for this process before solving it, in one write transaction.

        Returns :data:`STORED` when a row for it was written after row ``since`` (another process
        finished it meanwhile), :data:`BUSY` when a live process holds it, else :data:`CLAIMED`
        (a claim of a process that is gone is taken over). :meth:`record` releases the claim.
        """
        with self._write():
            if self.db.execute(
                "SELECT 1 FROM cases WHERE experiment = ? AND case_key = ? AND id > ?",
                (experiment, case_key, since),
            ).fetchone():
                return STORED
            held = self.db.execute(
                "SELECT host, pid, started, token FROM claims WHERE experiment = ? AND case_key = ?",
                (experiment, case_key),
            ).fetchone()
            if held is not None and Owner(*held) != self.owner and Owner(*held).alive():
                return BUSY
            o = self.owner
            self.db.execute(
                "INSERT OR REPLACE INTO claims VALUES (?, ?, ?, ?, ?, ?, ?)",
                (experiment, case_key, o.host, o.pid, o.started, o.token, utc_now()),
            )
        return CLAIMED

    @_guarded
    def release_claims(self) -> None:
        """Drop every claim this store object holds (a run that stops early calls it)."""
        if not self._current or self.read_only:
            return
        with self._write():
            self.db.execute("DELETE FROM claims WHERE token = ?", (self.owner.token,))

    @_guarded
    def claims(self) -> list[dict[str, Any]]:
        """Every claim held now: experiment, case key, owner (host, pid, start time) and when it was taken."""
        if not self._current:
            return []
        cur = self.db.execute(
            "SELECT experiment, case_key, host, pid, started, claimed_at FROM claims ORDER BY rowid"
        )
        return [
            dict(zip(("experiment", "case_key", "host", "pid", "started", "claimed_at"), r, strict=True))
            for r in cur
        ]

    @_guarded
    def last_id(self) -> int:
        """The largest case row id so far (0 when empty); every later write gets a larger one."""
        return int(self.db.execute("SELECT COALESCE(MAX(id), 0) FROM cases").fetchone()[0])

    # ------------------------------------------------------------------ writing
    @_guarded
    def record(self, values: dict[str, Any], solution: Solution | None = None) -> int:
        """Insert (or replace) one case, release this process's claim on it and commit; returns the row id."""
        unknown = set(values) - set(_COLUMNS)
        if unknown:
            raise KeyError(f"unknown result columns: {sorted(unknown)}")
        row = {k: (json.dumps(v) if k in _JSON and v is not None else v) for k, v in values.items()}
        if solution is not None:
            row["solution"] = encode_solution(solution)
        names = ", ".join(row)
        marks = ", ".join("?" for _ in row)
        with self._write():
            cur = self.db.execute(
                f"INSERT OR REPLACE INTO cases ({names}) VALUES ({marks})", tuple(row.values())
            )
            self.db.execute(
                "DELETE FROM claims WHERE experiment = ? AND case_key = ? AND token = ?",
                (values.get("experiment"), values.get("case_key"), self.owner.token),
            )
        return int(cur.lastrowid)

    @_guarded
    def record_run(
        self,
        experiment: str,
        options: dict[str, Any],
        started_at: str,
        finished_at: str,
        seconds: float,
        counts: dict[str, int],
    ) -> None:
        """Log one harness invocation (its options, duration, and how many cases it solved/skipped)."""
        with self._write():
            self.db.execute(
                "INSERT INTO runs (experiment, options, started_at, finished_at, seconds, counts) "
                "VALUES (?, ?, ?, ?, ?, ?)",
                (
                    experiment,
                    json.dumps(options, default=str),
                    started_at,
                    finished_at,
                    seconds,
                    json.dumps(counts),
                ),
            )

    @_guarded
    def runs(self) -> list[dict[str, Any]]:
        """Every logged harness invocation, oldest first."""
        cur = self.db.execute(
            "SELECT experiment, options, started_at, finished_at, seconds, counts FROM runs ORDER BY id"
        )
        return [
            {
                "experiment": e,
                "options": json.loads(o),
                "started_at": s,
                "finished_at": f,
                "seconds": sec,
                "counts": json.loads(c),
            }
            for e, o, s, f, sec, c in cur
        ]

    # ------------------------------------------------------------------ reading
    @_guarded
    def finished_keys(
        self, experiment: str, include_failed: bool = True, sources: dict[tuple[str, str], str] | None = None
    ) -> set[str]:
        """Case keys of ``experiment`` already stored.

        Only successful ones unless ``include_failed``; with ``sources`` ((algorithm, backend) ->
        source fingerprint) only cases solved by that same code (the others are stale).
        """
        cur = self.db.execute(
            "SELECT case_key, algorithm, backend, status, source FROM cases WHERE experiment = ?",
            (experiment,),
        )
        return {
            key
            for key, algorithm, backend, status, source in cur
            if (include_failed or status == OK)
            and (sources is None or sources.get((algorithm, backend)) == source)
        }

    @_guarded
    def find_solved(self, solve_key: str, source: str | None) -> Row | None:
        """A successful original (not itself copied) row with this solve identity and solver source."""
        cur = self.db.execute(
            "SELECT * FROM cases WHERE solve_key = ? AND status = 'ok' AND reused_from IS NULL "
            "AND source IS ? ORDER BY id LIMIT 1",
            (solve_key, source),
        )
        rows = list(self._decode(cur))
        return rows[0] if rows else None

    @_guarded
    def rows(self, experiment: str | None = None, with_solution: bool = False) -> list[Row]:
        """Every stored case (of one experiment), in the order they were stored."""
        cols = "*" if with_solution else "id, " + ", ".join(c for c in _COLUMNS if c != "solution")
        sql = f"SELECT {cols} FROM cases" + (" WHERE experiment = ?" if experiment else "") + " ORDER BY id"
        return list(self._decode(self.db.execute(sql, (experiment,) if experiment else ())))

    @_guarded
    def rows_by_id(self, ids: list[int]) -> list[Row]:
        """The rows with these ids (without solutions), in id order."""
        marks = ", ".join("?" for _ in ids)
        cols = "id, " + ", ".join(c for c in _COLUMNS if c != "solution")
        return list(
            self._decode(
                self.db.execute(f"SELECT {cols} FROM cases WHERE id IN ({marks}) ORDER BY id", tuple(ids))
            )
        )

    @_guarded
    def solution(self, row_id: int) -> Solution | None:
        """The stored solution arrays of a row (None when not stored)."""
        blob = self.db.execute("SELECT solution FROM cases WHERE id = ?", (row_id,)).fetchone()
        return decode_solution(blob[0]) if blob and blob[0] is not None else None

    @_guarded
    def experiments(self) -> list[str]:
        """Names of the experiments with at least one stored case."""
        return [r[0] for r in self.db.execute("SELECT DISTINCT experiment FROM cases ORDER BY experiment")]

    def _decode(self, cur: sqlite3.Cursor) -> Iterator[Row]:
        names = [d[0] for d in cur.description]
        for raw in cur:
            values = dict(zip(names, raw, strict=True))
            for k in _JSON:
                if values.get(k) is not None:
                    values[k] = json.loads(values[k])
            if values.get("solution") is not None:
                values["solution"] = decode_solution(values["solution"])
            yield Row.from_columns(values.pop("id"), values)


def encode_solution(solution: Solution) -> bytes:
    """The solution arrays as an ``.npz`` blob (float64, exact)."""
    buf = io.BytesIO()
    np.savez_compressed(buf, q=solution.q, tau=solution.tau, Pu=solution.Pu, Ps=solution.Ps)
    return buf.getvalue()


def decode_solution(blob: bytes) -> Solution:
    """Inverse of :func:`encode_solution`."""
    with np.load(io.BytesIO(blob)) as data:
        return Solution(q=data["q"], tau=data["tau"], Pu=data["Pu"], Ps=data["Ps"])
