"""``skycache backends``: which compute backends are installed, their versions, the devices each sees.

``--probe`` also builds each backend on each device it sees and measures, on the reference
scenario: the first ``evaluate`` of the authors' initial point (JIT compile or kernel-cache load)
against a second, steady-state call, with the largest relative throughput error against numpy;
and the fitness of a GA population (``--population`` individuals of every UAV) as the GA computes
it: the numpy reference's ``evaluate``, or the device backends' fitness kernel on a batch already
resident on the device; and the seconds per generation of a short GA run (the whole generation, not
the fitness alone). ``--device cpu|cuda`` probes that device only.

The measurements are stored in the kernel cache (:func:`skycache.cli.recommend.probe_file`), merged
with earlier ones, and from then on ``--backend auto`` takes the fastest measured backend per solver
(:func:`skycache.cli.recommend.choose`); the probe prints what auto now picks for each solver.
"""

from __future__ import annotations

import argparse
import importlib.metadata
import json
import time

import numpy as np

from skycache.cli import recommend
from skycache.cli.common import AUTO, SOLVER_BACKENDS, resolve_target, results_only_stdout, target_pairs
from skycache.errors import BackendUnavailableError, ConfigError, SkycacheError
from skycache.kernels.jit_cache import CACHE_ENV, kernel_cache_root
from skycache.kernels.registry import (
    BACKENDS,
    DEVICES,
    PACKAGES,
    available_backends,
    cuda_present,
    get_backend,
)
from skycache.scenario import Scenario
from skycache.solution import Solution

PROBE_POPULATION = 10_000
"""Default GA population of ``--probe`` (individuals per UAV)."""
MAX_PROBE_POPULATION = 1_000_000
PROBE_REPEATS = 3
"""Timed population evaluations per backend (the median is reported)."""


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("backends", help="list compute backends, versions and the devices each sees")
    p.add_argument(
        "--probe",
        action="store_true",
        help="run each backend once per device: JIT seconds, steady-state seconds, error vs numpy, "
        "the fitness time of a GA population and the seconds per GA generation; stores them, so that "
        "--backend auto takes the fastest measured backend of each solver",
    )
    p.add_argument(
        "--device",
        default=AUTO,
        help="auto | cpu | cuda: the device(s) --probe measures (default auto: every device each backend sees)",
    )
    p.add_argument(
        "--population",
        type=int,
        default=PROBE_POPULATION,
        metavar="I",
        help=f"individuals per UAV of the probe's GA population (default {PROBE_POPULATION:,})",
    )
    p.add_argument("--json", action="store_true", help="machine-readable output (only JSON on stdout)")
    p.set_defaults(handler=run)


def backend_devices(name: str) -> list[str]:
    """skycache device names ("cpu", "cuda") that backend ``name`` can run on here (imports its package)."""
    if name == "numpy":
        return ["cpu"]
    if name == "warp":
        from skycache.kernels.warp_backend import available_devices

        return sorted({"cuda" if d.startswith("cuda") else d for d in available_devices()})
    from skycache.kernels.taichi_backend import available_devices

    return available_devices()


def describe() -> list[dict]:
    """One entry per known backend: name, installed, package version, devices."""
    installed = available_backends()
    rows = []
    for name in BACKENDS:
        dist = PACKAGES[name][1] if name in PACKAGES else "numpy"
        entry = {
            "backend": name,
            "installed": name in installed,
            "package": dist,
            "version": None,
            "devices": [],
        }
        if entry["installed"]:
            entry["version"] = importlib.metadata.version(dist)
            entry["devices"] = backend_devices(name)
        rows.append(entry)
    return rows


def probe_population(sc: Scenario, population: int, seed: int = 0) -> tuple[np.ndarray, ...]:
    """A GA-like population ``q (P, M, N+1, 3)``, ``tau, Pu, Ps (P, M, N)``: the initial point with its
    waypoints moved by up to 0.5 m and every ratio and power drawn uniformly within its bounds."""
    sol = Solution.initial(sc)
    rng = np.random.default_rng(seed)
    shape = (population, *sol.tau.shape)
    q = np.broadcast_to(sol.q, (population, *sol.q.shape)).copy()
    q[:, :, 1:-1] += rng.uniform(-0.5, 0.5, q[:, :, 1:-1].shape)
    q = np.clip(q, sc.box_lo, sc.box_hi)
    Pu = rng.uniform(0.0, sc.Pu_max, shape)
    Ps = np.minimum(rng.uniform(0.0, sc.Ps_max, shape), sc.P_max - Pu)
    return q, rng.uniform(0.0, 1.0, shape), Pu, np.maximum(Ps, 0.0)


def probe(name: str, device: str, population: int, reference: tuple[float, np.ndarray]) -> dict:
    """First-call (JIT) and second-call seconds of ``evaluate`` on the initial point, its error vs numpy,
    and the median seconds of the fitness of ``population`` individuals per UAV (``reference``: numpy's
    seconds and fitness, :func:`population_fitness`, reused for numpy itself)."""
    sc = Scenario.preset("reference")
    sol = Solution.initial(sc)
    start = time.perf_counter()
    try:
        be = get_backend(name, device)
    except BackendUnavailableError as exc:
        return {"backend": name, "device": device, "error": str(exc)}
    ev = be.evaluate(sc, sol.q, sol.tau, sol.Pu, sol.Ps)
    first = time.perf_counter() - start
    start = time.perf_counter()
    be.evaluate(sc, sol.q, sol.tau, sol.Pu, sol.Ps)
    steady = time.perf_counter() - start
    ref = get_backend("numpy").evaluate(sc, sol.q, sol.tau, sol.Pu, sol.Ps)
    err = float(np.max(np.abs(ev.throughput - ref.throughput) / np.abs(ref.throughput)))
    seconds, fitness = reference if name == "numpy" else population_fitness(be, sc, population)
    agree, flipped = fitness_agreement(fitness, reference[1])
    generation = ga_generation_seconds(name, device)
    return {
        **generation,
        "backend": name,
        "device": device,
        "device_name": getattr(be, "device_name", "host"),
        "first_call_s": first,
        "jit_s": getattr(be, "jit_seconds", None),
        "steady_s": steady,
        "max_rel_err_vs_numpy": err,
        "population": population,
        "population_fitness_s": seconds,
        "population_fitness_rel_err_vs_numpy": agree,
        "population_feasibility_flips": flipped,
    }


def ga_generation_seconds(name: str, device: str) -> dict:
    """``{"ga_generation_s": ...}``: loop seconds per generation of the default GA (population and
    engine) run for :data:`recommend.PROBE_GENERATIONS` generations on the reference scenario, on
    ``name``/``device``, compiling excluded; ``{"ga_error": ...}`` where the GA cannot run there."""
    from skycache.schemes import make_scheme
    from skycache.solvers import get_solver, solve

    entry = get_solver("ga")
    config = entry.make_config({"max_generations": recommend.PROBE_GENERATIONS})
    try:
        result = solve(
            "ga", make_scheme(Scenario.preset("reference"), "com"), config, name, device, certify=False
        )
    except SkycacheError as exc:
        return {"ga_error": str(exc)}
    return {"ga_generation_s": result.timings["loop"] / max(result.iterations, 1)}


def fitness_agreement(fitness: np.ndarray, reference: np.ndarray) -> tuple[float, float]:
    """(largest relative fitness error among the individuals both rate alike, share rated differently).

    An individual whose (29d) or (29b) margin lies between the float32 and float64 tolerances
    (1e-5 and 1e-9, MODEL.md section 5) passes in one precision and fails (fitness 0) in the other;
    such flips are counted apart from the rounding error of the rest."""
    alike = (fitness > 0) == (reference > 0)
    rel = np.abs(fitness - reference) / np.maximum(np.abs(reference), 1.0)
    return float(np.max(rel[alike], initial=0.0)), float(np.mean(~alike))


def population_fitness(be, sc: Scenario, population: int) -> tuple[float, np.ndarray]:
    """Median seconds of the fitness of a :func:`probe_population` as the GA computes it, and the fitness (P, M).

    numpy: ``evaluate`` of the whole population (the numpy GA's fitness). Warp, Taichi: the fitness
    kernel on a batch loaded once onto the device, synchronised (the device engines' fitness).
    """
    from skycache.kernels.params import pack_params, scenario_rows

    q, tau, Pu, Ps = probe_population(sc, population)
    times = []
    if not hasattr(be, "new_batch"):
        for _ in range(PROBE_REPEATS):
            start = time.perf_counter()
            fitness = be.evaluate(sc, q, tau, Pu, Ps).fitness
            times.append(time.perf_counter() - start)
        return float(np.median(times)), fitness
    R = population * sc.M
    batch = be.new_batch(
        pack_params(scenario_rows(sc)), np.tile(np.arange(sc.M, dtype=np.int32), population), sc.N
    )
    be.load(batch, q.reshape(R, sc.N + 1, 3), tau.reshape(R, sc.N), Pu.reshape(R, sc.N), Ps.reshape(R, sc.N))
    be.run_fitness(batch)
    be.synchronize()
    for _ in range(PROBE_REPEATS):
        start = time.perf_counter()
        be.run_fitness(batch)
        be.synchronize()
        times.append(time.perf_counter() - start)
    return float(np.median(times)), be.to_numpy(batch, "fitness").reshape(population, sc.M)


def recommendations(device: str) -> dict[str, dict]:
    """Per solver: what ``--backend auto --device DEVICE`` picks now (:func:`resolve_target`, which
    reads the stored probe), whether a measurement decided it, and that measurement."""
    probes = recommend.load_probes()
    installed = set(available_backends())
    out = {}
    for solver, usable in SOLVER_BACKENDS.items():
        try:
            backend, chosen = resolve_target(solver, AUTO, device)
        except BackendUnavailableError:
            continue
        pairs = target_pairs([b for b in usable if b in installed], device, cuda_present())
        best = recommend.measured(solver, pairs, probes) if len(pairs) > 1 else None
        out[solver] = {
            "backend": backend,
            "device": chosen,
            "basis": "measured" if best is not None else "default",
            "measure": recommend.MEASURES.get(solver),
            "seconds": None if best is None else best["seconds"],
            "compared": {
                f"{b}/{d}": next(
                    (
                        p.get(recommend.MEASURES.get(solver, ""))
                        for p in probes
                        if (p["backend"], p["device"]) == (b, d)
                    ),
                    None,
                )
                for b, d in pairs
            },
        }
    return out


def run(args: argparse.Namespace) -> int:
    if not 2 <= args.population <= MAX_PROBE_POPULATION or args.population % 2:
        raise ConfigError(
            f"--population must be an even integer in [2, {MAX_PROBE_POPULATION:,}], got {args.population}"
        )
    if args.device != AUTO and args.device not in DEVICES:
        raise BackendUnavailableError(
            f"unknown device {args.device!r}; allowed devices: {AUTO}, {', '.join(DEVICES)}"
        )
    if args.device == "cuda" and not cuda_present():
        raise BackendUnavailableError("--device cuda: no CUDA GPU is visible here (use --device cpu or auto)")
    stored = None
    with results_only_stdout():
        rows = describe()
        probes = _probe_all(rows, args.population, args.device) if args.probe else []
        if probes:
            stored = recommend.store_probes(probes)
    advice = recommendations(args.device) if args.probe else {}
    if args.json:
        print(
            json.dumps(
                {
                    "backends": rows,
                    "kernel_cache": str(kernel_cache_root()),
                    "probes": probes,
                    "probe_file": None if stored is None else str(stored),
                    "recommendations": advice,
                },
                indent=2,
            )
        )
        return 0
    for row in rows:
        state = (
            f"{row['package']} {row['version']}, devices: {', '.join(row['devices']) or 'none'}"
            if row["installed"]
            else f"not installed (pip install {row['package']})"
        )
        print(f"{row['backend']:<8} {state}")
    print(f"kernel cache: {kernel_cache_root()}  (set ${CACHE_ENV} to move it)")
    for p in probes:
        if "error" in p:
            print(f"probe {p['backend']}/{p['device']}: {p['error']}")
            continue
        jit = "n/a" if p["jit_s"] is None else f"{p['jit_s']:.3f} s"
        print(
            f"probe {p['backend']}/{p['device']} ({p['device_name']}): first call {p['first_call_s']:.3f} s "
            f"(JIT/cache load {jit}), steady {p['steady_s'] * 1e3:.2f} ms, "
            f"max rel. throughput error vs numpy {p['max_rel_err_vs_numpy']:.1e}; GA population fitness "
            f"({p['population']:,} x M individuals) {p['population_fitness_s'] * 1e3:.1f} ms "
            f"(vs numpy: max rel. error {p['population_fitness_rel_err_vs_numpy']:.1e}, "
            f"{p['population_feasibility_flips']:.2%} flip feasibility at the float32 tolerance); "
            + (
                f"GA generation {p['ga_generation_s'] * 1e3:.2f} ms"
                if "ga_generation_s" in p
                else f"GA: {p.get('ga_error')}"
            )
        )
    if stored is not None:
        print(f"probe stored in {stored}: --backend auto now decides by it")
    for solver, a in advice.items():
        if a["basis"] == "measured":
            times = ", ".join(f"{pair} {t * 1e3:.2f} ms" for pair, t in a["compared"].items())
            basis = f"measured {a['measure']}: {times} (a pair other than the default must be {recommend.MARGIN:.0%} faster)"
        elif len(a["compared"]) < 2:
            basis = "the only candidate"
        else:
            basis = "the static default (not every candidate is measured: run --probe)"
        print(f"{solver}: --backend auto picks {a['backend']}/{a['device']}, {basis}")
    return 0


def _probe_all(rows: list[dict], population: int, only: str = AUTO) -> list[dict]:
    """:func:`probe` of every installed backend on every device it sees, or on
    ``only`` (Taichi on its first only)."""
    sc = Scenario.preset("reference")
    reference = population_fitness(get_backend("numpy"), sc, population)
    probes = []
    for row in rows:
        devices = [d for d in row["devices"] if only in (AUTO, d)]
        for device in devices:
            if row["backend"] == "taichi" and device != devices[0]:
                probes.append(
                    {
                        "backend": "taichi",
                        "device": device,
                        "error": f"not probed: ti.init is process-global and this process already "
                        f"runs Taichi on {devices[0]} (probe it with --device {device})",
                    }
                )
                continue
            probes.append(probe(row["backend"], device, population, reference))
    return probes
