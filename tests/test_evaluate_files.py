"""``skycache evaluate`` on solution files and run folders: the embedded scenario, overrides, and every
malformed-file family as one line on stderr with exit code 2 (numpy's pickle advice never shown)."""

from __future__ import annotations

import io
import json
import sys
import zipfile
from pathlib import Path

import numpy as np
import pytest

from skycache import Scenario, Solution
from skycache.cli import main

SC = Scenario.preset("reference", T=5.0)  # M = 2, N = 10


def run_cli(capsys, *argv: str) -> tuple[int, str, str]:
    code = main(list(argv))
    out, err = capsys.readouterr()
    return code, out, err


def good(tmp_path: Path, suffix: str) -> Path:
    return Solution.initial(SC).save(tmp_path / f"good{suffix}", SC, {"algorithm": "test"})


def json_payload(tmp_path: Path) -> dict:
    return json.loads(good(tmp_path, ".json").read_text())


def npz_entries(tmp_path: Path) -> dict[str, np.ndarray]:
    with np.load(good(tmp_path, ".npz")) as data:
        return {k: data[k] for k in data.files}


def write_npz(path: Path, entries: dict[str, np.ndarray]) -> Path:
    np.savez(path, **entries)
    return path


def _empty(tmp_path, suffix):
    path = tmp_path / f"empty{suffix}"
    path.write_bytes(b"")
    return path


def _truncated_npz(tmp_path):
    data = good(tmp_path, ".npz").read_bytes()
    path = tmp_path / "cut.npz"
    path.write_bytes(data[: len(data) // 2])
    return path


def _text_npz(tmp_path):
    path = tmp_path / "text.npz"
    path.write_text("q,tau,Pu,Ps\n1,2,3,4\n")
    return path


def _npy_npz(tmp_path):
    path = tmp_path / "single.npz"
    with path.open("wb") as fh:
        np.save(fh, np.zeros(3))
    return path


def _pickled_npz(tmp_path):
    entries = npz_entries(tmp_path)
    entries["q"] = np.array([{"evil": 1}], dtype=object)
    return write_npz(tmp_path / "pickled.npz", entries)


def _crc_npz(tmp_path):
    buf = io.BytesIO()
    entries = npz_entries(tmp_path)
    np.savez(buf, **entries)
    raw = bytearray(buf.getvalue())
    with zipfile.ZipFile(io.BytesIO(bytes(raw))) as zf:
        info = zf.getinfo("tau.npy")
    start = info.header_offset + 30 + len(info.filename) + 200  # inside tau's data
    raw[start : start + 8] = b"\xff" * 8
    path = tmp_path / "crc.npz"
    path.write_bytes(bytes(raw))
    return path


def _npz_without(name):
    def make(tmp_path):
        entries = npz_entries(tmp_path)
        del entries[name]
        return write_npz(tmp_path / f"no-{name}.npz", entries)

    return make


def _npz_with(name, value):
    def make(tmp_path):
        return write_npz(tmp_path / f"with-{name}.npz", {**npz_entries(tmp_path), name: value})

    return make


def _json_text(text):
    def make(tmp_path):
        path = tmp_path / "bad.json"
        path.write_text(text)
        return path

    return make


def _json_edit(edit):
    def make(tmp_path):
        payload = json_payload(tmp_path)
        edit(payload)
        path = tmp_path / "edited.json"
        path.write_text(json.dumps(payload))
        return path

    return make


def _set_entry(payload, name, row, col, value):
    payload[name][row][col] = value


MALFORMED = {
    "empty npz": (lambda p: _empty(p, ".npz"), "is empty (0 bytes)"),
    "empty json": (lambda p: _empty(p, ".json"), "is empty (0 bytes)"),
    "truncated npz": (_truncated_npz, "is truncated or damaged (BadZipFile: File is not a zip file)"),
    "text as npz": (
        _text_npz,
        "is not an .npz archive: it is not a zip archive (it starts with b'q,tau,Pu')",
    ),
    "npy as npz": (_npy_npz, "is not an .npz archive: it is a single .npy array"),
    "pickled npz": (
        _pickled_npz,
        ("has an unreadable entry 'q' (it holds pickled Python objects, which skycache never loads)"),
    ),
    "damaged npz entry": (
        _crc_npz,
        "has an unreadable entry 'tau' (BadZipFile: Bad CRC-32 for file 'tau.npy')",
    ),
    "npz without format": (
        _npz_without("format"),
        ("has no format tag; expected format 'skycache-solution-1' (not a skycache solution file?)"),
    ),
    "npz other format": (
        _npz_with("format", np.array("other-tool-3")),
        "has format 'other-tool-3'; this skycache reads format 'skycache-solution-1'",
    ),
    "npz numeric format": (
        _npz_with("format", np.array(1.0)),
        "has a 'format' entry of dtype float64 and shape (); expected one string",
    ),
    "npz without Ps": (_npz_without("Ps"), "lacks the array Ps (a solution holds q, tau, Pu, Ps)"),
    "npz short tau": (
        _npz_with("tau", np.zeros((2, 9))),
        (
            "has array 'tau' of shape (2, 9); expected (M, N) = (2, 10) (M = 2, N = 10 from its "
            "embedded scenario)"
        ),
    ),
    "npz broken scenario JSON": (
        _npz_with("scenario", np.array("{not json")),
        (
            "has a 'scenario' entry that is not valid JSON (Expecting property name enclosed in "
            "double quotes at character 1)"
        ),
    ),
    "invalid JSON": (
        _json_text('{"format": "skycache-solution-1", "q": [1, 2'),
        "is not valid JSON (Expecting ',' delimiter at line 1 column 45)",
    ),
    "JSON array": (
        _json_text("[1, 2, 3]"),
        ("holds a JSON array; expected an object with the keys format, q, tau, Pu, Ps"),
    ),
    "JSON string": (
        _json_text('"skycache-solution-1"'),
        ("holds a JSON string; expected an object with the keys format, q, tau, Pu, Ps"),
    ),
    "JSON without format": (
        _json_edit(lambda d: d.pop("format")),
        ("has no format tag; expected format 'skycache-solution-1' (not a skycache solution file?)"),
    ),
    "JSON other format": (
        _json_edit(lambda d: d.update(format="skycache-solution-9")),
        "has format 'skycache-solution-9'; this skycache reads format 'skycache-solution-1'",
    ),
    "JSON without tau and Pu": (
        _json_edit(lambda d: [d.pop("tau"), d.pop("Pu")]),
        "lacks the arrays tau, Pu (a solution holds q, tau, Pu, Ps)",
    ),
    "JSON short q": (_json_edit(lambda d: d["q"][0].pop()), "has a non-numeric or ragged array 'q'"),
    "JSON q of strings": (_json_edit(lambda d: d.update(q="here")), "has a non-numeric or ragged array 'q'"),
    "JSON wrong Pu shape": (
        _json_edit(lambda d: d.update(Pu=[row[:-1] for row in d["Pu"]])),
        (
            "has array 'Pu' of shape (2, 9); expected (M, N) = (2, 10) (M = 2, N = 10 from its "
            "embedded scenario)"
        ),
    ),
    "JSON M disagrees": (
        _json_edit(lambda d: d.update(M=3)),
        "says M = 3, N = 10; its embedded scenario has M = 2, N = 10",
    ),
    "JSON NaN": (
        _json_edit(lambda d: _set_entry(d, "Ps", 0, 3, float("nan"))),
        "has NaN or inf in 'Ps' (first at index [0, 3])",
    ),
    "JSON negative power": (
        _json_edit(lambda d: _set_entry(d, "Pu", 1, 2, -0.5)),
        (
            "has a negative power Pu[1, 2] = -0.5 W; powers must be >= 0 (29e; the rates (21), (22) "
            "are undefined below 0)"
        ),
    ),
    "JSON invalid scenario": (
        _json_edit(lambda d: d["scenario"].update(c_r=2.0)),
        "embeds an invalid scenario: parameter 'c_r' must lie in [0, 1], got 2.0",
    ),
    "JSON scenario list": (
        _json_edit(lambda d: d.update(scenario=[1])),
        "has a 'scenario' entry of JSON type array; expected an object",
    ),
}


@pytest.mark.parametrize("family", list(MALFORMED))
def test_every_malformed_file_is_one_line_naming_the_file(family, tmp_path, capsys):
    make, what = MALFORMED[family]
    path = make(tmp_path)
    code, out, err = run_cli(capsys, "evaluate", str(path))
    assert code == 2 and out == ""
    assert err == f"skycache: error: solution file {str(path)!r} {what}\n"
    assert "allow_pickle" not in err and "Traceback" not in err


def test_a_run_folder_without_a_solution_is_one_line(tmp_path, capsys):
    code, out, err = run_cli(capsys, "evaluate", str(tmp_path))
    assert code == 2 and out == ""
    assert (
        err == f"skycache: error: run folder {str(tmp_path)!r} holds neither solution.npz nor solution.json\n"
    )


def test_an_overflowing_solution_is_a_clear_error_not_an_infinite_throughput(tmp_path, capsys):
    path = _json_edit(lambda d: _set_entry(d, "tau", 0, 4, 1e308))(tmp_path)
    for extra in ((), ("--json",)):
        code, out, err = run_cli(capsys, "evaluate", str(path), *extra)
        assert code == 2 and out == ""
        assert err == (
            "skycache: error: the model gives UAV 1 a non-finite throughput (inf): the solution's values "
            "overflow float64 (bounds margin -1e+308, box margin 0)\n"
        )


def _strict(token):
    raise AssertionError(f"non-standard JSON token {token}")


def test_the_embedded_scenario_is_used_and_json_output_is_strict(tmp_path, capsys):
    sc = Scenario.preset("paper", T=5.0, c_r=0.9)
    path = Solution.initial(sc).save(tmp_path / "s.npz", sc)
    code, out, err = run_cli(capsys, "evaluate", str(path), "--json")
    data = json.loads(out, parse_constant=_strict)
    ref = Solution.initial(sc)
    from skycache.kernels.numpy_backend import evaluate_solution

    ev = evaluate_solution(sc, ref)
    assert code == 0 and err == "" and data["scenario_source"] == f"embedded in {str(path)!r}"
    assert data["throughput_mbit"] == pytest.approx((ev.throughput / 1e6).tolist(), rel=1e-12)
    assert (data["M"], data["N"], data["T"]) == (2, 10, 5.0) and "non_finite" not in data


def test_options_override_the_embedded_scenario_with_one_warning(tmp_path, capsys):
    path = Solution.initial(SC).save(tmp_path / "s.json", SC)
    code, out, err = run_cli(capsys, "evaluate", str(path), "--set", "c_r=0.5", "--json")
    assert code == 0 and json.loads(out)["scenario_source"] == f"embedded in {str(path)!r}, --set c_r=0.5"
    assert err == f"skycache: warning: --set c_r=0.5 changes the scenario embedded in {str(path)!r}\n"
    code, out, err = run_cli(capsys, "evaluate", str(path), "--preset", "paper", "--set", "T=5")
    assert code == 0 and "scenario: --preset paper --set T=5" in out
    assert (
        err
        == f"skycache: warning: --preset paper --set T=5 replaces the scenario embedded in {str(path)!r}\n"
    )
    code, out, err = run_cli(capsys, "evaluate", str(path), "--set", "T=10")
    assert code == 2 and "has M=2, N=10; the scenario needs M=2, N=20" in err and err.count("\n") == 2


def test_a_file_without_an_embedded_scenario_takes_the_options(tmp_path, capsys):
    path = Solution.initial(SC).save(tmp_path / "bare.npz")
    code, out, err = run_cli(capsys, "evaluate", str(path), "--set", "T=5")
    assert code == 0 and err == "" and "scenario: --set T=5" in out


def test_solve_then_evaluate_the_run_folder_uses_the_solved_scenario(tmp_path, capsys):
    run = tmp_path / "run"
    code, out, err = run_cli(
        capsys,
        "solve",
        "--algo",
        "bcd",
        "--set",
        "T=5",
        "--set",
        "c_r=0.9",
        "--set",
        "S=30e6",
        "--bcd-max-outer",
        "2",
        "--bcd-max-inner",
        "3",
        "--bcd-workers",
        "1",
        "--quiet",
        "--out",
        str(run),
    )
    assert code == 0, err
    summary = json.loads((run / "summary.json").read_text(), parse_constant=_strict)
    assert summary["scenario"]["c_r"] == 0.9 and summary["scenario"]["S"] == 30e6 and all(summary["feasible"])
    assert summary["provenance"]["command"] == sys.argv  # the process's own command line
    code, out, err = run_cli(capsys, "evaluate", str(run))
    assert code == 0 and err == "" and out.splitlines()[-1].endswith("all feasible: True")
    assert f"{summary['total_throughput_mbit']:.4f} Mbit" in out.splitlines()[-1]
    # the same solution under the preset's own demand S = 70 Mbit fails (29c): the scenario matters
    code, out, err = run_cli(
        capsys, "evaluate", str(run / "solution.json"), "--preset", "reference", "--set", "T=5"
    )
    assert code == 0 and out.splitlines()[-1].endswith("all feasible: False") and "29c        FAIL" in out
