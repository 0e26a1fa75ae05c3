"""Command-line flags generated from the solvers' config dataclasses, and the configs they describe.

Every field of a registered solver's config (:data:`skycache.solvers.SOLVERS`) becomes one flag
``--<algorithm>-<field-with-dashes>`` (``GAConfig.max_generations`` -> ``--ga-max-generations``); a
field holding a dataclass becomes one flag per field of it (``DRLConfig.reward.w_29d`` ->
``--drl-reward-w-29d``). ``skycache solve`` and ``skycache bench`` both build their solver options
here, so the two commands share every name.

Values are read by the field's annotation: ``int``, ``float``, ``str``; ``bool`` as ``--x`` /
``--no-x``; tuples as comma lists (``--bcd-tau-bounds 0.1,0.9``); dicts as a TOML inline table
(``--bcd-solver-options '{max_iter = 50}'``); ``none`` sets a field that may be None. The help
text is the field's documentation: ``metadata["doc"]`` of the dataclass field where present, else
its entry in the class docstring (``name : type  description``). Only flags the user gives
override the config's defaults, and the config itself checks every value (one-line
:class:`~skycache.errors.ConfigError`). :data:`ALIASES` lists the few short names kept for the
README's flags.
"""

from __future__ import annotations

import argparse
import dataclasses
import inspect
import re
import sys
import tomllib
import types
import typing
from dataclasses import dataclass
from typing import Any

from skycache.errors import ConfigError
from skycache.solvers import SOLVERS, SolverEntry

EXCLUDED = ("seed", "model_path")
"""Fields that get no generated flag: the seed is the common ``--seed`` of ``skycache solve`` (and
``--seeds`` of ``skycache bench``); a model is written into the run folder of ``skycache solve``."""
ALIASES = {
    "--generations": "--ga-max-generations",
    "--population": "--ga-population",
    "--episodes": "--drl-episodes",
}
"""Short alias -> generated flag: the one table of alternative names."""
NONE = "none"
"""The value that sets a field that may be None."""


@dataclass(frozen=True)
class ConfigFlag:
    """One generated flag: where its value goes and how it is read.

    Attributes
    ----------
    algorithm : str          the solver ("ga")
    path : tuple[str, ...]   field names from the config down ("reward", "w_29d")
    flag : str               the option string ("--drl-reward-w-29d")
    hint : Any               the field's resolved annotation (``int``, ``tuple[float, float]``, ...)
    default : Any            the config's default (read without building a config)
    doc : str                the field's documentation, one line
    """

    algorithm: str
    path: tuple[str, ...]
    flag: str
    hint: Any
    default: Any
    doc: str

    @property
    def dest(self) -> str:
        """The argparse destination, unique over every solver ("drl__reward__w_29d")."""
        return "__".join((self.algorithm, *self.path))

    def help(self) -> str:
        """``doc`` with the default, as ``--help`` shows it (``%`` escaped for argparse)."""
        default = f"default {format_value(self.default)}"
        return (f"{self.doc} ({default})" if self.doc else default).replace("%", "%%")


# ---------------------------------------------------------------------- the flags of a config
def config_flags(entry: SolverEntry) -> list[ConfigFlag]:
    """The flags of ``entry``'s config class, in field order (nested dataclasses flattened)."""
    return _flags(entry.name, entry.config_type(), ())


def _flags(algorithm: str, cls: type, prefix: tuple[str, ...]) -> list[ConfigFlag]:
    hints = typing.get_type_hints(cls)
    docs = field_docs(cls)
    out = []
    for f in dataclasses.fields(cls):
        if not prefix and f.name in EXCLUDED:
            continue
        path = (*prefix, f.name)
        hint = hints[f.name]
        if dataclasses.is_dataclass(hint):
            out += _flags(algorithm, hint, path)
            continue
        flag = "--" + "-".join((algorithm, *path)).replace("_", "-")
        out.append(ConfigFlag(algorithm, path, flag, hint, field_default(f), docs.get(f.name, "")))
    return out


def field_default(f: dataclasses.Field) -> Any:
    """A field's default without building the config (some configs check installed solvers when built)."""
    if f.default is not dataclasses.MISSING:
        return f.default
    if f.default_factory is not dataclasses.MISSING:
        return f.default_factory()
    return None


_ENTRY = re.compile(r"^(?P<names>\w+(?:\s*,\s*\w+)*)(?:\s+:\s+|\s{2,})(?P<rest>.*)$")
_TOKEN = r'(?:int|float|str|bool|None|dict|Any|tuple(?:\[[^\]]*\]|\s+of\s+\w+)?|[A-Z]\w*(?=\s{2,})|"[^"]*"|\([^)]*\))'
_RANGE = r"(?:>=|<=|>|<)\s*[-+\w.]+|\bin\s+[\[(][^\])]*[\])]"
_TYPE = re.compile(rf"^{_TOKEN}(?:\s*\|\s*{_TOKEN})*(?:\s*(?:{_RANGE}))?\s*:?\s+")


def field_docs(cls: type) -> dict[str, str]:
    """Field name -> one-line documentation: ``metadata["doc"]`` (or ``"help"``), else the class docstring.

    A docstring entry starts at the docstring's left margin with the field name (several names
    separated by commas share one entry), then `` : type`` or two spaces, then the description;
    more-indented lines continue it. A leading type is dropped (it is the annotation's), a range
    written with it (``int >= 1``, ``float in (0, 1]``) is kept.
    """
    names = {f.name for f in dataclasses.fields(cls)}
    docs: dict[str, str] = {}
    current: list[str] = []
    for line in inspect.cleandoc(cls.__doc__ or "").splitlines():
        match = _ENTRY.match(line)
        listed = [n.strip() for n in match["names"].split(",")] if match else []
        if listed and set(listed) <= names:
            current = listed
            docs.update(dict.fromkeys(listed, _description(match["rest"])))
        elif current and line[:1].isspace() and line.strip():
            for name in current:
                docs[name] = f"{docs[name]} {line.strip()}"
        else:
            current = []
    for f in dataclasses.fields(cls):
        note = f.metadata.get("doc") or f.metadata.get("help")
        if note:
            docs[f.name] = str(note)
    constants = vars(sys.modules[cls.__module__])
    return {name: _plain(text, constants) for name, text in docs.items()}


def _plain(text: str, constants: dict[str, Any]) -> str:
    """Docstring markup as terminal text: one line, ``code`` and :role:`target` unwrapped, and a
    :data:`NAME` of a tuple of names in the config's module followed by its values."""

    def unwrap(match: re.Match) -> str:
        target = match["target"] if match["role"] == "mod" else match["target"].rpartition(".")[2]
        value = constants.get(target) if match["role"] == "data" else None
        listed = isinstance(value, tuple) and all(isinstance(v, str) for v in value)
        return f"{target} ({', '.join(value)})" if listed else target

    text = re.sub(r":(?P<role>\w+):`~?(?P<target>[^`]+)`", unwrap, text).replace("``", "")
    return " ".join(text.split())


def _description(rest: str) -> str:
    """A docstring entry's text after the names, without its leading type (a range kept)."""
    typed = _TYPE.match(rest)
    if not typed or typed.end() >= len(rest):
        return rest
    span = re.search(_RANGE, rest[: typed.end()])
    return f"{span.group(0)}: {rest[typed.end() :]}" if span else rest[typed.end() :]


# ---------------------------------------------------------------------- argparse
def add_config_flags(
    parser: argparse.ArgumentParser,
    entries: list[SolverEntry] | None = None,
    title: str = "{name} options ({config})",
) -> list[ConfigFlag]:
    """Add every flag of ``entries`` (default: every registered solver), one argument group each.

    Flags that are not given leave no attribute on the parsed namespace, so
    :func:`settings_from_args` sees exactly what the user set. Returns the flags added.
    """
    added = []
    by_flag = {target: alias for alias, target in ALIASES.items()}
    for entry in SOLVERS.values() if entries is None else entries:
        group = parser.add_argument_group(title.format(name=entry.name, config=entry.config_class))
        for spec in config_flags(entry):
            names = [spec.flag] + ([by_flag[spec.flag]] if spec.flag in by_flag else [])
            if _base(spec.hint) is bool:
                group.add_argument(
                    *names,
                    dest=spec.dest,
                    action=argparse.BooleanOptionalAction,
                    default=argparse.SUPPRESS,
                    help=spec.help(),
                )
            else:
                group.add_argument(
                    *names,
                    dest=spec.dest,
                    default=argparse.SUPPRESS,
                    metavar=metavar(spec.hint),
                    help=spec.help(),
                )
            added.append(spec)
    parser.set_defaults(config_flags=added)
    return added


def settings_from_args(args: argparse.Namespace) -> dict[str, dict[str, Any]]:
    """``{algorithm: {field: value}}`` of the flags given (nested fields as dicts), values parsed.

    Raises
    ------
    ConfigError
        a value that cannot be read as its field's type (the message names the flag).
    """
    settings: dict[str, dict[str, Any]] = {}
    for spec in getattr(args, "config_flags", []):
        if not hasattr(args, spec.dest):
            continue
        raw = getattr(args, spec.dest)
        value = raw if isinstance(raw, bool) else parse_value(spec.hint, raw, spec.flag)
        node = settings.setdefault(spec.algorithm, {})
        for name in spec.path[:-1]:
            node = node.setdefault(name, {})
        node[spec.path[-1]] = value
    return settings


_OPTION = re.compile(r"\b(GA|BCD|NLP|DRL|portfolio) (?:option|setting) ([a-z_][a-z0-9_]*)( = )?")
"""How a config dataclass names its field in a message ("GA option population = 1: ...")."""
_REWARD = re.compile(r"\breward weight (w_[a-z0-9]+)")
"""How :class:`skycache.drl.RewardWeights` names a weight ("reward weight w_29b must be ...")."""
_SOLVER_LABELS = {"GA": "ga", "BCD": "bcd", "NLP": "nlp", "DRL": "drl", "portfolio": "best"}


def typed_flag(spec: ConfigFlag, argv: list[str]) -> str:
    """The name the user typed for ``spec``: its alias (``--generations``) when that, or a prefix
    argparse took for it, is on the command line, else the generated flag."""
    alias = next((a for a, target in ALIASES.items() if target == spec.flag), None)
    if alias is not None:
        for token in argv:
            name = token.partition("=")[0]
            if len(name) > 2 and alias.startswith(name) and not spec.flag.startswith(name):
                return alias
    return spec.flag


def name_the_flags(exc: ConfigError, args: argparse.Namespace, only_given: bool = False) -> ConfigError:
    """``exc`` with every config field it names replaced by its option: the name the user typed
    (``GA option population = 1: ...`` -> ``--population 1: ...``), else the generated flag (a
    field that another one's value put out of range). In the API the message names the dataclass
    field, on the command line the option. ``only_given``: rename only fields set by a flag (in
    ``bench`` the others come from a sweep file, whose key is the name the user wrote).
    ``exc`` itself when nothing changes.
    """
    argv = getattr(args, "argv", [])
    specs = getattr(args, "config_flags", [])
    given = {
        (spec.algorithm, spec.path[-1]): typed_flag(spec, argv) if hasattr(args, spec.dest) else spec.flag
        for spec in specs
        if hasattr(args, spec.dest) or not only_given
    }
    if getattr(args, "seed", None) is not None:  # the one common --seed of `skycache solve`
        given.update({(algorithm, "seed"): "--seed" for algorithm in SOLVERS})

    def flag(match: re.Match) -> str:
        typed = given.get((_SOLVER_LABELS[match[1]], match[2]))
        if typed is None:
            return match[0]
        return f"{typed} " if match[3] else typed

    text = _OPTION.sub(flag, str(exc))
    text = _REWARD.sub(lambda m: given.get(("drl", m[1]), m[0]), text)
    for spec in specs:
        typed = given.get((spec.algorithm, spec.path[-1]))
        if typed != spec.flag and typed is not None:  # an alias: name it, not the long form
            text = re.sub(rf"{re.escape(spec.flag)}(?![\w-])", typed, text)
    return exc if text == str(exc) else type(exc)(text)


def given_flags(args: argparse.Namespace, algorithm: str | None = None) -> list[str]:
    """The generated flags given on the command line (of ``algorithm`` only, when named)."""
    return [
        spec.flag
        for spec in getattr(args, "config_flags", [])
        if hasattr(args, spec.dest) and algorithm in (None, spec.algorithm)
    ]


# ---------------------------------------------------------------------- values
def parse_value(hint: Any, text: str, flag: str) -> Any:
    """``text`` read as a value of annotation ``hint``; a one-line :class:`ConfigError` naming ``flag`` if it cannot."""
    members = _members(hint)
    if type(None) in members and text.strip().lower() == NONE:
        return None
    for member in sorted((m for m in members if m is not type(None)), key=_specificity):
        try:
            return _parse_one(member, text)
        except (ValueError, tomllib.TOMLDecodeError):
            continue
    raise ConfigError(f"{flag} must be {describe(hint)}, got {text!r}")


def _parse_one(hint: Any, text: str) -> Any:
    base = _base(hint)
    if base is int:
        return _integer(text)
    if base is float:
        return float(text)
    if base is str:
        return text
    if base is tuple:
        items = [t.strip() for t in text.split(",") if t.strip()]
        args = typing.get_args(hint)
        kinds = [args[0]] * len(items) if len(args) == 2 and args[1] is Ellipsis else list(args)
        if len(kinds) != len(items):
            raise ValueError(f"{len(kinds)} values expected")
        return tuple(_parse_one(k, t) for k, t in zip(kinds, items))
    if base is dict:
        return tomllib.loads(f"v = {text}")["v"]
    raise ValueError(f"no reader for {hint!r}")


def _integer(text: str) -> int:
    """An integer written as digits (``10_000``) or as an exactly integral number (``1e4``)."""
    try:
        return int(text)
    except ValueError:
        value = float(text)
        if not value.is_integer() or abs(value) > 2**53:
            raise
        return int(value)


def _members(hint: Any) -> tuple[Any, ...]:
    origin = typing.get_origin(hint)
    return typing.get_args(hint) if origin in (typing.Union, types.UnionType) else (hint,)


def _base(hint: Any) -> Any:
    """The plain class of an annotation (``tuple[int, ...]`` -> ``tuple``; ``X | None`` -> X's)."""
    members = [m for m in _members(hint) if m is not type(None)]
    if len(members) != 1:
        return None
    return typing.get_origin(members[0]) or members[0]


def _specificity(hint: Any) -> int:
    """Try narrow readers first: a ``str | int`` field reads "2" as the integer 2."""
    return {int: 1, float: 2, tuple: 3, dict: 4, str: 9}.get(typing.get_origin(hint) or hint, 5)


def describe(hint: Any) -> str:
    """What a flag of annotation ``hint`` takes, in words ("an integer or none")."""
    words = []
    for member in _members(hint):
        base = typing.get_origin(member) or member
        if member is type(None):
            words.append(NONE)
        elif base is tuple:
            args = typing.get_args(member)
            what = describe(args[0]).removeprefix("an ").removeprefix("a ")
            count = "" if len(args) == 2 and args[1] is Ellipsis else f"{len(args)} "
            words.append(f"a comma list of {count}{what}s")
        elif base is dict:
            words.append("a TOML inline table such as '{key = 1}'")
        else:
            words.append(
                {int: "an integer", float: "a number", str: "a text"}.get(
                    base, getattr(base, "__name__", str(base))
                )
            )
    return " or ".join(words)


def metavar(hint: Any) -> str:
    """The placeholder ``--help`` shows for a flag of annotation ``hint``."""
    base = _base(hint)
    if base is tuple:
        args = typing.get_args(next(m for m in _members(hint) if m is not type(None)))
        one = metavar(args[0])
        return f"{one},..." if len(args) == 2 and args[1] is Ellipsis else ",".join([one] * len(args))
    names = {int: "INT", float: "X", str: "TEXT", dict: "TABLE"}
    if base is None:
        return "|".join(names.get(m, NONE if m is type(None) else "VALUE") for m in _members(hint))
    return names.get(base, "VALUE") + ("|none" if type(None) in _members(hint) else "")


def format_value(value: Any) -> str:
    """A default as it is typed on the command line (tuples as comma lists, None as ``none``)."""
    if value is None:
        return NONE
    if isinstance(value, bool):
        return "on" if value else "off"
    if isinstance(value, tuple):
        return ",".join(format_value(v) for v in value)
    if isinstance(value, dict):
        return "{" + ", ".join(f"{k} = {v!r}" for k, v in value.items()) + "}"
    if isinstance(value, float):
        return f"{value:g}"
    return str(value)
