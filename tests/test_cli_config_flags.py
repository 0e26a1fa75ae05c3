"""Solver flags generated from the config dataclasses (skycache/cli/config_flags.py): names, types,
documentation, defaults, only-what-is-given, aliases, and one set of names for ``solve`` and ``bench``."""

from __future__ import annotations

import argparse
import dataclasses
from dataclasses import dataclass, field

import pytest

from skycache.cli import build_parser, main
from skycache.cli import config_flags as cf
from skycache.cli.solve_cmd import config_from_args
from skycache.errors import ConfigError
from skycache.solvers import SOLVERS, get_solver


def _subparser(name: str) -> argparse.ArgumentParser:
    parser = build_parser()
    sub = next(a for a in parser._actions if isinstance(a, argparse._SubParsersAction))
    return sub.choices[name]


def _option_strings(parser: argparse.ArgumentParser) -> set[str]:
    return {s for a in parser._actions for s in a.option_strings}


def _leaf_fields(cls: type, prefix: tuple[str, ...] = ()) -> list[tuple[str, ...]]:
    out = []
    for f in dataclasses.fields(cls):
        if not prefix and f.name in cf.EXCLUDED:
            continue
        hint = cf.typing.get_type_hints(cls)[f.name]
        out += (
            _leaf_fields(hint, (*prefix, f.name)) if dataclasses.is_dataclass(hint) else [(*prefix, f.name)]
        )
    return out


@pytest.mark.parametrize("name", sorted(SOLVERS))
def test_every_config_field_has_a_documented_flag_named_after_it(name):
    entry = get_solver(name)
    flags = cf.config_flags(entry)
    assert [f.path for f in flags] == _leaf_fields(entry.config_type())
    for spec in flags:
        assert spec.flag == "--" + "-".join((name, *spec.path)).replace("_", "-")
        assert spec.doc and "``" not in spec.doc and ":data:" not in spec.doc, spec.flag
        assert spec.help().endswith(f"(default {cf.format_value(spec.default)})".replace("%", "%%"))
    assert _option_strings(_subparser("solve")) >= {f.flag for f in flags}


@pytest.mark.parametrize("name", sorted(SOLVERS))
def test_no_flag_given_means_the_config_defaults(name):
    args = build_parser().parse_args(["solve", "--algorithm", name])
    assert cf.settings_from_args(args) == {}
    assert config_from_args(get_solver(name), args) == get_solver(name).make_config()


CASES = {
    "ga": (
        [
            "--ga-max-generations",
            "7",
            "--ga-population",
            "1.2e1",
            "--ga-stall-generations",
            "3",
            "--ga-time-budget-s",
            "9.5",
            "--ga-tau-max",
            "0.9",
            "--ga-history-every",
            "2",
            "--ga-selection",
            "0.5,0.3,0.2",
            "--seed",
            "5",
        ],
        {
            "max_generations": 7,
            "population": 12,
            "stall_generations": 3,
            "time_budget_s": 9.5,
            "tau_max": 0.9,
            "history_every": 2,
            "selection": (0.5, 0.3, 0.2),
            "seed": 5,
        },
    ),
    "bcd": (
        [
            "--bcd-tau-bounds",
            "0,1",
            "--bcd-starts",
            "2",
            "--bcd-canon-backend",
            "none",
            "--bcd-solver-options",
            "{max_iter = 50}",
            "--bcd-workers",
            "1",
            "--bcd-acceptance",
            "paper",
        ],
        {
            "tau_bounds": (0.0, 1.0),
            "starts": 2,
            "canon_backend": None,
            "solver_options": {"max_iter": 50},
            "workers": 1,
            "acceptance": "paper",
        },
    ),
    "nlp": (
        [
            "--nlp-kinds",
            "hover,random",
            "--nlp-random-starts",
            "4",
            "--no-nlp-lp-tau",
            "--nlp-max-starts",
            "3",
            "--seed",
            "7",
        ],
        {"kinds": ("hover", "random"), "random_starts": 4, "lp_tau": False, "max_starts": 3, "seed": 7},
    ),
    "drl": (
        ["--drl-episodes", "7", "--drl-net-arch", "32,16", "--drl-reward-w-29b", "3", "--drl-gamma", "0.9"],
        {"episodes": 7, "net_arch": (32, 16), "reward": {"w_29b": 3.0}, "gamma": 0.9},
    ),
}
"""Flags given -> the config fields they set (everything else stays at its default)."""


@pytest.mark.parametrize("name", sorted(CASES))
def test_flags_set_exactly_the_fields_given(name):
    argv, fields = CASES[name]
    entry = get_solver(name)
    args = build_parser().parse_args(["solve", "--algorithm", name, *argv])
    config = config_from_args(entry, args)
    assert config == entry.make_config(fields)
    default = entry.make_config()
    changed = {
        f.name for f in dataclasses.fields(config) if getattr(config, f.name) != getattr(default, f.name)
    }
    assert changed == set(fields)


def test_aliases_are_one_table_of_generated_flags():
    flags = {f.flag for e in SOLVERS.values() for f in cf.config_flags(e)}
    assert set(cf.ALIASES.values()) <= flags
    parse = build_parser().parse_args
    for alias, target in cf.ALIASES.items():
        assert cf.settings_from_args(parse(["solve", alias, "4"])) == cf.settings_from_args(
            parse(["solve", target, "4"])
        )
    assert cf.settings_from_args(parse(["solve", "--generations", "4"])) == {"ga": {"max_generations": 4}}


def test_solve_and_bench_share_every_solver_flag():
    generated = {f.flag for e in SOLVERS.values() for f in cf.config_flags(e)} | set(cf.ALIASES)
    solve, bench = _subparser("solve"), _subparser("bench")
    assert generated <= _option_strings(solve) and generated <= _option_strings(bench)
    args = build_parser().parse_args(
        ["bench", "algorithms", "--ga-max-generations", "3", "--bcd-max-outer", "2"]
    )
    from skycache.cli.bench_cmd import solver_settings

    assert solver_settings(args) == {"ga": {"max_generations": 3}, "bcd": {"max_outer": 2}}


@pytest.mark.parametrize(
    ("argv", "message"),
    [
        (
            ["solve", "--algo", "ga", "--bcd-epsilon", "0.1"],
            "--bcd-epsilon is an option of solver bcd; this run solves with ga (--algorithm ga)",
        ),
        (["solve", "--algo", "bcd", "--generations", "5"], "--ga-max-generations is an option of solver ga"),
        (["solve", "--ga-population", "x"], "--ga-population must be an integer, got 'x'"),
        (["solve", "--ga-population", "12.5"], "--ga-population must be an integer, got '12.5'"),
        (["solve", "--ga-population", "7"], "--ga-population 7: must be an even integer >= 6"),
        (
            ["solve", "--ga-selection", "0.5,0.5"],
            "--ga-selection must be a comma list of 3 numbers, got '0.5,0.5'",
        ),
        (
            ["solve", "--ga-stall-generations", "off"],
            "--ga-stall-generations must be an integer or none, got 'off'",
        ),
        (
            ["solve", "--algo", "bcd", "--bcd-solver-options", "{x"],
            "--bcd-solver-options must be a TOML inline table",
        ),
        (
            ["solve", "--seed", "9223372036854775808"],
            "--seed 9223372036854775808: must be an integer in [0, 9223372036854775807]",
        ),
        (["solve", "--seed", "-1"], "--seed -1: must be an integer in [0, 9223372036854775807]"),
        (["solve", "--seed", "2**63"], "--seed must be an integer, got '2**63'"),
        (
            ["solve", "--algo", "bcd", "--seed", "3"],
            "--seed: solver bcd draws no random numbers and takes no seed",
        ),
        (
            ["bench", "algorithms", "--algorithm", "bcd", "--ga-max-generations", "3"],
            "--ga-max-generations sets solver ga, which --algorithm bcd leaves out",
        ),
    ],
)
def test_bad_solver_flags_are_one_line_errors_before_any_work(capsys, tmp_path, monkeypatch, argv, message):
    monkeypatch.chdir(tmp_path)
    assert main(argv) == 2
    out, err = capsys.readouterr()
    assert out == "" and err.count("\n") == 1 and message in err, err
    assert not (tmp_path / "runs").exists()


def test_the_seed_reaches_every_seeded_config():
    seeded = [
        n for n in SOLVERS if "seed" in {f.name for f in dataclasses.fields(get_solver(n).config_type())}
    ]
    assert set(seeded) >= {"ga", "nlp", "drl"}
    for name in seeded:
        args = build_parser().parse_args(["solve", "--algo", name, "--seed", "3"])
        assert config_from_args(get_solver(name), args).seed == 3


# ---------------------------------------------------------------- the generator on a config of its own
@dataclass(frozen=True)
class Inner:
    """Weights.

    a : Mbit per unit    first weight
    """

    a: float = 1.0


@dataclass(frozen=True)
class Demo:
    """Demo settings.

    Attributes
    ----------
    count : int >= 1          how many, spread
                              over two lines
    low, high : float         the two ends of :data:`RANGE`
    kinds : tuple of str      ``names`` in order
    flag : bool               switch it on
    maybe : int | None   an optional cap; None = no cap
    pick : str | int | None   a name or a number
    table : dict   keyword arguments
    inner : Inner             nested
    """

    count: int = 1
    low: float = 0.0
    high: float = 1.0
    kinds: tuple[str, ...] = ("x", "y")
    flag: bool = True
    maybe: int | None = None
    pick: str | int | None = None
    table: dict = field(default_factory=dict)
    inner: Inner = field(default_factory=Inner)
    note: str = field(default="", metadata={"doc": "from the field's metadata"})


RANGE = ("left", "right")


def test_field_docs_read_the_docstring_formats_and_metadata():
    assert cf.field_docs(Demo) == {
        "count": ">= 1: how many, spread over two lines",
        "low": "the two ends of RANGE (left, right)",
        "high": "the two ends of RANGE (left, right)",
        "kinds": "names in order",
        "flag": "switch it on",
        "maybe": "an optional cap; None = no cap",
        "pick": "a name or a number",
        "table": "keyword arguments",
        "inner": "nested",
        "note": "from the field's metadata",
    }
    assert cf.field_docs(Inner) == {"a": "Mbit per unit first weight"}


def test_values_are_read_by_the_annotation():
    hints = cf.typing.get_type_hints(Demo)
    assert (
        cf.parse_value(hints["count"], "1e4", "--x") == 10_000
        and cf.parse_value(int, "10_000", "--x") == 10_000
    )
    assert (
        cf.parse_value(hints["maybe"], "none", "--x") is None
        and cf.parse_value(hints["maybe"], "3", "--x") == 3
    )
    assert (
        cf.parse_value(hints["pick"], "2", "--x") == 2
        and cf.parse_value(hints["pick"], "mid", "--x") == "mid"
    )
    assert (
        cf.parse_value(hints["kinds"], "a, b", "--x") == ("a", "b")
        and cf.parse_value(hints["kinds"], "", "--x") == ()
    )
    assert cf.parse_value(hints["table"], "{k = 1, s = 'v'}", "--x") == {"k": 1, "s": "v"}
    with pytest.raises(ConfigError, match=r"^--x must be an integer, got '1\.5'$"):
        cf.parse_value(hints["count"], "1.5", "--x")
    with pytest.raises(ConfigError, match=r"^--x must be a comma list of 2 numbers, got '1'$"):
        cf.parse_value(tuple[float, float], "1", "--x")


def test_only_given_flags_reach_the_settings_and_nested_ones_nest(monkeypatch):
    entry = dataclasses.replace(get_solver("ga"), name="demo")
    monkeypatch.setattr(type(entry), "config_type", lambda self: Demo)
    parser = argparse.ArgumentParser()
    added = cf.add_config_flags(parser, [entry])
    assert [f.flag for f in added] == [
        "--demo-count",
        "--demo-low",
        "--demo-high",
        "--demo-kinds",
        "--demo-flag",
        "--demo-maybe",
        "--demo-pick",
        "--demo-table",
        "--demo-inner-a",
        "--demo-note",
    ]
    assert cf.settings_from_args(parser.parse_args([])) == {}
    args = parser.parse_args(["--demo-inner-a", "2.5", "--no-demo-flag", "--demo-count", "3"])
    assert cf.settings_from_args(args) == {"demo": {"inner": {"a": 2.5}, "flag": False, "count": 3}}
    assert cf.given_flags(args) == ["--demo-count", "--demo-flag", "--demo-inner-a"]
