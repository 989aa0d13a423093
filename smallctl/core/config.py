"""How every config dataclass is declared, validated, read and turned into CLI options.

A config is a frozen dataclass whose fields are :func:`setting` (a default, its help text and
optionally a :class:`Rule` the value must meet) or :func:`nested` (another config). From that
one declaration come:

- :func:`validate`: every field's rule checked, a bad value raising ``ConfigError`` with one
  message shape (:func:`invalid`): ``--name must be RULE, not VALUE (pass e.g. --name EXAMPLE)``;
- :func:`from_mapping`: a dict or TOML table read into the config, nested tables into nested
  configs, unknown keys a ``ConfigError`` naming them;
- :func:`typer_parameters`: one typer option per field, with the field's default and help, so
  a command's ``--help`` cannot disagree with the dataclass.

A config that has nothing else to do when it is made derives from :class:`Validated`, which
runs :func:`validate` then.
"""

from __future__ import annotations

import dataclasses
import inspect
import typing
from collections.abc import Callable, Iterable, Mapping
from dataclasses import MISSING, dataclass, field, fields
from typing import Annotated, Any, Literal

import typer

from smallctl.core.errors import ConfigError


@dataclass(frozen=True)
class Rule:
    """A condition a field's value must meet, and how it reads in an error: ``"at least 1"``."""

    holds: Callable[[Any], bool]
    text: str


def at_least(minimum: int) -> Rule:
    """The value is ``minimum`` or more (``0 or more`` reads better for 0)."""
    return Rule(lambda v: v >= minimum, "0 or more" if minimum == 0 else f"at least {minimum}")


POSITIVE = Rule(lambda v: v > 0, "positive")
"""The value is above 0."""


def within(low: float, high: float, *, low_open: bool = False, high_open: bool = False) -> Rule:
    """The value lies in the interval from ``low`` to ``high``, each end closed unless told open."""

    def holds(v: float) -> bool:
        return (low < v if low_open else low <= v) and (v < high if high_open else v <= high)

    return Rule(holds, f"in {'(' if low_open else '['}{low:g}, {high:g}{')' if high_open else ']'}")


def one_of(values: Iterable[str]) -> Rule:
    """The value is one of ``values``."""
    allowed = tuple(values)
    return Rule(lambda v: v in allowed, f"one of {', '.join(allowed)}")


def choices(kind: Any) -> tuple[str, ...]:
    """The values of a ``Literal[...]`` type, in order."""
    return tuple(typing.get_args(kind))


def setting(default: Any, help: str, *, rule: Rule | None = None, example: Any = None) -> Any:
    """A config field: its ``default``, the ``help`` that documents it (and becomes its CLI help),
    and the ``rule`` its value must meet (checked by :func:`validate`; None values are not
    checked). ``example`` is the value an error suggests (default: ``default``)."""
    return field(
        default=default, metadata={"help": help, "rule": rule, "example": default if example is None else example}
    )


def required(help: str) -> Any:
    """A config field without a default (it must come before every field that has one)."""
    return field(metadata={"help": help, "rule": None, "example": None})


def nested(config: type, help: str) -> Any:
    """A config field holding another config, its defaults by default."""
    return field(default_factory=config, metadata={"help": help, "rule": None, "nested": True})


def redefault(config: type, name: str, default: Any) -> Any:
    """Field ``name`` of ``config`` (a base config) with another default and the same help and rule."""
    base = next(f for f in fields(config) if f.name == name)
    return setting(default, base.metadata["help"], rule=base.metadata["rule"])


def help_of(config: type, name: str) -> str:
    """The help text of field ``name`` of ``config``."""
    return next(f for f in fields(config) if f.name == name).metadata["help"]


def flag(name: str) -> str:
    """The CLI spelling of field ``name``: ``--learning-rate``."""
    return "--" + name.replace("_", "-")


def _shown(value: Any) -> str:
    return repr(value) if isinstance(value, str) else str(value)


def invalid(label: str, value: Any, rule: str, example: Any) -> ConfigError:
    """The one shape of a bad config value: ``LABEL must be RULE, not VALUE (pass e.g. LABEL EXAMPLE)``
    (``e.g. LABEL = EXAMPLE`` for a label that is not an option)."""
    hint = f"pass e.g. {label} {example}" if label.startswith("--") else f"e.g. {label} = {example}"
    return ConfigError(f"{label} must be {rule}, not {_shown(value)}", hint)


def validate(config: Any, label: Callable[[str], str] = flag) -> None:
    """Check every field of ``config`` against its :func:`setting` rule; the first bad one is a
    ConfigError of :func:`invalid`'s shape, naming the field as ``label(name)`` (default: its flag)."""
    for f in fields(config):
        rule, value = f.metadata.get("rule"), getattr(config, f.name)
        if rule is not None and value is not None and not rule.holds(value):
            raise invalid(label(f.name), value, rule.text, f.metadata["example"])


def attribute_label(config: type) -> Callable[[str], str]:
    """Names fields as ``Class.field``, for configs that have no CLI options of their own."""
    return lambda name: f"{config.__name__}.{name}"


class Validated:
    """A base of config dataclasses that checks every field when one is made (:func:`validate`),
    naming a bad field ``Class.field``, or by its flag (``--field``) when the class sets
    ``by_flag = True`` (a config that has CLI options of its own)."""

    by_flag: typing.ClassVar[bool] = False

    def __post_init__(self) -> None:
        validate(self, flag if self.by_flag else attribute_label(type(self)))


def from_mapping(config: type, values: Mapping[str, Any], *, what: str, hint: str) -> Any:
    """``config`` built from ``values`` (a dict or TOML table; a nested config's value may be a
    table of its own). Unknown keys are a ConfigError: ``unknown WHAT a, b (HINT)``."""
    known = {f.name: f for f in fields(config)}
    unknown = sorted(set(values) - set(known))
    if unknown:
        raise ConfigError(f"unknown {what} {', '.join(unknown)}", hint)
    out = {}
    for name, value in values.items():
        inner = known[name]
        if inner.metadata.get("nested") and isinstance(value, Mapping):
            value = from_mapping(inner.default_factory, value, what=f"{what} of {name}", hint=hint)  # type: ignore[misc]
        out[name] = value
    return config(**out)


def _default(f: dataclasses.Field) -> Any:
    if f.default is not MISSING:
        return f.default
    raise TypeError(f"{f.name} needs a default to be a CLI option")


def typer_parameters(
    config: type,
    names: Iterable[str] | None = None,
    *,
    kind: inspect._ParameterKind = inspect.Parameter.KEYWORD_ONLY,
    options: Mapping[str, Any] | None = None,
    parsers: Mapping[type | str, Callable[[Any], Any]] | None = None,
) -> list[inspect.Parameter]:
    """One parameter per field of ``config`` (``names``, default: all), annotated with its typer
    option: ``--field-name`` with the field's default and help; a bool is ``--x/--no-x``, a
    ``Literal`` is a string. ``options`` gives a field another (annotation, default) pair;
    ``parsers`` gives the options of a type, or of a field named by a string, a parser (e.g.
    ``int`` counts written as ``2e6``); a field's own parser wins over its type's."""
    hints = typing.get_type_hints(config)
    by_name = {f.name: f for f in fields(config)}
    chosen = list(by_name) if names is None else list(names)
    parameters = []
    for name in chosen:
        f = by_name[name]
        if options and name in options:
            annotation, default = options[name]
        else:
            hint, help_text, default = hints[name], f.metadata["help"], _default(f)
            if typing.get_origin(hint) is Literal:
                hint = str
            if hint is bool:
                option = typer.Option(f"{flag(name)}/--no-{name.replace('_', '-')}", help=help_text)
            elif parsers and (name in parsers or hint in parsers):
                metavar = {int: "INTEGER", float: "FLOAT"}.get(hint, hint.__name__.upper())
                parser = parsers[name] if name in parsers else parsers[hint]
                option = typer.Option(flag(name), help=help_text, parser=parser, metavar=metavar)
            else:
                option = typer.Option(flag(name), help=help_text)
            annotation = Annotated[hint, option]
        parameters.append(inspect.Parameter(name, kind, default=default, annotation=annotation))
    return parameters
