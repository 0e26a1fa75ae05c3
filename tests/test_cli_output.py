"""What ``skycache`` shows a user: error hints naming the subcommand's help, help texts citing
docs/model.md, the trajectory plot (throughput in the title, the box's real floor)."""

from __future__ import annotations

import argparse

import pytest

from skycache.cli import build_parser, main
from skycache.plotting import plot_trajectories, trajectory_figure
from skycache.scenario import Scenario
from skycache.solution import Solution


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
