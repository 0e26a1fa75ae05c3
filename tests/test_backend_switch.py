"""The backend switch: ``get_backend``, the ``Backend``/``DeviceBackend`` contracts, the CLI
``--backend/--device`` and ``skycache backends``, the pytest ``--backend`` option, lazy imports, a quiet
start-up, and one-line errors for what is not available (a package, a device, the kernel cache)."""

from __future__ import annotations

import json
import os
import re
import subprocess
import sys

import numpy as np
import pytest

from skycache.cli import main
from skycache.errors import BackendUnavailableError
from skycache.kernels import Backend, DeviceBackend, get_backend, registry
from skycache.kernels.device import DeviceBackendBase
from skycache.kernels.jit_cache import (
    CACHE_ENV,
    NO_DRIVER,
    TAICHI_ENV,
    kernel_cache_dir,
    native_stderr_without,
)
from skycache.kernels.registry import cuda_present


def run_cli(capsys, *argv):
    code = main(list(argv))
    out, err = capsys.readouterr()
    return code, out, err


def test_pytest_option_selects_the_backend(pytestconfig, backend_name, device):
    """Without --backend this plain test gets numpy; with it, the named backend."""
    assert backend_name == (pytestconfig.getoption("--backend") or "numpy")
    be = get_backend(backend_name, device)
    assert be.name == backend_name and be.device.startswith(device)


@pytest.mark.parametrize("name", ["warp", "taichi"])
def test_cli_backend_option_selects_the_backend(capsys, name):
    code, out, _ = run_cli(capsys, "evaluate", "--initial", "--json", "--backend", name)
    _, ref_out, _ = run_cli(capsys, "evaluate", "--initial", "--json")
    data, ref = json.loads(out), json.loads(ref_out)
    assert code == 0 and data["backend"] == name and data["dtype"] == "float32" and ref["backend"] == "numpy"
    np.testing.assert_allclose(data["throughput_mbit"], ref["throughput_mbit"], rtol=1e-4)
    assert data["feasible"] == ref["feasible"]


def test_environment_default_selects_the_backend():
    """SKYCACHE_BACKEND is read when the parser is built (a fresh process, as a user would run it)."""
    env = {"SKYCACHE_BACKEND": "taichi", "PATH": "/usr/bin:/bin"}
    env.update(
        {k: v for k, v in os.environ.items() if k.startswith(("SKYCACHE_KERNEL", "WARP_", "TI_", "HOME"))}
    )
    res = subprocess.run(
        [sys.executable, "-m", "skycache", "evaluate", "--initial", "--json"],
        env=env,
        check=False,
        capture_output=True,
        text=True,
        timeout=300,
    )
    assert res.returncode == 0, res.stderr
    assert json.loads(res.stdout)["backend"] == "taichi"


def test_unknown_backend_and_device_are_one_line_errors(capsys):
    code, _, err = run_cli(capsys, "evaluate", "--initial", "--backend", "jax")
    assert code == 2 and err.count("\n") == 1
    assert "unknown backend 'jax'; available backends: numpy, warp, taichi" in err
    code, _, err = run_cli(capsys, "evaluate", "--initial", "--device", "tpu")
    assert code == 2 and "unknown device 'tpu'; allowed devices: cpu, cuda" in err


@pytest.mark.skipif(cuda_present(), reason="this machine has a GPU; the no-GPU error cannot be provoked")
@pytest.mark.parametrize("name", ["warp", "taichi"])
def test_cuda_without_gpu_is_a_one_line_error(capsys, name):
    code, _, err = run_cli(capsys, "evaluate", "--initial", "--backend", name, "--device", "cuda")
    assert code == 2 and err.count("\n") == 1
    assert f"backend '{name}' sees no CUDA device" in err and "available devices: cpu" in err


def test_missing_package_names_the_install_and_what_is_available(monkeypatch):
    real = registry.importlib.util.find_spec
    monkeypatch.setattr(
        registry.importlib.util, "find_spec", lambda n, *a: None if n == "warp" else real(n, *a)
    )
    assert registry.available_backends() == ["numpy", "taichi"]
    with pytest.raises(
        BackendUnavailableError,
        match=r"^backend 'warp' needs warp-lang: pip install warp-lang; available backends: numpy, "
        r"taichi$",
    ):
        get_backend("warp")


def test_taichi_refuses_a_second_arch_in_one_process():
    import skycache.kernels.taichi_backend as tb

    get_backend("taichi", "cpu")
    assert tb._ARCH == "cpu"
    with pytest.raises(BackendUnavailableError, match="already initialised for device 'cpu'.*process-global"):
        tb.init_taichi("cuda")


def test_import_does_not_load_warp_or_taichi():
    code = (
        "import sys, skycache, skycache.kernels, skycache.cli; skycache.kernels.get_backend('numpy'); "
        "print(sorted(m for m in ('warp', 'taichi') if m in sys.modules))"
    )
    res = subprocess.run(
        [sys.executable, "-c", code], capture_output=True, text=True, timeout=120, check=True
    )
    assert res.stdout.strip() == "[]"


def test_backends_command_lists_versions_devices_and_probes(capsys):
    code, out, _ = run_cli(capsys, "backends", "--json", "--probe")
    data = json.loads(out)
    rows = {r["backend"]: r for r in data["backends"]}
    assert code == 0 and set(rows) == {"numpy", "warp", "taichi"}
    assert all(r["installed"] and r["version"] and "cpu" in r["devices"] for r in rows.values())
    probes = {(p["backend"], p["device"]): p for p in data["probes"]}
    for name in ("warp", "taichi"):
        p = probes[(name, "cpu")]
        assert p["jit_s"] >= 0 and p["steady_s"] > 0 and p["max_rel_err_vs_numpy"] < 1e-4


@pytest.mark.backends("numpy", "warp", "taichi")
def test_every_installed_backend_meets_the_protocol(backend_name, device):
    on_device = backend_name != "numpy"
    be = get_backend(backend_name, device if on_device else "cpu")
    assert isinstance(be, Backend) and isinstance(be, DeviceBackend) == on_device
    assert isinstance(be, DeviceBackendBase) == on_device
    assert be.name == backend_name and be.dtype == ("float32" if on_device else "float64")


def test_protocol_rejects_an_object_without_the_contract():
    class HostOnly:
        name, device, dtype = "host", "cpu", "float64"

        def evaluate(self, sc, q, tau, Pu, Ps): ...

    assert not isinstance(HostOnly(), Backend)  # no dts_closed_form
    assert not isinstance(get_backend("numpy"), DeviceBackend)


def quiet_env() -> dict[str, str]:
    """This process's environment without the Taichi defaults that importing the backend set here."""
    return {k: v for k, v in os.environ.items() if k not in TAICHI_ENV}


@pytest.mark.backends("warp", "taichi")
def test_cpu_start_up_prints_nothing(backend_name):
    """Import, initialise, compile or load, launch, copy back: stdout and stderr stay empty, also with a
    wrapped ``sys.stdout`` as notebooks and test runners have (Taichi's print buffer would log a line)."""
    code = (
        "import io, sys; wrapped = sys.stdout = io.StringIO()\n"
        "from skycache.kernels import get_backend; from skycache import Scenario, Solution\n"
        "sc = Scenario.preset('reference'); s = Solution.initial(sc)\n"
        f"ev = get_backend({backend_name!r}, 'cpu').evaluate(sc, s.q, s.tau, s.Pu, s.Ps)\n"
        "sys.stdout = sys.__stdout__; sys.stdout.write(wrapped.getvalue()); assert ev.throughput.shape == (2,)\n"
    )
    res = subprocess.run(
        [sys.executable, "-c", code],
        env=quiet_env(),
        capture_output=True,
        text=True,
        timeout=300,
        check=False,
    )
    assert (res.returncode, res.stdout, res.stderr) == (0, "", "")


@pytest.mark.backends("taichi")
def test_taichi_imported_by_another_module_prints_no_banner(backend_name):
    """The defaults come from ``import skycache.kernels``, so a module importing taichi itself is quiet too."""
    res = subprocess.run(
        [sys.executable, "-c", "import skycache.kernels, taichi"],
        env=quiet_env(),
        capture_output=True,
        text=True,
        timeout=120,
        check=False,
    )
    assert (res.returncode, res.stdout, res.stderr) == (0, "", "")


def test_native_stderr_filter_keeps_every_other_line(capfd):
    with native_stderr_without(NO_DRIVER):
        os.write(2, f"{NO_DRIVER}. GPU execution will not be available.\nWarp CUDA error: kept\n".encode())
        print("python line", file=sys.stderr)
    assert sorted(capfd.readouterr().err.splitlines()) == ["Warp CUDA error: kept", "python line"]


def test_kernel_cache_that_is_a_file_is_a_one_line_error(tmp_path, monkeypatch):
    blocker = tmp_path / "cache"
    blocker.write_text("")
    for root in (blocker, blocker / "deeper"):
        monkeypatch.setenv(CACHE_ENV, str(root))
        with pytest.raises(
            BackendUnavailableError,
            match="^"
            + re.escape(
                f"kernel cache {root}/warp is not usable: {blocker} is a file, not a directory; set {CACHE_ENV} "
                "to a writable directory"
            )
            + "$",
        ):
            kernel_cache_dir("warp")


@pytest.mark.skipif(os.geteuid() == 0, reason="root may write into a mode-0500 directory")
def test_kernel_cache_without_write_permission_is_a_one_line_error(tmp_path, monkeypatch):
    locked = tmp_path / "locked"
    (locked / "taichi").mkdir(parents=True)
    locked.chmod(0o500)
    (locked / "taichi").chmod(0o500)
    try:
        monkeypatch.setenv(CACHE_ENV, str(locked))
        with pytest.raises(
            BackendUnavailableError, match="^" + re.escape(f"kernel cache {locked}/taichi is not writable; ")
        ):
            kernel_cache_dir("taichi")
        with pytest.raises(
            BackendUnavailableError,
            match="^" + re.escape(f"kernel cache {locked}/warp cannot be created: Permission denied; "),
        ):
            kernel_cache_dir("warp")
    finally:
        (locked / "taichi").chmod(0o700)
        locked.chmod(0o700)


@pytest.mark.backends("warp", "taichi")
def test_cli_with_a_file_as_kernel_cache_exits_with_one_line(tmp_path, backend_name):
    """A fresh process (Warp/Taichi not yet started) stops before the runtime starts, with exit code 2."""
    blocker = tmp_path / "cache-file"
    blocker.write_text("")
    env = quiet_env() | {CACHE_ENV: str(blocker)}
    res = subprocess.run(
        [sys.executable, "-m", "skycache", "evaluate", "--initial", "--backend", backend_name],
        env=env,
        capture_output=True,
        text=True,
        timeout=300,
        check=False,
    )
    assert res.returncode == 2 and res.stdout == ""
    assert res.stderr == (
        f"skycache: error: kernel cache {blocker}/{backend_name} is not usable: {blocker} is a "
        f"file, not a directory; set {CACHE_ENV} to a writable directory\n"
    )
