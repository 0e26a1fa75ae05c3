"""``skycache solve --algo bcd``: runs, writes the summary, and reports bad options as exit code 2."""

from __future__ import annotations

import json

from skycache.cli import main


def test_solve_bcd_writes_feasible_summary(tmp_path, capsys):
    out = tmp_path / "run"
    rc = main(
        [
            "solve",
            "--algo",
            "bcd",
            "--set",
            "T=5",
            "--set",
            "S=10e6",
            "--quiet",
            "--out",
            str(out),
            "--bcd-workers",
            "1",
            "--bcd-max-outer",
            "2",
            "--bcd-max-inner",
            "3",
            "--bcd-dts",
            "lp",
        ]
    )
    assert rc == 0
    summary = json.loads((out / "summary.json").read_text())
    assert summary["algorithm"] == "bcd" and all(summary["feasible"])
    assert summary["info"]["config"]["dts"] == "lp"
    assert (
        abs(summary["history_mbit"][-1] - summary["total_throughput_mbit"])
        <= 1e-9 * summary["total_throughput_mbit"]
    )
    assert "bcd on numpy/cpu (--backend auto, --device auto), scheme com" in capsys.readouterr().out


def test_solve_bcd_paper_acceptance_and_starts_options(tmp_path):
    out = tmp_path / "run"
    rc = main(
        [
            "solve",
            "--algo",
            "bcd",
            "--set",
            "T=5",
            "--set",
            "S=10e6",
            "--quiet",
            "--out",
            str(out),
            "--bcd-workers",
            "1",
            "--bcd-max-outer",
            "2",
            "--bcd-max-inner",
            "3",
            "--bcd-acceptance",
            "paper",
            "--bcd-starts",
            "2",
        ]
    )
    assert rc == 0
    info = json.loads((out / "summary.json").read_text())["info"]
    assert (info["config"]["acceptance"], info["config"]["starts"]) == ("paper", 2)
    assert [[r["start"] for r in runs] for runs in info["starts"]] == [["initial", "mid"]] * 2


def test_bad_bcd_option_exits_2(tmp_path, capsys):
    rc = main(
        [
            "solve",
            "--algo",
            "bcd",
            "--set",
            "T=5",
            "--quiet",
            "--out",
            str(tmp_path),
            "--bcd-tau-bounds",
            "0.9,0.1",
        ]
    )
    assert rc == 2
    assert "--bcd-tau-bounds" in capsys.readouterr().err


def test_bad_bcd_starts_exits_2(tmp_path, capsys):
    rc = main(
        ["solve", "--algo", "bcd", "--set", "T=5", "--quiet", "--out", str(tmp_path), "--bcd-starts", "9"]
    )
    assert rc == 2
    assert (
        "--bcd-starts must be one of initial, structured, an integer in [1, 5] or None, got 9"
        in capsys.readouterr().err
    )
