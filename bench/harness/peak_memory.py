"""Peak resident memory and CPU time of one solve, for the harness's case records (``info["resources"]``).

Linux keeps a process's peak resident set (``VmHWM`` in ``/proc/self/status``) and lets the
process reset it to the current resident set (writing ``5`` to ``/proc/self/clear_refs``), so the
peak of a case is measured by resetting before the solve and reading after it. Worker processes of
a solver (BCD's process pool) are counted apart: ``resource.getrusage(RUSAGE_CHILDREN).ru_maxrss``
is the largest peak of any child process the harness's process has waited for, over its lifetime,
so a case's value is only known when it rose during the case (else it is None: its workers stayed
below those of an earlier case in the same process). Where ``/proc`` is missing (not Linux) the
process's own value is ``ru_maxrss`` of its lifetime, marked ``"lifetime"``. CPU time is the
process's and its waited-for children's user + system seconds during the solve: on a shared, loaded
machine it is the figure to compare, where wall time also counts the waits for a core.
"""

from __future__ import annotations

import resource
import sys
from dataclasses import dataclass
from pathlib import Path
from typing import Self

STATUS = Path("/proc/self/status")
CLEAR_REFS = Path("/proc/self/clear_refs")
MIB = 2**20


def _maxrss_mib(who: int) -> float:
    """``ru_maxrss`` of ``who`` (RUSAGE_SELF / RUSAGE_CHILDREN) [MiB] (KiB on Linux, bytes on macOS)."""
    value = resource.getrusage(who).ru_maxrss
    return value / MIB if sys.platform == "darwin" else value / 1024


def _cpu_s() -> float:
    """User + system CPU seconds of this process and its waited-for children so far."""
    own, kids = resource.getrusage(resource.RUSAGE_SELF), resource.getrusage(resource.RUSAGE_CHILDREN)
    return own.ru_utime + own.ru_stime + kids.ru_utime + kids.ru_stime


def _vm_hwm_mib() -> float | None:
    """``VmHWM`` of this process [MiB], None where ``/proc`` does not give it."""
    try:
        for line in STATUS.read_text().splitlines():
            if line.startswith("VmHWM:"):
                return int(line.split()[1]) / 1024
    except OSError:
        return None
    return None


@dataclass
class PeakMemory:
    """Measures one solve: ``with PeakMemory() as peak: ...``, then ``peak.record()``."""

    reset: bool = False
    children_before: float = 0.0
    cpu_before: float = 0.0

    def __enter__(self) -> Self:
        self.children_before = _maxrss_mib(resource.RUSAGE_CHILDREN)
        self.cpu_before = _cpu_s()
        try:
            CLEAR_REFS.write_text("5")
            self.reset = True
        except OSError:
            self.reset = False
        return self

    def __exit__(self, *exc: object) -> None:
        return None

    def record(self) -> dict[str, float | str | None]:
        """``{"peak_rss_mib", "children_peak_rss_mib", "scope", "cpu_s"}``: this process's peak
        resident memory during the solve ("case") or over its life ("lifetime"), its worker
        processes' largest peak where it rose during the solve (None otherwise), and the CPU
        seconds of both during the solve."""
        own = _vm_hwm_mib() if self.reset else None
        children = _maxrss_mib(resource.RUSAGE_CHILDREN)
        return {
            "peak_rss_mib": round(own if own is not None else _maxrss_mib(resource.RUSAGE_SELF), 1),
            "children_peak_rss_mib": round(children, 1) if children > self.children_before else None,
            "scope": "case" if own is not None else "lifetime",
            "cpu_s": round(_cpu_s() - self.cpu_before, 3),
        }
