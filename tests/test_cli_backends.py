"""``--backend auto`` and ``skycache backends --probe`` decide by one function
(:func:`skycache.cli.recommend.choose`): the fastest measured backend of each solver where the
stored probe of this installation measured every candidate, else the static default."""

from __future__ import annotations

import json

import pytest

from skycache.cli import backends_cmd, main, recommend
from skycache.cli.common import SOLVER_BACKENDS, resolve_target
from skycache.kernels import registry
from skycache.kernels.registry import available_backends

INSTALLED = [b for b in ("numpy", "warp", "taichi") if b in available_backends()]


@pytest.fixture
def probe_file(monkeypatch, tmp_path):
    """The stored probe in a folder of the test's own, no GPU visible."""
    path = tmp_path / "probe.json"
    monkeypatch.setattr(recommend, "probe_file", lambda: path)
    monkeypatch.setattr(registry, "cuda_present", lambda: False)
    return path


def rows(**seconds: tuple[float, float]) -> list[dict]:
    """Probe rows on the CPU: backend -> (ga_generation_s, steady_s)."""
    return [
        {"backend": b, "device": "cpu", "ga_generation_s": g, "steady_s": s} for b, (g, s) in seconds.items()
    ]


def test_choose_takes_the_fastest_measured_pair_beyond_the_margin():
    pairs = [("warp", "cpu"), ("taichi", "cpu"), ("numpy", "cpu")]
    assert recommend.choose("ga", pairs, []) == (("warp", "cpu"), "default")
    fast = rows(warp=(0.010, 1e-3), taichi=(0.005, 1e-3), numpy=(0.02, 1e-4))
    assert recommend.choose("ga", pairs, fast) == (("taichi", "cpu"), "measured")
    close = rows(warp=(0.010, 1e-3), taichi=(0.0095, 1e-3), numpy=(0.02, 1e-4))  # 5 %: noise, not a switch
    assert recommend.choose("ga", pairs, close) == (("warp", "cpu"), "measured")
    assert recommend.choose("ga", pairs, fast[:2]) == (("warp", "cpu"), "default")  # numpy not measured
    bcd = [("numpy", "cpu"), ("warp", "cpu")]
    assert recommend.choose("bcd", bcd, fast) == (("numpy", "cpu"), "measured")  # by steady_s
    assert recommend.choose("nlp", [("numpy", "cpu")], fast) == (("numpy", "cpu"), "default")


def test_auto_follows_a_stored_probe_of_this_installation_only(probe_file):
    static = {s: next(b for b in order if b in INSTALLED) for s, order in SOLVER_BACKENDS.items()}
    assert {s: resolve_target(s, "auto", "auto")[0] for s in SOLVER_BACKENDS} == static  # no probe yet
    slow_default = {
        b: (0.001 if b == INSTALLED[-1] else 0.01, 0.001 if b == INSTALLED[-1] else 0.01) for b in INSTALLED
    }
    recommend.store_probes(rows(**slow_default))
    if len(INSTALLED) > 1:  # the last installed backend is measured 10x faster at everything
        assert resolve_target("ga", "auto", "auto") == (INSTALLED[-1], "cpu")
        assert resolve_target("bcd", "auto", "cpu") == (INSTALLED[-1], "cpu")
    assert resolve_target("nlp", "auto", "auto") == ("numpy", "cpu")  # one candidate
    assert resolve_target("ga", "numpy", "auto") == ("numpy", "cpu")  # a named backend stays
    data = json.loads(probe_file.read_text())
    data["installation"]["skycache"] = "0.0.0"  # another version measured it: ignored
    probe_file.write_text(json.dumps(data))
    assert {s: resolve_target(s, "auto", "auto")[0] for s in SOLVER_BACKENDS} == static


def test_the_probe_stores_its_measurement_and_auto_picks_what_it_advises(capsys, monkeypatch, probe_file):
    monkeypatch.setattr(recommend, "PROBE_GENERATIONS", 5)
    code = main(["backends", "--probe", "--device", "cpu", "--population", "200", "--json"])
    data = json.loads(capsys.readouterr().out)
    assert code == 0 and data["probe_file"] == str(probe_file) and probe_file.is_file()
    timed = [p for p in data["probes"] if "ga_generation_s" in p]
    assert {p["backend"] for p in timed} == set(INSTALLED) and all(p["device"] == "cpu" for p in timed)
    for p in timed:  # float32 kernels agree with the float64 reference where both rate alike
        assert p["ga_generation_s"] > 0 and p["population_fitness_rel_err_vs_numpy"] < 1e-5, p
        assert p["population_feasibility_flips"] < 0.05, p
    advice = data["recommendations"]
    assert set(advice) == set(SOLVER_BACKENDS)
    for solver, a in advice.items():  # one decision: the probe's advice is what auto now runs
        assert (a["backend"], a["device"]) == resolve_target(solver, "auto", "cpu")
        assert a["basis"] == ("default" if len(a["compared"]) < 2 else "measured")
    ga = advice["ga"]["compared"]
    fastest = min(ga, key=ga.get)
    default = next(iter(ga))
    chosen = f"{advice['ga']['backend']}/cpu"
    assert chosen == (fastest if ga[fastest] <= (1 - recommend.MARGIN) * ga[default] else default)


def test_probe_devices_are_checked_before_any_work(capsys, monkeypatch, probe_file):
    monkeypatch.setattr(backends_cmd, "cuda_present", lambda: False)
    assert main(["backends", "--probe", "--device", "cuda"]) == 2
    _, err = capsys.readouterr()
    assert err == "skycache: error: --device cuda: no CUDA GPU is visible here (use --device cpu or auto)\n"
    assert main(["backends", "--probe", "--device", "tpu"]) == 2
    assert "unknown device 'tpu'; allowed devices: auto, cpu, cuda" in capsys.readouterr().err
    assert main(["backends", "--population", "3"]) == 2
    assert not probe_file.exists()
