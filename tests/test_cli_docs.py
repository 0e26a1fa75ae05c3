"""docs/cli.md is the parser's own reference (skycache/cli/reference.py): regenerate it with
``python -m skycache.cli.reference docs/cli.md`` when a command or option changes."""

from __future__ import annotations

from pathlib import Path

from skycache.cli import build_parser
from skycache.cli.config_flags import ALIASES, config_flags
from skycache.cli.reference import markdown
from skycache.solvers import SOLVERS

DOC = Path(__file__).resolve().parents[1] / "docs" / "cli.md"


def test_docs_cli_md_matches_the_parser():
    assert DOC.read_text() == markdown(build_parser()), "run: python -m skycache.cli.reference docs/cli.md"


def test_the_reference_lists_every_command_and_every_solver_flag():
    text = markdown(build_parser())
    for command in ("scenario show", "evaluate", "solve", "backends", "bench", "report", "cluster worker"):
        assert f"## `skycache {command}`" in text
    for entry in SOLVERS.values():
        for spec in config_flags(entry):
            assert f"`{spec.flag} " in text or f"`{spec.flag}, " in text, spec.flag
    assert all(alias in text for alias in ALIASES)
