"""What ``skycache`` shows a user: error hints naming the subcommand's help, help texts citing
docs/model.md, the trajectory plot (throughput in the title, the box's real floor), the summary
line (the shortfall below the bound beside the ratio, work in each solver's or stage's own unit),
exit code 3 without a feasible point, named progress stages and plain progress lines, solver
warnings counted in the result instead of printed."""

from __future__ import annotations

import argparse
import io
import json
import math
import warnings
from types import SimpleNamespace

import pytest

from skycache import progress
from skycache.cli import build_parser, main, solve_cmd
from skycache.plotting import plot_trajectories, trajectory_figure
from skycache.progress import StageProgress, begin_stage
from skycache.scenario import Scenario
from skycache.solution import Solution
from skycache.solver_warnings import captured_warnings, describe, merge, summarise


@pytest.mark.parametrize(
    "argv",
    [
        ["solve", "--bogus"],
        ["evaluate", "--initial", "--bogus"],
        ["scenario", "show", "--bogus"],
        ["backends", "--bogus"],
        ["bench", "gpu-table", "--bogus"],
        ["report", "--bogus"],
        ["cluster", "worker", "tcp://x:1", "--bogus"],
    ],
)
def test_an_unknown_option_points_to_the_help_of_its_subcommand(capsys, argv):
    with pytest.raises(SystemExit) as exc:
        main(argv)
    err = capsys.readouterr().err
    command = " ".join(a for a in argv if not a.startswith("-") and a not in ("gpu-table", "tcp://x:1"))
    assert exc.value.code == 2 and err.count("\n") == 1
    assert err.startswith(f"skycache {command}: error: unrecognized arguments: --bogus")
    assert f"(`skycache {command} --help` lists the options)" in err


def _help_texts(parser: argparse.ArgumentParser) -> list[str]:
    texts = [parser.description or "", parser.epilog or ""]
    for action in parser._actions:
        texts.append(action.help or "")
        if isinstance(action, argparse._SubParsersAction):
            texts.extend(t for sub in action.choices.values() for t in _help_texts(sub))
    return texts


def test_help_texts_cite_docs_model_md_not_a_file_the_user_lacks(capsys):
    texts = _help_texts(build_parser())
    assert not [t for t in texts if "MODEL.md" in t]
    assert any("docs/model.md" in t for t in texts)
    assert main(["scenario", "show"]) == 0
    out = capsys.readouterr().out
    assert "MODEL.md" not in out and "derived (docs/model.md section 3)" in out


def test_the_trajectory_plot_names_the_throughput_and_starts_at_the_box_floor(tmp_path):
    sc = Scenario.preset("reference", box_lo=(0.0, 0.0, 3.0))
    fig = trajectory_figure(sc, Solution.initial(sc), "BCD com", throughput=342.11e6)
    ax = fig.axes[0]
    assert ax.get_title() == "BCD com: 342.11 Mbit"
    assert ax.get_zlim() == pytest.approx((3.0, sc.box_hi[2]))
    labels = [t.get_text() for t in ax.texts]
    assert " BS Ws (z = 0 m)" in labels and " sink Wd (z = 0 m)" in labels  # the ground stations
    png = plot_trajectories(sc, Solution.initial(sc), tmp_path / "t.png")
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


# ---------------------------------------------------------------- the summary: bound, work, exit code
SMALL = ["--set", "T=5", "--set", "S=10e6", "--quiet"]


def _solve(capsys, tmp_path, *argv):
    code = main(["solve", *argv, "--out", str(tmp_path / "run")])
    out, err = capsys.readouterr()
    return code, out, err, json.loads((tmp_path / "run" / "summary.json").read_text())


def test_the_gap_is_reported_as_the_shortfall_beside_the_ratio(capsys, tmp_path):
    code, out, err, summary = _solve(
        capsys, tmp_path, "--algo", "nlp", "--nlp-kinds", "initial", "--nlp-max-iter", "300", *SMALL
    )
    assert code == 0, err
    ratio = summary["total_throughput_mbit"] / summary["bound_mbit"]
    assert summary["gap"] == summary["bound_ratio"] == pytest.approx(ratio, rel=1e-12)
    assert summary["shortfall_pct"] == pytest.approx(100 * (1 - ratio), rel=1e-12)
    assert 0 <= summary["shortfall_pct"] < 100
    line = out.splitlines()[0]
    short = summary["shortfall_pct"]
    expected = f"{short:.2f}" if short >= 0.1 else f"{short:.2g}"
    assert summary["certified"] == f"within {expected} % of optimal"
    assert f"bound {summary['bound_mbit']:.4f} Mbit: {summary['certified']}" in line
    assert f"(throughput / bound {ratio:.3f})" in line and "(gap" not in line
    starts = summary["evaluations"]
    assert f", {starts} starts, {summary['iterations']} IPOPT iterations, status " in line
    assert summary["iterations_unit"] == "IPOPT iterations"


def test_a_run_without_a_feasible_point_exits_3_and_keeps_its_files(capsys, tmp_path):
    # the paper preset fails (29d) in the first slot (README, Presets): no solver finds a feasible point
    code, out, err, summary = _solve(
        capsys, tmp_path, "--preset", "paper", "--algo", "nlp", "--nlp-kinds", "initial", *SMALL
    )
    assert code == solve_cmd.NO_FEASIBLE_EXIT == 3
    assert not all(summary["feasible"]) and out.splitlines()[-1].startswith("feasible: no (")
    assert {p.name for p in (tmp_path / "run").iterdir()} >= {"solution.npz", "summary.json"}
    assert err.splitlines()[-1].startswith("skycache: no feasible point: the result in ")
    assert err.splitlines()[-1].endswith("exit code 3")


def test_the_portfolio_counts_each_stage_in_its_own_unit(capsys, tmp_path):
    code, out, err, summary = _solve(
        capsys, tmp_path, "--algo", "best", "--backend", "numpy", "--best-seeds", "ga", "--best-ga-generations", "10",
        "--best-nlp-kinds", "initial", *SMALL,
    )  # fmt: skip
    assert code in (0, solve_cmd.NO_FEASIBLE_EXIT), err
    stages = summary["info"]["stages"]
    assert stages["ga"]["iterations"] == 10 and stages["ga"]["iterations_unit"] == "generations"
    assert stages["nlp"]["iterations_unit"] == "IPOPT iterations"
    line = out.splitlines()[0]
    assert "GA seed: 10 generations; polish of the GA seed: " in line
    assert (
        f"; NLP: {stages['nlp']['evaluations']} starts, {stages['nlp']['iterations']} IPOPT iterations"
        in line
    )
    assert f"{summary['iterations']} iterations" not in line  # never the sum across units


# ---------------------------------------------------------------- progress
def test_progress_without_a_terminal_is_one_plain_line_per_stage(monkeypatch):
    stream = io.StringIO()
    report = StageProgress("best com (numpy/cpu)", "steps", stream=stream)
    monkeypatch.setattr(progress, "PLAIN_EVERY_S", math.inf)  # no periodic line: begin and end only
    begin_stage(report, "GA seed", "generations")
    for gen in (100, 200):
        report(gen, 200, 3e8)
    begin_stage(report, "NLP starts", "starts")
    report(1, 4, 3.2e8)
    report(4, 4, 3.4e8)
    report.close()
    lines = stream.getvalue().splitlines()
    assert [line.split(",")[0] for line in lines] == [
        "best com (numpy/cpu): GA seed: 100/200 generations",
        "best com (numpy/cpu): GA seed: done: 200/200 generations",
        "best com (numpy/cpu): NLP starts: 1/4 starts",
        "best com (numpy/cpu): NLP starts: done: 4/4 starts",
    ]
    assert "best 340.000 Mbit" in lines[-1]
    assert report.stages == [("GA seed", 200, 200, "generations"), ("NLP starts", 4, 4, "starts")]


def test_a_plain_callable_is_left_alone_by_begin_stage():
    calls = []
    begin_stage(lambda *a: calls.append(a), "GA seed", "generations")
    begin_stage(None, "GA seed", "generations")
    assert calls == []


def test_the_portfolio_names_its_stages_and_the_cli_prints_them_plainly(capsys, tmp_path):
    code = main(
        ["solve", "--algo", "best", "--backend", "numpy", "--best-seeds", "ga", "--best-ga-generations", "10",
         "--best-nlp-kinds", "initial", "--set", "T=5", "--set", "S=10e6", "--out", str(tmp_path / "r")]
    )  # fmt: skip
    err = capsys.readouterr().err  # stderr is no terminal here: plain lines, no bar
    assert code in (0, solve_cmd.NO_FEASIBLE_EXIT), err
    done = [line for line in err.splitlines() if ": done: " in line]
    assert [line.split(": done: ")[0] for line in done] == [
        "best com (numpy/cpu): GA seed",
        "best com (numpy/cpu): polish of the GA seed",
        "best com (numpy/cpu): NLP starts",
    ]
    assert done[0].split(": done: ")[1].startswith("10/10 generations")
    assert done[1].split(": done: ")[1].startswith("2/2 UAVs")
    assert "━" not in err and "…" not in err


# ---------------------------------------------------------------- solver warnings
INACCURATE = "Solution may be inaccurate. Try another solver, adjusting the solver settings, or solve with verbose=True for more information."  # fmt: skip


@pytest.fixture
def inaccurate_subproblems(monkeypatch):
    """Every BCD subproblem solve warns as cvxpy does for an ``optimal_inaccurate`` status (forked
    worker processes inherit the patch)."""
    from skycache.bcd.subproblems import Subproblem

    original = Subproblem.solve

    def solve(self, *args, **kwargs):
        warnings.warn(INACCURATE, UserWarning, stacklevel=1)
        return original(self, *args, **kwargs)

    monkeypatch.setattr(Subproblem, "solve", solve)


@pytest.mark.parametrize("workers", ["1", "2"])
def test_solver_warnings_are_counted_in_the_result_never_printed_raw(
    capsys, tmp_path, inaccurate_subproblems, workers
):
    bcd = ["--bcd-max-outer", "2", "--bcd-max-inner", "3", "--bcd-workers", workers]
    code, out, err, summary = _solve(capsys, tmp_path, "--algo", "bcd", *bcd, *SMALL)
    assert code in (0, solve_cmd.NO_FEASIBLE_EXIT), err
    solves = sum(s["solves"] for kind, s in summary["info"]["subproblems"].items() if kind != "evaluate")
    assert solves > 0
    assert summary["warnings"] == [{"category": "UserWarning", "message": INACCURATE, "count": solves}]
    assert "UserWarning" not in err and "warnings.warn" not in err  # no raw warning, no source line
    line = out.splitlines()[0]
    assert line.endswith(f'; {solves} solver warnings: {solves} x UserWarning "{INACCURATE}"')


def test_warning_summaries_merge_by_category_and_message():
    with captured_warnings() as caught:
        for text in ("a", "b", "a"):
            warnings.warn(text, UserWarning, stacklevel=1)
        warnings.warn("old", DeprecationWarning, stacklevel=1)  # Python's own filters decide those
    one = summarise(caught)
    assert one == [
        {"category": "UserWarning", "message": "a", "count": 2},
        {"category": "UserWarning", "message": "b", "count": 1},
    ]
    assert merge([one, one[:1]])[0]["count"] == 4 and one[0]["count"] == 2  # inputs unchanged
    assert describe(one) == '3 solver warnings: 2 x UserWarning "a"; 1 x UserWarning "b"'
    assert describe([]) == ""


def test_the_bench_progress_without_a_terminal_is_one_plain_line_per_case(monkeypatch):
    from skycache.bench.harness import runner as harness

    stream = io.StringIO()
    monkeypatch.setattr(harness, "PLAIN_EVERY_S", math.inf)
    bar = harness._PlainBar("gpu-table", 2, stream)
    for label, state in (("ga T=20 seed 0", "ok"), ("ga T=30 seed 0", "failed")):
        bar.running([SimpleNamespace(label=label)])
        bar.solver_progress(5, 10, 3e8)  # within PLAIN_EVERY_S of the last line: not printed
        bar.finish(SimpleNamespace(label=label), state, ran=True)
    lines = stream.getvalue().splitlines()
    assert [line.rsplit(" (", 1)[0] for line in lines] == [
        "gpu-table: 1/2 cases, running 0; ga T=20 seed 0: ok",
        "gpu-table: 2/2 cases, running 0; case failed: ga T=30 seed 0: failed",
    ]
    assert all(line.endswith(" s)") for line in lines) and "━" not in stream.getvalue()
