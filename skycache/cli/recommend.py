"""Which backend and device a solver runs on under ``--backend auto``: one decision, from a measurement.

``skycache backends --probe`` measures, per installed backend and device, what each solver spends
its time on, and stores it in :func:`probe_file` (beside the compiled kernels):

- ``ga_generation_s``: seconds per generation of a short GA run (:data:`PROBE_GENERATIONS`
  generations of the default GA on the reference scenario, loop time after compiling). It decides
  ``ga`` and ``best``, whose GA seed is most of its time;
- ``steady_s``: seconds of one ``evaluate`` of one solution, after the first call. It decides ``bcd``
  and ``drl``, which evaluate one solution at a time;
- ``nlp`` computes with CasADi on the CPU; only numpy labels it honestly.

:func:`choose` takes the fastest measured pair among the ones a run may use (the static default
unless another is :data:`MARGIN` faster), where the stored probe
is of this installation (same skycache and backend package versions) and measured every one of
them; otherwise the static order of :data:`skycache.cli.common.SOLVER_BACKENDS`, the one measured
on the project's machines (docs/kernels.md). ``--backend auto`` (:func:`skycache.cli.common.resolve_target`)
and the probe's advice both come from :func:`choose`, so they never disagree.
"""

from __future__ import annotations

import importlib.metadata
import json
import os
from pathlib import Path

from skycache import __version__
from skycache.kernels.jit_cache import kernel_cache_root
from skycache.kernels.registry import PACKAGES, available_backends

PROBE_FILE = "probe.json"
PROBE_GENERATIONS = 100
"""Generations of the probe's GA run per backend and device."""
MEASURES = {"ga": "ga_generation_s", "best": "ga_generation_s", "bcd": "steady_s", "drl": "steady_s"}
"""The probe measurement that decides each solver's backend (a solver not listed: static order)."""
MARGIN = 0.10
"""Another pair replaces the default (the first of the static order) only when measured at least this
much faster (relative), so that timing noise between two close backends does not flip the choice."""


def probe_file() -> Path:
    """``<kernel cache>/probe.json`` (``$SKYCACHE_KERNEL_CACHE``)."""
    return kernel_cache_root() / PROBE_FILE


def installation() -> dict:
    """What a stored probe must match to count: skycache's version and each installed backend package's."""
    return {
        "skycache": __version__,
        "packages": {
            name: importlib.metadata.version(PACKAGES[name][1])
            for name in available_backends()
            if name in PACKAGES
        },
    }


def load_probes() -> list[dict]:
    """The stored probe rows of this installation; [] when there is none, it is unreadable, or it
    was measured with other versions."""
    try:
        data = json.loads(probe_file().read_text())
    except (OSError, ValueError):
        return []
    if not isinstance(data, dict) or data.get("installation") != installation():
        return []
    rows = data.get("probes")
    return [r for r in rows if isinstance(r, dict)] if isinstance(rows, list) else []


def store_probes(probes: list[dict]) -> Path:
    """Merge ``probes`` into the stored ones (a row per backend and device; the new replaces the old)
    and write the file atomically; returns its path."""
    rows = {(r.get("backend"), r.get("device")): r for r in load_probes()}
    rows.update({(p["backend"], p["device"]): p for p in probes if "error" not in p})
    path = probe_file()
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(f".{PROBE_FILE}.{os.getpid()}.tmp")
    tmp.write_text(json.dumps({"installation": installation(), "probes": list(rows.values())}, indent=2))
    os.replace(tmp, path)
    return path


def measured(algorithm: str, pairs: list[tuple[str, str]], probes: list[dict]) -> dict | None:
    """The fastest of ``pairs`` (backend, device) by ``algorithm``'s measure in ``probes``:
    ``{"backend", "device", "measure", "seconds"}``, the default ``pairs[0]`` unless another is
    :data:`MARGIN` faster; None when the solver has no measure or a pair was not measured."""
    measure = MEASURES.get(algorithm)
    if measure is None or not pairs:
        return None
    seconds = {}
    for p in probes:
        value = p.get(measure)
        if (p.get("backend"), p.get("device")) in pairs and isinstance(value, (int, float)) and value > 0:
            seconds[(p["backend"], p["device"])] = float(value)
    if any(pair not in seconds for pair in pairs):
        return None
    backend, device = min(pairs, key=lambda pair: seconds[pair])
    if seconds[(backend, device)] > (1.0 - MARGIN) * seconds[pairs[0]]:
        backend, device = pairs[0]  # within the margin of the default: a tie, not worth a switch
    return {"backend": backend, "device": device, "measure": measure, "seconds": seconds[(backend, device)]}


def choose(
    algorithm: str, pairs: list[tuple[str, str]], probes: list[dict] | None = None
) -> tuple[tuple[str, str], str]:
    """The (backend, device) of ``pairs`` (in the static order, first = the default) that solver
    ``algorithm`` runs on, and why ("measured" or "default"); ``probes`` default: the stored ones."""
    if len(pairs) > 1:
        best = measured(algorithm, pairs, load_probes() if probes is None else probes)
        if best is not None:
            return (best["backend"], best["device"]), "measured"
    return pairs[0], "default"
