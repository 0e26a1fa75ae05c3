"""docs/cli.md, generated from the parser: every command, every option, its help text.

``python -m skycache.cli.reference docs/cli.md`` writes the file; ``tests/test_cli_docs.py`` checks
that it matches the parser, so the reference never drifts from the command.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from skycache.provenance import write_atomic

HEADER = """# The `skycache` command

Generated from the parser by `python -m skycache.cli.reference docs/cli.md` (do not edit by hand;
`tests/test_cli_docs.py` fails when this file and the command disagree). `skycache COMMAND --help`
prints the same text.

Conventions of every command: results go to stdout, progress and messages to stderr; a bad value is
one line `skycache: error: ...` on stderr and exit code 2 (an unknown option names the subcommand
whose `--help` lists the options); Ctrl-C ends a command with exit code 130 and one line
(`skycache solve` saves the GA's best solution so far, `skycache bench` keeps every finished case);
`skycache solve` exits with 3 when its result has no feasible point for every UAV (the files are
written and the last line names each failed constraint). Every file or folder argument is checked by
one helper (`skycache.paths`) before any work: binary or empty, a folder where a file is expected or
the reverse, a path below a regular file, a link loop, a device, unreadable or unwritable is one line
naming the argument, exit code 2 (missing parents of an output are created). When the reader of
stdout goes away (`| head`) a command ends silently with exit code 141 (128 + SIGPIPE, as any Unix
tool); a full stdout (`> /dev/full`) is one line and exit code 2; a closed one (`>&-`) is refused
before any work, exit code 2. Error messages name the option typed (`--population`, not the
config field `population`). Progress goes to stderr as one bar per
named stage (the portfolio: GA seed, polish, NLP starts), each counted in its own unit, or as plain
lines where stderr is no terminal; solver warnings are counted in the result (summary.json
`warnings`) and the summary line, never printed raw. `--backend auto` (the default of `solve`) takes,
per solver, the fastest backend and device that `skycache backends --probe` measured and stored for
this installation, else the static default (Warp, then Taichi, for the GA and `best`; numpy for BCD,
the NLP and DRL), CUDA where a GPU is visible. The solver options of `solve` and `bench`
are generated from the solvers' config dataclasses: `--<solver>-<field>` (tuples as comma lists,
`none` for a field that may be None, booleans as `--x` / `--no-x`).
"""


def markdown(parser: argparse.ArgumentParser) -> str:
    """The Markdown reference of ``parser`` and every subcommand below it."""
    seen: dict[frozenset, str] = {}
    return "\n".join([HEADER, *(_command(sub, about, seen) for sub, about in _commands(parser))])


def _commands(parser: argparse.ArgumentParser, about: str = "") -> list[tuple[argparse.ArgumentParser, str]]:
    """(parser, one-line help) of every leaf command, depth first, in the order ``--help`` lists them."""
    found = []
    for action in parser._actions:  # argparse has no public walk of its tree
        if isinstance(action, argparse._SubParsersAction):
            helps = {a.dest: a.help or "" for a in action._choices_actions}
            for name, sub in action.choices.items():
                found += _commands(sub, helps.get(name, "")) or [(sub, helps.get(name, ""))]
    return found


def _command(parser: argparse.ArgumentParser, about: str, seen: dict[frozenset, str]) -> str:
    """One command's section; a group of options listed before (``seen``: options -> where) is referred to."""
    lines = [f"## `{parser.prog}`", ""]
    if parser.description or about:
        lines += [parser.description or about, ""]
    formatter = parser._get_formatter()
    for group in parser._action_groups:
        actions = [
            a
            for a in group._group_actions
            if a.help is not argparse.SUPPRESS and not isinstance(a, argparse._HelpAction)
        ]
        if not actions:
            continue
        options = frozenset(
            (tuple(a.option_strings), formatter._expand_help(a) if a.help else "")
            for a in actions
            if a.option_strings
        )
        if options and options in seen:
            lines += [f"**{group.title}**: the options listed under {seen[options]}.", ""]
            continue
        if options:
            seen[options] = f"`{parser.prog}` ({group.title})"
        lines += [f"**{group.title}**", "", "| option | meaning |", "|---|---|"]
        for action in actions:
            text = formatter._expand_help(action) if action.help else ""
            lines.append(f"| `{_escape(_invocation(action))}` | {_escape(text, html=True)} |")
        lines.append("")
    if parser.epilog:
        lines += [_escape(parser.epilog, html=True), ""]
    return "\n".join(lines)


def _invocation(action: argparse.Action) -> str:
    """``--name METAVAR`` (every option string), or the positional's name, as ``--help`` shows it."""
    if action.choices and not isinstance(action.choices, dict):
        value = "{" + ",".join(map(str, action.choices)) + "}"
    else:
        value = (
            action.metavar
            if isinstance(action.metavar, str)
            else (" ".join(action.metavar) if action.metavar else action.dest.upper())
        )
    if not action.option_strings:
        return value
    if action.nargs == 0:
        return ", ".join(action.option_strings)
    return ", ".join(f"{s} {value}" for s in action.option_strings)


def _escape(text: str, html: bool = False) -> str:
    """Text for a Markdown table cell: pipes escaped, and ``<`` ``>`` outside code (``html``)."""
    text = text.replace("|", "\\|")
    return text.replace("<", "&lt;").replace(">", "&gt;") if html else text


def main(argv: list[str] | None = None) -> int:
    """Write the reference to the file named in ``argv`` (default: stdout)."""
    from skycache.cli import build_parser

    argv = sys.argv[1:] if argv is None else argv
    text = markdown(build_parser())
    if argv:
        write_atomic(Path(argv[0]), text)
    else:
        sys.stdout.write(text)
    return 0


if __name__ == "__main__":
    sys.exit(main())
