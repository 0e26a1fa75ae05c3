"""The backend switch: ``get_backend``, the CLI ``--backend/--device`` and ``skycache backends``, the
pytest ``--backend`` option, lazy imports, and one-line errors for what is not available (issue 3)."""

from __future__ import annotations

import json
import os
import subprocess
import sys

import numpy as np
import pytest

from skycache.kernels import get_backend, registry
from skycache.kernels.registry import cuda_present
from skycache.cli import main
from skycache.errors import BackendUnavailableError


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
    env.update({k: v for k, v in os.environ.items() if k.startswith(("SKYCACHE_KERNEL", "WARP_", "TI_", "HOME"))})
    res = subprocess.run([sys.executable, "-m", "skycache", "evaluate", "--initial", "--json"], env=env, check=False,
                         capture_output=True, text=True, timeout=300)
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
    monkeypatch.setattr(registry.importlib.util, "find_spec", lambda n, *a: None if n == "warp" else real(n, *a))
    assert registry.available_backends() == ["numpy", "taichi"]
    with pytest.raises(BackendUnavailableError,
                       match=r"^backend 'warp' needs warp-lang: pip install warp-lang; available backends: numpy, "
                             r"taichi$"):
        get_backend("warp")


def test_taichi_refuses_a_second_arch_in_one_process():
    import skycache.kernels.taichi_backend as tb

    get_backend("taichi", "cpu")
    assert tb._ARCH == "cpu"
    with pytest.raises(BackendUnavailableError, match="already initialised for device 'cpu'.*process-global"):
        tb.init_taichi("cuda")


def test_import_does_not_load_warp_or_taichi():
    code = ("import sys, skycache, kernels, skycache.cli; kernels.get_backend('numpy'); "
            "print(sorted(m for m in ('warp', 'taichi') if m in sys.modules))")
    res = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120, check=True)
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
