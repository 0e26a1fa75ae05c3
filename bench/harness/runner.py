"""Run an experiment's cases, storing each one in the results file the moment it finishes.

- Cases already in the file are skipped (resume); ``rerun_stale`` also re-solves those stored by
  other solver code, ``retry_failed`` those that failed.
- A case whose exact solve another experiment already stored is copied (``reused_from`` names
  the original row) instead of solved again.
- A case that raises is stored with status ``failed`` and its error, and the run goes on; the
  warnings a solver raises are kept with its case (``info["warnings"]``).
- Each case is claimed in the results file before it is solved (:meth:`~bench.harness.store.ResultStore.claim`):
  a case that another live process holds is left to it, one that another process stored meanwhile
  is skipped, so several processes sharing one file never solve a case twice.
- Cases run here one after another, or on an executor (:mod:`bench.harness.executors`: a process pool or a
  Dask cluster) through a bounded window of tasks in flight. Either way this process (the driver)
  alone claims, reuses and writes: one SQLite writer, whatever the number of workers.
- A task whose worker died (``BrokenProcessPool``, Dask's ``KilledWorker``, a cancelled task) is run
  again alone, with nothing else in flight, so the case that kills its worker is told apart from
  those that shared the loss; a task lost while alone more than ``retries`` times is stored as failed.
  A task function that raises on its worker (one that cannot import skycache, say) stores its cases
  as failed with that error.
- After the cold cases, warm passes (:mod:`bench.harness.warm_start`) solve again, from their grid
  neighbours' solutions, the BCD/NLP points that a neighbour's solution beats; the warm cases go
  through the same driver (executor, claims, reuse, resume) as the cold ones.
- Only an interrupt (Ctrl-C, a kill) stops a run, and then every case finished so far is on disk
  (and this run's claims are released). A run that completes is logged (options, command line,
  executor, duration, counts) in the file's ``runs`` table.
"""

from __future__ import annotations

import dataclasses
import sys
import time
from collections import deque
from collections.abc import Callable, Iterator
from concurrent.futures import FIRST_COMPLETED, Executor, Future, wait
from contextlib import contextmanager
from dataclasses import dataclass, field
from typing import Any

from rich.console import Console
from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn, TimeElapsedColumn

from skycache.bench.harness.executors import describe, lost_worker, slots, takes_gpu_flag
from skycache.bench.harness.experiments import Case, Options, build_cases, paper_sweep
from skycache.bench.harness.fingerprint import source_fingerprint
from skycache.bench.harness.store import BUSY, OK, STORED, ResultStore, Row
from skycache.bench.harness.sweep_file import Sweep
from skycache.bench.harness.tasks import (
    CaseOutcome,
    Task,
    TaskRunner,
    failed,
    identity_values,
    plan_tasks,
    run_task,
)
from skycache.bench.harness.warm_start import WarmCase, run_warm_passes, warm_enabled
from skycache.errors import ConfigError
from skycache.progress import PLAIN_EVERY_S
from skycache.provenance import utc_now

CaseHook = Callable[[Case, dict[str, Any]], None]
"""``hook(case, stored_values)``: called after each case is stored (tests use it to interrupt a run)."""
DEFAULT_RETRIES = 2
"""How often a task whose worker died while it ran alone is run again before its cases are stored
as failed (so at most 1 + 2 solo attempts)."""
WINDOW_PER_SLOT = 2
"""Tasks in flight per worker slot of the executor: each worker has its next task at hand."""


@dataclass
class RunLog:
    """What one :func:`run_experiment` call did, by case key (``claimed``: left to another live process;
    ``warm``: the warm cases decided, each also in one of the other lists)."""

    experiment: str
    total: int
    solved: list[str] = field(default_factory=list)
    reused: list[str] = field(default_factory=list)
    skipped: list[str] = field(default_factory=list)
    claimed: list[str] = field(default_factory=list)
    failed: list[str] = field(default_factory=list)
    warm: list[str] = field(default_factory=list)
    seconds: float = 0.0


def run_experiment(
    experiment: str | Sweep,
    options: Options,
    store: ResultStore,
    *,
    retry_failed: bool = False,
    rerun_stale: bool = False,
    reuse: bool = True,
    show_progress: bool = True,
    after_case: CaseHook | None = None,
    executor: Executor | None = None,
    ga_batch: bool | None = None,
    retries: int = DEFAULT_RETRIES,
    runner: TaskRunner = run_task,
    warm_start: bool | None = None,
) -> RunLog:
    """Run every case of ``experiment`` (a paper experiment's name or a :class:`Sweep`) not yet in
    ``store``; returns what ran, was reused, skipped or left to another process.

    ``retry_failed`` runs stored failures again; ``rerun_stale`` re-solves cases stored by solver
    code other than the current one (:func:`~bench.harness.fingerprint.source_fingerprint`). ``executor``
    (None: this process, one case after another) runs the tasks; ``ga_batch`` groups GA cases into
    :func:`skycache.ga.run_ga_batch` tasks (None: on CUDA only; :func:`bench.harness.tasks.plan_tasks`);
    ``retries`` bounds the runs of a task whose worker died; ``runner`` is the top-level function
    the workers call with each task. ``warm_start`` turns the warm passes on or off for every panel
    (None: each panel's ``warm_start`` key, default on; off for ``--quick`` cases).
    """
    if isinstance(retries, bool) or not isinstance(retries, int) or retries < 0:
        raise ConfigError(f"retries must be an integer >= 0, got {retries!r}")
    cases = build_cases(experiment, options)
    name = cases[0].experiment
    sources = {(c.algorithm, c.backend): source_fingerprint(c.algorithm, c.backend) for c in cases}
    since = store.last_id()
    done = store.finished_keys(name, not retry_failed, sources if rerun_stale else None)
    log = RunLog(name, len(cases))
    started, start = utc_now(), time.perf_counter()
    try:
        with _progress(name, len(cases), show_progress, executor is None) as bar:
            for case in cases:
                if case.key in done:
                    log.skipped.append(case.key)
                    bar.finish(case, "skipped", ran=False)
            tasks = plan_tasks([c for c in cases if c.key not in done], ga_batch, slots(executor))
            driver = _Driver(store, executor, runner, retries, bar, log, reuse, after_case, since)
            driver.run(tasks)
            sweep = paper_sweep(experiment) if isinstance(experiment, str) else experiment
            warm = [c for c in cases if warm_enabled(c, sweep, warm_start)]
            if warm:
                _warm_passes(warm, driver, ga_batch, done, sources if rerun_stale else None)
    finally:
        store.release_claims()
    log.seconds = time.perf_counter() - start
    store.record_run(
        name,
        {
            **dataclasses.asdict(options),
            "command": list(sys.argv),
            "executor": describe(executor),
            "ga_batch": ga_batch,
            "warm_start": warm_start,
        },
        started,
        utc_now(),
        log.seconds,
        {k: len(getattr(log, k)) for k in ("solved", "reused", "skipped", "claimed", "failed", "warm")},
    )
    return log


class _Driver:
    """Claims, submits and records the tasks of one run (see the module docstring).

    A case whose exact solve (``solve_key``) is in flight waits for it and is then copied from it
    (``reuse``), as in the serial loop, instead of being solved twice at once.
    """

    def __init__(
        self,
        store: ResultStore,
        executor: Executor | None,
        runner: TaskRunner,
        retries: int,
        bar: _Bar,
        log: RunLog,
        reuse: bool,
        after_case: CaseHook | None,
        since: int,
    ) -> None:
        self.store, self.executor, self.runner, self.retries = store, executor, runner, retries
        self.bar, self.log, self.reuse, self.after_case, self.since = bar, log, reuse, after_case, since
        self.window = WINDOW_PER_SLOT * slots(executor) if executor is not None else 1
        self.pending: deque[Task] = deque()
        self.suspects: deque[Task] = deque()  # lost with others in flight: run again alone
        self.losses: dict[tuple[str, ...], int] = {}  # by the task's case keys
        self.inflight: dict[Future, tuple[Task, bool]] = {}  # future -> (task, submitted alone)
        self.waiting: dict[str, list[Case]] = {}  # solve key in flight -> cases with the same solve

    def run(self, tasks: list[Task]) -> None:
        self.pending.extend(tasks)
        try:
            while self.pending or self.suspects or self.inflight:
                self._fill()
                if not self.inflight:
                    continue
                finished, _ = wait(list(self.inflight), return_when=FIRST_COMPLETED)
                for future in [f for f in self.inflight if f in finished]:
                    self._collect(future)
        finally:
            for future in self.inflight:
                future.cancel()

    def _collect(self, future: Future) -> None:
        task, alone = self.inflight.pop(future)
        try:
            outcomes = future.result()
        except Exception as exc:  # noqa: BLE001 - a worker's error becomes its cases' stored failure
            if not lost_worker(exc):  # the task function itself raised on the worker (e.g. an import)
                outcomes = [
                    failed(c, utc_now(), f"{type(exc).__name__}: {exc}", {"warnings": []}) for c in task
                ]
            else:
                keys = tuple(c.key for c in task)
                self.losses[keys] = self.losses.get(keys, 0) + 1
                if not alone or self.losses[keys] <= self.retries:
                    self.bar.lost(task)
                    self.suspects.append(task)
                    return
                outcomes = [_lost(c, self.losses[keys], exc) for c in task]
        self._record(task, outcomes)
        for case in task:  # the cases that waited for this solve: copy it now, or solve them
            self.pending.extendleft((c,) for c in reversed(self.waiting.pop(case.solve_key, [])))

    def _fill(self) -> None:
        """Submit tasks up to the window; while a task is being retried alone, nothing else."""
        while True:
            isolating = bool(self.suspects) or any(alone for _, alone in self.inflight.values())
            if isolating:
                if self.inflight or not self.suspects:
                    return
                task = self.suspects.popleft()
            elif self.pending and len(self.inflight) < self.window:
                task = self._take(self.pending.popleft())
                if not task:
                    continue
            else:
                return
            # only a retried suspect runs alone; a first task is joined by others up to the window
            self.inflight[self._submit(task)] = (task, isolating)
            if self.executor is None:
                return

    def _take(self, task: Task) -> Task:
        """Claim the cases of ``task``; record those another experiment already solved; hold back those
        whose solve is in flight; return the rest."""
        todo = []
        solving = {c.solve_key for t, _ in self.inflight.values() for c in t}
        for case in task:
            if self.reuse and case.solve_key in solving | {c.solve_key for c in todo}:
                self.waiting.setdefault(case.solve_key, []).append(case)
                continue
            claim = self.store.claim(case.experiment, case.key, self.since)
            if claim in (STORED, BUSY):
                (self.log.skipped if claim == STORED else self.log.claimed).append(case.key)
                self.bar.finish(case, "skipped" if claim == STORED else "claimed", ran=False)
                continue
            values, solution = _reused(case, self.store) if self.reuse else (None, None)
            if values is None:
                todo.append(case)
                continue
            self.store.record(values, solution)
            self.log.reused.append(case.key)
            self.bar.finish(case, "reused", ran=False)
            if self.after_case is not None:
                self.after_case(case, values)
        return tuple(todo)

    def _submit(self, task: Task) -> Future:
        self.bar.running(task)
        if self.executor is None:
            future: Future = Future()
            future.set_result(self.runner(task, self.bar.solver_progress))
            return future
        try:
            if takes_gpu_flag(self.executor):
                return self.executor.submit(self.runner, task, gpu=any(c.device == "cuda" for c in task))
            return self.executor.submit(self.runner, task)
        except Exception as exc:
            if not lost_worker(exc):
                raise
            future = Future()
            future.set_exception(exc)
            return future

    def _record(self, task: Task, outcomes: list[CaseOutcome]) -> None:
        by_key = {o.key: o for o in outcomes}
        for case in task:
            outcome = by_key[case.key]
            self.store.record(outcome.values, outcome.solution)
            state = outcome.values["status"]
            (self.log.solved if state == OK else self.log.failed).append(case.key)
            self.bar.finish(case, state, ran=True)
            if self.after_case is not None:
                self.after_case(case, outcome.values)


def _warm_passes(
    cases: list[Case],
    driver: _Driver,
    ga_batch: bool | None,
    done: set[str],
    sources: dict[tuple[str, str], str] | None,
) -> None:
    """The warm passes over ``cases`` (:func:`bench.harness.warm_start.run_warm_passes`), run by ``driver``;
    with ``sources`` (``rerun_stale``) only rows of the current solver code count."""
    store, log = driver.store, driver.log

    def stored_rows() -> list[Row]:
        fresh = lambda r: sources is None or sources.get((r.algorithm, r.backend)) == r.source
        return [r for r in store.rows(cases[0].experiment) if r.ok and fresh(r)]

    def run(todo: list[WarmCase]) -> None:
        log.total += len(todo)
        driver.bar.grow(len(todo))
        driver.run(plan_tasks(list(todo), ga_batch, slots(driver.executor)))

    decided = run_warm_passes(cases, store, stored_rows, run, done)
    log.warm = [w.key for w in decided]
    log.skipped += [w.key for w in decided if w.key in done]
    log.total += sum(w.key in done for w in decided)


def _lost(case: Case, times: int, exc: BaseException) -> CaseOutcome:
    return failed(
        case,
        utc_now(),
        f"WorkerLost: the worker running this case died {times} times, the last "
        f"time alone ({type(exc).__name__}: {exc}); not retried further",
        {"warnings": []},
    )


def _reused(case: Case, store: ResultStore) -> tuple[dict[str, Any] | None, Any]:
    """The stored values of an identical solve from another experiment, relabelled for ``case``."""
    source = store.find_solved(case.solve_key, source_fingerprint(case.algorithm, case.backend))
    if source is None:
        return None, None
    values = {k: v for k, v in source.columns().items() if k != "solution"}
    values.update(identity_values(case), reused_from=source.id)
    return values, store.solution(source.id)


class _Bar:
    """A rich bar of cases done / total and running (on stderr), and in the serial loop a second bar
    for the current case's solver."""

    def __init__(self, progress: Progress | None, experiment: str, total: int, serial: bool) -> None:
        self.progress = progress
        self.total = total
        self.done = 0
        self.active = 0
        if progress is None:
            return
        self.cases = progress.add_task(experiment, total=total, note="", running="running 0")
        self.solver = (
            progress.add_task("  solver", total=None, note="", running="", visible=False) if serial else None
        )

    def grow(self, cases: int) -> None:
        """``cases`` more to run (warm cases, decided after the cold ones)."""
        self.total += cases
        if self.progress is not None:
            self.progress.update(self.cases, total=self.total)

    def running(self, task: Task) -> None:
        self.active += len(task)
        if self.progress is None:
            return
        label = task[0].label + (f" (+{len(task) - 1} in its GA batch)" if len(task) > 1 else "")
        self.progress.update(self.cases, running=f"running {self.active}", note=label)
        if self.solver is not None:
            self.progress.reset(self.solver, total=None, visible=True, note="", running="")

    def lost(self, task: Task) -> None:
        """``task`` left the workers without a result (it will run again)."""
        self.active -= len(task)

    def finish(self, case: Case, state: str, ran: bool) -> None:
        self.done += 1
        self.active -= int(ran)
        if self.progress is None:
            return
        self.progress.update(
            self.cases, completed=self.done, running=f"running {self.active}", note=f"{case.label}: {state}"
        )
        if self.solver is not None:
            self.progress.update(self.solver, visible=False)
        if state not in (OK, "skipped", "reused", "claimed"):
            self.progress.console.print(f"[red]case failed[/red] {case.label}")

    def solver_progress(self, done: int, steps: int, best: float) -> None:
        if self.progress is not None and self.solver is not None:
            self.progress.update(self.solver, completed=done, total=steps, note=f"best {best / 1e6:.3f} Mbit")


class _PlainBar(_Bar):
    """The same reports as plain lines on stderr, where stderr is no terminal (a log, a pipe, CI): a
    line per finished case, and for the solver of the serial loop at most one per
    :data:`skycache.progress.PLAIN_EVERY_S` seconds (a rich bar there is cut to its first columns)."""

    def __init__(self, experiment: str, total: int, stream) -> None:
        super().__init__(None, experiment, total, serial=False)
        self.experiment, self.stream = experiment, stream
        self.started = self.printed = time.perf_counter()

    def finish(self, case: Case, state: str, ran: bool) -> None:
        super().finish(case, state, ran)
        failed = "" if state in (OK, "skipped", "reused", "claimed") else "case failed: "
        self._line(f"{self.done}/{self.total} cases, running {self.active}; {failed}{case.label}: {state}")

    def solver_progress(self, done: int, steps: int, best: float) -> None:
        if time.perf_counter() - self.printed >= PLAIN_EVERY_S:
            self._line(f"solver {done}/{steps}, best {best / 1e6:.3f} Mbit")

    def _line(self, text: str) -> None:
        elapsed = time.perf_counter() - self.started
        print(f"{self.experiment}: {text} ({elapsed:.0f} s)", file=self.stream, flush=True)
        self.printed = time.perf_counter()


@contextmanager
def _progress(experiment: str, total: int, enabled: bool, serial: bool) -> Iterator[_Bar]:
    if not enabled:
        yield _Bar(None, experiment, total, serial)
        return
    if not sys.stderr.isatty():
        yield _PlainBar(experiment, total, sys.stderr)
        return
    columns = (
        TextColumn("{task.description}"),
        BarColumn(),
        MofNCompleteColumn(),
        TextColumn("{task.fields[running]}"),
        TimeElapsedColumn(),
    )
    with Progress(*columns, TextColumn("{task.fields[note]}"), console=Console(stderr=True)) as bar:
        yield _Bar(bar, experiment, total, serial)
