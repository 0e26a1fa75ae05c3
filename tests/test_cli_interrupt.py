"""Ctrl-C: GA, BCD, NLP and DRL hand back their best so far (status "interrupted"), ``skycache solve``
saves it and exits 130; a second Ctrl-C saves nothing and says so; ``skycache bench`` stops with 130
and keeps every finished case. Real SIGINTs, to this process (the solver loops) and to child processes."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path

import numpy as np
import pytest

from skycache.bcd import BCDConfig
from skycache.bcd.solver import solve as solve_bcd
from skycache.bench.harness.store import ResultsFileError, ResultStore
from skycache.drl import DRLConfig
from skycache.drl.agent import solve as solve_drl
from skycache.errors import SolveInterrupted
from skycache.ga import GAConfig
from skycache.ga.algorithm import GAInterrupted, solve
from skycache.interrupt import FIRST_INTERRUPT_NOTICE, deferred_interrupt
from skycache.kernels.numpy_backend import evaluate_solution
from skycache.nlp import NLPConfig
from skycache.nlp.solver import solve as solve_nlp
from skycache.scenario import Scenario
from skycache.schemes import make_scheme
from skycache.solution import Solution, SolutionFile

SKYCACHE = [sys.executable, "-m", "skycache"]


def _sigint_at(call: int, times: int = 1):
    """A progress callback that sends this process ``times`` SIGINTs at its ``call``-th report."""
    calls = []

    def progress(done: int, total: int, best: float) -> None:
        calls.append(done)
        if len(calls) == call:
            for _ in range(times):
                os.kill(os.getpid(), signal.SIGINT)

    return progress, calls


def test_the_ga_stops_after_the_chunk_in_flight_and_hands_back_its_best():
    sc = Scenario.preset("reference", T=5.0)
    progress, calls = _sigint_at(3)
    with pytest.raises(GAInterrupted) as info:
        solve(
            make_scheme(sc, "com"),
            GAConfig(population=20, max_generations=10_000, history_every=5),
            "numpy",
            "cpu",
            progress,
        )
    (result,) = info.value.results
    assert calls == [5, 10, 15] and result.status == "interrupted" and result.iterations == 15
    assert len(result.history) == 4 and result.info["history_generations"] == [0, 5, 10, 15]
    reference = evaluate_solution(result.scenario, result.solution)  # the saved numbers are the reference's
    np.testing.assert_array_equal(result.evaluation.throughput, reference.throughput)
    assert signal.getsignal(signal.SIGINT) is signal.default_int_handler


def test_a_second_ctrl_c_stops_the_ga_at_once_without_results():
    progress, calls = _sigint_at(2, times=2)
    with pytest.raises(KeyboardInterrupt) as info:
        solve(
            make_scheme(Scenario.preset("reference", T=5.0), "com"),
            GAConfig(population=20, max_generations=10_000, history_every=5),
            "numpy",
            "cpu",
            progress,
        )
    assert not isinstance(info.value, GAInterrupted) and calls == [5, 10]
    assert signal.getsignal(signal.SIGINT) is signal.default_int_handler


def test_ga_interrupted_is_the_shared_solve_interrupted():
    assert issubclass(GAInterrupted, SolveInterrupted) and issubclass(SolveInterrupted, KeyboardInterrupt)


def test_the_deferral_records_the_first_sigint_and_raises_on_the_second():
    with deferred_interrupt() as interrupted:
        assert not interrupted()
        os.kill(os.getpid(), signal.SIGINT)
        assert interrupted()
        with (
            pytest.raises(KeyboardInterrupt),
            deferred_interrupt() as inner,
        ):  # nested: a no-op, no new deferral
            assert not inner()
            os.kill(os.getpid(), signal.SIGINT)
    assert signal.getsignal(signal.SIGINT) is signal.default_int_handler


class _StderrInAWrite:
    """A stand-in for ``sys.stderr`` in the middle of a write, as a signal handler meets it: Python's
    buffered writer refuses the re-entrant write with ``RuntimeError``; its descriptor is a pipe's."""

    def __init__(self, fd: int) -> None:
        self.fd = fd

    def write(self, text: str) -> int:
        raise RuntimeError("reentrant call inside <_io.BufferedWriter name='<stderr>'>")

    def flush(self) -> None:
        raise RuntimeError("reentrant call inside <_io.BufferedWriter name='<stderr>'>")

    def fileno(self) -> int:
        return self.fd


def test_the_first_sigint_s_notice_is_written_even_when_it_interrupts_a_write_to_stderr(monkeypatch):
    read_end, write_end = os.pipe()
    monkeypatch.setattr(sys, "stderr", _StderrInAWrite(write_end))
    with deferred_interrupt() as interrupted:
        os.kill(os.getpid(), signal.SIGINT)
        assert interrupted()
    os.close(write_end)
    with os.fdopen(read_end) as pipe:
        assert FIRST_INTERRUPT_NOTICE in pipe.read().splitlines()


def _interrupted_result(run, sends_at: int):
    """``run(progress)``'s :class:`SolveInterrupted` result after a SIGINT at the ``sends_at``-th progress
    report, with the reports seen; checks that the result carries the reference's evaluation."""
    progress, calls = _sigint_at(sends_at)
    with pytest.raises(SolveInterrupted) as info:
        run(progress)
    (result,) = info.value.results
    assert result.status == "interrupted"
    reference = evaluate_solution(result.scenario, result.solution)
    np.testing.assert_array_equal(result.evaluation.throughput, reference.throughput)
    np.testing.assert_array_equal(result.evaluation.feasible, reference.feasible)
    assert signal.getsignal(signal.SIGINT) is signal.default_int_handler
    return result, calls


def test_the_nlp_stops_after_the_ipopt_solve_in_flight():
    sc = Scenario.preset("reference", T=10.0)
    config = NLPConfig(kinds=("initial", "line", "random"), random_starts=40, workers=1)
    result, calls = _interrupted_result(
        lambda progress: solve_nlp(make_scheme(sc, "com"), config, progress=progress), 3
    )
    # UAV 0 solved the 3 starts before the signal and no more (feasible); UAV 1 none, and none of its
    # start points is feasible at T = 10 s: it keeps the authors' initial point, infeasible by the reference
    assert calls == [1, 2, 3] and result.info["starts_solved"] == [3, 0]
    assert (
        result.evaluation.feasible.tolist() == [True, False]
        and result.info["uav"][1]["stopped"] == "interrupted"
    )
    initial = Solution.initial(sc)
    for name in ("q", "tau", "Pu", "Ps"):
        np.testing.assert_array_equal(getattr(result.solution, name)[1], getattr(initial, name)[1])


def test_the_nlp_workers_stop_after_their_ipopt_solves_in_flight():
    sc = Scenario.preset("reference", T=10.0)
    config = NLPConfig(kinds=("initial", "line", "random"), random_starts=40, workers=2)
    result, _ = _interrupted_result(
        lambda progress: solve_nlp(make_scheme(sc, "com"), config, progress=progress), 3
    )
    # both UAVs ran side by side: each stopped after the start in flight when the signal was forwarded
    solved = result.info["starts_solved"]
    assert result.info["workers"] == 2 and 3 <= sum(solved) < 2 * 43
    assert [u["stopped"] for u in result.info["uav"]] == ["interrupted", "interrupted"]


def test_bcd_stops_before_the_next_outer_iteration():
    sc = Scenario.preset("reference", T=10.0)
    config = BCDConfig(starts="initial", max_outer=10_000, epsilon=1e-12, workers=1)
    result, calls = _interrupted_result(
        lambda progress: solve_bcd(make_scheme(sc, "com"), config, progress=progress), 1
    )
    # the signal came in UAV 0's first outer iteration: it completes that one; UAV 1 keeps its start point,
    # the authors' initial point
    assert result.info["outer_iterations"] == [1, 0] and result.info["uav_status"] == ["interrupted"] * 2
    assert (
        sum(result.info["starts"][0][0]["updates"]["power"].values()) == 1
    )  # one power step: one outer iteration
    initial = Solution.initial(sc)
    np.testing.assert_array_equal(result.solution.q[1], initial.q[1])
    assert calls[0] == 1 and len(calls) < 2 * (2 * config.max_inner + 1)


@pytest.mark.parametrize("agent", ["lean", "sb3"])
def test_drl_stops_after_the_episode_in_flight_with_the_greedy_episode(agent):
    sc = Scenario.preset("reference", T=5.0)
    config = DRLConfig(episodes=100_000, learning_starts=20, agent=agent)
    result, calls = _interrupted_result(
        lambda progress: solve_drl(make_scheme(sc, "com"), config, progress=progress), 4
    )
    assert calls == [1, 2, 3, 4] and result.iterations == 4 and result.info["episodes"] == 4


EVENT_TIMEOUT_S = 600.0
"""The most seconds a child process may take to report an event (generous: two suites may share 2 cores)."""
PROGRESS = "skycache-test progress"
"""The line prefix :data:`SHOW_PROGRESS` writes to stderr for every progress report of the solver."""
SHOW_PROGRESS = f"""
import sys

import skycache.solvers as registry

PREFIX = {PROGRESS!r}
solve = registry.solve


def solve_reporting(*args, **kwargs):
    # registry.solve(algorithm, scheme, config, backend, device, progress, ...): every call of the
    # solver's progress callback is one line on stderr, then goes on to the CLI's own display
    args = list(args)
    shown = args[5] if len(args) > 5 else kwargs.get("progress")

    def progress(done, total, best):
        print(PREFIX, "%d/%d" % (done, total), file=sys.stderr, flush=True)
        if shown is not None:
            shown(done, total, best)

    if hasattr(shown, "stage"):
        progress.stage = shown.stage
    if len(args) > 5:
        args[5] = progress
    else:
        kwargs["progress"] = progress
    return solve(*args, **kwargs)


registry.solve = solve_reporting
from skycache.cli import main, solve_cmd

if solve_cmd.solve is not solve_reporting:
    sys.exit("test_cli_interrupt: skycache solve no longer calls skycache.solvers.solve by that name")
sys.exit(main(sys.argv[1:]))
"""
"""``python -c SHOW_PROGRESS ARGV`` is ``skycache ARGV`` with every progress report of the solver on
stderr as a ``PROGRESS done/total`` line (an event the tests wait for); nothing else changes."""


CHILDREN: list[subprocess.Popen] = []
"""The child processes the running test started (killed at its end if still running)."""


@pytest.fixture(autouse=True)
def no_orphans():
    """A test that fails while its child still solves must not leave the child running."""
    yield
    while CHILDREN:
        proc = CHILDREN.pop()
        if proc.poll() is None:
            proc.kill()
            proc.wait(timeout=60)  # killed: it exits (its pipes may still be read by a Child's threads)


class Child:
    """``skycache ARGV`` (with :data:`SHOW_PROGRESS`) as a child process whose stdout and stderr lines
    are read as they come, so a test can wait for an event the solver reports before each signal."""

    def __init__(self, argv: list[str]) -> None:
        self.proc = subprocess.Popen(
            [sys.executable, "-c", SHOW_PROGRESS, *argv],
            stdout=subprocess.PIPE,
            stderr=subprocess.PIPE,
            text=True,
        )
        CHILDREN.append(self.proc)
        self.lines: dict[str, list[str]] = {"stdout": [], "stderr": []}
        self._changed = threading.Condition()
        self._open = 2
        self._readers = [
            threading.Thread(target=self._read, args=(name, getattr(self.proc, name)), daemon=True)
            for name in self.lines
        ]
        for reader in self._readers:
            reader.start()

    def _read(self, name: str, stream) -> None:
        for line in stream:
            with self._changed:
                self.lines[name].append(line.rstrip("\n"))
                self._changed.notify_all()
        with self._changed:
            self._open -= 1
            self._changed.notify_all()

    def wait_for(self, what: str, found) -> str:
        """The first line of stderr for which ``found(line)`` is true, once the child wrote it; fails
        if the child ends first or :data:`EVENT_TIMEOUT_S` passes."""
        deadline = time.monotonic() + EVENT_TIMEOUT_S
        seen = 0
        with self._changed:
            while True:
                lines = self.lines["stderr"]
                for line in lines[seen:]:
                    if found(line):
                        return line
                seen = len(lines)
                assert self._open, f"the child ended before {what}: {self.tail()}"
                left = deadline - time.monotonic()
                assert left > 0, f"no {what} within {EVENT_TIMEOUT_S} s: {self.tail()}"
                self._changed.wait(left)

    def tail(self, n: int = 15) -> dict[str, list[str]]:
        """The last ``n`` lines of each stream so far (for a failure message)."""
        return {name: lines[-n:] for name, lines in self.lines.items()}

    def wait_for_progress(self, at_least: int = 1) -> None:
        """Until the solver's progress report has counted ``at_least`` steps."""
        self.wait_for(
            f"progress report of step {at_least}",
            lambda line: PROGRESS in line and int(line.split(PROGRESS)[1].split("/")[0]) >= at_least,
        )

    def interrupt(self) -> None:
        """One SIGINT, to a child still running."""
        assert self.proc.poll() is None, f"ended before the signal: {self.tail()}"
        self.proc.send_signal(signal.SIGINT)

    def interrupt_twice(self) -> None:
        """A SIGINT, then, once the solver's deferral has recorded it (its notice on stderr), a second.
        The notice may share its line with a worker's IPOPT log (two processes write to one pipe, and
        C's unbuffered stderr writes a row in pieces): it is looked for within lines."""
        self.interrupt()
        self.wait_for("the notice of the first Ctrl-C", lambda line: FIRST_INTERRUPT_NOTICE in line)
        self.interrupt()

    def finish(self) -> tuple[str, str]:
        """stdout and stderr of the child, once it has ended (within 120 s of the last signal)."""
        self.proc.wait(timeout=120)
        for reader in self._readers:
            reader.join(timeout=60)
        return tuple("".join(f"{line}\n" for line in self.lines[name]) for name in ("stdout", "stderr"))


def _saved_interrupted(child: Child, out: Path) -> dict:
    """The summary of the run ``child`` saved in ``out`` after Ctrl-C; checks exit code 130, no traceback,
    status "interrupted" in summary and solution file, and the summary's numbers are the reference's."""
    stdout, stderr = child.finish()
    assert child.proc.returncode == 130, stderr
    assert "Traceback" not in stderr and "the best solution so far is saved in" in stderr
    summary = json.loads((out / "summary.json").read_text())
    file = SolutionFile.read(out / "solution.json")
    assert summary["status"] == "interrupted" and file.solver["status"] == "interrupted"
    ev = evaluate_solution(file.scenario, file.solution)
    assert np.isclose(summary["total_throughput_mbit"], ev.throughput.sum() / 1e6, rtol=1e-12)
    assert summary["feasible"] == ev.feasible.tolist()
    assert "status interrupted" in stdout.splitlines()[0] and stdout.splitlines()[-1].startswith("feasible: ")
    return summary


def test_sigint_to_skycache_solve_saves_the_ga_best_so_far(tmp_path):
    out = tmp_path / "run"
    argv = ["solve", "--backend", "numpy", "--set", "T=5", "--generations", "100000000"]
    child = Child([*argv, "--quiet", "--out", str(out)])
    child.wait_for_progress()  # the first chunk of generations is done
    child.interrupt()
    summary = _saved_interrupted(child, out)
    assert 0 < summary["iterations"] < 100_000_000


def test_sigint_to_skycache_solve_saves_the_nlp_best_so_far(tmp_path):
    out = tmp_path / "run"
    argv = ["solve", "--algo", "nlp", "--set", "T=10", "--nlp-kinds", "hover,random"]
    child = Child([*argv, "--nlp-random-starts", "100", "--quiet", "--out", str(out)])
    child.wait_for_progress()  # UAV 0's first start is solved
    child.interrupt()
    summary = _saved_interrupted(child, out)
    solved = summary["info"]["starts_solved"]
    assert summary["feasible"] == [True, True] and 0 < sum(solved) < 2 * 105
    assert "interrupted" in [u["stopped"] for u in summary["info"]["uav"]]


@pytest.mark.parametrize("workers", [1, 2])
def test_sigint_to_skycache_solve_saves_the_bcd_best_so_far(tmp_path, workers):
    out = tmp_path / "run"
    argv = ["solve", "--algo", "bcd", "--set", "T=30", "--bcd-starts", "structured"]
    argv += ["--bcd-workers", str(workers), "--bcd-max-outer", "10000", "--bcd-epsilon", "1e-12"]
    child = Child([*argv, "--quiet", "--out", str(out)])
    child.wait_for_progress()  # a first block update is done
    child.interrupt()
    summary = _saved_interrupted(child, out)
    assert summary["feasible"] == [True, True] and summary["info"]["workers"] == workers
    assert "interrupted" in [s["status"] for runs in summary["info"]["starts"] for s in runs]


def test_sigint_to_skycache_solve_saves_the_drl_greedy_episode(tmp_path):
    out = tmp_path / "run"
    argv = ["solve", "--algo", "drl", "--set", "T=5", "--drl-episodes", "100000000"]
    child = Child([*argv, "--quiet", "--out", str(out)])
    child.wait_for_progress()  # the first training episode is finished
    child.interrupt()
    summary = _saved_interrupted(child, out)
    assert 0 < summary["iterations"] == summary["info"]["episodes"] < 100_000_000
    assert (out / "drl_model.pt").is_file()


def test_a_second_sigint_to_skycache_solve_saves_nothing_and_says_so(tmp_path):
    out = tmp_path / "run"  # both SIGINTs come within one outer iteration of BCD (seconds at T = 60 s)
    argv = ["solve", "--algorithm", "bcd", "--set", "T=60", "--bcd-starts", "structured"]
    child = Child([*argv, "--bcd-workers", "1", "--quiet", "--out", str(out)])
    child.wait_for_progress()  # the first outer iteration is under way
    child.interrupt_twice()
    stdout, stderr = child.finish()
    assert child.proc.returncode == 130 and stdout == "", stderr
    assert (
        stderr.strip()
        .splitlines()[-1]
        .startswith("skycache: interrupted: solver bcd handed back no solution, so nothing was saved")
    )
    assert "Traceback" not in stderr and not out.exists()  # the folder it made is gone again


def _ipopt_iteration(line: str) -> bool:
    """A row of IPOPT's iteration log for an iteration after the first (``  12  -3.4e+02 ...``)."""
    fields = line.split()
    return len(fields) > 2 and fields[0].rstrip("r").isdigit() and int(fields[0].rstrip("r")) >= 1


def _ipopt_solves_begun(n: int):
    """A predicate true at the line where IPOPT's problem statistics (printed once as a solve begins) have
    come ``n`` times; looked for within lines, as two workers' logs share the pipe."""
    seen = [0]

    def found(line: str) -> bool:
        seen[0] += line.count("Total number of variables")
        return seen[0] >= n

    return found


@pytest.mark.parametrize("workers", [1, 2])
def test_a_second_sigint_within_an_ipopt_solve_ends_it_and_the_nlp_still_saves(tmp_path, workers):
    out = tmp_path / "run"  # at T = 200 s one IPOPT solve on the 400 slots takes seconds: both SIGINTs
    # come within it (no coarse grid, where a solve takes a tenth of a second)
    argv = ["solve", "--algo", "nlp", "--set", "T=200", "--nlp-kinds", "initial", "--nlp-print-level", "5"]
    argv += ["--nlp-coarse-slots", "none"]
    child = Child([*argv, "--nlp-workers", str(workers), "--quiet", "--out", str(out)])
    # IPOPT's log goes to stderr: every UAV's solve has begun (its problem statistics; with two workers
    # a loaded machine may start UAV 1's later, and a UAV stopped before its start solves none), then
    # an iteration
    child.wait_for(f"IPOPT's problem statistics of {workers} UAVs", _ipopt_solves_begun(workers))
    child.wait_for("IPOPT's first iteration", _ipopt_iteration)
    child.interrupt_twice()  # CasADi catches the second in IPOPT's callback: the solve ends at its iterate
    summary = _saved_interrupted(child, out)
    # with two workers UAV 1 ran beside UAV 0; IPOPT's log of the two comes in buffered chunks, so
    # which of the two solves the second SIGINT cut short is left open
    assert summary["info"]["starts_solved"] == [1, workers - 1]
    records = [r for uav in summary["info"]["uav"] for r in uav["starts"]]
    assert "NonIpopt_Exception_Thrown" in [r["status"] for r in records]
    assert all(r["iterations"] < 3000 for r in records)


SWEEP = """
name = "interrupt"
algorithms = ["ga"]
[fixed]
T = 5.0
S = 10e6
[config.ga]
max_generations = 20
population = 20
[[variants]]
algorithm = "ga"
name = "long"
config = { max_generations = 100000000 }
"""


def test_sigint_to_skycache_bench_keeps_every_finished_case(tmp_path):
    sweep, results = tmp_path / "interrupt.toml", tmp_path / "results.sqlite"
    sweep.write_text(SWEEP)
    argv = ["bench", "sweep", str(sweep), "--results", str(results), "--quiet"]
    proc = subprocess.Popen([*SKYCACHE, *argv], stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    CHILDREN.append(proc)
    deadline = time.monotonic() + EVENT_TIMEOUT_S
    while not _stored_and_claimed(results):  # the short case is stored, the long one is claimed
        assert proc.poll() is None, f"ended before the signal: {proc.communicate()}"
        assert time.monotonic() < deadline, "the first case was never stored, or the second never claimed"
        time.sleep(0.1)  # polling the store, the events' record; no wait for the child's timing
    proc.send_signal(signal.SIGINT)
    _, stderr = proc.communicate(timeout=120)
    assert proc.returncode == 130 and "Traceback" not in stderr
    assert stderr.strip().splitlines()[-1] == (
        f"skycache: interrupted; every finished case is stored in {results} (the same command resumes)"
    )
    store = ResultStore(results)
    try:
        rows = store.rows()
    finally:
        store.close()
    assert [(r.variant, r.status) for r in rows] == [("default", "ok")]
    plan = subprocess.run(
        [*SKYCACHE, *argv, "--dry-run"], check=False, capture_output=True, text=True, timeout=120
    )
    assert plan.returncode == 0 and "1 already stored, 1 to run" in plan.stdout, plan.stdout


def _stored_and_claimed(results: Path) -> bool:
    """Whether the results file holds a finished case and a claim (a case being solved); False while
    the file does not exist yet or the harness has created it but not yet written its tables."""
    if not results.exists():
        return False
    try:
        store = ResultStore(results, create=False)
    except ResultsFileError:  # created, tables not written yet ("is empty")
        return False
    try:
        return len(store.rows()) > 0 and len(store.claims()) > 0
    finally:
        store.close()
