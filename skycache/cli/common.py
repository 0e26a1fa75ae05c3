"""Options shared by the ``skycache`` subcommands: scenario selection, the backend switch, stdout kept for results."""

from __future__ import annotations

import argparse
import contextlib
import ctypes
import os
import sys
import tomllib
from collections.abc import Iterator
from typing import Any

import numpy as np

from skycache.cli.recommend import choose
from skycache.errors import BackendUnavailableError, ParameterTypeError, ScenarioError
from skycache.evaluation import CONSTRAINTS, Evaluation
from skycache.scenario import PRESETS, Scenario
from skycache.schemes import DEFAULT_ALTITUDE, SCHEMES, Scheme, make_scheme
from skycache.solvers import SOLVERS, get_solver

AUTO = "auto"
SOLVER_BACKENDS: dict[str, tuple[str, ...]] = {name: entry.backends for name, entry in SOLVERS.items()}
"""The backends each solver computes with, in the order ``--backend auto`` tries them without a
stored probe (:mod:`skycache.cli.recommend`): a view of :attr:`skycache.solvers.SolverEntry.backends`
(why this order: :data:`skycache.solvers.GA_BACKENDS`)."""
CONSTRAINT_LABELS = {
    "speed": "speed (29f)",
    "endpoints": "endpoints (29g)",
    "box": "box",
    "bounds": "bounds (29e, 29h)",
    "energy": "energy (29d)",
    "29b": "29b",
    "29c": "29c",
}
"""Constraint names of :data:`skycache.evaluation.CONSTRAINTS` with their equations, for messages."""


def add_scenario_options(parser: argparse.ArgumentParser) -> None:
    """``--preset P | --scenario FILE`` and repeatable ``--set NAME=VALUE``."""
    group = parser.add_argument_group("scenario")
    src = group.add_mutually_exclusive_group()
    src.add_argument(
        "--preset", default="reference", help=f"named preset: {', '.join(PRESETS)} (default: reference)"
    )
    src.add_argument("--scenario", metavar="FILE", help="scenario TOML file (every parameter, SI units)")
    group.add_argument(
        "--set",
        dest="overrides",
        metavar="NAME=VALUE",
        action="append",
        default=[],
        help="override one parameter, e.g. --set T=30 --set 'qI=[[0,10,10],[0,10,5]]'",
    )


def parse_override(text: str) -> tuple[str, Any]:
    """``"NAME=VALUE"`` -> (name, value); VALUE is read as a TOML value (numbers, arrays)."""
    name, sep, raw = text.partition("=")
    name = name.strip()
    if not sep or not name:
        raise ScenarioError(f"--set expects NAME=VALUE, got {text!r}")
    try:
        value = tomllib.loads(f"v = {raw.strip()}")["v"]
    except tomllib.TOMLDecodeError:
        raise ParameterTypeError(
            f"parameter {name!r} must be a number (or a list of numbers), got {raw!r}"
        ) from None
    return name, value


def scenario_from_args(args: argparse.Namespace) -> Scenario:
    """The scenario the options describe (preset or file, then the ``--set`` overrides)."""
    overrides = dict(parse_override(t) for t in args.overrides)
    if args.scenario:
        base = Scenario.from_toml(args.scenario)
        return base.replace(**overrides) if overrides else base
    return Scenario.preset(args.preset, **overrides)


def add_scheme_options(parser: argparse.ArgumentParser) -> None:
    """``--scheme`` (docs/model.md section 8) and ``--altitude H`` (the 2d-2uav scheme's height)."""
    parser.add_argument(
        "--scheme", choices=SCHEMES, default="com", help="scheme of docs/model.md section 8 (default com)"
    )
    parser.add_argument(
        "--altitude",
        type=float,
        default=DEFAULT_ALTITUDE,
        metavar="H",
        help=f"flight altitude H [m] of the 2d-2uav scheme (default {DEFAULT_ALTITUDE:g})",
    )


def scheme_from_args(args: argparse.Namespace) -> Scheme:
    """The ``--scheme`` (at ``--altitude``) on the scenario of the scenario options."""
    return make_scheme(scenario_from_args(args), args.scheme, args.altitude)


# ---------------------------------------------------------------------- backend and device
def add_backend_options(parser: argparse.ArgumentParser, auto: bool = True) -> None:
    """``--backend`` and ``--device``, defaulting to $SKYCACHE_BACKEND / $SKYCACHE_DEVICE, else ``auto``.

    ``auto=True``: auto is resolved per solver by :func:`resolve_target`; ``auto=False`` (a
    command that evaluates given solutions): auto is the float64 numpy reference on the CPU.
    """
    if auto:
        meaning = (
            "the fastest installed backend for the solver",
            "cuda where a GPU is visible and the backend uses it",
        )
    else:
        meaning = ("numpy, the float64 reference", "cpu")
    group = parser.add_argument_group("compute backend")
    group.add_argument(
        "--backend",
        default=os.environ.get("SKYCACHE_BACKEND", AUTO),
        help=f"auto | numpy | warp | taichi (default: $SKYCACHE_BACKEND or auto; auto: {meaning[0]})",
    )
    group.add_argument(
        "--device",
        default=os.environ.get("SKYCACHE_DEVICE", AUTO),
        help=f"auto | cpu | cuda (default: $SKYCACHE_DEVICE or auto; auto: {meaning[1]})",
    )


def resolve_target(algorithm: str, backend: str, device: str) -> tuple[str, str]:
    """The (backend, device) that solver ``algorithm`` runs on, ``auto`` resolved; checked before any work.

    ``auto`` (backend, device or both) is decided by :func:`skycache.cli.recommend.choose` among
    the installed pairs the solver may use: the fastest measured by ``skycache backends --probe``
    where a stored probe of this installation covers them all, else the static default: the first
    installed backend of :data:`SOLVER_BACKENDS`, on "cuda" when a CUDA GPU is visible and the
    backend is not numpy, else on "cpu".

    Raises
    ------
    BackendUnavailableError
        an unknown name, a backend the solver does not compute with, a backend that is not
        installed, or a device it cannot use (``--device cuda`` with numpy, or without a GPU).
    """
    from skycache.kernels.registry import BACKENDS, DEVICES, PACKAGES, available_backends, cuda_present

    if backend != AUTO and backend not in BACKENDS:
        raise BackendUnavailableError(
            f"unknown backend {backend!r}; available backends: auto, {', '.join(BACKENDS)}"
        )
    if device != AUTO and device not in DEVICES:
        raise BackendUnavailableError(
            f"unknown device {device!r}; allowed devices: auto, {', '.join(DEVICES)}"
        )
    entry = get_solver(algorithm)
    usable = entry.backends
    if backend != AUTO and backend not in usable:
        raise BackendUnavailableError(
            f"solver {algorithm} computes with {', '.join(usable)} only, not --backend {backend}"
        )

    def on_cuda(names: tuple[str, ...]) -> list[str]:
        """Those of ``names`` that compute on CUDA for this solver (its entry's and the backend's devices)."""
        return [b for b in names if "cuda" in entry.devices and "cuda" in BACKENDS[b].devices]

    on_gpu = on_cuda(usable if backend == AUTO else (backend,))
    if device == "cuda" and not on_gpu:
        gpu_backends = on_cuda(usable)
        hint = (
            f"solver {algorithm} computes on CUDA with --backend {' or '.join(gpu_backends)}"
            if gpu_backends
            else f"solver {algorithm} computes on the CPU only"
        )
        raise BackendUnavailableError(f"--device cuda: the numpy backend runs on the CPU only; {hint}")
    gpu = device in (AUTO, "cuda") and cuda_present()
    if device == "cuda" and not gpu:
        raise BackendUnavailableError("--device cuda: no CUDA GPU is visible here (use --device cpu or auto)")
    installed = set(available_backends())
    candidates = [b for b in (usable if backend == AUTO else (backend,)) if b in installed]
    if not candidates:
        from skycache.kernels.registry import get_backend

        get_backend(backend)  # raises, naming the package to install
    if device == "cuda" and not on_cuda(tuple(candidates)):
        raise BackendUnavailableError(
            f"--device cuda: none of {', '.join(on_gpu)} is installed "
            f"(pip install {' or '.join(PACKAGES[b][1] for b in on_gpu)})"
        )
    return choose(algorithm, target_pairs(candidates, device, gpu))[0]


def target_pairs(backends: list[str], device: str, gpu: bool) -> list[tuple[str, str]]:
    """The (backend, device) pairs a run may use, in the static order (the first is the default):
    each backend's devices as ``device`` allows (auto: CUDA first where a GPU is visible, numpy on the CPU)."""
    from skycache.kernels.registry import BACKENDS

    pairs = []
    for b in backends:
        if "cuda" not in BACKENDS[b].devices:
            devices = [] if device == "cuda" else ["cpu"]
        elif device == AUTO:
            devices = ["cuda", "cpu"] if gpu else ["cpu"]
        else:
            devices = [device]
        pairs.extend((b, d) for d in devices)
    return pairs


# ---------------------------------------------------------------------- output
@contextlib.contextmanager
def results_only_stdout() -> Iterator[None]:
    """Within: whatever is written to stdout (by Python or by a library's C code: Warp, Taichi,
    IPOPT, a solver log) goes to stderr, so stdout carries only the command's results.

    File descriptor 1 is pointed at 2 and restored after C's stdio buffers are flushed; where the
    descriptors cannot be duplicated, only Python-level writes are redirected.
    """
    sys.stdout.flush()
    try:
        saved = os.dup(1)
        os.dup2(2, 1)
    except OSError:
        saved = None
    try:
        with contextlib.redirect_stdout(sys.stderr):
            yield
    finally:
        if saved is not None:
            _flush_c_stdio()
            os.dup2(saved, 1)
            os.close(saved)


def _flush_c_stdio() -> None:
    with contextlib.suppress(OSError, AttributeError):
        ctypes.CDLL(None).fflush(None)


def feasibility_line(ev: Evaluation) -> str:
    """``feasible: yes`` or ``feasible: no (29c fails for UAV 2, margin -0.03; ...)``: every failed check named."""
    failed = [
        f"{CONSTRAINT_LABELS.get(k, k)} fails for UAV {m + 1}, margin {float(ev.margins[k][m]):.3g}"
        for m in range(np.size(ev.feasible))
        for k in CONSTRAINTS
        if not bool(ev.constraints[k][m])
    ]
    return (
        "feasible: yes (every constraint holds for every UAV)"
        if not failed
        else f"feasible: no ({'; '.join(failed)})"
    )
