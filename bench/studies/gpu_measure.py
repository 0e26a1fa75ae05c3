"""One GPU session's measurements of the device GA engines, Warp and Taichi, for each operator set (docs/ga.md).

Run from the repository root; skycache need not be installed (the source tree is imported directly)::

    PYTHONUNBUFFERED=1 PYTHONPATH=/tmp/site:$PWD python bench/studies/gpu_measure.py --out $OUT
    python bench/studies/gpu_measure.py --quick --device cpu --out /tmp/fused-quick       # tiny smoke run, any CPU

Phases, in order of importance, each skipped once the time budget (``--budget``, seconds) is spent:

1. environment: versions, device, device-to-device copy bandwidth (:mod:`bench.studies.bandwidth`);
2. agreement: Warp against Taichi from the same initial population (the same draws and arithmetic);
3. per generation at paper scale (I = 100, N = 40, M = 2, B = 2): ms per generation with the driver's
   pattern (``run(history_every)``) and as one long ``run``; then B = 1000 populations and the ratio;
4. ``run_ga`` for 10,000 generations, end to end, in a fresh process per backend and operator set (warm JIT cache);
5. quality: best total throughput over 20 seeds at T = 20 s, 10,000 generations, per backend and set;
6. ``tests/test_ga_device.py`` on the device (when pytest is importable), stopped in time for 7.;
7. the fitness kernel at 1e7 individuals against the copy bandwidth (Warp IEEE and ``fast_math``, Taichi).

Every phase runs each backend with each device operator set (:data:`OPERATOR_SETS`, or the one
``--operators`` names). Writes ``device_ga.json`` (every number) and ``device_ga.md`` (a summary) into
``--out`` (default ``$OUT``), ``device_ga-<operators>.*`` for one set.
"""

import argparse
import gc
import json
import os
import subprocess
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]


def use_source_tree() -> None:
    """Make ``import skycache.<sub>`` work from this checkout without installing it: import the
    ``skycache`` package from ``ROOT/skycache`` and, where its sub-packages are not mapped (no editable
    install), add ``ROOT`` to its ``__path__`` (``skycache.ga`` -> ``ROOT/ga``, as pyproject's package-dir)."""
    if sys.path and Path(sys.path[0] or ".").resolve() == ROOT / "bench" / "studies":
        sys.path.pop(0)  # the script's folder would shadow module names
    if str(ROOT) not in sys.path:
        sys.path.insert(0, str(ROOT))
    import skycache

    if Path(skycache.__file__).resolve().parent != ROOT / "skycache":
        raise SystemExit(f"skycache is imported from {skycache.__file__}, not from this checkout {ROOT}")
    try:
        import skycache.ga
    except ModuleNotFoundError:
        skycache.__path__.append(str(ROOT))


use_source_tree()

import numpy as np

from skycache import Scenario
from skycache.bench.harness.measured_on import package_versions
from skycache.bench.studies.bandwidth import BYTES_PER_SLOT_EVAL, device_copy_bandwidth
from skycache.ga.algorithm import make_engine, run_ga, run_ga_batch
from skycache.ga.batch import build_batch
from skycache.ga.config import GAConfig
from skycache.kernels.registry import GPU_BACKENDS
from skycache.provenance import machine_info

BACKENDS = GPU_BACKENDS
"""The device backends (those the kernels registry runs on CUDA): Warp, Taichi."""
OPERATOR_SETS = ("paper", "sep-cma")
"""The operator sets the device engines run (ga.device_engine)."""
ROOFLINE_S = 40.0
"""Seconds kept for the kernel measurement after the device tests."""


class Session:
    """Sizes of a full (GPU) or ``--quick`` run, the time budget and the collected results."""

    def __init__(self, args: argparse.Namespace) -> None:
        self.device, self.quick, self.out = args.device, args.quick, Path(args.out)
        self.operator_sets = OPERATOR_SETS if args.operators == "all" else (args.operators,)
        self.T = 5.0 if self.quick else 20.0
        self.I = 20 if self.quick else 100
        self.generations = 200 if self.quick else 10_000
        self.big_B_seeds = 4 if self.quick else 500
        self.quality_seeds = 2 if self.quick else 20
        self.kernel_P = 10_000 if self.quick else 10_000_000
        self.start, self.budget = time.perf_counter(), args.budget
        self.results: dict = {
            "device": self.device,
            "quick": self.quick,
            "phases": {},
            "skipped": [],
        }

    def scenario(self) -> Scenario:
        return Scenario.preset("reference", T=self.T)

    def config(self, operators: str, **changes) -> GAConfig:
        return GAConfig(population=self.I, max_generations=self.generations, operators=operators, **changes)

    def left(self) -> float:
        return self.budget - (time.perf_counter() - self.start)

    def phase(self, name: str, func, need_s: float) -> None:
        """Run ``func()`` into ``results["phases"][name]`` if about ``need_s`` seconds are left."""
        if self.left() < need_s:
            self.results["skipped"].append(name)
            log(f"-- {name}: skipped ({self.left():.0f} s left, needs ~{need_s:.0f} s)")
            return
        log(f"-- {name} ({self.left():.0f} s left)")
        t0 = time.perf_counter()
        try:
            self.results["phases"][name] = func()
        except Exception as exc:  # noqa: BLE001 - a failed phase is recorded, the others still run
            self.results["phases"][name] = {"error": f"{type(exc).__name__}: {exc}"}
            log(f"   FAILED: {type(exc).__name__}: {exc}")
        log(f"   {name}: {time.perf_counter() - t0:.1f} s")


def log(text: str) -> None:
    print(f"[{time.strftime('%H:%M:%S')}] {text}", flush=True)


# ---------------------------------------------------------------------- phases
def environment(s: Session) -> dict:
    info = {"versions": package_versions(), "machine": machine_info(), "load_average": os.getloadavg()}
    if s.device == "cuda":
        import warp as wp

        from skycache.kernels.warp_backend import available_devices

        available_devices()
        info["gpu"] = str(wp.get_device("cuda:0").name)
        info["copy_bandwidth_Bps"] = device_copy_bandwidth("cuda")
        log(f"   {info['gpu']}: copy bandwidth {info['copy_bandwidth_Bps'] / 1e12:.2f} TB/s")
    return info


def share_initial_populations() -> None:
    """Draw each batch's feasible initial population (host, float64) once for all the engines that start
    from it: the device engines call ``ga.device_engine.initial_population``, which depends only on the
    batch and the settings (B = 1000 populations take seconds to draw)."""
    import skycache.ga.device_engine as de

    draw, drawn = de.initial_population, {}

    def shared(batch, config, rngs=None, evaluate=de.reference_evaluate):
        key = (
            batch.param_entries,
            batch.seed.tobytes(),
            batch.uav.tobytes(),
            config.population,
            config.init_max_draws,
            config.tau_max,
            evaluate,
        )
        if rngs is not None:
            return draw(batch, config, rngs, evaluate)
        if key not in drawn:
            drawn[key] = draw(batch, config, rngs, evaluate)
        return tuple(a.copy() for a in drawn[key])

    de.initial_population = shared


def engine_for(s: Session, backend: str, operators: str, seeds: list[int]):
    batch = build_batch([s.scenario()], seeds, "com", 5.0, 1.0)
    ga = make_engine(backend, batch, s.config(operators), s.device)
    ga.initialise()
    return ga


def each(names: list[str], measure) -> dict:
    """``measure(name)`` for every case name; a failing case is recorded as ``{"error": ...}``, the others run."""
    out = {}
    for name in names:
        try:
            out[name] = measure(name)
        except Exception as exc:  # noqa: BLE001 - one backend's failure must not hide the other's numbers
            out[name] = {"error": f"{type(exc).__name__}: {exc}"}
            log(f"   {name} FAILED: {out[name]['error']}")
    return out


def agreement(s: Session) -> dict:
    """Warp and Taichi engines, same seed, 20 generations: share of identical genes, best fitness."""

    def measure(operators: str) -> dict:
        f, c = (engine_for(s, backend, operators, [0]) for backend in BACKENDS)
        f.run(20), c.run(20)
        gf, ff = f.population()
        gc_, fc = c.population()
        res = {
            "identical_genes": float(np.mean(gf == gc_)),
            "best_warp": ff[:, 0].tolist(),
            "best_taichi": fc[:, 0].tolist(),
            "best_rel_diff": float(np.max(np.abs(ff[:, 0] - fc[:, 0]) / np.maximum(fc[:, 0], 1.0))),
        }
        log(
            f"   {operators}: {res['identical_genes']:.1%} identical genes, best rel diff {res['best_rel_diff']:.2e}"
        )
        return res

    return each(list(s.operator_sets), measure)


def timed(ga, generations: int, calls: int) -> float:
    """ms per generation of ``calls`` calls of ``run(generations)`` (after one warm-up call)."""
    ga.run(generations)
    ga.synchronize()
    t0 = time.perf_counter()
    for _ in range(calls):
        ga.run(generations)
    ga.synchronize()
    return 1e3 * (time.perf_counter() - t0) / (calls * generations)


def per_generation(s: Session) -> dict:
    """ms per generation: the driver's pattern (run(10) calls) and one long run; B = 2 and B = big."""
    long_run = 200 if s.quick else 2000

    def measure(name: str) -> dict:
        backend, operators = name.split("-", 1)
        ga = engine_for(s, backend, operators, [0])
        res = {"driver_ms": timed(ga, 10, 20 if s.quick else 100), "long_run_ms": timed(ga, long_run, 1)}
        del ga
        gc.collect()
        big = engine_for(s, backend, operators, list(range(s.big_B_seeds)))
        res["big_B"] = B = big.batch.B
        res["big_B_ms"] = timed(big, 10, 2 if s.quick else 5)
        res["ratio_big_to_2"] = res["big_B_ms"] / res["driver_ms"]
        del big
        gc.collect()
        log(
            f"   {backend} {operators}: {res['driver_ms']:.4f} ms/gen (run(10)), {res['long_run_ms']:.4f} "
            f"(run({long_run})), B = {B}: {res['big_B_ms']:.4f} ms/gen = {res['ratio_big_to_2']:.2f}x"
        )
        return res

    return each([f"{b}-{o}" for b in BACKENDS for o in s.operator_sets], measure)


def end_to_end(s: Session) -> dict:
    """``run_ga`` (reference preset, the session's T and generations) in a fresh process per case."""
    out = {}
    for backend in BACKENDS:
        for operators in s.operator_sets:
            cmd = [
                sys.executable,
                str(Path(__file__).resolve()),
                "--child-run",
                backend,
                operators,
                "--device",
                s.device,
                *(["--quick"] if s.quick else []),
            ]
            proc = subprocess.run(
                cmd, check=False, capture_output=True, text=True, timeout=max(30.0, s.left()), cwd=ROOT
            )
            if proc.returncode != 0:
                out[f"{backend}-{operators}"] = {"error": proc.stderr.strip().splitlines()[-1:] or ["failed"]}
                continue
            res = json.loads(proc.stdout.strip().splitlines()[-1])
            out[f"{backend}-{operators}"] = res
            log(
                f"   {backend} {operators}: loop {res['timings']['loop']:.3f} s, total {res['timings']['total']:.3f} s, "
                f"{res['mbit']:.2f} Mbit, process {res['process_s']:.1f} s"
            )
    return out


def child_run(backend: str, operators: str, s: Session) -> None:
    """The end-to-end run of one case (child process); prints its result as the last line (JSON)."""
    t0 = time.perf_counter()
    r = run_ga(s.scenario(), s.config(operators), backend=backend, device=s.device)
    print(
        json.dumps(
            {
                "timings": r.timings,
                "mbit": r.total_throughput / 1e6,
                "generations": r.iterations,
                "ms_per_generation": r.info["ms_per_generation"],
                "hard_ok": all(r.info["hard_constraints_ok"]),
                "process_s": time.perf_counter() - t0,
            }
        )
    )


def quality(s: Session) -> dict:
    """Best total throughput [Mbit] over the session's seeds, one batch per case."""
    seeds = list(range(s.quality_seeds))

    def measure(name: str) -> dict:
        backend, operators = name.split("-", 1)
        t0 = time.perf_counter()
        rs = run_ga_batch([s.scenario()], s.config(operators), seeds, backend=backend, device=s.device)
        mbit = np.array([r.total_throughput / 1e6 for r in rs])
        res = {
            "per_seed_mbit": mbit.tolist(),
            "mean": float(mbit.mean()),
            "std": float(mbit.std(ddof=1)) if len(mbit) > 1 else 0.0,
            "hard_ok": all(all(r.info["hard_constraints_ok"]) for r in rs),
            "seconds": time.perf_counter() - t0,
        }
        log(f"   {backend} {operators}: {res['mean']:.2f} +- {res['std']:.2f} Mbit ({res['seconds']:.1f} s)")
        return res

    return each([f"{b}-{o}" for b in BACKENDS for o in s.operator_sets], measure)


def kernel_roofline(s: Session) -> dict:
    """``run_fitness`` at ``kernel_P`` individuals (M = 2, N = 40): slot-evaluations per second and the
    fraction of the copy bandwidth (24 bytes per slot-evaluation); numpy parity on the first rows."""
    from skycache.kernels import get_backend
    from skycache.kernels.layout import population_rows
    from skycache.kernels.numpy_backend import evaluate
    from skycache.kernels.samples import random_population

    sc = Scenario.preset("reference")
    pool = random_population(sc, 4096, np.random.default_rng(0))[:4]
    ref = evaluate(sc, *pool)
    _, params, row_param0, *rows = population_rows(sc, *pool)
    R = s.kernel_P * sc.M
    copy_bw = device_copy_bandwidth(
        s.device if s.device == "cuda" else "cpu", nbytes=1 << 30 if s.device == "cuda" else 1 << 26
    )
    out = {"individuals": s.kernel_P, "rows": R, "copy_bandwidth_Bps": copy_bw}

    def measure(name: str) -> dict:
        backend, fast = name.split("-")[0], name.endswith("fast_math")
        be = get_backend(backend, s.device)
        if fast:
            import warp as wp

            from skycache.kernels import warp_backend

            wp.set_module_options({"fast_math": True}, module=warp_backend)
        try:
            small = be.new_batch(params, row_param0, sc.N)
            be.load(small, *rows)
            batch = be.new_batch(params, np.tile(row_param0, R // row_param0.size), sc.N)
            replicate(backend, small, batch)
            be.run_fitness(batch)
            be.synchronize()
            fit = be.to_numpy(batch, "fitness")[: row_param0.size]
            agree = float(np.mean(np.isclose(fit, ref.fitness.reshape(-1), rtol=1e-4, atol=1.0)))
            reps = 5
            t0 = time.perf_counter()
            for _ in range(reps):
                be.run_fitness(batch)
            be.synchronize()
            sec = (time.perf_counter() - t0) / reps
        finally:
            if fast:
                wp.set_module_options({"fast_math": False}, module=warp_backend)
        rate = R * sc.N / sec
        res = {
            "seconds": sec,
            "slot_evals_per_s": rate,
            "fraction_of_copy": rate * BYTES_PER_SLOT_EVAL / copy_bw,
            "fitness_agree_with_numpy": agree,
        }
        log(
            f"   {name}: {rate:.3e} slot-evals/s = {res['fraction_of_copy']:.1%} of copy, numpy agree {agree:.3f}"
        )
        del batch, small
        gc.collect()
        return res

    out.update(
        each(["warp", "warp-fast_math", "taichi"] if s.device == "cuda" else ["warp", "taichi"], measure)
    )
    return out


def replicate(backend: str, small, batch) -> None:
    """Fill the slot-major input fields of ``batch`` by repeating the rows of ``small`` on the device."""
    for name in ("x", "y", "z", "tau", "Pu", "Ps"):
        src, dst = small.fields[name], batch.fields[name]
        if backend == "warp":
            import warp as wp

            wp.launch(tile_rows_warp(), dim=dst.shape, inputs=[src, dst], device=dst.device)
        else:
            tile_rows_taichi()(src, dst)


def tile_rows_warp():
    import warp as wp

    if not hasattr(tile_rows_warp, "kernel"):

        @wp.kernel(enable_backward=False)
        def tile_rows(src: wp.array2d(dtype=float), dst: wp.array2d(dtype=float)):
            n, r = wp.tid()
            dst[n, r] = src[n, r % src.shape[1]]

        tile_rows_warp.kernel = tile_rows
    return tile_rows_warp.kernel


def tile_rows_taichi():
    import taichi as ti

    if not hasattr(tile_rows_taichi, "kernel"):

        @ti.kernel
        def tile_rows(
            src: ti.types.ndarray(dtype=ti.f32, ndim=2), dst: ti.types.ndarray(dtype=ti.f32, ndim=2)
        ):
            for n, r in ti.ndrange(dst.shape[0], dst.shape[1]):
                dst[n, r] = src[n, r % src.shape[1]]

        tile_rows_taichi.kernel = tile_rows
    return tile_rows_taichi.kernel


def fused_tests(s: Session) -> dict:
    """``pytest tests/test_ga_device.py --device <device>`` in a child process (if pytest is importable)."""
    try:
        import pytest  # noqa: F401
    except ImportError:
        return {"skipped": "pytest is not importable here"}
    cmd = [sys.executable, str(Path(__file__).resolve()), "--child-pytest", "--device", s.device]
    try:
        proc = subprocess.run(
            cmd, check=False, capture_output=True, text=True, timeout=s.left() - ROOFLINE_S, cwd=ROOT
        )
    except subprocess.TimeoutExpired as exc:
        text = exc.stdout.decode(errors="replace") if isinstance(exc.stdout, bytes) else exc.stdout or ""
        return {
            "returncode": None,
            "tail": [*text.strip().splitlines()[-15:], f"stopped after {exc.timeout:.0f} s (time budget)"],
        }
    tail = proc.stdout.strip().splitlines()[-15:]
    log("   " + (tail[-1] if tail else "no output"))
    return {"returncode": proc.returncode, "tail": tail}


# ---------------------------------------------------------------------- report
def markdown(res: dict) -> str:
    ph = res["phases"]
    env = ph.get("environment", {})
    lines = [
        "# Device GA engines (Warp, Taichi) per operator set",
        "",
        f"Device: {env.get('gpu', res['device'])}; {'quick run (tiny sizes)' if res['quick'] else 'paper scale'}; "
        f"load average {env.get('load_average', '?')}; versions "
        + ", ".join(
            f"{k} {v}"
            for k, v in env.get("versions", {}).items()
            if k in ("warp-lang", "taichi", "python", "git")
        ),
        "",
    ]
    if "copy_bandwidth_Bps" in env:
        lines += [f"Device-to-device copy bandwidth: {env['copy_bandwidth_Bps'] / 1e12:.2f} TB/s", ""]
    gen = ph.get("per_generation", {})
    if gen and "error" not in gen:
        lines += [
            "## ms per generation (I, N, M as the run's sizes; B = 2 unless named)",
            "",
            "| backend-operators | run(10) calls | one long run | big B | ms/gen at big B | big B / B = 2 |",
            "|---|---|---|---|---|---|",
        ]
        for k, v in gen.items():
            lines.append(
                f"| {k} | failed: {v['error']} | | | | |"
                if "error" in v
                else f"| {k} | {v['driver_ms']:.4f} | {v['long_run_ms']:.4f} | {v['big_B']} | {v['big_B_ms']:.4f} | "
                f"{v['ratio_big_to_2']:.2f} |"
            )
        lines.append("")
    e2e = ph.get("end_to_end", {})
    if e2e and "error" not in e2e:
        lines += [
            "## run_ga end to end (fresh process, warm JIT cache)",
            "",
            "| backend-operators | generations | loop [s] | total [s] | setup [s] | init [s] | Mbit |",
            "|---|---|---|---|---|---|---|",
        ]
        for k, v in e2e.items():
            if "error" in v:
                lines.append(f"| {k} | failed: {v['error']} | | | | | |")
                continue
            t = v["timings"]
            lines.append(
                f"| {k} | {v['generations']} | {t['loop']:.3f} | {t['total']:.3f} | {t['setup']:.3f} | "
                f"{t['init']:.3f} | {v['mbit']:.2f} |"
            )
        lines.append("")
    qual = ph.get("quality", {})
    if qual and "error" not in qual:
        lines += [
            "## Quality: best total throughput over seeds [Mbit]",
            "",
            "| backend-operators | mean | std | seeds | hard constraints met |",
            "|---|---|---|---|---|",
        ]
        lines += [
            f"| {k} | failed: {v['error']} | | | |"
            if "error" in v
            else f"| {k} | {v['mean']:.2f} | {v['std']:.2f} | {len(v['per_seed_mbit'])} | {v['hard_ok']} |"
            for k, v in qual.items()
        ]
        lines.append("")
    ker = ph.get("kernel_roofline", {})
    if ker and "error" not in ker:
        lines += [
            f"## Fitness kernel at {ker['individuals']:.0e} individuals ({ker['rows']:.0e} rows, N = 40)",
            "",
            "| kernel | ms | slot-evals/s | of copy bandwidth | fitness agrees with numpy |",
            "|---|---|---|---|---|",
        ]
        lines += [
            f"| {k} | failed: {v['error']} | | | |"
            if "error" in v
            else f"| {k} | {1e3 * v['seconds']:.3f} | {v['slot_evals_per_s']:.3e} | {v['fraction_of_copy']:.1%} | "
            f"{v['fitness_agree_with_numpy']:.3f} |"
            for k, v in ker.items()
            if isinstance(v, dict)
        ]
        lines.append("")
    agr = ph.get("agreement", {})
    if agr and "error" not in agr:
        lines += ["## Warp vs Taichi after 20 generations from the same start", ""]
        lines += [
            f"- {k}: failed: {v['error']}"
            if "error" in v
            else f"- {k}: {v['identical_genes']:.1%} identical genes, best fitness rel diff {v['best_rel_diff']:.2e}"
            for k, v in agr.items()
        ]
        lines.append("")
    tests = ph.get("fused_tests", {})
    if tests:
        lines += [
            "## tests/test_ga_device.py on the device",
            "",
            "```",
            *tests.get("tail", [str(tests)]),
            "```",
            "",
        ]
    failed = [k for k, v in ph.items() if "error" in v]
    failed += [
        f"{k}/{case}" for k, v in ph.items() for case, r in v.items() if isinstance(r, dict) and "error" in r
    ]
    lines += [
        f"Failed phases: {', '.join(failed) or 'none'}; skipped (time budget): {', '.join(res['skipped']) or 'none'}."
    ]
    return "\n".join(lines) + "\n"


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--device", choices=("cuda", "cpu"), default="cuda")
    ap.add_argument("--quick", action="store_true", help="tiny sizes (T = 5 s, I = 20, 200 generations)")
    ap.add_argument(
        "--operators",
        choices=(*OPERATOR_SETS, "all"),
        default="all",
        help="GA operator set measured (default: all the device engines run)",
    )
    ap.add_argument("--out", default=os.environ.get("OUT", "."), help="output folder (default $OUT)")
    ap.add_argument("--budget", type=float, default=420.0, help="seconds for all phases (default 420)")
    ap.add_argument("--child-run", nargs=2, metavar=("BACKEND", "OPERATORS"), help=argparse.SUPPRESS)
    ap.add_argument("--child-pytest", action="store_true", help=argparse.SUPPRESS)
    args = ap.parse_args(argv)
    os.environ.setdefault("SKYCACHE_KERNEL_CACHE", str(Path("/tmp") / "skycache-gpu-measure-cache"))
    s = Session(args)
    if args.child_run:
        child_run(*args.child_run, s)
        return 0
    if args.child_pytest:
        import pytest

        return pytest.main(
            [
                str(ROOT / "tests" / "test_ga_device.py"),
                "--device",
                args.device,
                "-q",
                "-p",
                "no:cacheprovider",
                "--rootdir",
                str(ROOT),
            ]
        )
    s.out.mkdir(parents=True, exist_ok=True)
    share_initial_populations()
    log(
        f"device GA measurements on {args.device} ({'quick' if args.quick else 'full'}), budget {args.budget:.0f} s"
    )
    quick = s.quick
    s.phase("environment", lambda: environment(s), 5)
    s.phase("agreement", lambda: agreement(s), 5 if quick else 60)
    s.phase("per_generation", lambda: per_generation(s), 5 if quick else 90)
    s.phase("end_to_end", lambda: end_to_end(s), 5 if quick else 60)
    s.phase("quality", lambda: quality(s), 5 if quick else 45)
    if not quick:
        s.phase("fused_tests", lambda: fused_tests(s), 60 + ROOFLINE_S)
    s.phase("kernel_roofline", lambda: kernel_roofline(s), 5 if quick else ROOFLINE_S)
    s.results["elapsed_s"] = time.perf_counter() - s.start
    stem = "device_ga" if args.operators == "all" else f"device_ga-{args.operators}"
    (s.out / f"{stem}.json").write_text(json.dumps(s.results, indent=1, default=str))
    (s.out / f"{stem}.md").write_text(markdown(s.results))
    log(f"wrote {s.out / stem}.json and .md ({s.results['elapsed_s']:.0f} s)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
